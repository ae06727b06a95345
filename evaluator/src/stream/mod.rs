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
//! reference has delivered a sample past it (`f64` seconds `> t`) or has ended, and is then
//! decided by the batch's own per-stamp rules ([`nearest_side`], [`classify_unmatched_stamp`]) on
//! the reference window: `−offset` on the reference seconds, the earlier candidate on a tie. With
//! `--associate interpolate` (evo 1.38's `--sync_method interpolation`) a matched estimate then
//! gets the reference interpolated at its stamp plus the offset, on the reference's own clock
//! ([`interpolate_evo_s`], the batch's rule when the reference is the longer trajectory). Batch walks the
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
//! **RPE** pairs follow the batch rules (`stages::pairs`) over the matched-pair sequence (frames and seconds,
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
//! **Robustness** (`stages::knots` decides, this module says when) runs one [`KnotSampler`] →
//! [`SplineWindow`] per stream (the estimate on its stamps plus the offset, as batch) and merges the two knot-state sequences by knot index through
//! bounded queues ([`KNOT_QUEUE`]): a reference knot `j` without an estimate state is decided
//! "reference only" once the estimate's latest stamp is `≥ τ_{j+2}` (its state can no longer
//! appear) or the estimate ended, and symmetrically. [`crate::robustness::RobustnessAccumulator`] then gives `|G|`,
//! `|E|`, `R_p`, `R_r` exactly (same states, same order as batch). With `--robustness-align origin`
//! the estimate states wait until the first matched pair gives `G`, then `v`, `a` and `ω_world` are
//! rotated by `R_G` (`ω_body` is unchanged): the spline of `G·T` is `G` times the spline of `T`.
//! The F-score curve and the discrete `--thresholds` sum come from counters on their own grid
//! (the count of `d ≤ τ` at each grid point), so they too equal the batch values; medians of the
//! velocity errors and motion percentiles are binned.

use crate::align::{AlignMethod, Alignment, UmeyamaSums, origin_alignment};
use crate::associate::{
    AssociationMethod, NearestSide, Unmatched, classify_unmatched_stamp, interpolate_evo_s, nearest_side,
};
use crate::error::EvalError;
pub use crate::options::THRESHOLD_CAPACITY;
use crate::options::{CURVE_STEP, CURVE_STEPS, Delta, EvalOptions, OptionsError, RobustnessAlign};
use crate::relative::{ape_errors, rpe_errors};
use crate::report::{
    ApeSection, FrameWarning, InputSection, MotionSection, PerStream, Report, RobustnessNotComputed, RobustnessSection,
    RunSection, SCHEMA, StreamCapacities, StreamOverflow, StreamSection, StreamUnmatched,
};
use crate::ring::Ring;
use crate::robustness::{
    AngularFrame, KnotSampler, KnotState, SplineWindow, Thresholds, discrete_auc_with, f_score_of_count,
};
use crate::stages;
use crate::stages::knots::{KnotDecision, KnotScore, KnotSink};
use crate::stages::motion::{MotionAccumulator, ValueStore};
use crate::stages::pairs::{PairNode, PairRule, PairSelector};
use crate::stats::{ErrorStats, RunningStats};
use nalgebra::{Matrix3, Vector3};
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

