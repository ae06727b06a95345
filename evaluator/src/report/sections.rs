//! The batch sections of the report: what ran on what, association, APE, RPE, robustness,
//! motion and the readers' counts (the live evaluator fills the same ones).

use super::PerStream;
use crate::associate::{AssociationMethod, Unmatched};
use crate::names::{self, Name};
use crate::offset::OffsetEstimate;
use crate::options::DeltaUnit;
use crate::options::RobustnessAlign;
use crate::robustness::{AngularFrame, Thresholds};
use crate::stats::ErrorStats;
use posegauge_shared::Trajectory;
use posegauge_shared::spline::SplineKind;
use serde::{Deserialize, Serialize};

/// `robustness` when it could not be computed: `{"computed": false, "reason": …, "fix": …}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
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

/// Association counts.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AssociationSection {
    /// Method.
    pub method: AssociationMethod,
    /// Max |Δt|, s.
    pub max_dt_s: f64,
    /// Max bracket for interpolation, s.
    pub max_gap_s: f64,
    /// Offset added to estimate stamps, s (with `--t-offset auto`, the one estimated).
    pub t_offset_s: f64,
    /// `--t-offset auto`: how the offset was found and how sure it is (`null` otherwise).
    #[serde(default)]
    pub t_offset_estimate: Option<OffsetEstimate>,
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
    #[serde(deserialize_with = "names::trajectory")]
    pub walked: Name,
}

/// APE section.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RpeSection {
    /// Delta.
    pub delta: f64,
    /// Unit of delta.
    pub delta_unit: DeltaUnit,
    /// Every start index.
    pub all_pairs: bool,
    /// Trajectory the pairs were chosen on.
    #[serde(deserialize_with = "names::trajectory")]
    pub pairs_from: Name,
    /// Translation error, m.
    pub translation_m: Option<ErrorStats>,
    /// Rotation error, deg.
    pub rotation_deg: Option<ErrorStats>,
}

/// The F-score curve against `x = exp(−κτ)`.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobustnessSection {
    /// Linear robustness `R_p`.
    pub r_p: f64,
    /// Angular robustness `R_r`.
    pub r_r: f64,
    /// `closed_form` or `discrete`.
    #[serde(deserialize_with = "names::robustness_method")]
    pub method: Name,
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
#[derive(Debug, Clone, Serialize, Deserialize)]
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
pub type MotionSection = PerStream<Motion>;

/// Reader counts of one file (all zero for a stream, which has no file).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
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
pub type InputSection = PerStream<InputCounts>;

impl InputCounts {
    /// What the reader counted in `t`.
    pub fn of(t: &Trajectory) -> Self {
        Self {
            quaternion_norm_warnings: t.input.quaternion_norm_warnings,
            max_quaternion_norm_error: t.input.max_quaternion_norm_error,
            duplicate_stamps: t.input.duplicate_stamps.clone(),
            sorted: t.input.sorted,
        }
    }
}

/// One band of the scorer's area: `h = exp(−10τ)`, the F-scores there, and the band's width.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SubtThreshold {
    /// Exponent `τ` (accumulated in binary64 as the script does: 0.05, 0.15000000000000002, …).
    pub tau: f64,
    /// Threshold `h = exp(−10τ)` in float32, metres for translation and radians for rotation.
    pub h: f64,
    /// Band width `exp(−10(τ − 0.05)) − exp(−10(τ + 0.05))` in float32.
    pub width: f64,
    /// Translation F-score at `h`.
    pub f_t: f64,
    /// Rotation F-score at `h`.
    pub f_r: f64,
}

/// The `subt_scorer` section of the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubtScorerSection {
    /// Translation area `Σ F_t(h)·w` (the script's `fscore_area_trans`).
    pub r_p: f64,
    /// Rotation area `Σ F_r(h)·w` (`fscore_area_rot`).
    pub r_r: f64,
    /// Matched poses (the script's `full_len`): recall divides by it.
    pub matched: u64,
    /// RPE pairs, `matched − 1`: precision divides by it.
    pub rpe_pairs: u64,
    /// Offset added to the estimate's stamps, seconds: reference first stamp − estimate first
    /// stamp.
    pub t_offset_s: f64,
    /// The association window, seconds (0.2).
    pub max_dt_s: f64,
    /// The ten bands, in the script's order.
    pub thresholds: Vec<SubtThreshold>,
}
