//! Every row of `../shared/data/evo_reference_results.csv` (evo 1.38.1 on real data) reproduced:
//! same count, and rmse, mean, median, std, min, max and sse within 1e-9 relative.

mod common;

use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::eval::{EvalOptions, evaluate};
use posegauge_evaluator::relative::{DeltaUnit, PairOptions};
use posegauge_evaluator::stats::ErrorStats;
use posegauge_shared::formats::{ReadOptions, read_trajectory};
use std::collections::BTreeMap;

const TOLERANCE: f64 = 1e-9;

struct Row {
    pair: String,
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
    let (c_pair, c_variant, c_ref, c_est, c_args, c_pairs, c_scale) =
        (col("pair"), col("variant"), col("ref"), col("est"), col("args"), col("n_pairs"), col("scale"));
    let stat_cols = ["rmse", "mean", "median", "std", "min", "max", "sse"].map(col);
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), header.len(), "row has {} fields: {l}", f.len());
            Row {
                pair: f[c_pair].into(),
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
    let rpe = value("--delta").map(|d| PairOptions {
        delta: d.parse().expect("delta"),
        unit: match value("--delta_unit") {
            Some("f") => DeltaUnit::Frames,
            Some("m") => DeltaUnit::Meters,
            other => panic!("delta unit {other:?} not in the reference set"),
        },
        all_pairs: false,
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
            rpe: v.rpe.unwrap_or(PairOptions { delta: 1.0, unit: DeltaUnit::Frames, all_pairs: false }),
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
            if common::rel(a, b) > TOLERANCE {
                failures.push(format!(
                    "{} {}: {name} {a:.17e} vs evo {b:.17e} (rel {:.1e})",
                    row.pair,
                    row.variant,
                    common::rel(a, b)
                ));
            }
        }
        if let Some(scale) = row.scale
            && common::rel(report.alignment.scale, scale) > TOLERANCE
        {
            failures.push(format!("{} {}: scale {} vs evo {scale}", row.pair, row.variant, report.alignment.scale));
        }
        checked += 1;
    }
    assert!(failures.is_empty(), "{} of {checked} rows differ from evo:\n{}", failures.len(), failures.join("\n"));
    eprintln!("{checked} evo rows reproduced within {TOLERANCE:e} relative; worst {:.1e} ({})", worst.0, worst.1);
}