/// Which stream a call is about: the wire's [`posegauge_shared::wire::Stream`], the one stream
/// enum of the workspace (`StreamKind` is its name here).
pub use posegauge_shared::wire::Stream as StreamKind;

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
    /// Options outside the limits of [`EvalOptions::validate`].
    #[error(transparent)]
    Options(#[from] OptionsError),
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

mod ape;
mod associate;
mod binned;
mod knots;
mod report;
mod rpe;
#[cfg(test)]
mod tests;

use ape::*;
pub use associate::Matched;
use associate::*;
use binned::*;
use knots::*;
use rpe::*;

// ---------------------------------------------------------------------------------------------
// The engine.

/// What the engine decided, for the live evaluator's health monitor
/// ([`StreamEngine::drain_decided`]).
#[derive(Debug, Clone, Copy)]
pub enum Decided {
    /// A matched pair.
    Pair(Matched),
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
    tracks: PerStream<KnotTrack>,
    merge: KnotMerge,
    received: PerStream,
    ignored: PerStream,
    duplicates: PerStream,
    resets: PerStream,
    last_ns: PerStream<Option<i64>>,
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
        if opts.rpe.all_pairs && opts.rpe.delta.radians().is_some() {
            return Err(StreamConfigError::AllPairsAngles { unit: opts.rpe.delta.unit().name() });
        }
        let batch_only = [
            (opts.kitti, "KITTI segment drift (--kitti)"),
            (opts.rpg, "rpg sub-trajectory errors (--rpg)"),
            (opts.t_offset_search_ns.is_some(), "estimating the clock offset (--t-offset auto)"),
            (opts.subt_scorer, "the SubT-MRS released scorer (--subt-scorer)"),
        ];
        if let Some((_, what)) = batch_only.into_iter().find(|(asked, _)| *asked) {
            return Err(StreamConfigError::BatchOnly { what });
        }
        opts.validate()?;
        Ok(Self {
            opts: opts.clone(),
            assoc: Associator::new(opts),
            ape: ApeEngine::new(opts),
            rpe: RpeEngine::new(opts),
            tracks: PerStream { reference: KnotTrack::new(opts), estimate: KnotTrack::new(opts) },
            merge: KnotMerge::new(opts),
            received: PerStream::default(),
            ignored: PerStream::default(),
            duplicates: PerStream::default(),
            resets: PerStream::default(),
            last_ns: PerStream::default(),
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
        self.merge.counters.tap = Some(Ring::new((0, None)));
    }

    /// Hands over what was decided since the last call, oldest first ([`Decided`]). A tap holds
    /// [`DECIDED_TAP`] entries; older ones are dropped when it is not drained.
    pub fn drain_decided(&mut self, mut f: impl FnMut(Decided)) {
        if let Some(tap) = &mut self.pair_tap {
            while let Some(m) = tap.pop_front() {
                f(Decided::Pair(m));
            }
        }
        if let Some(tap) = &mut self.merge.counters.tap {
            while let Some((knot_ns, errors)) = tap.pop_front() {
                f(Decided::Knot { knot_ns, errors });
            }
        }
    }

    /// Whether a tap holds something for [`StreamEngine::drain_decided`]. The running alignment
    /// only moves when a pair is decided (and tapped), so nothing new is there to hand over
    /// while this is false.
    #[inline]
    pub fn has_decided(&self) -> bool {
        self.pair_tap.as_ref().is_some_and(|t| !t.is_empty())
            || self.merge.counters.tap.as_ref().is_some_and(|t| !t.is_empty())
    }

    /// The running alignment of the estimate to the reference: rotation, scale (1 without
    /// sim3/scale) and the pairs it was fitted on (identity, 1 and 0 before the first solve).
    pub fn running_alignment(&self) -> (Matrix3<f64>, f64, u64) {
        (self.ape.running.rotation, self.ape.running.scale, self.ape.running.fitted_pairs)
    }

    fn horizon(&self) -> Horizon {
        Horizon {
            latest_ns: PerStream {
                reference: self.tracks.reference.latest_ns,
                estimate: self.tracks.estimate.latest_ns,
            },
            ended: PerStream { reference: self.assoc.ended, estimate: self.estimate_ended },
        }
    }

    /// Hands the knot merge what both streams have delivered so far.
    fn drain_knots(&mut self) {
        let horizon = self.horizon();
        self.merge.drain(&horizon);
    }

    /// Whether a sample is taken; counts it as received, ignored or duplicate.
    fn accept(&mut self, kind: StreamKind, ns: i64) -> bool {
        let ended = *self.horizon().ended.of(kind);
        *self.received.of_mut(kind) += 1;
        let last = self.last_ns.of_mut(kind);
        if ended || last.is_some_and(|l| ns < l) {
            *self.ignored.of_mut(kind) += 1;
            return false;
        }
        if *last == Some(ns) {
            *self.duplicates.of_mut(kind) += 1;
        }
        *last = Some(ns);
        true
    }

    /// One reference sample (`world_from_body` at `stamp_ns`), in non-decreasing stamp order.
    pub fn push_reference(&mut self, stamp_ns: i64, pose: &Pose) {
        self.push(StreamKind::Reference, stamp_ns, pose);
    }

    /// One estimate sample, in non-decreasing stamp order (the offset is applied here).
    pub fn push_estimate(&mut self, stamp_ns: i64, pose: &Pose) {
        self.push(StreamKind::Estimate, stamp_ns, pose);
    }

    /// One sample of `kind`: association, motion, then the stream's spline track (the estimate
    /// on its stamps plus the offset, as batch) and the knot states it completes.
    fn push(&mut self, kind: StreamKind, stamp_ns: i64, pose: &Pose) {
        if !self.accept(kind, stamp_ns) {
            return;
        }
        let ns = match kind {
            StreamKind::Reference => {
                self.assoc.push_reference(stamp_ns, pose);
                stamp_ns
            }
            StreamKind::Estimate => {
                self.assoc.push_estimate(stamp_ns, pose);
                stamp_ns.saturating_add(self.opts.association.t_offset_ns)
            }
        };
        self.decide(false);
        let horizon = self.horizon();
        let track = self.tracks.of_mut(kind);
        track.motion.sample(stamp_ns, pose);
        let merge = &mut self.merge;
        let KnotTrack { sampler, window, last_knot, motion, .. } = track;
        sampler.push(ns, pose, |j, control| {
            if let Some(state) = window.push(j, control) {
                motion.knot(&state);
                if last_knot.is_some_and(|k| state.knot <= k) {
                    *merge.out_of_order.of_mut(kind) += 1;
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
        self.drain_knots();
    }

    /// The reference has no more samples: decides every pending estimate.
    pub fn end_reference(&mut self) {
        self.assoc.ended = true;
        self.decide(false);
        self.drain_knots();
    }

    /// The estimate has no more samples.
    pub fn end_estimate(&mut self) {
        self.estimate_ended = true;
        self.drain_knots();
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
            StreamKind::Reference => self.assoc.reset_reference(),
            StreamKind::Estimate => self.estimate_ended = false,
        }
        self.tracks.of_mut(kind).reset();
        *self.last_ns.of_mut(kind) = None;
        *self.resets.of_mut(kind) += 1;
        self.drain_knots();
    }

    fn decide(&mut self, force: bool) {
        while let Some(decision) = self.assoc.decide_next(force) {
            if let Decision::Matched(m) = decision {
                if self.ape.first_pair.is_none() && self.merge.needs_g {
                    self.merge.set_g(origin_alignment(&m.est, &m.reference).rotation);
                    self.drain_knots();
                }
                self.ape.push(&m);
                self.rpe.push(&m, self.ape.running.scale);
                if let Some(tap) = &mut self.pair_tap {
                    tap.push_evicting(m);
                }
            }
        }
    }

    /// The live numbers: O(1), allocation-free.
    pub fn snapshot(&self) -> LiveMetrics {
        let value = self.merge.score.acc.value();
        LiveMetrics {
            reference_received: self.received.reference,
            estimate_received: self.received.estimate,
            matched: self.assoc.matched,
            unmatched: self.assoc.unmatched_total(),
            pending_estimates: self.assoc.pending.len() as u64,
            ate_rmse_m: self.ape.current_rmse(),
            rpe_pairs: self.rpe.scores.pairs,
            rpe_translation_rmse_m: self.rpe.translation_rmse(),
            rpe_rotation_rmse_deg: self.rpe.scores.rotation.run.stats().map(|s| s.rmse),
            r_p: value.map(|v| v.0),
            r_r: value.map(|v| v.1),
            reference_knots: self.merge.score.acc.reference_samples,
            matched_knots: self.merge.score.acc.matched_samples,
            unverifiable_estimate_knots: self.merge.score.acc.unverifiable_estimate_samples,
            lost: LostCounts {
                reference_window_overflow: self.assoc.reference_overflow,
                estimate_pending_overflow: self.assoc.dropped_pending,
                estimates_lost_to_reference_window: self.assoc.lost_to_window,
                knot_queue_overflow: self.merge.overflow.reference + self.merge.overflow.estimate,
                rpe_starts_lost_to_window: self.rpe.selector.starts_lost,
                rpe_scaled_pairs_online: self.rpe.scores.scaled.as_ref().map_or(0, |s| s.online.count()),
                ignored_samples: self.ignored.reference + self.ignored.estimate,
            },
            resets: self.resets,
        }
    }
}
