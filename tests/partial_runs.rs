//! Live runs that are not whole say so (issue 12): a listener that joined late, a listener or a
//! publisher stopped by a signal, a lossy publisher that reached no evaluator, an evaluator that
//! stopped before it consumed the end of stream, and a listener that received nothing. Each test
//! runs the real `posegauge` processes over iceoryx2 on a topic of its own; hang guards kill a
//! process that does not end (no test asserts a run time).

mod common;

use common::{Scratch, posegauge, unique_topic, wait_or_kill};
use iceoryx2::port::update_connections::UpdateConnections as _;
use posegauge_shared::wire::{self, MetricsSnapshot, Stream, flags, metrics_flags};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Longest any process of these tests may run before it is killed as hung.
const HANG_GUARD: Duration = Duration::from_secs(120);

/// A `posegauge` process with its stdout and stderr in files; killed if the test ends first.
struct Proc {
    child: Child,
    stdout: PathBuf,
    stderr: PathBuf,
    reaped: bool,
}

impl Proc {
    fn start(scratch: &Scratch, name: &str, args: &[&str]) -> Self {
        let (stdout, stderr) = (scratch.path(&format!("{name}.stdout")), scratch.path(&format!("{name}.stderr")));
        let child = posegauge()
            .args(args)
            .stdout(Stdio::from(std::fs::File::create(&stdout).expect("stdout file")))
            .stderr(Stdio::from(std::fs::File::create(&stderr).expect("stderr file")))
            .spawn()
            .expect("start posegauge");
        Self { child, stdout, stderr, reaped: false }
    }

    fn signal(&self, signal: i32) {
        // SAFETY: `kill` has no memory-safety preconditions; the pid is our own unreaped child.
        let rc = unsafe { libc::kill(self.child.id() as i32, signal) };
        assert_eq!(rc, 0, "kill({}, {signal}) failed", self.child.id());
    }

    /// The exit code; `None` when the hang guard had to kill the process (or a signal did).
    fn wait(&mut self) -> Option<i32> {
        let status: Option<ExitStatus> = wait_or_kill(&mut self.child, HANG_GUARD);
        self.reaped = true;
        status.and_then(|s| s.code())
    }

    fn stdout(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if !self.reaped && matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn report(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("no report at {}: {e}", path.display()));
    common::compare::parse(&text, &path.display().to_string())
}

fn at<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.').fold(v, |v, k| &v[k])
}

fn count(v: &Value, path: &str) -> u64 {
    at(v, path).as_u64().unwrap_or_else(|| panic!("{path} is not a count: {}", at(v, path)))
}

fn seconds(v: &Value, path: &str) -> f64 {
    at(v, path).as_f64().unwrap_or_else(|| panic!("{path} is not a number: {}", at(v, path)))
}

/// Both `stream.complete` and `stream.transport.complete` are false.
fn assert_incomplete(live: &Value, what: &str) {
    assert_eq!(at(live, "stream.complete"), &Value::Bool(false), "{what}: stream.complete");
    assert_eq!(at(live, "stream.transport.complete"), &Value::Bool(false), "{what}: stream.transport.complete");
}

/// `listen --topic TOPIC --quiet --json <name>.json EXTRA`.
fn listen(scratch: &Scratch, topic: &str, name: &str, extra: &[&str]) -> (Proc, PathBuf) {
    let json = scratch.path(&format!("{name}.json"));
    let json_arg = json.display().to_string();
    let mut args = vec!["listen", "--topic", topic, "--quiet", "--json", &json_arg];
    args.extend_from_slice(extra);
    (Proc::start(scratch, name, &args), json)
}

fn publish(scratch: &Scratch, topic: &str, name: &str, extra: &[&str]) -> Proc {
    let mut args = vec!["publish", "--topic", topic];
    args.extend_from_slice(extra);
    Proc::start(scratch, name, &args)
}

/// `published N reference and M estimate poses` from the publisher's stderr: N + M.
fn sent_total(stderr: &str) -> u64 {
    let words: Vec<&str> = stderr.split_whitespace().collect();
    let Some(at) = words.iter().position(|w| *w == "published") else {
        panic!("no publisher summary in its stderr:\n{stderr}")
    };
    words[at + 1].parse::<u64>().expect("reference count") + words[at + 4].parse::<u64>().expect("estimate count")
}

