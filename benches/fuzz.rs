//! Random-input hardening (issue 5, "Bad input, hardened"), outside CI: millions of generated
//! inputs, each under `std::panic::catch_unwind`, against
//!
//! * `lines`: [`RecordReader`] and [`detect_format_from`] over small "files" of random and mutated
//!   TUM / KITTI / EuRoC lines (random bytes, invalid UTF-8, interesting numbers, separators,
//!   truncation, comments, byte-order marks, `\r\n`);
//! * `files`: [`read_trajectory`] on such files written to a temporary folder, with random
//!   [`ReadOptions`] (format forced or detected, `--sort`, a random KITTI times file);
//! * `bags`: [`read_trajectory`] on ROS 2 MCAP bags written by the `mcap` crate (random chunk
//!   compression and size, the five pose types and odd ones, valid CDR of either byte order with
//!   interesting numbers and stamps, or random bytes), then mutated (bytes flipped, cut, inserted,
//!   a region repeated), read with a random topic (present, missing, `/tf:PARENT.CHILD`) and stamp
//!   source;
//! * `validator`: [`StreamValidator::check`] on [`PoseSample`]s built from random `u64`/`f64` bit
//!   patterns for every field, mixed with mutated valid samples (sessions of 1000 checks sharing
//!   one validator, so that sequence and stamp state are exercised);
//! * `engine`: [`StreamEngine`] under random options, fed with the samples two validators let
//!   through (random trajectories with gaps, duplicate stamps, jumps, resets, ends and snapshots
//!   in random order), ended with `finish` and the report serialized;
//! * `batch`: the whole batch [`evaluate`] (and, for some cases, [`evaluate_with_series`]) on random
//!   trajectories as the readers return them (lengths 0, 1, 2 and up to 2400, duplicate stamps,
//!   gaps, jumps, stamps at the ends of `MAX_STAMP_NS`, no stamps, coordinates from 1e-9 m to
//!   1e300 m) under random options (every alignment, association and delta unit, all pairs, KITTI
//!   and rpg drift, thresholds, knots, robustness alignment, `n_to_align`, `t_offset`); options
//!   that `EvalOptions::validate` refuses are counted and skipped. That wild generator makes a
//!   fixed share of the cases ([`BATCH_WILD_PERCENT`]); the rest are plausible runs
//!   ([`batch_plausible`]: an overlapping estimate with enough matched poses, options in their
//!   valid ranges fitted to the trajectories), so that most cases reach a full report. The
//!   summary counts the outcomes (full report, options refused, evaluation error) per share.
//!
//! Besides panics it counts *findings*: outputs that break a documented invariant (a pose that is
//! not finite or not a rotation, stamps out of order after a successful read, validator counts that
//! do not add up or go backwards, `R_p` outside [0, 1], a report that does not serialize, a
//! non-finite number in a batch report, `evaluate_with_series` disagreeing with `evaluate`).
//!
//! Every case or session has its own seed from a SplitMix64 generator (Steele, Lea, Flood,
//! OOPSLA 2014) seeded from `POSEGAUGE_FUZZ_SEED`, so a run is reproducible and each failure
//! prints the command that replays just that case:
//! `POSEGAUGE_FUZZ_REPRO=<target>:<seed> cargo bench --bench fuzz` (the input is printed and the
//! panic is not caught).
//!
//! * `POSEGAUGE_FUZZ_CASES`: cases per target (default 1 000 000; `files` and `bags` run a
//!   fiftieth of it);
//! * `POSEGAUGE_FUZZ_SEED`: master seed (default `0x9E3779B97F4A7C15`);
//! * `POSEGAUGE_FUZZ_GIANT_SPANS=1`: `batch` trajectories may span the whole stamp range
//!   (−2^62 to 2^62 ns; off by default, see [`BATCH_GIANT`]);
//! * `POSEGAUGE_FUZZ_TARGETS`: comma-separated subset of `lines,files,bags,validator,engine,batch`.
//!
//! `cargo bench --bench fuzz` runs it optimized; `cargo test --bench fuzz` runs the same cases
//! with debug assertions and overflow checks on (slower; integer overflow then panics instead of
//! wrapping).

use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::associate::{AssociationMethod, AssociationOptions};
use posegauge_evaluator::eval::{EvalOptions, RobustnessAlign};
use posegauge_evaluator::eval::{evaluate, evaluate_with_series};
use posegauge_evaluator::relative::{Delta, DeltaUnit, PairOptions};
use posegauge_evaluator::robustness::{AngularFrame, RobustnessOptions, Thresholds};
use posegauge_evaluator::stream::{StreamEngine, StreamKind};
use posegauge_evaluator::validate::{MAX_POSITION_M, MAX_STAMP_NS, StreamValidator, Verdict};
use posegauge_shared::bag::BagStamps;
use posegauge_shared::formats::{
    Format, ROTATION_TOLERANCE, ReadOptions, RecordReader, detect_format_from, read_trajectory,
};
use posegauge_shared::rng::SplitMix64;
use posegauge_shared::spline::SplineKind;
use posegauge_shared::wire::{POSE_MAGIC, PoseSample, WIRE_VERSION, flags};
use posegauge_shared::{Pose, Trajectory};
use std::cell::RefCell;
use std::io::Cursor;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

// ---------------------------------------------------------------------------------------------
// Randomness.

/// Draws on posegauge's SplitMix64.
#[derive(Clone)]
struct Rng(SplitMix64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(SplitMix64::new(seed))
    }

    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `0..n` (`n > 0`).
    fn below(&mut self, n: u64) -> u64 {
        ((u128::from(self.next()) * u128::from(n)) >> 64) as u64
    }

    fn index(&mut self, n: usize) -> usize {
        self.below(n as u64) as usize
    }

    /// True with probability `p`.
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.index(items.len())]
    }

    /// A seed for case `i` of a target, independent of every other case.
    fn seed_for(master: u64, target: &str, i: u64) -> u64 {
        let mut h = SplitMix64::new(master);
        for b in target.bytes() {
            h = SplitMix64::new(h.state() ^ u64::from(b));
            h.next_u64();
        }
        SplitMix64::new(h.state() ^ i.wrapping_mul(0xD1B5_4A32_D192_ED03)).next_u64()
    }
}

/// An `f64` worth trying: specials, boundaries, subnormals, huge and tiny values, random bits.
fn interesting_f64(r: &mut Rng) -> f64 {
    match r.below(12) {
        0 => *r.pick(&[f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0, 0.0, f64::MIN_POSITIVE / 4.0]),
        1 => *r.pick(&[f64::MAX, f64::MIN, 1e300, -1e300, 1e-300, 5e-324]),
        2 => *r.pick(&[MAX_POSITION_M, -MAX_POSITION_M, MAX_POSITION_M * (1.0 + f64::EPSILON), 1e8 - 1.0]),
        3 | 4 => f64::from_bits(r.next()),
        _ => (r.unit() - 0.5) * 10f64.powi(r.below(12) as i32 - 3),
    }
}

// ---------------------------------------------------------------------------------------------
// Text inputs.

/// A number as some file might hold it, valid or not.
fn number_text(r: &mut Rng) -> String {
    match r.below(20) {
        0 => r.pick(&["nan", "NaN", "inf", "-inf", "Infinity", "-0", "+0", ".5", "5.", "-.5e-3"]).to_string(),
        1 => r.pick(&["", "-", ".", "e5", "1e", "1e+", "--1", "1..2", "0x10", "1_000", "1,5", "١٢", "+-1"]).to_string(),
        2 => r.pick(&["1e308", "1e309", "-1e400", "1e-400", "4.9e-324", "2.2250738585072014e-308"]).to_string(),
        3 => "9".repeat(1 + r.index(400)),
        4 => format!("0.{}", "0".repeat(r.index(400))) + "1",
        5 => format!("{:.18e}", interesting_f64(r)),
        6 => format!("{}", interesting_f64(r)),
        7 => format!("{}", r.next() as i64),
        _ => format!("{:.*}", r.index(10), (r.unit() - 0.5) * 10f64.powi(r.below(6) as i32)),
    }
}

/// A stamp as TUM (decimal seconds) or EuRoC (integer nanoseconds) would hold it.
fn stamp_text(r: &mut Rng, nanoseconds: bool, last: &mut i64) -> String {
    if r.chance(0.2) {
        return match r.below(4) {
            0 => r
                .pick(&[
                    "9223372036.854775807",
                    "9223372036.854775808",
                    "-9223372036.854775808",
                    "-9223372036.854775809",
                    "9223372036854775807",
                    "9223372036854775808",
                    "-9223372036854775809",
                    "1.0000000005",
                    "0.0000000001",
                    "1e9",
                    "1.5",
                    "-0.000000001",
                ])
                .to_string(),
            _ => number_text(r),
        };
    }
    // Mostly increasing stamps (sometimes equal or decreasing), as a real file.
    let step = match r.below(10) {
        0 => 0,
        1 => -(r.below(1_000_000_000) as i64),
        _ => r.below(100_000_000) as i64,
    };
    *last = last.saturating_add(step);
    if nanoseconds {
        format!("{}", *last)
    } else {
        let (s, ns) = (last.div_euclid(1_000_000_000), last.rem_euclid(1_000_000_000));
        let digits = r.index(10);
        let frac = format!("{ns:09}");
        if digits == 0 { format!("{s}") } else { format!("{s}.{}", &frac[..digits.min(9)]) }
    }
}

/// A unit quaternion `x y z w` (sometimes scaled or degenerate).
fn quaternion(r: &mut Rng) -> [f64; 4] {
    let mut q = [0.0; 4];
    for c in &mut q {
        *c = r.unit() * 2.0 - 1.0;
    }
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt().max(1e-300);
    let scale = match r.below(8) {
        0 => *r.pick(&[0.0, 1e-9, 1e-3, 2.0, 1e300]),
        _ => 1.0,
    };
    q.map(|c| c / n * scale)
}

/// Row-major rotation matrix of a unit quaternion `x y z w`.
fn rotation_of(q: [f64; 4]) -> [f64; 9] {
    let [x, y, z, w] = q;
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - z * w),
        2.0 * (x * z + y * w),
        2.0 * (x * y + z * w),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - x * w),
        2.0 * (x * z - y * w),
        2.0 * (y * z + x * w),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// One well-formed data line of `format` (numbers in varied notations).
