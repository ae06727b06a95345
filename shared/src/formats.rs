//! Trajectory file readers for the three formats SLAM benchmarks use, with the input rules of
//! METRICS.md section 0.
//!
//! * **TUM** (`timestamp tx ty tz qx qy qz qw`): one pose a line, separated by spaces or tabs (a
//!   line with a comma: by commas, a "TUM file with commas"), the stamp in decimal seconds (plain
//!   or `%.18e`), the quaternion scalar-last (`x y z w`).
//! * **KITTI** (`r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz`): the first three rows of the 4×4
//!   pose matrix, row-major, 12 numbers a line and no stamps. A separate times file (one time in
//!   seconds a line, as `KITTI_00_gt_times.txt`) can supply them, see [`ReadOptions::kitti_times`].
//!   The 3×3 block is used as given (no re-orthonormalization, as evo) but must be a rotation to
//!   within [`ROTATION_TOLERANCE`].
//! * **EuRoC csv** (`timestamp[ns], px, py, pz, qw, qx, qy, qz, ...`): comma-separated (spaces after
//!   the commas allowed), the stamp an integer count of nanoseconds taken as is, the quaternion
//!   scalar-**first**; columns past the eighth (velocities, biases) are ignored.
//!
//! In every format blank lines and lines starting with `#` are skipped (comment lines are skipped
//! unread, so their encoding does not matter; every data line must be UTF-8), a UTF-8 byte-order
//! mark on the first line is ignored, and `\r\n` line ends are accepted. Decimal-second stamps go
//! straight to integer nanoseconds through [`parse_seconds_ns`], never through `f64`.
//!
//! [`detect_format`] decides the format by content, not by file extension. [`read_trajectory`]
//! reads a whole file into a [`Trajectory`]; [`RecordReader`] streams the same records one line at
//! a time for a file-replay publisher. Every failure is a [`ReadError`] naming the file, the
//! 1-based line and, where it helps, the 1-based column (field) of the offending token:
//! `evo/x.txt:12:3: non-finite number "nan" (expected a finite number)`.
//!
//! Common mistakes get the fix in the message (`hints`): a seconds stamp too large for seconds
//! whose magnitude is that of milliseconds, microseconds or nanoseconds since the epoch
//! ([`ReadErrorKind::StampUnit`]), decimal seconds in a EuRoC stamp
//! ([`ReadErrorKind::SecondsForNanoseconds`]), a header line without `#`
//! ([`ReadErrorKind::UncommentedHeader`]). A readable file with a likely mistake is read as
//! written, and [`InputStats::hints`] says what was seen: stamps spaced like another unit
//! (`stamps_look_like_milliseconds`, …), a comma-separated file read as TUM (`format_detected`).
//!
//! [`write_trajectory`] writes any of the three formats back (`write`), so that reading the
//! written file gives the same stamps and poses.

use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Seek, SeekFrom};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use nalgebra::{Matrix3, Vector3};

use crate::bag;
pub use crate::bag::{BagErrorKind, BagStamps};
use crate::pose::Pose;
use crate::time::{NANOS_PER_SEC, SecondsParseError, parse_seconds_ns};
use crate::trajectory::{Hint, InputStats, QUATERNION_NORM_MIN, QUATERNION_NORM_WARN, Trajectory};
pub use hints::TimeUnit;
use hints::{StampSource, header_excerpt, is_decimal_number, looks_like_header, out_of_range_advice, stamp_unit_hint};
pub use write::{WriteError, WriteErrorKind, Written, kitti_times_path, write_trajectory, write_trajectory_to};

mod hints;
mod write;

/// Largest `‖RᵀR − I‖_F` a KITTI rotation block may have (real files are orthonormal to ~1e-7).
pub const ROTATION_TOLERANCE: f64 = 1e-2;

/// Read buffer size for files: large enough that a line rarely straddles two reads.
const READ_BUFFER_BYTES: usize = 1 << 16;

/// What a TUM line holds.
const TUM_EXPECTED: &str = "8 (TUM: timestamp tx ty tz qx qy qz qw)";
/// What a KITTI line holds.
const KITTI_EXPECTED: &str = "12 (KITTI: r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz)";
/// What a EuRoC line holds at least.
const EUROC_EXPECTED: &str = "at least 8 (EuRoC: timestamp[ns], px, py, pz, qw, qx, qy, qz, ...)";
/// What a line of a KITTI times file holds.
const TIMES_EXPECTED: &str = "1 (a time in seconds)";

/// A trajectory file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// TUM RGB-D: `timestamp tx ty tz qx qy qz qw`, whitespace-separated, stamps in seconds.
    Tum,
    /// KITTI odometry: the 3×4 matrix `[R | t]` row-major, 12 numbers a line, no stamps.
    Kitti,
    /// EuRoC csv: `timestamp[ns], px, py, pz, qw, qx, qy, qz, ...`, comma-separated.
    Euroc,
}

impl Format {
    /// Every format, in the order the command line lists them.
    pub const ALL: [Format; 3] = [Format::Tum, Format::Kitti, Format::Euroc];

    /// The command-line name: `"tum"`, `"kitti"` or `"euroc"`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Tum => "tum",
            Format::Kitti => "kitti",
            Format::Euroc => "euroc",
        }
    }

    /// Whether rows of this format carry their own stamps (KITTI rows do not).
    pub fn has_stamps(self) -> bool {
        !matches!(self, Format::Kitti)
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A format name that is none of `tum`, `kitti` and `euroc`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown trajectory format {0:?} (expected tum, kitti or euroc)")]
pub struct ParseFormatError(pub String);

impl FromStr for Format {
    type Err = ParseFormatError;

    /// Parses a command-line format name, ignoring ASCII case.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Format::ALL.into_iter().find(|f| f.name().eq_ignore_ascii_case(s)).ok_or_else(|| ParseFormatError(s.to_owned()))
    }
}

/// How [`read_trajectory`] reads a file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// The file's format; `None` detects it from the content ([`detect_format`]). Text files only.
    pub format: Option<Format>,
    /// For KITTI files only: a file with one time in decimal seconds a line, one per pose.
    pub kitti_times: Option<PathBuf>,
    /// Sort the poses by stamp (stably) instead of rejecting decreasing stamps (`--sort`).
    pub sort: bool,
    /// For ROS 2 bags (required there, refused for text files): the topic to read, or
    /// `/tf:PARENT.CHILD` for a `tf2_msgs/msg/TFMessage` topic (see [`crate::bag`]).
    pub topic: Option<String>,
    /// For ROS 2 bags: which stamp a pose gets.
    pub bag_stamps: BagStamps,
}

/// One pose row of a trajectory file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    /// 1-based line of the row in its file.
    pub line: u64,
    /// Stamp in nanoseconds; `None` for KITTI rows, which carry none.
    pub stamp_ns: Option<i64>,
    /// `world_from_body` of the row (quaternions normalized, KITTI matrices as given).
    pub pose: Pose,
    /// Norm of the quaternion as written, before normalization; `None` for KITTI rows.
    pub quaternion_norm: Option<f64>,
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
    fn new(file: &Path, line: Option<u64>, column: Option<usize>, kind: ReadErrorKind) -> Self {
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
    /// A stamp does not fit in `i64` nanoseconds.
    #[error("stamp {token:?} out of range (expected at most ±9.2e9 s, the range of integer nanoseconds)")]
    StampOutOfRange {
        /// The token as written.
        token: String,
    },
    /// A seconds stamp too large for integer nanoseconds whose magnitude says it is written in
    /// milliseconds, microseconds or nanoseconds (`1403715524907143168` in a TUM file).
    #[error(
        "stamp {token:?} out of range for seconds (expected at most ±9.2e9 s, the range of integer nanoseconds): {advice}"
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

/// Exact `seconds.nanoseconds` display of an integer-nanosecond stamp (for messages).
pub(crate) struct Seconds(pub(crate) i64);

impl fmt::Display for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let abs = self.0.unsigned_abs();
        let per_sec = NANOS_PER_SEC.unsigned_abs();
        write!(f, "{sign}{}.{:09}", abs / per_sec, abs % per_sec)
    }
}

/// A failure on one line, before the file name and line number are attached.
struct LineError {
    column: Option<usize>,
    kind: ReadErrorKind,
}

impl LineError {
    fn at(column: usize, kind: ReadErrorKind) -> Self {
        Self { column: Some(column), kind }
    }

    fn columns(found: usize, expected: &'static str) -> Self {
        Self { column: None, kind: ReadErrorKind::ColumnCount { found, expected } }
    }
}

/// Reads a file line by line into one reused buffer and hands out its data lines (not blank, not
/// a `#` comment), trimmed of leading whitespace and of the line end.
struct DataLines<R> {
    reader: R,
    buf: Vec<u8>,
    /// 1-based number of the line last read (0 before the first).
    line: u64,
    finished: bool,
}

impl<R: BufRead> DataLines<R> {
    fn new(reader: R) -> Self {
        Self { reader, buf: Vec::with_capacity(256), line: 0, finished: false }
    }

    /// The next data line, `None` at the end of the file. After an I/O error the file is done.
    fn next_data(&mut self) -> Option<Result<&str, ReadErrorKind>> {
        let range = loop {
            if self.finished {
                return None;
            }
            self.buf.clear();
            match self.reader.read_until(b'\n', &mut self.buf) {
                Ok(0) => {
                    self.finished = true;
                    return None;
                }
                Ok(_) => self.line += 1,
                Err(error) => {
                    self.finished = true;
                    self.line += 1;
                    return Some(Err(ReadErrorKind::Io { error }));
                }
            }
            if let Some(range) = data_range(&self.buf, self.line == 1) {
                break range;
            }
        };
        let start = range.start;
        Some(
            std::str::from_utf8(&self.buf[range])
                .map_err(|e| ReadErrorKind::NonUtf8 { byte: start + e.valid_up_to() + 1 }),
        )
    }
}