#[test]
fn a_listener_that_joins_late_reports_a_partial_run_with_what_it_missed_and_exits_3() {
    let scratch = Scratch::new("partial-late-join");
    let topic = unique_topic("late-join");
    // 10 s of corridor (200 Hz reference, 20 Hz estimate) at twice real time, lossy: 5 s of wall
    // time, of which the listener misses the first 1.5 s (3 s of stream).
    let mut publisher =
        publish(&scratch, &topic, "publisher", &["--scenario", "corridor", "--duration", "10", "--rate", "2"]);
    std::thread::sleep(Duration::from_millis(1500));
    let (mut listener, json) = listen(&scratch, &topic, "listener", &["--idle-timeout", "30"]);
    let l = listener.wait();
    let p = publisher.wait();
    assert_eq!(p, Some(0), "publisher: {}", publisher.stderr());
    assert_eq!(
        l,
        Some(3),
        "a listener that joined late scored an incomplete stream: exit 3; stderr:\n{}",
        listener.stderr()
    );
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.end_reason"), "end_of_stream");
    assert_incomplete(&live, "joined late");
    for stream in ["reference", "estimate"] {
        let c = at(&live, &format!("stream.coverage.{stream}"));
        let missed = count(c, "missed_before_join");
        assert!(missed > 0, "{stream}: nothing missed before join: the listener did not join late, no test ({c})");
        assert_eq!(missed, count(&live, &format!("stream.transport.{stream}.missed_before_join")), "{stream}");
        assert_eq!(count(c, "samples_scored"), count(&live, &format!("stream.transport.{stream}.accepted")));
        let (scored_s, missed_s) = (seconds(c, "seconds_scored"), seconds(c, "missed_before_join_s"));
        assert!(scored_s > 0.0 && scored_s < 10.0, "{stream}: {scored_s} s scored of a 10 s stream joined late");
        // Scored and missed make up the whole stream, to within the listener's start-up jitter.
        assert!(
            (scored_s + missed_s - 10.0).abs() < 0.5,
            "{stream}: scored {scored_s} s + missed {missed_s} s != 10 s"
        );
        assert_eq!(count(c, "lost"), 0, "{stream}: lost in transport");
        assert_eq!(c["ended"], Value::Bool(true));
    }
    let stdout = listener.stdout();
    let first = stdout.lines().next().unwrap_or_default();
    assert!(
        first.starts_with("PARTIAL RUN: the evaluator joined late and missed ")
            && first.contains(" reference samples (about "),
        "the summary must lead with what is missing:\n{stdout}"
    );
    assert!(!stdout.contains("(0 missed before join"), "the stream line claims nothing was missed:\n{stdout}");
}

#[test]
fn sigint_to_the_listener_exits_130_and_its_summary_leads_with_interrupted() {
    let scratch = Scratch::new("partial-sigint-listener");
    let topic = unique_topic("sigint-listener");
    let (mut listener, json) = listen(&scratch, &topic, "listener", &["--idle-timeout", "30"]);
    let mut publisher = publish(
        &scratch,
        &topic,
        "publisher",
        &["--scenario", "corridor", "--duration", "5", "--rate", "1", "--wait-for-evaluator", "--linger", "2"],
    );
    std::thread::sleep(Duration::from_secs(2));
    listener.signal(libc::SIGINT);
    let l = listener.wait();
    let p = publisher.wait();
    assert_eq!(l, Some(130), "the interrupted listener: stderr:\n{}", listener.stderr());
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.end_reason"), "interrupted");
    assert_incomplete(&live, "listener interrupted");
    assert!(count(&live, "stream.coverage.reference.samples_scored") > 0, "nothing was streamed before the signal");
    let stdout = listener.stdout();
    assert!(
        stdout
            .starts_with("INTERRUPTED: this evaluator was stopped (SIGINT/SIGTERM) before the end of stream; scored "),
        "the summary must lead with the interruption:\n{stdout}"
    );
    assert_eq!(p, Some(0), "the lossy publisher reached an evaluator: {}", publisher.stderr());
    let stderr = publisher.stderr();
    assert!(!stderr.contains("evaluator confirmed"), "no evaluator took the end of stream:\n{stderr}");
}

#[test]
fn sigint_to_the_publisher_exits_130_and_the_listener_reports_the_stream_cut_upstream_with_exit_3() {
    let scratch = Scratch::new("partial-sigint-publisher");
    let topic = unique_topic("sigint-publisher");
    let (mut listener, json) = listen(&scratch, &topic, "listener", &["--idle-timeout", "30"]);
    let mut publisher = publish(
        &scratch,
        &topic,
        "publisher",
        &["--scenario", "corridor", "--duration", "60", "--rate", "1", "--wait-for-evaluator"],
    );
    std::thread::sleep(Duration::from_secs(2));
    publisher.signal(libc::SIGINT);
    let p = publisher.wait();
    let l = listener.wait();
    let stderr = publisher.stderr();
    assert_eq!(p, Some(130), "a publisher interrupted itself exits 130; stderr:\n{stderr}");
    assert!(stderr.contains("(interrupted)"), "the publisher does not say it was interrupted:\n{stderr}");
    assert_eq!(l, Some(3), "the listener was not interrupted, its stream was: exit 3; stderr:\n{}", listener.stderr());
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.end_reason"), "publisher_interrupted");
    assert_incomplete(&live, "publisher interrupted");
    let stdout = listener.stdout();
    assert!(
        stdout.starts_with(
            "INTERRUPTED UPSTREAM: the publisher was stopped (SIGINT/SIGTERM) and ended its stream early; scored "
        ),
        "the summary must lead with the interruption:\n{stdout}"
    );
}

