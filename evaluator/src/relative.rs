//! Absolute and relative pose errors (METRICS.md sections 3 and 4), as evo computes them.
//!
//! * APE: `Eᵢ = Qᵢ⁻¹ P'ᵢ`; translation error `‖p(P'ᵢ) − p(Qᵢ)‖` (m), rotation error the angle of
//!   `Eᵢ` (deg).
//! * RPE: `E = (Qᵢ⁻¹Qⱼ)⁻¹ (Pᵢ⁻¹Pⱼ)`; translation error `‖t(E)‖`, rotation error the angle of `E`.
//!   Pairs `(i, j)` follow evo 1.38's `filters.id_pairs_from_delta` for frames, metres, degrees
//!   and radians (consecutive metre pairs start at the first pose; evo releases before 1.38 dropped
//!   the path before the first delta, the "meters-mode quirk" of older evo numbers). Seconds are
//!   posegauge's own unit (evo has none): from each start `i`, the first `j` with
//!   `tⱼ − tᵢ ≥ delta`, kept when `tⱼ − tᵢ ≤ delta · (1 + 0.1)`.

use posegauge_shared::Pose;
use serde::Serialize;

/// Unit of the RPE delta.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DeltaUnit {
    /// Poses apart.
    Frames,
    /// Metres of travelled path.
    Meters,
    /// Degrees of accumulated rotation.
    Degrees,
    /// Radians of accumulated rotation.
    Radians,
    /// Seconds apart.
    Seconds,
}

/// How RPE pairs are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairOptions {
    /// Delta, in `unit`.
    pub delta: f64,
    /// Unit of `delta`.
    pub unit: DeltaUnit,
    /// Every start index instead of consecutive, non-overlapping pairs.
    pub all_pairs: bool,
}

/// evo's relative tolerance for metres, angles (all-pairs) and posegauge's for seconds.
pub const DELTA_REL_TOL: f64 = 0.1;

/// Why no RPE pairs could be formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PairError {
    /// The delta is not usable.
    #[error("invalid RPE delta {delta} {unit}: {why}")]
    InvalidDelta {
        /// Delta given.
        delta: f64,
        /// Unit name.
        unit: &'static str,
        /// What is wrong.
        why: &'static str,
    },
    /// Seconds need stamps.
    #[error("--delta-unit seconds needs stamps, and these poses have none")]
    NoStamps,
}

impl DeltaUnit {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            DeltaUnit::Frames => "frames",
            DeltaUnit::Meters => "meters",
            DeltaUnit::Degrees => "degrees",
            DeltaUnit::Radians => "radians",
            DeltaUnit::Seconds => "seconds",
        }
    }
}

/// Checks the delta of `opts` as [`pairs_from_delta`] does (positive and finite; whole frames;
/// at most a half turn for angles), without choosing any pair.
pub fn check_delta(opts: &PairOptions) -> Result<(), PairError> {
    let unit = opts.unit.name();
    let invalid = |why| PairError::InvalidDelta { delta: opts.delta, unit, why };
    if !(opts.delta.is_finite() && opts.delta > 0.0) {
        return Err(invalid("it must be a positive number"));
    }
    match opts.unit {
        DeltaUnit::Frames if opts.delta.fract() != 0.0 || opts.delta > u32::MAX as f64 => {
            Err(invalid("frames must be a whole number"))
        }
        DeltaUnit::Degrees if opts.delta > 180.0 => Err(invalid("a rotation angle is at most 180 degrees (π radians)")),
        DeltaUnit::Radians if opts.delta > std::f64::consts::PI => {
            Err(invalid("a rotation angle is at most 180 degrees (π radians)"))
        }
        _ => Ok(()),
    }
}

/// The seconds-mode window of a delta in seconds: `(delta_ns, max_ns)`, a pair `(i, j)` being the
/// first `j` with `tⱼ − tᵢ ≥ delta_ns`, kept when `tⱼ − tᵢ ≤ max_ns = delta_ns·(1 + 0.1)`.
pub fn seconds_window_ns(delta_s: f64) -> (i64, i64) {
    let delta_ns = (delta_s * 1e9).round() as i64;
    (delta_ns, delta_ns + (delta_ns as f64 * DELTA_REL_TOL).round() as i64)
}

