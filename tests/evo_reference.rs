//! Every row of `../shared/data/evo_reference_results.csv` (evo 1.38.1 on real data) reproduced:
//! same count, and rmse, mean, median, std, min, max and sse within 1e-9 relative, by the library
//! (every row) and by the `posegauge eval` binary's JSON report (a sample of the rows, with every
//! kind of row in it). Each comparison is written `rel ≤ tol` so that a NaN fails it.

mod common;

use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::eval::{EvalOptions, evaluate};
use posegauge_evaluator::relative::{DeltaUnit, PairOptions};
use posegauge_evaluator::stats::ErrorStats;
use posegauge_shared::formats::{ReadOptions, read_trajectory};
use std::collections::BTreeMap;

const TOLERANCE: f64 = 1e-9;

/// Whether `a` is within [`TOLERANCE`] relative of evo's `b`; false when either is NaN.
fn within(a: f64, b: f64) -> bool {
    common::rel(a, b) <= TOLERANCE
}

struct Row {
    pair: String,
    fmt: String,
    variant: String,
    reference: String,
    estimate: String,
    args: String,
    n_pairs: u64,
    scale: Option<f64>,
    stats: [f64; 7],
}

fn rows(csv: &str) -> Vec<Row> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("column {name}"));
    let (c_pair, c_fmt, c_variant, c_ref, c_est, c_args, c_pairs, c_scale) =
        (col("pair"), col("fmt"), col("variant"), col("ref"), col("est"), col("args"), col("n_pairs"), col("scale"));
    let stat_cols = ["rmse", "mean", "median", "std", "min", "max", "sse"].map(col);
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), header.len(), "row has {} fields: {l}", f.len());
            Row {
                pair: f[c_pair].into(),
                fmt: f[c_fmt].into(),
                variant: f[c_variant].into(),
                reference: f[c_ref].into(),
                estimate: f[c_est].into(),
                args: f[c_args].into(),
                n_pairs: f[c_pairs].parse().expect("n_pairs"),
                scale: f[c_scale].parse().ok(),
                stats: stat_cols.map(|c| f[c].parse().expect("statistic")),
            }
        })
        .collect()
}

/// What the evo command line of a row asks for.
struct Variant {
    align: AlignMethod,
    rpe: Option<PairOptions>,
    rotation: bool,
}

fn variant(args: &str) -> Variant {
    let words: Vec<&str> = args.split_whitespace().collect();
    let has = |w: &str| words.contains(&w);
    let value = |w: &str| words.iter().position(|x| *x == w).map(|i| words[i + 1]);
    let align = if has("-as") {
        AlignMethod::Sim3
    } else if has("-a") {
        AlignMethod::Se3
    } else {
        AlignMethod::None
    };
    let rpe = value("--delta").map(|d| {
        let unit = match value("--delta_unit") {
            Some("f") => DeltaUnit::Frames,
            Some("m") => DeltaUnit::Meters,
            other => panic!("delta unit {other:?} not in the reference set"),
        };
        PairOptions::new(d.parse().expect("delta"), unit, false).expect("delta")
    });
    let rotation = value("-r") == Some("angle_deg");
    Variant { align, rpe, rotation }
}

#[test]
fn every_evo_reference_row_is_reproduced_to_1e9_relative() {
    let Some(data) = common::shared_data() else { return };
    let csv = std::fs::read_to_string(data.join("evo_reference_results.csv")).expect("csv");
    let rows = rows(&csv);
    assert_eq!(rows.len(), 182, "the reference file lists 182 evo runs");
    let mut cache = BTreeMap::new();
    let mut load = |path: &str| {
        cache
            .entry(path.to_string())
            .or_insert_with(|| read_trajectory(&data.join(path), &ReadOptions::default()).expect(path))
            .clone()
    };
    let mut failures = Vec::new();
    let mut checked = 0;
    let mut worst = (0.0f64, String::new());
    for row in &rows {
        let reference = load(&row.reference);
        let estimate = load(&row.estimate);
        let v = variant(&row.args);
        let opts = EvalOptions {
            align: v.align,
            rpe: v.rpe.unwrap_or(PairOptions::new(1.0, DeltaUnit::Frames, false).unwrap()),
            ..EvalOptions::default()
        };
        let report =
            evaluate(&reference, &estimate, &opts).unwrap_or_else(|e| panic!("{} {}: {e}", row.pair, row.variant));
        let section = if v.rpe.is_some() {
            (&report.rpe.translation_m, &report.rpe.rotation_deg)
        } else {
            (&report.ape.translation_m, &report.ape.rotation_deg)
        };
        let stats: ErrorStats = if v.rotation { *section.1 } else { *section.0 }.expect("statistics");
        let ours = [stats.rmse, stats.mean, stats.median.expect("median"), stats.std, stats.min, stats.max, stats.sse];
        let names = ["rmse", "mean", "median", "std", "min", "max", "sse"];
        if stats.count != row.n_pairs {
            failures.push(format!("{} {}: count {} vs evo {}", row.pair, row.variant, stats.count, row.n_pairs));
        }
        for ((name, a), b) in names.iter().zip(ours).zip(row.stats) {
            if common::rel(a, b) > worst.0 {
                worst = (common::rel(a, b), format!("{} {} {name}", row.pair, row.variant));
            }
            if !within(a, b) {
                failures.push(format!(
                    "{} {}: {name} {a:.17e} vs evo {b:.17e} (rel {:.1e})",
                    row.pair,
                    row.variant,
                    common::rel(a, b)
                ));
            }
        }
        if let Some(scale) = row.scale
            && !within(report.alignment.scale, scale)
        {
            failures.push(format!("{} {}: scale {} vs evo {scale}", row.pair, row.variant, report.alignment.scale));
        }
        checked += 1;
    }
    assert!(failures.is_empty(), "{} of {checked} rows differ from evo:\n{}", failures.len(), failures.join("\n"));
    eprintln!("{checked} evo rows reproduced within {TOLERANCE:e} relative; worst {:.1e} ({})", worst.0, worst.1);
}

