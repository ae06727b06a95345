//! Time as integer nanoseconds.
//!
//! Every stamp inside posegauge is an `i64` count of nanoseconds on the clock of its source
//! (sensor time for poses, `CLOCK_MONOTONIC` for latency). Decimal seconds from text files are
//! parsed straight into nanoseconds without going through `f64`, so `1403638158.1950969696`
//! becomes `1403638158195096970` exactly (digits past the ninth decimal are rounded half to even,
//! METRICS.md section 0). Seconds as `f64` appear only at the edges: printing and reports.

/// Nanoseconds per second.
pub const NANOS_PER_SEC: i64 = 1_000_000_000;

/// Why a decimal-seconds token could not become nanoseconds.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SecondsParseError {
    /// The token is empty.
    #[error("empty number")]
    Empty,
    /// The token is `nan`, `inf` or similar.
    #[error("non-finite number")]
    NonFinite,
    /// The token is not a decimal number.
    #[error("not a decimal number")]
    Invalid,
    /// The value does not fit in `i64` nanoseconds (±292 years), the only bound this parser
    /// enforces: stamps read from files are then held to the tighter `wire::MAX_STAMP_NS` (2^62 ns)
    /// with their own error, which states that bound; command-line durations are held to the
    /// limits of their options.
    #[error("out of range for integer nanoseconds (expected {} s to {} s)", Seconds(i64::MIN), Seconds(i64::MAX))]
    OutOfRange,
}

/// Parses decimal seconds (`12`, `-0.5`, `1403638158.1950969696`, `1.4037e+09`) into integer
/// nanoseconds, exactly, rounding digits past the ninth decimal half to even.
pub fn parse_seconds_ns(token: &str) -> Result<i64, SecondsParseError> {
    match plain_seconds_ns(token.as_bytes()) {
        Some(ns) => Ok(ns),
        None => general_seconds_ns(token),
    }
}

/// [`parse_seconds_ns`] for every token: the digits in `i128`, any exponent, rounding.
fn general_seconds_ns(token: &str) -> Result<i64, SecondsParseError> {
    let b = token.as_bytes();
    if b.is_empty() {
        return Err(SecondsParseError::Empty);
    }
    let mut i = 0;
    let negative = match b[0] {
        b'-' => {
            i += 1;
            true
        }
        b'+' => {
            i += 1;
            false
        }
        _ => false,
    };
    let rest = &token[i..];
    if rest.eq_ignore_ascii_case("nan") || rest.eq_ignore_ascii_case("inf") || rest.eq_ignore_ascii_case("infinity") {
        return Err(SecondsParseError::NonFinite);
    }
    // Significant digits go into `mantissa` (at most 36 of them); later non-zero digits only
    // matter for rounding and are remembered in `sticky`.
    const MAX_DIGITS: u32 = 36;
    let mut mantissa: i128 = 0;
    let mut kept_digits = 0u32;
    let mut dropped_int_digits: i64 = 0;
    let mut frac_digits: i64 = 0;
    let mut sticky = false;
    let mut any_digit = false;
    let mut seen_dot = false;
    while i < b.len() {
        let c = b[i];
        if c.is_ascii_digit() {
            any_digit = true;
            let d = (c - b'0') as i128;
            if kept_digits < MAX_DIGITS {
                if mantissa != 0 || d != 0 {
                    kept_digits += 1;
                }
                mantissa = mantissa * 10 + d;
                if seen_dot {
                    frac_digits += 1;
                }
            } else {
                sticky |= d != 0;
                if !seen_dot {
                    dropped_int_digits += 1;
                }
            }
        } else if c == b'.' && !seen_dot {
            seen_dot = true;
        } else {
            break;
        }
        i += 1;
    }
    if !any_digit {
        return Err(SecondsParseError::Invalid);
    }
    let mut exponent: i64 = 0;
    if i < b.len() {
        if b[i] != b'e' && b[i] != b'E' {
            return Err(SecondsParseError::Invalid);
        }
        i += 1;
        let exp_negative = scan_sign(b, &mut i);
        let start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            exponent = (exponent * 10 + (b[i] - b'0') as i64).min(100_000);
            i += 1;
        }
        if i == start || i != b.len() {
            return Err(SecondsParseError::Invalid);
        }
        if exp_negative {
            exponent = -exponent;
        }
    }
    // value = mantissa · 10^(exponent + dropped_int_digits − frac_digits) seconds.
    let shift = exponent + dropped_int_digits - frac_digits + 9;
    let ns: i128 = if mantissa == 0 {
        0
    } else if shift >= 0 {
        if shift > 30 {
            return Err(SecondsParseError::OutOfRange);
        }
        mantissa.checked_mul(10i128.pow(shift as u32)).ok_or(SecondsParseError::OutOfRange)?
    } else if -shift > 38 {
        // Far below one nanosecond: rounds to zero (half to even: 0.5 ns → 0, anything less → 0).
        0
    } else {
        let div = 10i128.pow((-shift) as u32);
        let q = mantissa / div;
        let r = mantissa % div;
        let half = div / 2;
        let round_up = r > half || (r == half && (sticky || q % 2 == 1));
        q + i128::from(round_up)
    };
    let ns = if negative { -ns } else { ns };
    i64::try_from(ns).map_err(|_| SecondsParseError::OutOfRange)
}

