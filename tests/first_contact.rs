//! What a new user hits in the first hour of `posegauge eval` (issue 12, the batch report): a
//! robustness metric that cannot be computed never sinks APE/RPE, world frames apart are said,
//! likely input mistakes are `warnings[]` and stderr lines, an RPE delta or drift length with no
//! pair is bad input, and the text says what it means. Each test runs the real binary.

mod common;

use common::Scratch;
use serde_json::Value;
use std::path::{Path, PathBuf};

struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Run {
    fn describe(&self) -> String {
        format!("status {:?}\n--- stdout\n{}\n--- stderr\n{}", self.code, self.stdout, self.stderr)
    }

    fn ok(self) -> Self {
        assert_eq!(self.code, Some(0), "{}", self.describe());
        self
    }

    fn json(&self) -> Value {
        common::compare::parse(&self.stdout, &self.describe())
    }
}

fn eval(reference: &Path, estimate: &Path, extra: &[&str]) -> Run {
    let out = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .args(extra)
        .output()
        .expect("run posegauge");
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn evo(data: &Path, name: &str) -> PathBuf {
    data.join("evo").join(name)
}

/// A TUM file's data rows, each mapped by `f` from its columns.
fn rewrite_tum(path: &Path, f: impl Fn(&[f64]) -> Option<Vec<f64>>) -> String {
    let text = std::fs::read_to_string(path).expect("read");
    let mut out = String::new();
    for line in text.lines() {
        if line.trim_start().starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let cols: Vec<f64> = line.split_whitespace().map(|c| c.parse().expect("number")).collect();
        if let Some(row) = f(&cols) {
            let row: Vec<String> = row.iter().map(|v| format!("{v:.9}")).collect();
            out.push_str(&row.join(" "));
            out.push('\n');
        }
    }
    out
}

/// A smooth non-planar path at `hz` for `seconds`, `radius` metres: `t x y z qx qy qz qw`.
fn helix(hz: f64, seconds: f64, radius: f64) -> String {
    let mut out = String::new();
    let n = (hz * seconds) as usize;
    for k in 0..=n {
        let t = k as f64 / hz;
        let a = 0.3 * t;
        let (s, c) = (0.5 * a).sin_cos();
        out.push_str(&format!(
            "{:.6} {:.9} {:.9} {:.9} 0 0 {s:.9} {c:.9}\n",
            1000.0 + t,
            radius * a.cos(),
            radius * a.sin(),
            0.05 * radius * (2.0 * a).sin()
        ));
    }
    out
}

#[test]
fn a_sparse_reference_still_gives_ape_and_rpe_and_robustness_names_the_knot_flags_that_work() {
    let s = Scratch::new("fc_sparse_reference");
    // A 2 Hz ground truth against a 30 Hz estimate.
    let reference = s.file("gt_2hz.txt", &helix(2.0, 60.0, 3.0));
    let estimate = s.file("est.txt", &helix(30.0, 60.0, 3.0));
    let run = eval(&reference, &estimate, &["--max-dt", "0.02"]).ok();
    assert!(run.stdout.contains("APE") && run.stdout.contains("RPE"), "{}", run.describe());
    let line = run.stdout.lines().find(|l| l.starts_with("robustness")).expect("robustness line");
    assert!(line.starts_with("robustness   not computed: the reference has no valid velocity sample"), "{line}");
    assert!(line.contains("; --knot-spacing ") && line.contains(" --knot-max-gap "), "{line}");

    let json = eval(&reference, &estimate, &["--max-dt", "0.02", "--json", "-"]).ok().json();
    assert!(json["ape"]["translation_m"]["rmse"].is_number(), "{json}");
    let rb = &json["robustness"];
    assert_eq!(rb["computed"], false, "{rb}");
    assert!(rb["reason"].as_str().unwrap().contains("up to 0.500 s apart"), "{rb}");
    let fix = rb["fix"].as_str().expect("a fix");
    // The flags it names work.
    let words: Vec<&str> = fix.split_whitespace().collect();
    let value = |flag: &str| words[words.iter().position(|w| *w == flag).expect(flag) + 1];
    let fixed = eval(
        &reference,
        &estimate,
        &[
            "--max-dt",
            "0.02",
            "--knot-spacing",
            value("--knot-spacing"),
            "--knot-max-gap",
            value("--knot-max-gap"),
            "--json",
            "-",
        ],
    )
    .ok()
    .json();
    assert_eq!(fixed["robustness"]["computed"], true, "{}", fixed["robustness"]);
    assert!(fixed["robustness"]["r_p"].is_number());
}

#[test]
fn georeferenced_tum_at_0_7_hz_is_evaluated_instead_of_failing() {
    let Some(data) = common::shared_data() else { return };
    let geo = evo(&data, "georeferenced.tum");
    let json = eval(&geo, &geo, &["--json", "-"]).ok().json();
    assert_eq!(json["rpe"]["translation_m"]["count"], 999, "{json}");
    assert_eq!(json["robustness"]["computed"], false);
    assert!(json["robustness"]["fix"].as_str().unwrap().starts_with("--knot-spacing "), "{}", json["robustness"]);
}

#[test]
fn files_without_stamps_say_robustness_is_not_computed_and_why() {
    let Some(data) = common::shared_data() else { return };
    let json = eval(&evo(&data, "KITTI_00_gt.txt"), &evo(&data, "KITTI_00_ORB.txt"), &["--json", "-"]).ok().json();
    let rb = &json["robustness"];
    assert_eq!(rb["computed"], false, "{rb}");
    assert!(rb["reason"].as_str().unwrap().contains("no stamps"), "{rb}");
    assert!(rb["fix"].as_str().unwrap().contains("--kitti-times"), "{rb}");
}

#[test]
fn world_frames_apart_are_a_frame_warning_naming_robustness_align_se3() {
    let Some(data) = common::shared_data() else { return };
    let (gt, orb) = (evo(&data, "fr2_desk_groundtruth.txt"), evo(&data, "fr2_desk_ORB.txt"));
    let run = eval(&gt, &orb, &[]).ok();
    assert!(run.stdout.contains("--robustness-align se3"), "{}", run.describe());
    assert!(run.stderr.contains("posegauge: warning: the estimate's world frame is rotated"), "{}", run.describe());
    let json = eval(&gt, &orb, &["--json", "-"]).ok().json();
    let fw = &json["robustness"]["frame_warning"];
    assert!(fw["rotation_deg"].as_f64().unwrap() > 100.0, "{fw}");
    assert!(fw["translation_m"].as_f64().unwrap() > 1.0, "{fw}");
    assert!(fw["message"].as_str().unwrap().contains("--robustness-align se3"), "{fw}");
    assert!(json["warnings"].as_array().unwrap().iter().any(|w| w["code"] == "robustness_frames_apart"), "{json}");
    // Never a change of a number: R_p as before.
    assert!((json["robustness"]["r_p"].as_f64().unwrap() - 0.166119).abs() < 1e-6);
    // Aligned, nothing to warn about.
    let aligned = eval(&gt, &orb, &["--robustness-align", "se3", "--json", "-"]).ok().json();
    assert!(aligned["robustness"]["frame_warning"].is_null(), "{}", aligned["robustness"]["frame_warning"]);
    // With --align none the check fits an se3 alignment of its own.
    let none = eval(&gt, &orb, &["--align", "none", "--json", "-"]).ok().json();
    assert!(none["robustness"]["frame_warning"]["rotation_deg"].as_f64().unwrap() > 100.0);

    let rpg = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04");
    let json = eval(&rpg.join("stamped_groundtruth.txt"), &rpg.join("stamped_traj_estimate0.txt"), &["--json", "-"])
        .ok()
        .json();
    assert!(json["robustness"]["frame_warning"]["rotation_deg"].as_f64().unwrap() > 5.0, "{}", json["robustness"]);

    // Frames already aligned: no warning, and no other warning either.
    let fr1 =
        eval(&evo(&data, "freiburg1_xyz-groundtruth.txt"), &evo(&data, "freiburg1_xyz-rgbdslam.txt"), &["--json", "-"])
            .ok();
    let json = fr1.json();
    assert!(json["robustness"]["frame_warning"].is_null(), "{}", json["robustness"]["frame_warning"]);
    assert_eq!(json["robustness"]["computed"], true);
    assert_eq!(json["warnings"], Value::Array(vec![]), "{}", fr1.describe());
    assert!(!fr1.stderr.contains("warning"), "{}", fr1.describe());
}

#[test]
fn w_first_quaternions_are_a_warning_that_names_the_estimate() {
    let Some(data) = common::shared_data() else { return };
    let s = Scratch::new("fc_w_first");
    let est_path = evo(&data, "freiburg1_xyz-rgbdslam.txt");
    let w_first = rewrite_tum(&est_path, |c| Some(vec![c[0], c[1], c[2], c[3], c[7], c[4], c[5], c[6]]));
    let est = s.file("w_first.txt", &w_first);
    let gt = evo(&data, "freiburg1_xyz-groundtruth.txt");
    let run = eval(&gt, &est, &["--json", "-"]).ok();
    let json = run.json();
    let w = json["warnings"].as_array().unwrap().iter().find(|w| w["code"] == "quaternions_look_w_first").cloned();
    let w = w.unwrap_or_else(|| panic!("no w-first warning: {}", json["warnings"]));
    let message = w["message"].as_str().unwrap();
    assert!(message.contains("the estimate's quaternions look w-first (w x y z)"), "{message}");
    assert!(run.stderr.contains(&format!("posegauge: warning: {message}")), "{}", run.describe());
    // The numbers are those of the file as read.
    assert!(json["ape"]["rotation_deg"]["median"].as_f64().unwrap() > 150.0);
}

#[test]
fn an_estimate_in_millimetres_is_a_unit_mismatch_warning() {
    let Some(data) = common::shared_data() else { return };
    let s = Scratch::new("fc_millimetres");
    let est_path = evo(&data, "freiburg1_xyz-rgbdslam.txt");
    let mm = rewrite_tum(&est_path, |c| {
        Some(vec![c[0], 1000.0 * c[1], 1000.0 * c[2], 1000.0 * c[3], c[4], c[5], c[6], c[7]])
    });
    let est = s.file("mm.txt", &mm);
    let run = eval(&evo(&data, "freiburg1_xyz-groundtruth.txt"), &est, &[]).ok();
    assert!(
        run.stderr.contains("posegauge: warning: the matched estimate path is 1077.0079 times the reference's"),
        "{}",
        run.describe()
    );
    assert!(
        run.stderr.contains("are the files in different units (millimetres against metres)?"),
        "{}",
        run.describe()
    );
    assert!(run.stdout.contains("warning      the matched estimate path is"), "{}", run.describe());
    // sim3 aligns a scale: a monocular estimate's scale is no mistake.
    let sim3 =
        eval(&evo(&data, "freiburg1_xyz-groundtruth.txt"), &est, &["--align", "sim3", "--json", "-"]).ok().json();
    assert!(!sim3["warnings"].as_array().unwrap().iter().any(|w| w["code"] == "unit_mismatch"), "{sim3}");
}

#[test]
fn a_reference_covering_a_sixth_of_the_estimate_is_a_coverage_warning() {
    let Some(data) = common::shared_data() else { return };
    let s = Scratch::new("fc_coverage");
    let est = evo(&data, "freiburg1_xyz-rgbdslam.txt");
    let stamps: Vec<f64> = rewrite_tum(&est, |c| Some(vec![c[0]])).lines().map(|l| l.parse().unwrap()).collect();
    let (t0, t1) = (stamps[0], *stamps.last().unwrap());
    let end = t0 + 0.17 * (t1 - t0);
    let cropped = rewrite_tum(&evo(&data, "freiburg1_xyz-groundtruth.txt"), |c| (c[0] <= end).then(|| c.to_vec()));
    let reference = s.file("gt_cropped.txt", &cropped);
    let run = eval(&reference, &est, &["--json", "-"]).ok();
    let json = run.json();
    let w = json["warnings"].as_array().unwrap().iter().find(|w| w["code"] == "low_coverage").cloned();
    let message = w.unwrap_or_else(|| panic!("{}", run.describe()))["message"].as_str().unwrap().to_string();
    assert!(message.contains("% of the estimate's"), "{message}");
    assert!(run.stderr.contains("posegauge: warning: the matched poses span"), "{}", run.describe());
}

#[test]
fn several_runs_print_each_warning_once_with_the_run_name() {
    let Some(data) = common::shared_data() else { return };
    let s = Scratch::new("fc_several");
    let mm = rewrite_tum(&evo(&data, "freiburg1_xyz-rgbdslam.txt"), |c| {
        Some(vec![c[0], 1000.0 * c[1], 1000.0 * c[2], 1000.0 * c[3], c[4], c[5], c[6], c[7]])
    });
    let a = s.file("mm_a.txt", &mm);
    let b = s.file("plain_b.txt", &std::fs::read_to_string(evo(&data, "freiburg1_xyz-rgbdslam.txt")).unwrap());
    let out = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(evo(&data, "freiburg1_xyz-groundtruth.txt"))
        .arg("--est")
        .arg(&a)
        .arg("--est")
        .arg(&b)
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| l.starts_with("posegauge: warning: ")).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].starts_with("posegauge: warning: mm_a: the matched estimate path is"), "{stderr}");
}

