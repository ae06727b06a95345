//! Estimating the constant clock offset between an estimate and its reference from the data
//! (`--t-offset auto`, `--t-offset-search S`; issue 14).
//!
//! The returned offset has the convention of `--t-offset`
//! ([`AssociationOptions::t_offset_ns`](crate::associate::AssociationOptions::t_offset_ns), evo's
//! `--t_offset`): it is **added to the estimate's stamps** to put them on the reference's clock,
//! `t_ref = t_est + offset`. Passing [`OffsetEstimate::offset_ns`] as `--t-offset` aligns the two.
//!
//! # Method
//!
//! The signal compared is the angular-rate magnitude `|ω(t)|` of each trajectory. It is the one
//! kinematic quantity that needs no alignment: the rotation angle of `R(t−h/2)ᵀ R(t+h/2)` does not
//! change when the world frame is rotated or translated (`R → W R`), when the body frame differs
//! (`R → R X`, a camera against a mocap marker), or when the positions have a scale error, so it
//! can be compared before any Umeyama alignment, which itself needs the association.
//!
//! 1. **Rate on a grid.** Each trajectory's orientation is interpolated at any time `t` by slerp
//!    between its bracketing samples (no rate across a sample gap wider than
//!    [`OffsetOptions::max_gap_ns`]), and `|ω(t)| = angle(R(t−h/2)ᵀ R(t+h/2)) / h`: a central
//!    difference over a baseline `h` of four sample periods of the sparser trajectory. The
//!    same `h` is used for both, so both signals go through the same symmetric low-pass filter
//!    (the mean of `ω` over `h`) and the filter moves no peak. The estimate's rate is sampled on a
//!    uniform grid (default 5 ms) over its overlap with the search window.
//!
//!    Why not the robustness metric's cumulative B-spline at a fine knot spacing: its controls
//!    are the same slerp between samples, and at a 5 ms spacing its 4-knot support (15 ms) is
//!    shorter than one frame of a 30 Hz estimate, so it differentiates the frame-to-frame pose
//!    noise of ORB-SLAM or rgbdslam over a single frame; a coarser spacing would tie the
//!    filter to the knot grid of each clock (`τⱼ = j·Δt`), which is not shifted with the offset.
//!    The central difference averages the noise over `h`, is defined at any time (so off-grid
//!    offsets can be evaluated) and costs two slerps.
//! 2. **Coarse search.** For every grid lag `k·g` in `[c−S, c+S]` (`c` =
//!    [`OffsetOptions::center_ns`], `S` = [`OffsetOptions::search_ns`]), the Pearson
//!    (normalised) cross-correlation of the estimate's grid rates with the reference's rates at the
//!    shifted times, on the samples valid in both. A lag counts only when that overlap is at least
//!    [`OffsetOptions::min_overlap_ns`] and half the largest overlap of any lag, so a lag with a
//!    few samples cannot win by chance. Cost O(N·L), N grid samples and L lags, six running sums
//!    per lag and no allocation per lag.
//! 3. **Refinement.** The vertex of a least-squares parabola through the top of the peak (the
//!    contiguous lags within a quarter of the correlation's depth below it, on a window symmetric
//!    about the best lag, at most ±20 lags). On real data the correlation carries a ripple from
//!    the sample phases (about 1e-4 between 1 ms lags on fr2_desk, over a flat top some 5 ms
//!    wide); a fit over the whole top averages it, where a three-point parabola depends on three
//!    values only. It reuses the coarse values: no further pass over the data. (A golden-section
//!    search on the continuous correlation found the same fr2_desk offset within 0.1 ms for
//!    about 30 more passes.) On noise-free generated data the error is below 0.25 ms. The
//!    correlation reported is the continuous one at the offset found (the reference's rate at the
//!    estimate's grid times plus the offset).
//! 4. **Confidence.** The main lobe of the peak reaches down to half its height above the lowest
//!    correlation and on to the next local minimum; the second peak is the highest local maximum
//!    outside it (a window end included when the correlation rises towards it).
//!    [`OffsetEstimate::sharpness`] is the ratio peak / second peak; it and the peak's
//!    correlation are checked against [`OffsetOptions::min_sharpness`] and
//!    [`OffsetOptions::min_correlation`] (defaults 1.5 and 0.5: the real pairs in
//!    `../shared/data` reach 2.0–10 and 0.95–0.999, motion-free noise about 0.05).
//!
//! Refusals ([`OffsetError`]): no stamps, too short an overlap, an angular rate that is nearly
//! constant (no rotation, pure translation, constant-rate rotation: no timing information), a
//! best correlation at the edge of the search window, a weak correlation, or a second peak nearly
//! as high as the best (a periodic motion).

use nalgebra::{UnitQuaternion, Vector3};
use posegauge_shared::Trajectory;
use posegauge_shared::se3::{so3_exp, so3_log};
use posegauge_shared::time::ns_to_s;
use serde::{Deserialize, Serialize};

