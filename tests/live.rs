//! End to end over real processes and real iceoryx2 shared memory: `posegauge publish` replays a
//! pair of files as fast as possible without loss, `posegauge listen` evaluates it live, and its
//! final report equals `posegauge eval` on the same files per METRICS.md section 7.

mod common;

use common::compare::{assert_same, json, num};
use common::{Scratch, posegauge, shared_data, unique_topic, wait_or_kill};
use serde_json::Value;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

const HANG_GUARD: Duration = Duration::from_secs(300);

/// Runs eval and the live pair on the same files; returns (batch, live) reports.
fn batch_and_live(name: &str, reference: &Path, estimate: &Path, extra: &[&str]) -> (Value, Value) {
    let scratch = Scratch::new(name);
    let (batch_json, live_json) = (scratch.path("batch.json"), scratch.path("live.json"));
    let status = posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .args(extra)
        .arg("--json")
        .arg(&batch_json)
        .stdout(Stdio::null())
        .status()
        .expect("eval");
    assert!(status.success(), "{name}: eval failed");
    let topic = unique_topic(name);
    let mut listener = posegauge()
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "60"])
        .args(extra.iter().filter(|a| !a.starts_with("--kitti-times") && !a.ends_with("times.txt")))
        .arg("--json")
        .arg(&live_json)
        .stdout(Stdio::null())
        .spawn()
        .expect("listen");
    let mut publisher = posegauge()
        .args(["publish", "--topic", &topic, "--max", "--lossless"])
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .args(extra.iter().filter(|a| a.starts_with("--kitti-times") || a.ends_with("times.txt")))
        .stderr(Stdio::null())
        .spawn()
        .expect("publish");
    let p = wait_or_kill(&mut publisher, HANG_GUARD);
    let l = wait_or_kill(&mut listener, HANG_GUARD);
    assert!(p.is_some_and(|s| s.success()), "{name}: publisher {p:?}");
    assert!(l.is_some_and(|s| s.success()), "{name}: listener {l:?}");
    (json(&batch_json), json(&live_json))
}

#[test]
fn every_real_pair_replayed_live_gives_the_batch_report() {
    let Some(data) = shared_data() else { return };
    let evo = data.join("evo");
    let rpg = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop");
    let mut pairs: Vec<(String, std::path::PathBuf, std::path::PathBuf, Vec<String>)> = Vec::new();
    let fr1 = evo.join("freiburg1_xyz-groundtruth.txt");
    for est in ["rgbdslam", "rgbdslam_drift", "rgbdslam_drift_short", "ORB_kf_mono"] {
        pairs.push((format!("fr1_{est}"), fr1.clone(), evo.join(format!("freiburg1_xyz-{est}.txt")), vec![]));
    }
    pairs.push(("fr2_desk_ORB".into(), evo.join("fr2_desk_groundtruth.txt"), evo.join("fr2_desk_ORB.txt"), vec![]));
    pairs.push((
        "fr2_desk_ORB_kf_mono".into(),
        evo.join("fr2_desk_groundtruth.txt"),
        evo.join("fr2_desk_ORB_kf_mono.txt"),
        vec!["--align".into(), "sim3".into()],
    ));
    pairs.push(("V102_euroc".into(), evo.join("V102_groundtruth.csv"), evo.join("V102.txt"), vec![]));
    for seq in ["MH_04", "V1_02"] {
        let gt = rpg.join(format!("vislam_rp/laptop_vislam_rp_{seq}/stamped_groundtruth.txt"));
        for k in 0..10 {
            pairs.push((
                format!("rp_{seq}_{k}"),
                gt.clone(),
                rpg.join(format!("vislam_rp/laptop_vislam_rp_{seq}/stamped_traj_estimate{k}.txt")),
                vec![],
            ));
            pairs.push((
                format!("ba_{seq}_{k}"),
                gt.clone(),
                rpg.join(format!("vislam_ba/laptop_vislam_ba_{seq}/stamped_ba_estimate{k}.txt")),
                vec![],
            ));
        }
    }
    let times = evo.join("KITTI_00_gt_times.txt").display().to_string();
    for est in ["ORB", "SPTAM"] {
        pairs.push((
            format!("kitti_{est}"),
            evo.join("KITTI_00_gt.txt"),
            evo.join(format!("KITTI_00_{est}.txt")),
            vec!["--kitti-times".into(), times.clone()],
        ));
    }
    assert_eq!(pairs.len(), 49, "every real pair with stamps");
    for (name, reference, estimate, extra) in &pairs {
        let mut extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        extra.extend(["--method", name, "--sequence", "replayed"]);
        let (batch, live) = batch_and_live(name, reference, estimate, &extra);
        assert_same(name, &batch, &live, name.starts_with("kitti"));
        for key in ["method", "sequence"] {
            assert_eq!(live["run"][key], batch["run"][key], "{name}: run.{key} of both paths");
        }
        assert_eq!(live["run"]["method"], name.as_str());
        assert_eq!(live["stream"]["transport"]["complete"], Value::Bool(true), "{name}");
        assert_eq!(num(&live, "stream.transport.estimate.lost"), 0.0, "{name}: lossless replay lost samples");
    }
}

/// `published N reference and M estimate poses` from the publisher's stderr.
fn sent_counts(stderr: &str) -> (f64, f64) {
    let words: Vec<&str> = stderr.split_whitespace().collect();
    let at = words.iter().position(|w| *w == "published").expect("publisher summary");
    (words[at + 1].parse().expect("reference count"), words[at + 4].parse().expect("estimate count"))
}

#[test]
fn a_lossy_replay_against_a_slow_evaluator_counts_exactly_what_it_lost() {
    let scratch = Scratch::new("lossy");
    let live_json = scratch.path("live.json");
    let topic = unique_topic("lossy");
    let mut listener = posegauge()
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "30", "--simulate-load-us", "20"])
        .arg("--json")
        .arg(&live_json)
        .stdout(Stdio::null())
        .spawn()
        .expect("listen");
    let publisher = posegauge()
        .args(["publish", "--topic", &topic, "--max", "--wait-for-evaluator", "--scenario", "corridor"])
        .args(["--duration", "120", "--seed", "3"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("publish");
    let out = publisher.wait_with_output().expect("publisher output");
    assert!(out.status.success(), "publisher: {}", String::from_utf8_lossy(&out.stderr));
    let l = wait_or_kill(&mut listener, HANG_GUARD);
    // Samples were lost: an incomplete stream, exit 3 (issue 12).
    assert_eq!(l.and_then(|s| s.code()), Some(3), "listener {l:?}");
    let (sent_ref, sent_est) = sent_counts(&String::from_utf8_lossy(&out.stderr));
    let live = json(&live_json);
    for (stream, sent) in [("reference", sent_ref), ("estimate", sent_est)] {
        let t = &live["stream"]["transport"][stream];
        let received = num(t, "received");
        let lost = num(t, "lost") + num(t, "missed_before_join");
        assert_eq!(received + lost, sent, "{stream}: received {received} + lost {lost} != sent {sent}");
    }
    assert!(num(&live["stream"]["transport"]["reference"], "lost") > 0.0, "the slow evaluator lost nothing: no test");
    assert_eq!(live["stream"]["transport"]["complete"], Value::Bool(false));
    assert_eq!(live["stream"]["complete"], Value::Bool(false));
    assert_eq!(num(&live, "stream.coverage.reference.lost"), num(&live["stream"]["transport"]["reference"], "lost"));
}
