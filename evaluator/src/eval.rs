//! The batch evaluation behind `posegauge eval`: association, alignment, APE, RPE, drift,
//! robustness and motion statistics of one estimate against one reference, into a [`Report`];
//! [`evaluate_with_series`] also keeps the per-sample values behind it for the figures.

use crate::align::{AlignError, AlignMethod, Alignment, UmeyamaSums, origin_alignment};
use crate::associate::{AssociateError, Association, AssociationOptions, Unmatched, associate};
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
use posegauge_shared::se3::isometry_from_pose;
use posegauge_shared::time::ns_to_s;
use posegauge_shared::{Pose, Trajectory};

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
    format!(
        "{} before the reference, {} after it, {} in reference gaps (max-dt {} s, max-gap {} s, t-offset {} s)",
        u.before_reference,
        u.after_reference,
        u.reference_gap,
        ns_to_s(opts.max_dt_ns),
        ns_to_s(opts.max_gap_ns),
        ns_to_s(opts.t_offset_ns)
    )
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
        Ok(result) => result?,
        Err(panic) => std::panic::resume_unwind(panic),
    };

    Ok(Report {
        schema: SCHEMA,
        run: RunSection::default(),
        association: AssociationSection {
            method: association.method,
            max_dt_s: ns_to_s(opts.association.max_dt_ns),
            max_gap_s: ns_to_s(opts.association.max_gap_ns),
            t_offset_s: ns_to_s(opts.association.t_offset_ns),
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
    let (mut rpe_t, mut rpe_r): (Vec<f64>, Vec<f64>) =
        ids.iter().map(|&(i, j)| rpe_errors(&refs[i], &refs[j], &aligned[i], &aligned[j])).unzip();
    if let Some(s) = series {
        s.rpe = ids
            .iter()
            .zip(rpe_t.iter().zip(&rpe_r))
            .map(|(&(_, j), (&t, &r))| RpeSample { at: at(j), translation_m: t, rotation_deg: r })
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
    let rpg = opts.rpg.then(|| rpg_relative_errors(refs, &aligned));
    Ok((ape, rpe, kitti, rpg))
}

/// Robustness and motion statistics; `None` for both when either file has no stamps.
fn robustness_and_motion(
    reference: &Trajectory,
    est: &Trajectory,
    g: Option<&Alignment>,
    opts: &EvalOptions,
    series: Option<&mut SplineSeries>,
) -> Result<(Option<RobustnessSection>, Option<MotionSection>), EvalError> {
    let (Some(rs), Some(es)) = (&reference.stamps_ns, &est.stamps_ns) else { return Ok((None, None)) };
    let est_poses = est.poses.iter().map(|p| isometry_from_pose(&g.map_or(*p, |g| g.apply(p))));
    let ref_poses = reference.poses.iter().map(isometry_from_pose);
    let est_shifted: Vec<i64> = es.iter().map(|&t| t.saturating_add(opts.association.t_offset_ns)).collect();
    let ref_knots = knot_states(rs, ref_poses, &opts.robustness);
    let est_knots = knot_states(&est_shifted, est_poses, &opts.robustness);
    let mut series = series;
    let robustness = robustness_section(&ref_knots, &est_knots, opts, series.as_deref_mut())?;
    let dt = opts.robustness.knot_spacing_ns;
    let motion =
        MotionSection { reference: motion_of(reference, &ref_knots, dt), estimate: motion_of(est, &est_knots, dt) };
    if let Some(s) = series {
        s.motion_reference = ref_knots.iter().map(|k| MotionSample::at_knot(k, dt)).collect();
        s.motion_estimate = est_knots.iter().map(|k| MotionSample::at_knot(k, dt)).collect();
    }
    Ok((Some(robustness), Some(motion)))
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
