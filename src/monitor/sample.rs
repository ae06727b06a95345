//! Validation of untrusted samples: a snapshot or health event read from shared memory was written
//! by another process, so one with a wrong magic, wire version, level, rule or flag is skipped
//! (and counted) instead of shown.

use posegauge_shared::wire::{
    HEALTH_MAGIC, HealthEvent, METRICS_MAGIC, MetricsSnapshot, WIRE_VERSION, health_levels, health_rules, metrics_flags,
};

/// Number of health rules of this wire version.
pub(super) const RULES: usize = health_rules::NAMES.len();
/// Every bit of [`MetricsSnapshot::health_active`] this version defines.
const KNOWN_RULE_BITS: u32 = (1 << RULES) - 1;
/// Every bit of [`MetricsSnapshot::flags`] this version defines.
const KNOWN_METRICS_FLAGS: u32 = metrics_flags::FINAL | metrics_flags::REFERENCE_ENDED | metrics_flags::ESTIMATE_ENDED;

/// Why a snapshot is skipped, or `Ok`.
pub(super) fn check_snapshot(s: &MetricsSnapshot) -> Result<(), String> {
    if s.magic != METRICS_MAGIC {
        return Err(format!("wrong magic 0x{:08x} (a MetricsSnapshot has 0x{METRICS_MAGIC:08x})", s.magic));
    }
    if s.version != WIRE_VERSION {
        return Err(format!("wire version {} (this build speaks {WIRE_VERSION})", s.version));
    }
    if s.flags & !KNOWN_METRICS_FLAGS != 0 {
        return Err(format!("unknown flags 0x{:x}", s.flags & !KNOWN_METRICS_FLAGS));
    }
    if s.health_level > health_levels::ERROR {
        return Err(format!("health_level {} (0 ..= 2)", s.health_level));
    }
    if s.health_active & !KNOWN_RULE_BITS != 0 {
        return Err(format!("health_active names unknown rules (bits 0x{:x})", s.health_active & !KNOWN_RULE_BITS));
    }
    Ok(())
}

/// Why a health event is skipped, or `Ok`.
pub(super) fn check_health(e: &HealthEvent) -> Result<(), String> {
    if e.magic != HEALTH_MAGIC {
        return Err(format!("wrong magic 0x{:08x} (a HealthEvent has 0x{HEALTH_MAGIC:08x})", e.magic));
    }
    if e.version != WIRE_VERSION {
        return Err(format!("wire version {} (this build speaks {WIRE_VERSION})", e.version));
    }
    if e.rule as usize >= RULES {
        return Err(format!("rule {} (0 ..= {})", e.rule, RULES - 1));
    }
    if e.level > health_levels::ERROR || e.previous_level > health_levels::ERROR {
        return Err(format!("level {} after {} (0 ..= 2)", e.level, e.previous_level));
    }
    Ok(())
}

/// Names of the rules whose bits are set.
pub(super) fn active_names(active: u32) -> Vec<&'static str> {
    (0..RULES as u32).filter(|r| active & (1 << r) != 0).map(health_rules::name).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untrusted_samples_are_checked() {
        let ok = HealthEvent::new(0, 1, 0, 0);
        assert!(check_health(&ok).is_ok());
        assert!(check_health(&HealthEvent { magic: 0, ..ok }).is_err());
        assert!(check_health(&HealthEvent { version: 1, ..ok }).is_err());
        assert!(check_health(&HealthEvent { rule: RULES as u32, ..ok }).is_err());
        assert!(check_health(&HealthEvent { level: 3, ..ok }).is_err());
        assert!(check_health(&HealthEvent { previous_level: u32::MAX, ..ok }).is_err());
        let s = MetricsSnapshot::default();
        assert!(check_snapshot(&s).is_ok());
        assert!(check_snapshot(&MetricsSnapshot { magic: HEALTH_MAGIC, ..s }).is_err());
        assert!(check_snapshot(&MetricsSnapshot { health_level: 3, ..s }).is_err());
        assert!(check_snapshot(&MetricsSnapshot { health_active: 1 << RULES, ..s }).is_err());
        assert!(check_snapshot(&MetricsSnapshot { flags: 1 << 7, ..s }).is_err());
    }
}
