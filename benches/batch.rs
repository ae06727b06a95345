//! Batch benchmark: `posegauge eval` on a generated pair of 1M-pose TUM files (APE, RPE, KITTI
//! and rpg drift, robustness and motion statistics all on), wall time and peak memory, and, where
//! evo is installed (`pip install evo`), `evo_ape -a` and `evo_rpe --delta 1 --delta_unit f -a`
//! on the same files, side by side in the same run, as a ratio.
//!
//! `cargo bench --bench batch`; `POSEGAUGE_BENCH_POSES=N` changes the size (default 1 000 000),
//! `POSEGAUGE_BENCH_SKIP_EVO=1` skips evo.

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
    let mut best: Option<(f64, f64)> = None;
    for _ in 0..3 {
        let run = measure(
            Command::new(env!("CARGO_BIN_EXE_posegauge"))
                .arg("eval")
                .arg("--ref")
                .arg(&reference)
                .arg("--est")
                .arg(&estimate)
                .arg("--json")
                .arg(&json),
        );
        let Some(run) = run else { std::process::exit(1) };
        best = Some(best.map_or(run, |b: (f64, f64)| if run.0 < b.0 { run } else { b }));
    }
    let Some((pg_s, pg_mib)) = best else { return };
    println!("posegauge eval (APE+RPE+robustness+motion): {pg_s:.3} s, peak RSS {pg_mib:.0} MiB (best of 3)");
    if std::env::var_os("POSEGAUGE_BENCH_SKIP_EVO").is_some() {
        return;
    }
    let evo_ok = Command::new("evo_ape").arg("--help").stdout(Stdio::null()).stderr(Stdio::null()).status();
    if !evo_ok.is_ok_and(|s| s.success()) {
        println!("evo not installed (pip install evo): no side-by-side ratio");
        return;
    }
    let ape = measure(Command::new("evo_ape").arg("tum").arg(&reference).arg(&estimate).arg("-a"));
    let rpe = measure(Command::new("evo_rpe").arg("tum").arg(&reference).arg(&estimate).args([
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
