//! The live pipeline's latency histograms, end to end over real processes: the `timing.*` section
//! of the live report, the `.hgrm` percentile distributions (`--hgrm`), and the interval log
//! (`--hlog`) read back by the hdrhistogram crate's reader and by the Python `hdrhistogram`
//! package (a reader written by others); and the recording path allocates nothing.

mod common;

use base64::Engine as _;
use common::{Scratch, posegauge, unique_topic, wait_or_kill};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::Deserializer;
use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

const HANG_GUARD: Duration = Duration::from_secs(300);

/// Series of the live report, in report order.
const SERIES: [&str; 7] = [
    "transport",
    "compute",
    "end_to_end",
    "estimator",
    "inter_arrival",
    "inter_arrival_reference",
    "inter_arrival_estimate",
];

/// What one live run left behind.
struct Run {
    scratch: Scratch,
    report: Value,
    publisher_stderr: String,
}

impl Run {
    fn listen_hgrm(&self) -> PathBuf {
        self.scratch.path("listen-hgrm")
    }
    fn listen_hlog(&self) -> PathBuf {
        self.scratch.path("listen.hlog")
    }
    fn publish_hgrm(&self) -> PathBuf {
        self.scratch.path("publish-hgrm")
    }
    fn publish_hlog(&self) -> PathBuf {
        self.scratch.path("publish.hlog")
    }

    /// `timing.<series>.<key>` as a number.
    fn timing(&self, series: &str, key: &str) -> f64 {
        self.report["timing"][series][key].as_f64().unwrap_or_else(|| panic!("timing.{series}.{key} is not a number"))
    }

    fn received(&self) -> f64 {
        let t = &self.report["stream"]["transport"];
        ["reference", "estimate"].iter().map(|s| t[s]["received"].as_f64().expect("received")).sum()
    }

    fn accepted(&self) -> f64 {
        let t = &self.report["stream"]["transport"];
        ["reference", "estimate"].iter().map(|s| t[s]["accepted"].as_f64().expect("accepted")).sum()
    }

    /// Poses the publisher sent (its summary line).
    fn sent(&self) -> f64 {
        let words: Vec<&str> = self.publisher_stderr.split_whitespace().collect();
        let at = words.iter().position(|w| *w == "published").expect("publisher summary");
        let n = |i: usize| words[at + i].parse::<f64>().expect("count");
        n(1) + n(4)
    }
}

/// A corridor scenario (200 Hz reference, 20 Hz estimate) replayed in real time for `duration`
/// seconds, lossless, both sides writing `.hgrm` files and an interval log.
fn live_run(name: &str, duration: &str) -> Run {
    let scratch = Scratch::new(&format!("timing-{name}"));
    let topic = unique_topic(name);
    let json = scratch.path("live.json");
    let mut listener = posegauge()
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "60"])
        .arg("--json")
        .arg(&json)
        .arg("--hgrm")
        .arg(scratch.path("listen-hgrm"))
        .arg("--hlog")
        .arg(scratch.path("listen.hlog"))
        .stdout(Stdio::null())
        .spawn()
        .expect("listen");
    let publisher = posegauge()
        .args(["publish", "--topic", &topic, "--lossless", "--rate", "1", "--scenario", "corridor"])
        .args(["--duration", duration, "--seed", "7"])
        .arg("--hgrm")
        .arg(scratch.path("publish-hgrm"))
        .arg("--hlog")
        .arg(scratch.path("publish.hlog"))
        .stderr(Stdio::piped())
        .spawn()
        .expect("publish");
    let out = publisher.wait_with_output().expect("publisher output");
    let publisher_stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "publisher: {publisher_stderr}");
    let l = wait_or_kill(&mut listener, HANG_GUARD);
    assert!(l.is_some_and(|s| s.success()), "listener {l:?}");
    let text = std::fs::read_to_string(&json).expect("live report");
    let report = common::compare::parse(&text, "live report");
    Run { scratch, report, publisher_stderr }
}

