//! `posegauge info` on the real data files of `../shared/data`: poses, duration and path length
//! against the table of its README.md, duplicate stamps and gaps against its quirks list, and
//! `--to` conversions read back to the same stamps and poses.

mod common;

use common::{Scratch, posegauge, shared_data};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

const MH04_GT: &str = "rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04/stamped_groundtruth.txt";

fn run(args: &[&str]) -> Output {
    posegauge().args(args).output().expect("run posegauge")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// `info --json` of `files` with `extra` options; exit 0 required.
fn info(extra: &[&str], files: &[&Path]) -> Value {
    let mut args = vec!["info", "--json"];
    args.extend_from_slice(extra);
    args.extend(files.iter().map(|f| s(f)));
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    let doc: Value = serde_json::from_slice(&o.stdout).expect("info JSON");
    assert_eq!(doc["schema"], "posegauge.info/1");
    doc
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn info_matches_the_data_readme_table() {
    let Some(data) = shared_data() else { return };
    // (file, format, poses, time span s, path length m) from ../shared/data/README.md.
    let table: [(&str, &str, u64, f64, f64); 7] = [
        ("evo/V102.txt", "tum", 807, 80.200, 77.50),
        ("evo/V102_groundtruth.csv", "euroc", 16702, 83.505, 75.89),
        ("evo/fr2_desk_groundtruth.txt", "tum", 20957, 99.365, 20.34),
        ("evo/freiburg1_xyz-groundtruth.txt", "tum", 3000, 30.090, 9.16),
        ("evo/fr2_desk_ORB_kf_mono.txt", "tum", 157, 91.019, 7.81),
        ("evo/georeferenced.tum", "tum", 1000, 1348.800, 1183.72),
        (MH04_GT, "tum", 19753, 98.760, 91.75),
    ];
    let paths: Vec<PathBuf> = table.iter().map(|row| data.join(row.0)).collect();
    let refs: Vec<&Path> = paths.iter().map(PathBuf::as_path).collect();
    let doc = info(&[], &refs);
    assert_eq!(doc["failed"].as_array().map(Vec::len), Some(0));
    for (file, (name, format, poses, span, length)) in doc["files"].as_array().expect("files").iter().zip(table) {
        assert_eq!(file["format"], format, "{name}");
        assert!(file["format_reason"].as_str().expect("reason").starts_with("detected: line "), "{name}");
        assert_eq!(file["poses"], poses, "{name}");
        assert!((num(&file["stamps"]["duration_s"]) - span).abs() < 5e-4, "{name}: {}", file["stamps"]["duration_s"]);
        assert!((num(&file["path_length_m"]) - length).abs() < 5e-3, "{name}: {}", file["path_length_m"]);
        let rate = num(&file["stamps"]["mean_rate_hz"]);
        assert!((rate - (poses - 1) as f64 / span).abs() < 1e-3 * rate, "{name}: {rate}");
        assert_eq!(file["hints"].as_array().map(Vec::len), Some(0), "{name}: {}", file["hints"]);
    }
    let files = &doc["files"];
    // Quirks: duplicate stamps of V102 (4) and fr2_desk GT (lines 10862-10863), the 12 s GT gap.
    assert_eq!(files[0]["duplicate_stamps"]["count"], 4);
    assert_eq!(files[0]["duplicate_stamps"]["first"], serde_json::json!([432, 433]));
    assert_eq!(files[2]["duplicate_stamps"]["first"], serde_json::json!([10862, 10863]));
    let largest = &files[2]["stamps"]["gaps"]["largest"];
    assert!((num(&largest["duration_s"]) - 12.0).abs() < 0.1, "{largest}");
    assert!(num(&files[2]["stamps"]["gaps"]["count"]) > 0.0);
    assert!(num(&largest["to_s"]) - num(&largest["from_s"]) - num(&largest["duration_s"]) < 1e-6);
    // EuRoC: the first stamp is the integer nanoseconds of the file.
    assert_eq!(files[1]["stamps"]["first_ns"], 1_403_715_524_907_143_168_i64);
    // Ground-truth quaternion norms are off by up to ~2e-4: below the warning threshold.
    assert!(num(&files[1]["quaternions"]["max_norm_error"]) < 3e-4);
    assert_eq!(files[1]["quaternions"]["norm_warnings"], 0);
}

#[test]
fn info_on_kitti_with_and_without_a_times_file() {
    let Some(data) = shared_data() else { return };
    let gt = data.join("evo/KITTI_00_gt.txt");
    let times = data.join("evo/KITTI_00_gt_times.txt");
    let doc = info(&[], &[&gt]);
    let file = &doc["files"][0];
    assert_eq!((file["format"].as_str(), file["poses"].as_u64()), (Some("kitti"), Some(4541)));
    assert!(file["stamps"].is_null());
    assert!((num(&file["path_length_m"]) - 3724.19).abs() < 5e-3);
    let doc = info(&["--kitti-times", s(&times)], &[&gt]);
    assert!((num(&doc["files"][0]["stamps"]["duration_s"]) - 470.582).abs() < 5e-4);
    // The text form names every part.
    let o = run(&["info", s(&gt), "--kitti-times", s(&times)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    for part in [
        "  format       kitti (detected: line 1 has 12 whitespace-separated columns",
        "  poses        4541 (lines 1–4541)",
        "  stamps       0.000000000 … 470.581600000 s",
        "  duration     470.582 s",
        "  rate         9.65 Hz mean",
        "  path length  3724.19 m",
    ] {
        assert!(text.contains(part), "{part:?} not in\n{text}");
    }
}

#[test]
fn a_file_that_cannot_be_read_fails_with_exit_2_and_the_others_are_still_shown() {
    let Some(data) = shared_data() else { return };
    let dir = Scratch::new("info_partial");
    let bad = dir.file("bad.txt", "1 2 3\n");
    let o = run(&["info", "--json", s(&data.join("evo/V102.txt")), s(&bad)]);
    assert_eq!(o.status.code(), Some(2));
    let doc: Value = serde_json::from_slice(&o.stdout).expect("info JSON");
    assert_eq!(doc["files"][0]["poses"], 807);
    assert!(doc["failed"][0]["error"].as_str().expect("error").contains("bad.txt:1: cannot detect the format"));
    assert!(stderr(&o).contains("bad.txt:1: cannot detect the format"), "{}", stderr(&o));
}

/// Every stamp and pose of `a` and `b` as `info` and `eval --align none` see them: the same count,
/// the same first and last stamp to the ns, the same path length, and (both with stamps) APE 0
/// with every pose matched.
fn assert_same_trajectory(a: &Path, b: &Path, b_opts: &[&str]) {
    let ia = info(&[], &[a]);
    let ib = info(b_opts, &[b]);
    let (fa, fb) = (&ia["files"][0], &ib["files"][0]);
    assert_eq!(fa["poses"], fb["poses"]);
    assert_eq!(fa["stamps"]["first_ns"], fb["stamps"]["first_ns"]);
    assert_eq!(fa["stamps"]["last_ns"], fb["stamps"]["last_ns"]);
    assert_eq!(fa["duplicate_stamps"], fb["duplicate_stamps"]);
    assert!((num(&fa["path_length_m"]) - num(&fb["path_length_m"])).abs() < 1e-9);
    if b_opts.is_empty() {
        let args = ["eval", "--ref", s(a), "--est", s(b), "--align", "none", "--json", "-"];
        let o = run(&args);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        let report: Value = common::compare::parse(&String::from_utf8_lossy(&o.stdout), "eval report");
        assert_eq!(report["association"]["matched"], fa["poses"]);
        assert!(num(&report["ape"]["translation_m"]["max"]) < 1e-9, "{}", report["ape"]);
    }
}

#[test]
fn conversions_round_trip_the_real_files() {
    let Some(data) = shared_data() else { return };
    let dir = Scratch::new("info_convert");
    // EuRoC (ns stamps, w-first) → TUM → EuRoC: the same stamps to the nanosecond.
    let euroc = data.join("evo/V102_groundtruth.csv");
    let tum = dir.path("v102_gt.tum");
    let o = run(&["info", s(&euroc), "--to", "tum", s(&tum)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains(&format!("posegauge: wrote 16702 poses to {} (tum)", tum.display())), "{}", stderr(&o));
    assert!(
        std::fs::read_to_string(&tum)
            .expect("tum")
            .starts_with("# timestamp tx ty tz qx qy qz qw\n1403715524.907143168 ")
    );
    assert_same_trajectory(&euroc, &tum, &[]);
    let back = dir.path("v102_gt.csv");
    let o = run(&["info", s(&tum), "--to", "euroc", s(&back)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = std::fs::read_to_string(&back).expect("csv");
    assert!(
        text.starts_with("#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n1403715524907143168,"),
        "{}",
        &text[..200]
    );
    assert_same_trajectory(&euroc, &back, &[]);

    // TUM with duplicate stamps → KITTI: the stamps go to a times file beside it.
    let v102 = data.join("evo/V102.txt");
    let kitti = dir.path("v102.kitti");
    let o = run(&["info", s(&v102), "--to", "kitti", s(&kitti)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let times = dir.path("v102_times.txt");
    assert!(
        stderr(&o).contains(&format!(
            "posegauge: wrote 807 poses to {} (kitti); stamps to {} (read them back with --kitti-times {})",
            kitti.display(),
            times.display(),
            times.display()
        )),
        "{}",
        stderr(&o)
    );
    assert_same_trajectory(&v102, &kitti, &["--kitti-times", s(&times)]);

    // KITTI without stamps → TUM is refused (exit 2), with the times file it converts.
    let gt = data.join("evo/KITTI_00_gt.txt");
    let out = dir.path("kitti.tum");
    let o = run(&["info", s(&gt), "--to", "tum", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("has no stamps (KITTI rows carry none): pass --kitti-times FILE to convert it to tum"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    let gt_times = data.join("evo/KITTI_00_gt_times.txt");
    let o = run(&["info", s(&gt), "--kitti-times", s(&gt_times), "--to", "tum", s(&out)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc = info(&[], &[&out]);
    assert_eq!(doc["files"][0]["poses"], 4541);
    assert_eq!(doc["files"][0]["stamps"]["last_ns"], 470_581_600_000_i64);
    // KITTI → KITTI keeps the matrices as given: the same file, number for number.
    let copy = dir.path("copy.kitti");
    let o = run(&["info", s(&gt), "--to", "kitti", s(&copy)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("; the input has no stamps, none written"), "{}", stderr(&o));
    let parse = |p: &Path| -> Vec<f64> {
        std::fs::read_to_string(p).expect("read").split_ascii_whitespace().map(|t| t.parse().expect("number")).collect()
    };
    assert_eq!(parse(&gt), parse(&copy));
}

#[test]
fn to_needs_one_file_and_a_known_format() {
    let Some(data) = shared_data() else { return };
    let v102 = data.join("evo/V102.txt");
    let o = run(&["info", s(&v102), s(&v102), "--to", "tum", "/nonexistent/x.tum"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--to converts one FILE, 2 were given"), "{}", stderr(&o));
    let o = run(&["info", s(&v102), "--to", "csv", "/nonexistent/x.tum"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unknown trajectory format \"csv\" (expected tum, kitti or euroc)"), "{}", stderr(&o));
    let o = run(&["info", s(&v102), "--to", "tum", s(&v102)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("OUT is the input file"), "{}", stderr(&o));
    let o = run(&["info", "--help"]);
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(help.contains("Exit status: 0 every file read (and converted), 2 bad usage or bad input"), "{help}");
}
