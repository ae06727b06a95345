//! The batch evaluation behind `posegauge eval`: association, alignment, APE, RPE, drift,
//! robustness and motion statistics of one estimate against one reference, into a [`Report`];
//! [`evaluate_with_series`] also keeps the per-sample values behind it for the figures.

use crate::align::{AlignMethod, Alignment, UmeyamaSums, origin_alignment};
use crate::associate::{Association, AssociationOptions, Matched, associate};
use crate::drift::{KittiDrift, RpgLength, kitti_drift, rpg_relative_errors};
use crate::offset::{OffsetOptions, estimate_offset, preferred_offset};
pub use crate::options::{CURVE_STEP, CURVE_STEPS, EvalOptions, OptionsError, RobustnessAlign};
use crate::poses::{Aligned, Poses};
use crate::relative::{DeltaUnit, ape_errors, for_each_pair, rpe_errors};
use crate::report::*;
use crate::robustness::{
    KnotState, RobustnessOptions, Thresholds, discrete_auc, f_score, knot_states, knot_states_shifted,
};
use crate::series::{
    Abscissa, ApeSample, MotionSample, PlotSeries, PositionSample, RelativeSeries, RpeSample, SplineSeries,
    VelocityErrorSample,
};
use crate::stages::{
    self,
    knots::{KnotScore, KnotSink, curve_tau},
    motion::MotionAccumulator,
};
use crate::stats::{ErrorStats, median};
use crate::subt::subt_scorer;
use nalgebra::Vector3;
use posegauge_shared::pose::rotation_angle_rad;
use posegauge_shared::time::ns_to_s;
use posegauge_shared::{Hint, Pose, Trajectory};

pub use crate::error::EvalError;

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
    opts.validate()?;
    // `--t-offset auto`: the estimated offset replaces the given one everywhere below.
    let t_offset_estimate = match opts.t_offset_search_ns {
        Some(search_ns) => {
            let search = OffsetOptions { center_ns: opts.association.t_offset_ns, search_ns, ..Default::default() };
            Some(estimate_offset(est, reference, &search)?)
        }
        None => None,
    };
    let resolved;
    let opts = match &t_offset_estimate {
        Some(e) => {
            resolved = EvalOptions {
                association: AssociationOptions { t_offset_ns: e.offset_ns, ..opts.association },
                ..opts.clone()
            };
            &resolved
        }
        None => opts,
    };
    // Robustness and motion are independent of APE/RPE: they run on a second thread, and so do
    // the released scorer and the clock-offset check. Robustness without an alignment (the
    // default) starts before the association, on the core that the association and the
    // alignment fit leave idle.
    let (association, alignment, relative, spline, side) = std::thread::scope(|s| {
        let side = s.spawn(|| {
            let subt = opts.subt_scorer.then(|| subt_scorer(reference, est)).transpose();
            let offset = t_offset_estimate.is_none().then(|| offset_warning(reference, est, opts)).flatten();
            (subt, offset)
        });
        let mut spline_series = spline_series;
        let early = (opts.robustness_align == RobustnessAlign::None).then(|| {
            let series = spline_series.take();
            s.spawn(move || robustness_and_motion(reference, est, None, opts, series))
        });
        let association = associate(reference, est, &opts.association)?;
        if association.pairs.is_empty() {
            return Err(EvalError::NoMatches(stages::explain_unmatched(&association.unmatched, &opts.association, 0)));
        }
        let alignment = fit_alignment(&association, opts)?;
        let spline = match early {
            Some(spline) => spline,
            None => {
                let g = match opts.robustness_align {
                    RobustnessAlign::None => None,
                    RobustnessAlign::Origin => {
                        Some(origin_alignment(association.estimate().get(0), association.reference().get(0)))
                    }
                    RobustnessAlign::Se3 => {
                        Some(umeyama_sums(&association, opts.n_to_align).solve(AlignMethod::Se3)?.alignment)
                    }
                };
                s.spawn(move || robustness_and_motion(reference, est, g.as_ref(), opts, spline_series))
            }
        };
        let relative = relative_metrics(&association, &alignment, opts, relative_series);
        Ok((association, alignment, relative, joined(spline), joined(side)))
    })?;
    let (subt_scorer, offset_warning) = side;
    let subt_scorer = subt_scorer?;
    let (ape, rpe, kitti, rpg, shape) = relative?;
    let (mut robustness, motion) = spline;
    let mut warnings = input_hints(reference, est);
    if opts.robustness_align == RobustnessAlign::None
        && let Some(fw) = frame_check(&association, &alignment.alignment, &shape)
    {
        warnings.push(Hint { code: "robustness_frames_apart".into(), message: fw.message.clone() });
        if let Ok(r) = robustness.as_mut() {
            r.frame_warning = Some(fw);
        }
    }
    warnings.extend(plausibility_checks(reference, est, &association, &alignment.alignment, (&ape, &shape), opts));
    warnings.extend(offset_warning);
    let mut association_section = stages::association_section(
        &opts.association,
        association.method,
        (reference.len() as u64, est.len() as u64),
        association.pairs.len() as u64,
        (association.unmatched.total(), association.unmatched),
        if association.walked_reference { "reference" } else { "estimate" },
    );
    association_section.t_offset_estimate = t_offset_estimate;

    Ok(Report {
        schema: SCHEMA,
        run: RunSection::default(),
        association: association_section,
        alignment: alignment.alignment,
        ape,
        rpe,
        kitti,
        rpg,
        robustness: Some(robustness.into()),
        subt_scorer,
        motion,
        input: PerStream { reference: InputCounts::of(reference), estimate: InputCounts::of(est) },
        stream: None,
        warnings,
    })
}

