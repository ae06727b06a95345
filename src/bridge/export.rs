//! `posegauge bridge export`, on the robot: the local pose services of each topic to Zenoh.
//!
//! One thread: a WaitSet wakes on the producers' notifications (and every [`TICK`]); every sample
//! received goes out on `posegauge/T/<stream>` as its 104 wire bytes, with the export's send time
//! (robot `CLOCK_MONOTONIC`, 8 bytes little-endian) as the Zenoh attachment for the station's link
//! latency. Nothing is checked here beyond the size: the station validates every sample as an
//! evaluator does, and counts what it rejects. The tick keeps presence in step (module doc of
//! [`super`]) and, with `--return-health`, republishes the station's metrics and health here.

use super::{BridgeError, Link, clock, control_key, open_session, port_error, zenoh_error};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use posegauge_shared::clock::monotonic_now_ns;
use posegauge_shared::wire::{
    self, Channel, HEALTH_MAGIC, HealthEvent, METRICS_MAGIC, MetricsSnapshot, PoseSample, Stream, WIRE_VERSION, flags,
};
use std::time::Duration;
use zenoh::Wait as _;
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zerocopy::{FromBytes as _, IntoBytes as _};

/// Housekeeping period: presence, matching, returned metrics.
const TICK: Duration = Duration::from_millis(10);
/// How often dead local producers are cleaned up (their presence token then goes), ns.
const CLEANUP_PERIOD_NS: i64 = 100_000_000;
/// A station evaluator gone for this long stops the robot-side subscription, ns (a short gap, a
/// reconnecting link, keeps it).
const UNMATCHED_GRACE_NS: i64 = 300_000_000;

/// What `bridge export` does.
#[derive(Debug, Clone)]
pub(crate) struct ExportOptions {
    /// Topics to carry.
    pub(crate) topics: Vec<String>,
    /// Where the station is.
    pub(crate) link: Link,
    /// Block (backpressure through Zenoh) instead of dropping when the link is congested.
    pub(crate) lossless: bool,
    /// Republish the station's metrics and health on this host's services.
    pub(crate) return_health: bool,
    /// No status lines on stderr.
    pub(crate) quiet: bool,
}

/// What an export did (`--json`), per stream of every topic.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct ExportSummary {
    pub(crate) streams: Vec<StreamSummary>,
    pub(crate) returned: Returned,
}

/// One stream of one topic.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct StreamSummary {
    pub(crate) topic: String,
    pub(crate) stream: &'static str,
    /// Samples put on Zenoh.
    pub(crate) forwarded: u64,
    /// Samples Zenoh refused.
    pub(crate) refused: u64,
}

/// Returned metrics and health samples republished here, and those refused (bad size, magic or
/// version).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub(crate) struct Returned {
    pub(crate) republished: u64,
    pub(crate) refused: u64,
}

struct ExportStream {
    stream: Stream,
    channel: Channel<PoseSample>,
    out: zenoh::pubsub::Publisher<'static>,
    /// The same key, never dropping: an end of stream must cross even a congested lossy link.
    out_end: zenoh::pubsub::Publisher<'static>,
    /// Present while a station evaluator matches `out`.
    subscriber: Option<Subscriber<ipc::Service, PoseSample, ()>>,
    /// The next sample of this stream, waiting for the other stream's to be older.
    held: Option<PoseSample>,
    unmatched_since_ns: Option<i64>,
    /// Declared while a local producer is connected.
    presence: Option<LivelinessToken>,
    forwarded: u64,
    refused: u64,
}

/// The station's verdicts, republished on the robot.
struct ReturnPath {
    metrics: Channel<MetricsSnapshot>,
    health: Channel<HealthEvent>,
    ports: Option<ReturnPorts>,
    _subscribers: [zenoh::pubsub::Subscriber<()>; 2],
}

struct ReturnPorts {
    metrics: IoxPublisher<ipc::Service, MetricsSnapshot, ()>,
    health: IoxPublisher<ipc::Service, HealthEvent, ()>,
    metrics_notifier: Notifier<ipc::Service>,
    health_notifier: Notifier<ipc::Service>,
}

