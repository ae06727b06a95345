//! `posegauge monitor`: a separate process that watches the live evaluators (`posegauge listen`)
//! of one or more topics through their `metrics` and `health` services (WIRE.md), shows their
//! health on a terminal (or as plain lines), writes JSON lines, and can exit as soon as a topic
//! reaches a health level.
//!
//! It never slows an evaluator: both services are latest-value (safe overflow), so a monitor that
//! reads slowly (or is stopped) only loses old samples, which it reports from the gaps in
//! [`HealthEvent::sequence`]. Every received sample is untrusted: one with a wrong magic, wire
//! version, level, rule or flag is counted and skipped.

use anyhow::Context as _;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use posegauge_shared::clock::monotonic_now_ns;
use posegauge_shared::wire::{
    self, Channel, HEALTH_MAGIC, HealthEvent, METRICS_MAGIC, MetricsSnapshot, WIRE_VERSION, health_levels,
    health_rules, metrics_flags,
};
use std::collections::VecDeque;
use std::fmt::Write as _;
use std::io::{IsTerminal as _, Write};
use std::path::PathBuf;
use std::time::Duration;

/// How often the monitor wakes without events: refreshes the view, checks the idle timeout.
const TICK: Duration = Duration::from_millis(200);
/// Shortest time between two redraws of the terminal view.
const REDRAW_PERIOD_NS: i64 = 100_000_000;
/// Plain output: at most one snapshot line per topic this often.
const PLAIN_SNAPSHOT_PERIOD_NS: i64 = 1_000_000_000;
/// At most one warning (stderr) and one `rejected` JSON line per topic and service this often.
const REJECT_REPORT_PERIOD_NS: i64 = 1_000_000_000;
/// How often the view checks that each topic's evaluator is still connected.
const LIVENESS_PERIOD_NS: i64 = 1_000_000_000;
/// Health changes kept per topic for the terminal view.
const RECENT_CHANGES: usize = 5;
/// Samples read per service and wake at most: a flooding publisher cannot starve other topics.
const DRAIN_LIMIT: usize = 4 * wire::HEALTH_BUFFER;
/// Number of health rules of this wire version.
const RULES: usize = health_rules::NAMES.len();
/// Every bit of [`MetricsSnapshot::health_active`] this version defines.
const KNOWN_RULE_BITS: u32 = (1 << RULES) - 1;
/// Every bit of [`MetricsSnapshot::flags`] this version defines.
const KNOWN_METRICS_FLAGS: u32 = metrics_flags::FINAL | metrics_flags::REFERENCE_ENDED | metrics_flags::ESTIMATE_ENDED;
/// A rule known active from a snapshot's `health_active` whose own level was not seen.
const LEVEL_ACTIVE_UNKNOWN: u32 = u32::MAX;

/// `--exit-on`: the health level at which the monitor exits 4.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExitOn {
    /// WARN or ERROR.
    Warn,
    /// ERROR.
    Error,
}

impl ExitOn {
    fn level(self) -> u32 {
        match self {
            ExitOn::Warn => health_levels::WARN,
            ExitOn::Error => health_levels::ERROR,
        }
    }
}

/// Options of `posegauge monitor`.
#[derive(Debug, Clone)]
pub struct MonitorOptions {
    /// Topics to watch (validated, without duplicates).
    pub topics: Vec<String>,
    /// Write JSON lines here (`-`: stdout).
    pub json_lines: Option<PathBuf>,
    /// Exit 4 when a topic reaches this level.
    pub exit_on: Option<ExitOn>,
    /// Exit 3 when an unfinished topic sends nothing (valid) for this long, nanoseconds.
    pub idle_timeout_ns: Option<i64>,
}

/// Why the monitor ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Every topic's evaluator sent its final snapshot.
    Finished,
    /// A topic that had not finished sent nothing for the idle timeout.
    IdleTimeout {
        /// That topic.
        topic: String,
    },
    /// A topic reached the `--exit-on` level.
    ExitOn {
        /// That topic.
        topic: String,
        /// What reached it (rule, level, value).
        what: String,
    },
    /// SIGINT or SIGTERM.
    Interrupted,
}

impl Outcome {
    /// The exit status (after_help of `posegauge monitor`).
    pub fn status(&self) -> u8 {
        match self {
            Outcome::Finished => 0,
            Outcome::IdleTimeout { .. } => 3,
            Outcome::ExitOn { .. } => 4,
            Outcome::Interrupted => 130,
        }
    }

