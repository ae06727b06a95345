//! The JSON report schema `posegauge.report/1` is a contract scripts rely on: these tests run the
//! real binary (`posegauge eval --json FILE`) on real pairs from `../shared/data` and check that
//! every documented key exists under exactly its name with the right JSON type, and the values that
//! are known for those pairs.

mod common;

use serde_json::Value;
use std::path::Path;
use std::process::Output;

use common::Scratch;

const TUM_REF: &str = "evo/freiburg1_xyz-groundtruth.txt";
const TUM_EST: &str = "evo/freiburg1_xyz-rgbdslam.txt";
const KITTI_REF: &str = "evo/KITTI_00_gt.txt";
const KITTI_EST: &str = "evo/KITTI_00_ORB.txt";
const KITTI_TIMES: &str = "evo/KITTI_00_gt_times.txt";

/// Keys of every error-statistics object.
const STATS_KEYS: [&str; 8] = ["rmse", "mean", "median", "std", "min", "max", "sse", "count"];

fn describe(output: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        output.status.code(),
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

/// Runs `posegauge eval --ref DATA/REF --est DATA/EST EXTRA... --json FILE`, checks exit status 0,
/// and returns the parsed report and the stdout summary.
fn report(test: &str, data: &Path, reference: &str, estimate: &str, extra: &[&str]) -> (Value, String) {
    let scratch = Scratch::new(test);
    let json = scratch.path("report.json");
    let output = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(data.join(reference))
        .arg("--est")
        .arg(data.join(estimate))
        .args(extra)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("run posegauge");
    assert_eq!(output.status.code(), Some(0), "{}", describe(&output));
    let text = std::fs::read_to_string(&json).unwrap_or_else(|e| panic!("read {}: {e}", json.display()));
    let value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}\n{text}", json.display()));
    (value, String::from_utf8_lossy(&output.stdout).into_owned())
}

/// The value at the dotted `path` (`"ape.translation_m.rmse"`), which must exist.
fn at<'a>(report: &'a Value, path: &str) -> &'a Value {
    let pointer = format!("/{}", path.replace('.', "/"));
    report.pointer(&pointer).unwrap_or_else(|| panic!("the report has no key {path}"))
}

fn number(report: &Value, path: &str) -> f64 {
    at(report, path).as_f64().unwrap_or_else(|| panic!("{path} is not a number: {}", at(report, path)))
}

fn count(report: &Value, path: &str) -> u64 {
    at(report, path).as_u64().unwrap_or_else(|| panic!("{path} is not a non-negative integer: {}", at(report, path)))
}

fn string<'a>(report: &'a Value, path: &str) -> &'a str {
    at(report, path).as_str().unwrap_or_else(|| panic!("{path} is not a string: {}", at(report, path)))
}

fn array<'a>(report: &'a Value, path: &str) -> &'a [Value] {
    at(report, path).as_array().unwrap_or_else(|| panic!("{path} is not an array: {}", at(report, path)))
}

/// Every key of `keys` under `prefix` is a number.
fn numbers(report: &Value, prefix: &str, keys: &[&str]) {
    for key in keys {
        number(report, &format!("{prefix}.{key}"));
    }
}

/// `prefix` is an error-statistics object: eight numbers, `count` a positive integer, finite and
/// ordered (`min ≤ median ≤ max`, `min ≤ mean ≤ max`, `rmse ≥ mean`).
fn stats(report: &Value, prefix: &str) {
    numbers(report, prefix, &STATS_KEYS);
    assert!(count(report, &format!("{prefix}.count")) > 0, "{prefix}.count");
    let v = |k: &str| number(report, &format!("{prefix}.{k}"));
    for key in STATS_KEYS {
        assert!(v(key).is_finite(), "{prefix}.{key}");
    }
    assert!(v("min") <= v("median") && v("median") <= v("max"), "{prefix}: min ≤ median ≤ max");
    assert!(v("min") <= v("mean") && v("mean") <= v("max"), "{prefix}: min ≤ mean ≤ max");
    assert!(v("rmse") >= v("mean") * (1.0 - 1e-12) && v("std") >= 0.0 && v("sse") >= 0.0, "{prefix}");
}

/// `path` is an array of `len` numbers.
fn number_array(report: &Value, path: &str, len: usize) -> Vec<f64> {
    let items = array(report, path);
    assert_eq!(items.len(), len, "{path} length");
    items.iter().map(|x| x.as_f64().unwrap_or_else(|| panic!("{path} holds {x}, not a number"))).collect()
}

