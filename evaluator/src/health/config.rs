//! Thresholds of the health rules: defaults, `--health FILE` (TOML) and `KEY=VALUE` overrides,
//! one validation for all of them.
//!
//! Keys (the same in the file and in `listen --health-set KEY=VALUE`): the top-level settings of
//! [`HealthConfig`] (`window_s`, `max_speed`, …) and `RULE.FIELD` for every rule of
//! [`health_rules::NAMES`] with `FIELD` one of `enabled`, `warn`, `error`, `hold_s`, `clear_s`
//! (in the file: a `[RULE]` table). Unknown keys and bad values are errors naming the key.

use posegauge_shared::wire::health_rules;
use std::path::Path;

/// Rules whose value is bad when it is *low* (the others: when it is high).
pub const LOW_IS_BAD: [u32; 2] = [health_rules::ESTIMATE_RATE, health_rules::CONFIDENCE];

/// One rule's thresholds and timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleConfig {
    /// The rule is evaluated.
    pub enabled: bool,
    /// WARN beyond this (above, or below for [`LOW_IS_BAD`] rules).
    pub warn: f64,
    /// ERROR beyond this.
    pub error: f64,
    /// A level is raised once the value has been beyond its threshold this long, seconds of
    /// stream time (0: at once).
    pub hold_s: f64,
    /// A level is cleared once the value has been back within it this long, seconds.
    pub clear_s: f64,
}

impl RuleConfig {
    const fn new(warn: f64, error: f64, hold_s: f64, clear_s: f64) -> Self {
        Self { enabled: true, warn, error, hold_s, clear_s }
    }
}

/// Every setting of the health monitor. [`Default`] is documented in README ("Health").
#[derive(Debug, Clone, PartialEq)]
pub struct HealthConfig {
    /// Window of the windowed metrics in the snapshot, seconds of stream time (`--window`).
    pub window_s: f64,
    /// Speed limit of the platform, m/s: the `speed` rule warns above it and errs above 1.5×;
    /// the reference-free `position_jump` counts displacement beyond it.
    pub max_speed: f64,
    /// Angular-rate limit, degrees/s (`angular_rate`, reference-free `attitude_jump`).
    pub max_angular_rate: f64,
    /// Acceleration limit, m/s² (`acceleration`).
    pub max_acceleration: f64,
    /// Expected estimate rate, Hz (`estimate_rate`); `None`: learned from the first 32 intervals.
    pub expected_rate_hz: Option<f64>,
    /// Baseline of the speed, angular-rate and acceleration estimates, seconds.
    pub motion_baseline_s: f64,
    /// Delta of the drift pairs (`drift_*`), seconds.
    pub drift_delta_s: f64,
    /// Window over which the `drift_*` rules take the RMSE of the drift pairs, seconds.
    pub drift_window_s: f64,
    /// Window of the `velocity_error` median, seconds.
    pub velocity_window_s: f64,
    /// Window of `estimate_rate`, `stamp_backwards` and `latency`, seconds.
    pub rate_window_s: f64,
    /// Per rule, by [`health_rules`] id.
    pub rules: [RuleConfig; health_rules::NAMES.len()],
}

