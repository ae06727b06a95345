//! The live evaluator behind `posegauge listen`: two iceoryx2 subscribers (reference and
//! estimate), every sample validated and fed to the [`StreamEngine`], a reporter thread that prints
//! the status line and publishes [`MetricsSnapshot`]s, and the final report at end of stream.
//!
//! Hot path (per sample): receive → [`StreamValidator::check`] → engine push and health monitor →
//! update time → timing records ([`ListenTiming`]: transport, compute, end-to-end, estimator and
//! inter-arrival histograms), the latency window and the release of the shared-memory chunk, all
//! after the update time so that they are not on the receive → updated path.
//! Nothing on it allocates or prints; everything that is not per sample (status line, snapshot
//! publishing, dead-node cleanup, JSON, the interval log's encoding and writing) happens on the
//! reporter or log thread or after the stream, fed through bounded crossbeam channels that the
//! hot path never blocks on.
//!
//! Waiting: [`WaitMode::Event`] sleeps on a WaitSet until the producer's event notification (no
//! CPU while idle); [`WaitMode::Spin`] busy-polls the subscribers for the lowest latency.

use crate::health::{HealthConfig, HealthMonitor};
use crate::options::EvalOptions;
use crate::report::{
    Coverage, EndReason, LatencySummary, Report, RunSection, StreamCoverage, TransportSection, WaitMode,
};
use crate::stream::{LiveMetrics, StreamEngine, StreamKind};
use crate::timing::ListenTiming;
use crate::validate::{StreamValidator, Verdict};
use crossbeam_channel::{Receiver, TrySendError};
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use posegauge_shared::clock::monotonic_now_ns;
use posegauge_shared::timing::TimingWriteError;
use posegauge_shared::wire::{
    HealthEvent, LinkSnapshot, MetricsSnapshot, PoseSample, Stream, WireError, create_node, flags, health_channel,
    health_levels, health_rules, metrics_channel, metrics_flags, open_link_channel, pose_channel,
};
use std::io::Write as _;
use std::path::PathBuf;
use std::time::Duration;

/// Options of `posegauge listen`.
#[derive(Debug, Clone)]
pub struct ListenOptions {
    /// Topic.
    pub topic: String,
    /// Waiting.
    pub wait: WaitMode,
    /// Metric options (as `posegauge eval`).
    pub eval: EvalOptions,
    /// Print the status line on stderr about once a second.
    pub status: bool,
    /// Give up when no sample arrives for this long, nanoseconds (`None`: wait for ever).
    pub idle_timeout_ns: Option<i64>,
    /// Busy-wait this long per sample, nanoseconds: simulates a slow evaluator (testing lossy
    /// delivery). 0 in normal use.
    pub simulate_load_ns: i64,
    /// Write the JSON report here before confirming end of stream to the producer.
    pub json: Option<PathBuf>,
    /// The report's `run` section (method and sequence names); by default both are the topic.
    pub run: RunSection,
    /// Write one HdrHistogram percentile distribution per timing series, `DIR/<name>.hgrm`.
    pub hgrm: Option<PathBuf>,
    /// Write an HdrHistogram interval log of every timing series (one interval a second).
    pub hlog: Option<PathBuf>,
    /// Windowed metrics and health rules.
    pub health: HealthConfig,
}

impl ListenOptions {
    /// Defaults for `topic`: event waiting, status line on, no timeout.
    pub fn new(topic: impl Into<String>, eval: EvalOptions) -> Self {
        let topic = topic.into();
        let run = RunSection {
            method: topic.clone(),
            sequence: topic.clone(),
            reference: Some(format!("posegauge/{topic}/reference")),
            estimate: Some(format!("posegauge/{topic}/estimate")),
        };
        Self {
            topic,
            run,
            wait: WaitMode::Event,
            eval,
            status: true,
            idle_timeout_ns: None,
            simulate_load_ns: 0,
            json: None,
            hgrm: None,
            hlog: None,
            health: HealthConfig::default(),
        }
    }
}