/// The span of the clock-offset check without `--t-offset auto`: the first two minutes of the
/// estimate, so that the check costs a bounded time however long the files are.
const OFFSET_CHECK_SPAN_NS: i64 = 120_000_000_000;

/// A warning when the data clearly prefer another clock offset than the one used
/// ([`preferred_offset`] over the first [`OFFSET_CHECK_SPAN_NS`] of the estimate; nothing when it
/// finds no confident offset, or without stamps).
fn offset_warning(reference: &Trajectory, est: &Trajectory, opts: &EvalOptions) -> Option<Hint> {
    let used = opts.association.t_offset_ns;
    let first = *est.stamps_ns.as_ref()?.first()?;
    let end = first.saturating_add(OFFSET_CHECK_SPAN_NS);
    let search = OffsetOptions::default();
    let margin = search.search_ns.saturating_add(OFFSET_CHECK_SPAN_NS / 10);
    let est = est.within(None, Some(end))?;
    let from = first.saturating_add(used).saturating_sub(margin);
    let reference = reference.within(Some(from), Some(end.saturating_add(used).saturating_add(margin)))?;
    let better = preferred_offset(&est, &reference, used, &search)?;
    Some(Hint {
        code: "clock_offset_suspected".into(),
        message: format!(
            "the data prefer a clock offset of {:+.4} s between estimate and reference over the {:+.4} s used (angular rates correlate at {:.3}, {:.1}x the next peak): check the clocks, or try --t-offset auto",
            better.offset_s,
            ns_to_s(used),
            better.correlation,
            better.sharpness,
        ),
    })
}

/// The value a scoped thread returned; its panic, if it panicked, goes on in this thread.
fn joined<T>(handle: std::thread::ScopedJoinHandle<'_, T>) -> T {
    handle.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
}

type RelativeSections = (ApeSection, RpeSection, Option<KittiDrift>, Option<Vec<RpgLength>>, MatchedShape);
type RpeSections = (RpeSection, Option<KittiDrift>, Option<Vec<RpgLength>>);

