//! What the monitor knows about one topic ([`TopicState`]): the newest snapshot, the level of each
//! health rule (from the events, kept in step with the snapshots' active bits), the recent changes,
//! the gaps in the health events' sequence ([`Gap`]) and the samples skipped.

use super::sample::RULES;
use posegauge_shared::wire::{HealthEvent, MetricsSnapshot, health_levels, health_rules, metrics_flags};
use std::collections::VecDeque;

/// Health changes kept per topic for the terminal view.
const RECENT_CHANGES: usize = 5;
/// A rule known active from a snapshot's `health_active` whose own level was not seen.
const LEVEL_ACTIVE_UNKNOWN: u32 = u32::MAX;

/// Health events a reader did not get: between `expected` and `received` (exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Gap {
    pub(super) expected: u64,
    pub(super) received: u64,
    /// `before_join`: sent before this monitor subscribed; `overwritten`: the monitor read too
    /// slowly and the oldest were overwritten (or the evaluator could not deliver them).
    pub(super) reason: &'static str,
    /// The topic's level before the event after the gap.
    pub(super) level: u32,
}

impl Gap {
    pub(super) fn lost(&self) -> u64 {
        self.received - self.expected
    }
}

/// Rejected samples of one service of a topic.
#[derive(Debug, Default, Clone)]
pub(super) struct Rejects {
    pub(super) total: u64,
    /// Rejected since the last report (warning, JSON line).
    pub(super) unreported: u64,
    pub(super) last_report_ns: Option<i64>,
    pub(super) last_reason: String,
}

/// What the monitor knows about one topic.
#[derive(Debug, Clone, Default)]
pub(super) struct TopicState {
    pub(super) name: String,
    pub(super) last: Option<MetricsSnapshot>,
    pub(super) last_snapshot_ns: Option<i64>,
    /// Last valid sample (either service), or the start.
    pub(super) last_activity_ns: i64,
    /// The evaluator sent its final snapshot.
    pub(super) finished: bool,
    /// Level of each rule: from the health events, kept in step with the snapshots' active bits.
    rule_levels: [u32; RULES],
    /// The topic's level: the newest snapshot's, moved by every health event after it.
    pub(super) level: u32,
    pub(super) active: u32,
    pub(super) recent: VecDeque<HealthEvent>,
    next_health_sequence: Option<u64>,
    pub(super) health_lost: u64,
    pub(super) rejected_metrics: Rejects,
    pub(super) rejected_health: Rejects,
    pub(super) receive_errors: u64,
    /// Plain output: when the last snapshot line was printed.
    pub(super) last_plain_ns: Option<i64>,
    /// Publishers on the metrics service at the last check (`None`: not checked yet).
    pub(super) publishers: Option<usize>,
}

impl TopicState {
    /// Nothing known yet (every level the default, [`health_levels::OK`]), active since `now`.
    pub(super) fn new(name: &str, now: i64) -> Self {
        const _: () = assert!(health_levels::OK == 0, "the levels' default");
        TopicState { name: name.to_string(), last_activity_ns: now, ..TopicState::default() }
    }

    pub(super) fn rejected(&self) -> u64 {
        self.rejected_metrics.total + self.rejected_health.total
    }

    /// Takes a valid health event: the gap before it, if any.
    pub(super) fn apply_health(&mut self, e: &HealthEvent, now: i64) -> Option<Gap> {
        self.last_activity_ns = now;
        let gap = match self.next_health_sequence {
            None if e.sequence > 0 => {
                Some(Gap { expected: 0, received: e.sequence, reason: "before_join", level: self.level })
            }
            Some(expected) if e.sequence > expected => {
                Some(Gap { expected, received: e.sequence, reason: "overwritten", level: self.level })
            }
            // Lower than expected: a new evaluator counts from 0 again.
            _ => None,
        };
        if let Some(g) = &gap
            && g.reason == "overwritten"
        {
            self.health_lost += g.lost();
        }
        self.next_health_sequence = Some(e.sequence.saturating_add(1));
        let rule = e.rule as usize;
        self.rule_levels[rule] = e.level;
        if e.level == health_levels::OK {
            self.active &= !(1 << rule);
        } else {
            self.active |= 1 << rule;
        }
        self.level = self.known_level();
        if self.recent.len() == RECENT_CHANGES {
            self.recent.pop_front();
        }
        self.recent.push_back(*e);
        gap
    }

