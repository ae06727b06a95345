//! Criterion micro-benchmarks of the latency issue: one spline segment's velocities, one engine
//! update with every metric on, one Umeyama update and solve, and file parsing throughput.
//!
//! `cargo bench --bench micro` (about a minute of measurement; a filter such as
//! `cargo bench --bench micro -- engine` runs a subset). Every input is generated in memory:
//!
//! * `spline/*`: four control poses 0.1 s apart on a smooth 3D loop, `Δt = 0.1 s`;
//!   `new_evaluate0/*` builds the segment and evaluates it at its knot (`u = 0`, the velocity at
//!   `τ_i` the robustness metric uses), `evaluate/*` evaluates a prebuilt segment.
//! * `engine/push_every_metric`: a [`StreamEngine`] with the options of `evaluator/tests/no_alloc.rs`
//!   (nearest association, SE(3) alignment with online APE, RPE at 1 frame, robustness on both
//!   spline tracks with the knot merge, motion statistics) fed a 200 Hz reference and a 20 Hz
//!   estimate (1 ms after a reference sample, 1 cm / 0.01 rad noise), interleaved in stamp order.
//!   The loop is periodic (60 s), so the feed continues forever with shifted stamps; 300 s are
//!   pushed before criterion starts, so every bounded buffer is full (steady state). One
//!   iteration is one second of the pair, [`ENGINE_BATCH`] pushes; the per-sample time is the
//!   iteration time divided by that (criterion prints the rate, `Throughput::Elements`).
//! * `engine/push_every_metric_with_health`: the same feed with the engine's tap on and the live
//!   evaluator's [`HealthMonitor`] beside it, fed as `listen` feeds it (every sample, the decided
//!   pairs and knots, confidence with every estimate, the time-based rules after each sample):
//!   the difference to `push_every_metric` is the per-sample cost of the windowed metrics and
//!   the health rules (target ≤ 200 ns), measured side by side in one run.
//! * `umeyama/*`: `solve` on the sums of 1024 matched pairs; `push` of 1024 pairs a batch into
//!   sums that keep growing (`Throughput::Elements`).
//! * `parse/*`: [`RecordReader`] over an in-memory buffer (`&[u8]`, a `BufRead`) of
//!   [`PARSE_LINES`] generated lines, every record checked before the benchmark; the rate is in
//!   decimal MB/s (`Throughput::BytesDecimal`). `tum_plain`: stamps `%.6f`, values `%.9f` (as
//!   ORB-SLAM writes them); `tum_18e`: every field `%.18e` (as evo and numpy write them);
//!   `euroc`: the 17 columns of EuRoC's `groundtruth/data.csv`, integer ns and `%.6f`.
//! * `associate/nearest_300k`: the batch's nearest-stamp association (`max_dt` 10 ms) of two
//!   300 000-pose trajectories at 100 Hz, every estimate stamp 0.5-4.5 ms after a reference stamp
//!   (`Throughput::Elements`: estimate poses).
//! * `offset/estimate_120s`: the clock-offset estimate of two minutes of a 100 Hz estimate
//!   (2 mm / 2 mrad noise, its clock 40 ms late) against the reference around them, searched
//!   ±1 s on the 5 ms grid: what every stamped batch run pays for its clock-offset check.

use std::f64::consts::{FRAC_PI_2, TAU};
use std::fmt::Write as _;
use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use posegauge_evaluator::align::{AlignMethod, UmeyamaSums};
use posegauge_evaluator::associate::{AssociationOptions, associate};
use posegauge_evaluator::eval::EvalOptions;
use posegauge_evaluator::health::{HealthConfig, HealthMonitor};
use posegauge_evaluator::offset::{OffsetOptions, estimate_offset};
use posegauge_evaluator::stream::{LostCounts, StreamEngine};
use posegauge_shared::formats::{Format, RecordReader};
use posegauge_shared::se3::{isometry_from_pose, so3_exp};
use posegauge_shared::spline::{SplineKind, SplineSegment};
use posegauge_shared::{Pose, Trajectory};