/// Default half-width of the search, nanoseconds (`--t-offset-search 1`): camera/mocap clock
/// offsets seen in practice are tens to hundreds of milliseconds.
pub const DEFAULT_SEARCH_NS: i64 = 1_000_000_000;
/// Default grid step, nanoseconds: 5 ms keeps ±1 s at 401 lags, and the refinement goes below it.
pub const DEFAULT_GRID_NS: i64 = 5_000_000;
/// Smallest offset difference [`OffsetEstimate::clearly_differs_from`] reports, nanoseconds:
/// below 5 ms no metric changes visibly at the usual 30 Hz.
pub const MIN_DISAGREEMENT_NS: i64 = 5_000_000;
/// Largest grid (estimate samples or reference samples), so that a stamp error spanning years
/// cannot allocate gigabytes.
pub const MAX_GRID_SAMPLES: usize = 1 << 24;
/// The second peak is floored at this value in [`OffsetEstimate::sharpness`], so the ratio stays
/// a finite JSON number (at most 20) when nothing outside the main lobe correlates.
pub const SECOND_PEAK_FLOOR: f64 = 0.05;
/// The automatic rate baseline `h`, in sample periods of the sparser trajectory: on a 30 Hz
/// estimate with 3 mrad pose noise, 2 periods give 0.36 ms rms error and 4 periods 0.25 ms (and
/// the correlation of fr2_desk ORB rises from 0.92 to 0.97), the peak staying sharp.
const BASELINE_PERIODS: i64 = 4;
/// The peak fit uses the lags within this fraction of the depth (peak − lowest correlation)
/// below the peak.
const TOP_OF_LOBE: f64 = 0.25;
/// At most this many grid lags on each side of the peak go into its fit.
const MAX_FIT_HALF_WIDTH: usize = 20;
/// The coarse correlation sums this many lags at once, one per vector lane, where no sample is
/// masked out ([`Sums::of_unmasked_lags`], three sums a lag) ...
const LAG_LANES: usize = 4;
/// ... and this many where some are ([`Sums::of_lags`], six sums a lag: more lanes would not fit
/// the sixteen registers of the baseline x86-64 target). Measured with `offset/estimate_120s`.
const MASKED_LAG_LANES: usize = 2;

/// How [`estimate_offset`] searches and when it refuses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetOptions {
    /// Centre of the searched offsets, nanoseconds (0 for `--t-offset auto`; the offset actually
    /// used for [`preferred_offset`]).
    pub center_ns: i64,
    /// Half-width `S` of the search: offsets in `[center − S, center + S]` (`--t-offset-search`).
    pub search_ns: i64,
    /// Grid step of the rate signals and of the coarse lags, nanoseconds.
    pub grid_ns: i64,
    /// Central-difference baseline `h`, nanoseconds; `None`: four times the larger median sample
    /// interval of the two trajectories, and at least four grid steps.
    pub baseline_ns: Option<i64>,
    /// No rate where the bracketing samples are more than this apart (a tracking loss, a gap of
    /// the ground truth); `None`: the larger of 0.25 s and twice the baseline.
    pub max_gap_ns: Option<i64>,
    /// Smallest overlap (valid rate samples in both) a lag needs, nanoseconds.
    pub min_overlap_ns: i64,
    /// Smallest standard deviation of `|ω|` either trajectory must have, rad/s: below it the
    /// angular rate is constant and carries no timing.
    pub min_rate_std_rad_s: f64,
    /// Smallest normalised correlation at the peak.
    pub min_correlation: f64,
    /// Smallest [`OffsetEstimate::sharpness`] (peak / second peak).
    pub min_sharpness: f64,
}

impl Default for OffsetOptions {
    fn default() -> Self {
        Self {
            center_ns: 0,
            search_ns: DEFAULT_SEARCH_NS,
            grid_ns: DEFAULT_GRID_NS,
            baseline_ns: None,
            max_gap_ns: None,
            min_overlap_ns: 5_000_000_000,
            min_rate_std_rad_s: 2e-3,
            min_correlation: 0.5,
            min_sharpness: 1.5,
        }
    }
}

/// The offset found and how much to trust it (the report's `association.t_offset_s` and its
/// confidence object).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OffsetEstimate {
    /// The offset in `--t-offset`'s convention (added to the estimate's stamps), nanoseconds.
    pub offset_ns: i64,
    /// The same in seconds.
    pub offset_s: f64,
    /// Normalised (Pearson) correlation of the two `|ω|` signals at the offset, in `[−1, 1]`.
    pub correlation: f64,
    /// Highest correlation at a local maximum outside the peak's main lobe (a competing offset;
    /// an end of the search window counts when the correlation rises towards it, since a peak
    /// may lie beyond); when the lobe fills the whole window, the higher correlation at its ends.
    pub second_peak: f64,
    /// `correlation / max(second_peak, SECOND_PEAK_FLOOR)`: how much the chosen offset stands out.
    pub sharpness: f64,
    /// Offset of the second peak, seconds (where a periodic motion would put the alternative).
    pub second_peak_offset_s: f64,
    /// Half-width of the search, seconds.
    pub search_s: f64,
    /// Grid step, nanoseconds.
    pub grid_ns: i64,
    /// Central-difference baseline used, nanoseconds.
    pub baseline_ns: i64,
    /// Larger median sample interval of the two trajectories, nanoseconds (what nearest
    /// association can resolve at best).
    pub sample_period_ns: i64,
    /// Overlap at the chosen offset (valid rate samples in both, times the grid step), seconds.
    pub overlap_s: f64,
}

