//! Every option of an evaluation, batch or stream, and the one set of limits they are checked
//! against ([`EvalOptions::validate`], called by the CLI, [`crate::eval::evaluate`] and
//! [`crate::stream::StreamEngine::new`]). A leaf: it imports only the option types of the modules
//! it configures (association, alignment, robustness), never a driver.

use crate::align::AlignMethod;
use crate::associate::AssociationOptions;
use crate::robustness::{RobustnessOptions, Thresholds};
use posegauge_shared::time::ns_to_s;
use posegauge_shared::wire::MAX_STAMP_NS;
use serde::Serialize;

/// Grid of the F-score curve in the report: τ = 0, 0.01, …, 1.0 (m/s or rad/s).
pub const CURVE_STEPS: usize = 100;
/// Step of the F-score curve grid.
pub const CURVE_STEP: f64 = 0.01;
/// Smallest knot spacing: the work per sample grows with gap / spacing.
pub const MIN_KNOT_SPACING_NS: i64 = 1_000_000;
/// Widest `--t-offset-search`: the correlation costs one pass over the overlap per 5 ms of it.
pub const MAX_OFFSET_SEARCH_NS: i64 = 60_000_000_000;
/// Most thresholds of a `--thresholds START:END:STEP` sweep (a stream keeps a counter for each).
pub const THRESHOLD_CAPACITY: usize = 65536;
/// evo's relative tolerance for metres, angles (all-pairs) and posegauge's for seconds.
pub const DELTA_REL_TOL: f64 = 0.1;

/// Alignment applied before the robustness metric (`--robustness-align`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustnessAlign {
    /// The estimate is already in the reference frame (SubT-MRS convention).
    None,
    /// `G = Q₀P₀⁻¹` from the first associated pair.
    Origin,
    /// The Umeyama SE(3) alignment of the association (batch only).
    Se3,
}

/// Unit of the RPE delta, as on the command line and in the report's `rpe.delta_unit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeltaUnit {
    /// Poses apart.
    Frames,
    /// Metres of travelled path.
    Meters,
    /// Degrees of accumulated rotation.
    Degrees,
    /// Radians of accumulated rotation.
    Radians,
    /// Seconds apart.
    Seconds,
}

impl DeltaUnit {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            DeltaUnit::Frames => "frames",
            DeltaUnit::Meters => "meters",
            DeltaUnit::Degrees => "degrees",
            DeltaUnit::Radians => "radians",
            DeltaUnit::Seconds => "seconds",
        }
    }
}

/// The RPE delta in the unit its pair rule works in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Delta {
    /// Poses apart.
    Frames(u32),
    /// Time apart, ns (posegauge's own unit; evo has none).
    Seconds {
        /// Delta, ns.
        ns: i64,
    },
    /// Metres of travelled path.
    Meters(f64),
    /// Accumulated rotation, radians.
    Radians(f64),
    /// Accumulated rotation given in degrees: evo 1.38 converts to radians and compares radians;
    /// the degrees are kept for the report.
    Degrees {
        /// `deg.to_radians()`.
        rad: f64,
        /// As given.
        deg: f64,
    },
}

impl Delta {
    /// The delta of `value` in `unit` (seconds rounded to whole ns), checked.
    pub fn new(value: f64, unit: DeltaUnit) -> Result<Self, PairError> {
        if unit == DeltaUnit::Frames && value.is_finite() && value > 0.0 && value.fract() != 0.0 {
            let why = "frames must be a whole number";
            return Err(PairError::InvalidDelta { delta: value, unit: unit.name(), why });
        }
        let delta = Self::requested(value, unit);
        delta.check().map(|()| delta)
    }

    /// The delta of `value` in `unit` as [`Delta::new`] builds it, unchecked, for a caller that
    /// reports errors later ([`EvalOptions::validate`], [`Delta::check`], with the message of
    /// [`Delta::new`] but for frames that are not a whole number, which become 0 frames).
    pub fn requested(value: f64, unit: DeltaUnit) -> Self {
        match unit {
            DeltaUnit::Frames if value.fract() != 0.0 || !(0.0..=u32::MAX as f64).contains(&value) => Delta::Frames(0),
            DeltaUnit::Frames => Delta::Frames(value as u32),
            DeltaUnit::Seconds => Delta::Seconds { ns: (value * 1e9).round() as i64 },
            DeltaUnit::Meters => Delta::Meters(value),
            DeltaUnit::Radians => Delta::Radians(value),
            DeltaUnit::Degrees => Delta::Degrees { rad: value.to_radians(), deg: value },
        }
    }

    /// The report's `rpe.delta_unit`.
    pub fn unit(&self) -> DeltaUnit {
        match self {
            Delta::Frames(_) => DeltaUnit::Frames,
            Delta::Seconds { .. } => DeltaUnit::Seconds,
            Delta::Meters(_) => DeltaUnit::Meters,
            Delta::Radians(_) => DeltaUnit::Radians,
            Delta::Degrees { .. } => DeltaUnit::Degrees,
        }
    }

