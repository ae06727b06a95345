//! `posegauge eval --subt-scorer` against the SubT-MRS released scorer (superxslam/Robustness_Metric,
//! METRICS.md section 5b) run step by step with evo 1.38 (tests/fixtures/subt_scorer.py, its two evo
//! calls adapted to evo 1.38's signatures): `r_p`, `r_r` and every band's F-score within 1e-5,
//! `matched` and `rpe_pairs` equal, on real pairs from `../shared/data` and on generated pairs.
//! The comparison with the live scorer is skipped with a message when python3 cannot import evo
//! 1.38, and fails then when `CI=true`; the pinned values need only the data.

mod common;

use posegauge_shared::rng::SplitMix64;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

const TOLERANCE: f64 = 1e-5;

/// Three real pairs and the released scorer's values on them, produced by
/// `python3 tests/fixtures/subt_scorer.py REF EST …` with these files of ../shared/data/evo
/// (evo 1.38.0, numpy 2.4): (reference, estimate, matched, r_p, r_r).
const PINNED: [(&str, &str, u64, f64, f64); 3] = [
    ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", 788, 0.9886078834533691, 0.9854444265365601),
    ("fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", 2394, 0.9937193989753723, 0.9900078177452087),
    ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", 32, 0.772463858127594, 0.811833381652832),
];

