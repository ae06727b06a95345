//! RPE of a stream: the shared pair rule ([`crate::stages::pairs`]) over a ring, and the errors.

use super::*;

/// Translation parts `(u, w)` of scaled RPE pairs, `e(c) = ‖c·u + w‖`.
pub(super) struct ScaledTranslations {
    pub(super) kept: Ring<[f64; 6], RPE_SCALED_PAIRS>,
    pub(super) n: u64,
    pub(super) sum_uu: f64,
    pub(super) sum_uw: f64,
    pub(super) sum_ww: f64,
    /// Pairs pushed out of `kept`, evaluated under the running scale.
    pub(super) online: RunningStats,
}

impl ScaledTranslations {
    pub(super) fn error(x: &[f64; 6], c: f64) -> f64 {
        (Vector3::new(x[0], x[1], x[2]) * c + Vector3::new(x[3], x[4], x[5])).norm()
    }

    pub(super) fn sse(&self, c: f64) -> f64 {
        (c * c * self.sum_uu + 2.0 * c * self.sum_uw + self.sum_ww).max(0.0)
    }

    pub(super) fn push(&mut self, u: &Vector3<f64>, w: &Vector3<f64>, running_scale: f64) {
        self.n += 1;
        self.sum_uu += u.norm_squared();
        self.sum_uw += u.dot(w);
        self.sum_ww += w.norm_squared();
        if let Some(old) = self.kept.push_evicting([u.x, u.y, u.z, w.x, w.y, w.z]) {
            self.online.push(Self::error(&old, running_scale));
        }
    }

    /// Translation statistics under the final scale `c`.
    pub(super) fn stats(&self, c: f64) -> Option<ErrorStats> {
        if self.online.count() == 0 {
            let mut errors: Vec<f64> = self.kept.iter().map(|x| Self::error(x, c)).collect();
            return ErrorStats::from_errors(&mut errors);
        }
        let mut run = self.online;
        for x in self.kept.iter() {
            run.push(Self::error(x, c));
        }
        let mut s = run.stats()?;
        s.sse = self.sse(c);
        s.rmse = (s.sse / s.count as f64).sqrt();
        s.median = None;
        Some(s)
    }
}

/// The RPE errors of the chosen pairs (the pair rule is [`PairSelector`]'s).
pub(super) struct RpeScores {
    pub(super) translation: BinnedStats,
    pub(super) rotation: BinnedStats,
    pub(super) scaled: Option<ScaledTranslations>,
    pub(super) running_scale: f64,
    pub(super) pairs: u64,
}

impl RpeScores {
    pub(super) fn push(&mut self, a: &(Pose, Pose), b: &(Pose, Pose)) {
        let ((a_est, a_ref), (b_est, b_ref)) = (a, b);
        self.pairs += 1;
        match &mut self.scaled {
            None => {
                let (t, r) = rpe_errors(a_ref, b_ref, a_est, b_est);
                self.translation.push(t);
                self.rotation.push(r);
            }
            Some(scaled) => {
                let a_inv = a_ref.between(b_ref).inverse();
                let est_rel = a_est.between(b_est);
                self.rotation.push(a_inv.compose(&est_rel).rotation_angle_rad().to_degrees());
                scaled.push(&(a_inv.rotation * est_rel.translation), &a_inv.translation, self.running_scale);
            }
        }
    }
}

/// Matched pairs `(estimate, reference)` in the RPE window.
pub(super) type PairWindow = Ring<PairNode<(Pose, Pose)>, RPE_WINDOW>;

pub(super) struct RpeEngine {
    pub(super) selector: PairSelector<(Pose, Pose), PairWindow>,
    pub(super) from_reference: bool,
    pub(super) scores: RpeScores,
}

impl RpeEngine {
    pub(super) fn new(opts: &EvalOptions) -> Self {
        let Some(rule) = PairRule::of(&opts.rpe) else { unreachable!("StreamEngine::new refuses all-pairs angles") };
        let scaled = matches!(opts.align, AlignMethod::Sim3 | AlignMethod::Scale).then(|| ScaledTranslations {
            kept: Ring::new([0.0; 6]),
            n: 0,
            sum_uu: 0.0,
            sum_uw: 0.0,
            sum_ww: 0.0,
            online: RunningStats::default(),
        });
        let none = PairNode { seq: 0, stamp_ns: 0, acc_m: 0.0, item: (Pose::IDENTITY, Pose::IDENTITY) };
        let mut selector = PairSelector::new(rule, Ring::new(none));
        selector.exceeds_store = matches!(rule, PairRule::FramesAll(d) if d > RPE_WINDOW as u64);
        let scores = RpeScores {
            translation: BinnedStats::new(),
            rotation: BinnedStats::new(),
            scaled,
            running_scale: 1.0,
            pairs: 0,
        };
        Self { selector, from_reference: opts.pairs_from_reference, scores }
    }

    pub(super) fn push(&mut self, m: &Matched, running_scale: f64) {
        self.scores.running_scale = running_scale;
        let source = if self.from_reference { &m.reference } else { &m.est };
        let scores = &mut self.scores;
        self.selector.push(m.stamp_ns, source, (m.est, m.reference), &mut |a, b| scores.push(a, b));
    }

    /// Ends the matched-pair sequence: decides pending metres starts and forgets every anchor.
    pub(super) fn end_segment(&mut self) {
        let scores = &mut self.scores;
        self.selector.end_segment(&mut |a, b| scores.push(a, b));
    }

    pub(super) fn translation_rmse(&self) -> Option<f64> {
        match &self.scores.scaled {
            None => self.scores.translation.run.stats().map(|s| s.rmse),
            Some(s) => (s.n > 0).then(|| (s.sse(self.scores.running_scale) / s.n as f64).sqrt()),
        }
    }
}
