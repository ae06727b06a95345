//! One data line of each format parsed into a pose row, and [`RecordReader`], which streams them.

use std::io::BufRead;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};

use super::hints::{StampSource, header_excerpt, is_decimal_number, looks_like_header, out_of_range_advice};
use super::lines::{DataLines, split_commas_into, split_whitespace_into};
use crate::input::builder::unit_quaternion_pose;
use crate::input::{Format, ReadError, ReadErrorKind};
use crate::pose::Pose;
use crate::time::{SecondsParseError, parse_seconds_ns};
use crate::trajectory::ROTATION_TOLERANCE;

/// What a TUM line holds.
pub(super) const TUM_EXPECTED: &str = "8 (TUM: timestamp tx ty tz qx qy qz qw)";
/// What a KITTI line holds.
pub(super) const KITTI_EXPECTED: &str = "12 (KITTI: r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz)";
/// What a EuRoC line holds at least.
pub(super) const EUROC_EXPECTED: &str = "at least 8 (EuRoC: timestamp[ns], px, py, pz, qw, qx, qy, qz, ...)";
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

/// A failure on one line, before the file name and line number are attached.
pub(super) struct LineError {
    pub(super) column: Option<usize>,
    pub(super) kind: ReadErrorKind,
}

impl LineError {
    pub(super) fn at(column: usize, kind: ReadErrorKind) -> Self {
        Self { column: Some(column), kind }
    }

    pub(super) fn columns(found: usize, expected: &'static str) -> Self {
        Self { column: None, kind: ReadErrorKind::ColumnCount { found, expected } }
    }
}

/// A finite `f64` in 1-based `column`.
pub(super) fn parse_number(token: &str, column: usize) -> Result<f64, LineError> {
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
pub(super) fn parse_stamp_seconds(token: &str, column: usize, source: StampSource) -> Result<i64, LineError> {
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
pub(super) fn parse_stamp_integer_ns(token: &str, column: usize) -> Result<i64, LineError> {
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
pub(super) fn quaternion_pose(
    translation: Vector3<f64>,
    q_xyzw: [f64; 4],
    column: usize,
) -> Result<(Pose, f64), LineError> {
    unit_quaternion_pose(translation, q_xyzw).map_err(|kind| LineError::at(column, kind))
}

/// `(stamp, pose, quaternion norm)` of one data line.
pub(super) type Parsed = (Option<i64>, Pose, Option<f64>);

/// A TUM line, separated by whitespace or (a TUM file with commas) by commas.
pub(super) fn parse_tum(line: &str) -> Result<Parsed, LineError> {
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

pub(super) fn parse_kitti(line: &str) -> Result<Parsed, LineError> {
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

pub(super) fn parse_euroc(line: &str) -> Result<Parsed, LineError> {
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

pub(super) fn parse_line(format: Format, line: &str) -> Result<Parsed, LineError> {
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
/// are left to the caller ([`read_trajectory`](super::read_trajectory) applies them).
pub struct RecordReader<R> {
    pub(super) lines: DataLines<R>,
    pub(super) format: Format,
    pub(super) name: PathBuf,
    /// No data line was read yet (a failing first line may be an uncommented header).
    pub(super) first: bool,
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
pub(super) fn header_error(first: bool, text: &str) -> Option<LineError> {
    (first && looks_like_header(text))
        .then(|| LineError { column: None, kind: ReadErrorKind::UncommentedHeader { text: header_excerpt(text) } })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{ReadOptions, read_trajectory};
    use super::*;
    use crate::time::NANOS_PER_SEC;
    use crate::trajectory::InputStats;
    use std::io::{self, BufReader, Cursor};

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
    fn stamps_beyond_the_wire_bound_are_errors_naming_file_and_line_in_every_format() {
        // 2^62 ns = 4611686018.427387904 s is accepted; a nanosecond more is not.
        let t = read_str("edge.txt", &tum_lines(&["-4611686018.427387904", "4611686018.427387904"]), &tum());
        assert_eq!(t.stamps_ns, Some(vec![-(1 << 62), 1 << 62]));
        let e = read_err("beyond.txt", tum_lines(&["1", "4611686018.427387905"]), &tum());
        assert_eq!((e.line, e.column), (Some(2), Some(1)));
        assert!(matches!(e.kind, ReadErrorKind::StampBeyondBound { stamp_ns } if stamp_ns == (1 << 62) + 1), "{e:?}");
        assert!(e.to_string().contains("beyond.txt:2:1: stamp 4611686018.427387905 s is beyond"), "{e}");
        let euroc = ReadOptions { format: Some(Format::Euroc), ..ReadOptions::default() };
        let e = read_err("beyond.csv", format!("# h\n-9223372036854775808,{EUROC_IDENTITY_TAIL}\n"), &euroc);
        assert_eq!((e.line, e.column), (Some(2), Some(1)));
        assert!(matches!(e.kind, ReadErrorKind::StampBeyondBound { stamp_ns: i64::MIN }), "{e:?}");
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "0\n9000000000\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_trajectory(&poses.path, &opts).expect_err("beyond the bound");
        assert_eq!((e.file.as_path(), e.line), (times.path.as_path(), Some(2)));
        assert!(matches!(e.kind, ReadErrorKind::StampBeyondBound { .. }), "{e:?}");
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
    fn kitti_reader_rejects_a_block_that_is_not_a_rotation_naming_the_line() {
        let e = read_err("skew.txt", format!("{KITTI_IDENTITY}\n1 0.2 0 0 0 1 0 0 0 0 1 0\n"), &ReadOptions::default());
        assert_eq!(e.line, Some(2));
        assert!(matches!(e.kind, ReadErrorKind::NotRotation { .. }), "{e:?}");
        assert!(e.to_string().contains("skew.txt:2: 3x3 block is not a rotation"), "{e}");
        let e = read_err("mirror.txt", "1 0 0 0 0 1 0 0 0 0 -1 0\n", &ReadOptions::default());
        assert!(matches!(e.kind, ReadErrorKind::NotRotation { determinant, .. } if determinant < 0.0), "{e:?}");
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
}
