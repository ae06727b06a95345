//! The live sections of the report: the streaming engine's bookkeeping (`stream`), the transport
//! (`stream.transport`) and what part of each stream was scored (`stream.coverage`).

use super::timing::TimingSection;
use crate::names::{self, Name};
use crate::validate::{RejectCounts, StreamValidator};
use posegauge_shared::wire::Stream;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// One value per stream, `{"reference": …, "estimate": …}` (a count unless said otherwise).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PerStream<T = u64> {
    /// Reference stream.
    pub reference: T,
    /// Estimate stream.
    pub estimate: T,
}

impl<T> PerStream<T> {
    /// The value of `kind`.
    pub fn of(&self, kind: Stream) -> &T {
        match kind {
            Stream::Reference => &self.reference,
            Stream::Estimate => &self.estimate,
        }
    }

    /// The value of `kind`, to change.
    pub fn of_mut(&mut self, kind: Stream) -> &mut T {
        match kind {
            Stream::Reference => &mut self.reference,
            Stream::Estimate => &mut self.estimate,
        }
    }
}

/// Estimate samples the stream could not match, by reason (the batch reasons, then the stream's
/// own: samples it had to give up because a bounded buffer overflowed).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamUnmatched {
    /// Before the reference span.
    pub before_reference: u64,
    /// After the reference span.
    pub after_reference: u64,
    /// In a gap of the reference: its poses around the stamp more than max-gap apart.
    pub reference_gap: u64,
    /// Nearest: not in a gap, but no reference pose within max-dt.
    pub no_reference_within_max_dt: u64,
    /// The reference pose it needed had already left the reference window (the reference ran
    /// ahead of the estimate by more than the window).
    pub lost_to_reference_window: u64,
    /// Dropped, oldest first, because the estimate ran ahead of the reference by more than the
    /// pending buffer.
    pub dropped_pending_overflow: u64,
}

/// Samples and decisions lost to bounded buffers, by buffer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamOverflow {
    /// Reference samples pushed out of the full reference window (harmless unless
    /// `unmatched_by_reason.lost_to_reference_window` is non-zero).
    pub reference_window: u64,
    /// Estimate samples dropped from the full pending buffer.
    pub estimate_pending: u64,
    /// Knot states decided early because their stream's knot queue was full (each may have
    /// moved a knot between `|E|` and `|G| − |E|` or the unverifiable count).
    pub knot_queue: PerStream,
    /// RPE start poses pushed out of the RPE window before their pair was decided (all-pairs
    /// modes; each would have given at most one pair).
    pub rpe_starts_lost_to_window: u64,
    /// RPE pairs of a scaled alignment whose translation error was taken under the running
    /// scale instead of the final one (the scaled-pair buffer was full).
    pub rpe_scaled_pairs_online: u64,
}

/// Capacities of the stream's bounded buffers (compile-time constants of `stream`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StreamCapacities {
    /// Reference samples kept for association.
    pub reference_window: u64,
    /// Estimate samples waiting for a later reference sample.
    pub estimate_pending: u64,
    /// Matched pairs kept for all-pairs RPE.
    pub rpe_window: u64,
    /// RPE pairs kept for the final scale of sim3/scale alignments.
    pub rpe_scaled_pairs: u64,
    /// Knot states waiting for the other stream, per stream.
    pub knot_queue: u64,
    /// Pairs between re-solves of the running (online) alignment.
    pub align_refresh_pairs: u64,
    /// Relative width of the log-binned histograms (medians, percentiles): a binned value is
    /// within half of it of the truth.
    pub histogram_relative_bin_width: f64,
}

/// How the live evaluator waited for samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WaitMode {
    /// Sleep until notified (no CPU while idle).
    Event,
    /// Busy-poll (lowest latency; keep it on its own core).
    Spin,
}

/// Why a live stream ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// Both streams sent end of stream.
    EndOfStream,
    /// SIGINT or SIGTERM to the evaluator itself.
    Interrupted,
    /// The producer stopped on SIGINT/SIGTERM: its end of stream carried `INTERRUPTED`, so the
    /// stream was cut short upstream.
    PublisherInterrupted,
    /// A producer vanished (died or left) without end of stream.
    PublisherDied,
    /// Nothing arrived within the idle timeout.
    IdleTimeout,
}

/// A latency distribution in brief, nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
    /// Samples recorded.
    pub count: u64,
}

/// The transport side of a live report (`stream.transport`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TransportSection {
    /// Topic.
    pub topic: String,
    /// Waiting mode.
    pub wait: WaitMode,
    /// The evaluator saw every sample of both streams from the first to the end of stream:
    /// end reason `end_of_stream`, nothing lost, nothing missed before it joined, and no producer
    /// interrupted (the same as `stream.complete`).
    pub complete: bool,
    /// Why the stream ended.
    pub end_reason: EndReason,
    /// Reference stream: received, lost, missed before join, rejected by reason.
    pub reference: StreamValidator,
    /// Estimate stream.
    pub estimate: StreamValidator,
    /// Wall time from the first sample to the end, seconds.
    pub duration_s: f64,
    /// Transport latency (publish → receive): `timing.transport` in brief.
    pub transport_latency_ns: LatencySummary,
    /// The latency distributions; serialized at the top level of the report as `timing`.
    #[serde(skip)]
    pub timing: Option<TimingSection>,
    /// Health episodes and counts; serialized at the top level as `health`.
    #[serde(skip)]
    pub health: Option<super::HealthSection>,
    /// The estimator's self-assessment against the measured error; top level
    /// `failure_awareness` (`null` without confidence or without a reference).
    #[serde(skip)]
    pub failure_awareness: Option<super::FailureAwareness>,
}

