//! The report's `health` section (episodes, per-rule counts, thresholds in force) and
//! `failure_awareness` (the estimator's confidence against the measured degradations): the types,
//! here below the health monitor that fills them ([`crate::health`]), so that the report does not
//! import the monitor.

use crate::names::{Name, health_level, health_rule};
use serde::{Deserialize, Serialize};

/// From leaving OK to returning to it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The rule's name.
    #[serde(deserialize_with = "health_rule")]
    pub rule: Name,
    /// The highest level reached: `warn` or `error`.
    #[serde(deserialize_with = "health_level")]
    pub level: Name,
    /// Stream time of leaving OK, ns (sensor clock).
    pub raised_ns: i64,
    /// Stream time of returning to OK, ns; `null` while active.
    pub cleared_ns: Option<i64>,
    /// The worst value of the episode (the rule's unit).
    pub value: f64,
    /// The threshold of the highest level reached.
    pub threshold: f64,
}

/// Per-rule counts of the report's `health.summary`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RuleSummary {
    /// The rule's name.
    #[serde(deserialize_with = "health_rule")]
    pub rule: Name,
    /// Whether it was evaluated.
    pub enabled: bool,
    /// Episodes that reached WARN (ERROR ones included).
    pub warn: u64,
    /// Episodes that reached ERROR.
    pub error: u64,
    /// The worst value the rule saw (highest; lowest for `estimate_rate` and `confidence`):
    /// how close the run came to the thresholds. `null`: never evaluated.
    pub worst_value: Option<f64>,
}

/// `health.summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthSummary {
    /// The highest level reached by any rule: `ok`, `warn` or `error`.
    #[serde(deserialize_with = "health_level")]
    pub max_level: Name,
    /// The level at the end of the stream.
    #[serde(deserialize_with = "health_level")]
    pub final_level: Name,
    /// Health changes (every raise, escalation and clear).
    pub changes: u64,
    /// Changes not published because the reporter was behind (they are in `events`).
    pub unpublished: u64,
    /// Episodes beyond [`crate::health::MAX_EPISODES`], counted but not listed.
    pub episodes_not_listed: u64,
    /// Per rule.
    pub rules: Vec<RuleSummary>,
}

/// A degradation the evaluator measured, and what the estimator's confidence did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Degradation {
    /// The rule that measured it (`drift_translation`, `drift_rotation`, `velocity_error`).
    #[serde(deserialize_with = "health_rule")]
    pub rule: Name,
    /// Onset: the first drift pair of the run that led to the alarm whose value was beyond half
    /// the warning threshold, ns (sensor clock).
    pub onset_ns: i64,
    /// When the alarm was raised, ns.
    pub raised_ns: i64,
    /// When it cleared, ns (`null`: still active at the end).
    pub cleared_ns: Option<i64>,
    /// The estimator's confidence dropped below `confidence.warn` during it (or up to 1 s before).
    pub detected: bool,
    /// Confidence drop − onset, seconds (`null`: not detected).
    pub detection_delay_s: Option<f64>,
}

/// `failure_awareness` of the report: the estimator's self-assessment against the measured error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureAwareness {
    /// Estimate samples that carried a confidence.
    pub confidence_samples: u64,
    /// The measured degradations.
    pub degradations: Vec<Degradation>,
    /// Mean confidence-drop delay over the detected degradations, seconds.
    pub detection_delay_s: Option<f64>,
    /// Degradations without a confidence drop.
    pub missed_failures: u64,
    /// Confidence drops outside every degradation (±1 s).
    pub false_self_alarms: u64,
    /// Pearson correlation of the confidence with the drift rate (m/s) over the matched pairs
    /// (negative: the estimator is less confident when its error is larger).
    pub confidence_error_correlation: Option<f64>,
    /// Matched pairs in that correlation.
    pub correlation_samples: u64,
}

/// The report's `health` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthSection {
    /// Every episode, in the order raised.
    pub events: Vec<Episode>,
    /// Counts.
    pub summary: HealthSummary,
    /// The thresholds in force (`RULE.warn`, …).
    pub thresholds: Vec<RuleThresholds>,
}

/// serde_json writes a NaN as `null`: read it back as NaN.
fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// One rule's thresholds as used.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RuleThresholds {
    /// The rule.
    #[serde(deserialize_with = "health_rule")]
    pub rule: Name,
    /// Evaluated.
    pub enabled: bool,
    /// WARN threshold (absolute: `estimate_rate` in Hz); `null` (NaN) while not known, such as
    /// a rate still being learned.
    #[serde(deserialize_with = "null_as_nan")]
    pub warn: f64,
    /// ERROR threshold (`null` as `warn`).
    #[serde(deserialize_with = "null_as_nan")]
    pub error: f64,
    /// Hold time, s.
    pub hold_s: f64,
    /// Clear time, s.
    pub clear_s: f64,
}
