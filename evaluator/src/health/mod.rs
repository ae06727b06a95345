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
//!
//! Files: `rules` (the hysteresis), `window` (the inputs, the stream clock and the windowed
//! metrics of the snapshot), `section` (the report's `health` and `failure_awareness`), `config`
//! (the thresholds).

pub mod config;
mod rules;
mod section;
mod window;

use crate::drift::kitti_rotation_error;
use crate::ring::{Ring, StampRing, Stamped};
use crate::stream::{Decided, Matched, StreamEngine};
pub use config::{HealthConfig, HealthConfigError, LOW_IS_BAD, RuleConfig};
use nalgebra::{Matrix3, Vector3};
use posegauge_shared::Pose;
use posegauge_shared::wire::{HealthEvent, MetricsSnapshot, health_levels, health_rules};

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

pub use crate::report::{
    Degradation, Episode, FailureAwareness, HealthSection, HealthSummary, RuleSummary, RuleThresholds,
};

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

// The windowed rules search these by stamp ([`StampRing`]).
impl Stamped for EstPoint {
    fn stamp_ns(&self) -> i64 {
        self.stamp_ns
    }
}

impl Stamped for DriftPoint {
    fn stamp_ns(&self) -> i64 {
        self.stamp_ns
    }
}

impl Stamped for KnotPoint {
    fn stamp_ns(&self) -> i64 {
        self.ns
    }
}

impl Stamped for Matched {
    fn stamp_ns(&self) -> i64 {
        self.stamp_ns
    }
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
    estimates: StampRing<EstPoint, ESTIMATES>,
    pairs: StampRing<Matched, PAIRS>,
    drifts: StampRing<DriftPoint, DRIFTS>,
    knots: StampRing<KnotPoint, KNOTS>,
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

/// The rotation of `a⁻¹ b`, and its translation.
fn relative(a: &Pose, b: &Pose) -> (Matrix3<f64>, Vector3<f64>) {
    let rt = a.rotation.transpose();
    (rt * b.rotation, rt * (b.translation - a.translation))
}

impl HealthMonitor {
    /// A monitor for `cfg` (validated by the caller); `kappa` is the robustness metric's κ.
    pub fn new(cfg: &HealthConfig, kappa: f64) -> Self {
        let est = EstPoint { stamp_ns: 0, p: Vector3::zeros(), r: Matrix3::identity(), v: None, confidence: f64::NAN };
        let pair = Matched { stamp_ns: 0, est: Pose::IDENTITY, reference: Pose::IDENTITY };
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
            estimates: StampRing::new(est),
            pairs: StampRing::new(pair),
            drifts: StampRing::new(DriftPoint { stamp_ns: 0, translation: 0.0, rotation_deg: 0.0 }),
            knots: StampRing::new(KnotPoint { ns: 0, errors: None }),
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
    /// Nothing decided, nothing to do: the alignment only moves with a decided pair
    /// ([`StreamEngine::has_decided`]), so the one handed over last is still the engine's.
    pub fn take_decided(&mut self, engine: &mut StreamEngine, mono_ns: i64) {
        if !engine.has_decided() {
            return;
        }
        let (rotation, scale, fitted) = engine.running_alignment();
        self.set_alignment(rotation, scale, fitted);
        engine.drain_decided(|d| match d {
            Decided::Pair(m) => self.on_pair(m.stamp_ns, &m.est, &m.reference, mono_ns),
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
