//! Time association of estimate and reference poses, as METRICS.md section 1 specifies them:
//! evo's `nearest_time` ([`AssociationMethod::Nearest`]: the shorter trajectory walked, the
//! nearest stamp of the longer one, the earlier one on a tie), evo 1.38's `--sync_method
//! interpolation` ([`AssociationMethod::Interpolate`]: the same pairs, the longer trajectory
//! resampled with [`interpolate_evo_s`]; `max_gap` only names the reason of an unmatched pose)
//! and KITTI's line index. The decisions are taken in evo's own `f64` arithmetic on seconds
//! ([`ns_to_s`]), so posegauge gives evo's pairs bit for bit, ties included.

use crate::poses::Poses;
use nalgebra::Vector3;
use posegauge_shared::time::ns_to_s;
use posegauge_shared::{Pose, Trajectory};
use serde::Serialize;

/// How estimate poses find their reference pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AssociationMethod {
    /// Nearest stamp within `max_dt` (evo `nearest_time`).
    Nearest,
    /// Pairs of `Nearest`, the longer trajectory interpolated at the shorter one's stamps (evo
    /// `--sync_method interpolation`).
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
    /// A bracket of the reference wider than this is a gap: it only names the reason of an
    /// unmatched estimate pose ([`Unmatched::reference_gap`]); no method rejects a pair by it.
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
    /// Stamp of the pair on the reference clock, nanoseconds: the estimate stamp plus offset (for
    /// evo's reversed walk, the matched estimate's stamp plus offset with `Nearest` and the walked
    /// reference stamp with `Interpolate`, where the estimate is interpolated there); `None` for
    /// index association.
    pub stamp_ns: Option<i64>,
    /// Index of the estimate pose in its file (with `Interpolate`, when the estimate is the
    /// interpolated trajectory, the one `Nearest` pairs: its pose is in
    /// [`Association::estimate`]). `u32`, as trajectories hold fewer than 2^32 poses
    /// ([`AssociateError::TooManyPoses`]): a pair takes 24 bytes instead of 32.
    pub est_index: u32,
    /// Index of the reference pose in its file (with `Interpolate`, when the reference is the
    /// interpolated trajectory, the one `Nearest` pairs: its pose is in
    /// [`Association::reference`]).
    pub ref_index: u32,
}

/// Why estimate poses found no reference pose, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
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

/// Result of associating two trajectories: the matched pairs, and their poses through
/// [`Association::reference`] and [`Association::estimate`]. Those are read from the two
/// trajectories in place, so matching costs no copy of a pose, except on the side that
/// `Interpolate` resamples, whose poses are held here.
#[derive(Debug, Clone)]
pub struct Association<'t> {
    /// Matched pairs, in the order evo would list them.
    pub pairs: Vec<MatchedPair>,
    /// Unmatched estimate poses by reason.
    pub unmatched: Unmatched,
    /// True when evo's rule made posegauge walk the reference (the estimate had more poses).
    pub walked_reference: bool,
    /// The method actually used (`Index` for files without stamps, whatever was asked).
    pub method: AssociationMethod,
    reference_poses: &'t [Pose],
    estimate_poses: &'t [Pose],
    /// `Interpolate`'s resampled poses, parallel to `pairs`: the estimate's when
    /// `walked_reference`, the reference's otherwise; empty for the other methods.
    interpolated: Vec<Pose>,
}

impl<'t> Association<'t> {
    fn empty(method: AssociationMethod, reference: &'t Trajectory, est: &'t Trajectory) -> Self {
        Self {
            pairs: Vec::new(),
            unmatched: Unmatched::default(),
            walked_reference: false,
            method,
            reference_poses: &reference.poses,
            estimate_poses: &est.poses,
            interpolated: Vec::new(),
        }
    }

    /// Number of matched pairs.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether nothing matched.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The reference pose of each pair (interpolated for `Interpolate` when the reference is the
    /// longer trajectory).
    pub fn reference(&self) -> Matched<'_> {
        let resampled = self.method == AssociationMethod::Interpolate && !self.walked_reference;
        Matched {
            pairs: &self.pairs,
            poses: self.reference_poses,
            interpolated: resampled.then_some(&self.interpolated[..]),
            of_reference: true,
        }
    }

    /// The estimate pose of each pair (interpolated for `Interpolate` when the estimate is the
    /// longer trajectory; otherwise `est.poses[pair.est_index]`).
    pub fn estimate(&self) -> Matched<'_> {
        let resampled = self.method == AssociationMethod::Interpolate && self.walked_reference;
        Matched {
            pairs: &self.pairs,
            poses: self.estimate_poses,
            interpolated: resampled.then_some(&self.interpolated[..]),
            of_reference: false,
        }
    }
}

