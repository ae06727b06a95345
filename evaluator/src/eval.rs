//! The batch evaluation behind `posegauge eval`: association, alignment, APE, RPE, drift,
//! robustness and motion statistics of one estimate against one reference, into a [`Report`];
//! [`evaluate_with_series`] also keeps the per-sample values behind it for the figures.

use crate::align::{AlignError, AlignMethod, Alignment, UmeyamaSums, origin_alignment};
use crate::associate::{AssociateError, Association, AssociationMethod, AssociationOptions, Unmatched, associate};
use crate::drift::{KittiDrift, RpgLength, kitti_drift, rpg_relative_errors};
use crate::relative::{DeltaUnit, PairError, PairOptions, ape_errors, pairs_from_delta, rpe_errors};
use crate::report::*;
use crate::robustness::{
    KnotState, RobustnessAccumulator, RobustnessOptions, Thresholds, discrete_auc, f_score, knot_states,
};
use crate::series::{
    Abscissa, ApeSample, MotionSample, PlotSeries, PositionSample, RelativeSeries, RpeSample, SplineSeries,
    VelocityErrorSample,
};
use crate::stats::ErrorStats;
use posegauge_shared::pose::rotation_angle_rad;
use posegauge_shared::se3::isometry_from_pose;
use posegauge_shared::time::ns_to_s;
use posegauge_shared::{Hint, Pose, Trajectory};

/// Alignment applied before the robustness metric (`--robustness-align`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustnessAlign {
    /// The estimate is already in the reference frame (SubT-MRS convention).
    None,
    /// `G = Q₀P₀⁻¹` from the first associated pair.
    Origin,
    /// The Umeyama SE(3) alignment of the association (batch only).
    Se3,
}

/// Every option of `posegauge eval`.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Time association.
    pub association: AssociationOptions,
    /// Alignment for APE/RPE.
    pub align: AlignMethod,
    /// Fit the alignment on the first N matched pairs only.
    pub n_to_align: Option<usize>,
    /// RPE pairs.
    pub rpe: PairOptions,
    /// Choose RPE pairs on the reference instead of the estimate.
    pub pairs_from_reference: bool,
    /// Robustness options.
    pub robustness: RobustnessOptions,
    /// Robustness alignment.
    pub robustness_align: RobustnessAlign,
    /// The authors' discrete threshold sum instead of the closed form.
    pub thresholds: Option<Thresholds>,
    /// Compute KITTI segment drift (100…800 m).
    pub kitti: bool,
    /// Compute rpg sub-trajectory relative errors (10…50 % of the path).
    pub rpg: bool,
    /// An RPE delta, or KITTI/rpg lengths, giving no pair at all is an error
    /// ([`EvalError::NoPairs`], naming the largest delta that works) instead of a report without
    /// those statistics (`posegauge eval` sets it).
    pub require_pairs: bool,
}

impl Default for EvalOptions {
    /// evo's defaults (`--associate nearest --max-dt 0.01 --align se3 --delta 1 --delta-unit
    /// frames`) and METRICS.md's robustness defaults; no drift metrics.
    fn default() -> Self {
        Self {
            association: AssociationOptions::default(),
            align: AlignMethod::Se3,
            n_to_align: None,
            rpe: PairOptions { delta: 1.0, unit: DeltaUnit::Frames, all_pairs: false },
            pairs_from_reference: false,
            robustness: RobustnessOptions::default(),
            robustness_align: RobustnessAlign::None,
            thresholds: None,
            kitti: false,
            rpg: false,
            require_pairs: false,
        }
    }
}

/// Why an evaluation cannot produce a report.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Association impossible.
    #[error(transparent)]
    Associate(#[from] AssociateError),
    /// No pose matched.
    #[error("no estimate pose matched the reference: {0}")]
    NoMatches(String),
    /// Alignment impossible.
    #[error(transparent)]
    Align(#[from] AlignError),
    /// RPE pairs impossible.
    #[error(transparent)]
    Pairs(#[from] PairError),
    /// The RPE delta, or the KITTI/rpg segment lengths, give no pair at all.
    #[error("{0}")]
    NoPairs(String),
    /// The robustness metric has no reference velocity.
    #[error(
        "the reference has no valid velocity sample: it needs 4 consecutive valid knots (knot spacing {spacing_s} s, max gap {gap_s} s)"
    )]
    NoReferenceVelocity {
        /// Knot spacing, s.
        spacing_s: f64,
        /// Max gap, s.
        gap_s: f64,
    },
}

/// Grid of the F-score curve in the report: τ = 0, 0.01, …, 1.0 (m/s or rad/s).
pub const CURVE_STEPS: usize = 100;
/// Step of the F-score curve grid.
pub const CURVE_STEP: f64 = 0.01;