fn valid_line(r: &mut Rng, format: Format, last: &mut i64) -> Vec<String> {
    let num = |r: &mut Rng, v: f64| match r.below(4) {
        0 => format!("{v:.18e}"),
        1 => format!("{v}"),
        _ => format!("{v:.6}"),
    };
    let p: Vec<f64> = (0..3).map(|_| (r.unit() - 0.5) * 10f64.powi(r.below(5) as i32)).collect();
    let q = quaternion(r);
    match format {
        Format::Tum => {
            let mut t = vec![stamp_text(r, false, last)];
            t.extend(p.iter().map(|&v| num(r, v)));
            t.extend(q.iter().map(|&v| num(r, v)));
            t
        }
        Format::Euroc => {
            let mut t = vec![stamp_text(r, true, last)];
            t.extend(p.iter().map(|&v| num(r, v)));
            t.push(num(r, q[3]));
            t.extend(q[..3].iter().map(|&v| num(r, v)));
            for _ in 0..r.below(9) {
                t.push(number_text(r));
            }
            t
        }
        Format::Kitti => {
            let m = rotation_of(q);
            let mut t = Vec::new();
            for row in 0..3 {
                for col in 0..3 {
                    let noise = if r.chance(0.1) { (r.unit() - 0.5) * 0.05 } else { 0.0 };
                    t.push(num(r, m[3 * row + col] + noise));
                }
                t.push(num(r, p[row]));
            }
            t
        }
    }
}

/// A line of `format`, mutated 0 to 3 times, as bytes.
fn line(r: &mut Rng, format: Format, last: &mut i64) -> Vec<u8> {
    let mut tokens = valid_line(r, format, last);
    for _ in 0..r.below(4) {
        if tokens.is_empty() {
            break;
        }
        let k = r.index(tokens.len());
        match r.below(6) {
            0 => tokens[k] = number_text(r),
            1 => {
                tokens.remove(k);
            }
            2 => {
                let t = tokens[k].clone();
                tokens.insert(k, t);
            }
            3 => tokens.insert(k, number_text(r)),
            _ => {
                let t = number_text(r);
                tokens[k].push_str(&t);
            }
        }
    }
    let separator = match (format, r.below(8)) {
        (_, 0) => "\t",
        (_, 1) => "  ",
        (_, 2) => ",",
        (_, 3) => " , ",
        (Format::Euroc, _) => ",",
        (_, _) => " ",
    };
    let mut bytes = tokens.join(separator).into_bytes();
    for _ in 0..r.below(3) {
        if r.chance(0.3) {
            let at = r.index(bytes.len() + 1);
            let b = match r.below(4) {
                0 => 0xFF,
                1 => 0xC3,
                2 => 0,
                _ => r.next() as u8,
            };
            bytes.insert(at, b);
        }
    }
    if r.chance(0.05) {
        bytes.truncate(r.index(bytes.len() + 1));
    }
    if r.chance(0.02) {
        bytes = (0..r.index(200)).map(|_| r.next() as u8).filter(|&b| b != b'\n').collect();
    }
    bytes
}

/// A small file: data lines of one format (sometimes mixed), comments, blank lines, a BOM, CRLF.
fn file_text(r: &mut Rng, format: Format, lines: usize) -> Vec<u8> {
    let mut out = Vec::new();
    if r.chance(0.1) {
        out.extend_from_slice("\u{feff}".as_bytes());
    }
    let crlf = r.chance(0.2);
    let mut last = r.next() as i64 >> r.below(64);
    for _ in 0..lines {
        match r.below(20) {
            0 => out.extend_from_slice(b"# comment \xff\xfe not utf-8"),
            1 => {}
            2 => {
                let other = *r.pick(&Format::ALL);
                out.extend(line(r, other, &mut last))
            }
            _ => out.extend(line(r, format, &mut last)),
        }
        out.extend_from_slice(if crlf { b"\r\n" } else { b"\n" });
    }
    if r.chance(0.3) {
        out.pop();
    }
    out
}

fn rotation_error(pose: &Pose) -> f64 {
    let m = &pose.rotation;
    let mut e = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| m[(k, i)] * m[(k, j)]).sum();
            let d = dot - if i == j { 1.0 } else { 0.0 };
            e += d * d;
        }
    }
    e.sqrt()
}

fn pose_is_finite(pose: &Pose) -> bool {
    pose.rotation.iter().chain(pose.translation.iter()).all(|v| v.is_finite())
}

/// What a case found besides panicking.
type Finding = String;

// ---------------------------------------------------------------------------------------------
// Targets. Each returns the executions it made and its findings; a panic escapes to the driver.

fn target_lines(seed: u64, log: bool) -> (u64, Vec<Finding>) {
    let mut r = Rng::new(seed);
    let format = *r.pick(&Format::ALL);
    let lines = 1 + r.index(4);
    let text = file_text(&mut r, format, lines);
    if log {
        eprintln!("format {format:?}, input {:?}", String::from_utf8_lossy(&text));
    }
    let mut findings = Vec::new();
    let _ = detect_format_from(Cursor::new(&text), Path::new("fuzz"));
    for record in RecordReader::new(Cursor::new(&text), format, "fuzz").flatten() {
        if !pose_is_finite(&record.pose) {
            findings.push(format!("{format:?} record with a non-finite pose: {:?}", record.pose));
        }
        let tolerance = if format == Format::Kitti { ROTATION_TOLERANCE * 1.01 } else { 1e-9 };
        if rotation_error(&record.pose) > tolerance {
            findings.push(format!("{format:?} record whose rotation is off by {:e}", rotation_error(&record.pose)));
        }
        if record.stamp_ns.is_some() != format.has_stamps() {
            findings.push(format!("{format:?} record with stamp {:?}", record.stamp_ns));
        }
    }
    (1, findings)
}

fn target_files(seed: u64, log: bool, dir: &Path) -> (u64, Vec<Finding>) {
    let mut r = Rng::new(seed);
    let format = *r.pick(&Format::ALL);
    let lines = r.index(40);
    let text = file_text(&mut r, format, lines);
    let path = dir.join(format!("case-{seed:016x}.txt"));
    std::fs::write(&path, &text).expect("write a fuzz file");
    let mut opts = ReadOptions {
        format: if r.chance(0.5) { Some(*r.pick(&Format::ALL)) } else { None },
        kitti_times: None,
        sort: r.chance(0.3),
        ..ReadOptions::default()
    };
    let times = dir.join(format!("times-{seed:016x}.txt"));
    if r.chance(0.3) {
        let mut t = String::new();
        let mut last = 0;
        let n = if r.chance(0.7) { lines } else { r.index(40) };
        for _ in 0..n {
            t.push_str(&stamp_text(&mut r, false, &mut last));
            t.push('\n');
        }
        std::fs::write(&times, t).expect("write a times file");
        opts.kitti_times = Some(times.clone());
    }
    if log {
        eprintln!("options {opts:?}, file {:?}", String::from_utf8_lossy(&text));
    }
    let result = read_trajectory(&path, &opts);
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&times);
    (1, trajectory_findings(result.ok().as_ref(), opts.sort))
}

/// What a successful read must never return: no pose, a non-finite one, stamps out of order or
/// counts that do not match.
fn trajectory_findings(t: Option<&Trajectory>, sort: bool) -> Vec<Finding> {
    let mut findings = Vec::new();
    let Some(t) = t else { return findings };
    if t.is_empty() {
        findings.push("read_trajectory returned an empty trajectory".into());
    }
    if t.poses.iter().any(|p| !pose_is_finite(p)) {
        findings.push("read_trajectory returned a non-finite pose".into());
    }
    if let Some(stamps) = &t.stamps_ns {
        if stamps.len() != t.poses.len() {
            findings.push(format!("{} stamps for {} poses", stamps.len(), t.poses.len()));
        }
        if stamps.windows(2).any(|w| w[1] < w[0]) {
            findings.push(format!("stamps out of order after a successful read (sort {sort})"));
        }
    }
    if t.lines.len() != t.poses.len() {
        findings.push(format!("{} line numbers for {} poses", t.lines.len(), t.poses.len()));
    }
    findings
}

/// CDR (ROS 2's encoding) of one message, aligned from the end of the 4-byte header.
struct Cdr {
    out: Vec<u8>,
    little: bool,
}

impl Cdr {
    fn new(little: bool) -> Self {
        Self { out: vec![0, u8::from(little), 0, 0], little }
    }
    fn align(&mut self, n: usize) {
        while (self.out.len() - 4) % n != 0 {
            self.out.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&if self.little { v.to_le_bytes() } else { v.to_be_bytes() });
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.out.extend_from_slice(&if self.little { v.to_le_bytes() } else { v.to_be_bytes() });
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }
    fn header(&mut self, r: &mut Rng, stamp_ns: i64, odd: f64) {
        let (sec, nanosec) = if r.chance(odd) {
            (r.next() as u32, r.next() as u32)
        } else {
            (stamp_ns.div_euclid(1_000_000_000) as u32, stamp_ns.rem_euclid(1_000_000_000) as u32)
        };
        self.u32(sec);
        self.u32(nanosec);
        let frame = FRAMES[r.index(FRAMES.len())];
        self.string(frame);
    }
    fn pose(&mut self, r: &mut Rng, odd: f64) {
        for _ in 0..3 {
            self.f64(if r.chance(odd) { interesting_f64(r) } else { r.unit() * 100.0 });
        }
        // Undamaged messages get a unit quaternion; the others any of `quaternion`'s norms.
        let q = quaternion(r);
        let n = if odd > 0.0 { 1.0 } else { q.iter().map(|c| c * c).sum::<f64>().sqrt().max(1e-300) };
        for v in q.map(|c| c / n) {
            self.f64(v);
        }
    }
}

/// Frame names of the bags (with a `.` and a `/`, which `/tf:PARENT.CHILD` must cope with).
const FRAMES: [&str; 5] = ["map", "odom", "base_link", "a.b", "cam/optical"];

/// Message types of the bags: the five posegauge reads and one it refuses.
const BAG_TYPES: [&str; 6] = [
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/TransformStamped",
    "tf2_msgs/msg/TFMessage",
    "std_msgs/msg/String",
];