impl Default for HealthConfig {
    fn default() -> Self {
        let max_speed = 10.0;
        let max_angular_rate = 720.0;
        let max_acceleration = 30.0;
        Self {
            window_s: 10.0,
            max_speed,
            max_angular_rate,
            max_acceleration,
            expected_rate_hz: None,
            motion_baseline_s: 0.5,
            drift_delta_s: 0.5,
            drift_window_s: 0.5,
            velocity_window_s: 1.0,
            rate_window_s: 1.0,
            rules: [
                // estimate_dropout: seconds without an estimate.
                RuleConfig::new(0.5, 2.0, 0.0, 0.1),
                // estimate_rate: fraction of the expected rate.
                RuleConfig::new(0.5, 0.2, 0.5, 0.25),
                // stamp_backwards: samples with a decreasing stamp in the rate window.
                RuleConfig::new(1.0, 5.0, 0.0, 1.0),
                // stamp_future: seconds ahead of stream time.
                RuleConfig::new(0.5, 5.0, 0.0, 0.5),
                // position_jump: m.
                RuleConfig::new(0.4, 1.5, 0.0, 0.5),
                // attitude_jump: degrees.
                RuleConfig::new(15.0, 45.0, 0.0, 0.5),
                // speed, angular_rate, acceleration: their limits (set from max_* below).
                RuleConfig::new(max_speed, 1.5 * max_speed, 0.25, 0.5),
                RuleConfig::new(max_angular_rate, 1.5 * max_angular_rate, 0.25, 0.5),
                RuleConfig::new(max_acceleration, 1.5 * max_acceleration, 0.25, 0.5),
                // latency: ms (at --max it includes the evaluator's backlog, at most a buffer).
                RuleConfig::new(200.0, 1000.0, 1.0, 1.0),
                // confidence: the estimator's own, 1 = fully confident.
                RuleConfig::new(0.5, 0.2, 0.0, 0.5),
                // drift_translation: m per second of travel.
                RuleConfig::new(0.4, 0.8, 0.0, 0.0),
                // drift_rotation: degrees per second of travel.
                RuleConfig::new(30.0, 90.0, 0.0, 0.0),
                // velocity_error: m/s.
                RuleConfig::new(1.2, 2.4, 0.0, 0.0),
            ],
        }
    }
}

/// Why a health setting is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HealthConfigError {
    /// The key names no setting.
    #[error("unknown health setting {key:?}{hint}")]
    UnknownKey {
        /// The key.
        key: String,
        /// ", did you mean …?" or the list of keys.
        hint: String,
    },
    /// The value does not fit the setting.
    #[error("health setting {key} = {value}: {why}")]
    BadValue {
        /// The key.
        key: String,
        /// The value as given.
        value: String,
        /// What is wrong.
        why: String,
    },
    /// `KEY=VALUE` without `=`.
    #[error("health setting {0:?}: expected KEY=VALUE (e.g. drift_translation.warn=0.3)")]
    NotKeyValue(String),
    /// The file could not be read or parsed.
    #[error("{path}: {why}")]
    File {
        /// The file.
        path: String,
        /// Read or TOML error.
        why: String,
    },
}

