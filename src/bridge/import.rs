//! `posegauge bridge import`, on the station: Zenoh samples of the robots' topics republished on
//! this host's services.
//!
//! Zenoh's threads run the subscriber callbacks: each copies the 104 bytes and the export's send
//! time into a bounded queue (lossy: a full queue drops and counts; lossless: it waits, which
//! backpressures the link). This thread takes them in arrival order, checks each one as the
//! evaluator would, and republishes it with the robot's sequence number, so the evaluator counts
//! every loss across the link as its own. Every [`TICK`] it follows the robots' tokens (which
//! topics and streams exist), keeps a Zenoh subscription only while a local evaluator is
//! subscribed, asks each robot's clock, and sends the station's metrics and health back.

use super::clock::{self, ClockEstimate, Offset};
use super::{BridgeError, CONTROL_ROOT, Link, control_key, open_session, port_error, topic_of_key, zenoh_error};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use posegauge_shared::clock::monotonic_now_ns;
use posegauge_shared::timing::{Series, SeriesSummary};
use posegauge_shared::wire::{
    self, Channel, HealthEvent, LinkSnapshot, MetricsSnapshot, POSE_MAGIC, PoseSample, Stream, WIRE_VERSION, events,
    flags,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use zenoh::Wait as _;
use zenoh::sample::SampleKind;
use zerocopy::{FromBytes as _, IntoBytes as _};

/// Housekeeping period, and the longest the loop sleeps.
const TICK: Duration = Duration::from_millis(10);
/// Samples queued between Zenoh's threads and this one.
const QUEUE: usize = 4096;
/// A stream whose robot producer left (token withdrawn) is ended here this long after its last
/// sample: tokens and data travel apart, and the tail must reach the evaluator first, ns.
const PRESENCE_GRACE_NS: i64 = 300_000_000;
/// Clock queries: the first [`CLOCK_BURST`] this often, then every [`CLOCK_PERIOD_NS`].
const CLOCK_BURST_PERIOD_NS: i64 = 50_000_000;
const CLOCK_BURST: u32 = 8;
const CLOCK_PERIOD_NS: i64 = 1_000_000_000;
/// Topics one import recreates at most: each costs services and memory here, and the names come
/// off the network (a peer declaring endless topics must not exhaust this host).
const MAX_TOPICS: usize = 64;
/// Lossy: how long a sample may wait for a full evaluator buffer before it is dropped, ns.
const LOSSY_WAIT_NS: i64 = 50_000_000;
/// Lossy: the same for an end of stream, ns.
const LOSSY_END_WAIT_NS: i64 = 2_000_000_000;
/// How often the link's measurements are published for the evaluator, ns.
const LINK_PERIOD_NS: i64 = 100_000_000;
/// How often dead local nodes are cleaned up, ns.
const CLEANUP_PERIOD_NS: i64 = 100_000_000;

/// What `bridge import` does.
#[derive(Debug, Clone)]
pub(crate) struct ImportOptions {
    /// Topics or patterns (Zenoh key chunks, [`super::topic_pattern`]).
    pub(crate) patterns: Vec<String>,
    /// Where the robots are.
    pub(crate) link: Link,
    /// Never drop: wait on a full queue or a full evaluator buffer (backpressure to the robot).
    pub(crate) lossless: bool,
    /// Keep a topic's streams open while its robot bridge is gone, so that the evaluator goes on
    /// when it comes back (what was sent meanwhile is lost and counted).
    pub(crate) await_reconnect: bool,
    /// No status lines on stderr.
    pub(crate) quiet: bool,
}

/// Counts of one stream across the link.
#[derive(Debug, Default, Clone, Copy, serde::Serialize)]
pub(crate) struct StreamCounts {
    /// Republished on the station.
    pub(crate) republished: u64,
    /// Not a posegauge sample of this version (size, magic, version): dropped here.
    pub(crate) rejected: u64,
    /// Numbers or flags the evaluator rejects: passed on, so it counts them by reason.
    pub(crate) invalid: u64,
    /// Dropped on a full queue (lossy): the evaluator sees the gap.
    pub(crate) dropped: u64,
}

/// What an import did, per topic.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct TopicSummary {
    pub(crate) topic: String,
    pub(crate) reference: StreamCounts,
    pub(crate) estimate: StreamCounts,
    /// Export → import latency (robot clock carried over by the round-trip estimate).
    pub(crate) link: SeriesSummary,
    /// The shortest clock round trip, ns (`None` before the first reply): the link latency is
    /// within half of it.
    pub(crate) clock_rtt_ns: Option<i64>,
    /// Clock replies taken, and refused as impossible.
    pub(crate) clock_replies: u64,
    pub(crate) clock_refused: u64,
}

