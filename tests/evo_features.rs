//! evo's everyday options on `posegauge eval`: `--t-start/--t-end` (evo's `--t_start/--t_end`),
//! `--save-errors` (`--save_results`) and `--save-aligned` (`--save_as_tum`).

mod common;

use serde_json::Value;
use std::path::Path;

/// A TUM stamp as exact nanoseconds (the file's decimal digits, no float rounding).
fn stamp_ns(token: &str) -> i64 {
    let (s, frac) = token.split_once('.').unwrap_or((token, ""));
    let frac = format!("{frac:0<9}");
    s.parse::<i64>().expect("seconds") * 1_000_000_000 + frac[..9].parse::<i64>().expect("fraction")
}

/// The pose lines of a TUM file whose stamp passes `keep`.
fn tum_lines_where(path: &Path, keep: impl Fn(i64) -> bool) -> String {
    let text = std::fs::read_to_string(path).expect("read");
    let mut out = String::new();
    for line in text.lines() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        if keep(stamp_ns(t.split_whitespace().next().expect("stamp"))) {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

fn first_stamp_ns(path: &Path) -> i64 {
    let text = std::fs::read_to_string(path).expect("read");
    let line = text.lines().find(|l| !l.trim().is_empty() && !l.starts_with('#')).expect("a pose");
    stamp_ns(line.split_whitespace().next().expect("stamp"))
}

fn eval_json(args: &[&std::ffi::OsStr]) -> Value {
    let out = common::posegauge().arg("eval").args(args).args(["--json", "-"]).output().expect("run eval");
    assert!(out.status.success(), "eval {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    common::compare::parse(&String::from_utf8_lossy(&out.stdout), "eval report")
}

/// The numbers of a report that the window changes (its `run` names the files, which differ).
fn metrics(report: &Value) -> Value {
    let mut v = report.clone();
    v.as_object_mut().expect("object").remove("run");
    v
}

#[test]
fn t_start_and_t_end_equal_evaluating_files_cut_to_the_window() {
    let Some(data) = common::shared_data() else { return };
    let dir = common::Scratch::new("t-start-end");
    let reference = data.join("evo/freiburg1_xyz-groundtruth.txt");
    let estimate = data.join("evo/freiburg1_xyz-rgbdslam.txt");
    let first = first_stamp_ns(&reference);
    for (start, end, offset) in [(5.0, 20.0, 0.0), (2.5, 11.25, 0.0), (7.0, 30.0, -0.02)] {
        let (from, to) = (first + (start * 1e9) as i64, first + (end * 1e9) as i64);
        let offset_ns = (offset * 1e9_f64).round() as i64;
        let cut_ref = dir.file("ref.txt", &tum_lines_where(&reference, |t| (from..=to).contains(&t)));
        let cut_est = dir.file("est.txt", &tum_lines_where(&estimate, |t| (from..=to).contains(&(t + offset_ns))));
        let offset_arg = format!("--t-offset={offset}");
        let windowed = eval_json(&[
            "--ref".as_ref(),
            reference.as_os_str(),
            "--est".as_ref(),
            estimate.as_os_str(),
            "--t-start".as_ref(),
            start.to_string().as_ref(),
            "--t-end".as_ref(),
            end.to_string().as_ref(),
            offset_arg.as_ref(),
        ]);
        let cut = eval_json(&[
            "--ref".as_ref(),
            cut_ref.as_os_str(),
            "--est".as_ref(),
            cut_est.as_os_str(),
            offset_arg.as_ref(),
        ]);
        assert_eq!(
            metrics(&windowed)["ape"],
            metrics(&cut)["ape"],
            "window [{start}, {end}] s, offset {offset} s: APE differs from the cut files"
        );
        assert_eq!(metrics(&windowed)["rpe"], metrics(&cut)["rpe"], "window [{start}, {end}] s: RPE differs");
        assert_eq!(windowed["association"]["matched"], cut["association"]["matched"]);
        assert_eq!(windowed["association"]["t_start_s"].as_f64(), Some(start), "the window is in the report");
        assert_eq!(windowed["association"]["t_end_s"].as_f64(), Some(end));
        assert!(cut["association"]["t_start_s"].is_null());
        let whole = eval_json(&["--ref".as_ref(), reference.as_os_str(), "--est".as_ref(), estimate.as_os_str()]);
        assert!(
            windowed["association"]["matched"].as_u64() < whole["association"]["matched"].as_u64(),
            "the window evaluated fewer pairs than the whole run"
        );
    }
}

#[test]
fn a_window_that_holds_nothing_is_bad_input_with_the_span() {
    let Some(data) = common::shared_data() else { return };
    let reference = data.join("evo/freiburg1_xyz-groundtruth.txt");
    let estimate = data.join("evo/freiburg1_xyz-rgbdslam.txt");
    let run = |extra: &[&str]| {
        let out = common::posegauge()
            .arg("eval")
            .arg("--ref")
            .arg(&reference)
            .arg("--est")
            .arg(&estimate)
            .args(extra)
            .output()
            .expect("run eval");
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, err) = run(&["--t-start", "100"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains(
            "no reference pose from 100 s on after the reference's first stamp: the reference spans 30.0896 s"
        ),
        "{err}"
    );
    let (code, err) = run(&["--t-start", "10", "--t-end", "5"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--t-end 5 s is not after --t-start 10 s"), "{err}");
}

#[test]
fn save_errors_holds_every_value_behind_the_report() {
    let Some(data) = common::shared_data() else { return };
    let dir = common::Scratch::new("save-errors");
    let reference = data.join("evo/fr2_desk_groundtruth.txt");
    let estimate = data.join("evo/fr2_desk_ORB.txt");
    let csv = dir.path("errors.csv");
    let report = eval_json(&[
        "--ref".as_ref(),
        reference.as_os_str(),
        "--est".as_ref(),
        estimate.as_os_str(),
        "--save-errors".as_ref(),
        csv.as_os_str(),
        "--delta".as_ref(),
        "1".as_ref(),
        "--delta-unit".as_ref(),
        "seconds".as_ref(),
    ]);
    let text = std::fs::read_to_string(&csv).expect("errors.csv written");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("metric,start,end,translation_m,rotation_deg"));
    let (mut ape, mut rpe) = (Vec::new(), Vec::new());
    let est_stamps: std::collections::HashSet<i64> = tum_lines_where(&estimate, |_| true)
        .lines()
        .map(|l| stamp_ns(l.split_whitespace().next().expect("stamp")))
        .collect();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 5, "{line}");
        let t: f64 = f[3].parse().expect("translation");
        let r: f64 = f[4].parse().expect("rotation");
        assert!(est_stamps.contains(&stamp_ns(f[1])), "start {} is not an estimate stamp", f[1]);
        match f[0] {
            "ape" => {
                assert!(f[2].is_empty(), "{line}");
                ape.push((t, r));
            }
            "rpe" => {
                let (a, b) = (stamp_ns(f[1]), stamp_ns(f[2]));
                assert!(b - a >= 1_000_000_000, "an RPE pair of a 1 s delta spans {} ns", b - a);
                rpe.push((t, r));
            }
            other => panic!("unknown metric {other}"),
        }
    }
    let rmse = |v: &[(f64, f64)], k: usize| {
        (v.iter().map(|p| if k == 0 { p.0 * p.0 } else { p.1 * p.1 }).sum::<f64>() / v.len() as f64).sqrt()
    };
    let close = |a: f64, b: &Value| (a - b.as_f64().expect("number")).abs() <= 1e-12 * a.abs().max(1.0);
    assert_eq!(ape.len() as u64, report["association"]["matched"].as_u64().expect("matched"));
    assert!(close(rmse(&ape, 0), &report["ape"]["translation_m"]["rmse"]));
    assert!(close(rmse(&ape, 1), &report["ape"]["rotation_deg"]["rmse"]));
    assert_eq!(rpe.len() as u64, report["rpe"]["translation_m"]["count"].as_u64().expect("count"));
    assert!(close(rmse(&rpe, 0), &report["rpe"]["translation_m"]["rmse"]));
    assert!(close(rmse(&rpe, 1), &report["rpe"]["rotation_deg"]["rmse"]));
}

#[test]
fn save_aligned_writes_the_estimate_that_the_report_scored_in_its_own_format() {
    let Some(data) = common::shared_data() else { return };
    let dir = common::Scratch::new("save-aligned");
    for (reference, estimate, file, header) in [
        ("evo/freiburg1_xyz-groundtruth.txt", "evo/freiburg1_xyz-rgbdslam.txt", "aligned.txt", "# timestamp"),
        ("evo/V102.txt", "evo/V102_groundtruth.csv", "aligned.csv", "#timestamp [ns]"),
    ] {
        let (reference, estimate, out) = (data.join(reference), data.join(estimate), dir.path(file));
        let first = eval_json(&[
            "--ref".as_ref(),
            reference.as_os_str(),
            "--est".as_ref(),
            estimate.as_os_str(),
            "--save-aligned".as_ref(),
            out.as_os_str(),
        ]);
        let text = std::fs::read_to_string(&out).expect("aligned file written");
        assert!(text.starts_with(header), "{file} does not start with {header:?}");
        // Evaluated again without alignment, the saved file gives the aligned errors.
        let again = eval_json(&[
            "--ref".as_ref(),
            reference.as_os_str(),
            "--est".as_ref(),
            out.as_os_str(),
            "--align".as_ref(),
            "none".as_ref(),
        ]);
        assert_eq!(again["association"]["matched"], first["association"]["matched"], "{file}");
        for key in ["rmse", "mean", "max"] {
            let a = first["ape"]["translation_m"][key].as_f64().expect("number");
            let b = again["ape"]["translation_m"][key].as_f64().expect("number");
            assert!(common::rel(b, a) <= 1e-9, "{file}: APE {key} {b} against {a} before saving");
        }
    }
}

#[test]
fn several_runs_save_one_file_each_into_the_folder() {
    let Some(data) = common::shared_data() else { return };
    let dir = common::Scratch::new("save-several");
    let runs = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04");
    let reference = runs.join("stamped_groundtruth.txt");
    let (errors, aligned) = (dir.path("errors"), dir.path("aligned"));
    let doc = eval_json(&[
        "--ref".as_ref(),
        reference.as_os_str(),
        "--est".as_ref(),
        runs.as_os_str(),
        "--save-errors".as_ref(),
        errors.as_os_str(),
        "--save-aligned".as_ref(),
        aligned.as_os_str(),
    ]);
    let n = doc["runs"].as_array().expect("runs").len();
    assert!(n >= 10, "{n} runs");
    let count = |d: &Path, suffix: &str| {
        std::fs::read_dir(d)
            .expect("folder")
            .filter(|e| e.as_ref().is_ok_and(|e| e.file_name().to_string_lossy().ends_with(suffix)))
            .count()
    };
    assert_eq!(count(&errors, "_errors.csv"), n);
    assert_eq!(count(&aligned, "_aligned.txt"), n);
}
