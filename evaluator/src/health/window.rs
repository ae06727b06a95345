//! What the monitor is fed (accepted and rejected samples, decided pairs and knots, ticks), the
//! stream clock the rules run on, and the windowed metrics of the snapshot.

use super::*;

impl HealthMonitor {
    pub(super) fn reference_present(&self, mono_ns: i64) -> bool {
        self.last_reference_ns.is_some()
            && !self.reference_ended
            && mono_ns - self.last_reference_mono <= REFERENCE_PRESENT_NS
    }

    /// Stream time now (module doc), or `None` before any sample.
    pub(super) fn stream_now(&self, mono_ns: i64) -> Option<i64> {
        if self.reference_present(mono_ns) {
            let r = self.last_reference_ns?;
            return Some(self.last_estimate_ns.map_or(r, |e| e.max(r)));
        }
        let e = self.last_estimate_ns?;
        if self.estimate_ended {
            return Some(e);
        }
        Some(e.saturating_add((mono_ns - self.last_estimate_mono).max(0)))
    }

    /// An accepted reference sample.
    pub fn on_reference(&mut self, stamp_ns: i64, mono_ns: i64) {
        self.last_reference_ns = Some(self.last_reference_ns.map_or(stamp_ns, |l| l.max(stamp_ns)));
        self.last_reference_mono = mono_ns;
        self.check_time(mono_ns);
    }

    /// The reference stream ended (or was reset: `false` again).
    pub fn set_reference_ended(&mut self, ended: bool) {
        self.reference_ended = ended;
    }

    /// The estimate stream ended.
    pub fn set_estimate_ended(&mut self, ended: bool) {
        self.estimate_ended = ended;
    }

    /// An estimate sample the evaluator rejected for a decreasing stamp.
    pub fn on_backwards_stamp(&mut self, mono_ns: i64) {
        self.backwards.push_evicting(mono_ns);
        self.check_time(mono_ns);
    }

    /// A received sample's transport latency (either stream).
    pub fn on_latency(&mut self, received_mono_ns: i64, latency_ns: i64) {
        self.latencies.push_evicting((received_mono_ns, latency_ns));
    }

    /// An accepted estimate sample. `monotonic_stamp`: its stamp is this host's `CLOCK_MONOTONIC`.
    pub fn on_estimate(
        &mut self,
        stamp_ns: i64,
        pose: &Pose,
        confidence: Option<f64>,
        monotonic_stamp: bool,
        mono_ns: i64,
    ) {
        if let Some(last) = self.last_estimate_ns
            && stamp_ns > last
            && self.learned_len < LEARN_INTERVALS
            && self.cfg.expected_rate_hz.is_none()
        {
            self.learned[self.learned_len] = stamp_ns.saturating_sub(last);
            self.learned_len += 1;
            if self.learned_len == LEARN_INTERVALS {
                let mut sorted = self.learned;
                sorted.sort_unstable();
                let median = sorted[LEARN_INTERVALS / 2];
                if median > 0 {
                    self.expected_rate_hz = Some(1e9 / median as f64);
                }
            }
        }
        let previous = self.estimates.back().copied();
        self.last_estimate_ns = Some(stamp_ns);
        self.last_estimate_mono = mono_ns;
        self.first_estimate_ns.get_or_insert(stamp_ns);
        let now = self.stream_now(mono_ns).unwrap_or(stamp_ns);
        // Motion over the baseline: the newest sample at least the baseline back.
        let baseline = ns(self.cfg.motion_baseline_s);
        let (p, r) = (pose.translation, pose.rotation);
        let mut v = None;
        let back = self.estimates.newest_where(|s| stamp_ns.saturating_sub(s) >= baseline).copied();
        if let Some(b) = back
            && stamp_ns.saturating_sub(b.stamp_ns) <= baseline.saturating_mul(2)
        {
            let dt = stamp_ns.saturating_sub(b.stamp_ns) as f64 * 1e-9;
            let velocity = (p - b.p) / dt;
            v = Some(velocity);
            self.update(health_rules::SPEED, velocity.norm(), now);
            self.update(
                health_rules::ANGULAR_RATE,
                kitti_rotation_error(&(b.r.transpose() * r)).to_degrees() / dt,
                now,
            );
            if let Some(vb) = b.v {
                self.update(health_rules::ACCELERATION, (velocity - vb).norm() / dt, now);
            }
        }
        // Reference-free one-step jumps (with a reference, the pairs judge them).
        if let Some(prev) = previous
            && !self.reference_present(mono_ns)
            && stamp_ns > prev.stamp_ns
        {
            let dt = stamp_ns.saturating_sub(prev.stamp_ns) as f64 * 1e-9;
            let jump = (p - prev.p).norm() - self.cfg.max_speed * dt;
            let turn = kitti_rotation_error(&(prev.r.transpose() * r)).to_degrees() - self.cfg.max_angular_rate * dt;
            self.update(health_rules::POSITION_JUMP, jump.max(0.0), now);
            self.update(health_rules::ATTITUDE_JUMP, turn.max(0.0), now);
        }
        if let Some(c) = confidence {
            self.confidence_last = c;
            self.confidence_samples += 1;
            self.update(health_rules::CONFIDENCE, c, now);
            self.confidences_by_stamp.push_evicting((stamp_ns, c));
        }
        // Ahead of stream time: of the reference's stamps, or of this host's clock.
        if monotonic_stamp {
            self.update(health_rules::STAMP_FUTURE, stamp_ns.saturating_sub(mono_ns) as f64 * 1e-9, now);
        } else if self.reference_present(mono_ns)
            && let Some(r) = self.last_reference_ns
        {
            self.update(health_rules::STAMP_FUTURE, stamp_ns.saturating_sub(r) as f64 * 1e-9, now);
        }
        self.estimates.push_evicting(EstPoint { stamp_ns, p, r, v, confidence: confidence.unwrap_or(f64::NAN) });
        self.check_time(mono_ns);
    }

