//! `posegauge monitor`: a separate process that watches the live evaluators (`posegauge listen`)
//! of one or more topics through their `metrics` and `health` services (WIRE.md), shows their
//! health on a terminal (or as plain lines), writes JSON lines, and can exit as soon as a topic
//! reaches a health level.
//!
//! It never slows an evaluator: both services are latest-value (safe overflow), so a monitor that
//! reads slowly (or is stopped) only loses old samples, which it reports from the gaps in
//! [`HealthEvent::sequence`]. Every received sample is untrusted: one with a wrong magic, wire
//! version, level, rule or flag is counted and skipped.
//!
//! `options`: what it is asked and how it ended; `sample`: the checks of untrusted samples;
//! `state`: what it knows about each topic; `json`: the JSON lines; `view`: the terminal view and
//! plain lines; here: the ports of each topic and the loop.

mod json;
mod options;
mod sample;
mod state;
mod view;

pub use options::{ExitOn, MonitorOptions, Outcome};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use json::JsonLine;
use posegauge_shared::clock::monotonic_now_ns;
use posegauge_shared::wire::{self, Channel, HealthEvent, MetricsSnapshot, health_levels, health_rules};
use sample::{active_names, check_health, check_snapshot};
use state::TopicState;
use std::time::Duration;
use view::{Output, View, num};

/// How often the monitor wakes without events: refreshes the view, checks the idle timeout.
const TICK: Duration = Duration::from_millis(200);
/// How often the view checks that each topic's evaluator is still connected.
const LIVENESS_PERIOD_NS: i64 = 1_000_000_000;
/// Samples read per service and wake at most: a flooding publisher cannot starve other topics.
const DRAIN_LIMIT: usize = 4 * wire::HEALTH_BUFFER;

// ---------------------------------------------------------------------------------------------
// The ports.

/// The ports of one topic.
struct Ports {
    metrics_channel: Channel<MetricsSnapshot>,
    /// Kept open for the ports' lifetime.
    _health_channel: Channel<HealthEvent>,
    metrics: Subscriber<ipc::Service, MetricsSnapshot, ()>,
    health: Subscriber<ipc::Service, HealthEvent, ()>,
}

fn subscribe<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    channel: &Channel<T>,
) -> anyhow::Result<Subscriber<ipc::Service, T, ()>> {
    let create = || channel.pubsub.subscriber_builder().create();
    // A monitor or producer that died keeps its slot until its node is cleaned up.
    let result = match create() {
        Err(SubscriberCreateError::ExceedsMaxSupportedSubscribers) => {
            let _ = node.try_cleanup_dead_nodes();
            create()
        }
        other => other,
    };
    result.map_err(|e| match e {
        SubscriberCreateError::ExceedsMaxSupportedSubscribers => anyhow::anyhow!(
            "cannot subscribe to {}: it has its {} subscribers already (other monitors, and producers \
             waiting for the evaluator's final snapshot); stop a monitor",
            channel.name,
            wire::MAX_SUBSCRIBERS
        ),
        other => anyhow::anyhow!("cannot subscribe to {}: {other:?}", channel.name),
    })
}

fn listen_to<T: core::fmt::Debug + ZeroCopySend + 'static>(
    channel: &Channel<T>,
) -> anyhow::Result<Listener<ipc::Service>> {
    channel
        .event
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("cannot listen to the event service {}: {e:?}", channel.name))
}

/// Opens (or creates) the metrics and health services of `topic`, with a subscriber and a
/// listener each.
fn open_topic(node: &Node<ipc::Service>, topic: &str) -> anyhow::Result<(Ports, [Listener<ipc::Service>; 2])> {
    let metrics_channel = wire::metrics_channel(node, topic)?;
    let health_channel = wire::health_channel(node, topic)?;
    let metrics = subscribe(node, &metrics_channel)?;
    let health = subscribe(node, &health_channel)?;
    let listeners = [listen_to(&metrics_channel)?, listen_to(&health_channel)?];
    Ok((Ports { metrics_channel, _health_channel: health_channel, metrics, health }, listeners))
}

