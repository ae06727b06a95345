//! Health rules against scenarios whose faults are scripted (`publish --truth`): every scripted
//! fault is raised within 1 s of stream time after its onset and cleared within 1 s after its
//! end; the clean scenarios raise nothing at the default thresholds.
//!
//! The in-process runs feed the stream engine and the health monitor as `listen` does (both
//! streams merged by stamp, the decided pairs and knots handed over after every sample, a tick
//! every 100 ms), with the stamps as the clock: a real-time replay. The end-to-end tests run the
//! same through `publish` and `listen` as processes.

mod common;

use common::compare::json;
use posegauge_evaluator::eval::EvalOptions;
use posegauge_evaluator::health::{FailureAwareness, HealthConfig, HealthMonitor, HealthSection};
use posegauge_evaluator::stream::StreamEngine;
use posegauge_publisher::scenario::{ScenarioConfig, ScenarioName, generate};
use posegauge_shared::Trajectory;

/// Runs `reference` and `estimate` through the engine and a health monitor as `listen` would.
fn run(
    reference: &Trajectory,
    estimate: &Trajectory,
    confidence: Option<&[f64]>,
) -> (HealthSection, Option<FailureAwareness>) {
    let opts = EvalOptions::default();
    let mut engine = StreamEngine::new(&opts).expect("engine");
    engine.enable_tap();
    let mut health = HealthMonitor::new(&HealthConfig::default(), opts.robustness.kappa);
    let (rs, es) = (reference.stamps_ns.as_deref().expect("stamps"), estimate.stamps_ns.as_deref().expect("stamps"));
    let (mut i, mut j) = (0, 0);
    let mut next_tick = i64::MIN;
    while i < rs.len() || j < es.len() {
        let take_reference = j == es.len() || (i < rs.len() && rs[i] <= es[j]);
        let now = if take_reference { rs[i] } else { es[j] };
        if take_reference {
            engine.push_reference(rs[i], &reference.poses[i]);
            health.on_reference(rs[i], now);
            i += 1;
        } else {
            engine.push_estimate(es[j], &estimate.poses[j]);
            health.on_estimate(es[j], &estimate.poses[j], confidence.map(|c| c[j]), false, now);
            j += 1;
        }
        health.take_decided(&mut engine, now);
        if now >= next_tick {
            next_tick = now + 100_000_000;
            health.tick(now);
        }
    }
    health.set_reference_ended(true);
    health.set_estimate_ended(true);
    health.finish()
}

/// The seeds to try: five by default, `POSEGAUGE_HEALTH_SEEDS=N` for seeds 0..N (a deeper sweep).
fn seeds() -> Vec<u64> {
    match std::env::var("POSEGAUGE_HEALTH_SEEDS").ok().and_then(|v| v.parse::<u64>().ok()) {
        Some(n) => (0..n).collect(),
        None => vec![1, 2, 3, 7, 99],
    }
}

fn scenario(name: ScenarioName, seconds: i64, seed: u64) -> (HealthSection, Option<FailureAwareness>) {
    let s = generate(&ScenarioConfig::new(name, seconds * 1_000_000_000, seed)).expect("scenario");
    run(&s.reference, &s.estimate, None)
}