    /// The onset of the current run of drift pairs: a drift pair over the delta `δ` grows
    /// linearly for `δ` after a step in the error rate, so the first pair beyond half the warning
    /// threshold, at rate `r₁`, lies `δ·r₁/r_max` after the onset (`r_max`: the highest rate within
    /// `δ` of it).
    pub(super) fn onset_estimate(&self) -> Option<i64> {
        let (start, first) = self.drift_run_start?;
        let peak = self.drift_run_peak.max(first);
        let back = ns(self.cfg.drift_delta_s) as f64 * (first / peak);
        Some(start.saturating_sub(back as i64))
    }

    /// RMS distance of the paired reference positions from their centroid, m.
    pub(super) fn spread(&self) -> f64 {
        if self.spread_n == 0 { 0.0 } else { (self.spread_m2 / self.spread_n as f64).sqrt() }
    }

    /// A matched pair the engine decided (estimate stamp, estimate and reference pose there).
    /// The reference-based jump and drift rules start once the paired reference positions
    /// spread [`MIN_SPREAD_M`] (before that the alignment that maps the estimate's world onto
    /// the reference's is not determined).
    pub fn on_pair(&mut self, stamp_ns: i64, est: &Pose, reference: &Pose, mono_ns: i64) {
        self.spread_n += 1;
        let d = reference.translation - self.spread_mean;
        self.spread_mean += d / self.spread_n as f64;
        self.spread_m2 += d.dot(&(reference.translation - self.spread_mean));
        let judged = self.spread() >= MIN_SPREAD_M;
        let now = self.stream_now(mono_ns).unwrap_or(stamp_ns);
        let (scale, g) = (self.scale, self.align_rotation);
        // Translation: world-frame displacements under the running alignment; rotation: the
        // relative rotations (frame-invariant).
        let error = |a: &Matched, est: &Pose, reference: &Pose| {
            let de = g * (est.translation - a.est.translation) * scale;
            let dr = reference.translation - a.reference.translation;
            let (re, _) = relative(&a.est, est);
            let (rr, _) = relative(&a.reference, reference);
            ((de - dr).norm(), kitti_rotation_error(&(rr.transpose() * re)).to_degrees())
        };
        if let Some(prev) = self.pairs.back().copied()
            && stamp_ns > prev.stamp_ns
            && judged
        {
            let (t, r) = error(&prev, est, reference);
            self.update(health_rules::POSITION_JUMP, t, now);
            self.update(health_rules::ATTITUDE_JUMP, r, now);
        }
        // The drift pair: the newest pair at least the drift delta back (at most twice it).
        let delta = ns(self.cfg.drift_delta_s);
        let back = self.pairs.newest_where(|s| stamp_ns.saturating_sub(s) >= delta).copied();
        if let Some(a) = back
            && stamp_ns.saturating_sub(a.stamp_ns) <= delta.saturating_mul(2)
            && judged
        {
            let dt = stamp_ns.saturating_sub(a.stamp_ns) as f64 * 1e-9;
            let (t, r) = error(&a, est, reference);
            let drift = DriftPoint { stamp_ns, translation: t / dt, rotation_deg: r / dt };
            self.drifts.push_evicting(drift);
            let half_warn = 0.5 * self.cfg.rules[health_rules::DRIFT_TRANSLATION as usize].warn;
            if drift.translation > half_warn {
                let (start, _) = *self.drift_run_start.get_or_insert((stamp_ns, drift.translation));
                if stamp_ns.saturating_sub(start) <= delta {
                    self.drift_run_peak = self.drift_run_peak.max(drift.translation);
                }
                // Refine the open degradation's onset while the run's rate still grows.
                if let Some(onset) = self.onset_estimate()
                    && let Some(d) = self.degradations.last_mut().filter(|d| d.cleared_ns.is_none())
                    && stamp_ns.saturating_sub(start) <= delta
                    && start <= d.raised_ns
                {
                    d.onset_ns = onset.min(d.raised_ns);
                }
            } else {
                self.drift_run_start = None;
                self.drift_run_peak = 0.0;
            }
            let window = ns(self.cfg.drift_window_s);
            if let Some((t, r)) = self.drift_rms(stamp_ns, window) {
                self.update(health_rules::DRIFT_TRANSLATION, t, now);
                self.update(health_rules::DRIFT_ROTATION, r, now);
            }
            // The confidence this estimate carried, against its drift.
            while self.confidences_by_stamp.front().is_some_and(|(s, _)| *s < stamp_ns) {
                self.confidences_by_stamp.pop_front();
            }
            if let Some((s, c)) = self.confidences_by_stamp.front().copied()
                && s == stamp_ns
            {
                self.correlation.push(c, drift.translation);
            }
        }
        self.pairs.push_evicting(Matched { stamp_ns, est: *est, reference: *reference });
    }

