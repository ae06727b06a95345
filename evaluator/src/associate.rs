//! Time association of estimate and reference poses (METRICS.md section 1).
//!
//! * [`AssociationMethod::Nearest`] reproduces evo's `nearest_time` (`evo.core.sync`): after adding
//!   the offset to the estimate stamps, evo walks the SHORTER trajectory and, for each of its poses,
//!   takes the pose of the longer one whose stamp is nearest (the earlier one on a tie, the last of equal earlier stamps), keeping the
//!   pair when `|Δt| ≤ max_dt`. A pose of the longer trajectory may be used several times. Stamps are
//!   integer nanoseconds here, so `|Δt| ≤ max_dt` is decided exactly, where evo compares `f64`
//!   seconds (the two can differ only when `|Δt|` is within 1e-7 s of `max_dt`).
//! * [`AssociationMethod::Interpolate`] interpolates the reference at each estimate stamp (position
//!   linear, rotation slerp on the shortest arc) between the two bracketing reference poses when
//!   they are at most `max_gap` apart.
//! * KITTI files without stamps pair by line index.

use nalgebra::Isometry3;
use posegauge_shared::se3::{interpolate, isometry_from_pose, pose_from_isometry};
use posegauge_shared::time::ns_to_s;
use posegauge_shared::{Pose, Trajectory};
use serde::Serialize;

/// How estimate poses find their reference pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AssociationMethod {
    /// Nearest stamp within `max_dt` (evo `nearest_time`).
    Nearest,
    /// Reference interpolated at the estimate stamp.
    Interpolate,
    /// By line index (KITTI files without stamps).
    Index,
}

/// Options of the association step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationOptions {
    /// Method.
    pub method: AssociationMethod,
    /// Largest accepted `|Δt|` for `Nearest`, nanoseconds.
    pub max_dt_ns: i64,
    /// Largest bracket width for `Interpolate`, nanoseconds.
    pub max_gap_ns: i64,
    /// Added to every estimate stamp before matching, nanoseconds.
    pub t_offset_ns: i64,
}

impl Default for AssociationOptions {
    fn default() -> Self {
        Self { method: AssociationMethod::Nearest, max_dt_ns: 10_000_000, max_gap_ns: 100_000_000, t_offset_ns: 0 }
    }
}

/// One matched pair: which estimate pose is compared with which reference pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MatchedPair {
    /// Stamp of the pair (the estimate stamp plus offset; the walked trajectory's stamp for evo's
    /// reversed walk), nanoseconds; `None` for index association.
    pub stamp_ns: Option<i64>,
    /// Index of the estimate pose in its file.
    pub est_index: usize,
    /// Index of the reference pose (the earlier bracket pose when interpolated).
    pub ref_index: usize,
}

/// Why estimate poses found no reference pose, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Unmatched {
    /// Before the reference span (by more than max-dt for nearest).
    pub before_reference: u64,
    /// After the reference span.
    pub after_reference: u64,
    /// Inside the span, in a real gap of the reference: the two reference poses around the stamp
    /// are more than max-gap apart (both methods; for interpolate this is why there is no pose).
    pub reference_gap: u64,
    /// Nearest only: inside the span, where the reference is not in a gap (its poses around the
    /// stamp are at most max-gap apart), but none is within max-dt (a max-dt below half the
    /// reference's sample interval, or a time offset).
    pub no_reference_within_max_dt: u64,
    /// Estimate poses that evo's reversed walk (estimate longer than reference) never picked.
    pub not_nearest: u64,
}

impl Unmatched {
    /// Total unmatched estimate poses.
    pub fn total(&self) -> u64 {
        self.before_reference
            + self.after_reference
            + self.reference_gap
            + self.no_reference_within_max_dt
            + self.not_nearest
    }
}

/// Result of associating two trajectories.
#[derive(Debug, Clone)]
pub struct Association {
    /// Matched pairs, in the order evo would list them.
    pub pairs: Vec<MatchedPair>,
    /// The reference pose of each pair (interpolated for `Interpolate`), parallel to `pairs`.
    pub reference_poses: Vec<Pose>,
    /// Unmatched estimate poses by reason.
    pub unmatched: Unmatched,
    /// True when evo's rule made posegauge walk the reference (the estimate had more poses).
    pub walked_reference: bool,
    /// The method actually used (`Index` for files without stamps, whatever was asked).
    pub method: AssociationMethod,
}

