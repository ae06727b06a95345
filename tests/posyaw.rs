//! `--align posyaw` (METRICS.md section 2) recovers a known yaw and translation: the estimate is a
//! real reference (TUM fr1/xyz ground truth, every third pose) moved by the inverse of a known
//! 4-DoF transform `G = (Rz(θ), t)`, noise-free, so the alignment the `posegauge eval` binary
//! reports must be `G` to 1e-9 and the aligned APE must vanish.

mod common;

use std::fmt::Write as _;

/// Hamilton product of quaternions `(w, x, y, z)`.
fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// The reference file's lines turned into an estimate `P = G⁻¹ Q` for `G = (Rz(yaw), t)`:
/// `R_P = Rz(−yaw) R_Q`, `p_P = Rz(−yaw) (p_Q − t)`, every `keep`-th pose, stamps copied as written.
fn moved_estimate(reference: &str, yaw_deg: f64, t: [f64; 3], keep: usize) -> (String, usize) {
    let (s, c) = (-yaw_deg.to_radians()).sin_cos();
    let half = (-yaw_deg.to_radians() / 2.0).sin_cos();
    let qz = [half.1, 0.0, 0.0, half.0];
    let mut out = String::new();
    let mut n = 0;
    let poses = reference.lines().filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty());
    for line in poses.step_by(keep) {
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f.len(), 8, "TUM line: {line}");
        let v: Vec<f64> = f[1..].iter().map(|x| x.parse().expect("number")).collect();
        let (x, y, z) = (v[0] - t[0], v[1] - t[1], v[2] - t[2]);
        let p = [c * x - s * y, s * x + c * y, z];
        // TUM orders the quaternion x y z w.
        let q = mul(qz, [v[6], v[3], v[4], v[5]]);
        writeln!(
            out,
            "{} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}",
            f[0], p[0], p[1], p[2], q[1], q[2], q[3], q[0]
        )
        .expect("write to a String");
        n += 1;
    }
    (out, n)
}

fn number(report: &serde_json::Value, pointer: &str) -> f64 {
    // A missing or null field reads as NaN, which every check below rejects.
    report.pointer(pointer).and_then(|x| x.as_f64()).unwrap_or(f64::NAN)
}

#[test]
fn posyaw_recovers_a_known_yaw_and_translation_of_a_real_trajectory() {
    let Some(data) = common::shared_data() else { return };
    let reference = data.join("evo/freiburg1_xyz-groundtruth.txt");
    let text = std::fs::read_to_string(&reference).expect("reference");
    let scratch = common::Scratch::new("posyaw");
    for (yaw_deg, t) in [(37.0, [1.25, -2.5, 0.75]), (-143.0, [-0.4, 3.0, -1.1])] {
        let (est, n) = moved_estimate(&text, yaw_deg, t, 3);
        let est_path = scratch.file(&format!("est_{yaw_deg}.tum"), &est);
        let out = common::posegauge()
            .args(["eval", "--ref"])
            .arg(&reference)
            .arg("--est")
            .arg(&est_path)
            .args(["--format", "tum", "--align", "posyaw", "--json", "-"])
            .output()
            .expect("run posegauge");
        assert!(out.status.success(), "posegauge eval failed: {}", String::from_utf8_lossy(&out.stderr));
        let report = common::compare::parse(&String::from_utf8_lossy(&out.stdout), "eval report");
        let label = format!("yaw {yaw_deg}°, t {t:?}");
        assert_eq!(report.pointer("/alignment/method").and_then(|m| m.as_str()), Some("posyaw"), "{label}");
        assert_eq!(report.pointer("/association/matched").and_then(|m| m.as_u64()), Some(n as u64), "{label}");
        let r = |i: usize, j: usize| number(&report, &format!("/alignment/rotation/{i}/{j}"));
        let yaw = r(1, 0).atan2(r(0, 0)).to_degrees();
        assert!(common::rel(yaw, yaw_deg) <= 1e-9, "{label}: recovered yaw {yaw:.15}°");
        let (c, s) = (yaw_deg.to_radians().cos(), yaw_deg.to_radians().sin());
        let expected = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        for (i, row) in expected.iter().enumerate() {
            for (j, &e) in row.iter().enumerate() {
                assert!((r(i, j) - e).abs() <= 1e-9, "{label}: rotation[{i}][{j}] {} vs {e}", r(i, j));
            }
        }
        for (k, &e) in t.iter().enumerate() {
            let got = number(&report, &format!("/alignment/translation/{k}"));
            assert!(common::rel(got, e) <= 1e-9, "{label}: translation[{k}] {got:.15} vs {e}");
        }
        assert!(number(&report, "/alignment/scale") == 1.0, "{label}: posyaw has no scale");
        let rmse = number(&report, "/ape/translation_m/rmse");
        assert!(rmse <= 1e-9, "{label}: aligned APE rmse {rmse:e} of a noise-free estimate");
        let rot = number(&report, "/ape/rotation_deg/rmse");
        assert!(rot <= 1e-6, "{label}: aligned APE rotation rmse {rot:e}° of a noise-free estimate");
    }
}
