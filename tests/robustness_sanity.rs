//! Sanity values of the SubT-MRS robustness metric (METRICS.md section 5, especially 5.9) on
//! analytic motions built in memory. Every expected value is a closed form derived from the
//! motion, never a number the code printed.
//!
//! Common setting unless a test says otherwise: the reference is sampled at 100 Hz for 60 s
//! (stamps `0, 10 ms, …, 60 s`), the knots are every 0.1 s, so every knot is a sample, the
//! control poses are knots `0…600` and the reference has a velocity at knots `1…598`:
//! `|G| = 598`.
//!
//! The root package does not depend on `nalgebra`, so vectors are built from
//! `Pose::IDENTITY.translation` and rotations from `se3::so3_exp` (see [`v3!`]).

use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::eval::{EvalOptions, RobustnessAlign, evaluate};
use posegauge_evaluator::report::{Report, RobustnessSection};
use posegauge_evaluator::robustness::{
    AngularFrame, KnotSampler, RobustnessOptions, Thresholds, discrete_auc, f_score, knot_states,
};
use posegauge_shared::se3::{isometry_from_pose, so3_exp};
use posegauge_shared::spline::SplineKind;
use posegauge_shared::{Pose, Trajectory};
use std::f64::consts::PI;

/// One second, ns.
const NS: i64 = 1_000_000_000;
/// 100 Hz sample period, ns.
const SAMPLE_NS: i64 = 10_000_000;
/// Default knot spacing, ns.
const KNOT_NS: i64 = 100_000_000;
/// κ of the metric.
const KAPPA: f64 = 10.0;
/// `|G|` of a 60 s reference on the 0.1 s grid: velocities at knots 1…598.
const G_60S: u64 = 598;

/// A `Vector3<f64>` from `[x, y, z]` without naming nalgebra (not a dependency of this package).
macro_rules! v3 {
    ($a:expr) => {{
        let a: [f64; 3] = $a;
        let mut v = Pose::IDENTITY.translation;
        v.x = a[0];
        v.y = a[1];
        v.z = a[2];
        v
    }};
}

/// `(R, p)` with `R = exp(φ₁)·exp(φ₂)·…` (rotation vectors, rad) and `p` in metres.
fn pose(p: [f64; 3], rotations: &[[f64; 3]]) -> Pose {
    let mut q = so3_exp(&v3!([0.0; 3]));
    for phi in rotations {
        q *= so3_exp(&v3!(*phi));
    }
    Pose::from_unit_quaternion(v3!(p), &q)
}

/// Stamps `from, from + step, …` up to `to` inclusive, ns.
fn stamps(from_ns: i64, to_ns: i64, step_ns: i64) -> Vec<i64> {
    (0..).map(|k| from_ns + k * step_ns).take_while(|&t| t <= to_ns).collect()
}

/// Seconds of a stamp, computed the same way everywhere in this file.
fn secs(t_ns: i64) -> f64 {
    t_ns as f64 * 1e-9
}

/// A trajectory sampling `motion` (a function of seconds) at `stamps_ns`.
fn trajectory(stamps_ns: Vec<i64>, motion: impl Fn(f64) -> Pose) -> Trajectory {
    let poses = stamps_ns.iter().map(|&t| motion(secs(t))).collect();
    let lines = (1..=stamps_ns.len() as u32).collect();
    Trajectory { stamps_ns: Some(stamps_ns), poses, lines, input: Default::default() }
}

/// The 60 s, 100 Hz reference stamps.
fn reference_stamps() -> Vec<i64> {
    stamps(0, 60 * NS, SAMPLE_NS)
}

/// A curved 3D position path (speeds below 1 m/s).
fn curved_position(t: f64) -> [f64; 3] {
    [3.0 * (0.2 * t).cos(), 2.0 * (0.3 * t).sin(), 0.5 * (0.1 * t).sin() + 0.05 * t]
}

/// The curved path with a turning, tumbling attitude (rates below 1 rad/s).
fn curved(t: f64) -> Pose {
    pose(
        curved_position(t),
        &[[0.0, 0.0, 0.3 * t + 0.2 * (0.5 * t).sin()], [0.1 * (0.4 * t).sin(), 0.15 * (0.25 * t).cos(), 0.0]],
    )
}

/// A constant attitude that is not the identity.
const TILT: [f64; 3] = [0.4, -0.3, 0.2];

/// The curved path with the constant attitude [`TILT`].
fn curved_constant_attitude(t: f64) -> Pose {
    pose(curved_position(t), &[TILT])
}

