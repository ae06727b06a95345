//! The evaluation report: the JSON schema `posegauge.report/1` (a contract scripts rely on) and
//! its readable summary.

use crate::align::Alignment;
use crate::associate::{AssociationMethod, Unmatched};
use crate::drift::{KittiDrift, RpgLength};
use crate::eval::RobustnessAlign;
use crate::relative::DeltaUnit;
use crate::robustness::{AngularFrame, Thresholds};
use crate::stats::ErrorStats;
use crate::validate::StreamValidator;
use posegauge_shared::spline::SplineKind;
use posegauge_shared::timing::SeriesSummary;
use posegauge_shared::{Hint, Trajectory};
use serde::Serialize;
use std::fmt::Write as _;

/// Schema name and version of the report.
pub const SCHEMA: &str = "posegauge.report/1";

/// The whole report.
///
/// Serialized with every field below in this order, then `timing` (the live evaluator's latency
/// histograms, [`Report::timing`]; `null` for `posegauge eval`).
#[derive(Debug, Clone)]
pub struct Report {
    /// Always [`SCHEMA`].
    pub schema: &'static str,
    /// Which method ran on which sequence (set by the caller; empty from [`crate::eval::evaluate`]).
    pub run: RunSection,
    /// Time association.
    pub association: AssociationSection,
    /// Alignment applied for APE and RPE.
    pub alignment: Alignment,
    /// Absolute pose error.
    pub ape: ApeSection,
    /// Relative pose error.
    pub rpe: RpeSection,
    /// KITTI segment drift (`null` unless asked for).
    pub kitti: Option<KittiDrift>,
    /// rpg sub-trajectory relative errors (`null` unless asked for).
    pub rpg: Option<Vec<RpgLength>>,
    /// SubT-MRS robustness (`null` without stamps).
    pub robustness: Option<RobustnessSection>,
    /// Motion statistics (`null` without stamps).
    pub motion: Option<MotionSection>,
    /// What the readers counted.
    pub input: InputSection,
    /// Streaming bookkeeping and which statistics are exact (`null` for `posegauge eval`).
    pub stream: Option<StreamSection>,
    /// Why `robustness` is `None`, and the flag that fixes it; serialized in place of the
    /// section as `robustness: {"computed": false, "reason": …, "fix": …}`.
    pub robustness_not_computed: Option<RobustnessNotComputed>,
    /// Likely mistakes in the input (the readers' hints, prefixed with the file, and the
    /// evaluation's own checks, [`crate::eval`]); never a change of any number. Top-level
    /// `warnings: [{"code": …, "message": …}]`, serialized after `failure_awareness`.
    pub warnings: Vec<Hint>,
}

impl Report {
    /// The live evaluator's latency histograms in brief (`None` for `posegauge eval`).
    pub fn timing(&self) -> Option<&TimingSection> {
        self.stream.as_ref()?.transport.as_ref()?.timing.as_ref()
    }

    /// The live evaluator's health section (`None` for `posegauge eval`).
    pub fn health(&self) -> Option<&crate::health::HealthSection> {
        self.stream.as_ref()?.transport.as_ref()?.health.as_ref()
    }

    /// The live evaluator's failure-awareness section.
    pub fn failure_awareness(&self) -> Option<&crate::health::FailureAwareness> {
        self.stream.as_ref()?.transport.as_ref()?.failure_awareness.as_ref()
    }
}

