//! The streaming engine against the batch (METRICS.md section 7) on every real pair in
//! `../shared/data`: the samples of both files are pushed interleaved in stamp order (the
//! reference first on ties), then with either stream running ahead, and the report must agree
//! with `eval::evaluate` on the same trajectories and options: matched count, `|G|` and `|E|`
//! exactly; `R_p`, `R_r` within 1e-12 absolute; ATE rmse, sse, count and the alignment within
//! 1e-9 relative; RPE (frames) rmse, mean, std, min, max and count within 1e-9 relative.

use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::associate::AssociationOptions;
use posegauge_evaluator::eval::{EvalOptions, RobustnessAlign, evaluate};
use posegauge_evaluator::relative::{DeltaUnit, PairOptions};
use posegauge_evaluator::report::Report;
use posegauge_evaluator::stats::ErrorStats;
use posegauge_evaluator::stream::{APE_DEFERRED_PAIRS, StreamEngine};
use posegauge_shared::Trajectory;
use posegauge_shared::formats::{ReadOptions, read_trajectory};
use std::path::{Path, PathBuf};

const RELATIVE: f64 = 1e-9;
const ROBUSTNESS_ABSOLUTE: f64 = 1e-12;

/// `../shared/data` beside the repository, or `None` (with a message) when it is absent.
/// Panics when absent and `CI=true`: CI must run every data test.
fn shared_data() -> Option<PathBuf> {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"));
    if dir.join("evo_reference_results.csv").is_file() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("../shared/data is missing at {} and CI=true: data tests must run in CI", dir.display());
    }
    eprintln!("skipping: ../shared/data is absent ({})", dir.display());
    None
}

/// One real pair: name, reference, estimate, optional KITTI times file for both.
struct Pair {
    name: String,
    reference: PathBuf,
    estimate: PathBuf,
    times: Option<PathBuf>,
}

/// Every real pair with stamps, as listed in `../shared/data/README.md`.
fn pairs(data: &Path) -> Vec<Pair> {
    let evo = data.join("evo");
    let pair = |name: &str, r: PathBuf, e: PathBuf| Pair { name: name.into(), reference: r, estimate: e, times: None };
    let mut out = vec![
        pair("fr2_desk_ORB", evo.join("fr2_desk_groundtruth.txt"), evo.join("fr2_desk_ORB.txt")),
        pair("fr2_desk_ORB_kf_mono", evo.join("fr2_desk_groundtruth.txt"), evo.join("fr2_desk_ORB_kf_mono.txt")),
        pair("fr1_xyz_rgbdslam", evo.join("freiburg1_xyz-groundtruth.txt"), evo.join("freiburg1_xyz-rgbdslam.txt")),
        pair(
            "fr1_xyz_rgbdslam_drift",
            evo.join("freiburg1_xyz-groundtruth.txt"),
            evo.join("freiburg1_xyz-rgbdslam_drift.txt"),
        ),
        pair(
            "fr1_xyz_rgbdslam_drift_short",
            evo.join("freiburg1_xyz-groundtruth.txt"),
            evo.join("freiburg1_xyz-rgbdslam_drift_short.txt"),
        ),
        pair(
            "fr1_xyz_ORB_kf_mono",
            evo.join("freiburg1_xyz-groundtruth.txt"),
            evo.join("freiburg1_xyz-ORB_kf_mono.txt"),
        ),
        pair("V102_euroc_csv", evo.join("V102_groundtruth.csv"), evo.join("V102.txt")),
    ];
    let rpg = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop");
    for seq in ["MH_04", "V1_02"] {
        let gt = rpg.join(format!("vislam_rp/laptop_vislam_rp_{seq}/stamped_groundtruth.txt"));
        if seq == "V1_02" {
            out.push(pair("V102_rpg_gt", gt.clone(), evo.join("V102.txt")));
        }
        for k in 0..10 {
            out.push(pair(
                &format!("rpg_vislam_rp_{seq}_est{k}"),
                gt.clone(),
                rpg.join(format!("vislam_rp/laptop_vislam_rp_{seq}/stamped_traj_estimate{k}.txt")),
            ));
            out.push(pair(
                &format!("rpg_vislam_ba_{seq}_est{k}"),
                gt.clone(),
                rpg.join(format!("vislam_ba/laptop_vislam_ba_{seq}/stamped_ba_estimate{k}.txt")),
            ));
        }
    }
    for est in ["KITTI_00_ORB.txt", "KITTI_00_SPTAM.txt"] {
        out.push(Pair {
            name: est.trim_end_matches(".txt").into(),
            reference: evo.join("KITTI_00_gt.txt"),
            estimate: evo.join(est),
            times: Some(evo.join("KITTI_00_gt_times.txt")),
        });
    }
    out
}