/// The byte range of the data in a raw line, or `None` for a blank or comment line.
fn data_range(buf: &[u8], first_line: bool) -> Option<Range<usize>> {
    let mut end = buf.len();
    if end > 0 && buf[end - 1] == b'\n' {
        end -= 1;
    }
    if end > 0 && buf[end - 1] == b'\r' {
        end -= 1;
    }
    let mut start = 0;
    if first_line && buf[..end].starts_with(b"\xEF\xBB\xBF") {
        start = 3;
    }
    while start < end && buf[start].is_ascii_whitespace() {
        start += 1;
    }
    (start < end && buf[start] != b'#').then_some(start..end)
}

/// Splits `line` on runs of ASCII whitespace, storing the first `out.len()` fields in `out`, and
/// returns how many fields the line has in all.
fn split_whitespace_into<'a>(line: &'a str, out: &mut [&'a str]) -> usize {
    let bytes = line.as_bytes();
    let mut count = 0;
    let mut i = 0;
    loop {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if i == bytes.len() {
            return count;
        }
        let start = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        // `start` and `i` sit next to ASCII bytes (or the ends), so they are char boundaries.
        if let Some(slot) = out.get_mut(count) {
            *slot = &line[start..i];
        }
        count += 1;
    }
}

/// Splits `line` on commas, trimming ASCII whitespace around each field, storing the first
/// `out.len()` fields in `out`, and returns how many fields the line has in all.
fn split_commas_into<'a>(line: &'a str, out: &mut [&'a str]) -> usize {
    let mut count = 0;
    for field in line.split(',') {
        if let Some(slot) = out.get_mut(count) {
            *slot = field.trim_ascii();
        }
        count += 1;
    }
    count
}

/// A finite `f64` in 1-based `column`.
fn parse_number(token: &str, column: usize) -> Result<f64, LineError> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(LineError::at(column, ReadErrorKind::NonFinite { token: token.to_owned() })),
        Err(_) => Err(LineError::at(
            column,
            ReadErrorKind::BadNumber { token: token.to_owned(), expected: "a decimal number" },
        )),
    }
}

/// A decimal-seconds stamp in 1-based `column`, as exact nanoseconds; `source` words the
/// advice when the stamp is too large for seconds.
fn parse_stamp_seconds(token: &str, column: usize, source: StampSource) -> Result<i64, LineError> {
    parse_seconds_ns(token).map_err(|e| {
        let kind = match e {
            SecondsParseError::NonFinite => ReadErrorKind::NonFinite { token: token.to_owned() },
            SecondsParseError::OutOfRange => match out_of_range_advice(token, source) {
                Some((unit, advice)) => ReadErrorKind::StampUnit { token: token.to_owned(), unit, advice },
                None => ReadErrorKind::StampOutOfRange { token: token.to_owned() },
            },
            SecondsParseError::Empty | SecondsParseError::Invalid => {
                ReadErrorKind::BadNumber { token: token.to_owned(), expected: "a time in decimal seconds" }
            }
        };
        LineError::at(column, kind)
    })
}

/// An integer-nanoseconds stamp in 1-based `column`, taken as is.
fn parse_stamp_integer_ns(token: &str, column: usize) -> Result<i64, LineError> {
    let digits = token.strip_prefix(['+', '-']).unwrap_or(token);
    let kind = if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
        match token.parse::<i64>() {
            Ok(ns) => return Ok(ns),
            // All digits: the only way to fail is overflow.
            Err(_) => ReadErrorKind::StampOutOfRange { token: token.to_owned() },
        }
    } else if token.parse::<f64>().is_ok_and(|v| !v.is_finite()) {
        ReadErrorKind::NonFinite { token: token.to_owned() }
    } else if is_decimal_number(token) && token.parse::<f64>().is_ok_and(|v| v.abs() < 1e11) {
        ReadErrorKind::SecondsForNanoseconds { token: token.to_owned() }
    } else {
        ReadErrorKind::BadNumber { token: token.to_owned(), expected: "integer nanoseconds" }
    };
    Err(LineError::at(column, kind))
}

/// A pose from a translation and a quaternion `(x, y, z, w)`; `column` is where the quaternion
/// starts on the line (for the error).
fn quaternion_pose(translation: Vector3<f64>, q_xyzw: [f64; 4], column: usize) -> Result<(Pose, f64), LineError> {
    unit_quaternion_pose(translation, q_xyzw).map_err(|kind| LineError::at(column, kind))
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

/// `(stamp, pose, quaternion norm)` of one data line.
type Parsed = (Option<i64>, Pose, Option<f64>);

/// A TUM line, separated by whitespace or (a TUM file with commas) by commas.
fn parse_tum(line: &str) -> Result<Parsed, LineError> {
    let mut f = [""; 8];
    let commas = line.contains(',');
    let found = if commas { split_commas_into(line, &mut f) } else { split_whitespace_into(line, &mut f) };
    if found != 8 {
        return Err(LineError::columns(found, TUM_EXPECTED));
    }
    let stamp = parse_stamp_seconds(f[0], 1, StampSource::Tum { commas })?;
    let mut v = [0.0; 7];
    for (k, token) in f[1..].iter().enumerate() {
        v[k] = parse_number(token, k + 2)?;
    }
    let translation = Vector3::new(v[0], v[1], v[2]);
    let (pose, norm) = quaternion_pose(translation, [v[3], v[4], v[5], v[6]], 5)?;
    Ok((Some(stamp), pose, Some(norm)))
}

fn parse_kitti(line: &str) -> Result<Parsed, LineError> {
    let mut f = [""; 12];
    let found = split_whitespace_into(line, &mut f);
    if found != 12 {
        return Err(LineError::columns(found, KITTI_EXPECTED));
    }
    let mut v = [0.0; 12];
    for (k, token) in f.iter().enumerate() {
        v[k] = parse_number(token, k + 1)?;
    }
    let rotation = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    let orthogonality_error = (rotation.transpose() * rotation - Matrix3::identity()).norm();
    let determinant = rotation.determinant();
    if !(orthogonality_error <= ROTATION_TOLERANCE && determinant > 0.0) {
        return Err(LineError { column: None, kind: ReadErrorKind::NotRotation { orthogonality_error, determinant } });
    }
    Ok((None, Pose::new(rotation, Vector3::new(v[3], v[7], v[11])), None))
}

fn parse_euroc(line: &str) -> Result<Parsed, LineError> {
    let mut f = [""; 8];
    let found = split_commas_into(line, &mut f);
    if found < 8 {
        return Err(LineError::columns(found, EUROC_EXPECTED));
    }
    let stamp = parse_stamp_integer_ns(f[0], 1)?;
    let mut v = [0.0; 7];
    for (k, token) in f[1..].iter().enumerate() {
        v[k] = parse_number(token, k + 2)?;
    }
    let translation = Vector3::new(v[0], v[1], v[2]);
    // The file has w x y z; the pose takes x y z w.
    let (pose, norm) = quaternion_pose(translation, [v[4], v[5], v[6], v[3]], 5)?;
    Ok((Some(stamp), pose, Some(norm)))
}

fn parse_line(format: Format, line: &str) -> Result<Parsed, LineError> {
    match format {
        Format::Tum => parse_tum(line),
        Format::Kitti => parse_kitti(line),
        Format::Euroc => parse_euroc(line),
    }
}

/// Streams the pose rows of a trajectory file one at a time, reusing one line buffer.
///
/// Yields one [`Record`] per data line (blank and `#` lines are skipped) and a [`ReadError`] for a
/// line that breaks the input rules; iteration may continue past such a line. After an I/O error
/// the iterator ends. The reader checks each line on its own: stamp order and the empty-file rule
/// are left to the caller ([`read_trajectory`] applies them).
pub struct RecordReader<R> {
    lines: DataLines<R>,
    format: Format,
    name: PathBuf,
    /// No data line was read yet (a failing first line may be an uncommented header).
    first: bool,
}

impl<R: BufRead> RecordReader<R> {
    /// A reader of `format` rows from `reader`; `name` (usually the path) appears in messages.
    pub fn new(reader: R, format: Format, name: impl Into<PathBuf>) -> Self {
        Self { lines: DataLines::new(reader), format, name: name.into(), first: true }
    }

    /// The format being read.
    pub fn format(&self) -> Format {
        self.format
    }

    /// The name used in messages.
    pub fn name(&self) -> &Path {
        &self.name
    }

    /// Number of lines read so far (data, blank and comment lines alike).
    pub fn lines_read(&self) -> u64 {
        self.lines.line
    }
}

impl<R: BufRead> Iterator for RecordReader<R> {
    type Item = Result<Record, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let first = std::mem::replace(&mut self.first, false);
        let parsed = match self.lines.next_data()? {
            Ok(text) => parse_line(self.format, text).map_err(|e| header_error(first, text).unwrap_or(e)),
            Err(kind) => Err(LineError { column: None, kind }),
        };
        let line = self.lines.line;
        Some(match parsed {
            Ok((stamp_ns, pose, quaternion_norm)) => Ok(Record { line, stamp_ns, pose, quaternion_norm }),
            Err(e) => Err(ReadError::new(&self.name, Some(line), e.column, e.kind)),
        })
    }
}

/// The error for the first data line of a file when it looks like a header without `#`.
fn header_error(first: bool, text: &str) -> Option<LineError> {
    (first && looks_like_header(text))
        .then(|| LineError { column: None, kind: ReadErrorKind::UncommentedHeader { text: header_excerpt(text) } })
}

