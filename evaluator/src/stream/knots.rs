//! Robustness of a stream: per-stream spline tracks and the knot merge over bounded queues
//! (the rule is [`crate::stages::knots`]).

use super::*;

/// One stream's sampler and spline window.
pub(super) struct KnotTrack {
    pub(super) sampler: KnotSampler<Pose>,
    pub(super) window: SplineWindow,
    /// Latest stamp given to the sampler (offset included for the estimate), across segments.
    pub(super) latest_ns: Option<i64>,
    /// Largest interval between consecutive stamps given to the sampler, ns (for the fix named
    /// when the reference gives no velocity).
    pub(super) max_interval_ns: i64,
    /// Last knot index queued (knot indices must increase).
    pub(super) last_knot: Option<i64>,
    pub(super) motion: MotionAccumulator<BinnedStats>,
}

impl KnotTrack {
    pub(super) fn new(opts: &EvalOptions) -> Self {
        let r = &opts.robustness;
        Self {
            sampler: KnotSampler::new(r.knot_spacing_ns, r.knot_max_gap_ns),
            window: SplineWindow::new(r.spline, r.knot_spacing_ns, r.angular_frame),
            latest_ns: None,
            max_interval_ns: 0,
            last_knot: None,
            motion: MotionAccumulator::new(BinnedStats::new),
        }
    }

    pub(super) fn reset(&mut self) {
        self.sampler.reset();
        self.window.reset();
        self.motion.end_segment();
    }
}

/// What the merge knows about how far each stream has come.
#[derive(Debug, Clone, Copy)]
pub(super) struct Horizon {
    pub(super) latest_ns: PerStream<Option<i64>>,
    pub(super) ended: PerStream<bool>,
}

impl Horizon {
    /// Whether `kind` has ended or reached `ns`.
    fn reached(&self, kind: StreamKind, ns: i64) -> bool {
        *self.ended.of(kind) || self.latest_ns.of(kind).is_some_and(|t| t >= ns)
    }
}

/// Filler of unused knot-queue slots.
pub(super) const NO_KNOT: KnotState = KnotState {
    knot: 0,
    linear_velocity: Vector3::new(0.0, 0.0, 0.0),
    angular_velocity: Vector3::new(0.0, 0.0, 0.0),
    linear_acceleration: Vector3::new(0.0, 0.0, 0.0),
};

/// The batch's merge of reference and estimate knot states by knot index, over bounded queues.
/// A decided knot for the tap: `(τ_j` in ns, `(d_v, d_ω)` or `None` for reference-only`)`.
pub(super) type KnotOutcome = (i64, Option<(f64, f64)>);

/// The stream's [`KnotSink`]: binned statistics, exact counters on the curve and threshold grids,
/// and the health monitor's tap.
pub(super) struct KnotCounters {
    pub(super) spacing_ns: i64,
    pub(super) linear: BinnedStats,
    pub(super) angular: BinnedStats,
    pub(super) curve_linear: GridCounter,
    pub(super) curve_angular: GridCounter,
    pub(super) thresholds: Option<(GridCounter, GridCounter)>,
    /// Knot decisions for the health monitor: `(τ_j, (d_v, d_ω) or None for reference-only)`.
    pub(super) tap: Option<Ring<KnotOutcome, DECIDED_TAP>>,
}

impl KnotCounters {
    pub(super) fn tap(&mut self, knot: i64, errors: Option<(f64, f64)>) {
        let at = knot.saturating_mul(self.spacing_ns);
        if let Some(tap) = &mut self.tap {
            tap.push_evicting((at, errors));
        }
    }
}

impl KnotSink for KnotCounters {
    fn matched(&mut self, knot: i64, dv: f64, dw: f64) {
        self.tap(knot, Some((dv, dw)));
        self.linear.push(dv);
        self.angular.push(dw);
        self.curve_linear.push(dv);
        self.curve_angular.push(dw);
        if let Some((v, w)) = &mut self.thresholds {
            v.push(dv);
            w.push(dw);
        }
    }

    fn dropout(&mut self, knot: i64) {
        self.tap(knot, None);
    }

    fn curve_f(&self, linear: bool, matched: u64, reference: u64) -> Vec<f64> {
        let counter = if linear { &self.curve_linear } else { &self.curve_angular };
        counter.f_scores(matched, reference).collect()
    }

    fn discrete(&self, linear: bool, kappa: f64, th: &Thresholds, matched: u64, reference: u64) -> f64 {
        let Some((v, w)) = &self.thresholds else { return 0.0 };
        let mut f = (if linear { v } else { w }).f_scores(matched, reference);
        discrete_auc_with(kappa, th, |_, _| f.next().unwrap_or(0.0))
    }

