//! `posegauge monitor` as a real process against a fake evaluator in this test process: the test
//! publishes `MetricsSnapshot`s and `HealthEvent`s on `posegauge/T/{metrics,health}` exactly as
//! the evaluator does (publisher, then a notification on the event service of the same name) and
//! checks what the monitor makes of them: `--exit-on`, `--json-lines`, final snapshot, two
//! monitors at once, bad samples, sequence gaps, signals, the idle timeout and bad usage. The last
//! test reads the health service from an independent Python subscriber (official iceoryx2
//! binding) to check that the service is usable outside posegauge's Rust code.
//!
//! No test asserts a run time: every wait is a hang guard that fails the test when it fires.
//! The end-to-end run (a monitor attached to a live `publish --scenario dropout` into `listen`
//! exits 4 with `--exit-on error`) is in tests/health.rs.

mod common;

use common::{Scratch, posegauge, python, unique_topic, wait_or_kill};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;
use posegauge_shared::wire::{
    Channel, HealthEvent, MetricsSnapshot, create_node, health_channel, health_levels, health_rules, metrics_channel,
    metrics_flags,
};
use serde_json::Value;
use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::process::{Child, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Longest any wait of these tests may take before it counts as a hang.
const HANG_GUARD: Duration = Duration::from_secs(60);
/// Flags of the evaluator's final snapshot.
const FINAL_FLAGS: u32 = metrics_flags::FINAL | metrics_flags::ESTIMATE_ENDED | metrics_flags::REFERENCE_ENDED;

// ---------------------------------------------------------------------------------------------
// A fake evaluator: the metrics and health publishers of one topic.

struct FakeEvaluator {
    metrics: Channel<MetricsSnapshot>,
    health: Channel<HealthEvent>,
    metrics_publisher: Publisher<ipc::Service, MetricsSnapshot, ()>,
    health_publisher: Publisher<ipc::Service, HealthEvent, ()>,
    metrics_notifier: Notifier<ipc::Service>,
    health_notifier: Notifier<ipc::Service>,
    snapshot_sequence: u64,
    health_sequence: u64,
    _node: Node<ipc::Service>,
}

impl FakeEvaluator {
    fn new(topic: &str) -> Self {
        let node = create_node("posegauge-test-fake-evaluator").expect("node");
        let metrics = metrics_channel(&node, topic).expect("metrics channel");
        let health = health_channel(&node, topic).expect("health channel");
        let metrics_publisher = metrics.pubsub.publisher_builder().create().expect("metrics publisher");
        let health_publisher = health.pubsub.publisher_builder().create().expect("health publisher");
        let metrics_notifier = metrics.event.notifier_builder().create().expect("metrics notifier");
        let health_notifier = health.event.notifier_builder().create().expect("health notifier");
        Self {
            metrics,
            health,
            metrics_publisher,
            health_publisher,
            metrics_notifier,
            health_notifier,
            snapshot_sequence: 0,
            health_sequence: 0,
            _node: node,
        }
    }

    /// Waits until `n` subscribers (monitors) are on both services.
    fn wait_for_subscribers(&self, n: usize) {
        let start = Instant::now();
        while self.metrics.pubsub.dynamic_config().number_of_subscribers() < n
            || self.health.pubsub.dynamic_config().number_of_subscribers() < n
        {
            assert!(start.elapsed() < HANG_GUARD, "{n} monitor(s) never subscribed to {}", self.health.name);
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Publishes `s` exactly as given (no sequence of its own) and notifies.
    fn send_snapshot_raw(&self, s: MetricsSnapshot) {
        let _ = self.metrics_publisher.update_connections();
        self.metrics_publisher.loan_uninit().expect("loan").write_payload(s).send().expect("send");
        self.metrics_notifier.notify().expect("notify");
    }

    /// A snapshot with the next sequence number, changed by `f`.
    fn snapshot(&mut self, f: impl FnOnce(&mut MetricsSnapshot)) {
        let mut s = MetricsSnapshot { sequence: self.snapshot_sequence, ..MetricsSnapshot::default() };
        f(&mut s);
        self.snapshot_sequence += 1;
        self.send_snapshot_raw(s);
    }

    /// The final snapshot (health OK).
    fn finish(&mut self) {
        self.snapshot(|s| s.flags = FINAL_FLAGS);
    }

    fn send_health_raw(&self, e: HealthEvent) {
        let _ = self.health_publisher.update_connections();
        self.health_publisher.loan_uninit().expect("loan").write_payload(e).send().expect("send");
        self.health_notifier.notify().expect("notify");
    }

    /// A health change with the next sequence number.
    fn health(&mut self, rule: u32, level: u32, previous_level: u32) -> HealthEvent {
        let mut e = HealthEvent::new(rule, level, previous_level, self.health_sequence);
        e.stamp_ns = 1_000_000_000 + self.health_sequence as i64 * 100_000_000;
        e.raised_ns = e.stamp_ns;
        e.value = 0.25 * (self.health_sequence + 1) as f64;
        e.threshold = 0.5;
        self.health_sequence += 1;
        self.send_health_raw(e);
        e
    }
}

// ---------------------------------------------------------------------------------------------
// The monitor process.

struct Monitor {
    child: Child,
    json: PathBuf,
    stderr: PathBuf,
}

impl Monitor {
    /// `posegauge monitor --topic T --json-lines DIR/NAME.jsonl EXTRA…` (with `--idle-timeout 60`
    /// unless EXTRA sets one).
    fn start(topics: &[&str], scratch: &Scratch, name: &str, extra: &[&str]) -> Self {
        let json = scratch.path(&format!("{name}.jsonl"));
        let stderr = scratch.path(&format!("{name}.stderr"));
        let mut cmd = posegauge();
        cmd.arg("monitor");
        for t in topics {
            cmd.args(["--topic", t]);
        }
        if !extra.contains(&"--idle-timeout") {
            cmd.args(["--idle-timeout", "60"]);
        }
        let child = cmd
            .arg("--json-lines")
            .arg(&json)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).expect("stderr file"))
            .spawn()
            .expect("start posegauge monitor");
        Self { child, json, stderr }
    }

    /// Waits for the exit (hang guard); returns the status and stderr.
    fn wait(&mut self) -> (ExitStatus, String) {
        let status = wait_or_kill(&mut self.child, HANG_GUARD);
        let stderr = std::fs::read_to_string(&self.stderr).unwrap_or_default();
        let status = status.unwrap_or_else(|| panic!("the monitor hung; stderr:\n{stderr}"));
        (status, stderr)
    }

    fn lines(&self) -> Vec<Value> {
        json_lines(&self.json)
    }

    /// Waits until a JSON line satisfies `pred` (the monitor has processed it).
    fn wait_for_line(&mut self, what: &str, pred: impl Fn(&Value) -> bool) {
        let start = Instant::now();
        while !self.lines().iter().any(&pred) {
            if let Ok(Some(status)) = self.child.try_wait() {
                let stderr = std::fs::read_to_string(&self.stderr).unwrap_or_default();
                panic!("the monitor exited ({status}) before {what}; stderr:\n{stderr}");
            }
            assert!(start.elapsed() < HANG_GUARD, "no JSON line with {what} in {}", self.json.display());
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn signal(&self, signal: libc::c_int) {
        // SAFETY: kill(2) on the pid of a child this test started and has not reaped.
        let rc = unsafe { libc::kill(self.child.id() as libc::pid_t, signal) };
        assert_eq!(rc, 0, "kill");
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Every line of a JSON lines file, each parsed (a line that is not JSON fails the test).
fn json_lines(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    // A line being written may lack its newline: only complete lines count.
    let complete = text.rfind('\n').map_or("", |i| &text[..=i]);
    complete
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not a JSON line ({e}): {l:?}")))
        .collect()
}

fn of_type<'a>(lines: &'a [Value], kind: &str) -> Vec<&'a Value> {
    lines.iter().filter(|l| l["type"] == kind).collect()
}

fn assert_every_line_has_a_level(lines: &[Value]) {
    for l in lines {
        assert!(matches!(l["level"].as_str(), Some("ok" | "warn" | "error")), "a line without a valid level: {l}");
    }
}

// ---------------------------------------------------------------------------------------------
// Tests.

#[test]
fn exit_on_error_exits_4_after_an_error_event_and_not_after_a_warning() {
    let scratch = Scratch::new("monitor-exit-on");
    let topic = unique_topic("monitor-exit-on");
    let mut fake = FakeEvaluator::new(&topic);
    let mut monitor = Monitor::start(&[&topic], &scratch, "m", &["--exit-on", "error"]);
    fake.wait_for_subscribers(1);

    fake.snapshot(|_| {});
    fake.health(health_rules::LATENCY, health_levels::WARN, health_levels::OK);
    fake.snapshot(|s| {
        s.health_level = health_levels::WARN;
        s.health_active = 1 << health_rules::LATENCY;
    });
    monitor.wait_for_line("the warning snapshot", |l| l["type"] == "snapshot" && l["level"] == "warn");
    assert!(monitor.lines().iter().any(|l| l["type"] == "health" && l["rule"] == "latency" && l["level"] == "warn"));
    assert!(matches!(monitor.child.try_wait(), Ok(None)), "the monitor exited on a WARN with --exit-on error");

    fake.health(health_rules::ESTIMATE_DROPOUT, health_levels::ERROR, health_levels::OK);
    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(4), "stderr:\n{stderr}");
    assert!(stderr.contains("estimate_dropout") && stderr.contains("error"), "stderr names the rule:\n{stderr}");
    let lines = monitor.lines();
    assert_every_line_has_a_level(&lines);
    let end = lines.last().expect("an end line");
    assert_eq!(
        (end["type"].as_str(), end["reason"].as_str(), end["status"].as_u64()),
        (Some("end"), Some("exit_on"), Some(4))
    );
    assert_eq!(end["level"], "error");
}

#[test]
fn exit_on_warn_is_reached_by_a_snapshot_level_too() {
    // A monitor that missed the event (or joined late) still sees the level in the snapshots.
    let scratch = Scratch::new("monitor-exit-on-snapshot");
    let topic = unique_topic("monitor-exit-on-snapshot");
    let mut fake = FakeEvaluator::new(&topic);
    let mut monitor = Monitor::start(&[&topic], &scratch, "m", &["--exit-on", "warn"]);
    fake.wait_for_subscribers(1);
    fake.snapshot(|s| {
        s.health_level = health_levels::WARN;
        s.health_active = 1 << health_rules::CONFIDENCE;
    });
    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(4), "stderr:\n{stderr}");
    assert!(stderr.contains("confidence"), "stderr names the active rule:\n{stderr}");
}

#[test]
fn json_lines_get_every_event_and_snapshot_and_the_final_snapshot_ends_the_monitor() {
    let scratch = Scratch::new("monitor-json-lines");
    let topic = unique_topic("monitor-json-lines");
    let mut fake = FakeEvaluator::new(&topic);
    let mut monitor = Monitor::start(&[&topic], &scratch, "m", &[]);
    fake.wait_for_subscribers(1);

    fake.snapshot(|s| s.ate_rmse_m = 0.125);
    let warn = fake.health(health_rules::ESTIMATE_DROPOUT, health_levels::WARN, health_levels::OK);
    fake.snapshot(|s| {
        s.health_level = health_levels::WARN;
        s.health_active = 1 << health_rules::ESTIMATE_DROPOUT;
        s.win_estimate_rate_hz = 3.5;
    });
    let mut error = HealthEvent::new(health_rules::ESTIMATE_DROPOUT, health_levels::ERROR, health_levels::WARN, 1);
    error.value = f64::NAN;
    error.stamp_ns = 7;
    error.raised_ns = 5;
    fake.send_health_raw(error);
    fake.health_sequence = 2;
    let clear = fake.health(health_rules::ESTIMATE_DROPOUT, health_levels::OK, health_levels::ERROR);
    fake.finish();

    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(0), "a final snapshot ends the monitor with 0; stderr:\n{stderr}");
    let lines = monitor.lines();
    assert_every_line_has_a_level(&lines);
    let snapshots = of_type(&lines, "snapshot");
    let health = of_type(&lines, "health");
    assert_eq!(snapshots.len(), 3, "one line per snapshot: {lines:#?}");
    assert_eq!(health.len(), 3, "one line per health event: {lines:#?}");
    assert!(of_type(&lines, "gap").is_empty(), "no gap: {lines:#?}");

    // Snapshots: every field by name, NaN as null, the level named.
    assert_eq!(snapshots[0]["level"], "ok");
    assert_eq!(snapshots[0]["ate_rmse_m"], 0.125);
    assert_eq!(snapshots[0]["r_p"], Value::Null);
    assert_eq!(snapshots[0]["latency_p99_ns"], -1);
    assert_eq!(snapshots[0]["sequence"], 0);
    assert_eq!(snapshots[1]["level"], "warn");
    assert_eq!(snapshots[1]["health_level"], 1);
    assert_eq!(snapshots[1]["health_active"], 1);
    assert_eq!(snapshots[1]["active_rules"], serde_json::json!(["estimate_dropout"]));
    assert_eq!(snapshots[1]["win_estimate_rate_hz"], 3.5);
    assert_eq!(snapshots[2]["final"], true);
    assert_eq!(snapshots[2]["flags"].as_u64(), Some(u64::from(FINAL_FLAGS)));
    for field in ["win_drift_translation_m_per_s", "win_velocity_error_median_m_per_s", "win_r_r", "window_ns"] {
        assert!(snapshots[0].get(field).is_some(), "snapshot line lacks {field}: {}", snapshots[0]);
    }

    // Health events, in order.
    let expect = [
        ("warn", "ok", Value::from(warn.value), Value::from(0.5), 0, warn.stamp_ns),
        ("error", "warn", Value::Null, Value::Null, 1, 7),
        ("ok", "error", Value::from(clear.value), Value::from(0.5), 2, clear.stamp_ns),
    ];
    for (line, (level, previous, value, threshold, sequence, stamp)) in health.iter().zip(expect) {
        assert_eq!(line["topic"], topic.as_str());
        assert_eq!(line["rule"], "estimate_dropout");
        assert_eq!(line["level"], level);
        assert_eq!(line["previous_level"], previous);
        assert_eq!(line["value"], value, "NaN is null");
        assert_eq!(line["threshold"], threshold);
        assert_eq!(line["sequence"], sequence);
        assert_eq!(line["stamp_ns"], stamp);
        assert!(line["raised_ns"].is_i64(), "{line}");
    }
    assert_eq!(health[1]["raised_ns"], 5);
    let end = lines.last().expect("an end line");
    assert_eq!(
        (end["type"].as_str(), end["reason"].as_str(), end["status"].as_u64()),
        (Some("end"), Some("finished"), Some(0))
    );
}