/// Skips a leading `-` or `+` at `b[*i]`; true for `-`.
#[inline]
pub(crate) fn scan_sign(b: &[u8], i: &mut usize) -> bool {
    match b.get(*i) {
        Some(&c @ (b'-' | b'+')) => {
            *i += 1;
            c == b'-'
        }
        _ => false,
    }
}

/// The common case of [`parse_seconds_ns`] in `i64` arithmetic: `[+-]digits[.digits]` with at
/// most nine decimals, where no rounding happens and the value is `int·10⁹ + frac·10^(9−decimals)`
/// exactly (what the general path computes in `i128` for these tokens). `None` for anything else,
/// and on overflow, so that the general path decides (and words) every other token.
#[inline]
fn plain_seconds_ns(b: &[u8]) -> Option<i64> {
    scan_plain_seconds_ns(b, 0).and_then(|(ns, end)| (end == b.len()).then_some(ns))
}

/// [`plain_seconds_ns`] of the token that starts at `b[i]`: the nanoseconds and the index just
/// past the token (the first byte that cannot continue `[+-]digits[.digits]`), or `None` when the
/// bytes from `i` do not start such a token (at most 18 integer digits and 1 to 9 decimals) or
/// it overflows. When the byte at the returned index ends the token for the caller (a separator,
/// the end of the line), [`parse_seconds_ns`] of the token is exactly this value.
#[inline]
pub(crate) fn scan_plain_seconds_ns(b: &[u8], mut i: usize) -> Option<(i64, usize)> {
    let negative = scan_sign(b, &mut i);
    let start = i;
    let mut whole = 0i64;
    while let Some(&c) = b.get(i).filter(|c| c.is_ascii_digit()) {
        // 18 digits fit in i64 (< 10¹⁸); the checked product below catches the rest.
        if i - start == 18 {
            return None;
        }
        whole = whole * 10 + i64::from(c - b'0');
        i += 1;
    }
    if i == start {
        return None;
    }
    let mut frac = 0i64;
    let mut scale = NANOS_PER_SEC;
    if b.get(i) == Some(&b'.') {
        i += 1;
        let decimals = i;
        while let Some(&c) = b.get(i).filter(|c| c.is_ascii_digit()) {
            if i - decimals == 9 {
                return None;
            }
            frac = frac * 10 + i64::from(c - b'0');
            scale /= 10;
            i += 1;
        }
        if i == decimals {
            return None;
        }
    }
    let ns = whole.checked_mul(NANOS_PER_SEC)?.checked_add(frac * scale)?;
    Some((if negative { -ns } else { ns }, i))
}

/// `f64` seconds from a command-line option (`--max-dt 0.01`) as nanoseconds, rounded to nearest.
/// Returns `None` for non-finite or out-of-range values.
pub fn s_to_ns(seconds: f64) -> Option<i64> {
    let ns = (seconds * 1e9).round();
    (ns.is_finite() && ns.abs() < 9.2e18).then_some(ns as i64)
}

