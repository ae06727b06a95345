//! The JSON report schema `posegauge.report/1` is a contract scripts rely on: these tests run the
//! real binary (`posegauge eval --json FILE`) on real pairs from `../shared/data` and check that
//! every documented key exists under exactly its name with the right JSON type, and the values that
//! are known for those pairs. Every report read here (as every one read through `common::compare`) is
//! validated against the published JSON Schema in `schema/` (`common::schema`); the tests at the
//! end check that schema itself: valid draft 2020-12, strict enough to refuse a missing or an
//! unknown key, and holding every stable key README's "Report schema" lists.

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
    // Validated against schema/ and read back as a typed report.
    let value = common::compare::json(&json);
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

// ---------------------------------------------------------------------------------------------
// The schema files themselves (schema/*.schema.json).

/// A small TUM pair in `scratch` (a circle at 20 Hz; the estimate slightly off and rotated), so
/// that the schema tests need no `../shared/data`.
fn tum_pair(scratch: &Scratch, estimates: usize) -> (std::path::PathBuf, Vec<std::path::PathBuf>) {
    let line = |t: f64, x: f64, y: f64, yaw: f64| {
        format!("{t:.6} {x:.6} {y:.6} 0.5 0 0 {:.9} {:.9}\n", (yaw / 2.0).sin(), (yaw / 2.0).cos())
    };
    let mut reference = String::from("# t x y z qx qy qz qw\n");
    let mut est = vec![String::from("# t x y z qx qy qz qw\n"); estimates];
    for k in 0..300 {
        let t = 1000.0 + f64::from(k) * 0.05;
        let a = f64::from(k) * 0.02;
        reference.push_str(&line(t, 2.0 * a.cos(), 2.0 * a.sin(), a + 1.5));
        for (i, e) in est.iter_mut().enumerate() {
            let wobble = 0.01 * (1.0 + i as f64) * (3.0 * a).sin();
            e.push_str(&line(t + 0.001, 2.0 * a.cos() + wobble, 2.0 * a.sin() - wobble, a + 1.5 + wobble));
        }
    }
    let reference = scratch.file("ref.txt", &reference);
    let est = est.iter().enumerate().map(|(i, e)| scratch.file(&format!("est{i}.txt"), e)).collect();
    (reference, est)
}

/// `posegauge eval` on [`tum_pair`] with one estimate per entry of `estimates`, `--json` to a
/// file: the document as written (not validated).
fn raw_document(test: &str, estimates: usize) -> Value {
    let scratch = Scratch::new(test);
    let (reference, est) = tum_pair(&scratch, estimates);
    let json = scratch.path("report.json");
    let mut cmd = common::posegauge();
    cmd.arg("eval").arg("--ref").arg(&reference);
    for e in &est {
        cmd.arg("--est").arg(e);
    }
    let output = cmd.arg("--json").arg(&json).output().expect("run posegauge");
    assert_eq!(output.status.code(), Some(0), "{}", describe(&output));
    let text = std::fs::read_to_string(&json).unwrap_or_else(|e| panic!("read {}: {e}", json.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", json.display()))
}

/// The violations of `doc` against the schema of documents whose `schema` is `name`.
fn violations_of(name: &str, doc: &Value) -> Vec<String> {
    common::schema::violations(common::schema::validator(name).expect("a posegauge schema"), doc)
}

/// The violations of `doc` against the schema its `schema` key names.
fn violations(doc: &Value) -> Vec<String> {
    violations_of(doc["schema"].as_str().expect("schema"), doc)
}

/// `doc` with `edit` applied fails validation against `doc`'s schema, and some violation names
/// `pointer`.
fn refused(doc: &Value, what: &str, pointer: &str, edit: impl FnOnce(&mut Value)) {
    let mut bad = doc.clone();
    edit(&mut bad);
    let problems = violations_of(doc["schema"].as_str().expect("schema"), &bad);
    assert!(
        problems.iter().any(|p| p.starts_with(&format!("{pointer}: "))),
        "{what}: expected a violation at {pointer}, got {problems:#?}"
    );
}

fn object<'a>(doc: &'a mut Value, pointer: &str) -> &'a mut serde_json::Map<String, Value> {
    doc.pointer_mut(pointer).and_then(Value::as_object_mut).unwrap_or_else(|| panic!("no object at {pointer}"))
}

