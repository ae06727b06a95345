//! Seeded, reproducible synthetic scenarios: an analytic ground truth and a degraded estimate,
//! modelled on sequences of the SubT-MRS dataset (supplementary material, Tables 1–2).
//!
//! [`generate`] samples the ground truth at `reference_rate_hz` (stamps `round(i·10⁹/rate)` ns from
//! 0 to the duration inclusive, so `⌊duration·rate⌋ + 1` samples) and the estimate at
//! `estimate_rate_hz` on the same clock. Each estimate stamp is its nominal stamp plus a uniform
//! integer jitter of at most `min(300 µs, (period − 1)/2)`, clamped to `[0, duration]`, so stamps stay
//! strictly increasing. The estimate pose is the ground truth *at that jittered stamp*, degraded as
//! described below. The same [`ScenarioConfig`] gives bit-identical trajectories: all randomness
//! comes from a self-contained SplitMix64 generator (Steele, Lea, Flood, OOPSLA 2014) seeded from
//! `seed`, with Gaussian draws by Box–Muller, in three independent streams (stamp jitter, per-run
//! parameters, per-sample noise). The reference does not depend on the seed.
//!
//! # Ground truth
//!
//! Motion is a sum of sines (plus, for the corridor and the loops, a term linear in time), so
//! velocities are bounded and continuous. Attitude is `R = Rz(ψ)·Ry(θ)·Rx(φ)` (yaw ψ, pitch θ,
//! roll φ), whose angular rate satisfies `|ω|² = ψ̇² + θ̇² + φ̇² − 2·ψ̇·φ̇·sin θ`. Each scenario's
//! documented limits ([`ScenarioName::limits`]) are upper bounds derived from the amplitudes; a test
//! checks them with finite differences at the reference rate. Time `t` is in seconds.
//!
//! * **corridor** (Long Corridor, RC car, 4 m/s, geometric degeneracy): a straight corridor along x,
//!   `ẋ = 1.95 − 1.55·cos(2πt/24) − 0.4·cos(2πt/8)` m/s (0 at the start, 3.9 m/s peaks every 24 s),
//!   lateral weave `y = 0.25·sin(2πt/15) + 0.1·sin(2πt/4.3)`, a 2 cm bump in z, small yaw weave and
//!   chassis vibration in roll and pitch. Limits 4 m/s, 30 °/s.
//! * **multi-floor** (Multi Floor, legged robot, 2 m/s, stairs): a walking loop of radius
//!   `8 + sin(0.06t)` m at `0.13 + 0.018·cos(0.09t)` rad/s, facing along the loop, with a gait (2 cm
//!   vertical bob at 1.8 Hz, sway, yaw/roll/pitch wobble). Every 20 s a 10 s stair section (from 6 s to
//!   16 s into the period) climbs one 3 m floor with the smooth step `h·(u − sin(2πu)/2π)`; after
//!   three floors the stairs go down again (a 120 s cycle). On the stairs the body pitches by up to
//!   0.4 rad (nose up climbing, down descending), `θ = ∓0.4·(1 − cos 2πu)/2`. Limits 2 m/s, 45 °/s.
//! * **drone** (Factory/Ocean/Sewerage, aggressive motion, 360 °/s): a 3D figure eight
//!   `x = 6·sin(2πt/16)`, `y = 3·sin(4πt/16)`, `z = 2.5 + sin(2πt/13)` with aggressive attitude
//!   `ψ = 7.25·sin(2πt/8)` (yaw rate peaks 5.69 rad/s), `φ = 0.35·sin(2πt/1.2)`,
//!   `θ = 0.12·sin(2πt/2.3)`; the bound on `|ω|` is 6.2 rad/s ≈ 355 °/s. Limits 4 m/s, 360 °/s.
//! * **dropout** (Block LiDAR, legged robot, 2 m/s): a walking loop of radius `10 + 2·sin(0.05t)` m
//!   at `0.1 + 0.021·cos(0.07t)` rad/s with the gait above. Limits 2 m/s, 45 °/s.
//! * **smoke** (Smoke Room, 2 m/s): a walk around a room, radius `6 + 1.5·sin(0.08t)` m at
//!   `0.2 + 0.02·cos(0.05t)` rad/s with the gait above. Limits 2 m/s, 45 °/s.
//! * **block-lidar** (Block LiDAR, legged robot, 2 m/s): the dropout walking loop and gait.
//!   Limits 2 m/s, 45 °/s.
//!
//! # Estimate
//!
//! White noise is per axis and per sample: position `p + σ_p·n`, attitude `R·exp(σ_r·n)`,
//! `n ~ N(0, I₃)`.
//!
//! * **corridor**: drift along the corridor axis growing with the distance travelled, a scale error
//!   `x̂ = (1 + s)·x` with `s` drawn uniformly in [1 %, 2 %] per run; `σ_p = 2 cm`, `σ_r = 3 mrad`.
//! * **multi-floor**: z drift on the stairs, `ẑ = z + k·(height climbed or descended so far)` with
//!   `k` uniform in [2 %, 4 %] per run, and a yaw drift `δψ = r·t` applied to the whole pose about
//!   the world z axis, `|r|` uniform in [1, 2] °/min with a random sign; `σ_p = 2 cm`,
//!   `σ_r = 3 mrad`.
//! * **drone**: the attitude lags the truth by 25 ms, `R̂(t) = R(t − 25 ms)`, an error that grows
//!   with the angular rate (about `0.025 s · |ω|`), plus attitude noise that also grows with it,
//!   `σ_r = 4 mrad + 4 ms · |ω|`; `σ_p = 3 cm`.
//! * **dropout**: the estimate stops — no sample at all — from 40 % to 55 % of the duration
//!   ([`dropout_window_ns`]), then resumes with an offset jump: every later pose is moved by a world
//!   transform that yaws by 2–5 ° (random sign) about the true position at the end of the gap and
//!   shifts by 0.5–1.0 m horizontally in a random direction; `σ_p = 1 cm`, `σ_r = 2 mrad`.
//! * **smoke**: bursts of strong noise, 1.5 s every 10 s starting at 5 s ([`in_smoke_burst`]), with
//!   `σ_p = 30 cm`, `σ_r = 50 mrad` inside a burst and `σ_p = 1 cm`, `σ_r = 2 mrad` outside.
//! * **block-lidar**: the LiDAR is blocked from 35 % to 60 % of the duration
//!   ([`block_lidar_degradation_ns`], onset `t₀`, recovery `t₁`) and the estimate keeps coming but
//!   degrades. Its velocity gets a horizontal bias in a random direction `u` whose size ramps
//!   linearly from 0 to 1 m/s over the 0.1 s after the onset and then stays, so the position is
//!   offset by `u·∫b`: `b·s²/(2·0.1 s)` for the first `s ≤ 0.1 s` of degradation, `b·(s − 0.05 s)`
//!   after, about 1 m per second of degradation (a LiDAR odometry sliding along a degenerate
//!   direction; the attitude stays right, as the IMU keeps it). At the recovery the relative motion
//!   is accurate again (no bias) but the accumulated offset stays: every later pose is shifted by
//!   the offset at `t₁`. The estimate is continuous throughout (no jump at the onset or at the
//!   recovery); `σ_p = 1 cm`, `σ_r = 2 mrad`.
//!
//! # Confidence
//!
//! Only block-lidar sets [`Scenario::estimate_confidence`], one value in `[0, 1]` per estimate
//! pose: `0.95` normally and `0.3` from the onset plus
//! [`BLOCK_LIDAR_CONFIDENCE_DELAY_NS`] (1.5 s: the estimator notices late) to the recovery plus
//! [`BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS`] (0.5 s), each plus a uniform noise of ±0.01
//! (clamped to `[0, 1]`) from a fourth stream.
//!
//! # Scripted events
//!
//! [`truth_events`] (and [`Scenario::events`]) lists what a scenario scripts, on the estimate's
//! clock, for tests that check an evaluator notices every fault ([`TruthEvent`]):
//! * dropout: a [`TruthEvent::DROPOUT`] from the gap's start ([`dropout_window_ns`]) to the stamp of
//!   the first estimate after the gap, and a [`TruthEvent::JUMP`] at that stamp (start = end);
//! * block-lidar: a [`TruthEvent::DEGRADATION`] from the onset to the recovery and a
//!   [`TruthEvent::CONFIDENCE_DROP`] over the low-confidence window;
//! * smoke: one [`TruthEvent::NOISE_BURST`] per burst, cut at the duration;
//! * corridor, multi-floor and drone script no event (their drifts are there all along).

