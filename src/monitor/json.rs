//! The JSON lines of `--json-lines`: one object per line, written key by key (`type`, `topic`,
//! `level` first) for snapshots, health changes, gaps in the health events, rejected samples and the
//! end.

use super::sample::active_names;
use super::state::Gap;
use posegauge_shared::wire::{HealthEvent, MetricsSnapshot, health_levels, health_rules, metrics_flags};

/// One JSON object written key by key (in this order: `type`, `topic`, `level` first).
pub(super) struct JsonLine(String);

impl JsonLine {
    pub(super) fn new(kind: &str, topic: Option<&str>, level: u32) -> Self {
        let line = JsonLine(String::from("{"));
        line.raw("type", kind).raw("topic", topic).raw("level", health_levels::name(level))
    }

    /// Adds `"key":value`; NaN and infinities become `null` (serde_json's float rule).
    pub(super) fn raw(mut self, key: &str, value: impl serde::Serialize) -> Self {
        if self.0.len() > 1 {
            self.0.push(',');
        }
        self.0.push_str(&serde_json::to_string(key).unwrap_or_default());
        self.0.push(':');
        self.0.push_str(&serde_json::to_string(&value).unwrap_or_else(|_| "null".into()));
        self
    }

    pub(super) fn finish(mut self) -> String {
        self.0.push('}');
        self.0
    }
}

/// `line` with `"FIELD":value` for every field of the struct `value`, in order. Destructured
/// without `..`: a new wire field fails to compile here until it is listed.
macro_rules! with_fields {
    ($line:expr, $value:expr, $ty:ident { $($field:ident),+ $(,)? }) => {{
        let $ty { $($field),+ } = $value;
        $line$(.raw(stringify!($field), $field))+
    }};
}

/// `{"type":"snapshot",...}`: every field of the snapshot by name, plus the level's and the
/// active rules' names and whether it is the final one.
pub(super) fn snapshot_line(topic: &str, s: &MetricsSnapshot) -> String {
    let line = JsonLine::new("snapshot", Some(topic), s.health_level)
        .raw("active_rules", active_names(s.health_active))
        .raw("final", s.flags & metrics_flags::FINAL != 0);
    with_fields!(
        line,
        *s,
        MetricsSnapshot {
            magic,
            version,
            flags,
            reserved,
            sequence,
            estimate_received,
            reference_received,
            estimate_lost,
            reference_lost,
            rejected,
            matched,
            reference_knots,
            matched_knots,
            last_estimate_stamp_ns,
            ate_rmse_m,
            rpe_translation_rmse_m,
            rpe_rotation_rmse_deg,
            r_p,
            r_r,
            latency_p50_ns,
            latency_p99_ns,
            window_ns,
            win_drift_translation_m_per_s,
            win_drift_rotation_deg_per_s,
            win_velocity_error_median_m_per_s,
            win_angular_velocity_error_median_deg_per_s,
            win_r_p,
            win_r_r,
            win_estimate_rate_hz,
            win_longest_estimate_gap_s,
            win_latency_p99_ns,
            confidence_last,
            win_confidence_min,
            health_level,
            health_active,
        }
    )
    .finish()
}

/// `{"type":"health",...}`: one change of one rule.
pub(super) fn health_line(topic: &str, e: &HealthEvent) -> String {
    let HealthEvent {
        magic: _,
        version: _,
        rule,
        level,
        previous_level,
        reserved: _,
        sequence,
        stamp_ns,
        raised_ns,
        value,
        threshold,
    } = *e;
    JsonLine::new("health", Some(topic), level)
        .raw("rule", health_rules::name(rule))
        .raw("rule_id", rule)
        .raw("previous_level", health_levels::name(previous_level))
        .raw("value", value)
        .raw("threshold", threshold)
        .raw("stamp_ns", stamp_ns)
        .raw("raised_ns", raised_ns)
        .raw("sequence", sequence)
        .finish()
}

pub(super) fn gap_line(topic: &str, g: &Gap) -> String {
    JsonLine::new("gap", Some(topic), g.level)
        .raw("service", "health")
        .raw("expected_sequence", g.expected)
        .raw("received_sequence", g.received)
        .raw("lost", g.lost())
        .raw("reason", g.reason)
        .finish()
}

pub(super) fn rejected_line(topic: &str, level: u32, service: &str, reason: &str, count: u64, total: u64) -> String {
    JsonLine::new("rejected", Some(topic), level)
        .raw("service", service)
        .raw("reason", reason)
        .raw("count", count)
        .raw("total", total)
        .finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(line: &str) -> serde_json::Value {
        serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
    }

    #[test]
    fn snapshot_lines_carry_every_field_and_nan_as_null() {
        let s = MetricsSnapshot { health_level: health_levels::WARN, health_active: 1 << 9, ..Default::default() };
        let line = snapshot_line("t", &s);
        assert!(line.starts_with(r#"{"type":"snapshot","topic":"t","level":"warn""#), "{line}");
        let v = parse(&line);
        let map = v.as_object().expect("object");
        // 35 wire fields plus type, topic, level, active_rules, final.
        assert_eq!(map.len(), 35 + 5, "{line}");
        assert_eq!(v["ate_rmse_m"], serde_json::Value::Null);
        assert_eq!(v["latency_p99_ns"], -1);
        assert_eq!(v["active_rules"], serde_json::json!(["latency"]));
        assert_eq!(v["final"], false);
    }

    #[test]
    fn health_lines_name_rule_and_levels() {
        let mut e = HealthEvent::new(health_rules::ESTIMATE_DROPOUT, health_levels::ERROR, health_levels::OK, 7);
        e.value = 0.5;
        let v = parse(&health_line("t", &e));
        assert_eq!(v["type"], "health");
        assert_eq!(v["rule"], "estimate_dropout");
        assert_eq!(v["level"], "error");
        assert_eq!(v["previous_level"], "ok");
        assert_eq!(v["value"], 0.5);
        assert_eq!(v["threshold"], serde_json::Value::Null);
        assert_eq!(v["sequence"], 7);
    }
}