impl OffsetEstimate {
    /// The difference from another offset below which the two are taken as equal: the larger of
    /// [`MIN_DISAGREEMENT_NS`] and two sample periods (nearest association cannot tell them
    /// apart, and the estimate is far more precise than that).
    pub fn tolerance_ns(&self) -> i64 {
        MIN_DISAGREEMENT_NS.max(self.sample_period_ns.saturating_mul(2))
    }

    /// Whether this estimate differs from `used_offset_ns` by more than [`Self::tolerance_ns`].
    pub fn clearly_differs_from(&self, used_offset_ns: i64) -> bool {
        self.offset_ns.abs_diff(used_offset_ns) > self.tolerance_ns().unsigned_abs()
    }
}

/// Which trajectory an [`OffsetError`] is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The estimate.
    Estimate,
    /// The reference.
    Reference,
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Side::Estimate => "estimate",
            Side::Reference => "reference",
        })
    }
}

/// Why the offset cannot be estimated from the data: each message ends with what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OffsetError {
    /// Options out of range.
    #[error("{0}")]
    Options(String),
    /// A trajectory has no stamps (KITTI without a times file) or fewer than two poses.
    #[error(
        "it needs stamped trajectories with at least 2 poses, and the {0} has none or fewer (give KITTI files a times file, or pass --t-offset SECONDS)"
    )]
    NoStamps(Side),
    /// A trajectory's stamps decrease.
    #[error("it needs non-decreasing stamps, and the {side}'s decrease at pose {index} (read it with --sort)")]
    Unsorted {
        /// Which trajectory.
        side: Side,
        /// 0-based index of the first pose whose stamp is below the previous one.
        index: usize,
    },
    /// The grid would be too large.
    #[error(
        "the trajectories span {span_s} s, {samples} grid samples of {grid_s} s (at most {max}): check the stamps' unit, or pass --t-offset SECONDS"
    )]
    GridTooLarge {
        /// Span of the grid, s.
        span_s: f64,
        /// Grid samples it would need.
        samples: u64,
        /// Grid step, s.
        grid_s: f64,
        /// [`MAX_GRID_SAMPLES`].
        max: usize,
    },
    /// Too short an overlap at every searched offset.
    #[error(
        "cannot estimate the time offset: the trajectories overlap by at most {overlap_s:.3} s with a valid angular rate in both (at least {min_s} s needed within the search ±{search_s} s): check that the files are of the same run, widen --t-offset-search, or pass --t-offset SECONDS"
    )]
    TooShortOverlap {
        /// Largest overlap over the searched offsets, s.
        overlap_s: f64,
        /// Required overlap, s.
        min_s: f64,
        /// Search half-width, s.
        search_s: f64,
    },
    /// The angular rate is nearly constant: no timing information.
    #[error(
        "cannot estimate the time offset: the {side}'s angular rate is nearly constant (std {std_rad_s:.2e} rad/s, at least {min_rad_s:.1e} needed), as in pure translation or constant-rate rotation, which carries no timing information: pass --t-offset SECONDS"
    )]
    ConstantRate {
        /// Which trajectory.
        side: Side,
        /// Standard deviation of its `|ω|` on the grid, rad/s.
        std_rad_s: f64,
        /// Required standard deviation, rad/s.
        min_rad_s: f64,
    },
    /// The best correlation is at the edge of the search window.
    #[error(
        "cannot estimate the time offset: the angular rates correlate best at {offset_s:.3} s, the edge of the search window [{lo_s:.3}, {hi_s:.3}] s, so the offset may be outside it: widen --t-offset-search, or pass --t-offset SECONDS"
    )]
    AtSearchEdge {
        /// Offset at the edge, s.
        offset_s: f64,
        /// Lowest searched offset, s.
        lo_s: f64,
        /// Highest searched offset, s.
        hi_s: f64,
    },
    /// The best correlation is too weak.
    #[error(
        "cannot estimate the time offset: the angular rates correlate at most {correlation:.3} (at {offset_s:.4} s; at least {min} needed), so the motion does not fix the timing (too little rotation, or a noisy estimate): pass --t-offset SECONDS"
    )]
    WeakCorrelation {
        /// Best correlation.
        correlation: f64,
        /// Where, s.
        offset_s: f64,
        /// Required correlation.
        min: f64,
    },
    /// Another offset correlates nearly as well (periodic motion, a flat correlation).
    #[error(
        "cannot estimate the time offset: the angular rates correlate {correlation:.3} at {offset_s:.4} s but {second_peak:.3} at {second_offset_s:.4} s (sharpness {sharpness:.2}, at least {min} needed), so the motion is ambiguous (periodic?): narrow --t-offset-search around the right one, or pass --t-offset SECONDS"
    )]
    Ambiguous {
        /// Best correlation.
        correlation: f64,
        /// Its offset, s.
        offset_s: f64,
        /// Competing correlation.
        second_peak: f64,
        /// Its offset, s.
        second_offset_s: f64,
        /// Peak / second peak.
        sharpness: f64,
        /// Required sharpness.
        min: f64,
    },
}

