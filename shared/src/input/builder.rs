//! The row checks every reader shares (METRICS.md section 0), text files and bags alike: a
//! quaternion becomes a unit rotation or an error ([`unit_quaternion_pose`]), every stamp is
//! within [`MAX_STAMP_NS`] and every position within [`MAX_POSITION_M`] (the wire's bounds, one
//! for every input) and does not decrease unless
//! sorting was asked for ([`StampOrder`]), quaternion norms off 1 are counted
//! ([`TrajectoryBuilder`]), and equal consecutive stamps are recorded ([`finish_stamps`]).
//!
//! The bound keeps stamp arithmetic downstream nearly safe, but not entirely: with
//! `|a|, |b| ≤ 2^62`, `a − b` is within `±2^63`, and `2^62 − (−2^62) = 2^63` itself still
//! overflows `i64` (as does a stamp plus an offset of up to 2^62). So the bound is no licence for
//! plain subtraction: differences of pose stamps are taken with `checked_sub`/`saturating_sub`
//! (the readers' only one, the interval median of `formats::hints`, saturates).

use nalgebra::Vector3;

use super::{ReadErrorKind, RowKind};
use crate::pose::Pose;
use crate::trajectory::{InputStats, QUATERNION_NORM_MIN, QUATERNION_NORM_WARN, Trajectory};
use crate::wire::{MAX_POSITION_M, MAX_STAMP_NS};

/// An error when `|stamp_ns|` is beyond [`MAX_STAMP_NS`], the one bound every input shares
/// (files, bags and the shared-memory wire).
pub(crate) fn check_stamp_bound(stamp_ns: i64) -> Result<(), ReadErrorKind> {
    if stamp_ns.unsigned_abs() > MAX_STAMP_NS.unsigned_abs() {
        return Err(ReadErrorKind::StampBeyondBound { stamp_ns });
    }
    Ok(())
}

/// A pose from a translation and a quaternion `(x, y, z, w)`, normalized, and the quaternion's
/// norm as given; an error when the norm is below [`QUATERNION_NORM_MIN`] or not finite
/// (METRICS.md section 0). Every reader (text files and bags) builds its poses here.
pub(crate) fn unit_quaternion_pose(translation: Vector3<f64>, q_xyzw: [f64; 4]) -> Result<(Pose, f64), ReadErrorKind> {
    let norm = q_xyzw.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !(norm >= QUATERNION_NORM_MIN && norm.is_finite()) {
        return Err(ReadErrorKind::QuaternionNorm { norm });
    }
    Ok((Pose::from_translation_quaternion(translation, q_xyzw), norm))
}

/// The stamp-order rule of METRICS.md section 0: stamps must not decrease, unless the reader
/// sorts afterwards (`sort`).
pub(crate) struct StampOrder {
    /// Stamp and line (or message index) of the previous row.
    previous: Option<(i64, u64)>,
    sort: bool,
    row: RowKind,
}

impl StampOrder {
    /// Checks nothing yet; `row` says what the line numbers in errors count.
    pub(crate) fn new(sort: bool, row: RowKind) -> Self {
        Self { previous: None, sort, row }
    }

    /// Checks the stamp of the row at `line`: its magnitude against [`MAX_STAMP_NS`], then its
    /// order against the previous row.
    pub(crate) fn check(&mut self, stamp_ns: i64, line: u64) -> Result<(), ReadErrorKind> {
        check_stamp_bound(stamp_ns)?;
        if let Some((earlier_stamp_ns, earlier_line)) = self.previous {
            if stamp_ns < earlier_stamp_ns && !self.sort {
                return Err(ReadErrorKind::DecreasingStamp { row: self.row, earlier_line, earlier_stamp_ns, stamp_ns });
            }
        }
        self.previous = Some((stamp_ns, line));
        Ok(())
    }
}

/// Builds a [`Trajectory`] row by row with the checks every reader shares (text files and bags):
/// the stamp bound and order ([`StampOrder`]) and the quaternion-norm warning count. [`finish_stamps`] then
/// sorts on request and records duplicate stamps.
pub(crate) struct TrajectoryBuilder {
    poses: Vec<Pose>,
    lines: Vec<u32>,
    stamps: Vec<i64>,
    input: InputStats,
    order: StampOrder,
}

impl TrajectoryBuilder {
    /// An empty trajectory; `sort` and `row` as [`StampOrder::new`].
    pub(crate) fn new(sort: bool, row: RowKind) -> Self {
        Self {
            poses: Vec::new(),
            lines: Vec::new(),
            stamps: Vec::new(),
            input: InputStats::default(),
            order: StampOrder::new(sort, row),
        }
    }

    /// Adds the row at `line`; `quaternion_norm` is the norm as written (`None` for matrices).
    pub(crate) fn push(
        &mut self,
        line: u64,
        stamp_ns: Option<i64>,
        pose: Pose,
        quaternion_norm: Option<f64>,
    ) -> Result<(), ReadErrorKind> {
        let Ok(kept_line) = u32::try_from(line) else {
            return Err(ReadErrorKind::BeyondLastLine);
        };
        if let Some(stamp_ns) = stamp_ns {
            self.order.check(stamp_ns, line)?;
        }
        // The wire's position bound, one for every input: beyond it no statistic stays finite.
        if let Some(&value) = pose.translation.iter().find(|v| v.abs() > MAX_POSITION_M) {
            return Err(ReadErrorKind::PositionBeyondBound { value });
        }
        if let Some(stamp_ns) = stamp_ns {
            self.stamps.push(stamp_ns);
        }
        if let Some(norm) = quaternion_norm {
            let error = (norm - 1.0).abs();
            self.input.max_quaternion_norm_error = self.input.max_quaternion_norm_error.max(error);
            if error > QUATERNION_NORM_WARN {
                self.input.quaternion_norm_warnings += 1;
            }
        }
        self.poses.push(pose);
        self.lines.push(kept_line);
        Ok(())
    }