#[test]
fn schema_files_are_valid_draft_2020_12_json_schemas_with_ids() {
    for (file, name) in
        [(common::schema::REPORT_FILE, common::schema::REPORT), (common::schema::RUNS_FILE, common::schema::RUNS)]
    {
        let schema = common::schema::load(file);
        if let Err(e) = jsonschema::meta::validate(&schema) {
            panic!("{file} is not a valid JSON Schema: {e} (at {})", e.instance_path());
        }
        assert_eq!(schema["$schema"], "https://json-schema.org/draft/2020-12/schema", "{file}: $schema");
        let id = schema["$id"].as_str().unwrap_or_else(|| panic!("{file} has no $id"));
        assert!(id.ends_with(&format!("/{file}")), "{file}: $id {id} does not name the file");
        for key in ["title", "description"] {
            assert!(schema[key].as_str().is_some_and(|s| !s.is_empty()), "{file} has no {key}");
        }
        assert_eq!(schema["properties"]["schema"]["const"], name, "{file}: the schema key's const");
        assert_eq!(schema["additionalProperties"], false, "{file}: unknown top-level keys must fail");
        // Compiles (the runs schema's $ref to the report schema resolves locally).
        assert!(common::schema::validator(name).is_some());
    }
}

#[test]
fn every_object_of_the_report_schema_is_closed_or_a_counter_map() {
    // Walks every subschema: an object schema either refuses unknown keys or (a per-reason
    // counter) admits only counts; every key it lists is described and every required key listed.
    fn walk(node: &Value, at: &str, out: &mut Vec<String>) {
        match node {
            Value::Object(map) => {
                if let Some(Value::Object(props)) = map.get("properties") {
                    match map.get("additionalProperties") {
                        Some(Value::Bool(false)) => {}
                        Some(Value::Object(extra)) if extra.get("$ref").is_some_and(|r| r == "#/$defs/count") => {}
                        other => out.push(format!("{at}: additionalProperties is {other:?}")),
                    }
                    for (key, sub) in props {
                        if sub.get("description").and_then(Value::as_str).is_none_or(str::is_empty)
                            && sub.get("$ref").is_none()
                        {
                            out.push(format!("{at}/properties/{key}: no description"));
                        }
                    }
                    for key in map.get("required").and_then(Value::as_array).into_iter().flatten() {
                        if !props.contains_key(key.as_str().unwrap_or("")) {
                            out.push(format!("{at}: required {key} is not a property"));
                        }
                    }
                }
                for (k, v) in map {
                    walk(v, &format!("{at}/{k}"), out);
                }
            }
            Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    walk(v, &format!("{at}/{i}"), out);
                }
            }
            _ => {}
        }
    }
    for file in [common::schema::REPORT_FILE, common::schema::RUNS_FILE] {
        let mut problems = Vec::new();
        walk(&common::schema::load(file), "#", &mut problems);
        assert!(problems.is_empty(), "{file}:\n{}", problems.join("\n"));
    }
}

#[test]
fn a_report_missing_a_required_key_or_carrying_an_unknown_one_fails_validation() {
    let doc = raw_document("schema_strict", 1);
    assert_eq!(doc["schema"], "posegauge.report/1");
    let problems = violations(&doc);
    assert!(problems.is_empty(), "the report as written does not validate:\n{}", problems.join("\n"));
    assert!(doc["robustness"]["computed"] == true, "the pair has stamps: robustness is computed");

    refused(&doc, "a top-level key missing", "/ape", |d| {
        object(d, "").remove("ape");
    });
    refused(&doc, "a key inside a section missing", "/ape/translation_m/rmse", |d| {
        object(d, "/ape/translation_m").remove("rmse");
    });
    refused(&doc, "an unknown top-level key", "/r_p", |d| {
        object(d, "").insert("r_p".into(), Value::Null);
    });
    refused(&doc, "an unknown key in a section", "/association/offset_confidence", |d| {
        object(d, "/association").insert("offset_confidence".into(), Value::Bool(true));
    });
    refused(&doc, "an unknown key in the computed robustness", "/robustness/r_x", |d| {
        object(d, "/robustness").insert("r_x".into(), 0.5.into());
    });
    refused(&doc, "a count that is not an integer", "/association/matched", |d| {
        d["association"]["matched"] = 1.5.into();
    });
    refused(&doc, "a number written as a string", "/rpe/delta", |d| d["rpe"]["delta"] = "1".into());
    refused(&doc, "a value outside a closed vocabulary", "/association/method", |d| {
        d["association"]["method"] = "closest".into();
    });
    refused(&doc, "an unknown warning code", "/warnings/0/code", |d| {
        d["warnings"] = serde_json::json!([{"code": "no_such_warning", "message": "m"}]);
    });
    refused(&doc, "a wrong schema version", "/schema", |d| d["schema"] = "posegauge.report/2".into());
    refused(&doc, "robustness not computed without its reason", "/robustness/reason", |d| {
        d["robustness"] = serde_json::json!({"computed": false, "fix": null});
    });
    refused(&doc, "a live section on a batch report", "/stream/transport", |d| d["stream"] = serde_json::json!({}));
    // The per-reason counters are open maps of counts: a new reason is no new schema version,
    // but it is a count.
    let mut more = doc.clone();
    object(&mut more, "/association/unmatched_by_reason").insert("new_reason".into(), 0.into());
    assert!(violations(&more).is_empty(), "{:#?}", violations(&more));
    refused(&doc, "a counter that is not a count", "/association/unmatched_by_reason/new_reason", |d| {
        object(d, "/association/unmatched_by_reason").insert("new_reason".into(), "x".into());
    });
    // The not-computed form validates.
    let mut not_computed = doc.clone();
    not_computed["robustness"] = serde_json::json!({"computed": false, "reason": "no stamps", "fix": null});
    assert!(violations(&not_computed).is_empty(), "{:#?}", violations(&not_computed));
}