use core::f64::consts::{FRAC_PI_2, PI, TAU};
use core::fmt;
use core::ops::Range;
use core::str::FromStr;

use nalgebra::{UnitQuaternion, Vector3};
use posegauge_shared::se3::so3_exp;
use posegauge_shared::{Pose, Trajectory};

/// Default ground-truth sampling rate, Hz.
pub const DEFAULT_REFERENCE_RATE_HZ: f64 = 200.0;
/// Default estimate sampling rate, Hz.
pub const DEFAULT_ESTIMATE_RATE_HZ: f64 = 20.0;
/// Largest number of samples [`generate`] produces for one trajectory.
pub const MAX_SAMPLES: u64 = 50_000_000;
/// Largest accepted rate, Hz: above it two samples would share an integer-nanosecond stamp.
pub const MAX_RATE_HZ: f64 = 1e9;
/// Largest jitter added to an estimate stamp, ns (smaller when the estimate period is short).
pub const STAMP_JITTER_MAX_NS: i64 = 300_000;
/// The dropout estimate stops at this fraction of the duration.
pub const DROPOUT_START_FRACTION: f64 = 0.40;
/// The dropout estimate resumes at this fraction of the duration.
pub const DROPOUT_END_FRACTION: f64 = 0.55;
/// Start of the first smoke noise burst, ns.
pub const SMOKE_BURST_FIRST_NS: i64 = 5_000_000_000;
/// Time between the starts of two smoke noise bursts, ns.
pub const SMOKE_BURST_PERIOD_NS: i64 = 10_000_000_000;
/// Length of one smoke noise burst, ns.
pub const SMOKE_BURST_LENGTH_NS: i64 = 1_500_000_000;
/// The block-lidar estimate starts to degrade (LiDAR blocked) at this fraction of the duration.
pub const BLOCK_LIDAR_DEGRADATION_START_FRACTION: f64 = 0.35;
/// The block-lidar estimate recovers at this fraction of the duration.
pub const BLOCK_LIDAR_DEGRADATION_END_FRACTION: f64 = 0.60;
/// block-lidar: the velocity bias during degradation once ramped up, m/s.
pub const BLOCK_LIDAR_VELOCITY_BIAS_M_PER_S: f64 = 1.0;
/// block-lidar: how long the velocity bias takes to ramp up from 0 after the onset, ns.
pub const BLOCK_LIDAR_BIAS_RAMP_NS: i64 = 100_000_000;
/// block-lidar: the confidence drops this long after the degradation onset, ns.
pub const BLOCK_LIDAR_CONFIDENCE_DELAY_NS: i64 = 1_500_000_000;
/// block-lidar: the confidence comes back this long after the recovery, ns.
pub const BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS: i64 = 500_000_000;
/// block-lidar: the confidence outside the low-confidence window.
pub const BLOCK_LIDAR_CONFIDENCE_NOMINAL: f64 = 0.95;
/// block-lidar: the confidence inside the low-confidence window.
pub const BLOCK_LIDAR_CONFIDENCE_DEGRADED: f64 = 0.3;
/// block-lidar: half-width of the uniform noise added to every confidence value.
pub const BLOCK_LIDAR_CONFIDENCE_NOISE: f64 = 0.01;

const NANOS_PER_SECOND: f64 = 1e9;

/// A synthetic scenario, each modelled on one SubT-MRS sequence (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScenarioName {
    /// Long Corridor: RC car along a straight corridor at up to 4 m/s; scale drift along x.
    Corridor,
    /// Multi Floor: legged robot walking a loop with stairs over several floors; z and yaw drift.
    MultiFloor,
    /// Drone: 3D figure eight with aggressive yaw and roll up to ~360 °/s; attitude lag and noise.
    Drone,
    /// Block LiDAR: legged-robot walk; the estimate stops mid-run and resumes with an offset jump.
    Dropout,
    /// Smoke Room: walk at up to 2 m/s; bursts of strong position and attitude noise.
    Smoke,
    /// Block LiDAR: legged-robot walk; the estimate degrades mid-run (velocity bias and yaw
    /// drift), its confidence drops late, and it recovers keeping the accumulated error.
    BlockLidar,
}

/// Upper bounds on the ground truth's motion, derived from its amplitudes (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// Largest linear speed, m/s.
    pub max_speed_m_per_s: f64,
    /// Largest angular rate `|ω|`, rad/s.
    pub max_angular_rate_rad_per_s: f64,
}

impl ScenarioName {
    /// Every scenario, in CLI order.
    pub const ALL: [ScenarioName; 6] = [
        ScenarioName::Corridor,
        ScenarioName::MultiFloor,
        ScenarioName::Drone,
        ScenarioName::Dropout,
        ScenarioName::Smoke,
        ScenarioName::BlockLidar,
    ];

    /// The scenario's CLI name: `corridor`, `multi-floor`, `drone`, `dropout`, `smoke` or
    /// `block-lidar`.
    pub fn name(self) -> &'static str {
        match self {
            ScenarioName::Corridor => "corridor",
            ScenarioName::MultiFloor => "multi-floor",
            ScenarioName::Drone => "drone",
            ScenarioName::Dropout => "dropout",
            ScenarioName::Smoke => "smoke",
            ScenarioName::BlockLidar => "block-lidar",
        }
    }

    /// A one-line description for CLI help.
    pub fn description(self) -> &'static str {
        match self {
            ScenarioName::Corridor => {
                "long straight corridor, RC car up to 4 m/s; estimate drifts along x (1-2 % scale error)"
            }
            ScenarioName::MultiFloor => {
                "legged robot walking a loop with stairs over three floors; estimate drifts in z and yaw"
            }
            ScenarioName::Drone => {
                "drone figure eight, yaw/roll up to ~360 deg/s; estimate attitude lags and gets noisy with rate"
            }
            ScenarioName::Dropout => {
                "legged robot walk; estimate stops from 40 % to 55 % of the run, resumes with an offset jump"
            }
            ScenarioName::Smoke => "walk up to 2 m/s; 1.5 s bursts of strong estimate noise every 10 s",
            ScenarioName::BlockLidar => {
                "legged robot walk; LiDAR blocked from 35 % to 60 % of the run: estimate drifts 1 m/s and 3 deg/s, confidence drops 1.5 s late"
            }
        }
    }

    /// The documented bounds on this scenario's ground-truth speed and angular rate.
    pub fn limits(self) -> MotionLimits {
        let deg = PI / 180.0;
        let (max_speed_m_per_s, max_angular_rate_deg_per_s) = match self {
            ScenarioName::Corridor => (4.0, 30.0),
            ScenarioName::MultiFloor => (2.0, 45.0),
            ScenarioName::Drone => (4.0, 360.0),
            ScenarioName::Dropout => (2.0, 45.0),
            ScenarioName::Smoke => (2.0, 45.0),
            ScenarioName::BlockLidar => (2.0, 45.0),
        };
        MotionLimits { max_speed_m_per_s, max_angular_rate_rad_per_s: max_angular_rate_deg_per_s * deg }
    }

    /// The ground-truth pose `world_from_body` at `t_ns` nanoseconds after the start.
    pub fn reference_pose(self, t_ns: i64) -> Pose {
        let (position, attitude) = truth(self, t_ns as f64 / NANOS_PER_SECOND);
        Pose::from_unit_quaternion(position, &attitude)
    }
}

impl fmt::Display for ScenarioName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A string that names no scenario.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scenario `{given}` (expected one of: corridor, multi-floor, drone, dropout, smoke, block-lidar)")]
pub struct ScenarioNameParseError {
    /// The string that was given.
    pub given: String,
}

impl FromStr for ScenarioName {
    type Err = ScenarioNameParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ScenarioName::ALL
            .into_iter()
            .find(|n| n.name() == s)
            .ok_or_else(|| ScenarioNameParseError { given: s.to_owned() })
    }
}

/// What to generate: which scenario, for how long, with which seed and at which rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioConfig {
    /// The scenario.
    pub name: ScenarioName,
    /// Duration, ns; the reference covers `[0, duration_ns]`.
    pub duration_ns: i64,
    /// Seed of the estimate's noise, jitter and per-run parameters.
    pub seed: u64,
    /// Ground-truth sampling rate, Hz (default [`DEFAULT_REFERENCE_RATE_HZ`]).
    pub reference_rate_hz: f64,
    /// Estimate sampling rate, Hz (default [`DEFAULT_ESTIMATE_RATE_HZ`]).
    pub estimate_rate_hz: f64,
}