/// One message of type `BAG_TYPES[type_index]`; `odd` is the chance of each kind of damage.
fn bag_message(r: &mut Rng, type_index: usize, stamp_ns: i64, odd: f64) -> Vec<u8> {
    if r.chance(odd / 2.0) {
        let n = r.index(200);
        return (0..n).map(|_| r.next() as u8).collect();
    }
    let mut c = Cdr::new(r.chance(0.8));
    match type_index {
        0 => {
            c.header(r, stamp_ns, odd);
            c.pose(r, odd);
        }
        1 | 2 => {
            c.header(r, stamp_ns, odd);
            if type_index == 2 {
                c.string(FRAMES[r.index(FRAMES.len())]);
            }
            c.pose(r, odd);
            for _ in 0..36 {
                c.f64(0.0);
            }
            if type_index == 2 {
                for _ in 0..42 {
                    c.f64(r.unit());
                }
            }
        }
        3 | 4 => {
            let n = if type_index == 3 { 1 } else { r.index(4) };
            if type_index == 4 {
                c.u32(n as u32);
            }
            for _ in 0..n {
                c.header(r, stamp_ns, odd);
                c.string(FRAMES[r.index(FRAMES.len())]);
                c.pose(r, odd);
            }
        }
        _ => c.string("hello"),
    }
    if r.chance(odd) {
        let cut = r.index(c.out.len() + 1);
        c.out.truncate(cut);
    }
    c.out
}

/// A bag; half of them have no damaged message (`odd` = 0), so that reads also succeed.
fn bag_bytes(r: &mut Rng) -> Result<(Vec<u8>, Vec<String>), mcap::McapError> {
    let odd = if r.chance(0.5) { 0.0 } else { 0.05 };
    let compression = *r.pick(&[None, Some(mcap::Compression::Zstd), Some(mcap::Compression::Lz4)]);
    let chunk = *r.pick(&[64u64, 1024, 1 << 20]);
    let options = mcap::WriteOptions::new().compression(compression).chunk_size(Some(chunk)).profile("ros2");
    let mut writer = options.create(Cursor::new(Vec::new()))?;
    let mut channels = Vec::new();
    let mut topics = Vec::new();
    for (k, ty) in BAG_TYPES.iter().enumerate() {
        if r.chance(0.6) {
            let schema = writer.add_schema(ty, "ros2msg", b"")?;
            let encoding = if r.chance(1.0 - odd) { "cdr" } else { "json" };
            let topic = if k == 4 { "/tf".to_string() } else { format!("/t{k}") };
            channels.push((k, writer.add_channel(schema, &topic, encoding, &std::collections::BTreeMap::new())?));
            topics.push(if k == 4 { format!("/tf:{}.{}", r.pick(&FRAMES), r.pick(&FRAMES)) } else { topic });
        }
    }
    let mut stamp_ns: i64 = r.index(2_000_000_000_000) as i64;
    for sequence in 0..r.index(60) as u32 {
        if channels.is_empty() {
            break;
        }
        let (k, channel_id) = channels[r.index(channels.len())];
        stamp_ns = if r.chance(odd) { stamp_ns - r.index(1_000_000_000) as i64 } else { stamp_ns + 10_000_000 };
        let log_time = if r.chance(odd) { r.next() } else { stamp_ns.max(0) as u64 };
        let header = mcap::records::MessageHeader { channel_id, sequence, log_time, publish_time: log_time };
        writer.write_to_known_channel(&header, &bag_message(r, k, stamp_ns, odd))?;
    }
    writer.finish()?;
    Ok((writer.into_inner().into_inner(), topics))
}

fn target_bags(seed: u64, log: bool, dir: &Path) -> (u64, Vec<Finding>) {
    let mut r = Rng::new(seed);
    let Ok((mut bytes, topics)) = bag_bytes(&mut r) else { return (0, vec!["the mcap writer failed".into()]) };
    match r.below(10) {
        0..=4 => {}
        5 | 6 => {
            for _ in 0..1 + r.index(8) {
                if !bytes.is_empty() {
                    let i = r.index(bytes.len());
                    bytes[i] ^= 1 << r.below(8);
                }
            }
        }
        7 => {
            let cut = r.index(bytes.len() + 1);
            bytes.truncate(cut);
        }
        8 => {
            let at = r.index(bytes.len() + 1);
            let insert: Vec<u8> = (0..1 + r.index(16)).map(|_| r.next() as u8).collect();
            bytes.splice(at..at, insert);
        }
        _ => {
            let a = r.index(bytes.len() + 1);
            let b = (a + r.index(64)).min(bytes.len());
            let region = bytes[a..b].to_vec();
            bytes.splice(b..b, region);
        }
    }
    let path = dir.join(format!("case-{seed:016x}.mcap"));
    std::fs::write(&path, &bytes).expect("write a fuzz bag");
    let topic = if !topics.is_empty() && r.chance(0.7) {
        r.pick(&topics).clone()
    } else {
        r.pick(&["/t0", "/t5", "/missing", "/tf:map.base_link", "/tf:odom.a.b", "/tf", "/tf:"]).to_string()
    };
    let opts = ReadOptions {
        topic: Some(topic),
        bag_stamps: if r.chance(0.5) { BagStamps::Header } else { BagStamps::Log },
        sort: r.chance(0.3),
        ..ReadOptions::default()
    };
    if log {
        eprintln!("options {opts:?}, {} bytes", bytes.len());
    }
    let result = read_trajectory(&path, &opts);
    let _ = std::fs::remove_file(&path);
    if result.is_ok() {
        BAGS_READ.fetch_add(1, Ordering::Relaxed);
    }
    (1, trajectory_findings(result.ok().as_ref(), opts.sort))
}

/// A sample for the validator: random bits, a valid header over random bits, or a mutated valid
/// sample near the validator's state.
fn random_sample(r: &mut Rng, next_sequence: u64, last_stamp: i64) -> PoseSample {
    let random = |r: &mut Rng| PoseSample {
        magic: r.next() as u32,
        version: r.next() as u32,
        flags: r.next() as u32,
        reserved: r.next() as u32,
        sequence: r.next(),
        stamp_ns: r.next() as i64,
        publish_ns: r.next() as i64,
        position: [f64::from_bits(r.next()), f64::from_bits(r.next()), f64::from_bits(r.next())],
        orientation_xyzw: [
            f64::from_bits(r.next()),
            f64::from_bits(r.next()),
            f64::from_bits(r.next()),
            f64::from_bits(r.next()),
        ],
        confidence: f64::from_bits(r.next()),
    };
    match r.below(8) {
        0 | 1 => random(r),
        2 => PoseSample { magic: POSE_MAGIC, version: WIRE_VERSION, ..random(r) },
        _ => {
            let sequence = match r.below(10) {
                0 => r.next(),
                1 => next_sequence.saturating_sub(r.below(4)),
                2 => next_sequence.saturating_add(r.below(1000)),
                3 => *r.pick(&[0, u64::MAX, u64::MAX - 1, 1 << 63]),
                _ => next_sequence,
            };
            let stamp_ns = match r.below(10) {
                0 => r.next() as i64,
                1 => *r.pick(&[i64::MIN, i64::MAX, MAX_STAMP_NS, -MAX_STAMP_NS, MAX_STAMP_NS + 1, 0]),
                2 => last_stamp.saturating_sub(r.below(1_000_000_000) as i64),
                _ => last_stamp.saturating_add(r.below(50_000_000) as i64),
            };
            let flag_bits = match r.below(12) {
                0 => r.next() as u32,
                1 => flags::END_OF_STREAM,
                2 => flags::RESET,
                3 => flags::RESET | flags::HAS_CONFIDENCE,
                4 => flags::MONOTONIC_STAMP,
                5 => 1 << r.below(32),
                _ => 0,
            };
            let mut position = [0.0; 3];
            for p in &mut position {
                *p = if r.chance(0.1) { interesting_f64(r) } else { (r.unit() - 0.5) * 100.0 };
            }
            let mut q = quaternion(r);
            if r.chance(0.1) {
                q[r.index(4)] = interesting_f64(r);
            }
            PoseSample {
                flags: flag_bits,
                confidence: interesting_f64(r),
                ..PoseSample::new(sequence, stamp_ns, position, q)
            }
        }
    }
}

fn check_verdict(v: &StreamValidator, before: &StreamValidator, verdict: &Verdict, findings: &mut Vec<Finding>) {
    if v.received != v.accepted + v.rejected.total() {
        findings.push(format!(
            "validator counts do not add up: received {} != accepted {} + rejected {}",
            v.received,
            v.accepted,
            v.rejected.total()
        ));
    }
    if v.lost < before.lost || v.received < before.received {
        findings.push(format!("validator counts went backwards: lost {} -> {}", before.lost, v.lost));
    }
    if let Verdict::Pose { stamp_ns, pose, .. } = verdict {
        if !pose_is_finite(pose) || rotation_error(pose) > 1e-9 {
            findings.push(format!("accepted pose is not a finite rotation: {pose:?}"));
        }
        if pose.translation.iter().any(|c| c.abs() > MAX_POSITION_M) || stamp_ns.unsigned_abs() > MAX_STAMP_NS as u64 {
            findings.push(format!("accepted an absurd sample: stamp {stamp_ns}, pose {pose:?}"));
        }
    }
}

/// A session of 1000 checks on one validator (a new one when a stream ends).
fn target_validator(seed: u64, log: bool) -> (u64, Vec<Finding>) {
    let mut r = Rng::new(seed);
    let mut v = StreamValidator::default();
    let mut findings = Vec::new();
    let (mut next_sequence, mut last_stamp) = (r.below(10), (r.next() >> 4) as i64);
    for _ in 0..1000 {
        if v.ended {
            v = StreamValidator::default();
        }
        let s = random_sample(&mut r, next_sequence, last_stamp);
        if log {
            eprintln!("{s:?}");
        }
        let before = v;
        let verdict = v.check(&s);
        if log {
            eprintln!("  -> {verdict:?}");
        }
        check_verdict(&v, &before, &verdict, &mut findings);
        if let Verdict::Pose { stamp_ns, .. } = verdict {
            last_stamp = stamp_ns;
        }
        next_sequence = s.sequence.wrapping_add(1);
    }
    (1000, findings)
}

