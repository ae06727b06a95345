//! One stream of one topic, published to a live evaluator: the library behind `posegauge
//! publish`, the C API ([`crate::ffi`]) and any Rust estimator that links this crate.
//!
//! ```no_run
//! use posegauge_publisher::producer::{OutPose, Producer, ProducerOptions};
//! use posegauge_shared::wire::Stream;
//!
//! let mut producer = Producer::open("robot1", Stream::Estimate, ProducerOptions::default())?;
//! for k in 0..100_i64 {
//!     let pose = OutPose::new([0.1 * k as f64, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
//!     producer.send(k * 10_000_000, &pose)?;
//! }
//! producer.finish()?;
//! # Ok::<(), posegauge_publisher::producer::ProducerError>(())
//! ```
//!
//! What the producer handles so that its user does not (WIRE.md, "Producers"):
//! * sequence numbers from 0 without gaps, the `RESET` flag after [`Producer::reset`], the
//!   `HAS_CONFIDENCE` and `MONOTONIC_STAMP` flags, `publish_ns` on `CLOCK_MONOTONIC`;
//! * validation before anything reaches the wire: a pose the evaluator would reject is an error
//!   here, with the reason, and nothing is sent;
//! * delivery: [`Delivery::Lossy`] never blocks (the evaluator counts what it missed);
//!   [`Delivery::Lossless`] waits for an evaluator before the first sample and re-sends a sample
//!   (same sequence number) until every evaluator has it, noticing an evaluator that died;
//! * the end of stream: re-sent until every evaluator has it, then the port is kept until the
//!   evaluator's metrics snapshot shows the stream ended (samples still queued when a publisher
//!   port goes away can be lost). [`Drop`] ends the stream too.

use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;
use posegauge_shared::Pose;
use posegauge_shared::clock::monotonic_now_ns;
use posegauge_shared::wire::{
    self, Channel, MAX_POSITION_M, MAX_STAMP_NS, MetricsSnapshot, PoseFault, PoseSample, Stream, WireError, events,
    flags, metrics_channel, metrics_flags, pose_channel,
};
use std::time::Duration;

/// How often a lossless producer looks for a dead evaluator, nanoseconds.
const LIVENESS_PERIOD_NS: i64 = 500_000_000;

/// What happens when the evaluator cannot keep up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Block the producer (backpressure); wait for the evaluator before the first sample.
    Lossless,
    /// Never block; the evaluator counts what it lost.
    Lossy,
}

/// How a [`Producer`] behaves.
#[derive(Debug, Clone)]
pub struct ProducerOptions {
    /// Lossy (never block) or lossless (backpressure).
    pub delivery: Delivery,
    /// Lossless: how long the first sample waits for an evaluator, nanoseconds.
    pub connect_timeout_ns: i64,
    /// Lossless: when the evaluator goes away, wait up to the connect timeout for a new one and
    /// go on (it reports what it missed) instead of failing with
    /// [`ProducerError::EvaluatorGone`].
    pub await_new_evaluator: bool,
    /// How long [`Producer::finish`] waits for the evaluator to take the end of stream, ns.
    pub linger_ns: i64,
    /// Notify the evaluator every this many samples (1: every sample, the lowest latency).
    pub notify_every: u32,
    /// Catch SIGINT/SIGTERM in the node (`posegauge publish`): waits then return
    /// [`ProducerError::Interrupted`]. Off for a library inside someone else's process, whose
    /// signals are its own.
    pub handle_signals: bool,
    /// iceoryx2 node name, shown by `posegauge doctor`.
    pub node_name: String,
}

impl Default for ProducerOptions {
    /// Lossy, 30 s connect timeout, 5 s linger, notify every sample, no signal handling.
    fn default() -> Self {
        Self {
            delivery: Delivery::Lossy,
            connect_timeout_ns: 30_000_000_000,
            await_new_evaluator: false,
            linger_ns: 5_000_000_000,
            notify_every: 1,
            handle_signals: false,
            node_name: "posegauge-producer".into(),
        }
    }
}

/// A pose to publish: `world_from_body`, with optional confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutPose {
    /// Position, metres.
    pub position: [f64; 3],
    /// Orientation quaternion `x y z w` (any non-zero norm; the evaluator normalizes it).
    pub orientation_xyzw: [f64; 4],
    /// The estimator's confidence in this pose (`HAS_CONFIDENCE`).
    pub confidence: Option<f64>,
    /// The stamp is on this host's `CLOCK_MONOTONIC` (`MONOTONIC_STAMP`): the evaluator then
    /// measures the estimator latency (stamp → publish).
    pub monotonic_stamp: bool,
}