#[test]
fn an_rpe_delta_with_no_pair_is_bad_input_naming_the_largest_delta_that_works() {
    let Some(data) = common::shared_data() else { return };
    let (gt, est) = (evo(&data, "freiburg1_xyz-groundtruth.txt"), evo(&data, "freiburg1_xyz-rgbdslam.txt"));
    let run = eval(&gt, &est, &["--delta", "10000"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(
        run.stderr.contains("the RPE delta 10000 frames gives no pair: the aligned estimate has 785 matched poses; the largest delta that gives a pair is --delta 784 --delta-unit frames"),
        "{}",
        run.describe()
    );
    eval(&gt, &est, &["--delta", "784"]).ok();
    let run = eval(&gt, &est, &["--delta", "1000", "--delta-unit", "seconds"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("the RPE delta 1000 seconds gives no pair: the aligned estimate has 26.562569 s over 785 poses; the largest delta that gives a pair is --delta 26.56 --delta-unit seconds"), "{}", run.describe());
    let run = eval(&gt, &est, &["--delta", "500", "--delta-unit", "meters"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    let largest = run.stderr.split("--delta ").nth(1).and_then(|r| r.split_whitespace().next()).expect("a delta");
    eval(&gt, &est, &["--delta", largest, "--delta-unit", "meters"]).ok();
}

#[test]
fn kitti_and_rpg_on_a_short_path_are_bad_input_naming_the_path_length() {
    let Some(data) = common::shared_data() else { return };
    let (gt, est) = (evo(&data, "freiburg1_xyz-groundtruth.txt"), evo(&data, "freiburg1_xyz-rgbdslam.txt"));
    let run = eval(&gt, &est, &["--kitti"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("--kitti: the matched reference path is "), "{}", run.describe());
    assert!(run.stderr.contains("shorter than KITTI's shortest segment (100 m)"), "{}", run.describe());
    let s = Scratch::new("fc_rpg_short");
    let tiny = s.file("tiny.txt", &helix(20.0, 10.0, 0.3));
    let run = eval(&tiny, &tiny, &["--rpg"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("--rpg: the matched reference path is 0.9"), "{}", run.describe());
}

#[test]
fn kitti_rotation_drift_is_reported_per_100_m_as_the_devkit_does() {
    let Some(data) = common::shared_data() else { return };
    let run = eval(&evo(&data, "KITTI_00_gt.txt"), &evo(&data, "KITTI_00_ORB.txt"), &["--kitti", "--json", "-"]).ok();
    let k = &run.json()["kitti"];
    let (per_m, per_100m) = (k["r_err_deg_per_m"].as_f64().unwrap(), k["r_err_deg_per_100m"].as_f64().unwrap());
    assert!((per_100m - 100.0 * per_m).abs() <= 1e-12 * per_100m, "{k}");
    assert!(k["lengths"][0]["r_err_deg_per_100m"].is_number());
    let text = eval(&evo(&data, "KITTI_00_gt.txt"), &evo(&data, "KITTI_00_ORB.txt"), &["--kitti"]).ok().stdout;
    assert!(text.contains(&format!("r_err {per_100m:.4} deg/100 m")), "{text}");
}

#[test]
fn unmatched_poses_with_a_small_max_dt_are_not_called_reference_gaps() {
    let Some(data) = common::shared_data() else { return };
    let (gt, est) = (evo(&data, "freiburg1_xyz-groundtruth.txt"), evo(&data, "freiburg1_xyz-rgbdslam.txt"));
    let json = eval(&gt, &est, &["--max-dt", "0.002", "--json", "-"]).ok().json();
    let u = &json["association"]["unmatched_by_reason"];
    // freiburg1_xyz's ground truth (100 Hz) has 3 real gaps, whatever max-dt is; with max-dt
    // 0.002 s, below half its sample interval, 467 more poses find no reference pose.
    assert_eq!(u["no_reference_within_max_dt"], 467, "{u}");
    assert_eq!(u["reference_gap"], 3, "{u}");
    let default = eval(&gt, &est, &["--json", "-"]).ok().json();
    assert_eq!(default["association"]["unmatched_by_reason"]["reference_gap"], 3);
    let text = eval(&gt, &est, &["--max-dt", "0.002"]).ok().stdout;
    assert!(
        text.contains("unmatched: 0 before the reference, 0 after it, 3 in reference gaps (poses more than max-gap 0.1 s apart), 467 with no reference pose within max-dt 0.002 s, 0 not nearest"),
        "{text}"
    );
}

#[test]
fn the_text_uses_plain_words_and_interpolation_says_what_it_did() {
    let Some(data) = common::shared_data() else { return };
    let (gt, est) = (evo(&data, "fr2_desk_groundtruth.txt"), evo(&data, "fr2_desk_ORB.txt"));
    let text = eval(&gt, &est, &["--associate", "interpolate"]).ok().stdout;
    for internal in ["Se3 spline", "World angular", "Nearest:", "Interpolate:"] {
        assert!(!text.contains(internal), "{internal:?} in\n{text}");
    }
    // evo 1.38's --sync_method interpolation: nearest pairs within max-dt, then the longer
    // trajectory interpolated; the unmatched reasons are nearest's.
    assert!(
        text.contains("association  nearest stamp, the longer trajectory interpolated at the matched stamps: "),
        "{text}"
    );
    assert!(text.contains(" with no reference pose within max-dt 0.01 s"), "{text}");
    assert!(text.contains("SE(3) spline, world-frame angular velocity"), "{text}");
    assert!(text.contains("|G| 771 reference velocity samples, |E| 765 matched by the estimate"), "{text}");
    let text = eval(&gt, &est, &[]).ok().stdout;
    assert!(text.contains("association  nearest stamp: "), "{text}");
}