/// Random options of `posegauge listen`: valid ones nine times in ten, otherwise values that
/// `StreamEngine::new` must refuse (or accept) without panicking.
fn random_options(r: &mut Rng) -> EvalOptions {
    if r.chance(0.9) {
        let unit =
            *r.pick(&[DeltaUnit::Frames, DeltaUnit::Frames, DeltaUnit::Meters, DeltaUnit::Seconds, DeltaUnit::Degrees]);
        let delta = match unit {
            DeltaUnit::Frames => (1 + r.below(6)) as f64,
            _ => *r.pick(&[0.01, 0.5, 1.0, 10.0]),
        };
        return EvalOptions {
            association: AssociationOptions {
                method: *r.pick(&[
                    AssociationMethod::Nearest,
                    AssociationMethod::Nearest,
                    AssociationMethod::Interpolate,
                ]),
                // Mostly tolerances the ±3 ms estimate jitter fits in, so that pairs match.
                max_dt_ns: *r.pick(&[10_000_000, 10_000_000, 10_000_000, 100_000_000, 1_000_000_000, 0]),
                max_gap_ns: *r.pick(&[100_000_000, 100_000_000, 1_000_000_000, 1]),
                t_offset_ns: *r.pick(&[0, 0, 5_000_000, -5_000_000]),
            },
            align: *r.pick(&[
                AlignMethod::None,
                AlignMethod::Origin,
                AlignMethod::Se3,
                AlignMethod::Se3,
                AlignMethod::Sim3,
                AlignMethod::Scale,
                AlignMethod::Posyaw,
            ]),
            n_to_align: if r.chance(0.1) { Some(1 + r.index(20)) } else { None },
            rpe: PairOptions {
                delta: Delta::requested(delta, unit),
                all_pairs: unit != DeltaUnit::Degrees && r.chance(0.1),
            },
            pairs_from_reference: r.chance(0.2),
            robustness: RobustnessOptions {
                knot_spacing_ns: *r.pick(&[100_000_000, 100_000_000, 10_000_000, 1_000_000_000]),
                knot_max_gap_ns: *r.pick(&[300_000_000, 300_000_000, 0, 1_000_000_000]),
                spline: *r.pick(&[SplineKind::Se3, SplineKind::Split]),
                angular_frame: *r.pick(&[AngularFrame::World, AngularFrame::Body]),
                kappa: 10.0,
            },
            robustness_align: *r.pick(&[RobustnessAlign::None, RobustnessAlign::Origin]),
            thresholds: if r.chance(0.1) { Some(Thresholds { start: 0.0, end: 1.0, step: 0.01 }) } else { None },
            kitti: false,
            rpg: false,
            require_pairs: false,
            t_offset_search_ns: None,
            subt_scorer: false,
        };
    }
    let unit =
        *r.pick(&[DeltaUnit::Frames, DeltaUnit::Meters, DeltaUnit::Degrees, DeltaUnit::Radians, DeltaUnit::Seconds]);
    let delta = match unit {
        DeltaUnit::Frames => (1 + r.below(6)) as f64,
        _ => *r.pick(&[0.0, -1.0, f64::NAN, 0.01, 0.5, 1.0, 10.0, 1e9]),
    };
    EvalOptions {
        association: AssociationOptions {
            method: *r.pick(&[AssociationMethod::Nearest, AssociationMethod::Interpolate, AssociationMethod::Nearest]),
            max_dt_ns: *r.pick(&[0, 1, 10_000_000, 100_000_000, 1_000_000_000, i64::MAX, -1]),
            max_gap_ns: *r.pick(&[1, 100_000_000, 1_000_000_000, i64::MAX, 0]),
            t_offset_ns: *r.pick(&[0, 0, 5_000_000, -5_000_000, i64::MAX / 2, i64::MIN / 2]),
        },
        align: *r.pick(&[
            AlignMethod::None,
            AlignMethod::Origin,
            AlignMethod::Se3,
            AlignMethod::Sim3,
            AlignMethod::Scale,
            AlignMethod::Posyaw,
        ]),
        n_to_align: if r.chance(0.2) { Some(r.index(20)) } else { None },
        rpe: PairOptions { delta: Delta::requested(delta, unit), all_pairs: r.chance(0.2) },
        pairs_from_reference: r.chance(0.3),
        robustness: RobustnessOptions {
            // Work per sample grows with gap / spacing (0.45 µs a knot): spacings below 1 ms
            // with multi-second bridged gaps are configurations that take hours, not inputs.
            knot_spacing_ns: *r.pick(&[100_000_000, 10_000_000, 1_000_000, 1_000_000_000, 0, -5]),
            knot_max_gap_ns: *r.pick(&[300_000_000, 0, 1, 1_000_000_000]),
            spline: *r.pick(&[SplineKind::Se3, SplineKind::Split]),
            angular_frame: *r.pick(&[AngularFrame::World, AngularFrame::Body]),
            kappa: *r.pick(&[10.0, 1.0, 0.0, 1e6]),
        },
        robustness_align: *r.pick(&[RobustnessAlign::None, RobustnessAlign::Origin]),
        thresholds: if r.chance(0.2) {
            Some(Thresholds { start: 0.0, end: *r.pick(&[0.0, 1.0, 10.0]), step: *r.pick(&[0.01, 0.1, 1.0]) })
        } else {
            None
        },
        kitti: false,
        rpg: false,
        require_pairs: false,
        // Batch only: the engine refuses them (tests/t_offset.rs).
        t_offset_search_ns: None,
        subt_scorer: false,
    }
}

/// One stream's producer for the engine target; both streams sample one trajectory on one
/// clock (the estimate with noise and stamp jitter), so that they overlap and pairs match.
struct Source {
    kind: StreamKind,
    validator: StreamValidator,
    sequence: u64,
    /// Send `RESET` with the next sample (the shared clock jumped).
    reset_pending: bool,
}

/// The trajectory both streams sample: a circle of 5 m at about 1 m/s, yawing with it.
fn trajectory(t_ns: i64) -> ([f64; 3], [f64; 4]) {
    let t = t_ns as f64 * 1e-9;
    let a = 0.2 * t;
    let half = 0.5 * (a + std::f64::consts::FRAC_PI_2);
    ([5.0 * a.cos(), 5.0 * a.sin(), 0.3 * (0.5 * t).sin()], [0.0, 0.0, half.sin(), half.cos()])
}

impl Source {
    fn new(kind: StreamKind) -> Self {
        Self { kind, validator: StreamValidator::default(), sequence: 0, reset_pending: false }
    }

    fn sample(&mut self, r: &mut Rng, clock_ns: i64) -> PoseSample {
        let (mut position, mut q) = trajectory(clock_ns);
        let mut stamp = clock_ns;
        if self.kind == StreamKind::Estimate {
            stamp += r.below(6_000_000) as i64 - 3_000_000;
            for p in &mut position {
                *p += (r.unit() - 0.5) * 0.05;
            }
            if r.chance(0.002) {
                position[0] += 1e3;
            }
            q[0] += (r.unit() - 0.5) * 0.01;
        }
        let mut s = PoseSample::new(self.sequence, stamp, position, q);
        self.sequence += if r.chance(0.02) { 1 + r.below(50) } else { 1 };
        if std::mem::take(&mut self.reset_pending) {
            s.flags |= flags::RESET;
        }
        if r.chance(0.001) {
            s = PoseSample { sequence: s.sequence, ..random_sample(r, s.sequence, s.stamp_ns) };
        }
        s
    }
}

/// A session: an engine under random options, up to 20 000 operations, then `finish`.
fn target_engine(seed: u64, log: bool) -> (u64, Vec<Finding>) {
    let mut r = Rng::new(seed);
    let opts = random_options(&mut r);
    if log {
        eprintln!("{opts:?}");
    }
    let Ok(mut engine) = StreamEngine::new(&opts) else {
        REFUSED.fetch_add(1, Ordering::Relaxed);
        return (1, Vec::new());
    };
    let mut sources = [Source::new(StreamKind::Reference), Source::new(StreamKind::Estimate)];
    let ops = 1 + r.index(20_000);
    let mut findings = Vec::new();
    // Samples per stream: mostly ten reference samples per estimate, sometimes other shares.
    let estimate_share = *r.pick(&[0.1, 0.1, 0.5, 0.9, 0.01]);
    let mut clock_ns = (r.next() >> 28) as i64;
    for _ in 0..ops {
        clock_ns = clock_ns.saturating_add(match r.below(2000) {
            0 => -(r.below(1 << 36) as i64),
            1 => r.below(1 << 36) as i64,
            2..=20 => 0,
            _ => 500_000 + r.below(10_000_000) as i64,
        });
        if r.chance(0.0005) {
            // The producer restarted or its clock jumped: both streams flag it.
            clock_ns = (r.next() >> 28) as i64;
            for s in &mut sources {
                s.reset_pending = true;
            }
        }
        match r.below(1000) {
            0 => {
                let _ = engine.snapshot();
            }
            1 => engine.end_reference(),
            2 => engine.end_estimate(),
            3 => engine.reset(*r.pick(&[StreamKind::Reference, StreamKind::Estimate])),
            _ => {
                let k = usize::from(r.chance(estimate_share));
                let s = sources[k].sample(&mut r, clock_ns);
                let source = &mut sources[k];
                let verdict = source.validator.check(&s);
                if log {
                    eprintln!("{:?} {s:?} -> {verdict:?}", source.kind);
                }
                match verdict {
                    Verdict::Pose { stamp_ns, pose, reset } => {
                        if reset {
                            engine.reset(source.kind);
                        }
                        match source.kind {
                            StreamKind::Reference => engine.push_reference(stamp_ns, &pose),
                            StreamKind::Estimate => engine.push_estimate(stamp_ns, &pose),
                        }
                    }
                    Verdict::EndOfStream => {
                        match source.kind {
                            StreamKind::Reference => engine.end_reference(),
                            StreamKind::Estimate => engine.end_estimate(),
                        }
                        source.validator = StreamValidator::default();
                    }
                    Verdict::Rejected => {}
                }
            }
        }
        let m = engine.snapshot();
        for (name, v) in [("r_p", m.r_p), ("r_r", m.r_r)] {
            if v.is_some_and(|v| !(0.0..=1.0 + 1e-12).contains(&v)) {
                findings.push(format!("snapshot {name} = {v:?}"));
            }
        }
    }
    engine.end_reference();
    engine.end_estimate();
    let report = engine.finish();
    if log {
        eprintln!(
            "finished: {} matched, APE {:?}, RPE {:?}, robustness {:?}",
            report.association.matched,
            report.ape.translation_m.map(|s| s.rmse),
            report.rpe.translation_m.map(|s| s.count),
            report.robustness.as_ref().and_then(|r| r.section()).map(|r| (
                r.reference_samples,
                r.matched_samples,
                r.r_p
            ))
        );
    }
    if let Some(rob) = report.robustness.as_ref().and_then(|r| r.section()) {
        for (name, v) in [("r_p", rob.r_p), ("r_r", rob.r_r)] {
            if !(0.0..=1.0 + 1e-12).contains(&v) {
                findings.push(format!("report robustness.{name} = {v}"));
            }
        }
    }
    if let Some(ape) = &report.ape.translation_m
        && !(ape.rmse.is_finite() && ape.rmse >= 0.0)
    {
        findings.push(format!("report ape.translation_m.rmse = {}", ape.rmse));
    }
    if let Err(e) = serde_json::to_string(&report) {
        findings.push(format!("the report does not serialize: {e}"));
    }
    (ops as u64 + 1, findings)
}