    /// A knot the engine decided: `errors` = `(d_v, d_ω)` when both streams have it, `None` for
    /// a reference-only knot (it counts in the windowed `|G|`).
    pub fn on_knot(&mut self, knot_ns: i64, errors: Option<(f64, f64)>, mono_ns: i64) {
        self.knots.push_evicting(KnotPoint { ns: knot_ns, errors });
        if errors.is_none() {
            return;
        }
        if let Some(median) = self.knot_median(knot_ns, ns(self.cfg.velocity_window_s), |dv, _| dv) {
            let now = self.stream_now(mono_ns).unwrap_or(knot_ns);
            self.update(health_rules::VELOCITY_ERROR, median, now);
        }
    }

    /// The RMS translation and rotation drift rates of the drift pairs less than `window` before
    /// `now`.
    fn drift_rms(&self, now: i64, window: i64) -> Option<(f64, f64)> {
        let (mut n, mut st, mut sr) = (0usize, 0.0, 0.0);
        for d in self.drifts.newest_while(|s| now.saturating_sub(s) < window) {
            n += 1;
            st += d.translation * d.translation;
            sr += d.rotation_deg * d.rotation_deg;
        }
        (n > 0).then(|| ((st / n as f64).sqrt(), (sr / n as f64).sqrt()))
    }

    /// The median of `pick(d_v, d_ω)` over the matched knots less than `window` before
    /// `newest_ns` (as many as the scratch holds, newest first).
    fn knot_median(&mut self, newest_ns: i64, window: i64, pick: fn(f64, f64) -> f64) -> Option<f64> {
        let mut n = 0;
        for k in self.knots.newest_while(|s| newest_ns.saturating_sub(s) < window) {
            if let Some((dv, dw)) = k.errors
                && n < self.scratch.len()
            {
                self.scratch[n] = pick(dv, dw);
                n += 1;
            }
        }
        (n > 0).then(|| median_of(&mut self.scratch[..n]))
    }