    fn reason(&self) -> &'static str {
        match self {
            Outcome::Finished => "finished",
            Outcome::IdleTimeout { .. } => "idle_timeout",
            Outcome::ExitOn { .. } => "exit_on",
            Outcome::Interrupted => "interrupted",
        }
    }

    fn topic(&self) -> Option<&str> {
        match self {
            Outcome::IdleTimeout { topic } | Outcome::ExitOn { topic, .. } => Some(topic),
            Outcome::Finished | Outcome::Interrupted => None,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Validation of untrusted samples.

/// Why a snapshot is skipped, or `Ok`.
fn check_snapshot(s: &MetricsSnapshot) -> Result<(), String> {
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
fn check_health(e: &HealthEvent) -> Result<(), String> {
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
fn active_names(active: u32) -> Vec<&'static str> {
    (0..RULES as u32).filter(|r| active & (1 << r) != 0).map(health_rules::name).collect()
}

// ---------------------------------------------------------------------------------------------
// JSON lines.

/// One JSON object written key by key (in this order: `type`, `topic`, `level` first).
struct JsonLine(String);

impl JsonLine {
    fn new(kind: &str, topic: Option<&str>, level: u32) -> Self {
        let line = JsonLine(String::from("{"));
        line.raw("type", kind).raw("topic", topic).raw("level", health_levels::name(level))
    }

    /// Adds `"key":value`; NaN and infinities become `null` (serde_json's float rule).
    fn raw(mut self, key: &str, value: impl serde::Serialize) -> Self {
        if self.0.len() > 1 {
            self.0.push(',');
        }
        self.0.push_str(&serde_json::to_string(key).unwrap_or_default());
        self.0.push(':');
        self.0.push_str(&serde_json::to_string(&value).unwrap_or_else(|_| "null".into()));
        self
    }

    fn finish(mut self) -> String {
        self.0.push('}');
        self.0
    }
}

/// `{"type":"snapshot",...}`: every field of the snapshot by name, plus the level's and the
/// active rules' names and whether it is the final one.
fn snapshot_line(topic: &str, s: &MetricsSnapshot) -> String {
    // Destructured without `..`: a new wire field fails to compile here until it is written.
    let MetricsSnapshot {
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
    } = *s;
    JsonLine::new("snapshot", Some(topic), health_level)
        .raw("active_rules", active_names(health_active))
        .raw("final", flags & metrics_flags::FINAL != 0)
        .raw("magic", magic)
        .raw("version", version)
        .raw("flags", flags)
        .raw("reserved", reserved)
        .raw("sequence", sequence)
        .raw("estimate_received", estimate_received)
        .raw("reference_received", reference_received)
        .raw("estimate_lost", estimate_lost)
        .raw("reference_lost", reference_lost)
        .raw("rejected", rejected)
        .raw("matched", matched)
        .raw("reference_knots", reference_knots)
        .raw("matched_knots", matched_knots)
        .raw("last_estimate_stamp_ns", last_estimate_stamp_ns)
        .raw("ate_rmse_m", ate_rmse_m)
        .raw("rpe_translation_rmse_m", rpe_translation_rmse_m)
        .raw("rpe_rotation_rmse_deg", rpe_rotation_rmse_deg)
        .raw("r_p", r_p)
        .raw("r_r", r_r)
        .raw("latency_p50_ns", latency_p50_ns)
        .raw("latency_p99_ns", latency_p99_ns)
        .raw("window_ns", window_ns)
        .raw("win_drift_translation_m_per_s", win_drift_translation_m_per_s)
        .raw("win_drift_rotation_deg_per_s", win_drift_rotation_deg_per_s)
        .raw("win_velocity_error_median_m_per_s", win_velocity_error_median_m_per_s)
        .raw("win_angular_velocity_error_median_deg_per_s", win_angular_velocity_error_median_deg_per_s)
        .raw("win_r_p", win_r_p)
        .raw("win_r_r", win_r_r)
        .raw("win_estimate_rate_hz", win_estimate_rate_hz)
        .raw("win_longest_estimate_gap_s", win_longest_estimate_gap_s)
        .raw("win_latency_p99_ns", win_latency_p99_ns)
        .raw("confidence_last", confidence_last)
        .raw("win_confidence_min", win_confidence_min)
        .raw("health_level", health_level)
        .raw("health_active", health_active)
        .finish()
}

/// `{"type":"health",...}`: one change of one rule.
fn health_line(topic: &str, e: &HealthEvent) -> String {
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

/// Health events a reader did not get: between `expected` and `received` (exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Gap {
    expected: u64,
    received: u64,
    /// `before_join`: sent before this monitor subscribed; `overwritten`: the monitor read too
    /// slowly and the oldest were overwritten (or the evaluator could not deliver them).
    reason: &'static str,
    /// The topic's level before the event after the gap.
    level: u32,
}

impl Gap {
    fn lost(&self) -> u64 {
        self.received - self.expected
    }
}

fn gap_line(topic: &str, g: &Gap) -> String {
    JsonLine::new("gap", Some(topic), g.level)
        .raw("service", "health")
        .raw("expected_sequence", g.expected)
        .raw("received_sequence", g.received)
        .raw("lost", g.lost())
        .raw("reason", g.reason)
        .finish()
}

// ---------------------------------------------------------------------------------------------
// Per-topic state.

/// Rejected samples of one service of a topic.
#[derive(Debug, Default, Clone)]
struct Rejects {
    total: u64,
    /// Rejected since the last report (warning, JSON line).
    unreported: u64,
    last_report_ns: Option<i64>,
    last_reason: String,
}

/// What the monitor knows about one topic.
#[derive(Debug, Clone)]
struct TopicState {
    name: String,
    last: Option<MetricsSnapshot>,
    last_snapshot_ns: Option<i64>,
    /// Last valid sample (either service), or the start.
    last_activity_ns: i64,
    /// The evaluator sent its final snapshot.
    finished: bool,
    /// Level of each rule: from the health events, kept in step with the snapshots' active bits.
    rule_levels: [u32; RULES],
    /// The topic's level: the newest snapshot's, moved by every health event after it.
    level: u32,
    active: u32,
    recent: VecDeque<HealthEvent>,
    next_health_sequence: Option<u64>,
    health_lost: u64,
    rejected_metrics: Rejects,
    rejected_health: Rejects,
    receive_errors: u64,
    /// Plain output: when the last snapshot line was printed.
    last_plain_ns: Option<i64>,
    /// Publishers on the metrics service at the last check (`None`: not checked yet).
    publishers: Option<usize>,
}

impl TopicState {
    fn new(name: &str, now: i64) -> Self {
        TopicState {
            name: name.to_string(),
            last: None,
            last_snapshot_ns: None,
            last_activity_ns: now,
            finished: false,
            rule_levels: [health_levels::OK; RULES],
            level: health_levels::OK,
            active: 0,
            recent: VecDeque::with_capacity(RECENT_CHANGES),
            next_health_sequence: None,
            health_lost: 0,
            rejected_metrics: Rejects::default(),
            rejected_health: Rejects::default(),
            receive_errors: 0,
            last_plain_ns: None,
            publishers: None,
        }
    }

    fn rejected(&self) -> u64 {
        self.rejected_metrics.total + self.rejected_health.total
    }

    /// Takes a valid health event: the gap before it, if any.
    fn apply_health(&mut self, e: &HealthEvent, now: i64) -> Option<Gap> {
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
    fn apply_snapshot(&mut self, s: &MetricsSnapshot, now: i64) -> bool {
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
    fn active_text(&self) -> String {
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

// ---------------------------------------------------------------------------------------------
// Human output.

/// A number with `digits` decimals, `-` when unknown (NaN).
fn num(v: f64, digits: usize) -> String {
    if v.is_finite() { format!("{v:.digits$}") } else { "-".into() }
}

/// Nanoseconds as microseconds, `-` when unknown (negative).
fn us(ns: i64) -> String {
    if ns >= 0 { format!("{:.1}", ns as f64 / 1e3) } else { "-".into() }
}

/// Nanoseconds of stream time as seconds.
fn secs(ns: i64) -> String {
    format!("{:.3}", ns as f64 * 1e-9)
}

fn level_upper(level: u32) -> &'static str {
    match level {
        health_levels::OK => "OK",
        health_levels::WARN => "WARN",
        health_levels::ERROR => "ERROR",
        _ => "?",
    }
}

/// The level, coloured when `color`.
fn level_text(level: u32, color: bool) -> String {
    let name = level_upper(level);
    if !color {
        return name.into();
    }
    let code = match level {
        health_levels::OK => "32",
        health_levels::WARN => "33",
        _ => "1;31",
    };
    format!("\x1b[{code}m{name}\x1b[0m")
}

fn change_text(e: &HealthEvent) -> String {
    format!(
        "t {} s  {} {} -> {}  value {}  threshold {}  (#{})",
        secs(e.stamp_ns),
        health_rules::name(e.rule),
        health_levels::name(e.previous_level),
        health_levels::name(e.level),
        num(e.value, 4),
        num(e.threshold, 4),
        e.sequence
    )
}

fn gap_text(topic: &str, g: &Gap) -> String {
    match g.reason {
        "before_join" => {
            format!(
                "{topic} health: {} event(s) sent before this monitor subscribed (sequence 0..{})",
                g.lost(),
                g.received
            )
        }
        _ => format!(
            "{topic} health: {} event(s) lost (sequence {}..{}): this monitor read too slowly",
            g.lost(),
            g.expected,
            g.received
        ),
    }
}

/// The plain line of a snapshot.
fn snapshot_text(t: &TopicState, s: &MetricsSnapshot) -> String {
    format!(
        "{} {} active [{}] est {} ref {} lost {}/{} rejected {} ATE {} m drift {} m/s {} deg/s vel err {} m/s R_p {} R_r {} rate {} Hz gap {} s latency p99 {} us conf {}{}",
        t.name,
        level_upper(s.health_level),
        active_names(s.health_active).join(","),
        s.estimate_received,
        s.reference_received,
        s.estimate_lost,
        s.reference_lost,
        s.rejected,
        num(s.ate_rmse_m, 4),
        num(s.win_drift_translation_m_per_s, 4),
        num(s.win_drift_rotation_deg_per_s, 3),
        num(s.win_velocity_error_median_m_per_s, 4),
        num(s.win_r_p, 3),
        num(s.win_r_r, 3),
        num(s.win_estimate_rate_hz, 1),
        num(s.win_longest_estimate_gap_s, 3),
        us(s.win_latency_p99_ns),
        num(s.confidence_last, 3),
        if s.flags & metrics_flags::FINAL != 0 { " final" } else { "" }
    )
}

/// The terminal block of one topic.
fn block(t: &TopicState, now: i64, color: bool) -> Vec<String> {
    let mut lines = Vec::new();
    let Some(s) = &t.last else {
        let level = if t.active != 0 {
            format!("{}  active: {}  ", level_text(t.level, color), t.active_text())
        } else {
            String::new()
        };
        lines.push(format!("{}  {level}waiting for the evaluator (no snapshot yet)", t.name));
        push_recent(&mut lines, t);
        push_monitor(&mut lines, t);
        return lines;
    };
    let age = t.last_snapshot_ns.map_or(0, |at| now - at);
    let state = if t.finished {
        "  evaluator finished".to_string()
    } else if t.publishers == Some(0) {
        format!("  no evaluator connected (last snapshot {:.1} s ago)", age as f64 * 1e-9)
    } else if age > 1_000_000_000 {
        format!("  last snapshot {:.1} s ago", age as f64 * 1e-9)
    } else {
        String::new()
    };
    lines.push(format!("{}  {}  active: {}{state}", t.name, level_text(t.level, color), t.active_text()));
    lines.push(format!(
        "  received est {} ref {}  lost est {} ref {}  rejected {}  matched {}  snapshot #{}",
        s.estimate_received, s.reference_received, s.estimate_lost, s.reference_lost, s.rejected, s.matched, s.sequence
    ));
    lines.push(format!(
        "  ATE {} m  RPE {} m {} deg  R_p {} R_r {}",
        num(s.ate_rmse_m, 4),
        num(s.rpe_translation_rmse_m, 4),
        num(s.rpe_rotation_rmse_deg, 3),
        num(s.r_p, 3),
        num(s.r_r, 3)
    ));
    lines.push(format!(
        "  window {} s: drift {} m/s {} deg/s  vel err {} m/s {} deg/s  R_p {} R_r {}",
        num(s.window_ns as f64 * 1e-9, 1),
        num(s.win_drift_translation_m_per_s, 4),
        num(s.win_drift_rotation_deg_per_s, 3),
        num(s.win_velocity_error_median_m_per_s, 4),
        num(s.win_angular_velocity_error_median_deg_per_s, 3),
        num(s.win_r_p, 3),
        num(s.win_r_r, 3)
    ));
    lines.push(format!(
        "  rate {} Hz  longest gap {} s  latency p99 {} us (all {} us)  confidence {} (window min {})",
        num(s.win_estimate_rate_hz, 1),
        num(s.win_longest_estimate_gap_s, 3),
        us(s.win_latency_p99_ns),
        us(s.latency_p99_ns),
        num(s.confidence_last, 3),
        num(s.win_confidence_min, 3)
    ));
    push_recent(&mut lines, t);
    push_monitor(&mut lines, t);
    lines
}

fn push_recent(lines: &mut Vec<String>, t: &TopicState) {
    if t.recent.is_empty() {
        return;
    }
    lines.push("  health changes:".into());
    for e in t.recent.iter().rev() {
        lines.push(format!("    {}", change_text(e)));
    }
}

fn push_monitor(lines: &mut Vec<String>, t: &TopicState) {
    let mut parts = Vec::new();
    if t.health_lost > 0 {
        parts.push(format!("{} health event(s) lost (read too slowly)", t.health_lost));
    }
    if t.rejected() > 0 {
        let last = if t.rejected_health.total > 0 { &t.rejected_health } else { &t.rejected_metrics };
        parts.push(format!("{} bad sample(s) skipped (last: {})", t.rejected(), last.last_reason));
    }
    if t.receive_errors > 0 {
        parts.push(format!("{} receive error(s)", t.receive_errors));
    }
    if !parts.is_empty() {
        lines.push(format!("  monitor: {}", parts.join("; ")));
    }
}

/// How the human output is shown.
enum View {
    /// Refreshed blocks on a terminal.
    Terminal { color: bool, drawn: usize, last_draw_ns: Option<i64> },
    /// Lines on stdout.
    Plain,
    /// Nothing (stdout carries the JSON lines).
    Silent,
}

/// Where everything goes.
struct Output {
    json: Option<(Box<dyn Write>, String)>,
    view: View,
}

impl Output {
    fn new(opts: &MonitorOptions) -> anyhow::Result<Self> {
        let json_to_stdout = opts.json_lines.as_deref().is_some_and(|p| p.as_os_str() == "-");
        let json: Option<(Box<dyn Write>, String)> = match &opts.json_lines {
            None => None,
            Some(_) if json_to_stdout => Some((Box::new(std::io::stdout()), "stdout".into())),
            Some(path) => {
                let file = std::fs::File::create(path)
                    .with_context(|| format!("creating the JSON lines file {}", path.display()))?;
                Some((Box::new(file), path.display().to_string()))
            }
        };
        let view = if json_to_stdout {
            View::Silent
        } else if std::io::stdout().is_terminal() {
            let color = std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
            View::Terminal { color, drawn: 0, last_draw_ns: None }
        } else {
            View::Plain
        };
        Ok(Output { json, view })
    }

    fn json(&mut self, line: String) -> anyhow::Result<()> {
        if let Some((w, name)) = &mut self.json {
            writeln!(w, "{line}").and_then(|()| w.flush()).with_context(|| format!("writing JSON lines to {name}"))?;
        }
        Ok(())
    }

    fn plain(&mut self, line: &str) -> anyhow::Result<()> {
        if matches!(self.view, View::Plain) {
            let mut out = std::io::stdout().lock();
            writeln!(out, "{line}").and_then(|()| out.flush()).context("writing to stdout")?;
        }
        Ok(())
    }

    /// A warning on stderr, unless the terminal view owns the screen (it shows the counts).
    fn warn(&self, text: &str) {
        if !matches!(self.view, View::Terminal { .. }) {
            eprintln!("posegauge: warning: {text}");
        }
    }

    fn health(&mut self, t: &TopicState, e: &HealthEvent, gap: Option<&Gap>) -> anyhow::Result<()> {
        if let Some(g) = gap {
            self.json(gap_line(&t.name, g))?;
            self.plain(&gap_text(&t.name, g))?;
        }
        self.json(health_line(&t.name, e))?;
        self.plain(&format!("{} health {}", t.name, change_text(e)))
    }

    fn snapshot(&mut self, t: &mut TopicState, s: &MetricsSnapshot, now: i64) -> anyhow::Result<()> {
        self.json(snapshot_line(&t.name, s))?;
        let is_final = s.flags & metrics_flags::FINAL != 0;
        if matches!(self.view, View::Plain)
            && (is_final || t.last_plain_ns.is_none_or(|at| now - at >= PLAIN_SNAPSHOT_PERIOD_NS))
        {
            t.last_plain_ns = Some(now);
            self.plain(&snapshot_text(t, s))?;
        }
        Ok(())
    }

    /// A skipped sample: counted; reported (JSON line, warning) at most once a second.
    fn rejected(&mut self, t: &mut TopicState, service: &'static str, reason: String, now: i64) -> anyhow::Result<()> {
        let level = t.level;
        let r = if service == "health" { &mut t.rejected_health } else { &mut t.rejected_metrics };
        r.total += 1;
        r.unreported += 1;
        r.last_reason = reason;
        if r.last_report_ns.is_none_or(|at| now - at >= REJECT_REPORT_PERIOD_NS) {
            r.last_report_ns = Some(now);
            let (count, total, reason) = (std::mem::take(&mut r.unreported), r.total, r.last_reason.clone());
            self.json(rejected_line(&t.name, level, service, &reason, count, total))?;
            self.warn(&format!("topic {}: skipped {count} bad {service} sample(s): {reason}", t.name));
        }
        Ok(())
    }

    /// The rejections not yet reported, at the end.
    fn flush_rejected(&mut self, t: &mut TopicState) -> anyhow::Result<()> {
        let level = t.level;
        for (service, r) in [("metrics", &mut t.rejected_metrics), ("health", &mut t.rejected_health)] {
            if r.unreported > 0 {
                let count = std::mem::take(&mut r.unreported);
                self.json(rejected_line(&t.name, level, service, &r.last_reason, count, r.total))?;
            }
        }
        Ok(())
    }

    /// Redraws the terminal view (at most every [`REDRAW_PERIOD_NS`] unless `force`).
    fn refresh(&mut self, topics: &[TopicState], opts: &MonitorOptions, now: i64, force: bool) -> anyhow::Result<()> {
        let View::Terminal { color, drawn, last_draw_ns } = &mut self.view else {
            return Ok(());
        };
        if !force && last_draw_ns.is_some_and(|at| now - at < REDRAW_PERIOD_NS) {
            return Ok(());
        }
        *last_draw_ns = Some(now);
        let mut lines = vec![format!(
            "posegauge monitor: {} topic(s){}  (Ctrl-C to quit)",
            topics.len(),
            opts.exit_on.map_or(String::new(), |l| format!(", exit on {}", health_levels::name(l.level())))
        )];
        for t in topics {
            lines.extend(block(t, now, *color));
        }
        let mut text = String::new();
        if *drawn > 0 {
            let _ = write!(text, "\x1b[{drawn}A\r");
        }
        // Autowrap off while drawing: a line wider than the terminal is cut instead of wrapping,
        // so that the cursor-up count stays right.
        text.push_str("\x1b[?7l");
        for line in &lines {
            let _ = writeln!(text, "\x1b[2K{line}");
        }
        text.push_str("\x1b[J\x1b[?7h");
        *drawn = lines.len();
        let mut out = std::io::stdout().lock();
        out.write_all(text.as_bytes()).and_then(|()| out.flush()).context("writing to the terminal")?;
        Ok(())
    }
}

fn rejected_line(topic: &str, level: u32, service: &str, reason: &str, count: u64, total: u64) -> String {
    JsonLine::new("rejected", Some(topic), level)
        .raw("service", service)
        .raw("reason", reason)
        .raw("count", count)
        .raw("total", total)
        .finish()
}

// ---------------------------------------------------------------------------------------------
// The ports.

/// The ports of one topic.
struct Ports {
    metrics_channel: Channel<MetricsSnapshot>,
    /// Kept open for the ports' lifetime.
    _health_channel: Channel<HealthEvent>,
    metrics: Subscriber<ipc::Service, MetricsSnapshot, ()>,
    health: Subscriber<ipc::Service, HealthEvent, ()>,
}

fn subscribe<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    channel: &Channel<T>,
) -> anyhow::Result<Subscriber<ipc::Service, T, ()>> {
    let create = || channel.pubsub.subscriber_builder().create();
    let first = create();
    // A monitor or producer that died keeps its slot until its node is cleaned up.
    let result = match first {
        Err(SubscriberCreateError::ExceedsMaxSupportedSubscribers) => {
            let _ = node.try_cleanup_dead_nodes();
            create()
        }
        other => other,
    };
    result.map_err(|e| match e {
        SubscriberCreateError::ExceedsMaxSupportedSubscribers => anyhow::anyhow!(
            "cannot subscribe to {}: it has its {} subscribers already (other monitors, and producers \
             waiting for the evaluator's final snapshot); stop a monitor",
            channel.name,
            wire::MAX_SUBSCRIBERS
        ),
        other => anyhow::anyhow!("cannot subscribe to {}: {other:?}", channel.name),
    })
}

fn listen_to<T: core::fmt::Debug + ZeroCopySend + 'static>(
    channel: &Channel<T>,
) -> anyhow::Result<Listener<ipc::Service>> {
    channel
        .event
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("cannot listen to the event service {}: {e:?}", channel.name))
}

/// Opens (or creates) the metrics and health services of `topic`, with a subscriber and a
/// listener each.
fn open_topic(node: &Node<ipc::Service>, topic: &str) -> anyhow::Result<(Ports, [Listener<ipc::Service>; 2])> {
    let metrics_channel = wire::metrics_channel(node, topic)?;
    let health_channel = wire::health_channel(node, topic)?;
    let metrics = subscribe(node, &metrics_channel)?;
    let health = subscribe(node, &health_channel)?;
    let listeners = [listen_to(&metrics_channel)?, listen_to(&health_channel)?];
    Ok((Ports { metrics_channel, _health_channel: health_channel, metrics, health }, listeners))
}

/// The metrics service leaves room for the two producers of a stream, which subscribe to it at
/// end of stream to see the evaluator take it: warn when this monitor takes part of that room.
fn check_room(ports: &Ports, topic: &str, out: &Output) {
    let subscribers = ports.metrics_channel.pubsub.dynamic_config().number_of_subscribers();
    if subscribers + 2 > wire::MAX_SUBSCRIBERS {
        out.warn(&format!(
            "posegauge/{topic}/metrics has {subscribers} of {} subscribers with this monitor: a producer \
             may not be able to confirm its end of stream (at most {} monitors per topic leave room for both producers)",
            wire::MAX_SUBSCRIBERS,
            wire::MAX_SUBSCRIBERS - 2
        ));
    }
}

// ---------------------------------------------------------------------------------------------
// The loop.

/// Reads what is waiting on one topic; `Some` when the monitor must exit (`--exit-on`).
fn drain(
    ports: &Ports,
    t: &mut TopicState,
    out: &mut Output,
    exit_on: Option<u32>,
    now: i64,
) -> anyhow::Result<Option<Outcome>> {
    // Health events first, then snapshots: the evaluator publishes a change before the snapshot
    // that shows it, so the JSON lines keep that order and the final snapshot comes last.
    if let Some(outcome) = drain_health(ports, t, out, exit_on, now)? {
        return Ok(Some(outcome));
    }
    let was_finished = t.finished;
    if let Some(outcome) = drain_metrics(ports, t, out, exit_on, now)? {
        return Ok(Some(outcome));
    }
    if t.finished && !was_finished {
        // A change published between the health drain and the final snapshot.
        return drain_health(ports, t, out, exit_on, now);
    }
    Ok(None)
}

fn drain_metrics(
    ports: &Ports,
    t: &mut TopicState,
    out: &mut Output,
    exit_on: Option<u32>,
    now: i64,
) -> anyhow::Result<Option<Outcome>> {
    for _ in 0..DRAIN_LIMIT {
        let s = match ports.metrics.receive() {
            Ok(Some(sample)) => *sample,
            Ok(None) => break,
            Err(e) => {
                t.receive_errors += 1;
                out.warn(&format!("topic {}: receiving a snapshot: {e:?}", t.name));
                break;
            }
        };
        if let Err(reason) = check_snapshot(&s) {
            out.rejected(t, "metrics", reason, now)?;
            continue;
        }
        if !t.apply_snapshot(&s, now) {
            continue;
        }
        out.snapshot(t, &s, now)?;
        if let Some(level) = exit_on
            && s.health_level >= level
        {
            let what = format!(
                "health level {} (active rules: {})",
                health_levels::name(s.health_level),
                active_names(s.health_active).join(", ")
            );
            return Ok(Some(Outcome::ExitOn { topic: t.name.clone(), what }));
        }
    }
    Ok(None)
}

fn drain_health(
    ports: &Ports,
    t: &mut TopicState,
    out: &mut Output,
    exit_on: Option<u32>,
    now: i64,
) -> anyhow::Result<Option<Outcome>> {
    for _ in 0..DRAIN_LIMIT {
        let e = match ports.health.receive() {
            Ok(Some(sample)) => *sample,
            Ok(None) => break,
            Err(e) => {
                t.receive_errors += 1;
                out.warn(&format!("topic {}: receiving a health event: {e:?}", t.name));
                break;
            }
        };
        if let Err(reason) = check_health(&e) {
            out.rejected(t, "health", reason, now)?;
            continue;
        }
        let gap = t.apply_health(&e, now);
        out.health(t, &e, gap.as_ref())?;
        if let Some(level) = exit_on
            && e.level >= level
        {
            let what = format!(
                "rule {} reached {} (value {}, threshold {})",
                health_rules::name(e.rule),
                health_levels::name(e.level),
                num(e.value, 6),
                num(e.threshold, 6)
            );
            return Ok(Some(Outcome::ExitOn { topic: t.name.clone(), what }));
        }
    }
    Ok(None)
}

/// Runs the monitor until every evaluator finished, the idle timeout, `--exit-on`, or a signal.
pub fn run(opts: &MonitorOptions) -> anyhow::Result<Outcome> {
    let mut out = Output::new(opts)?;
    let node = wire::create_node("posegauge-monitor")?;
    // iceoryx2 installs its SIGINT/SIGTERM handler on the first check: do it now, so that a
    // signal during set-up ends the monitor with 130 instead of the default action.
    if node.wait(Duration::ZERO).is_err() {
        finish(&mut out, &mut [], opts, &Outcome::Interrupted)?;
        return Ok(Outcome::Interrupted);
    }
    let _ = node.try_cleanup_dead_nodes();
    let start = monotonic_now_ns();
    let mut ports = Vec::with_capacity(opts.topics.len());
    let mut listeners = Vec::with_capacity(2 * opts.topics.len());
    let mut topics: Vec<TopicState> = Vec::with_capacity(opts.topics.len());
    for topic in &opts.topics {
        let (p, l) = open_topic(&node, topic)?;
        check_room(&p, topic, &out);
        ports.push(p);
        listeners.extend(l);
        topics.push(TopicState::new(topic, start));
    }
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("cannot create the waitset: {e:?}"))?;
    let mut guards = Vec::with_capacity(listeners.len());
    for listener in &listeners {
        guards.push(waitset.attach_notification(listener).map_err(|e| anyhow::anyhow!("attaching a listener: {e:?}"))?);
    }
    let _tick = waitset.attach_interval(TICK).map_err(|e| anyhow::anyhow!("attaching the interval: {e:?}"))?;
    let exit_on = opts.exit_on.map(ExitOn::level);
    let mut last_liveness_ns = i64::MIN / 2;
    out.refresh(&topics, opts, start, true)?;

    let outcome = 'watch: loop {
        let result = waitset.wait_and_process_once(|_| CallbackProgression::Continue);
        for listener in &listeners {
            let _ = listener.try_wait(|_| {});
        }
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => break Outcome::Interrupted,
            Ok(_) => {}
            Err(e) => anyhow::bail!("waiting for the evaluators: {e:?}"),
        }
        let now = monotonic_now_ns();
        for (p, t) in ports.iter().zip(topics.iter_mut()) {
            if let Some(outcome) = drain(p, t, &mut out, exit_on, now)? {
                break 'watch outcome;
            }
        }
        if now - last_liveness_ns >= LIVENESS_PERIOD_NS {
            // For the view: an evaluator that died leaves its publisher until its node is cleaned up.
            last_liveness_ns = now;
            let _ = node.try_cleanup_dead_nodes();
            for (p, t) in ports.iter().zip(topics.iter_mut()) {
                t.publishers = Some(p.metrics_channel.pubsub.dynamic_config().number_of_publishers());
            }
        }
        if topics.iter().all(|t| t.finished) {
            break Outcome::Finished;
        }
        if let Some(timeout) = opts.idle_timeout_ns
            && let Some(t) = topics.iter().find(|t| !t.finished && now - t.last_activity_ns > timeout)
        {
            break Outcome::IdleTimeout { topic: t.name.clone() };
        }
        out.refresh(&topics, opts, now, false)?;
    };
    finish(&mut out, &mut topics, opts, &outcome)?;
    Ok(outcome)
}