impl Association {
    fn empty(method: AssociationMethod) -> Self {
        Self {
            pairs: Vec::new(),
            reference_poses: Vec::new(),
            unmatched: Unmatched::default(),
            walked_reference: false,
            method,
        }
    }
}

/// Why association is impossible.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AssociateError {
    /// One trajectory has stamps and the other does not.
    #[error(
        "one trajectory has stamps and the other has none: give KITTI files a times file (--kitti-times) or use two KITTI files"
    )]
    MixedStamps,
    /// Index association needs equal lengths.
    #[error("KITTI files pair by line index, but the reference has {reference} poses and the estimate {estimate}")]
    LengthMismatch {
        /// Reference pose count.
        reference: usize,
        /// Estimate pose count.
        estimate: usize,
    },
}

/// Associates `est` with `reference`.
pub fn associate(
    reference: &Trajectory,
    est: &Trajectory,
    opts: &AssociationOptions,
) -> Result<Association, AssociateError> {
    match (&reference.stamps_ns, &est.stamps_ns) {
        (None, None) => associate_by_index(reference, est),
        (Some(rs), Some(es)) => Ok(match opts.method {
            AssociationMethod::Interpolate => associate_interpolated(reference, rs, est, es, opts),
            AssociationMethod::Nearest | AssociationMethod::Index => associate_nearest(reference, rs, est, es, opts),
        }),
        _ => Err(AssociateError::MixedStamps),
    }
}

fn associate_by_index(reference: &Trajectory, est: &Trajectory) -> Result<Association, AssociateError> {
    if reference.len() != est.len() {
        return Err(AssociateError::LengthMismatch { reference: reference.len(), estimate: est.len() });
    }
    let pairs = (0..est.len()).map(|i| MatchedPair { stamp_ns: None, est_index: i, ref_index: i }).collect();
    Ok(Association {
        pairs,
        reference_poses: reference.poses.clone(),
        unmatched: Unmatched::default(),
        walked_reference: false,
        method: AssociationMethod::Index,
    })
}

/// Which of the two candidates of one nearest-stamp decision evo picks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NearestSide {
    /// The last stamp `≤ t` (or, past the end, the one before the last).
    Lower,
    /// The first stamp `> t` (or, past the end, the last stamp).
    Upper,
}

/// evo's decision for one stamp `t` between its two candidates, from `diff_lower = t − lower`
/// (`∞` when there is no lower candidate) and `diff_upper = upper − t`, in `f64` seconds: the
/// upper one wins only when strictly nearer, a tie goes to the lower one, and a candidate more
/// than `max_diff` away is never taken. Shared by [`nearest_index`] (batch) and the stream
/// ([`crate::stream`]), so both take the same decisions bit for bit.
#[inline]
pub fn nearest_side(diff_lower: f64, diff_upper: f64, max_diff: f64) -> Option<NearestSide> {
    if diff_upper <= max_diff && diff_upper < diff_lower {
        Some(NearestSide::Upper)
    } else if diff_lower <= max_diff && diff_lower <= diff_upper {
        Some(NearestSide::Lower)
    } else {
        None
    }
}

/// evo 1.38's `matching_time_indices` for one stamp: the index in the sorted `stamps` (seconds as
/// `f64`, the offset already added) of the stamp nearest `t`, or `None` when it is more than
/// `max_diff` away. The candidates are the last stamp `≤ t` and the first stamp `> t`; the later
/// one wins only when strictly nearer (the earlier one wins a tie, and of several equal stamps
/// `≤ t` the last is used); see [`nearest_side`].
pub fn nearest_index(stamps: &[f64], t: f64, max_diff: f64) -> Option<usize> {
    let (&first, &last) = (stamps.first()?, stamps.last()?);
    if t < first - max_diff || t > last + max_diff {
        return None;
    }
    let upper = stamps.partition_point(|&s| s <= t).min(stamps.len() - 1);
    let diff_upper = stamps[upper] - t;
    let diff_lower = if upper > 0 { t - stamps[upper - 1] } else { f64::INFINITY };
    match nearest_side(diff_lower, diff_upper, max_diff)? {
        NearestSide::Upper => Some(upper),
        NearestSide::Lower => Some(upper - 1),
    }
}