/// One side of an [`Association`]: its pose in each matched pair, in pair order.
#[derive(Debug, Clone, Copy)]
pub struct Matched<'a> {
    pairs: &'a [MatchedPair],
    poses: &'a [Pose],
    interpolated: Option<&'a [Pose]>,
    of_reference: bool,
}

impl<'a> Matched<'a> {
    /// The pose of pair `k`.
    #[inline]
    pub fn get(&self, k: usize) -> &'a Pose {
        match self.interpolated {
            Some(poses) => &poses[k],
            None if self.of_reference => &self.poses[self.pairs[k].ref_index as usize],
            None => &self.poses[self.pairs[k].est_index as usize],
        }
    }

    /// The poses of every pair, in pair order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &'a Pose> + Clone + 'a {
        let side = *self;
        (0..self.pairs.len()).map(move |k| side.get(k))
    }
}

impl Poses for Matched<'_> {
    #[inline]
    fn len(&self) -> usize {
        self.pairs.len()
    }

    #[inline]
    fn pose(&self, i: usize) -> Pose {
        *self.get(i)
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
    /// A trajectory with 2^32 poses or more (pair indices are `u32`).
    #[error("a trajectory of {poses} poses: association takes fewer than 2^32 = 4294967296 poses a trajectory")]
    TooManyPoses {
        /// Pose count of the longer trajectory.
        poses: usize,
    },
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
pub fn associate<'t>(
    reference: &'t Trajectory,
    est: &'t Trajectory,
    opts: &AssociationOptions,
) -> Result<Association<'t>, AssociateError> {
    let poses = reference.len().max(est.len());
    if u32::try_from(poses).is_err() {
        return Err(AssociateError::TooManyPoses { poses });
    }
    match (&reference.stamps_ns, &est.stamps_ns) {
        (None, None) => associate_by_index(reference, est),
        (Some(rs), Some(es)) => Ok(associate_nearest(reference, rs, est, es, opts)),
        _ => Err(AssociateError::MixedStamps),
    }
}

fn associate_by_index<'t>(reference: &'t Trajectory, est: &'t Trajectory) -> Result<Association<'t>, AssociateError> {
    if reference.len() != est.len() {
        return Err(AssociateError::LengthMismatch { reference: reference.len(), estimate: est.len() });
    }
    let pairs =
        (0..est.len()).map(|i| MatchedPair { stamp_ns: None, est_index: i as u32, ref_index: i as u32 }).collect();
    Ok(Association { pairs, ..Association::empty(AssociationMethod::Index, reference, est) })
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
/// `f64`, the offset already added) of the stamp nearest `t` by [`nearest_side`] (of several equal
/// stamps `≤ t` the last), or `None` when it is more than `max_diff` away.
pub fn nearest_index(stamps: &[f64], t: f64, max_diff: f64) -> Option<usize> {
    nearest_index_by(stamps, t, max_diff, |stamps| stamps.partition_point(|&s| s <= t))
}

/// [`nearest_index`] with `count_le(stamps)`, the number of stamps `≤ t` (the partition point),
/// computed by the caller.
#[inline]
fn nearest_index_by(stamps: &[f64], t: f64, max_diff: f64, count_le: impl FnOnce(&[f64]) -> usize) -> Option<usize> {
    let (&first, &last) = (stamps.first()?, stamps.last()?);
    if t < first - max_diff || t > last + max_diff {
        return None;
    }
    let upper = count_le(stamps).min(stamps.len() - 1);
    let diff_upper = stamps[upper] - t;
    let diff_lower = if upper > 0 { t - stamps[upper - 1] } else { f64::INFINITY };
    match nearest_side(diff_lower, diff_upper, max_diff)? {
        NearestSide::Upper => Some(upper),
        NearestSide::Lower => Some(upper - 1),
    }
}

/// [`nearest_index`] for a walk of query stamps over one searched trajectory: when the stamps are
/// sorted and the queries do not decrease (the association walks a trajectory in stamp order),
/// the partition point only moves forward, so it is found by stepping on from the previous one
/// instead of a binary search per query; any other query falls back to the binary search. Both
/// give the same index: for sorted stamps the partition point is the count of stamps `≤ t`.
struct NearestWalk<'a> {
    stamps: &'a [f64],
    sorted: bool,
    /// Count of stamps `≤ last_t`.
    count: usize,
    last_t: f64,
}