fn explain_unmatched(u: &Unmatched, opts: &AssociationOptions) -> String {
    let (b, a, g) = (u.before_reference, u.after_reference, u.reference_gap);
    let gap = ns_to_s(opts.max_gap_ns);
    let offset = ns_to_s(opts.t_offset_ns);
    match opts.method {
        AssociationMethod::Interpolate => format!(
            "{b} before the reference, {a} after it, {g} in reference gaps wider than max-gap {gap} s (t-offset {offset} s)"
        ),
        _ => format!(
            "{b} before the reference, {a} after it, {g} in reference gaps (reference poses more than max-gap {gap} s apart), {} with no reference pose within max-dt {} s, {} not nearest (t-offset {offset} s)",
            u.no_reference_within_max_dt,
            ns_to_s(opts.max_dt_ns),
            u.not_nearest
        ),
    }
}

/// Evaluates `est` against `reference`.
pub fn evaluate(reference: &Trajectory, est: &Trajectory, opts: &EvalOptions) -> Result<Report, EvalError> {
    run(reference, est, opts, None, None)
}

/// Evaluates `est` against `reference` like [`evaluate`] (the same code path and the same report,
/// bit for bit) and also returns the per-sample values behind the report, for the figures.
pub fn evaluate_with_series(
    reference: &Trajectory,
    est: &Trajectory,
    opts: &EvalOptions,
) -> Result<(Report, PlotSeries), EvalError> {
    let (mut relative, mut spline) = (RelativeSeries::default(), SplineSeries::default());
    let report = run(reference, est, opts, Some(&mut relative), Some(&mut spline))?;
    let abscissa =
        if reference.stamps_ns.is_some() && est.stamps_ns.is_some() { Abscissa::StampNs } else { Abscissa::Index };
    let stamps = reference.stamps_ns.as_deref().filter(|_| abscissa == Abscissa::StampNs);
    let reference_positions = reference
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| PositionSample { at: stamps.map_or(i as i64, |s| s[i]), position_m: p.translation })
        .collect();
    Ok((
        report,
        PlotSeries {
            abscissa,
            reference: reference_positions,
            ape: relative.ape,
            rpe: relative.rpe,
            knot_spacing_ns: opts.robustness.knot_spacing_ns,
            velocity_error: spline.velocity_error,
            dropouts_ns: spline.dropouts_ns,
            motion_reference: spline.motion_reference,
            motion_estimate: spline.motion_estimate,
        },
    ))
}

/// The one evaluation behind [`evaluate`] and [`evaluate_with_series`]: the series sinks are
/// filled only when given, with copies of the values the statistics are computed from.
fn run(
    reference: &Trajectory,
    est: &Trajectory,
    opts: &EvalOptions,
    relative_series: Option<&mut RelativeSeries>,
    spline_series: Option<&mut SplineSeries>,
) -> Result<Report, EvalError> {
    let association = associate(reference, est, &opts.association)?;
    if association.pairs.is_empty() {
        return Err(EvalError::NoMatches(explain_unmatched(&association.unmatched, &opts.association)));
    }
    let alignment = fit_alignment(&association, est, opts)?;
    let refs = &association.reference_poses;
    let robustness_alignment = match opts.robustness_align {
        RobustnessAlign::None => None,
        RobustnessAlign::Origin => Some(origin_alignment(&est.poses[association.pairs[0].est_index], &refs[0])),
        RobustnessAlign::Se3 => Some(se3_of(&association, est, opts)?),
    };
    // Robustness and motion are independent of APE/RPE: they run on a second thread.
    let (relative, spline) = std::thread::scope(|s| {
        let spline =
            s.spawn(|| robustness_and_motion(reference, est, robustness_alignment.as_ref(), opts, spline_series));
        let relative = relative_metrics(&association, &alignment, est, opts, relative_series);
        (relative, spline.join())
    });
    let (ape, rpe, kitti, rpg) = relative?;
    let (robustness, motion) = match spline {
        Ok(result) => result,
        Err(panic) => std::panic::resume_unwind(panic),
    };
    let (mut robustness, robustness_not_computed) = match robustness {
        Ok(section) => (Some(section), None),
        Err(why) => (None, Some(why)),
    };
    let mut warnings = input_hints(reference, est);
    if opts.robustness_align == RobustnessAlign::None
        && let Some(fw) = frame_check(&association, est, &alignment.alignment)
    {
        warnings.push(Hint { code: "robustness_frames_apart", message: fw.message.clone() });
        if let Some(r) = robustness.as_mut() {
            r.frame_warning = Some(fw);
        }
    }
    warnings.extend(plausibility_checks(reference, est, &association, &alignment.alignment, &ape, opts));

    Ok(Report {
        schema: SCHEMA,
        run: RunSection::default(),
        association: AssociationSection {
            method: association.method,
            max_dt_s: ns_to_s(opts.association.max_dt_ns),
            max_gap_s: ns_to_s(opts.association.max_gap_ns),
            t_offset_s: ns_to_s(opts.association.t_offset_ns),
            t_start_s: None,
            t_end_s: None,
            reference_poses: reference.len() as u64,
            estimate_poses: est.len() as u64,
            matched: association.pairs.len() as u64,
            unmatched: association.unmatched.total(),
            unmatched_by_reason: association.unmatched,
            walked: if association.walked_reference { "reference" } else { "estimate" },
        },
        alignment: alignment.alignment,
        ape,
        rpe,
        kitti,
        rpg,
        robustness,
        motion,
        input: InputSection::of(reference, est),
        stream: None,
        robustness_not_computed,
        warnings,
    })
}