fn read(path: &Path, times: Option<&PathBuf>) -> Trajectory {
    let opts = ReadOptions { format: None, kitti_times: times.cloned(), sort: false, ..ReadOptions::default() };
    read_trajectory(path, &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The options of `posegauge eval` by default (se3, nearest 10 ms, RPE 1 frame, robustness on).
fn default_options() -> EvalOptions {
    EvalOptions::default()
}

/// When each stream's samples are delivered: `stamp − lead`, never earlier than the previous
/// delivery of the same stream. `lead_ns(k)` is the lead of sample `k`.
fn deliveries(stamps: &[i64], lead_ns: impl Fn(usize) -> i64) -> Vec<i64> {
    let mut last = i64::MIN;
    stamps
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            last = last.max(t - lead_ns(k));
            last
        })
        .collect()
}

/// Runs the stream over both trajectories, delivered at the given times (the reference first on
/// equal delivery times), and returns its report.
fn stream(reference: &Trajectory, est: &Trajectory, opts: &EvalOptions, ref_at: &[i64], est_at: &[i64]) -> Report {
    let mut engine = StreamEngine::new(opts).expect("stream options");
    let (rs, es) = (reference.stamps_ns.as_ref().expect("stamps"), est.stamps_ns.as_ref().expect("stamps"));
    let (mut i, mut j) = (0, 0);
    while i < rs.len() || j < es.len() {
        if j >= es.len() || (i < rs.len() && ref_at[i] <= est_at[j]) {
            engine.push_reference(rs[i], &reference.poses[i]);
            i += 1;
        } else {
            engine.push_estimate(es[j], &est.poses[j]);
            j += 1;
        }
    }
    engine.finish()
}

