//! Reading back the report's fixed names. The report keeps its closed vocabularies as
//! `&'static str` (what the evaluator writes: `reference`/`estimate`, `closed_form`/`discrete`,
//! the health rules and levels); reading one maps the text to the evaluator's own name and refuses
//! any other, as an enum would.

use posegauge_shared::wire::health_rules;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer};

/// Schema name and version of the report.
pub const SCHEMA: &str = "posegauge.report/1";

/// A name of one of the report's closed vocabularies, as the evaluator writes it.
///
/// An alias rather than `&'static str` in the fields so that serde's derive does not take the
/// field as borrowed from the input (which would tie every report read to `'static` input).
pub type Name = &'static str;

/// The one of `names` that `d` holds.
fn one_of<'de, D: Deserializer<'de>>(d: D, names: &'static [&'static str]) -> Result<&'static str, D::Error> {
    let text = String::deserialize(d)?;
    names.iter().copied().find(|n| *n == text).ok_or_else(|| D::Error::unknown_variant(&text, names))
}

/// `schema`: only [`SCHEMA`].
pub(crate) fn schema<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    let text = String::deserialize(d)?;
    if text == SCHEMA {
        Ok(SCHEMA)
    } else {
        Err(D::Error::custom(format_args!("schema is {text:?}, not {:?}", SCHEMA)))
    }
}

/// `walked`, `pairs_from`: a trajectory.
pub(crate) fn trajectory<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    one_of(d, &["reference", "estimate"])
}

/// `robustness.method`.
pub(crate) fn robustness_method<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    one_of(d, &["closed_form", "discrete"])
}

/// `timing.<name>.unit`.
pub(crate) fn nanoseconds<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    one_of(d, &["ns"])
}

/// A health rule's name (`posegauge_shared::wire::health_rules::NAMES`).
pub(crate) fn health_rule<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    one_of(d, &health_rules::NAMES)
}

/// A health level: `ok`, `warn` or `error`.
pub(crate) fn health_level<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    one_of(d, &["ok", "warn", "error"])
}

/// A `warnings[].code` as read back: any snake_case name of at most 64 characters (codes are
/// stable names spread over the readers and the evaluation's checks, with no single list).
pub(crate) fn warning_code(code: String) -> Result<String, String> {
    let well_formed = !code.is_empty()
        && code.len() <= 64
        && code.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_');
    if well_formed { Ok(code) } else { Err(format!("warning code {code:?} is not a snake_case name")) }
}
