//! [`ReadError`]: a file or bag that could not be read, with where (file, line and column, or
//! topic and message) and why ([`ReadErrorKind`]).

use std::fmt;
use std::io;
use std::path::{Path, PathBuf};

use super::{BagErrorKind, Format};
use crate::time::{Seconds, TimeUnit};
use crate::trajectory::{QUATERNION_NORM_MIN, ROTATION_TOLERANCE};
use crate::wire::MAX_STAMP_NS;

/// [`MAX_STAMP_NS`] as the messages state it, derived from the constant alone:
/// `4611686018.427387904 s = 2^62 ns` (the power of two is named only when it is one).
pub(crate) struct StampBound;

impl StampBound {
    /// The bound in Julian years (365.25 days): about 146.
    pub(crate) fn years() -> f64 {
        const NANOS_PER_JULIAN_YEAR: f64 = 365.25 * 86_400.0 * 1e9;
        MAX_STAMP_NS as f64 / NANOS_PER_JULIAN_YEAR
    }
}

impl fmt::Display for StampBound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ns = MAX_STAMP_NS.unsigned_abs();
        write!(f, "{} s = ", Seconds(MAX_STAMP_NS))?;
        if ns.is_power_of_two() { write!(f, "2^{} ns", ns.ilog2()) } else { write!(f, "{ns} ns") }
    }
}

/// A file that could not be read, with where and why.
///
/// `Display` reads `file:line:column: message`, leaving out what is unknown; for a ROS 2 bag it
/// reads `file: topic /odom message 17 (log time 12.000000000 s): message`. Any OS error is part
/// of the message (and kept in [`ReadErrorKind::Open`] / [`ReadErrorKind::Io`]), so
/// [`std::error::Error::source`] is `None` and error chains do not print it twice.
#[derive(Debug)]
pub struct ReadError {
    /// The file at fault (the pose file, or the KITTI times file for errors in that file).
    pub file: PathBuf,
    /// 1-based line, when the error belongs to one line.
    pub line: Option<u64>,
    /// 1-based column (whitespace- or comma-separated field) of the offending token, when known.
    pub column: Option<usize>,
    /// For a ROS 2 bag: the topic being read (boxed: it is rare, and errors stay small). `line`
    /// is then the 1-based index of the message within the topic (in file order), not a line.
    pub bag: Option<Box<BagPlace>>,
    /// What went wrong.
    pub kind: ReadErrorKind,
}

impl ReadError {
    pub(crate) fn new(file: &Path, line: Option<u64>, column: Option<usize>, kind: ReadErrorKind) -> Self {
        Self { file: file.to_path_buf(), line, column, bag: None, kind }
    }

    /// An error in a bag: in the file, on `topic` (when known), at the 1-based `message` of the
    /// topic (when known) logged at `log_time_ns`.
    pub(crate) fn in_bag(
        file: &Path,
        topic: Option<&str>,
        message: Option<u64>,
        log_time_ns: Option<u64>,
        kind: impl Into<ReadErrorKind>,
    ) -> Self {
        let bag = topic.map(|topic| Box::new(BagPlace { topic: topic.to_owned(), log_time_ns }));
        Self { file: file.to_path_buf(), line: message, column: None, bag, kind: kind.into() }
    }
}

/// Where in a ROS 2 bag an error is, beside the message index in [`ReadError::line`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagPlace {
    /// The topic as given (`/odom`, `/tf:map.base_link`).
    pub topic: String,
    /// The MCAP log time of the message, nanoseconds, when the error belongs to one.
    pub log_time_ns: Option<u64>,
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(place) = &self.bag {
            write!(f, ": topic {}", place.topic)?;
            if let Some(message) = self.line {
                write!(f, " message {message}")?;
            }
            if let Some(log_time_ns) = place.log_time_ns {
                // Log times are u64; every real one is below i64::MAX ns (year 2262).
                match i64::try_from(log_time_ns) {
                    Ok(ns) => write!(f, " (log time {} s)", Seconds(ns))?,
                    Err(_) => write!(f, " (log time {log_time_ns} ns)")?,
                }
            }
        } else if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(column) = self.column {
                write!(f, ":{column}")?;
            }
        }
        write!(f, ": {}", self.kind)
    }
}

impl std::error::Error for ReadError {}