impl<'a> NearestWalk<'a> {
    fn new(stamps: &'a [f64]) -> Self {
        Self { stamps, sorted: stamps.is_sorted(), count: 0, last_t: f64::NEG_INFINITY }
    }

    fn nearest(&mut self, t: f64, max_diff: f64) -> Option<usize> {
        nearest_index_by(self.stamps, t, max_diff, |stamps| {
            if !self.sorted {
                return stamps.partition_point(|&s| s <= t);
            }
            if t >= self.last_t {
                while self.count < stamps.len() && stamps[self.count] <= t {
                    self.count += 1;
                }
            } else {
                self.count = stamps.partition_point(|&s| s <= t);
            }
            self.last_t = t;
            self.count
        })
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

/// evo's nearest-time association, and its interpolation variant. Its decisions (which stamp is
/// nearer, and whether `|Δt| ≤ max_dt`) are taken in evo's own `f64` arithmetic on seconds
/// ([`ns_to_s`]), because real data contain exact ties that evo's rounding resolves
/// (fr2_desk_ORB pose 1797 sits exactly 1.65 ms from two ground-truth poses; evo pairs it with
/// the later one), and posegauge promises evo's pairs. The offset goes on the longer trajectory's
/// stamps, `+offset` for the estimate and `−offset` for the reference, exactly as evo applies it;
/// with `Interpolate` the longer trajectory is then resampled at the shorter one's matched stamps
/// `±offset` (evo's `associate_trajectories`: the query stamp is `f64` seconds of the shorter
/// trajectory plus the offset in `f64`, searched in the longer one's unshifted stamps).
fn associate_nearest<'t>(
    reference: &'t Trajectory,
    ref_stamps: &[i64],
    est: &'t Trajectory,
    est_stamps: &[i64],
    opts: &AssociationOptions,
) -> Association<'t> {
    let interpolate = opts.method == AssociationMethod::Interpolate;
    let method = if interpolate { AssociationMethod::Interpolate } else { AssociationMethod::Nearest };
    let mut out = Association::empty(method, reference, est);
    let max_diff = ns_to_s(opts.max_dt_ns);
    let offset = ns_to_s(opts.t_offset_ns);
    let seconds = |stamps: &[i64], off: f64| -> Vec<f64> { stamps.iter().map(|&t| ns_to_s(t) + off).collect() };
    let shifted = |t: i64| t.saturating_add(opts.t_offset_ns);
    if est.len() <= reference.len() {
        // evo walks the estimate and searches the reference (shifted by −offset).
        let ref_s = seconds(ref_stamps, -offset);
        let ref_own = if interpolate { seconds(ref_stamps, 0.0) } else { Vec::new() };
        out.pairs.reserve(est.len());
        if interpolate {
            out.interpolated.reserve(est.len());
        }
        let mut walk = NearestWalk::new(&ref_s);
        for (i, &t) in est_stamps.iter().enumerate() {
            match walk.nearest(ns_to_s(t), max_diff) {
                Some(j) => {
                    out.pairs.push(MatchedPair {
                        stamp_ns: Some(shifted(t)),
                        est_index: i as u32,
                        ref_index: j as u32,
                    });
                    if interpolate {
                        out.interpolated.push(interpolate_evo_at(&ref_own, &reference.poses, ns_to_s(t) + offset));
                    }
                }
                None => classify_unmatched(&mut out.unmatched, ref_stamps, shifted(t), opts),
            }
        }
    } else {
        // evo walks the reference and searches the estimate (shifted by +offset).
        out.walked_reference = true;
        let est_s = seconds(est_stamps, offset);
        let est_own = if interpolate { seconds(est_stamps, 0.0) } else { Vec::new() };
        let mut used = vec![false; est.len()];
        let mut walk = NearestWalk::new(&est_s);
        for (j, &t) in ref_stamps.iter().enumerate() {
            if let Some(i) = walk.nearest(ns_to_s(t), max_diff) {
                used[i] = true;
                if interpolate {
                    out.pairs.push(MatchedPair { stamp_ns: Some(t), est_index: i as u32, ref_index: j as u32 });
                    out.interpolated.push(interpolate_evo_at(&est_own, &est.poses, ns_to_s(t) - offset));
                } else {
                    out.pairs.push(MatchedPair {
                        stamp_ns: Some(shifted(est_stamps[i])),
                        est_index: i as u32,
                        ref_index: j as u32,
                    });
                }
            }
        }
        let ref_s = seconds(ref_stamps, 0.0);
        let mut walk = NearestWalk::new(&ref_s);
        for (i, &t) in est_stamps.iter().enumerate() {
            if !used[i] {
                if walk.nearest(est_s[i], max_diff).is_some() {
                    out.unmatched.not_nearest += 1;
                } else {
                    classify_unmatched(&mut out.unmatched, ref_stamps, shifted(t), opts);
                }
            }
        }
    }
    out
}

