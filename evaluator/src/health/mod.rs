//! Onboard health: windowed metrics and rules that turn what the live evaluator sees into
//! OK / WARN / ERROR verdicts a robot, a HIL rig or CI can act on, plus the estimator's own
//! failure awareness (does its confidence drop when its error grows?).
//!
//! [`HealthMonitor`] is fed by the live evaluator (`crate::live`) beside the
//! [`crate::stream::StreamEngine`]: every accepted sample, every rejected one, the matched pairs and
//! the knot velocity errors the engine decides, and a tick when nothing arrives. Every buffer is
//! a fixed ring allocated in [`HealthMonitor::new`]; nothing is allocated per sample.
//!
//! Stream time (the clock rules run on) is the sensor clock: the newest reference stamp while a
//! reference arrives (within the last second of wall clock), otherwise the newest estimate stamp
//! advanced by the `CLOCK_MONOTONIC` time since it arrived (a robot without ground truth).
//!
//! Each rule ([`health_rules`]) computes one value (unit in WIRE.md) and goes through the same
//! hysteresis ([`RuleState`]): a level is raised once its threshold has been crossed for
//! `hold_s`, and lowered once the value has been back within the lower level for `clear_s`.
//! Every change is a [`HealthEvent`] (published on `posegauge/T/health`) and, for the report, an
//! [`Episode`] (from leaving OK to returning to it).

pub mod config;

use crate::ring::Ring;
use crate::stream::{Decided, StreamEngine};
pub use config::{HealthConfig, HealthConfigError, LOW_IS_BAD, RuleConfig};
use nalgebra::{Matrix3, Vector3};
use posegauge_shared::Pose;
use posegauge_shared::wire::{HealthEvent, MetricsSnapshot, health_levels, health_rules};
use serde::Serialize;

const RULES: usize = health_rules::NAMES.len();
/// Recent estimate samples kept for the motion rules and the stamp windows.
const ESTIMATES: usize = 4096;
/// Recent matched pairs kept for the jump and drift rules.
const PAIRS: usize = 1024;
/// Drift-pair errors kept for the window.
const DRIFTS: usize = 4096;
/// Knot outcomes kept for the window.
const KNOTS: usize = 4096;
/// Transport latencies kept for the window.
const LATENCIES: usize = 4096;
/// Health changes waiting to be published.
pub const EVENT_QUEUE: usize = 256;
/// Episodes kept for the report (later ones are counted, not kept).
pub const MAX_EPISODES: usize = 1024;
/// Intervals that set the expected estimate rate when it is not given.
const LEARN_INTERVALS: usize = 32;
/// Spread of the paired reference positions from which the reference-based rules judge, m.
pub const MIN_SPREAD_M: f64 = 2.0;
/// Pairs the running alignment must rest on before an alarm keeps it.
pub const MIN_ALIGNMENT_PAIRS: u64 = 128;
/// A reference is "present" while one arrived within this much wall clock.
const REFERENCE_PRESENT_NS: i64 = 1_000_000_000;

fn ns(s: f64) -> i64 {
    (s * 1e9).round() as i64
}

/// One rule's hysteresis: the level, the candidate level and since when it holds.
#[derive(Debug, Clone, Copy, Default)]
pub struct RuleState {
    level: u32,
    candidate: u32,
    candidate_since_ns: i64,
    raised_ns: i64,
    peak: f64,
    episode: Option<usize>,
    /// The worst value seen (highest, or lowest for [`LOW_IS_BAD`] rules).
    worst: Option<f64>,
}

/// From leaving OK to returning to it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Episode {
    /// The rule's name.
    pub rule: &'static str,
    /// The highest level reached: `warn` or `error`.
    pub level: &'static str,
    /// Stream time of leaving OK, ns (sensor clock).
    pub raised_ns: i64,
    /// Stream time of returning to OK, ns; `null` while active.
    pub cleared_ns: Option<i64>,
    /// The worst value of the episode (the rule's unit).
    pub value: f64,
    /// The threshold of the highest level reached.
    pub threshold: f64,
}

