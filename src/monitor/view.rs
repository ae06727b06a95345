//! The human output: a refreshed block per topic on a terminal (coloured unless `NO_COLOR`), plain
//! lines otherwise (one per health change, at most one per snapshot a second), warnings on stderr,
//! and [`Output`], which sends each event to the view and the JSON lines.

use super::json::{gap_line, health_line, rejected_line, snapshot_line};
use super::options::MonitorOptions;
use super::sample::active_names;
use super::state::{Gap, TopicState};
use anyhow::Context as _;
use posegauge_shared::wire::{HealthEvent, MetricsSnapshot, health_levels, health_rules, metrics_flags};
use std::fmt::Write as _;
use std::io::{IsTerminal as _, Write};

/// Shortest time between two redraws of the terminal view.
const REDRAW_PERIOD_NS: i64 = 100_000_000;
/// Plain output: at most one snapshot line per topic this often.
const PLAIN_SNAPSHOT_PERIOD_NS: i64 = 1_000_000_000;
/// At most one warning (stderr) and one `rejected` JSON line per topic and service this often.
const REJECT_REPORT_PERIOD_NS: i64 = 1_000_000_000;

/// A number with `digits` decimals, `-` when unknown (NaN).
pub(super) fn num(v: f64, digits: usize) -> String {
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
        "before_join" => format!(
            "{topic} health: {} event(s) sent before this monitor subscribed (sequence 0..{})",
            g.lost(),
            g.received
        ),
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
pub(super) enum View {
    /// Refreshed blocks on a terminal.
    Terminal { color: bool, drawn: usize, last_draw_ns: Option<i64> },
    /// Lines on stdout.
    Plain,
    /// Nothing (stdout carries the JSON lines).
    Silent,
}

/// Where everything goes.
pub(super) struct Output {
    json: Option<(Box<dyn Write>, String)>,
    pub(super) view: View,
}

impl Output {
    pub(super) fn new(opts: &MonitorOptions) -> anyhow::Result<Self> {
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

    pub(super) fn json(&mut self, line: String) -> anyhow::Result<()> {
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
    pub(super) fn warn(&self, text: &str) {
        if !matches!(self.view, View::Terminal { .. }) {
            eprintln!("posegauge: warning: {text}");
        }
    }

    pub(super) fn health(&mut self, t: &TopicState, e: &HealthEvent, gap: Option<&Gap>) -> anyhow::Result<()> {
        if let Some(g) = gap {
            self.json(gap_line(&t.name, g))?;
            self.plain(&gap_text(&t.name, g))?;
        }
        self.json(health_line(&t.name, e))?;
        self.plain(&format!("{} health {}", t.name, change_text(e)))
    }

    pub(super) fn snapshot(&mut self, t: &mut TopicState, s: &MetricsSnapshot, now: i64) -> anyhow::Result<()> {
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
    pub(super) fn rejected(
        &mut self,
        t: &mut TopicState,
        service: &'static str,
        reason: String,
        now: i64,
    ) -> anyhow::Result<()> {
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
    pub(super) fn flush_rejected(&mut self, t: &mut TopicState) -> anyhow::Result<()> {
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
    pub(super) fn refresh(
        &mut self,
        topics: &[TopicState],
        opts: &MonitorOptions,
        now: i64,
        force: bool,
    ) -> anyhow::Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
