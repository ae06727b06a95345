//! Path-length-based relative errors (METRICS.md section 4):
//!
//! * KITTI odometry segment drift (Geiger et al., devkit `evaluate_odometry.cpp`): segments of
//!   100…800 m of reference path starting every 10 frames; for each, the error pose
//!   `(Pᵢ⁻¹Pⱼ)⁻¹(Qᵢ⁻¹Qⱼ)`, `t_err = ‖t‖/len` (reported in %) and `r_err = angle/len` (deg/m,
//!   and deg/100 m as the devkit's leaderboard prints it);
//!   `j` is the first frame whose reference path from `i` exceeds the length.
//! * rpg_trajectory_evaluation sub-trajectory relative error (Zhang & Scaramuzza, IROS 2018):
//!   lengths `d = ⌊p·L⌋` m for `p` = 10, 20, 30, 40, 50 % of the reference path length `L`,
//!   every start index, the end the pose whose path from the start is nearest `d` when within
//!   `0.2·d`; errors are the translation norm (m and % of d) and rotation angle (deg) of
//!   `(Qᵢ⁻¹Qⱼ)⁻¹(Pᵢ⁻¹Pⱼ)`.

use crate::poses::Poses;
use crate::stats::ErrorStats;
use nalgebra::Matrix3;
use serde::Serialize;

/// KITTI's segment lengths, metres.
pub const KITTI_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];
/// KITTI's start step, frames.
pub const KITTI_STEP_FRAMES: usize = 10;
/// rpg's sub-trajectory lengths as fractions of the reference path length.
pub const RPG_FRACTIONS: [f64; 5] = [0.1, 0.2, 0.3, 0.4, 0.5];

/// KITTI drift for one segment length.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct KittiLength {
    /// Segment length, metres.
    pub length_m: f64,
    /// Number of segments.
    pub segments: u64,
    /// Mean translation drift, percent.
    pub t_err_percent: f64,
    /// Mean rotation drift, degrees per metre.
    pub r_err_deg_per_m: f64,
    /// The same in the devkit's convention, degrees per 100 m.
    pub r_err_deg_per_100m: f64,
}

/// KITTI drift over every length that has a segment.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct KittiDrift {
    /// Per length.
    pub lengths: Vec<KittiLength>,
    /// Mean over all segments of all lengths (the KITTI leaderboard number), percent.
    pub t_err_percent: Option<f64>,
    /// Mean over all segments of all lengths, degrees per metre.
    pub r_err_deg_per_m: Option<f64>,
    /// The same in the devkit's convention (the KITTI leaderboard's), degrees per 100 m.
    pub r_err_deg_per_100m: Option<f64>,
    /// Total segments.
    pub segments: u64,
}

fn accumulated(poses: &(impl Poses + ?Sized)) -> Vec<f64> {
    let mut d = Vec::with_capacity(poses.len());
    let mut total = 0.0;
    d.push(0.0);
    for i in 1..poses.len() {
        total += (poses.pose(i).translation - poses.pose(i - 1).translation).norm();
        d.push(total);
    }
    d
}

/// KITTI drift of `est` against `reference` (matched pose by pose).
pub fn kitti_drift(reference: &(impl Poses + ?Sized), est: &(impl Poses + ?Sized)) -> KittiDrift {
    let dist = accumulated(reference);
    let mut lengths = Vec::new();
    let (mut t_all, mut r_all, mut n_all) = (0.0, 0.0, 0u64);
    for &len in &KITTI_LENGTHS_M {
        let (mut t_sum, mut r_sum, mut n) = (0.0, 0.0, 0u64);
        for i in (0..reference.len()).step_by(KITTI_STEP_FRAMES) {
            let target = dist[i] + len;
            let j = i + dist[i..].partition_point(|&d| d <= target);
            if j >= reference.len() {
                break;
            }
            let delta_gt = reference.pose(i).between(&reference.pose(j));
            let delta_est = est.pose(i).between(&est.pose(j));
            let e = delta_est.between(&delta_gt);
            let r = kitti_rotation_error(&e.rotation);
            t_sum += e.translation.norm() / len;
            r_sum += r / len;
            n += 1;
        }
        if n > 0 {
            lengths.push(KittiLength {
                length_m: len,
                segments: n,
                t_err_percent: 100.0 * t_sum / n as f64,
                r_err_deg_per_m: (r_sum / n as f64).to_degrees(),
                r_err_deg_per_100m: 100.0 * (r_sum / n as f64).to_degrees(),
            });
            t_all += t_sum;
            r_all += r_sum;
            n_all += n;
        }
    }
    KittiDrift {
        lengths,
        t_err_percent: (n_all > 0).then(|| 100.0 * t_all / n_all as f64),
        r_err_deg_per_m: (n_all > 0).then(|| (r_all / n_all as f64).to_degrees()),
        r_err_deg_per_100m: (n_all > 0).then(|| 100.0 * (r_all / n_all as f64).to_degrees()),
        segments: n_all,
    }
}

