//! What the readers say about likely mistakes: stamps written in another unit than the format's,
//! a header line without `#`. Nothing here changes a number: errors get the fix in their message,
//! readable files get [`Hint`]s.

use crate::time::NANOS_PER_SEC;
pub use crate::time::TimeUnit;
use crate::trajectory::Hint;

/// Seconds since the Unix epoch that a real recording can have: 1973 to 2103.
pub(crate) const EPOCH_SECONDS: std::ops::RangeInclusive<f64> = 1e8..=4.2e9;

/// Median intervals between poses, in seconds, that a trajectory can have: 10 kHz to 0.1 Hz.
pub(crate) const PLAUSIBLE_INTERVAL_S: std::ops::RangeInclusive<f64> = 1e-4..=10.0;

/// Which file a seconds stamp came from, for the advice in errors and hints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum StampSource {
    /// A TUM line; `commas`: the line was comma-separated (it may be a EuRoC file read as TUM).
    Tum {
        /// The line was comma-separated.
        commas: bool,
    },
    /// A EuRoC line (integer nanoseconds).
    Euroc,
    /// A KITTI times file (seconds).
    Times,
}

impl StampSource {
    fn unit(self) -> TimeUnit {
        match self {
            StampSource::Euroc => TimeUnit::Nanoseconds,
            _ => TimeUnit::Seconds,
        }
    }

    /// How the format's stamps are written: `"TUM stamps are seconds"`.
    fn rule(self) -> &'static str {
        match self {
            StampSource::Tum { .. } => "TUM stamps are seconds",
            StampSource::Times => "times-file stamps are seconds",
            StampSource::Euroc => "EuRoC stamps are integer nanoseconds",
        }
    }
}

/// `x` to three significant digits, trailing zeros dropped: `33`, `0.0303`, `30.3`.
pub(crate) fn sig3(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let decimals = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    let text = format!("{x:.decimals$}");
    if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.').to_owned() } else { text }
}

/// A duration in seconds in a readable unit: `33 s`, `5 ms`, `12 µs`.
pub(crate) fn duration_text(s: f64) -> String {
    let a = s.abs();
    if a >= 1.0 || a == 0.0 {
        format!("{} s", sig3(s))
    } else if a >= 1e-3 {
        format!("{} ms", sig3(s * 1e3))
    } else if a >= 1e-6 {
        format!("{} µs", sig3(s * 1e6))
    } else {
        format!("{} ns", sig3(s * 1e9))
    }
}