impl OutPose {
    /// A pose without confidence, stamped on the sensor clock.
    pub fn new(position: [f64; 3], orientation_xyzw: [f64; 4]) -> Self {
        Self { position, orientation_xyzw, confidence: None, monotonic_stamp: false }
    }
}

impl From<&Pose> for OutPose {
    fn from(pose: &Pose) -> Self {
        let p = pose.translation;
        let q = pose.unit_quaternion();
        Self::new([p.x, p.y, p.z], [q.i, q.j, q.k, q.w])
    }
}

/// Why a producer call failed. Nothing was sent when a call fails.
#[derive(Debug, thiserror::Error)]
pub enum ProducerError {
    /// The pose would be rejected by the evaluator.
    #[error("invalid pose at stamp {stamp_ns} ns: {why}")]
    InvalidPose {
        /// Its stamp.
        stamp_ns: i64,
        /// What is wrong.
        why: String,
    },
    /// The stamp is earlier than the previous one of this stream.
    #[error(
        "stamp {stamp_ns} ns is earlier than the previous one ({previous_ns} ns) of {service}: stamps must not decrease; call reset() first when the estimator restarted"
    )]
    StampOrder {
        /// Service name.
        service: String,
        /// The stamp given.
        stamp_ns: i64,
        /// The previous stamp.
        previous_ns: i64,
    },
    /// Lossless: no evaluator subscribed within the connect timeout.
    #[error("no evaluator subscribed to {0} within the connect timeout (start `posegauge listen --topic …`)")]
    NoEvaluator(String),
    /// Lossless: the evaluator went away.
    #[error("the evaluator of {0} went away during a lossless stream")]
    EvaluatorGone(String),
    /// SIGINT/SIGTERM arrived while waiting (only with `handle_signals`).
    #[error("interrupted")]
    Interrupted,
    /// Topic, version or layout trouble when opening.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// iceoryx2 refused a port operation.
    #[error("{what} on {service}: {detail}")]
    Port {
        /// What was attempted.
        what: &'static str,
        /// Service.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
}

fn port_error(what: &'static str, service: &str, e: impl core::fmt::Debug) -> ProducerError {
    ProducerError::Port { what, service: service.to_string(), detail: format!("{e:?}") }
}

/// How a stream ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Ended {
    /// Every evaluator subscribed at the end received the end of stream.
    pub delivered: bool,
    /// An evaluator's metrics snapshot showed that it consumed the end of stream (its
    /// `*_ENDED` flag for this stream; a `FINAL` snapshot without it, from an evaluator stopped
    /// early, does not count).
    pub taken: bool,
    /// That snapshot was the evaluator's final one: it has both streams and wrote its report.
    pub final_seen: bool,
}

/// The publisher side of one stream of one topic. Not `Send`: iceoryx2's `ipc` ports belong to
/// the thread that created them.
pub struct Producer {
    stream: Stream,
    service: String,
    opts: ProducerOptions,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, PoseSample, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    channel: Channel<PoseSample>,
    topic: String,
    sequence: u64,
    sent: u64,
    delivered: u64,
    unnotified: u32,
    last_stamp_ns: Option<i64>,
    pending_reset: bool,
    connected: bool,
    ended: bool,
    next_liveness_check_ns: i64,
    /// After end of stream: the metrics subscription, kept for [`Producer::wait_final`].
    confirm: Option<iceoryx2::port::subscriber::Subscriber<ipc::Service, MetricsSnapshot, ()>>,
    // Dropped last: the ports above belong to it.
    node: Node<ipc::Service>,
}

impl std::fmt::Debug for Producer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Producer").field("service", &self.service).field("sequence", &self.sequence).finish()
    }
}

