//! Tests of the clock-offset estimate: generated motion with known offsets, refusals, the peak helpers.

use super::*;
use crate::associate::{AssociationOptions, associate};
use nalgebra::Vector3;
use posegauge_shared::Pose;
use posegauge_shared::rng::SplitMix64;
use posegauge_shared::se3::so3_exp;
use std::f64::consts::TAU;

/// A Unix-epoch start, as in real TUM files (stamps near 1.3e18 ns).
const T0: i64 = 1_305_031_102_000_000_000;

fn uniform(r: &mut SplitMix64) -> f64 {
    (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

fn gauss(r: &mut SplitMix64) -> f64 {
    let (u, v) = (uniform(r).max(1e-300), uniform(r));
    (-2.0 * u.ln()).sqrt() * (TAU * v).cos()
}

fn gauss3(r: &mut SplitMix64, sigma: f64) -> Vector3<f64> {
    Vector3::new(gauss(r), gauss(r), gauss(r)) * sigma
}

/// Rich rotation: roll, pitch and yaw each a sum of six sinusoids of random frequency
/// (0.15–3 Hz, log-uniform), phase and rate amplitude (0.1–0.5 rad/s), from `seed`.
fn rich_motion(seed: u64) -> impl Fn(f64) -> Pose {
    let mut rng = SplitMix64::new(seed ^ 0x5EED_F00D);
    let mut terms = [[(0.0, 0.0, 0.0); 6]; 3];
    for axis in &mut terms {
        for term in axis.iter_mut() {
            let f = 0.15 * 20f64.powf(uniform(&mut rng));
            let rate = 0.1 + 0.4 * uniform(&mut rng);
            *term = ((rate / (TAU * f)).min(0.5), f, TAU * uniform(&mut rng));
        }
    }
    move |t: f64| {
        let angle =
            |axis: &[(f64, f64, f64); 6]| axis.iter().map(|&(a, f, p)| a * (TAU * f * t + p).sin()).sum::<f64>();
        let q = UnitQuaternion::from_euler_angles(angle(&terms[0]), angle(&terms[1]), angle(&terms[2]));
        Pose::from_unit_quaternion(Vector3::new((0.3 * t).sin(), (0.2 * t).cos(), 0.1 * t), &q)
    }
}

/// The motion of the single-case tests.
fn rich(t: f64) -> Pose {
    rich_motion(11)(t)
}

fn traj(stamps: Vec<i64>, poses: Vec<Pose>) -> Trajectory {
    Trajectory { lines: (1..=stamps.len() as u32).collect(), stamps_ns: Some(stamps), poses, ..Default::default() }
}

/// Reference at 200 Hz over 40 s of `truth`; estimate at ~30 Hz with ±5 ms jitter over 36 s of
/// its own clock, whose stamp `s` is true time `s + offset` (so `offset` is what `--t-offset`
/// needs), in another world and body frame, positions scaled by 0.5, rotation noise 3 mrad and
/// position noise 1 cm.
fn pair(truth: &dyn Fn(f64) -> Pose, offset_ns: i64, seed: u64) -> (Trajectory, Trajectory) {
    noisy_pair(truth, offset_ns, seed, 1.0)
}

/// [`pair`] with the rotation and position noise scaled by `noise`.
fn noisy_pair(truth: &dyn Fn(f64) -> Pose, offset_ns: i64, seed: u64, noise: f64) -> (Trajectory, Trajectory) {
    let mut rng = SplitMix64::new(seed);
    let rs: Vec<i64> = (0..8000).map(|k| T0 + k * 5_000_000).collect();
    let rp = rs.iter().map(|&s| truth(ns_to_s(s - T0))).collect();
    let world =
        Pose::from_unit_quaternion(Vector3::new(3.0, -1.0, 0.5), &UnitQuaternion::from_euler_angles(0.4, -0.7, 2.1));
    let body =
        Pose::from_unit_quaternion(Vector3::new(0.05, 0.0, 0.1), &UnitQuaternion::from_euler_angles(1.5, 0.1, -0.3));
    let mut es = Vec::new();
    let mut ep = Vec::new();
    for k in 0..1080i64 {
        let s = T0 + 2_000_000_000 + k * 33_333_333 + ((uniform(&mut rng) - 0.5) * 10e6) as i64;
        let mut p = world.compose(&truth(ns_to_s(s - T0 + offset_ns))).compose(&body);
        let jolt = so3_exp(&gauss3(&mut rng, 3e-3 * noise));
        p.rotation *= jolt.to_rotation_matrix().matrix();
        p.translation = p.translation * 0.5 + gauss3(&mut rng, 0.01 * noise);
        es.push(s);
        ep.push(p);
    }
    (traj(es, ep), traj(rs, rp))
}

#[test]
fn recovers_generated_offsets_within_a_millisecond() {
    let offsets_ns = [0, 123_456_700, -432_100_000, 487_654_321, -250_002_500, 2_500_000];
    let mut worst = 0i64;
    for &offset in &offsets_ns {
        for seed in [1u64, 2, 3] {
            let (est, reference) = pair(&rich_motion(seed), offset, seed);
            let e = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap();
            let err = e.offset_ns - offset;
            eprintln!(
                "offset {:+.7} s seed {seed}: found {:+.7} s, error {:+.3} ms, correlation {:.4}, second {:.4}, sharpness {:.2}",
                ns_to_s(offset),
                e.offset_s,
                err as f64 * 1e-6,
                e.correlation,
                e.second_peak,
                e.sharpness
            );
            worst = worst.max(err.abs());
            assert!(err.abs() <= 1_000_000, "offset {offset} ns, seed {seed}: found {} ns", e.offset_ns);
            assert!(e.correlation > 0.9 && e.sharpness > 1.5, "{e:?}");
            assert_eq!(e.grid_ns, DEFAULT_GRID_NS);
            assert!(e.overlap_s > 30.0, "{e:?}");
        }
    }
    eprintln!("worst error {:.3} ms", worst as f64 * 1e-6);
}

#[test]
fn noise_free_generated_offsets_are_within_a_quarter_millisecond() {
    let mut worst = 0i64;
    for &offset in &[0, 123_456_700, -432_100_000, 2_500_000] {
        for seed in [1u64, 2, 3] {
            let (est, reference) = noisy_pair(&rich_motion(seed), offset, seed, 0.0);
            let e = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap();
            worst = worst.max((e.offset_ns - offset).abs());
        }
    }
    eprintln!("noise-free worst error {:.3} ms", worst as f64 * 1e-6);
    assert!(worst <= 250_000, "{worst} ns");
}

/// The found offset is the one `associate` adds to the estimate's stamps: with it, the
/// relative rotation of consecutive matched pairs agrees between estimate and reference.
#[test]
fn the_offset_has_the_convention_of_t_offset() {
    let offset = 300_000_000;
    let (est, reference) = pair(&rich, offset, 7);
    let e = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap();
    let mismatch = |t_offset_ns: i64| {
        let opts = AssociationOptions { t_offset_ns, ..Default::default() };
        let a = associate(&reference, &est, &opts).unwrap();
        let (er, rr) = (a.estimate(), a.reference());
        let n = a.len() - 1;
        let sum: f64 = (0..n)
            .map(|i| {
                let angle =
                    |side: &crate::associate::Matched<'_>| side.get(i).between(side.get(i + 1)).rotation_angle_rad();
                (angle(&er) - angle(&rr)).abs()
            })
            .sum();
        (sum / n as f64, a.pairs.len())
    };
    let (good, n_good) = mismatch(e.offset_ns);
    let (bad, _) = mismatch(-e.offset_ns);
    assert!(n_good > 1000, "{n_good}");
    assert!(good < 0.3 * bad, "with the offset {good}, with its negation {bad}");
}

fn constant_rate(t: f64) -> Pose {
    let q = so3_exp(&(Vector3::new(0.3, -0.5, 0.8).normalize() * 0.8 * t));
    Pose::from_unit_quaternion(Vector3::new(t, 0.0, 0.0), &q)
}

fn translation_only(t: f64) -> Pose {
    Pose::new(Pose::IDENTITY.rotation, Vector3::new(t.sin(), (2.0 * t).cos(), 0.3 * t))
}

/// Without noise: the rate is exactly constant on both sides.
fn clean(truth: &dyn Fn(f64) -> Pose, offset_ns: i64) -> (Trajectory, Trajectory) {
    let rs: Vec<i64> = (0..4000).map(|k| T0 + k * 10_000_000).collect();
    let es: Vec<i64> = (0..1000).map(|k| T0 + 2_000_000_000 + k * 33_333_333).collect();
    let rp = rs.iter().map(|&s| truth(ns_to_s(s - T0))).collect();
    let ep = es.iter().map(|&s| truth(ns_to_s(s - T0 + offset_ns))).collect();
    (traj(es, ep), traj(rs, rp))
}

#[test]
fn constant_angular_rate_and_pure_translation_are_refused() {
    for (name, truth) in [("constant rate", &constant_rate as &dyn Fn(f64) -> Pose), ("translation", &translation_only)]
    {
        let (est, reference) = clean(truth, 100_000_000);
        let err = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap_err();
        eprintln!("{name}: {err}");
        assert!(matches!(err, OffsetError::ConstantRate { side: Side::Estimate, .. }), "{name}: {err:?}");
        assert!(err.to_string().contains("--t-offset SECONDS"), "{err}");
        // A noisy estimate against a clean reference: the reference's rate is still constant.
        let (est, reference) = pair(truth, 100_000_000, 5);
        let err = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap_err();
        eprintln!("{name}, noisy estimate: {err}");
        assert!(matches!(err, OffsetError::ConstantRate { side: Side::Reference, .. }), "{name}: {err:?}");
        // Both noisy (the reference gets its own noise): the rates vary, but only by noise,
        // which does not correlate.
        let (est, mut reference) = pair(truth, 100_000_000, 5);
        let mut rng = SplitMix64::new(77);
        for p in &mut reference.poses {
            p.rotation *= so3_exp(&gauss3(&mut rng, 1e-3)).to_rotation_matrix().matrix();
        }
        let err = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap_err();
        eprintln!("{name}, both noisy: {err}");
        assert!(matches!(err, OffsetError::WeakCorrelation { .. }), "{name}: {err:?}");
    }
}

#[test]
fn periodic_rotation_is_ambiguous() {
    // A yaw oscillation of period 0.5 s: |ω| repeats every 0.25 s.
    let periodic = |t: f64| {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4 * (TAU * 2.0 * t).sin());
        Pose::from_unit_quaternion(Vector3::zeros(), &q)
    };
    let (est, reference) = pair(&periodic, 100_000_000, 3);
    let err = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap_err();
    eprintln!("{err}");
    let OffsetError::Ambiguous { sharpness, second_offset_s, offset_s, .. } = err else { panic!("{err:?}") };
    assert!(sharpness < 1.1, "{sharpness}");
    assert!(
        ((second_offset_s - offset_s).abs() / 0.25 - ((second_offset_s - offset_s).abs() / 0.25).round()).abs() < 0.1
    );
}

#[test]
fn an_offset_outside_the_window_is_at_its_edge() {
    // The peak just outside the window: its flank rises to the edge.
    let (est, reference) = pair(&rich, 520_000_000, 1);
    let opts = OffsetOptions { search_ns: 500_000_000, ..Default::default() };
    let err = estimate_offset(&est, &reference, &opts).unwrap_err();
    eprintln!("{err}");
    assert!(matches!(err, OffsetError::AtSearchEdge { .. }), "{err:?}");
    // A window centred nearer finds it.
    let opts = OffsetOptions { center_ns: 300_000_000, ..opts };
    let e = estimate_offset(&est, &reference, &opts).unwrap();
    assert!((e.offset_ns - 520_000_000).abs() < 1_000_000, "{e:?}");
}

#[test]
fn too_short_an_overlap_and_missing_stamps_are_refused() {
    let (est, reference) = pair(&rich, 0, 1);
    let short = est.within(Some(T0 + 5_000_000_000), Some(T0 + 8_000_000_000)).unwrap();
    let err = estimate_offset(&short, &reference, &OffsetOptions::default()).unwrap_err();
    eprintln!("{err}");
    assert!(matches!(err, OffsetError::TooShortOverlap { .. }), "{err:?}");
    // Trajectories 100 s apart.
    let mut far = est.clone();
    far.stamps_ns = far.stamps_ns.map(|s| s.iter().map(|t| t + 100_000_000_000).collect());
    assert!(matches!(
        estimate_offset(&far, &reference, &OffsetOptions::default()),
        Err(OffsetError::TooShortOverlap { .. })
    ));
    let mut kitti = est.clone();
    kitti.stamps_ns = None;
    let err = estimate_offset(&kitti, &reference, &OffsetOptions::default()).unwrap_err();
    assert_eq!(err, OffsetError::NoStamps(Side::Estimate));
    let mut unsorted = reference.clone();
    unsorted.stamps_ns.as_mut().unwrap().swap(10, 11);
    let err = estimate_offset(&est, &unsorted, &OffsetOptions::default()).unwrap_err();
    assert_eq!(err, OffsetError::Unsorted { side: Side::Reference, index: 11 });
    let bad = OffsetOptions { grid_ns: 0, ..Default::default() };
    assert!(matches!(estimate_offset(&est, &reference, &bad), Err(OffsetError::Options(_))));
}

#[test]
fn a_gap_in_the_reference_is_skipped() {
    let (est, reference) = pair(&rich, -150_000_000, 4);
    // Drop 12 s of the reference (as the fr2_desk ground truth does).
    let keep: Vec<usize> = (0..reference.len()).filter(|&i| !(2000..4400).contains(&i)).collect();
    let stamps = reference.stamps_ns.as_ref().unwrap();
    let gappy = traj(keep.iter().map(|&i| stamps[i]).collect(), keep.iter().map(|&i| reference.poses[i]).collect());
    let e = estimate_offset(&est, &gappy, &OffsetOptions::default()).unwrap();
    assert!((e.offset_ns + 150_000_000).abs() < 1_000_000, "{e:?}");
    assert!(e.overlap_s < 25.0, "{e:?}");
}

#[test]
fn preferred_offset_warns_only_beyond_the_tolerance() {
    let (est, reference) = pair(&rich, 200_000_000, 2);
    let opts = OffsetOptions::default();
    let p = preferred_offset(&est, &reference, 0, &opts).unwrap();
    assert!((p.offset_ns - 200_000_000).abs() < 1_000_000, "{p:?}");
    // Tolerance: two sample periods of the 30 Hz estimate.
    assert!((p.tolerance_ns() - 66_666_666).abs() < 200_000, "{}", p.tolerance_ns());
    assert!(preferred_offset(&est, &reference, 200_000_000, &opts).is_none());
    assert!(preferred_offset(&est, &reference, 150_000_000, &opts).is_none());
    let far = preferred_offset(&est, &reference, 300_000_000, &opts).unwrap();
    assert!((far.offset_ns - 200_000_000).abs() < 1_000_000, "{far:?}");
    // No timing information: no warning.
    let (est, reference) = clean(&constant_rate, 0);
    assert!(preferred_offset(&est, &reference, 500_000_000, &opts).is_none());
}

#[test]
fn the_estimate_round_trips_through_json() {
    let (est, reference) = pair(&rich, 42_000_000, 9);
    let e = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap();
    let json = serde_json::to_string(&e).unwrap();
    assert!(json.contains("\"offset_s\":") && json.contains("\"sharpness\":"), "{json}");
    let back: OffsetEstimate = serde_json::from_str(&json).unwrap();
    assert_eq!(back.offset_ns, e.offset_ns);
    assert!((back.sharpness - e.sharpness).abs() < 1e-12 && (back.correlation - e.correlation).abs() < 1e-12);
}

#[test]
fn second_peak_skips_the_main_lobe() {
    // Main lobe 2..=6 around 4, ripples inside the descent, a side peak at 9.
    let ncc = [0.1, 0.2, 0.5, 0.8, 0.95, 0.7, 0.3, 0.1, 0.3, 0.45, 0.2, f64::NAN];
    assert_eq!(second_peak(&ncc, 4), (0.45, 9));
    // Nothing outside the lobe: its higher end.
    let ncc = [0.6, 0.8, 0.9, 0.85, 0.7];
    assert_eq!(second_peak(&ncc, 2), (0.7, 4));
}

/// Masks as the rate grids have them: masked-out ends, and for `gaps` a few masked-out runs
/// inside; the values are 0 where masked out, as after centring.
fn masked_signal(r: &mut SplitMix64, n: usize, ends: (usize, usize), gaps: bool) -> (Vec<f64>, Vec<f64>) {
    let mut m: Vec<f64> = (0..n).map(|i| if i < ends.0 || i + ends.1 >= n { 0.0 } else { 1.0 }).collect();
    if gaps {
        for _ in 0..3 {
            let start = (uniform(r) * n as f64) as usize;
            for x in m.iter_mut().skip(start).take(1 + (uniform(r) * 9.0) as usize) {
                *x = 0.0;
            }
        }
    }
    let x = m.iter().map(|&m| m * gauss(r)).collect();
    (x, m)
}

#[test]
fn lag_sums_equal_the_sums_of_each_lag_bit_for_bit() {
    let mut rng = SplitMix64::new(11);
    for (case, &(n, lags, est_ends, ref_ends, est_gaps, ref_gaps)) in [
        (500, 41, (0, 0), (0, 0), false, false),
        (500, 41, (4, 4), (30, 12), false, false),
        (501, 43, (4, 5), (30, 12), true, false),
        (500, 40, (3, 3), (0, 7), false, true),
        (37, 9, (1, 2), (2, 1), true, true),
        (3, 2, (0, 0), (0, 0), false, false),
    ]
    .iter()
    .enumerate()
    {
        let (x, mx) = masked_signal(&mut rng, n, est_ends, est_gaps);
        let (y, my) = masked_signal(&mut rng, n + lags - 1, ref_ends, ref_gaps);
        let fast = lag_sums(&x, &mx, &y, &my, lags);
        assert_eq!(fast.len(), lags);
        for (l, s) in fast.iter().enumerate() {
            let one = Sums::of(&x, &mx, &y[l..l + n], &my[l..l + n]);
            let bits = |s: &Sums| [s.n, s.x, s.y, s.xx, s.yy, s.xy].map(f64::to_bits);
            assert_eq!(bits(s), bits(&one), "case {case}, lag {l}");
        }
    }
}

#[test]
fn the_sample_search_from_a_cursor_equals_bisection() {
    let stamps: Vec<i64> = [0, 10, 10, 20, 35, 35, 35, 50].iter().map(|ms| T0 + ms * 1_000_000).collect();
    let t = traj(stamps.clone(), stamps.iter().map(|&s| rich(ns_to_s(s - T0))).collect());
    let track = Track::new(&stamps, &t, T0, 1_000_000_000);
    let mut from = 0;
    // Rising, repeated, then falling and rising again: every answer is the bisection's.
    for q in [-1.0, 0.0, 0.005, 0.01, 0.01, 0.02, 0.034, 0.035, 0.049, 0.05, 0.06, 0.02, 0.0, -0.5, 0.035, 1.0] {
        assert_eq!(track.after(q, &mut from), track.t.partition_point(|&s| s <= q), "t = {q}");
        assert_eq!(from, track.t.partition_point(|&s| s <= q));
    }
}