fn worst(section: &HealthSection) -> String {
    section
        .summary
        .rules
        .iter()
        .map(|r| format!("{}={}", r.rule, r.worst_value.map_or("-".into(), |v| format!("{v:.3}"))))
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn the_clean_scenarios_raise_no_alarm_at_the_default_thresholds() {
    for name in [ScenarioName::Corridor, ScenarioName::MultiFloor, ScenarioName::Drone] {
        for seed in seeds() {
            for seconds in [20, 60, 300] {
                let (section, _) = scenario(name, seconds, seed);
                assert!(
                    section.events.is_empty(),
                    "{name} seed {seed}, {seconds} s: {:?}\n{}",
                    section.events,
                    worst(&section)
                );
            }
        }
    }
}

/// Every scripted fault is raised within 1 s of its onset, and every episode raised during it is
/// cleared within 1 s of its end; nothing is raised outside the faults. The estimator's own
/// confidence drop is judged by the `confidence` rule alone, the faults by every other rule.
fn assert_faults_raised_and_cleared(name: ScenarioName, seed: u64, seconds: i64) -> Option<FailureAwareness> {
    let s = generate(&ScenarioConfig::new(name, seconds * 1_000_000_000, seed)).expect("scenario");
    let (section, awareness) = run(&s.reference, &s.estimate, s.estimate_confidence.as_deref());
    let second = 1_000_000_000;
    assert!(s.events.iter().any(|e| e.kind != "confidence_drop"), "{name}: no scripted fault");
    let judges = |fault: &str, rule: &str| (fault == "confidence_drop") == (rule == "confidence");
    for fault in &s.events {
        let mine: Vec<_> = section.events.iter().filter(|e| judges(fault.kind, e.rule)).collect();
        let raised = mine.iter().any(|e| e.raised_ns >= fault.start_ns && e.raised_ns <= fault.start_ns + second);
        assert!(raised, "{name} seed {seed}: {fault:?} not raised within 1 s:\n{:#?}", section.events);
        for e in mine.iter().filter(|e| e.raised_ns >= fault.start_ns && e.raised_ns <= fault.end_ns + second) {
            let cleared = e.cleared_ns.is_some_and(|c| c <= fault.end_ns + second);
            assert!(cleared, "{name} seed {seed}: {e:?} raised during {fault:?} not cleared within 1 s of its end");
        }
    }
    for e in &section.events {
        let explained = s
            .events
            .iter()
            .any(|f| judges(f.kind, e.rule) && e.raised_ns >= f.start_ns && e.raised_ns <= f.end_ns + second);
        assert!(explained, "{name} seed {seed}: {e:?} outside every scripted fault {:?}", s.events);
    }
    awareness
}

#[test]
fn every_dropout_and_its_resume_jump_are_raised_and_cleared_within_a_second() {
    for seed in seeds() {
        for seconds in [20, 60, 300] {
            assert_faults_raised_and_cleared(ScenarioName::Dropout, seed, seconds);
        }
    }
}

#[test]
fn block_lidar_degradation_is_raised_and_the_estimators_awareness_measured() {
    for seed in seeds() {
        for seconds in [20, 60, 300] {
            let awareness = assert_faults_raised_and_cleared(ScenarioName::BlockLidar, seed, seconds)
                .expect("block-lidar sends confidence: failure_awareness");
            assert_eq!(awareness.degradations.len(), 1, "{awareness:#?}");
            assert_eq!(awareness.missed_failures, 0);
            assert_eq!(awareness.false_self_alarms, 0, "{awareness:#?}");
            let delay = awareness.detection_delay_s.expect("detected");
            let scripted = posegauge_publisher::scenario::BLOCK_LIDAR_CONFIDENCE_DELAY_NS as f64 * 1e-9;
            assert!(
                (delay - scripted).abs() <= 0.2,
                "seed {seed} {seconds} s: detection delay {delay} vs {scripted}: {awareness:#?}"
            );
            let r = awareness.confidence_error_correlation.expect("correlation");
            assert!(r < -0.5, "confidence and drift should anti-correlate: {r}");
        }
    }
}

/// The same through real processes: `publish --scenario dropout --max --lossless --truth` into
/// `listen`, with `posegauge monitor --exit-on error` attached: the report's `health.events`
/// raise the scripted dropout and jump within 1 s, and the monitor exits 4.
#[test]
fn a_live_dropout_run_raises_its_faults_and_a_monitor_exits_4_on_error() {
    use common::{Scratch, posegauge, unique_topic, wait_or_kill};
    use std::process::Stdio;
    use std::time::Duration;
    let scratch = Scratch::new("health-live");
    let topic = unique_topic("health-live");
    let (report, truth, lines) = (scratch.path("live.json"), scratch.path("truth.json"), scratch.path("monitor.jsonl"));
    let mut monitor = posegauge()
        .args(["monitor", "--topic", &topic, "--exit-on", "error", "--idle-timeout", "60", "--json-lines"])
        .arg(&lines)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("monitor");
    let mut listener = listen(&topic, &report);
    let status = posegauge()
        .args(["publish", "--topic", &topic, "--scenario", "dropout", "--duration", "40", "--seed", "5"])
        .args(["--max", "--lossless", "--truth"])
        .arg(&truth)
        .stderr(Stdio::null())
        .status()
        .expect("publish");
    assert!(status.success(), "publish {status}");
    let l = wait_or_kill(&mut listener, Duration::from_secs(120));
    assert!(l.is_some_and(|s| s.success()), "listen {l:?}");
    let m = wait_or_kill(&mut monitor, Duration::from_secs(120));
    assert_eq!(m.and_then(|s| s.code()), Some(4), "monitor --exit-on error on a dropout run");
    let (report, truth) = (json(&report), json(&truth));
    let events = report["health"]["events"].as_array().expect("health.events");
    for fault in truth["events"].as_array().expect("truth events") {
        let start = fault["start_ns"].as_i64().expect("start_ns");
        let raised =
            events.iter().any(|e| e["raised_ns"].as_i64().is_some_and(|r| r >= start && r <= start + 1_000_000_000));
        assert!(raised, "{fault} not raised within 1 s: {events:#?}");
    }
    assert_eq!(report["health"]["summary"]["max_level"], "error");
    let lines = std::fs::read_to_string(&lines).expect("monitor lines");
    assert!(lines.lines().any(|l| l.contains("\"type\":\"health\"") && l.contains("\"level\":\"error\"")), "{lines}");
}

/// `posegauge listen` on `topic` writing its report to `report`.
fn listen(topic: &str, report: &std::path::Path) -> std::process::Child {
    common::posegauge()
        .args(["listen", "--topic", topic, "--quiet", "--idle-timeout", "60", "--json"])
        .arg(report)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("listen")
}

/// Bad health settings are refused before anything is opened, naming the key (exit 2).
#[test]
fn bad_health_settings_are_usage_errors_naming_the_key() {
    use common::{Scratch, posegauge, unique_topic};
    let scratch = Scratch::new("health-bad-settings");
    let file = scratch.file("health.toml", "window_s = 5\n[drift_translaton]\nwarn = 0.3\n");
    let topic = unique_topic("health-bad");
    let cases: [(Vec<String>, &str); 4] = [
        (vec!["--health-set".into(), "speed.warm=3".into()], "unknown health setting \"speed.warm\""),
        (vec!["--health-set".into(), "confidence.error=0.9".into()], "confidence.error"),
        (vec!["--health".into(), file.display().to_string()], "drift_translaton"),
        (vec!["--max-speed=-1".into()], "max_speed"),
    ];
    for (args, needle) in cases {
        let out = posegauge().args(["listen", "--topic", &topic, "--quiet"]).args(&args).output().expect("listen");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

/// A clean scenario through real processes, replayed as fast as the evaluator takes it (the
/// transport latency then includes its backlog): no alarm.
#[test]
fn a_clean_scenario_replayed_live_at_full_speed_raises_no_alarm() {
    use common::{Scratch, posegauge, unique_topic, wait_or_kill};
    use std::process::Stdio;
    use std::time::Duration;
    let scratch = Scratch::new("health-live-clean");
    let topic = unique_topic("health-live-clean");
    let report = scratch.path("live.json");
    let mut listener = listen(&topic, &report);
    let status = posegauge()
        .args(["publish", "--topic", &topic, "--scenario", "drone", "--duration", "60", "--seed", "13"])
        .args(["--max", "--lossless"])
        .stderr(Stdio::null())
        .status()
        .expect("publish");
    assert!(status.success(), "publish {status}");
    let l = wait_or_kill(&mut listener, Duration::from_secs(120));
    assert!(l.is_some_and(|s| s.success()), "listen {l:?}");
    let report = json(&report);
    assert_eq!(report["health"]["events"], serde_json::json!([]), "{:#}", report["health"]["summary"]);
    assert_eq!(report["failure_awareness"], serde_json::Value::Null);
}
