//! `posegauge table`: the leaderboard over the rpg ten-trial runs (two methods, two sequences)
//! in all three formats, snapshot-tested, and the ranking rules on hand-written reports.

mod common;

use common::{Scratch, posegauge, shared_data};
use std::path::{Path, PathBuf};

const RPG: &str = "rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop";

fn run(cmd: &mut std::process::Command) -> std::process::Output {
    let out = cmd.output().expect("run posegauge");
    assert!(out.status.success(), "{:?} failed: {}", cmd, String::from_utf8_lossy(&out.stderr));
    out
}

/// `posegauge eval` of the ten trials of `method` on `sequence`, as one many-run document.
fn ten_trials(data: &Path, scratch: &Scratch, method: &str, sequence: &str) -> PathBuf {
    let gt = data.join(format!("{RPG}/vislam_rp/laptop_vislam_rp_{sequence}/stamped_groundtruth.txt"));
    let folder = data.join(format!("{RPG}/vislam_{method}/laptop_vislam_{method}_{sequence}"));
    let json = scratch.path(&format!("{method}_{sequence}.json"));
    run(posegauge()
        .args(["eval", "--align", "posyaw", "--robustness-align", "se3"])
        .arg("--ref")
        .arg(&gt)
        .arg("--est")
        .arg(&folder)
        .args(["--method", &format!("vislam_{method}"), "--sequence", sequence, "--json"])
        .arg(&json));
    let doc = common::compare::json(&json);
    assert_eq!(doc["aggregate"]["runs"], 10, "{method} {sequence}: ten trials");
    assert_eq!(doc["aggregate"]["failed"], 0);
    json
}

fn table(files: &[PathBuf], extra: &[&str]) -> String {
    let out = run(posegauge().arg("table").args(files).args(extra));
    String::from_utf8(out.stdout).expect("utf-8")
}

#[test]
fn leaderboard_of_the_rpg_ten_trial_runs_in_markdown_csv_and_latex() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("table-rpg");
    let files: Vec<PathBuf> = ["MH_04", "V1_02"]
        .iter()
        .flat_map(|seq| ["rp", "ba"].map(|m| (m, *seq)))
        .map(|(m, seq)| ten_trials(&data, &scratch, m, seq))
        .collect();
    insta::assert_snapshot!("rpg_ate_md", table(&files, &["--metric", "ate", "--format", "md"]));
    insta::assert_snapshot!("rpg_ate_csv", table(&files, &["--metric", "ate", "--format", "csv"]));
    insta::assert_snapshot!("rpg_ate_latex", table(&files, &["--metric", "ate", "--format", "latex"]));
    insta::assert_snapshot!("rpg_rpe_md", table(&files, &["--metric", "rpe"]));
    insta::assert_snapshot!("rpg_r_p_latex", table(&files, &["--metric", "r_p", "--format", "latex"]));
    insta::assert_snapshot!("rpg_r_r_csv", table(&files, &["--metric", "r_r", "--format", "csv"]));

    // The same runs given as single-run reports give the same cells: the table groups by
    // run.method and run.sequence, whatever file holds a run.
    let mut singles = Vec::new();
    for k in 0..10 {
        let gt = data.join(format!("{RPG}/vislam_rp/laptop_vislam_rp_MH_04/stamped_groundtruth.txt"));
        let est = data.join(format!("{RPG}/vislam_rp/laptop_vislam_rp_MH_04/stamped_traj_estimate{k}.txt"));
        let json = scratch.path(&format!("single{k}.json"));
        run(posegauge()
            .args(["eval", "--align", "posyaw", "--robustness-align", "se3", "--method", "vislam_rp"])
            .args(["--sequence", "MH_04", "--ref"])
            .arg(&gt)
            .arg("--est")
            .arg(&est)
            .arg("--json")
            .arg(&json));
        singles.push(json);
    }
    let from_doc = table(&files[..1], &["--format", "csv"]);
    let from_singles = table(&singles, &["--format", "csv"]);
    assert_eq!(from_doc, from_singles);
}

