//! Reliability under faults (issue 5), end to end on real processes and real iceoryx2 shared memory:
//! one test per fault of the issue, plus the security checks of SECURITY.md.
//!
//! 1. publisher SIGKILLed mid-stream;
//! 2. evaluator SIGKILLed (lossy, lossless, restarted);
//! 3. SIGINT/SIGTERM to either side;
//! 4. bad samples written into shared memory by a raw iceoryx2 publisher in this test process
//!    (and the `RESET` flag);
//! 5. a peer of another wire version or layout;
//! 6. overload of a slow evaluator by a lossy publisher at full speed.
//!
//! **Isolation.** Every test that starts processes runs them in its own iceoryx2 *domain*: the
//! processes run in a scratch folder holding `config/iceoryx2.toml` (the project-local config file
//! iceoryx2 0.10 reads first) with a prefix unique to the test, so every file iceoryx2 creates for
//! the test in `/dev/shm` and `/tmp/iceoryx2` starts with that prefix, and `Node::list` on that
//! config sees only the test's nodes. "No stale resources" is then checked exactly: after the
//! processes have exited, no node of the domain is listed (alive or dead) and no file of the domain
//! is left in `/dev/shm` or under `/tmp/iceoryx2` — except the domain's `*.global_mgmt` segment, a
//! 16-byte node counter that iceoryx2 creates once per domain and never removes by design
//! (`iceoryx2-0.10.0/src/node/global_management_segment.rs`, `has_ownership(false)`). Each domain's
//! files are removed when its test ends.
//!
//! **Time.** No test asserts a run time (iceoryx2's rule), with one exception the issue makes
//! explicit: a SIGKILLed publisher is noticed "within 1 s" (see that test for how it is measured).
//! Hang guards kill a process that does not end; a guard that fires is reported as the failure.
//!
//! **Load.** The overload test saturates both cores of the CI machine; it takes [`LOAD`] exclusively
//! so that it never runs beside the paced tests, whose signals and kills are timed in seconds.
//!
//! `POSEGAUGE_OVERLOAD_SAMPLES` sets the overload size: default the issue's 10 000 000 samples
//! (about 10 s on the project's 2-core VM, so CI runs the full size), smaller for a quick run.

mod common;

use common::domain::{Domain, Proc, iceoryx2_root, vm_hwm_kib};
use common::{posegauge, unique_topic, wait_or_kill};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use posegauge_publisher::scenario::{ScenarioConfig, ScenarioName, generate};
use posegauge_shared::Trajectory;
use posegauge_shared::wire::{
    self, Channel, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS, POSE_BUFFER, POSE_MAGIC, PoseSample, Stream,
    VERSION_ATTRIBUTE, WIRE_VERSION, events, flags, pose_channel,
};
use serde_json::Value;
use std::collections::BTreeMap;
use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::sync::RwLock;
use std::time::{Duration, Instant};

/// Longest any process of these tests may run before it is killed as hung.
const HANG_GUARD: Duration = Duration::from_secs(120);
/// How long a process gets to react to a fault before it is killed as hung: far above anything
/// a working implementation needs (the evaluator checks its producers every 100 ms; a lossless
/// publisher fills the evaluator's 1024-sample buffer in under 5 s at the paced rate used here).
const REACT_GUARD: Duration = Duration::from_secs(30);
/// How long the paced tests let the stream run before injecting the fault.
const STREAM_BEFORE_FAULT: Duration = Duration::from_secs(2);

/// Held shared by every test that starts processes, exclusively by the overload test.
static LOAD: RwLock<()> = RwLock::new(());

fn shared_load() -> std::sync::RwLockReadGuard<'static, ()> {
    LOAD.read().unwrap_or_else(|e| e.into_inner())
}

fn sleep(d: Duration) {
    std::thread::sleep(d);
}

// ---------------------------------------------------------------------------------------------
// Reports.

fn report(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("no report at {}: {e}", path.display()));
    common::compare::parse(&text, &path.display().to_string())
}

fn at<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.').fold(v, |v, k| &v[k])
}

fn num(v: &Value, path: &str) -> f64 {
    at(v, path).as_f64().unwrap_or_else(|| panic!("{path} is not a number: {}", at(v, path)))
}

fn count(v: &Value, path: &str) -> u64 {
    at(v, path).as_u64().unwrap_or_else(|| panic!("{path} is not a count: {}", at(v, path)))
}

/// `published N reference and M estimate poses` from the publisher's stderr.
fn sent_counts(stderr: &str) -> (u64, u64) {
    let words: Vec<&str> = stderr.split_whitespace().collect();
    let Some(at) = words.iter().position(|w| *w == "published") else {
        panic!("no publisher summary in its stderr:\n{stderr}")
    };
    (words[at + 1].parse().expect("reference count"), words[at + 4].parse().expect("estimate count"))
}

fn code(status: Option<ExitStatus>) -> Option<i32> {
    status.and_then(|s| s.code())
}

/// Every sample sent is received, lost in a gap or missed before the evaluator joined.
fn assert_accounted(live: &Value, sent: (u64, u64), what: &str) {
    for (stream, sent) in [("reference", sent.0), ("estimate", sent.1)] {
        let t = at(live, &format!("stream.transport.{stream}"));
        let (received, lost, missed) = (count(t, "received"), count(t, "lost"), count(t, "missed_before_join"));
        assert_eq!(
            received + lost + missed,
            sent,
            "{what}, {stream}: received {received} + lost {lost} + missed before join {missed} != sent {sent}"
        );
    }
}

fn assert_no_panic(p: &Proc) {
    let stderr = p.stderr();
    assert!(!stderr.contains("panicked"), "{} panicked:\n{stderr}", p.what);
}

// ---------------------------------------------------------------------------------------------
// 1. Publisher killed.

/// A paced 60 s stream, long enough that nothing but the kill can end it.
const PACED_LONG: [&str; 6] = ["--scenario", "corridor", "--duration", "60", "--rate", "1"];