/// What an import did.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub(crate) struct ImportSummary {
    pub(crate) topics: Vec<TopicSummary>,
}

/// One sample off the link, as Zenoh's thread queued it.
struct Incoming {
    topic: usize,
    stream: usize,
    /// The bytes, or the size they had when not a sample's.
    bytes: Result<[u8; size_of::<PoseSample>()], usize>,
    sent_ns: Option<i64>,
    received_ns: i64,
}

/// A robot token appeared or went.
struct Token {
    topic: String,
    leaf: String,
    alive: bool,
}

struct ImportStream {
    channel: Channel<PoseSample>,
    /// Present while the robot's producer is (or data flows).
    port: Option<(IoxPublisher<ipc::Service, PoseSample, ()>, Notifier<ipc::Service>)>,
    /// Present while a local evaluator is subscribed.
    subscription: Option<zenoh::pubsub::Subscriber<()>>,
    /// When to end the stream here (its robot producer left).
    end_at_ns: Option<i64>,
    dropped: Arc<AtomicU64>,
    counts: StreamCounts,
}

struct ImportTopic {
    topic: String,
    streams: [ImportStream; 2],
    /// The robot's export token is there.
    export_alive: bool,
    clock: Arc<ClockEstimate>,
    /// The clock estimate as of the last tick (it changes with a reply, about once a second):
    /// samples read this, not the shared window.
    offset: Option<Offset>,
    clock_queries: u32,
    next_clock_ns: i64,
    link: Series,
    /// The link's measurements for this host's evaluator (`timing.link` of its report).
    link_out: (Channel<LinkSnapshot>, IoxPublisher<ipc::Service, LinkSnapshot, ()>),
    next_link_ns: i64,
    /// Rejected and dropped counts when the current evaluator came: its report counts from there.
    link_base: (u64, u64),
    /// The station's verdicts, sent back (a robot that asked republishes them).
    metrics: (Subscriber<ipc::Service, MetricsSnapshot, ()>, zenoh::pubsub::Publisher<'static>),
    health: (Subscriber<ipc::Service, HealthEvent, ()>, zenoh::pubsub::Publisher<'static>),
}

struct Import<'a> {
    opts: &'a ImportOptions,
    node: Node<ipc::Service>,
    session: zenoh::Session,
    data_tx: crossbeam_channel::Sender<Incoming>,
    topics: Vec<ImportTopic>,
    /// SIGINT/SIGTERM seen (iceoryx2 reports a signal once, to whichever wait asks first).
    interrupted: bool,
}

/// Runs the import until SIGINT/SIGTERM.
pub(crate) fn run(opts: &ImportOptions) -> Result<ImportSummary, BridgeError> {
    let node = wire::create_node("posegauge-bridge-import")?;
    let session = open_session(&opts.link)?;
    let (data_tx, data_rx) = crossbeam_channel::bounded::<Incoming>(QUEUE);
    let (token_tx, token_rx) = crossbeam_channel::bounded::<Token>(1024);
    let mut watches = Vec::new();
    for pattern in &opts.patterns {
        let tx = token_tx.clone();
        let watch = session
            .liveliness()
            .declare_subscriber(control_key(pattern, "*"))
            .history(true)
            .callback(move |sample| {
                if let Some((topic, leaf)) = topic_of_key(sample.key_expr().as_str(), CONTROL_ROOT) {
                    let alive = sample.kind() == SampleKind::Put;
                    // Token changes are rare (robots and producers coming and going): 1024 unread
                    // would mean this thread is stuck, and then one more is lost.
                    let _ = tx.try_send(Token { topic: topic.to_string(), leaf: leaf.to_string(), alive });
                }
            })
            .wait()
            .map_err(|e| zenoh_error("watch the robots' tokens", e))?;
        watches.push(watch);
    }
    if !opts.quiet {
        eprintln!("posegauge: bridge import of {} over zenoh (session {})", opts.patterns.join(", "), session.zid());
    }
    let mut import = Import { opts, node, session, data_tx, topics: Vec::new(), interrupted: false };
    let mut next_tick_ns = 0;
    let mut next_cleanup_ns = 0;
    loop {
        let now = monotonic_now_ns();
        let wait = Duration::from_nanos((next_tick_ns - now).clamp(0, TICK.as_nanos() as i64) as u64);
        if let Ok(first) = data_rx.recv_timeout(wait) {
            import.take(first)?;
            // A burst in one go, bounded so the tick still comes.
            for _ in 0..QUEUE {
                match data_rx.try_recv() {
                    Ok(next) => import.take(next)?,
                    Err(_) => break,
                }
            }
        }
        let now = monotonic_now_ns();
        if now < next_tick_ns {
            continue;
        }
        next_tick_ns = now + TICK.as_nanos() as i64;
        if import.interrupted || import.node.wait(Duration::ZERO).is_err() {
            break;
        }
        while let Ok(token) = token_rx.try_recv() {
            import.on_token(token, now)?;
        }
        if now >= next_cleanup_ns {
            next_cleanup_ns = now + CLEANUP_PERIOD_NS;
            let _ = import.node.try_cleanup_dead_nodes();
        }
        // Samples still queued belong to streams that may end now: take them first.
        while let Ok(next) = data_rx.try_recv() {
            import.take(next)?;
        }
        import.tick(now)?;
    }
    // A callback blocked on the full queue (lossless) returns once no one receives, so that
    // undeclaring its subscription below cannot wait on it.
    drop(data_rx);
    drop(watches);
    let topics = import
        .topics
        .iter()
        .map(|t| {
            let counts = |s: &ImportStream| StreamCounts { dropped: s.dropped.load(Ordering::Relaxed), ..s.counts };
            TopicSummary {
                topic: t.topic.clone(),
                reference: counts(&t.streams[0]),
                estimate: counts(&t.streams[1]),
                link: t.link.summary(),
                clock_rtt_ns: t.clock.offset().map(|o| o.rtt_ns),
                clock_replies: t.clock.counts().0,
                clock_refused: t.clock.counts().1,
            }
        })
        .collect();
    Ok(ImportSummary { topics })
}

impl Import<'_> {
    /// A robot token: a topic appears (its export), a stream's producer comes or goes.
    fn on_token(&mut self, token: Token, now: i64) -> Result<(), BridgeError> {
        let stream = match token.leaf.as_str() {
            "export" => None,
            "reference" => Some(0),
            "estimate" => Some(1),
            _ => return Ok(()),
        };
        let index = match self.topics.iter().position(|t| t.topic == token.topic) {
            Some(i) => i,
            None if token.alive && self.topics.len() < MAX_TOPICS => self.add_topic(&token.topic)?,
            None if token.alive => {
                if !self.opts.quiet {
                    eprintln!(
                        "posegauge: bridge: topic {} refused: this import already serves {MAX_TOPICS} topics",
                        token.topic
                    );
                }
                return Ok(());
            }
            None => return Ok(()),
        };
        let topic = &mut self.topics[index];
        match (stream, token.alive) {
            (Some(k), true) => {
                topic.streams[k].end_at_ns = None;
                ensure_port(&mut topic.streams[k])?;
            }
            (Some(k), false) => topic.streams[k].end_at_ns = Some(now + PRESENCE_GRACE_NS),
            (None, true) => {
                topic.export_alive = true;
                if !self.opts.quiet {
                    eprintln!("posegauge: bridge: robot of topic {} connected", topic.topic);
                }
            }
            (None, false) => {
                topic.export_alive = false;
                if !self.opts.quiet {
                    let then = if self.opts.await_reconnect { "waiting for it" } else { "ending its streams" };
                    eprintln!(
                        "posegauge: bridge: robot of topic {} gone (link lost or bridge stopped), {then}",
                        topic.topic
                    );
                }
                if !self.opts.await_reconnect {
                    for s in topic.streams.iter_mut() {
                        s.end_at_ns.get_or_insert(now + PRESENCE_GRACE_NS);
                    }
                }
            }
        }
        Ok(())
    }

