//! The hysteresis every rule goes through: a level is raised once its threshold has been crossed
//! for `hold_s`, and lowered once the value has been back within the lower level for `clear_s`;
//! each change becomes a [`HealthEvent`] and, for the report, an [`Episode`].

use super::*;

impl HealthMonitor {
    /// Feeds `value` of `rule` at stream time `now`; raises, escalates or clears with hysteresis.
    pub(super) fn update(&mut self, rule: u32, value: f64, now: i64) {
        let c = self.cfg.rules[rule as usize];
        if !c.enabled || !value.is_finite() {
            return;
        }
        let low_is_bad = LOW_IS_BAD.contains(&rule);
        let (warn, error) = self.absolute_thresholds(rule);
        let beyond = |t: f64| if low_is_bad { value < t } else { value > t };
        let target = if beyond(error) {
            health_levels::ERROR
        } else if beyond(warn) {
            health_levels::WARN
        } else {
            health_levels::OK
        };
        let s = &mut self.rules[rule as usize];
        if s.worst.is_none_or(|w| if low_is_bad { value < w } else { value > w }) {
            s.worst = Some(value);
        }
        if s.level != health_levels::OK {
            let worse = if low_is_bad { value < s.peak } else { value > s.peak };
            if worse || s.peak.is_nan() {
                s.peak = value;
            }
        }
        if target == s.level {
            s.candidate = s.level;
            s.candidate_since_ns = now;
            return;
        }
        if target != s.candidate {
            s.candidate = target;
            s.candidate_since_ns = now;
        }
        let wait = if target > s.level { c.hold_s } else { c.clear_s };
        if now.saturating_sub(s.candidate_since_ns) < ns(wait) {
            return;
        }
        let previous = s.level;
        s.level = target;
        self.change(rule, previous, target, value, now);
    }

    /// The thresholds of `rule` in its value's unit (`estimate_rate`: Hz from the fractions).
    pub(super) fn absolute_thresholds(&self, rule: u32) -> (f64, f64) {
        let c = self.cfg.rules[rule as usize];
        if rule == health_rules::ESTIMATE_RATE {
            let hz = self.expected_rate_hz.unwrap_or(f64::NAN);
            return (c.warn * hz, c.error * hz);
        }
        (c.warn, c.error)
    }

    pub(super) fn change(&mut self, rule: u32, previous: u32, level: u32, value: f64, now: i64) {
        let (warn, error) = self.absolute_thresholds(rule);
        let threshold = match level.max(previous) {
            health_levels::ERROR if level == health_levels::ERROR || previous == health_levels::ERROR => error,
            _ => warn,
        };
        let s = &mut self.rules[rule as usize];
        if previous == health_levels::OK {
            s.raised_ns = now;
            s.peak = value;
            if self.episodes.len() < MAX_EPISODES {
                self.episodes.push(Episode {
                    rule: health_rules::name(rule),
                    level: health_levels::name(level),
                    raised_ns: now,
                    cleared_ns: None,
                    value,
                    threshold,
                });
                s.episode = Some(self.episodes.len() - 1);
            } else {
                self.episodes_not_listed += 1;
                s.episode = None;
            }
        }
        if let Some(e) = s.episode.and_then(|i| self.episodes.get_mut(i)) {
            e.value = s.peak;
            if level == health_levels::ERROR {
                e.level = health_levels::name(level);
                e.threshold = error;
            }
            if level == health_levels::OK {
                e.cleared_ns = Some(now);
            }
        }
        let raised_ns = s.raised_ns;
        if level == health_levels::OK {
            s.episode = None;
        }
        self.max_level = self.max_level.max(level);
        self.changes += 1;
        self.on_change(rule, previous, level, now);
        let mut event = HealthEvent::new(rule, level, previous, self.event_sequence);
        self.event_sequence += 1;
        event.stamp_ns = now;
        event.raised_ns = raised_ns;
        event.value = value;
        event.threshold = threshold;
        if self.events.push_evicting(event).is_some() {
            self.unpublished += 1;
        }
    }

    /// Failure-awareness bookkeeping of a change.
    pub(super) fn on_change(&mut self, rule: u32, previous: u32, level: u32, now: i64) {
        let reference_based = matches!(
            rule,
            health_rules::DRIFT_TRANSLATION
                | health_rules::DRIFT_ROTATION
                | health_rules::VELOCITY_ERROR
                | health_rules::POSITION_JUMP
                | health_rules::ATTITUDE_JUMP
        );
        if reference_based
            && level != health_levels::OK
            && self.spread() >= MIN_SPREAD_M
            && self.align_fitted >= MIN_ALIGNMENT_PAIRS
        {
            self.alignment_frozen = true;
        }
        let measures_error = matches!(
            rule,
            health_rules::DRIFT_TRANSLATION | health_rules::DRIFT_ROTATION | health_rules::VELOCITY_ERROR
        );
        if measures_error {
            if previous == health_levels::OK && level != health_levels::OK {
                // One degradation at a time: a second rule joining an open one adds nothing.
                if self.degradations.last().is_none_or(|d| d.cleared_ns.is_some()) && self.degradations.len() < 64 {
                    self.degradations.push(Degradation {
                        rule: health_rules::name(rule),
                        onset_ns: self.onset_estimate().unwrap_or(now).min(now),
                        raised_ns: now,
                        cleared_ns: None,
                        detected: false,
                        detection_delay_s: None,
                    });
                }
            } else if level == health_levels::OK {
                let other_active =
                    [health_rules::DRIFT_TRANSLATION, health_rules::DRIFT_ROTATION, health_rules::VELOCITY_ERROR]
                        .iter()
                        .any(|r| *r != rule && self.rules[*r as usize].level != health_levels::OK);
                if !other_active && let Some(d) = self.degradations.last_mut().filter(|d| d.cleared_ns.is_none()) {
                    d.cleared_ns = Some(now);
                }
            }
        }
        if rule == health_rules::CONFIDENCE {
            if previous == health_levels::OK && level != health_levels::OK {
                self.confidence_drop_open = Some(now);
            } else if level == health_levels::OK
                && let Some(start) = self.confidence_drop_open.take()
            {
                self.confidence_drops.push_evicting((start, now));
            }
        }
    }
}