/// A unit vector, `(1, 2, 2)/3`.
const E: [f64; 3] = [1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0];

/// `p + s·e`.
fn offset(p: [f64; 3], s: f64) -> [f64; 3] {
    [p[0] + s * E[0], p[1] + s * E[1], p[2] + s * E[2]]
}

fn options(robustness: RobustnessOptions) -> EvalOptions {
    EvalOptions { align: AlignMethod::None, robustness, ..EvalOptions::default() }
}

fn robustness_options(spline: SplineKind, angular_frame: AngularFrame) -> RobustnessOptions {
    RobustnessOptions { spline, angular_frame, ..RobustnessOptions::default() }
}

fn report(reference: &Trajectory, estimate: &Trajectory, opts: &EvalOptions) -> Report {
    evaluate(reference, estimate, opts).expect("evaluation")
}

fn robustness(reference: &Trajectory, estimate: &Trajectory, opts: &EvalOptions) -> RobustnessSection {
    let report = report(reference, estimate, opts);
    report.robustness.and_then(|r| r.section().cloned()).expect("stamped trajectories have a robustness section")
}

/// `2|E|/(|E|+|G|)`, the score of an estimate that is perfect wherever it is valid.
fn coverage_score(r: &RobustnessSection) -> f64 {
    2.0 * r.matched_samples as f64 / (r.matched_samples + r.reference_samples) as f64
}

fn assert_close(what: &str, got: f64, expected: f64, tol: f64) {
    assert!((got - expected).abs() <= tol, "{what}: got {got:.17}, expected {expected:.17} (tolerance {tol:e})");
}

// 1. A perfect estimate.

#[test]
fn a_perfect_estimate_scores_exactly_one_with_every_spline_and_frame() {
    let reference = trajectory(reference_stamps(), curved);
    for spline in [SplineKind::Se3, SplineKind::Split] {
        for frame in [AngularFrame::World, AngularFrame::Body] {
            let r = robustness(&reference, &reference.clone(), &options(robustness_options(spline, frame)));
            assert_close("R_p", r.r_p, 1.0, 1e-15);
            assert_close("R_r", r.r_r, 1.0, 1e-15);
            assert_eq!(r.reference_samples, G_60S);
            assert_eq!(r.matched_samples, r.reference_samples, "|E| == |G|");
            assert_eq!(r.unverifiable_estimate_samples, 0);
        }
    }
}

// 2. A constant linear-velocity error d·e.

/// Estimate of `motion` with positions `+ d·t·e`.
fn drifting(motion: fn(f64) -> Pose, d: f64) -> impl Fn(f64) -> Pose {
    move |t| {
        let p = motion(t);
        let mut moved = p;
        moved.translation = v3!(offset([p.translation.x, p.translation.y, p.translation.z], d * t));
        moved
    }
}

#[test]
fn a_constant_velocity_error_gives_exp_minus_ten_d_on_the_se3_spline_with_a_constant_attitude() {
    assert_close("exp(-0.5)", (-KAPPA * 0.05f64).exp(), 0.6065306597, 1e-10);
    let reference = trajectory(reference_stamps(), curved_constant_attitude);
    for d in [0.05, 0.2] {
        let estimate = trajectory(reference_stamps(), drifting(curved_constant_attitude, d));
        let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
        assert_close("R_p", r.r_p, (-KAPPA * d).exp(), 1e-9);
        assert_close("R_r", r.r_r, 1.0, 1e-12);
        assert_eq!((r.matched_samples, r.reference_samples), (G_60S, G_60S));
        let errors = r.linear_error_m_per_s.expect("linear errors");
        assert_close("min d_v", errors.min, d, 1e-12);
        assert_close("max d_v", errors.max, d, 1e-12);
    }
}

#[test]
fn a_constant_velocity_error_gives_exp_minus_ten_d_on_the_split_spline_while_the_attitude_turns() {
    let reference = trajectory(reference_stamps(), curved);
    let opts = options(robustness_options(SplineKind::Split, AngularFrame::World));
    for d in [0.05, 0.2] {
        let estimate = trajectory(reference_stamps(), drifting(curved, d));
        let r = robustness(&reference, &estimate, &opts);
        assert_close("R_p", r.r_p, (-KAPPA * d).exp(), 1e-9);
        // Same rotations: the split spline's angular velocity ignores the positions.
        assert_close("R_r", r.r_r, 1.0, 1e-15);
        assert_eq!(r.matched_samples, G_60S);
    }
}