// Written out instead of derived so that `timing` is a top-level key, `null` in a batch report,
// although only the live evaluator (in `stream.transport`) holds it: the report's constructors
// stay as they are. The destructuring is exhaustive: a new field does not compile until it is
// serialized here.
impl Serialize for Report {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct as _;
        let Report {
            schema,
            run,
            association,
            alignment,
            ape,
            rpe,
            kitti,
            rpg,
            robustness,
            motion,
            input,
            stream,
            robustness_not_computed,
            warnings,
        } = self;
        let mut out = serializer.serialize_struct("Report", 16)?;
        out.serialize_field("schema", schema)?;
        out.serialize_field("run", run)?;
        out.serialize_field("association", association)?;
        out.serialize_field("alignment", alignment)?;
        out.serialize_field("ape", ape)?;
        out.serialize_field("rpe", rpe)?;
        out.serialize_field("kitti", kitti)?;
        out.serialize_field("rpg", rpg)?;
        match (robustness, robustness_not_computed) {
            (Some(section), _) => out.serialize_field("robustness", &ComputedRobustness { computed: true, section })?,
            (None, Some(why)) => out.serialize_field("robustness", why)?,
            (None, None) => out.serialize_field("robustness", &None::<()>)?,
        }
        out.serialize_field("motion", motion)?;
        out.serialize_field("input", input)?;
        out.serialize_field("stream", stream)?;
        out.serialize_field("timing", &self.timing())?;
        out.serialize_field("health", &self.health())?;
        out.serialize_field("failure_awareness", &self.failure_awareness())?;
        let warnings: Vec<WarningJson<'_>> =
            warnings.iter().map(|h| WarningJson { code: h.code, message: &h.message }).collect();
        out.serialize_field("warnings", &warnings)?;
        out.end()
    }
}

/// A computed robustness section in JSON: `"computed": true` first, then the section.
#[derive(Serialize)]
struct ComputedRobustness<'a> {
    computed: bool,
    #[serde(flatten)]
    section: &'a RobustnessSection,
}

/// One `warnings[]` entry.
#[derive(Serialize)]
struct WarningJson<'a> {
    code: &'a str,
    message: &'a str,
}

/// `robustness` when it could not be computed: `{"computed": false, "reason": …, "fix": …}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustnessNotComputed {
    /// Always `false`.
    pub computed: bool,
    /// Why (no stamps, no reference velocity, …).
    pub reason: String,
    /// What to change (a flag with its value), when something can be changed.
    pub fix: Option<String>,
}

impl RobustnessNotComputed {
    /// Not computed for `reason`; `fix` says what to change.
    pub fn new(reason: impl Into<String>, fix: Option<String>) -> Self {
        Self { computed: false, reason: reason.into(), fix }
    }
}

/// The two world frames look apart (METRICS-like contract, see [`crate::eval::FRAME_WARN_ROTATION_DEG`]):
/// `robustness.frame_warning` with `--robustness-align none`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameWarning {
    /// Rotation angle of the alignment that takes the estimate into the reference frame, degrees.
    pub rotation_deg: f64,
    /// How far that alignment moves the estimate's centroid, metres (`null` live: the running
    /// alignment gives no translation).
    pub translation_m: Option<f64>,
    /// For a person, naming the flag.
    pub message: String,
}

/// What was evaluated (`run`): the names a leaderboard groups by (`posegauge table`) and the sources.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct RunSection {
    /// The estimator (`--method`; by default the estimate file's stem, or the topic when live).
    pub method: String,
    /// The sequence (`--sequence`; by default the reference file's parent folder, or the topic when live).
    pub sequence: String,
    /// The reference as given (a path, a bag with its topic, or the live topic).
    pub reference: Option<String>,
    /// The estimate as given.
    pub estimate: Option<String>,
}

/// One latency distribution of the live report (`timing.<name>`), nanoseconds. The percentiles,
/// `max` and `mean` are `null` when nothing was recorded; every value is HdrHistogram's, to within
/// 0.1 % (3 significant digits, range 1 ns … 60 s).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeriesStats {
    /// Always `ns`.
    pub unit: &'static str,
    /// From which instant to which.
    pub measures: &'static str,
    /// Median.
    pub p50: Option<u64>,
    /// 90th percentile.
    pub p90: Option<u64>,
    /// 99th percentile.
    pub p99: Option<u64>,
    /// 99.9th percentile.
    pub p999: Option<u64>,
    /// Largest.
    pub max: Option<u64>,
    /// Mean.
    pub mean: Option<f64>,
    /// Values recorded (synthetic ones included, see `synthetic`).
    pub count: u64,
    /// Samples that gave no value (no usable publish time, or a time before the previous one).
    pub skipped: u64,
    /// Values above 60 s, recorded as 60 s.
    pub saturated: u64,
    /// Values added for coordinated omission (only series that correct for it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub synthetic: Option<u64>,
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
    pub fn of(s: &SeriesSummary, measures: &'static str) -> Self {
        Self {
            unit: "ns",
            measures,
            p50: s.p50,
            p90: s.p90,
            p99: s.p99,
            p999: s.p999,
            max: s.max,
            mean: s.mean,
            count: s.count,
            skipped: s.skipped,
            saturated: s.saturated,
            synthetic: None,
            comparable: None,
            not_comparable: None,
            note: None,
        }
    }
}