#[test]
fn a_runs_document_validates_and_refuses_a_broken_run() {
    let doc = raw_document("schema_runs", 2);
    assert_eq!(doc["schema"], "posegauge.runs/1");
    common::compare::checked(&doc, "the runs document");
    assert_eq!(doc["runs"].as_array().map(Vec::len), Some(2));
    refused(&doc, "a run missing a key", "/runs/1/rpe", |d| {
        object(d, "/runs/1").remove("rpe");
    });
    refused(&doc, "an unknown headline metric", "/aggregate/metrics/ate", |d| {
        object(d, "/aggregate/metrics").insert("ate".into(), Value::Null);
    });
    refused(&doc, "a failed run without its error", "/failed/0/error", |d| {
        d["failed"] = serde_json::json!([{"estimate": "e", "method": "m", "sequence": "s"}]);
    });
}

/// The keys of README's "Report schema" table (its first column, in backticks).
fn readme_stable_keys() -> Vec<String> {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("README.md");
    let readme = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let section = readme
        .split("\n## ")
        .find(|s| s.starts_with("Report schema"))
        .unwrap_or_else(|| panic!("README.md has no \"## Report schema\" section"));
    let keys: Vec<String> = section
        .lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split_once('`').map(|(key, _)| key.to_owned()))
        .collect();
    assert!(keys.len() >= 10, "README's Report schema table lists only {keys:?}");
    keys
}

/// The subschemas at `key` (dotted, `[]` for array items: `warnings[].code`) below `node`, each
/// with whether its object requires it; through `$ref`s to `$defs` and every branch of `anyOf`.
fn find<'a>(root: &'a Value, node: &'a Value, key: &[&str], out: &mut Vec<(&'a Value, bool)>) {
    if let Some(target) = node.get("$ref").and_then(Value::as_str) {
        let local = target.strip_prefix('#').unwrap_or_else(|| panic!("non-local $ref {target}"));
        find(root, root.pointer(local).unwrap_or_else(|| panic!("dangling $ref {target}")), key, out);
    }
    for branch in node.get("anyOf").and_then(Value::as_array).into_iter().flatten() {
        find(root, branch, key, out);
    }
    let Some((first, rest)) = key.split_first() else { return };
    let (name, items) = match first.strip_suffix("[]") {
        Some(name) => (name, true),
        None => (*first, false),
    };
    if let Some(sub) = node.get("properties").and_then(|p| p.get(name)) {
        let required = node["required"].as_array().is_some_and(|r| r.iter().any(|k| k == name));
        if items {
            let mut inner = Vec::new();
            find(root, sub, &[], &mut inner);
            for (array, _) in inner.into_iter().chain([(sub, true)]) {
                if let Some(item) = array.get("items") {
                    if rest.is_empty() {
                        out.push((item, required));
                    } else {
                        find(root, item, rest, out);
                    }
                }
            }
        } else if rest.is_empty() {
            out.push((sub, required));
        } else {
            find(root, sub, rest, out);
        }
    }
}