/// A full report of a small synthetic run (`posegauge eval` once per test process, with
/// robustness computed), for the tests to patch.
fn base_report() -> serde_json::Value {
    static BASE: std::sync::OnceLock<serde_json::Value> = std::sync::OnceLock::new();
    BASE.get_or_init(|| {
        let s = Scratch::new("table-base");
        let (mut reference, mut estimate) = (String::new(), String::new());
        for i in 0..200 {
            let t = f64::from(i) * 0.05;
            let (x, y) = (t.cos(), t.sin());
            let noise = 0.01 * (7.0 * f64::from(i)).sin();
            reference.push_str(&format!("{t:.3} {x:.6} {y:.6} 0 0 0 0 1\n"));
            estimate.push_str(&format!("{t:.3} {:.6} {y:.6} 0 0 0 0 1\n", x + noise));
        }
        let (gt, est) = (s.file("ref.txt", &reference), s.file("est.txt", &estimate));
        let json = s.path("base.json");
        run(posegauge().arg("eval").arg("--ref").arg(&gt).arg("--est").arg(&est).arg("--json").arg(&json));
        let doc = common::compare::json(&json);
        assert_eq!(doc["robustness"]["computed"], true, "the base report has robustness");
        doc
    })
    .clone()
}

/// The base report as `method` on `sequence` with the given APE RMSE (RPE: a tenth of it).
fn report_doc(method: &str, sequence: &str, ate: serde_json::Value) -> serde_json::Value {
    let mut doc = base_report();
    doc["run"]["method"] = method.into();
    doc["run"]["sequence"] = sequence.into();
    doc["rpe"]["translation_m"]["rmse"] = ate.as_f64().map_or(serde_json::Value::Null, |a| (a / 10.0).into());
    doc["ape"]["translation_m"]["rmse"] = ate;
    doc
}

/// A report of `method` on `sequence` with the four table metrics (`R_r` half of `R_p`; no
/// robustness without `r_p`, as a report without stamps).
fn report(dir: &Scratch, name: &str, method: &str, sequence: &str, ate: f64, r_p: Option<f64>) -> PathBuf {
    let mut doc = report_doc(method, sequence, ate.into());
    match r_p {
        Some(r) => {
            doc["robustness"]["r_p"] = r.into();
            doc["robustness"]["r_r"] = (r / 2.0).into();
        }
        None => doc["robustness"] = serde_json::Value::Null,
    }
    dir.file(name, &doc.to_string())
}

#[test]
fn entries_are_means_over_runs_ranked_per_column_with_incomplete_rows_last() {
    let s = Scratch::new("table-rules");
    let files = vec![
        report(&s, "a1.json", "A", "s1", 1.0, Some(0.9)),
        report(&s, "a2.json", "A", "s1", 3.0, Some(0.7)),
        report(&s, "a3.json", "A", "s2", 4.0, Some(0.5)),
        report(&s, "b1.json", "B", "s1", 1.0, Some(0.2)),
        report(&s, "b2.json", "B", "s2", 1.0, Some(0.1)),
        // C is best everywhere it ran but has no s2: incomplete, ranked after A and B.
        report(&s, "c1.json", "C", "s1", 0.5, Some(0.95)),
    ];
    let csv = table(&files, &["--format", "csv"]);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "rank,method,complete,s1,s1_rank,s2,s2_rank,average");
    // A: s1 mean (1+3)/2 = 2 (rank 3 of 3), s2 4 (rank 2), average 3. B: 1 (rank 2), 1 (rank 1), average 1.
    assert_eq!(lines[1], "1,B,true,1,2,1,1,1");
    assert_eq!(lines[2], "2,A,true,2,3,4,2,3");
    assert_eq!(lines[3], "3,C,false,0.5,1,,,0.5");
    assert_eq!(lines.len(), 4);

    // R_p: higher is better; the row order follows.
    let csv = table(&files, &["--format", "csv", "--metric", "r_p"]);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[1], "1,A,true,0.8,2,0.5,1,0.65");
    assert_eq!(lines[2], "2,B,true,0.2,3,0.1,2,0.15000000000000002");
    assert_eq!(lines[3], "3,C,false,0.95,1,,,0.95");

    let md = table(&files, &["--digits", "2"]);
    assert!(md.contains("| 3 | C* | 0.50 (1) | - | 0.50* |"), "{md}");
    assert!(md.contains("| 1 | B | 1.00 (2) | 1.00 (1) | 1.00 |"), "{md}");
    assert!(md.contains("1 or 2 per entry"), "{md}");
}