/// The live evaluator's latency distributions (`timing`), each recorded per sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

/// A count per stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PerStream {
    /// Reference stream.
    pub reference: u64,
    /// Estimate stream.
    pub estimate: u64,
}

/// Estimate samples the stream could not match, by reason (the batch reasons, then the stream's
/// own: samples it had to give up because a bounded buffer overflowed).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WaitMode {
    /// Sleep until notified (no CPU while idle).
    Event,
    /// Busy-poll (lowest latency; keep it on its own core).
    Spin,
}

/// Why a live stream ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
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
#[derive(Debug, Clone, Serialize)]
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
    pub health: Option<crate::health::HealthSection>,
    /// The estimator's self-assessment against the measured error; top level
    /// `failure_awareness` (`null` without confidence or without a reference).
    #[serde(skip)]
    pub failure_awareness: Option<crate::health::FailureAwareness>,
}

/// What part of one live stream the evaluator scored, and what it never saw
/// (`stream.coverage.reference`, `stream.coverage.estimate`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Coverage {
    /// Reference stream.
    pub reference: StreamCoverage,
    /// Estimate stream.
    pub estimate: StreamCoverage,
}

/// What the streaming engine did and how exact each statistic is (METRICS.md section 7).
#[derive(Debug, Clone, Serialize)]
pub struct StreamSection {
    /// Transport counts (`null` until the live evaluator sets them).
    pub transport: Option<TransportSection>,
    /// The evaluator saw every sample of both streams from the first to the end of stream
    /// ([`TransportSection::complete`]; `null` until the live evaluator sets it).
    pub complete: Option<bool>,
    /// What part of each stream was scored and what is missing (`null` until the live evaluator
    /// sets it).
    pub coverage: Option<Coverage>,
    /// Which trajectory the association walked: always `estimate` (see `walk_note`).
    pub walked: &'static str,
    /// When walking the estimate can differ from the batch rule.
    pub walk_note: &'static str,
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
    pub exact: Vec<&'static str>,
    /// Statistics under the running (online) alignment or scale.
    pub online: Vec<&'static str>,
    /// Statistics from bounded histograms or grid counters.
    pub binned: Vec<&'static str>,
    /// What could not be computed, and deliberate differences from batch that apply here.
    pub notes: Vec<String>,
}

/// Association counts.
#[derive(Debug, Clone, Serialize)]
pub struct AssociationSection {
    /// Method.
    pub method: AssociationMethod,
    /// Max |Δt|, s.
    pub max_dt_s: f64,
    /// Max bracket for interpolation, s.
    pub max_gap_s: f64,
    /// Offset added to estimate stamps, s.
    pub t_offset_s: f64,
    /// `--t-start`: only poses from this many seconds after the reference's first stamp were
    /// evaluated (`null`: from the start).
    pub t_start_s: Option<f64>,
    /// `--t-end`: only poses up to this many seconds after the reference's first stamp (`null`:
    /// to the end).
    pub t_end_s: Option<f64>,
    /// Reference poses read (in the `t_start_s`…`t_end_s` window when one is set).
    pub reference_poses: u64,
    /// Estimate poses read.
    pub estimate_poses: u64,
    /// Matched pairs.
    pub matched: u64,
    /// Unmatched estimate poses.
    pub unmatched: u64,
    /// Unmatched estimate poses by reason.
    pub unmatched_by_reason: Unmatched,
    /// Which trajectory evo's rule walked (the shorter one).
    pub walked: &'static str,
}