/// Motion keys of one trajectory.
fn motion(report: &Value, prefix: &str) {
    numbers(report, prefix, &["duration_s", "length_m", "max_speed_m_per_s", "max_angular_rate_deg_per_s"]);
    for key in ["duration_s", "length_m", "max_speed_m_per_s", "max_angular_rate_deg_per_s"] {
        assert!(number(report, &format!("{prefix}.{key}")) > 0.0, "{prefix}.{key} > 0");
    }
}

#[test]
fn report_of_a_tum_pair_has_every_contract_key_with_its_json_type() {
    let Some(data) = common::shared_data() else { return };
    let (r, _) = report("tum_keys", &data, TUM_REF, TUM_EST, &[]);

    assert_eq!(string(&r, "schema"), "posegauge.report/1");

    string(&r, "association.method");
    numbers(&r, "association", &["max_dt_s", "t_offset_s"]);
    for key in ["reference_poses", "estimate_poses", "matched", "unmatched"] {
        count(&r, &format!("association.{key}"));
    }

    string(&r, "alignment.method");
    number(&r, "alignment.scale");
    let rotation = array(&r, "alignment.rotation");
    assert_eq!(rotation.len(), 3, "alignment.rotation has 3 rows");
    for k in 0..3 {
        number_array(&r, &format!("alignment.rotation.{k}"), 3);
    }
    number_array(&r, "alignment.translation", 3);

    for section in ["ape.translation_m", "ape.rotation_deg", "rpe.translation_m", "rpe.rotation_deg"] {
        stats(&r, section);
    }
    number(&r, "rpe.delta");
    string(&r, "rpe.delta_unit");

    numbers(&r, "robustness", &["r_p", "r_r", "knot_spacing_s", "knot_max_gap_s", "kappa"]);
    for key in ["reference_samples", "estimate_samples", "unverifiable_estimate_samples"] {
        count(&r, &format!("robustness.{key}"));
    }
    for key in ["spline", "angular_frame", "align"] {
        string(&r, &format!("robustness.{key}"));
    }
    let curve = at(&r, "robustness.curve");
    assert!(curve.is_object(), "robustness.curve is an object: {curve}");
    let len = array(&r, "robustness.curve.tau").len();
    assert!(len > 0, "robustness.curve.tau is empty");
    let mut arrays = Vec::new();
    for key in ["tau", "x", "f_p", "f_r"] {
        arrays.push(number_array(&r, &format!("robustness.curve.{key}"), len));
    }
    for (k, name) in ["f_p", "f_r"].iter().enumerate() {
        assert!(arrays[2 + k].iter().all(|f| (0.0..=1.0).contains(f)), "robustness.curve.{name} in [0, 1]");
    }

    motion(&r, "motion.reference");
    motion(&r, "motion.estimate");
}

#[test]
fn report_of_the_rgbdslam_pair_states_the_documented_values() {
    let Some(data) = common::shared_data() else { return };
    let (r, _) = report("tum_values", &data, TUM_REF, TUM_EST, &[]);
    // ../shared/data/README.md: 785/788 matched, 3000 ground-truth poses.
    assert_eq!(count(&r, "association.matched"), 785);
    assert_eq!(count(&r, "association.unmatched"), 3);
    assert_eq!(count(&r, "association.reference_poses"), 3000);
    assert_eq!(count(&r, "association.estimate_poses"), 788);
    assert_eq!(string(&r, "association.method"), "nearest");
    assert_eq!(string(&r, "alignment.method"), "se3");
    assert_eq!(number(&r, "alignment.scale"), 1.0);
    assert_eq!(count(&r, "ape.translation_m.count"), 785);
    assert_eq!(count(&r, "ape.rotation_deg.count"), 785);
    // Consecutive pairs of one frame.
    assert_eq!(number(&r, "rpe.delta"), 1.0);
    assert_eq!(string(&r, "rpe.delta_unit"), "frames");
    assert_eq!(count(&r, "rpe.translation_m.count"), 784);
    for key in ["r_p", "r_r"] {
        let v = number(&r, &format!("robustness.{key}"));
        assert!((0.0..=1.0).contains(&v), "robustness.{key} = {v} is outside [0, 1]");
    }
    assert_eq!(number(&r, "robustness.kappa"), 10.0);
    assert!(
        count(&r, "robustness.estimate_samples") > 0
            && count(&r, "robustness.reference_samples")
                >= count(&r, "robustness.estimate_samples") - count(&r, "robustness.unverifiable_estimate_samples"),
        "|G| ≥ |E|"
    );
    // The rotation is a rotation.
    let rows: Vec<Vec<f64>> = (0..3).map(|k| number_array(&r, &format!("alignment.rotation.{k}"), 3)).collect();
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| rows[i][k] * rows[j][k]).sum();
            let expected = if i == j { 1.0 } else { 0.0 };
            assert!((dot - expected).abs() < 1e-9, "alignment.rotation rows {i}·{j} = {dot}");
        }
    }
}

