//! The streaming engine behind `posegauge listen` (METRICS.md section 7): the batch metrics
//! computed one sample at a time, in bounded memory, with the batch's numbers where section 7
//! requires them.
//!
//! The caller pushes reference and estimate samples as they arrive ([`StreamEngine::push_reference`],
//! [`StreamEngine::push_estimate`]; each stream in non-decreasing stamp order, the two interleaved
//! arbitrarily), may read [`StreamEngine::snapshot`] at any time, and ends with
//! [`StreamEngine::finish`], which returns a [`Report`] of the batch schema with a `stream` section.
//! Every buffer has its capacity in its type (the constants below; the large ones are a
//! heap-backed ring, see `Ring`, the spline window a `heapless::Deque`); after construction the
//! per-sample path allocates nothing (`tests/no_alloc.rs` counts).
//!
//! **Association** walks the estimate. An estimate sample waits in the pending buffer until the
//! reference has delivered a sample past it (nearest: `f64` seconds `> t`; interpolate: a stamp
//! `≥ t + offset`) or has ended, and is then decided by the batch's own per-stamp rules
//! ([`nearest_side`], [`interpolate_pose`], [`classify_unmatched_stamp`]) on the reference
//! window: `−offset` on the reference seconds, the earlier candidate on a tie. Batch walks the
//! reference instead when the estimate has more poses (evo's rule); on the usual input, an estimate
//! sparser than its reference as in every pair in `data/`, both give identical pairs, and the
//! report says so when the rule would have walked the reference. Reference samples no pending or
//! future estimate can need are pruned; when the reference runs ahead by more than
//! [`REFERENCE_WINDOW`] samples the oldest are dropped and counted, and an estimate whose candidate
//! was dropped is counted as `lost_to_reference_window` (never guessed). An estimate running ahead
//! by more than [`ESTIMATE_PENDING`] samples loses its oldest pending samples, counted.
//!
//! **ATE**: the final alignment is exact, solved from the [`UmeyamaSums`] of the same pairs in the
//! same order as the batch (the first N with `--n-to-align N`). APE errors need the final
//! alignment, so the engine holds the latest [`APE_DEFERRED_PAIRS`] pairs and takes a pair's errors
//! only when it leaves that buffer, under the running alignment of that moment (re-solved at 4, 8,
//! …, 128 pairs and then every [`ALIGN_REFRESH`] pairs; the origin pair before the first solve),
//! and under the final alignment for the pairs still held at the end. A stream of at most
//! [`APE_DEFERRED_PAIRS`] pairs therefore gets the batch's APE statistics exactly, median included.
//! A longer one gets the exact ATE SSE/RMSE from residual sums about the alignment of the moment
//! the buffer first overflowed (every pair was still held then; `ResidualSums`: O(1), within
//! 1e-14 of the batch, where the Umeyama closed form `n(σy² + σx² − 2 tr(DS))` of METRICS.md
//! section 2 loses digits on long trajectories: 2e-5 relative at 65 536 pairs on a 3 km helix climbing 650 m),
//! *online* mean, std, min, max and rotation statistics (each early error under an alignment
//! fitted on [`APE_DEFERRED_PAIRS`] more pairs than it) and binned medians. With `--align none` or
//! `origin` the running alignment is the final one, so every APE statistic but the median is exact.
//!
//! **RPE** pairs follow the batch rules over the matched-pair sequence (frames and seconds,
//! consecutive and all-pairs, metres and angles consecutive, metres all-pairs), from the estimate
//! or the reference, with the recent pairs in a ring of [`RPE_WINDOW`]. The errors are taken on the
//! unaligned estimate: a rigid alignment `G` cancels in `(G Pᵢ)⁻¹(G Pⱼ) = Pᵢ⁻¹Pⱼ` up to rounding. A
//! scale `c` (sim3, scale) does not cancel: the translation error is `‖c·uᵢⱼ + wᵢⱼ‖` with
//! `u = R_Aᵀ t_B` and `w = −R_Aᵀ t_A` (`A = Qᵢ⁻¹Qⱼ`, `B = Pᵢ⁻¹Pⱼ`), not `c` times the unscaled
//! error, so the engine keeps `(u, w)` of the last [`RPE_SCALED_PAIRS`] pairs and evaluates them
//! with the final scale at the end (exact, median included), plus the sums `Σ‖u‖²`, `Σu·w`,
//! `Σ‖w‖²` (exact SSE/RMSE at any scale); a pair pushed out of that buffer is evaluated with the
//! running scale and counted. Pairs chosen by metres or angles on the estimate use the unaligned
//! estimate path: for rigid alignments this is the batch's aligned path up to rounding; for sim3
//! and scale the batch measures the path after scaling, so a metres delta is in the estimate's own
//! unit here (documented difference, noted in the report). Pairs never span a reset.
//!
//! **Robustness** runs one [`KnotSampler`] → [`SplineWindow`] per stream (the estimate on its
//! stamps plus the offset, as batch) and merges the two knot-state sequences by knot index through
//! bounded queues ([`KNOT_QUEUE`]): a reference knot `j` without an estimate state is decided
//! "reference only" once the estimate's latest stamp is `≥ τ_{j+2}` (its state can no longer
//! appear) or the estimate ended, and symmetrically. [`RobustnessAccumulator`] then gives `|G|`,
//! `|E|`, `R_p`, `R_r` exactly (same states, same order as batch). With `--robustness-align origin`
//! the estimate states wait until the first matched pair gives `G`, then `v`, `a` and `ω_world` are
//! rotated by `R_G` (`ω_body` is unchanged): the spline of `G·T` is `G` times the spline of `T`.
//! The F-score curve and the discrete `--thresholds` sum come from counters on their own grid
//! (the count of `d ≤ τ` at each grid point), so they too equal the batch values; medians of the
//! velocity errors and motion percentiles are binned.

use crate::align::{AlignMethod, Alignment, UmeyamaSums, origin_alignment};
use crate::associate::{
    AssociationMethod, NearestSide, Unmatched, classify_unmatched_stamp, interpolate_pose, nearest_side,
};
use crate::eval::{CURVE_STEP, CURVE_STEPS, EvalError, EvalOptions, RobustnessAlign};
use crate::relative::{DELTA_REL_TOL, DeltaUnit, PairError, ape_errors, check_delta, rpe_errors, seconds_window_ns};
use crate::report::{
    ApeSection, AssociationSection, Curve, FrameWarning, InputCounts, InputSection, Motion, MotionSection, PerStream,
    Report, RobustnessNotComputed, RobustnessSection, RpeSection, RunSection, SCHEMA, StreamCapacities, StreamOverflow,
    StreamSection, StreamUnmatched,
};
use crate::ring::Ring;
use crate::robustness::{
    AngularFrame, KnotSampler, KnotState, RobustnessAccumulator, SplineWindow, Thresholds, discrete_auc_with,
    f_score_of_count,
};
use crate::stats::{ErrorStats, RunningStats};
use nalgebra::{Matrix3, Vector3};
use posegauge_shared::se3::isometry_from_pose;
use posegauge_shared::time::ns_to_s;
use posegauge_shared::{Hint, Pose};

/// Reference samples kept for association (≈ 41 s of a 200 Hz ground truth).
pub const REFERENCE_WINDOW: usize = 8192;
/// Estimate samples that may wait for a later reference sample.
pub const ESTIMATE_PENDING: usize = 1024;
/// Matched pairs kept for all-pairs RPE (frames: the largest usable delta).
pub const RPE_WINDOW: usize = 2048;
/// RPE pairs whose translation parts are kept for the final scale (sim3, scale alignments).
pub const RPE_SCALED_PAIRS: usize = 16384;
/// Knot states per stream waiting for the other stream (≈ 100 s at 0.1 s knots).
pub const KNOT_QUEUE: usize = 1024;
/// Decided pairs and knots kept for [`StreamEngine::drain_decided`] (the health monitor).
pub const DECIDED_TAP: usize = 512;
/// Matched pairs whose APE errors wait for a more mature alignment (the final one at the end):
/// a stream of at most this many pairs gets the batch's APE statistics exactly.
pub const APE_DEFERRED_PAIRS: usize = 4096;
/// Pairs between re-solves of the running alignment (after 4, 8, …, 128).
pub const ALIGN_REFRESH: u64 = 256;
/// Most thresholds of a `--thresholds START:END:STEP` sweep in a stream.
pub const THRESHOLD_CAPACITY: usize = 65536;
/// log₂ of the histogram bins per octave: bins are `2^-7` ≈ 0.78 % wide (relative), so a binned
/// median or percentile is within ≈ 0.39 % of the value it stands for.
pub const HISTOGRAM_BITS_PER_OCTAVE: u32 = 7;

/// Smallest binned magnitude, as a power of two (2^-30 ≈ 9.3e-10); smaller values share bin 0.
const HIST_MIN_EXP: i32 = -30;
/// Largest binned magnitude, as a power of two (2^24 ≈ 1.7e7); larger values share the last bin.
const HIST_MAX_EXP: i32 = 24;
/// `2^HIST_MIN_EXP`.
const HIST_MIN_VALUE: f64 = f64::from_bits(((1023 + HIST_MIN_EXP) as u64) << 52);
/// Number of histogram bins: one per sub-octave, plus one below and one above the range.
const HIST_BINS: usize = (((HIST_MAX_EXP - HIST_MIN_EXP) as usize) << HISTOGRAM_BITS_PER_OCTAVE) + 2;
/// Points of the report's F-score curve.
const CURVE_POINTS: usize = CURVE_STEPS + 1;

/// Which stream a call is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamKind {
    /// The reference (ground truth).
    Reference,
    /// The estimate under evaluation.
    Estimate,
}

/// Options a stream cannot honour, rejected by [`StreamEngine::new`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamConfigError {
    /// `--robustness-align se3` needs the whole association first.
    #[error(
        "--robustness-align se3 aligns the estimate with the Umeyama fit of the whole association before its spline is built, which a stream cannot do (batch only): use --robustness-align origin or none, or run posegauge eval on the recorded files"
    )]
    RobustnessAlignSe3,
    /// Index association needs files without stamps.
    #[error(
        "index association pairs poses by line number (KITTI files without stamps); a stream pairs samples by stamp: use --associate nearest or interpolate"
    )]
    IndexAssociation,
    /// All-pairs angle deltas compare every pose with every later one.
    #[error(
        "--all-pairs with a {unit} delta compares every pose with every later one, which needs the whole trajectory (batch only): use consecutive pairs in a stream"
    )]
    AllPairsAngles {
        /// Unit name.
        unit: &'static str,
    },
    /// KITTI and rpg drift need the whole trajectory.
    #[error("{what} needs the whole trajectory (batch only): run posegauge eval on the recorded files")]
    BatchOnly {
        /// What was asked for.
        what: &'static str,
    },
    /// The RPE delta is invalid.
    #[error(transparent)]
    Delta(#[from] PairError),
    /// A negative tolerance.
    #[error("{what} must not be negative, got {ns} ns")]
    NegativeTolerance {
        /// Option name.
        what: &'static str,
        /// Value given.
        ns: i64,
    },
    /// The knot spacing must be positive.
    #[error("the knot spacing must be positive, got {ns} ns")]
    KnotSpacing {
        /// Value given.
        ns: i64,
    },
    /// The threshold sweep is not a finite increasing grid.
    #[error("--thresholds needs finite START and END and a positive STEP, got {start}:{end}:{step}")]
    InvalidThresholds {
        /// First threshold.
        start: f64,
        /// Last threshold.
        end: f64,
        /// Step.
        step: f64,
    },
    /// More thresholds than the stream keeps counters for.
    #[error("--thresholds gives {count} thresholds; a stream keeps counters for at most {capacity}: use a larger STEP")]
    TooManyThresholds {
        /// Thresholds asked for.
        count: usize,
        /// [`THRESHOLD_CAPACITY`].
        capacity: usize,
    },
}

/// Losses to bounded buffers so far (all zero on the usual input).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LostCounts {
    /// Reference samples pushed out of the full reference window.
    pub reference_window_overflow: u64,
    /// Estimate samples dropped from the full pending buffer.
    pub estimate_pending_overflow: u64,
    /// Estimate samples whose reference candidate had left the window.
    pub estimates_lost_to_reference_window: u64,
    /// Knot states decided early because a knot queue was full (both streams).
    pub knot_queue_overflow: u64,
    /// RPE starts pushed out of the RPE window undecided.
    pub rpe_starts_lost_to_window: u64,
    /// Scaled RPE pairs evaluated under the running scale.
    pub rpe_scaled_pairs_online: u64,
    /// Samples ignored (out of order without a reset, or after the stream's end).
    pub ignored_samples: u64,
}

/// What the live evaluator shows while the stream runs: plain numbers, `Copy`, built without
/// allocating ([`StreamEngine::snapshot`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LiveMetrics {
    /// Reference samples received.
    pub reference_received: u64,
    /// Estimate samples received.
    pub estimate_received: u64,
    /// Matched pairs so far.
    pub matched: u64,
    /// Unmatched estimate samples so far (every reason).
    pub unmatched: u64,
    /// Estimate samples waiting for a later reference sample.
    pub pending_estimates: u64,
    /// ATE RMSE (m) under the alignment fitted on the pairs so far, O(1): the Umeyama closed
    /// form, then the residual sums once [`APE_DEFERRED_PAIRS`] pairs have passed.
    pub ate_rmse_m: Option<f64>,
    /// RPE pairs so far.
    pub rpe_pairs: u64,
    /// RPE translation RMSE (m) (for sim3/scale under the running scale).
    pub rpe_translation_rmse_m: Option<f64>,
    /// RPE rotation RMSE (deg).
    pub rpe_rotation_rmse_deg: Option<f64>,
    /// `R_p` over the knots decided so far (`None` while `|G| = 0`).
    pub r_p: Option<f64>,
    /// `R_r` over the knots decided so far (`None` while `|G| = 0`).
    pub r_r: Option<f64>,
    /// `|G|` so far.
    pub reference_knots: u64,
    /// `|E|` so far.
    pub matched_knots: u64,
    /// Estimate knots the reference could not verify so far.
    pub unverifiable_estimate_knots: u64,
    /// Losses to bounded buffers.
    pub lost: LostCounts,
    /// Resets per stream.
    pub resets: PerStream,
}

// ---------------------------------------------------------------------------------------------
// Bounded statistics: log-binned histograms and exact grid counters.