/// Index pairs `(i, j)` for RPE over `poses` (and their `stamps_ns` for seconds).
pub fn pairs_from_delta(
    poses: &[Pose],
    stamps_ns: Option<&[i64]>,
    opts: &PairOptions,
) -> Result<Vec<(usize, usize)>, PairError> {
    check_delta(opts)?;
    let n = poses.len();
    Ok(match opts.unit {
        DeltaUnit::Frames => {
            let d = opts.delta as usize;
            if opts.all_pairs {
                (0..n.saturating_sub(d)).map(|i| (i, i + d)).collect()
            } else {
                let ids: Vec<usize> = (0..n).step_by(d).collect();
                ids.windows(2).map(|w| (w[0], w[1])).collect()
            }
        }
        DeltaUnit::Meters => pairs_by_path(poses, opts.delta, opts.all_pairs),
        DeltaUnit::Degrees | DeltaUnit::Radians => {
            let delta = if opts.unit == DeltaUnit::Degrees { opts.delta.to_radians() } else { opts.delta };
            pairs_by_angle(poses, delta, opts.all_pairs)
        }
        DeltaUnit::Seconds => {
            let stamps = stamps_ns.ok_or(PairError::NoStamps)?;
            pairs_by_time(stamps, seconds_window_ns(opts.delta), opts.all_pairs)
        }
    })
}

fn pairs_by_path(poses: &[Pose], delta: f64, all_pairs: bool) -> Vec<(usize, usize)> {
    if poses.is_empty() {
        return Vec::new();
    }
    if all_pairs {
        let tol = delta * DELTA_REL_TOL;
        // evo: accumulated distances (cumsum), and for each i the j > i minimizing
        // |(dⱼ − dᵢ) − delta| (first minimum), kept when that residual is ≤ tol. The distances
        // are non-decreasing, so the minimum sits next to the first j with dⱼ − dᵢ ≥ delta.
        let mut acc = Vec::with_capacity(poses.len());
        let mut total = 0.0;
        acc.push(0.0);
        for w in poses.windows(2) {
            total += (w[0].translation - w[1].translation).norm();
            acc.push(total);
        }
        let mut out = Vec::new();
        for i in 0..acc.len().saturating_sub(1) {
            let rest = &acc[i + 1..];
            let resid = |k: usize| ((rest[k] - acc[i]) - delta).abs();
            let hi = rest.partition_point(|&d| (d - acc[i]) < delta);
            let mut best = None::<usize>;
            if hi > 0 {
                let v = rest[hi - 1];
                best = Some(rest[..hi].partition_point(|&d| d < v));
            }
            if hi < rest.len() && best.is_none_or(|b| resid(hi) < resid(b)) {
                best = Some(hi);
            }
            if let Some(k) = best
                && resid(k) <= tol
            {
                out.push((i, i + 1 + k));
            }
        }
        out
    } else {
        let mut ids = vec![0];
        let mut path = 0.0;
        let mut prev = poses[0].translation;
        for (i, p) in poses.iter().enumerate().skip(1) {
            path += (p.translation - prev).norm();
            prev = p.translation;
            if path >= delta {
                ids.push(i);
                path = 0.0;
            }
        }
        ids.windows(2).map(|w| (w[0], w[1])).collect()
    }
}

fn pairs_by_angle(poses: &[Pose], delta_rad: f64, all_pairs: bool) -> Vec<(usize, usize)> {
    // evo 1.38 converts a degree delta to radians and compares radians.
    let angle = |a: &Pose, b: &Pose| a.between(b).rotation_angle_rad();
    if all_pairs {
        let tol = delta_rad * DELTA_REL_TOL;
        let mut out = Vec::new();
        for i in 0..poses.len().saturating_sub(1) {
            for j in i + 1..poses.len() {
                if (delta_rad - tol..=delta_rad + tol).contains(&angle(&poses[i], &poses[j])) {
                    out.push((i, j));
                }
            }
        }
        out
    } else {
        let mut out = Vec::new();
        let mut acc = 0.0;
        let mut start = 0;
        for i in 0..poses.len().saturating_sub(1) {
            acc += angle(&poses[i], &poses[i + 1]);
            if acc >= delta_rad {
                out.push((start, i + 1));
                acc = 0.0;
                start = i + 1;
            }
        }
        out
    }
}

fn pairs_by_time(stamps: &[i64], (delta_ns, max_ns): (i64, i64), all_pairs: bool) -> Vec<(usize, usize)> {
    let next = |i: usize| {
        let target = stamps[i].saturating_add(delta_ns);
        let j = i + 1 + stamps[i + 1..].partition_point(|&t| t < target);
        (j < stamps.len() && stamps[j] - stamps[i] <= max_ns).then_some(j)
    };
    let mut out = Vec::new();
    if all_pairs {
        for i in 0..stamps.len().saturating_sub(1) {
            if let Some(j) = next(i) {
                out.push((i, j));
            }
        }
    } else {
        let mut i = 0;
        while i + 1 < stamps.len() {
            let target = stamps[i].saturating_add(delta_ns);
            let j = i + 1 + stamps[i + 1..].partition_point(|&t| t < target);
            if j >= stamps.len() {
                break;
            }
            if stamps[j] - stamps[i] <= max_ns {
                out.push((i, j));
            }
            i = j;
        }
    }
    out
}