/// The devkit's rotation error, radians: `acos(clamp((tr R − 1)/2, −1, 1))` (the health rules'
/// angles too).
pub(crate) fn kitti_rotation_error(r: &Matrix3<f64>) -> f64 {
    (0.5 * (r.trace() - 1.0)).clamp(-1.0, 1.0).acos()
}

/// rpg relative error for one sub-trajectory length.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct RpgLength {
    /// Sub-trajectory length, metres.
    pub length_m: f64,
    /// Translation error, metres.
    pub translation_m: Option<ErrorStats>,
    /// Translation error, percent of the length.
    pub translation_percent: Option<ErrorStats>,
    /// Rotation error, degrees.
    pub rotation_deg: Option<ErrorStats>,
}

/// rpg sub-trajectory relative errors for every length of [`RPG_FRACTIONS`].
pub fn rpg_relative_errors(reference: &(impl Poses + ?Sized), est: &(impl Poses + ?Sized)) -> Vec<RpgLength> {
    let dist = accumulated(reference);
    let total = dist.last().copied().unwrap_or(0.0);
    let mut out = Vec::new();
    for frac in RPG_FRACTIONS {
        let d = (frac * total).floor();
        if d <= 0.0 {
            continue;
        }
        let tol = 0.2 * d;
        let (mut t, mut tp, mut r) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..reference.len() {
            let target = dist[i] + d;
            let k = i + dist[i..].partition_point(|&x| x < target);
            let mut best: Option<usize> = None;
            for c in [k.checked_sub(1).filter(|&c| c >= i), (k < dist.len()).then_some(k)].into_iter().flatten() {
                if best.is_none_or(|b| (dist[c] - target).abs() < (dist[b] - target).abs()) {
                    best = Some(c);
                }
            }
            let Some(j) = best.filter(|&j| (dist[j] - target).abs() < tol) else { continue };
            let e = reference.pose(i).between(&reference.pose(j)).between(&est.pose(i).between(&est.pose(j)));
            let tn = e.translation.norm();
            t.push(tn);
            tp.push(100.0 * tn / d);
            r.push(e.rotation_angle_rad().to_degrees());
        }
        out.push(RpgLength {
            length_m: d,
            translation_m: ErrorStats::from_errors(&mut t),
            translation_percent: ErrorStats::from_errors(&mut tp),
            rotation_deg: ErrorStats::from_errors(&mut r),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use posegauge_shared::Pose;

    fn straight(n: usize, step: f64, scale: f64) -> Vec<Pose> {
        (0..n).map(|i| Pose::new(Matrix3::identity(), Vector3::new(i as f64 * step * scale, 0.0, 0.0))).collect()
    }

    #[test]
    fn kitti_drift_of_a_one_percent_scale_error_is_one_percent_of_the_segment_reached() {
        let reference = straight(2000, 1.0, 1.0);
        let est = straight(2000, 1.0, 1.01);
        let k = kitti_drift(&reference, &est);
        assert_eq!(k.lengths.len(), 8);
        for l in &k.lengths {
            // The devkit's segment ends at the first frame beyond the length: len + 1 metres here.
            let expected = (l.length_m + 1.0) / l.length_m;
            assert!((l.t_err_percent - expected).abs() < 1e-9, "{} m: {} vs {expected}", l.length_m, l.t_err_percent);
            assert_eq!(l.segments as usize, (2000 - l.length_m as usize - 1).div_ceil(KITTI_STEP_FRAMES));
        }
        assert_eq!(k.r_err_deg_per_m, Some(0.0));
    }

    #[test]
    fn rpg_errors_scale_with_the_sub_trajectory_length() {
        let reference = straight(1001, 0.1, 1.0);
        let est = straight(1001, 0.1, 1.02);
        let r = rpg_relative_errors(&reference, &est);
        assert_eq!(r.iter().map(|l| l.length_m).collect::<Vec<_>>(), vec![10.0, 20.0, 30.0, 40.0, 50.0]);
        for l in &r {
            // Most pairs span the full length (2 %); near the end rpg accepts the last pose when it
            // is within 0.2·d of the length, so no pair spans less than 0.8·d (1.6 %).
            let s = l.translation_percent.unwrap();
            assert!((s.median.unwrap() - 2.0).abs() < 1e-9, "{s:?}");
            assert!(s.min >= 1.6 - 1e-9 && s.max <= 2.0 + 1e-9, "{s:?}");
        }
    }
}