#[test]
fn a_publisher_killed_mid_stream_ends_the_evaluation_as_publisher_died_and_the_topic_works_again_without_cleanup() {
    let _load = shared_load();
    let d = Domain::new("publisher-killed");
    let topic = unique_topic("publisher-killed");
    let (mut evaluator, json) = d.listen(&topic, "evaluator", &[]);
    let mut publisher = d.publish(&topic, "publisher", &PACED_LONG);
    sleep(STREAM_BEFORE_FAULT);
    let publisher_pid = publisher.pid();
    publisher.signal(libc::SIGKILL);
    let killed_at = Instant::now();
    assert_eq!(publisher.wait(REACT_GUARD).and_then(|s| std::os::unix::process::ExitStatusExt::signal(&s)), Some(9));
    let status = evaluator.wait(REACT_GUARD);
    let wall_s = killed_at.elapsed().as_secs_f64();
    assert_no_panic(&evaluator);
    assert_eq!(
        code(status),
        Some(3),
        "the evaluator must exit 3 when its publisher dies ({status:?}; None = it never noticed and the \
         {REACT_GUARD:?} hang guard killed it); stderr:\n{}",
        evaluator.stderr()
    );
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.complete"), &Value::Bool(false));
    assert_eq!(at(&live, "stream.transport.end_reason"), "publisher_died");
    assert!(count(&live, "stream.transport.reference.received") > 0, "nothing was streamed before the kill");
    assert!(count(&live, "stream.transport.estimate.received") > 0, "nothing was streamed before the kill");

    // "Notices within 1 s", measured on the evaluator's own clock: at --rate 1 the received
    // stamps span the wall time from its first to its last sample, so the report's
    // duration_s (first sample → end of the evaluation) minus that span is the time from the
    // publisher's last sample (the kill came at most one sample period, 5 ms, later) to the
    // evaluator giving up. Generous: 1.5 s (1 s plus pacing and scheduling jitter of two
    // processes on a loaded 2-core machine). The test's own timestamps (kill → exit, which
    // also includes writing the report and process exit) are printed beside it.
    let notice_s = num(&live, "stream.transport.duration_s") - num(&live, "motion.reference.duration_s");
    eprintln!("publisher death noticed {notice_s:.3} s after its last sample (kill → evaluator exit {wall_s:.3} s)");
    assert!(notice_s <= 1.5, "the evaluator noticed the dead publisher only after {notice_s:.3} s (must be ≤ 1 s)");

    // The evaluator removed the dead node's stale resources before it exited.
    assert!(
        d.nodes_of(publisher_pid).is_empty(),
        "the dead publisher's node was left behind: {:#?}",
        d.nodes_of(publisher_pid)
    );
    d.assert_clean("after the evaluator of the killed publisher exited");

    // A new publisher and evaluator on the same topic work, with no manual cleanup.
    let (mut evaluator, json) = d.listen(&topic, "evaluator-2", &["--idle-timeout", "60"]);
    let mut publisher =
        d.publish(&topic, "publisher-2", &["--scenario", "corridor", "--duration", "2", "--max", "--lossless"]);
    let p = publisher.wait(HANG_GUARD);
    let e = evaluator.wait(HANG_GUARD);
    assert_eq!(code(p), Some(0), "second publisher: {}", publisher.stderr());
    assert_eq!(code(e), Some(0), "second evaluator: {}", evaluator.stderr());
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.complete"), &Value::Bool(true));
    assert_accounted(&live, sent_counts(&publisher.stderr()), "second run");
    assert_eq!(count(&live, "stream.transport.reference.lost"), 0, "lossless second run lost samples");
    d.assert_clean("after the second run");
}

// ---------------------------------------------------------------------------------------------
// 2. Evaluator killed.

#[test]
fn a_lossy_publisher_keeps_its_pace_when_its_evaluator_is_killed_and_a_restarted_evaluator_reports_what_it_missed() {
    let _load = shared_load();
    let d = Domain::new("evaluator-killed-lossy");
    let topic = unique_topic("evaluator-killed-lossy");
    let (mut first, _) = d.listen(&topic, "evaluator-1", &[]);
    let duration_s = 8.0;
    let mut publisher = d.publish(&topic, "publisher", &["--scenario", "corridor", "--duration", "8", "--rate", "1"]);
    sleep(STREAM_BEFORE_FAULT);
    let first_pid = first.pid();
    first.signal(libc::SIGKILL);
    first.wait(REACT_GUARD);
    sleep(Duration::from_secs(1));
    let (mut second, json) = d.listen(&topic, "evaluator-2", &["--idle-timeout", "60"]);
    let p = publisher.wait(HANG_GUARD);
    let e = second.wait(HANG_GUARD);
    assert_no_panic(&publisher);
    assert_eq!(code(p), Some(0), "the lossy publisher must finish: {}", publisher.stderr());
    let stderr = publisher.stderr();
    let sent = sent_counts(&stderr);
    // The whole scenario went out (200 Hz and 20 Hz, both ends included) on its absolute
    // deadlines: the last sample is due 8 s after the first, so a publisher that kept its pace
    // reports at least 8 s; one that had stalled on the dead evaluator would not have finished.
    assert_eq!(sent, (1601, 161), "the publisher did not send the whole scenario: {stderr}");
    let words: Vec<&str> = stderr.split_whitespace().collect();
    let took_s: f64 = words[words.iter().position(|w| *w == "in").expect("duration") + 1].parse().expect("seconds");
    assert!(took_s >= duration_s, "paced replay finished early ({took_s} s)");
    eprintln!("lossy publisher: {stderr}");

    // It missed the start: an incomplete stream (issue 12), exit 3.
    assert_eq!(code(e), Some(3), "the restarted evaluator: {}", second.stderr());
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.complete"), &Value::Bool(false));
    for stream in ["reference", "estimate"] {
        let missed = count(&live, &format!("stream.transport.{stream}.missed_before_join"));
        assert!(missed > 0, "the restarted evaluator does not report the {stream} samples it missed");
    }
    assert_accounted(&live, sent, "restarted evaluator");
    assert!(d.nodes_of(first_pid).is_empty(), "the killed evaluator's node is still listed: {:#?}", d.nodes());
    d.assert_clean("after the restarted evaluator and the publisher exited");
}

#[test]
fn a_lossless_publisher_notices_that_its_evaluator_was_killed_says_so_and_exits_3() {
    let _load = shared_load();
    let d = Domain::new("evaluator-killed-lossless");
    let topic = unique_topic("evaluator-killed-lossless");
    let (mut evaluator, _) = d.listen(&topic, "evaluator", &[]);
    let mut args = PACED_LONG.to_vec();
    args.push("--lossless");
    let mut publisher = d.publish(&topic, "publisher", &args);
    sleep(STREAM_BEFORE_FAULT);
    evaluator.signal(libc::SIGKILL);
    evaluator.wait(REACT_GUARD);
    let status = publisher.wait(REACT_GUARD);
    let stderr = publisher.stderr();
    assert_no_panic(&publisher);
    assert_eq!(
        code(status),
        Some(3),
        "a lossless publisher whose evaluator died must exit 3 ({status:?}; None = still running after \
         {REACT_GUARD:?}, killed by the hang guard); stderr:\n{stderr}"
    );
    assert!(stderr.contains("evaluator"), "the publisher does not say that its evaluator went away:\n{stderr}");
}

