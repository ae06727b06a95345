//! The SubT-MRS released scorer (`--subt-scorer`, METRICS.md section 5b): the challenge's
//! `eval_robustness.py` (superxslam/Robustness_Metric), step by step, as its own report section.
//!
//! It is not the seed's robustness metric ([`crate::robustness`], section 5), and the report
//! never mixes the two:
//!
//! | | seed (`robustness`) | released scorer (`subt_scorer`) |
//! |---|---|---|
//! | error | spline velocity at each knot | per-frame RPE (delta 1 frame) |
//! | recall | over the reference's knots `|G|` | over the *matched* poses |
//! | thresholds | a curve on `exp(−κτ)` | ten bands `τ = 0.05 … 0.95`, `h = exp(−10τ)` |
//! | time | stamps as given | the estimate's first stamp moved onto the reference's |
//!
//! So it does not penalise an estimate that covers part of the reference, and an estimate whose
//! recording starts later than the reference (fr1/xyz rgbdslam starts 3.49 s after its ground
//! truth) is scored against the wrong reference poses: both as the challenge scored them.
//! Batch only (`posegauge eval`); the live evaluator computes the seed's metric.

use crate::associate::{AssociateError, AssociationMethod, AssociationOptions, associate};
use crate::relative::rpe_errors;
pub use crate::report::{SubtScorerSection, SubtThreshold};
use posegauge_shared::Trajectory;
use posegauge_shared::time::ns_to_s;

/// The scorer's association window, `max_diff = 0.2` s.
pub const SUBT_MAX_DT_NS: i64 = 200_000_000;
/// First threshold exponent `τ` (config.conf `threshold_start`); the band width is twice it.
const TAU_START: f64 = 0.05;
/// Last threshold exponent, inclusive (config.conf `threshold_end`).
const TAU_END: f64 = 1.0;

/// Why the scorer cannot run on a pair.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SubtError {
    /// It associates by time.
    #[error("--subt-scorer associates by time, but a trajectory has no stamps (give KITTI files --kitti-times)")]
    NoStamps,
    /// Precision divides by `matched − 1`.
    #[error("--subt-scorer needs at least 2 poses matched within 0.2 s after its start offset, found {matched}")]
    TooFewMatched {
        /// Pairs found.
        matched: usize,
    },
    /// The association refused the trajectories.
    #[error("--subt-scorer: {0}")]
    Associate(AssociateError),
}

/// `torch.exp(torch.tensor(x))`: `x` rounded to float32, its exponential in float32.
fn exp_f32(x: f64) -> f32 {
    f64::from(x as f32).exp() as f32
}

/// The script's `calc_fscore` for one threshold, given how many errors are within it.
fn f_score(within: usize, pairs: usize, matched: usize) -> f64 {
    let precision = within as f64 / pairs as f64;
    let recall = within as f64 / matched as f64;
    if precision + recall > 0.0 { (2.0 * precision * recall) / (precision + recall) } else { 0.0 }
}