/// Why a trajectory file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadErrorKind {
    /// The file could not be opened (missing, unreadable); carries the OS error.
    #[error("cannot open the file: {error}")]
    Open {
        /// The OS error.
        error: io::Error,
    },
    /// Reading the file failed part-way; carries the OS error.
    #[error("cannot read the file: {error}")]
    Io {
        /// The OS error.
        error: io::Error,
    },
    /// A data line is not valid UTF-8.
    #[error("line is not valid UTF-8 (bad byte at offset {byte}; expected a text file)")]
    NonUtf8 {
        /// 1-based byte offset in the line of the first invalid byte.
        byte: usize,
    },
    /// The file is empty or holds only comments and blank lines.
    #[error("no poses (the file is empty or holds only comments and blank lines)")]
    NoPoses,
    /// Format detection: the first data line fits none of the formats.
    #[error(
        "cannot detect the format: found {found} columns (expected 8 columns (TUM), 12 (KITTI) or comma-separated EuRoC)"
    )]
    UnknownLayout {
        /// Whitespace-separated tokens on the line.
        found: usize,
    },
    /// A line has the wrong number of columns for its format.
    #[error("found {found} columns, expected {expected}")]
    ColumnCount {
        /// Columns on the line.
        found: usize,
        /// What the format expects.
        expected: &'static str,
    },
    /// A number is NaN or infinite (or overflows `f64`).
    #[error("non-finite number {token:?} (expected a finite number)")]
    NonFinite {
        /// The token as written.
        token: String,
    },
    /// A token is not a number of the expected kind.
    #[error("unparsable token {token:?} (expected {expected})")]
    BadNumber {
        /// The token as written.
        token: String,
        /// What the column holds, e.g. `"integer nanoseconds"`.
        expected: &'static str,
    },
    /// A EuRoC stamp written as decimal seconds (`1403715524.907`) where integer nanoseconds belong.
    #[error(
        "unparsable token {token:?} (expected integer nanoseconds): it looks like decimal seconds; EuRoC stamps are integer nanoseconds, so multiply them by 1e9 (or pass --format tum if it is a TUM file with commas, 8 columns)"
    )]
    SecondsForNanoseconds {
        /// The token as written.
        token: String,
    },
    /// A stamp does not even fit in `i64` nanoseconds (so it is far beyond [`MAX_STAMP_NS`], the
    /// bound the message states: the one every input stamp is held to).
    #[error("stamp {token:?} out of range (expected at most ±{bound}, the bound on every input stamp)", bound = StampBound)]
    StampOutOfRange {
        /// The token as written.
        token: String,
    },
    /// A seconds stamp too large for integer nanoseconds whose magnitude says it is written in
    /// milliseconds, microseconds or nanoseconds (`1403715524907143168` in a TUM file); the
    /// message states [`MAX_STAMP_NS`], the bound every input stamp is held to.
    #[error(
        "stamp {token:?} out of range for seconds (expected at most ±{bound}, the bound on every input stamp): {advice}",
        bound = StampBound
    )]
    StampUnit {
        /// The token as written.
        token: String,
        /// The unit the magnitude suggests.
        unit: TimeUnit,
        /// What it looks like and what to do, for a person.
        advice: String,
    },
    /// The first data line is a column header written without the leading `#`.
    #[error("line looks like a header without a leading \"#\" ({text:?}): add \"#\" at its start to make it a comment")]
    UncommentedHeader {
        /// The line (shortened).
        text: String,
    },
    /// A quaternion's norm is below [`QUATERNION_NORM_MIN`] (or not finite): it has no rotation.
    #[error(
        "quaternion norm {norm:e} has no rotation to normalize to (expected a unit quaternion, norm at least {min:e})",
        min = QUATERNION_NORM_MIN
    )]
    QuaternionNorm {
        /// The norm as computed from the row.
        norm: f64,
    },
    /// A KITTI row's 3×3 block is not a rotation within [`ROTATION_TOLERANCE`].
    #[error(
        "3x3 block is not a rotation: ‖RᵀR − I‖_F = {orthogonality_error:.3e}, det = {determinant:.6} (expected ‖RᵀR − I‖_F ≤ {tol:e} and det > 0)",
        tol = ROTATION_TOLERANCE
    )]
    NotRotation {
        /// `‖RᵀR − I‖_F` of the block.
        orthogonality_error: f64,
        /// Determinant of the block.
        determinant: f64,
    },
    /// A stamp is smaller than the one on the previous data line (or bag message).
    #[error(
        "stamp {} s is earlier than stamp {} s on {row} {earlier_line} (expected non-decreasing stamps; --sort sorts the file first)",
        Seconds(*.stamp_ns),
        Seconds(*.earlier_stamp_ns)
    )]
    DecreasingStamp {
        /// What `earlier_line` counts: lines of a text file or messages of a bag topic.
        row: RowKind,
        /// 1-based line (or message index) of the previous row, whose stamp is larger.
        earlier_line: u64,
        /// Stamp of that previous row, ns.
        earlier_stamp_ns: i64,
        /// Stamp of this row, ns.
        stamp_ns: i64,
    },
    /// A stamp whose magnitude is beyond [`MAX_STAMP_NS`] (2^62 ns, ±146 years), the wire's bound,
    /// the one every input shares: it leaves room for stamp differences and offsets.
    #[error(
        "stamp {} s is beyond the largest accepted magnitude {bound} (about {years:.0} years from 0, the bound on every input stamp, as on the shared-memory wire)",
        Seconds(*.stamp_ns),
        bound = StampBound,
        years = StampBound::years()
    )]
    StampBeyondBound {
        /// The stamp, ns.
        stamp_ns: i64,
    },
    /// A position component beyond the wire's bound (`wire::MAX_POSITION_M`).
    #[error(
        "position component {value:e} m is beyond the largest accepted magnitude 1e8 m (the shared-memory wire's bound; no statistic stays finite beyond it): are the positions in another unit?"
    )]
    PositionBeyondBound {
        /// The component, m.
        value: f64,
    },
    /// A row beyond line (or message) 2^32 − 1: trajectories keep their source lines as `u32`.
    #[error("the row is beyond line 4294967295 (2^32 - 1), the last one posegauge reads: split the file")]
    BeyondLastLine,
    /// A KITTI times file holds a different number of times than the pose file has poses.
    #[error(
        "{poses} poses in {} but {times} times in {} (expected one time per pose)",
        .pose_file.display(),
        .times_file.display()
    )]
    TimesCountMismatch {
        /// The pose file (boxed paths keep every error within clippy's `result_large_err`).
        pose_file: Box<Path>,
        /// Poses in it.
        poses: usize,
        /// The times file.
        times_file: Box<Path>,
        /// Times in it.
        times: usize,
    },
    /// A times file was given for a file whose rows carry their own stamps.
    #[error("a times file applies to KITTI files only, this file is {format} (its rows have stamps)")]
    TimesWithoutKitti {
        /// The format of the pose file.
        format: Format,
    },
    /// A ROS 2 bag could not be read as a trajectory (see [`BagErrorKind`]; boxed to keep
    /// errors small).
    #[error(transparent)]
    Bag(Box<BagErrorKind>),
}