    fn add_topic(&mut self, topic: &str) -> Result<usize, BridgeError> {
        let stream = |stream: Stream| -> Result<ImportStream, BridgeError> {
            Ok(ImportStream {
                channel: wire::pose_channel(&self.node, topic, stream)?,
                port: None,
                subscription: None,
                end_at_ns: None,
                dropped: Arc::new(AtomicU64::new(0)),
                counts: StreamCounts::default(),
            })
        };
        let back = |leaf: &str| {
            self.session
                .declare_publisher(wire::service_name(topic, leaf))
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .wait()
                .map_err(|e| zenoh_error(format!("declare the {leaf} publisher"), e))
        };
        let metrics = wire::metrics_channel(&self.node, topic)?;
        let health = wire::health_channel(&self.node, topic)?;
        let link = wire::link_channel(&self.node, topic)?;
        let link_publisher =
            link.pubsub.publisher_builder().create().map_err(|e| port_error("create publisher", &link.name, e))?;
        let subscriber = |name: &str, e| port_error("create subscriber", name, e);
        let metrics_sub = metrics.pubsub.subscriber_builder().create().map_err(|e| subscriber(&metrics.name, e))?;
        let health_sub = health.pubsub.subscriber_builder().create().map_err(|e| subscriber(&health.name, e))?;
        self.topics.push(ImportTopic {
            topic: topic.to_string(),
            streams: [stream(Stream::Reference)?, stream(Stream::Estimate)?],
            export_alive: false,
            clock: Arc::new(ClockEstimate::default()),
            offset: None,
            clock_queries: 0,
            next_clock_ns: 0,
            link: Series::new("link"),
            link_out: (link, link_publisher),
            next_link_ns: 0,
            link_base: (0, 0),
            metrics: (metrics_sub, back("metrics")?),
            health: (health_sub, back("health")?),
        });
        Ok(self.topics.len() - 1)
    }