#[test]
fn the_live_report_has_every_timing_series_in_nanoseconds_with_ordered_percentiles() {
    let run = live_run("report", "2.5");
    let received = run.received();
    assert!(received > 500.0, "only {received} samples: no test");
    for name in SERIES {
        let s = &run.report["timing"][name];
        assert_eq!(s["unit"], "ns", "timing.{name}.unit");
        for key in ["p50", "p90", "p99", "p999", "max", "mean", "count"] {
            assert!(s.get(key).is_some(), "timing.{name}.{key} missing");
        }
        if name == "estimator" {
            continue;
        }
        let [p50, p90, p99, p999, max] = ["p50", "p90", "p99", "p999", "max"].map(|k| run.timing(name, k));
        assert!(0.0 <= p50 && p50 <= p90 && p90 <= p99 && p99 <= p999 && p999 <= max, "timing.{name}: {s}");
        let mean = run.timing(name, "mean");
        assert!(mean > 0.0 && mean <= max, "timing.{name}.mean {mean}");
        assert!(max < 60e9, "timing.{name}.max {max}");
    }
    // Every received sample has a transport time; every accepted one a compute and end-to-end time.
    assert_eq!(run.timing("transport", "count"), received);
    assert_eq!(run.timing("transport", "skipped"), 0.0);
    assert_eq!(run.timing("compute", "count"), run.accepted());
    assert_eq!(run.timing("end_to_end", "count"), run.accepted());
    // end-to-end = transport + compute, sample by sample.
    assert!(run.timing("end_to_end", "p50") >= run.timing("compute", "p50"));
    assert!(run.timing("end_to_end", "max") >= run.timing("transport", "p50"));
    // The replay stamps on the files' clock, not the monotonic one.
    let estimate_received = run.report["stream"]["transport"]["estimate"]["received"].as_f64().expect("received");
    assert_eq!(run.report["timing"]["estimator"]["comparable"], Value::Bool(false));
    assert_eq!(run.timing("estimator", "not_comparable"), estimate_received);
    assert_eq!(run.timing("estimator", "count"), 0.0);
    assert!(run.report["timing"]["estimator"]["p50"].is_null());
    // Inter-arrival: one value fewer than the accepted poses of each stream (plus the synthetic
    // values of coordinated-omission correction); both streams together in `inter_arrival`.
    let transport = &run.report["stream"]["transport"];
    let mut both = 0.0;
    for stream in ["reference", "estimate"] {
        let name = format!("inter_arrival_{stream}");
        let accepted = transport[stream]["accepted"].as_f64().expect("accepted");
        let synthetic = run.timing(&name, "synthetic");
        assert_eq!(run.timing(&name, "count"), accepted - 1.0 + synthetic, "{name}");
        both += run.timing(&name, "count");
    }
    assert_eq!(run.timing("inter_arrival", "count"), both);
    // The transport summary of `stream.transport` is the same histogram.
    let brief = &run.report["stream"]["transport"]["transport_latency_ns"];
    assert_eq!(brief["count"].as_f64(), Some(received));
    assert_eq!(brief["p99"].as_f64(), Some(run.timing("transport", "p99")));
    // The publisher's summary line gives its pacing error.
    assert!(run.publisher_stderr.contains("pacing error p50 "), "{}", run.publisher_stderr);
}

#[test]
fn a_batch_report_has_a_null_timing_section() {
    let scratch = Scratch::new("timing-batch");
    let (reference, estimate) = (scratch.path("ref.txt"), scratch.path("est.txt"));
    // A helix (not collinear, so that se3 alignment is defined).
    let line = |t: f64, dx: f64| format!("{t:.2} {} {} {} 0 0 0 1\n", t.cos() + dx, t.sin(), 0.1 * t);
    let r: String = (0..200).map(|k| line(k as f64 * 0.05, 0.0)).collect();
    let e: String = (0..200).map(|k| line(k as f64 * 0.05, 0.01 * ((k % 3) as f64))).collect();
    std::fs::write(&reference, r).expect("write");
    std::fs::write(&estimate, e).expect("write");
    let json = scratch.path("batch.json");
    let status = posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(&reference)
        .arg("--est")
        .arg(&estimate)
        .arg("--json")
        .arg(&json)
        .stdout(Stdio::null())
        .status()
        .expect("eval");
    assert!(status.success());
    let report: Value = common::compare::json(&json);
    assert!(report.get("timing").is_some_and(Value::is_null), "timing: {:?}", report.get("timing"));
}

