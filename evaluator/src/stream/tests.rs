//! The stream's own tests against the batch.

use super::*;
use crate::associate::AssociationOptions;
use crate::eval::evaluate;
use crate::relative::{DeltaUnit, PairOptions};
use crate::report::Robustness;
use nalgebra::UnitQuaternion;
use posegauge_shared::Trajectory;

const MS: i64 = 1_000_000;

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
        lines: (1..=stamps.len() as u32).collect(),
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

/// Pushes every sample of `t` to the `kind` stream.
fn push_all(engine: &mut StreamEngine, kind: StreamKind, t: &Trajectory) {
    for (&ns, pose) in t.stamps_ns.as_ref().unwrap().iter().zip(&t.poses) {
        engine.push(kind, ns, pose);
    }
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
    let (a, b) =
        (a.unwrap_or_else(|| panic!("{what}: stream has none")), b.unwrap_or_else(|| panic!("{what}: batch has none")));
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
                    rpe: PairOptions::new(delta, unit, all_pairs).unwrap(),
                    pairs_from_reference: from_reference,
                    ..Default::default()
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
    let opts = EvalOptions { align: AlignMethod::Sim3, ..Default::default() };
    let batch = evaluate(&reference, &half, &opts).unwrap();
    let s = streamed(&reference, &half, &opts);
    assert_stats_close("sim3 rpe", &s.rpe.translation_m, &batch.rpe.translation_m, 1e-9);
    let (m, bm) = (s.rpe.translation_m.unwrap().median.unwrap(), batch.rpe.translation_m.unwrap().median.unwrap());
    assert!(rel(m, bm) < 1e-12, "every pair kept: the exact median, {m} vs {bm}");
    let unscaled = evaluate(&reference, &half, &EvalOptions { align: AlignMethod::Se3, ..Default::default() }).unwrap();
    let c = batch.alignment.scale;
    let naive = c * unscaled.rpe.translation_m.unwrap().rmse;
    assert!(rel(naive, batch.rpe.translation_m.unwrap().rmse) > 0.1, "c·rmse {naive} happens to be right");
}

#[test]
fn a_stream_longer_than_the_deferred_ape_buffer_gets_exact_ate_and_close_online_statistics() {
    // Four times the buffer: 16384 pairs on a 3 m helix climbing 164 m, errors about 1 cm.
    let (reference, est) = synthetic(4 * APE_DEFERRED_PAIRS as i64 / 20);
    let opts = EvalOptions::default();
    let batch = evaluate(&reference, &est, &opts).unwrap();
    let s = streamed(&reference, &est, &opts);
    let (a, b) = (s.ape.translation_m.unwrap(), batch.ape.translation_m.unwrap());
    assert_eq!(a.count, b.count);
    assert!(rel(a.rmse, b.rmse) < 1e-12 && rel(a.sse, b.sse) < 1e-12, "{} vs {}", a.rmse, b.rmse);
    // The Umeyama closed form alone has lost digits by now; the residual sums have not.
    let closed = batch.ape.translation_sse_closed_form.unwrap();
    assert!(rel(closed, b.sse) > 1e-8, "the closed form is still exact here: {closed} vs {}", b.sse);
    for (what, x, y, tol) in [("mean", a.mean, b.mean, 1e-4), ("std", a.std, b.std, 1e-4), ("max", a.max, b.max, 1e-3)]
    {
        assert!(rel(x, y) < tol, "online {what} {x} vs batch {y}");
    }
    let half_bin = f64::powi(2.0, -(HISTOGRAM_BITS_PER_OCTAVE as i32) - 1);
    assert!(rel(a.median.unwrap(), b.median.unwrap()) < half_bin + 1e-3);
    let st = s.stream.unwrap();
    assert!(
        st.online.iter().any(|s| *s == "ape.translation_m.mean")
            && st.binned.iter().any(|s| *s == "ape.translation_m.median")
    );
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
            ..Default::default()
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
    let mut engine = StreamEngine::new(&EvalOptions::default()).unwrap();
    push_all(&mut engine, StreamKind::Reference, &reference);
    push_all(&mut engine, StreamKind::Estimate, &est);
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
    let mut engine = StreamEngine::new(&EvalOptions::default()).unwrap();
    push_all(&mut engine, StreamKind::Estimate, &est);
    assert_eq!(engine.snapshot().pending_estimates, ESTIMATE_PENDING as u64);
    push_all(&mut engine, StreamKind::Reference, &reference);
    let r = engine.finish();
    let st = r.stream.as_ref().unwrap();
    assert_eq!(st.unmatched_by_reason.dropped_pending_overflow, est.len() as u64 - ESTIMATE_PENDING as u64);
    assert_eq!(r.association.matched, ESTIMATE_PENDING as u64);
}