// ---------------------------------------------------------------------------------------------
// `batch`: the whole batch evaluation on random trajectories and options.

/// Stamps of `n` poses: a start (zero, epoch-like, negative, or at either end of the bound), then
/// steps that are regular, duplicated, tiny, gapped or jumping; non-decreasing and within
/// [`MAX_STAMP_NS`], as every reader returns them.
fn batch_stamps(r: &mut Rng, n: usize) -> Vec<i64> {
    let dt = *r.pick(&[10_000_000i64, 50_000_000, 100_000_000, 1, 1_000, 1_000_000_000]);
    let span = dt.saturating_mul(n as i64 + 1);
    let start = match r.below(8) {
        0 => 0,
        1 => -(r.below(1 << 40) as i64),
        2 => MAX_STAMP_NS - span.min(MAX_STAMP_NS) + r.below(2) as i64 * dt.min(span),
        3 => -MAX_STAMP_NS,
        4 => MAX_STAMP_NS,
        _ => 1_403_715_524_000_000_000 + r.below(1 << 30) as i64,
    };
    let mut stamps = Vec::with_capacity(n);
    let mut t = start.clamp(-MAX_STAMP_NS, MAX_STAMP_NS);
    for _ in 0..n {
        stamps.push(t);
        let step = match r.below(100) {
            0..=4 => 0,
            5 => dt.saturating_mul(1 + r.below(200) as i64),
            // A jump of up to 2^36 ns (69 s); with `POSEGAUGE_FUZZ_GIANT_SPANS=1`, up to 2^62 ns.
            6 if BATCH_GIANT.load(Ordering::Relaxed) => (r.next() >> (2 + r.below(60))) as i64,
            6 => (r.next() >> (28 + r.below(34))) as i64,
            7 => 1,
            _ => dt + (r.below(dt as u64 / 10 + 1) as i64),
        };
        t = t.saturating_add(step).min(MAX_STAMP_NS);
    }
    stamps
}

/// The pose at `translation` with the rotation of the unit quaternion `q_xyzw` (the root package
/// has no direct `nalgebra` dependency: the vector is the pose's own).
fn pose_at(translation: [f64; 3], q_xyzw: [f64; 4]) -> Pose {
    let mut pose = Pose::from_translation_quaternion(Default::default(), q_xyzw);
    for (k, v) in translation.into_iter().enumerate() {
        pose.translation[k] = v;
    }
    pose
}

/// A random unit quaternion `(x, y, z, w)`.
fn unit_quaternion(r: &mut Rng) -> [f64; 4] {
    loop {
        let q = [r.unit() * 2.0 - 1.0, r.unit() * 2.0 - 1.0, r.unit() * 2.0 - 1.0, r.unit() * 2.0 - 1.0];
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if n > 1e-3 && n <= 1.0 {
            return q.map(|c| c / n);
        }
    }
}

/// Poses of one trajectory: a circle, a line, a random walk or one point, at a scale from 1e-9 m
/// to 1e300 m, with occasional jumps and random rotations.
fn batch_poses(r: &mut Rng, n: usize) -> Vec<Pose> {
    let scale = *r.pick(&[1.0, 1.0, 1.0, 1e-9, 1e-3, 1e3, 1e6, MAX_POSITION_M, 1e150, 1e300]);
    let offset = *r.pick(&[0.0, 0.0, 1e7, -MAX_POSITION_M * 0.5, 1e200]);
    let shape = r.below(4);
    let rotation = r.below(3);
    let mut walk = [0.0f64; 3];
    let mut yaw = 0.0f64;
    (0..n)
        .map(|i| {
            let s = i as f64 * 0.05;
            let p = match shape {
                0 => [s.cos(), s.sin(), 0.1 * s],
                1 => [s, 0.0, 0.0],
                2 => {
                    for w in &mut walk {
                        *w += r.unit() - 0.5;
                    }
                    walk
                }
                _ => [0.0, 0.0, 0.0],
            };
            let mut t = p.map(|c| c * scale + offset);
            if r.chance(0.01) {
                t[r.index(3)] += *r.pick(&[1e3, -1e6, 1e100]);
            }
            let q = match rotation {
                0 => [0.0, 0.0, 0.0, 1.0],
                1 => {
                    yaw += 0.05 + if r.chance(0.02) { 3.0 } else { 0.0 };
                    [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()]
                }
                _ => unit_quaternion(r),
            };
            pose_at(t, q)
        })
        .collect()
}

/// A trajectory as a reader returns it: `n` poses, lines 1..=n, stamps or none.
fn batch_trajectory(stamps: Option<Vec<i64>>, poses: Vec<Pose>) -> Trajectory {
    let lines = (1..=poses.len() as u32).collect();
    Trajectory { stamps_ns: stamps, poses, lines, input: Default::default() }
}

/// The reference and the estimate: the estimate is the reference moved (a rigid or similarity
/// transform), noised and re-stamped with jitter, or an independent trajectory, or the reference
/// resampled; lengths include 0, 1 and 2.
fn batch_trajectories(r: &mut Rng) -> (Trajectory, Trajectory) {
    let length = |r: &mut Rng| match r.below(10) {
        0 => r.index(3),
        1..=5 => 3 + r.index(40),
        6..=8 => 40 + r.index(400),
        _ => 400 + r.index(2000),
    };
    let n = length(r);
    let stamps = batch_stamps(r, n);
    let poses = batch_poses(r, n);
    let (est_stamps, est_poses) = match r.below(4) {
        0 => {
            let m = length(r);
            (batch_stamps(r, m), batch_poses(r, m))
        }
        _ => {
            let scale = *r.pick(&[1.0, 1.0, 0.5, 2.0, 1e-6, 1e6]);
            let q = unit_quaternion(r);
            let g = pose_at([r.unit(), r.unit(), r.unit()], q);
            let noise = *r.pick(&[0.0, 0.01, 0.1, 1.0]);
            let jitter = *r.pick(&[0i64, 0, 1, 3_000_000, 50_000_000]);
            let keep = *r.pick(&[1.0, 1.0, 0.5, 0.1]);
            let mut s = Vec::new();
            let mut p = Vec::new();
            for (i, (&t, pose)) in stamps.iter().zip(&poses).enumerate() {
                if i > 0 && !r.chance(keep) {
                    continue;
                }
                let j = if jitter > 0 { r.below(jitter as u64) as i64 - jitter / 2 } else { 0 };
                s.push(t.saturating_add(j).clamp(-MAX_STAMP_NS, MAX_STAMP_NS));
                let mut translation = g.rotation * pose.translation * scale + g.translation;
                for c in translation.iter_mut() {
                    *c += (r.unit() - 0.5) * noise;
                }
                p.push(Pose::new(g.rotation * pose.rotation, translation));
            }
            // Jitter may have reordered neighbours: a reader would have sorted (`--sort`).
            let mut order: Vec<usize> = (0..s.len()).collect();
            order.sort_by_key(|&i| s[i]);
            (order.iter().map(|&i| s[i]).collect(), order.iter().map(|&i| p[i]).collect())
        }
    };
    let reference = batch_trajectory(r.chance(0.92).then_some(stamps), poses);
    let estimate = batch_trajectory(r.chance(0.92).then_some(est_stamps), est_poses);
    (reference, estimate)
}

/// Options of `posegauge eval`, drawn over every choice: align, association, every delta unit
/// (with all pairs), KITTI and rpg drift, thresholds, knots, robustness alignment, `n_to_align`
/// and `t_offset`, valid or not (invalid ones are counted and skipped after
/// [`EvalOptions::validate`]).
fn batch_options(r: &mut Rng) -> EvalOptions {
    // One case in five draws each option from values that include invalid ones; the rest from
    // valid values only, so that most cases are evaluated.
    let odd = r.chance(0.2);
    macro_rules! pick {
        ($valid:expr, $odd:expr) => {
            if odd && r.chance(0.3) { *r.pick(&$odd) } else { *r.pick(&$valid) }
        };
    }
    let unit = *r.pick(&[
        DeltaUnit::Frames,
        DeltaUnit::Frames,
        DeltaUnit::Meters,
        DeltaUnit::Seconds,
        DeltaUnit::Degrees,
        DeltaUnit::Radians,
    ]);
    let delta = match unit {
        DeltaUnit::Frames => pick!([1.0, 1.0, 2.0, 10.0, 100.0], [0.0, 1.5]),
        DeltaUnit::Degrees => pick!([1.0, 10.0, 90.0, 180.0, 0.001], [200.0, -1.0]),
        DeltaUnit::Radians => pick!([0.1, 1.0, std::f64::consts::PI, 1e-9], [4.0, f64::NAN]),
        _ => pick!([0.01, 0.5, 1.0, 10.0, 1e-9, 1e9], [0.0, -1.0, f64::NAN, 1e10]),
    };
    EvalOptions {
        association: AssociationOptions {
            method: *r.pick(&[
                AssociationMethod::Nearest,
                AssociationMethod::Nearest,
                AssociationMethod::Interpolate,
                AssociationMethod::Index,
            ]),
            max_dt_ns: pick!([10_000_000, 10_000_000, 0, 1, 100_000_000, 1_000_000_000, MAX_STAMP_NS, i64::MAX], [-1]),
            max_gap_ns: pick!([100_000_000, 1_000_000_000, 1, 0, MAX_STAMP_NS, i64::MAX], [-1]),
            t_offset_ns: pick!(
                [0, 0, 0, 0, 0, 0, 0, 5_000_000, -5_000_000, MAX_STAMP_NS, -MAX_STAMP_NS, MAX_STAMP_NS / 2],
                [MAX_STAMP_NS + 1, i64::MAX / 2 * 2, i64::MIN]
            ),
        },
        align: *r.pick(&[
            AlignMethod::None,
            AlignMethod::Origin,
            AlignMethod::Se3,
            AlignMethod::Sim3,
            AlignMethod::Scale,
            AlignMethod::Posyaw,
        ]),
        n_to_align: if r.chance(0.15) { Some(pick!([1, 2, 3, 10, 1_000_000], [0])) } else { None },
        rpe: PairOptions { delta: Delta::requested(delta, unit), all_pairs: r.chance(0.2) },
        pairs_from_reference: r.chance(0.3),
        robustness: RobustnessOptions {
            knot_spacing_ns: pick!([100_000_000, 100_000_000, 10_000_000, 1_000_000, 1_000_000_000], [999_999, 0, -5]),
            knot_max_gap_ns: pick!([300_000_000, 0, 1, 1_000_000_000, 10_000_000_000], [-1]),
            spline: *r.pick(&[SplineKind::Se3, SplineKind::Split]),
            angular_frame: *r.pick(&[AngularFrame::World, AngularFrame::Body]),
            kappa: pick!([10.0, 10.0, 1.0, 1e-9, 1e6], [0.0, f64::NAN, f64::INFINITY]),
        },
        robustness_align: *r.pick(&[RobustnessAlign::None, RobustnessAlign::Origin, RobustnessAlign::Se3]),
        thresholds: if r.chance(0.2) {
            Some(Thresholds {
                start: pick!([0.0, 0.5, -1.0], [f64::NAN]),
                end: pick!([0.0, 1.0, 10.0], [f64::INFINITY, -10.0]),
                step: pick!([0.01, 0.1, 1.0], [0.0, 1e-9]),
            })
        } else {
            None
        },
        kitti: r.chance(0.15),
        rpg: r.chance(0.15),
        require_pairs: r.chance(0.3),
        t_offset_search_ns: if r.chance(0.05) { Some(1 + r.index(2_000_000_000) as i64) } else { None },
        subt_scorer: r.chance(0.2),
    }
}

