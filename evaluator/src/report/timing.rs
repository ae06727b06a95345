//! The live report's latency distributions (`timing`): each one the shared percentile set
//! ([`SeriesSummary`], `posegauge_shared::timing`) with what it measures around it.

use crate::names::{self, Name};
use posegauge_shared::timing::SeriesSummary;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// One latency distribution of the live report (`timing.<name>`), nanoseconds. The percentiles,
/// `max` and `mean` are `null` when nothing was recorded; every value is HdrHistogram's, to within
/// 0.1 % (3 significant digits, range 1 ns … 60 s).
///
/// JSON: `unit`, `measures`, then the summary's keys in place (`p50` … `saturated`, and
/// `synthetic` for a series corrected for coordinated omission), then the optional keys below.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeriesStats {
    /// Always `ns`.
    #[serde(deserialize_with = "names::nanoseconds")]
    pub unit: Name,
    /// From which instant to which.
    pub measures: Cow<'static, str>,
    /// The distribution (`synthetic` only for series that correct for coordinated omission).
    #[serde(flatten)]
    pub summary: SeriesSummary,
    /// The two clocks can be compared (only `estimator`): some sample carried a stamp on this
    /// host's monotonic clock.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub comparable: Option<bool>,
    /// Samples whose stamp is not on the monotonic clock (only `estimator`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub not_comparable: Option<u64>,
    /// How to read this series, when it needs saying.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl SeriesStats {
    /// From a series' summary; `measures` says from which instant to which.
    pub fn of(summary: &SeriesSummary, measures: &'static str) -> Self {
        Self {
            unit: "ns",
            measures: Cow::Borrowed(measures),
            summary: *summary,
            comparable: None,
            not_comparable: None,
            note: None,
        }
    }
}

/// The live evaluator's latency distributions (`timing`), each recorded per sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingSection {
    /// Publish → received by the evaluator (both on this host's `CLOCK_MONOTONIC`), every
    /// received sample of both streams.
    pub transport: SeriesStats,
    /// Received → every metric updated, every accepted pose.
    pub compute: SeriesStats,
    /// Publish → every metric updated, every accepted pose.
    pub end_to_end: SeriesStats,
    /// Sensor stamp → publish, estimate poses stamped on the monotonic clock
    /// (`flags::MONOTONIC_STAMP`); otherwise "clocks not comparable".
    pub estimator: SeriesStats,
    /// Receive → receive of consecutive accepted poses of the same stream, both streams, corrected
    /// for coordinated omission.
    pub inter_arrival: SeriesStats,
    /// `inter_arrival` of the reference stream alone.
    pub inter_arrival_reference: SeriesStats,
    /// `inter_arrival` of the estimate stream alone.
    pub inter_arrival_estimate: SeriesStats,
    /// Robot bridge send → station bridge import receive (`posegauge bridge`), when the stream
    /// came across hosts: the robot's clock carried over by round trips, so no latency here mixes
    /// two hosts' clocks. Absent for a stream from this host.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<SeriesStats>,
}

impl TimingSection {
    /// Every series with its name, in report order.
    pub fn series(&self) -> [(&'static str, &SeriesStats); 7] {
        [
            ("transport", &self.transport),
            ("compute", &self.compute),
            ("end_to_end", &self.end_to_end),
            ("estimator", &self.estimator),
            ("inter_arrival", &self.inter_arrival),
            ("inter_arrival_reference", &self.inter_arrival_reference),
            ("inter_arrival_estimate", &self.inter_arrival_estimate),
        ]
    }
}