/// evo 1.38's `PoseTrajectory3D.interpolate` at one stamp `t` (seconds, on the trajectory's own
/// clock) of the trajectory with sorted `stamps` (seconds) and `poses`: `idx = searchsorted(stamps,
/// t, side="left")` clamped to `[1, n−1]`, then [`interpolate_evo_s`] between poses `idx − 1` and
/// `idx` (so `frac` clamps a stamp outside the span to the first or last pose). A single pose is
/// returned as it is (evo refuses to interpolate it; the nearest association never needs it with
/// two or more poses on the shorter side).
fn interpolate_evo_at(stamps: &[f64], poses: &[Pose], t: f64) -> Pose {
    let n = poses.len();
    if n < 2 {
        return poses[0];
    }
    let idx = stamps.partition_point(|&s| s < t).clamp(1, n - 1);
    interpolate_evo_s(stamps[idx - 1], &poses[idx - 1], stamps[idx], &poses[idx], t)
}

/// `4·ε` of `f64`: `_EPS` of evo's `transformations.py`.
const EVO_EPS: f64 = f64::EPSILON * 4.0;

/// evo's `transformations.unit_vector` of a quaternion: divided by `sqrt(q·q)`.
#[inline]
fn unit4(q: [f64; 4]) -> [f64; 4] {
    let n = dot4(&q, &q).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

#[inline]
fn dot4(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

/// The rotation of `p` as a quaternion `(w, x, y, z)` (scipy's rule, [`Pose::unit_quaternion`]).
#[inline]
fn quat_wxyz(p: &Pose) -> [f64; 4] {
    let q = p.unit_quaternion();
    [q.w, q.i, q.j, q.k]
}

/// evo's `transformations.quaternion_slerp(q0, q1, frac)` (`spin = 0`, shortest path), on
/// quaternions `(w, x, y, z)`: both normalized; `q0` at `frac = 0`, `q1` at `frac = 1`; `q0` when
/// `||q0·q1| − 1| < 4ε` or the angle is below `4ε`; `q1` negated when `q0·q1 < 0`; otherwise
/// `q0 sin((1−f)θ)/sin θ + q1 sin(fθ)/sin θ` with `θ = acos|q0·q1|` (in evo's order of operations).
pub fn quaternion_slerp_evo(q0: [f64; 4], q1: [f64; 4], frac: f64) -> [f64; 4] {
    let q0 = unit4(q0);
    let mut q1 = unit4(q1);
    if frac == 0.0 {
        return q0;
    } else if frac == 1.0 {
        return q1;
    }
    let mut d = dot4(&q0, &q1);
    if (d.abs() - 1.0).abs() < EVO_EPS {
        return q0;
    }
    if d < 0.0 {
        d = -d;
        q1 = [-q1[0], -q1[1], -q1[2], -q1[3]];
    }
    let angle = d.acos();
    if angle.abs() < EVO_EPS {
        return q0;
    }
    let isin = 1.0 / angle.sin();
    let a = ((1.0 - frac) * angle).sin() * isin;
    let b = (frac * angle).sin() * isin;
    [q0[0] * a + q1[0] * b, q0[1] * a + q1[1] * b, q0[2] * a + q1[2] * b, q0[3] * a + q1[3] * b]
}

/// The pose at `t` between `p0` (stamp `t0`) and `p1` (stamp `t1`), all stamps in `f64` seconds as
/// evo holds them, with evo 1.38's arithmetic (`PoseTrajectory3D.interpolate`, `extrapolate=False`):
/// `frac = (t − t0)/(t1 − t0)` clamped to `[0, 1]` (0 when `t1 ≤ t0`), position `p0 + frac·(p1 −
/// p0)`, rotation [`quaternion_slerp_evo`], turned into a matrix as evo's `quaternion_matrix`
/// ([`Pose::from_translation_quaternion`]). Pure and allocation-free.
pub fn interpolate_evo_s(t0: f64, p0: &Pose, t1: f64, p1: &Pose, t: f64) -> Pose {
    let dt = t1 - t0;
    let frac = if dt > 0.0 { ((t - t0) / dt).clamp(0.0, 1.0) } else { 0.0 };
    let (a, b) = (&p0.translation, &p1.translation);
    let position = Vector3::new(a.x + frac * (b.x - a.x), a.y + frac * (b.y - a.y), a.z + frac * (b.z - a.z));
    let [w, x, y, z] = quaternion_slerp_evo(quat_wxyz(p0), quat_wxyz(p1), frac);
    Pose::from_translation_quaternion(position, [x, y, z, w])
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

    #[test]
    fn the_forward_walk_finds_the_index_of_the_binary_search() {
        let mut rng = posegauge_shared::rng::SplitMix64::new(0x9e37_79b9_7f4a_7c15);
        let mut next = move || rng.next_u64();
        for round in 0..200 {
            let n = (next() % 64) as usize;
            // Sorted stamps with ties (a step of 0) and gaps; every fifth round unsorted.
            let mut stamps: Vec<f64> = Vec::with_capacity(n);
            let mut t = 0.0;
            for _ in 0..n {
                t += [0.0, 0.01, 0.01, 0.02, 0.5][(next() % 5) as usize];
                stamps.push(t);
            }
            if round % 5 == 4 {
                stamps.reverse();
                stamps.rotate_left(n / 3);
            }
            let mut walk = NearestWalk::new(&stamps);
            let mut q = -0.1;
            for k in 0..150 {
                // Mostly increasing queries, some repeated, some going back.
                q += match next() % 10 {
                    0 => 0.0,
                    1 => -0.3,
                    _ => (next() % 30) as f64 * 0.001,
                };
                let max_diff = [0.0, 0.005, 0.01, 1.0][k % 4];
                assert_eq!(walk.nearest(q, max_diff), nearest_index(&stamps, q, max_diff), "{round} {k} {q}");
            }
        }
    }

    fn traj(stamps: &[i64]) -> Trajectory {
        Trajectory {
            stamps_ns: Some(stamps.to_vec()),
            poses: stamps
                .iter()
                .map(|&t| Pose::new(nalgebra::Matrix3::identity(), nalgebra::Vector3::new(t as f64, 0.0, 0.0)))
                .collect(),
            lines: (1..=stamps.len() as u32).collect(),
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
    fn interpolated_association_keeps_the_nearest_pairs_and_resamples_the_longer_trajectory() {
        // The estimate is the shorter one: the reference is interpolated at the estimate stamps
        // (plus the offset), the pairs are those of nearest, and no gap limit applies.
        let reference = traj(&[0, 10, 20, 100, 110, 120]);
        let est = traj(&[-1, 5, 10, 50, 101]);
        let nearest = AssociationOptions { max_dt_ns: 10, max_gap_ns: 50, ..Default::default() };
        let interp = AssociationOptions { method: AssociationMethod::Interpolate, ..nearest };
        let (a, b) = (associate(&reference, &est, &nearest).unwrap(), associate(&reference, &est, &interp).unwrap());
        assert_eq!(a.pairs, b.pairs);
        assert_eq!(a.unmatched, b.unmatched);
        assert_eq!(b.method, AssociationMethod::Interpolate);
        let xs: Vec<f64> = b.reference().iter().map(|p| p.translation.x).collect();
        // −1 is before the span: evo clamps frac to 0 and takes the first pose.
        assert_eq!(xs.len(), 4);
        assert_eq!(xs[0], 0.0);
        assert!((xs[1] - 5.0).abs() <= 1e-12, "{xs:?}");
        assert_eq!(xs[2], 10.0);
        assert!((xs[3] - 101.0).abs() <= 1e-12, "{xs:?}");
        assert!(b.estimate().iter().eq(a.estimate().iter()));

        // With an offset the reference is interpolated at estimate stamp + offset.
        let off = AssociationOptions { t_offset_ns: 3, ..interp };
        let short = traj(&[2, 7]);
        let c = associate(&reference, &short, &off).unwrap();
        assert_eq!(c.pairs.iter().map(|p| p.stamp_ns).collect::<Vec<_>>(), vec![Some(5), Some(10)]);
        assert!((c.reference().get(0).translation.x - 5.0).abs() <= 1e-12);

        // The estimate is the longer one: the estimate is interpolated at the walked reference
        // stamps minus the offset, and the pair's stamp is the reference stamp.
        let reference = traj(&[100, 200]);
        let est = traj(&[95, 99, 150, 204]);
        let opts = AssociationOptions {
            method: AssociationMethod::Interpolate,
            max_dt_ns: 10,
            t_offset_ns: 2,
            ..Default::default()
        };
        let a = associate(&reference, &est, &opts).unwrap();
        assert!(a.walked_reference);
        assert_eq!(
            a.pairs.iter().map(|p| (p.est_index, p.ref_index, p.stamp_ns)).collect::<Vec<_>>(),
            vec![(1, 0, Some(100)), (3, 1, Some(200))]
        );
        let xs: Vec<f64> = a.estimate().iter().map(|p| p.translation.x).collect();
        assert!((xs[0] - 98.0).abs() <= 1e-12 && (xs[1] - 198.0).abs() <= 1e-12, "{xs:?}");
        assert_eq!(a.reference().iter().map(|p| p.translation.x).collect::<Vec<_>>(), vec![100.0, 200.0]);
    }

    fn rz(deg: f64, x: f64) -> Pose {
        let q = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), deg.to_radians());
        Pose::from_unit_quaternion(nalgebra::Vector3::new(x, 0.0, 0.0), &q)
    }

    #[test]
    fn evo_interpolation_lerps_slerps_and_clamps() {
        let interpolate_evo = |t0, p0, t1, p1, t| interpolate_evo_s(ns_to_s(t0), p0, ns_to_s(t1), p1, ns_to_s(t));
        let (p0, p1) = (rz(10.0, 1.0), rz(100.0, 3.0));
        let m = interpolate_evo(1_000_000_000, &p0, 2_000_000_000, &p1, 1_250_000_000);
        assert!((m.translation.x - 1.5).abs() <= 1e-15);
        assert!((m.rotation_angle_rad().to_degrees() - 32.5).abs() <= 1e-12, "{}", m.rotation_angle_rad().to_degrees());
        // frac clamps to [0, 1]; coinciding stamps give the first pose.
        assert_eq!(interpolate_evo(1, &p0, 2, &p1, 0).translation.x, 1.0);
        assert_eq!(interpolate_evo(1, &p0, 2, &p1, 5).translation.x, 3.0);
        assert_eq!(interpolate_evo(1, &p0, 1, &p1, 1).translation.x, 1.0);
        // The shortest arc: 170° → −170° passes through 180°, not 0°.
        let m = interpolate_evo(0, &rz(170.0, 0.0), 2, &rz(-170.0, 0.0), 1);
        assert!((m.rotation_angle_rad().to_degrees() - 180.0).abs() <= 1e-9);
        // Nearly equal rotations: evo returns q0 unchanged below its 4ε threshold.
        let q = quaternion_slerp_evo([1.0, 0.0, 0.0, 0.0], [1.0, 1e-9, 0.0, 0.0], 0.5);
        assert_eq!(q, [1.0, 0.0, 0.0, 0.0]);
        let q = quaternion_slerp_evo([2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, -3.0], 0.5);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - h).abs() <= 1e-15 && (q[3] + h).abs() <= 1e-15, "{q:?}");
    }
}