type RelativeSections = (ApeSection, RpeSection, Option<KittiDrift>, Option<Vec<RpgLength>>);

/// APE, RPE and the optional drift metrics over the matched pairs.
fn relative_metrics(
    association: &Association,
    alignment: &FittedAlignment,
    est: &Trajectory,
    opts: &EvalOptions,
    series: Option<&mut RelativeSeries>,
) -> Result<RelativeSections, EvalError> {
    let refs = &association.reference_poses;
    let aligned: Vec<Pose> =
        association.pairs.iter().map(|p| alignment.alignment.apply(&est.poses[p.est_index])).collect();
    let (mut ape_t, mut ape_r): (Vec<f64>, Vec<f64>) = refs.iter().zip(&aligned).map(|(q, p)| ape_errors(q, p)).unzip();
    // Copied before the statistics reorder them.
    let at = |k: usize| association.pairs[k].stamp_ns.unwrap_or(association.pairs[k].est_index as i64);
    let mut series = series;
    if let Some(s) = series.as_deref_mut() {
        s.ape = (0..aligned.len())
            .map(|k| ApeSample {
                at: at(k),
                position_m: aligned[k].translation,
                translation_m: ape_t[k],
                rotation_deg: ape_r[k],
            })
            .collect();
    }
    let ape = ApeSection {
        translation_m: ErrorStats::from_errors(&mut ape_t),
        rotation_deg: ErrorStats::from_errors(&mut ape_r),
        translation_sse_closed_form: alignment.closed_form_sse,
    };
    let stamps: Option<Vec<i64>> = association.pairs.iter().map(|p| p.stamp_ns).collect();
    let pair_source = if opts.pairs_from_reference { refs } else { &aligned };
    let ids = pairs_from_delta(pair_source, stamps.as_deref(), &opts.rpe)?;
    if ids.is_empty() && opts.require_pairs {
        return Err(EvalError::NoPairs(no_rpe_pair(pair_source, stamps.as_deref(), opts)));
    }
    let (mut rpe_t, mut rpe_r): (Vec<f64>, Vec<f64>) =
        ids.iter().map(|&(i, j)| rpe_errors(&refs[i], &refs[j], &aligned[i], &aligned[j])).unzip();
    if let Some(s) = series {
        s.rpe = ids
            .iter()
            .zip(rpe_t.iter().zip(&rpe_r))
            .map(|(&(i, j), (&t, &r))| RpeSample { from: at(i), at: at(j), translation_m: t, rotation_deg: r })
            .collect();
    }
    let rpe = RpeSection {
        delta: opts.rpe.delta,
        delta_unit: opts.rpe.unit,
        all_pairs: opts.rpe.all_pairs,
        pairs_from: if opts.pairs_from_reference { "reference" } else { "estimate" },
        translation_m: ErrorStats::from_errors(&mut rpe_t),
        rotation_deg: ErrorStats::from_errors(&mut rpe_r),
    };
    let kitti = opts.kitti.then(|| kitti_drift(refs, &aligned));
    if let Some(k) = &kitti
        && k.segments == 0
        && opts.require_pairs
    {
        return Err(EvalError::NoPairs(format!(
            "--kitti: the matched reference path is {:.3} m over {} poses, shorter than KITTI's shortest segment (100 m): no segment to score; leave out --kitti, or use --rpg (10-50 % of the path) or --delta D --delta-unit meters",
            path_length(refs),
            refs.len()
        )));
    }
    let rpg = opts.rpg.then(|| rpg_relative_errors(refs, &aligned));
    if let Some(r) = &rpg
        && r.iter().all(|l| l.translation_m.is_none())
        && opts.require_pairs
    {
        return Err(EvalError::NoPairs(format!(
            "--rpg: the matched reference path is {:.3} m over {} poses: its sub-trajectories of 10-50 % of the path (whole metres, ending within 20 % of their length) give no pair; rpg needs at least 2 m of path, or use --delta D --delta-unit meters",
            path_length(refs),
            refs.len()
        )));
    }
    Ok((ape, rpe, kitti, rpg))
}

/// Robustness and motion statistics; `None` for both when either file has no stamps.
fn robustness_and_motion(
    reference: &Trajectory,
    est: &Trajectory,
    g: Option<&Alignment>,
    opts: &EvalOptions,
    series: Option<&mut SplineSeries>,
) -> (Result<RobustnessSection, RobustnessNotComputed>, Option<MotionSection>) {
    let (Some(rs), Some(es)) = (&reference.stamps_ns, &est.stamps_ns) else {
        let why = RobustnessNotComputed::new(
            "the files have no stamps (velocities need time)",
            Some(
                "give the KITTI files their times files (--kitti-times FILE) or use stamped formats (TUM, EuRoC)"
                    .into(),
            ),
        );
        return (Err(why), None);
    };
    let est_poses = est.poses.iter().map(|p| isometry_from_pose(&g.map_or(*p, |g| g.apply(p))));
    let ref_poses = reference.poses.iter().map(isometry_from_pose);
    let est_shifted: Vec<i64> = es.iter().map(|&t| t.saturating_add(opts.association.t_offset_ns)).collect();
    let ref_knots = knot_states(rs, ref_poses, &opts.robustness);
    let est_knots = knot_states(&est_shifted, est_poses, &opts.robustness);
    let mut series = series;
    let robustness = robustness_section(&ref_knots, &est_knots, opts, series.as_deref_mut())
        .map_err(|_| no_reference_velocity(reference, rs, &opts.robustness));
    let dt = opts.robustness.knot_spacing_ns;
    let motion =
        MotionSection { reference: motion_of(reference, &ref_knots, dt), estimate: motion_of(est, &est_knots, dt) };
    if let Some(s) = series {
        s.motion_reference = ref_knots.iter().map(|k| MotionSample::at_knot(k, dt)).collect();
        s.motion_estimate = est_knots.iter().map(|k| MotionSample::at_knot(k, dt)).collect();
    }
    (robustness, Some(motion))
}