impl ScenarioConfig {
    /// A configuration with the default rates.
    pub fn new(name: ScenarioName, duration_ns: i64, seed: u64) -> Self {
        Self {
            name,
            duration_ns,
            seed,
            reference_rate_hz: DEFAULT_REFERENCE_RATE_HZ,
            estimate_rate_hz: DEFAULT_ESTIMATE_RATE_HZ,
        }
    }
}

/// A generated scenario: ground truth, degraded estimate and what the scenario models.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Ground truth sampled at the reference rate.
    pub reference: Trajectory,
    /// The degraded estimate sampled at the estimate rate, on the same clock.
    pub estimate: Trajectory,
    /// The scenario's one-line description ([`ScenarioName::description`]).
    pub description: &'static str,
    /// The estimator's confidence in each estimate pose (same length as `estimate`), in `[0, 1]`,
    /// 1 = fully confident; `None` when the scenario models none (only block-lidar has one).
    pub estimate_confidence: Option<Vec<f64>>,
    /// What the scenario scripted ([`truth_events`]).
    pub events: Vec<TruthEvent>,
}

/// One fault a scenario scripted, on the sensor clock (the scenarios' stamps): it spans
/// `[start_ns, end_ns]`; an instantaneous event has `start_ns == end_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TruthEvent {
    /// What happens: [`TruthEvent::DROPOUT`], [`TruthEvent::JUMP`], [`TruthEvent::DEGRADATION`],
    /// [`TruthEvent::CONFIDENCE_DROP`] or [`TruthEvent::NOISE_BURST`].
    pub kind: &'static str,
    /// Start, ns.
    pub start_ns: i64,
    /// End, ns (`≥ start_ns`).
    pub end_ns: i64,
}

impl TruthEvent {
    /// dropout: no estimate sample, from the gap's start to the first estimate after it.
    pub const DROPOUT: &'static str = "dropout";
    /// dropout: the offset jump of the first estimate after the gap (start = end = its stamp).
    pub const JUMP: &'static str = "jump";
    /// block-lidar: velocity bias and yaw drift, from the onset to the recovery.
    pub const DEGRADATION: &'static str = "degradation";
    /// block-lidar: the low-confidence window, onset + 1.5 s to recovery + 0.5 s.
    pub const CONFIDENCE_DROP: &'static str = "confidence_drop";
    /// smoke: one burst of strong noise.
    pub const NOISE_BURST: &'static str = "noise_burst";
}

/// Why a [`ScenarioConfig`] cannot be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The duration is zero or negative.
    #[error("scenario duration must be positive, got {duration_ns} ns")]
    NonPositiveDuration {
        /// The duration given, ns.
        duration_ns: i64,
    },
    /// A rate is not finite, not positive, or above [`MAX_RATE_HZ`].
    #[error("{which} rate must be finite and in (0, 1e9] Hz, got {rate_hz}")]
    InvalidRate {
        /// `"reference"` or `"estimate"`.
        which: &'static str,
        /// The rate given, Hz.
        rate_hz: f64,
    },
    /// Duration × rate would give more than [`MAX_SAMPLES`] samples.
    #[error("{which} trajectory would have {samples:.0} samples, more than the limit of {max}")]
    TooManySamples {
        /// `"reference"` or `"estimate"`.
        which: &'static str,
        /// Number of samples the configuration asks for.
        samples: f64,
        /// The limit, [`MAX_SAMPLES`].
        max: u64,
    },
}

/// The stamps `[start, end)` (ns) in which the dropout estimate has no sample:
/// from [`DROPOUT_START_FRACTION`] to [`DROPOUT_END_FRACTION`] of the duration.
pub fn dropout_window_ns(duration_ns: i64) -> Range<i64> {
    let d = duration_ns as f64;
    (d * DROPOUT_START_FRACTION).round() as i64..(d * DROPOUT_END_FRACTION).round() as i64
}

/// The stamps `[onset, recovery)` (ns) in which the block-lidar estimate degrades:
/// from [`BLOCK_LIDAR_DEGRADATION_START_FRACTION`] to [`BLOCK_LIDAR_DEGRADATION_END_FRACTION`] of
/// the duration.
pub fn block_lidar_degradation_ns(duration_ns: i64) -> Range<i64> {
    let d = duration_ns as f64;
    (d * BLOCK_LIDAR_DEGRADATION_START_FRACTION).round() as i64
        ..(d * BLOCK_LIDAR_DEGRADATION_END_FRACTION).round() as i64
}

/// The stamps `[start, end)` (ns) in which the block-lidar confidence is low: the degradation
/// shifted by [`BLOCK_LIDAR_CONFIDENCE_DELAY_NS`] at its start and
/// [`BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS`] at its end, cut at the duration; empty (start ≥
/// end) for runs shorter than 4 s.
pub fn block_lidar_low_confidence_ns(duration_ns: i64) -> Range<i64> {
    let degradation = block_lidar_degradation_ns(duration_ns);
    let start = degradation.start.saturating_add(BLOCK_LIDAR_CONFIDENCE_DELAY_NS).min(duration_ns);
    let end = degradation.end.saturating_add(BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS).min(duration_ns);
    start..end
}

/// Whether `t_ns` lies in a smoke noise burst: `[5 s + k·10 s, 5 s + k·10 s + 1.5 s)`, `k ≥ 0`.
pub fn in_smoke_burst(t_ns: i64) -> bool {
    t_ns >= SMOKE_BURST_FIRST_NS && (t_ns - SMOKE_BURST_FIRST_NS) % SMOKE_BURST_PERIOD_NS < SMOKE_BURST_LENGTH_NS
}

/// Generates the reference and the degraded estimate of `cfg` (see the module doc for the models).
pub fn generate(cfg: &ScenarioConfig) -> Result<Scenario, ScenarioError> {
    if cfg.duration_ns <= 0 {
        return Err(ScenarioError::NonPositiveDuration { duration_ns: cfg.duration_ns });
    }
    let reference_clock = SampleClock::new("reference", cfg.duration_ns, cfg.reference_rate_hz)?;
    let estimate_clock = SampleClock::new("estimate", cfg.duration_ns, cfg.estimate_rate_hz)?;
    let reference = reference_trajectory(cfg.name, &reference_clock);
    let (estimate, estimate_confidence) = estimate_trajectory(cfg, &estimate_clock);
    let events = scripted_events(cfg, &estimate_clock);
    Ok(Scenario { reference, estimate, description: cfg.name.description(), estimate_confidence, events })
}

/// What `cfg` scripts (see "Scripted events" in the module doc), without generating the
/// trajectories; the same as [`Scenario::events`] of [`generate`]. Events are in start order.
pub fn truth_events(cfg: &ScenarioConfig) -> Result<Vec<TruthEvent>, ScenarioError> {
    if cfg.duration_ns <= 0 {
        return Err(ScenarioError::NonPositiveDuration { duration_ns: cfg.duration_ns });
    }
    // The reference clock is validated as in `generate`, so both accept the same configs.
    SampleClock::new("reference", cfg.duration_ns, cfg.reference_rate_hz)?;
    let estimate_clock = SampleClock::new("estimate", cfg.duration_ns, cfg.estimate_rate_hz)?;
    Ok(scripted_events(cfg, &estimate_clock))
}

fn scripted_events(cfg: &ScenarioConfig, clock: &SampleClock) -> Vec<TruthEvent> {
    let d = cfg.duration_ns;
    let event = |kind, start_ns, end_ns| TruthEvent { kind, start_ns, end_ns };
    let mut events = Vec::new();
    match cfg.name {
        ScenarioName::Corridor | ScenarioName::MultiFloor | ScenarioName::Drone => {}
        ScenarioName::Dropout => {
            let gap = dropout_window_ns(d);
            if gap.start < gap.end {
                match jittered_stamps(cfg, clock).find(|t| *t >= gap.end) {
                    Some(resume) => {
                        events.push(event(TruthEvent::DROPOUT, gap.start, resume));
                        events.push(event(TruthEvent::JUMP, resume, resume));
                    }
                    // Nothing after the gap: the estimate just ends.
                    None => events.push(event(TruthEvent::DROPOUT, gap.start, d)),
                }
            }
        }
        ScenarioName::BlockLidar => {
            let degradation = block_lidar_degradation_ns(d);
            if degradation.start < degradation.end {
                events.push(event(TruthEvent::DEGRADATION, degradation.start, degradation.end));
            }
            let low = block_lidar_low_confidence_ns(d);
            if low.start < low.end {
                events.push(event(TruthEvent::CONFIDENCE_DROP, low.start, low.end));
            }
        }
        ScenarioName::Smoke => {
            let mut start = SMOKE_BURST_FIRST_NS;
            while start < d {
                events.push(event(TruthEvent::NOISE_BURST, start, (start + SMOKE_BURST_LENGTH_NS).min(d)));
                start += SMOKE_BURST_PERIOD_NS;
            }
        }
    }
    events
}