#[test]
fn two_monitors_at_once_both_see_every_event() {
    let scratch = Scratch::new("monitor-two");
    let topic = unique_topic("monitor-two");
    let mut fake = FakeEvaluator::new(&topic);
    let mut a = Monitor::start(&[&topic], &scratch, "a", &[]);
    let mut b = Monitor::start(&[&topic], &scratch, "b", &[]);
    fake.wait_for_subscribers(2);
    fake.snapshot(|_| {});
    fake.health(health_rules::SPEED, health_levels::WARN, health_levels::OK);
    fake.health(health_rules::SPEED, health_levels::ERROR, health_levels::WARN);
    fake.health(health_rules::SPEED, health_levels::OK, health_levels::ERROR);
    fake.finish();
    for (name, monitor) in [("a", &mut a), ("b", &mut b)] {
        let (status, stderr) = monitor.wait();
        assert_eq!(status.code(), Some(0), "monitor {name}; stderr:\n{stderr}");
        let lines = monitor.lines();
        assert_every_line_has_a_level(&lines);
        let levels: Vec<&str> = of_type(&lines, "health").iter().filter_map(|l| l["level"].as_str()).collect();
        assert_eq!(levels, ["warn", "error", "ok"], "monitor {name}: {lines:#?}");
        assert_eq!(of_type(&lines, "snapshot").len(), 2, "monitor {name}: {lines:#?}");
    }
}