/// Period of the generated loop, s (every frequency of [`path_pose`] is a multiple of `1/PERIOD_S`).
const PERIOD_S: f64 = 60.0;
/// [`PERIOD_S`] in ns.
const PERIOD_NS: i64 = 60_000_000_000;
/// Reference sample period (200 Hz), ns.
const REFERENCE_PERIOD_NS: i64 = 5_000_000;
/// One estimate sample every this many reference samples (20 Hz).
const ESTIMATE_EVERY: usize = 10;
/// The estimate sample's stamp is this much after its reference sample's, ns.
const ESTIMATE_LAG_NS: i64 = 1_000_000;
/// Pushes per engine iteration: one second of the pair (200 reference + 20 estimate samples).
const ENGINE_BATCH: usize = 220;
/// Stream pushed before the engine is measured, in periods (300 s, 66 000 samples: more than
/// every window of the engine holds).
const ENGINE_WARM_UP_PERIODS: usize = 5;
/// Matched pairs of the Umeyama benchmarks.
const UMEYAMA_PAIRS: usize = 1024;
/// Data lines of each parsing buffer.
const PARSE_LINES: usize = 100_000;
/// Poses of each trajectory of the association benchmark (the size of the batch issue's pair).
const ASSOCIATE_POSES: usize = 300_000;
/// Poses of the estimate of the offset benchmark: the two minutes at 100 Hz that the batch's
/// clock-offset check reads.
const OFFSET_POSES: usize = 12_000;
/// How late the offset benchmark's estimate clock runs, ns.
const OFFSET_LATE_NS: i64 = 40_000_000;
/// First stamp of the parsing buffers, ns (EuRoC MH_01's first ground-truth second).
const PARSE_FIRST_NS: i64 = 1_403_636_580_000_000_000;

/// A `Vector3<f64>` without naming nalgebra (not a dependency of the root package).
macro_rules! v3 {
    ($x:expr, $y:expr, $z:expr) => {{
        let mut v = Pose::IDENTITY.translation;
        v.x = $x;
        v.y = $y;
        v.z = $z;
        v
    }};
}