struct ExportTopic {
    topic: String,
    streams: [ExportStream; 2],
    returned: Option<ReturnPath>,
    _alive: LivelinessToken,
    _clock: zenoh::query::Queryable<()>,
}

/// A returned verdict, as bytes from the station.
enum Verdict {
    Metrics(usize, Vec<u8>),
    Health(usize, Vec<u8>),
}

/// Runs the export until SIGINT/SIGTERM.
pub(crate) fn run(opts: &ExportOptions) -> Result<ExportSummary, BridgeError> {
    let node = wire::create_node("posegauge-bridge-export")?;
    let session = open_session(&opts.link)?;
    let (verdict_tx, verdict_rx) = crossbeam_channel::bounded::<Verdict>(256);
    let congestion = if opts.lossless { CongestionControl::Block } else { CongestionControl::Drop };
    let mut topics = Vec::with_capacity(opts.topics.len());
    let mut listeners: Vec<Listener<ipc::Service>> = Vec::new();
    for (index, topic) in opts.topics.iter().enumerate() {
        let mut stream = |stream: Stream| -> Result<ExportStream, BridgeError> {
            let channel = wire::pose_channel(&node, topic, stream)?;
            // Kept apart from the stream: the WaitSet borrows it.
            listeners.push(
                channel
                    .event
                    .listener_builder()
                    .create()
                    .map_err(|e| port_error("create listener", &channel.name, e))?,
            );
            let publisher = |congestion| {
                session
                    .declare_publisher(channel.name.clone())
                    .congestion_control(congestion)
                    .wait()
                    .map_err(|e| zenoh_error(format!("declare the publisher {}", channel.name), e))
            };
            let (out, out_end) = (publisher(congestion)?, publisher(CongestionControl::Block)?);
            Ok(ExportStream {
                stream,
                channel,
                out,
                out_end,
                subscriber: None,
                held: None,
                unmatched_since_ns: None,
                presence: None,
                forwarded: 0,
                refused: 0,
            })
        };
        let streams = [stream(Stream::Reference)?, stream(Stream::Estimate)?];
        let alive = session
            .liveliness()
            .declare_token(control_key(topic, "export"))
            .wait()
            .map_err(|e| zenoh_error("declare the export token", e))?;
        let clock = session
            .declare_queryable(control_key(topic, "clock"))
            .callback(|query| {
                let t1 = monotonic_now_ns();
                let payload = query.payload().map(|p| p.to_bytes());
                if let Some(answer) = payload.as_deref().and_then(|p| clock::reply(p, t1)) {
                    let _ = query.reply(query.key_expr().clone(), answer.to_vec()).wait();
                }
            })
            .wait()
            .map_err(|e| zenoh_error("declare the clock queryable", e))?;
        let returned = if opts.return_health {
            let subscribe = |leaf: &str, wrap: fn(usize, Vec<u8>) -> Verdict| {
                let tx = verdict_tx.clone();
                session
                    .declare_subscriber(wire::service_name(topic, leaf))
                    .callback(move |sample| {
                        // Latest-value data: a full queue drops this one, the next follows.
                        let _ = tx.try_send(wrap(index, sample.payload().to_bytes().into_owned()));
                    })
                    .wait()
                    .map_err(|e| zenoh_error(format!("subscribe to the returned {leaf}"), e))
            };
            Some(ReturnPath {
                metrics: wire::metrics_channel(&node, topic)?,
                health: wire::health_channel(&node, topic)?,
                ports: None,
                _subscribers: [subscribe("metrics", Verdict::Metrics)?, subscribe("health", Verdict::Health)?],
            })
        } else {
            None
        };
        topics.push(ExportTopic { topic: topic.clone(), streams, returned, _alive: alive, _clock: clock });
    }
    if !opts.quiet {
        eprintln!("posegauge: bridge export of {} over zenoh (session {})", opts.topics.join(", "), session.zid());
    }

    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| port_error("create the waitset", "export", e))?;
    let mut guards = Vec::new();
    for listener in &listeners {
        guards.push(waitset.attach_notification(listener).map_err(|e| port_error("attach a listener", "export", e))?);
    }
    let mut returned = Returned::default();
    let mut fired = vec![false; listeners.len()];
    let (mut next_tick_ns, mut next_cleanup_ns) = (0, 0);
    loop {
        fired.fill(false);
        let result = waitset.wait_and_process_once_with_timeout(
            |id| {
                for (fired, guard) in fired.iter_mut().zip(&guards) {
                    *fired |= id.has_event_from(guard);
                }
                CallbackProgression::Continue
            },
            TICK,
        );
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => break,
            Ok(_) => {}
            Err(e) => return Err(port_error("wait", "export", e)),
        }
        // Only the listeners that fired are drained (each `try_wait` is a system call).
        for (listener, _) in listeners.iter().zip(&fired).filter(|(_, f)| **f) {
            let _ = listener.try_wait(|_| {});
        }
        for t in topics.iter_mut() {
            forward(t)?;
        }
        // Presence, matching and the returned verdicts on the tick, not per wake-up.
        let now = monotonic_now_ns();
        if now < next_tick_ns {
            continue;
        }
        next_tick_ns = now + TICK.as_nanos() as i64;
        let cleanup = now >= next_cleanup_ns;
        if cleanup {
            next_cleanup_ns = now + CLEANUP_PERIOD_NS;
            let _ = node.try_cleanup_dead_nodes();
        }
        for t in topics.iter_mut() {
            for k in 0..2 {
                follow_station(t, k, now)?;
                if cleanup {
                    follow_producer(t, k, &session)?;
                }
            }
        }
        while let Ok(verdict) = verdict_rx.try_recv() {
            let ok = republish(&mut topics, verdict)?;
            if ok { returned.republished += 1 } else { returned.refused += 1 }
        }
    }
    let streams = topics
        .iter()
        .flat_map(|t| {
            t.streams.iter().map(|s| StreamSummary {
                topic: t.topic.clone(),
                stream: s.stream.name(),
                forwarded: s.forwarded,
                refused: s.refused,
            })
        })
        .collect();
    Ok(ExportSummary { streams, returned })
}

