//! Live evaluator memory: peak RSS of `posegauge listen` for 10 thousand and for 10 million
//! streamed reference poses (a corridor scenario, 200 Hz reference and 20 Hz estimate, replayed
//! lossless as fast as possible), side by side in one run, and the growth between them (target:
//! under 5 %: memory must not grow with stream length).
//!
//! `cargo bench --bench live`; `POSEGAUGE_BENCH_LONG_POSES=N` changes the long run.

use std::process::{Command, Stdio};
use std::time::Instant;

mod support;
use support::wait_measured;

/// Streams `reference_poses` reference poses (and a tenth as many estimate poses) through a
/// publisher into an evaluator; returns the evaluator's (wall s, peak RSS MiB) and poses/s.
fn run(reference_poses: u64) -> Option<(f64, f64, f64)> {
    let exe = env!("CARGO_BIN_EXE_posegauge");
    let topic = format!("bench-live-{}-{reference_poses}", std::process::id());
    let duration_s = reference_poses as f64 / 200.0;
    let start = Instant::now();
    let listener = Command::new(exe)
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "120"])
        .stdout(Stdio::null())
        .spawn()
        .ok()?;
    let t0 = Instant::now();
    let publisher = Command::new(exe)
        .args(["publish", "--topic", &topic, "--max", "--lossless", "--scenario", "corridor"])
        .args(["--duration", &format!("{duration_s}"), "--seed", "1"])
        .stderr(Stdio::null())
        .status()
        .ok()?;
    let publish_s = t0.elapsed().as_secs_f64();
    if !publisher.success() {
        eprintln!("publisher failed: {publisher}");
        return None;
    }
    let (wall, rss) = wait_measured(listener, start)?;
    Some((wall, rss, reference_poses as f64 * 1.1 / publish_s))
}

fn main() {
    let long: u64 = std::env::var("POSEGAUGE_BENCH_LONG_POSES").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000_000);
    println!("live evaluator peak memory (corridor scenario, lossless, --max)");
    let Some((_, short_rss, short_rate)) = run(10_000) else { std::process::exit(1) };
    println!(
        "  {:>10} reference poses: peak RSS {short_rss:.1} MiB ({short_rate:.0} poses/s incl. scenario generation)",
        10_000
    );
    let Some((_, long_rss, long_rate)) = run(long) else { std::process::exit(1) };
    println!(
        "  {long:>10} reference poses: peak RSS {long_rss:.1} MiB ({long_rate:.0} poses/s incl. scenario generation)"
    );
    println!("  growth {:.2} % (target < 5 %)", 100.0 * (long_rss - short_rss) / short_rss);
}