/// `posegauge eval` arguments for a row: the formats from the `fmt` column (EuRoC rows have a TUM
/// estimate) and the evo flags of its `args` mapped one by one (`-a` → `--align se3`, `-as` →
/// `--align sim3`, neither → `--align none`, `--delta D --delta_unit f|m` → `--delta D
/// --delta-unit frames|meters`); `-r angle_deg` only chooses the section that is compared.
fn binary_args(data: &std::path::Path, row: &Row) -> Vec<String> {
    let (ref_format, est_format) = match row.fmt.as_str() {
        "tum" => ("tum", "tum"),
        "euroc" => ("euroc", "tum"),
        "kitti" => ("kitti", "kitti"),
        other => panic!("format {other:?} not in the reference set"),
    };
    let mut args: Vec<String> = vec![
        "eval".into(),
        "--ref".into(),
        data.join(&row.reference).display().to_string(),
        "--est".into(),
        data.join(&row.estimate).display().to_string(),
        "--ref-format".into(),
        ref_format.into(),
        "--est-format".into(),
        est_format.into(),
        "--json".into(),
        "-".into(),
    ];
    let words: Vec<&str> = row.args.split_whitespace().collect();
    let mut k = 0;
    let mut align = "none";
    while k < words.len() {
        match words[k] {
            "-a" => align = "se3",
            "-as" => align = "sim3",
            "--delta" => {
                args.extend(["--delta".into(), words[k + 1].into()]);
                k += 1;
            }
            "--delta_unit" => {
                let unit = match words[k + 1] {
                    "f" => "frames",
                    "m" => "meters",
                    other => panic!("delta unit {other:?} not in the reference set"),
                };
                args.extend(["--delta-unit".into(), unit.into()]);
                k += 1;
            }
            "-r" => k += 1,
            other => panic!("evo flag {other:?} not in the reference set"),
        }
        k += 1;
    }
    args.extend(["--align".into(), align.into()]);
    args
}

/// The rows the binary test runs: every 7th row, and the first row of every kind (tool, format,
/// evo arguments) that sample misses.
fn sample(rows: &[Row]) -> Vec<usize> {
    let kind = |r: &Row| (r.fmt.clone(), r.args.clone());
    let mut picked: Vec<usize> = (0..rows.len()).step_by(7).collect();
    let mut kinds: std::collections::BTreeSet<_> = picked.iter().map(|&i| kind(&rows[i])).collect();
    for (i, r) in rows.iter().enumerate() {
        if kinds.insert(kind(r)) {
            picked.push(i);
        }
    }
    picked.sort_unstable();
    picked
}

#[test]
fn the_posegauge_binary_reproduces_a_sample_of_the_evo_rows() {
    let Some(data) = common::shared_data() else { return };
    let csv = std::fs::read_to_string(data.join("evo_reference_results.csv")).expect("csv");
    let rows = rows(&csv);
    let picked = sample(&rows);
    let kinds: std::collections::BTreeSet<_> = rows.iter().map(|r| (r.fmt.as_str(), r.args.as_str())).collect();
    assert!(picked.len() >= 26 && picked.len() >= kinds.len(), "{} rows sampled", picked.len());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(2, 8);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&i) = picked.get(k) else { break };
                    let row = &rows[i];
                    let out = common::posegauge().args(binary_args(&data, row)).output().expect("run posegauge");
                    results.lock().unwrap().push((i, out));
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|(i, _)| *i);
    let mut failures = Vec::new();
    for (i, out) in &results {
        let row = &rows[*i];
        let label = format!("row {} ({} {} `{}`)", i + 2, row.pair, row.variant, row.args);
        if !out.status.success() {
            failures.push(format!("{label}: exit {:?}: {}", out.status.code(), String::from_utf8_lossy(&out.stderr)));
            continue;
        }
        let report: serde_json::Value = match serde_json::from_slice(&out.stdout) {
            Ok(v) => v,
            Err(e) => {
                failures.push(format!("{label}: JSON report does not parse: {e}"));
                continue;
            }
        };
        common::compare::checked(&report, &label);
        let v = variant(&row.args);
        let section = match (v.rpe.is_some(), v.rotation) {
            (false, false) => "/ape/translation_m",
            (false, true) => "/ape/rotation_deg",
            (true, false) => "/rpe/translation_m",
            (true, true) => "/rpe/rotation_deg",
        };
        let count = report.pointer(&format!("{section}/count")).and_then(|c| c.as_u64());
        if count != Some(row.n_pairs) {
            failures.push(format!("{label}: {section}/count {count:?} vs evo {}", row.n_pairs));
        }
        let names = ["rmse", "mean", "median", "std", "min", "max", "sse"];
        for (name, evo) in names.iter().zip(row.stats) {
            // A missing or null field reads as NaN, which `within` rejects.
            let ours = report.pointer(&format!("{section}/{name}")).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
            if !within(ours, evo) {
                failures.push(format!("{label}: {section}/{name} {ours:.17e} vs evo {evo:.17e}"));
            }
        }
        if let Some(scale) = row.scale {
            let ours = report.pointer("/alignment/scale").and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
            if !within(ours, scale) {
                failures.push(format!("{label}: alignment scale {ours} vs evo {scale}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} sampled rows differ from evo:\n{}",
        failures.len(),
        results.len(),
        failures.join("\n")
    );
    eprintln!("the binary reproduces {} sampled evo rows ({} kinds) within {TOLERANCE:e}", results.len(), kinds.len());
}