struct FittedAlignment {
    alignment: Alignment,
    closed_form_sse: Option<f64>,
}

fn umeyama_sums(association: &Association, est: &Trajectory, n: Option<usize>) -> UmeyamaSums {
    let mut sums = UmeyamaSums::default();
    let take = n.unwrap_or(usize::MAX);
    for (p, q) in association.pairs.iter().zip(&association.reference_poses).take(take) {
        sums.push(&est.poses[p.est_index].translation, &q.translation);
    }
    sums
}

fn se3_of(association: &Association, est: &Trajectory, opts: &EvalOptions) -> Result<Alignment, EvalError> {
    Ok(umeyama_sums(association, est, opts.n_to_align).solve(AlignMethod::Se3)?.alignment)
}

fn fit_alignment(
    association: &Association,
    est: &Trajectory,
    opts: &EvalOptions,
) -> Result<FittedAlignment, EvalError> {
    let (first_est, first_ref) = (&est.poses[association.pairs[0].est_index], &association.reference_poses[0]);
    Ok(match opts.align {
        AlignMethod::None => {
            FittedAlignment { alignment: Alignment::identity(AlignMethod::None), closed_form_sse: None }
        }
        AlignMethod::Origin => {
            FittedAlignment { alignment: origin_alignment(first_est, first_ref), closed_form_sse: None }
        }
        method => {
            let sums = umeyama_sums(association, est, opts.n_to_align);
            let sol = sums.solve(method)?;
            // The closed form describes the fitted pairs; it equals the APE SSE when all are fitted.
            let all_fitted = sums.count() == association.pairs.len() as u64;
            FittedAlignment { alignment: sol.alignment, closed_form_sse: all_fitted.then_some(sol.sse) }
        }
    })
}

fn robustness_section(
    ref_knots: &[KnotState],
    est_knots: &[KnotState],
    opts: &EvalOptions,
    mut series: Option<&mut SplineSeries>,
) -> Result<RobustnessSection, EvalError> {
    let kappa = opts.robustness.kappa;
    let knot_ns = |k: &KnotState| k.knot.saturating_mul(opts.robustness.knot_spacing_ns);
    let mut acc = RobustnessAccumulator::default();
    let (mut dv, mut dw) = (Vec::new(), Vec::new());
    let (mut i, mut j) = (0, 0);
    while i < ref_knots.len() || j < est_knots.len() {
        match (ref_knots.get(i), est_knots.get(j)) {
            (Some(r), Some(e)) if r.knot == e.knot => {
                let (a, b) = acc.push_both(r, e, kappa);
                dv.push(a);
                dw.push(b);
                if let Some(s) = series.as_deref_mut() {
                    s.velocity_error.push(VelocityErrorSample {
                        t_ns: knot_ns(r),
                        linear_m_per_s: a,
                        angular_rad_per_s: b,
                    });
                }
                i += 1;
                j += 1;
            }
            (Some(r), Some(e)) if r.knot < e.knot => {
                acc.push_reference_only();
                if let Some(s) = series.as_deref_mut() {
                    s.dropouts_ns.push(knot_ns(r));
                }
                i += 1;
            }
            (Some(r), None) => {
                acc.push_reference_only();
                if let Some(s) = series.as_deref_mut() {
                    s.dropouts_ns.push(knot_ns(r));
                }
                i += 1;
            }
            _ => {
                acc.push_estimate_only();
                j += 1;
            }
        }
    }
    let Some((closed_p, closed_r)) = acc.value() else {
        return Err(EvalError::NoReferenceVelocity {
            spacing_s: ns_to_s(opts.robustness.knot_spacing_ns),
            gap_s: ns_to_s(opts.robustness.knot_max_gap_ns),
        });
    };
    dv.sort_unstable_by(f64::total_cmp);
    dw.sort_unstable_by(f64::total_cmp);
    let g = acc.reference_samples;
    let (r_p, r_r) = match &opts.thresholds {
        None => (closed_p, closed_r),
        Some(th) => (discrete_auc(&dv, g, kappa, th), discrete_auc(&dw, g, kappa, th)),
    };
    let taus: Vec<f64> = (0..=CURVE_STEPS).map(|k| k as f64 * CURVE_STEP).collect();
    let curve = Curve {
        x: taus.iter().map(|t| (-kappa * t).exp()).collect(),
        f_p: taus.iter().map(|&t| f_score(&dv, g, t)).collect(),
        f_r: taus.iter().map(|&t| f_score(&dw, g, t)).collect(),
        tau: taus,
    };
    Ok(RobustnessSection {
        r_p,
        r_r,
        method: if opts.thresholds.is_some() { "discrete" } else { "closed_form" },
        thresholds: opts.thresholds,
        reference_samples: g,
        estimate_samples: acc.matched_samples + acc.unverifiable_estimate_samples,
        matched_samples: acc.matched_samples,
        unverifiable_estimate_samples: acc.unverifiable_estimate_samples,
        knot_spacing_s: ns_to_s(opts.robustness.knot_spacing_ns),
        knot_max_gap_s: ns_to_s(opts.robustness.knot_max_gap_ns),
        spline: opts.robustness.spline.into(),
        angular_frame: opts.robustness.angular_frame,
        align: opts.robustness_align,
        kappa,
        linear_error_m_per_s: ErrorStats::from_errors(&mut dv.clone()),
        angular_error_rad_per_s: ErrorStats::from_errors(&mut dw.clone()),
        curve,
        frame_warning: None,
    })
}

fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    // Linear interpolation between closest ranks (numpy's default).
    if sorted.is_empty() {
        return None;
    }
    let h = p / 100.0 * (sorted.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

fn motion_of(t: &Trajectory, knots: &[KnotState], spacing_ns: i64) -> Motion {
    let duration_s = t.stamps_ns.as_ref().and_then(|s| Some(ns_to_s(s.last()? - s.first()?))).unwrap_or(0.0);
    let samples = || knots.iter().map(|k| MotionSample::at_knot(k, spacing_ns));
    let mut speed: Vec<f64> = samples().map(|m| m.speed_m_per_s).collect();
    let mut rate: Vec<f64> = samples().map(|m| m.angular_rate_deg_per_s).collect();
    let mut accel: Vec<f64> = samples().map(|m| m.acceleration_m_per_s2).collect();
    for v in [&mut speed, &mut rate, &mut accel] {
        v.sort_unstable_by(f64::total_cmp);
    }
    Motion {
        duration_s,
        length_m: t.path_length_m(),
        knots: knots.len() as u64,
        max_speed_m_per_s: speed.last().copied(),
        p95_speed_m_per_s: percentile(&speed, 95.0),
        mean_speed_m_per_s: (!speed.is_empty()).then(|| speed.iter().sum::<f64>() / speed.len() as f64),
        max_angular_rate_deg_per_s: rate.last().copied(),
        p95_angular_rate_deg_per_s: percentile(&rate, 95.0),
        max_acceleration_m_per_s2: accel.last().copied(),
        p95_acceleration_m_per_s2: percentile(&accel, 95.0),
    }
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
/// w-first quaternion check: the APE rotation median above which, with positions fitting
/// (APE translation rmse within [`W_FIRST_MAX_TRANSLATION_FRACTION`] of the extent), the
/// quaternion columns look swapped.
pub const W_FIRST_MEDIAN_DEG: f64 = 150.0;
/// See [`W_FIRST_MEDIAN_DEG`].
pub const W_FIRST_MAX_TRANSLATION_FRACTION: f64 = 0.25;
/// Unit check: an estimate/reference matched path-length ratio above this (or below its inverse)
/// is a warning, unless a scale is aligned (sim3, scale).
pub const UNIT_RATIO: f64 = 10.0;
/// Coverage check: a matched span below this fraction of the estimate's or the reference's
/// duration is a warning.
pub const MIN_COVERAGE: f64 = 0.5;

/// The readers' hints of both files, each message prefixed with its file.
fn input_hints(reference: &Trajectory, est: &Trajectory) -> Vec<Hint> {
    let mut out = Vec::new();
    for (name, t) in [("reference", reference), ("estimate", est)] {
        for h in &t.input.hints {
            out.push(Hint { code: h.code, message: format!("{name} file: {}", h.message) });
        }
    }
    out
}

fn path_length(poses: &[Pose]) -> f64 {
    poses.windows(2).map(|w| (w[1].translation - w[0].translation).norm()).sum()
}

/// Diagonal of the bounding box of `poses`' positions, metres.
fn extent(poses: &[Pose]) -> f64 {
    let Some(first) = poses.first() else { return 0.0 };
    let (mut lo, mut hi) = (first.translation, first.translation);
    for p in poses {
        lo = lo.inf(&p.translation);
        hi = hi.sup(&p.translation);
    }
    (hi - lo).norm()
}

/// The frame warning of the report, when the world frames look apart beyond the bound of
/// [`FRAME_WARN_ROTATION_DEG`].
fn frame_check(association: &Association, est: &Trajectory, fitted: &Alignment) -> Option<FrameWarning> {
    let own;
    let a = match fitted.method {
        AlignMethod::Se3 | AlignMethod::Sim3 if fitted.fitted_pairs > 0 => fitted,
        _ => {
            own = umeyama_sums(association, est, None).solve(AlignMethod::Se3).ok()?.alignment;
            &own
        }
    };
    let n = association.pairs.len() as f64;
    let centroid =
        association.pairs.iter().map(|p| est.poses[p.est_index].translation).sum::<nalgebra::Vector3<f64>>() / n;
    let moved = a.scale * (a.rotation * centroid) + a.translation - centroid;
    let rotation_deg = rotation_angle_rad(&a.rotation).to_degrees();
    let translation_m = moved.norm();
    if rotation_deg.is_nan() || rotation_deg <= FRAME_WARN_ROTATION_DEG {
        return None;
    }
    Some(FrameWarning {
        rotation_deg,
        translation_m: Some(translation_m),
        message: format!(
            "the estimate's world frame is rotated {rotation_deg:.1} deg from the reference's ({} alignment; centroid moved {translation_m:.3} m), and robustness compares world-frame velocities unaligned (--robustness-align none): R_p and R_r measure the frame difference too; use --robustness-align se3 unless the estimate is meant to be in the reference frame",
            a.method.name()
        ),
    })
}

/// A rotation read from a TUM file whose quaternion columns were `w x y z`, re-read as they were
/// meant.
fn w_first_reread(r: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    let q = posegauge_shared::pose::matrix_to_quaternion(r);
    // Read as (x, y, z, w) = (w', x', y', z'): the true quaternion is w = x, x = y, y = z, z = w.
    let meant = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.i, q.j, q.k, q.w));
    *meant.to_rotation_matrix().matrix()
}