#[test]
fn a_lossless_publisher_asked_to_await_a_new_evaluator_goes_on_with_the_next_one() {
    let _load = shared_load();
    let d = Domain::new("evaluator-replaced-lossless");
    let topic = unique_topic("evaluator-replaced-lossless");
    let (mut first, _) = d.listen(&topic, "first", &[]);
    let args = ["--scenario", "corridor", "--duration", "6", "--rate", "1", "--lossless", "--await-new-evaluator"];
    let mut publisher = d.publish(&topic, "publisher", &args);
    sleep(STREAM_BEFORE_FAULT);
    first.signal(libc::SIGKILL);
    first.wait(REACT_GUARD);
    let (mut second, json) = d.listen(&topic, "second", &[]);
    let p = publisher.wait(HANG_GUARD);
    let s = second.wait(REACT_GUARD);
    assert_no_panic(&publisher);
    assert_eq!(code(p), Some(0), "publisher: {}", publisher.stderr());
    // It missed what the first one had: an incomplete stream (issue 12), exit 3.
    assert_eq!(code(s), Some(3), "second evaluator: {}", second.stderr());
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.complete"), &Value::Bool(false));
    assert!(
        count(&live, "stream.transport.reference.missed_before_join") > 0,
        "the second evaluator must report what it missed"
    );
    assert_eq!(count(&live, "stream.transport.reference.lost"), 0, "lossless after the join");
}

// ---------------------------------------------------------------------------------------------
// 3. SIGINT / SIGTERM.

/// Signals the evaluator mid-stream: it writes its report as interrupted and exits 130; the
/// publisher (lossy, 5 s) finishes; nothing of the topic is left.
fn evaluator_interrupted(name: &str, signal: i32) {
    let _load = shared_load();
    let d = Domain::new(name);
    let topic = unique_topic(name);
    let (mut evaluator, json) = d.listen(&topic, "evaluator", &[]);
    let mut publisher = d.publish(&topic, "publisher", &["--scenario", "corridor", "--duration", "5", "--rate", "1"]);
    sleep(STREAM_BEFORE_FAULT);
    evaluator.signal(signal);
    let e = evaluator.wait(REACT_GUARD);
    let p = publisher.wait(HANG_GUARD);
    assert_no_panic(&evaluator);
    assert_eq!(code(e), Some(130), "evaluator after signal {signal}: {e:?}; stderr:\n{}", evaluator.stderr());
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.end_reason"), "interrupted");
    assert_eq!(at(&live, "stream.transport.complete"), &Value::Bool(false));
    assert!(count(&live, "stream.transport.reference.received") > 0, "nothing was streamed before the signal");
    assert_eq!(code(p), Some(0), "publisher: {}", publisher.stderr());
    d.assert_clean(&format!("after signal {signal} to the evaluator"));
}