/// Nanoseconds as `f64` seconds: the double nearest to `ns / 10⁹`, correctly rounded (ties to
/// even), so `300_000_000` prints as `0.3`. For printing and reports, and for the one place where
/// evo's results depend on `f64` arithmetic on stamps (the nearest-stamp association, whose ties
/// and `max_dt` boundary evo resolves in floating point): this is exactly the value evo holds for a
/// stamp written with at most nine decimals, since Python's `float()` rounds the decimal correctly.
pub fn ns_to_s(ns: i64) -> f64 {
    const TWO_POW_53: u64 = 1 << 53;
    let magnitude = ns.unsigned_abs();
    let value = if magnitude < TWO_POW_53 {
        // Both operands are exact, so one IEEE division rounds correctly.
        magnitude as f64 / 1e9
    } else {
        // |value| ≥ 2^53 ns ≈ 9.0e6 s: every double there is m·2^e with e ≥ −29, so scaling by
        // 2^32 makes candidates and target integers that fit in i128 (below 2^98). The guess is
        // within one ulp of the target; its neighbours differ from it by one ulp, m ± 1 (and
        // the one below a power of two by half of it), so one product gives all three errors.
        let target = (magnitude as i128) << 32;
        let guess = magnitude as f64 / 1e9;
        let bits = guess.to_bits();
        let fraction = bits & ((1u64 << 52) - 1);
        let shift = ((bits >> 52) & 0x7ff) as i32 - 1075 + 32;
        let step = 1_000_000_000i128 << shift;
        let err = ((((fraction | (1u64 << 52)) as i128) * 1_000_000_000) << shift) - target;
        let below = if fraction == 0 { step / 2 } else { step };
        // Nearer than half the closer neighbour's distance: nearest, the common case.
        if 2 * err.abs() < below {
            return if ns < 0 { -guess } else { guess };
        }
        let mut best = guess;
        let mut best_err = err.abs();
        for (candidate, e) in [(f64::from_bits(bits - 1), err - below), (f64::from_bits(bits + 1), err + step)] {
            if e.abs() < best_err || (e.abs() == best_err && candidate.to_bits() % 2 == 0) {
                best = candidate;
                best_err = e.abs();
            }
        }
        best
    };
    if ns < 0 { -value } else { value }
}

/// Exact `seconds.nanoseconds` display of an integer-nanosecond stamp (for messages and files).
pub(crate) struct Seconds(pub(crate) i64);

impl std::fmt::Display for Seconds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let abs = self.0.unsigned_abs();
        let per_sec = NANOS_PER_SEC.unsigned_abs();
        write!(f, "{sign}{}.{:09}", abs / per_sec, abs % per_sec)
    }
}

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