/// A deterministic pseudo-random lead in `[0, max]` for sample `k`.
fn jitter(k: usize, max_ns: i64, seed: u64) -> i64 {
    let mut x = (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ seed;
    x ^= x >> 31;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 29;
    (x % (max_ns as u64 + 1)) as i64
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b { 0.0 } else { (a - b).abs() / b.abs().max(1e-300) }
}

/// Whether `a` is within `tol` relative of `e`. Written as `rel ≤ tol` so that a NaN on either
/// side (or `∞` against `∞`, whose difference is NaN) is never within: every check below fails on
/// it, where a `rel > tol` test would let a NaN through.
fn within(a: f64, e: f64, tol: f64) -> bool {
    rel(a, e) <= tol
}

/// Whether `|a − e| ≤ tol`; false on NaN, like [`within`].
fn within_abs(a: f64, e: f64, tol: f64) -> bool {
    (a - e).abs() <= tol
}

/// Every difference between the stream report and the batch report that section 7 forbids.
fn differences(name: &str, s: &Report, b: &Report) -> Vec<String> {
    let mut out = Vec::new();
    let mut close = |what: &str, a: f64, e: f64, tol: f64| {
        if !within(a, e, tol) {
            out.push(format!("{name}: {what} {a:.17e} vs batch {e:.17e} (rel {:.1e})", rel(a, e)));
        }
    };
    let (sa, ba) = (&s.alignment, &b.alignment);
    close("alignment.scale", sa.scale, ba.scale, RELATIVE);
    close("alignment.rotation", (sa.rotation - ba.rotation).norm() + 1.0, 1.0, RELATIVE);
    close(
        "alignment.translation",
        (sa.translation - ba.translation).norm() + ba.translation.norm(),
        ba.translation.norm(),
        RELATIVE,
    );
    let stats =
        |what: &str, a: &Option<ErrorStats>, e: &Option<ErrorStats>, all: bool, out: &mut Vec<String>| match (a, e) {
            (Some(a), Some(e)) => {
                if a.count != e.count {
                    out.push(format!("{name}: {what}.count {} vs batch {}", a.count, e.count));
                }
                let mut fields = vec![("rmse", a.rmse, e.rmse), ("sse", a.sse, e.sse)];
                if all {
                    fields.extend([
                        ("mean", a.mean, e.mean),
                        ("std", a.std, e.std),
                        ("min", a.min, e.min),
                        ("max", a.max, e.max),
                    ]);
                }
                for (f, x, y) in fields {
                    if !within(x, y, RELATIVE) {
                        out.push(format!("{name}: {what}.{f} {x:.17e} vs batch {y:.17e} (rel {:.1e})", rel(x, y)));
                    }
                }
            }
            (None, None) => {}
            _ => out.push(format!("{name}: {what} present in one report only")),
        };
    if s.association.matched != b.association.matched {
        out.push(format!("{name}: matched {} vs batch {}", s.association.matched, b.association.matched));
    }
    if s.association.unmatched_by_reason != b.association.unmatched_by_reason {
        out.push(format!(
            "{name}: unmatched {:?} vs batch {:?}",
            s.association.unmatched_by_reason, b.association.unmatched_by_reason
        ));
    }
    // Up to APE_DEFERRED_PAIRS pairs every APE error is taken under the final alignment.
    let all_final = s.association.matched <= APE_DEFERRED_PAIRS as u64;
    stats("ape.translation_m", &s.ape.translation_m, &b.ape.translation_m, all_final, &mut out);
    if all_final {
        stats("ape.rotation_deg", &s.ape.rotation_deg, &b.ape.rotation_deg, true, &mut out);
        for (what, x, y) in [
            ("ape.translation_m.median", &s.ape.translation_m, &b.ape.translation_m),
            ("ape.rotation_deg.median", &s.ape.rotation_deg, &b.ape.rotation_deg),
        ] {
            let (x, y) = (x.and_then(|x| x.median), y.and_then(|y| y.median));
            if !x.zip(y).is_some_and(|(x, y)| within(x, y, RELATIVE)) {
                out.push(format!("{name}: {what} {x:?} vs batch {y:?}"));
            }
        }
    }
    stats("rpe.translation_m", &s.rpe.translation_m, &b.rpe.translation_m, true, &mut out);
    stats("rpe.rotation_deg", &s.rpe.rotation_deg, &b.rpe.rotation_deg, true, &mut out);
    match (s.robustness.as_ref().and_then(|r| r.section()), b.robustness.as_ref().and_then(|r| r.section())) {
        (Some(x), Some(y)) => {
            if (x.reference_samples, x.matched_samples, x.unverifiable_estimate_samples)
                != (y.reference_samples, y.matched_samples, y.unverifiable_estimate_samples)
            {
                out.push(format!(
                    "{name}: |G|, |E|, unverifiable ({}, {}, {}) vs batch ({}, {}, {})",
                    x.reference_samples,
                    x.matched_samples,
                    x.unverifiable_estimate_samples,
                    y.reference_samples,
                    y.matched_samples,
                    y.unverifiable_estimate_samples
                ));
            }
            for (what, a, e) in [("r_p", x.r_p, y.r_p), ("r_r", x.r_r, y.r_r)] {
                if !within_abs(a, e, ROBUSTNESS_ABSOLUTE) {
                    out.push(format!("{name}: {what} {a:.17e} vs batch {e:.17e}"));
                }
            }
            if x.curve.f_p != y.curve.f_p || x.curve.f_r != y.curve.f_r {
                out.push(format!("{name}: F-score curve differs"));
            }
        }
        (None, None) => {}
        _ => out.push(format!("{name}: robustness present in one report only")),
    }
    out
}

/// Batch and stream (in stamp order) for every pair with `opts`; returns the failures.
fn compare_all(data: &Path, opts_for: impl Fn(&Pair) -> Vec<(&'static str, EvalOptions)>) -> (usize, Vec<String>) {
    let mut failures = Vec::new();
    let mut checked = 0;
    for p in pairs(data) {
        let reference = read(&p.reference, p.times.as_ref());
        let est = read(&p.estimate, p.times.as_ref());
        assert!(est.len() <= reference.len(), "{}: the estimate is the sparser stream in every data pair", p.name);
        let (rs, es) = (reference.stamps_ns.as_deref().expect("stamps"), est.stamps_ns.as_deref().expect("stamps"));
        for (variant, opts) in opts_for(&p) {
            let name = format!("{} {variant}", p.name);
            let batch = evaluate(&reference, &est, &opts).unwrap_or_else(|e| panic!("{name}: batch: {e}"));
            let s = stream(&reference, &est, &opts, rs, es);
            failures.extend(differences(&name, &s, &batch));
            let st = s.stream.as_ref().expect("stream section");
            if st.unmatched_by_reason.lost_to_reference_window + st.unmatched_by_reason.dropped_pending_overflow > 0 {
                failures.push(format!("{name}: samples lost to buffers in stamp order: {:?}", st.unmatched_by_reason));
            }
            checked += 1;
        }
    }
    (checked, failures)
}

#[test]
fn the_stream_reproduces_the_batch_on_every_real_pair_with_default_options_and_sim3() {
    let Some(data) = shared_data() else { return };
    let (checked, failures) = compare_all(&data, |_| {
        let sim3 = EvalOptions { align: AlignMethod::Sim3, ..default_options() };
        vec![("se3", default_options()), ("sim3", sim3)]
    });
    assert!(checked >= 2 * 47, "only {checked} runs");
    assert!(failures.is_empty(), "{} differences:\n{}", failures.len(), failures.join("\n"));
    eprintln!("{checked} stream runs agree with the batch");
}

#[test]
fn the_stream_reproduces_the_batch_with_other_alignments_and_pair_rules() {
    let Some(data) = shared_data() else { return };
    let (checked, failures) = compare_all(&data, |p| {
        if !(p.name.starts_with("fr") || p.name.starts_with("V102") || p.name.ends_with("est0")) {
            return Vec::new();
        }
        let d = default_options();
        let rpe = |delta, unit, all_pairs| PairOptions::new(delta, unit, all_pairs).unwrap();
        vec![
            ("none", EvalOptions { align: AlignMethod::None, ..d.clone() }),
            ("origin", EvalOptions { align: AlignMethod::Origin, ..d.clone() }),
            ("posyaw", EvalOptions { align: AlignMethod::Posyaw, ..d.clone() }),
            (
                "scale 10 frames",
                EvalOptions { align: AlignMethod::Scale, rpe: rpe(10.0, DeltaUnit::Frames, false), ..d.clone() },
            ),
            ("se3 n_to_align 50", EvalOptions { n_to_align: Some(50), ..d.clone() }),
            ("sim3 n_to_align 20", EvalOptions { align: AlignMethod::Sim3, n_to_align: Some(20), ..d.clone() }),
            ("frames 5 all pairs", EvalOptions { rpe: rpe(5.0, DeltaUnit::Frames, true), ..d.clone() }),
            ("seconds 1", EvalOptions { rpe: rpe(1.0, DeltaUnit::Seconds, false), ..d.clone() }),
            ("seconds 0.5 all pairs", EvalOptions { rpe: rpe(0.5, DeltaUnit::Seconds, true), ..d.clone() }),
            (
                "sim3 seconds 1 all pairs from the reference",
                EvalOptions {
                    align: AlignMethod::Sim3,
                    rpe: rpe(1.0, DeltaUnit::Seconds, true),
                    pairs_from_reference: true,
                    ..d.clone()
                },
            ),
            (
                "none meters 0.5 all pairs from the reference",
                EvalOptions {
                    align: AlignMethod::None,
                    rpe: rpe(0.5, DeltaUnit::Meters, true),
                    pairs_from_reference: true,
                    ..d.clone()
                },
            ),
            (
                "none meters 0.5",
                EvalOptions { align: AlignMethod::None, rpe: rpe(0.5, DeltaUnit::Meters, false), ..d.clone() },
            ),
            (
                "none degrees 10",
                EvalOptions { align: AlignMethod::None, rpe: rpe(10.0, DeltaUnit::Degrees, false), ..d.clone() },
            ),
            ("origin robustness", EvalOptions { robustness_align: RobustnessAlign::Origin, ..d.clone() }),
            (
                "interpolate",
                EvalOptions {
                    association: AssociationOptions {
                        method: posegauge_evaluator::associate::AssociationMethod::Interpolate,
                        ..AssociationOptions::default()
                    },
                    ..d.clone()
                },
            ),
            (
                "t_offset 3 ms max_dt 5 ms",
                EvalOptions {
                    association: AssociationOptions {
                        t_offset_ns: 3_000_000,
                        max_dt_ns: 5_000_000,
                        ..AssociationOptions::default()
                    },
                    ..d.clone()
                },
            ),
            (
                "thresholds",
                EvalOptions {
                    thresholds: Some(posegauge_evaluator::robustness::Thresholds { start: 0.0, end: 2.0, step: 0.005 }),
                    ..d.clone()
                },
            ),
        ]
    });
    assert!(checked > 100, "only {checked} runs");
    assert!(failures.is_empty(), "{} differences:\n{}", failures.len(), failures.join("\n"));
    eprintln!("{checked} stream runs agree with the batch");
}

#[test]
fn the_same_numbers_come_out_when_either_stream_runs_ahead() {
    let Some(data) = shared_data() else { return };
    let opts = default_options();
    let mut failures = Vec::new();
    let mut checked = 0;
    for p in pairs(&data) {
        let reference = read(&p.reference, p.times.as_ref());
        let est = read(&p.estimate, p.times.as_ref());
        let (rs, es) = (reference.stamps_ns.as_deref().expect("stamps"), est.stamps_ns.as_deref().expect("stamps"));
        let batch = evaluate(&reference, &est, &opts).unwrap_or_else(|e| panic!("{}: {e}", p.name));
        let in_order = stream(&reference, &est, &opts, rs, es);
        let json = |r: &Report| {
            let mut v = serde_json::to_value(r).expect("json");
            v.as_object_mut().expect("object").remove("stream");
            v
        };
        let expected = json(&in_order);
        let variants: [(&str, Vec<i64>, Vec<i64>); 4] = [
            ("reference 2 s ahead", deliveries(rs, |_| 2_000_000_000), es.to_vec()),
            ("reference up to 2 s ahead", deliveries(rs, |k| jitter(k, 2_000_000_000, 1)), es.to_vec()),
            ("estimate 0.5 s ahead", rs.to_vec(), deliveries(es, |_| 500_000_000)),
            ("estimate up to 0.5 s ahead", rs.to_vec(), deliveries(es, |k| jitter(k, 500_000_000, 2))),
        ];
        for (variant, ref_at, est_at) in variants {
            let name = format!("{} {variant}", p.name);
            let s = stream(&reference, &est, &opts, &ref_at, &est_at);
            failures.extend(differences(&name, &s, &batch));
            if json(&s) != expected {
                failures.push(format!("{name}: the report differs from the stamp-order stream's"));
            }
            let st = s.stream.as_ref().expect("stream section");
            if st.overflow.reference_window + st.overflow.estimate_pending > 0 {
                failures.push(format!("{name}: overflow {:?}", st.overflow));
            }
            checked += 1;
        }
    }
    assert!(failures.is_empty(), "{} differences:\n{}", failures.len(), failures.join("\n"));
    eprintln!("{checked} interleavings agree");
}