/// Nominal stamps `round(i·period)` ns for `i < count`, all within `[0, duration]`.
struct SampleClock {
    period_ns: f64,
    count: usize,
}

impl SampleClock {
    fn new(which: &'static str, duration_ns: i64, rate_hz: f64) -> Result<Self, ScenarioError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
            return Err(ScenarioError::InvalidRate { which, rate_hz });
        }
        let samples = (duration_ns as f64 * rate_hz / NANOS_PER_SECOND).floor() + 1.0;
        if samples > MAX_SAMPLES as f64 {
            return Err(ScenarioError::TooManySamples { which, samples, max: MAX_SAMPLES });
        }
        let period_ns = NANOS_PER_SECOND / rate_hz;
        let mut clock = SampleClock { period_ns, count: samples as usize };
        // Rounding in `samples` may leave a last stamp just past the duration.
        while clock.count > 1 && clock.stamp_ns(clock.count - 1) > duration_ns {
            clock.count -= 1;
        }
        Ok(clock)
    }

    fn stamp_ns(&self, i: usize) -> i64 {
        (i as f64 * self.period_ns).round() as i64
    }
}

fn reference_trajectory(name: ScenarioName, clock: &SampleClock) -> Trajectory {
    let mut stamps = Vec::with_capacity(clock.count);
    let mut poses = Vec::with_capacity(clock.count);
    let mut lines = Vec::with_capacity(clock.count);
    for i in 0..clock.count {
        let stamp = clock.stamp_ns(i);
        stamps.push(stamp);
        poses.push(name.reference_pose(stamp));
        lines.push(u32::try_from(i + 1).unwrap_or(u32::MAX));
    }
    Trajectory { stamps_ns: Some(stamps), poses, lines, input: Default::default() }
}

/// Stream identifiers, so that the jitter, the per-run parameters and the noise are independent.
const STREAM_JITTER: u64 = 1;
const STREAM_PARAMETERS: u64 = 2;
const STREAM_NOISE: u64 = 3;
const STREAM_CONFIDENCE: u64 = 4;

/// Per-run parameters of the degradations, drawn once from the seed.
struct Degradation {
    /// corridor: scale error on x.
    x_scale_error: f64,
    /// multi-floor: z drift per metre climbed or descended.
    z_drift_per_m: f64,
    /// multi-floor: yaw drift rate, rad/s.
    yaw_drift_rad_per_s: f64,
    /// dropout: yaw of the offset jump, rad.
    jump_yaw_rad: f64,
    /// dropout: horizontal shift of the offset jump, m.
    jump_shift_m: Vector3<f64>,
    /// block-lidar: horizontal unit direction of the velocity bias.
    bias_direction: Vector3<f64>,
}

impl Degradation {
    fn draw(rng: &mut SplitMix64) -> Self {
        let deg = PI / 180.0;
        let x_scale_error = rng.uniform(0.01, 0.02);
        let z_drift_per_m = rng.uniform(0.02, 0.04);
        let yaw_drift_rad_per_s = rng.sign() * rng.uniform(1.0, 2.0) * deg / 60.0;
        let jump_yaw_rad = rng.sign() * rng.uniform(2.0, 5.0) * deg;
        let shift = rng.uniform(0.5, 1.0);
        let direction = rng.uniform(0.0, TAU);
        let jump_shift_m = Vector3::new(shift * direction.cos(), shift * direction.sin(), 0.0);
        // Drawn last, so the earlier parameters (and the other scenarios) are unchanged.
        let bias_angle = rng.uniform(0.0, TAU);
        let bias_direction = Vector3::new(bias_angle.cos(), bias_angle.sin(), 0.0);
        Self { x_scale_error, z_drift_per_m, yaw_drift_rad_per_s, jump_yaw_rad, jump_shift_m, bias_direction }
    }
}

/// Drone attitude lag, s.
const DRONE_LAG_S: f64 = 0.025;

/// The jittered stamp of every nominal estimate sample, in order (before the dropout gap).
fn jittered_stamps<'a>(cfg: &ScenarioConfig, clock: &'a SampleClock) -> impl Iterator<Item = i64> + 'a {
    let mut jitter_rng = SplitMix64::stream(cfg.seed, STREAM_JITTER);
    // Jitter J with 2J < floor(period) keeps jittered stamps strictly increasing.
    let jitter_max_ns = STAMP_JITTER_MAX_NS.min(((clock.period_ns.floor() as i64) - 1).max(0) / 2);
    let duration_ns = cfg.duration_ns;
    (0..clock.count).map(move |i| {
        let jitter = jitter_rng.integer_in(-jitter_max_ns, jitter_max_ns);
        (clock.stamp_ns(i) + jitter).clamp(0, duration_ns)
    })
}

/// The estimate and, for block-lidar, its confidence (one value per pose).
fn estimate_trajectory(cfg: &ScenarioConfig, clock: &SampleClock) -> (Trajectory, Option<Vec<f64>>) {
    let mut parameter_rng = SplitMix64::stream(cfg.seed, STREAM_PARAMETERS);
    let mut noise = SplitMix64::stream(cfg.seed, STREAM_NOISE);
    let mut confidence_rng = SplitMix64::stream(cfg.seed, STREAM_CONFIDENCE);
    let degradation = Degradation::draw(&mut parameter_rng);

    let gap = dropout_window_ns(cfg.duration_ns);
    let jump = dropout_jump(cfg.name, &degradation, gap.end);
    let block = BlockLidar::new(cfg, &degradation);

    let mut stamps = Vec::with_capacity(clock.count);
    let mut poses = Vec::with_capacity(clock.count);
    let mut lines = Vec::with_capacity(clock.count);
    let mut confidence = (cfg.name == ScenarioName::BlockLidar).then(|| Vec::with_capacity(clock.count));
    for stamp in jittered_stamps(cfg, clock) {
        if cfg.name == ScenarioName::Dropout && gap.contains(&stamp) {
            continue;
        }
        let t = stamp as f64 / NANOS_PER_SECOND;
        let (position, attitude) = truth(cfg.name, t);
        let (position, attitude) = match cfg.name {
            ScenarioName::Corridor => {
                let p = Vector3::new(position.x * (1.0 + degradation.x_scale_error), position.y, position.z);
                perturb(&mut noise, p, attitude, 0.02, 0.003)
            }
            ScenarioName::MultiFloor => {
                let drift_z = degradation.z_drift_per_m * stairs(t).travelled_m;
                let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), degradation.yaw_drift_rad_per_s * t);
                let p = yaw * position + Vector3::new(0.0, 0.0, drift_z);
                perturb(&mut noise, p, yaw * attitude, 0.02, 0.003)
            }
            ScenarioName::Drone => {
                let (_, lagged) = truth(cfg.name, t - DRONE_LAG_S);
                let rate_rad_per_s = lagged.angle_to(&attitude) / DRONE_LAG_S;
                perturb(&mut noise, position, lagged, 0.03, 0.004 + 0.004 * rate_rad_per_s)
            }
            ScenarioName::Dropout => {
                let (p, q) = if stamp >= gap.end { jump.apply(position, attitude) } else { (position, attitude) };
                perturb(&mut noise, p, q, 0.01, 0.002)
            }
            ScenarioName::Smoke => {
                let (sigma_p, sigma_r) = if in_smoke_burst(stamp) { (0.30, 0.05) } else { (0.01, 0.002) };
                perturb(&mut noise, position, attitude, sigma_p, sigma_r)
            }
            ScenarioName::BlockLidar => {
                let (p, q) = block.apply(stamp, position, attitude);
                perturb(&mut noise, p, q, 0.01, 0.002)
            }
        };
        if let Some(confidence) = &mut confidence {
            let level = if block.low_confidence.contains(&stamp) {
                BLOCK_LIDAR_CONFIDENCE_DEGRADED
            } else {
                BLOCK_LIDAR_CONFIDENCE_NOMINAL
            };
            let jitter = confidence_rng.uniform(-BLOCK_LIDAR_CONFIDENCE_NOISE, BLOCK_LIDAR_CONFIDENCE_NOISE);
            confidence.push((level + jitter).clamp(0.0, 1.0));
        }
        stamps.push(stamp);
        poses.push(Pose::from_unit_quaternion(position, &attitude));
        lines.push(u32::try_from(poses.len()).unwrap_or(u32::MAX));
    }
    (Trajectory { stamps_ns: Some(stamps), poses, lines, input: Default::default() }, confidence)
}