/// Per-rule counts of the report's `health.summary`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RuleSummary {
    /// The rule's name.
    pub rule: &'static str,
    /// Whether it was evaluated.
    pub enabled: bool,
    /// Episodes that reached WARN (ERROR ones included).
    pub warn: u64,
    /// Episodes that reached ERROR.
    pub error: u64,
    /// The worst value the rule saw (highest; lowest for `estimate_rate` and `confidence`):
    /// how close the run came to the thresholds. `null`: never evaluated.
    pub worst_value: Option<f64>,
}

/// `health.summary`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HealthSummary {
    /// The highest level reached by any rule: `ok`, `warn` or `error`.
    pub max_level: &'static str,
    /// The level at the end of the stream.
    pub final_level: &'static str,
    /// Health changes (every raise, escalation and clear).
    pub changes: u64,
    /// Changes not published because the reporter was behind (they are in `events`).
    pub unpublished: u64,
    /// Episodes beyond [`MAX_EPISODES`], counted but not listed.
    pub episodes_not_listed: u64,
    /// Per rule.
    pub rules: Vec<RuleSummary>,
}

/// A degradation the evaluator measured, and what the estimator's confidence did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Degradation {
    /// The rule that measured it (`drift_translation`, `drift_rotation`, `velocity_error`).
    pub rule: &'static str,
    /// Onset: the first drift pair of the run that led to the alarm whose value was beyond half
    /// the warning threshold, ns (sensor clock).
    pub onset_ns: i64,
    /// When the alarm was raised, ns.
    pub raised_ns: i64,
    /// When it cleared, ns (`null`: still active at the end).
    pub cleared_ns: Option<i64>,
    /// The estimator's confidence dropped below `confidence.warn` during it (or up to 1 s before).
    pub detected: bool,
    /// Confidence drop − onset, seconds (`null`: not detected).
    pub detection_delay_s: Option<f64>,
}

/// `failure_awareness` of the report: the estimator's self-assessment against the measured error.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailureAwareness {
    /// Estimate samples that carried a confidence.
    pub confidence_samples: u64,
    /// The measured degradations.
    pub degradations: Vec<Degradation>,
    /// Mean confidence-drop delay over the detected degradations, seconds.
    pub detection_delay_s: Option<f64>,
    /// Degradations without a confidence drop.
    pub missed_failures: u64,
    /// Confidence drops outside every degradation (±1 s).
    pub false_self_alarms: u64,
    /// Pearson correlation of the confidence with the drift rate (m/s) over the matched pairs
    /// (negative: the estimator is less confident when its error is larger).
    pub confidence_error_correlation: Option<f64>,
    /// Matched pairs in that correlation.
    pub correlation_samples: u64,
}

/// The report's `health` section.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HealthSection {
    /// Every episode, in the order raised.
    pub events: Vec<Episode>,
    /// Counts.
    pub summary: HealthSummary,
    /// The thresholds in force (`RULE.warn`, …).
    pub thresholds: Vec<RuleThresholds>,
}

/// One rule's thresholds as used.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RuleThresholds {
    /// The rule.
    pub rule: &'static str,
    /// Evaluated.
    pub enabled: bool,
    /// WARN threshold (absolute: `estimate_rate` in Hz).
    pub warn: f64,
    /// ERROR threshold.
    pub error: f64,
    /// Hold time, s.
    pub hold_s: f64,
    /// Clear time, s.
    pub clear_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct EstPoint {
    stamp_ns: i64,
    p: Vector3<f64>,
    r: Matrix3<f64>,
    /// Velocity over the motion baseline ending here (when there was one).
    v: Option<Vector3<f64>>,
    confidence: f64,
}

#[derive(Debug, Clone, Copy)]
struct PairPoint {
    stamp_ns: i64,
    est: Pose,
    reference: Pose,
}

#[derive(Debug, Clone, Copy)]
struct DriftPoint {
    stamp_ns: i64,
    translation: f64,
    rotation_deg: f64,
}

#[derive(Debug, Clone, Copy)]
struct KnotPoint {
    ns: i64,
    /// `(d_v, d_ω)` for a knot with both velocities; `None` for a reference-only knot.
    errors: Option<(f64, f64)>,
}

/// Running sums of a Pearson correlation.
#[derive(Debug, Clone, Copy, Default)]
struct Correlation {
    n: u64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
}