/// Runs the released scorer on `reference` and `est` (METRICS.md 5b).
pub fn subt_scorer(reference: &Trajectory, est: &Trajectory) -> Result<SubtScorerSection, SubtError> {
    let (Some(rs), Some(es)) = (&reference.stamps_ns, &est.stamps_ns) else {
        return Err(SubtError::NoStamps);
    };
    let (Some(&r0), Some(&e0)) = (rs.first(), es.first()) else {
        return Err(SubtError::TooFewMatched { matched: 0 });
    };
    // Both stamps are within ±2^62 ns, so only a difference of exactly 2^63 saturates (by 1 ns).
    let t_offset_ns = r0.saturating_sub(e0);
    let opts = AssociationOptions {
        method: AssociationMethod::Nearest,
        max_dt_ns: SUBT_MAX_DT_NS,
        max_gap_ns: i64::MAX,
        t_offset_ns,
    };
    let association = associate(reference, est, &opts).map_err(|e| match e {
        AssociateError::MixedStamps | AssociateError::LengthMismatch { .. } => SubtError::NoStamps,
        AssociateError::TooManyPoses { .. } => SubtError::Associate(e),
    })?;
    let (q, p) = (association.reference(), association.estimate());
    let matched = association.len();
    if matched < 2 {
        return Err(SubtError::TooFewMatched { matched });
    }
    // evo's RPE with delta 1 frame on the (SE(3)-aligned) estimate; a rigid alignment cancels in
    // (Qᵢ⁻¹Qⱼ)⁻¹(Pᵢ⁻¹Pⱼ), so it is not applied. Rotation: evo's degrees, then np.radians.
    let (mut e_t, mut e_r): (Vec<f64>, Vec<f64>) = (1..matched)
        .map(|j| rpe_errors(q.get(j - 1), q.get(j), p.get(j - 1), p.get(j)))
        .map(|(t, deg)| (t, deg.to_radians()))
        .unzip();
    e_t.sort_by(f64::total_cmp);
    e_r.sort_by(f64::total_cmp);
    let pairs = matched - 1;
    let within = |sorted: &[f64], h: f64| sorted.partition_point(|&e| e <= h);
    let (mut r_p, mut r_r) = (0.0_f32, 0.0_f32);
    let mut thresholds = Vec::new();
    let mut tau = TAU_START;
    let half = TAU_START * 2.0 * 0.5;
    while tau <= TAU_END {
        // The script compares the binary64 error with the float32 threshold promoted to binary64.
        let h = exp_f32(-10.0 * tau);
        let width = if tau - half < 0.0 { 0.0 } else { exp_f32(-10.0 * (tau - half)) - exp_f32(-10.0 * (tau + half)) };
        let f_t = f_score(within(&e_t, f64::from(h)), pairs, matched);
        let f_r = f_score(within(&e_r, f64::from(h)), pairs, matched);
        // A Python float times a float32 tensor is a float32 product; the sum is float32.
        r_p += f_t as f32 * width;
        r_r += f_r as f32 * width;
        thresholds.push(SubtThreshold { tau, h: f64::from(h), width: f64::from(width), f_t, f_r });
        tau += TAU_START * 2.0;
    }
    Ok(SubtScorerSection {
        r_p: f64::from(r_p),
        r_r: f64::from(r_r),
        matched: matched as u64,
        rpe_pairs: pairs as u64,
        t_offset_s: ns_to_s(t_offset_ns),
        max_dt_s: ns_to_s(SUBT_MAX_DT_NS),
        thresholds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};
    use posegauge_shared::Pose;

    fn trajectory(stamps_ns: Vec<i64>, poses: Vec<Pose>) -> Trajectory {
        let lines = (1..=poses.len() as u32).collect();
        Trajectory { stamps_ns: Some(stamps_ns), poses, lines, input: Default::default() }
    }

    fn circle(n: usize, start_ns: i64) -> Trajectory {
        let stamps = (0..n as i64).map(|i| start_ns + i * 50_000_000).collect();
        let poses = (0..n)
            .map(|i| {
                let a = i as f64 * 0.05;
                Pose::from_unit_quaternion(
                    Vector3::new(a.cos(), a.sin(), 0.1 * a),
                    &UnitQuaternion::from_euler_angles(0.0, 0.0, a),
                )
            })
            .collect();
        trajectory(stamps, poses)
    }

    #[test]
    fn a_perfect_estimate_scores_the_sum_of_the_float32_band_widths() {
        let g = circle(200, 1_000_000_000);
        let s = subt_scorer(&g, &g).unwrap();
        assert_eq!((s.matched, s.rpe_pairs, s.thresholds.len()), (200, 199, 10));
        // F = 2·1·(199/200)/(1 + 199/200) in every band; widths telescope to 1 − e⁻¹⁰.
        let f = 2.0 * (199.0 / 200.0) / (1.0 + 199.0 / 200.0);
        assert!((s.r_p - f * (1.0 - (-10.0f64).exp())).abs() < 1e-6, "{}", s.r_p);
        assert_eq!(s.r_p, s.r_r);
        assert_eq!(s.thresholds[0].tau, 0.05);
        assert_eq!(s.thresholds[1].tau, 0.15000000000000002);
    }

    #[test]
    fn the_estimate_start_is_moved_onto_the_reference_start() {
        let g = circle(200, 1_000_000_000);
        let late = circle(200, 4_000_000_000);
        let s = subt_scorer(&g, &late).unwrap();
        assert_eq!(s.t_offset_s, -3.0);
        assert_eq!(s.matched, 200);
        assert_eq!(s.r_p, subt_scorer(&g, &g).unwrap().r_p);
    }

    #[test]
    fn errors_above_every_threshold_score_zero_and_two_poses_are_needed() {
        let g = circle(100, 0);
        let mut far = circle(100, 0);
        for (i, p) in far.poses.iter_mut().enumerate() {
            p.translation.x += i as f64; // 1 m of extra motion per frame > h = 0.607
        }
        let s = subt_scorer(&g, &far).unwrap();
        assert_eq!(s.r_p, 0.0);
        assert!(s.r_r > 0.9);
        let one = circle(1, 0);
        assert_eq!(subt_scorer(&g, &one), Err(SubtError::TooFewMatched { matched: 1 }));
    }
}