/// Estimates the constant clock offset to add to `estimate`'s stamps so that they match
/// `reference`'s clock, from the angular-rate magnitudes of the two (module doc).
///
/// Pure: no I/O; memory O(poses + grid), time O(grid · lags).
pub fn estimate_offset(
    estimate: &Trajectory,
    reference: &Trajectory,
    opts: &OffsetOptions,
) -> Result<OffsetEstimate, OffsetError> {
    check_options(opts)?;
    let est_stamps = stamps(estimate, Side::Estimate)?;
    let ref_stamps = stamps(reference, Side::Reference)?;
    let sample_period_ns = median_interval_ns(est_stamps).max(median_interval_ns(ref_stamps));
    let g = opts.grid_ns;
    let h_ns =
        opts.baseline_ns.unwrap_or_else(|| sample_period_ns.saturating_mul(BASELINE_PERIODS).max(g.saturating_mul(4)));
    let max_gap_ns = opts.max_gap_ns.unwrap_or_else(|| 250_000_000i64.max(h_ns.saturating_mul(2)));
    if h_ns > max_gap_ns {
        return Err(OffsetError::Options(format!(
            "the rate baseline {} s is wider than the max gap {} s",
            ns_to_s(h_ns),
            ns_to_s(max_gap_ns)
        )));
    }
    let lo_ns = opts.center_ns.saturating_sub(opts.search_ns);
    let hi_ns = opts.center_ns.saturating_add(opts.search_ns);
    let k_lo = lo_ns.div_euclid(g) + i64::from(lo_ns.rem_euclid(g) != 0);
    let k_hi = hi_ns.div_euclid(g);
    let search_s = ns_to_s(opts.search_ns);
    let min_overlap_s = ns_to_s(opts.min_overlap_ns);
    let too_short = |overlap_s: f64| OffsetError::TooShortOverlap { overlap_s, min_s: min_overlap_s, search_s };

    // Estimate grid: the estimate's span where some searched offset puts it on the reference.
    let (e_first, e_last) = (est_stamps[0], est_stamps[est_stamps.len() - 1]);
    let (r_first, r_last) = (ref_stamps[0], ref_stamps[ref_stamps.len() - 1]);
    let origin = e_first.max(r_first.saturating_sub(hi_ns));
    let end = e_last.min(r_last.saturating_sub(lo_ns));
    if end <= origin {
        return Err(too_short(0.0));
    }
    let span = end - origin;
    let n_est = grid_len(span, g)?;
    let n_lags = usize::try_from(k_hi - k_lo + 1).unwrap_or(0);
    if n_lags == 0 {
        return Err(OffsetError::Options("the search window holds no grid lag".into()));
    }
    let n_ref = n_est.checked_add(n_lags - 1).filter(|&n| n <= MAX_GRID_SAMPLES).ok_or_else(|| grid_error(span, g))?;

    let est = Track::new(est_stamps, estimate, origin, max_gap_ns);
    let reference_track = Track::new(ref_stamps, reference, origin, max_gap_ns);
    let h = ns_to_s(h_ns);
    let gs = ns_to_s(g);
    // Rates: 0 where invalid, with a 0/1 mask beside them (branch-free sums below).
    let valued = |rate: Option<f64>| rate.map_or((0.0, 0.0), |r| (r, 1.0));
    let mut est_rate = est.rates(h);
    let (mut e, me): (Vec<f64>, Vec<f64>) = (0..n_est).map(|i| valued(est_rate(i as f64 * gs))).unzip();
    let mut ref_rate = reference_track.rates(h);
    let (mut r, mr): (Vec<f64>, Vec<f64>) = (0..n_ref).map(|j| valued(ref_rate((j as i64 + k_lo) as f64 * gs))).unzip();
    center(&mut e, &me, Side::Estimate, opts.min_rate_std_rad_s)?;
    let r_mean = center(&mut r, &mr, Side::Reference, opts.min_rate_std_rad_s)?;
    // Make the masked-out entries exactly 0 again after centring.
    for (x, m) in e.iter_mut().zip(&me).chain(r.iter_mut().zip(&mr)) {
        *x *= m;
    }

    // Coarse correlation at every grid lag.
    let sums = lag_sums(&e, &me, &r, &mr, n_lags);
    let mut ncc: Vec<f64> = sums.iter().map(Sums::pearson).collect();
    let counts: Vec<f64> = sums.iter().map(|s| s.n).collect();
    let max_count = counts.iter().copied().fold(0.0, f64::max);
    let min_count = (opts.min_overlap_ns as f64 / g as f64).max(0.5 * max_count).max(3.0);
    if max_count < min_count {
        return Err(too_short(max_count * gs));
    }
    for (c, &n) in ncc.iter_mut().zip(&counts) {
        if n < min_count || !c.is_finite() {
            *c = f64::NAN;
        }
    }
    let valid: Vec<usize> = (0..n_lags).filter(|&l| ncc[l].is_finite()).collect();
    let (Some(&first_valid), Some(&last_valid)) = (valid.first(), valid.last()) else {
        return Err(too_short(0.0));
    };
    let mut best = first_valid;
    for &l in &valid {
        if ncc[l] > ncc[best] {
            best = l;
        }
    }
    let lag_s = |l: usize| (l as i64 + k_lo) as f64 * gs;
    let interior = |l: usize| l > 0 && l + 1 < n_lags && ncc[l - 1].is_finite() && ncc[l + 1].is_finite();
    if !interior(best) {
        let (lo_s, hi_s) = (lag_s(first_valid), lag_s(last_valid));
        return Err(OffsetError::AtSearchEdge { offset_s: lag_s(best), lo_s, hi_s });
    }

    // Main lobe and the second peak.
    let (second_peak, second_lag) = second_peak(&ncc, best);

    // Refinement: a least-squares parabola over the top of the main lobe, then the correlation
    // there on the continuous signal.
    let corr_at = |tau: f64| {
        let mut at = Sums::default();
        let mut rate = reference_track.rates(h);
        for (i, (&x, &m)) in e.iter().zip(&me).enumerate() {
            if m != 0.0 {
                if let Some(y) = rate(i as f64 * gs + tau) {
                    at.add(x, y - r_mean);
                }
            }
        }
        at
    };
    let half = fit_half_width(&ncc, best);
    let (lo_tau, hi_tau) = (lag_s(best - 1), lag_s(best + 1));
    let vertex = parabola_vertex(&ncc[best - half..=best + half]).unwrap_or(0.0);
    let tau = (lag_s(best) + vertex * gs).clamp(lo_tau, hi_tau);
    let at = corr_at(tau);
    let correlation = Some(at.pearson()).filter(|c| c.is_finite()).unwrap_or(ncc[best]);
    let n_at = at.n;
    let offset_ns = (tau * 1e9).round() as i64;
    let sharpness = correlation / second_peak.max(SECOND_PEAK_FLOOR);
    let out = OffsetEstimate {
        offset_ns,
        offset_s: ns_to_s(offset_ns),
        correlation,
        second_peak,
        sharpness,
        second_peak_offset_s: lag_s(second_lag),
        search_s,
        grid_ns: g,
        baseline_ns: h_ns,
        sample_period_ns,
        overlap_s: n_at * gs,
    };
    if correlation < opts.min_correlation {
        return Err(OffsetError::WeakCorrelation { correlation, offset_s: out.offset_s, min: opts.min_correlation });
    }
    if sharpness < opts.min_sharpness {
        return Err(OffsetError::Ambiguous {
            correlation,
            offset_s: out.offset_s,
            second_peak,
            second_offset_s: out.second_peak_offset_s,
            sharpness,
            min: opts.min_sharpness,
        });
    }
    Ok(out)
}