#[test]
fn a_run_without_the_metric_makes_its_row_incomplete() {
    let s = Scratch::new("table-missing");
    let files = vec![
        report(&s, "a1.json", "A", "s1", 1.0, Some(0.9)),
        report(&s, "a2.json", "A", "s1", 1.0, None),
        report(&s, "b1.json", "B", "s1", 2.0, Some(0.1)),
    ];
    // ATE exists in all: both complete.
    let csv = table(&files, &["--format", "csv"]);
    assert!(csv.contains("1,A,true,1,1,1\r\n"), "{csv}");
    // R_p is missing from one run of A: A keeps the mean of the others but is incomplete.
    let csv = table(&files, &["--format", "csv", "--metric", "r_p"]);
    assert!(csv.contains("1,B,true,0.1,2,0.1\r\n"), "{csv}");
    assert!(csv.contains("2,A,false,0.9,1,0.9\r\n"), "{csv}");
}

#[test]
fn names_are_escaped_for_each_format() {
    let s = Scratch::new("table-escape");
    let files = vec![report(&s, "a.json", "a_b|c,\"d\"&%", "seq_1", 1.0, None)];
    let md = table(&files, &[]);
    assert!(md.contains("| a_b\\|c,\"d\"&% |"), "{md}");
    let csv = table(&files, &["--format", "csv"]);
    assert!(csv.contains("1,\"a_b|c,\"\"d\"\"&%\",true"), "{csv}");
    let tex = table(&files, &["--format", "latex"]);
    assert!(tex.contains("a\\_b|c,\"d\"\\&\\%"), "{tex}");
    assert!(tex.contains("seq\\_1"), "{tex}");
}