impl Correlation {
    fn push(&mut self, x: f64, y: f64) {
        self.n += 1;
        self.sx += x;
        self.sy += y;
        self.sxx += x * x;
        self.syy += y * y;
        self.sxy += x * y;
    }

    fn value(&self) -> Option<f64> {
        let n = self.n as f64;
        let cov = self.sxy - self.sx * self.sy / n;
        let vx = self.sxx - self.sx * self.sx / n;
        let vy = self.syy - self.sy * self.sy / n;
        (self.n >= 3 && vx > 0.0 && vy > 0.0).then(|| (cov / (vx * vy).sqrt()).clamp(-1.0, 1.0))
    }
}

/// The windowed metrics and the health rules of one live evaluation.
pub struct HealthMonitor {
    cfg: HealthConfig,
    kappa: f64,
    rules: [RuleState; RULES],
    estimates: Ring<EstPoint, ESTIMATES>,
    pairs: Ring<PairPoint, PAIRS>,
    drifts: Ring<DriftPoint, DRIFTS>,
    knots: Ring<KnotPoint, KNOTS>,
    latencies: Ring<(i64, i64), LATENCIES>,
    backwards: Ring<i64, 64>,
    events: Ring<HealthEvent, EVENT_QUEUE>,
    episodes: Vec<Episode>,
    episodes_not_listed: u64,
    scratch: Box<[f64; LATENCIES]>,
    event_sequence: u64,
    changes: u64,
    unpublished: u64,
    max_level: u32,
    // Clocks.
    last_reference_ns: Option<i64>,
    last_reference_mono: i64,
    last_estimate_ns: Option<i64>,
    last_estimate_mono: i64,
    first_estimate_ns: Option<i64>,
    estimate_ended: bool,
    reference_ended: bool,
    // Expected rate.
    learned: [i64; LEARN_INTERVALS],
    learned_len: usize,
    expected_rate_hz: Option<f64>,
    // Confidence.
    confidence_last: f64,
    confidence_samples: u64,
    confidence_drops: Ring<(i64, i64), 64>,
    confidence_drop_open: Option<i64>,
    confidences_by_stamp: Ring<(i64, f64), ESTIMATES>,
    correlation: Correlation,
    // Failure awareness: onset of the current run of drift pairs beyond half the warning.
    drift_run_start: Option<(i64, f64)>,
    /// The highest drift rate within a drift delta after the run started.
    drift_run_peak: f64,
    degradations: Vec<Degradation>,
    align_rotation: Matrix3<f64>,
    scale: f64,
    alignment_frozen: bool,
    align_fitted: u64,
    /// Welford mean and sum of squares of the paired reference positions: their spread says when
    /// the running alignment is trustworthy for the translation rules.
    spread_n: u64,
    spread_mean: Vector3<f64>,
    spread_m2: f64,
}

impl std::fmt::Debug for HealthMonitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HealthMonitor").field("max_level", &self.max_level).finish()
    }
}