/// One `.hgrm` file: its data rows (value µs, percentile, total count) and its footer's total count.
fn read_hgrm(path: &Path) -> (Vec<(f64, f64, u64)>, u64) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut rows = Vec::new();
    let mut footer_count = None;
    let mut header = false;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("#[Max") {
            let count = rest.rsplit('=').next().expect("count").trim().trim_end_matches(']');
            footer_count = Some(count.parse::<u64>().expect("footer count"));
        }
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split_whitespace().collect();
        if cols == ["Value", "Percentile", "TotalCount", "1/(1-Percentile)"] {
            header = true;
            continue;
        }
        assert!(header, "{}: a row before the header: {line}", path.display());
        assert!(cols.len() == 3 || cols.len() == 4, "{}: {line}", path.display());
        rows.push((
            cols[0].parse().expect("value"),
            cols[1].parse().expect("percentile"),
            cols[2].parse().expect("count"),
        ));
    }
    assert!(header, "{}: no header", path.display());
    assert!(text.contains("microseconds"), "{}: the header comment must give the unit", path.display());
    assert!(text.contains("#[Buckets = "), "{}: no bucket footer", path.display());
    (rows, footer_count.expect("a #[Max … Total count …] footer"))
}

fn check_hgrm(path: &Path, count: u64, max_ns: Option<f64>) {
    let (rows, total) = read_hgrm(path);
    assert_eq!(total, count, "{}: total count", path.display());
    if count == 0 {
        assert!(rows.is_empty(), "{}: rows of an empty distribution", path.display());
        return;
    }
    for w in rows.windows(2) {
        let ((v0, p0, c0), (v1, p1, c1)) = (w[0], w[1]);
        assert!(v0 <= v1 && p0 <= p1 && c0 <= c1, "{}: not monotonic: {:?} then {:?}", path.display(), w[0], w[1]);
    }
    let &(last_value, last_percentile, last_count) = rows.last().expect("rows");
    assert_eq!(last_percentile, 1.0, "{}: last percentile", path.display());
    assert_eq!(last_count, count, "{}: last total count", path.display());
    if let Some(max) = max_ns {
        assert!(
            (last_value * 1000.0 - max).abs() < 0.5,
            "{}: last value {last_value} µs, max {max} ns",
            path.display()
        );
    }
}

#[test]
fn every_hgrm_file_parses_back_to_the_distribution_of_its_series() {
    let run = live_run("hgrm", "2");
    for name in SERIES {
        let count = run.timing(name, "count") as u64;
        let max = run.report["timing"][name]["max"].as_f64();
        check_hgrm(&run.listen_hgrm().join(format!("{name}.hgrm")), count, max);
    }
    // Paced: every sent sample has a pacing error.
    check_hgrm(&run.publish_hgrm().join("pacing_error.hgrm"), run.sent() as u64, None);
}