/// A top-level setting: its key, its value (`None`: unset), and how `set` writes it.
type TopKey = (&'static str, fn(&HealthConfig) -> Option<f64>, fn(&mut HealthConfig, f64));

/// The top-level settings, in the order an unknown key's hint lists them. The three `max_*`
/// limits also set their rule's `warn` (the limit) and `error` (1.5× the limit).
const TOP_KEYS: [TopKey; 10] = [
    ("window_s", |c| Some(c.window_s), |c, v| c.window_s = v),
    ("max_speed", |c| Some(c.max_speed), |c, v| c.max_speed = c.limit(health_rules::SPEED, v)),
    (
        "max_angular_rate",
        |c| Some(c.max_angular_rate),
        |c, v| c.max_angular_rate = c.limit(health_rules::ANGULAR_RATE, v),
    ),
    (
        "max_acceleration",
        |c| Some(c.max_acceleration),
        |c, v| c.max_acceleration = c.limit(health_rules::ACCELERATION, v),
    ),
    ("expected_rate_hz", |c| c.expected_rate_hz, |c, v| c.expected_rate_hz = Some(v)),
    ("motion_baseline_s", |c| Some(c.motion_baseline_s), |c, v| c.motion_baseline_s = v),
    ("drift_delta_s", |c| Some(c.drift_delta_s), |c, v| c.drift_delta_s = v),
    ("drift_window_s", |c| Some(c.drift_window_s), |c, v| c.drift_window_s = v),
    ("velocity_window_s", |c| Some(c.velocity_window_s), |c, v| c.velocity_window_s = v),
    ("rate_window_s", |c| Some(c.rate_window_s), |c, v| c.rate_window_s = v),
];
const RULE_FIELDS: [&str; 5] = ["enabled", "warn", "error", "hold_s", "clear_s"];

fn bad(key: &str, value: &str, why: impl Into<String>) -> HealthConfigError {
    HealthConfigError::BadValue { key: key.into(), value: value.into(), why: why.into() }
}

fn unknown(key: &str) -> HealthConfigError {
    let close = TOP_KEYS
        .iter()
        .map(|(k, ..)| k.to_string())
        .chain(health_rules::NAMES.iter().flat_map(|r| RULE_FIELDS.iter().map(move |f| format!("{r}.{f}"))))
        .find(|k| k.contains(key) || key.contains(k.as_str()) || k.split('.').next() == key.split('.').next());
    let hint = match close {
        Some(k) => format!(", did you mean {k}?"),
        None => format!(
            "; settings: {}, and RULE.{{{}}} for RULE in {}",
            TOP_KEYS.map(|(k, ..)| k).join(", "),
            RULE_FIELDS.join(","),
            health_rules::NAMES.join(", ")
        ),
    };
    HealthConfigError::UnknownKey { key: key.into(), hint }
}

fn number(key: &str, value: &str) -> Result<f64, HealthConfigError> {
    let v: f64 = value.trim().parse().map_err(|_| bad(key, value, "not a number"))?;
    if !v.is_finite() {
        return Err(bad(key, value, "not finite"));
    }
    Ok(v)
}

fn boolean(key: &str, value: &str) -> Result<bool, HealthConfigError> {
    match value.trim() {
        "true" | "on" | "1" => Ok(true),
        "false" | "off" | "0" => Ok(false),
        _ => Err(bad(key, value, "expected true or false")),
    }
}

impl HealthConfig {
    /// Sets one `KEY` to `VALUE` (a number, or `true`/`false` for `enabled`). `max_speed`,
    /// `max_angular_rate` and `max_acceleration` also set their rule's `warn` (the limit) and
    /// `error` (1.5× the limit); a later `speed.warn=…` overrides that.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), HealthConfigError> {
        if let Some((rule, field)) = key.split_once('.') {
            let Some(id) = health_rules::NAMES.iter().position(|n| *n == rule) else { return Err(unknown(key)) };
            let r = &mut self.rules[id];
            match field {
                "enabled" => r.enabled = boolean(key, value)?,
                "warn" => r.warn = number(key, value)?,
                "error" => r.error = number(key, value)?,
                "hold_s" => r.hold_s = number(key, value)?,
                "clear_s" => r.clear_s = number(key, value)?,
                _ => return Err(unknown(key)),
            }
            return Ok(());
        }
        let Some((_, _, write)) = TOP_KEYS.iter().find(|(k, ..)| *k == key) else { return Err(unknown(key)) };
        write(self, number(key, value)?);
        Ok(())
    }

    /// Sets rule `id`'s `warn` to the limit `v` and its `error` to 1.5 `v`; returns `v`.
    fn limit(&mut self, id: u32, v: f64) -> f64 {
        self.rules[id as usize].warn = v;
        self.rules[id as usize].error = 1.5 * v;
        v
    }

    /// Applies `KEY=VALUE`.
    pub fn set_pair(&mut self, pair: &str) -> Result<(), HealthConfigError> {
        let (key, value) = pair.split_once('=').ok_or_else(|| HealthConfigError::NotKeyValue(pair.into()))?;
        self.set(key.trim(), value.trim())
    }

    /// Applies a TOML file: top-level `KEY = VALUE` and `[RULE]` tables of `FIELD = VALUE`.
    pub fn load(&mut self, path: &Path) -> Result<(), HealthConfigError> {
        let file_error = |why: String| HealthConfigError::File { path: path.display().to_string(), why };
        let text = std::fs::read_to_string(path).map_err(|e| file_error(e.to_string()))?;
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| file_error(e.to_string()))?;
        let scalar = |key: &str, v: &toml::Value| -> Result<String, HealthConfigError> {
            match v {
                toml::Value::Integer(i) => Ok(i.to_string()),
                toml::Value::Float(f) => Ok(f.to_string()),
                toml::Value::Boolean(b) => Ok(b.to_string()),
                other => Err(bad(key, &other.to_string(), "expected a number (or true/false for enabled)")),
            }
        };
        for (key, value) in &table {
            match value {
                toml::Value::Table(fields) => {
                    if !health_rules::NAMES.contains(&key.as_str()) {
                        return Err(unknown(key));
                    }
                    for (field, v) in fields {
                        let full = format!("{key}.{field}");
                        self.set(&full, &scalar(&full, v)?).map_err(|e| with_file(e, path))?;
                    }
                }
                v => self.set(key, &scalar(key, v)?).map_err(|e| with_file(e, path))?,
            }
        }
        self.validate()
    }

    /// Every setting in range: windows and limits positive, thresholds ordered (ERROR beyond
    /// WARN in the rule's bad direction), hold and clear times non-negative.
    pub fn validate(&self) -> Result<(), HealthConfigError> {
        for (key, read, _) in TOP_KEYS {
            if let Some(v) = read(self)
                && !(v.is_finite() && v > 0.0)
            {
                return Err(bad(key, &v.to_string(), "must be a positive number"));
            }
        }
        if self.window_s > 3600.0 {
            return Err(bad("window_s", &self.window_s.to_string(), "at most 3600 s"));
        }
        for (id, r) in self.rules.iter().enumerate() {
            let name = health_rules::NAMES[id];
            for (field, v) in [("hold_s", r.hold_s), ("clear_s", r.clear_s)] {
                if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
                    return Err(bad(&format!("{name}.{field}"), &v.to_string(), "must be within 0 ..= 3600 s"));
                }
            }
            let ordered = if LOW_IS_BAD.contains(&(id as u32)) { r.error <= r.warn } else { r.error >= r.warn };
            if !(r.warn.is_finite() && r.error.is_finite() && ordered) {
                let relation = if LOW_IS_BAD.contains(&(id as u32)) { "at most" } else { "at least" };
                return Err(bad(
                    &format!("{name}.error"),
                    &r.error.to_string(),
                    format!("must be {relation} {name}.warn = {} (lower values are worse for {name})", r.warn),
                ));
            }
        }
        Ok(())
    }
}

