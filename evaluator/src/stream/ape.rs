//! APE and the ATE alignment of a stream: running and final alignment, deferred errors and
//! residual sums.

use super::*;

/// ATE sums about a frozen alignment `G₀ = (c₀, R₀, t₀)`: residuals `rᵢ = yᵢ − G₀(xᵢ)` and
/// positions `x̃ᵢ = xᵢ − o` about the first one, with `Σ‖r‖²`, `Σr`, `Σx̃`, `Σ r x̃ᵀ`, `Σ x̃ x̃ᵀ`.
/// The SSE under any `G = (c, R, t)` is then `Σ‖rᵢ − A x̃ᵢ − d‖²` with `A = cR − c₀R₀` and
/// `d = A o + t − t₀`, expanded over the sums: every term is of the size of the residuals, so
/// nothing large cancels. The Umeyama closed form `n(σy² + σx² − 2 tr(DS))` subtracts terms of the
/// size of the trajectory's spread, which on a long stream loses digits (2e-8 relative at 8192
/// pairs on a helix climbing 82 m with 1 cm errors, against 1e-14 here).
#[derive(Debug, Clone, Copy)]
pub(super) struct ResidualSums {
    pub(super) g0: Alignment,
    pub(super) origin: Vector3<f64>,
    pub(super) n: u64,
    pub(super) sum_rr: f64,
    pub(super) sum_r: Vector3<f64>,
    pub(super) sum_x: Vector3<f64>,
    pub(super) sum_rx: Matrix3<f64>,
    pub(super) sum_xx: Matrix3<f64>,
}

impl ResidualSums {
    pub(super) fn new(g0: Alignment, origin: Vector3<f64>) -> Self {
        Self {
            g0,
            origin,
            n: 0,
            sum_rr: 0.0,
            sum_r: Vector3::zeros(),
            sum_x: Vector3::zeros(),
            sum_rx: Matrix3::zeros(),
            sum_xx: Matrix3::zeros(),
        }
    }

    #[inline]
    pub(super) fn push(&mut self, x: &Vector3<f64>, y: &Vector3<f64>) {
        let r = y - (self.g0.rotation * (x * self.g0.scale) + self.g0.translation);
        let xt = x - self.origin;
        self.n += 1;
        self.sum_rr += r.norm_squared();
        self.sum_r += r;
        self.sum_x += xt;
        self.sum_rx += r * xt.transpose();
        self.sum_xx += xt * xt.transpose();
    }

    /// `Σ‖yᵢ − (c R xᵢ + t)‖²` over every pair pushed.
    pub(super) fn sse(&self, g: &Alignment) -> f64 {
        let a = g.rotation * g.scale - self.g0.rotation * self.g0.scale;
        let d = a * self.origin + g.translation - self.g0.translation;
        let v = self.sum_rr - 2.0 * (a.transpose() * self.sum_rx).trace() - 2.0 * d.dot(&self.sum_r)
            + (a * self.sum_xx * a.transpose()).trace()
            + 2.0 * d.dot(&(a * self.sum_x))
            + self.n as f64 * d.norm_squared();
        v.max(0.0)
    }
}

pub(super) struct ApeEngine {
    pub(super) method: AlignMethod,
    pub(super) n_to_align: Option<u64>,
    /// Sums of the pairs the alignment is fitted on (the first N with `--n-to-align N`; every
    /// pair for none and origin).
    pub(super) fit: UmeyamaSums,
    /// Sums of every pair, kept only with `--n-to-align`.
    pub(super) all: Option<UmeyamaSums>,
    pub(super) first_pair: Option<(Pose, Pose)>,
    pub(super) running: Alignment,
    /// The latest pairs, whose errors wait for a more mature alignment: the final one at the end.
    pub(super) deferred: Ring<(Pose, Pose), APE_DEFERRED_PAIRS>,
    /// ATE sums about the alignment of the moment `deferred` first overflowed (every pair
    /// since the first), for fitted methods.
    pub(super) residual: Option<ResidualSums>,
    /// Errors of the pairs that left `deferred`, under the running alignment of that moment.
    pub(super) translation: BinnedStats,
    pub(super) rotation: BinnedStats,
}

/// APE statistics at the end, and whether every error was taken under the final alignment.
pub(super) struct ApeResult {
    pub(super) translation: Option<ErrorStats>,
    pub(super) rotation: Option<ErrorStats>,
    pub(super) all_final: bool,
}

impl ApeEngine {
    pub(super) fn new(opts: &EvalOptions) -> Self {
        Self {
            method: opts.align,
            n_to_align: opts.n_to_align.map(|n| n as u64),
            fit: UmeyamaSums::default(),
            all: opts.n_to_align.map(|_| UmeyamaSums::default()),
            first_pair: None,
            running: Alignment::identity(opts.align),
            deferred: Ring::new((Pose::IDENTITY, Pose::IDENTITY)),
            residual: None,
            translation: BinnedStats::new(),
            rotation: BinnedStats::new(),
        }
    }