#[test]
fn a_constant_velocity_error_on_the_se3_spline_with_a_turning_attitude_is_only_near_d_e() {
    // METRICS 5.9: adding d·t·e to the positions gives exactly d·e on the split spline, but on the
    // SE(3) spline only with a constant attitude: the rotation couples into dp/dt. To first order
    // the coupling is a cross product with e (≈ (φᵢ₊₁ − φᵢ)×e·d/12), so it is perpendicular to e and
    // barely moves ‖d·e + δ‖; an independent scipy SE(3) spline gives |δ| ≈ 1–2e-6 m/s on this
    // motion (knots 50, 200, 400) while ‖d·e + δ‖ − d is only ≈ 1–3e-9.
    let d = 0.05;
    let stamps_ns = reference_stamps();
    let sample = |motion: &dyn Fn(f64) -> Pose| -> Vec<_> {
        stamps_ns.iter().map(|&t| isometry_from_pose(&motion(secs(t)))).collect()
    };
    let (reference, estimate) = (sample(&curved), sample(&drifting(curved, d)));
    let e = v3!(E) * d;
    let deviation = |spline: SplineKind| {
        let opts = robustness_options(spline, AngularFrame::World);
        let (r, s) = (knot_states(&stamps_ns, &reference, &opts), knot_states(&stamps_ns, &estimate, &opts));
        assert_eq!((r.len(), s.len()), (598, 598));
        r.iter().zip(&s).map(|(r, s)| (s.linear_velocity - r.linear_velocity - e).norm()).fold(0.0, f64::max)
    };
    let split = deviation(SplineKind::Split);
    let se3 = deviation(SplineKind::Se3);
    assert!(split < 1e-12, "split: max |v_est − v_ref − d·e| = {split:e}");
    assert!(se3 > 1e-7 && se3 < 1e-4, "se3: max |v_est − v_ref − d·e| = {se3:e}");

    // Through evaluate: the score is within 1e-7 of exp(−10d) (the deviation is nearly ⊥ e),
    // and R_r is exactly 1 (the SE(3) spline's angular velocity depends on the rotations only).
    let reference = trajectory(reference_stamps(), curved);
    let estimate = trajectory(reference_stamps(), drifting(curved, d));
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    assert_close("R_p", r.r_p, (-KAPPA * d).exp(), 1e-7);
    assert_close("R_r", r.r_r, 1.0, 1e-15);
}

// 3. A constant angular-velocity error c about world z.

/// Fixed position, attitude `Rz(ψ(t) + c·t)·B` with a constant tilt `B`.
fn yawing(c: f64) -> impl Fn(f64) -> Pose {
    move |t| pose([1.0, 2.0, 0.5], &[[0.0, 0.0, 0.3 * t + 0.5 * (0.4 * t).sin() + c * t], [0.3, -0.2, 0.1]])
}

#[test]
fn a_constant_yaw_rate_error_about_world_z_gives_exp_minus_ten_c_in_the_world_frame() {
    let reference = trajectory(reference_stamps(), yawing(0.0));
    for spline in [SplineKind::Se3, SplineKind::Split] {
        let opts = options(robustness_options(spline, AngularFrame::World));
        for c in [0.05, 0.1] {
            let estimate = trajectory(reference_stamps(), yawing(c));
            let r = robustness(&reference, &estimate, &opts);
            assert_close("R_r", r.r_r, (-KAPPA * c).exp(), 1e-9);
            // Both positions are at rest.
            assert_close("R_p", r.r_p, 1.0, 1e-15);
            assert_eq!(r.matched_samples, G_60S);
        }
    }
}

// 4. Partial and excess coverage.

#[test]
fn a_perfect_estimate_of_the_first_half_scores_two_e_over_e_plus_g_about_two_thirds() {
    let reference = trajectory(reference_stamps(), curved);
    let estimate = trajectory(stamps(0, 30 * NS, SAMPLE_NS), curved);
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    // Estimate control poses at knots 0…300, velocities at knots 1…298.
    assert_eq!((r.matched_samples, r.reference_samples), (298, G_60S));
    assert_eq!(r.unverifiable_estimate_samples, 0);
    assert_close("R_p", r.r_p, coverage_score(&r), 1e-15);
    assert_close("R_r", r.r_r, coverage_score(&r), 1e-15);
    assert_close("2|E|/(|E|+|G|)", coverage_score(&r), 596.0 / 896.0, 1e-15);
    assert_close("R_p vs 2/3", r.r_p, 2.0 / 3.0, 0.01);
}