/// The shape of the matched poses that the plausibility and frame checks need, summed in the APE
/// loop, where the poses are in cache anyway (as four passes of their own over the cold poses
/// they took 20 ms of a 300k run). Every sum is taken in the order the checks took it.
#[derive(Debug, Default)]
struct MatchedShape {
    /// Bounding box of the reference positions, once one pose is added.
    reference_box: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Path lengths of the reference and of the estimate (unaligned), m.
    reference_length: f64,
    estimate_length: f64,
    /// Sum of the estimate positions.
    estimate_sum: Vector3<f64>,
    /// Poses added, and the last pair.
    count: usize,
    last: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl MatchedShape {
    fn add(&mut self, reference: &Pose, estimate: &Pose) {
        let (r, e) = (reference.translation, estimate.translation);
        match self.last {
            // `Sum for f64` starts from −0.0, which adds exactly.
            None => (self.reference_length, self.estimate_length) = (-0.0, -0.0),
            Some((pr, pe)) => {
                self.reference_length += (r - pr).norm();
                self.estimate_length += (e - pe).norm();
            }
        }
        let (lo, hi) = self.reference_box.get_or_insert((r, r));
        (*lo, *hi) = (lo.inf(&r), hi.sup(&r));
        self.estimate_sum += e;
        self.count += 1;
        self.last = Some((r, e));
    }

    /// Diagonal of the reference positions' bounding box, m.
    fn reference_extent(&self) -> f64 {
        self.reference_box.map_or(0.0, |(lo, hi)| (hi - lo).norm())
    }

    /// Mean of the estimate positions.
    fn estimate_centroid(&self) -> Vector3<f64> {
        self.estimate_sum / self.count as f64
    }
}

/// APE, RPE and the optional drift metrics over the matched pairs.
fn relative_metrics(
    association: &Association,
    alignment: &FittedAlignment,
    opts: &EvalOptions,
    series: Option<&mut RelativeSeries>,
) -> Result<RelativeSections, EvalError> {
    let refs = association.reference();
    let aligned = Aligned { poses: association.estimate(), alignment: &alignment.alignment };
    let at = |k: usize| association.pairs[k].stamp_ns.unwrap_or(i64::from(association.pairs[k].est_index));
    let (ape_series, rpe_series) = series.map(|s| (&mut s.ape, &mut s.rpe)).unzip();
    // APE on a second thread, RPE and the drift metrics on this one: they share only the poses.
    std::thread::scope(|s| {
        let ape = s.spawn(|| {
            let (est, n) = (association.estimate(), refs.len());
            let (mut ape_t, mut ape_r) = (Vec::with_capacity(n), Vec::with_capacity(n));
            let mut shape = MatchedShape::default();
            for k in 0..n {
                let (r, e) = (refs.get(k), est.get(k));
                shape.add(r, e);
                let (t, a) = ape_errors(r, &alignment.alignment.apply(e));
                ape_t.push(t);
                ape_r.push(a);
            }
            // Copied before the statistics reorder them.
            if let Some(s) = ape_series {
                *s = (0..refs.len())
                    .map(|k| ApeSample {
                        at: at(k),
                        position_m: aligned.pose(k).translation,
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
            (ape, shape)
        });
        let rest = rpe_and_drift(association, &aligned, opts, rpe_series, at);
        let (ape, shape) = joined(ape);
        rest.map(|(rpe, kitti, rpg)| (ape, rpe, kitti, rpg, shape))
    })
}

/// RPE and the optional drift metrics over the matched pairs (the part of [`relative_metrics`]
/// beside APE).
fn rpe_and_drift(
    association: &Association,
    aligned: &Aligned<'_, Matched<'_>>,
    opts: &EvalOptions,
    series: Option<&mut Vec<RpeSample>>,
    at: impl Fn(usize) -> i64,
) -> Result<RpeSections, EvalError> {
    let refs = association.reference();
    let stamps = association.pairs.iter().all(|p| p.stamp_ns.is_some());
    let stamp_ns = stamps.then_some(|k: usize| association.pairs[k].stamp_ns.unwrap_or_default());
    // The pairs first (their selection is sequential), then their errors in two halves on two
    // threads, joined in pair order: RPE was the last thread of a run to end, alone on a core.
    // Indices fit u32 (the association refuses 2^32 poses).
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    let on_pair = |i: usize, j: usize| pairs.push((i as u32, j as u32));
    if opts.pairs_from_reference {
        for_each_pair(&refs, stamp_ns, &opts.rpe, on_pair)?;
    } else {
        for_each_pair(aligned, stamp_ns, &opts.rpe, on_pair)?;
    }
    let errors = |pairs: &[(u32, u32)]| -> (Vec<f64>, Vec<f64>) {
        let pose = |k: u32| (refs.get(k as usize), aligned.pose(k as usize));
        let pair_errors = |&(i, j): &(u32, u32)| {
            let ((ri, ei), (rj, ej)) = (pose(i), pose(j));
            rpe_errors(ri, rj, &ei, &ej)
        };
        pairs.iter().map(pair_errors).unzip()
    };
    let (first, second) = pairs.split_at(pairs.len() / 2);
    let ((mut rpe_t, mut rpe_r), (second_t, second_r)) = std::thread::scope(|s| {
        let second = s.spawn(|| errors(second));
        (errors(first), joined(second))
    });
    rpe_t.extend(second_t);
    rpe_r.extend(second_r);
    let samples = series.is_some().then(|| {
        let sample = |(&(i, j), (&t, &r))| RpeSample {
            from: at(i as usize),
            at: at(j as usize),
            translation_m: t,
            rotation_deg: r,
        };
        pairs.iter().zip(rpe_t.iter().zip(&rpe_r)).map(sample).collect()
    });
    drop(pairs);
    if rpe_t.is_empty() && opts.require_pairs {
        let source: Vec<Pose> = if opts.pairs_from_reference {
            refs.iter().copied().collect()
        } else {
            (0..aligned.len()).map(|k| aligned.pose(k)).collect()
        };
        let stamps: Option<Vec<i64>> = association.pairs.iter().map(|p| p.stamp_ns).collect();
        return Err(EvalError::NoPairs(no_rpe_pair(&source, stamps.as_deref(), opts)));
    }
    if let (Some(s), Some(samples)) = (series, samples) {
        *s = samples;
    }
    let rpe = stages::rpe_section(opts, ErrorStats::from_errors(&mut rpe_t), ErrorStats::from_errors(&mut rpe_r));
    let kitti = opts.kitti.then(|| kitti_drift(&refs, aligned));
    if let Some(k) = &kitti
        && k.segments == 0
        && opts.require_pairs
    {
        return Err(EvalError::NoPairs(format!(
            "--kitti: the matched reference path is {:.3} m over {} poses, shorter than KITTI's shortest segment (100 m): no segment to score; leave out --kitti, or use --rpg (10-50 % of the path) or --delta D --delta-unit meters",
            path_length(refs.iter()),
            refs.len()
        )));
    }
    let rpg = opts.rpg.then(|| rpg_relative_errors(&refs, aligned));
    if let Some(r) = &rpg
        && r.iter().all(|l| l.translation_m.is_none())
        && opts.require_pairs
    {
        return Err(EvalError::NoPairs(format!(
            "--rpg: the matched reference path is {:.3} m over {} poses: its sub-trajectories of 10-50 % of the path (whole metres, ending within 20 % of their length) give no pair; rpg needs at least 2 m of path, or use --delta D --delta-unit meters",
            path_length(refs.iter()),
            refs.len()
        )));
    }
    Ok((rpe, kitti, rpg))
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
    // The two splines and their motion statistics at once, the estimate's on a second thread.
    // Poses as they are: the sampler converts a rotation matrix only when a knot needs it.
    let ((ref_knots, ref_motion), (est_knots, est_motion)) = std::thread::scope(|s| {
        let estimate = s.spawn(|| {
            let est_poses = est.poses.iter().map(|p| g.map_or(*p, |g| g.apply(p)));
            let knots = knot_states_shifted(es, opts.association.t_offset_ns, est_poses, &opts.robustness);
            let motion = motion_of(est, &knots);
            (knots, motion)
        });
        let knots = knot_states(rs, &reference.poses, &opts.robustness);
        let motion = motion_of(reference, &knots);
        ((knots, motion), joined(estimate))
    });
    let mut series = series;
    let robustness = robustness_section(&ref_knots, &est_knots, opts, series.as_deref_mut())
        .ok_or_else(|| no_reference_velocity(reference, rs, &opts.robustness));
    let dt = opts.robustness.knot_spacing_ns;
    let motion = MotionSection { reference: ref_motion, estimate: est_motion };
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

fn umeyama_sums(association: &Association, n: Option<usize>) -> UmeyamaSums {
    let mut sums = UmeyamaSums::default();
    let take = n.unwrap_or(usize::MAX);
    for (p, q) in association.estimate().iter().zip(association.reference().iter()).take(take) {
        sums.push(&p.translation, &q.translation);
    }
    sums
}

fn fit_alignment(association: &Association, opts: &EvalOptions) -> Result<FittedAlignment, EvalError> {
    let first = (association.estimate().get(0), association.reference().get(0));
    let sums = umeyama_sums(association, opts.n_to_align);
    let (alignment, sse) = stages::fit_alignment(opts.align, first, &sums)?;
    // The closed form describes the fitted pairs; it equals the APE SSE when all are fitted.
    let all_fitted = sums.count() == association.pairs.len() as u64;
    Ok(FittedAlignment { alignment, closed_form_sse: sse.filter(|_| all_fitted) })
}

/// The batch's [`KnotSink`]: every error, sorted at the end, and the plot series when asked for.
struct KnotValues<'a> {
    spacing_ns: i64,
    dv: Vec<f64>,
    dw: Vec<f64>,
    series: Option<&'a mut SplineSeries>,
}

impl KnotSink for KnotValues<'_> {
    fn matched(&mut self, knot: i64, dv: f64, dw: f64) {
        self.dv.push(dv);
        self.dw.push(dw);
        if let Some(s) = self.series.as_deref_mut() {
            let t_ns = knot.saturating_mul(self.spacing_ns);
            s.velocity_error.push(VelocityErrorSample { t_ns, linear_m_per_s: dv, angular_rad_per_s: dw });
        }
    }

    fn dropout(&mut self, knot: i64) {
        if let Some(s) = self.series.as_deref_mut() {
            s.dropouts_ns.push(knot.saturating_mul(self.spacing_ns));
        }
    }

    fn curve_f(&self, linear: bool, _: u64, reference: u64) -> Vec<f64> {
        let sorted = if linear { &self.dv } else { &self.dw };
        curve_tau().map(|t| f_score(sorted, reference, t)).collect()
    }

    fn discrete(&self, linear: bool, kappa: f64, th: &Thresholds, _: u64, reference: u64) -> f64 {
        discrete_auc(if linear { &self.dv } else { &self.dw }, reference, kappa, th)
    }

    fn stats(&self, linear: bool) -> Option<ErrorStats> {
        ErrorStats::from_errors(&mut (if linear { &self.dv } else { &self.dw }).clone())
    }
}

fn robustness_section(
    ref_knots: &[KnotState],
    est_knots: &[KnotState],
    opts: &EvalOptions,
    series: Option<&mut SplineSeries>,
) -> Option<RobustnessSection> {
    let mut score = KnotScore::new(opts.robustness.kappa);
    let spacing_ns = opts.robustness.knot_spacing_ns;
    let mut values = KnotValues { spacing_ns, dv: Vec::new(), dw: Vec::new(), series };
    score.merge_all(ref_knots, est_knots, &mut values);
    values.dv.sort_unstable_by(f64::total_cmp);
    values.dw.sort_unstable_by(f64::total_cmp);
    stages::knots::robustness_section(opts, &score, &values)
}

/// [`MotionAccumulator`] over every value of `t`.
fn motion_of(t: &Trajectory, knots: &[KnotState]) -> Motion {
    let mut m = MotionAccumulator::new(Vec::new);
    for (i, pose) in t.poses.iter().enumerate() {
        m.sample(t.stamps_ns.as_ref().map_or(0, |s| s[i]), pose);
    }
    knots.iter().for_each(|k| m.knot(k));
    m.motion()
}

pub use crate::stages::FRAME_WARN_ROTATION_DEG;
use crate::stages::tidy_ceil_s;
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
            out.push(Hint { code: h.code.clone(), message: format!("{name} file: {}", h.message) });
        }
    }
    out
}