/// For a warning when `--t-offset auto` is not used: the data's own offset, searched around
/// `used_offset_ns` (±`opts.search_ns`), when it is confident ([`estimate_offset`] succeeds) and
/// differs from the used one by more than [`OffsetEstimate::tolerance_ns`]; `None` otherwise
/// (including when the motion carries no timing information: then there is nothing to warn about).
pub fn preferred_offset(
    estimate: &Trajectory,
    reference: &Trajectory,
    used_offset_ns: i64,
    opts: &OffsetOptions,
) -> Option<OffsetEstimate> {
    let opts = OffsetOptions { center_ns: used_offset_ns, ..*opts };
    estimate_offset(estimate, reference, &opts).ok().filter(|e| e.clearly_differs_from(used_offset_ns))
}

fn check_options(o: &OffsetOptions) -> Result<(), OffsetError> {
    let bad = |s: &str| Err(OffsetError::Options(s.into()));
    if o.grid_ns <= 0 {
        return bad("the grid step must be positive");
    }
    if o.search_ns < 0 {
        return bad("--t-offset-search must not be negative");
    }
    if o.search_ns / o.grid_ns > 1 << 20 {
        return bad("--t-offset-search is more than 2^20 grid steps");
    }
    if o.baseline_ns.is_some_and(|h| h <= 0) || o.max_gap_ns.is_some_and(|h| h <= 0) {
        return bad("the rate baseline and the max gap must be positive");
    }
    let non_negative = |x: f64| x.is_finite() && x >= 0.0;
    if o.min_overlap_ns < 0 || !non_negative(o.min_rate_std_rad_s) || !o.min_correlation.is_finite() {
        return bad("the overlap, rate and correlation limits must be finite and not negative");
    }
    if !o.min_sharpness.is_finite() {
        return bad("the sharpness limit must be finite");
    }
    Ok(())
}

