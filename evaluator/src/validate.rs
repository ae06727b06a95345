//! Validation of samples read from shared memory: another process wrote them, so nothing in a
//! sample is trusted. Each stream has a [`StreamValidator`] that checks the header, every number,
//! the quaternion, the stamp order and the sequence number, counts what it rejects by reason, and
//! counts lost samples from sequence gaps (and those sent before the evaluator joined).

use posegauge_shared::Pose;
use posegauge_shared::trajectory::QUATERNION_NORM_WARN;
use posegauge_shared::wire::{POSE_MAGIC, PoseFault, PoseSample, WIRE_VERSION, check_pose, flags};
use serde::Serialize;

pub use posegauge_shared::wire::{MAX_POSITION_M, MAX_STAMP_NS};

/// Samples rejected, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct RejectCounts {
    /// Wrong magic or wire version.
    pub bad_header: u64,
    /// Flag bits this version does not define.
    pub unknown_flags: u64,
    /// NaN or infinite position or quaternion.
    pub non_finite: u64,
    /// Quaternion norm below 1e-6.
    pub zero_quaternion: u64,
    /// Position or stamp beyond any plausible value.
    pub absurd_magnitude: u64,
    /// Stamp earlier than the previous sample's.
    pub stamp_decreasing: u64,
    /// Sequence number already seen (repeated or going backwards).
    pub sequence_repeated: u64,
}

/// The counts of both, reason by reason.
impl std::ops::Add for RejectCounts {
    type Output = Self;

    fn add(self, o: Self) -> Self {
        Self {
            bad_header: self.bad_header + o.bad_header,
            unknown_flags: self.unknown_flags + o.unknown_flags,
            non_finite: self.non_finite + o.non_finite,
            zero_quaternion: self.zero_quaternion + o.zero_quaternion,
            absurd_magnitude: self.absurd_magnitude + o.absurd_magnitude,
            stamp_decreasing: self.stamp_decreasing + o.stamp_decreasing,
            sequence_repeated: self.sequence_repeated + o.sequence_repeated,
        }
    }
}

impl RejectCounts {
    /// All rejected samples.
    pub fn total(&self) -> u64 {
        self.bad_header
            + self.unknown_flags
            + self.non_finite
            + self.zero_quaternion
            + self.absurd_magnitude
            + self.stamp_decreasing
            + self.sequence_repeated
    }
}

/// What to do with a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// A valid pose; `reset` when the producer flagged a new segment.
    Pose {
        /// Stamp, nanoseconds.
        stamp_ns: i64,
        /// The pose (quaternion normalized exactly as the file readers do).
        pose: Pose,
        /// The producer restarted or its clock jumped.
        reset: bool,
    },
    /// The stream ended.
    EndOfStream,
    /// Rejected (and counted).
    Rejected,
}

/// Per-stream validation state and counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct StreamValidator {
    /// Samples received (valid or not, end of stream excluded).
    pub received: u64,
    /// Samples accepted.
    pub accepted: u64,
    /// Samples lost: gaps in the sequence after the first sample seen.
    pub lost: u64,
    /// Samples sent before the evaluator joined (the first sequence number seen).
    pub missed_before_join: u64,
    /// Rejected samples by reason.
    pub rejected: RejectCounts,
    /// Accepted quaternions off unit norm by more than 1e-3.
    pub quaternion_norm_warnings: u64,
    /// Resets flagged by the producer.
    pub resets: u64,
    /// End of stream received.
    pub ended: bool,
    /// The producer ended the stream early on SIGINT/SIGTERM (its end of stream said so).
    pub interrupted: bool,
    #[serde(skip)]
    expected_sequence: Option<u64>,
    #[serde(skip)]
    last_stamp_ns: Option<i64>,
}

impl StreamValidator {
    /// Checks one sample and updates the counts.
    pub fn check(&mut self, s: &PoseSample) -> Verdict {
        if self.ended {
            // A producer repeats end of stream until every subscriber has it.
            return Verdict::EndOfStream;
        }
        if s.magic != POSE_MAGIC || s.version != WIRE_VERSION {
            self.received += 1;
            self.rejected.bad_header += 1;
            return Verdict::Rejected;
        }
        if s.flags & !flags::KNOWN != 0 {
            self.received += 1;
            self.rejected.unknown_flags += 1;
            self.skip_if_next(s.sequence);
            return Verdict::Rejected;
        }
        if s.flags & flags::END_OF_STREAM != 0 {
            if let Some(expected) = self.expected_sequence {
                self.lost = self.lost.saturating_add(s.sequence.saturating_sub(expected));
            }
            self.ended = true;
            self.interrupted = s.flags & flags::INTERRUPTED != 0;
            return Verdict::EndOfStream;
        }
        self.received += 1;
        // Content before sequence: a corrupt sample must not move the sequence state (a random
        // sequence number would count billions of losses); one that is exactly the next is
        // received, not lost.
        let norm = match check_pose(s.stamp_ns, &s.position, &s.orientation_xyzw) {
            Ok(norm) => norm,
            Err(fault) => {
                match fault {
                    PoseFault::NonFinite => self.rejected.non_finite += 1,
                    PoseFault::AbsurdMagnitude => self.rejected.absurd_magnitude += 1,
                    PoseFault::ZeroQuaternion => self.rejected.zero_quaternion += 1,
                }
                self.skip_if_next(s.sequence);
                return Verdict::Rejected;
            }
        };
        // A reset (the producer restarted, or its clock jumped) starts the numbering and the
        // stamp order again.
        let reset = s.flags & flags::RESET != 0;
        match self.expected_sequence {
            _ if reset => {}
            None => self.missed_before_join = s.sequence,
            Some(expected) if s.sequence < expected => {
                self.rejected.sequence_repeated += 1;
                return Verdict::Rejected;
            }
            Some(expected) => self.lost = self.lost.saturating_add(s.sequence - expected),
        }
        self.expected_sequence = s.sequence.checked_add(1);
        if reset {
            self.resets += 1;
            self.last_stamp_ns = None;
        }
        if self.last_stamp_ns.is_some_and(|last| s.stamp_ns < last) {
            self.rejected.stamp_decreasing += 1;
            return Verdict::Rejected;
        }
        if (norm - 1.0).abs() > QUATERNION_NORM_WARN {
            self.quaternion_norm_warnings += 1;
        }
        self.last_stamp_ns = Some(s.stamp_ns);
        self.accepted += 1;
        // Scaled as check_pose scales it, so that huge components do not overflow.
        let scale = s.orientation_xyzw.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let q = s.orientation_xyzw.map(|v| v / scale);
        let pose = Pose::from_translation_quaternion(nalgebra::Vector3::from(s.position), q);
        Verdict::Pose { stamp_ns: s.stamp_ns, pose, reset }
    }