/// A deterministic value in `[-1, 1)` for (`seed`, `channel`) (SplitMix64's finalizer).
fn unit_noise(seed: u64, channel: u64) -> f64 {
    let mut z = seed.wrapping_mul(8).wrapping_add(channel).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// A smooth 3D loop of period [`PERIOD_S`] (radius 5 m, climbing ±1 m, facing along the loop,
/// pitching and rolling), perturbed by `noise` (m and rad) drawn from `seed`.
fn path_pose(t_s: f64, noise: f64, seed: u64) -> Pose {
    let w = TAU / PERIOD_S * t_s;
    let n = |channel| noise * unit_noise(seed, channel);
    let p = v3!(5.0 * w.cos() + n(1), 5.0 * w.sin() + n(2), (2.0 * w).sin() + n(3));
    let yaw = so3_exp(&v3!(0.0, 0.0, w + FRAC_PI_2 + n(4)));
    let pitch = so3_exp(&v3!(0.0, 0.1 * (3.0 * w).cos() + n(5), 0.0));
    let roll = so3_exp(&v3!(0.05 * (9.0 * w).sin() + n(6), 0.0, 0.0));
    Pose::from_unit_quaternion(p, &(yaw * pitch * roll))
}

/// Seconds of a stamp.
fn secs(ns: i64) -> f64 {
    ns as f64 * 1e-9
}

// ---------------------------------------------------------------------------------------------
// One spline segment.

fn spline(c: &mut Criterion) {
    let mut g = c.benchmark_group("spline");
    g.warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    let controls = [0.0, 1.0, 2.0, 3.0].map(|j| isometry_from_pose(&path_pose(10.0 + 0.1 * j, 0.0, 0)));
    for (name, kind) in [("se3", SplineKind::Se3), ("split", SplineKind::Split)] {
        g.bench_function(format!("new_evaluate0/{name}"), |b| {
            b.iter(|| SplineSegment::new(kind, black_box(&controls), black_box(0.1)).evaluate(black_box(0.0)))
        });
        let segment = SplineSegment::new(kind, &controls, 0.1);
        g.bench_function(format!("evaluate/{name}"), |b| b.iter(|| black_box(&segment).evaluate(black_box(0.0))));
    }
    g.finish();
}

// ---------------------------------------------------------------------------------------------
// One engine update with every metric on.

/// One sample of the interleaved pair, its stamp within the period.
struct Sample {
    estimate: bool,
    stamp_ns: i64,
    pose: Pose,
}

/// One period of the 200 Hz reference and 20 Hz estimate in stamp order, replayed forever with
/// the stamps shifted by a period each time round.
struct Feed {
    period: Vec<Sample>,
    next: usize,
    offset_ns: i64,
    pushed: u64,
}

impl Feed {
    fn new() -> Self {
        let reference_samples = (PERIOD_NS / REFERENCE_PERIOD_NS) as usize;
        let mut period = Vec::with_capacity(reference_samples + reference_samples / ESTIMATE_EVERY);
        for k in 0..reference_samples {
            let t = k as i64 * REFERENCE_PERIOD_NS;
            period.push(Sample { estimate: false, stamp_ns: t, pose: path_pose(secs(t), 0.0, 0) });
            if k % ESTIMATE_EVERY == 0 {
                let t = t + ESTIMATE_LAG_NS;
                period.push(Sample { estimate: true, stamp_ns: t, pose: path_pose(secs(t), 0.01, k as u64) });
            }
        }
        Self { period, next: 0, offset_ns: 0, pushed: 0 }
    }

    #[inline]
    fn push_next(&mut self, engine: &mut StreamEngine) {
        let s = &self.period[self.next];
        let t = s.stamp_ns + self.offset_ns;
        if s.estimate {
            engine.push_estimate(t, &s.pose);
        } else {
            engine.push_reference(t, &s.pose);
        }
        self.next += 1;
        if self.next == self.period.len() {
            self.next = 0;
            self.offset_ns += PERIOD_NS;
        }
        self.pushed += 1;
    }

    /// [`Feed::push_next`], and the health monitor fed as `listen` feeds it.
    #[inline]
    fn push_next_health(&mut self, engine: &mut StreamEngine, health: &mut HealthMonitor) {
        let s = &self.period[self.next];
        let t = s.stamp_ns + self.offset_ns;
        if s.estimate {
            engine.push_estimate(t, &s.pose);
            health.on_estimate(t, &s.pose, Some(0.9), false, t);
        } else {
            engine.push_reference(t, &s.pose);
            health.on_reference(t, t);
        }
        health.on_latency(t, 20_000);
        health.take_decided(engine, t);
        self.next += 1;
        if self.next == self.period.len() {
            self.next = 0;
            self.offset_ns += PERIOD_NS;
        }
        self.pushed += 1;
    }
}

/// Every metric the stream computes, as `evaluator/tests/no_alloc.rs` (the defaults of `listen`).
fn every_metric() -> EvalOptions {
    EvalOptions::default()
}

fn engine(c: &mut Criterion) {
    let mut feed = Feed::new();
    let mut engine = StreamEngine::new(&every_metric()).expect("stream options");
    for _ in 0..ENGINE_WARM_UP_PERIODS * feed.period.len() {
        feed.push_next(&mut engine);
    }
    let mut g = c.benchmark_group("engine");
    g.warm_up_time(Duration::from_secs(2)).measurement_time(Duration::from_secs(10));
    g.throughput(Throughput::Elements(ENGINE_BATCH as u64));
    g.bench_function("push_every_metric", |b| {
        b.iter(|| {
            for _ in 0..ENGINE_BATCH {
                feed.push_next(&mut engine);
            }
        })
    });
    let mut health_feed = Feed::new();
    let mut health_engine = StreamEngine::new(&every_metric()).expect("stream options");
    health_engine.enable_tap();
    let mut health = HealthMonitor::new(&HealthConfig::default(), every_metric().robustness.kappa);
    for _ in 0..ENGINE_WARM_UP_PERIODS * health_feed.period.len() {
        health_feed.push_next_health(&mut health_engine, &mut health);
    }
    g.bench_function("push_every_metric_with_health", |b| {
        b.iter(|| {
            for _ in 0..ENGINE_BATCH {
                health_feed.push_next_health(&mut health_engine, &mut health);
            }
        })
    });
    g.finish();
    let (section, _) = health.finish();
    println!(
        "engine with health: {} samples pushed, {} health changes, worst drift {:?} m/s",
        health_feed.pushed,
        section.summary.changes,
        section.summary.rules.iter().find(|r| r.rule == "drift_translation").and_then(|r| r.worst_value)
    );
    // The measured stream was the intended one: every sample taken, nothing lost to a full buffer,
    // every metric running.
    let live = engine.snapshot();
    assert_eq!(live.lost, LostCounts::default(), "losses to bounded buffers");
    assert_eq!(live.reference_received + live.estimate_received, feed.pushed);
    assert_eq!(live.unmatched, 0, "unmatched estimate samples");
    assert_eq!(live.matched + live.pending_estimates, live.estimate_received);
    let report = engine.finish();
    assert!(report.ape.rotation_deg.is_some_and(|s| s.count > 1000), "APE must have run");
    assert!(report.rpe.rotation_deg.is_some_and(|s| s.count > 1000), "RPE must have run");
    assert!(
        report.robustness.as_ref().and_then(|r| r.section()).is_some_and(|r| r.matched_samples > 1000),
        "robustness must have run"
    );
    println!(
        "engine: {} samples pushed ({} s of stream), {} matched, {} knots, R_p {:.4}, R_r {:.4}",
        feed.pushed,
        feed.pushed / ENGINE_BATCH as u64,
        live.matched,
        live.reference_knots,
        live.r_p.unwrap_or(f64::NAN),
        live.r_r.unwrap_or(f64::NAN)
    );
}

// ---------------------------------------------------------------------------------------------
// One Umeyama update and solve.

fn umeyama(c: &mut Criterion) {
    let pairs: Vec<_> = (0..UMEYAMA_PAIRS)
        .map(|k| {
            let t = 0.05 * k as f64;
            (path_pose(t, 0.01, k as u64).translation, path_pose(t, 0.0, 0).translation)
        })
        .collect();
    let mut sums = UmeyamaSums::default();
    for (x, y) in &pairs {
        sums.push(x, y);
    }
    let mut g = c.benchmark_group("umeyama");
    g.warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    for (name, method) in [("se3", AlignMethod::Se3), ("sim3", AlignMethod::Sim3)] {
        sums.solve(method).expect("a non-degenerate loop");
        g.bench_function(format!("solve/{name}"), |b| b.iter(|| black_box(&sums).solve(black_box(method))));
    }
    let mut growing = UmeyamaSums::default();
    g.throughput(Throughput::Elements(UMEYAMA_PAIRS as u64));
    g.bench_function("push", |b| {
        b.iter(|| {
            for (x, y) in &pairs {
                growing.push(black_box(x), black_box(y));
            }
            black_box(&growing);
        })
    });
    g.finish();
}

// ---------------------------------------------------------------------------------------------
// File parsing.

/// Appends `x` as C's `%.18e` (`1.403636580005000114e+09`).
fn push_c_exp(out: &mut String, x: f64) {
    let rust = format!("{x:.18e}");
    let (mantissa, exponent) = rust.split_once('e').expect("an exponent");
    let exponent: i32 = exponent.parse().expect("an integer exponent");
    let sign = if exponent < 0 { '-' } else { '+' };
    write!(out, "{mantissa}e{sign}{:02}", exponent.unsigned_abs()).expect("writing to a String");
}

/// Stamp (ns), translation and quaternion `(x, y, z, w)` of the `k`-th generated line (200 Hz).
fn parse_row(k: usize) -> (i64, [f64; 3], [f64; 4]) {
    let offset = k as i64 * REFERENCE_PERIOD_NS;
    let pose = path_pose(secs(offset), 0.0, 0);
    let q = pose.unit_quaternion();
    let p = pose.translation;
    (PARSE_FIRST_NS + offset, [p.x, p.y, p.z], [q.i, q.j, q.k, q.w])
}

fn tum_plain() -> Vec<u8> {
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for k in 0..PARSE_LINES {
        let (ns, p, q) = parse_row(k);
        let (sec, micros) = (ns / 1_000_000_000, ns % 1_000_000_000 / 1000);
        writeln!(
            s,
            "{sec}.{micros:06} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
            p[0], p[1], p[2], q[0], q[1], q[2], q[3]
        )
        .expect("writing to a String");
    }
    s.into_bytes()
}

fn tum_18e() -> Vec<u8> {
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for k in 0..PARSE_LINES {
        let (ns, p, q) = parse_row(k);
        push_c_exp(&mut s, secs(ns));
        for v in p.into_iter().chain(q) {
            s.push(' ');
            push_c_exp(&mut s, v);
        }
        s.push('\n');
    }
    s.into_bytes()
}

fn euroc() -> Vec<u8> {
    let mut s = String::from(
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], \
         v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], \
         b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n",
    );
    let mut previous = parse_row(0).1;
    for k in 0..PARSE_LINES {
        let (ns, p, q) = parse_row(k);
        let v = [0, 1, 2].map(|i| (p[i] - previous[i]) / secs(REFERENCE_PERIOD_NS));
        previous = p;
        write!(s, "{ns},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}", p[0], p[1], p[2], q[3], q[0], q[1], q[2])
            .expect("writing to a String");
        write!(s, ",{:.6},{:.6},{:.6}", v[0], v[1], v[2]).expect("writing to a String");
        // Gyroscope and accelerometer biases, as the ground truth carries them.
        writeln!(s, ",-0.002229,0.020700,0.076350,-0.012492,0.547666,0.069073").expect("writing to a String");
    }
    s.into_bytes()
}

