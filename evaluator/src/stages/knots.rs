//! The robustness knot merge (METRICS.md section 5) and the report's robustness section: the
//! reference and estimate knot states merged by knot index into a [`RobustnessAccumulator`],
//! each decision handed to a [`KnotSink`] (the batch keeps every value, for the plots and the
//! exact medians; a stream bins and counts them). The drivers decide only *when* a front state
//! can be decided: the batch has every state; a stream waits until the other stream has passed
//! `τ_{j+2}` (`crate::stream`). `--robustness-align se3` is batch-only (it needs the whole
//! association before the first spline).

use crate::options::{CURVE_STEP, CURVE_STEPS, EvalOptions};
use crate::report::{Curve, RobustnessSection};
use crate::robustness::{KnotState, RobustnessAccumulator, Thresholds};
use crate::stats::ErrorStats;
use posegauge_shared::time::ns_to_s;

/// How the merge decides a pair of front states.
pub(crate) enum KnotDecision {
    Both,
    ReferenceOnly,
    EstimateOnly,
}

impl KnotDecision {
    /// The merge rule for two front states: the same knot is matched, the lower one goes alone.
    pub(crate) fn of(reference: &KnotState, estimate: &KnotState) -> Self {
        match reference.knot.cmp(&estimate.knot) {
            std::cmp::Ordering::Equal => KnotDecision::Both,
            std::cmp::Ordering::Less => KnotDecision::ReferenceOnly,
            std::cmp::Ordering::Greater => KnotDecision::EstimateOnly,
        }
    }
}

/// Where the merge reports what it decided, and the velocity errors of the matched knots as a
/// driver keeps them: sorted (batch) or counted on the grids of the curve and the thresholds
/// (stream); both give the same F-scores.
pub(crate) trait KnotSink {
    /// Knot `knot` is in both streams, with velocity errors `d_v` (m/s) and `d_ω` (rad/s).
    fn matched(&mut self, knot: i64, dv: f64, dw: f64);
    /// Knot `knot` is in the reference only (a dropout).
    fn dropout(&mut self, knot: i64);
    /// `F(τ)` of the linear (`linear`) or angular errors at every point of the curve grid.
    fn curve_f(&self, linear: bool, matched: u64, reference: u64) -> Vec<f64>;
    /// The authors' discrete sum over `th`.
    fn discrete(&self, linear: bool, kappa: f64, th: &Thresholds, matched: u64, reference: u64) -> f64;
    /// Statistics of the linear or angular errors.
    fn stats(&self, linear: bool) -> Option<ErrorStats>;
}

/// The accumulator of the merge and its κ.
#[derive(Debug, Clone, Default)]
pub(crate) struct KnotScore {
    pub(crate) acc: RobustnessAccumulator,
    pub(crate) kappa: f64,
}

impl KnotScore {
    pub(crate) fn new(kappa: f64) -> Self {
        Self { acc: RobustnessAccumulator::default(), kappa }
    }

    /// Applies `decision` to the front states (`estimate` may be absent for a dropout).
    pub(crate) fn decide(
        &mut self,
        decision: KnotDecision,
        reference: Option<&KnotState>,
        estimate: Option<&KnotState>,
        sink: &mut impl KnotSink,
    ) {
        match (decision, reference, estimate) {
            (KnotDecision::Both, Some(r), Some(e)) => {
                let (dv, dw) = self.acc.push_both(r, e, self.kappa);
                sink.matched(r.knot, dv, dw);
            }
            (KnotDecision::ReferenceOnly, Some(r), _) => {
                self.acc.push_reference_only();
                sink.dropout(r.knot);
            }
            _ => self.acc.push_estimate_only(),
        }
    }

    /// The batch merge: every state of both streams known, in knot order.
    pub(crate) fn merge_all(&mut self, reference: &[KnotState], estimate: &[KnotState], sink: &mut impl KnotSink) {
        let (mut i, mut j) = (0, 0);
        while i < reference.len() || j < estimate.len() {
            let (r, e) = (reference.get(i), estimate.get(j));
            let decision = match (r, e) {
                (Some(r), Some(e)) => KnotDecision::of(r, e),
                (Some(_), None) => KnotDecision::ReferenceOnly,
                _ => KnotDecision::EstimateOnly,
            };
            i += matches!(decision, KnotDecision::Both | KnotDecision::ReferenceOnly) as usize;
            j += matches!(decision, KnotDecision::Both | KnotDecision::EstimateOnly) as usize;
            self.decide(decision, r, e, sink);
        }
    }
}

/// The points of the report's F-score curve, `τ_k = k·CURVE_STEP`.
pub(crate) fn curve_tau() -> impl Iterator<Item = f64> {
    (0..=CURVE_STEPS).map(|k| k as f64 * CURVE_STEP)
}

/// The robustness section from the merge and its errors; `None` while `|G| = 0` (the driver
/// says why).
pub(crate) fn robustness_section(
    opts: &EvalOptions,
    score: &KnotScore,
    errors: &impl KnotSink,
) -> Option<RobustnessSection> {
    let (closed_p, closed_r) = score.acc.value()?;
    let (r, acc) = (&opts.robustness, &score.acc);
    let (e, g) = (acc.matched_samples, acc.reference_samples);
    let (r_p, r_r) = match &opts.thresholds {
        None => (closed_p, closed_r),
        Some(th) => (errors.discrete(true, r.kappa, th, e, g), errors.discrete(false, r.kappa, th, e, g)),
    };
    let tau: Vec<f64> = curve_tau().collect();
    let curve = Curve {
        x: tau.iter().map(|t| (-r.kappa * t).exp()).collect(),
        f_p: errors.curve_f(true, e, g),
        f_r: errors.curve_f(false, e, g),
        tau,
    };
    Some(RobustnessSection {
        r_p,
        r_r,
        method: if opts.thresholds.is_some() { "discrete" } else { "closed_form" },
        thresholds: opts.thresholds,
        reference_samples: g,
        estimate_samples: e + acc.unverifiable_estimate_samples,
        matched_samples: e,
        unverifiable_estimate_samples: acc.unverifiable_estimate_samples,
        knot_spacing_s: ns_to_s(r.knot_spacing_ns),
        knot_max_gap_s: ns_to_s(r.knot_max_gap_ns),
        spline: r.spline.into(),
        angular_frame: r.angular_frame,
        align: opts.robustness_align,
        kappa: r.kappa,
        linear_error_m_per_s: errors.stats(true),
        angular_error_rad_per_s: errors.stats(false),
        curve,
        frame_warning: None,
    })
}