#[test]
fn estimate_knots_outside_the_reference_span_are_unverifiable_and_do_not_lower_the_score() {
    let reference = trajectory(reference_stamps(), curved);
    // −10 s … 70 s: velocities at knots −99…698, of which −99…0 and 599…698 have no reference.
    let estimate = trajectory(stamps(-10 * NS, 70 * NS, SAMPLE_NS), curved);
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    assert_eq!(r.unverifiable_estimate_samples, 200);
    assert_eq!((r.matched_samples, r.reference_samples, r.estimate_samples), (G_60S, G_60S, 798));
    assert_close("R_p", r.r_p, 1.0, 1e-15);
    assert_close("R_r", r.r_r, 1.0, 1e-15);
}

// 5. Dropouts.

/// 100 Hz stamps over 60 s without the samples in `[25 s, 30 s)`: the last sample before the hole
/// is at 24.99 s, the next at 30 s (a 5.01 s gap). Knots 250…299 (50 knots) get no control pose.
fn stamps_with_hole() -> Vec<i64> {
    reference_stamps().into_iter().filter(|&t| !(25 * NS..30 * NS).contains(&t)).collect()
}

#[test]
fn a_five_second_dropout_invalidates_the_fifty_knots_inside_plus_three_around_it() {
    let reference = trajectory(reference_stamps(), curved);
    let estimate = trajectory(stamps_with_hole(), curved);
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    // Velocities at knots 1…247 and 301…598: the 50 missing control knots 250…299 and the three
    // knots 248, 249, 300 whose 4-pose support reaches into the hole.
    assert_eq!(r.reference_samples, G_60S);
    assert_eq!(r.reference_samples - r.matched_samples, 50 + 3);
    assert_eq!(r.matched_samples, 545);
    assert_eq!(r.unverifiable_estimate_samples, 0);
    assert_close("R_p", r.r_p, 1090.0 / 1143.0, 1e-15);
    assert_close("R_r", r.r_r, 1090.0 / 1143.0, 1e-15);
    assert!(r.r_p < 1.0);
}

#[test]
fn a_knot_max_gap_wider_than_the_dropout_bridges_it_along_the_chord() {
    let reference = trajectory(reference_stamps(), curved);
    let estimate = trajectory(stamps_with_hole(), curved);
    let bridging = RobustnessOptions { knot_max_gap_ns: 6 * NS, ..RobustnessOptions::default() };
    let r = robustness(&reference, &estimate, &options(bridging));
    assert_eq!((r.matched_samples, r.reference_samples), (G_60S, G_60S), "the hole is bridged: |E| == |G|");
    assert_eq!(r.unverifiable_estimate_samples, 0);
    // Outside the hole the estimate is perfect; inside, straight lerp controls on a curve.
    assert!(r.r_p < 1.0 && r.r_p > 1090.0 / 1196.0, "R_p {}", r.r_p);

    // Knots 251…298 have all four controls on the chord 24.99 s → 30 s, at equal time steps:
    // the split spline gives exactly the chord velocity there.
    let split = RobustnessOptions { spline: SplineKind::Split, ..bridging };
    let poses: Vec<_> = estimate.poses.iter().map(isometry_from_pose).collect();
    let states = knot_states(estimate.stamps_ns.as_deref().expect("stamps"), &poses, &split);
    let (a, b) = (curved(secs(2499 * SAMPLE_NS)).translation, curved(secs(30 * NS)).translation);
    let chord = (b - a) / 5.01;
    let inside: Vec<_> = states.iter().filter(|s| (251..=298).contains(&s.knot)).collect();
    assert_eq!(inside.len(), 48);
    for s in inside {
        let err = (s.linear_velocity - chord).norm();
        assert!(err < 1e-9, "knot {}: velocity {:?} vs chord {chord:?}", s.knot, s.linear_velocity);
    }
}

#[test]
fn estimate_knots_inside_a_reference_dropout_are_unverifiable_and_do_not_count_against_it() {
    // The same 5 s hole, now in the reference: |G| = 545 and the 53 estimate knots there are
    // counted apart (METRICS 5.5), so a perfect estimate still scores exactly 1.
    let reference = trajectory(stamps_with_hole(), curved);
    let estimate = trajectory(reference_stamps(), curved);
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    assert_eq!((r.reference_samples, r.matched_samples, r.unverifiable_estimate_samples), (545, 545, 53));
    assert_close("R_p", r.r_p, 1.0, 1e-15);
    assert_close("R_r", r.r_r, 1.0, 1e-15);
}

