//! One data line of each format parsed into a pose row, and [`RecordReader`], which streams them.

use std::io::BufRead;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};

use super::hints::{StampSource, header_excerpt, is_decimal_number, looks_like_header, out_of_range_advice};
use super::lines::{DataLines, split_commas_into, split_whitespace_into, utf8_line};
use crate::input::builder::unit_quaternion_pose;
use crate::input::{Format, ReadError, ReadErrorKind};
use crate::pose::Pose;
use crate::time::{SecondsParseError, parse_seconds_ns, scan_plain_seconds_ns, scan_sign};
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

/// `10^k` for `k ≤ 22`: every one is an `f64` exactly (`5^22 < 2^53`).
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
    1e21, 1e22,
];

/// The common case of a number token, `[+-]digits[.digits]` whose digits (leading zeros
/// included, at most 19) form an integer `m ≤ 2^53`, read from `b[i]` on by Clinger's fast path:
/// `m` and `10^k` (`k ≤ 19` decimals) are both exact doubles, so the one IEEE division `m / 10^k`
/// is the correctly rounded value of the decimal, the same double `str::parse::<f64>` gives
/// (which takes this very path for these tokens). Returns the value and the index just past the
/// token (the first byte that cannot continue `[+-]digits[.digits]`); `None` for anything else
/// (exponents, more digits, `inf`, `.5`, `1.`), which `str::parse` then decides. The caller
/// checks that the byte at that index ends the token (a separator, the end of the line).
#[inline]
pub(super) fn scan_plain_f64(b: &[u8], mut i: usize) -> Option<(f64, usize)> {
    let negative = scan_sign(b, &mut i);
    let start = i;
    // More than 19 digits is refused below; wrapping keeps the loops cheap until then.
    let mut m: u64 = 0;
    i = accumulate_digits(b, i, &mut m);
    let int_len = i - start;
    let mut decimals = 0;
    if b.get(i) == Some(&b'.') {
        i += 1;
        let fraction = i;
        i = accumulate_digits(b, i, &mut m);
        decimals = i - fraction;
        if decimals == 0 {
            return None;
        }
    }
    if int_len == 0 || int_len + decimals > 19 || m > 1 << 53 {
        return None;
    }
    let v = m as f64 / POW10[decimals];
    Some((if negative { -v } else { v }, i))
}