    fn stats(&self, linear: bool) -> Option<ErrorStats> {
        (if linear { &self.linear } else { &self.angular }).stats()
    }
}

pub(super) struct KnotMerge {
    pub(super) spacing_ns: i64,
    pub(super) rotate_angular: bool,
    pub(super) needs_g: bool,
    pub(super) g: Option<Matrix3<f64>>,
    pub(super) queues: PerStream<Ring<KnotState, KNOT_QUEUE>>,
    pub(super) score: KnotScore,
    pub(super) counters: KnotCounters,
    pub(super) overflow: PerStream,
    pub(super) out_of_order: PerStream,
}

impl KnotMerge {
    pub(super) fn new(opts: &EvalOptions) -> Self {
        let spacing_ns = opts.robustness.knot_spacing_ns;
        let curve = || GridCounter::new(0.0, CURVE_STEP, CURVE_POINTS);
        Self {
            spacing_ns,
            rotate_angular: opts.robustness.angular_frame == AngularFrame::World,
            needs_g: opts.robustness_align == RobustnessAlign::Origin,
            g: None,
            queues: PerStream { reference: Ring::new(NO_KNOT), estimate: Ring::new(NO_KNOT) },
            score: KnotScore::new(opts.robustness.kappa),
            counters: KnotCounters {
                spacing_ns,
                linear: BinnedStats::new(),
                angular: BinnedStats::new(),
                curve_linear: curve(),
                curve_angular: curve(),
                thresholds: opts.thresholds.map(|th| {
                    let counter = || GridCounter::new(th.start, th.step, th.count());
                    (counter(), counter())
                }),
                tap: None,
            },
            overflow: PerStream::default(),
            out_of_order: PerStream::default(),
        }
    }

    /// `τ_{j+2}`: once a stream has reached it, its state of knot `j` exists or never will.
    pub(super) fn decided_after(&self, knot: i64) -> i64 {
        knot.saturating_add(2).saturating_mul(self.spacing_ns)
    }

    pub(super) fn set_g(&mut self, rotation: Matrix3<f64>) {
        if !self.needs_g || self.g.is_some() {
            return;
        }
        self.g = Some(rotation);
        let rotate_angular = self.rotate_angular;
        self.queues.estimate.for_each_mut(|k| *k = rotated(&rotation, rotate_angular, *k));
    }

    /// Queues a knot state; a full queue first drains, then decides its oldest state alone.
    pub(super) fn enqueue(&mut self, kind: StreamKind, state: KnotState, horizon: &Horizon) {
        let state = match (kind, &self.g) {
            (StreamKind::Estimate, Some(g)) => rotated(g, self.rotate_angular, state),
            _ => state,
        };
        if self.queues.of(kind).is_full() {
            self.drain(horizon);
        }
        if self.queues.of_mut(kind).push_evicting(state).is_some() {
            *self.overflow.of_mut(kind) += 1;
            match kind {
                StreamKind::Reference => self.score.acc.push_reference_only(),
                StreamKind::Estimate => self.score.acc.push_estimate_only(),
            }
        }
    }

    pub(super) fn drain(&mut self, h: &Horizon) {
        if self.needs_g && self.g.is_none() {
            return; // estimate states wait for G
        }
        loop {
            let decision = match (self.queues.reference.front(), self.queues.estimate.front()) {
                (Some(r), Some(e)) => KnotDecision::of(r, e),
                (Some(r), None) if h.reached(StreamKind::Estimate, self.decided_after(r.knot)) => {
                    KnotDecision::ReferenceOnly
                }
                (None, Some(e)) if h.reached(StreamKind::Reference, self.decided_after(e.knot)) => {
                    KnotDecision::EstimateOnly
                }
                _ => break,
            };
            let q = &mut self.queues;
            let r =
                matches!(decision, KnotDecision::Both | KnotDecision::ReferenceOnly).then(|| q.reference.pop_front());
            let e = matches!(decision, KnotDecision::Both | KnotDecision::EstimateOnly).then(|| q.estimate.pop_front());
            self.score.decide(decision, r.flatten().as_ref(), e.flatten().as_ref(), &mut self.counters);
        }
    }
}

/// `k` with its world-frame vectors rotated by `g` (`ω` too when it is world-frame): the spline
/// of `G·T` is `G` times the spline of `T`.
fn rotated(g: &Matrix3<f64>, rotate_angular: bool, mut k: KnotState) -> KnotState {
    k.linear_velocity = g * k.linear_velocity;
    k.linear_acceleration = g * k.linear_acceleration;
    if rotate_angular {
        k.angular_velocity = g * k.angular_velocity;
    }
    k
}