    /// A rejected sample whose sequence number is exactly the next one was received (not lost):
    /// move past it. Any other number of a rejected sample is not trusted.
    fn skip_if_next(&mut self, sequence: u64) {
        if self.expected_sequence == Some(sequence) {
            self.expected_sequence = sequence.checked_add(1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good(seq: u64, stamp: i64) -> PoseSample {
        PoseSample::new(seq, stamp, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0])
    }

    #[test]
    fn valid_samples_pass_and_sequence_gaps_count_as_lost() {
        let mut v = StreamValidator::default();
        assert!(matches!(v.check(&good(5, 10)), Verdict::Pose { stamp_ns: 10, .. }));
        assert_eq!(v.missed_before_join, 5);
        assert!(matches!(v.check(&good(6, 20)), Verdict::Pose { .. }));
        assert!(matches!(v.check(&good(9, 30)), Verdict::Pose { .. }));
        assert_eq!(v.lost, 2);
        assert_eq!(v.check(&PoseSample::end_of_stream(12)), Verdict::EndOfStream);
        assert_eq!(v.lost, 4);
        assert!(v.ended);
        assert_eq!((v.received, v.accepted), (3, 3));
    }

    #[test]
    fn every_kind_of_bad_sample_is_rejected_under_its_reason() {
        let mut v = StreamValidator::default();
        assert!(matches!(v.check(&good(0, 100)), Verdict::Pose { .. }));
        let bad = [
            PoseSample { magic: 7, ..good(1, 110) },
            PoseSample { version: WIRE_VERSION + 1, ..good(1, 110) },
            PoseSample { flags: 1 << 20, ..good(1, 110) },
            PoseSample { position: [f64::NAN, 0.0, 0.0], ..good(2, 110) },
            PoseSample { orientation_xyzw: [0.0, f64::INFINITY, 0.0, 1.0], ..good(3, 110) },
            PoseSample { orientation_xyzw: [0.0; 4], ..good(4, 110) },
            PoseSample { position: [1e300, 0.0, 0.0], ..good(5, 110) },
            good(6, 50),
            good(6, 120),
        ];
        for s in &bad {
            assert_eq!(v.check(s), Verdict::Rejected, "{s:?}");
        }
        let r = v.rejected;
        assert_eq!(
            (r.bad_header, r.unknown_flags, r.non_finite, r.zero_quaternion, r.absurd_magnitude, r.stamp_decreasing),
            (2, 1, 2, 1, 1, 1)
        );
        assert_eq!(r.sequence_repeated, 1);
        assert_eq!(r.total(), bad.len() as u64);
        assert_eq!(v.lost, 0);
    }

    #[test]
    fn unnormalized_quaternions_are_normalized_and_counted_and_huge_ones_do_not_overflow() {
        let mut v = StreamValidator::default();
        let s = PoseSample { orientation_xyzw: [0.0, 0.0, 0.0, 2.0], ..good(0, 1) };
        let Verdict::Pose { pose, .. } = v.check(&s) else { panic!("rejected") };
        assert!((pose.rotation - nalgebra::Matrix3::identity()).norm() < 1e-15);
        assert_eq!(v.quaternion_norm_warnings, 1);
        let huge = PoseSample { orientation_xyzw: [1e300, 1e300, 0.0, 0.0], ..good(1, 2) };
        assert!(matches!(v.check(&huge), Verdict::Pose { .. }));
    }

    #[test]
    fn a_reset_restarts_the_stamp_order() {
        let mut v = StreamValidator::default();
        assert!(matches!(v.check(&good(0, 1000)), Verdict::Pose { reset: false, .. }));
        let reset = PoseSample { flags: flags::RESET, ..good(1, 10) };
        assert!(matches!(v.check(&reset), Verdict::Pose { reset: true, .. }));
        assert_eq!(v.resets, 1);
    }
}