/// APE section.
#[derive(Debug, Clone, Serialize)]
pub struct ApeSection {
    /// Translation error, m.
    pub translation_m: Option<ErrorStats>,
    /// Rotation error, deg.
    pub rotation_deg: Option<ErrorStats>,
    /// The aligned SSE from the alignment's sufficient statistics (equals `translation_m.sse` up
    /// to rounding; what a bounded stream reports).
    pub translation_sse_closed_form: Option<f64>,
}

/// RPE section.
#[derive(Debug, Clone, Serialize)]
pub struct RpeSection {
    /// Delta.
    pub delta: f64,
    /// Unit of delta.
    pub delta_unit: DeltaUnit,
    /// Every start index.
    pub all_pairs: bool,
    /// Trajectory the pairs were chosen on.
    pub pairs_from: &'static str,
    /// Translation error, m.
    pub translation_m: Option<ErrorStats>,
    /// Rotation error, deg.
    pub rotation_deg: Option<ErrorStats>,
}

/// The F-score curve against `x = exp(−κτ)`.
#[derive(Debug, Clone, Serialize)]
pub struct Curve {
    /// Thresholds τ (m/s for `f_p`, rad/s for `f_r`).
    pub tau: Vec<f64>,
    /// `exp(−κτ)`.
    pub x: Vec<f64>,
    /// F-score of linear velocity errors.
    pub f_p: Vec<f64>,
    /// F-score of angular velocity errors.
    pub f_r: Vec<f64>,
}

/// Spline name in the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SplineName {
    /// Cumulative B-spline on SE(3).
    Se3,
    /// Separate R³ and SO(3) splines.
    Split,
}

impl From<SplineKind> for SplineName {
    fn from(k: SplineKind) -> Self {
        match k {
            SplineKind::Se3 => SplineName::Se3,
            SplineKind::Split => SplineName::Split,
        }
    }
}

/// Robustness section.
#[derive(Debug, Clone, Serialize)]
pub struct RobustnessSection {
    /// Linear robustness `R_p`.
    pub r_p: f64,
    /// Angular robustness `R_r`.
    pub r_r: f64,
    /// `closed_form` or `discrete`.
    pub method: &'static str,
    /// The discrete sweep, when used.
    pub thresholds: Option<Thresholds>,
    /// `|G|`.
    pub reference_samples: u64,
    /// Estimate knots with a valid velocity.
    pub estimate_samples: u64,
    /// `|E|`.
    pub matched_samples: u64,
    /// Estimate knots without a reference velocity.
    pub unverifiable_estimate_samples: u64,
    /// Knot spacing, s.
    pub knot_spacing_s: f64,
    /// Max bridged gap, s.
    pub knot_max_gap_s: f64,
    /// Spline kind.
    pub spline: SplineName,
    /// Angular velocity frame.
    pub angular_frame: AngularFrame,
    /// Robustness alignment.
    pub align: RobustnessAlign,
    /// κ.
    pub kappa: f64,
    /// Linear velocity errors over E, m/s.
    pub linear_error_m_per_s: Option<ErrorStats>,
    /// Angular velocity errors over E, rad/s.
    pub angular_error_rad_per_s: Option<ErrorStats>,
    /// F-score curve.
    pub curve: Curve,
    /// With `--robustness-align none`: the world frames look apart, so the world-frame velocities
    /// compared are rotated against each other (`null` when they do not, or another alignment ran).
    pub frame_warning: Option<FrameWarning>,
}