/// Counts one unmatched estimate pose of the nearest association (stamp `t` with the offset
/// added) by reason, given the first and last reference stamps (`None` without reference poses),
/// the tolerance `tol` (max-dt), the stamps `(lower, upper)` of the reference poses around `t`
/// (`lower ≤ t < upper`) when there are such, and max-gap: inside the span, a bracket wider than
/// max-gap is a reference gap, anything else "no reference pose within max-dt".
pub fn classify_unmatched_stamp(
    unmatched: &mut Unmatched,
    (first, last): (Option<i64>, Option<i64>),
    t: i64,
    tol: i64,
    bracket: Option<(i64, i64)>,
    max_gap_ns: i64,
) {
    match (first, last) {
        (Some(first), _) if t < first.saturating_sub(tol) => unmatched.before_reference += 1,
        (_, Some(last)) if t > last.saturating_add(tol) => unmatched.after_reference += 1,
        _ => match bracket {
            Some((lo, hi)) if lo <= t && t < hi && hi.saturating_sub(lo) > max_gap_ns => unmatched.reference_gap += 1,
            _ => unmatched.no_reference_within_max_dt += 1,
        },
    }
}

fn classify_unmatched(unmatched: &mut Unmatched, ref_stamps: &[i64], t: i64, opts: &AssociationOptions) {
    let k = ref_stamps.partition_point(|&s| s <= t);
    let bracket = (k > 0 && k < ref_stamps.len()).then(|| (ref_stamps[k - 1], ref_stamps[k]));
    let span = (ref_stamps.first().copied(), ref_stamps.last().copied());
    classify_unmatched_stamp(unmatched, span, t, opts.max_dt_ns, bracket, opts.max_gap_ns);
}

/// evo's nearest-time association. Its decisions (which stamp is nearer, and whether `|Δt| ≤
/// max_dt`) are taken in evo's own `f64` arithmetic on seconds ([`ns_to_s`]), because real
/// data contain exact ties that evo's rounding resolves (fr2_desk_ORB pose 1797 sits exactly
/// 1.65 ms from two ground-truth poses; evo pairs it with the later one), and posegauge promises
/// evo's pairs. The offset goes on the longer trajectory's stamps, `+offset` for the estimate and
/// `−offset` for the reference, exactly as evo applies it.
fn associate_nearest(
    reference: &Trajectory,
    ref_stamps: &[i64],
    est: &Trajectory,
    est_stamps: &[i64],
    opts: &AssociationOptions,
) -> Association {
    let mut out = Association::empty(AssociationMethod::Nearest);
    let max_diff = ns_to_s(opts.max_dt_ns);
    let offset = ns_to_s(opts.t_offset_ns);
    let seconds = |stamps: &[i64], off: f64| -> Vec<f64> { stamps.iter().map(|&t| ns_to_s(t) + off).collect() };
    let shifted = |t: i64| t.saturating_add(opts.t_offset_ns);
    if est.len() <= reference.len() {
        // evo walks the estimate and searches the reference (shifted by −offset).
        let ref_s = seconds(ref_stamps, -offset);
        out.pairs.reserve(est.len());
        out.reference_poses.reserve(est.len());
        for (i, &t) in est_stamps.iter().enumerate() {
            match nearest_index(&ref_s, ns_to_s(t), max_diff) {
                Some(j) => {
                    out.pairs.push(MatchedPair { stamp_ns: Some(shifted(t)), est_index: i, ref_index: j });
                    out.reference_poses.push(reference.poses[j]);
                }
                None => classify_unmatched(&mut out.unmatched, ref_stamps, shifted(t), opts),
            }
        }
    } else {
        // evo walks the reference and searches the estimate (shifted by +offset).
        out.walked_reference = true;
        let est_s = seconds(est_stamps, offset);
        let mut used = vec![false; est.len()];
        for (j, &t) in ref_stamps.iter().enumerate() {
            if let Some(i) = nearest_index(&est_s, ns_to_s(t), max_diff) {
                used[i] = true;
                out.pairs.push(MatchedPair { stamp_ns: Some(shifted(est_stamps[i])), est_index: i, ref_index: j });
                out.reference_poses.push(reference.poses[j]);
            }
        }
        let ref_s = seconds(ref_stamps, 0.0);
        for (i, &t) in est_stamps.iter().enumerate() {
            if !used[i] {
                if nearest_index(&ref_s, est_s[i], max_diff).is_some() {
                    out.unmatched.not_nearest += 1;
                } else {
                    classify_unmatched(&mut out.unmatched, ref_stamps, shifted(t), opts);
                }
            }
        }
    }
    out
}