#[test]
fn the_association_time_offset_also_moves_the_estimate_onto_the_reference_knots() {
    // The estimate's clock runs 1.25 s behind; --t-offset 1.25 s puts its knots back on the
    // reference's: a perfect estimate again.
    let reference = trajectory(reference_stamps(), curved);
    let shift = 1_250_000_000;
    let mut estimate = reference.clone();
    estimate.stamps_ns = Some(reference_stamps().iter().map(|t| t - shift).collect());
    let mut opts = options(RobustnessOptions::default());
    opts.association.t_offset_ns = shift;
    let r = robustness(&reference, &estimate, &opts);
    assert_eq!((r.matched_samples, r.reference_samples, r.unverifiable_estimate_samples), (G_60S, G_60S, 0));
    assert_close("R_p", r.r_p, 1.0, 1e-15);
    assert_close("R_r", r.r_r, 1.0, 1e-15);
}

// 6. The knot grid and the knot sampler.

/// A constant-velocity, constant-rate single-axis motion: lerp and slerp are exact on it.
fn uniform(t: f64) -> Pose {
    pose([0.2 + 1.5 * t, -0.5 * t, 0.25 * t], &[TILT, [0.1 * t, -0.2 * t, 0.3 * t]])
}

#[test]
fn stamps_offset_from_the_grid_still_give_control_poses_at_multiples_of_the_knot_spacing() {
    // Stamps 0.037 s + k·10 ms up to 1.027 s: knots 1…10 (0.1 s … 1.0 s), all interpolated.
    let stamps_ns = stamps(37_000_000, 1_027_000_000, SAMPLE_NS);
    let mut sampler = KnotSampler::new(KNOT_NS, 300_000_000);
    let mut got = Vec::new();
    for &t in &stamps_ns {
        sampler.push(t, &isometry_from_pose(&uniform(secs(t))), |j, p| got.push((j, p)));
    }
    assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), (1..=10).collect::<Vec<i64>>());
    for (j, p) in &got {
        let expected = isometry_from_pose(&uniform(secs(j * KNOT_NS)));
        let dp = (p.translation.vector - expected.translation.vector).norm();
        let dr = p.rotation.angle_to(&expected.rotation);
        assert!(dp < 1e-12 && dr < 1e-12, "knot {j}: position error {dp:e}, rotation error {dr:e}");
    }
    // The velocities follow on the same grid: knots 2…8 of controls 1…10.
    let poses: Vec<_> = stamps_ns.iter().map(|&t| isometry_from_pose(&uniform(secs(t)))).collect();
    let states = knot_states(&stamps_ns, &poses, &RobustnessOptions::default());
    assert_eq!(states.iter().map(|s| s.knot).collect::<Vec<_>>(), (2..=8).collect::<Vec<i64>>());
}

#[test]
fn an_estimate_on_a_clock_offset_by_37_ms_scores_on_the_shared_grid() {
    let reference = trajectory(reference_stamps(), uniform);
    // 0.037 s … 59.997 s: control poses at knots 1…599 (interpolated), velocities at 2…597.
    let estimate = trajectory(stamps(37_000_000, 59_997_000_000, SAMPLE_NS), uniform);
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    assert_eq!((r.matched_samples, r.reference_samples, r.unverifiable_estimate_samples), (596, G_60S, 0));
    // The interpolated controls are the true poses at the knots: d ≈ 0 on every matched knot.
    assert_close("R_p", r.r_p, 1192.0 / 1194.0, 1e-9);
    assert_close("R_r", r.r_r, 1192.0 / 1194.0, 1e-9);
}

#[test]
fn the_knot_sampler_emits_a_sample_at_a_knot_unchanged_and_uses_the_first_of_equal_stamps() {
    let at = |x: f64, yaw: f64| isometry_from_pose(&pose([x, 1.0, -2.0], &[TILT, [0.0, 0.0, yaw]]));
    let mut sampler = KnotSampler::new(100, 300);
    let mut got = Vec::new();
    let samples =
        [(0, at(0.0, 0.0)), (40, at(0.4, 0.7)), (100, at(1.0, 1.3)), (100, at(9.0, -2.0)), (200, at(2.0, 2.9))];
    for (t, p) in &samples {
        sampler.push(*t, p, |j, c| got.push((j, c)));
    }
    // Bitwise the samples themselves (an interpolation at s = 1 would round the rotation).
    assert_eq!(got, vec![(0, samples[0].1), (1, samples[2].1), (2, samples[4].1)]);
}