/// The metrics service leaves room for the two producers of a stream, which subscribe to it at
/// end of stream to see the evaluator take it: warn when this monitor takes part of that room.
fn check_room(ports: &Ports, topic: &str, out: &Output) {
    let subscribers = ports.metrics_channel.pubsub.dynamic_config().number_of_subscribers();
    if subscribers + 2 > wire::MAX_SUBSCRIBERS {
        out.warn(&format!(
            "posegauge/{topic}/metrics has {subscribers} of {} subscribers with this monitor: a producer \
             may not be able to confirm its end of stream (at most {} monitors per topic leave room for both producers)",
            wire::MAX_SUBSCRIBERS,
            wire::MAX_SUBSCRIBERS - 2
        ));
    }
}

// ---------------------------------------------------------------------------------------------
// The loop.

/// Reads what is waiting on one topic; `Some` when the monitor must exit (`--exit-on`).
fn drain(
    ports: &Ports,
    t: &mut TopicState,
    out: &mut Output,
    exit_on: Option<u32>,
    now: i64,
) -> anyhow::Result<Option<Outcome>> {
    let drain_health = |t: &mut TopicState, out: &mut Output| {
        let receive = || ports.health.receive().map(|sample| sample.map(|e| *e));
        drain_service(t, out, ("health", "a health event"), receive, check_health, now, |e, t, out| {
            let gap = t.apply_health(e, now);
            out.health(t, e, gap.as_ref())?;
            Ok(exit_on.filter(|&level| e.level >= level).map(|_| {
                format!(
                    "rule {} reached {} (value {}, threshold {})",
                    health_rules::name(e.rule),
                    health_levels::name(e.level),
                    num(e.value, 6),
                    num(e.threshold, 6)
                )
            }))
        })
    };
    // Health events first, then snapshots: the evaluator publishes a change before the snapshot
    // that shows it, so the JSON lines keep that order and the final snapshot comes last.
    if let Some(outcome) = drain_health(t, out)? {
        return Ok(Some(outcome));
    }
    let was_finished = t.finished;
    let receive = || ports.metrics.receive().map(|sample| sample.map(|s| *s));
    let metrics = drain_service(t, out, ("metrics", "a snapshot"), receive, check_snapshot, now, |s, t, out| {
        if !t.apply_snapshot(s, now) {
            return Ok(None);
        }
        out.snapshot(t, s, now)?;
        Ok(exit_on.filter(|&level| s.health_level >= level).map(|_| {
            format!(
                "health level {} (active rules: {})",
                health_levels::name(s.health_level),
                active_names(s.health_active).join(", ")
            )
        }))
    })?;
    if metrics.is_some() {
        return Ok(metrics);
    }
    if t.finished && !was_finished {
        // A change published between the health drain and the final snapshot.
        return drain_health(t, out);
    }
    Ok(None)
}