#[test]
fn one_monitor_watches_several_topics_until_both_finish() {
    let scratch = Scratch::new("monitor-topics");
    let (t1, t2) = (unique_topic("monitor-topic-1"), unique_topic("monitor-topic-2"));
    let mut f1 = FakeEvaluator::new(&t1);
    let mut f2 = FakeEvaluator::new(&t2);
    let mut monitor = Monitor::start(&[&t1, &t2], &scratch, "m", &[]);
    f1.wait_for_subscribers(1);
    f2.wait_for_subscribers(1);
    f1.health(health_rules::STAMP_BACKWARDS, health_levels::ERROR, health_levels::OK);
    f1.finish();
    monitor.wait_for_line("the first topic's final snapshot", |l| l["final"] == true);
    assert!(matches!(monitor.child.try_wait(), Ok(None)), "the monitor ended before the second topic finished");
    f2.snapshot(|_| {});
    f2.finish();
    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    let lines = monitor.lines();
    let health = of_type(&lines, "health");
    assert_eq!(health.len(), 1);
    assert_eq!(health[0]["topic"], t1.as_str());
    assert_eq!(health[0]["rule"], "stamp_backwards");
    let finals: Vec<&str> =
        of_type(&lines, "snapshot").iter().filter(|l| l["final"] == true).filter_map(|l| l["topic"].as_str()).collect();
    assert_eq!(finals, [t1.as_str(), t2.as_str()]);
}