fn associate_interpolated(
    reference: &Trajectory,
    ref_stamps: &[i64],
    est: &Trajectory,
    est_stamps: &[i64],
    opts: &AssociationOptions,
) -> Association {
    let mut out = Association::empty(AssociationMethod::Interpolate);
    out.pairs.reserve(est.len());
    out.reference_poses.reserve(est.len());
    for (i, &t) in est_stamps.iter().enumerate() {
        let t = t.saturating_add(opts.t_offset_ns);
        match interpolate_at(ref_stamps, &reference.poses, t, opts.max_gap_ns) {
            Ok((j, pose)) => {
                out.pairs.push(MatchedPair { stamp_ns: Some(t), est_index: i, ref_index: j });
                out.reference_poses.push(pose);
            }
            Err(Bracket::Before) => out.unmatched.before_reference += 1,
            Err(Bracket::After) => out.unmatched.after_reference += 1,
            Err(Bracket::Gap) => out.unmatched.reference_gap += 1,
        }
    }
    out
}

/// Why a stamp has no interpolated pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bracket {
    /// Before the first sample.
    Before,
    /// After the last sample.
    After,
    /// The bracketing samples are more than `max_gap` apart.
    Gap,
}

/// The pose at `t` from sorted samples: the first sample with exactly that stamp, or position lerp
/// and rotation slerp between the bracketing samples when they are at most `max_gap_ns` apart
/// (inclusive); of several samples with one stamp, the first is used. Returns the index of the
/// earlier bracket sample with the pose.
pub fn interpolate_at(stamps: &[i64], poses: &[Pose], t: i64, max_gap_ns: i64) -> Result<(usize, Pose), Bracket> {
    let k = stamps.partition_point(|&s| s < t);
    if k < stamps.len() && stamps[k] == t {
        return Ok((k, poses[k]));
    }
    if k == 0 {
        return Err(Bracket::Before);
    }
    if k == stamps.len() {
        return Err(Bracket::After);
    }
    let (t0, t1) = (stamps[k - 1], stamps[k]);
    if t1 - t0 > max_gap_ns {
        return Err(Bracket::Gap);
    }
    // Of several samples with the lower bracket's stamp, the first is used.
    let lower = stamps[..k].partition_point(|&s| s < t0);
    Ok((lower, interpolate_pose(&poses[lower], t0, &poses[k], t1, t)))
}

