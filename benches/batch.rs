//! Batch benchmark: `posegauge eval` on a generated pair of 1M-pose TUM files (APE, RPE, KITTI
//! and rpg drift, robustness and motion statistics all on), wall time and peak memory, and, where
//! evo is installed (`pip install evo`), `evo_ape -a` and `evo_rpe --delta 1 --delta_unit f -a`
//! on the same files, side by side in the same run, as a ratio. Then the same pair as a ROS 2 bag
//! (rosbag2 folder, MCAP, written once by the Python `rosbags` package): `posegauge eval` on it,
//! and `evo_ape bag2 -a` on it. And four runs against one reference (`--est` ×4) on one thread
//! and on every core.
//!
//! `cargo bench --bench batch`; `POSEGAUGE_BENCH_POSES=N` changes the size (default 1 000 000),
//! `POSEGAUGE_BENCH_SKIP_EVO=1` skips evo.

use std::ffi::OsStr;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod support;
use posegauge_shared::rng::SplitMix64;
use support::measure;

/// Uniform noise in [−0.5, 0.5) from SplitMix64, for the estimate.
struct Noise(SplitMix64);

impl Noise {
    fn next(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// Writes a reference (100 Hz, smooth 3D motion with yaw) and an estimate (same stamps, drift
/// and noise) of `n` poses each.
fn write_pair(dir: &Path, n: usize) -> std::io::Result<(PathBuf, PathBuf)> {
    let ref_path = dir.join(format!("bench_ref_{n}.txt"));
    let est_path = dir.join(format!("bench_est_{n}.txt"));
    if ref_path.is_file() && est_path.is_file() {
        return Ok((ref_path, est_path));
    }
    let mut r = std::io::BufWriter::new(std::fs::File::create(&ref_path)?);
    let mut e = std::io::BufWriter::new(std::fs::File::create(&est_path)?);
    let mut rng = Noise(SplitMix64::new(7));
    writeln!(r, "# timestamp tx ty tz qx qy qz qw")?;
    writeln!(e, "# timestamp tx ty tz qx qy qz qw")?;
    let mut line = String::with_capacity(160);
    for i in 0..n {
        let t = 1.6e9 + i as f64 * 0.01;
        let s = i as f64 * 0.01;
        let (x, y, z) = (20.0 * (0.01 * s).sin() + s * 0.5, 15.0 * (0.013 * s).cos(), 1.0 + 0.5 * (0.05 * s).sin());
        let yaw = 0.3 * s.sin() * 0.2 + 0.01 * s;
        let (qz, qw) = ((yaw / 2.0).sin(), (yaw / 2.0).cos());
        line.clear();
        let _ = writeln!(line, "{t:.6} {x:.9} {y:.9} {z:.9} 0 0 {qz:.12} {qw:.12}");
        r.write_all(line.as_bytes())?;
        let drift = 1.0 + 1e-3;
        let (ex, ey, ez) = (x * drift + 0.01 * rng.next(), y + 0.01 * rng.next(), z + 0.01 * rng.next());
        let eyaw = yaw + 0.002 * rng.next();
        line.clear();
        let _ =
            writeln!(line, "{t:.6} {ex:.9} {ey:.9} {ez:.9} 0 0 {:.12} {:.12}", (eyaw / 2.0).sin(), (eyaw / 2.0).cos());
        e.write_all(line.as_bytes())?;
    }
    r.flush()?;
    e.flush()?;
    Ok((ref_path, est_path))
}

fn main() {
    let n: usize = std::env::var("POSEGAUGE_BENCH_POSES").ok().and_then(|v| v.parse().ok()).unwrap_or(1_000_000);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let (reference, estimate) = match write_pair(&dir, n) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("cannot write the benchmark files in {}: {e}", dir.display());
            std::process::exit(1);
        }
    };
    let size_mb = (std::fs::metadata(&reference).map(|m| m.len()).unwrap_or(0)
        + std::fs::metadata(&estimate).map(|m| m.len()).unwrap_or(0)) as f64
        / 1e6;
    println!("batch benchmark: {n} reference + {n} estimate poses ({size_mb:.0} MB of TUM text)");
    let json = dir.join("bench_report.json");
    let tum: [&OsStr; 4] = ["--ref".as_ref(), reference.as_os_str(), "--est".as_ref(), estimate.as_os_str()];
    let Some((pg_s, pg_mib)) = best_eval_of_3(&tum, &json) else { std::process::exit(1) };
    println!("posegauge eval (APE+RPE+robustness+motion): {pg_s:.3} s, peak RSS {pg_mib:.0} MiB (best of 3)");
    many_runs(&reference, &estimate, &dir.join("bench_runs.json"));
    let evo = std::env::var_os("POSEGAUGE_BENCH_SKIP_EVO").is_none() && evo_installed();
    if evo {
        evo_on_tum(&reference, &estimate, pg_s, pg_mib);
    } else {
        println!("evo skipped or not installed (pip install evo): no side-by-side ratio");
    }
    bags(&dir, n, &reference, &estimate, &json, evo);
}