/// The outcome of a live evaluation.
#[derive(Debug, Clone)]
pub struct ListenOutcome {
    /// The final report (eval's schema, `stream` section filled).
    pub report: Report,
    /// Transport counts.
    pub transport: TransportSection,
    /// A publisher was connected to either stream at some point (nothing received and no
    /// publisher seen: the topic is probably wrong, or no producer was started).
    pub publisher_seen: bool,
}

/// Why the live evaluator could not run.
#[derive(Debug, thiserror::Error)]
pub enum ListenError {
    /// Wire set-up.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The metric options cannot run on a stream.
    #[error(transparent)]
    Config(#[from] crate::stream::StreamConfigError),
    /// iceoryx2 refused an operation.
    #[error("{what}: {detail}")]
    Ipc {
        /// What was attempted.
        what: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// A timing file (`--hgrm`, `--hlog`) could not be written.
    #[error(transparent)]
    Timing(#[from] TimingWriteError),
    /// A health setting is out of range.
    #[error(transparent)]
    Health(#[from] crate::health::HealthConfigError),
    /// The report could not be written.
    #[error("writing the report to {path}: {source}")]
    Write {
        /// Path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

fn ipc(what: &'static str, e: impl core::fmt::Debug) -> ListenError {
    ListenError::Ipc { what, detail: format!("{e:?}") }
}

/// What the hot path tells the reporter thread.
#[derive(Debug, Clone, Copy)]
struct Status {
    metrics: LiveMetrics,
    reference: StreamValidator,
    estimate: StreamValidator,
    latency_p50_ns: i64,
    latency_p99_ns: i64,
    end_to_end_p99_ns: i64,
    last_estimate_stamp_ns: i64,
    flags: u32,
    /// The windowed values and the health level ([`HealthMonitor::fill_snapshot`] on a default
    /// snapshot: the other fields as `MetricsSnapshot::default()`).
    window: MetricsSnapshot,
}

impl Status {
    fn of(
        metrics: LiveMetrics,
        inlets: &[Inlet; 2],
        timing: &ListenTiming,
        last_estimate_stamp_ns: i64,
        flags: u32,
        window: MetricsSnapshot,
    ) -> Self {
        let ns = |v: Option<u64>| v.map_or(-1, |v| v.min(i64::MAX as u64) as i64);
        Status {
            metrics,
            reference: inlets[0].validator,
            estimate: inlets[1].validator,
            latency_p50_ns: ns(timing.transport_quantile_ns(0.5)),
            latency_p99_ns: ns(timing.transport_quantile_ns(0.99)),
            end_to_end_p99_ns: ns(timing.end_to_end_quantile_ns(0.99)),
            last_estimate_stamp_ns,
            flags,
            window,
        }
    }
}

enum ReporterMessage {
    Status(Status),
    Health(HealthEvent),
    Final(Status),
}

const STATUS_PERIOD_NS: i64 = 1_000_000_000;
/// How many times in a row one stream's held sample may wait for the other's (a pose buffer).
const MAX_PASSED_OVER: u32 = posegauge_shared::wire::POSE_BUFFER as u32;
const SNAPSHOT_PERIOD_NS: i64 = 100_000_000;
/// Busy-polling reads the clock on one empty pass in this many (and after every sample).
const IDLE_CLOCK_EVERY: u32 = 64;

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.digits$}"))
}

fn snapshot_of(s: &Status, sequence: u64) -> MetricsSnapshot {
    let m = &s.metrics;
    // The windowed fields and the health level come from the window, every other field is set here.
    MetricsSnapshot {
        flags: s.flags,
        sequence,
        estimate_received: s.estimate.received,
        reference_received: s.reference.received,
        estimate_lost: s.estimate.lost + s.estimate.missed_before_join,
        reference_lost: s.reference.lost + s.reference.missed_before_join,
        rejected: s.estimate.rejected.total() + s.reference.rejected.total(),
        matched: m.matched,
        reference_knots: m.reference_knots,
        matched_knots: m.matched_knots,
        last_estimate_stamp_ns: s.last_estimate_stamp_ns,
        ate_rmse_m: m.ate_rmse_m.unwrap_or(f64::NAN),
        rpe_translation_rmse_m: m.rpe_translation_rmse_m.unwrap_or(f64::NAN),
        rpe_rotation_rmse_deg: m.rpe_rotation_rmse_deg.unwrap_or(f64::NAN),
        r_p: m.r_p.unwrap_or(f64::NAN),
        r_r: m.r_r.unwrap_or(f64::NAN),
        latency_p50_ns: s.latency_p50_ns,
        latency_p99_ns: s.latency_p99_ns,
        ..s.window
    }
}

/// The reporter thread: prints the status line and publishes snapshots; never on the hot path.
fn reporter(topic: String, rx: Receiver<ReporterMessage>, print: bool) -> Result<(), ListenError> {
    let node = create_node("posegauge-listen-reporter")?;
    let channel = metrics_channel(&node, &topic)?;
    let publisher = channel.pubsub.publisher_builder().create().map_err(|e| ipc("create metrics publisher", e))?;
    let notifier = channel.event.notifier_builder().create().map_err(|e| ipc("create metrics notifier", e))?;
    let health = health_channel(&node, &topic)?;
    let health_publisher = health.pubsub.publisher_builder().create().map_err(|e| ipc("create health publisher", e))?;
    let health_notifier = health.event.notifier_builder().create().map_err(|e| ipc("create health notifier", e))?;
    let mut sequence = 0u64;
    let mut last_print: Option<i64> = None;
    let mut publish = |s: &Status| {
        let _ = publisher.update_connections();
        if let Ok(loan) = publisher.loan_uninit() {
            let _ = loan.write_payload(snapshot_of(s, sequence)).send();
            let _ = notifier.notify();
        }
        sequence += 1;
    };
    let line = |s: &Status| {
        let m = &s.metrics;
        format!(
            "poses ref {} est {}  lost {} (missed before join {})  rejected {}  matched {}  ATE {} m  R_p {}  R_r {}  latency p50 {} us p99 {} us  end-to-end p99 {} us  health {}{}",
            s.reference.accepted,
            s.estimate.accepted,
            s.estimate.lost + s.reference.lost + s.estimate.missed_before_join + s.reference.missed_before_join,
            s.estimate.missed_before_join + s.reference.missed_before_join,
            s.estimate.rejected.total() + s.reference.rejected.total(),
            m.matched,
            fmt_opt(m.ate_rmse_m, 4),
            fmt_opt(m.r_p, 4),
            fmt_opt(m.r_r, 4),
            fmt_opt((s.latency_p50_ns >= 0).then_some(s.latency_p50_ns as f64 / 1e3), 1),
            fmt_opt((s.latency_p99_ns >= 0).then_some(s.latency_p99_ns as f64 / 1e3), 1),
            fmt_opt((s.end_to_end_p99_ns >= 0).then_some(s.end_to_end_p99_ns as f64 / 1e3), 1),
            health_levels::name(s.window.health_level).to_uppercase(),
            active_rules(s.window.health_active),
        )
    };
    for message in rx.iter() {
        match message {
            ReporterMessage::Status(s) => {
                publish(&s);
                let now = monotonic_now_ns();
                if print && last_print.is_none_or(|t| now - t >= STATUS_PERIOD_NS) {
                    last_print = Some(now);
                    let _ = writeln!(std::io::stderr().lock(), "{}", line(&s));
                }
                // Dead nodes (a producer killed without end of stream) are removed here, once a
                // tick: reading every node's details takes about a millisecond on this host, which
                // on the receive thread delayed every sample that arrived meanwhile.
                let _ = node.try_cleanup_dead_nodes();
            }
            ReporterMessage::Health(event) => {
                let _ = health_publisher.update_connections();
                if let Ok(loan) = health_publisher.loan_uninit() {
                    let _ = loan.write_payload(event).send();
                    let _ = health_notifier.notify();
                }
                if print {
                    let _ = writeln!(
                        std::io::stderr().lock(),
                        "health {} {} -> {} (value {:.4}, threshold {:.4}, stamp {:.3} s)",
                        health_rules::name(event.rule),
                        health_levels::name(event.previous_level),
                        health_levels::name(event.level),
                        event.value,
                        event.threshold,
                        event.stamp_ns as f64 * 1e-9
                    );
                }
            }
            ReporterMessage::Final(s) => {
                if print {
                    let _ = writeln!(std::io::stderr().lock(), "{}", line(&s));
                }
                // Give a subscriber that is still connecting a moment to see the final snapshot.
                for _ in 0..3 {
                    publish(&s);
                    std::thread::sleep(Duration::from_millis(2));
                }
                break;
            }
        }
    }
    Ok(())
}

/// One subscribed stream.
struct Inlet {
    kind: StreamKind,
    channel: posegauge_shared::wire::Channel<PoseSample>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, PoseSample, ()>,
    validator: StreamValidator,
    seen_publisher: bool,
    /// Stamp span of the accepted samples (`stream.coverage.*.seconds_scored`).
    span: StampSpan,
}

/// The stamp span of one stream's accepted samples, summed over its segments (a reset starts a
/// new one). Plain integers: updated on the hot path.
#[derive(Debug, Clone, Copy, Default)]
struct StampSpan {
    first_ns: Option<i64>,
    last_ns: i64,
    closed_ns: i64,
}

impl StampSpan {
    fn push(&mut self, stamp_ns: i64, reset: bool) {
        match self.first_ns {
            Some(first) if reset => {
                self.closed_ns = self.closed_ns.saturating_add(self.last_ns.saturating_sub(first));
                self.first_ns = Some(stamp_ns);
            }
            Some(_) => {}
            None => self.first_ns = Some(stamp_ns),
        }
        self.last_ns = stamp_ns;
    }

    fn total_ns(&self) -> i64 {
        self.closed_ns.saturating_add(self.first_ns.map_or(0, |first| self.last_ns.saturating_sub(first)))
    }
}

type Listener = iceoryx2::port::listener::Listener<ipc::Service>;
type PoseChunk = iceoryx2::sample::Sample<ipc::Service, PoseSample, ()>;

/// The subscriber side of one stream, and its listener (kept apart: the WaitSet borrows it).
fn open_inlet(node: &Node<ipc::Service>, topic: &str, stream: Stream) -> Result<(Inlet, Listener), ListenError> {
    let channel = pose_channel(node, topic, stream)?;
    let subscriber = channel.pubsub.subscriber_builder().create().map_err(|e| ipc("create subscriber", e))?;
    let listener = channel.event.listener_builder().create().map_err(|e| ipc("create listener", e))?;
    Ok((
        Inlet {
            kind: stream,
            channel,
            subscriber,
            validator: StreamValidator::default(),
            seen_publisher: false,
            span: StampSpan::default(),
        },
        listener,
    ))
}

/// Runs the live evaluation on `opts.topic` until both streams end (or a producer dies, a signal
/// arrives, or the idle timeout passes).
pub fn listen(opts: &ListenOptions) -> Result<ListenOutcome, ListenError> {
    let mut engine = StreamEngine::new(&opts.eval)?;
    opts.health.validate()?;
    engine.enable_tap();
    let mut health = HealthMonitor::new(&opts.health, opts.eval.robustness.kappa);
    if let Some(dir) = &opts.hgrm {
        // Fail now rather than after the stream.
        std::fs::create_dir_all(dir).map_err(|source| TimingWriteError::Io { path: dir.clone(), source })?;
    }
    // Every histogram is allocated (and its pages touched) here, before the first sample.
    let mut timing = ListenTiming::new(opts.hlog.as_deref(), monotonic_now_ns())?;
    let node = create_node("posegauge-listen")?;
    let (reference, reference_listener) = open_inlet(&node, &opts.topic, Stream::Reference)?;
    let (estimate, estimate_listener) = open_inlet(&node, &opts.topic, Stream::Estimate)?;
    let mut inlets = [reference, estimate];
    let listeners = [reference_listener, estimate_listener];
    let (tx, rx) = crossbeam_channel::bounded::<ReporterMessage>(crate::health::EVENT_QUEUE);
    let topic = opts.topic.clone();
    let print = opts.status;
    let reporter = std::thread::Builder::new()
        .name("posegauge-reporter".into())
        .spawn(move || reporter(topic, rx, print))
        .map_err(|e| ipc("start the reporter thread", e))?;

    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| ipc("create the waitset", e))?;
    let guards = match opts.wait {
        WaitMode::Event => Some((
            waitset.attach_notification(&listeners[0]).map_err(|e| ipc("attach listener", e))?,
            waitset.attach_notification(&listeners[1]).map_err(|e| ipc("attach listener", e))?,
            waitset
                .attach_interval(Duration::from_nanos(SNAPSHOT_PERIOD_NS as u64))
                .map_err(|e| ipc("attach tick", e))?,
        )),
        WaitMode::Spin => None,
    };

    // The receive time of the first sample: the run's duration counts from it.
    let mut first_sample_ns: Option<i64> = None;
    let mut link_polled = false;
    let mut last_activity_ns = monotonic_now_ns();
    let mut next_tick_ns = last_activity_ns;
    let mut last_estimate_stamp_ns = 0;
    let mut spins: u32 = 0;
    // One received sample held per stream: (sample, receive time, segment). A segment is what
    // lies between two resets of that stream.
    let mut held: [Option<(PoseSample, i64, u64)>; 2] = [None, None];
    // The shared-memory chunk of each held sample (the sample is validated and used as a copy):
    // it goes back to the producer once the sample is processed and its update time taken, off
    // the receive -> updated path.
    let mut chunks: [Option<PoseChunk>; 2] = [None, None];
    let mut segments = [0u64; 2];
    let mut passed_over = [0u32; 2];
    // A stream that came across hosts: the bridge import's link measurements (`timing.link`),
    // looked for at the first sample and then once a second until found, the latest kept.
    let mut link = LinkInlet::default();
    let end_reason = loop {
        match opts.wait {
            WaitMode::Event => {
                let mut woke = [false; 2];
                let result = waitset.wait_and_process_once_with_timeout(
                    |id| {
                        if let Some((reference, estimate, _)) = &guards {
                            woke[0] |= id.has_event_from(reference);
                            woke[1] |= id.has_event_from(estimate);
                        }
                        CallbackProgression::Continue
                    },
                    Duration::from_nanos(SNAPSHOT_PERIOD_NS as u64),
                );
                // Only the listeners that fired are drained (each `try_wait` is a system call on
                // the receive path). One notified after the wait returned wakes the next wait.
                for (listener, woke) in listeners.iter().zip(woke) {
                    if woke {
                        let _ = listener.try_wait(|_| {});
                    }
                }
                match result {
                    Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
                        break EndReason::Interrupted;
                    }
                    Ok(_) => {}
                    Err(e) => return Err(ipc("wait", e)),
                }
            }
            WaitMode::Spin => {
                spins = spins.wrapping_add(1);
                if spins % 4096 == 0 && node.wait(Duration::ZERO).is_err() {
                    break EndReason::Interrupted;
                }
            }
        }
        // Drain both subscribers merged by stamp, one sample held per stream: the producer sends
        // in stamp order, so this hands the engine (nearly) the recorded order however the two
        // buffers filled; draining one buffer first would put one stream up to a buffer ahead.
        let mut received_any = false;
        loop {
            for (i, ((slot, chunk), inlet)) in held.iter_mut().zip(chunks.iter_mut()).zip(inlets.iter()).enumerate() {
                if slot.is_none() {
                    match inlet.subscriber.receive() {
                        Ok(Some(sample)) => {
                            if sample.flags & posegauge_shared::wire::flags::RESET != 0 {
                                segments[i] += 1;
                            }
                            let received_ns = monotonic_now_ns();
                            first_sample_ns.get_or_insert(received_ns);
                            *slot = Some((*sample, received_ns, segments[i]));
                            *chunk = Some(sample);
                        }
                        Ok(None) => {}
                        Err(e) => return Err(ipc("receive", e)),
                    }
                }
            }
            // Order by (segment, stamp): after a clock jump back, a reset sample must not overtake
            // the other stream's samples of the old segment. End of stream sorts last.
            let order_key = |s: &PoseSample, segment: u64| {
                let stamp =
                    if s.flags & posegauge_shared::wire::flags::END_OF_STREAM != 0 { i64::MAX } else { s.stamp_ns };
                (segment, stamp)
            };
            let k = match (&held[0], &held[1]) {
                (None, None) => break,
                (Some(_), None) => 0,
                (None, Some(_)) => 1,
                (Some((a, _, sa)), Some((b, _, sb))) => {
                    let mut k = usize::from(order_key(b, *sb) < order_key(a, *sa));
                    // A stream whose producer never resets must not starve the other one.
                    if passed_over[1 - k] > MAX_PASSED_OVER {
                        k = 1 - k;
                    }
                    k
                }
            };
            passed_over[k] = 0;
            if held[1 - k].is_some() {
                passed_over[1 - k] += 1;
            }
            let Some((s, received_ns, _)) = held[k].take() else { break };
            received_any = true;
            let inlet = &mut inlets[k];
            let was_ended = inlet.validator.ended;
            let backwards_before = inlet.validator.rejected.stamp_decreasing;
            let verdict = inlet.validator.check(&s);
            let counted = !matches!(verdict, Verdict::EndOfStream);
            match verdict {
                Verdict::Pose { stamp_ns, pose, reset } => {
                    inlet.span.push(stamp_ns, reset);
                    if reset {
                        engine.reset(inlet.kind);
                    }
                    match inlet.kind {
                        StreamKind::Reference => {
                            engine.push_reference(stamp_ns, &pose);
                            if reset {
                                health.set_reference_ended(false);
                            }
                            health.on_reference(stamp_ns, received_ns);
                        }
                        StreamKind::Estimate => {
                            last_estimate_stamp_ns = stamp_ns;
                            engine.push_estimate(stamp_ns, &pose);
                            if reset {
                                health.set_estimate_ended(false);
                            }
                            let confidence = (s.flags & flags::HAS_CONFIDENCE != 0).then_some(s.confidence);
                            let monotonic = s.flags & flags::MONOTONIC_STAMP != 0;
                            health.on_estimate(stamp_ns, &pose, confidence, monotonic, received_ns);
                        }
                    }
                    health.take_decided(&mut engine, received_ns);
                    simulate_load(opts.simulate_load_ns);
                    timing.record_updated(k, &s, reset, received_ns, monotonic_now_ns());
                }
                Verdict::EndOfStream if !was_ended => {
                    // The producer keeps its port until a snapshot shows its stream ended: send one now.
                    next_tick_ns = i64::MIN;
                    match inlet.kind {
                        StreamKind::Reference => {
                            engine.end_reference();
                            health.set_reference_ended(true);
                        }
                        StreamKind::Estimate => {
                            engine.end_estimate();
                            health.set_estimate_ended(true);
                        }
                    }
                    health.take_decided(&mut engine, received_ns);
                    simulate_load(opts.simulate_load_ns);
                }
                Verdict::Rejected => {
                    if inlet.kind == StreamKind::Estimate
                        && inlet.validator.rejected.stamp_decreasing > backwards_before
                    {
                        health.on_backwards_stamp(received_ns);
                    }
                    simulate_load(opts.simulate_load_ns)
                }
                Verdict::EndOfStream => simulate_load(opts.simulate_load_ns),
            }
            // Bookkeeping after the update time: the transport record and the latency window (read
            // on the tick only) are not metrics of this sample, and the chunk goes back now.
            if counted {
                timing.record_received(&s, received_ns);
                if s.publish_ns > 0 {
                    // Both positive (the receive time a clock reading): the difference fits.
                    health.on_latency(received_ns, received_ns - s.publish_ns);
                }
            }
            chunks[k] = None;
        }
        // Busy-polling: an empty pass reads no clock (the tick is 100 ms, this is a few hundred
        // nanoseconds); one in IDLE_CLOCK_EVERY does, for the tick and the timeouts.
        if !received_any && opts.wait == WaitMode::Spin && spins % IDLE_CLOCK_EVERY != 0 {
            continue;
        }
        let now = monotonic_now_ns();
        if received_any {
            if !link_polled {
                // A bridge import creates the link service before any of its samples can arrive:
                // look for it now, once, so that a short run misses none of its snapshots.
                link.poll(&node, &opts.topic, i64::MAX);
                link_polled = true;
            }
            last_activity_ns = now;
            // The samples ran the health rules; their changes go out now (time alone runs them on the tick).
            publish_health(&mut health, &tx);
        }
        if inlets.iter().all(|i| i.validator.ended) {
            break EndReason::EndOfStream;
        }
        if now >= next_tick_ns {
            next_tick_ns = now + SNAPSHOT_PERIOD_NS;
            timing.tick(now);
            health.tick(now);
            publish_health(&mut health, &tx);
            let mut window = MetricsSnapshot::default();
            health.fill_snapshot(&mut window, now);
            let status =
                Status::of(engine.snapshot(), &inlets, &timing, last_estimate_stamp_ns, ended_flags(&inlets), window);
            // Never block the hot path: a full channel drops this status, the next one follows.
            if let Err(TrySendError::Disconnected(_)) = tx.try_send(ReporterMessage::Status(status)) {
                break EndReason::Interrupted;
            }
            link.poll(&node, &opts.topic, now);
            // A producer that vanished without end of stream: the reporter thread removes its
            // stale resources (a tick later its publisher count here is 0) and the stream is over.
            let mut died = false;
            for inlet in inlets.iter_mut() {
                let publishers = inlet.channel.pubsub.dynamic_config().number_of_publishers();
                if publishers > 0 {
                    inlet.seen_publisher = true;
                } else if inlet.seen_publisher && !inlet.validator.ended {
                    died = true;
                }
            }
            // Drain what is still in the buffers first: the loop comes back once more.
            if died && !received_any {
                break EndReason::PublisherDied;
            }
            // Reference-free monitoring: the estimate ended and no reference producer ever came.
            if inlets[1].validator.ended && !inlets[0].seen_publisher && inlets[0].validator.received == 0 {
                break EndReason::EndOfStream;
            }
            if let Some(timeout) = opts.idle_timeout_ns
                && now - last_activity_ns > timeout
            {
                break EndReason::IdleTimeout;
            }
        }
    };
    // A producer that stopped on a signal says so in its end of stream: the stream is cut
    // upstream (this process was not interrupted).
    let end_reason = if end_reason == EndReason::EndOfStream && inlets.iter().any(|i| i.validator.interrupted) {
        EndReason::PublisherInterrupted
    } else {
        end_reason
    };
    // Whole only when every sample from the first to the end of stream of both streams was seen.
    let complete = end_reason == EndReason::EndOfStream
        && inlets.iter().all(|i| i.validator.lost == 0 && i.validator.missed_before_join == 0);
    let coverage = Coverage {
        reference: StreamCoverage::of(&inlets[0].validator, inlets[0].span.total_ns()),
        estimate: StreamCoverage::of(&inlets[1].validator, inlets[1].span.total_ns()),
    };
    let end_ns = monotonic_now_ns();
    let live = engine.snapshot();
    health.set_reference_ended(true);
    health.set_estimate_ended(true);
    let mut window = MetricsSnapshot::default();
    health.fill_snapshot(&mut window, end_ns);
    publish_health(&mut health, &tx);
    let mut report = engine.finish();
    let (health_section, failure_awareness) = health.finish();
    // The files are written before the report; a failure is returned once the report is out.
    let timing_written = timing.finish(end_ns, opts.hgrm.as_deref());
    link.poll(&node, &opts.topic, i64::MAX);
    let mut timing_section = timing.section();
    timing_section.link = link.latest.as_ref().and_then(crate::timing::link_stats);
    let t = &timing_section.transport.summary;
    let transport_latency_ns =
        LatencySummary { p50: t.p50.unwrap_or(0), p99: t.p99.unwrap_or(0), max: t.max.unwrap_or(0), count: t.count };
    let transport = TransportSection {
        topic: opts.topic.clone(),
        wait: opts.wait,
        complete,
        end_reason,
        reference: inlets[0].validator,
        estimate: inlets[1].validator,
        duration_s: first_sample_ns.map_or(0.0, |t| (end_ns - t) as f64 * 1e-9),
        transport_latency_ns,
        timing: Some(timing_section),
        health: Some(health_section),
        failure_awareness,
    };
    report.run = opts.run.clone();
    if let Some(stream) = report.stream.as_mut() {
        stream.transport = Some(transport.clone());
        stream.complete = Some(complete);
        stream.end_reason = Some(end_reason);
        stream.rejected = Some(inlets[0].validator.rejected + inlets[1].validator.rejected);
        stream.coverage = Some(coverage);
    }
    if let Some(path) = &opts.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| ipc("serialize the report", e))?;
        let write = if path.as_os_str() == "-" {
            writeln!(std::io::stdout().lock(), "{text}")
        } else {
            std::fs::write(path, text + "\n")
        };
        write.map_err(|source| ListenError::Write { path: path.clone(), source })?;
    }
    let final_status =
        Status::of(live, &inlets, &timing, last_estimate_stamp_ns, metrics_flags::FINAL | ended_flags(&inlets), window);
    let _ = tx.send(ReporterMessage::Final(final_status));
    drop(tx);
    reporter.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
    timing_written?;
    let publisher_seen = inlets.iter().any(|i| i.seen_publisher);
    Ok(ListenOutcome { report, transport, publisher_seen })
}