#[test]
fn bad_samples_are_counted_and_skipped() {
    let scratch = Scratch::new("monitor-garbage");
    let topic = unique_topic("monitor-garbage");
    let mut fake = FakeEvaluator::new(&topic);
    // --exit-on error: an ERROR in a bad sample must not end the monitor.
    let mut monitor = Monitor::start(&[&topic], &scratch, "m", &["--exit-on", "error"]);
    fake.wait_for_subscribers(1);

    let error = HealthEvent::new(health_rules::ESTIMATE_DROPOUT, health_levels::ERROR, health_levels::OK, 0);
    fake.send_health_raw(HealthEvent { magic: 0xDEAD_BEEF, ..error });
    fake.send_health_raw(HealthEvent { version: 1, ..error });
    fake.send_health_raw(HealthEvent { rule: 99, ..error });
    fake.send_health_raw(HealthEvent { level: 7, ..error });
    fake.send_snapshot_raw(MetricsSnapshot {
        magic: 0x1234_5678,
        health_level: health_levels::ERROR,
        health_active: 1,
        ..MetricsSnapshot::default()
    });
    fake.send_snapshot_raw(MetricsSnapshot { health_level: 9, ..MetricsSnapshot::default() });
    // The valid event after the garbage: sequence 0, as the garbage was no event of the evaluator.
    fake.health(health_rules::LATENCY, health_levels::WARN, health_levels::OK);
    fake.finish();

    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    let lines = monitor.lines();
    assert_every_line_has_a_level(&lines);
    let health = of_type(&lines, "health");
    assert_eq!(health.len(), 1, "only the valid event: {lines:#?}");
    assert_eq!(health[0]["rule"], "latency");
    assert_eq!(of_type(&lines, "snapshot").len(), 1, "only the final snapshot: {lines:#?}");
    assert!(of_type(&lines, "gap").is_empty(), "bad samples make no gap: {lines:#?}");
    let rejected = of_type(&lines, "rejected");
    let total = |service: &str| {
        rejected.iter().filter(|l| l["service"] == service).filter_map(|l| l["count"].as_u64()).sum::<u64>()
    };
    assert_eq!((total("health"), total("metrics")), (4, 2), "rejected lines: {rejected:#?}");
    assert!(rejected.iter().any(|l| l["reason"].as_str().is_some_and(|r| r.contains("magic"))), "{rejected:#?}");
    assert!(stderr.contains("6 bad sample(s) skipped"), "stderr:\n{stderr}");
    assert!(!stderr.contains("panicked"), "stderr:\n{stderr}");
}