/// Every histogram of an interval log, decoded by the hdrhistogram crate: (tag, histogram) in
/// order, and whether StartTime and BaseTime headers were present.
fn read_hlog(path: &Path) -> (Vec<(String, Histogram<u64>)>, bool, bool) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (mut start, mut base) = (false, false);
    let mut out = Vec::new();
    let mut deserializer = Deserializer::new();
    for entry in IntervalLogIterator::new(&bytes) {
        match entry.unwrap_or_else(|e| panic!("{}: {e:?}", path.display())) {
            LogEntry::StartTime(_) => start = true,
            LogEntry::BaseTime(_) => base = true,
            LogEntry::Interval(h) => {
                let tag = h.tag().map(|t| t.as_str().to_string()).expect("every interval histogram is tagged");
                let raw = base64::engine::general_purpose::STANDARD.decode(h.encoded_histogram()).expect("base64");
                let hist: Histogram<u64> = deserializer.deserialize(&mut raw.as_slice()).expect("V2 histogram");
                assert!(h.duration() > Duration::ZERO || hist.is_empty(), "{tag}: interval of no length");
                out.push((tag, hist));
            }
        }
    }
    (out, start, base)
}

#[test]
fn the_interval_logs_round_trip_through_the_hdrhistogram_crate() {
    let run = live_run("hlog", "2.5");
    let (intervals, start, base) = read_hlog(&run.listen_hlog());
    assert!(start && base, "StartTime and BaseTime headers");
    let mut merged: BTreeMap<String, (Histogram<u64>, usize)> = BTreeMap::new();
    for (tag, h) in &intervals {
        assert!(SERIES.contains(&tag.as_str()), "unknown tag {tag}");
        let entry = merged.entry(tag.clone()).or_insert_with(|| (Histogram::new_from(h), 0));
        entry.0.add(h).expect("same bounds");
        entry.1 += 1;
    }
    for name in SERIES {
        let (h, n) = merged.get(name).unwrap_or_else(|| panic!("no interval of {name}"));
        assert!(*n >= 2, "{name}: {n} intervals in a 2.5 s run");
        assert_eq!(h.len() as f64, run.timing(name, "count"), "{name}: total count");
        if !h.is_empty() {
            // The intervals partition the run: together they are the report's histogram.
            assert_eq!(h.max() as f64, run.timing(name, "max"), "{name}: max");
            assert_eq!(h.value_at_quantile(0.99) as f64, run.timing(name, "p99"), "{name}: p99");
        }
    }
    let (intervals, start, base) = read_hlog(&run.publish_hlog());
    assert!(start && base);
    assert!(intervals.iter().all(|(tag, _)| tag == "pacing_error"));
    assert_eq!(intervals.iter().map(|(_, h)| h.len()).sum::<u64>() as f64, run.sent());
}

const PYTHON_READER: &str = r#"
import json, sys
from hdrh.histogram import HdrHistogram
from hdrh.log import HistogramLogReader
reader = HistogramLogReader(sys.argv[1], HdrHistogram(1, 60 * 10**9, 3))
counts, maxes, intervals = {}, {}, 0
while True:
    h = reader.get_next_interval_histogram()
    if h is None:
        break
    intervals += 1
    tag = h.get_tag()
    counts[tag] = counts.get(tag, 0) + h.get_total_count()
    maxes[tag] = max(maxes.get(tag, 0), h.get_max_value())
print(json.dumps({"intervals": intervals, "counts": counts, "maxes": maxes, "start": reader.get_start_time_sec()}))
"#;

fn python_has_hdrh() -> bool {
    let ok = std::process::Command::new("python3")
        .args(["-c", "import hdrh"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("the Python hdrhistogram package is missing and CI=true: .ci/run installs it");
        }
        eprintln!("skipping: the Python hdrhistogram package is missing (python3 -m pip install hdrhistogram)");
    }
    ok
}