/// Knots (and x positions) the sampler emits for `samples` of the motion `x = t` (ns as metres).
fn sampled_knots(samples: &[i64]) -> Vec<(i64, f64)> {
    let mut sampler = KnotSampler::new(100, 300);
    let mut got = Vec::new();
    for &t in samples {
        let p = isometry_from_pose(&pose([t as f64, 0.0, 0.0], &[[0.0, 0.0, 1e-3 * t as f64]]));
        sampler.push(t, &p, |j, c| got.push((j, c.translation.vector.x)));
    }
    got
}

#[test]
fn the_knot_sampler_bridges_a_gap_equal_to_max_gap_and_nothing_inside_a_wider_one() {
    // Equal to the limit (inclusive): bridged, interpolated at s = 1/3, 2/3; knot 3 is the sample.
    let equal = sampled_knots(&[0, 300]);
    assert_eq!(equal.iter().map(|g| g.0).collect::<Vec<_>>(), vec![0, 1, 2, 3]);
    for (j, x) in &equal {
        assert_close("lerp x", *x, (j * 100) as f64, 1e-12);
    }
    assert_eq!(sampled_knots(&[50, 350]).iter().map(|g| g.0).collect::<Vec<_>>(), vec![1, 2, 3]);
    // One nanosecond wider: nothing inside.
    assert_eq!(sampled_knots(&[0, 301]), vec![(0, 0.0)]);
    assert!(sampled_knots(&[50, 351]).is_empty());
    // A wide gap ending on a knot: only that sample itself.
    assert_eq!(sampled_knots(&[0, 1000]), vec![(0, 0.0), (10, 1000.0)]);
    assert_eq!(sampled_knots(&[0, 1000, 1100]), vec![(0, 0.0), (10, 1000.0), (11, 1100.0)]);
}

// 7. Discrete thresholds and the F-score.

#[test]
fn discrete_thresholds_approach_the_closed_form_within_1e_3() {
    // Positions + a·t²·e: the cubic B-spline reproduces quadratics up to a constant, so the
    // velocity error at knot k (τ = 0.1 k s) is exactly 2a·τ = 0.001·k m/s.
    let a = 0.005;
    let reference = trajectory(reference_stamps(), curved_constant_attitude);
    let estimate = trajectory(reference_stamps(), move |t| {
        let p = curved_constant_attitude(t).translation;
        pose(offset([p.x, p.y, p.z], a * t * t), &[TILT])
    });
    let closed_form_expected: f64 =
        2.0 * (1..=598).map(|k| (-KAPPA * 2.0 * a * 0.1 * f64::from(k)).exp()).sum::<f64>() / (2.0 * 598.0);

    let mut opts = options(RobustnessOptions::default());
    let closed = robustness(&reference, &estimate, &opts);
    assert_eq!(closed.method, "closed_form");
    assert_close("closed-form R_p", closed.r_p, closed_form_expected, 1e-9);

    // The finest sweep the one options limit allows (THRESHOLD_CAPACITY, 65 536 thresholds).
    let th = Thresholds { start: 0.0, end: 10.0, step: 2e-4 };
    assert_eq!(th.values().count(), 50_001);
    opts.thresholds = Some(th);
    let discrete = robustness(&reference, &estimate, &opts);
    assert_eq!(discrete.method, "discrete");
    assert_close("discrete R_p", discrete.r_p, closed_form_expected, 1e-3);
    assert_close("discrete R_r (all errors 0)", discrete.r_r, 1.0, 1e-12);
}

#[test]
fn the_f_score_is_two_m_over_e_plus_g_on_a_hand_made_set() {
    // |E| = 4 errors, |G| = 6: F = 2m/10.
    let sorted = [0.1, 0.2, 0.2, 0.5];
    for (tau, m) in [(0.0, 0), (0.099, 0), (0.1, 1), (0.15, 1), (0.2, 3), (0.49, 3), (0.5, 4), (10.0, 4)] {
        assert_close("F", f_score(&sorted, 6, tau), 2.0 * f64::from(m) / 10.0, 1e-15);
        // Same as 2PR/(P+R) with P = m/|E|, R = m/|G|.
        if m > 0 {
            let (p, r) = (f64::from(m) / 4.0, f64::from(m) / 6.0);
            assert_close("2PR/(P+R)", f_score(&sorted, 6, tau), 2.0 * p * r / (p + r), 1e-15);
        }
    }
    assert_eq!(f_score(&[], 0, 1.0), 0.0);
    assert_eq!(f_score(&[], 5, 1.0), 0.0);
    let closed = 2.0 * sorted.iter().map(|d| (-KAPPA * d).exp()).sum::<f64>() / 10.0;
    let th = Thresholds { start: 0.0, end: 10.0, step: 1e-4 };
    assert_close("discrete AUC", discrete_auc(&sorted, 6, KAPPA, &th), closed, 1e-3);
    // All errors 0 and |E| = |G|: the clipped bands telescope to 1 − e^{−κ(END + STEP/2)}.
    assert_close("perfect discrete AUC", discrete_auc(&[0.0; 5], 5, KAPPA, &th), 1.0, 1e-12);
}