fn path_length<'a>(poses: impl Iterator<Item = &'a Pose> + Clone) -> f64 {
    poses.clone().zip(poses.skip(1)).map(|(a, b)| (b.translation - a.translation).norm()).sum()
}

/// The frame warning of the report, when the world frames look apart beyond the bound of
/// [`FRAME_WARN_ROTATION_DEG`].
fn frame_check(association: &Association, fitted: &Alignment, shape: &MatchedShape) -> Option<FrameWarning> {
    let own;
    let a = match fitted.method {
        AlignMethod::Se3 | AlignMethod::Sim3 if fitted.fitted_pairs > 0 => fitted,
        _ => {
            own = umeyama_sums(association, None).solve(AlignMethod::Se3).ok()?.alignment;
            &own
        }
    };
    let centroid = shape.estimate_centroid();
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

/// [`median`] of `v`, NaN when empty.
fn median_of(mut v: Vec<f64>) -> f64 {
    median(&mut v).unwrap_or(f64::NAN)
}

/// The evaluation's own plausibility checks: w-first quaternions, a unit mismatch, low coverage.
fn plausibility_checks(
    reference: &Trajectory,
    est: &Trajectory,
    association: &Association,
    alignment: &Alignment,
    (ape, shape): (&ApeSection, &MatchedShape),
    opts: &EvalOptions,
) -> Vec<Hint> {
    let mut out = Vec::new();
    let (refs, matched_est) = (association.reference(), association.estimate());
    let size = shape.reference_extent();
    if let (Some(r), Some(t)) = (&ape.rotation_deg, &ape.translation_m)
        && let Some(median) = r.median
        && median > W_FIRST_MEDIAN_DEG
        && t.rmse <= W_FIRST_MAX_TRANSLATION_FRACTION * size
    {
        let median_with = |est_reread: bool| {
            median_of(
                refs.iter()
                    .zip(matched_est.iter())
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
            code: "quaternions_look_w_first".into(),
            message: format!(
                "APE rotation median is {median:.1} deg while positions fit (APE translation rmse {:.3} m over {size:.3} m of extent): {which}; TUM wants qx qy qz qw after the position",
                t.rmse
            ),
        });
    }
    if !matches!(opts.align, AlignMethod::Sim3 | AlignMethod::Scale) {
        let (le, lr) = (shape.estimate_length, shape.reference_length);
        if lr > 0.0 && le > 0.0 {
            let ratio = le / lr;
            if !(1.0 / UNIT_RATIO..=UNIT_RATIO).contains(&ratio) {
                out.push(Hint {
                    code: "unit_mismatch".into(),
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
        let span = if hi >= lo { ns_to_s(hi.saturating_sub(lo)) } else { 0.0 };
        let duration = |s: &[i64]| s.first().zip(s.last()).map_or(0.0, |(a, b)| ns_to_s(b.saturating_sub(*a)));
        for (name, d) in [("estimate", duration(es)), ("reference", duration(rs))] {
            if d > 0.0 && span < MIN_COVERAGE * d {
                out.push(Hint {
                    code: "low_coverage".into(),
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
    let unit = r.delta.unit();
    let (what, largest) = match unit {
        DeltaUnit::Frames => (format!("{n} matched poses"), (n > 1).then(|| format!("{}", n - 1))),
        DeltaUnit::Meters => {
            let l = path_length(poses.iter());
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
            let v = if unit == DeltaUnit::Degrees { total.to_degrees() } else { total };
            let kind = match (r.all_pairs, n <= ALL_PAIRS_SEARCH_MAX) {
                (true, true) => "largest rotation between two poses",
                (true, false) => "largest rotation from the first pose",
                (false, _) => "accumulated rotation",
            };
            (
                format!("an {kind} of {v:.6} {} over {n} poses", unit.name()),
                (v > 0.0).then(|| format!("{}", floor_sig(v))),
            )
        }
        DeltaUnit::Seconds => {
            let d = stamps.and_then(|s| Some(ns_to_s(s.last()?.saturating_sub(*s.first()?)))).unwrap_or(0.0);
            (format!("{d:.6} s over {n} poses"), (d > 0.0).then(|| format!("{}", floor_sig(d))))
        }
    };
    format!(
        "the RPE delta {} {} gives no pair: the {on} has {what}; {}",
        r.delta.value(),
        unit.name(),
        largest.map_or("there is no delta that gives a pair".into(), |l| format!(
            "the largest delta that gives a pair is --delta {l} --delta-unit {}",
            unit.name()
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

/// Why the reference gives no velocity, and knot options that give it some, checked on it.
fn no_reference_velocity(reference: &Trajectory, stamps: &[i64], r: &RobustnessOptions) -> RobustnessNotComputed {
    let intervals: Vec<i64> = stamps.windows(2).map(|w| w[1].saturating_sub(w[0])).filter(|&d| d > 0).collect();
    let largest = intervals.iter().copied().max().unwrap_or(0);
    let median = median_of(intervals.iter().map(|&d| d as f64).collect());
    let duration = stamps.first().zip(stamps.last()).map_or(0, |(a, b)| b.saturating_sub(*a));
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
    const MAX_CHECKED_KNOTS: i64 = 10_000_000;
    let works = |spacing_ns: i64, gap_ns: i64| {
        let o = RobustnessOptions { knot_spacing_ns: spacing_ns, knot_max_gap_ns: gap_ns, ..*r };
        !knot_states(stamps, &reference.poses, &o).is_empty()
    };
    let to_ns = |s: f64| (s * 1e9).round() as i64;
    let mut fix = None;
    if !intervals.is_empty() {
        let gap = to_ns(tidy_ceil_s(ns_to_s(largest))).max(r.knot_max_gap_ns);
        let mut spacing = to_ns(tidy_ceil_s(median * 1e-9)).max(r.knot_spacing_ns);
        // Shorter spacings until four knots fit in the reference's duration; a spacing that would
        // put more than MAX_CHECKED_KNOTS knots on the reference is not tried (bad input must not
        // cost billions of knots: a reference with a gap of years).
        for _ in 0..20 {
            if duration / spacing.max(1) > MAX_CHECKED_KNOTS {
                break;
            }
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
        Trajectory { lines: (1..=stamps.len() as u32).collect(), stamps_ns: Some(stamps), poses, ..Default::default() }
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

        let rb = report.robustness.as_ref().and_then(Robustness::section).expect("robustness");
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