/// Reads at most [`DRAIN_LIMIT`] samples of one service (`service`, a sample of it being `what`):
/// a sample that fails `check` is counted and skipped, any other is `take`n, which says what
/// reached the `--exit-on` level when one did.
fn drain_service<T, E: core::fmt::Debug>(
    t: &mut TopicState,
    out: &mut Output,
    (service, what): (&'static str, &str),
    mut receive: impl FnMut() -> Result<Option<T>, E>,
    check: fn(&T) -> Result<(), String>,
    now: i64,
    mut take: impl FnMut(&T, &mut TopicState, &mut Output) -> anyhow::Result<Option<String>>,
) -> anyhow::Result<Option<Outcome>> {
    for _ in 0..DRAIN_LIMIT {
        let sample = match receive() {
            Ok(Some(sample)) => sample,
            Ok(None) => break,
            Err(e) => {
                t.receive_errors += 1;
                out.warn(&format!("topic {}: receiving {what}: {e:?}", t.name));
                break;
            }
        };
        if let Err(reason) = check(&sample) {
            out.rejected(t, service, reason, now)?;
            continue;
        }
        if let Some(what) = take(&sample, t, out)? {
            return Ok(Some(Outcome::ExitOn { topic: t.name.clone(), what }));
        }
    }
    Ok(None)
}

/// Runs the monitor until every evaluator finished, the idle timeout, `--exit-on`, or a signal.
pub fn run(opts: &MonitorOptions) -> anyhow::Result<Outcome> {
    let mut out = Output::new(opts)?;
    let node = wire::create_node("posegauge-monitor")?;
    // iceoryx2 installs its SIGINT/SIGTERM handler on the first check: do it now, so that a
    // signal during set-up ends the monitor with 130 instead of the default action.
    if node.wait(Duration::ZERO).is_err() {
        finish(&mut out, &mut [], opts, &Outcome::Interrupted)?;
        return Ok(Outcome::Interrupted);
    }
    let _ = node.try_cleanup_dead_nodes();
    let start = monotonic_now_ns();
    let mut ports = Vec::with_capacity(opts.topics.len());
    let mut listeners = Vec::with_capacity(2 * opts.topics.len());
    let mut topics: Vec<TopicState> = Vec::with_capacity(opts.topics.len());
    for topic in &opts.topics {
        let (p, l) = open_topic(&node, topic)?;
        check_room(&p, topic, &out);
        ports.push(p);
        listeners.extend(l);
        topics.push(TopicState::new(topic, start));
    }
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("cannot create the waitset: {e:?}"))?;
    let attach = |l| waitset.attach_notification(l).map_err(|e| anyhow::anyhow!("attaching a listener: {e:?}"));
    let _guards = listeners.iter().map(attach).collect::<anyhow::Result<Vec<_>>>()?;
    let _tick = waitset.attach_interval(TICK).map_err(|e| anyhow::anyhow!("attaching the interval: {e:?}"))?;
    let exit_on = opts.exit_on.map(ExitOn::level);
    let mut last_liveness_ns = i64::MIN / 2;
    out.refresh(&topics, opts, start, true)?;

    let outcome = 'watch: loop {
        let result = waitset.wait_and_process_once(|_| CallbackProgression::Continue);
        for listener in &listeners {
            let _ = listener.try_wait(|_| {});
        }
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => break Outcome::Interrupted,
            Ok(_) => {}
            Err(e) => anyhow::bail!("waiting for the evaluators: {e:?}"),
        }
        let now = monotonic_now_ns();
        for (p, t) in ports.iter().zip(topics.iter_mut()) {
            if let Some(outcome) = drain(p, t, &mut out, exit_on, now)? {
                break 'watch outcome;
            }
        }
        if now - last_liveness_ns >= LIVENESS_PERIOD_NS {
            // For the view: an evaluator that died leaves its publisher until its node is cleaned up.
            last_liveness_ns = now;
            let _ = node.try_cleanup_dead_nodes();
            for (p, t) in ports.iter().zip(topics.iter_mut()) {
                t.publishers = Some(p.metrics_channel.pubsub.dynamic_config().number_of_publishers());
            }
        }
        if topics.iter().all(|t| t.finished) {
            break Outcome::Finished;
        }
        if let Some(timeout) = opts.idle_timeout_ns
            && let Some(t) = topics.iter().find(|t| !t.finished && now - t.last_activity_ns > timeout)
        {
            break Outcome::IdleTimeout { topic: t.name.clone() };
        }
        out.refresh(&topics, opts, now, false)?;
    };
    finish(&mut out, &mut topics, opts, &outcome)?;
    Ok(outcome)
}

/// The last redraw, the `end` JSON line and what ended the monitor on stderr.
fn finish(out: &mut Output, topics: &mut [TopicState], opts: &MonitorOptions, outcome: &Outcome) -> anyhow::Result<()> {
    let now = monotonic_now_ns();
    out.refresh(topics, opts, now, true)?;
    for t in topics.iter_mut() {
        out.flush_rejected(t)?;
    }
    let worst = topics.iter().map(|t| t.level).max().unwrap_or(health_levels::OK);
    out.json(
        JsonLine::new("end", outcome.topic(), worst)
            .raw("reason", outcome.reason())
            .raw("status", outcome.status())
            .finish(),
    )?;
    for t in topics.iter() {
        if t.rejected() > 0 || t.health_lost > 0 || t.receive_errors > 0 {
            eprintln!(
                "posegauge: topic {}: {} bad sample(s) skipped, {} health event(s) lost, {} receive error(s)",
                t.name,
                t.rejected(),
                t.health_lost,
                t.receive_errors
            );
        }
    }
    match outcome {
        Outcome::Finished => {
            if !matches!(out.view, View::Silent) {
                eprintln!("posegauge: every evaluator finished");
            }
        }
        Outcome::IdleTimeout { topic } => {
            let timeout = opts.idle_timeout_ns.unwrap_or(0) as f64 / 1e9;
            eprintln!("posegauge: topic {topic}: nothing received for {timeout} s (--idle-timeout)");
        }
        Outcome::ExitOn { topic, what } => eprintln!("posegauge: topic {topic}: {what} (--exit-on)"),
        Outcome::Interrupted => eprintln!("posegauge: interrupted"),
    }
    Ok(())
}