fn stamps(t: &Trajectory, side: Side) -> Result<&[i64], OffsetError> {
    let s = t.stamps_ns.as_deref().filter(|s| s.len() >= 2 && s.len() == t.poses.len());
    let s = s.ok_or(OffsetError::NoStamps(side))?;
    if let Some(i) = s.windows(2).position(|w| w[1] < w[0]) {
        return Err(OffsetError::Unsorted { side, index: i + 1 });
    }
    Ok(s)
}

/// Median of the positive stamp differences (duplicated stamps do not halve it), at least 1 ns.
fn median_interval_ns(s: &[i64]) -> i64 {
    let mut d: Vec<i64> = s.windows(2).map(|w| w[1].saturating_sub(w[0])).filter(|&d| d > 0).collect();
    if d.is_empty() {
        return 1;
    }
    let mid = d.len() / 2;
    *d.select_nth_unstable(mid).1
}

fn grid_error(span_ns: i64, g: i64) -> OffsetError {
    OffsetError::GridTooLarge {
        span_s: ns_to_s(span_ns),
        samples: (span_ns / g).unsigned_abs().saturating_add(1),
        grid_s: ns_to_s(g),
        max: MAX_GRID_SAMPLES,
    }
}

fn grid_len(span_ns: i64, g: i64) -> Result<usize, OffsetError> {
    usize::try_from(span_ns / g + 1).ok().filter(|&n| n <= MAX_GRID_SAMPLES).ok_or_else(|| grid_error(span_ns, g))
}