/// Appends the decimal digits of `b` from `i` on to `m` (`m·10 + d` for each, wrapping) and
/// returns the index of the first byte that is not a digit: eight digits at a time while eight
/// bytes are all digits (SWAR: the same sum, `m·10⁸ + d₁…d₈`), then one at a time.
#[inline]
fn accumulate_digits(b: &[u8], mut i: usize, m: &mut u64) -> usize {
    while let Some(chunk) = b.get(i..i + 8) {
        let v = u64::from_le_bytes(chunk.try_into().unwrap_or([0; 8]));
        // Every byte is 0x30..=0x39: its high nibble is 3, and adding 6 keeps it 3.
        let digits =
            (v & 0xF0F0_F0F0_F0F0_F0F0) | ((v.wrapping_add(0x0606_0606_0606_0606) & 0xF0F0_F0F0_F0F0_F0F0) >> 4);
        if digits != 0x3333_3333_3333_3333 {
            break;
        }
        // Pairs, then quadruples, then the eight digits (first byte most significant).
        let v = v - 0x3030_3030_3030_3030;
        let v = v.wrapping_mul(10).wrapping_add(v >> 8);
        let v = ((v & 0x0000_00FF_0000_00FF)
            .wrapping_mul(100 + (1_000_000 << 32))
            .wrapping_add(((v >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(1 + (10_000 << 32))))
            >> 32;
        *m = m.wrapping_mul(100_000_000).wrapping_add(v);
        i += 8;
    }
    while let Some(&c) = b.get(i).filter(|c| c.is_ascii_digit()) {
        *m = m.wrapping_mul(10).wrapping_add(u64::from(c - b'0'));
        i += 1;
    }
    i
}

/// Whether `b[i]` ends a whitespace-separated token (a separator, or the end of the line), as
/// [`split_whitespace_into`] splits.
#[inline]
fn ends_token(b: &[u8], i: usize) -> bool {
    b.get(i).is_none_or(u8::is_ascii_whitespace)
}

/// Index of the first byte from `i` on that is not ASCII whitespace.
#[inline]
fn skip_space(b: &[u8], mut i: usize) -> usize {
    while b.get(i).is_some_and(u8::is_ascii_whitespace) {
        i += 1;
    }
    i
}

/// The `N` whitespace-separated plain numbers of a line from byte `i` on, or `None`
/// when the line is anything else (another field count, a token [`scan_plain_f64`] leaves to
/// `str::parse`): the fast path of the TUM and KITTI readers, equal field for field to
/// [`split_whitespace_into`] then [`parse_number`] wherever it answers.
#[inline]
fn scan_whitespace_fields<const N: usize>(b: &[u8], mut i: usize) -> Option<[f64; N]> {
    let mut v = [0.0; N];
    for slot in &mut v {
        // A field starts after at least one separator (or at the line's first token).
        i = skip_space(b, i);
        let (x, end) = scan_plain_f64(b, i)?;
        if !ends_token(b, end) {
            return None;
        }
        *slot = x;
        i = end;
    }
    (skip_space(b, i) == b.len()).then_some(v)
}

/// The fast path of [`parse_tum`] for a whitespace-separated line of plain numbers: the stamp
/// and the seven values, or `None` to leave the line to [`parse_tum`] (commas, exponents, more
/// digits, a wrong field count, anything unusual).
#[inline]
fn scan_tum(b: &[u8]) -> Option<(i64, [f64; 7])> {
    let i = skip_space(b, 0);
    let (stamp, end) = scan_plain_seconds_ns(b, i)?;
    if !ends_token(b, end) || end == b.len() {
        return None;
    }
    Some((stamp, scan_whitespace_fields::<7>(b, end)?))
}

/// The fast path of [`parse_euroc`]: `[+-]digits` integer nanoseconds and seven plain numbers,
/// comma-separated with ASCII whitespace around the fields (as [`split_commas_into`] trims it),
/// then the end of the line or a comma (the columns after the eighth are not parsed, only checked
/// to be ASCII); `None` to leave the line to [`parse_euroc`].
#[inline]
fn scan_euroc(b: &[u8]) -> Option<(i64, [f64; 7])> {
    let mut i = skip_space(b, 0);
    let negative = scan_sign(b, &mut i);
    let start = i;
    let mut ns: i64 = 0;
    while let Some(&c) = b.get(i).filter(|c| c.is_ascii_digit()) {
        // At most 18 digits (below 10^18, no overflow); longer stamps take the general path.
        if i - start == 18 {
            return None;
        }
        ns = ns * 10 + i64::from(c - b'0');
        i += 1;
    }
    if i == start {
        return None;
    }
    let stamp = if negative { -ns } else { ns };
    let mut v = [0.0; 7];
    for slot in &mut v {
        i = skip_space(b, i);
        if b.get(i) != Some(&b',') {
            return None;
        }
        i = skip_space(b, i + 1);
        let (x, end) = scan_plain_f64(b, i)?;
        *slot = x;
        i = end;
    }
    i = skip_space(b, i);
    // The columns after the eighth are not parsed, but the line must still be text (UTF-8, as
    // the general path checks first): ASCII is, anything else is left to the general path.
    (i == b.len() || (b[i] == b',' && b[i..].is_ascii())).then_some((stamp, v))
}

/// The fast path of [`parse_line`] on the raw bytes of a data line: `None` when the line is not
/// one of plain numbers or when it fails a check, and then [`parse_line`] decides it (and words
/// its error) exactly as before. Every byte it accepts is ASCII, so the line is valid UTF-8.
#[inline]
pub(super) fn parse_line_fast(format: Format, b: &[u8]) -> Option<Parsed> {
    match format {
        Format::Tum => scan_tum(b).and_then(|(stamp, v)| finish_tum(stamp, v).ok()),
        Format::Kitti => scan_whitespace_fields::<12>(b, 0).and_then(|v| finish_kitti(v).ok()),
        Format::Euroc => scan_euroc(b).and_then(|(stamp, v)| finish_euroc(stamp, v).ok()),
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
    finish_tum(stamp, v)
}

/// The TUM row of a stamp and `tx ty tz qx qy qz qw`.
#[inline]
fn finish_tum(stamp: i64, v: [f64; 7]) -> Result<Parsed, LineError> {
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
    finish_kitti(v)
}

/// The KITTI row of its twelve numbers: the 3×3 block must be a rotation.
#[inline]
fn finish_kitti(v: [f64; 12]) -> Result<Parsed, LineError> {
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
    finish_euroc(stamp, v)
}

/// The EuRoC row of a stamp and `px py pz qw qx qy qz`.
#[inline]
fn finish_euroc(stamp: i64, v: [f64; 7]) -> Result<Parsed, LineError> {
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
        let parsed = match self.lines.next_data_bytes()? {
            Ok((bytes, start)) => match parse_line_fast(self.format, bytes) {
                Some(parsed) => Ok(parsed),
                None => match utf8_line(bytes, start) {
                    Ok(text) => parse_line(self.format, text).map_err(|e| header_error(first, text).unwrap_or(e)),
                    Err(kind) => Err(LineError { column: None, kind }),
                },
            },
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

    /// Every number of a parsed row, as bits (so that `-0.0` and `0.0` differ).
    fn row_bits(parsed: &Parsed) -> (Option<i64>, Vec<u64>, Option<u64>) {
        let (stamp, pose, norm) = parsed;
        let values = pose.rotation.iter().chain(pose.translation.iter()).map(|v| v.to_bits()).collect();
        (*stamp, values, norm.map(f64::to_bits))
    }

    #[test]
    fn the_fused_line_parser_agrees_with_the_general_one_wherever_it_answers() {
        let mut rng = crate::rng::SplitMix64::new(16);
        let number = |rng: &mut crate::rng::SplitMix64| -> String {
            let r = rng.next_u64();
            let x = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * POW10[(r >> 4) as usize % 8];
            let x = if r & 1 == 0 { x } else { -x };
            match (r >> 8) % 12 {
                0..=5 => format!("{x:.9}"),
                6 => format!("{x:.18e}"),
                7 => format!("{x}"),
                8 => format!("{:.0}", x),
                9 => format!("+{:.6}", x.abs()),
                10 => format!("{x:.19}"),
                _ => ["0", "-0", "1.", ".5", "1e3", "nan", "-inf", "0x1", "1,5", "12345678901234567890.5"]
                    [(r >> 16) as usize % 10]
                    .to_string(),
            }
        };
        let seps = [" ", "\t", "  ", " \t "];
        let mut lines: Vec<(Format, String)> = Vec::new();
        for k in 0..6000 {
            let r = rng.next_u64();
            let sep = seps[(r % 4) as usize];
            let stamp = match (r >> 4) % 5 {
                0 => format!("{}.{:06}", 1_600_000_000 + k, k % 1_000_000),
                1 => format!("{}.{:09}e0", 1_600_000_000 + k, k),
                2 => format!("{}", k),
                3 => format!("-{}.{:09}", k, k),
                _ => number(&mut rng),
            };
            let fields = if (r >> 8) % 13 == 0 { 7 + (r >> 12) as usize % 3 } else { 8 };
            let mut tum = stamp.clone();
            for _ in 1..fields {
                tum.push_str(sep);
                tum.push_str(&number(&mut rng));
            }
            if (r >> 16) % 5 == 0 {
                tum.push_str(sep);
            }
            lines.push((Format::Tum, tum));
            let mut kitti = number(&mut rng);
            for _ in 1..(if fields == 8 { 12 } else { 11 + fields % 3 }) {
                kitti.push_str(sep);
                kitti.push_str(&number(&mut rng));
            }
            lines.push((Format::Kitti, kitti));
            let ns = match (r >> 20) % 4 {
                0 => format!("{}", 1_403_715_524_907_143_168i64 + k),
                1 => format!("-{k}"),
                2 => format!("+{k}"),
                _ => number(&mut rng),
            };
            let mut euroc = ns;
            for i in 1..(if fields == 8 { 8 + (r >> 24) as usize % 10 } else { fields - 1 }) {
                euroc.push_str([",", ", ", " ,", " , "][(r >> (28 + i % 8)) as usize % 4]);
                euroc.push_str(&number(&mut rng));
            }
            lines.push((Format::Euroc, euroc));
        }
        for k in 0..2000 {
            let (sin, cos) = (k as f64 * 1e-3).sin_cos();
            let t = number(&mut rng);
            let row = format!("{cos:.9} {:.9} 0 {t} {sin:.9} {cos:.9} -0 1.5 0 0.0 1 -2", -sin);
            lines.push((Format::Kitti, if k % 2 == 0 { row } else { row.replace(' ', "\t") }));
        }
        lines.push((Format::Kitti, KITTI_IDENTITY.to_string()));
        lines.push((Format::Tum, format!("1 {IDENTITY_TAIL}")));
        lines.push((Format::Euroc, format!("1,{EUROC_IDENTITY_TAIL}")));
        lines.push((Format::Euroc, format!("1,{EUROC_IDENTITY_TAIL},caf\u{e9}")));
        let mut answered = 0;
        for (format, line) in &lines {
            let general = parse_line(*format, line);
            if let Some(fast) = parse_line_fast(*format, line.as_bytes()) {
                answered += 1;
                let general = general.as_ref().unwrap_or_else(|e| panic!("{format:?} {line:?}: {:?}", e.kind));
                assert_eq!(row_bits(&fast), row_bits(general), "{format:?} {line:?}");
            }
        }
        assert!(answered > lines.len() / 10, "{answered} of {}", lines.len());
    }

    #[test]
    fn digit_runs_read_eight_bytes_at_a_time_equal_digits_read_one_by_one() {
        // Bytes next to the digits' range ('/' 0x2F, ':' 0x3A), separators, non-ASCII, NUL.
        let alphabet = b"0123456789012345678901234567890123456789/: .\te-#\x00\x7F\x80\xB0\xFF";
        let mut rng = crate::rng::SplitMix64::new(17);
        for _ in 0..200_000 {
            let len = (rng.next_u64() % 24) as usize;
            let b: Vec<u8> = (0..len).map(|_| alphabet[(rng.next_u64() % alphabet.len() as u64) as usize]).collect();
            let start = (rng.next_u64() as usize) % (len + 1);
            let m0 = rng.next_u64() % 1000;
            let (mut expected_m, mut expected_end) = (m0, start);
            while let Some(&c) = b.get(expected_end).filter(|c| c.is_ascii_digit()) {
                expected_m = expected_m.wrapping_mul(10).wrapping_add(u64::from(c - b'0'));
                expected_end += 1;
            }
            let mut m = m0;
            let end = accumulate_digits(&b, start, &mut m);
            assert_eq!((m, end), (expected_m, expected_end), "{b:?} from {start}");
        }
    }

    /// [`scan_plain_f64`] of a whole token.
    fn parse_plain_f64(b: &[u8]) -> Option<f64> {
        scan_plain_f64(b, 0).and_then(|(v, end)| (end == b.len()).then_some(v))
    }

    #[test]
    fn the_plain_float_fast_path_gives_the_bits_of_str_parse() {
        let mut rng = crate::rng::SplitMix64::new(15);
        let mut tokens: Vec<String> = [
            "0",
            "-0",
            "+0",
            "-0.0",
            "1",
            "0.1",
            "0.3",
            "-2.5",
            "9007199254740992",
            "9007199254740993",
            "0.9007199254740993",
            "1234567890.123456789",
            "0.0000000000000000001",
            "12345678901234567890",
            "1.",
            ".5",
            "1e5",
            "inf",
            "-nan",
            "1.2.3",
            "-",
            "",
            "+.",
            "0x1",
            "1_0",
            "00000000000000000001",
            "0.00000000000000000001",
        ]
        .map(String::from)
        .to_vec();
        for _ in 0..50_000 {
            let r = rng.next_u64();
            let x = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
                * POW10[(r >> 4) as usize % 12]
                * if r & 1 == 0 { 1.0 } else { -1.0 };
            let decimals = (r >> 8) as usize % 20;
            tokens.push(format!("{x:.decimals$}"));
            let digits = (r >> 16) as u32 % 20 + 1;
            let m = rng.next_u64() % 10u64.pow(digits.min(19));
            let point = (r >> 24) as usize % (digits as usize + 1);
            let text = format!("{m:0width$}", width = digits as usize);
            tokens.push(if point == 0 { text } else { format!("{}.{}", &text[..point], &text[point..]) });
        }
        let mut fast_hits = 0;
        for token in &tokens {
            let std = token.parse::<f64>().ok();
            if let Some(fast) = parse_plain_f64(token.as_bytes()) {
                fast_hits += 1;
                assert_eq!(Some(fast.to_bits()), std.map(f64::to_bits), "{token}");
            }
            match parse_number(token, 1) {
                Ok(v) => assert_eq!(Some(v.to_bits()), std.map(f64::to_bits), "{token}"),
                Err(_) => assert!(std.is_none_or(|v| !v.is_finite()), "{token}"),
            }
        }
        assert!(fast_hits > tokens.len() / 2, "{fast_hits} of {}", tokens.len());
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
    fn a_euroc_line_that_is_not_utf8_past_its_eighth_column_is_still_an_error() {
        let mut bytes = format!("1,{EUROC_IDENTITY_TAIL},0.5\n2,{EUROC_IDENTITY_TAIL},").into_bytes();
        bytes.extend_from_slice(b"\xff\n");
        let euroc = ReadOptions { format: Some(Format::Euroc), ..ReadOptions::default() };
        let e = read_err("latin1.csv", &bytes, &euroc);
        assert_eq!(e.line, Some(2));
        assert!(matches!(e.kind, ReadErrorKind::NonUtf8 { .. }), "{e:?}");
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