    /// Time goes on (a sample arrived, or the evaluator's tick): the rules that depend on time
    /// alone (dropout, rate, backwards stamps).
    pub fn check_time(&mut self, mono_ns: i64) {
        let Some(now) = self.stream_now(mono_ns) else { return };
        if let Some(last) = self.last_estimate_ns
            && !self.estimate_ended
        {
            self.update(health_rules::ESTIMATE_DROPOUT, now.saturating_sub(last).max(0) as f64 * 1e-9, now);
            let window = ns(self.cfg.rate_window_s);
            let started = self.first_estimate_ns.is_some_and(|f| now.saturating_sub(f) >= window);
            if started && self.expected_rate_hz.is_some() {
                let count = self.estimates.count_while(|s| now.saturating_sub(s) < window);
                self.update(health_rules::ESTIMATE_RATE, count as f64 / self.cfg.rate_window_s, now);
            }
        }
        let window = ns(self.cfg.rate_window_s);
        let recent = self.backwards.iter().filter(|t| mono_ns - **t < window).count();
        self.update(health_rules::STAMP_BACKWARDS, recent as f64, now);
    }

    /// The evaluator's periodic tick: time-based rules and the latency rule.
    pub fn tick(&mut self, mono_ns: i64) {
        self.check_time(mono_ns);
        let Some(now) = self.stream_now(mono_ns) else { return };
        let window = ns(self.cfg.rate_window_s);
        if let Some(p99) = self.latency_p99(mono_ns, window) {
            self.update(health_rules::LATENCY, p99 as f64 * 1e-6, now);
        }
    }

    /// p99 of the transport latencies received within `window` of `mono_ns`, ns.
    pub(super) fn latency_p99(&mut self, mono_ns: i64, window: i64) -> Option<i64> {
        let mut n = 0;
        for (t, l) in self.latencies.iter().rev() {
            if mono_ns - t >= window || n == self.scratch.len() {
                break;
            }
            self.scratch[n] = *l as f64;
            n += 1;
        }
        (n > 0).then(|| quantile_of(&mut self.scratch[..n], 0.99) as i64)
    }

    /// Fills the windowed fields and the health level of `s`.
    pub fn fill_snapshot(&mut self, s: &mut MetricsSnapshot, mono_ns: i64) {
        let window = ns(self.cfg.window_s);
        s.window_ns = window;
        let (level, active) = self.level();
        s.health_level = level;
        s.health_active = active;
        s.confidence_last = self.confidence_last;
        s.win_latency_p99_ns = self.latency_p99(mono_ns, window).unwrap_or(-1);
        let Some(now) = self.stream_now(mono_ns) else { return };
        if let Some((t, r)) = self.drift_rms(now, window) {
            (s.win_drift_translation_m_per_s, s.win_drift_rotation_deg_per_s) = (t, r);
        }
        // Knots: medians of both errors, and R_p, R_r over the window's knots.
        let (mut g, mut e, mut sum_v, mut sum_w) = (0u64, 0u64, 0.0, 0.0);
        let newest_knot = self.knots.back().map_or(now, |k| k.ns);
        for k in self.knots.newest_while(|s| newest_knot.saturating_sub(s) < window) {
            g += 1;
            if let Some((dv, dw)) = k.errors {
                e += 1;
                sum_v += (-self.kappa * dv).exp();
                sum_w += (-self.kappa * dw).exp();
            }
        }
        if g > 0 {
            s.win_r_p = 2.0 * sum_v / (g + e) as f64;
            s.win_r_r = 2.0 * sum_w / (g + e) as f64;
        }
        if let Some(m) = self.knot_median(newest_knot, window, |dv, _| dv) {
            s.win_velocity_error_median_m_per_s = m;
        }
        if let Some(m) = self.knot_median(newest_knot, window, |_, dw| dw.to_degrees()) {
            s.win_angular_velocity_error_median_deg_per_s = m;
        }
        // Estimates: rate, longest gap and lowest confidence over the window.
        let (mut count, mut longest, mut newer, mut min_conf) = (0u64, 0i64, None::<i64>, f64::NAN);
        for p in self.estimates.newest_while(|s| now.saturating_sub(s) < window) {
            count += 1;
            if let Some(n) = newer {
                longest = longest.max(n.saturating_sub(p.stamp_ns));
            }
            newer = Some(p.stamp_ns);
            if p.confidence.is_finite() && (min_conf.is_nan() || p.confidence < min_conf) {
                min_conf = p.confidence;
            }
        }
        if let Some(last) = self.last_estimate_ns {
            longest = longest.max(now.saturating_sub(last));
        }
        let span = self.first_estimate_ns.map_or(0, |f| now.saturating_sub(f).min(window));
        if span > 0 {
            s.win_estimate_rate_hz = count as f64 / (span as f64 * 1e-9);
        }
        s.win_longest_estimate_gap_s = longest as f64 * 1e-9;
        s.win_confidence_min = min_conf;
    }
}