    /// The highest level of the active rules (a rule of unknown level counts as the snapshot's).
    fn known_level(&self) -> u32 {
        let snapshot_level = self.last.map_or(health_levels::OK, |s| s.health_level);
        self.rule_levels
            .iter()
            .map(|&l| if l == LEVEL_ACTIVE_UNKNOWN { snapshot_level.max(health_levels::WARN) } else { l })
            .max()
            .unwrap_or(health_levels::OK)
    }

    /// Takes a valid snapshot; `false` when it only repeats the final one (not shown again).
    pub(super) fn apply_snapshot(&mut self, s: &MetricsSnapshot, now: i64) -> bool {
        self.last_activity_ns = now;
        let is_final = s.flags & metrics_flags::FINAL != 0;
        if self.finished && is_final {
            // The evaluator sends its final snapshot three times.
            return false;
        }
        self.last = Some(*s);
        self.last_snapshot_ns = Some(now);
        self.level = s.health_level;
        self.active = s.health_active;
        for (r, level) in self.rule_levels.iter_mut().enumerate() {
            *level = if s.health_active & (1 << r) == 0 {
                health_levels::OK
            } else if *level == health_levels::OK || *level == LEVEL_ACTIVE_UNKNOWN {
                // Active, but its change was not seen: WARN when that is the topic's level.
                if s.health_level == health_levels::WARN { health_levels::WARN } else { LEVEL_ACTIVE_UNKNOWN }
            } else {
                // No active rule is above the snapshot's level (a lowering may have been missed).
                (*level).min(s.health_level)
            };
        }
        // A snapshot that is not final after a final one: a new evaluator on the topic.
        self.finished = is_final;
        true
    }

    /// `estimate_dropout (error), latency (warn)`.
    pub(super) fn active_text(&self) -> String {
        let names: Vec<String> = (0..RULES)
            .filter(|&r| self.active & (1 << r) != 0)
            .map(|r| match self.rule_levels[r] {
                l @ (health_levels::WARN | health_levels::ERROR) => {
                    format!("{} ({})", health_rules::name(r as u32), health_levels::name(l))
                }
                _ => health_rules::name(r as u32).to_string(),
            })
            .collect();
        if names.is_empty() { "none".into() } else { names.join(", ") }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_gaps_are_found() {
        let mut t = TopicState::new("t", 0);
        let ev = |seq| HealthEvent::new(0, 1, 0, seq);
        assert_eq!(t.apply_health(&ev(0), 0), None);
        assert_eq!(t.apply_health(&ev(1), 0), None);
        let g = t.apply_health(&ev(5), 0).expect("gap");
        assert_eq!((g.expected, g.received, g.lost(), g.reason), (2, 5, 3, "overwritten"));
        assert_eq!(t.health_lost, 3);
        // A new evaluator starts at 0 again: no gap.
        assert_eq!(t.apply_health(&ev(0), 0), None);
        let mut late = TopicState::new("t", 0);
        assert_eq!(late.apply_health(&ev(4), 0).map(|g| g.reason), Some("before_join"));
        assert_eq!(late.health_lost, 0);
    }

    #[test]
    fn levels_follow_events_and_snapshots() {
        let mut t = TopicState::new("t", 0);
        t.apply_health(&HealthEvent::new(9, health_levels::WARN, health_levels::OK, 0), 0);
        t.apply_health(&HealthEvent::new(0, health_levels::ERROR, health_levels::OK, 1), 0);
        assert_eq!(t.level, health_levels::ERROR);
        assert_eq!(t.active_text(), "estimate_dropout (error), latency (warn)");
        t.apply_health(&HealthEvent::new(0, health_levels::OK, health_levels::ERROR, 2), 0);
        assert_eq!(t.level, health_levels::WARN);
        let s = MetricsSnapshot { health_level: health_levels::OK, ..Default::default() };
        assert!(t.apply_snapshot(&s, 0));
        assert_eq!((t.level, t.active), (health_levels::OK, 0));
        let fin = MetricsSnapshot { flags: metrics_flags::FINAL, sequence: 1, ..s };
        assert!(t.apply_snapshot(&fin, 0));
        assert!(t.finished);
        assert!(!t.apply_snapshot(&MetricsSnapshot { sequence: 2, ..fin }, 0), "repeated final");
    }
}