/// The last redraw, the `end` JSON line and what ended the monitor on stderr.
fn finish(out: &mut Output, topics: &mut [TopicState], opts: &MonitorOptions, outcome: &Outcome) -> anyhow::Result<()> {
    let now = monotonic_now_ns();
    out.refresh(topics, opts, now, true)?;
    for t in topics.iter_mut() {
        out.flush_rejected(t)?;
    }
    let worst = topics.iter().map(|t| t.level).max().unwrap_or(health_levels::OK);
    out.json(
        JsonLine::new("end", outcome.topic(), worst)
            .raw("reason", outcome.reason())
            .raw("status", outcome.status())
            .finish(),
    )?;
    for t in topics.iter() {
        if t.rejected() > 0 || t.health_lost > 0 || t.receive_errors > 0 {
            eprintln!(
                "posegauge: topic {}: {} bad sample(s) skipped, {} health event(s) lost, {} receive error(s)",
                t.name,
                t.rejected(),
                t.health_lost,
                t.receive_errors
            );
        }
    }
    match outcome {
        Outcome::Finished => {
            if !matches!(out.view, View::Silent) {
                eprintln!("posegauge: every evaluator finished");
            }
        }
        Outcome::IdleTimeout { topic } => {
            let timeout = opts.idle_timeout_ns.unwrap_or(0) as f64 / 1e9;
            eprintln!("posegauge: topic {topic}: nothing received for {timeout} s (--idle-timeout)");
        }
        Outcome::ExitOn { topic, what } => eprintln!("posegauge: topic {topic}: {what} (--exit-on)"),
        Outcome::Interrupted => eprintln!("posegauge: interrupted"),
    }
    Ok(())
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

    #[test]
    fn blocks_render_unknown_values() {
        let mut t = TopicState::new("t", 0);
        assert_eq!(block(&t, 0, false).len(), 1);
        t.apply_snapshot(&MetricsSnapshot::default(), 0);
        t.apply_health(&HealthEvent::new(0, 2, 0, 0), 0);
        let lines = block(&t, 0, true);
        assert!(lines[0].contains("\x1b[1;31mERROR\x1b[0m"), "{lines:?}");
        assert!(lines.iter().any(|l| l.contains("ATE - m")), "{lines:?}");
        assert!(lines.iter().any(|l| l.contains("estimate_dropout ok -> error")), "{lines:?}");
        assert!(!block(&t, 0, false)[0].contains('\x1b'));
    }
}