// The plausible share of `batch`: runs an evaluation is meant for, so that most cases reach a
// full report and exercise every metric on real numbers (the wild generators above reject most
// of theirs early: no stamps on one side, no overlap, options out of range, too few pairs).

/// Percent of `batch` cases drawn from the wild generators ([`batch_trajectories`],
/// [`batch_options`]: bad inputs and invalid options, most refused before a report); the rest
/// are plausible ([`batch_plausible`]). A fixed share, so the counts of both stay comparable.
const BATCH_WILD_PERCENT: u64 = 25;

/// A plausible reference: `n ≥ 20` poses a regular `dt` apart (jitter below a tenth of it, a
/// few duplicate stamps and short gaps), starting at 0, an epoch, a negative stamp or within a
/// span of either end of [`MAX_STAMP_NS`]; a helix, a random walk or a figure eight (never
/// collinear, so every alignment is defined), turning about z with some roll and pitch.
fn plausible_reference(r: &mut Rng, n: usize, dt: i64) -> (Vec<i64>, Vec<Pose>) {
    let span = dt.saturating_mul(6 * n as i64 / 5 + 10);
    let start = match r.below(10) {
        0 | 1 => 0,
        2 => -(r.below(1 << 40) as i64),
        3 => MAX_STAMP_NS - span,
        4 => -MAX_STAMP_NS,
        _ => 1_403_715_524_000_000_000 + r.below(1 << 30) as i64,
    };
    let mut stamps = Vec::with_capacity(n);
    let mut t = start;
    for _ in 0..n {
        stamps.push(t.min(MAX_STAMP_NS));
        let step = match r.below(200) {
            0 => 0,
            1 => dt * (2 + r.below(4) as i64),
            _ => dt + r.below(dt as u64 / 10 + 1) as i64 - dt / 20,
        };
        t = t.saturating_add(step);
    }
    let scale = *r.pick(&[1.0, 1.0, 1.0, 0.1, 10.0, 100.0]);
    let offset = *r.pick(&[0.0, 0.0, 100.0, 5e5, -1e6]);
    let shape = r.below(3);
    let yaw_rate = *r.pick(&[0.02, 0.05, 0.1]);
    let wobble = *r.pick(&[0.0, 0.05, 0.2]);
    let mut walk = [0.0f64; 3];
    let poses = (0..n)
        .map(|i| {
            let s = i as f64 * 0.05;
            let p = match shape {
                0 => [s.cos(), s.sin(), 0.1 * s],
                1 => {
                    for w in &mut walk {
                        *w += (r.unit() - 0.5) * 0.1;
                    }
                    walk
                }
                _ => [(0.5 * s).sin(), (s).sin() * 0.5, 0.05 * (3.0 * s).cos()],
            };
            let (yaw, roll, pitch) = (yaw_rate * i as f64, wobble * (0.3 * s).sin(), wobble * (0.2 * s).cos());
            let (cy, sy, cr, sr, cp, sp) = (
                (yaw / 2.0).cos(),
                (yaw / 2.0).sin(),
                (roll / 2.0).cos(),
                (roll / 2.0).sin(),
                (pitch / 2.0).cos(),
                (pitch / 2.0).sin(),
            );
            // z-y-x (yaw, pitch, roll) as a quaternion (x, y, z, w).
            let q = [
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
                cr * cp * cy + sr * sp * sy,
            ];
            pose_at(p.map(|c| c * scale + offset), q)
        })
        .collect();
    (stamps, poses)
}

/// A plausible case: the reference, an estimate that overlaps it (the reference moved by a rigid
/// or similarity transform, noised, thinned, cut to a window and re-stamped with jitter below
/// `max_dt`, possibly on a clock offset that `t_offset` undoes), and options in their valid
/// ranges chosen to fit (a delta the trajectories can pair, knots no finer than the rate, drift
/// metrics only on paths long enough when pairs are required). One case in twenty has no stamps
/// on either side (two KITTI files, paired by index).
fn batch_plausible(r: &mut Rng) -> (Trajectory, Trajectory, EvalOptions) {
    let n = match r.below(10) {
        0..=5 => 20 + r.index(200),
        6..=8 => 220 + r.index(600),
        _ => 820 + r.index(1600),
    };
    let dt = *r.pick(&[10_000_000i64, 20_000_000, 50_000_000, 100_000_000]);
    let (stamps, poses) = plausible_reference(r, n, dt);
    let kitti_files = r.chance(0.05);
    let max_dt_ns = if kitti_files { 10_000_000 } else { *r.pick(&[dt / 2, dt / 2, dt, 10_000_000.min(dt / 2)]) };
    let jitter = if kitti_files { 0 } else { *r.pick(&[0i64, 0, 1, max_dt_ns / 4]) };
    let clock_offset =
        if kitti_files || r.chance(0.7) { 0 } else { *r.pick(&[5_000_000i64, 1_000_000_000, 3_600_000_000_000]) };
    // Towards zero, so that the estimate's own stamps stay within the bound at either end.
    let clock_offset = if stamps[0] > 0 { clock_offset } else { -clock_offset };
    let keep = if kitti_files { 1.0 } else { *r.pick(&[1.0, 1.0, 0.9, 0.5]) };
    let (first, last) = if kitti_files || r.chance(0.6) { (0, n) } else { (r.index(n / 4), n - r.index(n / 4)) };
    let similarity = *r.pick(&[1.0, 1.0, 1.0, 0.5, 2.0]);
    let g = pose_at([r.unit() * 10.0, r.unit() * 10.0, r.unit()], unit_quaternion(r));
    let noise = *r.pick(&[0.0, 0.001, 0.01, 0.05]);
    let mut est_stamps = Vec::new();
    let mut est_poses = Vec::new();
    for i in first..last {
        if i > first && i + 1 < last && !r.chance(keep) {
            continue;
        }
        let j = if jitter > 0 { r.below(jitter as u64 + 1) as i64 - jitter / 2 } else { 0 };
        est_stamps.push(stamps[i].saturating_sub(clock_offset).saturating_add(j).clamp(-MAX_STAMP_NS, MAX_STAMP_NS));
        let mut translation = g.rotation * poses[i].translation * similarity + g.translation;
        for c in translation.iter_mut() {
            *c += (r.unit() - 0.5) * noise;
        }
        est_poses.push(Pose::new(g.rotation * poses[i].rotation, translation));
    }
    let mut order: Vec<usize> = (0..est_stamps.len()).collect();
    order.sort_by_key(|&i| est_stamps[i]);
    let est_stamps: Vec<i64> = order.iter().map(|&i| est_stamps[i]).collect();
    let est_poses: Vec<Pose> = order.iter().map(|&i| est_poses[i]).collect();
    let reference = batch_trajectory((!kitti_files).then_some(stamps), poses);
    let estimate = batch_trajectory((!kitti_files).then_some(est_stamps), est_poses);

    let path_m = reference.path_length_m();
    let require_pairs = r.chance(0.3);
    let unit = *r.pick(&[
        DeltaUnit::Frames,
        DeltaUnit::Frames,
        DeltaUnit::Meters,
        DeltaUnit::Seconds,
        DeltaUnit::Degrees,
        DeltaUnit::Radians,
    ]);
    let unit = if kitti_files && unit == DeltaUnit::Seconds { DeltaUnit::Frames } else { unit };
    let delta = match unit {
        DeltaUnit::Frames => *r.pick(&[1.0, 1.0, 2.0, 5.0, 10.0]),
        DeltaUnit::Meters => (path_m * *r.pick(&[0.01, 0.05, 0.2])).max(1e-3),
        DeltaUnit::Seconds => dt as f64 * 1e-9 * *r.pick(&[1.0, 2.0, 5.0]),
        DeltaUnit::Degrees => *r.pick(&[1.0, 5.0, 10.0]),
        _ => *r.pick(&[0.02, 0.1, 0.2]),
    };
    let knot_spacing_ns = (dt * *r.pick(&[1i64, 2, 5])).max(10_000_000);
    let opts = EvalOptions {
        association: AssociationOptions {
            method: if kitti_files {
                AssociationMethod::Index
            } else {
                *r.pick(&[AssociationMethod::Nearest, AssociationMethod::Nearest, AssociationMethod::Interpolate])
            },
            max_dt_ns,
            max_gap_ns: (*r.pick(&[100_000_000, 1_000_000_000])).max(3 * dt),
            t_offset_ns: clock_offset,
        },
        align: *r.pick(&[
            AlignMethod::None,
            AlignMethod::Origin,
            AlignMethod::Se3,
            AlignMethod::Se3,
            AlignMethod::Sim3,
            AlignMethod::Scale,
            AlignMethod::Posyaw,
        ]),
        n_to_align: if r.chance(0.15) { Some(*r.pick(&[3, 10, 100, 1_000_000])) } else { None },
        rpe: PairOptions { delta: Delta::requested(delta, unit), all_pairs: n <= 400 && r.chance(0.15) },
        pairs_from_reference: r.chance(0.3),
        robustness: RobustnessOptions {
            knot_spacing_ns,
            knot_max_gap_ns: (*r.pick(&[300_000_000, 1_000_000_000])).max(3 * knot_spacing_ns),
            spline: *r.pick(&[SplineKind::Se3, SplineKind::Split]),
            angular_frame: *r.pick(&[AngularFrame::World, AngularFrame::Body]),
            kappa: *r.pick(&[10.0, 10.0, 1.0, 100.0]),
        },
        robustness_align: *r.pick(&[RobustnessAlign::None, RobustnessAlign::Origin, RobustnessAlign::Se3]),
        thresholds: r.chance(0.2).then(|| Thresholds {
            start: 0.0,
            end: *r.pick(&[1.0, 10.0]),
            step: *r.pick(&[0.01, 0.1, 1.0]),
        }),
        // KITTI's shortest segment is 100 m, rpg's sub-trajectories need a few metres of path.
        kitti: (!require_pairs || path_m > 250.0) && r.chance(0.15),
        rpg: (!require_pairs || path_m > 10.0) && r.chance(0.15),
        require_pairs,
        t_offset_search_ns: if r.chance(0.1) { Some(200_000_000 + r.index(800_000_000) as i64) } else { None },
        subt_scorer: r.chance(0.3),
    };
    (reference, estimate, opts)
}