#[test]
fn summary_on_stdout_mentions_ape_and_both_robustness_values() {
    let Some(data) = common::shared_data() else { return };
    let output = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(data.join(TUM_REF))
        .arg("--est")
        .arg(data.join(TUM_EST))
        .output()
        .expect("run posegauge");
    assert_eq!(output.status.code(), Some(0), "{}", describe(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    for word in ["APE", "RPE", "R_p", "R_r", "785 matched"] {
        assert!(stdout.contains(word), "summary lacks {word:?}\n{stdout}");
    }
    // With --json FILE the summary is still printed.
    let (_, summary) = report("summary_with_json", &data, TUM_REF, TUM_EST, &[]);
    assert!(summary.contains("R_p") && summary.contains("APE"), "{summary}");
}

#[test]
fn report_of_a_kitti_pair_without_stamps_has_no_robustness_and_null_motion() {
    let Some(data) = common::shared_data() else { return };
    let (r, _) = report("kitti_no_stamps", &data, KITTI_REF, KITTI_EST, &[]);
    assert_eq!(string(&r, "schema"), "posegauge.report/1");
    assert_eq!(at(&r, "robustness.computed"), &serde_json::Value::Bool(false), "robustness: {}", at(&r, "robustness"));
    assert!(at(&r, "robustness.reason").as_str().is_some_and(|s| s.contains("stamps")), "{}", at(&r, "robustness"));
    assert!(at(&r, "motion").is_null(), "motion: {}", at(&r, "motion"));
    assert_eq!(count(&r, "ape.translation_m.count"), 4541);
    assert_eq!(count(&r, "association.matched"), 4541);
    assert_eq!(count(&r, "association.unmatched"), 0);
    stats(&r, "ape.translation_m");
    stats(&r, "rpe.translation_m");
}

#[test]
fn report_of_a_kitti_pair_without_stamps_names_index_association() {
    let Some(data) = common::shared_data() else { return };
    let (r, _) = report("kitti_index_method", &data, KITTI_REF, KITTI_EST, &[]);
    // METRICS.md 1: KITTI files have no stamps, so poses pair by line index; the report must not
    // claim nearest-stamp association (the schema has the value "index" for this).
    assert_eq!(string(&r, "association.method"), "index", "association: {}", at(&r, "association"));
}

#[test]
fn report_of_a_kitti_pair_with_a_times_file_has_robustness_and_motion() {
    let Some(data) = common::shared_data() else { return };
    let times = data.join(KITTI_TIMES);
    let times = times.to_str().expect("utf-8 path");
    let (r, summary) = report("kitti_times", &data, KITTI_REF, KITTI_EST, &["--kitti-times", times]);
    assert!(at(&r, "robustness").is_object(), "robustness: {}", at(&r, "robustness"));
    for key in ["r_p", "r_r"] {
        let v = number(&r, &format!("robustness.{key}"));
        assert!((0.0..=1.0).contains(&v), "robustness.{key} = {v} is outside [0, 1]");
    }
    assert!(count(&r, "robustness.reference_samples") > 0);
    motion(&r, "motion.reference");
    motion(&r, "motion.estimate");
    // README: 470.582 s.
    assert!((number(&r, "motion.reference.duration_s") - 470.582).abs() < 1e-3);
    assert_eq!(count(&r, "ape.translation_m.count"), 4541);
    assert!(summary.contains("R_p") && summary.contains("R_r"), "{summary}");
}

#[test]
fn report_states_default_option_values_in_seconds_as_written() {
    let Some(data) = common::shared_data() else { return };
    let (r, _) = report("option_seconds", &data, TUM_REF, TUM_EST, &[]);
    // The defaults of `posegauge eval --help`, as the nearest f64 to the decimal (what a script
    // comparing against `0.3` expects).
    for (path, expected) in [
        ("association.max_dt_s", 0.01),
        ("association.t_offset_s", 0.0),
        ("robustness.knot_spacing_s", 0.1),
        ("robustness.knot_max_gap_s", 0.3),
    ] {
        assert_eq!(number(&r, path), expected, "{path}");
    }
}