/// `posegauge eval --subt-scorer` on a pair: its `subt_scorer` section.
fn posegauge_section(reference: &Path, estimate: &Path) -> Value {
    let out = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .args(["--subt-scorer", "--json", "-"])
        .output()
        .expect("run posegauge eval");
    assert!(out.status.success(), "eval --subt-scorer failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let report = common::compare::parse(&String::from_utf8_lossy(&out.stdout), "eval --subt-scorer report");
    report["subt_scorer"].clone()
}

/// Asserts `a` (posegauge) within [`TOLERANCE`] of `b` (the released scorer), NaN failing;
/// returns the difference.
fn close(a: &Value, b: &Value, what: &str) -> f64 {
    let (a, b) = (a.as_f64().unwrap_or(f64::NAN), b.as_f64().unwrap_or(f64::NAN));
    let diff = (a - b).abs();
    assert!(diff <= TOLERANCE, "{what}: posegauge {a} vs released scorer {b}");
    diff
}

#[test]
fn pinned_values_on_three_real_pairs() {
    let Some(data) = common::shared_data() else { return };
    for (reference, estimate, matched, r_p, r_r) in PINNED {
        let s = posegauge_section(&data.join("evo").join(reference), &data.join("evo").join(estimate));
        let what = estimate.to_string();
        assert_eq!(s["matched"].as_u64(), Some(matched), "{what}: matched");
        assert_eq!(s["rpe_pairs"].as_u64(), Some(matched - 1), "{what}: rpe_pairs");
        close(&s["r_p"], &r_p.into(), &format!("{what} r_p"));
        close(&s["r_r"], &r_r.into(), &format!("{what} r_r"));
        assert_eq!(s["thresholds"].as_array().map(Vec::len), Some(10), "{what}: ten bands");
    }
}

/// A generated pair for `seed`: a reference at 40–100 Hz on a smooth 3-D path, an estimate at
/// 10–30 Hz with jittered stamps starting up to 2 s later or earlier, and noise whose size puts
/// the per-frame errors across the scorer's thresholds.
fn generated_pair(dir: &common::Scratch, seed: u64) -> (PathBuf, PathBuf) {
    let mut rng = SplitMix64::new(seed);
    let motion = |t: f64| {
        let p = [3.0 * (0.3 * t).sin(), 2.0 * (0.2 * t).cos(), 0.5 * (0.7 * t).sin()];
        (p, [0.4 * t, 0.3 * (0.5 * t).sin(), 0.2 * (0.9 * t).cos()])
    };
    let start_ns = 1_600_000_000_000_000_000 + (rng.next_u64() % 1_000_000_000) as i64;
    let ref_period_ns = 10_000_000 + (rng.next_u64() % 15_000_000) as i64;
    let (mut reference, mut estimate) = (String::new(), String::new());
    let n_ref = (40_000_000_000 / ref_period_ns) as usize;
    for k in 0..n_ref as i64 {
        let t_ns = start_ns + k * ref_period_ns;
        let (p, ypr) = motion((t_ns - start_ns) as f64 * 1e-9);
        common::tum_line(&mut reference, t_ns, p, ypr);
    }
    let est_period_ns = 33_000_000 + (rng.next_u64() % 66_000_000) as i64;
    let est_start_ns = start_ns + (common::unit(&mut rng) * 2e9) as i64;
    let noise = 0.02 + 0.2 * (common::unit(&mut rng) + 1.0);
    for k in 0..(35_000_000_000 / est_period_ns) {
        let t_ns = est_start_ns + k * est_period_ns + (common::unit(&mut rng) * 3e6) as i64;
        let (mut p, mut ypr) = motion((t_ns - start_ns) as f64 * 1e-9);
        for v in p.iter_mut().chain(ypr.iter_mut()) {
            *v += noise * common::unit(&mut rng);
        }
        common::tum_line(&mut estimate, t_ns, p, ypr);
    }
    (dir.file(&format!("ref_{seed}.txt"), &reference), dir.file(&format!("est_{seed}.txt"), &estimate))
}

#[test]
fn equals_the_released_scorer_run_with_evo_on_real_and_generated_pairs() {
    let Some(data) = common::shared_data() else { return };
    if !common::evo_available() {
        return;
    }
    let dir = common::Scratch::new("subt-scorer");
    let mut pairs: Vec<(PathBuf, PathBuf)> = [
        ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"),
        ("fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
        ("fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt"),
        ("freiburg1_xyz-rgbdslam.txt", "freiburg1_xyz-groundtruth.txt"),
    ]
    .iter()
    .map(|(r, e)| (data.join("evo").join(r), data.join("evo").join(e)))
    .collect();
    pairs.extend((0..4).map(|seed| generated_pair(&dir, 0x5b7 + seed)));
    let out = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/subt_scorer.py"))
        .args(pairs.iter().flat_map(|(r, e)| [r, e]))
        .env("MPLBACKEND", "Agg")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("run tests/fixtures/subt_scorer.py");
    assert!(out.status.success(), "released scorer failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let expected: Vec<Value> = serde_json::from_slice(&out.stdout).expect("scorer JSON");
    let (mut spread, mut worst) = (Vec::new(), 0.0_f64);
    for ((reference, estimate), want) in pairs.iter().zip(&expected) {
        let got = posegauge_section(reference, estimate);
        let what = estimate.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(got["matched"], want["matched"], "{what}: matched");
        assert_eq!(got["rpe_pairs"], want["rpe_pairs"], "{what}: rpe_pairs");
        close(&got["t_offset_s"], &want["t_offset_s"], &format!("{what} t_offset_s"));
        worst = worst.max(close(&got["r_p"], &want["r_p"], &format!("{what} r_p")));
        worst = worst.max(close(&got["r_r"], &want["r_r"], &format!("{what} r_r")));
        let (g, w) = (got["thresholds"].as_array().unwrap(), want["thresholds"].as_array().unwrap());
        assert_eq!(g.len(), w.len(), "{what}: bands");
        for (a, b) in g.iter().zip(w) {
            for key in ["tau", "h", "width", "f_t", "f_r"] {
                worst = worst.max(close(&a[key], &b[key], &format!("{what} band {} {key}", b["tau"])));
            }
        }
        spread.push(want["r_p"].as_f64().unwrap());
    }
    eprintln!("{} pairs, worst difference {worst:e}, r_p of the scorer {spread:?}", pairs.len());
    // The generated noise must put the scores across the range, or the comparison proves little.
    let generated = &spread[4..];
    assert!(generated.iter().any(|&r| r < 0.8) && generated.iter().any(|&r| r > 0.2), "generated r_p {generated:?}");
}

#[test]
fn table_ranks_by_it_and_plot_draws_its_bands() {
    let Some(data) = common::shared_data() else { return };
    let dir = common::Scratch::new("subt-scorer-table-plot");
    let reference = data.join("evo/fr2_desk_groundtruth.txt");
    let mut reports = Vec::new();
    for est in ["fr2_desk_ORB.txt", "fr2_desk_ORB_kf_mono.txt"] {
        let json = dir.path(&format!("{est}.json"));
        let out = common::posegauge()
            .arg("eval")
            .arg("--ref")
            .arg(&reference)
            .arg("--est")
            .arg(data.join("evo").join(est))
            .args(["--subt-scorer", "--sequence", "fr2_desk", "--json"])
            .arg(&json)
            .output()
            .expect("run eval");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        common::compare::json(&json);
        reports.push(json);
    }
    let out = common::posegauge()
        .args(["table", "--metric", "subt_r_p", "--format", "csv"])
        .args(&reports)
        .output()
        .expect("run table");
    let csv = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{csv}{}", String::from_utf8_lossy(&out.stderr));
    // The pinned values: ORB 0.99372 ranks above the monocular keyframes' 0.89443.
    assert!(csv.contains("0.99371") && csv.contains("0.89442"), "{csv}");
    let figures = dir.path("figures");
    let out = common::posegauge().arg("plot").arg("--out").arg(&figures).args(&reports).output().expect("run plot");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let written: Vec<String> = std::fs::read_dir(&figures)
        .expect("figures")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert!(written.iter().any(|f| f.ends_with("_subt_scorer.png")), "{written:?}");
}