// 8. Angular frames.

/// Constant body rate, not about world z.
const OMEGA_B: [f64; 3] = [0.3, -0.4, 0.2];
/// The initial attitude `R₀`.
const R0: [f64; 3] = [0.5, 0.2, -0.3];

/// `R(t) = R₀·exp(t·ω_b)`, on a helix-like position path (irrelevant to the angular velocity).
fn body_rate(t: f64) -> Pose {
    pose([(0.2 * t).cos(), (0.2 * t).sin(), 0.1 * t], &[R0, [OMEGA_B[0] * t, OMEGA_B[1] * t, OMEGA_B[2] * t]])
}

#[test]
fn a_constant_body_rate_gives_omega_b_in_the_body_frame_and_r_omega_b_in_the_world_frame() {
    let stamps_ns = reference_stamps();
    let poses: Vec<_> = stamps_ns.iter().map(|&t| isometry_from_pose(&body_rate(secs(t)))).collect();
    let omega_b = v3!(OMEGA_B);
    for spline in [SplineKind::Se3, SplineKind::Split] {
        let body = knot_states(&stamps_ns, &poses, &robustness_options(spline, AngularFrame::Body));
        let world = knot_states(&stamps_ns, &poses, &robustness_options(spline, AngularFrame::World));
        assert_eq!((body.len(), world.len()), (598, 598));
        for (b, w) in body.iter().zip(&world) {
            assert_eq!(b.knot, w.knot);
            let r = body_rate(secs(b.knot * KNOT_NS)).rotation;
            let expected_world = r * omega_b;
            assert!(
                (b.angular_velocity - omega_b).norm() < 1e-9,
                "{spline:?} knot {}: ω_b {:?}",
                b.knot,
                b.angular_velocity
            );
            assert!(
                (w.angular_velocity - expected_world).norm() < 1e-9,
                "{spline:?} knot {}: ω_w {:?} vs R·ω_b {expected_world:?}",
                w.knot,
                w.angular_velocity
            );
            // The frames really differ here (R₀ does not fix ω_b).
            assert!((expected_world - omega_b).norm() > 0.1);
        }
    }
}

#[test]
fn a_perfect_estimate_scores_one_in_both_angular_frames() {
    let reference = trajectory(reference_stamps(), body_rate);
    for frame in [AngularFrame::World, AngularFrame::Body] {
        let r = robustness(&reference, &reference.clone(), &options(robustness_options(SplineKind::Se3, frame)));
        assert_eq!(r.angular_frame, frame);
        assert_close("R_p", r.r_p, 1.0, 1e-15);
        assert_close("R_r", r.r_r, 1.0, 1e-15);
        assert_eq!(r.matched_samples, G_60S);
    }
}

// 9. Motion statistics.