#[test]
fn files_that_are_not_reports_are_refused_with_their_name() {
    let s = Scratch::new("table-bad");
    let mut no_method = report_doc("m", "s", 1.0.into());
    no_method["run"].as_object_mut().expect("run").remove("method");
    let cases: [(&str, String, &str); 6] = [
        ("text.json", "not json at all".into(), "not a JSON report"),
        ("other.json", r#"{"schema": "evo/1"}"#.into(), "not a posegauge report"),
        ("noschema.json", r#"{"ape": 1}"#.into(), "schema missing"),
        (
            "norun.json",
            r#"{"schema": "posegauge.report/1", "ape": {}}"#.into(),
            "not a posegauge report: missing field `run`",
        ),
        ("nomethod.json", no_method.to_string(), "not a posegauge report: run: missing field `method`"),
        (
            "runs.json",
            r#"{"schema": "posegauge.runs/1", "runs": []}"#.into(),
            "not a posegauge report: missing field `failed`",
        ),
    ];
    for (name, text, why) in cases {
        let path = s.file(name, &text);
        let out = posegauge().arg("table").arg(&path).output().expect("run");
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(name) && err.contains(why), "{name}: {err}");
    }
    let out = posegauge().args(["table", "/nonexistent/r.json"]).output().expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/r.json"));
    let out = posegauge().args(["table"]).output().expect("run");
    assert_eq!(out.status.code(), Some(2), "no report is a usage error");
}

#[test]
fn a_report_given_twice_counts_once_with_a_warning() {
    let s = Scratch::new("table-twice");
    let a = report(&s, "a.json", "A", "s1", 1.0, None);
    let b = report(&s, "b.json", "A", "s1", 3.0, None);
    let out = posegauge().arg("table").args([&a, &b, &a]).args(["--format", "csv"]).output().expect("run");
    assert!(out.status.success());
    let csv = String::from_utf8_lossy(&out.stdout);
    assert!(csv.contains("1,A,true,2,1,2\r\n"), "mean of 1 and 3, not of 1, 3 and 1: {csv}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("warning") && err.contains("a.json") && err.contains("counted once"), "{err}");
}

#[test]
fn values_no_report_holds_are_refused_and_huge_ones_print_as_exponents() {
    let s = Scratch::new("table-values");
    let text = |v: &str| {
        let mut doc = report_doc("m", "s", serde_json::from_str(v).expect("value"));
        doc["robustness"]["r_p"] = 1.5.into();
        doc.to_string()
    };
    for (name, v) in [("string.json", "\"0.5\""), ("negative.json", "-1.0"), ("object.json", "{}")] {
        let path = s.file(name, &text(v));
        let out = posegauge().arg("table").arg(&path).output().expect("run");
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(name) && err.contains("ape.translation_m.rmse"), "{name}: {err}");
    }
    let path = s.file("rp.json", &text("1.0"));
    let out = posegauge().arg("table").arg(&path).args(["--metric", "r_p"]).output().expect("run");
    assert_eq!(out.status.code(), Some(2), "R_p 1.5 is outside [0, 1]");
    let huge = s.file("huge.json", &text("1.5e300"));
    let md = table(&[huge], &["--digits", "2"]);
    assert!(md.contains("| 1.50e300 (1) | 1.50e300 |"), "{md}");
    let multiline = report(&s, "nl.json", "line one\nline two", "s", 1.0, None);
    let md = table(std::slice::from_ref(&multiline), &[]);
    assert!(md.contains("| line one line two |"), "{md}");
    let tex = table(&[multiline], &["--format", "latex"]);
    assert!(tex.contains("line one line two"), "{tex}");
}

/// A report like [`report`] with the given alignment and RPE delta, robustness not computed.
fn report_with(dir: &Scratch, name: &str, method: &str, sequence: &str, ate: f64, align: &str, delta: f64) -> PathBuf {
    let mut doc = report_doc(method, sequence, ate.into());
    doc["association"]["method"] = "nearest".into();
    doc["association"]["max_dt_s"] = 0.01.into();
    doc["association"]["max_gap_s"] = 0.1.into();
    doc["association"]["t_offset_s"] = 0.0.into();
    doc["alignment"]["method"] = align.into();
    doc["rpe"]["delta"] = delta.into();
    doc["rpe"]["delta_unit"] = "frames".into();
    doc["rpe"]["all_pairs"] = false.into();
    doc["rpe"]["pairs_from"] = "estimate".into();
    doc["robustness"] =
        serde_json::json!({ "computed": false, "reason": "the reference is too sparse", "fix": "--knot-spacing 1" });
    dir.file(name, &doc.to_string())
}

#[test]
fn one_align_none_run_among_ten_posyaw_ones_is_refused_in_a_cell_unless_mixed_options() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("table-mixed");
    let ten = ten_trials(&data, &scratch, "rp", "MH_04");
    let gt = data.join(format!("{RPG}/vislam_rp/laptop_vislam_rp_MH_04/stamped_groundtruth.txt"));
    let est = data.join(format!("{RPG}/vislam_rp/laptop_vislam_rp_MH_04/stamped_traj_estimate0.txt"));
    let none = scratch.path("align_none.json");
    run(posegauge()
        .args(["eval", "--align", "none", "--robustness-align", "se3", "--method", "vislam_rp", "--sequence", "MH_04"])
        .arg("--ref")
        .arg(&gt)
        .arg("--est")
        .arg(&est)
        .arg("--json")
        .arg(&none));
    let out = posegauge().arg("table").arg(&ten).arg(&none).output().expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "mixed alignments were averaged: {}", String::from_utf8_lossy(&out.stdout));
    assert!(
        err.contains(
            "runs evaluated with different metric options in one cell (vislam_rp on MH_04): alignment.method is posyaw in "
        ) && err.contains("rp_MH_04.json (runs 0–9) but none in ")
            && err.contains("align_none.json")
            && err.contains("give --mixed-options to combine them anyway"),
        "{err}"
    );
    // R_p does not depend on the APE alignment: both use --robustness-align se3, so no refusal.
    let ok = posegauge().arg("table").arg(&ten).arg(&none).args(["--metric", "r_p"]).output().expect("run");
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));

    let out = posegauge().arg("table").arg(&ten).arg(&none).args(["--mixed-options", "--format", "csv"]).output();
    let out = out.expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("warning") && err.contains("(combined anyway: --mixed-options)"), "{err}");
}

