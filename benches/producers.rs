//! The C API's cost on the live path: a C producer (`tests/producers/replay_tum.c`, built with `cc`
//! against `posegauge.h` and the `libposegauge_publisher.so` of this build) and `posegauge
//! publish` replay the same pair at the same real-time pace into `posegauge listen`; the
//! evaluator's transport latency (publish → received) p50/p99 of each, side by side in one run,
//! interleaved, with the evaluator event-driven and busy-polling, and the ratio C / Rust (target:
//! the C path adds ≤ 5 % to p50). Both pace alike (sleep, then spin the last 200 µs).
//!
//! `cargo bench --bench producers`; `POSEGAUGE_BENCH_PRODUCER_SECONDS=S` (default 10) sets the
//! length of each run, `POSEGAUGE_BENCH_PRODUCER_ROUNDS=N` (default 5) the number of C/Rust pairs
//! per wait mode.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A pair as TUM files: a reference at 200 Hz and an estimate at 20 Hz over `seconds`, on a
/// circle (the motion does not matter for latency, only the rates do).
fn write_pair(dir: &Path, seconds: u64) -> (PathBuf, PathBuf, String) {
    let t0_ns: i64 = 1_700_000_000_000_000_000;
    let mut reference = String::new();
    let mut estimate = String::new();
    for k in 0..seconds as i64 * 200 {
        let t = t0_ns + k * 5_000_000;
        let a = k as f64 * 0.005;
        let (x, y) = (a.cos(), a.sin());
        let (qz, qw) = ((a / 2.0).sin(), (a / 2.0).cos());
        let stamp = format!("{}.{:09}", t / 1_000_000_000, t % 1_000_000_000);
        reference += &format!("{stamp} {x} {y} 0 0 0 {qz} {qw}\n");
        if k % 10 == 0 {
            estimate += &format!("{stamp} {} {} 0.01 0 0 {qz} {qw}\n", x + 0.01, y);
        }
    }
    let (r, e) = (dir.join("ref.tum"), dir.join("est.tum"));
    std::fs::write(&r, reference).expect("write reference");
    std::fs::write(&e, estimate).expect("write estimate");
    (r, e, format!("{}.{:09}", t0_ns / 1_000_000_000, t0_ns % 1_000_000_000))
}

fn build_c_producer(dir: &Path) -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let lib = exe.parent()?.to_path_buf();
    if !lib.join("libposegauge_publisher.so").is_file() {
        eprintln!("libposegauge_publisher.so not found beside {}", exe.display());
        return None;
    }
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = dir.join("replay_tum");
    let status = Command::new("cc")
        .args(["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I"])
        .arg(repo.join("publisher/include"))
        .arg(repo.join("tests/producers/replay_tum.c"))
        .arg("-o")
        .arg(&out)
        .arg("-L")
        .arg(&lib)
        .arg("-lposegauge_publisher")
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .status()
        .ok()?;
    status.success().then_some(out)
}

/// One run: `listen --wait WAIT` plus the producer command; the report's `timing.transport` (p50,
/// p99) in µs.
fn run(topic: &str, wait: &str, report: &Path, producer: &mut Command) -> Option<(f64, f64)> {
    let exe = env!("CARGO_BIN_EXE_posegauge");
    let mut listener = Command::new(exe)
        .args(["listen", "--topic", topic, "--wait", wait, "--quiet", "--idle-timeout", "60", "--json"])
        .arg(report)
        .stdout(Stdio::null())
        .spawn()
        .ok()?;
    let status = producer.stdout(Stdio::null()).stderr(Stdio::null()).status().ok()?;
    let listened = listener.wait().ok()?;
    if !status.success() || !listened.success() {
        eprintln!("{topic}: producer {status}, listener {listened}");
        return None;
    }
    let v: Value = serde_json::from_str(&std::fs::read_to_string(report).ok()?).ok()?;
    let t = &v["timing"]["transport"];
    Some((t["p50"].as_f64()? / 1e3, t["p99"].as_f64()? / 1e3))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let seconds: u64 =
        std::env::var("POSEGAUGE_BENCH_PRODUCER_SECONDS").ok().and_then(|v| v.parse().ok()).unwrap_or(10);
    let rounds: usize = std::env::var("POSEGAUGE_BENCH_PRODUCER_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(5);
    let dir = std::env::temp_dir().join(format!("posegauge-bench-producers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    let (reference, estimate, t0) = write_pair(&dir, seconds);
    let Some(c_producer) = build_c_producer(&dir) else {
        eprintln!("cannot build the C producer");
        std::process::exit(1);
    };
    println!(
        "producer -> listen transport latency (publish -> received), {seconds} s at 200 + 20 Hz, real-time pace, lossless"
    );
    for wait in ["event", "spin"] {
        let (mut c, mut rust) = (Vec::new(), Vec::new());
        for round in 0..rounds {
            let topic = format!("bench-producers-{}-{wait}-{round}", std::process::id());
            let mut cmd = Command::new(&c_producer);
            cmd.arg(format!("{topic}-c")).arg(&reference).arg(&estimate).args([
                "--lossless",
                "--rate",
                "1",
                "--t0",
                &t0,
            ]);
            let Some(c_run) = run(&format!("{topic}-c"), wait, &dir.join("c.json"), &mut cmd) else {
                std::process::exit(1)
            };
            let mut cmd = Command::new(env!("CARGO_BIN_EXE_posegauge"));
            cmd.args(["publish", "--topic", &format!("{topic}-rust"), "--lossless", "--rate", "1", "--ref"])
                .arg(&reference)
                .arg("--est")
                .arg(&estimate);
            let Some(rust_run) = run(&format!("{topic}-rust"), wait, &dir.join("rust.json"), &mut cmd) else {
                std::process::exit(1)
            };
            println!(
                "  {wait} round {round}: C API p50 {:.1} us p99 {:.1} us | posegauge publish p50 {:.1} us p99 {:.1} us",
                c_run.0, c_run.1, rust_run.0, rust_run.1
            );
            c.push(c_run);
            rust.push(rust_run);
        }
        let (c50, c99) = (median(c.iter().map(|r| r.0).collect()), median(c.iter().map(|r| r.1).collect()));
        let (r50, r99) = (median(rust.iter().map(|r| r.0).collect()), median(rust.iter().map(|r| r.1).collect()));
        println!(
            "  {wait}: median C API p50 {c50:.1} us p99 {c99:.1} us; posegauge publish p50 {r50:.1} us p99 {r99:.1} us"
        );
        println!("  {wait}: ratio C / Rust p50 {:.3} (target <= 1.05), p99 {:.3}", c50 / r50, c99 / r99);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