fn median_of(mut v: Vec<f64>) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// The evaluation's own plausibility checks: w-first quaternions, a unit mismatch, low coverage.
fn plausibility_checks(
    reference: &Trajectory,
    est: &Trajectory,
    association: &Association,
    alignment: &Alignment,
    ape: &ApeSection,
    opts: &EvalOptions,
) -> Vec<Hint> {
    let mut out = Vec::new();
    let refs = &association.reference_poses;
    let matched_est: Vec<Pose> = association.pairs.iter().map(|p| est.poses[p.est_index]).collect();
    let size = extent(refs);
    if let (Some(r), Some(t)) = (&ape.rotation_deg, &ape.translation_m)
        && let Some(median) = r.median
        && median > W_FIRST_MEDIAN_DEG
        && t.rmse <= W_FIRST_MAX_TRANSLATION_FRACTION * size
    {
        let median_with = |est_reread: bool| {
            median_of(
                refs.iter()
                    .zip(&matched_est)
                    .map(|(q, p)| {
                        let (q, p) = if est_reread {
                            (*q, Pose::new(w_first_reread(&p.rotation), p.translation))
                        } else {
                            (Pose::new(w_first_reread(&q.rotation), q.translation), *p)
                        };
                        ape_errors(&q, &alignment.apply(&p)).1
                    })
                    .collect(),
            )
        };
        let (est_m, ref_m) = (median_with(true), median_with(false));
        let which = if est_m < 0.5 * median && est_m <= ref_m {
            format!(
                "the estimate's quaternions look w-first (w x y z): read as w x y z, the median would be {est_m:.1} deg"
            )
        } else if ref_m < 0.5 * median {
            format!(
                "the reference's quaternions look w-first (w x y z): read as w x y z, the median would be {ref_m:.1} deg"
            )
        } else {
            "one file's quaternion columns may be in another order".to_string()
        };
        out.push(Hint {
            code: "quaternions_look_w_first",
            message: format!(
                "APE rotation median is {median:.1} deg while positions fit (APE translation rmse {:.3} m over {size:.3} m of extent): {which}; TUM wants qx qy qz qw after the position",
                t.rmse
            ),
        });
    }
    if !matches!(opts.align, AlignMethod::Sim3 | AlignMethod::Scale) {
        let (le, lr) = (path_length(&matched_est), path_length(refs));
        if lr > 0.0 && le > 0.0 {
            let ratio = le / lr;
            if !(1.0 / UNIT_RATIO..=UNIT_RATIO).contains(&ratio) {
                out.push(Hint {
                    code: "unit_mismatch",
                    message: format!(
                        "the matched estimate path is {ratio:.4} times the reference's ({le:.3} m against {lr:.3} m): are the files in different units (millimetres against metres)? Convert one, or align a scale (--align sim3) for a monocular estimate"
                    ),
                });
            }
        }
    }
    if let (Some(rs), Some(es)) = (&reference.stamps_ns, &est.stamps_ns) {
        let stamps = association.pairs.iter().filter_map(|p| p.stamp_ns);
        let (lo, hi) = stamps.fold((i64::MAX, i64::MIN), |(lo, hi), t| (lo.min(t), hi.max(t)));
        let span = if hi >= lo { ns_to_s(hi - lo) } else { 0.0 };
        let duration = |s: &[i64]| s.first().zip(s.last()).map_or(0.0, |(a, b)| ns_to_s(b - a));
        for (name, d) in [("estimate", duration(es)), ("reference", duration(rs))] {
            if d > 0.0 && span < MIN_COVERAGE * d {
                out.push(Hint {
                    code: "low_coverage",
                    message: format!(
                        "the matched poses span {span:.3} s, {:.0} % of the {name}'s {d:.3} s: the metrics describe only that part (check that the files are of the same run, and --t-offset)",
                        100.0 * span / d
                    ),
                });
            }
        }
    }
    out
}