    /// Checks one sample off the link and republishes it.
    fn take(&mut self, incoming: Incoming) -> Result<(), BridgeError> {
        let Some(topic) = self.topics.get_mut(incoming.topic) else { return Ok(()) };
        let s = &mut topic.streams[incoming.stream];
        let Ok(bytes) = incoming.bytes else {
            s.counts.rejected += 1;
            return Ok(());
        };
        let Ok(mut sample) = PoseSample::read_from_bytes(&bytes) else {
            s.counts.rejected += 1;
            return Ok(());
        };
        if sample.magic != POSE_MAGIC || sample.version != WIRE_VERSION {
            s.counts.rejected += 1;
            return Ok(());
        }
        let end_of_stream = sample.flags & flags::END_OF_STREAM != 0;
        if end_of_stream {
            // The evaluator may finish on this sample: the link's last measurements go first.
            publish_link(topic)?;
        }
        let s = &mut topic.streams[incoming.stream];
        if sample.flags & !flags::KNOWN != 0
            || (!end_of_stream
                && wire::check_pose(sample.stamp_ns, &sample.position, &sample.orientation_xyzw).is_err())
        {
            s.counts.invalid += 1;
        }
        // Until the first clock reply the loop's copy is empty: look again per sample, so that a
        // flood sent right after the evaluator appeared is measured from that reply on.
        if topic.offset.is_none() {
            topic.offset = topic.clock.offset();
        }
        match (incoming.sent_ns, topic.offset) {
            // The export's send time on this host's clock; a negative latency (within the
            // estimate's error) counts as 0.
            (Some(sent_ns), Some(o)) => match incoming.received_ns.checked_sub(sent_ns.saturating_sub(o.offset_ns)) {
                Some(link_ns) => topic.link.record(link_ns.max(0) as u64),
                None => topic.link.skip(),
            },
            _ => topic.link.skip(),
        }
        // The robot's publish time means nothing on this host: the station's hop starts now.
        // A stamp on the robot's monotonic clock is not on this host's either.
        sample.flags &= !flags::MONOTONIC_STAMP;
        s.end_at_ns = s.end_at_ns.map(|t| t.max(incoming.received_ns + PRESENCE_GRACE_NS));
        ensure_port(s)?;
        let Some((publisher, notifier)) = &s.port else { return Ok(()) };
        // A full evaluator buffer (a burst, a busy evaluator): the same sample again after a short
        // back-off, as a lossless producer does. Lossy, only for a while: the queue behind this
        // thread, not the robot, absorbs the wait, and a stuck evaluator cannot hold up the
        // others (its samples are then dropped, and it counts the gaps). Lossless, until it
        // takes it or leaves.
        let give_up_ns = match (self.opts.lossless, end_of_stream) {
            (true, _) => i64::MAX,
            (false, true) => incoming.received_ns.saturating_add(LOSSY_END_WAIT_NS),
            (false, false) => incoming.received_ns.saturating_add(LOSSY_WAIT_NS),
        };
        let mut waits = 0u32;
        loop {
            sample.publish_ns = monotonic_now_ns();
            let loan = publisher.loan_uninit().map_err(|e| port_error("loan", &s.channel.name, e))?;
            let delivered = loan.write_payload(sample).send().map_err(|e| port_error("send", &s.channel.name, e))?;
            let subscribers = s.channel.pubsub.dynamic_config().number_of_subscribers();
            if delivered >= subscribers || sample.publish_ns >= give_up_ns {
                break;
            }
            let _ = notifier.notify_with_custom_event_id(events::DATA);
            waits += 1;
            if waits % 2048 == 0 {
                if self.node.wait(Duration::ZERO).is_err() {
                    self.interrupted = true;
                    break;
                }
                let _ = self.node.try_cleanup_dead_nodes();
            }
            std::thread::sleep(Duration::from_micros(50));
        }
        let _ = notifier.notify_with_custom_event_id(events::DATA);
        s.counts.republished += 1;
        Ok(())
    }