/// The subscriber of a bridged topic's link measurements, and the latest one received.
#[derive(Default)]
struct LinkInlet {
    subscriber: Option<iceoryx2::port::subscriber::Subscriber<ipc::Service, LinkSnapshot, ()>>,
    next_open_ns: i64,
    latest: Option<LinkSnapshot>,
}

impl LinkInlet {
    /// Opens the link service once it exists (tried once a second), then keeps the newest
    /// snapshot. Off the receive path: on the status tick and at the end.
    fn poll(&mut self, node: &Node<ipc::Service>, topic: &str, now: i64) {
        if self.subscriber.is_none() && now >= self.next_open_ns {
            self.next_open_ns = now.saturating_add(1_000_000_000);
            if let Ok(Some(channel)) = open_link_channel(node, topic) {
                self.subscriber = channel.pubsub.subscriber_builder().create().ok();
            }
        }
        if let Some(subscriber) = &self.subscriber {
            while let Ok(Some(sample)) = subscriber.receive() {
                self.latest = Some(*sample.payload());
            }
        }
    }
}

/// Hands the health changes to the reporter (which publishes them); never blocks: a full
/// channel counts the change as unpublished (it stays in the report).
fn publish_health(health: &mut HealthMonitor, tx: &crossbeam_channel::Sender<ReporterMessage>) {
    let mut unpublished = 0;
    health.drain_events(|e| {
        if tx.try_send(ReporterMessage::Health(e)).is_err() {
            unpublished += 1;
        }
    });
    health.count_unpublished(unpublished);
}

/// ` (rule, rule)` for the rules set in `active`, empty when none.
fn active_rules(active: u32) -> String {
    let names: Vec<&str> = (0..32).filter(|b| active & (1 << b) != 0).map(health_rules::name).collect();
    if names.is_empty() { String::new() } else { format!(" ({})", names.join(", ")) }
}

/// `REFERENCE_ENDED` / `ESTIMATE_ENDED` for the streams whose end of stream was consumed.
fn ended_flags(inlets: &[Inlet; 2]) -> u32 {
    (if inlets[0].validator.ended { metrics_flags::REFERENCE_ENDED } else { 0 })
        | if inlets[1].validator.ended { metrics_flags::ESTIMATE_ENDED } else { 0 }
}

/// Busy-waits `ns` (`--simulate-load-us`), 0 in normal use.
#[inline]
fn simulate_load(ns: i64) {
    if ns > 0 {
        let until = monotonic_now_ns() + ns;
        while monotonic_now_ns() < until {
            std::hint::spin_loop();
        }
    }
}