fn open(path: &Path) -> Result<BufReader<File>, ReadError> {
    let open_error = |error| ReadError::new(path, None, None, ReadErrorKind::Open { error });
    let file = File::open(path).map_err(open_error)?;
    // Linux opens a directory for reading; say so here rather than failing at "line 1".
    if file.metadata().is_ok_and(|m| m.is_dir()) {
        return Err(open_error(std::io::Error::new(std::io::ErrorKind::IsADirectory, "is a directory, not a file")));
    }
    Ok(BufReader::with_capacity(READ_BUFFER_BYTES, file))
}

/// Detects the format of the file at `path` from its first data line, see [`detect_format_from`].
pub fn detect_format(path: &Path) -> Result<Format, ReadError> {
    detect_format_from(open(path)?, path)
}

/// Detects the format from the first data line of `reader` (blank and `#` lines skipped), see
/// [`detect_from`].
pub fn detect_format_from<R: BufRead>(reader: R, name: &Path) -> Result<Format, ReadError> {
    detect_from(reader, name).map(|d| d.format)
}

/// A format decided by content, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Detection {
    /// The format.
    pub format: Format,
    /// The 1-based line that decided it (the first data line).
    pub line: u64,
    /// Why, for a person: `line 2 has 8 whitespace-separated columns (timestamp tx ty tz qx qy qz qw)`.
    pub reason: String,
    /// When the decision is one a person may not expect (a TUM file with commas): a
    /// `format_detected` hint for [`InputStats::hints`].
    pub hint: Option<Hint>,
}

/// How many data lines decide between EuRoC and a TUM file with commas.
const DETECT_LINES: usize = 16;

/// Whether a data line is a TUM line with commas: 8 comma-separated fields, the first a decimal
/// number that seconds since the Unix epoch can be (`1.5`, `1.4e9`: not `1.4e18`, nanoseconds).
fn tum_with_commas(line: &str) -> bool {
    let mut f = [""; 1];
    split_commas_into(line, &mut f) == 8 && is_decimal_number(f[0]) && f[0].parse::<f64>().is_ok_and(|v| v.abs() < 1e11)
}

/// Detects the format of the file at `path`, with the reason, see [`detect_from`].
pub fn detect(path: &Path) -> Result<Detection, ReadError> {
    detect_from(open(path)?, path)
}

/// Detects the format from the first data line of `reader` (blank and `#` lines skipped):
///
/// * a line with a comma: 8 fields whose first is a decimal number (`1.5`, `1.4e9`), on this line
///   and on the next data lines (up to 16 in all), are a TUM file with commas (EuRoC stamps are
///   integer nanoseconds; a `format_detected` hint says so), anything else is EuRoC;
/// * else 8 whitespace-separated fields are TUM, 12 are KITTI.
///
/// A line that looks like a column header written without `#` is an
/// [`ReadErrorKind::UncommentedHeader`] error, any other layout [`ReadErrorKind::UnknownLayout`],
/// both naming `name` and the line. Reads no further than that line (a comma-separated line with
/// a decimal stamp: up to 15 more).
pub fn detect_from<R: BufRead>(reader: R, name: &Path) -> Result<Detection, ReadError> {
    let mut lines = DataLines::new(reader);
    let line_error = |line, kind| ReadError::new(name, Some(line), None, kind);
    let text = match lines.next_data() {
        None => return Err(ReadError::new(name, None, None, ReadErrorKind::NoPoses)),
        Some(Err(kind)) => return Err(line_error(lines.line, kind)),
        // Owned: the line number is read after the borrow of the line buffer ends.
        Some(Ok(text)) => text.to_owned(),
    };
    let line = lines.line;
    let text = text.as_str();
    if looks_like_header(text) {
        return Err(line_error(line, ReadErrorKind::UncommentedHeader { text: header_excerpt(text) }));
    }
    let detection = |format, reason: String, hint| Ok(Detection { format, line, reason, hint });
    if text.contains(',') {
        let mut f = [""; 1];
        let found = split_commas_into(text, &mut f);
        if tum_with_commas(text)
            && (1..DETECT_LINES).all(|_| lines.next_data().is_none_or(|l| l.is_err() || l.is_ok_and(tum_with_commas)))
        {
            let reason = format!(
                "line {line} has 8 comma-separated columns and a decimal stamp {:?}, as do the lines after it (EuRoC stamps are integer nanoseconds)",
                f[0]
            );
            let hint = Hint {
                code: "format_detected",
                message: format!(
                    "read as TUM with commas as the delimiter (timestamp tx ty tz qx qy qz qw, stamps in seconds, quaternion x y z w): {reason}; TUM files are space-separated, and evo reads only those"
                ),
            };
            return detection(Format::Tum, reason, Some(hint));
        }
        let stamp = if f[0].bytes().all(|b| b.is_ascii_digit()) && !f[0].is_empty() { "an integer" } else { "a" };
        let reason = format!(
            "line {line} has {found} comma-separated columns and {stamp} stamp (EuRoC: timestamp[ns], px, py, pz, qw, qx, qy, qz, ...)"
        );
        return detection(Format::Euroc, reason, None);
    }
    match split_whitespace_into(text, &mut []) {
        8 => detection(
            Format::Tum,
            format!("line {line} has 8 whitespace-separated columns (TUM: timestamp tx ty tz qx qy qz qw)"),
            None,
        ),
        12 => detection(
            Format::Kitti,
            format!(
                "line {line} has 12 whitespace-separated columns (KITTI: r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz)"
            ),
            None,
        ),
        found => Err(line_error(line, ReadErrorKind::UnknownLayout { found })),
    }
}

/// Reads a whole trajectory file or ROS 2 bag, applying the input rules of METRICS.md section 0.
///
/// A folder, or a file that starts with the MCAP magic, is a ROS 2 bag: [`crate::bag`] reads
/// `opts.topic` from it (a topic is then required, and `opts.format` and `opts.kitti_times` are
/// refused). Anything else is a text file, and a topic is refused.
///
/// The format of a text file is `opts.format` or detected from the content. Stamps must not
/// decrease (the error names both lines) unless `opts.sort`, which sorts the poses stably by
/// stamp first. Equal consecutive stamps are kept and recorded in
/// [`InputStats::duplicate_stamps`]; quaternion norms off 1 by more than [`QUATERNION_NORM_WARN`]
/// are counted in [`InputStats::quaternion_norm_warnings`]. KITTI files get stamps only from
/// `opts.kitti_times`.
pub fn read_trajectory(path: &Path, opts: &ReadOptions) -> Result<Trajectory, ReadError> {
    if bag::is_bag(path)? {
        let refuse = |kind: BagErrorKind| Err(ReadError::in_bag(path, None, None, None, kind));
        if let Some(format) = opts.format {
            return refuse(BagErrorKind::FormatForBag { format });
        }
        if opts.kitti_times.is_some() {
            return refuse(BagErrorKind::TimesForBag);
        }
        let Some(topic) = &opts.topic else {
            return refuse(BagErrorKind::TopicRequired { topics: bag::list_topics(path)? });
        };
        return bag::read_bag(path, topic, opts.bag_stamps, opts.sort);
    }
    if let Some(topic) = &opts.topic {
        let kind = BagErrorKind::TopicForTextFile { topic: topic.clone() };
        return Err(ReadError::new(path, None, None, kind.into()));
    }
    let mut reader = open(path)?;
    let mut hints = Vec::new();
    let format = match opts.format {
        Some(format) => format,
        None => {
            let detection = detect_from(&mut reader, path)?;
            reader
                .seek(SeekFrom::Start(0))
                .map_err(|error| ReadError::new(path, None, None, ReadErrorKind::Io { error }))?;
            hints.extend(detection.hint);
            detection.format
        }
    };
    if opts.kitti_times.is_some() && format.has_stamps() {
        return Err(ReadError::new(path, None, None, ReadErrorKind::TimesWithoutKitti { format }));
    }
    let mut trajectory = collect(RecordReader::new(reader, format, path), opts.sort)?;
    if let Some(times_path) = &opts.kitti_times {
        let stamps = read_times(times_path, opts.sort)?;
        if stamps.len() != trajectory.len() {
            return Err(ReadError::new(
                path,
                None,
                None,
                ReadErrorKind::TimesCountMismatch {
                    pose_file: path.into(),
                    poses: trajectory.len(),
                    times_file: times_path.as_path().into(),
                    times: stamps.len(),
                },
            ));
        }
        trajectory.stamps_ns = Some(stamps);
    }
    finish_stamps(&mut trajectory, opts.sort);
    if let Some(stamps) = &trajectory.stamps_ns {
        let source = match format {
            Format::Tum => StampSource::Tum { commas: false },
            Format::Euroc => StampSource::Euroc,
            Format::Kitti => StampSource::Times,
        };
        hints.extend(stamp_unit_hint(stamps, source));
    }
    trajectory.input.hints = hints;
    Ok(trajectory)
}