    /// Subscriptions in step with the local evaluators, streams ended, clocks asked, verdicts back.
    fn tick(&mut self, now: i64) -> Result<(), BridgeError> {
        for (index, topic) in self.topics.iter_mut().enumerate() {
            // A new evaluator (no subscription before): its `timing.link` starts now.
            let idle = topic.streams.iter().all(|s| s.subscription.is_none());
            if idle && topic.streams.iter().any(|s| s.channel.pubsub.dynamic_config().number_of_subscribers() > 0) {
                topic.link = Series::new("link");
                topic.link_base = link_counts(topic);
            }
            for (k, s) in topic.streams.iter_mut().enumerate() {
                if s.end_at_ns.is_some_and(|t| now >= t) {
                    // A robot bridge that died takes its presence tokens with it: awaiting its
                    // reconnection, the streams stay (its new tokens come with it).
                    if !self.opts.await_reconnect || topic.export_alive {
                        s.port = None;
                    }
                    s.end_at_ns = None;
                }
                let evaluators = s.channel.pubsub.dynamic_config().number_of_subscribers();
                if evaluators > 0 && s.subscription.is_none() {
                    let tx = self.data_tx.clone();
                    let dropped = Arc::clone(&s.dropped);
                    let lossless = self.opts.lossless;
                    let subscription = self
                        .session
                        .declare_subscriber(s.channel.name.clone())
                        .callback(move |sample| {
                            let received_ns = monotonic_now_ns();
                            let payload = sample.payload().to_bytes();
                            let bytes =
                                <[u8; size_of::<PoseSample>()]>::try_from(&payload[..]).map_err(|_| payload.len());
                            let sent_ns = sample
                                .attachment()
                                .and_then(|a| <[u8; 8]>::try_from(&a.to_bytes()[..]).ok())
                                .map(i64::from_le_bytes);
                            // An end of stream is never dropped (its `flags` word, WIRE.md §5).
                            let end = bytes.is_ok_and(|b| {
                                u32::from_le_bytes([b[8], b[9], b[10], b[11]]) & flags::END_OF_STREAM != 0
                            });
                            let incoming = Incoming { topic: index, stream: k, bytes, sent_ns, received_ns };
                            if lossless || end {
                                let _ = tx.send(incoming);
                            } else if tx.try_send(incoming).is_err() {
                                dropped.fetch_add(1, Ordering::Relaxed);
                            }
                        })
                        .wait()
                        .map_err(|e| zenoh_error(format!("subscribe to {}", s.channel.name), e))?;
                    s.subscription = Some(subscription);
                } else if evaluators == 0 {
                    s.subscription = None;
                }
            }
            topic.offset = topic.clock.offset();
            if now >= topic.next_clock_ns {
                topic.clock_queries += 1;
                let period = if topic.clock_queries < CLOCK_BURST { CLOCK_BURST_PERIOD_NS } else { CLOCK_PERIOD_NS };
                topic.next_clock_ns = now + period;
                let estimate = Arc::clone(&topic.clock);
                let t0: [u8; clock::QUERY_LEN] = monotonic_now_ns().to_le_bytes();
                let _ = self
                    .session
                    .get(control_key(&topic.topic, "clock"))
                    .payload(t0.to_vec())
                    .timeout(Duration::from_millis(500))
                    .callback(move |reply| {
                        let t3 = monotonic_now_ns();
                        if let Ok(sample) = reply.result() {
                            estimate.on_reply(&sample.payload().to_bytes(), t3);
                        }
                    })
                    .wait();
            }
            if now >= topic.next_link_ns {
                topic.next_link_ns = now + LINK_PERIOD_NS;
                publish_link(topic)?;
            }
            while let Ok(Some(m)) = topic.metrics.0.receive() {
                let _ = topic.metrics.1.put(m.payload().as_bytes()).wait();
            }
            while let Ok(Some(h)) = topic.health.0.receive() {
                let _ = topic.health.1.put(h.payload().as_bytes()).wait();
            }
        }
        Ok(())
    }
}