/// Puts every received sample of the topic on Zenoh, with the send time as attachment, in the
/// order the producers sent them (`publish_ns`, one clock on this host): the two streams are
/// merged as they were published, not one buffer after the other, so the station's evaluator
/// gets them in the order a local one would.
fn forward(t: &mut ExportTopic) -> Result<(), BridgeError> {
    loop {
        for s in t.streams.iter_mut() {
            if let (None, Some(subscriber)) = (&s.held, &s.subscriber) {
                match subscriber.receive() {
                    Ok(Some(sample)) => s.held = Some(*sample.payload()),
                    Ok(None) => {}
                    Err(e) => return Err(port_error("receive", &s.channel.name, e)),
                }
            }
        }
        let next = match (&t.streams[0].held, &t.streams[1].held) {
            (None, None) => return Ok(()),
            (Some(a), Some(b)) if b.publish_ns < a.publish_ns => 1,
            (Some(_), _) => 0,
            (None, Some(_)) => 1,
        };
        let s = &mut t.streams[next];
        let Some(sample) = s.held.take() else { return Ok(()) };
        let sent_ns = monotonic_now_ns();
        let out = if sample.flags & flags::END_OF_STREAM != 0 { &s.out_end } else { &s.out };
        let put = out.put(sample.as_bytes()).attachment(sent_ns.to_le_bytes().to_vec()).wait();
        if put.is_ok() { s.forwarded += 1 } else { s.refused += 1 }
    }
}