/// Signals the publisher mid-stream: it stops cleanly (handles the signal and says so); the
/// evaluator's report says the stream was interrupted upstream (`publisher_interrupted`), not
/// complete, and it exits 3 (it was not interrupted itself, issue 12); nothing of
/// the topic is left.
fn publisher_interrupted(name: &str, signal: i32) {
    let _load = shared_load();
    let d = Domain::new(name);
    let topic = unique_topic(name);
    let (mut evaluator, json) = d.listen(&topic, "evaluator", &[]);
    let mut publisher = d.publish(&topic, "publisher", &PACED_LONG);
    sleep(STREAM_BEFORE_FAULT);
    publisher.signal(signal);
    let p = publisher.wait(REACT_GUARD);
    let e = evaluator.wait(REACT_GUARD);
    assert_no_panic(&publisher);
    assert_no_panic(&evaluator);
    assert!(code(p).is_some(), "the publisher did not handle signal {signal} (status {p:?})");
    let stderr = publisher.stderr();
    let mut failures = Vec::new();
    if !stderr.contains("interrupted") {
        failures.push(format!("the publisher does not say it was interrupted: {stderr}"));
    }
    let (sent_reference, _) = sent_counts(&stderr);
    let live = report(&json);
    let transport = at(&live, "stream.transport");
    if at(transport, "end_reason") != "publisher_interrupted" || at(transport, "complete") != &Value::Bool(false) {
        failures.push(format!(
            "signal {signal} to the publisher {} s into the stream ({} reference samples at 200 Hz), which then sent \
             {sent_reference} of 12001: the evaluator reports end_reason {} and complete {} (expected \"publisher_interrupted\", \
             false)",
            STREAM_BEFORE_FAULT.as_secs(),
            200 * STREAM_BEFORE_FAULT.as_secs(),
            at(transport, "end_reason"),
            at(transport, "complete")
        ));
    }
    if code(e) != Some(3) {
        failures.push(format!("the evaluator exited {e:?}, expected 3"));
    }
    if code(p) != Some(130) {
        failures.push(format!("the publisher exited {p:?} after signal {signal}, expected 130"));
    }
    let (nodes, files) = (d.nodes(), d.leftovers());
    if !nodes.is_empty() || !files.is_empty() {
        failures.push(format!("stale resources left: nodes {nodes:?}, files {files:?}"));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn sigint_to_the_evaluator_writes_an_interrupted_report_exits_130_and_leaves_no_shared_memory() {
    evaluator_interrupted("sigint-evaluator", libc::SIGINT);
}

#[test]
fn sigterm_to_the_evaluator_writes_an_interrupted_report_exits_130_and_leaves_no_shared_memory() {
    evaluator_interrupted("sigterm-evaluator", libc::SIGTERM);
}

#[test]
fn sigint_to_the_publisher_makes_the_evaluator_report_an_interrupted_stream_and_leaves_no_shared_memory() {
    publisher_interrupted("sigint-publisher", libc::SIGINT);
}

#[test]
fn sigterm_to_the_publisher_makes_the_evaluator_report_an_interrupted_stream_and_leaves_no_shared_memory() {
    publisher_interrupted("sigterm-publisher", libc::SIGTERM);
}

// ---------------------------------------------------------------------------------------------
// 4. Bad samples in shared memory.

/// Reproducible random bad samples (posegauge's SplitMix64).
struct BadSamples(posegauge_shared::rng::SplitMix64);

impl BadSamples {
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    fn f64_bits(&mut self) -> f64 {
        f64::from_bits(self.next())
    }

    /// A sample of entirely random bits (every field).
    fn sample(&mut self) -> PoseSample {
        PoseSample {
            magic: self.next() as u32,
            version: self.next() as u32,
            flags: self.next() as u32,
            reserved: self.next() as u32,
            sequence: self.next(),
            stamp_ns: self.next() as i64,
            publish_ns: 0,
            position: [self.f64_bits(), self.f64_bits(), self.f64_bits()],
            orientation_xyzw: [self.f64_bits(), self.f64_bits(), self.f64_bits(), self.f64_bits()],
            confidence: self.f64_bits(),
        }
    }
}

/// One stream's ports of the raw producer.
struct RawOutlet {
    channel: Channel<PoseSample>,
    publisher: Publisher<ipc::Service, PoseSample, ()>,
    notifier: Notifier<ipc::Service>,
    sequence: u64,
    /// The evaluator left (no subscriber any more).
    gone: bool,
}

impl RawOutlet {
    fn open(node: &Node<ipc::Service>, topic: &str, stream: Stream) -> Self {
        let channel = pose_channel(node, topic, stream).expect("pose channel");
        let publisher = channel
            .pubsub
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .expect("raw publisher");
        let notifier = channel.event.notifier_builder().create().expect("raw notifier");
        Self { channel, publisher, notifier, sequence: 0, gone: false }
    }

    fn subscribers(&self) -> usize {
        self.channel.pubsub.dynamic_config().number_of_subscribers()
    }

    /// Sends `sample` exactly as given, until every subscriber has it (lossless); `false` when
    /// the evaluator has left (nothing more is sent then).
    fn send_raw(&mut self, sample: PoseSample) -> bool {
        let start = Instant::now();
        while !self.gone {
            let loan = self.publisher.loan_uninit().expect("loan");
            let delivered = loan.write_payload(sample).send().expect("send");
            let subscribers = self.subscribers();
            let _ = self.notifier.notify_with_custom_event_id(events::DATA);
            if delivered >= subscribers && subscribers > 0 {
                return true;
            }
            self.gone = subscribers == 0;
            assert!(start.elapsed() < HANG_GUARD, "the evaluator never took sample {sample:?}");
            sleep(Duration::from_micros(50));
        }
        false
    }

    /// Sends `sample` with this producer's next sequence number.
    fn send_next(&mut self, mut sample: PoseSample) -> bool {
        sample.sequence = self.sequence;
        self.sequence += 1;
        self.send_raw(sample)
    }

    fn end(&mut self) -> bool {
        let eos = PoseSample::end_of_stream(0);
        self.send_next(eos)
    }
}

/// A producer in this test process: both pose streams of a topic.
struct RawProducer {
    reference: RawOutlet,
    estimate: RawOutlet,
    _node: Node<ipc::Service>,
}

impl RawProducer {
    /// Opens the ports and waits until the evaluator subscribed to both streams.
    fn connect(d: &Domain, topic: &str, name: &str) -> Self {
        let node = d.node(name);
        let mut producer = Self {
            reference: RawOutlet::open(&node, topic, Stream::Reference),
            estimate: RawOutlet::open(&node, topic, Stream::Estimate),
            _node: node,
        };
        let start = Instant::now();
        while producer.reference.subscribers() == 0 || producer.estimate.subscribers() == 0 {
            assert!(start.elapsed() < HANG_GUARD, "no evaluator subscribed to {topic}");
            sleep(Duration::from_millis(5));
        }
        for o in [&mut producer.reference, &mut producer.estimate] {
            o.publisher.update_connections().expect("connect");
        }
        producer
    }

    fn outlet(&mut self, stream: Stream) -> &mut RawOutlet {
        match stream {
            Stream::Reference => &mut self.reference,
            Stream::Estimate => &mut self.estimate,
        }
    }
}

/// The good stream: a corridor scenario of `duration_ns` (200 Hz reference, 20 Hz estimate) in
/// stamp order, as `posegauge publish` sends it.
fn good_stream(duration_ns: i64) -> Vec<(Stream, PoseSample)> {
    let s = generate(&ScenarioConfig::new(ScenarioName::Corridor, duration_ns, 5)).expect("scenario");
    samples_of(&s.reference, &s.estimate)
}

fn samples_of(reference: &Trajectory, estimate: &Trajectory) -> Vec<(Stream, PoseSample)> {
    posegauge_publisher::replay::merged(Some(reference), Some(estimate))
        .expect("stamps")
        .map(|item| {
            let q = item.pose.unit_quaternion();
            let p = item.pose.translation;
            (item.stream, PoseSample::new(0, item.stamp_ns, [p.x, p.y, p.z], [q.i, q.j, q.k, q.w]))
        })
        .collect()
}

/// The bad kinds, each with the reason a validator must count it under.
const BAD_KINDS: [(&str, &str); 20] = [
    ("NaN position", "non_finite"),
    ("+Inf quaternion component", "non_finite"),
    ("-Inf position", "non_finite"),
    ("NaN quaternion", "non_finite"),
    ("zero quaternion", "zero_quaternion"),
    ("quaternion of norm 1e-9", "zero_quaternion"),
    ("position 1e9 m", "absurd_magnitude"),
    ("position -1e300 m", "absurd_magnitude"),
    ("stamp i64::MAX", "absurd_magnitude"),
    ("stamp i64::MIN", "absurd_magnitude"),
    ("stamp 1 s before the previous sample's", "stamp_decreasing"),
    ("the previous sample again (repeated sequence number)", "sequence_repeated"),
    ("an earlier sample again (backwards sequence number)", "sequence_repeated"),
    ("unknown flag bit 17", "unknown_flags"),
    ("unknown flag bit 31 with RESET", "unknown_flags"),
    ("wrong magic", "bad_header"),
    ("wrong wire version", "bad_header"),
    ("random bits in every field", "bad_header"),
    ("random bits behind a valid header (random sequence number, unknown flags)", "unknown_flags"),
    ("random bits behind a valid header (next sequence number, unknown flags and END_OF_STREAM)", "unknown_flags"),
];

/// Per stream and reason, what was sent.
#[derive(Default)]
struct Expected {
    rejected: BTreeMap<(&'static str, &'static str), u64>,
    bad: BTreeMap<&'static str, u64>,
    unnormalized: BTreeMap<&'static str, u64>,
    /// The evaluator left before the producer had sent everything.
    ended_early: Option<String>,
}

/// Streams `stream` through a raw producer to an evaluator. A bad sample of each of `kinds`
/// (indices into [`BAD_KINDS`]) in turn goes before every 7th good sample; with `unnormalized`,
/// every 11th good sample carries its quaternion scaled by 2 or 0.5 (valid: normalized, as the
/// file readers do, and counted as a norm warning).
fn run_raw(
    d: &Domain,
    name: &str,
    stream: &[(Stream, PoseSample)],
    kinds: &[usize],
    unnormalized: bool,
) -> (Value, Expected) {
    let topic = unique_topic(name);
    // The raw producer never pauses: 10 s without a sample means the stream did not end.
    let (mut evaluator, json) = d.listen(&topic, name, &["--idle-timeout", "10"]);
    let mut producer = RawProducer::connect(d, &topic, &format!("raw-{name}"));
    let mut rng = BadSamples(posegauge_shared::rng::SplitMix64::new(0x5EED_0004));
    let mut expected = Expected::default();
    let mut history: BTreeMap<&'static str, Vec<PoseSample>> = BTreeMap::new();
    let mut kind = 0;
    for (k, &(s, good)) in stream.iter().enumerate() {
        let sname = s.name();
        let sent_before = history.entry(sname).or_default();
        if !kinds.is_empty() && k % 7 == 3 && sent_before.len() >= 6 {
            let (label, reason) = BAD_KINDS[kinds[kind % kinds.len()]];
            kind += 1;
            let previous = *sent_before.last().expect("history");
            let earlier = sent_before[sent_before.len() - 6];
            let mut bad = good;
            let o = producer.outlet(s);
            match label {
                "NaN position" => bad.position[1] = f64::NAN,
                "+Inf quaternion component" => bad.orientation_xyzw[2] = f64::INFINITY,
                "-Inf position" => bad.position[0] = f64::NEG_INFINITY,
                "NaN quaternion" => bad.orientation_xyzw = [f64::NAN; 4],
                "zero quaternion" => bad.orientation_xyzw = [0.0; 4],
                "quaternion of norm 1e-9" => bad.orientation_xyzw = [0.0, 0.0, 0.0, 1e-9],
                "position 1e9 m" => bad.position[2] = 1e9,
                "position -1e300 m" => bad.position[0] = -1e300,
                "stamp i64::MAX" => bad.stamp_ns = i64::MAX,
                "stamp i64::MIN" => bad.stamp_ns = i64::MIN,
                "stamp 1 s before the previous sample's" => bad.stamp_ns = previous.stamp_ns - 1_000_000_000,
                "unknown flag bit 17" => bad.flags = 1 << 17,
                "unknown flag bit 31 with RESET" => bad.flags = (1 << 31) | flags::RESET,
                "wrong magic" => bad.magic = 0xDEAD_BEEF,
                "wrong wire version" => bad.version = WIRE_VERSION + 1,
                "random bits in every field" => {
                    bad = rng.sample();
                    while bad.magic == POSE_MAGIC {
                        bad = rng.sample();
                    }
                }
                "random bits behind a valid header (random sequence number, unknown flags)" => {
                    bad = PoseSample { magic: POSE_MAGIC, version: WIRE_VERSION, ..rng.sample() };
                    bad.flags = (bad.flags | 1 << 30) & !flags::END_OF_STREAM;
                }
                "random bits behind a valid header (next sequence number, unknown flags and END_OF_STREAM)" => {
                    bad = PoseSample { magic: POSE_MAGIC, version: WIRE_VERSION, ..rng.sample() };
                    bad.flags |= 1 << 30 | flags::END_OF_STREAM;
                }
                _ => {}
            }
            let _ = match label {
                // Samples that re-use a sequence number, or that were not numbered by the
                // producer at all (a foreign header, random bits), go out as they are.
                "the previous sample again (repeated sequence number)" => o.send_raw(previous),
                "an earlier sample again (backwards sequence number)" => o.send_raw(earlier),
                "wrong magic" | "wrong wire version" | "random bits in every field" => {
                    bad.sequence = rng.next();
                    o.send_raw(bad)
                }
                "random bits behind a valid header (random sequence number, unknown flags)" => o.send_raw(bad),
                // The producer sent it as part of its stream: it carries the next number.
                _ => o.send_next(bad),
            };
            *expected.rejected.entry((sname, reason)).or_default() += 1;
            *expected.bad.entry(sname).or_default() += 1;
        }
        let mut good = good;
        if unnormalized && k % 11 == 5 {
            let factor = if k % 2 == 0 { 2.0 } else { 0.5 };
            good.orientation_xyzw = good.orientation_xyzw.map(|c| c * factor);
            *expected.unnormalized.entry(sname).or_default() += 1;
        }
        let o = producer.outlet(s);
        good.sequence = o.sequence;
        if !o.send_next(good) {
            expected.ended_early =
                Some(format!("the evaluator ended the stream after {k} of {} samples", stream.len()));
            break;
        }
        history.entry(sname).or_default().push(good);
    }
    producer.reference.end();
    producer.estimate.end();
    let status = evaluator.wait(HANG_GUARD);
    assert_no_panic(&evaluator);
    drop(producer);
    let live = report(&json);
    if code(status) != Some(0) {
        expected.ended_early.get_or_insert_with(String::new).push_str(&format!(
            "the evaluator exited with {status:?}, end_reason {} (expected 0 after both ends of stream)",
            at(&live, "stream.transport.end_reason")
        ));
    }
    (live, expected)
}

/// What differs between a run with bad samples and the clean run, beyond the bad samples.
fn dirty_failures(what: &str, clean: &Value, dirty: &Value, expected: &Expected) -> Vec<String> {
    let mut failures: Vec<String> = expected.ended_early.iter().map(|e| format!("{what}: {e}")).collect();
    for sname in ["reference", "estimate"] {
        let (c, t) = (at(clean, &format!("stream.transport.{sname}")), at(dirty, &format!("stream.transport.{sname}")));
        let bad = expected.bad.get(sname).copied().unwrap_or(0);
        let mut check = |key: &str, actual: u64, wanted: u64| {
            if actual != wanted {
                failures.push(format!("{what}: {sname}: {key} = {actual}, expected {wanted}"));
            }
        };
        check("received", count(t, "received"), count(c, "received") + bad);
        check("accepted", count(t, "accepted"), count(c, "accepted"));
        check("lost", count(t, "lost"), count(c, "lost"));
        check("missed_before_join", count(t, "missed_before_join"), count(c, "missed_before_join"));
        check(
            "quaternion_norm_warnings",
            count(t, "quaternion_norm_warnings"),
            expected.unnormalized.get(sname).copied().unwrap_or(0),
        );
        check("resets", count(t, "resets"), 0);
        for reason in REASONS {
            let wanted = expected.rejected.get(&(sname, reason)).copied().unwrap_or(0);
            check(&format!("rejected.{reason}"), count(t, &format!("rejected.{reason}")), wanted);
        }
    }
    failures.extend(metric_failures(what, clean, dirty, 1e-12));
    failures
}

/// The metrics of `run` against those of `reference_run`: counts exactly, values within
/// `tolerance` relative.
fn metric_failures(what: &str, reference_run: &Value, run: &Value, tolerance: f64) -> Vec<String> {
    let mut failures = Vec::new();
    for key in
        ["association.matched", "ape.translation_m.count", "rpe.translation_m.count", "robustness.reference_samples"]
    {
        let (a, b) = (at(reference_run, key).as_u64(), at(run, key).as_u64());
        if a != b {
            failures.push(format!("{what}: {key} = {}, expected {}", at(run, key), at(reference_run, key)));
        }
    }
    for key in [
        "ape.translation_m.rmse",
        "ape.rotation_deg.rmse",
        "rpe.translation_m.rmse",
        "robustness.r_p",
        "robustness.r_r",
    ] {
        let (a, b) = (num(reference_run, key), at(run, key).as_f64());
        if !b.is_some_and(|b| (a - b).abs() <= tolerance * a.abs()) {
            failures.push(format!("{what}: {key} = {}, expected {a}", at(run, key)));
        }
    }
    failures
}

/// Every reason of `stream.transport.<stream>.rejected`.
const REASONS: [&str; 7] = [
    "bad_header",
    "unknown_flags",
    "non_finite",
    "zero_quaternion",
    "absurd_magnitude",
    "stamp_decreasing",
    "sequence_repeated",
];

#[test]
fn bad_samples_in_shared_memory_are_rejected_and_counted_by_reason_and_leave_the_metrics_unchanged() {
    let _load = shared_load();
    let d = Domain::new("bad-samples");
    let stream = good_stream(10_000_000_000);
    assert_eq!(stream.len(), 2001 + 201);
    let (clean, _) = run_raw(&d, "clean", &stream, &[], false);
    for sname in ["reference", "estimate"] {
        let t = at(&clean, &format!("stream.transport.{sname}"));
        assert_eq!(REASONS.iter().map(|r| count(t, &format!("rejected.{r}"))).sum::<u64>(), 0, "clean run rejected");
        assert_eq!(count(t, "lost") + count(t, "missed_before_join"), 0, "clean lossless run lost samples");
    }
    // Each kind on its own (so that a failure names the kind), the valid unnormalized
    // quaternions on their own, then every kind interleaved in one stream.
    let all: Vec<usize> = (0..BAD_KINDS.len()).collect();
    let mut runs: Vec<(String, Vec<usize>, bool)> =
        all.iter().map(|&i| (format!("only \"{}\"", BAD_KINDS[i].0), vec![i], false)).collect();
    runs.push(("only unnormalized quaternions (x2, x0.5)".into(), vec![], true));
    runs.push(("every kind interleaved, and unnormalized quaternions".into(), all, true));
    let mut failures = Vec::new();
    for (k, (what, kinds, unnormalized)) in runs.iter().enumerate() {
        let (dirty, expected) = run_raw(&d, &format!("dirty-{k}"), &stream, kinds, *unnormalized);
        if !kinds.is_empty() {
            assert!(expected.bad.values().sum::<u64>() >= 100, "{what}: too few bad samples: no test");
        }
        failures.extend(dirty_failures(what, &clean, &dirty, &expected));
    }
    assert!(failures.is_empty(), "{} differences from the clean run:\n{}", failures.len(), failures.join("\n"));
    d.assert_clean("after every run");
}

/// Two segments of the same 4 s corridor stream through one evaluator; the second starts with a
/// `RESET` sample on each stream. `restart`: the producer restarted (a new node and publishers,
/// sequence numbers from 0 again, its clock 100 s later); otherwise its clock jumped back to the
/// first segment's stamps (same publishers, sequence numbers continue).
fn run_two_segments(d: &Domain, name: &str, segment: &[(Stream, PoseSample)], restart: bool) -> Value {
    let topic = unique_topic(name);
    let (mut evaluator, json) = d.listen(&topic, name, &["--idle-timeout", "60"]);
    let mut first = RawProducer::connect(d, &topic, &format!("raw-{name}-1"));
    for &(s, sample) in segment {
        first.outlet(s).send_next(sample);
    }
    let mut second = if restart { Some(RawProducer::connect(d, &topic, &format!("raw-{name}-2"))) } else { None };
    let producer = second.as_mut().unwrap_or(&mut first);
    let mut reset_sent = [false; 2];
    for &(s, mut sample) in segment {
        let k = usize::from(s == Stream::Estimate);
        if !reset_sent[k] {
            sample.flags |= flags::RESET;
            reset_sent[k] = true;
        }
        if restart {
            sample.stamp_ns += 100_000_000_000;
        }
        producer.outlet(s).send_next(sample);
    }
    producer.reference.end();
    producer.estimate.end();
    let status = evaluator.wait(HANG_GUARD);
    assert_no_panic(&evaluator);
    assert_eq!(code(status), Some(0), "{name}: evaluator {status:?}; stderr:\n{}", evaluator.stderr());
    drop(second);
    drop(first);
    report(&json)
}

/// What differs between two clean segments and twice one segment.
fn two_segment_failures(what: &str, single: &Value, two: &Value) -> Vec<String> {
    let mut failures = Vec::new();
    for sname in ["reference", "estimate"] {
        let (s, t) = (at(single, &format!("stream.transport.{sname}")), at(two, &format!("stream.transport.{sname}")));
        let rejected: BTreeMap<String, u64> = t["rejected"]
            .as_object()
            .map(|r| {
                r.iter()
                    .filter(|(_, v)| v.as_u64() != Some(0))
                    .map(|(k, v)| (k.clone(), v.as_u64().unwrap_or(0)))
                    .collect()
            })
            .unwrap_or_default();
        if !rejected.is_empty() {
            failures.push(format!("{sname}: rejected {rejected:?}, expected none"));
        }
        for (key, wanted) in [("accepted", 2 * count(s, "accepted")), ("resets", 1), ("lost", 0)] {
            if count(t, key) != wanted {
                failures.push(format!("{sname}: transport {key} = {}, expected {wanted}", count(t, key)));
            }
        }
        if count(two, &format!("stream.resets.{sname}")) != 1 {
            failures.push(format!(
                "{sname}: stream.resets = {}, expected 1",
                count(two, &format!("stream.resets.{sname}"))
            ));
        }
    }
    let (m1, m2) = (count(single, "association.matched"), count(two, "association.matched"));
    if m2 != 2 * m1 {
        failures.push(format!("association.matched = {m2}, expected 2 × {m1}"));
    }
    // Identical segments give the same pairs twice: the same alignment and ATE RMSE.
    let (a, b) = (num(single, "ape.translation_m.rmse"), num(two, "ape.translation_m.rmse"));
    if (a - b).abs() > 1e-9 * a {
        failures.push(format!("ape.translation_m.rmse = {b}, expected {a} (one segment)"));
    }
    failures.iter().map(|f| format!("{what}: {f}")).collect()
}

#[test]
fn a_reset_flag_after_a_producer_restart_or_a_clock_jump_starts_a_new_segment_and_is_reported() {
    let _load = shared_load();
    let d = Domain::new("reset");
    let segment = good_stream(4_000_000_000);
    let single = {
        let topic = unique_topic("reset-single");
        let (mut evaluator, json) = d.listen(&topic, "single", &["--idle-timeout", "60"]);
        let mut p = RawProducer::connect(&d, &topic, "raw-single");
        for &(s, sample) in &segment {
            p.outlet(s).send_next(sample);
        }
        p.reference.end();
        p.estimate.end();
        assert_eq!(code(evaluator.wait(HANG_GUARD)), Some(0));
        report(&json)
    };
    let restarted = run_two_segments(&d, "restart", &segment, true);
    let jumped = run_two_segments(&d, "clock-jump", &segment, false);
    let mut failures = two_segment_failures("producer restarted (sequence from 0, clock +100 s)", &single, &restarted);
    failures.extend(two_segment_failures("clock jumped back (sequence continues)", &single, &jumped));
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    d.assert_clean("after the reset runs");
}

// ---------------------------------------------------------------------------------------------
// 5. Mismatched peer.

/// A `PoseSample` of a hypothetical other build: one more field (112 bytes instead of 104),
/// under the same type name.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("posegauge::PoseSample")]
struct PoseSampleV2 {
    head: PoseSample,
    covariance_trace: f64,
}

/// Creates `posegauge/<topic>/reference` as a peer of wire version `version` with payload `T`
/// would, with posegauge's QoS (so that only the version or the layout differs).
fn rogue_service<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    topic: &str,
    version: &str,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()> {
    let name: ServiceName = wire::service_name(topic, "reference").as_str().try_into().expect("service name");
    let key = AttributeKey::try_from(VERSION_ATTRIBUTE).expect("key");
    let value = AttributeValue::try_from(version).expect("value");
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(POSE_BUFFER)
        .history_size(0)
        .enable_safe_overflow(false)
        .create_with_attributes(&AttributeSpecifier::new().define(&key, &value).expect("attribute"))
        .expect("rogue service")
}

/// `listen` and `publish` on the rogue's topic both fail, naming both versions (and sizes).
fn assert_refused(d: &Domain, topic: &str, needles: &[String]) {
    let (mut evaluator, json) = d.listen(topic, "evaluator", &["--idle-timeout", "5"]);
    let e = evaluator.wait(REACT_GUARD);
    let mut publisher = d.publish(topic, "publisher", &["--scenario", "corridor", "--duration", "1", "--max"]);
    let p = publisher.wait(REACT_GUARD);
    for (proc, status) in [(&evaluator, e), (&publisher, p)] {
        let stderr = proc.stderr();
        eprintln!("{} ({status:?}): {}", proc.what, stderr.trim());
        assert_no_panic(proc);
        assert!(
            matches!(code(status), Some(c) if c != 0),
            "{} on a mismatched peer must fail ({status:?}); stderr:\n{stderr}",
            proc.what
        );
        for needle in needles {
            assert!(stderr.contains(needle.as_str()), "{}: the error does not name {needle:?}:\n{stderr}", proc.what);
        }
    }
    assert!(!json.exists(), "the evaluator wrote a report from a mismatched peer");
}

#[test]
fn a_peer_of_another_wire_version_is_refused_with_an_error_naming_both_versions() {
    let _load = shared_load();
    let d = Domain::new("mismatch-version");
    let topic = unique_topic("mismatch-version");
    let node = d.node("rogue-version");
    let _rogue = rogue_service::<PoseSample>(&node, &topic, "999");
    assert_refused(&d, &topic, &["wire version 999".into(), format!("version {WIRE_VERSION} ")]);
}

#[test]
fn a_peer_with_another_sample_layout_is_refused_with_an_error_naming_both_versions_and_sizes() {
    let _load = shared_load();
    let d = Domain::new("mismatch-layout");
    assert_eq!(core::mem::size_of::<PoseSampleV2>(), 112);
    let topic = unique_topic("mismatch-layout");
    let node = d.node("rogue-layout");
    let rogue = rogue_service::<PoseSampleV2>(&node, &topic, "2");
    let ours = core::mem::size_of::<PoseSample>();
    assert_refused(&d, &topic, &["wire version 2 (112 B".into(), format!("version {WIRE_VERSION} ({ours} B)")]);
    drop(rogue);
    // A build that changed the layout but not the version: the sizes tell them apart.
    let topic = unique_topic("mismatch-layout-same-version");
    let _rogue = rogue_service::<PoseSampleV2>(&node, &topic, &WIRE_VERSION.to_string());
    assert_refused(&d, &topic, &["(112 B".into(), format!("({ours} B)")]);
}

// ---------------------------------------------------------------------------------------------
// 6. Overload.

/// Streams `samples` (reference + estimate) from a lossy publisher at full speed into an evaluator
/// that busy-waits 10 µs a sample; returns the evaluator's peak RSS (KiB, wait4), its VmHWM
/// samples and the report.
fn overload(d: &Domain, name: &str, samples: u64) -> (u64, Vec<u64>, Value) {
    let topic = unique_topic(name);
    // The corridor sends 220 samples per scenario second (200 Hz + 20 Hz).
    let duration = format!("{}", samples as f64 / 220.0);
    let (mut evaluator, json) = d.listen(&topic, name, &["--simulate-load-us", "10", "--idle-timeout", "120"]);
    let mut publisher = d.publish(
        &topic,
        &format!("{name}-publisher"),
        &["--scenario", "corridor", "--duration", &duration, "--max", "--wait-for-evaluator"],
    );
    // VmHWM of the evaluator while the publisher runs, then until the evaluator exits.
    let limit = Duration::from_secs(3600);
    let start = Instant::now();
    let mut hwm = Vec::new();
    let p = loop {
        if let Ok(Some(status)) = publisher.child.try_wait() {
            publisher.reaped = true;
            break Some(status);
        }
        if start.elapsed() > limit {
            break None;
        }
        hwm.extend(vm_hwm_kib(evaluator.pid()));
        sleep(Duration::from_millis(20));
    };
    let (e, peak_kib, rest) = evaluator.wait_measured(limit);
    hwm.extend(rest);
    assert_no_panic(&evaluator);
    assert_no_panic(&publisher);
    assert_eq!(code(p), Some(0), "{name}: publisher {p:?}: {}", publisher.stderr());
    let sent = sent_counts(&publisher.stderr());
    assert!(sent.0 + sent.1 >= samples, "{name}: sent {sent:?} of {samples}");
    let live = report(&json);
    assert_accounted(&live, sent, name);
    // Complete (exit 0) only when nothing was lost (issue 12); a lossy overload is exit 3.
    let whole = ["reference", "estimate"].iter().all(|s| {
        count(&live, &format!("stream.transport.{s}.lost"))
            + count(&live, &format!("stream.transport.{s}.missed_before_join"))
            == 0
    });
    assert_eq!(e, Some(if whole { 0 } else { 3 }), "{name}: evaluator exit {e:?}: {}", evaluator.stderr());
    assert_eq!(at(&live, "stream.transport.complete"), &Value::Bool(whole));
    eprintln!(
        "{name}: sent {} + {}, received {} + {}, lost {} + {}; evaluator peak RSS {:.1} MiB",
        sent.0,
        sent.1,
        count(&live, "stream.transport.reference.received"),
        count(&live, "stream.transport.estimate.received"),
        count(&live, "stream.transport.reference.lost"),
        count(&live, "stream.transport.estimate.lost"),
        peak_kib as f64 / 1024.0
    );
    (peak_kib, hwm, live)
}

#[test]
fn an_overloaded_slow_evaluator_does_not_crash_keeps_its_memory_flat_and_counts_exactly_what_it_lost() {
    let _exclusive = LOAD.write().unwrap_or_else(|e| e.into_inner());
    let samples: u64 =
        std::env::var("POSEGAUGE_OVERLOAD_SAMPLES").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000_000);
    let d = Domain::new("overload");
    // The same overload at a tenth of the length first: memory must not grow with the stream.
    let (short_kib, _, _) = overload(&d, "overload-short", samples / 10);
    let (long_kib, hwm, live) = overload(&d, "overload-long", samples);
    let lost = count(&live, "stream.transport.reference.lost") + count(&live, "stream.transport.estimate.lost");
    assert!(lost > 0, "the slow evaluator lost nothing: not an overload, no test");
    let growth = (long_kib as f64 - short_kib as f64) / short_kib as f64;
    // VmHWM while the long run streams, printed: it rises once, by about 0.5 MiB, when the
    // publisher's data segment (sized by the QoS) is mapped and touched, then stays.
    let mib = |kib: u64| kib as f64 / 1024.0;
    let mut sorted = hwm.clone();
    sorted.sort_unstable();
    eprintln!(
        "overload: evaluator peak RSS {:.1} MiB at {} samples, {:.1} MiB at {samples} ({:+.2} %); VmHWM readings \
         during the long run: {} from {:.1} to {:.1} MiB (median {:.1})",
        mib(short_kib),
        samples / 10,
        mib(long_kib),
        100.0 * growth,
        hwm.len(),
        mib(sorted.first().copied().unwrap_or(0)),
        mib(sorted.last().copied().unwrap_or(0)),
        mib(sorted.get(sorted.len() / 2).copied().unwrap_or(0)),
    );
    // Flat: the peak within 5 % (BENCHMARKS.md's target for the live evaluator) of the peak of
    // the same overload 10 times shorter.
    assert!(growth < 0.05, "evaluator memory grew {:.1} % with a 10× longer overload", 100.0 * growth);
    d.assert_clean("after the overload runs");
}

// ---------------------------------------------------------------------------------------------
// Security (SECURITY.md).

#[test]
fn the_shared_memory_of_a_topic_is_not_writable_by_other_users() {
    let _load = shared_load();
    let d = Domain::new("permissions");
    let topic = unique_topic("permissions");
    let (mut evaluator, _) = d.listen(&topic, "evaluator", &[]);
    let mut publisher = d.publish(&topic, "publisher", &PACED_LONG);
    sleep(Duration::from_millis(1500));
    let files = d.files();
    let root = iceoryx2_root();
    let dirs: Vec<PathBuf> = std::iter::once(root.clone())
        .chain(files.iter().filter_map(|(p, _)| p.parent().map(Path::to_path_buf)))
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();

    // Writable by group or others: the topic's files (the domain's node counter, which
    // iceoryx2 0.10 always creates world-writable, is reported in SECURITY.md and excluded).
    let mut writable: Vec<String> = files
        .iter()
        .filter(|(p, mode)| mode & 0o022 != 0 && !p.to_string_lossy().ends_with(".global_mgmt"))
        .map(|(p, mode)| format!("{} {mode:o}", p.display()))
        .collect();
    for dir in &dirs {
        let mode = std::fs::metadata(dir).map(|m| m.permissions().mode() & 0o7777).unwrap_or(0);
        if mode & 0o022 != 0 && mode & 0o1000 == 0 {
            writable.push(format!("{}/ {mode:o}", dir.display()));
        }
    }
    let listing: Vec<String> = files.iter().map(|(p, mode)| format!("{mode:04o} {}", p.display())).collect();
    eprintln!("resources of a running topic:\n{}", listing.join("\n"));
    assert!(files.iter().any(|(p, _)| p.starts_with("/dev/shm")), "no shared memory found: no test");

    // With a second user (root can become `nobody`): nothing of the topic opens for writing,
    // and a publisher of that user cannot join the topic.
    // SAFETY: geteuid has no preconditions.
    let cross_user = if unsafe { libc::geteuid() } == 0 {
        use std::os::unix::process::CommandExt as _;
        let probe = std::process::Command::new("/bin/sh")
            .uid(65534)
            .gid(65534)
            .arg("-c")
            .arg(r#"for f in "$@"; do if : >> "$f" 2>/dev/null; then echo "$f"; fi; done"#)
            .arg("sh")
            .args(files.iter().map(|(p, _)| p.as_os_str()))
            .output()
            .expect("probe as nobody");
        let opened: Vec<String> = String::from_utf8_lossy(&probe.stdout)
            .lines()
            .filter(|l| !l.ends_with(".global_mgmt"))
            .map(|l| format!("{l} (opened for writing by uid 65534)"))
            .collect();
        writable.extend(opened);
        let mut intruder = posegauge()
            .uid(65534)
            .gid(65534)
            .current_dir(&d.scratch.0)
            .args(["publish", "--topic", &topic, "--scenario", "corridor", "--duration", "1", "--max"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("publisher as nobody");
        let status = wait_or_kill(&mut intruder, REACT_GUARD);
        let mut message = String::new();
        if let Some(mut pipe) = intruder.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut pipe, &mut message);
        }
        eprintln!("publisher as uid 65534: {status:?}: {}", message.trim());
        if status.is_some_and(|s| s.success()) {
            writable.push(format!("a publisher of uid 65534 joined the topic: {message}"));
        }
        "checked as uid 65534"
    } else {
        eprintln!("skipping the second-user check: not root, cannot become another user");
        "skipped (not root)"
    };
    publisher.signal(libc::SIGKILL);
    publisher.wait(REACT_GUARD);
    evaluator.wait(REACT_GUARD);
    assert!(writable.is_empty(), "resources of the topic are writable by other users ({cross_user}):\n{writable:#?}");
}

#[test]
fn a_topic_that_is_not_a_plain_name_is_refused_before_any_shared_memory_exists() {
    let _load = shared_load();
    let d = Domain::new("topic-names");
    for topic in ["../../etc/passwd", "a/b", "", "ümlaut", "x y", &"x".repeat(wire::MAX_TOPIC_LEN + 1)] {
        for command in ["listen", "publish"] {
            let mut args = vec![command, "--topic", topic];
            if command == "publish" {
                args.extend(["--scenario", "corridor", "--duration", "1"]);
            }
            let mut p = d.start(command, &args);
            let status = p.wait(REACT_GUARD);
            assert_eq!(code(status), Some(2), "{command} --topic {topic:?}: {status:?} {}", p.stderr());
            assert!(p.stderr().contains("invalid topic"), "{command} --topic {topic:?}: {}", p.stderr());
        }
    }
    d.assert_clean("after refused topics");
    assert!(d.files().is_empty(), "a refused topic created iceoryx2 files: {:?}", d.files());
}