impl Producer {
    /// Opens (or creates) `stream` of `topic`.
    pub fn open(topic: &str, stream: Stream, opts: ProducerOptions) -> Result<Self, ProducerError> {
        wire::validate_topic(topic)?;
        let mode = if opts.handle_signals {
            SignalHandlingMode::HandleTerminationRequests
        } else {
            SignalHandlingMode::Disabled
        };
        let node = wire::create_node_with(&opts.node_name, mode)?;
        let channel = pose_channel(&node, topic, stream)?;
        let service = channel.name.clone();
        // Never block inside iceoryx2: a lossless producer retries itself (send_lossless), so
        // that it can notice a dead evaluator instead of waiting on its full buffer for ever.
        let publisher = channel
            .pubsub
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| port_error("create publisher", &service, e))?;
        let notifier =
            channel.event.notifier_builder().create().map_err(|e| port_error("create notifier", &service, e))?;
        Ok(Self {
            stream,
            service,
            opts,
            publisher,
            notifier,
            channel,
            topic: topic.to_string(),
            sequence: 0,
            sent: 0,
            delivered: 0,
            unnotified: 0,
            last_stamp_ns: None,
            pending_reset: false,
            connected: false,
            ended: false,
            next_liveness_check_ns: 0,
            confirm: None,
            node,
        })
    }

    /// The service name, `posegauge/<topic>/<stream>`.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// The stream.
    pub fn stream(&self) -> Stream {
        self.stream
    }

    /// Poses sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Poses sent so far that reached at least one evaluator (lossy: a subscriber was connected
    /// when it went out; a full buffer may still have overwritten it there). 0 after a lossy
    /// stream means no evaluator saw any of it.
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    /// Evaluators (subscribers) connected now.
    pub fn subscribers(&self) -> usize {
        self.channel.pubsub.dynamic_config().number_of_subscribers()
    }

    /// SIGINT/SIGTERM arrived (only with `handle_signals`; always `false` otherwise).
    pub fn interrupted(&self) -> bool {
        self.opts.handle_signals && self.node.wait(Duration::ZERO).is_err()
    }

    /// Waits until an evaluator subscribed, up to `timeout_ns`; `Ok(false)` on timeout.
    pub fn wait_for_evaluator(&mut self, timeout_ns: i64) -> Result<bool, ProducerError> {
        let deadline = monotonic_now_ns().saturating_add(timeout_ns);
        while self.subscribers() == 0 {
            if monotonic_now_ns() > deadline {
                return Ok(false);
            }
            self.pause(Duration::from_millis(5))?;
        }
        self.publisher.update_connections().map_err(|e| port_error("connect", &self.service, e))?;
        self.connected = true;
        Ok(true)
    }

    /// Checks a pose as the evaluator will ([`WIRE.md`], "What the evaluator rejects") and
    /// returns the wire sample (sequence and publish time still to fill).
    fn sample(&self, stamp_ns: i64, pose: &OutPose) -> Result<PoseSample, ProducerError> {
        let invalid = |why: String| ProducerError::InvalidPose { stamp_ns, why };
        let (p, q) = (&pose.position, &pose.orientation_xyzw);
        match wire::check_pose(stamp_ns, p, q) {
            Ok(_) => {}
            Err(PoseFault::NonFinite) => {
                return Err(invalid(format!("non-finite number in position {p:?} or orientation {q:?}")));
            }
            Err(PoseFault::AbsurdMagnitude) => {
                return Err(invalid(match p.iter().find(|c| c.abs() > MAX_POSITION_M) {
                    Some(c) => format!("position component {c} m is beyond ±{MAX_POSITION_M:e} m"),
                    None => format!("|stamp| is beyond 2^62 ns ({MAX_STAMP_NS})"),
                }));
            }
            Err(PoseFault::ZeroQuaternion) => {
                return Err(invalid(format!("quaternion {q:?} has a norm below 1e-6: no rotation")));
            }
        }
        let mut sample = PoseSample::new(0, stamp_ns, pose.position, pose.orientation_xyzw);
        if let Some(c) = pose.confidence {
            if !c.is_finite() {
                return Err(invalid(format!("confidence {c} is not finite")));
            }
            sample.confidence = c;
            sample.flags |= flags::HAS_CONFIDENCE;
        }
        if pose.monotonic_stamp {
            sample.flags |= flags::MONOTONIC_STAMP;
        }
        if self.pending_reset {
            sample.flags |= flags::RESET;
        } else if let Some(previous_ns) = self.last_stamp_ns
            && stamp_ns < previous_ns
        {
            return Err(ProducerError::StampOrder { service: self.service.clone(), stamp_ns, previous_ns });
        }
        Ok(sample)
    }

    /// Publishes one pose with the next sequence number.
    pub fn send(&mut self, stamp_ns: i64, pose: &OutPose) -> Result<(), ProducerError> {
        let sample = self.sample(stamp_ns, pose)?;
        match self.opts.delivery {
            Delivery::Lossy => {
                if self.send_once(sample)? > 0 {
                    self.delivered += 1;
                }
            }
            Delivery::Lossless => {
                if !self.connected && !self.wait_for_evaluator(self.opts.connect_timeout_ns)? {
                    return Err(ProducerError::NoEvaluator(self.service.clone()));
                }
                self.send_lossless(sample)?;
                self.delivered += 1;
            }
        }
        self.last_stamp_ns = Some(stamp_ns);
        self.pending_reset = false;
        self.sent += 1;
        if self.unnotified >= self.opts.notify_every.max(1) {
            self.notify();
        }
        // A killed evaluator still counts as a subscriber until its node is cleaned up, and its
        // buffer takes samples until full: look for it twice a second (a paced stream would
        // otherwise notice only after a buffer's worth of samples).
        if self.opts.delivery == Delivery::Lossless {
            let now = monotonic_now_ns();
            if now >= self.next_liveness_check_ns {
                self.next_liveness_check_ns = now.saturating_add(LIVENESS_PERIOD_NS);
                // The evaluator just notified may be queued on this CPU: it takes its sample
                // first, not after the cleanup's millisecond of reading node files.
                std::thread::yield_now();
                let _ = self.node.try_cleanup_dead_nodes();
                if self.subscribers() == 0 && !self.opts.await_new_evaluator {
                    return Err(ProducerError::EvaluatorGone(self.service.clone()));
                }
            }
        }
        Ok(())
    }

    /// The producer restarted or its clock jumped: the next pose carries `RESET` and starts a new
    /// segment (its stamp may be earlier than the last one).
    pub fn reset(&mut self) {
        self.pending_reset = true;
    }

    /// Wakes the evaluator for samples not yet notified (with `notify_every` > 1).
    pub fn notify(&mut self) {
        if self.unnotified > 0 {
            // A failed notification only delays the evaluator's wake-up to its next deadline.
            let _ = self.notifier.notify_with_custom_event_id(events::DATA);
            self.unnotified = 0;
        }
    }

    /// Ends the stream: end of stream until every evaluator has it, then waits (up to
    /// `linger_ns`) until the evaluator shows it consumed it.
    pub fn finish(mut self) -> Result<Ended, ProducerError> {
        self.end_stream(false)
    }

    /// Ends the stream as cut short (`INTERRUPTED`): the evaluator reports it incomplete.
    pub fn finish_interrupted(mut self) -> Result<Ended, ProducerError> {
        self.end_stream(true)
    }

    /// What [`Producer::finish`] does, keeping the producer (for [`Producer::wait_final`]); a
    /// second call does nothing. `interrupted`: the stream was cut short.
    pub fn end_stream(&mut self, interrupted: bool) -> Result<Ended, ProducerError> {
        if self.ended {
            return Ok(Ended::default());
        }
        self.ended = true;
        self.notify();
        let deadline = monotonic_now_ns().saturating_add(self.opts.linger_ns);
        // Subscribed before end of stream goes out, so the snapshot that shows it taken cannot be
        // missed (the evaluator's reporter connects new subscribers before every snapshot).
        let metrics = metrics_channel(&self.node, &self.topic)?;
        let metrics = metrics
            .pubsub
            .subscriber_builder()
            .create()
            .map_err(|e| port_error("create metrics subscriber", &metrics.name, e))?;
        let mut marker = PoseSample::end_of_stream(0);
        if interrupted {
            marker.flags |= flags::INTERRUPTED;
        }
        let sequence = self.sequence;
        let mut ended = Ended::default();
        // A lossy publisher's samples are dropped while a buffer is full; end of stream must not be.
        loop {
            self.sequence = sequence;
            let delivered = self.send_once(marker)?;
            self.notify();
            if delivered >= self.subscribers() {
                ended.delivered = true;
                break;
            }
            if monotonic_now_ns() > deadline || self.pause(Duration::from_millis(1)).is_err() {
                return Ok(ended);
            }
        }
        let ended_flag = self.ended_flag();
        // Stay until the evaluator took it, left, or the linger time is over. Only a snapshot
        // showing this stream ended counts: an evaluator stopped early (SIGINT) sends `FINAL`
        // without having consumed the end of stream, and confirms nothing.
        while self.subscribers() > 0 {
            while let Ok(Some(snapshot)) = metrics.receive() {
                let shows_end = snapshot.flags & ended_flag != 0;
                ended.taken |= shows_end;
                ended.final_seen |= shows_end && snapshot.flags & metrics_flags::FINAL != 0;
            }
            if ended.taken || monotonic_now_ns() > deadline || self.pause(Duration::from_millis(2)).is_err() {
                break;
            }
        }
        if ended.taken && !ended.final_seen {
            self.confirm = Some(metrics);
        }
        Ok(ended)
    }

    /// After [`Producer::end_stream`] saw the evaluator take the end of stream: waits until
    /// `deadline_ns` (`CLOCK_MONOTONIC`) for its final snapshot (it has every stream's end and
    /// wrote its report). `Ok(true)` when it came.
    pub fn wait_final(&mut self, deadline_ns: i64) -> Result<bool, ProducerError> {
        let Some(metrics) = self.confirm.take() else { return Ok(false) };
        let wanted = metrics_flags::FINAL | self.ended_flag();
        loop {
            while let Ok(Some(snapshot)) = metrics.receive() {
                if snapshot.flags & wanted == wanted {
                    return Ok(true);
                }
            }
            if monotonic_now_ns() > deadline_ns {
                return Ok(false);
            }
            self.pause(Duration::from_millis(5))?;
        }
    }

    /// The metrics flag that shows this stream's end of stream consumed.
    fn ended_flag(&self) -> u32 {
        match self.stream {
            Stream::Reference => metrics_flags::REFERENCE_ENDED,
            Stream::Estimate => metrics_flags::ESTIMATE_ENDED,
        }
    }

    /// Sleeps on the node (which sees SIGINT/SIGTERM when handling signals).
    fn pause(&self, d: Duration) -> Result<(), ProducerError> {
        self.node.wait(d).map_err(|_| ProducerError::Interrupted)
    }

    /// Sends with the next sequence number; returns how many subscribers received it.
    fn send_once(&mut self, mut sample: PoseSample) -> Result<usize, ProducerError> {
        sample.sequence = self.sequence;
        sample.publish_ns = monotonic_now_ns();
        let loan = self.publisher.loan_uninit().map_err(|e| port_error("loan", &self.service, e))?;
        let delivered = loan.write_payload(sample).send().map_err(|e| port_error("send", &self.service, e))?;
        self.sequence += 1;
        self.unnotified += 1;
        Ok(delivered)
    }

    /// Sends until every subscriber has the sample (backpressure). The publisher discards
    /// rather than blocks in iceoryx2, so a full buffer shows as a delivery count below the
    /// subscriber count, and the same sample (same sequence number) is sent again after a short
    /// back-off. This also covers a subscriber that has not attached its side of the connection
    /// yet. Every ~0.1 s of waiting, dead nodes are cleaned up: a killed evaluator's subscriber
    /// then disappears and the send fails with `EvaluatorGone` instead of waiting for ever.
    fn send_lossless(&mut self, sample: PoseSample) -> Result<(), ProducerError> {
        let sequence = self.sequence;
        let mut waits = 0u32;
        loop {
            self.sequence = sequence;
            let delivered = self.send_once(sample)?;
            let subscribers = self.subscribers();
            if delivered >= subscribers && subscribers > 0 {
                return Ok(());
            }
            if subscribers == 0 {
                if !self.opts.await_new_evaluator || !self.wait_for_evaluator(self.opts.connect_timeout_ns)? {
                    return Err(ProducerError::EvaluatorGone(self.service.clone()));
                }
                continue;
            }
            // Wake the evaluator so that it attaches and drains, then back off briefly.
            self.notify();
            waits += 1;
            if waits % 2048 == 0 {
                self.pause(Duration::ZERO)?;
                let _ = self.node.try_cleanup_dead_nodes();
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}

impl Drop for Producer {
    /// Ends the stream (as interrupted when the thread is panicking).
    fn drop(&mut self) {
        if !self.ended {
            self.opts.linger_ns = self.opts.linger_ns.min(1_000_000_000);
            let _ = self.end_stream(std::thread::panicking());
        }
    }
}