/// Numbers in the `Debug` text of a report that are not finite, with the field they are in.
fn non_finite_fields(debug: &str) -> Vec<String> {
    let mut out = Vec::new();
    for token in ["NaN", "inf"] {
        for (at, _) in debug.match_indices(token) {
            let before = &debug[..at];
            let after = &debug[at + token.len()..];
            let value_start = before.ends_with(": ")
                || before.ends_with("(")
                || before.ends_with(", ")
                || before.ends_with('-')
                || before.ends_with('[');
            let value_end = after.is_empty() || after.starts_with([',', ')', ']', ' ', '}']);
            if value_start && value_end {
                let field =
                    before.rsplit_once(": ").map_or("?", |(b, _)| b.rsplit([' ', '{', '(']).next().unwrap_or("?"));
                out.push(format!("{field}: {token}"));
            }
        }
    }
    out
}

/// One batch evaluation, `evaluate` and `evaluate_with_series`, under random options: a
/// plausible case ([`batch_plausible`]) or, in [`BATCH_WILD_PERCENT`] of the cases, a wild one.
fn target_batch(seed: u64, log: bool) -> (u64, Vec<Finding>) {
    let mut r = Rng::new(seed);
    let wild = r.below(100) < BATCH_WILD_PERCENT;
    let (reference, estimate, opts) = if wild {
        let (reference, estimate) = batch_trajectories(&mut r);
        (reference, estimate, batch_options(&mut r))
    } else {
        batch_plausible(&mut r)
    };
    let share = &BATCH_OUTCOMES[usize::from(wild)];
    share[OUTCOME_STARTED].fetch_add(1, Ordering::Relaxed);
    if log {
        eprintln!("{} case", if wild { "wild" } else { "plausible" });
        eprintln!("options {opts:#?}");
        eprintln!(
            "reference {} poses, stamps {:?}",
            reference.len(),
            reference.stamps_ns.as_ref().map(|s| (s.first(), s.last()))
        );
        eprintln!(
            "estimate {} poses, stamps {:?}",
            estimate.len(),
            estimate.stamps_ns.as_ref().map(|s| (s.first(), s.last()))
        );
    }
    if let Err(e) = opts.validate() {
        BATCH_INVALID.fetch_add(1, Ordering::Relaxed);
        share[OUTCOME_REFUSED].fetch_add(1, Ordering::Relaxed);
        if log {
            eprintln!("options refused: {e}");
        }
        return (1, Vec::new());
    }
    let mut findings = Vec::new();
    let report = evaluate(&reference, &estimate, &opts);
    let with_series = if r.chance(0.3) { Some(evaluate_with_series(&reference, &estimate, &opts)) } else { None };
    let report = match report {
        Ok(report) => report,
        Err(e) => {
            BATCH_ERRORS.fetch_add(1, Ordering::Relaxed);
            share[OUTCOME_ERROR].fetch_add(1, Ordering::Relaxed);
            let kind: String = kind_of(&e.to_string()).chars().take(60).collect();
            let kind = format!("{}: {kind}", if wild { "wild" } else { "plausible" });
            *BATCH_ERROR_KINDS.lock().unwrap_or_else(|e| e.into_inner()).entry(kind).or_default() += 1;
            if log {
                eprintln!("evaluate: {e}");
            }
            if let Some(Ok(_)) = with_series {
                findings.push(format!("evaluate failed ({e}) but evaluate_with_series did not"));
            }
            return (1, findings);
        }
    };
    share[OUTCOME_REPORT].fetch_add(1, Ordering::Relaxed);
    if report.robustness.as_ref().and_then(|r| r.section()).is_some() {
        share[OUTCOME_ROBUSTNESS].fetch_add(1, Ordering::Relaxed);
    }
    let json = match serde_json::to_string(&report) {
        Ok(json) => json,
        Err(e) => {
            findings.push(format!("the report does not serialize: {e}"));
            String::new()
        }
    };
    match &with_series {
        Some(Ok((twin, _))) if serde_json::to_string(twin).ok().as_deref() != Some(json.as_str()) => {
            findings.push("evaluate_with_series gives another report than evaluate".into());
        }
        Some(Err(e)) => findings.push(format!("evaluate succeeded but evaluate_with_series failed: {e}")),
        Some(Ok(_)) | None => {}
    }
    if let Some(rob) = report.robustness.as_ref().and_then(|r| r.section()) {
        for (name, v) in [("r_p", rob.r_p), ("r_r", rob.r_r)] {
            if !(0.0..=1.0 + 1e-12).contains(&v) {
                findings.push(format!("report robustness.{name} = {v}"));
            }
        }
    }
    let largest = reference.positions().chain(estimate.positions()).map(|p| p.amax()).fold(0.0, f64::max);
    let magnitude = if largest > MAX_POSITION_M { "beyond" } else { "within" };
    for field in non_finite_fields(&format!("{report:?}")) {
        findings.push(format!("non-finite value in the report ({magnitude} MAX_POSITION_M): {field}"));
    }
    if log {
        eprintln!("report {json}");
    }
    (1, findings)
}

// ---------------------------------------------------------------------------------------------
// Driver: a worker thread runs the cases, the main thread watches it. A case that runs longer
// than the budget is reported as a hang (with its reproducer); the stuck worker is abandoned and a
// new one continues with the next case (at most `MAX_HANGS` abandoned workers, then the run stops).

thread_local! {
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

const MAX_HANGS: usize = 3;

#[derive(Default)]
struct Tally {
    cases: u64,
    executions: u64,
    panics: Vec<String>,
    hangs: Vec<String>,
    findings: Vec<String>,
}

fn run_case(target: &str, seed: u64, log: bool, dir: &Path) -> (u64, Vec<Finding>) {
    match target {
        "lines" => target_lines(seed, log),
        "files" => target_files(seed, log, dir),
        "bags" => target_bags(seed, log, dir),
        "validator" => target_validator(seed, log),
        "engine" => target_engine(seed, log),
        "batch" => target_batch(seed, log),
        _ => panic!("unknown target {target}"),
    }
}

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| {
            let v = v.trim();
            v.strip_prefix("0x").map_or_else(|| v.parse().ok(), |hex| u64::from_str_radix(hex, 16).ok())
        })
        .unwrap_or(default)
}

/// The kind of a message: its text without numbers (and so without seeds and values).
fn kind_of(message: &str) -> String {
    message.chars().filter(|c| !c.is_ascii_digit()).take(120).collect()
}

fn replay(target: &str, seed: u64) -> String {
    let giant =
        if target == "batch" && BATCH_GIANT.load(Ordering::Relaxed) { "POSEGAUGE_FUZZ_GIANT_SPANS=1 " } else { "" };
    format!("{giant}POSEGAUGE_FUZZ_REPRO={target}:{seed:016x} cargo bench --bench fuzz")
}

/// What the watchdog sees of the worker.
struct Progress {
    /// Worker generation: a worker whose generation is stale stops.
    generation: AtomicU64,
    /// Next case index.
    next: AtomicU64,
    /// Seed of the running case.
    seed: AtomicU64,
    /// Milliseconds since the target started when the running case started; `u64::MAX`: idle.
    started_ms: AtomicU64,
    /// Executions counted so far (the engine target runs until it has made `cases`).
    executions: AtomicU64,
    finished: AtomicBool,
    tally: Mutex<Tally>,
}

fn worker(target: String, generation: u64, sessions: u64, cases: u64, p: Arc<Progress>, dir: PathBuf, t0: Instant) {
    loop {
        if p.generation.load(Ordering::SeqCst) != generation {
            return;
        }
        let i = p.next.fetch_add(1, Ordering::SeqCst);
        let more_engine = target == "engine" && p.executions.load(Ordering::SeqCst) < cases;
        if i >= sessions && !more_engine {
            p.finished.store(true, Ordering::SeqCst);
            return;
        }
        let seed = Rng::seed_for(MASTER.load(Ordering::SeqCst), &target, i);
        p.seed.store(seed, Ordering::SeqCst);
        p.started_ms.store(t0.elapsed().as_millis() as u64, Ordering::SeqCst);
        let outcome = catch_unwind(AssertUnwindSafe(|| run_case(&target, seed, false, &dir)));
        p.started_ms.store(u64::MAX, Ordering::SeqCst);
        if p.generation.load(Ordering::SeqCst) != generation {
            return;
        }
        let mut tally = p.tally.lock().unwrap_or_else(|e| e.into_inner());
        tally.cases += 1;
        match outcome {
            Ok((executions, findings)) => {
                tally.executions += executions;
                p.executions.fetch_add(executions, Ordering::SeqCst);
                // The first finding of each kind in the session.
                let mut kinds = std::collections::BTreeSet::new();
                for f in findings {
                    if kinds.insert(kind_of(&f)) {
                        tally.findings.push(format!("{target}: {f} (replay: {})", replay(&target, seed)));
                    }
                }
            }
            Err(_) => {
                tally.executions += 1;
                p.executions.fetch_add(1, Ordering::SeqCst);
                let message = LAST_PANIC.with(|l| l.borrow_mut().take()).unwrap_or_default();
                tally.panics.push(format!("{target}: {message} (replay: {})", replay(&target, seed)));
            }
        }
    }
}