/// Motion statistics of one trajectory (from the spline at the knots).
#[derive(Debug, Clone, Serialize)]
pub struct Motion {
    /// Last stamp − first stamp, s.
    pub duration_s: f64,
    /// Sum of distances between consecutive positions, m.
    pub length_m: f64,
    /// Knots with a valid spline state.
    pub knots: u64,
    /// Largest speed, m/s.
    pub max_speed_m_per_s: Option<f64>,
    /// 95th percentile speed, m/s.
    pub p95_speed_m_per_s: Option<f64>,
    /// Mean speed, m/s.
    pub mean_speed_m_per_s: Option<f64>,
    /// Largest angular rate, deg/s.
    pub max_angular_rate_deg_per_s: Option<f64>,
    /// 95th percentile angular rate, deg/s.
    pub p95_angular_rate_deg_per_s: Option<f64>,
    /// Largest linear acceleration, m/s².
    pub max_acceleration_m_per_s2: Option<f64>,
    /// 95th percentile linear acceleration, m/s².
    pub p95_acceleration_m_per_s2: Option<f64>,
}

/// Motion of both trajectories.
#[derive(Debug, Clone, Serialize)]
pub struct MotionSection {
    /// Reference.
    pub reference: Motion,
    /// Estimate.
    pub estimate: Motion,
}

/// Reader counts of one file.
#[derive(Debug, Clone, Serialize)]
pub struct InputCounts {
    /// Quaternions off unit norm by more than 1e-3.
    pub quaternion_norm_warnings: u64,
    /// Largest quaternion norm error.
    pub max_quaternion_norm_error: f64,
    /// Consecutive equal stamps, as `[line, line]`.
    pub duplicate_stamps: Vec<(u64, u64)>,
    /// Sorted on request.
    pub sorted: bool,
}

/// Reader counts of both files.
#[derive(Debug, Clone, Serialize)]
pub struct InputSection {
    /// Reference file.
    pub reference: InputCounts,
    /// Estimate file.
    pub estimate: InputCounts,
}

impl InputSection {
    /// From two trajectories.
    pub fn of(reference: &Trajectory, est: &Trajectory) -> Self {
        let c = |t: &Trajectory| InputCounts {
            quaternion_norm_warnings: t.input.quaternion_norm_warnings,
            max_quaternion_norm_error: t.input.max_quaternion_norm_error,
            duplicate_stamps: t.input.duplicate_stamps.clone(),
            sorted: t.input.sorted,
        };
        Self { reference: c(reference), estimate: c(est) }
    }
}

/// One statistics line; `binned`: the median is a live report's histogram value (printed `~`,
/// marked "binned"), not the batch's exact one.
fn stats_line(out: &mut String, name: &str, unit: &str, s: &Option<ErrorStats>, binned: bool) {
    match s {
        Some(s) => {
            let _ = writeln!(
                out,
                "  {name:<16} rmse {:.6} {unit}  mean {:.6}  median {}  std {:.6}  min {:.6}  max {:.6}  (n = {})",
                s.rmse,
                s.mean,
                s.median.map_or("-".to_string(), |m| if binned {
                    format!("~{m:.6} (binned)")
                } else {
                    format!("{m:.6}")
                }),
                s.std,
                s.min,
                s.max,
                s.count
            );
        }
        None => {
            let _ = writeln!(out, "  {name:<16} no samples");
        }
    }
}

fn us(v: Option<u64>) -> String {
    v.map_or("-".to_string(), |v| format!("{:.1}", v as f64 / 1e3))
}

fn timing_lines(out: &mut String, t: &TimingSection) {
    for (i, (name, s)) in t.series().into_iter().enumerate() {
        let head = if i == 0 { "timing" } else { "" };
        if s.comparable == Some(false) {
            let _ = writeln!(
                out,
                "{head:<12} {name:<23} clocks not comparable ({} samples)",
                s.not_comparable.unwrap_or(0)
            );
            continue;
        }
        let _ = writeln!(
            out,
            "{head:<12} {name:<23} p50 {} us  p90 {}  p99 {}  p99.9 {}  max {} us  (n = {}{})",
            us(s.p50),
            us(s.p90),
            us(s.p99),
            us(s.p999),
            us(s.max),
            s.count,
            s.synthetic.filter(|&n| n > 0).map_or(String::new(), |n| format!(", {n} synthetic"))
        );
    }
}