#[test]
fn every_stable_key_readme_lists_is_in_the_schema_and_always_written() {
    let root = common::schema::load(common::schema::REPORT_FILE);
    for key in readme_stable_keys() {
        let parts: Vec<&str> = key.split('.').collect();
        let mut found = Vec::new();
        find(&root, &root, &parts, &mut found);
        assert!(!found.is_empty(), "README's stable key {key} is not in {}", common::schema::REPORT_FILE);
        assert!(found.iter().any(|(_, required)| *required), "README's stable key {key} is not required anywhere");
    }
}

/// `posegauge eval --ref REF --est EST EXTRA... --json -`: the report on stdout, validated and
/// read back ([`common::compare::parse`]).
fn stdout_report(reference: &Path, estimate: &Path, extra: &[&str]) -> Value {
    let output = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .args(extra)
        .args(["--json", "-"])
        .output()
        .expect("run posegauge");
    assert_eq!(output.status.code(), Some(0), "{extra:?}: {}", describe(&output));
    common::compare::parse(&String::from_utf8_lossy(&output.stdout), &format!("eval {extra:?} --json -"))
}

#[test]
fn reports_of_every_option_family_validate() {
    // Each family of options fills other keys or the other form of a section (null or not,
    // computed or not, a frame warning, warnings[]).
    let scratch = Scratch::new("schema_options");
    let (reference, est) = tum_pair(&scratch, 1);
    let families: [&[&str]; 8] = [
        &[],
        &["--associate", "interpolate", "--align", "sim3", "--delta", "0.5", "--delta-unit", "seconds", "--all-pairs"],
        &["--align", "none", "--thresholds", "0.1:1:0.1", "--spline", "split", "--angular-frame", "body"],
        &["--align", "posyaw", "--robustness-align", "origin", "--pairs-from-reference"],
        &["--align", "scale", "--robustness-align", "se3", "--delta", "1", "--delta-unit", "meters"],
        &["--align", "origin", "--t-start", "2", "--t-end", "10", "--t-offset", "0.001", "--max-gap", "0.2"],
        &["--delta", "10", "--delta-unit", "degrees", "--max-dt", "0.02", "--method", "m", "--sequence", "s"],
        // Knots too sparse for the reference: robustness not computed, with a fix.
        &["--knot-spacing", "5", "--knot-max-gap", "6"],
    ];
    for extra in families {
        stdout_report(&reference, &est[0], extra);
    }
    let r = stdout_report(&reference, &est[0], &["--knot-spacing", "5", "--knot-max-gap", "6"]);
    assert_eq!(r["robustness"]["computed"], false, "{}", r["robustness"]);

    // The estimate in a world frame turned 90° about z: a frame warning and warnings[].
    let turned: String = std::fs::read_to_string(&est[0])
        .expect("estimate")
        .lines()
        .map(|l| {
            let f: Vec<f64> = l.split(' ').filter_map(|x| x.parse().ok()).collect();
            if f.len() != 8 {
                return format!("{l}\n");
            }
            // (x, y) → (−y, x); the quaternion premultiplied by a 90° turn about z.
            let (s, c) = (std::f64::consts::FRAC_PI_4.sin(), std::f64::consts::FRAC_PI_4.cos());
            let (qz, qw) = (c * f[6] + s * f[7], c * f[7] - s * f[6]);
            format!("{:.6} {:.6} {:.6} {:.6} 0 0 {qz:.9} {qw:.9}\n", f[0], -f[2], f[1], f[3])
        })
        .collect();
    let turned = scratch.file("turned.txt", &turned);
    let r = stdout_report(&reference, &turned, &[]);
    assert!(r["robustness"]["frame_warning"].is_object(), "{}", r["robustness"]);
    assert!(r["warnings"].as_array().is_some_and(|w| !w.is_empty()), "{}", r["warnings"]);

    // KITTI drift and rpg sub-trajectories on real data.
    let Some(data) = common::shared_data() else { return };
    let times = data.join(KITTI_TIMES);
    let times = times.to_str().expect("utf-8 path");
    let r = stdout_report(&data.join(KITTI_REF), &data.join(KITTI_EST), &["--kitti-times", times, "--kitti", "--rpg"]);
    assert!(r["kitti"].is_object() && r["rpg"].is_array(), "kitti {} rpg {}", r["kitti"], r["rpg"]);
}