#[test]
fn rows_evaluated_with_different_options_are_refused_in_one_table_and_the_option_is_named() {
    let s = Scratch::new("table-mixed-rows");
    let a = report_with(&s, "a.json", "A", "s1", 1.0, "se3", 1.0);
    let b = report_with(&s, "b.json", "B", "s1", 2.0, "sim3", 1.0);
    let out = posegauge().arg("table").args([&a, &b]).output().expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    let want = format!(
        "runs evaluated with different metric options in one table: alignment.method is se3 in {} (A on s1) but sim3 in {} (B on s1)",
        a.display(),
        b.display()
    );
    assert!(err.contains(&want), "{err}");
    // The RPE delta matters for RPE only.
    let c = report_with(&s, "c.json", "B", "s1", 2.0, "se3", 10.0);
    let ate = posegauge().arg("table").args([&a, &c]).output().expect("run");
    assert!(ate.status.success(), "{}", String::from_utf8_lossy(&ate.stderr));
    let rpe = posegauge().arg("table").args([&a, &c]).args(["--metric", "rpe"]).output().expect("run");
    assert_eq!(rpe.status.code(), Some(2));
    let err = String::from_utf8_lossy(&rpe.stderr);
    let want = format!("rpe.delta is 1.0 in {} (A on s1) but 10.0 in {} (B on s1)", a.display(), c.display());
    assert!(err.contains(&want), "{err}");
    // Robustness not computed (`{"computed": false, …}`): no value, the row is incomplete.
    let csv = table(&[a], &["--metric", "r_p", "--format", "csv"]);
    assert!(csv.contains(",A,false,,,\r\n"), "{csv}");
}

#[test]
fn spread_shows_the_population_std_and_run_count_of_each_entry() {
    let s = Scratch::new("table-spread");
    let files = vec![
        report(&s, "a1.json", "A", "s1", 1.0, Some(0.9)),
        report(&s, "a2.json", "A", "s1", 3.0, None),
        report(&s, "a3.json", "A", "s1", 2.0, Some(0.5)),
        report(&s, "b1.json", "B", "s1", 4.0, Some(0.1)),
    ];
    let md = table(&files, &["--spread", "--digits", "3"]);
    // A: 1, 3, 2: mean 2, population std sqrt(2/3) = 0.816.
    assert!(md.contains("| 1 | A | 2.000 ± 0.816 (n=3) (1) | 2.000 |"), "{md}");
    assert!(md.contains("| 2 | B | 4.000 ± 0.000 (n=1) (2) | 4.000 |"), "{md}");
    assert!(md.contains("mean ± population standard deviation over its n runs"), "{md}");
    let md = table(&files, &["--spread", "--metric", "r_p", "--digits", "2"]);
    assert!(md.contains("0.70 ± 0.20 (n=2 of 3) (1)"), "a run without R_p: {md}");
    let tex = table(&files, &["--spread", "--format", "latex"]);
    assert!(tex.contains("2.000 $\\pm$ 0.816 (n=3)\\textsuperscript{1}"), "{tex}");
    let csv = table(&files, &["--spread", "--format", "csv"]);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "rank,method,complete,s1,s1_rank,s1_std,s1_n,average");
    assert_eq!(lines[1], format!("1,A,true,2,1,{},3,2", (2.0f64 / 3.0).sqrt()));
}

#[test]
fn spread_of_ten_trials_is_the_aggregate_std_of_their_runs_document() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("table-spread-rpg");
    let doc = ten_trials(&data, &scratch, "ba", "V1_02");
    let csv = table(std::slice::from_ref(&doc), &["--spread", "--format", "csv"]);
    let runs = common::compare::json(&doc);
    let agg = &runs["aggregate"]["metrics"]["ape_translation_rmse_m"];
    let row: Vec<&str> = csv.lines().nth(1).expect("row").split(',').collect();
    let (mean, std): (f64, f64) = (row[3].parse().expect("mean"), row[5].parse().expect("std"));
    assert!(common::rel(mean, agg["mean"].as_f64().expect("mean")) < 1e-12, "{csv}");
    assert!(common::rel(std, agg["std"].as_f64().expect("std")) < 1e-9, "{csv} vs {agg}");
    assert_eq!(row[6], "10");
}