fn with_file(e: HealthConfigError, path: &Path) -> HealthConfigError {
    HealthConfigError::File { path: path.display().to_string(), why: e.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_keys_set_what_they_name() {
        let mut c = HealthConfig::default();
        c.validate().expect("defaults");
        c.set_pair("drift_translation.warn=0.3").expect("rule field");
        assert_eq!(c.rules[health_rules::DRIFT_TRANSLATION as usize].warn, 0.3);
        c.set_pair("max_speed = 4").expect("limit");
        assert_eq!(c.rules[health_rules::SPEED as usize].warn, 4.0);
        assert_eq!(c.rules[health_rules::SPEED as usize].error, 6.0);
        c.set_pair("confidence.enabled=false").expect("enabled");
        assert!(!c.rules[health_rules::CONFIDENCE as usize].enabled);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_errors_naming_them() {
        let mut c = HealthConfig::default();
        let e = c.set_pair("drift_translaton.warn=1").expect_err("typo").to_string();
        assert!(e.contains("unknown health setting \"drift_translaton.warn\""), "{e}");
        let e = c.set_pair("speed.warm=1").expect_err("field typo").to_string();
        assert!(e.contains("did you mean speed."), "{e}");
        assert!(c.set_pair("speed.warn=fast").expect_err("not a number").to_string().contains("not a number"));
        assert!(c.set_pair("window_s").is_err());
        c.set_pair("confidence.error=0.9").expect("set");
        let e = c.validate().expect_err("inverted").to_string();
        assert!(e.contains("confidence.error") && e.contains("at most"), "{e}");
    }

    #[test]
    fn a_toml_file_sets_everything_and_refuses_unknown_tables() {
        let dir = std::env::temp_dir().join(format!("posegauge-health-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let good = dir.join("good.toml");
        std::fs::write(
            &good,
            "window_s = 5\nmax_speed = 3\n[velocity_error]\nwarn = 0.8\nerror = 1.6\nenabled = true\n",
        )
        .expect("write");
        let mut c = HealthConfig::default();
        c.load(&good).expect("good file");
        assert_eq!((c.window_s, c.max_speed), (5.0, 3.0));
        assert_eq!(c.rules[health_rules::VELOCITY_ERROR as usize].warn, 0.8);
        let bad_file = dir.join("bad.toml");
        std::fs::write(&bad_file, "[velocity]\nwarn = 1\n").expect("write");
        let e = HealthConfig::default().load(&bad_file).expect_err("unknown table").to_string();
        assert!(e.contains("velocity"), "{e}");
        std::fs::write(&bad_file, "window_s = \"ten\"\n").expect("write");
        assert!(HealthConfig::default().load(&bad_file).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