/// Publishes the topic's link measurements (latest value) for this host's evaluator.
fn publish_link(topic: &ImportTopic) -> Result<(), BridgeError> {
    let summary = topic.link.summary();
    let none = u64::MAX;
    let (rejected, dropped) = link_counts(topic);
    let snapshot = LinkSnapshot {
        p50_ns: summary.p50.unwrap_or(none),
        p90_ns: summary.p90.unwrap_or(none),
        p99_ns: summary.p99.unwrap_or(none),
        p999_ns: summary.p999.unwrap_or(none),
        max_ns: summary.max.unwrap_or(none),
        mean_ns: summary.mean.unwrap_or(f64::NAN),
        count: summary.count,
        skipped: summary.skipped,
        saturated: summary.saturated,
        clock_rtt_ns: topic.offset.map_or(-1, |o| o.rtt_ns),
        rejected: rejected - topic.link_base.0,
        dropped: dropped - topic.link_base.1,
        ..LinkSnapshot::default()
    };
    let (channel, publisher) = &topic.link_out;
    let loan = publisher.loan_uninit().map_err(|e| port_error("loan", &channel.name, e))?;
    loan.write_payload(snapshot).send().map_err(|e| port_error("send", &channel.name, e))?;
    Ok(())
}

/// Rejected and dropped samples of both streams of `topic` so far.
fn link_counts(topic: &ImportTopic) -> (u64, u64) {
    topic.streams.iter().fold((0, 0), |(r, d), s| (r + s.counts.rejected, d + s.dropped.load(Ordering::Relaxed)))
}

/// The stream's publisher on this host, created when its robot producer appears.
fn ensure_port(s: &mut ImportStream) -> Result<(), BridgeError> {
    if s.port.is_none() {
        let publisher = s
            .channel
            .pubsub
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| port_error("create publisher", &s.channel.name, e))?;
        let notifier = s
            .channel
            .event
            .notifier_builder()
            .create()
            .map_err(|e| port_error("create notifier", &s.channel.name, e))?;
        s.port = Some((publisher, notifier));
    }
    Ok(())
}