/// Up to this many poses the no-pair message searches every pair for the largest rotation.
const ALL_PAIRS_SEARCH_MAX: usize = 4096;

/// The message of an RPE delta that gives no pair: the trajectory's extent in the delta's unit
/// and the largest delta that would give one.
fn no_rpe_pair(poses: &[Pose], stamps: Option<&[i64]>, opts: &EvalOptions) -> String {
    let r = &opts.rpe;
    let on = if opts.pairs_from_reference { "matched reference" } else { "aligned estimate" };
    let n = poses.len();
    let (what, largest) = match r.unit {
        DeltaUnit::Frames => (format!("{n} matched poses"), (n > 1).then(|| format!("{}", n - 1))),
        DeltaUnit::Meters => {
            let l = path_length(poses);
            (format!("a path of {l:.6} m over {n} poses"), (l > 0.0).then(|| format!("{}", floor_sig(l))))
        }
        DeltaUnit::Degrees | DeltaUnit::Radians => {
            let total = if r.all_pairs {
                // Every pair up to a few thousand poses; beyond, the pairs from the first pose
                // (a delta up to that still gives a pair), so that bad input never costs O(n²).
                let starts = if n <= ALL_PAIRS_SEARCH_MAX { n } else { 1 };
                let mut best = 0.0f64;
                for i in 0..starts {
                    for j in i + 1..n {
                        best = best.max(poses[i].between(&poses[j]).rotation_angle_rad());
                    }
                }
                best
            } else {
                poses.windows(2).map(|w| w[0].between(&w[1]).rotation_angle_rad()).sum::<f64>()
            };
            let total = total.min(std::f64::consts::PI);
            let v = if r.unit == DeltaUnit::Degrees { total.to_degrees() } else { total };
            let kind = match (r.all_pairs, n <= ALL_PAIRS_SEARCH_MAX) {
                (true, true) => "largest rotation between two poses",
                (true, false) => "largest rotation from the first pose",
                (false, _) => "accumulated rotation",
            };
            (
                format!("an {kind} of {v:.6} {} over {n} poses", r.unit.name()),
                (v > 0.0).then(|| format!("{}", floor_sig(v))),
            )
        }
        DeltaUnit::Seconds => {
            let d = stamps.and_then(|s| Some(ns_to_s(s.last()? - s.first()?))).unwrap_or(0.0);
            (format!("{d:.6} s over {n} poses"), (d > 0.0).then(|| format!("{}", floor_sig(d))))
        }
    };
    format!(
        "the RPE delta {} {} gives no pair: the {on} has {what}; {}",
        r.delta,
        r.unit.name(),
        largest.map_or("there is no delta that gives a pair".into(), |l| format!(
            "the largest delta that gives a pair is --delta {l} --delta-unit {}",
            r.unit.name()
        ))
    )
}

/// `v` rounded down to 4 significant digits (a delta at most `v`).
fn floor_sig(v: f64) -> f64 {
    if v <= 0.0 || !v.is_finite() {
        return v;
    }
    let p = 10f64.powi(3 - v.log10().floor() as i32);
    let r = (v * p).floor() / p;
    if r > v { v } else { r }
}

/// Seconds rounded up to a tidy value (two significant digits).
pub(crate) fn tidy_ceil_s(v: f64) -> f64 {
    if v <= 0.0 {
        return v;
    }
    let p = 10f64.powi(1 - v.log10().floor() as i32);
    (v * p - 1e-9).ceil() / p
}

