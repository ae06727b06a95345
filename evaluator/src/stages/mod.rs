//! The metric rules both drivers run, each written once (STYLE.md, "one rule, two drivers"):
//! [`crate::eval`] (batch) and [`crate::stream`] (live) are thin drivers that decide only where
//! the values are kept and when a decision can be made.
//!
//! * [`pairs`]: RPE pair selection, over every pose or a bounded ring.
//! * [`knots`]: the robustness knot merge, reporting to a sink, and the robustness section.
//! * [`motion`]: motion statistics over an exact or a binned store.
//! * [`explain_unmatched`]: why no estimate pose matched; [`fit_alignment`]: the final alignment.
//!
//! Batch-only rules say so where they live: evo's walk of the shorter trajectory
//! ([`crate::associate`]), `--robustness-align se3`, all-pairs angles ([`crate::relative`]) and
//! drift ([`crate::drift`]).

pub(crate) mod knots;
pub(crate) mod motion;
pub(crate) mod pairs;

use crate::align::{AlignError, AlignMethod, Alignment, UmeyamaSums, origin_alignment};
use crate::associate::{AssociationMethod, AssociationOptions, Unmatched};
use crate::options::EvalOptions;
use crate::report::{AssociationSection, RpeSection};
use crate::stats::ErrorStats;
use posegauge_shared::Pose;
use posegauge_shared::time::ns_to_s;

/// The alignment `method` of the matched pairs: identity, the origin alignment of the first pair
/// `(estimate, reference)`, or the Umeyama fit of `sums` with its closed-form SSE.
pub(crate) fn fit_alignment(
    method: AlignMethod,
    (first_est, first_ref): (&Pose, &Pose),
    sums: &UmeyamaSums,
) -> Result<(Alignment, Option<f64>), AlignError> {
    Ok(match method {
        AlignMethod::None => (Alignment::identity(AlignMethod::None), None),
        AlignMethod::Origin => (origin_alignment(first_est, first_ref), None),
        method => {
            let sol = sums.solve(method)?;
            (sol.alignment, Some(sol.sse))
        }
    })
}

/// The report's `rpe` section of `opts` with its statistics.
pub(crate) fn rpe_section(
    opts: &EvalOptions,
    translation_m: Option<ErrorStats>,
    rotation_deg: Option<ErrorStats>,
) -> RpeSection {
    let (delta, all_pairs) = (opts.rpe.delta, opts.rpe.all_pairs);
    let pairs_from = if opts.pairs_from_reference { "reference" } else { "estimate" };
    RpeSection { delta: delta.value(), delta_unit: delta.unit(), all_pairs, pairs_from, translation_m, rotation_deg }
}

/// The report's `association` section: `poses` (reference, estimate) taken, `matched` pairs, which
/// trajectory was `walked`.
pub(crate) fn association_section(
    opts: &AssociationOptions,
    method: AssociationMethod,
    (reference_poses, estimate_poses): (u64, u64),
    matched: u64,
    unmatched: (u64, Unmatched),
    walked: &'static str,
) -> AssociationSection {
    AssociationSection {
        method,
        max_dt_s: ns_to_s(opts.max_dt_ns),
        max_gap_s: ns_to_s(opts.max_gap_ns),
        t_offset_s: ns_to_s(opts.t_offset_ns),
        t_offset_estimate: None,
        t_start_s: None,
        t_end_s: None,
        reference_poses,
        estimate_poses,
        matched,
        unmatched: unmatched.0,
        unmatched_by_reason: unmatched.1,
        walked,
    }
}

/// Why no estimate pose matched, by reason (both methods associate by nearest stamp; a stream
/// adds the samples its bounded buffers lost).
pub(crate) fn explain_unmatched(u: &Unmatched, opts: &AssociationOptions, lost_to_buffers: u64) -> String {
    let (b, a, g) = (u.before_reference, u.after_reference, u.reference_gap);
    let gap = ns_to_s(opts.max_gap_ns);
    let offset = ns_to_s(opts.t_offset_ns);
    let lost = if lost_to_buffers > 0 {
        format!(", {lost_to_buffers} lost to the stream's bounded buffers")
    } else {
        String::new()
    };
    format!(
        "{b} before the reference, {a} after it, {g} in reference gaps (reference poses more than max-gap {gap} s apart), {} with no reference pose within max-dt {} s, {} not nearest{lost} (t-offset {offset} s)",
        u.no_reference_within_max_dt,
        ns_to_s(opts.max_dt_ns),
        u.not_nearest
    )
}

/// Frame warning bound, rotation: with `--robustness-align none` the robustness metric compares
/// world-frame velocities, so a rotation `θ` between the two world frames alone gives a velocity
/// error of `2·sin(θ/2)·|v|` (9 % of the speed at 5°). The report warns
/// (`robustness.frame_warning`, `warnings[]` code `robustness_frames_apart`) when the alignment
/// that takes the estimate into the reference frame (the report's se3/sim3 fit, or an se3
/// Umeyama fit of all matched pairs for the other `--align` methods) rotates by more than this.
/// How far it moves the estimate's centroid is reported too (`translation_m`) but is no part of
/// the bound: a translation between the frames changes no velocity. Measured on the shared data:
/// freiburg1_xyz rgbdslam 2.2° (R_p 0.604, 0.608 with se3: no warning), fr2_desk ORB 132.7°
/// (0.166 against 0.811), rpg MH_04 estimate 0 130.5° (0.005 against 0.358), V102 26.4°.
pub const FRAME_WARN_ROTATION_DEG: f64 = 5.0;

/// Seconds rounded up to a tidy value (two significant digits).
pub(crate) fn tidy_ceil_s(v: f64) -> f64 {
    if v <= 0.0 {
        return v;
    }
    let p = 10f64.powi(1 - v.log10().floor() as i32);
    (v * p - 1e-9).ceil() / p
}