/// The pose at `t` between `p0` (stamp `t0`) and `p1` (stamp `t1 > t0`): position lerp and
/// rotation slerp at `s = (t − t0)/(t1 − t0)` (what [`interpolate_at`] does inside a bracket).
pub fn interpolate_pose(p0: &Pose, t0: i64, p1: &Pose, t1: i64, t: i64) -> Pose {
    let s = (t - t0) as f64 / (t1 - t0) as f64;
    let a: Isometry3<f64> = isometry_from_pose(p0);
    let b: Isometry3<f64> = isometry_from_pose(p1);
    pose_from_isometry(&interpolate(&a, &b, s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_index_prefers_the_earlier_stamp_on_a_tie_and_the_last_of_equal_earlier_stamps() {
        let s = [0.0, 10.0, 10.0, 20.0, 30.0];
        assert_eq!(nearest_index(&s, 15.0, 100.0), Some(2));
        assert_eq!(nearest_index(&s, 16.0, 100.0), Some(3));
        assert_eq!(nearest_index(&s, 10.0, 100.0), Some(2));
        assert_eq!(nearest_index(&s, 9.0, 100.0), Some(1));
        assert_eq!(nearest_index(&s, -5.0, 100.0), Some(0));
        assert_eq!(nearest_index(&s, 99.0, 100.0), Some(4));
        assert_eq!(nearest_index(&s, 99.0, 10.0), None);
        assert_eq!(nearest_index(&s, 25.0, 4.9), None);
        assert_eq!(nearest_index(&[], 1.0, 1.0), None);
    }

    fn traj(stamps: &[i64]) -> Trajectory {
        Trajectory {
            stamps_ns: Some(stamps.to_vec()),
            poses: stamps
                .iter()
                .map(|&t| Pose::new(nalgebra::Matrix3::identity(), nalgebra::Vector3::new(t as f64, 0.0, 0.0)))
                .collect(),
            lines: (1..=stamps.len() as u64).collect(),
            input: Default::default(),
        }
    }

    #[test]
    fn nearest_association_counts_unmatched_poses_by_reason() {
        let reference = traj(&[100, 110, 120, 130, 300, 310, 320, 330]);
        let est = traj(&[50, 105, 200, 325, 400]);
        let opts = AssociationOptions { max_dt_ns: 10, max_gap_ns: 100, ..Default::default() };
        let a = associate(&reference, &est, &opts).unwrap();
        assert_eq!(a.pairs.iter().map(|p| (p.est_index, p.ref_index)).collect::<Vec<_>>(), vec![(1, 0), (3, 6)]);
        assert_eq!(
            a.unmatched,
            Unmatched {
                before_reference: 1,
                after_reference: 1,
                reference_gap: 1,
                no_reference_within_max_dt: 0,
                not_nearest: 0
            }
        );
        // A max-dt below half the sample interval is no gap of the reference.
        let dense = traj(&[100, 110, 120, 130]);
        let est = traj(&[105, 115, 121]);
        let a = associate(&dense, &est, &AssociationOptions { max_dt_ns: 2, ..Default::default() }).unwrap();
        assert_eq!((a.unmatched.reference_gap, a.unmatched.no_reference_within_max_dt), (0, 2));
    }

    #[test]
    fn nearest_association_walks_the_reference_when_the_estimate_is_longer() {
        let reference = traj(&[100, 200]);
        let est = traj(&[95, 99, 150, 205]);
        let a = associate(&reference, &est, &AssociationOptions { max_dt_ns: 10, ..Default::default() }).unwrap();
        assert!(a.walked_reference);
        assert_eq!(a.pairs.iter().map(|p| (p.est_index, p.ref_index)).collect::<Vec<_>>(), vec![(1, 0), (3, 1)]);
        assert_eq!(a.unmatched.not_nearest, 1);
        // 150 sits between reference poses 100 ns apart: no gap (max-gap 0.1 s), just too far.
        assert_eq!((a.unmatched.reference_gap, a.unmatched.no_reference_within_max_dt), (0, 1));
    }

    #[test]
    fn interpolated_association_respects_the_gap_limit() {
        let reference = traj(&[0, 10, 20, 100]);
        let est = traj(&[-1, 5, 10, 50, 101]);
        let opts = AssociationOptions { method: AssociationMethod::Interpolate, max_gap_ns: 50, ..Default::default() };
        let a = associate(&reference, &est, &opts).unwrap();
        assert_eq!(a.pairs.len(), 2);
        assert!((a.reference_poses[0].translation.x - 5.0).abs() < 1e-12);
        assert_eq!(a.reference_poses[1].translation.x, 10.0);
        assert_eq!(
            a.unmatched,
            Unmatched {
                before_reference: 1,
                after_reference: 1,
                reference_gap: 1,
                no_reference_within_max_dt: 0,
                not_nearest: 0
            }
        );
    }
}
