//! `posegauge publish --scenario NAME --truth FILE`: the JSON list of what the scenario scripted
//! (the faults an evaluator is expected to notice), on the sensor clock; and block-lidar's
//! confidence on the wire.

mod common;

use common::{Scratch, posegauge, unique_topic, wait_or_kill};
use posegauge_publisher::scenario::{
    BLOCK_LIDAR_CONFIDENCE_DELAY_NS, BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS, ScenarioConfig, ScenarioName,
    TruthEvent, block_lidar_degradation_ns, dropout_window_ns, generate, truth_events,
};
use serde_json::Value;
use std::path::Path;
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

const SECOND_NS: i64 = 1_000_000_000;
const HANG_GUARD: Duration = Duration::from_secs(60);

/// `posegauge publish --topic (unique) ARGS`, lossy with no listener, no linger.
fn publish(name: &str, args: &[&str]) -> Output {
    let topic = unique_topic(name);
    posegauge()
        .args(["publish", "--topic", &topic, "--max", "--linger", "0"])
        .args(args)
        .output()
        .expect("posegauge publish")
}

fn read_json(path: &Path) -> Value {
    common::compare::json(path)
}

/// The events of a truth file as `(kind, start_ns, end_ns)`.
fn events(truth: &Value) -> Vec<(String, i64, i64)> {
    truth["events"]
        .as_array()
        .expect("events is an array")
        .iter()
        .map(|e| {
            let keys: Vec<&str> = e.as_object().expect("an event is an object").keys().map(String::as_str).collect();
            assert_eq!(keys.len(), 3, "an event has kind, start_ns and end_ns only: {e}");
            (
                e["kind"].as_str().expect("kind").to_string(),
                e["start_ns"].as_i64().expect("start_ns"),
                e["end_ns"].as_i64().expect("end_ns"),
            )
        })
        .collect()
}

fn as_tuples(events: &[TruthEvent]) -> Vec<(String, i64, i64)> {
    events.iter().map(|e| (e.kind.to_string(), e.start_ns, e.end_ns)).collect()
}

#[test]
fn a_lossy_dropout_publish_writes_its_scripted_gap_and_jump() {
    let scratch = Scratch::new("truth-dropout");
    let file = scratch.path("truth.json");
    let out = publish(
        "truth-dropout",
        &["--scenario", "dropout", "--duration", "60", "--seed", "7", "--truth", file.to_str().expect("utf-8")],
    );
    assert!(out.status.success(), "publish failed: {}", String::from_utf8_lossy(&out.stderr));
    let truth = read_json(&file);
    assert_eq!(truth["scenario"], "dropout");
    assert_eq!(truth["seed"], 7);
    assert_eq!(truth["duration_ns"], 60 * SECOND_NS);

    // The gap as the library scripts it, and the first estimate after it, from the trajectory.
    let cfg = ScenarioConfig::new(ScenarioName::Dropout, 60 * SECOND_NS, 7);
    let scenario = generate(&cfg).expect("scenario");
    let gap = dropout_window_ns(cfg.duration_ns);
    assert_eq!(gap, 24 * SECOND_NS..33 * SECOND_NS);
    let stamps = scenario.estimate.stamps_ns.as_deref().expect("stamps");
    let resume = *stamps.iter().find(|t| **t >= gap.end).expect("an estimate after the gap");
    assert!(resume - gap.end < SECOND_NS / 20 + 300_000, "{resume}");
    let expected = vec![("dropout".to_string(), gap.start, resume), ("jump".to_string(), resume, resume)];
    assert_eq!(events(&truth), expected);
    assert_eq!(as_tuples(&truth_events(&cfg).expect("valid config")), expected);
}

#[test]
fn block_lidar_truth_lists_the_degradation_and_the_late_confidence_drop() {
    let scratch = Scratch::new("truth-block-lidar");
    let file = scratch.path("truth.json");
    let out = publish(
        "truth-block-lidar",
        &["--scenario", "block-lidar", "--duration", "20", "--seed", "3", "--truth", file.to_str().expect("utf-8")],
    );
    assert!(out.status.success(), "publish failed: {}", String::from_utf8_lossy(&out.stderr));
    let truth = read_json(&file);
    assert_eq!(
        (&truth["scenario"], &truth["seed"], &truth["duration_ns"]),
        (&"block-lidar".into(), &3.into(), &(20 * SECOND_NS).into())
    );
    let window = block_lidar_degradation_ns(20 * SECOND_NS);
    assert_eq!(window, 7 * SECOND_NS..12 * SECOND_NS);
    assert_eq!(
        events(&truth),
        vec![
            ("degradation".to_string(), window.start, window.end),
            (
                "confidence_drop".to_string(),
                window.start + BLOCK_LIDAR_CONFIDENCE_DELAY_NS,
                window.end + BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS
            ),
        ]
    );
}