static MASTER: AtomicU64 = AtomicU64::new(0);
/// Engine sessions whose options `StreamEngine::new` refused.
static REFUSED: AtomicU64 = AtomicU64::new(0);
/// `POSEGAUGE_FUZZ_GIANT_SPANS=1`: batch trajectories may jump by up to 2^62 ns, spanning the
/// whole stamp range (off by default: the robustness knot grid walks such spans knot by knot).
static BATCH_GIANT: AtomicBool = AtomicBool::new(false);
/// Batch cases whose options `EvalOptions::validate` refused.
static BATCH_INVALID: AtomicU64 = AtomicU64::new(0);
/// Batch cases whose evaluation returned an error (no pairs, no stamps, …).
static BATCH_ERRORS: AtomicU64 = AtomicU64::new(0);
/// Batch cases by share (`[plausible, wild]`) and outcome (the `OUTCOME_*` indices).
static BATCH_OUTCOMES: [[AtomicU64; 5]; 2] = [const { [const { AtomicU64::new(0) }; 5] }; 2];
/// Cases generated (those that panic are the started ones not counted in the next three).
const OUTCOME_STARTED: usize = 0;
/// Options refused by `EvalOptions::validate`.
const OUTCOME_REFUSED: usize = 1;
/// `evaluate` returned an error.
const OUTCOME_ERROR: usize = 2;
/// `evaluate` returned a full report.
const OUTCOME_REPORT: usize = 3;
/// ... with the robustness section computed.
const OUTCOME_ROBUSTNESS: usize = 4;
/// Batch evaluation errors by kind (their text without numbers, cut), for the summary.
static BATCH_ERROR_KINDS: Mutex<std::collections::BTreeMap<String, u64>> =
    Mutex::new(std::collections::BTreeMap::new());
/// Bag cases whose read returned a trajectory (the rest were refused with an error).
static BAGS_READ: AtomicU64 = AtomicU64::new(0);

/// Runs every case of `target`; returns its tally and how many workers had to be abandoned.
fn run_target(target: &str, cases: u64, budget_ms: u64, dir: &Path, hangs_so_far: usize) -> (Tally, usize) {
    // Sessions of the stateful targets hold many executions each.
    let sessions = match target {
        "files" | "bags" => (cases / 50).max(1),
        "validator" => cases.div_ceil(1000),
        "engine" => cases.div_ceil(10_000),
        _ => cases,
    };
    let progress = Arc::new(Progress {
        generation: AtomicU64::new(0),
        next: AtomicU64::new(0),
        seed: AtomicU64::new(0),
        started_ms: AtomicU64::new(u64::MAX),
        executions: AtomicU64::new(0),
        finished: AtomicBool::new(false),
        tally: Mutex::new(Tally::default()),
    });
    let t0 = Instant::now();
    let spawn = |generation: u64| {
        let (target, p, dir) = (target.to_string(), Arc::clone(&progress), dir.to_path_buf());
        std::thread::Builder::new()
            .name(format!("fuzz-{target}-{generation}"))
            .spawn(move || worker(target, generation, sessions, cases, p, dir, t0))
            .expect("fuzz worker thread")
    };
    let mut current = spawn(0);
    let mut abandoned = 0;
    loop {
        std::thread::sleep(std::time::Duration::from_millis(20));
        if progress.finished.load(Ordering::SeqCst) {
            let _ = current.join();
            break;
        }
        let started = progress.started_ms.load(Ordering::SeqCst);
        let now = t0.elapsed().as_millis() as u64;
        if started != u64::MAX && now.saturating_sub(started) > budget_ms {
            let seed = progress.seed.load(Ordering::SeqCst);
            let mut tally = progress.tally.lock().unwrap_or_else(|e| e.into_inner());
            tally.cases += 1;
            tally.hangs.push(format!(
                "{target}: a case ran longer than {:.0} s (replay: {})",
                budget_ms as f64 / 1000.0,
                replay(target, seed)
            ));
            drop(tally);
            abandoned += 1;
            let generation = progress.generation.fetch_add(1, Ordering::SeqCst) + 1;
            if hangs_so_far + abandoned >= MAX_HANGS {
                println!("  {target}: {MAX_HANGS} hangs, stopping the run (the stuck threads keep running)");
                break;
            }
            current = spawn(generation);
        }
    }
    let tally = std::mem::take(&mut *progress.tally.lock().unwrap_or_else(|e| e.into_inner()));
    (tally, abandoned)
}

/// The temporary folder of the `files` target, removed when dropped (also on a replayed panic).
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn main() {
    let temp = TempDir(std::env::temp_dir().join(format!("posegauge-fuzz-{}", std::process::id())));
    let dir = temp.0.clone();
    std::fs::create_dir_all(&dir).expect("fuzz folder");
    BATCH_GIANT.store(env_u64("POSEGAUGE_FUZZ_GIANT_SPANS", 0) != 0, Ordering::SeqCst);
    if let Ok(repro) = std::env::var("POSEGAUGE_FUZZ_REPRO") {
        let (target, seed) = repro.split_once(':').expect("POSEGAUGE_FUZZ_REPRO=<target>:<seed>");
        let seed = u64::from_str_radix(seed.trim_start_matches("0x"), 16).expect("hexadecimal seed");
        let (executions, findings) = run_case(target, seed, true, &dir);
        println!("{target} seed {seed:#018x}: {executions} executions, no panic; findings: {findings:#?}");
        return;
    }
    let cases = env_u64("POSEGAUGE_FUZZ_CASES", 1_000_000);
    let master = env_u64("POSEGAUGE_FUZZ_SEED", 0x9E37_79B9_7F4A_7C15);
    MASTER.store(master, Ordering::SeqCst);
    let budget_ms = env_u64("POSEGAUGE_FUZZ_CASE_BUDGET_S", 20) * 1000;
    let targets =
        std::env::var("POSEGAUGE_FUZZ_TARGETS").unwrap_or_else(|_| "lines,files,bags,validator,engine,batch".into());
    std::panic::set_hook(Box::new(|info| {
        let message = info.to_string();
        LAST_PANIC.with(|l| *l.borrow_mut() = Some(message));
    }));
    println!(
        "posegauge fuzz: seed {master:#018x}, {cases} cases per target (files: {}), {} s budget a case",
        (cases / 50).max(1),
        budget_ms / 1000
    );
    let start_all = Instant::now();
    let mut total = Tally::default();
    let mut hangs = 0;
    for target in targets.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let start = Instant::now();
        let (tally, abandoned) = run_target(target, cases, budget_ms, &dir, hangs);
        hangs += abandoned;
        if target == "bags" {
            println!("  (bags: {} of the reads returned a trajectory)", BAGS_READ.load(Ordering::Relaxed));
        }
        if target == "engine" {
            println!(
                "  (engine: {} of the sessions had options StreamEngine::new refused)",
                REFUSED.load(Ordering::Relaxed)
            );
        }
        if target == "batch" {
            println!(
                "  (batch: {} of the cases had options EvalOptions::validate refused, {} evaluations returned an error, {} a full report)",
                BATCH_INVALID.load(Ordering::Relaxed),
                BATCH_ERRORS.load(Ordering::Relaxed),
                BATCH_OUTCOMES.iter().map(|share| share[OUTCOME_REPORT].load(Ordering::Relaxed)).sum::<u64>()
            );
            for (name, share) in ["plausible", "wild"].iter().zip(&BATCH_OUTCOMES) {
                let [started, refused, error, report, robustness] = share.each_ref().map(|c| c.load(Ordering::Relaxed));
                let panicked = started.saturating_sub(refused + error + report);
                println!(
                    "    {name:<9} {started:>7} cases: {report:>7} full reports ({:.1} %, {robustness} with robustness), {refused:>6} options refused, {error:>6} errors, {panicked} panics",
                    100.0 * report as f64 / started.max(1) as f64
                );
            }
            let kinds = BATCH_ERROR_KINDS.lock().unwrap_or_else(|e| e.into_inner());
            let mut kinds: Vec<_> = kinds.iter().collect();
            kinds.sort_by(|a, b| b.1.cmp(a.1));
            for (kind, n) in kinds.iter().take(12) {
                println!("    {n:>7} × {kind}…");
            }
        }
        println!(
            "  {target:<9} {:>9} executions in {:>7} cases/sessions: {} panics, {} hangs, {} findings, {:.2} s",
            tally.executions,
            tally.cases,
            tally.panics.len(),
            tally.hangs.len(),
            tally.findings.len(),
            start.elapsed().as_secs_f64()
        );
        total.cases += tally.cases;
        total.executions += tally.executions;
        total.panics.extend(tally.panics);
        total.hangs.extend(tally.hangs);
        total.findings.extend(tally.findings);
        if hangs >= MAX_HANGS {
            break;
        }
    }
    drop(temp);
    println!(
        "  total     {:>9} executions in {:>7} cases/sessions: {} panics, {} hangs, {} findings, {:.2} s",
        total.executions,
        total.cases,
        total.panics.len(),
        total.hangs.len(),
        total.findings.len(),
        start_all.elapsed().as_secs_f64()
    );
    // Distinct messages, with one reproducer each.
    let mut seen = std::collections::BTreeSet::new();
    for p in total.panics.iter().chain(&total.hangs).chain(&total.findings) {
        let key = kind_of(p.split(" (replay").next().unwrap_or(p));
        if seen.insert(key) && seen.len() <= 40 {
            println!("  - {p}");
        }
    }
    let failed = !(total.panics.is_empty() && total.hangs.is_empty());
    // Abandoned workers may still be running: end the process here.
    std::process::exit(i32::from(failed));
}
