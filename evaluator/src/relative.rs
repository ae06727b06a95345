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

pub use crate::options::{DELTA_REL_TOL, Delta, DeltaUnit, PairError, PairOptions};
use crate::poses::Poses;
use crate::stages::pairs::{PairRule, PairSelector};
use posegauge_shared::Pose;

/// Index pairs `(i, j)` for RPE over `poses` (and their `stamps_ns` for seconds): the shared
/// `PairSelector` (`stages::pairs`) over every pose, but for all-pairs angles (batch only, every pose against
/// every later one).
pub fn pairs_from_delta(
    poses: &(impl Poses + ?Sized),
    stamps_ns: Option<&[i64]>,
    opts: &PairOptions,
) -> Result<Vec<(usize, usize)>, PairError> {
    let mut out = Vec::new();
    for_each_pair(poses, stamps_ns.map(|s| |i: usize| s[i]), opts, |i, j| out.push((i, j)))?;
    Ok(out)
}

/// [`pairs_from_delta`] handing each pair to `emit` as it is found, in the same order, with the
/// stamp of pose `i` from `stamp_ns(i)`: the batch computes each pair's errors there instead of
/// keeping a vector of index pairs.
pub(crate) fn for_each_pair(
    poses: &(impl Poses + ?Sized),
    stamp_ns: Option<impl Fn(usize) -> i64>,
    opts: &PairOptions,
    mut emit: impl FnMut(usize, usize),
) -> Result<(), PairError> {
    opts.delta.check()?;
    if matches!(opts.delta, Delta::Seconds { .. }) && stamp_ns.is_none() {
        return Err(PairError::NoStamps);
    }
    let Some(rule) = PairRule::of(opts) else {
        pairs_by_angle(poses, opts.delta.radians().unwrap_or_default()).into_iter().for_each(|(i, j)| emit(i, j));
        return Ok(());
    };
    let mut selector = PairSelector::new(rule, Vec::new());
    let mut emit = |&i: &usize, &j: &usize| emit(i, j);
    for i in 0..poses.len() {
        selector.push(stamp_ns.as_ref().map_or(0, |s| s(i)), &poses.pose(i), i, &mut emit);
    }
    selector.end_segment(&mut emit);
    Ok(())
}

/// evo's all-pairs angle rule: every `(i, j > i)` whose relative rotation is within the
/// tolerance of the delta (batch only: O(n²)).
fn pairs_by_angle(poses: &(impl Poses + ?Sized), delta_rad: f64) -> Vec<(usize, usize)> {
    // Each pose is read n times: read them once.
    let poses: Vec<Pose> = (0..poses.len()).map(|i| poses.pose(i)).collect();
    let angle = |a: &Pose, b: &Pose| a.between(b).rotation_angle_rad();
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
        let o = |d: f64, all| PairOptions { delta: Delta::Frames(d as u32), all_pairs: all };
        assert_eq!(pairs_from_delta(&p, None, &o(1.0, false)).unwrap().len(), 6);
        assert_eq!(pairs_from_delta(&p, None, &o(3.0, false)).unwrap(), vec![(0, 3), (3, 6)]);
        assert_eq!(pairs_from_delta(&p, None, &o(3.0, true)).unwrap(), vec![(0, 3), (1, 4), (2, 5), (3, 6)]);
        assert!(PairOptions::new(1.5, DeltaUnit::Frames, false).is_err());
        assert!(pairs_from_delta(&p, None, &o(0.0, false)).is_err());
    }

    #[test]
    fn meter_pairs_start_at_the_first_pose_as_evo_1_38_does() {
        let p = line(11, 1.0);
        let o = PairOptions { delta: Delta::Meters(2.0), all_pairs: false };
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
        let o = PairOptions { delta: Delta::Radians(0.3 - 1e-9), all_pairs: false };
        assert_eq!(pairs_from_delta(&p, None, &o).unwrap(), vec![(0, 3), (3, 6), (6, 9)]);
        let stamps: Vec<i64> = (0..10).map(|i| i * 100_000_000).collect();
        let s = PairOptions::new(0.3, DeltaUnit::Seconds, false).unwrap();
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
