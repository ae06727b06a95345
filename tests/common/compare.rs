//! The live = batch comparison of METRICS.md section 7, shared by the tests that run a live
//! evaluation and `posegauge eval` on the same files.

use super::rel;
use posegauge_evaluator::report::{Report, SCHEMA};
use serde::Deserialize as _;
use serde_json::Value;
use std::path::Path;

/// A JSON report read from `path`, checked as [`parse`] checks it.
pub fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse(&text, &path.display().to_string())
}

/// A JSON report as written (a file's text, or `--json -` on stdout; `what` names it in a
/// failure). A `posegauge.report/1` or `posegauge.runs/1` document is validated against its
/// published schema in `schema/` ([`super::schema::assert_valid`]: a violation fails the test
/// with the key's JSON pointer and the message), and every report in it is checked to read back
/// as a typed [`Report`] that writes the same JSON ([`assert_round_trip`]).
pub fn parse(text: &str, what: &str) -> Value {
    let v: Value = serde_json::from_str(text).unwrap_or_else(|e| panic!("{what}: the report is not JSON ({e})"));
    checked(&v, what);
    v
}

/// [`parse`]'s checks of a document already parsed.
pub fn checked(v: &Value, what: &str) {
    super::schema::assert_valid(v, what);
    match v.get("schema").and_then(Value::as_str) {
        Some(SCHEMA) => assert_round_trip(v, what),
        Some(super::schema::RUNS) => {
            for (i, run) in v["runs"].as_array().into_iter().flatten().enumerate() {
                assert_round_trip(run, &format!("{what}: runs[{i}]"));
            }
        }
        _ => {}
    }
}

/// `v` (a report as written) reads as a [`Report`] that serializes to exactly `v` again.
pub fn assert_round_trip(v: &Value, what: &str) {
    let report = Report::deserialize(v).unwrap_or_else(|e| panic!("{what}: does not read back as a Report: {e}"));
    let again = serde_json::to_value(&report).expect("serialize");
    assert!(again == *v, "{what}: the report read back writes different JSON:\n{again}\nnot\n{v}");
}

/// `posegauge eval --ref REFERENCE --est ESTIMATE --json REPORT` with default options: the
/// batch side of a live = batch comparison, read back as [`json`] reads it.
pub fn eval_report(reference: &Path, estimate: &Path, report: &Path) -> Value {
    let status = super::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .arg("--json")
        .arg(report)
        .stdout(std::process::Stdio::null())
        .status()
        .expect("eval");
    assert!(status.success(), "eval of {} failed", estimate.display());
    json(report)
}

/// The number at the dotted `path` of `v` (panics naming it when absent).
pub fn num(v: &Value, path: &str) -> f64 {
    path.split('.')
        .fold(v, |v, k| &v[k])
        .as_f64()
        .unwrap_or_else(|| panic!("{path} is not a number in {}", &v.to_string()[..200.min(v.to_string().len())]))
}

/// Batch and live reports agree within METRICS.md section 7's tolerances (`loose_rotation`:
/// KITTI, whose rotation rows are orthonormal only to ~1e-7).
pub fn assert_same(name: &str, batch: &Value, live: &Value, loose_rotation: bool) {
    let exact_counts = [
        "association.matched",
        "ape.translation_m.count",
        "rpe.translation_m.count",
        "robustness.reference_samples",
        "robustness.matched_samples",
    ];
    for key in exact_counts {
        assert_eq!(num(batch, key), num(live, key), "{name}: {key}");
    }
    for key in ["robustness.r_p", "robustness.r_r"] {
        assert!(
            (num(batch, key) - num(live, key)).abs() <= 1e-12,
            "{name}: {key} {} vs {}",
            num(batch, key),
            num(live, key)
        );
    }
    let mut rel_keys = vec!["ape.translation_m.rmse", "ape.translation_m.sse", "alignment.scale"];
    for i in 0..3 {
        rel_keys.push(["alignment.translation.0", "alignment.translation.1", "alignment.translation.2"][i]);
    }
    let rpe_keys = ["rmse", "mean", "std", "min", "max"];
    for key in rel_keys {
        let (a, b) = (lookup(batch, key), lookup(live, key));
        assert!(rel(b, a) <= 1e-9 || (a - b).abs() < 1e-12, "{name}: {key} {a} vs {b}");
    }
    for row in 0..3 {
        for col in 0..3 {
            let (a, b) =
                (batch["alignment"]["rotation"][row][col].as_f64(), live["alignment"]["rotation"][row][col].as_f64());
            let (a, b) = (a.expect("rotation"), b.expect("rotation"));
            assert!((a - b).abs() <= 1e-9, "{name}: rotation[{row}][{col}] {a} vs {b}");
        }
    }
    // The wire carries unit quaternions. KITTI rows are orthonormal only to ~1e-7, and the
    // batch uses them as given (as evo does) while the stream gets their nearest rotation, so
    // on KITTI the rotation-dependent RPE statistics agree to 1e-6 absolute (m, deg) instead of
    // 1e-9 relative.
    for part in ["translation_m", "rotation_deg"] {
        for stat in rpe_keys {
            let key = format!("rpe.{part}.{stat}");
            let (a, b) = (num(batch, &key), num(live, &key));
            let ok = if loose_rotation { (a - b).abs() <= 1e-6 } else { rel(b, a) <= 1e-9 || (a - b).abs() < 1e-12 };
            assert!(ok, "{name}: {key} {a} vs {b} (rel {:.1e})", rel(b, a));
        }
    }
}

/// The number at the dotted `path` of `v`, array indices included (`alignment.translation.0`).
pub fn lookup(v: &Value, path: &str) -> f64 {
    path.split('.')
        .fold(v, |v, k| match k.parse::<usize>() {
            Ok(i) => &v[i],
            Err(_) => &v[k],
        })
        .as_f64()
        .unwrap_or_else(|| panic!("{path} missing"))
}