#[test]
fn gaps_in_the_health_sequence_are_reported() {
    let scratch = Scratch::new("monitor-gap");
    let topic = unique_topic("monitor-gap");
    let mut fake = FakeEvaluator::new(&topic);
    let mut monitor = Monitor::start(&[&topic], &scratch, "m", &[]);
    fake.wait_for_subscribers(1);
    fake.health(health_rules::SPEED, health_levels::WARN, health_levels::OK);
    fake.health_sequence = 4; // 1, 2 and 3 "overwritten"
    fake.health(health_rules::SPEED, health_levels::OK, health_levels::WARN);
    fake.finish();
    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    assert!(stderr.contains("3 health event(s) lost"), "stderr:\n{stderr}");
    let lines = monitor.lines();
    assert_every_line_has_a_level(&lines);
    let gaps = of_type(&lines, "gap");
    assert_eq!(gaps.len(), 1, "{lines:#?}");
    let g = gaps[0];
    assert_eq!((g["expected_sequence"].as_u64(), g["received_sequence"].as_u64()), (Some(1), Some(4)));
    assert_eq!((g["lost"].as_u64(), g["reason"].as_str()), (Some(3), Some("overwritten")));
    assert_eq!(g["level"], "warn", "the level before the event after the gap");
}

#[test]
fn a_monitor_that_joins_late_says_what_it_missed() {
    let scratch = Scratch::new("monitor-late");
    let topic = unique_topic("monitor-late");
    let mut fake = FakeEvaluator::new(&topic);
    // Two events before any monitor subscribed: nobody receives them.
    fake.health(health_rules::SPEED, health_levels::WARN, health_levels::OK);
    fake.health(health_rules::SPEED, health_levels::OK, health_levels::WARN);
    let mut monitor = Monitor::start(&[&topic], &scratch, "m", &[]);
    fake.wait_for_subscribers(1);
    fake.health(health_rules::SPEED, health_levels::WARN, health_levels::OK);
    fake.finish();
    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    let lines = monitor.lines();
    let gaps = of_type(&lines, "gap");
    assert_eq!(gaps.len(), 1, "{lines:#?}");
    assert_eq!((gaps[0]["lost"].as_u64(), gaps[0]["reason"].as_str()), (Some(2), Some("before_join")));
}