/// The block-lidar degradation: a velocity bias from the onset to the recovery, then the
/// accumulated offset kept.
struct BlockLidar {
    degradation: Range<i64>,
    low_confidence: Range<i64>,
    bias_direction: Vector3<f64>,
}

impl BlockLidar {
    fn new(cfg: &ScenarioConfig, degradation: &Degradation) -> Self {
        BlockLidar {
            degradation: block_lidar_degradation_ns(cfg.duration_ns),
            low_confidence: block_lidar_low_confidence_ns(cfg.duration_ns),
            bias_direction: degradation.bias_direction,
        }
    }

    /// The accumulated position offset at `t_ns` (constant from the recovery on).
    fn error_at(&self, t_ns: i64) -> Vector3<f64> {
        let s = (t_ns.clamp(self.degradation.start, self.degradation.end) - self.degradation.start) as f64
            / NANOS_PER_SECOND;
        let ramp = BLOCK_LIDAR_BIAS_RAMP_NS as f64 / NANOS_PER_SECOND;
        // ∫ b: the bias ramps linearly to its full value over `ramp`, then stays.
        let distance =
            BLOCK_LIDAR_VELOCITY_BIAS_M_PER_S * if s <= ramp { s * s / (2.0 * ramp) } else { s - ramp / 2.0 };
        self.bias_direction * distance
    }

    /// The degraded pose at `t_ns` of the true pose `(p, q)`: offset by the accumulated error
    /// (zero before the onset, continuous at both ends).
    fn apply(&self, t_ns: i64, p: Vector3<f64>, q: UnitQuaternion<f64>) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (p + self.error_at(t_ns), q)
    }
}

/// A world-frame rigid offset `p ↦ R·(p − c) + c + Δ`, `R ↦ R_jump·R`.
struct Jump {
    rotation: UnitQuaternion<f64>,
    pivot: Vector3<f64>,
    shift: Vector3<f64>,
}

impl Jump {
    fn apply(&self, p: Vector3<f64>, q: UnitQuaternion<f64>) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (self.rotation * (p - self.pivot) + self.pivot + self.shift, self.rotation * q)
    }
}

fn dropout_jump(name: ScenarioName, degradation: &Degradation, resume_ns: i64) -> Jump {
    let (pivot, _) = truth(name, resume_ns as f64 / NANOS_PER_SECOND);
    Jump {
        rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), degradation.jump_yaw_rad),
        pivot,
        shift: degradation.jump_shift_m,
    }
}

/// Adds white noise: `p + σ_p·n`, `q·exp(σ_r·n)`.
fn perturb(
    rng: &mut SplitMix64,
    p: Vector3<f64>,
    q: UnitQuaternion<f64>,
    sigma_p_m: f64,
    sigma_r_rad: f64,
) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let dp = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * sigma_p_m;
    let dr = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * sigma_r_rad;
    (p + dp, q * so3_exp(&dr))
}

// ---------------------------------------------------------------------------------------------
// Ground truth.

/// The ground truth of `name` at `t` seconds: position and attitude.
fn truth(name: ScenarioName, t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
    match name {
        ScenarioName::Corridor => corridor(t),
        ScenarioName::MultiFloor => {
            let (mut p, yaw, roll, mut pitch) = walk(&MULTI_FLOOR_WALK, t);
            let s = stairs(t);
            p.z += s.z_m;
            pitch += s.pitch_rad;
            (p, UnitQuaternion::from_euler_angles(roll, pitch, yaw))
        }
        ScenarioName::Drone => drone(t),
        ScenarioName::Dropout | ScenarioName::BlockLidar => walk_pose(&DROPOUT_WALK, t),
        ScenarioName::Smoke => walk_pose(&SMOKE_WALK, t),
    }
}

/// `a·sin(2πt/period)`.
fn wave(a: f64, period_s: f64, t: f64) -> f64 {
    a * (TAU * t / period_s).sin()
}

