//! What the readers say about likely mistakes: stamps written in another unit than the format's,
//! a header line without `#`. Nothing here changes a number: errors get the fix in their message,
//! readable files get [`Hint`]s.

use std::fmt;

use crate::time::NANOS_PER_SEC;
use crate::trajectory::Hint;

/// A unit stamps can be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeUnit {
    /// Seconds (TUM, KITTI times files).
    Seconds,
    /// Milliseconds.
    Milliseconds,
    /// Microseconds.
    Microseconds,
    /// Nanoseconds (EuRoC).
    Nanoseconds,
}

impl TimeUnit {
    /// Every unit, largest first.
    pub const ALL: [TimeUnit; 4] =
        [TimeUnit::Seconds, TimeUnit::Milliseconds, TimeUnit::Microseconds, TimeUnit::Nanoseconds];

    /// The plural name: `"milliseconds"`.
    pub fn name(self) -> &'static str {
        match self {
            TimeUnit::Seconds => "seconds",
            TimeUnit::Milliseconds => "milliseconds",
            TimeUnit::Microseconds => "microseconds",
            TimeUnit::Nanoseconds => "nanoseconds",
        }
    }

    /// The power of ten of one unit in seconds: 0, −3, −6, −9.
    pub fn exponent(self) -> i32 {
        match self {
            TimeUnit::Seconds => 0,
            TimeUnit::Milliseconds => -3,
            TimeUnit::Microseconds => -6,
            TimeUnit::Nanoseconds => -9,
        }
    }

    /// The hint code for stamps that look like this unit: `stamps_look_like_milliseconds`.
    pub fn hint_code(self) -> &'static str {
        match self {
            TimeUnit::Seconds => "stamps_look_like_seconds",
            TimeUnit::Milliseconds => "stamps_look_like_milliseconds",
            TimeUnit::Microseconds => "stamps_look_like_microseconds",
            TimeUnit::Nanoseconds => "stamps_look_like_nanoseconds",
        }
    }
}

impl fmt::Display for TimeUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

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
    Some(Hint { code: unit.hint_code(), message })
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
}