#[test]
fn a_circle_at_constant_speed_has_the_commanded_speed_rate_acceleration_and_length() {
    // Radius 2 m, two turns in 60 s, heading along the path: a constant twist, which the SE(3)
    // spline reproduces exactly because every knot is a sample on the circle.
    let radius = 2.0;
    let w = 2.0 * PI / 30.0;
    let v = radius * w;
    let circle =
        move |t: f64| pose([radius * (w * t).sin(), radius * (1.0 - (w * t).cos()), 0.0], &[[0.0, 0.0, w * t]]);
    let reference = trajectory(reference_stamps(), circle);
    let rep = report(&reference, &reference.clone(), &options(RobustnessOptions::default()));
    let motion = rep.motion.expect("motion section");
    for m in [&motion.reference, &motion.estimate] {
        assert_close("duration", m.duration_s, 60.0, 1e-12);
        assert_eq!(m.knots, 598);
        let rel = |got: Option<f64>, expected: f64| (got.expect("statistic") - expected).abs() / expected;
        assert!(rel(m.max_speed_m_per_s, v) < 1e-6, "max speed {:?} vs {v}", m.max_speed_m_per_s);
        assert!(rel(m.p95_speed_m_per_s, v) < 1e-6, "p95 speed {:?} vs {v}", m.p95_speed_m_per_s);
        assert!(rel(m.mean_speed_m_per_s, v) < 1e-6, "mean speed {:?} vs {v}", m.mean_speed_m_per_s);
        assert!(
            rel(m.max_angular_rate_deg_per_s, w.to_degrees()) < 1e-6,
            "max rate {:?} vs {}",
            m.max_angular_rate_deg_per_s,
            w.to_degrees()
        );
        assert!(
            rel(m.max_acceleration_m_per_s2, v * w) < 1e-6,
            "max acceleration {:?} vs {}",
            m.max_acceleration_m_per_s2,
            v * w
        );
        // Path length: 6000 chords of 2r·sin(wΔt/2) exactly, ≈ 2πr·2 turns.
        let chords = 6000.0 * 2.0 * radius * (w * 0.01 / 2.0).sin();
        assert!((m.length_m - chords).abs() / chords < 1e-9, "length {} vs chord sum {chords}", m.length_m);
        let arc = 2.0 * PI * radius * 2.0;
        assert!((m.length_m - arc).abs() / arc < 1e-6, "length {} vs 2πr·2 = {arc}", m.length_m);
    }
}

// 10. Robustness alignment.

/// The rigid transform applied to the estimate.
fn offset_transform() -> Pose {
    pose([1.0, -2.0, 0.5], &[[0.2, -0.1, 0.6]])
}

#[test]
fn a_rotating_rigid_offset_lowers_the_score_without_robustness_alignment() {
    let reference = trajectory(reference_stamps(), curved);
    let g = offset_transform();
    let estimate = trajectory(reference_stamps(), move |t| g.compose(&curved(t)));
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    assert!(r.r_p < 1.0 && r.r_r < 1.0, "R_p {}, R_r {}", r.r_p, r.r_r);
    // Left-invariance of the spline: the estimate's velocities are R_G times the reference's, so
    // d_v = ‖(R_G − I)·v_ref‖ and d_ω = ‖(R_G − I)·ω_ref‖ at every knot.
    let poses: Vec<_> = reference.poses.iter().map(isometry_from_pose).collect();
    let states = knot_states(reference.stamps_ns.as_deref().expect("stamps"), &poses, &RobustnessOptions::default());
    let score = |d: &dyn Fn(&posegauge_evaluator::robustness::KnotState) -> f64| {
        2.0 * states.iter().map(|s| (-KAPPA * d(s)).exp()).sum::<f64>() / (2.0 * states.len() as f64)
    };
    let expected_p = score(&|s| (g.rotation * s.linear_velocity - s.linear_velocity).norm());
    let expected_r = score(&|s| (g.rotation * s.angular_velocity - s.angular_velocity).norm());
    assert_close("R_p", r.r_p, expected_p, 1e-9);
    assert_close("R_r", r.r_r, expected_r, 1e-9);
}

#[test]
fn a_pure_translation_offset_does_not_change_the_velocities() {
    let reference = trajectory(reference_stamps(), curved);
    let estimate = trajectory(reference_stamps(), |t| pose([1.0, -2.0, 0.5], &[]).compose(&curved(t)));
    let r = robustness(&reference, &estimate, &options(RobustnessOptions::default()));
    assert_close("R_p", r.r_p, 1.0, 1e-9);
    assert_close("R_r", r.r_r, 1.0, 1e-9);
}

#[test]
fn robustness_alignment_se3_and_origin_remove_a_rigid_offset_exactly() {
    let reference = trajectory(reference_stamps(), curved);
    let g = offset_transform();
    let estimate = trajectory(reference_stamps(), move |t| g.compose(&curved(t)));
    for align in [RobustnessAlign::Se3, RobustnessAlign::Origin] {
        let opts = EvalOptions { robustness_align: align, ..options(RobustnessOptions::default()) };
        let r = robustness(&reference, &estimate, &opts);
        assert_eq!(r.align, align);
        assert_close(&format!("{align:?} R_p"), r.r_p, 1.0, 1e-9);
        assert_close(&format!("{align:?} R_r"), r.r_r, 1.0, 1e-9);
        assert_eq!(r.matched_samples, G_60S);
    }
}