/// Subtracts the masked mean; refuses a standard deviation below `min_std`. Returns the mean.
fn center(x: &mut [f64], m: &[f64], side: Side, min_std: f64) -> Result<f64, OffsetError> {
    let n: f64 = m.iter().sum();
    let mean = if n > 0.0 { x.iter().zip(m).map(|(a, b)| a * b).sum::<f64>() / n } else { 0.0 };
    let var = if n > 1.0 { x.iter().zip(m).map(|(a, b)| b * (a - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    let std = var.sqrt();
    // A NaN deviation (a NaN pose) is refused too.
    if std.is_nan() || std < min_std || n <= 1.0 {
        return Err(OffsetError::ConstantRate { side, std_rad_s: std, min_rad_s: min_std });
    }
    for a in x.iter_mut() {
        *a -= mean;
    }
    Ok(mean)
}

/// Running sums of a masked Pearson correlation.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    n: f64,
    x: f64,
    y: f64,
    xx: f64,
    yy: f64,
    xy: f64,
}

impl Sums {
    /// Over `i`, pairs `(x[i], y[i])` where both masks are 1 (values are 0 where masked out):
    /// [`Sums::of_lags`] at the one lag 0.
    fn of(x: &[f64], mx: &[f64], y: &[f64], my: &[f64]) -> Sums {
        let [s] = Self::of_lags::<1>(x, mx, y, my);
        s
    }

    /// [`Sums::of`] of `x` against `y[l..l + x.len()]` for the `W` lags `l = 0..W` at once, when
    /// neither side has a masked-out sample there (`x_sums`: the sums of `x` alone, the same at
    /// every such lag). Each lag's sums are taken in the order of [`Sums::of`], where a mask of 1
    /// multiplies exactly, so they are the same bit for bit; the lags lie side by side in vector
    /// lanes. `y` holds `x.len() + W − 1` values.
    fn of_unmasked_lags<const W: usize>(x: &[f64], y: &[f64], x_sums: &Sums) -> [Sums; W] {
        let (mut sy, mut yy, mut xy) = ([0.0; W], [0.0; W], [0.0; W]);
        for (&a, w) in x.iter().zip(y.windows(W)) {
            let w: &[f64; W] = w.try_into().unwrap_or(&[0.0; W]);
            for k in 0..W {
                sy[k] += w[k];
                yy[k] += w[k] * w[k];
                xy[k] += a * w[k];
            }
        }
        std::array::from_fn(|k| Sums { y: sy[k], yy: yy[k], xy: xy[k], ..*x_sums })
    }

    /// The sums of `x` against `y[l..l + x.len()]` for the `W` lags `l = 0..W` at once, over `i`
    /// in order (a masked-out value is 0 and its mask zeroes the other side's), the lags side by
    /// side in vector lanes: each lag's sums are the same bit for bit whatever `W`. `y` and `my`
    /// hold `x.len() + W − 1` values.
    fn of_lags<const W: usize>(x: &[f64], mx: &[f64], y: &[f64], my: &[f64]) -> [Sums; W] {
        let mut s = [[0.0; W]; 6];
        for (((&xi, &mxi), yw), myw) in x.iter().zip(mx).zip(y.windows(W)).zip(my.windows(W)) {
            let yw: &[f64; W] = yw.try_into().unwrap_or(&[0.0; W]);
            let myw: &[f64; W] = myw.try_into().unwrap_or(&[0.0; W]);
            for k in 0..W {
                let (a, b) = (xi * myw[k], yw[k] * mxi);
                s[0][k] += mxi * myw[k];
                s[1][k] += a;
                s[2][k] += b;
                s[3][k] += a * a;
                s[4][k] += b * b;
                s[5][k] += a * b;
            }
        }
        std::array::from_fn(|k| Sums { n: s[0][k], x: s[1][k], y: s[2][k], xx: s[3][k], yy: s[4][k], xy: s[5][k] })
    }

    fn add(&mut self, a: f64, b: f64) {
        self.n += 1.0;
        self.x += a;
        self.y += b;
        self.xx += a * a;
        self.yy += b * b;
        self.xy += a * b;
    }

    fn pearson(&self) -> f64 {
        if self.n < 3.0 {
            return f64::NAN;
        }
        let cov = self.xy - self.x * self.y / self.n;
        let vx = self.xx - self.x * self.x / self.n;
        let vy = self.yy - self.y * self.y / self.n;
        if vx <= 0.0 || vy <= 0.0 {
            return f64::NAN;
        }
        cov / (vx * vy).sqrt()
    }
}

/// [`Sums::of`] of `x` against `y[l..l + x.len()]` at every lag `l < n_lags` (`y`: at least
/// `x.len() + n_lags − 1` values), the same bit for bit: blocks of [`LAG_LANES`] lags where no
/// sample of either side is masked out take [`Sums::of_unmasked_lags`] (half the operations),
/// the others [`Sums::of_lags`], the last few lags [`Sums::of`].
fn lag_sums(x: &[f64], mx: &[f64], y: &[f64], my: &[f64], n_lags: usize) -> Vec<Sums> {
    let n = x.len();
    // A term with a mask of 0 adds ±0 to every sum, which changes no sum (a sum from +0 never
    // becomes −0): so x's masked-out ends can be left out, and the rest must be unmasked.
    let first = mx.iter().position(|&m| m != 0.0).unwrap_or(n);
    let last = mx.iter().rposition(|&m| m != 0.0).map_or(first, |i| i + 1);
    let inner = &x[first..last];
    let x_whole = mx[first..last].iter().all(|&m| m == 1.0);
    let mut x_sums = Sums::default();
    for &a in inner {
        x_sums.n += 1.0;
        x_sums.x += a;
        x_sums.xx += a * a;
    }
    // masked_before[j]: masked-out samples of y before j.
    let masked_before: Vec<u32> = std::iter::once(0)
        .chain(my.iter().scan(0u32, |c, &m| {
            *c += u32::from(m != 1.0);
            Some(*c)
        }))
        .collect();
    let mut out = Vec::with_capacity(n_lags);
    let mut l = 0;
    while l < n_lags {
        let (from, to) = (l + first, l + last + LAG_LANES - 1);
        if x_whole && l + LAG_LANES <= n_lags && masked_before[to] == masked_before[from] {
            out.extend(Sums::of_unmasked_lags::<LAG_LANES>(inner, &y[from..to], &x_sums));
            l += LAG_LANES;
        } else if l + MASKED_LAG_LANES <= n_lags {
            let (y, my) = (&y[l..l + n + MASKED_LAG_LANES - 1], &my[l..l + n + MASKED_LAG_LANES - 1]);
            out.extend(Sums::of_lags::<MASKED_LAG_LANES>(x, mx, y, my));
            l += MASKED_LAG_LANES;
        } else {
            out.push(Sums::of(x, mx, &y[l..l + n], &my[l..l + n]));
            l += 1;
        }
    }
    out
}

/// The highest local maximum outside the main lobe around `best` and its lag index (module doc,
/// step 4); when the lobe covers every valid lag, the higher value at the lobe's two ends.
fn second_peak(ncc: &[f64], best: usize) -> (f64, usize) {
    let finite = |l: usize| ncc.get(l).is_some_and(|v| v.is_finite());
    let lowest = ncc.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
    let half = 0.5 * (ncc[best] + lowest);
    // Right end of the lobe: below half height, then down to the local minimum.
    let mut right = best;
    while finite(right + 1) && ncc[right] > half {
        right += 1;
    }
    while finite(right + 1) && ncc[right + 1] <= ncc[right] {
        right += 1;
    }
    let mut left = best;
    while left > 0 && finite(left - 1) && ncc[left] > half {
        left -= 1;
    }
    while left > 0 && finite(left - 1) && ncc[left - 1] <= ncc[left] {
        left -= 1;
    }
    let mut out: Option<(f64, usize)> = None;
    for l in (0..ncc.len()).filter(|&l| (l < left || l > right) && finite(l)) {
        let v = ncc[l];
        let lower = |n: Option<usize>| n.is_none_or(|n| !finite(n) || ncc[n] <= v);
        if lower(l.checked_sub(1)) && lower(Some(l + 1)) && out.is_none_or(|(b, _)| v > b) {
            out = Some((v, l));
        }
    }
    out.unwrap_or_else(|| if ncc[left] >= ncc[right] { (ncc[left], left) } else { (ncc[right], right) })
}

/// Half-width, in grid lags, of the window the peak is fitted on: the contiguous lags around
/// `best` whose correlation is within [`TOP_OF_LOBE`] of the depth (peak − lowest correlation)
/// below the peak, made symmetric about `best`; at least 1, at most [`MAX_FIT_HALF_WIDTH`].
/// `best` must have finite neighbours.
fn fit_half_width(ncc: &[f64], best: usize) -> usize {
    let finite = |l: usize| ncc.get(l).is_some_and(|v| v.is_finite());
    let lowest = ncc.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
    let floor = ncc[best] - TOP_OF_LOBE * (ncc[best] - lowest);
    let (mut lo, mut hi) = (best - 1, best + 1);
    while lo > 0 && finite(lo - 1) && ncc[lo - 1] >= floor && best - lo < MAX_FIT_HALF_WIDTH {
        lo -= 1;
    }
    while finite(hi + 1) && ncc[hi + 1] >= floor && hi - best < MAX_FIT_HALF_WIDTH {
        hi += 1;
    }
    (best - lo).min(hi - best)
}

/// Vertex, in steps from the middle sample, of the least-squares parabola through `ys` sampled
/// at `x = −h…h` (`ys.len() = 2h + 1`); `None` when it opens upwards, a value is not finite, or
/// the vertex falls outside the window. Many points average out the ripple that sample phases
/// leave on the correlation of real data, which moves a three-point vertex by milliseconds.
fn parabola_vertex(ys: &[f64]) -> Option<f64> {
    let h = (ys.len() / 2) as f64;
    let y0 = ys[ys.len() / 2];
    // Normal equations of y = a + b·x + c·x² (the odd sums vanish on a symmetric window).
    let (mut s0, mut s2, mut s4, mut sy, mut sxy, mut sx2y) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (k, &y) in ys.iter().enumerate() {
        let x = k as f64 - h;
        let y = y - y0;
        s0 += 1.0;
        s2 += x * x;
        s4 += x * x * x * x;
        sy += y;
        sxy += x * y;
        sx2y += x * x * y;
    }
    let b = sxy / s2;
    let c = (s0 * sx2y - s2 * sy) / (s0 * s4 - s2 * s2);
    let vertex = -b / (2.0 * c);
    (c < 0.0 && vertex.is_finite() && vertex.abs() <= h).then_some(vertex)
}

/// One trajectory's stamps (seconds after the grid origin) and orientations, for the rate at any
/// time.
struct Track {
    t: Vec<f64>,
    q: Vec<UnitQuaternion<f64>>,
    /// `log(q[i]⁻¹ q[i + 1])`, the slerp's rotation from each sample to the next: computed once
    /// here, not at every time that falls between them.
    delta: Vec<Vector3<f64>>,
    max_gap_s: f64,
}

impl Track {
    fn new(stamps: &[i64], traj: &Trajectory, origin_ns: i64, max_gap_ns: i64) -> Track {
        let q: Vec<UnitQuaternion<f64>> = traj.poses.iter().map(|p| p.unit_quaternion()).collect();
        Track {
            t: stamps.iter().map(|&s| ns_to_s(s.saturating_sub(origin_ns))).collect(),
            delta: q.windows(2).map(|w| so3_log(&(w[0].inverse() * w[1]))).collect(),
            q,
            max_gap_s: ns_to_s(max_gap_ns),
        }
    }

    /// Orientation at `t` by slerp between the bracketing samples; `None` outside the span or in
    /// a gap wider than the max gap. `from` is where the search for the samples starts (see
    /// [`Track::after`]).
    fn orientation(&self, t: f64, from: &mut usize) -> Option<UnitQuaternion<f64>> {
        let n = self.t.len();
        let i = self.after(t, from);
        if i == 0 {
            return None;
        }
        if i == n {
            return (self.t[n - 1] == t).then(|| self.q[n - 1]);
        }
        let (ta, tb) = (self.t[i - 1], self.t[i]);
        let span = tb - ta;
        if span > self.max_gap_s {
            return None;
        }
        let s = (t - ta) / span;
        Some(self.q[i - 1] * so3_exp(&(self.delta[i - 1] * s)))
    }

    /// Index of the first stamp after `t` (`partition_point(|s| s <= t)`). Searched forward from
    /// `*from` when every stamp before it is at most `t`, as on a rising grid of times, else by
    /// bisection; `*from` is left at the answer.
    fn after(&self, t: f64, from: &mut usize) -> usize {
        let mut i = (*from).min(self.t.len());
        if i == 0 || self.t[i - 1] <= t {
            while self.t.get(i).is_some_and(|&s| s <= t) {
                i += 1;
            }
        } else {
            i = self.t.partition_point(|&s| s <= t);
        }
        *from = i;
        i
    }

    /// The rates `|ω(t)| = angle(R(t−h/2)ᵀ R(t+h/2)) / h` (rad/s) at rising times: each call
    /// continues the sample search where the previous one stopped.
    fn rates(&self, h: f64) -> impl FnMut(f64) -> Option<f64> + '_ {
        let (mut lo, mut hi) = (0, 0);
        move |t| {
            let a = self.orientation(t - 0.5 * h, &mut lo)?;
            let b = self.orientation(t + 0.5 * h, &mut hi)?;
            let d = a.inverse() * b;
            Some(2.0 * d.imag().norm().atan2(d.w.abs()) / h)
        }
    }
}

#[cfg(test)]
mod tests;