/// Zeroed counters on the heap, without a stack temporary.
fn zeroed_counts<const N: usize>() -> Box<[u64; N]> {
    let counts: Box<[u64]> = vec![0u64; N].into_boxed_slice();
    match counts.try_into() {
        Ok(array) => array,
        Err(_) => unreachable!("a boxed slice of N counters converts to [u64; N]"),
    }
}

/// Counts of non-negative values in bins of relative width `2^-HISTOGRAM_BITS_PER_OCTAVE`,
/// indexed straight from the `f64` bits (exponent and leading mantissa bits).
#[derive(Debug, Clone)]
struct LogHistogram {
    counts: Box<[u64; HIST_BINS]>,
    total: u64,
}

impl LogHistogram {
    fn new() -> Self {
        Self { counts: zeroed_counts::<HIST_BINS>(), total: 0 }
    }

    #[inline]
    fn bin(v: f64) -> usize {
        // Zero, tiny, negative and NaN values all go to bin 0.
        if v.partial_cmp(&HIST_MIN_VALUE).is_none_or(|o| o.is_lt()) {
            return 0;
        }
        let bits = v.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as i32 - 1023;
        if exponent >= HIST_MAX_EXP {
            return HIST_BINS - 1;
        }
        let sub = ((bits >> (52 - HISTOGRAM_BITS_PER_OCTAVE)) & ((1 << HISTOGRAM_BITS_PER_OCTAVE) - 1)) as usize;
        1 + (((exponent - HIST_MIN_EXP) as usize) << HISTOGRAM_BITS_PER_OCTAVE) + sub
    }

    /// The value a bin stands for: the middle of its range (the ends for the outer bins, which
    /// the caller clamps to the observed minimum and maximum).
    fn representative(bin: usize) -> f64 {
        if bin == 0 {
            return 0.0;
        }
        if bin >= HIST_BINS - 1 {
            return f64::INFINITY;
        }
        let i = bin - 1;
        let exponent = HIST_MIN_EXP + (i >> HISTOGRAM_BITS_PER_OCTAVE) as i32;
        let sub = (i & ((1 << HISTOGRAM_BITS_PER_OCTAVE) - 1)) as f64;
        let width = f64::powi(2.0, -(HISTOGRAM_BITS_PER_OCTAVE as i32));
        f64::powi(2.0, exponent) * (1.0 + (sub + 0.5) * width)
    }

    #[inline]
    fn push(&mut self, v: f64) {
        self.counts[Self::bin(v)] += 1;
        self.total += 1;
    }

    fn value_at_rank(&self, rank: u64, min: f64, max: f64) -> f64 {
        let mut seen = 0;
        for (bin, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                return Self::representative(bin).clamp(min, max);
            }
        }
        max
    }

    /// numpy's linear-interpolation quantile (`q` in [0, 1]) on the binned values.
    fn quantile(&self, q: f64, min: f64, max: f64) -> Option<f64> {
        if self.total == 0 {
            return None;
        }
        let h = q * (self.total - 1) as f64;
        let lo = h.floor();
        let frac = h - lo;
        let a = self.value_at_rank(lo as u64, min, max);
        let b = if frac > 0.0 { self.value_at_rank(lo as u64 + 1, min, max) } else { a };
        Some(a + frac * (b - a))
    }
}

/// [`RunningStats`] plus a [`LogHistogram`] for the median and percentiles.
#[derive(Debug, Clone)]
struct BinnedStats {
    run: RunningStats,
    hist: LogHistogram,
}

impl BinnedStats {
    fn new() -> Self {
        Self { run: RunningStats::default(), hist: LogHistogram::new() }
    }

    #[inline]
    fn push(&mut self, v: f64) {
        self.run.push(v);
        self.hist.push(v);
    }

    /// Statistics with the binned median.
    fn stats(&self) -> Option<ErrorStats> {
        let mut s = self.run.stats()?;
        s.median = self.hist.quantile(0.5, s.min, s.max);
        Some(s)
    }

    fn quantile(&self, q: f64) -> Option<f64> {
        let s = self.run.stats()?;
        self.hist.quantile(q, s.min, s.max)
    }
}

/// Counts `#{d ≤ τ_k}` exactly at the points `τ_k = start + k·step` of a grid: each value is
/// counted at the first grid point it does not exceed (decided with the same `f64` expression
/// as the batch's grid), so the cumulative count at `τ_k` equals the batch's count.
#[derive(Debug, Clone)]
struct GridCounter {
    start: f64,
    step: f64,
    counts: Box<[u64]>,
}

impl GridCounter {
    /// Sized once, at construction (`len ≤ THRESHOLD_CAPACITY`).
    fn new(start: f64, step: f64, len: usize) -> Self {
        Self { start, step, counts: vec![0; len].into_boxed_slice() }
    }

    #[inline]
    fn tau(&self, k: usize) -> f64 {
        self.start + k as f64 * self.step
    }

    #[inline]
    fn push(&mut self, d: f64) {
        let len = self.counts.len();
        if len == 0 || d.partial_cmp(&self.tau(len - 1)).is_none_or(|o| o.is_gt()) {
            return; // above every grid point: counted nowhere, as `d ≤ τ` is false for all τ
        }
        let guess = ((d - self.start) / self.step).ceil();
        let mut k = if guess.is_finite() && guess > 0.0 { (guess as usize).min(len - 1) } else { 0 };
        while k > 0 && d <= self.tau(k - 1) {
            k -= 1;
        }
        while k + 1 < len && d > self.tau(k) {
            k += 1;
        }
        self.counts[k] += 1;
    }