impl Report {
    /// The line a live report's summary leads with when the run is not whole (cut short, joined
    /// late, samples lost): what happened and what is missing, in samples and seconds. `None`
    /// for a complete live run and for `posegauge eval`.
    pub fn incomplete_line(&self) -> Option<String> {
        let st = self.stream.as_ref()?;
        let t = st.transport.as_ref()?;
        if t.complete {
            return None;
        }
        let c = st.coverage.unwrap_or_default();
        let streams = [("reference", &c.reference), ("estimate", &c.estimate)];
        let counted = |f: fn(&StreamCoverage) -> (u64, Option<f64>)| -> Option<String> {
            let items: Vec<String> = streams
                .iter()
                .filter_map(|(name, s)| {
                    let (n, secs) = f(s);
                    (n > 0).then(|| {
                        format!("{n} {name} samples{}", secs.map_or(String::new(), |s| format!(" (about {s:.1} s)")))
                    })
                })
                .collect();
            (!items.is_empty()).then(|| items.join(" and "))
        };
        let mut parts = Vec::new();
        if let Some(missed) = counted(|s| (s.missed_before_join, s.missed_before_join_s)) {
            parts.push(format!("the evaluator joined late and missed {missed}"));
        }
        if let Some(lost) = counted(|s| (s.lost, s.lost_s)) {
            parts.push(format!("lost {lost} in transport"));
        }
        parts.push(format!(
            "scored {:.1} s of the reference ({} samples) and {:.1} s of the estimate ({} samples); the metrics cover only that",
            c.reference.seconds_scored, c.reference.samples_scored, c.estimate.seconds_scored, c.estimate.samples_scored
        ));
        let head = match t.end_reason {
            EndReason::EndOfStream => "PARTIAL RUN",
            EndReason::Interrupted => {
                "INTERRUPTED: this evaluator was stopped (SIGINT/SIGTERM) before the end of stream"
            }
            EndReason::PublisherInterrupted => {
                "INTERRUPTED UPSTREAM: the publisher was stopped (SIGINT/SIGTERM) and ended its stream early"
            }
            EndReason::PublisherDied => "PUBLISHER DIED: a producer vanished without sending its end of stream",
            EndReason::IdleTimeout => "IDLE TIMEOUT: nothing arrived within --idle-timeout and the stream did not end",
        };
        let sep = if t.end_reason == EndReason::EndOfStream { ": " } else { "; " };
        Some(format!("{head}{sep}{}", parts.join("; ")))
    }