    /// The report's `rpe.delta`, in [`Delta::unit`].
    pub fn value(&self) -> f64 {
        match *self {
            Delta::Frames(n) => n as f64,
            Delta::Seconds { ns } => ns_to_s(ns),
            Delta::Meters(v) | Delta::Radians(v) | Delta::Degrees { deg: v, .. } => v,
        }
    }

    /// The angle of an angle delta, radians.
    pub fn radians(&self) -> Option<f64> {
        match *self {
            Delta::Radians(rad) | Delta::Degrees { rad, .. } => Some(rad),
            _ => None,
        }
    }

    /// The seconds-mode window: `(delta_ns, max_ns)`, a pair `(i, j)` being the first `j` with
    /// `tⱼ − tᵢ ≥ delta_ns`, kept when `tⱼ − tᵢ ≤ max_ns = delta_ns·(1 + 0.1)`.
    pub fn seconds_window_ns(&self) -> Option<(i64, i64)> {
        let Delta::Seconds { ns } = *self else { return None };
        Some((ns, ns.saturating_add((ns as f64 * DELTA_REL_TOL).round() as i64)))
    }

    /// Positive and finite; at most a half turn for angles (for a delta built without [`Delta::new`]).
    pub fn check(&self) -> Result<(), PairError> {
        let (value, unit) = (self.value(), self.unit());
        let invalid = |why| Err(PairError::InvalidDelta { delta: value, unit: unit.name(), why });
        let positive = match *self {
            Delta::Frames(n) => n > 0,
            Delta::Seconds { ns } => ns > 0,
            Delta::Meters(v) | Delta::Radians(v) | Delta::Degrees { rad: v, .. } => v.is_finite() && v > 0.0,
        };
        if !positive || !value.is_finite() {
            return invalid("it must be a positive number");
        }
        if matches!(*self, Delta::Seconds { ns } if ns >= MAX_STAMP_NS) {
            return invalid("it must be shorter than the largest stamp");
        }
        if self.radians().is_some_and(|r| r > std::f64::consts::PI)
            || matches!(unit, DeltaUnit::Degrees if value > 180.0)
        {
            return invalid("a rotation angle is at most 180 degrees (π radians)");
        }
        Ok(())
    }
}

/// How RPE pairs are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairOptions {
    /// The delta between the two poses of a pair.
    pub delta: Delta,
    /// Every start index instead of consecutive, non-overlapping pairs.
    pub all_pairs: bool,
}

impl PairOptions {
    /// Pairs `delta` apart in `unit` (checked, see [`Delta::new`]).
    pub fn new(delta: f64, unit: DeltaUnit, all_pairs: bool) -> Result<Self, PairError> {
        Ok(Self { delta: Delta::new(delta, unit)?, all_pairs })
    }
}

/// Why no RPE pairs could be formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PairError {
    /// The delta is not usable.
    #[error("invalid RPE delta {delta} {unit}: {why}")]
    InvalidDelta {
        /// Delta given.
        delta: f64,
        /// Unit name.
        unit: &'static str,
        /// What is wrong.
        why: &'static str,
    },
    /// Seconds need stamps.
    #[error("--delta-unit seconds needs stamps, and these poses have none")]
    NoStamps,
}

/// Every option of `posegauge eval` (and of a stream, `posegauge listen`).
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Time association.
    pub association: AssociationOptions,
    /// Alignment for APE/RPE.
    pub align: AlignMethod,
    /// Fit the alignment on the first N matched pairs only.
    pub n_to_align: Option<usize>,
    /// RPE pairs.
    pub rpe: PairOptions,
    /// Choose RPE pairs on the reference instead of the estimate.
    pub pairs_from_reference: bool,
    /// Robustness options.
    pub robustness: RobustnessOptions,
    /// Robustness alignment.
    pub robustness_align: RobustnessAlign,
    /// The authors' discrete threshold sum instead of the closed form.
    pub thresholds: Option<Thresholds>,
    /// Compute KITTI segment drift (100…800 m).
    pub kitti: bool,
    /// Compute rpg sub-trajectory relative errors (10…50 % of the path).
    pub rpg: bool,
    /// An RPE delta, or KITTI/rpg lengths, giving no pair at all is an error
    /// ([`crate::eval::EvalError::NoPairs`], naming the largest delta that works) instead of a
    /// report without those statistics (`posegauge eval` sets it).
    pub require_pairs: bool,
    /// `--t-offset auto`: estimate the clock offset from the data ([`crate::offset`]) within
    /// `±search` ns around `association.t_offset_ns`, and associate with it (batch only).
    pub t_offset_search_ns: Option<i64>,
    /// Also run the SubT-MRS released scorer (`--subt-scorer`, [`crate::subt`]; batch only).
    pub subt_scorer: bool,
}