    /// Whether no row was added.
    pub(crate) fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The trajectory, with the stamps when the rows had them.
    pub(crate) fn finish(self, has_stamps: bool) -> Trajectory {
        let stamps_ns = has_stamps.then_some(self.stamps);
        Trajectory { stamps_ns, poses: self.poses, lines: self.lines, input: self.input }
    }
}

/// Once the stamps are final: sorts by stamp when `sort` (stably, noting whether anything moved
/// in [`InputStats::sorted`]) and records consecutive equal stamps.
pub(crate) fn finish_stamps(trajectory: &mut Trajectory, sort: bool) {
    if let Some(stamps) = trajectory.stamps_ns.as_mut() {
        if sort {
            trajectory.input.sorted = sort_by_stamp(stamps, &mut trajectory.poses, &mut trajectory.lines);
        }
        trajectory.input.duplicate_stamps = stamps
            .windows(2)
            .zip(trajectory.lines.windows(2))
            .filter(|(s, _)| s[0] == s[1])
            .map(|(_, l)| (l[0].into(), l[1].into()))
            .collect();
    }
}

/// Sorts the samples stably by stamp; returns whether anything moved.
fn sort_by_stamp(stamps: &mut Vec<i64>, poses: &mut Vec<Pose>, lines: &mut Vec<u32>) -> bool {
    if stamps.is_sorted() {
        return false;
    }
    let mut order: Vec<usize> = (0..stamps.len()).collect();
    order.sort_by_key(|&i| stamps[i]);
    *stamps = order.iter().map(|&i| stamps[i]).collect();
    *poses = order.iter().map(|&i| poses[i]).collect();
    *lines = order.iter().map(|&i| lines[i]).collect();
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity() -> Pose {
        Pose::new(nalgebra::Matrix3::identity(), Vector3::zeros())
    }

    #[test]
    fn stamps_up_to_the_wire_bound_are_accepted_and_one_beyond_is_an_error_naming_the_stamp() {
        for stamp_ns in [-MAX_STAMP_NS, MAX_STAMP_NS, 0] {
            let mut builder = TrajectoryBuilder::new(true, RowKind::Line);
            assert!(builder.push(1, Some(stamp_ns), identity(), Some(1.0)).is_ok(), "{stamp_ns}");
        }
        for stamp_ns in [MAX_STAMP_NS + 1, -MAX_STAMP_NS - 1, i64::MAX, i64::MIN] {
            let mut builder = TrajectoryBuilder::new(true, RowKind::Message);
            let e = builder.push(7, Some(stamp_ns), identity(), Some(1.0)).expect_err("beyond the bound");
            assert!(matches!(e, ReadErrorKind::StampBeyondBound { stamp_ns: s } if s == stamp_ns), "{e:?}");
            assert!(e.to_string().contains("beyond the largest accepted magnitude 4611686018.427387904 s"), "{e}");
            assert!(builder.is_empty());
        }
    }

    #[test]
    fn a_position_beyond_the_wire_bound_is_an_error_naming_it() {
        let mut b = TrajectoryBuilder::new(false, RowKind::Line);
        let at = |x: f64| Pose::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, x, 0.0));
        b.push(1, Some(0), at(MAX_POSITION_M), None).expect("the bound itself is accepted");
        let err = b.push(2, Some(1), at(-2e8), None).expect_err("beyond the bound");
        assert!(matches!(err, ReadErrorKind::PositionBeyondBound { value } if value == -2e8), "{err:?}");
        assert!(err.to_string().contains("component -2e8 m"), "{err}");
        assert_eq!(b.finish(true).len(), 1, "the refused row is not kept");
    }

    #[test]
    fn the_order_check_also_bounds_the_stamps_of_a_times_file() {
        let mut order = StampOrder::new(false, RowKind::Line);
        assert!(order.check(MAX_STAMP_NS, 1).is_ok());
        assert!(matches!(order.check(i64::MAX, 2), Err(ReadErrorKind::StampBeyondBound { .. })));
        assert!(matches!(order.check(0, 3), Err(ReadErrorKind::DecreasingStamp { earlier_line: 1, .. })));
    }

    #[test]
    fn a_quaternion_without_a_rotation_is_an_error_and_others_are_normalized() {
        assert!(matches!(unit_quaternion_pose(Vector3::zeros(), [0.0; 4]), Err(ReadErrorKind::QuaternionNorm { .. })));
        let nan = unit_quaternion_pose(Vector3::zeros(), [f64::NAN, 0.0, 0.0, 1.0]);
        assert!(matches!(nan, Err(ReadErrorKind::QuaternionNorm { .. })));
        let (pose, norm) = unit_quaternion_pose(Vector3::zeros(), [0.0, 0.0, 0.0, 2.0]).expect("a rotation");
        assert_eq!(norm, 2.0);
        assert!((pose.rotation - nalgebra::Matrix3::identity()).norm() < 1e-15);
    }
}