    /// `F(τ_k)` for every `k`, in order.
    fn f_scores(&self, matched: u64, reference: u64) -> impl Iterator<Item = f64> + '_ {
        self.counts.iter().scan(0u64, move |m, &c| {
            *m += c;
            Some(f_score_of_count(*m, matched, reference))
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Association.

/// A stamp as integer nanoseconds and as the `f64` seconds evo compares.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stamp {
    ns: i64,
    s: f64,
}

/// A reference sample in the window; `s` is `ns_to_s(ns) − offset`, evo's shifted seconds.
#[derive(Debug, Clone, Copy)]
struct RefSample {
    ns: i64,
    s: f64,
    pose: Pose,
}

/// A pending estimate sample; `s` is `ns_to_s(ns)` (the offset goes on the reference).
#[derive(Debug, Clone, Copy)]
struct EstSample {
    ns: i64,
    s: f64,
    pose: Pose,
}

/// A matched pair as the metrics see it.
#[derive(Debug, Clone, Copy)]
struct Matched {
    /// Estimate stamp plus offset, ns (the batch's pair stamp).
    stamp_ns: i64,
    est: Pose,
    reference: Pose,
}

enum Decision {
    Matched(Matched),
    Unmatched,
}

/// The estimate-walking association over a bounded reference window.
struct Associator {
    method: AssociationMethod,
    max_dt_ns: i64,
    max_gap_ns: i64,
    offset_ns: i64,
    max_diff_s: f64,
    offset_s: f64,
    refs: Ring<RefSample, REFERENCE_WINDOW>,
    pending: Ring<EstSample, ESTIMATE_PENDING>,
    /// First reference sample of the segment.
    first: Option<Stamp>,
    /// Latest reference sample of the segment.
    latest: Option<Stamp>,
    /// The reference sample just before the window's front (pruned or dropped).
    popped: Option<Stamp>,
    ended: bool,
    /// Last decided estimate: (stamp plus offset, ns; seconds as compared).
    last_decided: Option<Stamp>,
    matched: u64,
    unmatched: Unmatched,
    lost_to_window: u64,
    dropped_pending: u64,
    reference_overflow: u64,
    max_pending: u64,
    max_window: u64,
}

impl Associator {
    fn new(opts: &EvalOptions) -> Self {
        let a = &opts.association;
        Self {
            method: a.method,
            max_dt_ns: a.max_dt_ns,
            max_gap_ns: a.max_gap_ns,
            offset_ns: a.t_offset_ns,
            max_diff_s: ns_to_s(a.max_dt_ns),
            offset_s: ns_to_s(a.t_offset_ns),
            refs: Ring::new(RefSample { ns: 0, s: 0.0, pose: Pose::IDENTITY }),
            pending: Ring::new(EstSample { ns: 0, s: 0.0, pose: Pose::IDENTITY }),
            first: None,
            latest: None,
            popped: None,
            ended: false,
            last_decided: None,
            matched: 0,
            unmatched: Unmatched::default(),
            lost_to_window: 0,
            dropped_pending: 0,
            reference_overflow: 0,
            max_pending: 0,
            max_window: 0,
        }
    }

    fn push_reference(&mut self, ns: i64, pose: &Pose) {
        // evo adds −offset to the reference seconds: `x + (−o)` is `x − o` in IEEE arithmetic.
        let s = ns_to_s(ns) - self.offset_s;
        if self.refs.is_full()
            && let Some(old) = self.refs.pop_front()
        {
            self.popped = Some(Stamp { ns: old.ns, s: old.s });
            self.reference_overflow += 1;
        }
        let _ = self.refs.push_back(RefSample { ns, s, pose: *pose });
        let stamp = Stamp { ns, s };
        self.first.get_or_insert(stamp);
        self.latest = Some(stamp);
        self.max_window = self.max_window.max(self.refs.len() as u64);
    }

    fn push_estimate(&mut self, ns: i64, pose: &Pose) {
        if self.pending.is_full() && self.pending.pop_front().is_some() {
            self.dropped_pending += 1;
        }
        let _ = self.pending.push_back(EstSample { ns, s: ns_to_s(ns), pose: *pose });
        self.max_pending = self.max_pending.max(self.pending.len() as u64);
    }

    fn reset_reference(&mut self) {
        self.refs.clear();
        self.first = None;
        self.latest = None;
        self.popped = None;
        self.ended = false;
    }

    fn unmatched_total(&self) -> u64 {
        self.unmatched.total() + self.lost_to_window + self.dropped_pending
    }

    /// Decides the oldest pending estimate when the reference allows it (or `force`: as if the
    /// reference had ended with what it delivered so far).
    fn decide_next(&mut self, force: bool) -> Option<Decision> {
        let e = *self.pending.front()?;
        let ended = self.ended || force;
        let shifted = e.ns.saturating_add(self.offset_ns);
        let decision = match self.method {
            AssociationMethod::Interpolate => {
                if !ended && self.latest.is_none_or(|l| l.ns < shifted) {
                    return None;
                }
                self.interpolated(shifted)
            }
            AssociationMethod::Nearest | AssociationMethod::Index => {
                if !ended && self.latest.is_none_or(|l| l.s <= e.s) {
                    return None;
                }
                self.nearest(&e, shifted, ended)
            }
        };
        self.pending.pop_front();
        self.last_decided = Some(Stamp { ns: shifted, s: e.s });
        self.prune();
        Some(match decision {
            Some(reference) => {
                self.matched += 1;
                Decision::Matched(Matched { stamp_ns: shifted, est: e.pose, reference })
            }
            None => Decision::Unmatched,
        })
    }

    fn classify(&mut self, shifted: i64, bracket: Option<(i64, i64)>) -> Option<Pose> {
        let span = (self.first.map(|f| f.ns), self.latest.map(|l| l.ns));
        classify_unmatched_stamp(&mut self.unmatched, span, shifted, self.max_dt_ns, bracket, self.max_gap_ns);
        None
    }

    fn lost(&mut self) -> Option<Pose> {
        self.lost_to_window += 1;
        None
    }

    /// [`crate::associate::nearest_index`] on the window: same candidates, same `f64` decisions.
    fn nearest(&mut self, e: &EstSample, shifted: i64, ended: bool) -> Option<Pose> {
        let t = e.s;
        let max_diff = self.max_diff_s;
        let (Some(first), Some(latest)) = (self.first, self.latest) else { return self.classify(shifted, None) };
        if self.refs.is_empty() || t < first.s - max_diff || (ended && t > latest.s + max_diff) {
            return self.classify(shifted, None);
        }
        let n = self.refs.len();
        let upper = self.refs.iter().position(|r| r.s > t).unwrap_or(n - 1);
        let Some(&up) = self.refs.get(upper) else { return self.lost() };
        let diff_upper = up.s - t;
        let (diff_lower, lower_pose) = match (upper.checked_sub(1).and_then(|i| self.refs.get(i)), self.popped) {
            (Some(l), _) => (t - l.s, Some(l.pose)),
            // The lower candidate left the window: its stamp is known when it is the sample just
            // before the window; an older one is not.
            (None, Some(p)) if p.s <= t => (t - p.s, None),
            (None, Some(_)) => return self.lost(),
            (None, None) => (f64::INFINITY, None),
        };
        match nearest_side(diff_lower, diff_upper, max_diff) {
            Some(NearestSide::Upper) => Some(up.pose),
            Some(NearestSide::Lower) => match lower_pose {
                Some(p) => Some(p),
                None => self.lost(),
            },
            None => {
                let lower_ns = upper
                    .checked_sub(1)
                    .and_then(|i| self.refs.get(i))
                    .map(|l| l.ns)
                    .or(self.popped.filter(|p| p.s <= t).map(|p| p.ns));
                self.classify(shifted, lower_ns.map(|lo| (lo, up.ns)))
            }
        }
    }

    /// [`crate::associate::interpolate_at`] on the window.
    fn interpolated(&mut self, t: i64) -> Option<Pose> {
        let n = self.refs.len();
        let k = self.refs.iter().position(|r| r.ns >= t).unwrap_or(n);
        if let Some(r) = self.refs.get(k)
            && r.ns == t
        {
            // The first sample of that stamp is used: it must not have left the window.
            if k == 0 && self.popped.is_some_and(|p| p.ns == t) {
                return self.lost();
            }
            return Some(r.pose);
        }
        if k == 0 {
            return match (self.popped, self.refs.front()) {
                (None, _) => {
                    self.unmatched.before_reference += 1;
                    None
                }
                (Some(p), Some(r)) if p.ns < t && r.ns.saturating_sub(p.ns) > self.max_gap_ns => {
                    self.unmatched.reference_gap += 1;
                    None
                }
                _ => self.lost(),
            };
        }
        if k == n {
            self.unmatched.after_reference += 1;
            return None;
        }
        let (Some(&lo), Some(&hi)) = (self.refs.get(k - 1), self.refs.get(k)) else { return self.lost() };
        if hi.ns.saturating_sub(lo.ns) > self.max_gap_ns {
            self.unmatched.reference_gap += 1;
            return None;
        }
        // Of several samples with the lower bracket's stamp, the first is used.
        let mut lower = k - 1;
        while lower > 0 && self.refs.get(lower - 1).is_some_and(|r| r.ns == lo.ns) {
            lower -= 1;
        }
        if lower == 0 && self.popped.is_some_and(|p| p.ns == lo.ns) {
            return self.lost();
        }
        let first_of_stamp = self.refs.get(lower).map_or(lo.pose, |r| r.pose);
        Some(interpolate_pose(&first_of_stamp, lo.ns, &hi.pose, hi.ns, t))
    }

    /// Drops reference samples no later estimate can need (estimates are decided in stamp order).
    fn prune(&mut self) {
        let Some(done) = self.last_decided else { return };
        match self.method {
            AssociationMethod::Interpolate => {
                // Keep the first sample of the last stamp before `done`.
                while let Some(front) = self.refs.front().map(|r| r.ns) {
                    let next = self.refs.iter().position(|r| r.ns != front);
                    match next {
                        Some(j) if self.refs.get(j).is_some_and(|r| r.ns < done.ns) => {
                            for _ in 0..j {
                                if let Some(old) = self.refs.pop_front() {
                                    self.popped = Some(Stamp { ns: old.ns, s: old.s });
                                }
                            }
                        }
                        _ => break,
                    }
                }
            }
            AssociationMethod::Nearest | AssociationMethod::Index => {
                // Keep the sample before the last one `≤ done` (evo's past-the-end candidate).
                while self.refs.get(2).is_some_and(|r| r.s <= done.s) {
                    if let Some(old) = self.refs.pop_front() {
                        self.popped = Some(Stamp { ns: old.ns, s: old.s });
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// APE and the ATE alignment.

/// ATE sums about a frozen alignment `G₀ = (c₀, R₀, t₀)`: residuals `rᵢ = yᵢ − G₀(xᵢ)` and
/// positions `x̃ᵢ = xᵢ − o` about the first one, with `Σ‖r‖²`, `Σr`, `Σx̃`, `Σ r x̃ᵀ`, `Σ x̃ x̃ᵀ`.
/// The SSE under any `G = (c, R, t)` is then `Σ‖rᵢ − A x̃ᵢ − d‖²` with `A = cR − c₀R₀` and
/// `d = A o + t − t₀`, expanded over the sums: every term is of the size of the residuals, so
/// nothing large cancels. The Umeyama closed form `n(σy² + σx² − 2 tr(DS))` subtracts terms of the
/// size of the trajectory's spread, which on a long stream loses digits (2e-8 relative at 8192
/// pairs on a helix climbing 82 m with 1 cm errors, against 1e-14 here).
#[derive(Debug, Clone, Copy)]
struct ResidualSums {
    g0: Alignment,
    origin: Vector3<f64>,
    n: u64,
    sum_rr: f64,
    sum_r: Vector3<f64>,
    sum_x: Vector3<f64>,
    sum_rx: Matrix3<f64>,
    sum_xx: Matrix3<f64>,
}

impl ResidualSums {
    fn new(g0: Alignment, origin: Vector3<f64>) -> Self {
        Self {
            g0,
            origin,
            n: 0,
            sum_rr: 0.0,
            sum_r: Vector3::zeros(),
            sum_x: Vector3::zeros(),
            sum_rx: Matrix3::zeros(),
            sum_xx: Matrix3::zeros(),
        }
    }

    #[inline]
    fn push(&mut self, x: &Vector3<f64>, y: &Vector3<f64>) {
        let r = y - (self.g0.rotation * (x * self.g0.scale) + self.g0.translation);
        let xt = x - self.origin;
        self.n += 1;
        self.sum_rr += r.norm_squared();
        self.sum_r += r;
        self.sum_x += xt;
        self.sum_rx += r * xt.transpose();
        self.sum_xx += xt * xt.transpose();
    }

    /// `Σ‖yᵢ − (c R xᵢ + t)‖²` over every pair pushed.
    fn sse(&self, g: &Alignment) -> f64 {
        let a = g.rotation * g.scale - self.g0.rotation * self.g0.scale;
        let d = a * self.origin + g.translation - self.g0.translation;
        let v = self.sum_rr - 2.0 * (a.transpose() * self.sum_rx).trace() - 2.0 * d.dot(&self.sum_r)
            + (a * self.sum_xx * a.transpose()).trace()
            + 2.0 * d.dot(&(a * self.sum_x))
            + self.n as f64 * d.norm_squared();
        v.max(0.0)
    }
}

struct ApeEngine {
    method: AlignMethod,
    n_to_align: Option<u64>,
    /// Sums of the pairs the alignment is fitted on (the first N with `--n-to-align N`; every
    /// pair for none and origin).
    fit: UmeyamaSums,
    /// Sums of every pair, kept only with `--n-to-align`.
    all: Option<UmeyamaSums>,
    first_pair: Option<(Pose, Pose)>,
    running: Alignment,
    /// The latest pairs, whose errors wait for a more mature alignment: the final one at the end.
    deferred: Ring<(Pose, Pose), APE_DEFERRED_PAIRS>,
    /// ATE sums about the alignment of the moment `deferred` first overflowed (every pair
    /// since the first), for fitted methods.
    residual: Option<ResidualSums>,
    /// Errors of the pairs that left `deferred`, under the running alignment of that moment.
    translation: BinnedStats,
    rotation: BinnedStats,
}

/// APE statistics at the end, and whether every error was taken under the final alignment.
struct ApeResult {
    translation: Option<ErrorStats>,
    rotation: Option<ErrorStats>,
    all_final: bool,
}

impl ApeEngine {
    fn new(opts: &EvalOptions) -> Self {
        Self {
            method: opts.align,
            n_to_align: opts.n_to_align.map(|n| n as u64),
            fit: UmeyamaSums::default(),
            all: opts.n_to_align.map(|_| UmeyamaSums::default()),
            first_pair: None,
            running: Alignment::identity(opts.align),
            deferred: Ring::new((Pose::IDENTITY, Pose::IDENTITY)),
            residual: None,
            translation: BinnedStats::new(),
            rotation: BinnedStats::new(),
        }
    }

    fn fitted(&self) -> bool {
        !matches!(self.method, AlignMethod::None | AlignMethod::Origin)
    }

    /// Whether the running alignment is refreshed after `n` fitted pairs.
    fn refresh_at(&self, n: u64) -> bool {
        ((4..ALIGN_REFRESH).contains(&n) && n.is_power_of_two()) || n % ALIGN_REFRESH == 0 || Some(n) == self.n_to_align
    }

    fn matched(&self) -> u64 {
        self.translation.run.count() + self.deferred.len() as u64
    }

    fn push(&mut self, m: &Matched) {
        if self.first_pair.is_none() {
            self.first_pair = Some((m.est, m.reference));
            if self.method != AlignMethod::None {
                let origin = origin_alignment(&m.est, &m.reference);
                self.running = Alignment { method: self.method, ..origin };
            }
        }
        if !self.fitted() || self.n_to_align.is_none_or(|n| self.fit.count() < n) {
            self.fit.push(&m.est.translation, &m.reference.translation);
            let n = self.fit.count();
            if self.fitted()
                && self.refresh_at(n)
                && let Ok(sol) = self.fit.solve(self.method)
            {
                self.running = sol.alignment;
            }
        }
        if let Some(all) = &mut self.all {
            all.push(&m.est.translation, &m.reference.translation);
        }
        if self.fitted() && self.residual.is_none() && self.deferred.is_full() {
            // Every pair so far is still held: freeze the running alignment and sum them about it.
            let origin = self.deferred.front().map_or(m.est.translation, |(est, _)| est.translation);
            let mut residual = ResidualSums::new(self.running, origin);
            for (est, reference) in self.deferred.iter() {
                residual.push(&est.translation, &reference.translation);
            }
            self.residual = Some(residual);
        }
        if let Some(residual) = &mut self.residual {
            residual.push(&m.est.translation, &m.reference.translation);
        }
        if self.deferred.is_full()
            && let Some((est, reference)) = self.deferred.pop_front()
        {
            let (t, r) = ape_errors(&reference, &self.running.apply(&est));
            self.translation.push(t);
            self.rotation.push(r);
        }
        let _ = self.deferred.push_back((m.est, m.reference));
    }

    /// The final alignment (or why there is none).
    fn final_alignment(&self) -> Result<(Alignment, Option<f64>), String> {
        let Some((est, reference)) = self.first_pair else {
            return Err("no estimate pose matched the reference".into());
        };
        match self.method {
            AlignMethod::None => Ok((Alignment::identity(AlignMethod::None), None)),
            AlignMethod::Origin => Ok((origin_alignment(&est, &reference), None)),
            method => self.fit.solve(method).map(|sol| (sol.alignment, Some(sol.sse))).map_err(|e| e.to_string()),
        }
    }

    /// ATE SSE over every pair under `alignment`, from the residual sums once the deferred
    /// buffer has overflowed, else from the Umeyama sums (O(1)).
    fn closed_form_sse(&self, alignment: &Alignment, fitted_sse: Option<f64>) -> f64 {
        if let Some(residual) = &self.residual {
            return residual.sse(alignment);
        }
        match (&self.all, fitted_sse) {
            (Some(all), _) if all.count() > self.fit.count() => all.sse_for(alignment),
            (_, Some(sse)) => sse,
            _ => self.fit.sse_for(alignment),
        }
    }

    /// The statistics under the final alignment for every deferred pair. When no pair left the
    /// buffer early every error is final and the batch's own statistics are used (median too);
    /// otherwise the early errors are online, and the ATE rmse and sse come from the closed form.
    fn finish(&self, alignment: &Alignment, fitted_sse: Option<f64>) -> ApeResult {
        let finals = self.deferred.iter().map(|(est, reference)| ape_errors(reference, &alignment.apply(est)));
        if self.translation.run.count() == 0 {
            let (mut t, mut r): (Vec<f64>, Vec<f64>) = finals.unzip();
            return ApeResult {
                translation: ErrorStats::from_errors(&mut t),
                rotation: ErrorStats::from_errors(&mut r),
                all_final: true,
            };
        }
        let (mut t, mut r) = (self.translation.clone(), self.rotation.clone());
        for (et, er) in finals {
            t.push(et);
            r.push(er);
        }
        let mut translation = t.stats();
        if self.fitted()
            && let Some(s) = &mut translation
        {
            s.sse = self.closed_form_sse(alignment, fitted_sse);
            s.rmse = (s.sse / s.count as f64).sqrt();
        }
        ApeResult { translation, rotation: r.stats(), all_final: false }
    }

    /// The current ATE RMSE: O(1), allocation-free (one 3×3 SVD).
    fn current_rmse(&self) -> Option<f64> {
        let n = self.matched();
        if n == 0 {
            return None;
        }
        let sse = if self.fitted() {
            let sol = self.fit.solve(self.method).ok()?;
            self.closed_form_sse(&sol.alignment, Some(sol.sse))
        } else {
            self.fit.sse_for(&self.running)
        };
        Some((sse.max(0.0) / n as f64).sqrt())
    }
}

// ---------------------------------------------------------------------------------------------
// RPE.

/// A matched pair in the RPE window.
#[derive(Debug, Clone, Copy)]
struct PairSample {
    /// Index in the segment's matched-pair sequence.
    seq: u64,
    stamp_ns: i64,
    est: Pose,
    reference: Pose,
    /// Path length of the pair source from the segment's first pair (metres all-pairs).
    acc_m: f64,
}

/// The batch pair rule, resolved from the options.
#[derive(Debug, Clone, Copy)]
enum PairRule {
    FramesConsecutive(u64),
    FramesAll(u64),
    SecondsConsecutive { delta_ns: i64, max_ns: i64 },
    SecondsAll { delta_ns: i64, max_ns: i64 },
    MetersConsecutive(f64),
    MetersAll { delta: f64, tol: f64 },
    AngleConsecutive(f64),
}

/// Translation parts `(u, w)` of scaled RPE pairs, `e(c) = ‖c·u + w‖`.
struct ScaledTranslations {
    kept: Ring<[f64; 6], RPE_SCALED_PAIRS>,
    n: u64,
    sum_uu: f64,
    sum_uw: f64,
    sum_ww: f64,
    /// Pairs pushed out of `kept`, evaluated under the running scale.
    online: RunningStats,
}

impl ScaledTranslations {
    fn error(x: &[f64; 6], c: f64) -> f64 {
        (Vector3::new(x[0], x[1], x[2]) * c + Vector3::new(x[3], x[4], x[5])).norm()
    }

    fn sse(&self, c: f64) -> f64 {
        (c * c * self.sum_uu + 2.0 * c * self.sum_uw + self.sum_ww).max(0.0)
    }

    fn push(&mut self, u: &Vector3<f64>, w: &Vector3<f64>, running_scale: f64) {
        self.n += 1;
        self.sum_uu += u.norm_squared();
        self.sum_uw += u.dot(w);
        self.sum_ww += w.norm_squared();
        if self.kept.is_full()
            && let Some(old) = self.kept.pop_front()
        {
            self.online.push(Self::error(&old, running_scale));
        }
        let _ = self.kept.push_back([u.x, u.y, u.z, w.x, w.y, w.z]);
    }

    /// Translation statistics under the final scale `c`.
    fn stats(&self, c: f64) -> Option<ErrorStats> {
        if self.online.count() == 0 {
            let mut errors: Vec<f64> = self.kept.iter().map(|x| Self::error(x, c)).collect();
            return ErrorStats::from_errors(&mut errors);
        }
        let mut run = self.online;
        for x in self.kept.iter() {
            run.push(Self::error(x, c));
        }
        let mut s = run.stats()?;
        s.sse = self.sse(c);
        s.rmse = (s.sse / s.count as f64).sqrt();
        s.median = None;
        Some(s)
    }
}

struct RpeEngine {
    rule: PairRule,
    from_reference: bool,
    window: Ring<PairSample, RPE_WINDOW>,
    seq: u64,
    anchor: Option<PairSample>,
    prev_source: Option<Pose>,
    /// Path (metres) or angle (rad) since the anchor; total path for metres all-pairs.
    accum: f64,
    /// Oldest undecided start (all-pairs seconds and metres).
    cursor: u64,
    /// First pair of the current run of equal path lengths (metres all-pairs).
    run_start: u64,
    last_acc: f64,
    translation: BinnedStats,
    rotation: BinnedStats,
    scaled: Option<ScaledTranslations>,
    running_scale: f64,
    pairs: u64,
    starts_lost: u64,
    exceeds_window: bool,
}

impl RpeEngine {
    fn new(opts: &EvalOptions) -> Self {
        let rpe = &opts.rpe;
        let (delta_ns, max_ns) = seconds_window_ns(rpe.delta);
        let frames = rpe.delta as u64;
        let rule = match (rpe.unit, rpe.all_pairs) {
            (DeltaUnit::Frames, false) => PairRule::FramesConsecutive(frames),
            (DeltaUnit::Frames, true) => PairRule::FramesAll(frames),
            (DeltaUnit::Seconds, false) => PairRule::SecondsConsecutive { delta_ns, max_ns },
            (DeltaUnit::Seconds, true) => PairRule::SecondsAll { delta_ns, max_ns },
            (DeltaUnit::Meters, false) => PairRule::MetersConsecutive(rpe.delta),
            (DeltaUnit::Meters, true) => PairRule::MetersAll { delta: rpe.delta, tol: rpe.delta * DELTA_REL_TOL },
            (DeltaUnit::Degrees, _) => PairRule::AngleConsecutive(rpe.delta.to_radians()),
            (DeltaUnit::Radians, _) => PairRule::AngleConsecutive(rpe.delta),
        };
        let scaled = matches!(opts.align, AlignMethod::Sim3 | AlignMethod::Scale).then(|| ScaledTranslations {
            kept: Ring::new([0.0; 6]),
            n: 0,
            sum_uu: 0.0,
            sum_uw: 0.0,
            sum_ww: 0.0,
            online: RunningStats::default(),
        });
        Self {
            rule,
            from_reference: opts.pairs_from_reference,
            window: Ring::new(PairSample {
                seq: 0,
                stamp_ns: 0,
                est: Pose::IDENTITY,
                reference: Pose::IDENTITY,
                acc_m: 0.0,
            }),
            seq: 0,
            anchor: None,
            prev_source: None,
            accum: 0.0,
            cursor: 0,
            run_start: 0,
            last_acc: 0.0,
            translation: BinnedStats::new(),
            rotation: BinnedStats::new(),
            scaled,
            running_scale: 1.0,
            pairs: 0,
            starts_lost: 0,
            exceeds_window: matches!(rule, PairRule::FramesAll(d) if d > RPE_WINDOW as u64),
        }
    }

    fn source<'a>(&self, s: &'a PairSample) -> &'a Pose {
        if self.from_reference { &s.reference } else { &s.est }
    }

    fn get(&self, seq: u64) -> Option<PairSample> {
        let front = self.window.front()?.seq;
        let index = usize::try_from(seq.checked_sub(front)?).ok()?;
        self.window.get(index).copied()
    }

    /// Appends to the window; a start still undecided that falls out is counted.
    fn keep(&mut self, sample: PairSample) {
        if self.window.is_full()
            && let Some(old) = self.window.pop_front()
            && old.seq >= self.cursor
            && matches!(self.rule, PairRule::SecondsAll { .. } | PairRule::MetersAll { .. })
        {
            self.starts_lost += 1;
            self.exceeds_window = true;
            self.cursor = old.seq + 1;
        }
        let _ = self.window.push_back(sample);
    }

    fn push(&mut self, m: &Matched, running_scale: f64) {
        self.running_scale = running_scale;
        let k = self.seq;
        self.seq += 1;
        let mut sample = PairSample { seq: k, stamp_ns: m.stamp_ns, est: m.est, reference: m.reference, acc_m: 0.0 };
        let src = *self.source(&sample);
        match self.rule {
            PairRule::FramesConsecutive(d) => match self.anchor {
                None => self.anchor = Some(sample),
                Some(a) if k - a.seq == d => {
                    self.emit(&a, &sample);
                    self.anchor = Some(sample);
                }
                Some(_) => {}
            },
            PairRule::FramesAll(d) => {
                if k >= d {
                    match self.get(k - d) {
                        Some(a) => self.emit(&a, &sample),
                        None => self.starts_lost += 1,
                    }
                }
                self.keep(sample);
            }
            PairRule::SecondsConsecutive { delta_ns, max_ns } => match self.anchor {
                None => self.anchor = Some(sample),
                Some(a) => {
                    if sample.stamp_ns >= a.stamp_ns.saturating_add(delta_ns) {
                        if sample.stamp_ns.saturating_sub(a.stamp_ns) <= max_ns {
                            self.emit(&a, &sample);
                        }
                        self.anchor = Some(sample);
                    }
                }
            },
            PairRule::SecondsAll { delta_ns, max_ns } => {
                while self.cursor < k {
                    let Some(a) = self.get(self.cursor) else { break };
                    if sample.stamp_ns < a.stamp_ns.saturating_add(delta_ns) {
                        break;
                    }
                    if sample.stamp_ns.saturating_sub(a.stamp_ns) <= max_ns {
                        self.emit(&a, &sample);
                    }
                    self.cursor += 1;
                }
                self.keep(sample);
            }
            PairRule::MetersConsecutive(delta) => {
                match self.prev_source {
                    None => {
                        self.anchor = Some(sample);
                        self.accum = 0.0;
                    }
                    Some(prev) => {
                        self.accum += (src.translation - prev.translation).norm();
                        if self.accum >= delta
                            && let Some(a) = self.anchor
                        {
                            self.emit(&a, &sample);
                            self.accum = 0.0;
                            self.anchor = Some(sample);
                        }
                    }
                }
                self.prev_source = Some(src);
            }
            PairRule::MetersAll { delta, tol } => {
                if let Some(prev) = self.prev_source {
                    // The batch's cumulative sum: `total += ‖p_{k−1} − p_k‖`.
                    self.accum += (prev.translation - src.translation).norm();
                }
                sample.acc_m = self.accum;
                while self.cursor < k {
                    let Some(a) = self.get(self.cursor) else { break };
                    if (sample.acc_m - a.acc_m) < delta {
                        break;
                    }
                    // `sample` is the batch's `hi`; its predecessor's value first appears at
                    // the start of its run (but after the start pose).
                    let before = (k > self.cursor + 1).then(|| self.run_start.max(self.cursor + 1));
                    self.resolve_meters(&a, before, Some(&sample), delta, tol);
                    self.cursor += 1;
                }
                if k == 0 || sample.acc_m != self.last_acc {
                    self.run_start = k;
                }
                self.last_acc = sample.acc_m;
                self.prev_source = Some(src);
                self.keep(sample);
            }
            PairRule::AngleConsecutive(delta_rad) => {
                match self.prev_source {
                    None => {
                        self.anchor = Some(sample);
                        self.accum = 0.0;
                    }
                    Some(prev) => {
                        self.accum += prev.between(&src).rotation_angle_rad();
                        if self.accum >= delta_rad
                            && let Some(a) = self.anchor
                        {
                            self.emit(&a, &sample);
                            self.accum = 0.0;
                            self.anchor = Some(sample);
                        }
                    }
                }
                self.prev_source = Some(src);
            }
        }
    }

    /// The batch's choice for a metres all-pairs start `a`: the candidate before `hi` (the first
    /// pose of its run of equal path lengths) or `hi` when strictly nearer the delta, kept within
    /// the tolerance.
    fn resolve_meters(&mut self, a: &PairSample, before: Option<u64>, hi: Option<&PairSample>, delta: f64, tol: f64) {
        let resid = |x: &PairSample| ((x.acc_m - a.acc_m) - delta).abs();
        let mut best = before.and_then(|s| self.get(s));
        if let Some(h) = hi
            && best.as_ref().is_none_or(|b| resid(h) < resid(b))
        {
            best = Some(*h);
        }
        if let Some(b) = best
            && resid(&b) <= tol
        {
            self.emit(a, &b);
        }
    }

    fn emit(&mut self, a: &PairSample, b: &PairSample) {
        self.pairs += 1;
        match &mut self.scaled {
            None => {
                let (t, r) = rpe_errors(&a.reference, &b.reference, &a.est, &b.est);
                self.translation.push(t);
                self.rotation.push(r);
            }
            Some(scaled) => {
                let a_inv = a.reference.between(&b.reference).inverse();
                let est_rel = a.est.between(&b.est);
                let e = a_inv.compose(&est_rel);
                self.rotation.push(e.rotation_angle_rad().to_degrees());
                scaled.push(&(a_inv.rotation * est_rel.translation), &a_inv.translation, self.running_scale);
            }
        }
    }

    /// Ends the matched-pair sequence: decides pending metres starts and forgets every anchor.
    fn end_segment(&mut self) {
        if let PairRule::MetersAll { delta, tol } = self.rule {
            let n = self.seq;
            while self.cursor + 1 < n {
                let i = self.cursor;
                if let Some(a) = self.get(i) {
                    self.resolve_meters(&a, Some(self.run_start.max(i + 1)), None, delta, tol);
                }
                self.cursor += 1;
            }
        }
        self.window.clear();
        self.seq = 0;
        self.anchor = None;
        self.prev_source = None;
        self.accum = 0.0;
        self.cursor = 0;
        self.run_start = 0;
        self.last_acc = 0.0;
    }

    fn translation_rmse(&self) -> Option<f64> {
        match &self.scaled {
            None => self.translation.run.stats().map(|s| s.rmse),
            Some(s) => (s.n > 0).then(|| (s.sse(self.running_scale) / s.n as f64).sqrt()),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Robustness: per-stream spline tracks and the knot merge.

/// Motion statistics of one stream, from its samples and knot states.
struct MotionAccumulator {
    knots: u64,
    speed: BinnedStats,
    rate_deg: BinnedStats,
    acceleration: BinnedStats,
    segment: Option<(i64, i64)>,
    duration_ns: i64,
    length_m: f64,
    prev_position: Option<Vector3<f64>>,
}

impl MotionAccumulator {
    fn new() -> Self {
        Self {
            knots: 0,
            speed: BinnedStats::new(),
            rate_deg: BinnedStats::new(),
            acceleration: BinnedStats::new(),
            segment: None,
            duration_ns: 0,
            length_m: 0.0,
            prev_position: None,
        }
    }

    fn sample(&mut self, ns: i64, pose: &Pose) {
        self.segment = Some(self.segment.map_or((ns, ns), |(first, _)| (first, ns)));
        if let Some(prev) = self.prev_position {
            self.length_m += (pose.translation - prev).norm();
        }
        self.prev_position = Some(pose.translation);
    }

    fn knot(&mut self, k: &KnotState) {
        self.knots += 1;
        self.speed.push(k.linear_velocity.norm());
        self.rate_deg.push(k.angular_velocity.norm().to_degrees());
        self.acceleration.push(k.linear_acceleration.norm());
    }

    fn end_segment(&mut self) {
        if let Some((first, last)) = self.segment.take() {
            self.duration_ns = self.duration_ns.saturating_add(last.saturating_sub(first));
        }
        self.prev_position = None;
    }

    fn motion(&self) -> Motion {
        let duration =
            self.duration_ns.saturating_add(self.segment.map_or(0, |(first, last)| last.saturating_sub(first)));
        let max = |s: &BinnedStats| s.run.stats().map(|s| s.max);
        Motion {
            duration_s: ns_to_s(duration),
            length_m: self.length_m,
            knots: self.knots,
            max_speed_m_per_s: max(&self.speed),
            p95_speed_m_per_s: self.speed.quantile(0.95),
            mean_speed_m_per_s: self.speed.run.stats().map(|s| s.mean),
            max_angular_rate_deg_per_s: max(&self.rate_deg),
            p95_angular_rate_deg_per_s: self.rate_deg.quantile(0.95),
            max_acceleration_m_per_s2: max(&self.acceleration),
            p95_acceleration_m_per_s2: self.acceleration.quantile(0.95),
        }
    }
}

/// One stream's sampler and spline window.
struct KnotTrack {
    sampler: KnotSampler,
    window: SplineWindow,
    /// Latest stamp given to the sampler (offset included for the estimate), across segments.
    latest_ns: Option<i64>,
    /// Largest interval between consecutive stamps given to the sampler, ns (for the fix named
    /// when the reference gives no velocity).
    max_interval_ns: i64,
    /// Last knot index queued (knot indices must increase).
    last_knot: Option<i64>,
    motion: MotionAccumulator,
}

impl KnotTrack {
    fn new(opts: &EvalOptions) -> Self {
        let r = &opts.robustness;
        Self {
            sampler: KnotSampler::new(r.knot_spacing_ns, r.knot_max_gap_ns),
            window: SplineWindow::new(r.spline, r.knot_spacing_ns, r.angular_frame),
            latest_ns: None,
            max_interval_ns: 0,
            last_knot: None,
            motion: MotionAccumulator::new(),
        }
    }

    fn reset(&mut self) {
        self.sampler.reset();
        self.window.reset();
        self.motion.end_segment();
    }
}

/// What the merge knows about how far each stream has come.
#[derive(Debug, Clone, Copy)]
struct Horizon {
    reference_ns: Option<i64>,
    estimate_ns: Option<i64>,
    reference_ended: bool,
    estimate_ended: bool,
}

enum KnotDecision {
    Both,
    ReferenceOnly,
    EstimateOnly,
}

/// Filler of unused knot-queue slots.
const NO_KNOT: KnotState = KnotState {
    knot: 0,
    linear_velocity: Vector3::new(0.0, 0.0, 0.0),
    angular_velocity: Vector3::new(0.0, 0.0, 0.0),
    linear_acceleration: Vector3::new(0.0, 0.0, 0.0),
};

/// The batch's merge of reference and estimate knot states by knot index, over bounded queues.
/// A decided knot for the tap: `(τ_j` in ns, `(d_v, d_ω)` or `None` for reference-only`)`.
type KnotOutcome = (i64, Option<(f64, f64)>);

struct KnotMerge {
    kappa: f64,
    spacing_ns: i64,
    rotate_angular: bool,
    needs_g: bool,
    g: Option<Matrix3<f64>>,
    reference: Ring<KnotState, KNOT_QUEUE>,
    estimate: Ring<KnotState, KNOT_QUEUE>,
    acc: RobustnessAccumulator,
    linear: BinnedStats,
    angular: BinnedStats,
    curve_linear: GridCounter,
    curve_angular: GridCounter,
    thresholds: Option<(Thresholds, GridCounter, GridCounter)>,
    overflow: PerStream,
    out_of_order: PerStream,
    /// Knot decisions for the health monitor: `(τ_j, (d_v, d_ω) or None for reference-only)`.
    tap: Option<Ring<KnotOutcome, DECIDED_TAP>>,
}

impl KnotMerge {
    fn new(opts: &EvalOptions) -> Self {
        Self {
            kappa: opts.robustness.kappa,
            spacing_ns: opts.robustness.knot_spacing_ns,
            rotate_angular: opts.robustness.angular_frame == AngularFrame::World,
            needs_g: opts.robustness_align == RobustnessAlign::Origin,
            g: None,
            reference: Ring::new(NO_KNOT),
            estimate: Ring::new(NO_KNOT),
            acc: RobustnessAccumulator::default(),
            linear: BinnedStats::new(),
            angular: BinnedStats::new(),
            curve_linear: GridCounter::new(0.0, CURVE_STEP, CURVE_POINTS),
            curve_angular: GridCounter::new(0.0, CURVE_STEP, CURVE_POINTS),
            thresholds: opts.thresholds.map(|th| {
                let counter = || GridCounter::new(th.start, th.step, th.count());
                (th, counter(), counter())
            }),
            overflow: PerStream::default(),
            out_of_order: PerStream::default(),
            tap: None,
        }
    }

    fn tap(&mut self, knot: i64, errors: Option<(f64, f64)>) {
        let at = knot.saturating_mul(self.spacing_ns);
        if let Some(tap) = &mut self.tap {
            if tap.is_full() {
                tap.pop_front();
            }
            let _ = tap.push_back((at, errors));
        }
    }

    /// `τ_{j+2}`: once a stream has reached it, its state of knot `j` exists or never will.
    fn decided_after(&self, knot: i64) -> i64 {
        knot.saturating_add(2).saturating_mul(self.spacing_ns)
    }

    fn rotate(&self, mut k: KnotState) -> KnotState {
        if let Some(r) = &self.g {
            k.linear_velocity = r * k.linear_velocity;
            k.linear_acceleration = r * k.linear_acceleration;
            if self.rotate_angular {
                k.angular_velocity = r * k.angular_velocity;
            }
        }
        k
    }

    fn set_g(&mut self, rotation: Matrix3<f64>) {
        if !self.needs_g || self.g.is_some() {
            return;
        }
        self.g = Some(rotation);
        let rotate_angular = self.rotate_angular;
        self.estimate.for_each_mut(|k| {
            k.linear_velocity = rotation * k.linear_velocity;
            k.linear_acceleration = rotation * k.linear_acceleration;
            if rotate_angular {
                k.angular_velocity = rotation * k.angular_velocity;
            }
        });
    }

    fn queue(&mut self, kind: StreamKind) -> &mut Ring<KnotState, KNOT_QUEUE> {
        match kind {
            StreamKind::Reference => &mut self.reference,
            StreamKind::Estimate => &mut self.estimate,
        }
    }

    /// Queues a knot state; a full queue first drains, then decides its oldest state alone.
    fn enqueue(&mut self, kind: StreamKind, state: KnotState, horizon: &Horizon) {
        let state = if kind == StreamKind::Estimate { self.rotate(state) } else { state };
        if self.queue(kind).is_full() {
            self.drain(horizon);
        }
        if self.queue(kind).is_full() && self.queue(kind).pop_front().is_some() {
            match kind {
                StreamKind::Reference => {
                    self.acc.push_reference_only();
                    self.overflow.reference += 1;
                }
                StreamKind::Estimate => {
                    self.acc.push_estimate_only();
                    self.overflow.estimate += 1;
                }
            }
        }
        let _ = self.queue(kind).push_back(state);
    }

    fn drain(&mut self, h: &Horizon) {
        if self.needs_g && self.g.is_none() {
            return; // estimate states wait for G
        }
        loop {
            let decision = match (self.reference.front(), self.estimate.front()) {
                (Some(r), Some(e)) if r.knot == e.knot => KnotDecision::Both,
                (Some(r), Some(e)) if r.knot < e.knot => KnotDecision::ReferenceOnly,
                (Some(_), Some(_)) => KnotDecision::EstimateOnly,
                (Some(r), None) => {
                    let after = self.decided_after(r.knot);
                    if h.estimate_ended || h.estimate_ns.is_some_and(|t| t >= after) {
                        KnotDecision::ReferenceOnly
                    } else {
                        break;
                    }
                }
                (None, Some(e)) => {
                    let after = self.decided_after(e.knot);
                    if h.reference_ended || h.reference_ns.is_some_and(|t| t >= after) {
                        KnotDecision::EstimateOnly
                    } else {
                        break;
                    }
                }
                (None, None) => break,
            };
            match decision {
                KnotDecision::Both => {
                    let (Some(r), Some(e)) = (self.reference.pop_front(), self.estimate.pop_front()) else { break };
                    let (dv, dw) = self.acc.push_both(&r, &e, self.kappa);
                    self.tap(r.knot, Some((dv, dw)));
                    self.linear.push(dv);
                    self.angular.push(dw);
                    self.curve_linear.push(dv);
                    self.curve_angular.push(dw);
                    if let Some((_, v, w)) = &mut self.thresholds {
                        v.push(dv);
                        w.push(dw);
                    }
                }
                KnotDecision::ReferenceOnly => {
                    if let Some(r) = self.reference.pop_front() {
                        self.tap(r.knot, None);
                    }
                    self.acc.push_reference_only();
                }
                KnotDecision::EstimateOnly => {
                    self.estimate.pop_front();
                    self.acc.push_estimate_only();
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The engine.

/// What the engine decided, for the live evaluator's health monitor
/// ([`StreamEngine::drain_decided`]).
#[derive(Debug, Clone, Copy)]
pub enum Decided {
    /// A matched pair: estimate stamp (offset applied), the estimate and the reference pose there.
    Pair {
        /// Stamp, ns.
        stamp_ns: i64,
        /// Estimate pose.
        est: Pose,
        /// Reference pose.
        reference: Pose,
    },
    /// A knot of the robustness metric.
    Knot {
        /// `τ_j`, ns.
        knot_ns: i64,
        /// `(d_v, d_ω)` when both streams have the knot; `None` for a reference-only knot.
        errors: Option<(f64, f64)>,
    },
}

/// The streaming evaluator: one instance per (reference, estimate) pair of streams. See the
/// module documentation for what is exact.
pub struct StreamEngine {
    opts: EvalOptions,
    assoc: Associator,
    ape: ApeEngine,
    rpe: RpeEngine,
    reference_track: KnotTrack,
    estimate_track: KnotTrack,
    merge: KnotMerge,
    received: PerStream,
    ignored: PerStream,
    duplicates: PerStream,
    resets: PerStream,
    last_reference_ns: Option<i64>,
    last_estimate_ns: Option<i64>,
    estimate_ended: bool,
    decided_at_reset: u64,
    /// Matched pairs for the health monitor (`None` until [`StreamEngine::enable_tap`]).
    pair_tap: Option<Ring<Matched, DECIDED_TAP>>,
}

impl StreamEngine {
    /// An engine for `opts` (the options of `posegauge eval`). Allocates every buffer now; the
    /// per-sample calls allocate nothing afterwards.
    pub fn new(opts: &EvalOptions) -> Result<Self, StreamConfigError> {
        if opts.association.method == AssociationMethod::Index {
            return Err(StreamConfigError::IndexAssociation);
        }
        if opts.robustness_align == RobustnessAlign::Se3 {
            return Err(StreamConfigError::RobustnessAlignSe3);
        }
        if opts.rpe.all_pairs && matches!(opts.rpe.unit, DeltaUnit::Degrees | DeltaUnit::Radians) {
            return Err(StreamConfigError::AllPairsAngles { unit: opts.rpe.unit.name() });
        }
        if opts.kitti {
            return Err(StreamConfigError::BatchOnly { what: "KITTI segment drift (--kitti)" });
        }
        if opts.rpg {
            return Err(StreamConfigError::BatchOnly { what: "rpg sub-trajectory errors (--rpg)" });
        }
        check_delta(&opts.rpe)?;
        for (what, ns) in [("--max-dt", opts.association.max_dt_ns), ("--max-gap", opts.association.max_gap_ns)] {
            if ns < 0 {
                return Err(StreamConfigError::NegativeTolerance { what, ns });
            }
        }
        if opts.robustness.knot_spacing_ns <= 0 {
            return Err(StreamConfigError::KnotSpacing { ns: opts.robustness.knot_spacing_ns });
        }
        if let Some(th) = &opts.thresholds {
            if !(th.start.is_finite() && th.end.is_finite() && th.step.is_finite() && th.step > 0.0) {
                return Err(StreamConfigError::InvalidThresholds { start: th.start, end: th.end, step: th.step });
            }
            if th.count() > THRESHOLD_CAPACITY {
                return Err(StreamConfigError::TooManyThresholds { count: th.count(), capacity: THRESHOLD_CAPACITY });
            }
        }
        Ok(Self {
            opts: opts.clone(),
            assoc: Associator::new(opts),
            ape: ApeEngine::new(opts),
            rpe: RpeEngine::new(opts),
            reference_track: KnotTrack::new(opts),
            estimate_track: KnotTrack::new(opts),
            merge: KnotMerge::new(opts),
            received: PerStream::default(),
            ignored: PerStream::default(),
            duplicates: PerStream::default(),
            resets: PerStream::default(),
            last_reference_ns: None,
            last_estimate_ns: None,
            estimate_ended: false,
            decided_at_reset: 0,
            pair_tap: None,
        })
    }

    /// Keeps the pairs and knots decided from now on for [`StreamEngine::drain_decided`] (the
    /// live evaluator's health monitor). Allocates the two taps now; nothing per sample.
    pub fn enable_tap(&mut self) {
        let none = Matched { stamp_ns: 0, est: Pose::IDENTITY, reference: Pose::IDENTITY };
        self.pair_tap = Some(Ring::new(none));
        self.merge.tap = Some(Ring::new((0, None)));
    }

    /// Hands over what was decided since the last call, oldest first ([`Decided`]). A tap holds
    /// [`DECIDED_TAP`] entries; older ones are dropped when it is not drained.
    pub fn drain_decided(&mut self, mut f: impl FnMut(Decided)) {
        if let Some(tap) = &mut self.pair_tap {
            while let Some(m) = tap.pop_front() {
                f(Decided::Pair { stamp_ns: m.stamp_ns, est: m.est, reference: m.reference });
            }
        }
        if let Some(tap) = &mut self.merge.tap {
            while let Some((knot_ns, errors)) = tap.pop_front() {
                f(Decided::Knot { knot_ns, errors });
            }
        }
    }

    /// The running alignment of the estimate to the reference: rotation, scale (1 without
    /// sim3/scale) and the pairs it was fitted on (identity, 1 and 0 before the first solve).
    pub fn running_alignment(&self) -> (Matrix3<f64>, f64, u64) {
        (self.ape.running.rotation, self.ape.running.scale, self.ape.running.fitted_pairs)
    }

    fn horizon(&self) -> Horizon {
        Horizon {
            reference_ns: self.reference_track.latest_ns,
            estimate_ns: self.estimate_track.latest_ns,
            reference_ended: self.assoc.ended,
            estimate_ended: self.estimate_ended,
        }
    }

    /// Whether a sample is taken; counts it as received, ignored or duplicate.
    fn accept(&mut self, kind: StreamKind, ns: i64) -> bool {
        let (ended, last, received, ignored, duplicates) = match kind {
            StreamKind::Reference => (
                self.assoc.ended,
                &mut self.last_reference_ns,
                &mut self.received.reference,
                &mut self.ignored.reference,
                &mut self.duplicates.reference,
            ),
            StreamKind::Estimate => (
                self.estimate_ended,
                &mut self.last_estimate_ns,
                &mut self.received.estimate,
                &mut self.ignored.estimate,
                &mut self.duplicates.estimate,
            ),
        };
        *received += 1;
        if ended || last.is_some_and(|l| ns < l) {
            *ignored += 1;
            return false;
        }
        if *last == Some(ns) {
            *duplicates += 1;
        }
        *last = Some(ns);
        true
    }

    /// Feeds one knot sample to a stream's spline track and queues the states it completes.
    fn push_knots(&mut self, kind: StreamKind, ns: i64, pose: &Pose) {
        let horizon = self.horizon();
        let iso = isometry_from_pose(pose);
        let track = match kind {
            StreamKind::Reference => &mut self.reference_track,
            StreamKind::Estimate => &mut self.estimate_track,
        };
        let merge = &mut self.merge;
        let KnotTrack { sampler, window, last_knot, motion, .. } = track;
        sampler.push(ns, &iso, |j, control| {
            if let Some(state) = window.push(j, control) {
                motion.knot(&state);
                if last_knot.is_some_and(|k| state.knot <= k) {
                    match kind {
                        StreamKind::Reference => merge.out_of_order.reference += 1,
                        StreamKind::Estimate => merge.out_of_order.estimate += 1,
                    }
                    return;
                }
                *last_knot = Some(state.knot);
                merge.enqueue(kind, state, &horizon);
            }
        });
        if let Some(l) = track.latest_ns {
            track.max_interval_ns = track.max_interval_ns.max(ns.saturating_sub(l));
        }
        track.latest_ns = Some(track.latest_ns.map_or(ns, |l| l.max(ns)));
        let horizon = self.horizon();
        self.merge.drain(&horizon);
    }

    /// One reference sample (`world_from_body` at `stamp_ns`), in non-decreasing stamp order.
    pub fn push_reference(&mut self, stamp_ns: i64, pose: &Pose) {
        if !self.accept(StreamKind::Reference, stamp_ns) {
            return;
        }
        self.assoc.push_reference(stamp_ns, pose);
        self.decide(false);
        self.reference_track.motion.sample(stamp_ns, pose);
        self.push_knots(StreamKind::Reference, stamp_ns, pose);
    }

    /// One estimate sample, in non-decreasing stamp order (the offset is applied here).
    pub fn push_estimate(&mut self, stamp_ns: i64, pose: &Pose) {
        if !self.accept(StreamKind::Estimate, stamp_ns) {
            return;
        }
        self.assoc.push_estimate(stamp_ns, pose);
        self.decide(false);
        self.estimate_track.motion.sample(stamp_ns, pose);
        let shifted = stamp_ns.saturating_add(self.opts.association.t_offset_ns);
        self.push_knots(StreamKind::Estimate, shifted, pose);
    }

    /// The reference has no more samples: decides every pending estimate.
    pub fn end_reference(&mut self) {
        self.assoc.ended = true;
        self.decide(false);
        let horizon = self.horizon();
        self.merge.drain(&horizon);
    }

    /// The estimate has no more samples.
    pub fn end_estimate(&mut self) {
        self.estimate_ended = true;
        let horizon = self.horizon();
        self.merge.drain(&horizon);
    }

    /// The producer of `kind` restarted or its clock jumped: pending estimates are decided with the
    /// reference received so far, RPE pairs restart (no pair spans a reset), and that stream's
    /// sampler, spline window (and, for the reference, association window) start a new segment.
    /// Knot states keep increasing knot indices across segments; one that goes back is dropped
    /// and counted. Calling it after [`StreamEngine::end_reference`] / `end_estimate` reopens the
    /// stream.
    pub fn reset(&mut self, kind: StreamKind) {
        let pending = self.assoc.pending.len() as u64;
        self.decide(true);
        self.decided_at_reset += pending.saturating_sub(self.assoc.pending.len() as u64);
        self.rpe.end_segment();
        match kind {
            StreamKind::Reference => {
                self.assoc.reset_reference();
                self.reference_track.reset();
                self.last_reference_ns = None;
                self.resets.reference += 1;
            }
            StreamKind::Estimate => {
                self.estimate_track.reset();
                self.estimate_ended = false;
                self.last_estimate_ns = None;
                self.resets.estimate += 1;
            }
        }
        let horizon = self.horizon();
        self.merge.drain(&horizon);
    }

    fn decide(&mut self, force: bool) {
        while let Some(decision) = self.assoc.decide_next(force) {
            if let Decision::Matched(m) = decision {
                if self.ape.first_pair.is_none() && self.merge.needs_g {
                    self.merge.set_g(origin_alignment(&m.est, &m.reference).rotation);
                    let horizon = self.horizon();
                    self.merge.drain(&horizon);
                }
                self.ape.push(&m);
                self.rpe.push(&m, self.ape.running.scale);
                if let Some(tap) = &mut self.pair_tap {
                    if tap.is_full() {
                        tap.pop_front();
                    }
                    let _ = tap.push_back(m);
                }
            }
        }
    }

    /// The live numbers: O(1), allocation-free.
    pub fn snapshot(&self) -> LiveMetrics {
        let value = self.merge.acc.value();
        LiveMetrics {
            reference_received: self.received.reference,
            estimate_received: self.received.estimate,
            matched: self.assoc.matched,
            unmatched: self.assoc.unmatched_total(),
            pending_estimates: self.assoc.pending.len() as u64,
            ate_rmse_m: self.ape.current_rmse(),
            rpe_pairs: self.rpe.pairs,
            rpe_translation_rmse_m: self.rpe.translation_rmse(),
            rpe_rotation_rmse_deg: self.rpe.rotation.run.stats().map(|s| s.rmse),
            r_p: value.map(|v| v.0),
            r_r: value.map(|v| v.1),
            reference_knots: self.merge.acc.reference_samples,
            matched_knots: self.merge.acc.matched_samples,
            unverifiable_estimate_knots: self.merge.acc.unverifiable_estimate_samples,
            lost: LostCounts {
                reference_window_overflow: self.assoc.reference_overflow,
                estimate_pending_overflow: self.assoc.dropped_pending,
                estimates_lost_to_reference_window: self.assoc.lost_to_window,
                knot_queue_overflow: self.merge.overflow.reference + self.merge.overflow.estimate,
                rpe_starts_lost_to_window: self.rpe.starts_lost,
                rpe_scaled_pairs_online: self.rpe.scaled.as_ref().map_or(0, |s| s.online.count()),
                ignored_samples: self.ignored.reference + self.ignored.estimate,
            },
            resets: self.resets,
        }
    }

    /// Ends both streams and returns the report (schema of `posegauge eval`, with the `stream`
    /// section). Never fails: what cannot be computed is `null` with the reason in
    /// `stream.notes`.
    pub fn finish(mut self) -> Report {
        self.end_reference();
        self.end_estimate();
        self.rpe.end_segment();
        self.reference_track.motion.end_segment();
        self.estimate_track.motion.end_segment();
        let mut notes = Vec::new();
        let mut exact: Vec<&'static str> = vec![
            "association.matched",
            "association.unmatched_by_reason",
            "alignment",
            "ape.translation_sse_closed_form",
            "rpe.rotation_deg.rmse",
            "rpe.rotation_deg.mean",
            "rpe.rotation_deg.std",
            "rpe.rotation_deg.min",
            "rpe.rotation_deg.max",
            "rpe.rotation_deg.sse",
            "rpe.rotation_deg.count",
            "robustness.r_p",
            "robustness.r_r",
            "robustness.reference_samples",
            "robustness.matched_samples",
            "robustness.unverifiable_estimate_samples",
            "robustness.curve",
            "robustness.linear_error_m_per_s (but the median)",
            "robustness.angular_error_rad_per_s (but the median)",
            "motion.*.duration_s",
            "motion.*.length_m",
            "motion.*.knots",
            "motion.*.max_*",
            "motion.*.mean_speed_m_per_s",
        ];
        let mut online: Vec<&'static str> = Vec::new();
        let mut binned: Vec<&'static str> = vec![
            "rpe.rotation_deg.median",
            "robustness.linear_error_m_per_s.median",
            "robustness.angular_error_rad_per_s.median",
            "motion.*.p95_*",
        ];

        // Alignment and APE.
        let a = &self.assoc;
        let (alignment, ape) = match self.ape.final_alignment() {
            Ok((alignment, fitted_sse)) => {
                let all_fitted = self.ape.n_to_align.is_none_or(|n| n >= a.matched);
                let result = self.ape.finish(&alignment, fitted_sse);
                if result.all_final {
                    exact.push("ape (every statistic, median included: every error under the final alignment)");
                } else {
                    binned.extend(["ape.translation_m.median", "ape.rotation_deg.median"]);
                    let early = self.ape.translation.run.count();
                    if self.ape.fitted() {
                        exact.extend(["ape.translation_m.rmse", "ape.translation_m.sse", "ape.translation_m.count"]);
                        online.extend(["ape.translation_m.mean", "ape.translation_m.std", "ape.translation_m.min"]);
                        online.extend(["ape.translation_m.max", "ape.rotation_deg (but the count)"]);
                        notes.push(format!(
                            "APE: {early} of {} errors were taken under the running alignment when they left the deferred buffer ({APE_DEFERRED_PAIRS} pairs), the rest under the final one",
                            a.matched
                        ));
                    } else {
                        exact.push("ape (but the medians: the running alignment is the final one)");
                    }
                }
                let ape = ApeSection {
                    translation_m: result.translation,
                    rotation_deg: result.rotation,
                    translation_sse_closed_form: if self.ape.fitted() && all_fitted { fitted_sse } else { None },
                };
                (alignment, ape)
            }
            Err(why) => {
                notes.push(format!("no alignment, so no APE: {why}"));
                let ape = ApeSection { translation_m: None, rotation_deg: None, translation_sse_closed_form: None };
                (Alignment::identity(self.opts.align), ape)
            }
        };

        // RPE.
        let rpe_translation = match &self.rpe.scaled {
            None => self.rpe.translation.stats(),
            Some(scaled) if alignment.fitted_pairs > 0 => {
                if scaled.online.count() > 0 {
                    online.extend(["rpe.translation_m.mean", "rpe.translation_m.std", "rpe.translation_m.min"]);
                    online.push("rpe.translation_m.max");
                    notes.push(format!(
                        "{} of {} RPE pairs left the scaled-pair buffer ({RPE_SCALED_PAIRS}): their translation errors are under the running scale; rmse and sse are exact, the median is not reported",
                        scaled.online.count(),
                        scaled.n
                    ));
                }
                scaled.stats(alignment.scale)
            }
            Some(_) => {
                notes.push("no RPE translation: a scaled alignment is needed and there is none".into());
                None
            }
        };
        let scaled_exact = self.rpe.scaled.as_ref().is_some_and(|s| s.online.count() == 0);
        if scaled_exact {
            exact.push("rpe.translation_m (median included: every pair kept for the final scale)");
        } else {
            exact.extend(["rpe.translation_m.rmse", "rpe.translation_m.sse", "rpe.translation_m.count"]);
            if self.rpe.scaled.is_none() {
                exact.extend(["rpe.translation_m.mean", "rpe.translation_m.std", "rpe.translation_m.min"]);
                exact.push("rpe.translation_m.max");
                binned.push("rpe.translation_m.median");
            }
        }
        if matches!(self.opts.rpe.unit, DeltaUnit::Meters | DeltaUnit::Degrees | DeltaUnit::Radians)
            && !self.opts.pairs_from_reference
        {
            notes.push(
                "RPE pairs by path length or angle are chosen on the unaligned estimate: the batch's aligned path up to rounding for rigid alignments; for sim3/scale the batch measures the scaled path"
                    .into(),
            );
        }
        if self.rpe.exceeds_window {
            notes.push(format!(
                "the RPE delta spans more matched pairs than the RPE window ({RPE_WINDOW}): {} starts could not form their pair",
                self.rpe.starts_lost
            ));
        }
        let rpe = RpeSection {
            delta: self.opts.rpe.delta,
            delta_unit: self.opts.rpe.unit,
            all_pairs: self.opts.rpe.all_pairs,
            pairs_from: if self.opts.pairs_from_reference { "reference" } else { "estimate" },
            translation_m: rpe_translation,
            rotation_deg: self.rpe.rotation.stats(),
        };

        // Robustness.
        let (robustness, robustness_not_computed) = match self.robustness_section(&mut notes) {
            Ok(section) => (Some(section), None),
            Err(why) => (None, Some(why)),
        };
        let mut warnings = Vec::new();
        let robustness = robustness.map(|mut r| {
            r.frame_warning = self.frame_warning();
            if let Some(fw) = &r.frame_warning {
                warnings.push(Hint { code: "robustness_frames_apart", message: fw.message.clone() });
            }
            r
        });
        if self.opts.thresholds.is_some() {
            exact.push("robustness.r_p/r_r discrete sum (exact counters on the threshold grid)");
        }

        // Association.
        let reference_poses = self.received.reference - self.ignored.reference;
        let estimate_poses = self.received.estimate - self.ignored.estimate;
        if a.method == AssociationMethod::Nearest && estimate_poses > reference_poses {
            notes.push(format!(
                "the estimate has more samples ({estimate_poses}) than the reference ({reference_poses}): evo's rule (and posegauge eval) would walk the reference, the stream walked the estimate, so the pairs may differ"
            ));
        }
        if a.lost_to_window + a.dropped_pending + a.reference_overflow > 0 {
            notes.push(format!(
                "bounded buffers: {} reference samples left the window ({REFERENCE_WINDOW}), {} estimates lost their reference candidate, {} estimates dropped from the pending buffer ({ESTIMATE_PENDING})",
                a.reference_overflow, a.lost_to_window, a.dropped_pending
            ));
        }
        if a.matched == 0 {
            notes.push(
                EvalError::NoMatches(format!(
                    "{} before the reference, {} after it, {} in reference gaps, {} with no reference pose within max-dt, {} lost to buffers",
                    a.unmatched.before_reference,
                    a.unmatched.after_reference,
                    a.unmatched.reference_gap,
                    a.unmatched.no_reference_within_max_dt,
                    a.lost_to_window + a.dropped_pending
                ))
                .to_string(),
            );
        }
        let association = AssociationSection {
            method: a.method,
            max_dt_s: ns_to_s(self.opts.association.max_dt_ns),
            max_gap_s: ns_to_s(self.opts.association.max_gap_ns),
            t_offset_s: ns_to_s(self.opts.association.t_offset_ns),
            t_start_s: None,
            t_end_s: None,
            reference_poses,
            estimate_poses,
            matched: a.matched,
            unmatched: a.unmatched_total(),
            unmatched_by_reason: a.unmatched,
            walked: "estimate",
        };
        let stream = StreamSection {
            transport: None,
            complete: None,
            coverage: None,
            walked: "estimate",
            walk_note: "batch (evo) walks the shorter trajectory; with an estimate sparser than its reference both give the same pairs",
            received: self.received,
            ignored: self.ignored,
            duplicate_stamps: self.duplicates,
            matched: a.matched,
            unmatched_by_reason: StreamUnmatched {
                before_reference: a.unmatched.before_reference,
                after_reference: a.unmatched.after_reference,
                reference_gap: a.unmatched.reference_gap,
                no_reference_within_max_dt: a.unmatched.no_reference_within_max_dt,
                lost_to_reference_window: a.lost_to_window,
                dropped_pending_overflow: a.dropped_pending,
            },
            decided_at_reset: self.decided_at_reset,
            max_pending_estimates: a.max_pending,
            max_reference_window: a.max_window,
            overflow: StreamOverflow {
                reference_window: a.reference_overflow,
                estimate_pending: a.dropped_pending,
                knot_queue: self.merge.overflow,
                rpe_starts_lost_to_window: self.rpe.starts_lost,
                rpe_scaled_pairs_online: self.rpe.scaled.as_ref().map_or(0, |s| s.online.count()),
            },
            rpe_delta_exceeds_window: self.rpe.exceeds_window,
            knots_out_of_order: self.merge.out_of_order,
            resets: self.resets,
            capacities: StreamCapacities {
                reference_window: REFERENCE_WINDOW as u64,
                estimate_pending: ESTIMATE_PENDING as u64,
                rpe_window: RPE_WINDOW as u64,
                rpe_scaled_pairs: RPE_SCALED_PAIRS as u64,
                knot_queue: KNOT_QUEUE as u64,
                align_refresh_pairs: ALIGN_REFRESH,
                histogram_relative_bin_width: f64::powi(2.0, -(HISTOGRAM_BITS_PER_OCTAVE as i32)),
            },
            exact,
            online,
            binned,
            notes,
        };
        let no_input = || InputCounts {
            quaternion_norm_warnings: 0,
            max_quaternion_norm_error: 0.0,
            duplicate_stamps: Vec::new(),
            sorted: false,
        };
        Report {
            schema: SCHEMA,
            run: RunSection::default(),
            association,
            alignment,
            ape,
            rpe,
            kitti: None,
            rpg: None,
            robustness,
            motion: Some(MotionSection {
                reference: self.reference_track.motion.motion(),
                estimate: self.estimate_track.motion.motion(),
            }),
            input: InputSection { reference: no_input(), estimate: no_input() },
            stream: Some(stream),
            robustness_not_computed,
            warnings,
        }
    }

    /// With `--robustness-align none`: the running alignment's rotation beyond
    /// [`crate::eval::FRAME_WARN_ROTATION_DEG`] (the stream has no translation bound: its running
    /// alignment keeps none).
    fn frame_warning(&self) -> Option<FrameWarning> {
        if self.opts.robustness_align != RobustnessAlign::None {
            return None;
        }
        let (rotation, _, fitted) = self.running_alignment();
        if fitted == 0 {
            return None;
        }
        let rotation_deg = posegauge_shared::pose::rotation_angle_rad(&rotation).to_degrees();
        (rotation_deg > crate::eval::FRAME_WARN_ROTATION_DEG).then(|| FrameWarning {
            rotation_deg,
            translation_m: None,
            message: format!(
                "the estimate's world frame is rotated {rotation_deg:.1} deg from the reference's (running alignment, {fitted} pairs), and robustness compares world-frame velocities unaligned (--robustness-align none): R_p and R_r measure the frame difference too; use --robustness-align origin unless the estimate is meant to be in the reference frame"
            ),
        })
    }

    fn robustness_section(&self, notes: &mut Vec<String>) -> Result<RobustnessSection, RobustnessNotComputed> {
        let m = &self.merge;
        let r = &self.opts.robustness;
        if m.needs_g && m.g.is_none() {
            let why = "--robustness-align origin needs a matched pair, and there is none";
            notes.push(format!("no robustness: {why}"));
            return Err(RobustnessNotComputed::new(why, None));
        }
        let Some((closed_p, closed_r)) = m.acc.value() else {
            let why = EvalError::NoReferenceVelocity {
                spacing_s: ns_to_s(r.knot_spacing_ns),
                gap_s: ns_to_s(r.knot_max_gap_ns),
            };
            notes.push(format!("no robustness: {why}"));
            let largest = self.reference_track.max_interval_ns;
            if largest == 0 {
                return Err(RobustnessNotComputed::new(
                    format!("{why}; no reference sample arrived after the first"),
                    None,
                ));
            }
            let gap = crate::eval::tidy_ceil_s(ns_to_s(largest)).max(ns_to_s(r.knot_max_gap_ns));
            return Err(RobustnessNotComputed::new(
                format!("{why}, and the reference's samples were up to {} s apart", ns_to_s(largest)),
                Some(format!(
                    "--knot-spacing {} --knot-max-gap {gap} bridge its largest sample interval (with at least 4 knots in its duration)",
                    ns_to_s(r.knot_spacing_ns)
                )),
            ));
        };
        let (e, g) = (m.acc.matched_samples, m.acc.reference_samples);
        let (r_p, r_r) = match &m.thresholds {
            None => (closed_p, closed_r),
            Some((th, v, w)) => {
                let auc = |counter: &GridCounter| {
                    let mut f = counter.f_scores(e, g);
                    discrete_auc_with(r.kappa, th, |_, _| f.next().unwrap_or(0.0))
                };
                (auc(v), auc(w))
            }
        };
        let tau: Vec<f64> = (0..CURVE_POINTS).map(|k| k as f64 * CURVE_STEP).collect();
        let curve = Curve {
            x: tau.iter().map(|t| (-r.kappa * t).exp()).collect(),
            f_p: m.curve_linear.f_scores(e, g).collect(),
            f_r: m.curve_angular.f_scores(e, g).collect(),
            tau,
        };
        Ok(RobustnessSection {
            r_p,
            r_r,
            method: if self.opts.thresholds.is_some() { "discrete" } else { "closed_form" },
            thresholds: self.opts.thresholds,
            reference_samples: g,
            estimate_samples: e + m.acc.unverifiable_estimate_samples,
            matched_samples: e,
            unverifiable_estimate_samples: m.acc.unverifiable_estimate_samples,
            knot_spacing_s: ns_to_s(r.knot_spacing_ns),
            knot_max_gap_s: ns_to_s(r.knot_max_gap_ns),
            spline: r.spline.into(),
            angular_frame: r.angular_frame,
            align: self.opts.robustness_align,
            kappa: r.kappa,
            linear_error_m_per_s: m.linear.stats(),
            angular_error_rad_per_s: m.angular.stats(),
            curve,
            frame_warning: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::associate::AssociationOptions;
    use crate::eval::evaluate;
    use crate::relative::PairOptions;
    use nalgebra::UnitQuaternion;
    use posegauge_shared::Trajectory;

    const MS: i64 = 1_000_000;

    fn options() -> EvalOptions {
        EvalOptions::default()
    }

    /// A helix with a turning, rolling body at time `t` (s), optionally perturbed by `noise`.
    fn helix(t: f64, noise: f64, k: u64) -> Pose {
        let wobble = |s: u64| ((k.wrapping_mul(2654435761).wrapping_add(s) % 1000) as f64 / 1000.0 - 0.5) * noise;
        let p = Vector3::new(3.0 * (0.3 * t).cos() + wobble(1), 3.0 * (0.3 * t).sin() + wobble(2), 0.2 * t + wobble(3));
        let q = UnitQuaternion::from_euler_angles(0.1 * (0.7 * t).sin() + wobble(4), wobble(5), 0.3 * t + wobble(6));
        Pose::from_unit_quaternion(p, &q)
    }

    fn trajectory(stamps: &[i64], pose: impl Fn(i64, u64) -> Pose) -> Trajectory {
        Trajectory {
            stamps_ns: Some(stamps.to_vec()),
            poses: stamps.iter().zip(0u64..).map(|(&t, k)| pose(t, k)).collect(),
            lines: (1..=stamps.len() as u64).collect(),
            input: Default::default(),
        }
    }

    /// A 100 Hz reference and a noisy 20 Hz estimate 1 ms off, over `seconds`.
    fn synthetic(seconds: i64) -> (Trajectory, Trajectory) {
        let rs: Vec<i64> = (0..seconds * 100).map(|k| k * 10 * MS).collect();
        let es: Vec<i64> = (0..seconds * 20).map(|k| k * 50 * MS + MS).collect();
        let reference = trajectory(&rs, |t, _| helix(t as f64 * 1e-9, 0.0, 0));
        let est = trajectory(&es, |t, k| helix(t as f64 * 1e-9, 0.02, k));
        (reference, est)
    }

    /// Pushes both trajectories in stamp order (the reference first on ties).
    fn run(engine: &mut StreamEngine, reference: &Trajectory, est: &Trajectory) {
        let (rs, es) = (reference.stamps_ns.as_deref().unwrap(), est.stamps_ns.as_deref().unwrap());
        let (mut i, mut j) = (0, 0);
        while i < rs.len() || j < es.len() {
            if j >= es.len() || (i < rs.len() && rs[i] <= es[j]) {
                engine.push_reference(rs[i], &reference.poses[i]);
                i += 1;
            } else {
                engine.push_estimate(es[j], &est.poses[j]);
                j += 1;
            }
        }
    }

    fn streamed(reference: &Trajectory, est: &Trajectory, opts: &EvalOptions) -> Report {
        let mut engine = StreamEngine::new(opts).unwrap();
        run(&mut engine, reference, est);
        engine.finish()
    }

    fn rel(a: f64, b: f64) -> f64 {
        if a == b { 0.0 } else { (a - b).abs() / b.abs().max(1e-300) }
    }

    fn assert_stats_close(what: &str, a: &Option<ErrorStats>, b: &Option<ErrorStats>, tol: f64) {
        let (a, b) = (
            a.unwrap_or_else(|| panic!("{what}: stream has none")),
            b.unwrap_or_else(|| panic!("{what}: batch has none")),
        );
        assert_eq!(a.count, b.count, "{what}: count");
        for (f, x, y) in [
            ("rmse", a.rmse, b.rmse),
            ("mean", a.mean, b.mean),
            ("std", a.std, b.std),
            ("min", a.min, b.min),
            ("max", a.max, b.max),
            ("sse", a.sse, b.sse),
        ] {
            assert!(rel(x, y) <= tol, "{what}.{f}: {x:e} vs batch {y:e}");
        }
    }

    #[test]
    fn every_stream_pair_rule_chooses_the_batch_pairs_from_either_trajectory() {
        let (reference, est) = synthetic(60);
        let rules = [
            (1.0, DeltaUnit::Frames, false),
            (7.0, DeltaUnit::Frames, false),
            (7.0, DeltaUnit::Frames, true),
            (0.5, DeltaUnit::Seconds, false),
            (1.25, DeltaUnit::Seconds, true),
            (0.8, DeltaUnit::Meters, false),
            (0.8, DeltaUnit::Meters, true),
            (12.0, DeltaUnit::Degrees, false),
            (0.2, DeltaUnit::Radians, false),
        ];
        for (delta, unit, all_pairs) in rules {
            for from_reference in [false, true] {
                for align in [AlignMethod::None, AlignMethod::Se3, AlignMethod::Sim3] {
                    if align == AlignMethod::Sim3
                        && !from_reference
                        && !matches!(unit, DeltaUnit::Frames | DeltaUnit::Seconds)
                    {
                        continue; // the batch measures the scaled path: a documented difference
                    }
                    let opts = EvalOptions {
                        align,
                        rpe: PairOptions { delta, unit, all_pairs },
                        pairs_from_reference: from_reference,
                        ..options()
                    };
                    let what = format!("{delta} {unit:?} all={all_pairs} from_reference={from_reference} {align:?}");
                    let batch = evaluate(&reference, &est, &opts).unwrap();
                    let s = streamed(&reference, &est, &opts);
                    assert!(batch.rpe.translation_m.is_some_and(|t| t.count > 5), "{what}: too few pairs to test");
                    assert_stats_close(
                        &format!("{what} translation"),
                        &s.rpe.translation_m,
                        &batch.rpe.translation_m,
                        1e-9,
                    );
                    assert_stats_close(&format!("{what} rotation"), &s.rpe.rotation_deg, &batch.rpe.rotation_deg, 1e-9);
                }
            }
        }
    }

    #[test]
    fn a_scaled_rpe_error_is_not_the_scale_times_the_unscaled_error() {
        // Estimate at half scale: the batch's sim3 RPE is ‖c·t_B − t_A‖-like, and the stream gets it
        // exactly, whereas c times the unscaled error is far off.
        let (reference, est) = synthetic(30);
        let half = Trajectory {
            poses: est.poses.iter().map(|p| Pose { translation: p.translation * 0.5, ..*p }).collect(),
            ..est.clone()
        };
        let opts = EvalOptions { align: AlignMethod::Sim3, ..options() };
        let batch = evaluate(&reference, &half, &opts).unwrap();
        let s = streamed(&reference, &half, &opts);
        assert_stats_close("sim3 rpe", &s.rpe.translation_m, &batch.rpe.translation_m, 1e-9);
        let (m, bm) = (s.rpe.translation_m.unwrap().median.unwrap(), batch.rpe.translation_m.unwrap().median.unwrap());
        assert!(rel(m, bm) < 1e-12, "every pair kept: the exact median, {m} vs {bm}");
        let unscaled = evaluate(&reference, &half, &EvalOptions { align: AlignMethod::Se3, ..options() }).unwrap();
        let c = batch.alignment.scale;
        let naive = c * unscaled.rpe.translation_m.unwrap().rmse;
        assert!(rel(naive, batch.rpe.translation_m.unwrap().rmse) > 0.1, "c·rmse {naive} happens to be right");
    }

    #[test]
    fn a_stream_longer_than_the_deferred_ape_buffer_gets_exact_ate_and_close_online_statistics() {
        // Four times the buffer: 16384 pairs on a 3 m helix climbing 164 m, errors about 1 cm.
        let (reference, est) = synthetic(4 * APE_DEFERRED_PAIRS as i64 / 20);
        let opts = options();
        let batch = evaluate(&reference, &est, &opts).unwrap();
        let s = streamed(&reference, &est, &opts);
        let (a, b) = (s.ape.translation_m.unwrap(), batch.ape.translation_m.unwrap());
        assert_eq!(a.count, b.count);
        assert!(rel(a.rmse, b.rmse) < 1e-12 && rel(a.sse, b.sse) < 1e-12, "{} vs {}", a.rmse, b.rmse);
        // The Umeyama closed form alone has lost digits by now; the residual sums have not.
        let closed = batch.ape.translation_sse_closed_form.unwrap();
        assert!(rel(closed, b.sse) > 1e-8, "the closed form is still exact here: {closed} vs {}", b.sse);
        for (what, x, y, tol) in
            [("mean", a.mean, b.mean, 1e-4), ("std", a.std, b.std, 1e-4), ("max", a.max, b.max, 1e-3)]
        {
            assert!(rel(x, y) < tol, "online {what} {x} vs batch {y}");
        }
        let half_bin = f64::powi(2.0, -(HISTOGRAM_BITS_PER_OCTAVE as i32) - 1);
        assert!(rel(a.median.unwrap(), b.median.unwrap()) < half_bin + 1e-3);
        let st = s.stream.unwrap();
        assert!(st.online.contains(&"ape.translation_m.mean") && st.binned.contains(&"ape.translation_m.median"));
        assert!(st.notes.iter().any(|n| n.contains("deferred buffer")), "{:?}", st.notes);
    }

    #[test]
    fn interpolated_association_matches_the_batch_with_duplicate_and_missing_reference_stamps() {
        let mut rs: Vec<i64> = (0..3000).map(|k| k * 10 * MS).collect();
        rs.retain(|t| !(5_000 * MS..5_500 * MS).contains(t)); // a 0.51 s gap
        rs.insert(100, rs[100]); // a duplicate stamp with another pose
        let reference = trajectory(&rs, |t, k| helix(t as f64 * 1e-9, if k == 101 { 0.3 } else { 0.0 }, k));
        let es: Vec<i64> = (0..700).map(|k| k * 43 * MS - 200 * MS).collect();
        let est = trajectory(&es, |t, k| helix(t as f64 * 1e-9, 0.01, k));
        for offset in [0, 7 * MS] {
            let opts = EvalOptions {
                association: AssociationOptions {
                    method: AssociationMethod::Interpolate,
                    t_offset_ns: offset,
                    ..AssociationOptions::default()
                },
                ..options()
            };
            let batch = evaluate(&reference, &est, &opts).unwrap();
            let s = streamed(&reference, &est, &opts);
            assert_eq!(s.association.matched, batch.association.matched);
            assert_eq!(s.association.unmatched_by_reason, batch.association.unmatched_by_reason);
            assert!(
                batch.association.unmatched_by_reason.reference_gap > 0
                    && batch.association.unmatched_by_reason.before_reference > 0
            );
            assert_eq!(s.alignment, batch.alignment);
            assert_stats_close("rpe", &s.rpe.translation_m, &batch.rpe.translation_m, 1e-9);
        }
    }

    #[test]
    fn a_reference_running_far_ahead_of_the_window_is_counted_not_a_panic() {
        let (reference, est) = synthetic(3 * REFERENCE_WINDOW as i64 / 100);
        let mut engine = StreamEngine::new(&options()).unwrap();
        for (t, p) in reference.stamps_ns.as_ref().unwrap().iter().zip(&reference.poses) {
            engine.push_reference(*t, p);
        }
        for (t, p) in est.stamps_ns.as_ref().unwrap().iter().zip(&est.poses) {
            engine.push_estimate(*t, p);
        }
        let live = engine.snapshot();
        let overflow = (reference.len() - REFERENCE_WINDOW) as u64;
        assert_eq!(live.lost.reference_window_overflow, overflow);
        assert!(live.lost.estimates_lost_to_reference_window > 0);
        let r = engine.finish();
        let st = r.stream.as_ref().unwrap();
        assert_eq!(st.overflow.reference_window, overflow);
        // Every estimate older than the window lost its candidates; the rest still match.
        let lost = st.unmatched_by_reason.lost_to_reference_window;
        assert!(lost > 0 && r.association.matched > 0);
        assert_eq!(r.association.matched + r.association.unmatched, r.association.estimate_poses);
        assert!(st.notes.iter().any(|n| n.contains("left the window")), "{:?}", st.notes);
    }

    #[test]
    fn an_estimate_running_far_ahead_of_the_pending_buffer_is_counted_not_a_panic() {
        let (reference, est) = synthetic(2 * ESTIMATE_PENDING as i64 / 20);
        let mut engine = StreamEngine::new(&options()).unwrap();
        for (t, p) in est.stamps_ns.as_ref().unwrap().iter().zip(&est.poses) {
            engine.push_estimate(*t, p);
        }
        assert_eq!(engine.snapshot().pending_estimates, ESTIMATE_PENDING as u64);
        run(&mut engine, &reference, &Trajectory { stamps_ns: Some(Vec::new()), ..Trajectory::default() });
        let r = engine.finish();
        let st = r.stream.as_ref().unwrap();
        assert_eq!(st.unmatched_by_reason.dropped_pending_overflow, est.len() as u64 - ESTIMATE_PENDING as u64);
        assert_eq!(r.association.matched, ESTIMATE_PENDING as u64);
    }

    #[test]
    fn an_rpe_delta_longer_than_the_window_is_reported_not_silently_dropped() {
        let (reference, est) = synthetic(150); // 3000 matched pairs
        let delta = RPE_WINDOW as f64 + 10.0;
        let opts = EvalOptions { rpe: PairOptions { delta, unit: DeltaUnit::Frames, all_pairs: true }, ..options() };
        let r = streamed(&reference, &est, &opts);
        let st = r.stream.as_ref().unwrap();
        assert!(st.rpe_delta_exceeds_window);
        assert_eq!(st.overflow.rpe_starts_lost_to_window, r.association.matched - delta as u64);
        assert!(r.rpe.translation_m.is_none());
        assert!(st.notes.iter().any(|n| n.contains("RPE window")), "{:?}", st.notes);
        // Seconds: a delta spanning more pairs than the window also loses its starts, counted.
        let opts =
            EvalOptions { rpe: PairOptions { delta: 120.0, unit: DeltaUnit::Seconds, all_pairs: true }, ..options() };
        let r = streamed(&reference, &est, &opts);
        let st = r.stream.as_ref().unwrap();
        assert!(st.rpe_delta_exceeds_window && st.overflow.rpe_starts_lost_to_window > 0);
        // A consecutive delta needs only its anchor: no window, no loss.
        let opts = EvalOptions { rpe: PairOptions { delta, unit: DeltaUnit::Frames, all_pairs: false }, ..options() };
        let r = streamed(&reference, &est, &opts);
        assert_eq!(r.rpe.translation_m.unwrap().count, 1);
        assert!(!r.stream.unwrap().rpe_delta_exceeds_window);
    }

    #[test]
    fn no_rpe_pair_spans_a_reset_and_the_reset_is_counted() {
        let (reference, est) = synthetic(20);
        let split = |t: &Trajectory, from: i64, to: i64| {
            let keep: Vec<usize> =
                (0..t.len()).filter(|&i| (from..to).contains(&t.stamps_ns.as_ref().unwrap()[i])).collect();
            trajectory(&keep.iter().map(|&i| t.stamps_ns.as_ref().unwrap()[i]).collect::<Vec<_>>(), |_, k| {
                t.poses[keep[k as usize]]
            })
        };
        let opts = EvalOptions { align: AlignMethod::None, ..options() };
        for kind in [StreamKind::Estimate, StreamKind::Reference] {
            let mut engine = StreamEngine::new(&opts).unwrap();
            let (r1, e1) = (split(&reference, 0, 10_000 * MS), split(&est, 0, 10_000 * MS));
            let (r2, e2) = (split(&reference, 10_000 * MS, i64::MAX), split(&est, 10_000 * MS, i64::MAX));
            run(&mut engine, &r1, &e1);
            engine.reset(kind);
            run(&mut engine, &r2, &e2);
            let live = engine.snapshot();
            let r = engine.finish();
            let b1 = evaluate(&r1, &e1, &opts).unwrap().rpe.translation_m.unwrap();
            let b2 = evaluate(&r2, &e2, &opts).unwrap().rpe.translation_m.unwrap();
            let s = r.rpe.translation_m.unwrap();
            assert_eq!(
                s.count,
                b1.count + b2.count,
                "{kind:?}: one pair per segment boundary fewer than without the reset"
            );
            assert_eq!(s.count, r.association.matched - 2);
            assert!(rel(s.sse, b1.sse + b2.sse) < 1e-12, "{kind:?}: {} vs {}", s.sse, b1.sse + b2.sse);
            let st = r.stream.unwrap();
            let expected = match kind {
                StreamKind::Reference => PerStream { reference: 1, estimate: 0 },
                StreamKind::Estimate => PerStream { reference: 0, estimate: 1 },
            };
            assert_eq!(st.resets, expected);
            assert_eq!(live.resets, expected);
        }
    }

    #[test]
    fn a_reset_with_a_clock_jumping_back_starts_a_new_segment_without_panicking() {
        let (reference, est) = synthetic(10);
        let mut engine = StreamEngine::new(&options()).unwrap();
        run(&mut engine, &reference, &est);
        engine.reset(StreamKind::Reference);
        engine.reset(StreamKind::Estimate);
        run(&mut engine, &reference, &est); // the same stamps again
        let r = engine.finish();
        let st = r.stream.unwrap();
        assert_eq!(st.resets, PerStream { reference: 1, estimate: 1 });
        assert_eq!(r.association.matched, 2 * 200);
        assert_eq!(r.rpe.translation_m.unwrap().count, 2 * 199);
        assert!(st.knots_out_of_order.reference > 0 && st.knots_out_of_order.estimate > 0);
    }

    #[test]
    fn samples_out_of_order_or_after_the_end_are_ignored_and_counted() {
        let mut engine = StreamEngine::new(&options()).unwrap();
        engine.push_reference(10 * MS, &Pose::IDENTITY);
        engine.push_reference(5 * MS, &Pose::IDENTITY);
        engine.push_reference(10 * MS, &Pose::IDENTITY);
        engine.end_reference();
        engine.push_reference(20 * MS, &Pose::IDENTITY);
        let r = engine.finish();
        let st = r.stream.unwrap();
        assert_eq!((st.received.reference, st.ignored.reference, st.duplicate_stamps.reference), (4, 2, 1));
        assert_eq!(r.association.reference_poses, 2);
        assert!(r.robustness.is_none());
        assert!(st.notes.iter().any(|n| n.contains("no valid velocity sample")), "{:?}", st.notes);
    }

    #[test]
    fn options_a_stream_cannot_honour_are_rejected_with_a_reason() {
        let reject = |opts: EvalOptions| StreamEngine::new(&opts).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(reject(EvalOptions { robustness_align: RobustnessAlign::Se3, ..options() }).contains("batch only"));
        let index = AssociationOptions { method: AssociationMethod::Index, ..AssociationOptions::default() };
        assert!(reject(EvalOptions { association: index, ..options() }).contains("index association"));
        let angles = PairOptions { delta: 10.0, unit: DeltaUnit::Degrees, all_pairs: true };
        assert!(reject(EvalOptions { rpe: angles, ..options() }).contains("--all-pairs"));
        assert!(reject(EvalOptions { kitti: true, ..options() }).contains("KITTI"));
        let bad = PairOptions { delta: 1.5, unit: DeltaUnit::Frames, all_pairs: false };
        assert!(reject(EvalOptions { rpe: bad, ..options() }).contains("whole number"));
        let many = Thresholds { start: 0.0, end: 10.0, step: 1e-5 };
        assert!(reject(EvalOptions { thresholds: Some(many), ..options() }).contains("at most"));
        let meters = PairOptions { delta: 1.0, unit: DeltaUnit::Meters, all_pairs: true };
        assert!(StreamEngine::new(&EvalOptions { rpe: meters, ..options() }).is_ok());
    }

    #[test]
    fn the_snapshot_follows_the_stream_and_robustness_is_none_until_a_reference_velocity_exists() {
        let (reference, est) = synthetic(30);
        let mut engine = StreamEngine::new(&options()).unwrap();
        assert_eq!(engine.snapshot().r_p, None);
        run(&mut engine, &reference, &est);
        let live = engine.snapshot();
        assert!(live.reference_knots > 0 && live.r_p.is_some() && live.r_r.is_some());
        assert_eq!(live.matched + live.unmatched + live.pending_estimates, live.estimate_received);
        let r = engine.finish();
        let rb = r.robustness.unwrap();
        // The snapshot uses the closed form, the report the errors themselves (every pair deferred).
        assert!(rel(live.ate_rmse_m.unwrap(), r.ape.translation_m.unwrap().rmse) < 1e-9);
        assert!(live.reference_knots <= rb.reference_samples && live.matched_knots <= rb.matched_samples);
    }

    /// One step of a random session: a sample (stream, stamp step in ms, noise) or a reset.
    #[derive(Debug, Clone)]
    enum Step {
        Sample { reference: bool, step_ms: i64, noise: f64 },
        Reset { reference: bool },
    }

    fn step() -> impl proptest::strategy::Strategy<Value = Step> {
        use proptest::prelude::*;
        prop_oneof![
            40 => (any::<bool>(), 0i64..40, 0.0..0.05f64).prop_map(|(reference, step_ms, noise)| Step::Sample { reference, step_ms, noise }),
            2 => (any::<bool>(), -3_600_000i64..3_600_000).prop_map(|(reference, step_ms)| Step::Sample { reference, step_ms, noise: 0.0 }),
            1 => any::<bool>().prop_map(|reference| Step::Reset { reference }),
        ]
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        #[test]
        fn random_interleavings_gaps_clock_jumps_and_resets_never_panic_and_counts_add_up(
            steps in proptest::collection::vec(step(), 1..400),
            variant in 0usize..4,
        ) {
            let opts = match variant {
                0 => options(),
                1 => EvalOptions {
                    align: AlignMethod::Sim3,
                    rpe: PairOptions { delta: 0.3, unit: DeltaUnit::Seconds, all_pairs: true },
                    robustness_align: RobustnessAlign::Origin,
                    ..options()
                },
                2 => EvalOptions {
                    association: AssociationOptions { method: AssociationMethod::Interpolate, t_offset_ns: 3 * MS, ..AssociationOptions::default() },
                    rpe: PairOptions { delta: 0.2, unit: DeltaUnit::Meters, all_pairs: true },
                    thresholds: Some(Thresholds { start: 0.0, end: 1.0, step: 0.01 }),
                    ..options()
                },
                _ => EvalOptions {
                    align: AlignMethod::Posyaw,
                    n_to_align: Some(7),
                    rpe: PairOptions { delta: 5.0, unit: DeltaUnit::Degrees, all_pairs: false },
                    pairs_from_reference: true,
                    ..options()
                },
            };
            let mut engine = StreamEngine::new(&opts).unwrap();
            let (mut t_ref, mut t_est) = (1_000 * MS, 1_000 * MS);
            for (k, s) in steps.iter().enumerate() {
                match *s {
                    Step::Sample { reference: true, step_ms, noise } => {
                        t_ref += step_ms * MS;
                        engine.push_reference(t_ref, &helix(t_ref as f64 * 1e-9, noise, k as u64));
                    }
                    Step::Sample { reference: false, step_ms, noise } => {
                        t_est += step_ms * MS;
                        engine.push_estimate(t_est, &helix(t_est as f64 * 1e-9, noise, k as u64));
                    }
                    Step::Reset { reference } => {
                        engine.reset(if reference { StreamKind::Reference } else { StreamKind::Estimate })
                    }
                }
                let live = engine.snapshot();
                let received = live.estimate_received;
                proptest::prop_assert!(live.matched + live.unmatched + live.pending_estimates <= received);
            }
            let r = engine.finish();
            let a = &r.association;
            proptest::prop_assert_eq!(a.matched + a.unmatched, a.estimate_poses);
            let st = r.stream.as_ref().unwrap();
            proptest::prop_assert_eq!(st.received.estimate - st.ignored.estimate, a.estimate_poses);
            if let Some(rb) = &r.robustness {
                proptest::prop_assert!((0.0..=1.0).contains(&rb.r_p) && (0.0..=1.0).contains(&rb.r_r));
            }
            proptest::prop_assert!(serde_json::to_string(&r).is_ok());
        }
    }

    #[test]
    fn binned_medians_are_within_half_a_bin_and_grid_counts_are_exact() {
        let values: Vec<f64> = (1..=10_001).map(|k| (k as f64 * 0.37).sin().abs() * 3.0 + 1e-4).collect();
        let mut b = BinnedStats::new();
        values.iter().for_each(|&v| b.push(v));
        let exact = ErrorStats::from_errors(&mut values.clone()).unwrap();
        let half_bin = f64::powi(2.0, -(HISTOGRAM_BITS_PER_OCTAVE as i32) - 1);
        let median = b.stats().unwrap().median.unwrap();
        assert!(rel(median, exact.median.unwrap()) <= half_bin, "{median} vs {}", exact.median.unwrap());
        let mut g = GridCounter::new(0.0, CURVE_STEP, CURVE_POINTS);
        values.iter().for_each(|&v| g.push(v));
        let mut sorted = values.clone();
        sorted.sort_by(f64::total_cmp);
        let batch: Vec<f64> =
            (0..CURVE_POINTS).map(|k| crate::robustness::f_score(&sorted, 7, k as f64 * CURVE_STEP)).collect();
        let stream: Vec<f64> = g.f_scores(values.len() as u64, 7).collect();
        assert_eq!(stream, batch);
        // Values on the grid points themselves count at that point (d ≤ τ).
        let mut g = GridCounter::new(0.0, CURVE_STEP, CURVE_POINTS);
        for k in 0..CURVE_POINTS {
            g.push(k as f64 * CURVE_STEP);
        }
        assert!(g.counts.iter().all(|&c| c == 1));
    }
}
