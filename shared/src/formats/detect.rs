//! The format of a text file decided by its content, and why ([`Detection`]).

use std::io::BufRead;
use std::path::Path;

use super::hints::{header_excerpt, is_decimal_number, looks_like_header};
use super::lines::{DataLines, split_commas_into, split_whitespace_into};
use super::open;
use crate::input::{Format, ReadError, ReadErrorKind};
use crate::trajectory::Hint;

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
    /// `format_detected` hint for [`InputStats::hints`](crate::trajectory::InputStats::hints).
    pub hint: Option<Hint>,
}

/// How many data lines decide between EuRoC and a TUM file with commas.
pub(super) const DETECT_LINES: usize = 16;

/// Whether a data line is a TUM line with commas: 8 comma-separated fields, the first a decimal
/// number that seconds since the Unix epoch can be (`1.5`, `1.4e9`: not `1.4e18`, nanoseconds).
pub(super) fn tum_with_commas(line: &str) -> bool {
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
                code: "format_detected".into(),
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

#[cfg(test)]
mod tests {
    use super::super::ReadOptions;
    use super::super::test_support::*;
    use super::*;
    use nalgebra::Vector3;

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
}