    pub(super) fn fitted(&self) -> bool {
        !matches!(self.method, AlignMethod::None | AlignMethod::Origin)
    }

    /// Whether the running alignment is refreshed after `n` fitted pairs.
    pub(super) fn refresh_at(&self, n: u64) -> bool {
        ((4..ALIGN_REFRESH).contains(&n) && n.is_power_of_two()) || n % ALIGN_REFRESH == 0 || Some(n) == self.n_to_align
    }

    pub(super) fn matched(&self) -> u64 {
        self.translation.run.count() + self.deferred.len() as u64
    }

    pub(super) fn push(&mut self, m: &Matched) {
        if self.first_pair.is_none() {
            self.first_pair = Some((m.est, m.reference));
            if self.method != AlignMethod::None {
                let origin = origin_alignment(&m.est, &m.reference);
                self.running = Alignment { method: self.method, ..origin };
            }
        }
        if !self.fitted() || self.n_to_align.is_none_or(|n| self.fit.count() < n) {
            self.fit.push(&m.est.translation, &m.reference.translation);
            let n = self.fit.count();
            if self.fitted()
                && self.refresh_at(n)
                && let Ok(sol) = self.fit.solve(self.method)
            {
                self.running = sol.alignment;
            }
        }
        if let Some(all) = &mut self.all {
            all.push(&m.est.translation, &m.reference.translation);
        }
        if self.fitted() && self.residual.is_none() && self.deferred.is_full() {
            // Every pair so far is still held: freeze the running alignment and sum them about it.
            let origin = self.deferred.front().map_or(m.est.translation, |(est, _)| est.translation);
            let mut residual = ResidualSums::new(self.running, origin);
            for (est, reference) in self.deferred.iter() {
                residual.push(&est.translation, &reference.translation);
            }
            self.residual = Some(residual);
        }
        if let Some(residual) = &mut self.residual {
            residual.push(&m.est.translation, &m.reference.translation);
        }
        if let Some((est, reference)) = self.deferred.push_evicting((m.est, m.reference)) {
            let (t, r) = ape_errors(&reference, &self.running.apply(&est));
            self.translation.push(t);
            self.rotation.push(r);
        }
    }

    /// The final alignment (or why there is none).
    pub(super) fn final_alignment(&self) -> Result<(Alignment, Option<f64>), String> {
        let Some((est, reference)) = self.first_pair else {
            return Err("no estimate pose matched the reference".into());
        };
        stages::fit_alignment(self.method, (&est, &reference), &self.fit).map_err(|e| e.to_string())
    }

    /// ATE SSE over every pair under `alignment`, from the residual sums once the deferred
    /// buffer has overflowed, else from the Umeyama sums (O(1)).
    pub(super) fn closed_form_sse(&self, alignment: &Alignment, fitted_sse: Option<f64>) -> f64 {
        if let Some(residual) = &self.residual {
            return residual.sse(alignment);
        }
        match (&self.all, fitted_sse) {
            (Some(all), _) if all.count() > self.fit.count() => all.sse_for(alignment),
            (_, Some(sse)) => sse,
            _ => self.fit.sse_for(alignment),
        }
    }

    /// The statistics under the final alignment for every deferred pair. When no pair left the
    /// buffer early every error is final and the batch's own statistics are used (median too);
    /// otherwise the early errors are online, and the ATE rmse and sse come from the closed form.
    pub(super) fn finish(&self, alignment: &Alignment, fitted_sse: Option<f64>) -> ApeResult {
        let finals = self.deferred.iter().map(|(est, reference)| ape_errors(reference, &alignment.apply(est)));
        if self.translation.run.count() == 0 {
            let (mut t, mut r): (Vec<f64>, Vec<f64>) = finals.unzip();
            return ApeResult {
                translation: ErrorStats::from_errors(&mut t),
                rotation: ErrorStats::from_errors(&mut r),
                all_final: true,
            };
        }
        let (mut t, mut r) = (self.translation.clone(), self.rotation.clone());
        for (et, er) in finals {
            t.push(et);
            r.push(er);
        }
        let mut translation = t.stats();
        if self.fitted()
            && let Some(s) = &mut translation
        {
            s.sse = self.closed_form_sse(alignment, fitted_sse);
            s.rmse = (s.sse / s.count as f64).sqrt();
        }
        ApeResult { translation, rotation: r.stats(), all_final: false }
    }

    /// The current ATE RMSE: O(1), allocation-free (one 3×3 SVD).
    pub(super) fn current_rmse(&self) -> Option<f64> {
        let n = self.matched();
        if n == 0 {
            return None;
        }
        let sse = if self.fitted() {
            let sol = self.fit.solve(self.method).ok()?;
            self.closed_form_sse(&sol.alignment, Some(sol.sse))
        } else {
            self.fit.sse_for(&self.running)
        };
        Some((sse.max(0.0) / n as f64).sqrt())
    }
}
