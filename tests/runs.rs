//! `posegauge eval` over many runs: folder expansion, each run equal to its single-run report,
//! the aggregate, failed runs, and the `run` names of every report.

mod common;

use common::{Scratch, posegauge, rel, shared_data};
use serde_json::Value;
use std::path::{Path, PathBuf};

const MH04: &str = "rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04";

fn json_of(cmd: &mut std::process::Command) -> Value {
    let out = cmd.output().expect("run posegauge");
    assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
    common::compare::parse(&String::from_utf8_lossy(&out.stdout), "json on stdout")
}

fn eval(reference: &Path, estimates: &[PathBuf]) -> std::process::Command {
    let mut cmd = posegauge();
    cmd.arg("eval").arg("--ref").arg(reference);
    for e in estimates {
        cmd.arg("--est").arg(e);
    }
    cmd.args(["--json", "-"]);
    cmd
}

#[test]
fn a_folder_of_trials_is_every_trajectory_in_it_in_natural_order_without_the_reference() {
    let Some(data) = shared_data() else { return };
    let folder = data.join(MH04);
    let gt = folder.join("stamped_groundtruth.txt");
    let doc = json_of(&mut eval(&gt, std::slice::from_ref(&folder)));
    assert_eq!(doc["schema"], "posegauge.runs/1");
    let runs = doc["runs"].as_array().expect("runs");
    let estimates: Vec<&str> = runs.iter().map(|r| r["run"]["estimate"].as_str().expect("estimate")).collect();
    let expected: Vec<String> =
        (0..10).map(|k| folder.join(format!("stamped_traj_estimate{k}.txt")).display().to_string()).collect();
    assert_eq!(estimates, expected, "eval_cfg.yaml and the reference are not runs; 0..9 in order");
    for r in runs {
        assert_eq!(r["run"]["sequence"], "laptop_vislam_rp_MH_04", "default sequence: the reference's folder");
        assert_eq!(r["run"]["reference"], gt.display().to_string());
    }
    for r in runs {
        assert_eq!(r["run"]["method"], "laptop_vislam_rp_MH_04", "default method of a folder's trials: the folder");
    }
    assert_eq!(doc["aggregate"]["method"], "laptop_vislam_rp_MH_04");
    // Files given one by one keep their stems.
    let two: Vec<PathBuf> = (0..2).map(|k| folder.join(format!("stamped_traj_estimate{k}.txt"))).collect();
    let doc = json_of(&mut eval(&gt, &two));
    assert_eq!(doc["runs"][1]["run"]["method"], "stamped_traj_estimate1", "default method: the estimate's stem");
}

#[test]
fn each_run_equals_its_single_run_report_and_the_aggregate_is_their_mean_and_population_std() {
    let Some(data) = shared_data() else { return };
    let folder = data.join(MH04);
    let gt = folder.join("stamped_groundtruth.txt");
    let estimates: Vec<PathBuf> =
        [7, 2, 9].iter().map(|k| folder.join(format!("stamped_traj_estimate{k}.txt"))).collect();
    let doc = json_of(eval(&gt, &estimates).args(["--method", "vio", "--jobs", "2"]));
    let runs = doc["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 3);
    let mut singles = Vec::new();
    for (run, est) in runs.iter().zip(&estimates) {
        let single = json_of(eval(&gt, std::slice::from_ref(est)).args(["--method", "vio"]));
        assert_eq!(run, &single, "{}: the many-run report equals the single-run one", est.display());
        singles.push(single);
    }
    let agg = &doc["aggregate"];
    assert_eq!((agg["runs"].as_u64(), agg["failed"].as_u64()), (Some(3), Some(0)));
    assert_eq!(agg["method"], "vio");
    assert_eq!(agg["sequence"], "laptop_vislam_rp_MH_04");
    let metrics = [
        ("ape_translation_rmse_m", "/ape/translation_m/rmse"),
        ("ape_rotation_rmse_deg", "/ape/rotation_deg/rmse"),
        ("rpe_translation_rmse_m", "/rpe/translation_m/rmse"),
        ("rpe_rotation_rmse_deg", "/rpe/rotation_deg/rmse"),
        ("r_p", "/robustness/r_p"),
        ("r_r", "/robustness/r_r"),
    ];
    for (name, pointer) in metrics {
        let v: Vec<f64> = singles.iter().map(|s| s.pointer(pointer).and_then(Value::as_f64).expect(pointer)).collect();
        let mean = v.iter().sum::<f64>() / 3.0;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 3.0).sqrt();
        let m = &agg["metrics"][name];
        assert!(rel(m["mean"].as_f64().expect("mean"), mean) < 1e-15, "{name} mean");
        assert!(rel(m["std"].as_f64().expect("std"), std) < 1e-12, "{name} std");
        assert_eq!(m["min"].as_f64(), v.iter().copied().reduce(f64::min), "{name} min");
        assert_eq!(m["max"].as_f64(), v.iter().copied().reduce(f64::max), "{name} max");
        assert_eq!(m["count"], 3);
    }
}