impl Default for EvalOptions {
    /// evo's defaults (`--associate nearest --max-dt 0.01 --align se3 --delta 1 --delta-unit
    /// frames`) and METRICS.md's robustness defaults; no drift metrics.
    fn default() -> Self {
        Self {
            association: AssociationOptions::default(),
            align: AlignMethod::Se3,
            n_to_align: None,
            rpe: PairOptions { delta: Delta::Frames(1), all_pairs: false },
            pairs_from_reference: false,
            robustness: RobustnessOptions::default(),
            robustness_align: RobustnessAlign::None,
            thresholds: None,
            kitti: false,
            rpg: false,
            require_pairs: false,
            t_offset_search_ns: None,
            subt_scorer: false,
        }
    }
}

/// Options outside the limits of [`EvalOptions::validate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptionsError {
    /// The RPE delta is invalid.
    #[error(transparent)]
    Delta(#[from] PairError),
    /// A `--t-offset-search` of zero, negative or beyond [`MAX_OFFSET_SEARCH_NS`].
    #[error("--t-offset-search must be above 0 and at most 60 s, got {} s", ns_to_s(*ns))]
    OffsetSearch {
        /// Value given, ns.
        ns: i64,
    },
    /// A negative tolerance.
    #[error("{what} must not be negative, got {ns} ns")]
    NegativeTolerance {
        /// Option name.
        what: &'static str,
        /// Value given.
        ns: i64,
    },
    /// The time offset is beyond the largest stamp.
    #[error("--t-offset must be within ±{} s, got {ns} ns", ns_to_s(MAX_STAMP_NS))]
    TimeOffset {
        /// Value given.
        ns: i64,
    },
    /// The knot spacing is below [`MIN_KNOT_SPACING_NS`].
    #[error("expected a knot spacing of at least 0.001 s, got {ns} ns")]
    KnotSpacing {
        /// Value given.
        ns: i64,
    },
    /// κ must be a positive number.
    #[error("kappa must be a positive number, got {kappa}")]
    Kappa {
        /// Value given.
        kappa: f64,
    },
    /// `--n-to-align 0`.
    #[error("--n-to-align needs at least 1 pair")]
    NoPairsToAlign,
    /// The threshold sweep is not a finite increasing grid.
    #[error("--thresholds needs finite 0 ≤ START ≤ END and a positive STEP, got {start}:{end}:{step}")]
    InvalidThresholds {
        /// First threshold.
        start: f64,
        /// Last threshold.
        end: f64,
        /// Step.
        step: f64,
    },
    /// More thresholds than [`THRESHOLD_CAPACITY`].
    #[error("--thresholds gives {count} thresholds; at most {capacity} are kept: use a larger STEP")]
    TooManyThresholds {
        /// Thresholds asked for.
        count: usize,
        /// [`THRESHOLD_CAPACITY`].
        capacity: usize,
    },
}

impl EvalOptions {
    /// The one set of limits of every option, for batch and stream alike.
    pub fn validate(&self) -> Result<(), OptionsError> {
        self.rpe.delta.check()?;
        let a = &self.association;
        let r = &self.robustness;
        for (what, ns) in
            [("--max-dt", a.max_dt_ns), ("--max-gap", a.max_gap_ns), ("--knot-max-gap", r.knot_max_gap_ns)]
        {
            if ns < 0 {
                return Err(OptionsError::NegativeTolerance { what, ns });
            }
        }
        if a.t_offset_ns.unsigned_abs() > MAX_STAMP_NS as u64 {
            return Err(OptionsError::TimeOffset { ns: a.t_offset_ns });
        }
        if let Some(ns) = self.t_offset_search_ns.filter(|&ns| !(1..=MAX_OFFSET_SEARCH_NS).contains(&ns)) {
            return Err(OptionsError::OffsetSearch { ns });
        }
        if r.knot_spacing_ns < MIN_KNOT_SPACING_NS {
            return Err(OptionsError::KnotSpacing { ns: r.knot_spacing_ns });
        }
        if !(r.kappa.is_finite() && r.kappa > 0.0) {
            return Err(OptionsError::Kappa { kappa: r.kappa });
        }
        if self.n_to_align == Some(0) {
            return Err(OptionsError::NoPairsToAlign);
        }
        if let Some(th) = &self.thresholds {
            // Thresholds are error magnitudes: 0 ≤ START ≤ END (a negative one would give NaN).
            let ordered = th.start >= 0.0 && th.end >= th.start;
            if !(th.start.is_finite() && th.end.is_finite() && th.step.is_finite() && th.step > 0.0 && ordered) {
                return Err(OptionsError::InvalidThresholds { start: th.start, end: th.end, step: th.step });
            }
            if th.count() > THRESHOLD_CAPACITY {
                return Err(OptionsError::TooManyThresholds { count: th.count(), capacity: THRESHOLD_CAPACITY });
            }
        }
        Ok(())
    }
}