#[test]
fn signals_end_the_monitor_with_130() {
    let scratch = Scratch::new("monitor-signal");
    for (name, signal) in [("sigint", libc::SIGINT), ("sigterm", libc::SIGTERM)] {
        let topic = unique_topic(&format!("monitor-{name}"));
        let fake = FakeEvaluator::new(&topic);
        let mut monitor = Monitor::start(&[&topic], &scratch, name, &[]);
        fake.wait_for_subscribers(1);
        monitor.signal(signal);
        let (status, stderr) = monitor.wait();
        assert_eq!(status.code(), Some(130), "{name}; stderr:\n{stderr}");
        let lines = monitor.lines();
        assert_eq!(lines.last().and_then(|l| l["reason"].as_str()), Some("interrupted"), "{lines:#?}");
    }
}

#[test]
fn idle_timeout_exits_3_and_needs_no_evaluator() {
    let scratch = Scratch::new("monitor-idle");
    let topic = unique_topic("monitor-idle");
    let mut monitor = Monitor::start(&[&topic], &scratch, "m", &["--idle-timeout", "0.3"]);
    let (status, stderr) = monitor.wait();
    assert_eq!(status.code(), Some(3), "stderr:\n{stderr}");
    assert!(stderr.contains(&topic) && stderr.contains("idle-timeout"), "stderr:\n{stderr}");
    let lines = monitor.lines();
    assert_every_line_has_a_level(&lines);
    assert_eq!(lines.last().and_then(|l| l["reason"].as_str()), Some("idle_timeout"), "{lines:#?}");
}