#[test]
fn scenarios_without_scripted_faults_write_no_events_and_smoke_lists_its_bursts() {
    let scratch = Scratch::new("truth-others");
    for name in ["corridor", "multi-floor", "drone", "smoke"] {
        let file = scratch.path(&format!("{name}.json"));
        let out = publish(
            "truth-others",
            &["--scenario", name, "--duration", "27", "--truth", file.to_str().expect("utf-8")],
        );
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        let truth = read_json(&file);
        assert_eq!(truth["scenario"], name);
        assert_eq!(truth["seed"], 1, "the default seed");
        let got = events(&truth);
        if name == "smoke" {
            let burst = |s: i64| ("noise_burst".to_string(), s * SECOND_NS, s * SECOND_NS + 1_500_000_000);
            assert_eq!(got, vec![burst(5), burst(15), burst(25)]);
        } else {
            assert!(got.is_empty(), "{name}: {got:?}");
        }
    }
}

#[test]
fn truth_without_a_scenario_is_a_usage_error() {
    let scratch = Scratch::new("truth-usage");
    let trajectory = scratch.file("poses.tum", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n");
    let file = scratch.path("truth.json");
    for source in [&["--ref"][..], &["--est"], &["--ref", "--est"], &[]] {
        let mut command = posegauge();
        command.args(["publish", "--topic", &unique_topic("truth-usage"), "--max", "--linger", "0"]);
        for flag in source {
            command.arg(flag).arg(&trajectory);
        }
        let out = command.arg("--truth").arg(&file).output().expect("posegauge publish");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{source:?}: {stderr}");
        assert!(stderr.contains("--truth") || stderr.contains("--scenario"), "{source:?}: {stderr}");
        assert!(!stderr.contains("published"), "{source:?}: nothing is published on a usage error: {stderr}");
        assert!(!file.exists(), "{source:?}: nothing is written on a usage error");
    }
}

#[test]
fn block_lidar_estimates_carry_their_confidence_on_the_wire() {
    use posegauge_shared::wire::{self, PoseSample, Stream, flags};

    let topic = unique_topic("truth-confidence");
    let node = wire::create_node("posegauge-test-confidence").expect("node");
    let subscriber = |stream| {
        let channel = wire::pose_channel(&node, &topic, stream).expect("pose channel");
        let subscriber = channel.pubsub.subscriber_builder().create().expect("subscriber");
        (channel, subscriber)
    };
    let (_reference_channel, reference) = subscriber(Stream::Reference);
    let (_estimate_channel, estimate) = subscriber(Stream::Estimate);
    // Paced at 4× so the 1024-sample buffers never fill while this thread drains them.
    let mut publisher = posegauge()
        .args(["publish", "--topic", &topic, "--wait-for-evaluator", "--rate", "4", "--linger", "0"])
        .args(["--scenario", "block-lidar", "--duration", "8", "--seed", "5"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("posegauge publish");

    let mut received: Vec<PoseSample> = Vec::new();
    let (mut reference_ended, mut estimate_ended) = (false, false);
    let start = Instant::now();
    while !(reference_ended && estimate_ended) {
        assert!(start.elapsed() < HANG_GUARD, "no end of stream after {} estimates", received.len());
        while let Some(sample) = reference.receive().expect("receive") {
            reference_ended |= sample.payload().flags & flags::END_OF_STREAM != 0;
        }
        while let Some(sample) = estimate.receive().expect("receive") {
            let s = *sample.payload();
            if s.flags & flags::END_OF_STREAM != 0 {
                estimate_ended = true;
            } else {
                received.push(s);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let status = wait_or_kill(&mut publisher, HANG_GUARD).expect("publish exits");
    assert!(status.success(), "publish failed");

    let scenario = generate(&ScenarioConfig::new(ScenarioName::BlockLidar, 8 * SECOND_NS, 5)).expect("scenario");
    let confidence = scenario.estimate_confidence.expect("block-lidar has a confidence");
    assert_eq!(received.len(), scenario.estimate.len(), "every estimate arrived (paced, buffers drained)");
    for (k, s) in received.iter().enumerate() {
        assert_eq!(s.sequence, k as u64);
        assert_ne!(s.flags & flags::HAS_CONFIDENCE, 0, "estimate {k} has no confidence");
        assert_eq!(s.confidence.to_bits(), confidence[k].to_bits(), "estimate {k}");
    }
    assert!(received.iter().any(|s| s.confidence < 0.5) && received.iter().any(|s| s.confidence > 0.9));
}
