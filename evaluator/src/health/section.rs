//! [`HealthMonitor::finish`]: the report's `health` and `failure_awareness` sections (their
//! types are in [`crate::report`]).

use super::*;

impl HealthMonitor {
    /// The report's `health` section and, when the estimator sent confidence and a reference
    /// ran, its `failure_awareness`.
    pub fn finish(mut self) -> (HealthSection, Option<FailureAwareness>) {
        let final_level = self.level().0;
        let mut rules = Vec::with_capacity(RULES);
        let mut thresholds = Vec::with_capacity(RULES);
        for id in 0..RULES as u32 {
            let c = self.cfg.rules[id as usize];
            let name = health_rules::name(id);
            let mine = self.episodes.iter().filter(|e| e.rule == name);
            let warn = mine.clone().count() as u64;
            let error = mine.filter(|e| e.level == "error").count() as u64;
            let worst_value = self.rules[id as usize].worst;
            rules.push(RuleSummary { rule: name, enabled: c.enabled, warn, error, worst_value });
            let (w, e) = self.absolute_thresholds(id);
            thresholds.push(RuleThresholds {
                rule: name,
                enabled: c.enabled,
                warn: w,
                error: e,
                hold_s: c.hold_s,
                clear_s: c.clear_s,
            });
        }
        if let Some(start) = self.confidence_drop_open.take() {
            self.confidence_drops.push_evicting((start, i64::MAX));
        }
        let awareness = (self.confidence_samples > 0 && self.last_reference_ns.is_some()).then(|| {
            let margin = 1_000_000_000;
            let drops: Vec<(i64, i64)> = self.confidence_drops.iter().copied().collect();
            let mut degradations = self.degradations.clone();
            for d in &mut degradations {
                let end = d.cleared_ns.unwrap_or(i64::MAX);
                if let Some((start, _)) =
                    drops.iter().find(|(s, _)| *s >= d.onset_ns.saturating_sub(margin) && *s <= end)
                {
                    d.detected = true;
                    d.detection_delay_s = Some(start.saturating_sub(d.onset_ns) as f64 * 1e-9);
                }
            }
            let delays: Vec<f64> = degradations.iter().filter_map(|d| d.detection_delay_s).collect();
            let false_self_alarms = drops
                .iter()
                .filter(|(s, e)| {
                    !degradations.iter().any(|d| {
                        let end = d.cleared_ns.unwrap_or(i64::MAX).saturating_add(margin);
                        *s <= end && *e >= d.onset_ns.saturating_sub(margin)
                    })
                })
                .count() as u64;
            FailureAwareness {
                confidence_samples: self.confidence_samples,
                missed_failures: degradations.iter().filter(|d| !d.detected).count() as u64,
                detection_delay_s: (!delays.is_empty()).then(|| delays.iter().sum::<f64>() / delays.len() as f64),
                degradations,
                false_self_alarms,
                confidence_error_correlation: self.correlation.value(),
                correlation_samples: self.correlation.n,
            }
        });
        let summary = HealthSummary {
            max_level: health_levels::name(self.max_level),
            final_level: health_levels::name(final_level),
            changes: self.changes,
            unpublished: self.unpublished,
            episodes_not_listed: self.episodes_not_listed,
            rules,
        };
        (HealthSection { events: std::mem::take(&mut self.episodes), summary, thresholds }, awareness)
    }
}