/// The UTC calendar date of `seconds` since the Unix epoch: `2014-06-25`.
pub(crate) fn utc_date(seconds: f64) -> String {
    // Howard Hinnant's civil_from_days.
    let z = (seconds / 86_400.0).floor() as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

/// `divide them by 1e3` / `multiply them by 1e9`: how to turn stamps written in `written` into
/// the `wanted` unit.
fn conversion(written: TimeUnit, wanted: TimeUnit) -> String {
    let k = wanted.exponent() - written.exponent();
    if k > 0 { format!("divide them by 1e{k}") } else { format!("multiply them by 1e{}", -k) }
}

/// For a seconds stamp too large for integer nanoseconds: the unit it looks like from its
/// magnitude (milliseconds, microseconds or nanoseconds since some origin) and the advice, or
/// `None` when no unit explains it.
pub(crate) fn out_of_range_advice(token: &str, source: StampSource) -> Option<(TimeUnit, String)> {
    let v = token.parse::<f64>().ok().filter(|v| v.is_finite())?.abs();
    let unit = match v {
        v if (1e11..1e14).contains(&v) => TimeUnit::Milliseconds,
        v if (1e14..1e17).contains(&v) => TimeUnit::Microseconds,
        v if (1e17..1e20).contains(&v) => TimeUnit::Nanoseconds,
        _ => return None,
    };
    let seconds = v * 10f64.powi(unit.exponent());
    let origin = if EPOCH_SECONDS.contains(&seconds) {
        format!(" since the Unix epoch ({seconds:.3} s, {})", utc_date(seconds))
    } else {
        format!(" ({seconds:.3} s)")
    };
    let euroc = match source {
        StampSource::Tum { commas: true } => {
            ", or pass --format euroc if it is a EuRoC csv file (integer nanoseconds, quaternion w x y z)"
        }
        _ => "",
    };
    let advice =
        format!("it looks like {unit}{origin}; {}: {}{euroc}", source.rule(), conversion(unit, TimeUnit::Seconds));
    Some((unit, advice))
}

/// Fewer positive intervals than this say nothing about the unit.
const MIN_INTERVALS: usize = 4;

/// The median of the positive intervals between consecutive stamps, ns (`None` with fewer than
/// [`MIN_INTERVALS`]).
pub(crate) fn median_positive_interval_ns(stamps: &[i64]) -> Option<i64> {
    let mut intervals: Vec<i64> = stamps.windows(2).map(|w| w[1].saturating_sub(w[0])).filter(|&d| d > 0).collect();
    if intervals.len() < MIN_INTERVALS {
        return None;
    }
    let mid = intervals.len() / 2;
    let (_, median, _) = intervals.select_nth_unstable(mid);
    Some(*median)
}

/// A hint when the stamps, read in their format's unit, are spaced implausibly (the median
/// interval outside [`PLAUSIBLE_INTERVAL_S`]) and another unit would space them plausibly
/// (preferring one that puts the first stamp in [`EPOCH_SECONDS`]). The stamps are not changed.
pub(crate) fn stamp_unit_hint(stamps_ns: &[i64], source: StampSource) -> Option<Hint> {
    let median_s = median_positive_interval_ns(stamps_ns)? as f64 / NANOS_PER_SEC as f64;
    if PLAUSIBLE_INTERVAL_S.contains(&median_s) {
        return None;
    }
    let written = source.unit();
    let first_s = stamps_ns[0] as f64 / NANOS_PER_SEC as f64;
    let rescale = |unit: TimeUnit| 10f64.powi(unit.exponent() - written.exponent());
    let candidates =
        TimeUnit::ALL.into_iter().filter(|&u| u != written && PLAUSIBLE_INTERVAL_S.contains(&(median_s * rescale(u))));
    let score = |u: TimeUnit| {
        let epoch = EPOCH_SECONDS.contains(&(first_s * rescale(u)).abs());
        let typical = ((median_s * rescale(u)).log10() - 0.05f64.log10()).abs();
        (!epoch, typical)
    };
    let unit = candidates.min_by(|&a, &b| score(a).partial_cmp(&score(b)).unwrap_or(std::cmp::Ordering::Equal))?;
    let true_s = median_s * rescale(unit);
    let tum = match (source, unit) {
        (StampSource::Euroc, TimeUnit::Seconds) => ", or pass --format tum if it is a TUM file with commas",
        _ => "",
    };
    let message = format!(
        "stamps look like {unit}: the median interval between poses is {} ({} Hz) read as {written}, {} ({} Hz) if they are {unit}; {}: {}{tum} (posegauge uses the stamps as written)",
        duration_text(median_s),
        sig3(1.0 / median_s),
        duration_text(true_s),
        sig3(1.0 / true_s),
        source.rule(),
        conversion(unit, written),
    );
    Some(Hint { code: unit.hint_code().into(), message })
}

/// The fields of a data line: comma-separated when it has a comma, else whitespace-separated.
fn fields(line: &str) -> Vec<&str> {
    if line.contains(',') {
        line.split(',').map(str::trim_ascii).collect()
    } else {
        line.split_ascii_whitespace().collect()
    }
}

/// Whether a data line looks like a column header written without `#`: its first field holds a
/// letter and is no number, and at least half its fields are no numbers.
pub(crate) fn looks_like_header(line: &str) -> bool {
    let fields = fields(line);
    let is_number = |f: &str| f.parse::<f64>().is_ok();
    let Some(first) = fields.first() else { return false };
    first.bytes().any(|b| b.is_ascii_alphabetic())
        && !is_number(first)
        && 2 * fields.iter().filter(|f| !is_number(f)).count() >= fields.len()
}

/// A header line shortened for a message.
pub(crate) fn header_excerpt(line: &str) -> String {
    const MAX: usize = 60;
    match line.char_indices().nth(MAX) {
        Some((i, _)) => format!("{}…", &line[..i]),
        None => line.to_owned(),
    }
}

/// Whether a token is a decimal (not integer) number: it has a `.` or an exponent.
pub(crate) fn is_decimal_number(token: &str) -> bool {
    token.bytes().any(|b| matches!(b, b'.' | b'e' | b'E')) && token.parse::<f64>().is_ok_and(f64::is_finite)
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{ReadOptions, read_trajectory};
    use super::*;

    #[test]
    fn helpers_format_numbers_dates_and_units() {
        assert_eq!(
            (sig3(33.0), sig3(1.0 / 33.0), sig3(30.303), sig3(200_000.0)),
            ("33".into(), "0.0303".into(), "30.3".into(), "200000".into())
        );
        assert_eq!(duration_text(0.005), "5 ms");
        assert_eq!(duration_text(5e-6), "5 µs");
        assert_eq!(utc_date(1_403_715_524.9), "2014-06-25");
        assert_eq!(utc_date(0.0), "1970-01-01");
        assert_eq!(utc_date(951_782_400.0), "2000-02-29");
        assert!(looks_like_header("timestamp tx ty tz qx qy qz qw"));
        assert!(looks_like_header("#timestamp [ns],p_RS_R_x [m]"));
        assert!(!looks_like_header("x 0 0 0 0 0 0 1"));
        assert!(!looks_like_header("nan 0 0 0 0 0 0 1"));
        assert!(!looks_like_header("1.2.3 0 0 0 0 0 0 1"));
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
}