/// Translation (m) and rotation (deg) errors of one APE pair.
#[inline]
pub fn ape_errors(reference: &Pose, aligned_est: &Pose) -> (f64, f64) {
    let t = (aligned_est.translation - reference.translation).norm();
    let r = reference.between(aligned_est).rotation_angle_rad().to_degrees();
    (t, r)
}

/// Translation (m) and rotation (deg) errors of one RPE pair.
#[inline]
pub fn rpe_errors(ref_i: &Pose, ref_j: &Pose, est_i: &Pose, est_j: &Pose) -> (f64, f64) {
    let e = ref_i.between(ref_j).between(&est_i.between(est_j));
    (e.translation.norm(), e.rotation_angle_rad().to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, UnitQuaternion, Vector3};

    fn line(n: usize, step: f64) -> Vec<Pose> {
        (0..n).map(|i| Pose::new(Matrix3::identity(), Vector3::new(i as f64 * step, 0.0, 0.0))).collect()
    }

    #[test]
    fn frame_pairs_follow_evo_consecutive_and_all_pairs_rules() {
        let p = line(7, 1.0);
        let o = |d: f64, all| PairOptions { delta: d, unit: DeltaUnit::Frames, all_pairs: all };
        assert_eq!(pairs_from_delta(&p, None, &o(1.0, false)).unwrap().len(), 6);
        assert_eq!(pairs_from_delta(&p, None, &o(3.0, false)).unwrap(), vec![(0, 3), (3, 6)]);
        assert_eq!(pairs_from_delta(&p, None, &o(3.0, true)).unwrap(), vec![(0, 3), (1, 4), (2, 5), (3, 6)]);
        assert!(pairs_from_delta(&p, None, &o(1.5, false)).is_err());
        assert!(pairs_from_delta(&p, None, &o(0.0, false)).is_err());
    }

    #[test]
    fn meter_pairs_start_at_the_first_pose_as_evo_1_38_does() {
        let p = line(11, 1.0);
        let o = PairOptions { delta: 2.0, unit: DeltaUnit::Meters, all_pairs: false };
        assert_eq!(pairs_from_delta(&p, None, &o).unwrap(), vec![(0, 2), (2, 4), (4, 6), (6, 8), (8, 10)]);
        let all = PairOptions { all_pairs: true, ..o };
        assert_eq!(pairs_from_delta(&p, None, &all).unwrap().first(), Some(&(0, 2)));
        assert_eq!(pairs_from_delta(&p, None, &all).unwrap().len(), 9);
    }

    #[test]
    fn angle_and_time_pairs_accumulate_from_the_first_pose() {
        let p: Vec<Pose> = (0..10)
            .map(|i| {
                Pose::from_unit_quaternion(
                    Vector3::zeros(),
                    &UnitQuaternion::from_euler_angles(0.0, 0.0, i as f64 * 0.1),
                )
            })
            .collect();
        let o = PairOptions { delta: 0.3 - 1e-9, unit: DeltaUnit::Radians, all_pairs: false };
        assert_eq!(pairs_from_delta(&p, None, &o).unwrap(), vec![(0, 3), (3, 6), (6, 9)]);
        let stamps: Vec<i64> = (0..10).map(|i| i * 100_000_000).collect();
        let s = PairOptions { delta: 0.3, unit: DeltaUnit::Seconds, all_pairs: false };
        assert_eq!(pairs_from_delta(&p, Some(&stamps), &s).unwrap(), vec![(0, 3), (3, 6), (6, 9)]);
        let s_all = PairOptions { all_pairs: true, ..s };
        assert_eq!(pairs_from_delta(&p, Some(&stamps), &s_all).unwrap().len(), 7);
    }

    #[test]
    fn relative_error_of_identical_motion_is_zero() {
        let a =
            Pose::from_unit_quaternion(Vector3::new(1.0, 2.0, 3.0), &UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3));
        let b =
            Pose::from_unit_quaternion(Vector3::new(2.0, 2.0, 3.0), &UnitQuaternion::from_euler_angles(0.1, 0.2, 0.5));
        let g =
            Pose::from_unit_quaternion(Vector3::new(-5.0, 0.0, 1.0), &UnitQuaternion::from_euler_angles(1.0, 0.0, 0.0));
        let (t, r) = rpe_errors(&a, &b, &g.compose(&a), &g.compose(&b));
        assert!(t < 1e-12 && r < 1e-6, "{t} {r}");
    }
}