    /// The readable summary printed on stdout.
    pub fn summary(&self) -> String {
        let mut o = String::new();
        if let Some(line) = self.incomplete_line() {
            let _ = writeln!(o, "{line}");
        }
        if !self.run.method.is_empty() || !self.run.sequence.is_empty() {
            let _ = writeln!(o, "run          {} on {}", self.run.method, self.run.sequence);
        }
        let a = &self.association;
        let u = &a.unmatched_by_reason;
        let method = match a.method {
            AssociationMethod::Nearest => "nearest stamp",
            AssociationMethod::Interpolate => "interpolated reference",
            AssociationMethod::Index => "by line index",
        };
        let _ = writeln!(
            o,
            "association  {method}: {} reference poses, {} estimate poses, {} matched, {} unmatched{}",
            a.reference_poses,
            a.estimate_poses,
            a.matched,
            a.unmatched,
            match (a.t_start_s, a.t_end_s) {
                (None, None) => String::new(),
                (from, to) => format!(
                    " (only {} s to {} s after the reference's first stamp)",
                    from.unwrap_or(0.0),
                    to.map_or("its end".to_string(), |t| t.to_string())
                ),
            }
        );
        if a.unmatched > 0 {
            let _ = match a.method {
                AssociationMethod::Interpolate => writeln!(
                    o,
                    "             unmatched: {} before the reference, {} after it, {} in reference gaps wider than max-gap {} s",
                    u.before_reference, u.after_reference, u.reference_gap, a.max_gap_s
                ),
                _ => writeln!(
                    o,
                    "             unmatched: {} before the reference, {} after it, {} in reference gaps (poses more than max-gap {} s apart), {} with no reference pose within max-dt {} s, {} not nearest",
                    u.before_reference,
                    u.after_reference,
                    u.reference_gap,
                    a.max_gap_s,
                    u.no_reference_within_max_dt,
                    a.max_dt_s,
                    u.not_nearest
                ),
            };
        }
        let al = &self.alignment;
        let _ = writeln!(
            o,
            "alignment    {} on {} pairs: scale {:.9}, translation [{:.6}, {:.6}, {:.6}] m",
            al.method.name(),
            al.fitted_pairs,
            al.scale,
            al.translation.x,
            al.translation.y,
            al.translation.z
        );
        if let Some(h) = self.health() {
            let raised: Vec<String> = h
                .summary
                .rules
                .iter()
                .filter(|r| r.warn > 0)
                .map(|r| {
                    format!(
                        "{} {}×{}",
                        r.rule,
                        r.warn,
                        if r.error > 0 { format!(" ({} error)", r.error) } else { String::new() }
                    )
                })
                .collect();
            let _ = writeln!(
                o,
                "health       {} (max {}): {}",
                h.summary.final_level.to_uppercase(),
                h.summary.max_level,
                if raised.is_empty() { "no alarm".to_string() } else { raised.join(", ") }
            );
        }
        if let Some(f) = self.failure_awareness() {
            let _ = writeln!(
                o,
                "awareness    {} degradation(s), {} missed, {} false self-alarm(s), confidence drop {} after onset, confidence/drift correlation {}",
                f.degradations.len(),
                f.missed_failures,
                f.false_self_alarms,
                f.detection_delay_s.map_or("-".into(), |d| format!("{d:.2} s")),
                f.confidence_error_correlation.map_or("-".into(), |r| format!("{r:.2}"))
            );
        }
        let binned = |key: &str| self.stream.as_ref().is_some_and(|st| st.binned.contains(&key));
        let _ = writeln!(o, "APE");
        stats_line(&mut o, "translation", "m", &self.ape.translation_m, binned("ape.translation_m.median"));
        stats_line(&mut o, "rotation", "deg", &self.ape.rotation_deg, binned("ape.rotation_deg.median"));
        let r = &self.rpe;
        let _ = writeln!(
            o,
            "RPE          delta {} {} ({}, pairs from the {})",
            r.delta,
            r.delta_unit.name(),
            if r.all_pairs { "all pairs" } else { "consecutive" },
            r.pairs_from
        );
        stats_line(&mut o, "translation", "m", &r.translation_m, binned("rpe.translation_m.median"));
        stats_line(&mut o, "rotation", "deg", &r.rotation_deg, binned("rpe.rotation_deg.median"));
        if let Some(k) = &self.kitti {
            match (k.t_err_percent, k.r_err_deg_per_100m) {
                (Some(t), Some(rr)) => {
                    let _ = writeln!(
                        o,
                        "KITTI drift  t_err {t:.4} %  r_err {rr:.4} deg/100 m over {} segments of 100-800 m",
                        k.segments
                    );
                }
                _ => {
                    let _ = writeln!(o, "KITTI drift  no segment: the reference path is shorter than 100 m");
                }
            }
        }
        for l in self.rpg.iter().flatten() {
            if let (Some(t), Some(r)) = (&l.translation_percent, &l.rotation_deg) {
                let _ = writeln!(
                    o,
                    "rpg {:>5} m   translation mean {:.4} %  rotation mean {:.4} deg  (n = {})",
                    l.length_m, t.mean, r.mean, t.count
                );
            }
        }
        match (&self.robustness, &self.robustness_not_computed) {
            (Some(rb), _) => {
                let _ = writeln!(
                    o,
                    "robustness   R_p {:.6}  R_r {:.6}  ({}, {} spline, {} angular velocity, knots every {} s; |G| {} reference velocity samples, |E| {} matched by the estimate, {} estimate knots unverifiable)",
                    rb.r_p,
                    rb.r_r,
                    if rb.method == "closed_form" { "closed form" } else { rb.method },
                    match rb.spline {
                        SplineName::Se3 => "SE(3)",
                        SplineName::Split => "split R3 x SO(3)",
                    },
                    match rb.angular_frame {
                        AngularFrame::World => "world-frame",
                        AngularFrame::Body => "body-frame",
                    },
                    rb.knot_spacing_s,
                    rb.reference_samples,
                    rb.matched_samples,
                    rb.unverifiable_estimate_samples
                );
                if let Some(fw) = &rb.frame_warning {
                    let _ = writeln!(o, "             warning: {}", fw.message);
                }
            }
            (None, Some(why)) => {
                let _ = match &why.fix {
                    Some(fix) => writeln!(o, "robustness   not computed: {}; {fix}", why.reason),
                    None => writeln!(o, "robustness   not computed: {}", why.reason),
                };
            }
            (None, None) => {
                let _ = writeln!(o, "robustness   not computed");
            }
        }
        if let Some(m) = &self.motion {
            for (name, t) in [("reference", &m.reference), ("estimate", &m.estimate)] {
                let _ = writeln!(
                    o,
                    "motion       {name:<9} {:.3} s, {:.3} m, max speed {} m/s, max angular rate {} deg/s",
                    t.duration_s,
                    t.length_m,
                    t.max_speed_m_per_s.map_or("-".into(), |v| format!("{v:.3}")),
                    t.max_angular_rate_deg_per_s.map_or("-".into(), |v| format!("{v:.1}"))
                );
            }
        }
        if let Some(st) = &self.stream {
            let lost =
                st.unmatched_by_reason.lost_to_reference_window + st.unmatched_by_reason.dropped_pending_overflow;
            // Missed before join and lost in transport first: "0 lost to buffers" alone would
            // read as "nothing lost".
            let c = st.coverage.unwrap_or_default();
            let _ = writeln!(
                o,
                "stream       {} reference / {} estimate samples received ({} missed before join, {} lost in transport), {} resets, {} estimate samples lost to buffers, {} RPE starts lost to the window",
                st.received.reference,
                st.received.estimate,
                c.reference.missed_before_join + c.estimate.missed_before_join,
                c.reference.lost + c.estimate.lost,
                st.resets.reference + st.resets.estimate,
                lost,
                st.overflow.rpe_starts_lost_to_window
            );
            for note in &st.notes {
                let _ = writeln!(o, "             {note}");
            }
            if !st.binned.is_empty() {
                let _ = writeln!(
                    o,
                    "             binned, within half a histogram bin ({:.1} %) of the batch value, not equal to it: {}",
                    50.0 * st.capacities.histogram_relative_bin_width,
                    st.binned.join(", ")
                );
            }
        }
        if let Some(t) = self.timing() {
            timing_lines(&mut o, t);
        }
        // The frame warning is printed with the robustness line.
        for w in self.warnings.iter().filter(|w| w.code != "robustness_frames_apart") {
            let _ = writeln!(o, "warning      {}", w.message);
        }
        for (name, c) in [("reference", &self.input.reference), ("estimate", &self.input.estimate)] {
            if c.quaternion_norm_warnings > 0 || !c.duplicate_stamps.is_empty() || c.sorted {
                let _ = writeln!(
                    o,
                    "input        {name}: {} quaternions off unit norm by > 1e-3, {} duplicate stamps{}{}",
                    c.quaternion_norm_warnings,
                    c.duplicate_stamps.len(),
                    c.duplicate_stamps.first().map_or(String::new(), |(a, b)| format!(" (first at lines {a} and {b})")),
                    if c.sorted { ", sorted by stamp" } else { "" }
                );
            }
        }
        o
    }
}