fn corridor(t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
    // ẋ = 1.95 − 1.55·cos(2πt/24) − 0.4·cos(2πt/8): 0 at t = 0, 3.9 m/s at t = 12 + 24k.
    let (w1, w2) = (TAU / 24.0, TAU / 8.0);
    let x = 1.95 * t - 1.55 / w1 * (w1 * t).sin() - 0.4 / w2 * (w2 * t).sin();
    let y = wave(0.25, 15.0, t) + wave(0.1, 4.3, t);
    let z = wave(0.02, 3.0, t);
    let yaw = 0.06 * (TAU * t / 15.0 + 0.3).sin() + wave(0.03, 4.3, t);
    let roll = wave(0.01, 1.0 / 1.5, t);
    let pitch = wave(0.008, 1.0 / 2.1, t);
    (Vector3::new(x, y, z), UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

fn drone(t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let x = wave(6.0, 16.0, t);
    let y = wave(3.0, 8.0, t);
    let z = 2.5 + wave(1.0, 13.0, t);
    let yaw = wave(7.25, 8.0, t);
    let roll = wave(0.35, 1.2, t);
    let pitch = wave(0.12, 2.3, t);
    (Vector3::new(x, y, z), UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

/// A walking loop `c + r(t)·(cos α, sin α)` with `r = r₀ + r₁·sin(ω_r t)`,
/// `α = ω t + a·sin(ω_a t)`, facing along the loop (`ψ = α + π/2`), with a legged gait.
struct Walk {
    radius_m: f64,
    radius_wobble_m: f64,
    radius_wobble_rad_per_s: f64,
    turn_rad_per_s: f64,
    turn_wobble_rad: f64,
    turn_wobble_rad_per_s: f64,
    /// Slow terrain undulation in z: amplitude (m) and period (s).
    terrain_m: f64,
    terrain_period_s: f64,
}

const MULTI_FLOOR_WALK: Walk = Walk {
    radius_m: 8.0,
    radius_wobble_m: 1.0,
    radius_wobble_rad_per_s: 0.06,
    turn_rad_per_s: 0.13,
    turn_wobble_rad: 0.2,
    turn_wobble_rad_per_s: 0.09,
    terrain_m: 0.0,
    terrain_period_s: 1.0,
};

const DROPOUT_WALK: Walk = Walk {
    radius_m: 10.0,
    radius_wobble_m: 2.0,
    radius_wobble_rad_per_s: 0.05,
    turn_rad_per_s: 0.1,
    turn_wobble_rad: 0.3,
    turn_wobble_rad_per_s: 0.07,
    terrain_m: 0.3,
    terrain_period_s: 200.0,
};

const SMOKE_WALK: Walk = Walk {
    radius_m: 6.0,
    radius_wobble_m: 1.5,
    radius_wobble_rad_per_s: 0.08,
    turn_rad_per_s: 0.2,
    turn_wobble_rad: 0.4,
    turn_wobble_rad_per_s: 0.05,
    terrain_m: 0.1,
    terrain_period_s: 60.0,
};

/// Gait: vertical bob and pitch at the step frequency, sway, yaw and roll at the stride frequency.
const GAIT_STEP_PERIOD_S: f64 = 1.0 / 1.8;
const GAIT_STRIDE_PERIOD_S: f64 = 1.0 / 0.9;

/// Position, yaw, roll and pitch of a walk.
fn walk(w: &Walk, t: f64) -> (Vector3<f64>, f64, f64, f64) {
    let r = w.radius_m + w.radius_wobble_m * (w.radius_wobble_rad_per_s * t).sin();
    let alpha = w.turn_rad_per_s * t + w.turn_wobble_rad * (w.turn_wobble_rad_per_s * t).sin();
    let sway = 0.01 * (5.7 * t).sin();
    let x = r * alpha.cos() + sway;
    let y = r * alpha.sin() - w.radius_m + sway;
    let z = wave(0.02, GAIT_STEP_PERIOD_S, t) + wave(w.terrain_m, w.terrain_period_s, t);
    let yaw = alpha + FRAC_PI_2 + wave(0.03, GAIT_STRIDE_PERIOD_S, t);
    let roll = 0.02 * (TAU * t / GAIT_STRIDE_PERIOD_S + 0.5).sin();
    let pitch = wave(0.015, GAIT_STEP_PERIOD_S, t);
    (Vector3::new(x, y, z), yaw, roll, pitch)
}

fn walk_pose(w: &Walk, t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let (p, yaw, roll, pitch) = walk(w, t);
    (p, UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

const FLOOR_HEIGHT_M: f64 = 3.0;
const FLOOR_PERIOD_S: f64 = 20.0;
const STAIRS_START_S: f64 = 6.0;
const STAIRS_LENGTH_S: f64 = 10.0;
const FLOORS: f64 = 3.0;
const STAIRS_PITCH_RAD: f64 = 0.4;

/// The multi-floor stairs at one instant.
struct Stairs {
    /// Height above the ground floor, m.
    z_m: f64,
    /// Height climbed plus height descended since the start, m.
    travelled_m: f64,
    /// Pitch added on the stairs, rad (negative, nose up, when climbing).
    pitch_rad: f64,
}

/// Smooth stairs: one floor per [`FLOOR_PERIOD_S`], up [`FLOORS`] floors then down again.
fn stairs(t: f64) -> Stairs {
    let t = t.max(0.0);
    let period = (t / FLOOR_PERIOD_S).floor();
    let tau = t - period * FLOOR_PERIOD_S;
    let u = ((tau - STAIRS_START_S) / STAIRS_LENGTH_S).clamp(0.0, 1.0);
    let progress = u - (TAU * u).sin() / TAU;
    let flights = period + progress;
    let cycle = flights.rem_euclid(2.0 * FLOORS);
    let level = if cycle <= FLOORS { cycle } else { 2.0 * FLOORS - cycle };
    let climbing = period.rem_euclid(2.0 * FLOORS) < FLOORS;
    let lift = STAIRS_PITCH_RAD * 0.5 * (1.0 - (TAU * u).cos());
    Stairs {
        z_m: FLOOR_HEIGHT_M * level,
        travelled_m: FLOOR_HEIGHT_M * flights,
        pitch_rad: if climbing { -lift } else { lift },
    }
}

// ---------------------------------------------------------------------------------------------
// Randomness.

/// SplitMix64 (Steele, Lea, Flood, "Fast splittable pseudorandom number generators", OOPSLA 2014),
/// with Box–Muller Gaussians. Deterministic and platform-independent up to `ln`/`cos` rounding.
struct SplitMix64 {
    bits: posegauge_shared::rng::SplitMix64,
    spare_gaussian: Option<f64>,
}

impl SplitMix64 {
    /// The generator of stream `stream` for `seed`.
    fn stream(seed: u64, stream: u64) -> Self {
        let state = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut rng = SplitMix64 { bits: posegauge_shared::rng::SplitMix64::new(state), spare_gaussian: None };
        rng.next_u64();
        rng
    }

    fn next_u64(&mut self) -> u64 {
        self.bits.next_u64()
    }

    /// Uniform in `(0, 1]` (53 bits).
    fn unit_open_closed(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi]`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit_open_closed()
    }

    /// `−1` or `+1` with equal probability.
    fn sign(&mut self) -> f64 {
        if self.next_u64() >> 63 == 0 { -1.0 } else { 1.0 }
    }

    /// Uniform integer in `[lo, hi]` (`lo ≤ hi`; the modulo bias is below 2⁻⁴⁰ for the spans used).
    fn integer_in(&mut self, lo: i64, hi: i64) -> i64 {
        let span = hi.abs_diff(lo) + 1;
        lo + (self.next_u64() % span) as i64
    }

    /// Standard normal draw (Box–Muller, the second value kept for the next call).
    fn gaussian(&mut self) -> f64 {
        if let Some(z) = self.spare_gaussian.take() {
            return z;
        }
        let radius = (-2.0 * self.unit_open_closed().ln()).sqrt();
        let angle = TAU * self.unit_open_closed();
        self.spare_gaussian = Some(radius * angle.sin());
        radius * angle.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const SECOND_NS: i64 = 1_000_000_000;

    fn run(name: ScenarioName, duration_s: i64, seed: u64) -> Scenario {
        match generate(&ScenarioConfig::new(name, duration_s * SECOND_NS, seed)) {
            Ok(s) => s,
            Err(e) => panic!("{name}: {e}"),
        }
    }

    fn stamps(t: &Trajectory) -> &[i64] {
        t.stamps_ns.as_deref().unwrap_or(&[])
    }

    /// Largest finite-difference speed (m/s) and angular rate (rad/s) of a trajectory.
    fn max_rates(t: &Trajectory) -> (f64, f64) {
        let s = stamps(t);
        let mut speed: f64 = 0.0;
        let mut rate: f64 = 0.0;
        for i in 1..t.len() {
            let dt = (s[i] - s[i - 1]) as f64 / NANOS_PER_SECOND;
            let rel = t.poses[i - 1].between(&t.poses[i]);
            speed = speed.max(rel.translation.norm() / dt);
            rate = rate.max(rel.rotation_angle_rad() / dt);
        }
        (speed, rate)
    }

    fn assert_bit_identical(a: &Trajectory, b: &Trajectory) {
        assert_eq!(a.stamps_ns, b.stamps_ns);
        assert_eq!(a.lines, b.lines);
        assert_eq!(a.len(), b.len());
        for (p, q) in a.poses.iter().zip(&b.poses) {
            let bits =
                |m: &Pose| m.rotation.iter().chain(m.translation.iter()).map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(p), bits(q));
        }
    }

    #[test]
    fn there_are_scenarios_to_test_and_names_round_trip() {
        assert_eq!(ScenarioName::ALL.len(), 6);
        for name in ScenarioName::ALL {
            assert_eq!(name.name().parse::<ScenarioName>(), Ok(name));
            assert_eq!(name.to_string(), name.name());
            assert!(!name.description().is_empty() && !name.description().contains('\n'));
        }
        assert!("corridoor".parse::<ScenarioName>().is_err());
    }

    #[test]
    fn the_same_config_gives_bit_identical_trajectories() {
        for name in ScenarioName::ALL {
            let (a, b) = (run(name, 30, 7), run(name, 30, 7));
            assert_bit_identical(&a.reference, &b.reference);
            assert_bit_identical(&a.estimate, &b.estimate);
        }
    }

    #[test]
    fn a_different_seed_changes_the_estimate_but_not_the_reference() {
        for name in ScenarioName::ALL {
            let (a, b) = (run(name, 30, 1), run(name, 30, 2));
            assert_bit_identical(&a.reference, &b.reference);
            assert_ne!(a.estimate.stamps_ns, b.estimate.stamps_ns, "{name}");
            let differ = a.estimate.poses.iter().zip(&b.estimate.poses).any(|(p, q)| p != q);
            assert!(differ, "{name}");
        }
    }

    #[test]
    fn every_reference_respects_its_documented_speed_and_angular_rate_limits() {
        // 200 s covers the multi-floor stairs going up and down again (120 s cycle).
        for name in ScenarioName::ALL {
            let s = run(name, 200, 1);
            let limits = name.limits();
            let (speed, rate) = max_rates(&s.reference);
            assert!(speed <= limits.max_speed_m_per_s, "{name}: {speed} m/s");
            assert!(rate <= limits.max_angular_rate_rad_per_s, "{name}: {rate} rad/s");
            // The limits are tight enough to mean something.
            assert!(speed >= 0.6 * limits.max_speed_m_per_s, "{name}: {speed} m/s");
        }
        let (_, drone_rate) = max_rates(&run(ScenarioName::Drone, 60, 1).reference);
        assert!(drone_rate.to_degrees() > 300.0, "drone peaks at {} deg/s", drone_rate.to_degrees());
    }

    #[test]
    fn the_multi_floor_reference_climbs_three_floors_and_comes_back_down() {
        let s = run(ScenarioName::MultiFloor, 120, 1);
        let z: Vec<f64> = s.reference.positions().map(|p| p.z).collect();
        let top = z.iter().copied().fold(f64::MIN, f64::max);
        assert!((top - 9.0).abs() < 0.1, "top {top}");
        assert!(z[z.len() - 1].abs() < 0.1);
    }

    #[test]
    fn the_dropout_estimate_has_no_sample_inside_its_documented_gap() {
        let duration_ns = 60 * SECOND_NS;
        let s = run(ScenarioName::Dropout, 60, 1);
        let gap = dropout_window_ns(duration_ns);
        assert_eq!(gap, 24 * SECOND_NS..33 * SECOND_NS);
        let st = stamps(&s.estimate);
        assert!(st.iter().all(|t| !gap.contains(t)));
        let widest = st.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
        let period_ns = SECOND_NS / 20;
        // Jitter may keep the nominal sample at the gap's start or drop the one at its end.
        assert!(widest >= gap.end - gap.start && widest <= gap.end - gap.start + 2 * period_ns + 1_000_000);
        // The other estimates have no such gap.
        for name in ScenarioName::ALL.into_iter().filter(|n| *n != ScenarioName::Dropout) {
            let st_other = run(name, 60, 1).estimate.stamps_ns.unwrap_or_default();
            assert!(st_other.windows(2).all(|w| w[1] - w[0] < 2 * period_ns));
        }
    }

    #[test]
    fn the_dropout_estimate_resumes_with_an_offset_jump() {
        let s = run(ScenarioName::Dropout, 60, 1);
        let st = stamps(&s.estimate);
        let (before, after) =
            (st.partition_point(|t| *t < 24 * SECOND_NS) - 1, st.partition_point(|t| *t < 33 * SECOND_NS));
        let error = |i: usize| {
            (s.estimate.poses[i].translation - ScenarioName::Dropout.reference_pose(st[i]).translation).norm()
        };
        assert!(error(before) < 0.1);
        assert!(error(after) > 0.45 && error(after) < 1.1, "{}", error(after));
    }

    #[test]
    fn the_corridor_estimate_drifts_along_x_by_one_to_two_percent() {
        let s = run(ScenarioName::Corridor, 60, 1);
        let last = s.estimate.len() - 1;
        let truth = ScenarioName::Corridor.reference_pose(stamps(&s.estimate)[last]).translation;
        let ratio = s.estimate.poses[last].translation.x / truth.x;
        assert!((1.009..=1.021).contains(&ratio), "{ratio}");
    }

    #[test]
    fn smoke_bursts_are_far_noisier_than_the_rest() {
        let s = run(ScenarioName::Smoke, 60, 1);
        let (mut inside, mut outside) = ((0.0, 0usize), (0.0, 0usize));
        for (t, pose) in stamps(&s.estimate).iter().zip(&s.estimate.poses) {
            let e = (pose.translation - ScenarioName::Smoke.reference_pose(*t).translation).norm_squared();
            let acc = if in_smoke_burst(*t) { &mut inside } else { &mut outside };
            acc.0 += e;
            acc.1 += 1;
        }
        let rms = |(sum, n): (f64, usize)| (sum / n as f64).sqrt();
        assert!(inside.1 > 100 && rms(inside) > 10.0 * rms(outside), "{} vs {}", rms(inside), rms(outside));
    }

    #[test]
    fn stamps_are_strictly_increasing_and_rotations_are_unit() {
        for name in ScenarioName::ALL {
            let s = run(name, 60, 3);
            for t in [&s.reference, &s.estimate] {
                assert!(stamps(t).windows(2).all(|w| w[0] < w[1]), "{name}");
                assert!(stamps(t).iter().all(|&x| (0..=60 * SECOND_NS).contains(&x)));
                assert_eq!(t.lines, (1..=t.len() as u32).collect::<Vec<_>>());
                for p in &t.poses {
                    let r = p.rotation;
                    assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-12);
                    assert!((r.determinant() - 1.0).abs() < 1e-12);
                    assert!((p.unit_quaternion().norm() - 1.0).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn sample_counts_equal_duration_times_rate() {
        for name in ScenarioName::ALL {
            let s = run(name, 60, 1);
            assert!(s.reference.len().abs_diff(60 * 200) <= 1, "{}", s.reference.len());
            // 1201 nominal stamps; the dropout gap [24 s, 33 s) removes 180 of them.
            let expected = if name == ScenarioName::Dropout { 60 * 20 + 1 - 9 * 20 } else { 60 * 20 };
            assert!(s.estimate.len().abs_diff(expected) <= 1, "{name}: {}", s.estimate.len());
        }
    }

    #[test]
    fn bad_configs_are_errors() {
        let ok = ScenarioConfig::new(ScenarioName::Drone, SECOND_NS, 0);
        let bad_duration = |d| ScenarioConfig { duration_ns: d, ..ok };
        assert!(matches!(generate(&bad_duration(0)), Err(ScenarioError::NonPositiveDuration { .. })));
        assert!(matches!(generate(&bad_duration(-5)), Err(ScenarioError::NonPositiveDuration { .. })));
        for rate in [0.0, -1.0, f64::NAN, f64::INFINITY, 2e9] {
            let r = ScenarioConfig { reference_rate_hz: rate, ..ok };
            assert!(matches!(generate(&r), Err(ScenarioError::InvalidRate { which: "reference", .. })), "{rate}");
            let e = ScenarioConfig { estimate_rate_hz: rate, ..ok };
            assert!(matches!(generate(&e), Err(ScenarioError::InvalidRate { which: "estimate", .. })), "{rate}");
        }
        let long = ScenarioConfig { duration_ns: 250_001 * SECOND_NS, ..ok };
        assert!(matches!(generate(&long), Err(ScenarioError::TooManySamples { which: "reference", .. })));
        let fast = ScenarioConfig { estimate_rate_hz: 1e6, duration_ns: 51 * SECOND_NS, ..ok };
        assert!(matches!(generate(&fast), Err(ScenarioError::TooManySamples { which: "estimate", .. })));
        assert!(generate(&ok).is_ok());
    }

    const BLOCK: ScenarioName = ScenarioName::BlockLidar;

    /// Position error of estimate pose `i` against the truth at its stamp, m.
    fn position_error(name: ScenarioName, s: &Scenario, i: usize) -> f64 {
        (s.estimate.poses[i].translation - name.reference_pose(stamps(&s.estimate)[i]).translation).norm()
    }

    #[test]
    fn block_lidar_is_seeded_and_bit_reproducible_confidence_included() {
        let (a, b) = (run(BLOCK, 40, 9), run(BLOCK, 40, 9));
        assert_bit_identical(&a.estimate, &b.estimate);
        let bits =
            |s: &Scenario| s.estimate_confidence.as_ref().map(|c| c.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.events, b.events);
        let c = run(BLOCK, 40, 10);
        assert_ne!(bits(&a), bits(&c));
        // Only block-lidar models a confidence.
        for name in ScenarioName::ALL.into_iter().filter(|n| *n != BLOCK) {
            assert!(run(name, 10, 1).estimate_confidence.is_none(), "{name}");
        }
    }

    #[test]
    fn block_lidar_confidence_has_one_value_per_pose_and_drops_at_the_scripted_times() {
        for (duration_s, seed) in [(60, 1), (60, 2), (37, 3), (200, 4), (10, 5)] {
            let s = run(BLOCK, duration_s, seed);
            let confidence = s.estimate_confidence.as_deref().expect("block-lidar has a confidence");
            assert_eq!(confidence.len(), s.estimate.len());
            assert!(confidence.iter().all(|c| (0.0..=1.0).contains(c)));
            let st = stamps(&s.estimate);
            let onset = block_lidar_degradation_ns(duration_s * SECOND_NS).start;
            let recovery = block_lidar_degradation_ns(duration_s * SECOND_NS).end;
            let (drop, back) =
                (onset + BLOCK_LIDAR_CONFIDENCE_DELAY_NS, recovery + BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS);
            let low = |c: f64| (c - 0.3).abs() <= 0.01 + 1e-12;
            let high = |c: f64| (c - 0.95).abs() <= 0.01 + 1e-12;
            assert!(confidence.iter().all(|&c| low(c) || high(c)));
            // The first low and the first high again: within one sample of the scripted times.
            let first_low = confidence.iter().position(|&c| low(c)).expect("a drop");
            let last_low = confidence.iter().rposition(|&c| low(c)).expect("a drop");
            let one_sample_ns = SECOND_NS / 20 + STAMP_JITTER_MAX_NS;
            assert!((st[first_low] - drop).abs() <= one_sample_ns, "{duration_s} s: drop at {}", st[first_low]);
            assert!((st[last_low + 1] - back).abs() <= one_sample_ns, "{duration_s} s: back at {}", st[last_low + 1]);
            // One contiguous low window, high elsewhere.
            assert!(confidence[first_low..=last_low].iter().all(|&c| low(c)));
            assert!(st[..first_low].iter().all(|t| *t < drop) && st[last_low + 1..].iter().all(|t| *t >= back));
        }
    }

    #[test]
    fn block_lidar_drifts_one_metre_per_second_of_degradation_and_keeps_it() {
        for (duration_s, seed) in [(60, 1), (60, 2), (40, 3), (120, 4)] {
            let s = run(BLOCK, duration_s, seed);
            let st = stamps(&s.estimate);
            let window = block_lidar_degradation_ns(duration_s * SECOND_NS);
            let onset = st.partition_point(|t| *t < window.start);
            let recovery = st.partition_point(|t| *t < window.end);
            assert!((0..onset).all(|i| position_error(BLOCK, &s, i) < 0.05), "{duration_s} s, seed {seed}");
            let expected = (window.end - window.start) as f64 / NANOS_PER_SECOND * BLOCK_LIDAR_VELOCITY_BIAS_M_PER_S;
            let at_recovery = position_error(BLOCK, &s, recovery);
            assert!((at_recovery - expected).abs() <= 0.2 * expected, "{at_recovery} m vs {expected} m");
            // Halfway through, about half of it.
            let middle = st.partition_point(|t| *t < (window.start + window.end) / 2);
            assert!((position_error(BLOCK, &s, middle) - expected / 2.0).abs() <= 0.1 * expected);
            // The error does not snap back after the recovery: the offset stays to the end.
            assert!((recovery..st.len()).all(|i| (position_error(BLOCK, &s, i) - at_recovery).abs() < 0.06));
        }
    }

    #[test]
    fn block_lidar_relative_motion_is_accurate_before_and_after_the_degradation() {
        let s = run(BLOCK, 60, 1);
        let st = stamps(&s.estimate);
        let window = block_lidar_degradation_ns(60 * SECOND_NS);
        let relative_error = |i: usize| {
            let (a, b) = (BLOCK.reference_pose(st[i]), BLOCK.reference_pose(st[i + 1]));
            let truth = a.between(&b);
            let estimate = s.estimate.poses[i].between(&s.estimate.poses[i + 1]);
            (truth.translation - estimate.translation).norm()
        };
        let recovery = st.partition_point(|t| *t < window.end);
        let onset = st.partition_point(|t| *t < window.start);
        // Noise only (σ_p = 1 cm per pose), before and after; the bias shows during.
        assert!((0..onset - 1).chain(recovery..st.len() - 1).all(|i| relative_error(i) < 0.06));
        let during: f64 = (onset + 10..recovery - 1).map(relative_error).sum::<f64>() / (recovery - onset - 11) as f64;
        assert!(during > 0.03, "mean relative error while degraded {during} m");
    }

    #[test]
    fn block_lidar_estimate_is_continuous() {
        let limits = BLOCK.limits();
        for seed in [1, 2, 3] {
            let s = run(BLOCK, 60, seed);
            let st = stamps(&s.estimate);
            for i in 1..s.estimate.len() {
                let dt = (st[i] - st[i - 1]) as f64 / NANOS_PER_SECOND;
                let step = (s.estimate.poses[i].translation - s.estimate.poses[i - 1].translation).norm();
                let bound = (limits.max_speed_m_per_s + BLOCK_LIDAR_VELOCITY_BIAS_M_PER_S) * dt + 0.05;
                assert!(step <= bound, "seed {seed}: step {step} m over {dt} s at {} ns", st[i]);
                let turn = s.estimate.poses[i - 1].between(&s.estimate.poses[i]).rotation_angle_rad();
                assert!(turn <= limits.max_angular_rate_rad_per_s * dt + 0.02, "seed {seed}: turn {turn}");
            }
        }
    }

    #[test]
    fn truth_events_match_the_scripted_constants() {
        for duration_s in [10, 37, 60, 200] {
            let d = duration_s * SECOND_NS;
            for seed in [1, 7, 12345] {
                let events = |name| {
                    let cfg = ScenarioConfig::new(name, d, seed);
                    let listed = truth_events(&cfg).expect("valid config");
                    let generated = generate(&cfg).expect("valid config");
                    assert_eq!(listed, generated.events, "{name}");
                    (listed, generated)
                };
                for name in [ScenarioName::Corridor, ScenarioName::MultiFloor, ScenarioName::Drone] {
                    assert!(events(name).0.is_empty(), "{name}");
                }

                let (dropout, s) = events(ScenarioName::Dropout);
                let gap = dropout_window_ns(d);
                let resume = *stamps(&s.estimate).iter().find(|t| **t >= gap.end).expect("a sample after the gap");
                assert_eq!(
                    dropout,
                    vec![
                        TruthEvent { kind: TruthEvent::DROPOUT, start_ns: gap.start, end_ns: resume },
                        TruthEvent { kind: TruthEvent::JUMP, start_ns: resume, end_ns: resume },
                    ]
                );
                assert_eq!(gap.start, (d as f64 * DROPOUT_START_FRACTION).round() as i64);
                assert!(resume - gap.end <= STAMP_JITTER_MAX_NS + SECOND_NS / 20);

                let (block, _) = events(BLOCK);
                let onset = (d as f64 * BLOCK_LIDAR_DEGRADATION_START_FRACTION).round() as i64;
                let recovery = (d as f64 * BLOCK_LIDAR_DEGRADATION_END_FRACTION).round() as i64;
                assert_eq!(
                    block,
                    vec![
                        TruthEvent { kind: TruthEvent::DEGRADATION, start_ns: onset, end_ns: recovery },
                        TruthEvent {
                            kind: TruthEvent::CONFIDENCE_DROP,
                            start_ns: onset + BLOCK_LIDAR_CONFIDENCE_DELAY_NS,
                            end_ns: recovery + BLOCK_LIDAR_CONFIDENCE_RECOVERY_DELAY_NS,
                        },
                    ]
                );

                let (smoke, s) = events(ScenarioName::Smoke);
                let expected: Vec<TruthEvent> = (0..)
                    .map(|k| SMOKE_BURST_FIRST_NS + k * SMOKE_BURST_PERIOD_NS)
                    .take_while(|start| *start < d)
                    .map(|start| TruthEvent {
                        kind: TruthEvent::NOISE_BURST,
                        start_ns: start,
                        end_ns: (start + SMOKE_BURST_LENGTH_NS).min(d),
                    })
                    .collect();
                assert_eq!(smoke, expected);
                assert_eq!(smoke.len(), ((d - SMOKE_BURST_FIRST_NS) / SMOKE_BURST_PERIOD_NS + 1) as usize);
                // Every noisy estimate sample lies in a listed burst.
                for t in stamps(&s.estimate).iter().filter(|t| in_smoke_burst(**t)) {
                    assert!(smoke.iter().any(|e| (e.start_ns..e.end_ns).contains(t) || *t == d));
                }
            }
        }
        // A run too short for the confidence to drop lists no drop; bad configs are errors.
        let short = truth_events(&ScenarioConfig::new(BLOCK, 3 * SECOND_NS, 1)).expect("valid");
        assert_eq!(short.iter().map(|e| e.kind).collect::<Vec<_>>(), [TruthEvent::DEGRADATION]);
        let bad = ScenarioConfig::new(BLOCK, 0, 1);
        assert!(matches!(truth_events(&bad), Err(ScenarioError::NonPositiveDuration { .. })));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn any_valid_config_gives_ordered_stamps_within_the_duration_and_the_expected_counts(
            name_index in 0usize..ScenarioName::ALL.len(),
            duration_ns in 1i64..3_000_000_000,
            seed in any::<u64>(),
            reference_rate_hz in 0.5f64..2_000.0,
            estimate_rate_hz in 0.5f64..50_000.0,
        ) {
            let cfg = ScenarioConfig {
                name: ScenarioName::ALL[name_index], duration_ns, seed, reference_rate_hz, estimate_rate_hz,
            };
            let s = generate(&cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let expected = duration_ns as f64 * reference_rate_hz / NANOS_PER_SECOND;
            prop_assert!((s.reference.len() as f64 - expected).abs() <= 1.0);
            for t in [&s.reference, &s.estimate] {
                prop_assert_eq!(t.len(), t.lines.len());
                prop_assert_eq!(t.len(), stamps(t).len());
                prop_assert!(stamps(t).windows(2).all(|w| w[0] < w[1]));
                prop_assert!(stamps(t).iter().all(|&x| (0..=duration_ns).contains(&x)));
            }
        }
    }
}