/// Parses every record of `buf`; returns the count and the sum of the x translations.
fn parse_all(buf: &[u8], format: Format) -> (usize, f64) {
    let mut count = 0;
    let mut sum = 0.0;
    for r in RecordReader::new(buf, format, "in-memory").flatten() {
        count += 1;
        sum += r.pose.translation.x;
    }
    (count, sum)
}

fn parse(c: &mut Criterion) {
    let buffers = [
        ("tum_plain", Format::Tum, tum_plain()),
        ("tum_18e", Format::Tum, tum_18e()),
        ("euroc", Format::Euroc, euroc()),
    ];
    let mut g = c.benchmark_group("parse");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    for (name, format, buf) in &buffers {
        for record in RecordReader::new(&buf[..], *format, *name) {
            record.unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        assert_eq!(parse_all(buf, *format).0, PARSE_LINES, "{name}: every line a record");
        println!("parse/{name}: {PARSE_LINES} lines, {} bytes", buf.len());
        g.throughput(Throughput::BytesDecimal(buf.len() as u64));
        g.bench_function(*name, |b| b.iter(|| parse_all(black_box(buf), *format)));
    }
    g.finish();
}

// ---------------------------------------------------------------------------------------------
// Batch association.

/// A trajectory of `n` identity poses at 100 Hz from [`PARSE_FIRST_NS`], each stamp moved by
/// `shift(k)` ns.
fn stamped(n: usize, shift: impl Fn(usize) -> i64) -> Trajectory {
    let stamps: Vec<i64> = (0..n).map(|k| PARSE_FIRST_NS + k as i64 * 10_000_000 + shift(k)).collect();
    Trajectory {
        stamps_ns: Some(stamps),
        poses: vec![Pose::IDENTITY; n],
        lines: (1..=n as u32).collect(),
        input: Default::default(),
    }
}

fn association(c: &mut Criterion) {
    let reference = stamped(ASSOCIATE_POSES, |_| 0);
    // 0.5 to 4.5 ms after its reference pose: every estimate pose matches at max-dt 10 ms.
    let est = stamped(ASSOCIATE_POSES, |k| 500_000 + (k as i64 * 7919 % 9) * 500_000);
    let opts = AssociationOptions::default();
    let a = associate(&reference, &est, &opts).expect("stamped");
    assert_eq!(a.pairs.len(), ASSOCIATE_POSES, "every estimate pose matched");
    let mut g = c.benchmark_group("associate");
    g.sampling_mode(SamplingMode::Flat).sample_size(20).warm_up_time(Duration::from_secs(1));
    g.throughput(Throughput::Elements(ASSOCIATE_POSES as u64));
    g.bench_function("nearest_300k", |b| {
        b.iter(|| associate(black_box(&reference), black_box(&est), &opts).map(|a| a.pairs.len()))
    });
    g.finish();
}

// ---------------------------------------------------------------------------------------------
// Clock-offset estimation.

/// `n` poses of [`path_pose`] at 100 Hz from [`PARSE_FIRST_NS`] on the trajectory's own clock,
/// which runs `late_ns` behind the loop's.
fn on_loop(n: usize, late_ns: i64, noise: f64, seed: u64) -> Trajectory {
    let stamps: Vec<i64> = (0..n).map(|k| PARSE_FIRST_NS + k as i64 * 10_000_000).collect();
    let poses = stamps.iter().map(|&t| path_pose(secs(t - PARSE_FIRST_NS + late_ns), noise, seed)).collect();
    Trajectory { stamps_ns: Some(stamps), poses, lines: (1..=n as u32).collect(), input: Default::default() }
}

fn offset(c: &mut Criterion) {
    // What every batch run pays for its clock-offset check: two minutes of the estimate (the
    // check's span) against the reference around them, searched ±1 s on the 5 ms grid.
    let reference = on_loop(OFFSET_POSES + 400, 0, 0.0, 0);
    let est = on_loop(OFFSET_POSES, OFFSET_LATE_NS, 0.002, 3);
    let opts = OffsetOptions::default();
    let found = estimate_offset(&est, &reference, &opts).expect("a clear offset");
    assert!((found.offset_ns - OFFSET_LATE_NS).abs() < 1_000_000, "offset found: {found:?}");
    let mut g = c.benchmark_group("offset");
    g.sampling_mode(SamplingMode::Flat).sample_size(20).warm_up_time(Duration::from_secs(1));
    g.bench_function("estimate_120s", |b| {
        b.iter(|| estimate_offset(black_box(&est), black_box(&reference), &opts).map(|e| e.offset_ns))
    });
    g.finish();
}

criterion_group!(benches, spline, engine, umeyama, parse, association, offset);
criterion_main!(benches);