/// `posegauge eval INPUTS --json JSON`, the fastest of three runs: wall time (s) and its peak RSS (MiB).
fn best_eval_of_3(inputs: &[&OsStr], json: &Path) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for _ in 0..3 {
        let run =
            measure(Command::new(env!("CARGO_BIN_EXE_posegauge")).arg("eval").args(inputs).arg("--json").arg(json))?;
        best = Some(best.map_or(run, |b| if run.0 < b.0 { run } else { b }));
    }
    best
}

/// Four runs against one reference (the estimate four times), on one thread and on every core.
fn many_runs(reference: &Path, estimate: &Path, json: &Path) {
    let mut inputs: Vec<&OsStr> = vec!["--ref".as_ref(), reference.as_os_str()];
    for _ in 0..4 {
        inputs.extend(["--est".as_ref(), estimate.as_os_str()]);
    }
    let one = [inputs.as_slice(), &["--jobs".as_ref(), "1".as_ref()]].concat();
    let (Some((one_s, one_mib)), Some((all_s, all_mib))) = (best_eval_of_3(&one, json), best_eval_of_3(&inputs, json))
    else {
        return;
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "4 runs: --jobs 1 {one_s:.3} s ({one_mib:.0} MiB), {cores} cores {all_s:.3} s ({all_mib:.0} MiB): {:.2}x faster",
        one_s / all_s
    );
}

fn evo_installed() -> bool {
    let status = Command::new("evo_ape").arg("--help").stdout(Stdio::null()).stderr(Stdio::null()).status();
    status.is_ok_and(|s| s.success())
}

fn evo_on_tum(reference: &Path, estimate: &Path, pg_s: f64, pg_mib: f64) {
    let ape = measure(Command::new("evo_ape").arg("tum").arg(reference).arg(estimate).arg("-a"));
    let rpe = measure(Command::new("evo_rpe").arg("tum").arg(reference).arg(estimate).args([
        "--delta",
        "1",
        "--delta_unit",
        "f",
        "-a",
    ]));
    if let (Some((ape_s, ape_mib)), Some((rpe_s, rpe_mib))) = (ape, rpe) {
        let evo_s = ape_s + rpe_s;
        println!("evo_ape -a: {ape_s:.3} s, peak RSS {ape_mib:.0} MiB");
        println!("evo_rpe --delta 1 --delta_unit f -a: {rpe_s:.3} s, peak RSS {rpe_mib:.0} MiB");
        println!(
            "ratio evo (ape + rpe) / posegauge (ape + rpe + robustness + motion): {:.1}x time, {:.2}x peak memory",
            evo_s / pg_s,
            ape_mib.max(rpe_mib) / pg_mib
        );
    }
}

/// The same pair as a ROS 2 bag (written once by the Python `rosbags` package, a writer not
/// written here): `posegauge eval` on the bag against the same run on the TUM files, and where evo
/// is installed `evo_ape bag2 -a` on the same bag.
fn bags(dir: &Path, n: usize, reference: &Path, estimate: &Path, tum_json: &Path, evo: bool) {
    let bag = dir.join(format!("bench_bag_{n}"));
    if !bag.join("metadata.yaml").is_file() {
        let _ = std::fs::remove_dir_all(&bag);
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/write_bags.py");
        let written = Command::new("python3").arg(script).arg("--pair").arg(&bag).arg(reference).arg(estimate).status();
        if !written.is_ok_and(|s| s.success()) {
            println!("bag: python3 with rosbags (pip install rosbags) could not write the bag: no bag figures");
            return;
        }
    }
    let size_mb = std::fs::read_dir(&bag)
        .map(|d| d.filter_map(|e| e.ok()?.metadata().ok()).map(|m| m.len()).sum::<u64>())
        .unwrap_or(0) as f64
        / 1e6;
    let json = dir.join("bench_report_bag.json");
    let topics: [&OsStr; 8] = [
        "--ref".as_ref(),
        bag.as_os_str(),
        "--ref-topic".as_ref(),
        "/gt".as_ref(),
        "--est".as_ref(),
        bag.as_os_str(),
        "--est-topic".as_ref(),
        "/est".as_ref(),
    ];
    let Some((bag_s, bag_mib)) = best_eval_of_3(&topics, &json) else { return };
    let rmse = |path: &Path| -> Option<f64> {
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
        v["ape"]["translation_m"]["rmse"].as_f64()
    };
    println!(
        "posegauge eval on the bag ({size_mb:.0} MB rosbag2/MCAP, PoseStamped): {bag_s:.3} s, peak RSS {bag_mib:.0} MiB (best of 3); APE rmse {:?} (TUM files: {:?})",
        rmse(&json),
        rmse(tum_json)
    );
    if !evo {
        return;
    }
    if let Some((evo_s, evo_mib)) = measure(Command::new("evo_ape").arg("bag2").arg(&bag).args(["/gt", "/est", "-a"])) {
        println!("evo_ape bag2 BAG /gt /est -a: {evo_s:.3} s, peak RSS {evo_mib:.0} MiB");
        println!(
            "ratio evo_ape (ape) / posegauge (ape + rpe + robustness + motion) on the bag: {:.1}x time, {:.2}x peak memory",
            evo_s / bag_s,
            evo_mib / bag_mib
        );
    }
}