/// What part of one live stream the evaluator scored, and what it never saw
/// (`stream.coverage.reference`, `stream.coverage.estimate`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StreamCoverage {
    /// Stamp span of the accepted samples, seconds (summed over the segments between resets).
    pub seconds_scored: f64,
    /// Samples accepted (scored).
    pub samples_scored: u64,
    /// Samples the producer sent before the evaluator joined.
    pub missed_before_join: u64,
    /// About how much stream time those were, seconds, at the mean period of the scored samples
    /// (`null` when fewer than two samples were scored).
    pub missed_before_join_s: Option<f64>,
    /// Samples lost in transport (gaps in the sequence numbers after the first one seen).
    pub lost: u64,
    /// About how much stream time those were, seconds (as `missed_before_join_s`).
    pub lost_s: Option<f64>,
    /// Samples received but rejected by validation.
    pub rejected: u64,
    /// The stream's end of stream arrived.
    pub ended: bool,
}

impl StreamCoverage {
    /// From a stream's validator counts and the stamp span of its accepted samples.
    pub fn of(v: &StreamValidator, span_ns: i64) -> Self {
        let seconds_scored = span_ns.max(0) as f64 * 1e-9;
        let period_s = (v.accepted >= 2 && span_ns > 0).then(|| seconds_scored / (v.accepted - 1) as f64);
        Self {
            seconds_scored,
            samples_scored: v.accepted,
            missed_before_join: v.missed_before_join,
            missed_before_join_s: period_s.map(|p| p * v.missed_before_join as f64),
            lost: v.lost,
            lost_s: period_s.map(|p| p * v.lost as f64),
            rejected: v.rejected.total(),
            ended: v.ended,
        }
    }
}

/// Coverage of both live streams (`stream.coverage`).
pub type Coverage = PerStream<StreamCoverage>;

/// What the streaming engine did and how exact each statistic is (METRICS.md section 7).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StreamSection {
    /// Transport counts (`null` until the live evaluator sets them).
    pub transport: Option<TransportSection>,
    /// The evaluator saw every sample of both streams from the first to the end of stream
    /// ([`TransportSection::complete`]; `null` until the live evaluator sets it).
    pub complete: Option<bool>,
    /// Why the stream ended ([`TransportSection::end_reason`]; `null` until the live evaluator
    /// sets it).
    pub end_reason: Option<EndReason>,
    /// Samples rejected by validation, by reason, both streams together (each stream's are in
    /// `stream.transport.<stream>.rejected`; `null` until the live evaluator sets it).
    pub rejected: Option<RejectCounts>,
    /// What part of each stream was scored and what is missing (`null` until the live evaluator
    /// sets it).
    pub coverage: Option<Coverage>,
    /// Which trajectory the association walked: always `estimate` (see `walk_note`).
    #[serde(deserialize_with = "names::trajectory")]
    pub walked: Name,
    /// When walking the estimate can differ from the batch rule.
    pub walk_note: Cow<'static, str>,
    /// Samples received per stream (including ignored ones).
    pub received: PerStream,
    /// Samples ignored: stamp earlier than the previous sample of the same stream without a
    /// reset, or pushed after the stream's end without a reset.
    pub ignored: PerStream,
    /// Consecutive samples with equal stamps (kept for APE/RPE, the first used for the spline).
    pub duplicate_stamps: PerStream,
    /// Matched pairs.
    pub matched: u64,
    /// Unmatched estimate samples by reason.
    pub unmatched_by_reason: StreamUnmatched,
    /// Estimate samples decided early, with the reference received so far, because a stream
    /// was reset.
    pub decided_at_reset: u64,
    /// Largest number of estimate samples waiting at once.
    pub max_pending_estimates: u64,
    /// Largest number of reference samples held at once.
    pub max_reference_window: u64,
    /// Losses to bounded buffers.
    pub overflow: StreamOverflow,
    /// The RPE delta spans more matched pairs than the RPE window holds (all-pairs frames), so
    /// pairs could not be formed (`overflow.rpe_starts_lost_to_window` counts them).
    pub rpe_delta_exceeds_window: bool,
    /// Knot states dropped because their knot index went backwards (after a reset).
    pub knots_out_of_order: PerStream,
    /// Resets (new segments) per stream.
    pub resets: PerStream,
    /// Buffer capacities.
    pub capacities: StreamCapacities,
    /// Statistics equal to the batch values (METRICS.md section 7 tolerances).
    pub exact: Vec<Cow<'static, str>>,
    /// Statistics under the running (online) alignment or scale.
    pub online: Vec<Cow<'static, str>>,
    /// Statistics from bounded histograms or grid counters.
    pub binned: Vec<Cow<'static, str>>,
    /// What could not be computed, and deliberate differences from batch that apply here.
    pub notes: Vec<String>,
}
