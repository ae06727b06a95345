//! The streaming engine's per-sample path allocates nothing after warm-up (STYLE.md, hot path).
//!
//! A counting `#[global_allocator]` counts allocations, deallocations and reallocations made by
//! this thread while counting is on; this binary holds this one test only, so nothing else runs
//! beside it. Every metric is on: association, running alignment and online APE, RPE, robustness
//! (both spline tracks and the knot merge), motion statistics, and `snapshot()` between samples;
//! and the live evaluator's health monitor beside it (the engine's tap of decided pairs and
//! knots, every rule, confidence that drops and recovers so that rules raise and clear, the
//! windowed snapshot and the tick).

use nalgebra::{UnitQuaternion, Vector3};
use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::associate::{AssociationMethod, AssociationOptions};
use posegauge_evaluator::eval::{EvalOptions, RobustnessAlign};
use posegauge_evaluator::health::{HealthConfig, HealthMonitor};
use posegauge_evaluator::relative::{DeltaUnit, PairOptions};
use posegauge_evaluator::robustness::Thresholds;
use posegauge_evaluator::stream::StreamEngine;
use posegauge_shared::Pose;
use posegauge_shared::wire::MetricsSnapshot;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_of;

const WARM_UP_SAMPLES: usize = 10_000;
const MEASURED_SAMPLES: usize = 200_000;
/// Reference rate 200 Hz; the estimate runs at 40 Hz, 1 ms late.
const REFERENCE_PERIOD_NS: i64 = 5_000_000;
const ESTIMATE_EVERY: usize = 5;

/// A looping flight path with a turning, pitching body; `noise` perturbs it per sample `k`.
fn pose(t_ns: i64, noise: f64, k: u64) -> Pose {
    let t = t_ns as f64 * 1e-9;
    let n = |s: u64| ((k.wrapping_mul(0x9e37_79b9).wrapping_add(s * 7919) % 2001) as f64 / 1000.0 - 1.0) * noise;
    let p = Vector3::new(5.0 * (0.2 * t).cos() + n(1), 5.0 * (0.2 * t).sin() + n(2), (0.1 * t).sin() + n(3));
    let q =
        UnitQuaternion::from_euler_angles(0.05 * (0.9 * t).sin() + n(4), 0.1 * (0.3 * t).cos() + n(5), 0.2 * t + n(6));
    Pose::from_unit_quaternion(p, &q)
}

/// One sample of the interleaved pair: the reference every period, the estimate (a noisy copy,
/// 1 ms later) every `ESTIMATE_EVERY` reference samples.
enum Sample {
    Reference(i64, Pose),
    Estimate(i64, Pose),
}

fn sample(index: usize) -> Sample {
    // Per group of ESTIMATE_EVERY + 1 samples: ESTIMATE_EVERY reference samples, then one estimate.
    let group = index / (ESTIMATE_EVERY + 1);
    let slot = index % (ESTIMATE_EVERY + 1);
    if slot < ESTIMATE_EVERY {
        let k = group * ESTIMATE_EVERY + slot;
        let t = k as i64 * REFERENCE_PERIOD_NS;
        Sample::Reference(t, pose(t, 0.0, 0))
    } else {
        let t = (group * ESTIMATE_EVERY) as i64 * REFERENCE_PERIOD_NS + 1_000_000;
        Sample::Estimate(t, pose(t, 0.01, group as u64))
    }
}

fn push(engine: &mut StreamEngine, health: &mut HealthMonitor, s: &Sample, index: usize) {
    let now = match s {
        Sample::Reference(t, p) => {
            engine.push_reference(*t, p);
            health.on_reference(*t, *t);
            *t
        }
        Sample::Estimate(t, p) => {
            engine.push_estimate(*t, p);
            // The confidence drops for 2000 samples in every 6000: the rule raises and clears.
            let confidence = if index % 6000 < 2000 { 0.2 } else { 0.9 };
            health.on_estimate(*t, p, Some(confidence), false, *t);
            health.on_latency(*t, 20_000);
            *t
        }
    };
    health.take_decided(engine, now);
}

/// Runs warm-up then the measured part; returns (allocations, deallocations, reallocations) of
/// the measured part and the samples' matched count.
fn measure(opts: &EvalOptions) -> ([u64; 3], u64) {
    let mut engine = StreamEngine::new(opts).expect("stream options");
    engine.enable_tap();
    let mut health = HealthMonitor::new(&HealthConfig::default(), opts.robustness.kappa);
    for i in 0..WARM_UP_SAMPLES {
        push(&mut engine, &mut health, &sample(i), i);
    }
    let mut changes = 0u64;
    let (counts, matched) = allocations_of(|| {
        let mut matched = 0;
        for i in WARM_UP_SAMPLES..WARM_UP_SAMPLES + MEASURED_SAMPLES {
            // The sample is built outside the engine; building it allocates nothing either.
            let s = sample(i);
            push(&mut engine, &mut health, &s, i);
            if i % 64 == 0 {
                matched = std::hint::black_box(engine.snapshot()).matched;
                let now = (i / (ESTIMATE_EVERY + 1) * ESTIMATE_EVERY) as i64 * REFERENCE_PERIOD_NS;
                health.tick(now);
                let mut window = MetricsSnapshot::default();
                health.fill_snapshot(&mut window, now);
                std::hint::black_box(window);
                health.drain_events(|e| changes += u64::from(std::hint::black_box(e).level != 7));
            }
        }
        matched.max(std::hint::black_box(engine.snapshot()).matched)
    });
    let (section, _) = health.finish();
    assert!(changes >= 10, "the health rules must have changed level ({changes} changes)");
    assert!(section.summary.changes >= changes);
    let report = engine.finish();
    assert!(
        report.robustness.as_ref().and_then(|r| r.section()).is_some_and(|r| r.matched_samples > 1000),
        "robustness must have run"
    );
    assert!(report.rpe.rotation_deg.is_some_and(|s| s.count > 1000), "RPE must have run");
    assert!(report.ape.rotation_deg.is_some_and(|s| s.count > 1000), "APE must have run");
    (counts, matched)
}

#[test]
fn the_per_sample_path_and_the_snapshot_allocate_nothing_after_warm_up() {
    let every_metric = EvalOptions::default();
    // The other paths: interpolation, sim3 (the scaled-pair buffer overflows during the measured
    // part), all-pairs seconds (the RPE window), robustness origin, discrete thresholds.
    let other_paths = EvalOptions {
        association: AssociationOptions { method: AssociationMethod::Interpolate, ..AssociationOptions::default() },
        align: AlignMethod::Sim3,
        rpe: PairOptions::new(2.0, DeltaUnit::Seconds, true).unwrap(),
        robustness_align: RobustnessAlign::Origin,
        thresholds: Some(Thresholds { start: 0.0, end: 1.0, step: 0.001 }),
        ..every_metric.clone()
    };
    let meters = EvalOptions {
        align: AlignMethod::Posyaw,
        n_to_align: Some(5000),
        rpe: PairOptions::new(3.0, DeltaUnit::Meters, true).unwrap(),
        pairs_from_reference: true,
        ..every_metric.clone()
    };
    for (name, opts) in
        [("defaults", every_metric), ("interpolate/sim3/seconds", other_paths), ("posyaw/meters", meters)]
    {
        let (counts, matched) = measure(&opts);
        assert!(matched as usize > MEASURED_SAMPLES / (ESTIMATE_EVERY + 1), "{name}: only {matched} matched");
        assert_eq!(
            counts,
            [0, 0, 0],
            "{name}: allocations, deallocations, reallocations during {MEASURED_SAMPLES} samples"
        );
    }
}
