//! `--t-offset auto` through the `posegauge eval` binary: offsets within ±0.5 s recovered to 1 ms
//! on generated pairs (another world frame, another rate, jittered stamps, noise), the warning
//! when the data clearly prefer another offset than the one given, and the refusals (no rotation
//! to time, a stream). The estimator itself on real data: evaluator/tests/offset.rs.

mod common;

use posegauge_shared::rng::SplitMix64;
use serde_json::Value;
use std::path::PathBuf;

/// Yaw, pitch and roll of a motion with rotation at several frequencies (timing information).
fn attitude(t: f64, phase: f64) -> [f64; 3] {
    [
        0.8 * (0.41 * t + phase).sin() + 0.3 * (1.7 * t).sin(),
        0.25 * (0.93 * t + 2.0 * phase).sin(),
        0.2 * (1.31 * t).cos() + 0.1 * (2.9 * t + phase).sin(),
    ]
}

/// A pair with the estimate's clock `offset_s` behind the reference's (`t_ref = t_est +
/// offset`): reference at 100 Hz, estimate at 20–40 Hz with 3 ms jitter, 2 mrad and 5 mm noise,
/// its positions in a world frame moved by 3 m; 40 s of motion.
fn pair(dir: &common::Scratch, seed: u64, offset_s: f64, rotating: bool) -> (PathBuf, PathBuf) {
    let mut rng = SplitMix64::new(seed);
    let phase = common::unit(&mut rng) * 3.0;
    let motion = |t: f64| {
        let p = [2.0 * (0.3 * t).sin(), 1.5 * (0.2 * t).cos(), 0.1 * t];
        (p, if rotating { attitude(t, phase) } else { [0.3, 0.1, 0.0] })
    };
    let t0 = 1_700_000_000_000_000_000_i64;
    let (mut reference, mut estimate) = (String::new(), String::new());
    for k in 0..4000_i64 {
        let t_ns = t0 + k * 10_000_000;
        let (p, ypr) = motion(k as f64 * 0.01);
        common::tum_line(&mut reference, t_ns, p, ypr);
    }
    let period_ns = 25_000_000 + (rng.next_u64() % 25_000_000) as i64;
    let offset_ns = (offset_s * 1e9).round() as i64;
    for k in 0..(36_000_000_000 / period_ns) {
        let true_ns = t0 + 2_000_000_000 + k * period_ns + (common::unit(&mut rng) * 3e6) as i64;
        let (mut p, mut ypr) = motion((true_ns - t0) as f64 * 1e-9);
        for v in &mut ypr {
            *v += 0.002 * common::unit(&mut rng);
        }
        for v in &mut p {
            *v += 3.0 + 0.005 * common::unit(&mut rng);
        }
        common::tum_line(&mut estimate, true_ns - offset_ns, p, ypr);
    }
    (dir.file(&format!("ref_{seed}.txt"), &reference), dir.file(&format!("est_{seed}.txt"), &estimate))
}

/// `posegauge eval` with `args`: exit code, the report (when one was written), stderr.
fn eval(reference: &PathBuf, estimate: &PathBuf, args: &[&str]) -> (Option<i32>, Option<Value>, String) {
    let out = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .args(args)
        .args(["--json", "-"])
        .output()
        .expect("run posegauge eval");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report = (!stdout.trim().is_empty()).then(|| common::compare::parse(&stdout, "eval --t-offset report"));
    (out.status.code(), report, String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn auto_recovers_offsets_within_half_a_second_to_a_millisecond() {
    let dir = common::Scratch::new("t-offset-auto");
    for (seed, offset_s) in [(1, 0.1234567), (2, -0.4321), (3, 0.4876543), (4, -0.0031), (5, 0.0)] {
        let (reference, estimate) = pair(&dir, seed, offset_s, true);
        let (code, report, stderr) = eval(&reference, &estimate, &["--t-offset", "auto", "--max-dt", "0.02"]);
        assert_eq!(code, Some(0), "seed {seed}: {stderr}");
        let report = report.expect("a report");
        let a = &report["association"];
        let found = a["t_offset_s"].as_f64().expect("t_offset_s");
        assert!((found - offset_s).abs() <= 1e-3, "seed {seed}: found {found} s for {offset_s} s: {a}");
        let e = &a["t_offset_estimate"];
        eprintln!("seed {seed}: {offset_s:+.7} s found {found:+.7} s (error {:+.3} ms), {e}", (found - offset_s) * 1e3);
        assert_eq!(e["offset_s"].as_f64(), Some(found), "the estimate is the offset applied");
        assert!(e["correlation"].as_f64().is_some_and(|c| c > 0.9), "seed {seed}: {e}");
        assert!(e["sharpness"].as_f64().is_some_and(|s| s > 1.5), "seed {seed}: {e}");
        // Applied: the pairs are the ones the true offset gives.
        let (_, given, _) = eval(&reference, &estimate, &[&format!("--t-offset={offset_s}"), "--max-dt", "0.02"]);
        assert_eq!(a["matched"], given.expect("a report")["association"]["matched"], "seed {seed}");
    }
}

#[test]
fn a_wrong_offset_is_named_and_a_right_one_is_quiet() {
    let dir = common::Scratch::new("t-offset-warning");
    let (reference, estimate) = pair(&dir, 7, 0.3, true);
    let (code, report, stderr) = eval(&reference, &estimate, &[]);
    assert_eq!(code, Some(0), "{stderr}");
    let report = report.expect("a report");
    let warning = report["warnings"].as_array().and_then(|w| w.iter().find(|w| w["code"] == "clock_offset_suspected"));
    let message = warning.map(|w| w["message"].as_str().unwrap_or_default().to_string()).unwrap_or_default();
    let named: f64 = message
        .strip_prefix("the data prefer a clock offset of ")
        .and_then(|m| m.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    assert!((named - 0.3).abs() <= 2e-3, "names the offset that undoes it: {message:?} in {report}");
    assert!(message.contains("over the +0.0000 s used") && message.contains("--t-offset auto"), "{message:?}");
    assert!(stderr.contains(&message), "the warning is on stderr too: {stderr}");
    assert!(report["association"]["t_offset_estimate"].is_null(), "without auto nothing is estimated");
    let (_, right, _) = eval(&reference, &estimate, &["--t-offset", "0.3"]);
    let right = right.expect("a report");
    assert!(
        !right["warnings"].as_array().is_some_and(|w| w.iter().any(|w| w["code"] == "clock_offset_suspected")),
        "{right}"
    );
}

#[test]
fn motion_without_rotation_and_a_stream_are_refused() {
    let dir = common::Scratch::new("t-offset-refused");
    let (reference, estimate) = pair(&dir, 9, 0.1, false);
    let (code, _, stderr) = eval(&reference, &estimate, &["--t-offset", "auto"]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("--t-offset auto") && stderr.contains("constant"), "{stderr}");
    for bad in [["--t-offset-search", "0"], ["--t-offset-search", "-1"]] {
        let (code, _, stderr) = eval(&reference, &estimate, &[&["--t-offset", "auto"][..], &bad[..]].concat());
        assert_eq!(code, Some(2), "{bad:?}: {stderr}");
    }
    let listen = common::posegauge()
        .args([
            "listen",
            "--topic",
            &common::unique_topic("t-offset-auto"),
            "--t-offset",
            "auto",
            "--idle-timeout",
            "1",
        ])
        .output()
        .expect("run posegauge listen");
    let stderr = String::from_utf8_lossy(&listen.stderr);
    assert_eq!(listen.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("batch only"), "{stderr}");
}