fn python_read(path: &Path) -> Value {
    let out = std::process::Command::new("python3").args(["-c", PYTHON_READER]).arg(path).output().expect("python3");
    assert!(out.status.success(), "python reader: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("python reader JSON")
}

#[test]
fn the_interval_logs_are_read_by_the_python_hdrhistogram_package() {
    if !python_has_hdrh() {
        return;
    }
    let run = live_run("python", "2.5");
    let (ours, _, _) = read_hlog(&run.listen_hlog());
    let py = python_read(&run.listen_hlog());
    assert_eq!(py["intervals"].as_u64(), Some(ours.len() as u64), "histograms read");
    assert!(py["start"].as_f64().is_some_and(|t| t > 1e9), "StartTime in seconds since the epoch: {}", py["start"]);
    for name in SERIES {
        assert_eq!(py["counts"][name].as_f64(), Some(run.timing(name, "count")), "{name}: total count");
        if let Some(max) = run.report["timing"][name]["max"].as_f64() {
            let py_max = py["maxes"][name].as_f64().expect("max");
            assert!((py_max - max).abs() <= max * 1e-3, "{name}: max {py_max} vs {max}");
        }
    }
    let py = python_read(&run.publish_hlog());
    assert_eq!(py["counts"]["pacing_error"].as_f64(), Some(run.sent()));
}

// ---------------------------------------------------------------------------------------------
// The recording path allocates nothing: a counting allocator for this binary, counting only the
// thread that turns it on (the other tests' threads and the log's writer thread are not counted).

#[path = "../evaluator/tests/support/counting_alloc.rs"]
mod counting_alloc;

/// Allocations, deallocations and reallocations made by this thread while `f` runs.
fn allocations_of(f: impl FnOnce()) -> u64 {
    counting_alloc::allocations_of(f).0.iter().sum()
}

#[test]
fn recording_a_hundred_thousand_samples_allocates_nothing_even_with_an_interval_log() {
    use posegauge_evaluator::timing::ListenTiming;
    use posegauge_shared::timing::{IntervalLog, Series};
    use posegauge_shared::wire::{PoseSample, flags};
    const SAMPLES: i64 = 100_000;
    let scratch = Scratch::new("timing-no-alloc");
    let (listen_log, publish_log) = (scratch.path("listen.hlog"), scratch.path("publish.hlog"));
    for hlog in [None, Some(listen_log.as_path())] {
        let mut timing = ListenTiming::new(hlog, 0).expect("timing");
        let mut pacing = [Series::new("pacing_error")];
        let mut log = IntervalLog::create(&publish_log, &mut pacing, 0, "test").expect("log");
        // Samples 100 µs apart on a fake clock: a log rotation every 10 000 samples.
        let allocations = allocations_of(|| {
            for k in 0..SAMPLES {
                let t = k * 100_000;
                let stream = usize::from(k % 10 == 9);
                let mut s = PoseSample::new(k as u64, t, [0.0; 3], [0.0, 0.0, 0.0, 1.0]);
                s.publish_ns = t + 1_000;
                s.flags = if k % 2 == 0 { flags::MONOTONIC_STAMP } else { 0 };
                // Every 1000th sample is stalled by 50 ms: coordinated-omission corrections.
                let received = t + 3_000 + if k % 1000 == 999 { 50_000_000 } else { 0 };
                timing.record_received(&s, received);
                timing.record_updated(stream, &s, false, received, received + 2_000);
                pacing[0].record((k % 7_000) as u64);
                if k % 500 == 0 {
                    timing.tick(received);
                    log.rotate(&mut pacing, t);
                    std::hint::black_box(timing.transport_quantile_ns(0.99));
                }
            }
        });
        assert_eq!(allocations, 0, "allocations while recording {SAMPLES} samples (hlog {hlog:?})");
        let section = timing.section();
        assert_eq!(section.transport.summary.count, SAMPLES as u64);
        assert!(section.inter_arrival.summary.synthetic.is_some_and(|n| n > 0), "the stalls were corrected");
        timing.finish(SAMPLES * 100_000, None).expect("finish");
        log.finish(&mut pacing, SAMPLES * 100_000).expect("finish");
        if let Some(path) = hlog {
            let (intervals, _, _) = read_hlog(path);
            let transport: u64 = intervals.iter().filter(|(t, _)| t == "transport").map(|(_, h)| h.len()).sum();
            assert_eq!(transport, SAMPLES as u64, "every sample reached the log");
            assert!(intervals.iter().filter(|(t, _)| t == "transport").count() >= 2, "a rotation happened");
        }
    }
}