impl std::fmt::Display for TimeUnit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plain_fast_path_agrees_with_the_general_parser() {
        let mut rng = crate::rng::SplitMix64::new(15);
        let mut tokens: Vec<String> = [
            "0",
            "-0",
            "+0",
            "1",
            "-1",
            "0.5",
            "-0.000000001",
            "1.",
            ".5",
            "1.0000000000",
            "12345678901234567",
            "123456789012345678",
            "1234567890123456789",
            "9223372036.854775807",
            "9223372036.854775808",
            "-9223372036.854775808",
            "-9223372036.854775809",
            "9223372037",
            "1.5e9",
            "1..5",
            "1.2.3",
            "-",
            "+",
            "1 ",
            "1a",
            "0x10",
            "--1",
            "1.-5",
            "4611686018.427387904",
        ]
        .map(String::from)
        .to_vec();
        for _ in 0..20_000 {
            let r = rng.next_u64();
            let whole = r % 10u64.pow((r >> 60) as u32 % 12);
            let decimals = (r >> 40) as usize % 12;
            let frac = rng.next_u64() % 10u64.pow(decimals as u32);
            let sign = ["", "-", "+"][(r >> 20) as usize % 3];
            tokens.push(if decimals == 0 {
                format!("{sign}{whole}")
            } else {
                format!("{sign}{whole}.{frac:0decimals$}")
            });
        }
        for token in &tokens {
            let general = general_seconds_ns(token);
            if let Some(fast) = plain_seconds_ns(token.as_bytes()) {
                assert_eq!(Ok(fast), general, "{token}");
            }
            assert_eq!(parse_seconds_ns(token), general, "{token}");
        }
    }

    #[test]
    fn decimal_seconds_parse_exactly_into_nanoseconds() {
        assert_eq!(parse_seconds_ns("1403638158.1950969696"), Ok(1_403_638_158_195_096_970));
        assert_eq!(parse_seconds_ns("1.403715529112143517e+09"), Ok(1_403_715_529_112_143_517));
        assert_eq!(parse_seconds_ns("0"), Ok(0));
        assert_eq!(parse_seconds_ns("-0.5"), Ok(-500_000_000));
        assert_eq!(parse_seconds_ns("1.037359e-01"), Ok(103_735_900));
        assert_eq!(parse_seconds_ns("12"), Ok(12 * NANOS_PER_SEC));
        assert_eq!(parse_seconds_ns(".25"), Ok(250_000_000));
        assert_eq!(parse_seconds_ns("3."), Ok(3 * NANOS_PER_SEC));
        assert_eq!(parse_seconds_ns("1e-9"), Ok(1));
        assert_eq!(parse_seconds_ns("1E3"), Ok(1000 * NANOS_PER_SEC));
    }

    #[test]
    fn digits_past_the_ninth_decimal_round_half_to_even() {
        assert_eq!(parse_seconds_ns("0.0000000005"), Ok(0));
        assert_eq!(parse_seconds_ns("0.0000000015"), Ok(2));
        assert_eq!(parse_seconds_ns("0.0000000025"), Ok(2));
        assert_eq!(parse_seconds_ns("0.00000000250001"), Ok(3));
        assert_eq!(parse_seconds_ns("0.0000000024999"), Ok(2));
        assert_eq!(parse_seconds_ns("-0.0000000015"), Ok(-2));
        // Sticky digits beyond the kept mantissa still break the tie upwards.
        assert_eq!(parse_seconds_ns("0.0000000025000000000000000000000000000000001"), Ok(3));
    }

    #[test]
    fn malformed_and_non_finite_tokens_are_rejected() {
        for bad in ["", "-", ".", "abc", "1.2.3", "1e", "1e+", "1x", "--1", "1e5x"] {
            assert!(parse_seconds_ns(bad).is_err(), "{bad:?} should be rejected");
        }
        for nf in ["nan", "NaN", "inf", "-inf", "Infinity"] {
            assert_eq!(parse_seconds_ns(nf), Err(SecondsParseError::NonFinite));
        }
        assert_eq!(parse_seconds_ns("1e30"), Err(SecondsParseError::OutOfRange));
        assert_eq!(parse_seconds_ns("9300000000"), Err(SecondsParseError::OutOfRange));
    }

    #[test]
    fn the_out_of_range_message_states_the_range_the_parser_enforces() {
        let message = SecondsParseError::OutOfRange.to_string();
        assert_eq!(
            message,
            "out of range for integer nanoseconds (expected -9223372036.854775808 s to 9223372036.854775807 s)"
        );
        // Both ends of the message are accepted, a nanosecond beyond either is not.
        assert_eq!(parse_seconds_ns("9223372036.854775807"), Ok(i64::MAX));
        assert_eq!(parse_seconds_ns("-9223372036.854775808"), Ok(i64::MIN));
        assert_eq!(parse_seconds_ns("9223372036.854775808"), Err(SecondsParseError::OutOfRange));
        assert_eq!(parse_seconds_ns("-9223372036.854775809"), Err(SecondsParseError::OutOfRange));
    }

    #[test]
    fn seconds_from_nanoseconds_equal_the_correctly_rounded_decimal() {
        for token in
            ["1311868226.31095", "1311868226.3093", "1403715529.112143517", "0.01", "-0.5", "1e-9", "9000000.123456789"]
        {
            let ns = parse_seconds_ns(token).unwrap();
            assert_eq!(ns_to_s(ns), token.parse::<f64>().unwrap(), "{token}");
        }
        // Exhaustively around one epoch second: every ns maps to the double nearest its decimal.
        let base = 1_311_868_226_000_000_000i64;
        for k in (0..2_000_000).step_by(997) {
            let ns = base + k;
            let text = format!("{}.{:09}", ns / NANOS_PER_SEC, ns % NANOS_PER_SEC);
            assert_eq!(ns_to_s(ns), text.parse::<f64>().unwrap(), "{text}");
        }
    }

    #[test]
    fn seconds_from_large_nanoseconds_equal_the_correctly_rounded_decimal() {
        // Every magnitude from 2^53 ns to i64's ends, log-uniformly, and next to the nanoseconds
        // of power-of-two seconds, where the guess's neighbour below is half an ulp away.
        let mut rng = crate::rng::SplitMix64::new(21);
        let mut stamps: Vec<i64> = vec![i64::MAX, i64::MIN, i64::MIN + 1, 1 << 53, (1 << 53) + 1, -(1 << 53)];
        for _ in 0..200_000 {
            let bits = 53 + rng.next_u64() % 11;
            let ns = ((rng.next_u64() >> (64 - bits)) | (1 << (bits - 1))) as i64;
            stamps.push(if rng.next_u64() % 2 == 0 { ns } else { -ns });
        }
        for k in 24..34 {
            let edge = (1i64 << k) * NANOS_PER_SEC;
            stamps.extend((-3000..3000).map(|d| edge + d * 1_000));
            stamps.extend((-300..300).map(|d| edge + d));
        }
        for ns in stamps {
            let sign = if ns < 0 { "-" } else { "" };
            let m = ns.unsigned_abs();
            let text = format!("{sign}{}.{:09}", m / 1_000_000_000, m % 1_000_000_000);
            assert_eq!(ns_to_s(ns).to_bits(), text.parse::<f64>().unwrap().to_bits(), "{text}");
        }
    }

    #[test]
    fn nanoseconds_print_back_as_seconds() {
        assert_eq!(ns_to_s(1_500_000_000), 1.5);
        assert_eq!(ns_to_s(300_000_000), 0.3);
        assert_eq!(ns_to_s(-10_000_000), -0.01);
        assert_eq!(s_to_ns(0.01), Some(10_000_000));
        assert_eq!(s_to_ns(f64::NAN), None);
    }
}