#[test]
fn a_lossy_publish_that_no_evaluator_received_warns_and_require_evaluator_makes_it_exit_3() {
    let scratch = Scratch::new("partial-no-evaluator");
    let args = ["--scenario", "corridor", "--duration", "1", "--max", "--linger", "0"];
    let topic = unique_topic("no-evaluator");
    let mut plain = publish(&scratch, &topic, "plain", &args);
    assert_eq!(plain.wait(), Some(0), "without --require-evaluator it is a warning: {}", plain.stderr());
    let stderr = plain.stderr();
    let sent = sent_total(&stderr);
    let warning =
        format!("posegauge: warning: no evaluator received any of the {sent} poses published on topic {topic}");
    assert!(stderr.contains(&warning), "expected «{warning}» in:\n{stderr}");
    assert!(!stderr.contains("evaluator confirmed"), "{stderr}");

    let topic = unique_topic("no-evaluator-required");
    let mut args = args.to_vec();
    args.push("--require-evaluator");
    let mut required = publish(&scratch, &topic, "required", &args);
    assert_eq!(required.wait(), Some(3), "--require-evaluator and no evaluator: {}", required.stderr());
    let stderr = required.stderr();
    let error = format!("posegauge: error: no evaluator received any of the {} poses", sent_total(&stderr));
    assert!(stderr.contains(&error), "expected «{error}» in:\n{stderr}");
}

/// A stand-in for an evaluator that is stopped before it consumed the end of stream: it
/// subscribes to the estimate stream, and when the end of stream arrives it publishes `FINAL`
/// snapshots without `ESTIMATE_ENDED` (what an interrupted `listen` sends) until the publisher
/// exits.
#[test]
fn a_final_snapshot_of_an_evaluator_that_did_not_consume_the_end_of_stream_confirms_nothing() {
    let scratch = Scratch::new("partial-final-without-end");
    let topic = unique_topic("final-without-end");
    let est = scratch.file("est.tum", &(0..50).map(|k| format!("{}.0 {k}.0 0 0 0 0 0 1\n", k)).collect::<String>());
    let node =
        wire::create_node_with("partial-runs-test", iceoryx2::prelude::SignalHandlingMode::Disabled).expect("node");
    let poses = wire::pose_channel(&node, &topic, Stream::Estimate).expect("estimate services");
    let subscriber = poses.pubsub.subscriber_builder().create().expect("subscriber");
    let metrics = wire::metrics_channel(&node, &topic).expect("metrics services");
    let snapshots = metrics.pubsub.publisher_builder().create().expect("metrics publisher");
    let est_arg = est.display().to_string();
    let mut publisher =
        publish(&scratch, &topic, "publisher", &["--est", &est_arg, "--max", "--wait-for-evaluator", "--linger", "3"]);
    let start = Instant::now();
    let mut end_seen = false;
    let mut received = 0u64;
    while matches!(publisher.child.try_wait(), Ok(None)) && start.elapsed() < HANG_GUARD {
        while let Ok(Some(sample)) = subscriber.receive() {
            if sample.flags & flags::END_OF_STREAM != 0 {
                end_seen = true;
            } else {
                received += 1;
            }
        }
        if end_seen {
            let _ = snapshots.update_connections();
            if let Ok(loan) = snapshots.loan_uninit() {
                let _ = loan
                    .write_payload(MetricsSnapshot { flags: metrics_flags::FINAL, ..MetricsSnapshot::default() })
                    .send();
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let p = publisher.wait();
    assert!(end_seen && received > 0, "the stand-in evaluator saw {received} samples, end of stream {end_seen}");
    let stderr = publisher.stderr();
    assert_eq!(p, Some(0), "{stderr}");
    assert!(
        !stderr.contains("evaluator confirmed"),
        "a FINAL snapshot without ESTIMATE_ENDED (an evaluator stopped early) must not confirm:\n{stderr}"
    );
}

#[test]
fn listen_with_an_idle_timeout_and_nothing_received_says_so_briefly_and_exits_3() {
    let scratch = Scratch::new("partial-idle-nothing");
    let topic = unique_topic("idle-nothing");
    let (mut listener, json) = listen(&scratch, &topic, "listener", &["--idle-timeout", "1"]);
    assert_eq!(listener.wait(), Some(3), "{}", listener.stderr());
    let (stdout, stderr) = (listener.stdout(), listener.stderr());
    assert_eq!(stdout, "", "no report of zeros on stdout");
    let message = format!("posegauge: nothing received on topic {topic} within 1 s: no publisher was connected");
    assert!(stderr.contains(&message), "expected «{message}» in:\n{stderr}");
    assert!(stderr.lines().count() <= 2, "short, not a report:\n{stderr}");
    // --json still gets a (valid) report that says so.
    let live = report(&json);
    assert_eq!(at(&live, "stream.transport.end_reason"), "idle_timeout");
    assert_incomplete(&live, "nothing received");
    for stream in ["reference", "estimate"] {
        assert_eq!(count(&live, &format!("stream.coverage.{stream}.samples_scored")), 0);
        assert_eq!(seconds(&live, &format!("stream.coverage.{stream}.seconds_scored")), 0.0);
    }
}