#[test]
fn an_rpe_delta_longer_than_the_window_is_reported_not_silently_dropped() {
    let (reference, est) = synthetic(150); // 3000 matched pairs
    let delta = RPE_WINDOW as f64 + 10.0;
    let opts = EvalOptions { rpe: PairOptions::new(delta, DeltaUnit::Frames, true).unwrap(), ..Default::default() };
    let r = streamed(&reference, &est, &opts);
    let st = r.stream.as_ref().unwrap();
    assert!(st.rpe_delta_exceeds_window);
    assert_eq!(st.overflow.rpe_starts_lost_to_window, r.association.matched - delta as u64);
    assert!(r.rpe.translation_m.is_none());
    assert!(st.notes.iter().any(|n| n.contains("RPE window")), "{:?}", st.notes);
    // Seconds: a delta spanning more pairs than the window also loses its starts, counted.
    let opts = EvalOptions { rpe: PairOptions::new(120.0, DeltaUnit::Seconds, true).unwrap(), ..Default::default() };
    let r = streamed(&reference, &est, &opts);
    let st = r.stream.as_ref().unwrap();
    assert!(st.rpe_delta_exceeds_window && st.overflow.rpe_starts_lost_to_window > 0);
    // A consecutive delta needs only its anchor: no window, no loss.
    let opts = EvalOptions { rpe: PairOptions::new(delta, DeltaUnit::Frames, false).unwrap(), ..Default::default() };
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
    let opts = EvalOptions { align: AlignMethod::None, ..Default::default() };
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
    let mut engine = StreamEngine::new(&EvalOptions::default()).unwrap();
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
    let mut engine = StreamEngine::new(&EvalOptions::default()).unwrap();
    engine.push_reference(10 * MS, &Pose::IDENTITY);
    engine.push_reference(5 * MS, &Pose::IDENTITY);
    engine.push_reference(10 * MS, &Pose::IDENTITY);
    engine.end_reference();
    engine.push_reference(20 * MS, &Pose::IDENTITY);
    let r = engine.finish();
    let st = r.stream.unwrap();
    assert_eq!((st.received.reference, st.ignored.reference, st.duplicate_stamps.reference), (4, 2, 1));
    assert_eq!(r.association.reference_poses, 2);
    assert!(matches!(r.robustness, Some(Robustness::NotComputed(_))));
    assert!(st.notes.iter().any(|n| n.contains("no valid velocity sample")), "{:?}", st.notes);
}

#[test]
fn options_a_stream_cannot_honour_are_rejected_with_a_reason() {
    let reject = |opts: EvalOptions| StreamEngine::new(&opts).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        reject(EvalOptions { robustness_align: RobustnessAlign::Se3, ..Default::default() }).contains("batch only")
    );
    let index = AssociationOptions { method: AssociationMethod::Index, ..AssociationOptions::default() };
    assert!(reject(EvalOptions { association: index, ..Default::default() }).contains("index association"));
    let angles = PairOptions::new(10.0, DeltaUnit::Degrees, true).unwrap();
    assert!(reject(EvalOptions { rpe: angles, ..Default::default() }).contains("--all-pairs"));
    assert!(reject(EvalOptions { kitti: true, ..Default::default() }).contains("KITTI"));
    let bad = PairOptions::new(1.5, DeltaUnit::Frames, false).unwrap_err();
    assert!(bad.to_string().contains("whole number"));
    let zero = PairOptions { delta: Delta::Frames(0), all_pairs: false };
    assert!(reject(EvalOptions { rpe: zero, ..Default::default() }).contains("positive"));
    let many = Thresholds { start: 0.0, end: 10.0, step: 1e-5 };
    assert!(reject(EvalOptions { thresholds: Some(many), ..Default::default() }).contains("at most"));
    let meters = PairOptions::new(1.0, DeltaUnit::Meters, true).unwrap();
    assert!(StreamEngine::new(&EvalOptions { rpe: meters, ..Default::default() }).is_ok());
}

#[test]
fn the_snapshot_follows_the_stream_and_robustness_is_none_until_a_reference_velocity_exists() {
    let (reference, est) = synthetic(30);
    let mut engine = StreamEngine::new(&EvalOptions::default()).unwrap();
    assert_eq!(engine.snapshot().r_p, None);
    run(&mut engine, &reference, &est);
    let live = engine.snapshot();
    assert!(live.reference_knots > 0 && live.r_p.is_some() && live.r_r.is_some());
    assert_eq!(live.matched + live.unmatched + live.pending_estimates, live.estimate_received);
    let r = engine.finish();
    let rb = r.robustness.as_ref().and_then(Robustness::section).unwrap();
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
            0 => EvalOptions::default(),
            1 => EvalOptions {
                align: AlignMethod::Sim3,
                rpe: PairOptions::new(0.3, DeltaUnit::Seconds, true).unwrap(),
                robustness_align: RobustnessAlign::Origin,
                ..Default::default()
            },
            2 => EvalOptions {
                association: AssociationOptions { method: AssociationMethod::Interpolate, t_offset_ns: 3 * MS, ..AssociationOptions::default() },
                rpe: PairOptions::new(0.2, DeltaUnit::Meters, true).unwrap(),
                thresholds: Some(Thresholds { start: 0.0, end: 1.0, step: 0.01 }),
                ..Default::default()
            },
            _ => EvalOptions {
                align: AlignMethod::Posyaw,
                n_to_align: Some(7),
                rpe: PairOptions::new(5.0, DeltaUnit::Degrees, false).unwrap(),
                pairs_from_reference: true,
                ..Default::default()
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
        if let Some(rb) = r.robustness.as_ref().and_then(Robustness::section) {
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