#[test]
fn a_failed_run_is_listed_the_others_are_reported_and_the_exit_status_says_so() {
    let Some(data) = shared_data() else { return };
    let s = Scratch::new("runs-failed");
    let folder = data.join(MH04);
    let gt = folder.join("stamped_groundtruth.txt");
    let bad = s.file("broken.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 zero 0 0 0 1\n");
    let far = s.file("far.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n");
    let good = folder.join("stamped_traj_estimate0.txt");
    let json = s.path("runs.json");
    let out = posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(&gt)
        .args([
            "--est".as_ref(),
            bad.as_os_str(),
            "--est".as_ref(),
            good.as_os_str(),
            "--est".as_ref(),
            far.as_os_str(),
        ])
        .arg("--json")
        .arg(&json)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("2 of 3 runs failed") && err.contains("broken.txt:2:4"), "{err}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("stamped_traj_estimate0") && stdout.contains("aggregate over 1 of 3 runs"), "{stdout}");
    let doc: Value = common::compare::json(&json);
    assert_eq!(doc["runs"].as_array().map(Vec::len), Some(1));
    let failed = doc["failed"].as_array().expect("failed");
    assert_eq!(failed.len(), 2);
    assert!(failed[0]["error"].as_str().is_some_and(|e| e.contains("broken.txt:2:4")), "{failed:?}");
    assert!(failed[1]["error"].as_str().is_some_and(|e| e.contains("no estimate pose matched")), "{failed:?}");
    assert_eq!(failed[1]["method"], "far");
    assert_eq!(doc["aggregate"]["failed"], 2);
}

#[test]
fn single_reports_carry_the_run_names_given_or_their_defaults() {
    let Some(data) = shared_data() else { return };
    let gt = data.join("evo/fr2_desk_groundtruth.txt");
    let est = data.join("evo/fr2_desk_ORB.txt");
    let report = json_of(&mut eval(&gt, std::slice::from_ref(&est)));
    assert_eq!(report["schema"], "posegauge.report/1");
    assert_eq!(report["run"]["method"], "fr2_desk_ORB");
    assert_eq!(report["run"]["sequence"], "evo");
    let named = json_of(eval(&gt, &[est]).args(["--method", "ORB-SLAM2", "--sequence", "fr2/desk"]));
    assert_eq!(named["run"]["method"], "ORB-SLAM2");
    assert_eq!(named["run"]["sequence"], "fr2/desk");
}

#[test]
fn many_runs_piped_print_no_progress_bar() {
    let Some(data) = shared_data() else { return };
    let folder = data.join(MH04);
    let out = posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(folder.join("stamped_groundtruth.txt"))
        .arg("--est")
        .arg(&folder)
        .output()
        .expect("run");
    assert!(out.status.success());
    // The runs' warnings (their world frames differ: a frame warning each) are lines of their own.
    let stderr = String::from_utf8_lossy(&out.stderr);
    let other: Vec<&str> = stderr.lines().filter(|l| !l.starts_with("posegauge: warning: ")).collect();
    assert!(other.is_empty(), "stderr is not a terminal, yet it got: {other:?}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.lines().filter(|l| l.starts_with("stamped_traj_estimate")).count(), 10, "{stdout}");
}

#[test]
fn an_empty_estimate_folder_is_bad_input() {
    let Some(data) = shared_data() else { return };
    let s = Scratch::new("runs-empty");
    s.file("notes.yaml", "a: 1\n");
    let out = posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(data.join(MH04).join("stamped_groundtruth.txt"))
        .arg("--est")
        .arg(&s.0)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("holds no trajectory file"));
}