/// Why the reference gives no velocity, and knot options that give it some, checked on it.
fn no_reference_velocity(reference: &Trajectory, stamps: &[i64], r: &RobustnessOptions) -> RobustnessNotComputed {
    let intervals: Vec<i64> = stamps.windows(2).map(|w| w[1] - w[0]).filter(|&d| d > 0).collect();
    let largest = intervals.iter().copied().max().unwrap_or(0);
    let median = median_of(intervals.iter().map(|&d| d as f64).collect());
    let duration = stamps.first().zip(stamps.last()).map_or(0, |(a, b)| b - a);
    let base =
        EvalError::NoReferenceVelocity { spacing_s: ns_to_s(r.knot_spacing_ns), gap_s: ns_to_s(r.knot_max_gap_ns) };
    let reason = if intervals.is_empty() {
        format!("{base}; the reference has {} distinct stamps", stamps.len().min(1))
    } else {
        format!(
            "{base}, and the reference's samples are up to {:.3} s apart (median {:.3} s) over {:.3} s",
            ns_to_s(largest),
            median * 1e-9,
            ns_to_s(duration)
        )
    };
    let works = |spacing_ns: i64, gap_ns: i64| {
        let o = RobustnessOptions { knot_spacing_ns: spacing_ns, knot_max_gap_ns: gap_ns, ..*r };
        !knot_states(stamps, reference.poses.iter().map(isometry_from_pose), &o).is_empty()
    };
    let to_ns = |s: f64| (s * 1e9).round() as i64;
    let mut fix = None;
    if !intervals.is_empty() {
        let gap = to_ns(tidy_ceil_s(ns_to_s(largest))).max(r.knot_max_gap_ns);
        let mut spacing = to_ns(tidy_ceil_s(median * 1e-9)).max(r.knot_spacing_ns);
        // Shorter spacings until four knots fit in the reference's duration.
        for _ in 0..20 {
            if works(spacing, gap) {
                fix = Some(format!(
                    "--knot-spacing {} --knot-max-gap {} give this reference velocities (control poses bridge its largest sample interval)",
                    ns_to_s(spacing),
                    ns_to_s(gap)
                ));
                break;
            }
            spacing = to_ns(tidy_ceil_s(ns_to_s(spacing) / 2.0)).max(1_000_000);
        }
    }
    RobustnessNotComputed::new(reason, fix)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Rotation3, Vector3};

    /// A circle of radius 2 m at 0.5 rad/s, sampled at `hz` from `t0_ns`, shifted by `offset` m.
    fn circle(hz: i64, seconds: i64, offset: f64, skip: std::ops::Range<i64>) -> Trajectory {
        let step = 1_000_000_000 / hz;
        let stamps: Vec<i64> =
            (0..hz * seconds).map(|i| 5_000_000_000 + i * step).filter(|t| !skip.contains(t)).collect();
        let poses = stamps
            .iter()
            .map(|&t| {
                let a = 0.5 * ns_to_s(t);
                let r: Matrix3<f64> = *Rotation3::from_axis_angle(&Vector3::z_axis(), a).matrix();
                Pose::new(r, Vector3::new(2.0 * a.cos() + offset * a.sin(), 2.0 * a.sin(), 0.1 * a))
            })
            .collect();
        Trajectory { lines: (1..=stamps.len() as u64).collect(), stamps_ns: Some(stamps), poses, ..Default::default() }
    }

    #[test]
    fn the_series_reproduce_the_report_they_come_with_and_change_nothing_in_it() {
        let reference = circle(100, 30, 0.0, 0..0);
        let est = circle(20, 30, 0.05, 12_000_000_000..14_000_000_000);
        let opts = EvalOptions::default();
        let plain = evaluate(&reference, &est, &opts).expect("evaluate");
        let (report, series) = evaluate_with_series(&reference, &est, &opts).expect("evaluate_with_series");
        let json = |r: &Report| serde_json::to_string(r).expect("json");
        assert_eq!(json(&plain), json(&report), "the series changed the report");

        assert_eq!(series.abscissa, Abscissa::StampNs);
        assert_eq!(series.reference.len(), reference.len());
        assert_eq!(series.ape.len() as u64, report.association.matched);
        let rmse = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt();
        let ape: Vec<f64> = series.ape.iter().map(|s| s.translation_m).collect();
        let ape_stats = report.ape.translation_m.as_ref().expect("ape");
        assert!((rmse(&ape) - ape_stats.rmse).abs() <= 1e-12 * ape_stats.rmse.max(1.0));
        assert_eq!(series.rpe.len() as u64, report.rpe.translation_m.as_ref().expect("rpe").count);
        assert!(series.rpe.windows(2).all(|w| w[0].at < w[1].at), "RPE ends in time order");

        let rb = report.robustness.as_ref().expect("robustness");
        assert_eq!(series.velocity_error.len() as u64, rb.matched_samples);
        assert_eq!(series.dropouts_ns.len() as u64, rb.reference_samples - rb.matched_samples);
        let gap = 12_000_000_000..14_000_000_000;
        assert!(series.dropouts_ns.iter().any(|t| gap.contains(t)), "the estimate's gap shows as dropouts");
        let kappa = rb.kappa;
        let sum: f64 = series.velocity_error.iter().map(|s| (-kappa * s.linear_m_per_s).exp()).sum();
        let r_p = 2.0 * sum / (rb.matched_samples + rb.reference_samples) as f64;
        assert!((r_p - rb.r_p).abs() <= 1e-12, "{r_p} vs {}", rb.r_p);

        let motion = report.motion.as_ref().expect("motion");
        assert_eq!(series.motion_reference.len() as u64, motion.reference.knots);
        assert_eq!(series.motion_estimate.len() as u64, motion.estimate.knots);
        let max_speed = series.motion_reference.iter().map(|m| m.speed_m_per_s).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(Some(max_speed), motion.reference.max_speed_m_per_s);
        assert!(series.motion_reference.iter().all(|m| m.t_ns % series.knot_spacing_ns == 0), "knot times on the grid");
    }

    #[test]
    fn files_without_stamps_give_index_series_and_no_knot_data() {
        let mut reference = circle(10, 20, 0.0, 0..0);
        let mut est = circle(10, 20, 0.02, 0..0);
        reference.stamps_ns = None;
        est.stamps_ns = None;
        let (report, series) = evaluate_with_series(&reference, &est, &EvalOptions::default()).expect("eval");
        assert_eq!(series.abscissa, Abscissa::Index);
        assert_eq!(series.ape.len() as u64, report.association.matched);
        assert_eq!(series.ape[3].at, 3);
        assert!(series.velocity_error.is_empty() && series.motion_reference.is_empty());
    }
}