/// Reads every record through a [`TrajectoryBuilder`].
fn collect<R: BufRead>(mut records: RecordReader<R>, sort: bool) -> Result<Trajectory, ReadError> {
    let mut builder = TrajectoryBuilder::new(sort, RowKind::Line);
    let name = records.name().to_path_buf();
    for record in records.by_ref() {
        let record = record?;
        builder
            .push(record.line, record.stamp_ns, record.pose, record.quaternion_norm)
            .map_err(|kind| ReadError::new(&name, Some(record.line), Some(1), kind))?;
    }
    if builder.is_empty() {
        return Err(ReadError::new(&name, None, None, ReadErrorKind::NoPoses));
    }
    Ok(builder.finish(records.format().has_stamps()))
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

    /// Checks the stamp of the row at `line` against the previous row.
    pub(crate) fn check(&mut self, stamp_ns: i64, line: u64) -> Result<(), ReadErrorKind> {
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
/// stamp order ([`StampOrder`]) and the quaternion-norm warning count. [`finish_stamps`] then
/// sorts on request and records duplicate stamps.
pub(crate) struct TrajectoryBuilder {
    poses: Vec<Pose>,
    lines: Vec<u64>,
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
        if let Some(stamp_ns) = stamp_ns {
            self.order.check(stamp_ns, line)?;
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
        self.lines.push(line);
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
            .map(|(_, l)| (l[0], l[1]))
            .collect();
    }
}

/// Reads a KITTI times file: one decimal-seconds time a line.
fn read_times(path: &Path, sort: bool) -> Result<Vec<i64>, ReadError> {
    let mut lines = DataLines::new(open(path)?);
    let mut stamps = Vec::new();
    let mut order = StampOrder::new(sort, RowKind::Line);
    loop {
        let first = stamps.is_empty();
        let parsed = match lines.next_data() {
            None => return Ok(stamps),
            Some(Err(kind)) => Err(LineError { column: None, kind }),
            Some(Ok(text)) => {
                let mut f = [""; 1];
                match split_whitespace_into(text, &mut f) {
                    1 => parse_stamp_seconds(f[0], 1, StampSource::Times),
                    found => Err(LineError::columns(found, TIMES_EXPECTED)),
                }
                .map_err(|e| header_error(first, text).unwrap_or(e))
            }
        };
        let line = lines.line;
        let stamp_ns = parsed.map_err(|e| ReadError::new(path, Some(line), e.column, e.kind))?;
        order.check(stamp_ns, line).map_err(|kind| ReadError::new(path, Some(line), Some(1), kind))?;
        stamps.push(stamp_ns);
    }
}

/// Sorts the samples stably by stamp; returns whether anything moved.
fn sort_by_stamp(stamps: &mut Vec<i64>, poses: &mut Vec<Pose>, lines: &mut Vec<u64>) -> bool {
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

/// File-name order with digit runs compared as numbers: `b_2` < `b_10` (the files of a bag
/// folder, the trials in an estimate folder).
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return std::cmp::Ordering::Equal,
            (None, Some(_)) => return std::cmp::Ordering::Less,
            (Some(_), None) => return std::cmp::Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let run = |s: &[u8]| s.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (run(a), run(b));
                let (da, db) = (&a[..na], &b[..nb]);
                let trim = |d: &[u8]| {
                    let zeros = d.iter().take_while(|&&c| c == b'0').count();
                    d.len() - zeros
                };
                // More significant digits is larger; then digit by digit; then fewer zeros first.
                let order = trim(da).cmp(&trim(db)).then_with(|| da[na - trim(da)..].cmp(&db[nb - trim(db)..]));
                let order = order.then_with(|| na.cmp(&nb));
                if order != std::cmp::Ordering::Equal {
                    return order;
                }
                (a, b) = (&a[na..], &b[nb..]);
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                (a, b) = (&a[1..], &b[1..]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A file in its own fresh temporary directory, removed on drop.
    struct TempFile {
        dir: PathBuf,
        path: PathBuf,
    }

    impl TempFile {
        fn new(name: &str, contents: impl AsRef<[u8]>) -> Self {
            static COUNTER: AtomicUsize = AtomicUsize::new(0);
            let dir = std::env::temp_dir().join(format!(
                "posegauge-formats-{}-{}",
                std::process::id(),
                COUNTER.fetch_add(1, Ordering::Relaxed)
            ));
            std::fs::create_dir_all(&dir).expect("create temp dir");
            let path = dir.join(name);
            std::fs::write(&path, contents).expect("write temp file");
            Self { dir, path }
        }
    }

    impl Drop for TempFile {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }

    fn read(path: &Path, opts: &ReadOptions) -> Trajectory {
        read_trajectory(path, opts).unwrap_or_else(|e| panic!("{e}"))
    }

    fn read_str(name: &str, contents: &str, opts: &ReadOptions) -> Trajectory {
        let file = TempFile::new(name, contents);
        read(&file.path, opts)
    }

    fn read_err(name: &str, contents: impl AsRef<[u8]>, opts: &ReadOptions) -> ReadError {
        let file = TempFile::new(name, contents);
        match read_trajectory(&file.path, opts) {
            Ok(t) => panic!("expected an error, read {} poses", t.len()),
            Err(e) => e,
        }
    }

    fn tum() -> ReadOptions {
        ReadOptions { format: Some(Format::Tum), ..ReadOptions::default() }
    }

    fn sorted() -> ReadOptions {
        ReadOptions { sort: true, ..ReadOptions::default() }
    }

    const IDENTITY_TAIL: &str = "0 0 0 0 0 0 1";
    const KITTI_IDENTITY: &str = "1 0 0 0 0 1 0 0 0 0 1 0";
    const EUROC_IDENTITY_TAIL: &str = "0,0,0,1,0,0,0";

    fn tum_lines(stamps: &[&str]) -> String {
        stamps.iter().map(|s| format!("{s} {IDENTITY_TAIL}\n")).collect()
    }

    fn assert_close(a: &Matrix3<f64>, b: &Matrix3<f64>) {
        assert!((a - b).norm() < 1e-12, "{a} != {b}");
    }

    #[test]
    fn format_names_round_trip_through_from_str() {
        for format in Format::ALL {
            assert_eq!(format.name().parse::<Format>(), Ok(format));
            assert_eq!(format.to_string(), format.name());
        }
        assert_eq!("EuRoC".parse::<Format>(), Ok(Format::Euroc));
    }

    #[test]
    fn unknown_format_name_is_rejected_listing_the_choices() {
        let e = "csv".parse::<Format>().expect_err("csv is no format");
        assert_eq!(e.to_string(), r#"unknown trajectory format "csv" (expected tum, kitti or euroc)"#);
    }

    #[test]
    fn detect_format_recognizes_each_format_by_content_not_extension() {
        let tum = TempFile::new("traj.csv", format!("# t x y z qx qy qz qw\n\n1.0 {IDENTITY_TAIL}\n"));
        let kitti = TempFile::new("poses.tum", format!("{KITTI_IDENTITY}\n"));
        let euroc = TempFile::new(
            "data.txt",
            format!("#timestamp [ns], p_x, ...\n1403715524907143168, {EUROC_IDENTITY_TAIL}\n"),
        );
        for (file, format) in [(&tum, Format::Tum), (&kitti, Format::Kitti), (&euroc, Format::Euroc)] {
            assert_eq!(detect_format(&file.path).expect("detect"), format);
            let t = read(&file.path, &ReadOptions::default());
            assert_eq!(t.len(), 1);
            assert_eq!(t.stamps_ns.is_some(), format.has_stamps());
        }
    }

    #[test]
    fn detect_format_rejects_an_unknown_layout_naming_file_line_and_expectation() {
        let e = read_err("odd.txt", "# header\n1 2 3 4 5\n", &ReadOptions::default());
        assert_eq!(e.line, Some(2));
        assert!(matches!(e.kind, ReadErrorKind::UnknownLayout { found: 5 }), "{e:?}");
        let message = e.to_string();
        assert!(message.contains("odd.txt:2: "), "{message}");
        assert!(message.contains("8 columns (TUM), 12 (KITTI) or comma-separated EuRoC"), "{message}");
    }

    #[test]
    fn tum_reader_parses_scientific_notation_stamps_exactly() {
        let t = read_str(
            "sci.txt",
            "# time x y z qx qy qz qw\n\
             1.403715524907143116e+09 5.153560000000000363e-01 1.996772999999999909e+00 \
             9.711039999999999672e-01 7.899850000000000483e-01 -2.053760000000000030e-01 \
             5.545280000000000209e-01 1.619960000000000011e-01\n\
             1.403715524912142992e+09 0 0 0 0 0 0 1\n",
            &ReadOptions::default(),
        );
        assert_eq!(t.stamps_ns, Some(vec![1_403_715_524_907_143_116, 1_403_715_524_912_142_992]));
        assert_eq!(t.lines, vec![2, 3]);
        assert_eq!(
            t.poses[0].translation,
            // `%.18e` of the nearest doubles to these decimals: they parse back to the same doubles.
            Vector3::new(0.515356, 1.996773, 0.971104)
        );
    }

    #[test]
    fn tum_reader_accepts_tabs_comments_blank_lines_and_crlf() {
        let t = read_str(
            "tabs.txt",
            "\u{feff}# comment\r\n\r\n  \t\r\n1.5\t1\t2\t3 \t0 0 0 1\r\n   # indented comment\n2.5 4 5 6 0 0 0 1  \n",
            &ReadOptions::default(),
        );
        assert_eq!(t.stamps_ns, Some(vec![1_500_000_000, 2_500_000_000]));
        assert_eq!(t.lines, vec![4, 6]);
        assert_eq!(t.poses[1].translation, Vector3::new(4.0, 5.0, 6.0));
        assert_eq!(t.input, InputStats::default());
    }

    #[test]
    fn error_display_reads_file_line_column_message() {
        let mut text = String::from("# header\n");
        for i in 2..12 {
            text.push_str(&format!("{i} {IDENTITY_TAIL}\n"));
        }
        text.push_str("12 0 nan 0 0 0 0 1\n");
        let e = RecordReader::new(Cursor::new(text), Format::Tum, "evo/x.txt").find_map(Result::err).expect("an error");
        assert_eq!(e.to_string(), r#"evo/x.txt:12:3: non-finite number "nan" (expected a finite number)"#);
    }

    #[test]
    fn tum_reader_rejects_nan_naming_line_and_column() {
        let e = read_err("nan.txt", format!("1 {IDENTITY_TAIL}\n2 0 0 NaN 0 0 0 1\n"), &tum());
        assert_eq!((e.line, e.column), (Some(2), Some(4)));
        assert!(matches!(&e.kind, ReadErrorKind::NonFinite { token } if token == "NaN"), "{e:?}");
        assert!(e.to_string().contains("nan.txt:2:4: non-finite number \"NaN\""), "{e}");
    }

    #[test]
    fn tum_reader_rejects_infinity_and_overflow_naming_line_and_column() {
        let e = read_err("inf.txt", "1 0 0 0 0 0 0 -inf\n", &tum());
        assert_eq!((e.line, e.column), (Some(1), Some(8)));
        assert!(matches!(e.kind, ReadErrorKind::NonFinite { .. }), "{e:?}");
        let e = read_err("big.txt", "1 1e999 0 0 0 0 0 1\n", &tum());
        assert_eq!((e.line, e.column), (Some(1), Some(2)));
        assert!(matches!(e.kind, ReadErrorKind::NonFinite { .. }), "{e:?}");
        let e = read_err("nanstamp.txt", format!("nan {IDENTITY_TAIL}\n"), &tum());
        assert_eq!((e.line, e.column), (Some(1), Some(1)));
        assert!(matches!(e.kind, ReadErrorKind::NonFinite { .. }), "{e:?}");
    }

    #[test]
    fn tum_reader_rejects_wrong_column_count_saying_found_and_expected() {
        let e = read_err("short.txt", format!("1 {IDENTITY_TAIL}\n\n2 0 0 0 0 0 1\n"), &tum());
        assert_eq!(e.line, Some(3));
        assert!(matches!(e.kind, ReadErrorKind::ColumnCount { found: 7, .. }), "{e:?}");
        assert!(e.to_string().contains("found 7 columns, expected 8 (TUM"), "{e}");
        let e = read_err("long.txt", format!("1 {IDENTITY_TAIL} 9\n"), &tum());
        assert!(matches!(e.kind, ReadErrorKind::ColumnCount { found: 9, .. }), "{e:?}");
    }

    #[test]
    fn tum_reader_rejects_unparsable_token_naming_line_and_column() {
        let e = read_err("bad.txt", format!("1 {IDENTITY_TAIL}\n2 0 0 0 0 0x1 0 1\n"), &tum());
        assert_eq!((e.line, e.column), (Some(2), Some(6)));
        assert!(matches!(&e.kind, ReadErrorKind::BadNumber { token, .. } if token == "0x1"), "{e:?}");
        assert!(e.to_string().contains("bad.txt:2:6: unparsable token \"0x1\" (expected a decimal number)"), "{e}");
        let e = read_err("badstamp.txt", format!("1.2.3 {IDENTITY_TAIL}\n"), &tum());
        assert_eq!((e.line, e.column), (Some(1), Some(1)));
        assert!(e.to_string().contains("expected a time in decimal seconds"), "{e}");
    }

    #[test]
    fn reader_rejects_an_empty_file_as_no_poses() {
        for opts in [ReadOptions::default(), tum()] {
            let e = read_err("empty.txt", "", &opts);
            assert!(matches!(e.kind, ReadErrorKind::NoPoses), "{e:?}");
            assert_eq!(e.line, None);
            assert!(e.to_string().contains("empty.txt: no poses"), "{e}");
        }
    }

    #[test]
    fn reader_rejects_a_comment_only_file_as_no_poses() {
        for format in [None, Some(Format::Tum), Some(Format::Kitti), Some(Format::Euroc)] {
            let opts = ReadOptions { format, ..ReadOptions::default() };
            let e = read_err("header.csv", "#timestamp, x, y, z\n\n   \n# end\n", &opts);
            assert!(matches!(e.kind, ReadErrorKind::NoPoses), "{format:?}: {e:?}");
        }
    }

    #[test]
    fn reader_rejects_a_quaternion_with_norm_below_minimum_naming_line() {
        let e = read_err("zero.txt", format!("1 {IDENTITY_TAIL}\n2 0 0 0 0 0 0 0\n"), &tum());
        assert_eq!((e.line, e.column), (Some(2), Some(5)));
        assert!(matches!(e.kind, ReadErrorKind::QuaternionNorm { norm } if norm == 0.0), "{e:?}");
        let e = read_err("tiny.txt", "1 0 0 0 0 0 0 1e-7\n", &tum());
        assert!(matches!(e.kind, ReadErrorKind::QuaternionNorm { .. }), "{e:?}");
        // Just above the minimum is usable, and counted.
        let t = read_str("small.txt", "1 0 0 0 0 0 0 2e-6\n", &tum());
        assert_close(&t.poses[0].rotation, &Matrix3::identity());
        assert_eq!(t.input.quaternion_norm_warnings, 1);
    }

    #[test]
    fn reader_counts_but_normalizes_and_uses_quaternions_off_unit_norm() {
        let t = read_str("norms.txt", "1 0 0 0 0 0 0 1.0002\n2 0 0 0 0 0 0 1.01\n3 0 0 0 0 0 0.002 0.5\n", &tum());
        assert_eq!(t.len(), 3);
        assert_eq!(t.input.quaternion_norm_warnings, 2);
        let expected = (0.002f64.powi(2) + 0.25).sqrt();
        assert!((t.input.max_quaternion_norm_error - (1.0 - expected)).abs() < 1e-12);
        assert_close(&t.poses[1].rotation, &Matrix3::identity());
        assert!((t.poses[2].rotation.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn reader_rejects_decreasing_stamps_naming_both_lines() {
        let e = read_err("order.txt", tum_lines(&["1", "2", "# gap", "1.5"]), &tum());
        assert_eq!((e.line, e.column), (Some(4), Some(1)));
        assert!(
            matches!(
                e.kind,
                ReadErrorKind::DecreasingStamp {
                    row: RowKind::Line,
                    earlier_line: 2,
                    earlier_stamp_ns: 2_000_000_000,
                    stamp_ns: 1_500_000_000
                }
            ),
            "{e:?}"
        );
        let message = e.to_string();
        assert!(message.starts_with(&format!("{}:4:1: ", e.file.display())), "{message}");
        assert!(message.contains("stamp 1.500000000 s is earlier than stamp 2.000000000 s on line 2"), "{message}");
    }

    #[test]
    fn sort_option_sorts_stably_and_keeps_lines_consistent() {
        let text = "3 3 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 20 0 0 0 0 0 1\n2 21 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n";
        let t = read_str("unsorted.txt", text, &sorted());
        let s = NANOS_PER_SEC;
        assert_eq!(t.stamps_ns, Some(vec![0, s, 2 * s, 2 * s, 3 * s]));
        assert_eq!(t.lines, vec![5, 2, 3, 4, 1]);
        let xs: Vec<f64> = t.poses.iter().map(|p| p.translation.x).collect();
        assert_eq!(xs, vec![0.0, 1.0, 20.0, 21.0, 3.0]);
        assert!(t.input.sorted);
        assert_eq!(t.input.duplicate_stamps, vec![(3, 4)]);
    }

    #[test]
    fn sort_option_leaves_a_sorted_file_unflagged() {
        let t = read_str("inorder.txt", &tum_lines(&["1", "2", "3"]), &sorted());
        assert!(!t.input.sorted);
        assert_eq!(t.lines, vec![1, 2, 3]);
    }

    #[test]
    fn equal_consecutive_stamps_are_kept_and_recorded_with_their_lines() {
        let text = "1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n# c\n2 2 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n";
        let t = read_str("dups.txt", text, &ReadOptions::default());
        assert_eq!(t.len(), 6);
        assert_eq!(t.poses[1].translation.x, 1.0);
        assert_eq!(t.poses[2].translation.x, 2.0);
        assert_eq!(t.input.duplicate_stamps, vec![(2, 4), (5, 6), (6, 7)]);
        assert!(!t.input.sorted);
    }

    #[test]
    fn duplicate_stamps_are_recorded_after_sorting() {
        let t = read_str("dupsort.txt", &tum_lines(&["2", "1", "2"]), &sorted());
        assert_eq!(t.lines, vec![2, 1, 3]);
        assert_eq!(t.input.duplicate_stamps, vec![(1, 3)]);
    }

    #[test]
    fn out_of_range_stamps_are_errors_naming_line_and_column() {
        let e = read_err("far.txt", tum_lines(&["1", "1e30"]), &tum());
        assert_eq!((e.line, e.column), (Some(2), Some(1)));
        assert!(matches!(&e.kind, ReadErrorKind::StampOutOfRange { token } if token == "1e30"), "{e:?}");
        let euroc = ReadOptions { format: Some(Format::Euroc), ..ReadOptions::default() };
        let e = read_err("far.csv", format!("99999999999999999999,{EUROC_IDENTITY_TAIL}\n"), &euroc);
        assert_eq!((e.line, e.column), (Some(1), Some(1)));
        assert!(matches!(e.kind, ReadErrorKind::StampOutOfRange { .. }), "{e:?}");
    }

    #[test]
    fn non_utf8_line_is_an_error_naming_the_line() {
        let mut bytes = format!("# caf\u{e9} comment\n1 {IDENTITY_TAIL}\n").into_bytes();
        bytes.extend_from_slice(b"2 0 0 0 0 0 0 1\xff\n");
        let e = read_err("latin1.txt", &bytes, &tum());
        assert_eq!(e.line, Some(3));
        assert!(matches!(e.kind, ReadErrorKind::NonUtf8 { byte: 16 }), "{e:?}");
        // A comment line is skipped unread, whatever its encoding, also by format detection.
        let latin1 = TempFile::new("latin1-comment.txt", b"# caf\xe9\n1 0 0 0 0 0 0 1\n");
        assert_eq!(read(&latin1.path, &ReadOptions::default()).len(), 1);
    }

    #[test]
    fn missing_file_error_names_the_path_and_the_os_error() {
        let path = std::env::temp_dir().join("posegauge-formats-no-such-dir/missing.txt");
        let e = read_trajectory(&path, &ReadOptions::default()).expect_err("missing file");
        let ReadErrorKind::Open { error } = &e.kind else { panic!("{e:?}") };
        assert_eq!(error.kind(), io::ErrorKind::NotFound);
        let message = e.to_string();
        assert!(message.starts_with(&path.display().to_string()), "{message}");
        assert!(message.contains(&error.to_string()), "{message}");
        assert!(detect_format(&path).is_err());
    }

    #[test]
    fn euroc_reader_honours_the_scalar_first_quaternion_order() {
        // 90° about z: w = z = √½. Read as x-first it would be 90° about x.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let t = read_str(
            "rot.csv",
            &format!("#timestamp, x, y, z, w, x, y, z\n1000, 1, 2, 3, {h}, 0, 0, {h}\n"),
            &ReadOptions::default(),
        );
        let expected = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert_close(&t.poses[0].rotation, &expected);
        assert_eq!(t.poses[0].translation, Vector3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn euroc_reader_takes_integer_nanoseconds_as_is_and_ignores_extra_columns() {
        let text = "#timestamp, p_RS_R_x [m], ...\n\
            1403715524907143168,0.515356,1.996773,0.971104,0.161996,0.789985,-0.205376,0.554528,-0.002276,-0.009616,-0.005214,-0.002153,0.020744,0.075806,-0.013337,0.103464,0.093086\n\
            1403715524912143104,0.515342,1.996723,0.971077,0.161904,0.790015,-0.205283,0.554546,not,a,number,,\n";
        let t = read_str("gt.csv", text, &ReadOptions::default());
        assert_eq!(t.stamps_ns, Some(vec![1_403_715_524_907_143_168, 1_403_715_524_912_143_104]));
        assert_eq!(t.poses[1].translation, Vector3::new(0.515342, 1.996723, 0.971077));
        assert!(t.input.max_quaternion_norm_error < 1e-3);
    }

    #[test]
    fn euroc_reader_rejects_a_decimal_stamp_expecting_integer_nanoseconds() {
        let euroc = ReadOptions { format: Some(Format::Euroc), ..ReadOptions::default() };
        for stamp in ["1403715524.907143168", "1.4e18", "12ab"] {
            let e = read_err("dec.csv", format!("#h\n{stamp},{EUROC_IDENTITY_TAIL}\n"), &euroc);
            assert_eq!((e.line, e.column), (Some(2), Some(1)));
            assert!(
                matches!(&e.kind, ReadErrorKind::BadNumber { token, .. } | ReadErrorKind::SecondsForNanoseconds { token } if token == stamp),
                "{e:?}"
            );
            assert!(e.to_string().contains("expected integer nanoseconds"), "{e}");
        }
    }

    #[test]
    fn euroc_reader_rejects_fewer_than_eight_columns_and_bad_fields() {
        let e = read_err("few.csv", "1,0,0,0,1,0,0\n", &ReadOptions::default());
        assert_eq!(e.line, Some(1));
        assert!(matches!(e.kind, ReadErrorKind::ColumnCount { found: 7, .. }), "{e:?}");
        assert!(e.to_string().contains("found 7 columns, expected at least 8 (EuRoC"), "{e}");
        let e = read_err("inf.csv", "1, 0, inf, 0, 1, 0, 0, 0\n", &ReadOptions::default());
        assert_eq!((e.line, e.column), (Some(1), Some(3)));
        assert!(matches!(e.kind, ReadErrorKind::NonFinite { .. }), "{e:?}");
    }

    #[test]
    fn kitti_reader_uses_matrices_as_given_without_stamps() {
        let text = "1 0 0 5 0 1 0 6 0 0 1 7\n\
                    0.9999999 0.0001 0 1 -0.0001 0.9999999 0 2 0 0 1.0000001 3\n";
        let t = read_str("kitti.txt", text, &ReadOptions::default());
        assert_eq!(t.stamps_ns, None);
        assert_eq!(t.lines, vec![1, 2]);
        assert_eq!(t.poses[0].translation, Vector3::new(5.0, 6.0, 7.0));
        let given = Matrix3::new(0.9999999, 0.0001, 0.0, -0.0001, 0.9999999, 0.0, 0.0, 0.0, 1.0000001);
        assert_eq!(t.poses[1].rotation, given);
        assert_eq!(t.poses[1].translation, Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(t.input, InputStats::default());
    }

    #[test]
    fn kitti_reader_attaches_stamps_from_a_times_file() {
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "0.000000e+00\n1.037359e-01\n\n2.073381e-01\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let t = read(&poses.path, &opts);
        assert_eq!(t.stamps_ns, Some(vec![0, 103_735_900, 207_338_100]));
        assert_eq!(t.lines, vec![1, 2, 3]);
    }

    #[test]
    fn kitti_times_count_mismatch_names_both_files_and_counts() {
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "0\n0.1\n0.2\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_trajectory(&poses.path, &opts).expect_err("count mismatch");
        assert!(matches!(e.kind, ReadErrorKind::TimesCountMismatch { poses: 2, times: 3, .. }), "{e:?}");
        let message = e.to_string();
        assert!(message.contains(&format!("2 poses in {}", poses.path.display())), "{message}");
        assert!(message.contains(&format!("3 times in {}", times.path.display())), "{message}");
    }

    #[test]
    fn kitti_times_file_errors_name_the_times_file_and_line() {
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "0.5\n0.1\n");
        let mut opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_trajectory(&poses.path, &opts).expect_err("decreasing times");
        assert_eq!((e.file.as_path(), e.line), (times.path.as_path(), Some(2)));
        assert!(matches!(e.kind, ReadErrorKind::DecreasingStamp { earlier_line: 1, .. }), "{e:?}");
        opts.sort = true;
        let t = read(&poses.path, &opts);
        assert_eq!(t.stamps_ns, Some(vec![100_000_000, 500_000_000]));
        assert_eq!(t.lines, vec![2, 1]);
        assert!(t.input.sorted);
        let bad = TempFile::new("times.txt", "0.5 1\n");
        opts.kitti_times = Some(bad.path.clone());
        let e = read_trajectory(&poses.path, &opts).expect_err("two columns");
        assert_eq!((e.file.as_path(), e.line), (bad.path.as_path(), Some(1)));
        assert!(matches!(e.kind, ReadErrorKind::ColumnCount { found: 2, .. }), "{e:?}");
    }

    #[test]
    fn kitti_reader_rejects_a_block_that_is_not_a_rotation_naming_the_line() {
        let e = read_err("skew.txt", format!("{KITTI_IDENTITY}\n1 0.2 0 0 0 1 0 0 0 0 1 0\n"), &ReadOptions::default());
        assert_eq!(e.line, Some(2));
        assert!(matches!(e.kind, ReadErrorKind::NotRotation { .. }), "{e:?}");
        assert!(e.to_string().contains("skew.txt:2: 3x3 block is not a rotation"), "{e}");
        let e = read_err("mirror.txt", "1 0 0 0 0 1 0 0 0 0 -1 0\n", &ReadOptions::default());
        assert!(matches!(e.kind, ReadErrorKind::NotRotation { determinant, .. } if determinant < 0.0), "{e:?}");
    }

    #[test]
    fn a_times_file_with_a_stamped_format_is_rejected() {
        let times = TempFile::new("times.txt", "0\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_err("tum.txt", tum_lines(&["1"]), &opts);
        assert!(matches!(e.kind, ReadErrorKind::TimesWithoutKitti { format: Format::Tum }), "{e:?}");
    }

    #[test]
    fn record_reader_streams_records_and_continues_after_a_bad_line() {
        let text = format!("# h\n1 {IDENTITY_TAIL}\n2 0 0 0 0 0 1\n3 {IDENTITY_TAIL}\n");
        let mut reader = RecordReader::new(Cursor::new(text), Format::Tum, "mem");
        assert_eq!(reader.format(), Format::Tum);
        assert_eq!(reader.name(), Path::new("mem"));
        let first = reader.next().expect("a record").expect("valid");
        assert_eq!((first.line, first.stamp_ns, first.quaternion_norm), (2, Some(NANOS_PER_SEC), Some(1.0)));
        assert_eq!(reader.lines_read(), 2);
        let second = reader.next().expect("an item").expect_err("short line");
        assert_eq!(second.line, Some(3));
        let third = reader.next().expect("a record").expect("valid");
        assert_eq!(third.line, 4);
        assert!(reader.next().is_none());
        assert!(reader.next().is_none());
    }

    #[test]
    fn record_reader_ends_after_an_io_error() {
        struct Failing;
        impl io::Read for Failing {
            fn read(&mut self, _: &mut [u8]) -> io::Result<usize> {
                Err(io::Error::other("disk on fire"))
            }
        }
        let mut reader = RecordReader::new(BufReader::new(Failing), Format::Kitti, "broken");
        let e = reader.next().expect("an item").expect_err("io error");
        assert!(matches!(e.kind, ReadErrorKind::Io { .. }), "{e:?}");
        assert_eq!(e.to_string(), "broken:1: cannot read the file: disk on fire");
        assert!(reader.next().is_none());
    }

    #[test]
    fn reader_parses_a_generated_file_exactly() {
        const N: usize = 20_000;
        let base_ns: i64 = 1_700_000_000_123_456_789;
        let step_ns: i64 = 3_333_333;
        let mut text = String::from("# timestamp tx ty tz qx qy qz qw\n");
        let pose_of = |i: usize| {
            let a = i as f64 * 1e-3;
            let t = Vector3::new(i as f64 * 1e-3, -(i as f64) * 0.5, 1e5 + i as f64 / 7.0);
            (t, [0.0, 0.0, (a / 2.0).sin(), (a / 2.0).cos()], a)
        };
        for i in 0..N {
            let ns = base_ns + i as i64 * step_ns;
            let (t, q, _) = pose_of(i);
            let sep = if i % 2 == 0 { " " } else { "\t" };
            let stamp = if i % 3 == 0 {
                format!("{}.{:09}", ns / NANOS_PER_SEC, ns % NANOS_PER_SEC)
            } else {
                format!("{}.{:09}e0", ns / NANOS_PER_SEC, ns % NANOS_PER_SEC)
            };
            text.push_str(&format!(
                "{stamp}{sep}{:e}{sep}{}{sep}{:.17e}{sep}{:.18e}{sep}{:.18e}{sep}{:.18e}{sep}{:.18e}\n",
                t.x, t.y, t.z, q[0], q[1], q[2], q[3]
            ));
        }
        let file = TempFile::new("generated.txt", &text);
        let t = read(&file.path, &ReadOptions::default());
        assert_eq!(t.len(), N);
        let stamps = t.stamps_ns.as_ref().expect("stamps");
        for (i, ((&stamp, &line), pose)) in stamps.iter().zip(&t.lines).zip(&t.poses).enumerate() {
            assert_eq!(stamp, base_ns + i as i64 * step_ns, "stamp {i}");
            assert_eq!(line, i as u64 + 2);
            let (tr, _, a) = pose_of(i);
            // Shortest round-trip and 18 significant digits both parse back exactly.
            assert_eq!(pose.translation, tr);
            let (s, c) = a.sin_cos();
            assert_close(&pose.rotation, &Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0));
        }
        assert!(t.input.max_quaternion_norm_error < 1e-15);
        assert_eq!(t.input.quaternion_norm_warnings, 0);
        assert!(t.input.duplicate_stamps.is_empty());
        // The streaming reader sees the same records.
        let streamed = RecordReader::new(open(&file.path).expect("open"), Format::Tum, &file.path)
            .collect::<Result<Vec<_>, _>>()
            .expect("valid");
        assert_eq!(streamed.len(), N);
        assert!(streamed.iter().zip(&t.poses).all(|(r, p)| r.pose == *p));
    }

    fn hint_codes(t: &Trajectory) -> Vec<&'static str> {
        t.input.hints.iter().map(|h| h.code).collect()
    }

    #[test]
    fn nanosecond_stamps_in_a_tum_file_are_an_error_that_names_the_unit_and_the_fix() {
        let text = format!("1403715524907143168 {IDENTITY_TAIL}\n1403715524957143168 {IDENTITY_TAIL}\n");
        let e = read_err("ns.txt", &text, &ReadOptions::default());
        assert_eq!((e.line, e.column), (Some(1), Some(1)));
        let message = e.to_string();
        assert!(message.contains("ns.txt:1:1: stamp \"1403715524907143168\" out of range for seconds"), "{message}");
        assert!(
            message.contains("it looks like nanoseconds since the Unix epoch (1403715524.907 s, 2014-06-25)"),
            "{message}"
        );
        assert!(message.contains("TUM stamps are seconds: divide them by 1e9"), "{message}");
        // Whitespace-separated: no EuRoC advice; comma-separated (forced TUM): the EuRoC advice.
        assert!(!message.contains("--format euroc"), "{message}");
        let e = read_err("ns.csv", format!("1403715524907143168,{EUROC_IDENTITY_TAIL}\n"), &tum());
        assert!(e.to_string().contains("or pass --format euroc if it is a EuRoC csv file"), "{e}");
        // Microseconds and milliseconds since the epoch, and a KITTI times file.
        let e = read_err("us.txt", format!("1403715524907143 {IDENTITY_TAIL}\n"), &tum());
        assert!(e.to_string().contains("it looks like microseconds since the Unix epoch"), "{e}");
        assert!(e.to_string().contains("divide them by 1e6"), "{e}");
        let e = read_err("ms.txt", format!("1403715524907.5 {IDENTITY_TAIL}\n"), &tum());
        assert!(e.to_string().contains("it looks like milliseconds since the Unix epoch"), "{e}");
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "1403715524907143168\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_trajectory(&poses.path, &opts).expect_err("ns times");
        assert_eq!(e.file, times.path);
        assert!(e.to_string().contains("times-file stamps are seconds: divide them by 1e9"), "{e}");
        // A stamp far out of any unit's range keeps the plain message.
        let e = read_err("far.txt", tum_lines(&["1e30"]), &tum());
        assert!(!e.to_string().contains("looks like"), "{e}");
    }

    #[test]
    fn stamps_in_range_but_spaced_like_milliseconds_get_a_hint_and_unchanged_numbers() {
        let stamps: Vec<String> = (0..50).map(|i| (i * 33).to_string()).collect();
        let refs: Vec<&str> = stamps.iter().map(String::as_str).collect();
        let t = read_str("ms.txt", &tum_lines(&refs), &ReadOptions::default());
        assert_eq!(t.stamps_ns.as_ref().map(|s| s[1]), Some(33 * NANOS_PER_SEC));
        assert_eq!(hint_codes(&t), vec!["stamps_look_like_milliseconds"]);
        let message = &t.input.hints[0].message;
        assert!(message.contains("median interval between poses is 33 s (0.0303 Hz) read as seconds"), "{message}");
        assert!(message.contains("33 ms (30.3 Hz) if they are milliseconds"), "{message}");
        assert!(message.contains("TUM stamps are seconds: divide them by 1e3"), "{message}");
        // Relative nanoseconds in range: a nanoseconds hint.
        let stamps: Vec<String> = (0..50).map(|i| (i * 33_333_333).to_string()).collect();
        let refs: Vec<&str> = stamps.iter().map(String::as_str).collect();
        let t = read_str("relns.txt", &tum_lines(&refs), &ReadOptions::default());
        assert_eq!(hint_codes(&t), vec!["stamps_look_like_nanoseconds"]);
        // EuRoC stamps in microseconds since the epoch (200 Hz): they look like microseconds.
        let text: String =
            (0..50).map(|i| format!("{},{EUROC_IDENTITY_TAIL}\n", 1_403_715_524_907_143_i64 + i * 5000)).collect();
        let t = read_str("us.csv", &text, &ReadOptions::default());
        assert_eq!(hint_codes(&t), vec!["stamps_look_like_microseconds"]);
        let message = &t.input.hints[0].message;
        assert!(message.contains("EuRoC stamps are integer nanoseconds: multiply them by 1e3"), "{message}");
        // A plausible file has no hint.
        let t = read_str("ok.txt", &tum_lines(&["1.0", "1.1", "1.2", "1.3"]), &ReadOptions::default());
        assert!(t.input.hints.is_empty(), "{:?}", t.input.hints);
    }

    #[test]
    fn a_comma_separated_tum_file_is_read_as_tum_with_a_format_detected_hint() {
        let text = "# t,x,y,z,qx,qy,qz,qw\n1.5,1,2,3,0,0,0,1\n1.6, 4, 5, 6, 0, 0, 0, 1\n";
        let file = TempFile::new("commas.txt", text);
        assert_eq!(detect_format(&file.path).expect("detect"), Format::Tum);
        let t = read(&file.path, &ReadOptions::default());
        assert_eq!(t.stamps_ns, Some(vec![1_500_000_000, 1_600_000_000]));
        assert_eq!(t.poses[1].translation, Vector3::new(4.0, 5.0, 6.0));
        assert_eq!(hint_codes(&t), vec!["format_detected"]);
        let message = &t.input.hints[0].message;
        assert!(message.contains("read as TUM with commas as the delimiter"), "{message}");
        assert!(message.contains("line 2 has 8 comma-separated columns and a decimal stamp \"1.5\""), "{message}");
        // Forced TUM reads commas too, without a hint; an integer-stamp 8-column csv stays EuRoC.
        assert!(read(&file.path, &tum()).input.hints.is_empty());
        let euroc = TempFile::new("pose.csv", format!("1403715524907143168,{EUROC_IDENTITY_TAIL}\n"));
        assert_eq!(detect_format(&euroc.path).expect("detect"), Format::Euroc);
        // A decimal first stamp in a file of integer ones is a EuRoC file with a bad stamp.
        let text = format!("1.5,{EUROC_IDENTITY_TAIL}\n1403715524907143168,{EUROC_IDENTITY_TAIL}\n");
        let e = read_err("bad.csv", text, &ReadOptions::default());
        assert_eq!((e.line, e.column), (Some(1), Some(1)));
        assert!(
            matches!(e.kind, ReadErrorKind::BadNumber { .. } | ReadErrorKind::SecondsForNanoseconds { .. }),
            "{e:?}"
        );
        // EuRoC with decimal seconds (17 columns) says what the stamp looks like.
        let e = read_err(
            "sec.csv",
            format!("1403715524.907,{EUROC_IDENTITY_TAIL},0,0,0,0,0,0,0,0,0\n"),
            &ReadOptions::default(),
        );
        assert!(e.to_string().contains("(expected integer nanoseconds): it looks like decimal seconds; EuRoC stamps are integer nanoseconds, so multiply them by 1e9"), "{e}");
    }

    #[test]
    fn an_uncommented_header_is_an_error_that_says_to_add_a_hash() {
        for (name, text, opts) in [
            ("hdr.txt", format!("timestamp tx ty tz qx qy qz qw\n1 {IDENTITY_TAIL}\n"), ReadOptions::default()),
            ("hdr5.txt", format!("# c\ntime x y z q\n1 {IDENTITY_TAIL}\n"), ReadOptions::default()),
            ("hdr.csv", format!("timestamp,px,py,pz,qw,qx,qy,qz\n1,{EUROC_IDENTITY_TAIL}\n"), ReadOptions::default()),
            ("forced.txt", format!("timestamp tx ty tz qx qy qz qw\n1 {IDENTITY_TAIL}\n"), tum()),
        ] {
            let e = read_err(name, &text, &opts);
            let line = if name == "hdr5.txt" { 2 } else { 1 };
            assert_eq!(e.line, Some(line), "{name}");
            let message = e.to_string();
            assert!(message.starts_with(&format!("{}:{line}: ", e.file.display())), "{message}");
            assert!(message.contains("looks like a header without a leading \"#\""), "{message}");
            assert!(message.contains("add \"#\" at its start to make it a comment"), "{message}");
        }
        // A bad number on a data line is not a header.
        let e = read_err("bad.txt", format!("1 {IDENTITY_TAIL}\nx 0 0 0 0 0 0 1\n"), &tum());
        assert!(!e.to_string().contains("header"), "{e}");
    }

    /// Reads `t` back after writing it as `format`: same stamps, translations and rotations.
    fn assert_round_trip(t: &Trajectory, format: Format, dir: &Path, rotation_tol: f64) {
        let out = dir.join(format!("out.{}", format.name()));
        let written = write_trajectory(&out, t, format).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(written.poses, t.len());
        let opts = ReadOptions { kitti_times: written.times_file.clone(), ..ReadOptions::default() };
        assert_eq!(detect_format(&out).expect("detect"), format);
        let back = read(&out, &opts);
        assert!(back.input.hints.is_empty(), "{:?}", back.input.hints);
        assert_eq!(back.stamps_ns, t.stamps_ns, "{format}");
        assert_eq!(back.len(), t.len());
        for (a, b) in t.poses.iter().zip(&back.poses) {
            assert_eq!(a.translation, b.translation, "{format}");
            assert!((a.rotation - b.rotation).norm() <= rotation_tol, "{format}: {}", (a.rotation - b.rotation).norm());
        }
    }

    #[test]
    fn writers_round_trip_every_format_exactly() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let text = format!(
            "-0.5 1e-7 -2.5e16 3 0 0 {h} {h}\n1403715524.907143168 0.1 0.2 0.30000000000000004 0.1 0.2 0.3 0.9\n1403715524.907143168 1 2 3 0 0 0 1\n"
        );
        let file = TempFile::new("src.txt", &text);
        let t = read(&file.path, &ReadOptions::default());
        for format in Format::ALL {
            assert_round_trip(&t, format, &file.dir, 1e-14);
        }
        // KITTI stamps go to the times file beside; without stamps, TUM and EuRoC are refused.
        let written = write_trajectory(&file.dir.join("k.kitti"), &t, Format::Kitti).expect("write");
        assert_eq!(written.times_file.as_deref(), Some(file.dir.join("k_times.txt").as_path()));
        let times = std::fs::read_to_string(file.dir.join("k_times.txt")).expect("times");
        assert_eq!(times.lines().collect::<Vec<_>>(), ["-0.500000000", "1403715524.907143168", "1403715524.907143168"]);
        let stampless = Trajectory { stamps_ns: None, ..t.clone() };
        let e = write_trajectory(&file.dir.join("x.txt"), &stampless, Format::Tum).expect_err("no stamps");
        assert!(matches!(e.kind, WriteErrorKind::NoStamps { format: Format::Tum }), "{e:?}");
        assert!(!file.dir.join("x.txt").exists());
        let written = write_trajectory(&file.dir.join("n.kitti"), &stampless, Format::Kitti).expect("write");
        assert_eq!(written.times_file, None);
        // The EuRoC header, and the TUM layout.
        let mut euroc = Vec::new();
        write_trajectory_to(&mut euroc, &t, Format::Euroc).expect("write");
        let euroc = String::from_utf8(euroc).expect("utf-8");
        assert!(euroc.starts_with("#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n-500000000,1e-7,-2.5e16,3.0,"), "{euroc}");
        let mut tum = Vec::new();
        write_trajectory_to(&mut tum, &t, Format::Tum).expect("write");
        let tum = String::from_utf8(tum).expect("utf-8");
        assert!(tum.lines().nth(3).expect("line 4").starts_with("1403715524.907143168 1.0 2.0 3.0 "), "{tum}");
    }

    #[test]
    fn writers_round_trip_the_real_data_files() {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"));
        if !root.is_dir() {
            println!("skipping: shared data folder {} not found", root.display());
            return;
        }
        let dir = TempFile::new("marker", "");
        let kitti_times =
            ReadOptions { kitti_times: Some(root.join("evo/KITTI_00_gt_times.txt")), ..ReadOptions::default() };
        for (name, opts) in [
            ("evo/V102.txt", ReadOptions::default()),
            ("evo/V102_groundtruth.csv", ReadOptions::default()),
            ("evo/fr2_desk_groundtruth.txt", ReadOptions::default()),
            ("evo/georeferenced.tum", ReadOptions::default()),
            ("evo/KITTI_00_gt.txt", kitti_times),
        ] {
            let t = read(&root.join(name), &opts);
            for format in Format::ALL {
                // KITTI rotations are orthonormal to ~1e-7 only: as a quaternion they become the
                // nearest rotation; stored as a matrix they stay as given.
                let tol = if name.contains("KITTI") && format != Format::Kitti { 1e-6 } else { 1e-14 };
                assert_round_trip(&t, format, &dir.dir, tol);
            }
        }
    }

    #[test]
    fn real_data_files_parse_with_the_documented_pose_counts() {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"));
        if !root.is_dir() {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true but the shared data folder {} is missing",
                root.display()
            );
            println!("skipping: shared data folder {} not found", root.display());
            return;
        }
        let rp = "rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp";
        let mh04 = format!("{rp}/laptop_vislam_rp_MH_04/stamped_groundtruth.txt");
        let v102 = format!("{rp}/laptop_vislam_rp_V1_02/stamped_groundtruth.txt");
        let files: [(&str, Format, usize); 16] = [
            ("evo/KITTI_00_ORB.txt", Format::Kitti, 4541),
            ("evo/KITTI_00_SPTAM.txt", Format::Kitti, 4541),
            ("evo/KITTI_00_gt.txt", Format::Kitti, 4541),
            ("evo/V102.txt", Format::Tum, 807),
            ("evo/V102_groundtruth.csv", Format::Euroc, 16702),
            ("evo/fr2_desk_ORB.txt", Format::Tum, 2893),
            ("evo/fr2_desk_ORB_kf_mono.txt", Format::Tum, 157),
            ("evo/fr2_desk_groundtruth.txt", Format::Tum, 20957),
            ("evo/freiburg1_xyz-ORB_kf_mono.txt", Format::Tum, 32),
            ("evo/freiburg1_xyz-groundtruth.txt", Format::Tum, 3000),
            ("evo/freiburg1_xyz-rgbdslam.txt", Format::Tum, 788),
            ("evo/freiburg1_xyz-rgbdslam_drift.txt", Format::Tum, 788),
            ("evo/freiburg1_xyz-rgbdslam_drift_short.txt", Format::Tum, 40),
            ("evo/georeferenced.tum", Format::Tum, 1000),
            (&mh04, Format::Tum, 19753),
            (&v102, Format::Tum, 16702),
        ];
        for (name, format, count) in files {
            let path = root.join(name);
            assert_eq!(detect_format(&path).unwrap_or_else(|e| panic!("{e}")), format, "{name}");
            let t = read(&path, &ReadOptions::default());
            assert_eq!(t.len(), count, "{name}");
            assert_eq!(t.stamps_ns.is_some(), format.has_stamps(), "{name}");
            assert_eq!(t.input.quaternion_norm_warnings, 0, "{name}");
            assert!(t.input.hints.is_empty(), "{name}: {:?}", t.input.hints);
            assert!(t.input.max_quaternion_norm_error < 3e-4, "{name}");
            assert!(t.path_length_m() > 0.0, "{name}");
        }
        // The KITTI times file is a one-column file: no pose format.
        let times = detect_format(&root.join("evo/KITTI_00_gt_times.txt")).expect_err("times");
        assert!(matches!(times.kind, ReadErrorKind::UnknownLayout { found: 1 }), "{times:?}");

        let kitti = ReadOptions { kitti_times: Some(root.join("evo/KITTI_00_gt_times.txt")), ..ReadOptions::default() };
        let t = read(&root.join("evo/KITTI_00_gt.txt"), &kitti);
        let stamps = t.stamps_ns.as_ref().expect("stamps from the times file");
        assert_eq!(stamps.len(), 4541);
        assert_eq!(&stamps[..2], &[0, 103_735_900]);

        let t = read(&root.join("evo/V102.txt"), &ReadOptions::default());
        assert_eq!(t.input.duplicate_stamps, vec![(432, 433), (683, 684), (735, 736), (787, 788)]);
        let t = read(&root.join("evo/fr2_desk_groundtruth.txt"), &ReadOptions::default());
        assert_eq!(t.input.duplicate_stamps, vec![(10862, 10863)]);
        let t = read(&root.join("evo/V102_groundtruth.csv"), &ReadOptions::default());
        assert_eq!(t.stamps_ns.as_ref().map(|s| s[0]), Some(1_403_715_524_907_143_168));
        let tum_gt = read(&root.join(&v102), &ReadOptions::default());
        assert!((t.poses[0].rotation - tum_gt.poses[0].rotation).norm() < 1e-6);

        // Every rpg estimate parses.
        let mut estimates = 0;
        for seq in [
            "vislam_rp/laptop_vislam_rp_MH_04",
            "vislam_rp/laptop_vislam_rp_V1_02",
            "vislam_ba/laptop_vislam_ba_MH_04",
            "vislam_ba/laptop_vislam_ba_V1_02",
        ] {
            let dir = root.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop").join(seq);
            for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
                let path = entry.expect("dir entry").path();
                let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
                if name.starts_with("stamped_") && name.contains("estimate") {
                    let t = read(&path, &ReadOptions::default());
                    assert!((179..=1452).contains(&t.len()), "{}: {}", path.display(), t.len());
                    assert!(t.input.hints.is_empty(), "{}: {:?}", path.display(), t.input.hints);
                    estimates += 1;
                }
            }
        }
        assert_eq!(estimates, 40);
    }
}