impl From<BagErrorKind> for ReadErrorKind {
    fn from(kind: BagErrorKind) -> Self {
        ReadErrorKind::Bag(Box::new(kind))
    }
}

/// What the 1-based numbers of a reader count: lines of a text file or messages of a bag topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// Lines of a text file (comments and blank lines included).
    Line,
    /// Messages of one bag topic, in file order.
    Message,
}

impl fmt::Display for RowKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RowKind::Line => "line",
            RowKind::Message => "message",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::parse_seconds_ns;

    #[test]
    fn the_stamp_bound_is_printed_from_the_one_constant() {
        let text = StampBound.to_string();
        assert_eq!(text, "4611686018.427387904 s = 2^62 ns");
        let seconds = text.split(' ').next().expect("a number first");
        assert_eq!(parse_seconds_ns(seconds), Ok(MAX_STAMP_NS), "the printed figure is the bound itself");
        assert_eq!(format!("{:.0}", StampBound::years()), "146");
    }

    #[test]
    fn every_out_of_range_stamp_message_states_the_bound_that_is_enforced() {
        let bound = "±4611686018.427387904 s = 2^62 ns, the bound on every input stamp";
        let token = "1e30".to_owned();
        let e = ReadErrorKind::StampOutOfRange { token: token.clone() };
        assert_eq!(e.to_string(), format!("stamp \"1e30\" out of range (expected at most {bound})"));
        let e = ReadErrorKind::StampUnit { token, unit: TimeUnit::Nanoseconds, advice: "advice".into() };
        assert_eq!(
            e.to_string(),
            format!("stamp \"1e30\" out of range for seconds (expected at most {bound}): advice")
        );
        let e = ReadErrorKind::StampBeyondBound { stamp_ns: MAX_STAMP_NS + 1 };
        assert_eq!(
            e.to_string(),
            "stamp 4611686018.427387905 s is beyond the largest accepted magnitude 4611686018.427387904 s = 2^62 ns (about 146 years from 0, the bound on every input stamp, as on the shared-memory wire)"
        );
        let e = ReadErrorKind::from(BagErrorKind::LogTimeOutOfRange { log_time_ns: u64::MAX });
        assert_eq!(
            e.to_string(),
            "log time 18446744073709551615 ns is out of range (expected at most 4611686018.427387904 s = 2^62 ns, the bound on every input stamp)"
        );
        for message in [
            ReadErrorKind::StampOutOfRange { token: "x".into() }.to_string(),
            ReadErrorKind::StampBeyondBound { stamp_ns: i64::MIN }.to_string(),
        ] {
            assert!(!message.contains("9.2e9"), "{message}");
        }
    }
}