fn angle_deg(r: &Matrix3<f64>) -> f64 {
    // Rotation angle from the trace, clamped for rounding.
    (((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0)).acos().to_degrees()
}

/// The rotation of `a⁻¹ b`, and its translation.
fn relative(a: &Pose, b: &Pose) -> (Matrix3<f64>, Vector3<f64>) {
    let rt = a.rotation.transpose();
    (rt * b.rotation, rt * (b.translation - a.translation))
}

impl HealthMonitor {
    /// A monitor for `cfg` (validated by the caller); `kappa` is the robustness metric's κ.
    pub fn new(cfg: &HealthConfig, kappa: f64) -> Self {
        let est = EstPoint { stamp_ns: 0, p: Vector3::zeros(), r: Matrix3::identity(), v: None, confidence: f64::NAN };
        let pair = PairPoint { stamp_ns: 0, est: Pose::IDENTITY, reference: Pose::IDENTITY };
        // Written once now (and emptied), so that listing episodes later touches no new page:
        // the evaluator's resident memory stays what it was after set-up.
        let placeholder =
            Episode { rule: "", level: "", raised_ns: 0, cleared_ns: None, value: f64::NAN, threshold: f64::NAN };
        let mut episodes = vec![placeholder; MAX_EPISODES];
        episodes.clear();
        Self {
            cfg: cfg.clone(),
            kappa,
            rules: [RuleState::default(); RULES],
            estimates: Ring::new(est),
            pairs: Ring::new(pair),
            drifts: Ring::new(DriftPoint { stamp_ns: 0, translation: 0.0, rotation_deg: 0.0 }),
            knots: Ring::new(KnotPoint { ns: 0, errors: None }),
            latencies: Ring::new((0, 0)),
            backwards: Ring::new(0),
            events: Ring::new(HealthEvent::new(0, 0, 0, 0)),
            episodes,
            episodes_not_listed: 0,
            scratch: vec![0.0; LATENCIES].into_boxed_slice().try_into().unwrap_or_else(|_| unreachable!()),
            event_sequence: 0,
            changes: 0,
            unpublished: 0,
            max_level: health_levels::OK,
            last_reference_ns: None,
            last_reference_mono: 0,
            last_estimate_ns: None,
            last_estimate_mono: 0,
            first_estimate_ns: None,
            estimate_ended: false,
            reference_ended: false,
            learned: [0; LEARN_INTERVALS],
            learned_len: 0,
            expected_rate_hz: cfg.expected_rate_hz,
            confidence_last: f64::NAN,
            confidence_samples: 0,
            confidence_drops: Ring::new((0, 0)),
            confidence_drop_open: None,
            confidences_by_stamp: Ring::new((0, f64::NAN)),
            correlation: Correlation::default(),
            drift_run_start: None,
            drift_run_peak: 0.0,
            degradations: Vec::with_capacity(64),
            align_rotation: Matrix3::identity(),
            scale: 1.0,
            alignment_frozen: false,
            align_fitted: 0,
            spread_n: 0,
            spread_mean: Vector3::zeros(),
            spread_m2: 0.0,
        }
    }

    /// The running alignment of the estimate's world to the reference's (rotation, scale): the
    /// translation rules compare world-frame displacements under it, so that an attitude error
    /// (a lagging attitude on a fast drone) does not count as translation drift. From the first
    /// reference-based alarm on it is kept as it was: the running alignment then fits the failed
    /// stretch too, and would hide (or, after a recovery, fake) drift.
    /// `fitted_pairs`: the pairs the alignment was fitted on; it is kept at an alarm only once it
    /// rests on [`MIN_ALIGNMENT_PAIRS`] (an alarm on a young alignment must not freeze it).
    pub fn set_alignment(&mut self, rotation: Matrix3<f64>, scale: f64, fitted_pairs: u64) {
        if self.alignment_frozen {
            return;
        }
        if rotation.iter().all(|v| v.is_finite()) && scale.is_finite() && scale > 0.0 {
            self.align_rotation = rotation;
            self.scale = scale;
            self.align_fitted = fitted_pairs;
        }
    }

    fn reference_present(&self, mono_ns: i64) -> bool {
        self.last_reference_ns.is_some()
            && !self.reference_ended
            && mono_ns - self.last_reference_mono <= REFERENCE_PRESENT_NS
    }

    /// Stream time now (module doc), or `None` before any sample.
    fn stream_now(&self, mono_ns: i64) -> Option<i64> {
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

    /// Feeds `value` of `rule` at stream time `now`; raises, escalates or clears with hysteresis.
    fn update(&mut self, rule: u32, value: f64, now: i64) {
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
        if now - s.candidate_since_ns < ns(wait) {
            return;
        }
        let previous = s.level;
        s.level = target;
        self.change(rule, previous, target, value, now);
    }

    /// The thresholds of `rule` in its value's unit (`estimate_rate`: Hz from the fractions).
    fn absolute_thresholds(&self, rule: u32) -> (f64, f64) {
        let c = self.cfg.rules[rule as usize];
        if rule == health_rules::ESTIMATE_RATE {
            let hz = self.expected_rate_hz.unwrap_or(f64::NAN);
            return (c.warn * hz, c.error * hz);
        }
        (c.warn, c.error)
    }

    fn change(&mut self, rule: u32, previous: u32, level: u32, value: f64, now: i64) {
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
        if self.events.is_full() {
            self.events.pop_front();
            self.unpublished += 1;
        }
        let _ = self.events.push_back(event);
    }

    /// Failure-awareness bookkeeping of a change.
    fn on_change(&mut self, rule: u32, previous: u32, level: u32, now: i64) {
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
                if self.confidence_drops.is_full() {
                    self.confidence_drops.pop_front();
                }
                let _ = self.confidence_drops.push_back((start, now));
            }
        }
    }

    /// Health changes not yet taken, oldest first (for the health service).
    pub fn drain_events(&mut self, mut f: impl FnMut(HealthEvent)) {
        while let Some(e) = self.events.pop_front() {
            f(e);
        }
    }

    /// `n` changes could not be handed on for publishing.
    pub fn count_unpublished(&mut self, n: u64) {
        self.unpublished += n;
    }

    /// Takes what `engine` decided since the last call (its tap, [`StreamEngine::enable_tap`]),
    /// with the engine's alignment of now: the translation rules use it, and it is handed over
    /// with every sample because a replay at full speed passes seconds of stream between ticks.
    pub fn take_decided(&mut self, engine: &mut StreamEngine, mono_ns: i64) {
        let (rotation, scale, fitted) = engine.running_alignment();
        self.set_alignment(rotation, scale, fitted);
        engine.drain_decided(|d| match d {
            Decided::Pair { stamp_ns, est, reference } => self.on_pair(stamp_ns, &est, &reference, mono_ns),
            Decided::Knot { knot_ns, errors } => self.on_knot(knot_ns, errors, mono_ns),
        });
    }

    /// The highest level of the rules now active, and the bitmask of active rules.
    pub fn level(&self) -> (u32, u32) {
        let mut level = health_levels::OK;
        let mut active = 0u32;
        for (i, s) in self.rules.iter().enumerate() {
            if s.level != health_levels::OK {
                active |= 1 << i;
                level = level.max(s.level);
            }
        }
        (level, active)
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
        if self.backwards.is_full() {
            self.backwards.pop_front();
        }
        let _ = self.backwards.push_back(mono_ns);
        self.check_time(mono_ns);
    }

    /// A received sample's transport latency (either stream).
    pub fn on_latency(&mut self, received_mono_ns: i64, latency_ns: i64) {
        if self.latencies.is_full() {
            self.latencies.pop_front();
        }
        let _ = self.latencies.push_back((received_mono_ns, latency_ns));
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
            self.learned[self.learned_len] = stamp_ns - last;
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
        let back = self.estimates.iter().rev().find(|e| stamp_ns - e.stamp_ns >= baseline).copied();
        if let Some(b) = back
            && stamp_ns - b.stamp_ns <= 2 * baseline
        {
            let dt = (stamp_ns - b.stamp_ns) as f64 * 1e-9;
            let velocity = (p - b.p) / dt;
            v = Some(velocity);
            self.update(health_rules::SPEED, velocity.norm(), now);
            self.update(health_rules::ANGULAR_RATE, angle_deg(&(b.r.transpose() * r)) / dt, now);
            if let Some(vb) = b.v {
                self.update(health_rules::ACCELERATION, (velocity - vb).norm() / dt, now);
            }
        }
        // Reference-free one-step jumps (with a reference, the pairs judge them).
        if let Some(prev) = previous
            && !self.reference_present(mono_ns)
            && stamp_ns > prev.stamp_ns
        {
            let dt = (stamp_ns - prev.stamp_ns) as f64 * 1e-9;
            let jump = (p - prev.p).norm() - self.cfg.max_speed * dt;
            let turn = angle_deg(&(prev.r.transpose() * r)) - self.cfg.max_angular_rate * dt;
            self.update(health_rules::POSITION_JUMP, jump.max(0.0), now);
            self.update(health_rules::ATTITUDE_JUMP, turn.max(0.0), now);
        }
        if let Some(c) = confidence {
            self.confidence_last = c;
            self.confidence_samples += 1;
            self.update(health_rules::CONFIDENCE, c, now);
            if self.confidences_by_stamp.is_full() {
                self.confidences_by_stamp.pop_front();
            }
            let _ = self.confidences_by_stamp.push_back((stamp_ns, c));
        }
        // Ahead of stream time: of the reference's stamps, or of this host's clock.
        if monotonic_stamp {
            self.update(health_rules::STAMP_FUTURE, (stamp_ns - mono_ns) as f64 * 1e-9, now);
        } else if self.reference_present(mono_ns)
            && let Some(r) = self.last_reference_ns
        {
            self.update(health_rules::STAMP_FUTURE, (stamp_ns - r) as f64 * 1e-9, now);
        }
        if self.estimates.is_full() {
            self.estimates.pop_front();
        }
        let _ = self.estimates.push_back(EstPoint { stamp_ns, p, r, v, confidence: confidence.unwrap_or(f64::NAN) });
        self.check_time(mono_ns);
    }

    /// The onset of the current run of drift pairs: a drift pair over the delta `δ` grows
    /// linearly for `δ` after a step in the error rate, so the first pair beyond half the warning
    /// threshold, at rate `r₁`, lies `δ·r₁/r_max` after the onset (`r_max`: the highest rate within
    /// `δ` of it).
    fn onset_estimate(&self) -> Option<i64> {
        let (start, first) = self.drift_run_start?;
        let peak = self.drift_run_peak.max(first);
        let back = ns(self.cfg.drift_delta_s) as f64 * (first / peak);
        Some(start - back as i64)
    }

    /// RMS distance of the paired reference positions from their centroid, m.
    fn spread(&self) -> f64 {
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
        let error = |a: &PairPoint, est: &Pose, reference: &Pose| {
            let de = g * (est.translation - a.est.translation) * scale;
            let dr = reference.translation - a.reference.translation;
            let (re, _) = relative(&a.est, est);
            let (rr, _) = relative(&a.reference, reference);
            ((de - dr).norm(), angle_deg(&(rr.transpose() * re)))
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
        let back = self.pairs.iter().rev().find(|a| stamp_ns - a.stamp_ns >= delta).copied();
        if let Some(a) = back
            && stamp_ns - a.stamp_ns <= 2 * delta
            && judged
        {
            let dt = (stamp_ns - a.stamp_ns) as f64 * 1e-9;
            let (t, r) = error(&a, est, reference);
            let drift = DriftPoint { stamp_ns, translation: t / dt, rotation_deg: r / dt };
            if self.drifts.is_full() {
                self.drifts.pop_front();
            }
            let _ = self.drifts.push_back(drift);
            let half_warn = 0.5 * self.cfg.rules[health_rules::DRIFT_TRANSLATION as usize].warn;
            if drift.translation > half_warn {
                let (start, _) = *self.drift_run_start.get_or_insert((stamp_ns, drift.translation));
                if stamp_ns - start <= delta {
                    self.drift_run_peak = self.drift_run_peak.max(drift.translation);
                }
                // Refine the open degradation's onset while the run's rate still grows.
                if let Some(onset) = self.onset_estimate()
                    && let Some(d) = self.degradations.last_mut().filter(|d| d.cleared_ns.is_none())
                    && stamp_ns - start <= delta
                    && start <= d.raised_ns
                {
                    d.onset_ns = onset.min(d.raised_ns);
                }
            } else {
                self.drift_run_start = None;
                self.drift_run_peak = 0.0;
            }
            let window = ns(self.cfg.drift_window_s);
            let (mut n, mut st, mut sr) = (0usize, 0.0, 0.0);
            for d in self.drifts.iter().rev().take_while(|d| stamp_ns - d.stamp_ns < window) {
                n += 1;
                st += d.translation * d.translation;
                sr += d.rotation_deg * d.rotation_deg;
            }
            if n > 0 {
                self.update(health_rules::DRIFT_TRANSLATION, (st / n as f64).sqrt(), now);
                self.update(health_rules::DRIFT_ROTATION, (sr / n as f64).sqrt(), now);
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
        if self.pairs.is_full() {
            self.pairs.pop_front();
        }
        let _ = self.pairs.push_back(PairPoint { stamp_ns, est: *est, reference: *reference });
    }

    /// A knot the engine decided: `errors` = `(d_v, d_ω)` when both streams have it, `None` for
    /// a reference-only knot (it counts in the windowed `|G|`).
    pub fn on_knot(&mut self, knot_ns: i64, errors: Option<(f64, f64)>, mono_ns: i64) {
        if self.knots.is_full() {
            self.knots.pop_front();
        }
        let _ = self.knots.push_back(KnotPoint { ns: knot_ns, errors });
        if errors.is_none() {
            return;
        }
        let window = ns(self.cfg.velocity_window_s);
        let mut n = 0;
        for k in self.knots.iter().rev().take_while(|k| knot_ns - k.ns < window) {
            if let Some((dv, _)) = k.errors
                && n < self.scratch.len()
            {
                self.scratch[n] = dv;
                n += 1;
            }
        }
        if n > 0 {
            let median = median_of(&mut self.scratch[..n]);
            let now = self.stream_now(mono_ns).unwrap_or(knot_ns);
            self.update(health_rules::VELOCITY_ERROR, median, now);
        }
    }

    /// Time goes on (a sample arrived, or the evaluator's tick): the rules that depend on time
    /// alone (dropout, rate, backwards stamps).
    pub fn check_time(&mut self, mono_ns: i64) {
        let Some(now) = self.stream_now(mono_ns) else { return };
        if let Some(last) = self.last_estimate_ns
            && !self.estimate_ended
        {
            self.update(health_rules::ESTIMATE_DROPOUT, (now - last).max(0) as f64 * 1e-9, now);
            let window = ns(self.cfg.rate_window_s);
            let started = self.first_estimate_ns.is_some_and(|f| now - f >= window);
            if started && self.expected_rate_hz.is_some() {
                let count = self.estimates.iter().rev().take_while(|e| now - e.stamp_ns < window).count();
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
    fn latency_p99(&mut self, mono_ns: i64, window: i64) -> Option<i64> {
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
        let (mut n, mut st, mut sr) = (0usize, 0.0, 0.0);
        for d in self.drifts.iter().rev().take_while(|d| now - d.stamp_ns < window) {
            n += 1;
            st += d.translation * d.translation;
            sr += d.rotation_deg * d.rotation_deg;
        }
        if n > 0 {
            s.win_drift_translation_m_per_s = (st / n as f64).sqrt();
            s.win_drift_rotation_deg_per_s = (sr / n as f64).sqrt();
        }
        // Knots: medians of both errors, and R_p, R_r over the window's knots.
        let (mut g, mut e, mut sum_v, mut sum_w, mut m) = (0u64, 0u64, 0.0, 0.0, 0usize);
        let newest_knot = self.knots.back().map_or(now, |k| k.ns);
        for k in self.knots.iter().rev().take_while(|k| newest_knot - k.ns < window) {
            g += 1;
            if let Some((dv, dw)) = k.errors {
                e += 1;
                sum_v += (-self.kappa * dv).exp();
                sum_w += (-self.kappa * dw).exp();
                if m < self.scratch.len() {
                    self.scratch[m] = dv;
                    m += 1;
                }
            }
        }
        if g > 0 {
            s.win_r_p = 2.0 * sum_v / (g + e) as f64;
            s.win_r_r = 2.0 * sum_w / (g + e) as f64;
        }
        if m > 0 {
            s.win_velocity_error_median_m_per_s = median_of(&mut self.scratch[..m]);
            let mut m = 0;
            for k in self.knots.iter().rev().take_while(|k| newest_knot - k.ns < window) {
                if let Some((_, dw)) = k.errors
                    && m < self.scratch.len()
                {
                    self.scratch[m] = dw.to_degrees();
                    m += 1;
                }
            }
            s.win_angular_velocity_error_median_deg_per_s = median_of(&mut self.scratch[..m]);
        }
        // Estimates: rate, longest gap and lowest confidence over the window.
        let (mut count, mut longest, mut newer, mut min_conf) = (0u64, 0i64, None::<i64>, f64::NAN);
        for p in self.estimates.iter().rev().take_while(|p| now - p.stamp_ns < window) {
            count += 1;
            if let Some(n) = newer {
                longest = longest.max(n - p.stamp_ns);
            }
            newer = Some(p.stamp_ns);
            if p.confidence.is_finite() && (min_conf.is_nan() || p.confidence < min_conf) {
                min_conf = p.confidence;
            }
        }
        if let Some(last) = self.last_estimate_ns {
            longest = longest.max(now - last);
        }
        let span = self.first_estimate_ns.map_or(0, |f| (now - f).min(window));
        if span > 0 {
            s.win_estimate_rate_hz = count as f64 / (span as f64 * 1e-9);
        }
        s.win_longest_estimate_gap_s = longest as f64 * 1e-9;
        s.win_confidence_min = min_conf;
    }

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
            if self.confidence_drops.is_full() {
                self.confidence_drops.pop_front();
            }
            let _ = self.confidence_drops.push_back((start, i64::MAX));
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
                    d.detection_delay_s = Some((start - d.onset_ns) as f64 * 1e-9);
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

/// The median of `v` (reordered).
fn median_of(v: &mut [f64]) -> f64 {
    quantile_of(v, 0.5)
}

/// The `q` quantile of `v` (nearest rank; `v` reordered, non-empty).
fn quantile_of(v: &mut [f64], q: f64) -> f64 {
    let k = (((v.len() - 1) as f64) * q).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k, f64::total_cmp);
    *x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64) -> Pose {
        Pose::new(Matrix3::identity(), Vector3::new(x, 0.0, 0.0))
    }

    fn rule_level(m: &HealthMonitor, rule: u32) -> u32 {
        m.rules[rule as usize].level
    }

    #[test]
    fn a_dropout_is_raised_after_its_threshold_and_cleared_when_estimates_resume() {
        let mut m = HealthMonitor::new(&HealthConfig::default(), 1.0);
        let mut mono = 0;
        // 10 s at 20 Hz estimate, 200 Hz reference; the estimate stops from 4 s to 6 s.
        for k in 0..2000i64 {
            let t = k * 5_000_000;
            mono = t;
            m.on_reference(t, mono);
            if k % 10 == 0 && !(800..1200).contains(&k) {
                m.on_estimate(t, &pose(t as f64 * 1e-9), None, false, mono);
            }
            if k == 900 {
                assert_eq!(rule_level(&m, health_rules::ESTIMATE_DROPOUT), health_levels::WARN);
            }
            if k == 1195 {
                assert_eq!(rule_level(&m, health_rules::ESTIMATE_DROPOUT), health_levels::ERROR);
            }
        }
        m.tick(mono);
        assert_eq!(rule_level(&m, health_rules::ESTIMATE_DROPOUT), health_levels::OK);
        let mut events = Vec::new();
        m.drain_events(|e| events.push((e.rule, e.level, e.stamp_ns)));
        let dropout: Vec<_> = events.iter().filter(|e| e.0 == health_rules::ESTIMATE_DROPOUT).collect();
        assert_eq!(dropout.len(), 3, "{events:?}");
        // Last estimate at 3.95 s: WARN once 0.5 s passed, ERROR after 2 s, OK 0.1 s after 6 s.
        assert_eq!(dropout[0].2, 4_455_000_000);
        assert_eq!(dropout[1].1, health_levels::ERROR);
        assert!(dropout[2].2 >= 6_100_000_000 && dropout[2].2 < 6_200_000_000, "{dropout:?}");
        let (section, awareness) = m.finish();
        assert!(awareness.is_none());
        assert_eq!(section.summary.max_level, "error");
        let e = section.events.iter().find(|e| e.rule == "estimate_dropout").expect("episode");
        assert_eq!((e.level, e.raised_ns), ("error", 4_455_000_000));
        assert!(e.cleared_ns.is_some());
    }

    #[test]
    fn hold_and_clear_times_give_hysteresis() {
        let mut cfg = HealthConfig::default();
        cfg.rules[health_rules::CONFIDENCE as usize].hold_s = 0.2;
        cfg.rules[health_rules::CONFIDENCE as usize].clear_s = 0.3;
        let mut m = HealthMonitor::new(&cfg, 1.0);
        let c = |k: i64| {
            if (100..150).contains(&k) {
                0.3
            } else if k == 300 {
                0.1
            } else {
                0.9
            }
        };
        for k in 0..400i64 {
            let t = k * 10_000_000;
            m.on_estimate(t, &pose(0.0), Some(c(k)), false, t);
            let level = rule_level(&m, health_rules::CONFIDENCE);
            match k {
                110 => assert_eq!(level, health_levels::OK, "held 0.1 s of 0.2"),
                125 => assert_eq!(level, health_levels::WARN),
                170 => assert_eq!(level, health_levels::WARN, "cleared only after 0.3 s"),
                185 => assert_eq!(level, health_levels::OK),
                300 => assert_eq!(level, health_levels::OK, "a single low sample is not held"),
                _ => {}
            }
        }
    }
}