/// Subscribes on the robot while a station evaluator matches the stream's key, and stops (after
/// [`UNMATCHED_GRACE_NS`]) once none does: a lossless producer then sees its evaluator leave.
fn follow_station(t: &mut ExportTopic, k: usize, now: i64) -> Result<(), BridgeError> {
    let s = &mut t.streams[k];
    let matched = s.out.matching_status().wait().map(|m| m.matching()).unwrap_or(false);
    if matched {
        s.unmatched_since_ns = None;
        if s.subscriber.is_none() {
            let subscriber = s
                .channel
                .pubsub
                .subscriber_builder()
                .create()
                .map_err(|e| port_error("create subscriber", &s.channel.name, e))?;
            s.subscriber = Some(subscriber);
        }
    } else if s.subscriber.is_some() {
        let since = *s.unmatched_since_ns.get_or_insert(now);
        if now - since >= UNMATCHED_GRACE_NS {
            forward(t)?;
            let s = &mut t.streams[k];
            s.subscriber = None;
            s.unmatched_since_ns = None;
        }
    }
    Ok(())
}

/// Declares the stream's presence token while a local producer is connected. A producer that
/// left or died (cleaned up) withdraws it only after what it sent went out.
fn follow_producer(t: &mut ExportTopic, k: usize, session: &zenoh::Session) -> Result<(), BridgeError> {
    let s = &mut t.streams[k];
    let publishers = s.channel.pubsub.dynamic_config().number_of_publishers();
    if publishers > 0 && s.presence.is_none() {
        let token = session
            .liveliness()
            .declare_token(control_key(&t.topic, s.stream.name()))
            .wait()
            .map_err(|e| zenoh_error("declare a presence token", e))?;
        s.presence = Some(token);
    } else if publishers == 0 && s.presence.is_some() {
        forward(t)?;
        t.streams[k].presence = None;
    }
    Ok(())
}

/// Republishes a returned metrics snapshot or health event on the robot's services, after the
/// checks a monitor makes (size, magic, version). `Ok(false)`: refused.
fn republish(topics: &mut [ExportTopic], verdict: Verdict) -> Result<bool, BridgeError> {
    let (index, bytes, is_metrics) = match verdict {
        Verdict::Metrics(i, b) => (i, b, true),
        Verdict::Health(i, b) => (i, b, false),
    };
    let Some(returned) = topics.get_mut(index).and_then(|t| t.returned.as_mut()) else { return Ok(false) };
    let ports = match &mut returned.ports {
        Some(p) => p,
        None => {
            let (m, h) = (&returned.metrics, &returned.health);
            let ports = ReturnPorts {
                metrics: m
                    .pubsub
                    .publisher_builder()
                    .create()
                    .map_err(|e| port_error("create publisher", &m.name, e))?,
                health: h
                    .pubsub
                    .publisher_builder()
                    .create()
                    .map_err(|e| port_error("create publisher", &h.name, e))?,
                metrics_notifier: m
                    .event
                    .notifier_builder()
                    .create()
                    .map_err(|e| port_error("notifier", &m.name, e))?,
                health_notifier: h.event.notifier_builder().create().map_err(|e| port_error("notifier", &h.name, e))?,
            };
            returned.ports.insert(ports)
        }
    };
    if is_metrics {
        let Ok(m) = MetricsSnapshot::read_from_bytes(&bytes) else { return Ok(false) };
        if m.magic != METRICS_MAGIC || m.version != WIRE_VERSION {
            return Ok(false);
        }
        let loan = ports.metrics.loan_uninit().map_err(|e| port_error("loan", &returned.metrics.name, e))?;
        loan.write_payload(m).send().map_err(|e| port_error("send", &returned.metrics.name, e))?;
        let _ = ports.metrics_notifier.notify();
    } else {
        let Ok(h) = HealthEvent::read_from_bytes(&bytes) else { return Ok(false) };
        if h.magic != HEALTH_MAGIC || h.version != WIRE_VERSION {
            return Ok(false);
        }
        let loan = ports.health.loan_uninit().map_err(|e| port_error("loan", &returned.health.name, e))?;
        loan.write_payload(h).send().map_err(|e| port_error("send", &returned.health.name, e))?;
        let _ = ports.health_notifier.notify();
    }
    Ok(true)
}
