//! The per-sample data behind the figures of `posegauge plot` ([`PlotSeries`]), collected by
//! [`crate::eval::evaluate_with_series`] from the very values the report's statistics are computed
//! from: the aligned pairs and their APE, the RPE pairs, the knot velocities compared by the
//! robustness metric and the spline's motion at every knot.
//!
//! Times stay integer nanoseconds on the stamps' own clock (the estimate's shifted by
//! `--t-offset`, as the metrics see it); a figure converts them to seconds to draw them.

use nalgebra::Vector3;

/// What the `at` field of every sample holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Abscissa {
    /// A stamp, nanoseconds.
    #[default]
    StampNs,
    /// A pose index in its file: the files have no stamps (KITTI without a times file), so
    /// there is no time axis and no robustness or motion data.
    Index,
}

/// A reference pose's position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSample {
    /// Stamp (ns) or index, see [`PlotSeries::abscissa`].
    pub at: i64,
    /// Position in the reference frame, m.
    pub position_m: Vector3<f64>,
}

/// One matched pair: the aligned estimate and its absolute error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApeSample {
    /// Stamp of the pair (ns) or the estimate's index, see [`PlotSeries::abscissa`].
    pub at: i64,
    /// Aligned estimate position, m.
    pub position_m: Vector3<f64>,
    /// APE translation, m.
    pub translation_m: f64,
    /// APE rotation, deg.
    pub rotation_deg: f64,
}

/// One RPE pair, placed at its end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RpeSample {
    /// Stamp (ns) or index of the pair's start, see [`PlotSeries::abscissa`].
    pub from: i64,
    /// Stamp (ns) or index of the pair's end.
    pub at: i64,
    /// RPE translation, m.
    pub translation_m: f64,
    /// RPE rotation, deg.
    pub rotation_deg: f64,
}

/// A knot where both velocities are valid (the set `E` of METRICS.md section 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityErrorSample {
    /// Knot time `j·Δt`, ns.
    pub t_ns: i64,
    /// `d_v = ‖v_est − v_ref‖`, m/s.
    pub linear_m_per_s: f64,
    /// `d_ω = ‖ω_est − ω_ref‖`, rad/s.
    pub angular_rad_per_s: f64,
}

/// The spline's motion at one knot (METRICS.md section 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSample {
    /// Knot time `j·Δt`, ns.
    pub t_ns: i64,
    /// `‖v‖`, m/s.
    pub speed_m_per_s: f64,
    /// `‖ω‖`, deg/s.
    pub angular_rate_deg_per_s: f64,
    /// `‖a‖`, m/s².
    pub acceleration_m_per_s2: f64,
}

impl MotionSample {
    /// The motion of a knot state on a grid of `spacing_ns`; the report's motion statistics are
    /// taken from these same values.
    pub fn at_knot(k: &crate::robustness::KnotState, spacing_ns: i64) -> Self {
        Self {
            t_ns: k.knot.saturating_mul(spacing_ns),
            speed_m_per_s: k.linear_velocity.norm(),
            angular_rate_deg_per_s: k.angular_velocity.norm().to_degrees(),
            acceleration_m_per_s2: k.linear_acceleration.norm(),
        }
    }
}

/// Everything a figure of one run needs, sample by sample.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotSeries {
    /// What the `at` fields hold.
    pub abscissa: Abscissa,
    /// Every reference pose, in file order.
    pub reference: Vec<PositionSample>,
    /// Every matched pair, in association order.
    pub ape: Vec<ApeSample>,
    /// Every RPE pair, in the order the pairs were chosen.
    pub rpe: Vec<RpeSample>,
    /// Knot spacing of the robustness grid, ns.
    pub knot_spacing_ns: i64,
    /// Velocity errors at the knots of `E`, in knot order (empty without stamps).
    pub velocity_error: Vec<VelocityErrorSample>,
    /// Knot times (ns) where the reference had a valid velocity and the estimate none: the
    /// estimate's dropouts as the robustness metric counts them (`|G| − |E|` knots).
    pub dropouts_ns: Vec<i64>,
    /// The reference spline's motion at each of its valid knots.
    pub motion_reference: Vec<MotionSample>,
    /// The estimate spline's motion at each of its valid knots.
    pub motion_estimate: Vec<MotionSample>,
}

/// The series of the APE/RPE side of an evaluation (filled on the main thread).
#[derive(Debug, Default)]
pub(crate) struct RelativeSeries {
    pub(crate) ape: Vec<ApeSample>,
    pub(crate) rpe: Vec<RpeSample>,
}

/// The series of the spline side of an evaluation (filled on the robustness thread).
#[derive(Debug, Default)]
pub(crate) struct SplineSeries {
    pub(crate) velocity_error: Vec<VelocityErrorSample>,
    pub(crate) dropouts_ns: Vec<i64>,
    pub(crate) motion_reference: Vec<MotionSample>,
    pub(crate) motion_estimate: Vec<MotionSample>,
}