#[test]
fn plain_lines_when_stdout_is_not_a_terminal() {
    let topic = unique_topic("monitor-plain");
    let mut fake = FakeEvaluator::new(&topic);
    let mut child = posegauge()
        .args(["monitor", "--topic", &topic, "--idle-timeout", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("monitor");
    fake.wait_for_subscribers(1);
    fake.health(health_rules::POSITION_JUMP, health_levels::ERROR, health_levels::OK);
    fake.finish();
    let status = wait_or_kill(&mut child, HANG_GUARD).expect("the monitor hung");
    assert_eq!(status.code(), Some(0));
    let mut out = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().expect("stdout"), &mut out).expect("read stdout");
    assert!(!out.contains('\x1b'), "no escape sequences off a terminal:\n{out}");
    assert!(out.lines().any(|l| l.contains("position_jump ok -> error")), "a line per health change:\n{out}");
    assert!(out.lines().any(|l| l.contains(" final")), "a line for the final snapshot:\n{out}");
}

#[test]
fn json_lines_to_stdout_carry_nothing_else() {
    let topic = unique_topic("monitor-stdout");
    let mut fake = FakeEvaluator::new(&topic);
    let mut child = posegauge()
        .args(["monitor", "--topic", &topic, "--json-lines", "-", "--idle-timeout", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("monitor");
    fake.wait_for_subscribers(1);
    fake.health(health_rules::SPEED, health_levels::WARN, health_levels::OK);
    fake.finish();
    let status = wait_or_kill(&mut child, HANG_GUARD).expect("the monitor hung");
    assert_eq!(status.code(), Some(0));
    let mut out = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().expect("stdout"), &mut out).expect("read stdout");
    let types: Vec<String> = out
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("{e}: {l:?}"))["type"].to_string())
        .collect();
    assert_eq!(types, [r#""health""#, r#""snapshot""#, r#""end""#], "{out}");
}

#[test]
fn bad_usage_exits_2() {
    for args in [
        vec!["monitor"],
        vec!["monitor", "--topic", "a/b"],
        vec!["monitor", "--topic", "ok", "--exit-on", "ok"],
        vec!["monitor", "--topic", "ok", "--idle-timeout", "0"],
    ] {
        let out = posegauge().args(&args).output().expect("posegauge");
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let help = posegauge().args(["monitor", "--help"]).output().expect("help");
    let text = String::from_utf8_lossy(&help.stdout);
    for status in ["0 every topic's evaluator finished", "3 --idle-timeout", "4 --exit-on", "130 interrupted"] {
        assert!(text.contains(status), "--help lacks {status:?}:\n{text}");
    }
}

// ---------------------------------------------------------------------------------------------
// An independent subscriber: Python with the official iceoryx2 binding.

/// [`PYTHON_HEALTH_SUBSCRIBER`] with wire.rs's QoS and version filled in.
fn python_health_subscriber() -> String {
    use posegauge_shared::wire::{
        HEALTH_BUFFER, MAX_LISTENERS, MAX_NODES, MAX_NOTIFIERS, MAX_PUBLISHERS, MAX_SUBSCRIBERS, WIRE_VERSION,
    };
    let mut script = PYTHON_HEALTH_SUBSCRIBER.to_string();
    for (name, value) in [
        ("MAX_PUBLISHERS", MAX_PUBLISHERS),
        ("MAX_SUBSCRIBERS", MAX_SUBSCRIBERS),
        ("MAX_NODES", MAX_NODES),
        ("MAX_NOTIFIERS", MAX_NOTIFIERS),
        ("MAX_LISTENERS", MAX_LISTENERS),
        ("HEALTH_BUFFER", HEALTH_BUFFER),
        ("WIRE_VERSION", WIRE_VERSION as usize),
    ] {
        script = script.replace(name, &value.to_string());
    }
    script
}

/// A health subscriber written from WIRE.md alone: the `HealthEvent` layout as ctypes, the type
/// name, the QoS of wire.rs `open_channel` and the version attribute. Prints `ready` once
/// subscribed, then one line per event, and exits after `count` events.
const PYTHON_HEALTH_SUBSCRIBER: &str = r#"
import ctypes, sys, time
import iceoryx2 as iox2

class HealthEvent(ctypes.Structure):
    _fields_ = [
        ("magic", ctypes.c_uint32), ("version", ctypes.c_uint32), ("rule", ctypes.c_uint32),
        ("level", ctypes.c_uint32), ("previous_level", ctypes.c_uint32), ("reserved", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64), ("stamp_ns", ctypes.c_int64), ("raised_ns", ctypes.c_int64),
        ("value", ctypes.c_double), ("threshold", ctypes.c_double),
    ]

    @staticmethod
    def type_name():
        return "posegauge::HealthEvent"

assert ctypes.sizeof(HealthEvent) == 64 and ctypes.alignment(HealthEvent) == 8
topic, count = sys.argv[1], int(sys.argv[2])
iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
node = (iox2.NodeBuilder.new().name(iox2.NodeName.new("posegauge-test-py-health"))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc))
name = iox2.ServiceName.new(f"posegauge/{topic}/health")
verifier = iox2.AttributeVerifier.new().require(
    iox2.AttributeKey.new("posegauge.wire_version"), iox2.AttributeValue.new("WIRE_VERSION"))
service = (node.service_builder(name).publish_subscribe(HealthEvent)
           .max_publishers(MAX_PUBLISHERS).max_subscribers(MAX_SUBSCRIBERS).max_nodes(MAX_NODES)
           .subscriber_max_buffer_size(HEALTH_BUFFER).history_size(0).enable_safe_overflow(True)
           .open_or_create_with_attributes(verifier))
event = (node.service_builder(name).event().max_notifiers(MAX_NOTIFIERS).max_listeners(MAX_LISTENERS).max_nodes(MAX_NODES)
         .notifier_dropped_event(iox2.EventId.new(2)).notifier_dead_event(iox2.EventId.new(3))
         .open_or_create_with_attributes(verifier))
subscriber = service.subscriber_builder().create()
listener = event.listener_builder().create()
print("ready", flush=True)
got, deadline = 0, time.monotonic() + 60
while got < count and time.monotonic() < deadline:
    listener.timed_wait(iox2.Duration.from_millis(50))
    while got < count:
        sample = subscriber.receive()
        if sample is None:
            break
        e = sample.payload().contents
        print(f"magic=0x{e.magic:08x} version={e.version} rule={e.rule} level={e.level} "
              f"previous={e.previous_level} sequence={e.sequence} stamp_ns={e.stamp_ns} "
              f"raised_ns={e.raised_ns} value={e.value!r} threshold={e.threshold!r}", flush=True)
        got += 1
sys.exit(0 if got == count else 1)
"#;

#[test]
fn an_independent_python_subscriber_reads_the_health_service() {
    let Some(mut python) = python() else { return };
    let topic = unique_topic("monitor-python");
    // Python first: it creates the services, so the Rust side checks its QoS and layout.
    let mut child = python
        .args(["-c", &python_health_subscriber(), &topic, "3"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3");
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let ready = rx.recv_timeout(HANG_GUARD);
    if ready.as_deref() != Ok("ready") {
        let _ = child.kill();
        let out = child.wait_with_output().expect("python output");
        panic!("the Python subscriber did not start ({ready:?}):\n{}", String::from_utf8_lossy(&out.stderr));
    }
    let mut fake = FakeEvaluator::new(&topic);
    let start = Instant::now();
    while fake.health.pubsub.dynamic_config().number_of_subscribers() < 1 {
        assert!(start.elapsed() < HANG_GUARD, "the Python subscriber never subscribed");
        std::thread::sleep(Duration::from_millis(10));
    }
    let sent = [
        fake.health(health_rules::ESTIMATE_DROPOUT, health_levels::WARN, health_levels::OK),
        fake.health(health_rules::ESTIMATE_DROPOUT, health_levels::ERROR, health_levels::WARN),
        fake.health(health_rules::VELOCITY_ERROR, health_levels::WARN, health_levels::OK),
    ];
    let status = wait_or_kill(&mut child, HANG_GUARD);
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
    }
    let _ = reader.join();
    let lines: Vec<String> = rx.try_iter().collect();
    assert!(status.is_some_and(|s| s.success()), "python {status:?}:\n{stderr}\nstdout: {lines:#?}");
    let expected: Vec<String> = sent
        .iter()
        .map(|e| {
            format!(
                "magic=0x{:08x} version={} rule={} level={} previous={} sequence={} stamp_ns={} raised_ns={} value={:?} threshold={:?}",
                e.magic, e.version, e.rule, e.level, e.previous_level, e.sequence, e.stamp_ns, e.raised_ns, e.value, e.threshold
            )
        })
        .collect();
    assert_eq!(lines, expected, "python stderr:\n{stderr}");
}
