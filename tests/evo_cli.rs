//! `posegauge eval` against evo 1.38's own command line on combinations of options that
//! `../shared/data/evo_reference_results.csv` lacks: `--align_origin`, `-s`, `-as`,
//! `--n_to_align`, `--t_max_diff`, `--t_offset`, `--sync_method interpolation`, RPE in frames > 1,
//! metres, degrees and radians, `--all_pairs`, `--pairs_from_reference`, and the two pose relations
//! posegauge reports (`trans_part`: the `translation_m` sections; `angle_deg`: `rotation_deg`;
//! evo's `full`, `rot_part` and `angle_rad` have no section in posegauge's report and are not
//! compared). Real pairs: TUM fr2/desk and fr1/xyz (also with the files swapped, so that the
//! estimate is the longer trajectory), EuRoC V1_02, KITTI 00 by index, and KITTI 00
//! with its times file (given to evo as TUM files written by evo's own writer; posegauge reads
//! either those files or the KITTI files with `--kitti-times`).
//!
//! evo runs through its own argument parser and `run` function (tests/fixtures/evo_runner.py, the
//! same path as the `evo_ape`/`evo_rpe` entry points, many command lines in one Python process
//! because evo takes a second to start). Each evo command line is mapped flag by flag to
//! `posegauge eval` flags ([`posegauge_args`]); count must be equal, rmse, mean, median, std, min,
//! max and sse within 1e-9 relative or 1e-12 absolute (a NaN fails). Skipped with a message when
//! python3 cannot import evo 1.38; a failure then when `CI=true` (.ci/run installs evo==1.38.0).

mod common;

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const RELATIVE: f64 = 1e-9;
const ABSOLUTE: f64 = 1e-12;

/// Whether posegauge's `a` agrees with evo's `b`: within [`ABSOLUTE`] or [`RELATIVE`]; false on NaN.
fn agrees(a: f64, b: f64) -> bool {
    (a - b).abs() <= ABSOLUTE || common::rel(a, b) <= RELATIVE
}

/// tests/fixtures/evo_runner.py under python3.
fn runner() -> Command {
    let mut cmd = Command::new("python3");
    cmd.arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/evo_runner.py"))
        .env("MPLBACKEND", "Agg")
        .env("PYTHONDONTWRITEBYTECODE", "1");
    cmd
}

/// A real pair as evo reads it (`evo`: subcommand and files) and as posegauge reads it.
struct Pair {
    name: &'static str,
    evo: (&'static str, PathBuf, PathBuf),
    posegauge: Vec<String>,
}

fn pairs(data: &Path, scratch: &common::Scratch) -> Vec<Pair> {
    let evo = data.join("evo");
    let s = |p: &Path| p.display().to_string();
    let tum = |name, r: &str, e: &str| Pair {
        name,
        evo: ("tum", evo.join(r), evo.join(e)),
        posegauge: vec![
            "--ref".into(),
            s(&evo.join(r)),
            "--est".into(),
            s(&evo.join(e)),
            "--format".into(),
            "tum".into(),
        ],
    };
    let (kitti_gt, kitti_est, times) =
        (evo.join("KITTI_00_gt.txt"), evo.join("KITTI_00_ORB.txt"), evo.join("KITTI_00_gt_times.txt"));
    // KITTI with times, for evo: TUM files written by evo's own writer from the same three files.
    let (gt_tum, est_tum) = (scratch.path("KITTI_00_gt.tum"), scratch.path("KITTI_00_ORB.tum"));
    for (kitti, tum) in [(&kitti_gt, &gt_tum), (&kitti_est, &est_tum)] {
        let out = runner().arg("kitti-to-tum").arg(kitti).arg(&times).arg(tum).output().expect("python3");
        assert!(
            out.status.success(),
            "evo could not convert {}: {}",
            kitti.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    vec![
        tum("fr2_desk_ORB", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
        tum("fr1_xyz_rgbdslam", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"),
        // The estimate longer than the reference: evo walks the reference, and with interpolation
        // resamples the estimate.
        tum("fr1_xyz_swapped", "freiburg1_xyz-rgbdslam.txt", "freiburg1_xyz-groundtruth.txt"),
        Pair {
            name: "V102",
            evo: ("euroc", evo.join("V102_groundtruth.csv"), evo.join("V102.txt")),
            posegauge: [
                "--ref",
                &s(&evo.join("V102_groundtruth.csv")),
                "--ref-format",
                "euroc",
                "--est",
                &s(&evo.join("V102.txt")),
                "--est-format",
                "tum",
            ]
            .map(String::from)
            .to_vec(),
        },
        Pair {
            name: "KITTI_00_ORB",
            evo: ("kitti", kitti_gt.clone(), kitti_est.clone()),
            posegauge: ["--ref", &s(&kitti_gt), "--est", &s(&kitti_est), "--format", "kitti"]
                .map(String::from)
                .to_vec(),
        },
        // Both tools read the TUM files evo wrote.
        Pair {
            name: "KITTI_00_ORB_tum",
            evo: ("tum", gt_tum.clone(), est_tum.clone()),
            posegauge: ["--ref", &s(&gt_tum), "--est", &s(&est_tum), "--format", "tum"].map(String::from).to_vec(),
        },
        // posegauge reads the KITTI files with --kitti-times. KITTI's rotation blocks are
        // orthonormal only to about 1e-6 (six printed digits), which evo's TUM files (quaternions)
        // are not, so only cases that do not use the estimate's rotations (APE translation) can
        // agree to 1e-9 on this pair.
        Pair {
            name: "KITTI_00_ORB_times",
            evo: ("tum", gt_tum, est_tum),
            posegauge: [
                "--ref",
                &s(&kitti_gt),
                "--est",
                &s(&kitti_est),
                "--format",
                "kitti",
                "--kitti-times",
                &s(&times),
            ]
            .map(String::from)
            .to_vec(),
        },
    ]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tool {
    Ape,
    Rpe,
}

/// The combinations: (pair, tool, evo flags). Chosen to cover every option of the module doc on
/// more than one pair while evo's run time stays around a minute on two cores.
const CASES: &[(&str, Tool, &str)] = &[
    // APE: alignments, n_to_align, association.
    ("fr2_desk_ORB", Tool::Ape, "--align_origin"),
    ("fr2_desk_ORB", Tool::Ape, "--align_origin -r angle_deg"),
    ("fr2_desk_ORB", Tool::Ape, "-s"),
    ("fr2_desk_ORB", Tool::Ape, "-as --n_to_align 500"),
    ("fr2_desk_ORB", Tool::Ape, "-a --sync_method interpolation"),
    ("fr2_desk_ORB", Tool::Ape, "-a -r angle_deg --sync_method interpolation"),
    ("fr2_desk_ORB", Tool::Ape, "-a --t_max_diff 0.02"),
    ("fr2_desk_ORB", Tool::Ape, "-a --t_offset 0.004 --t_max_diff 0.015"),
    ("fr1_xyz_rgbdslam", Tool::Ape, "-as"),
    ("fr1_xyz_rgbdslam", Tool::Ape, "-s -r angle_deg"),
    ("fr1_xyz_rgbdslam", Tool::Ape, "-a --n_to_align 100"),
    ("fr1_xyz_rgbdslam", Tool::Ape, "-a --t_offset -0.01 --t_max_diff 0.02 --sync_method interpolation"),
    ("fr1_xyz_swapped", Tool::Ape, "-a --sync_method interpolation --t_offset 0.003"),
    ("fr1_xyz_swapped", Tool::Ape, "--align_origin -r angle_deg --sync_method interpolation"),
    ("V102", Tool::Ape, "--align_origin"),
    ("V102", Tool::Ape, "-s"),
    ("V102", Tool::Ape, "-a --sync_method interpolation"),
    ("V102", Tool::Ape, "-as --sync_method interpolation --t_offset 0.003 -r angle_deg"),
    ("KITTI_00_ORB", Tool::Ape, "-s"),
    ("KITTI_00_ORB", Tool::Ape, "--align_origin"),
    ("KITTI_00_ORB", Tool::Ape, "-as --n_to_align 1000 -r angle_deg"),
    ("KITTI_00_ORB_times", Tool::Ape, "-as --sync_method interpolation"),
    ("KITTI_00_ORB_tum", Tool::Ape, "-a -r angle_deg --t_offset 0.05 --t_max_diff 0.06 --sync_method interpolation"),
    ("KITTI_00_ORB_times", Tool::Ape, "-a --t_offset 0.05 --t_max_diff 0.06 --sync_method interpolation"),
    // RPE: delta units, all pairs, pairs from the reference.
    ("fr2_desk_ORB", Tool::Rpe, "--delta 5 --delta_unit f -a"),
    ("fr2_desk_ORB", Tool::Rpe, "--delta 5 --delta_unit f -a -r angle_deg"),
    ("fr2_desk_ORB", Tool::Rpe, "--delta 0.5 --delta_unit m -a"),
    ("fr2_desk_ORB", Tool::Rpe, "--delta 10 --delta_unit d -a -r angle_deg"),
    ("fr2_desk_ORB", Tool::Rpe, "--delta 0.2 --delta_unit r -a"),
    ("fr2_desk_ORB", Tool::Rpe, "--delta 5 --delta_unit f --all_pairs -a"),
    ("fr1_xyz_rgbdslam", Tool::Rpe, "--delta 3 --delta_unit f -as"),
    ("fr1_xyz_rgbdslam", Tool::Rpe, "--delta 0.3 --delta_unit r -s"),
    ("fr1_xyz_rgbdslam", Tool::Rpe, "--delta 20 --delta_unit d --all_pairs -a -r angle_deg"),
    ("fr1_xyz_rgbdslam", Tool::Rpe, "--delta 0.2 --delta_unit m --all_pairs -a"),
    ("fr1_xyz_rgbdslam", Tool::Rpe, "--delta 0.5 --delta_unit m --pairs_from_reference -a"),
    ("fr1_xyz_swapped", Tool::Rpe, "--delta 4 --delta_unit f -a --sync_method interpolation"),
    ("V102", Tool::Rpe, "--delta 0.5 --delta_unit m -a --sync_method interpolation"),
    ("V102", Tool::Rpe, "--delta 2 --delta_unit f --all_pairs -a -r angle_deg --t_offset 0.002"),
    ("KITTI_00_ORB", Tool::Rpe, "--delta 100 --delta_unit m -a"),
    ("KITTI_00_ORB", Tool::Rpe, "--delta 10 --delta_unit f --all_pairs -as"),
    ("KITTI_00_ORB", Tool::Rpe, "--delta 30 --delta_unit d -r angle_deg"),
    (
        "KITTI_00_ORB_tum",
        Tool::Rpe,
        "--delta 0.1 --delta_unit r -a --sync_method interpolation --t_offset 0.05 --t_max_diff 0.06",
    ),
];

/// The `posegauge eval` flags for evo's `flags`, one by one, and the report section evo's pose
/// relation corresponds to.
fn posegauge_args(tool: Tool, flags: &str) -> (Vec<String>, String) {
    let words: Vec<&str> = flags.split_whitespace().collect();
    let mut args: Vec<String> = Vec::new();
    let mut align = "none";
    let mut relation = "translation_m";
    let mut k = 0;
    let value = |k: &mut usize| {
        *k += 1;
        words.get(*k).copied().unwrap_or_else(|| panic!("evo flag {} without a value", words[*k - 1])).to_string()
    };
    while k < words.len() {
        match words[k] {
            "-a" => align = if align == "scale" { "sim3" } else { "se3" },
            "-s" => align = if align == "se3" { "sim3" } else { "scale" },
            "-as" => align = "sim3",
            // evo applies --align_origin only without -a/-s.
            "--align_origin" => {
                if align == "none" {
                    align = "origin";
                }
            }
            "--n_to_align" => args.extend(["--n-to-align".into(), value(&mut k)]),
            "--t_max_diff" => args.extend(["--max-dt".into(), value(&mut k)]),
            "--t_offset" => args.extend(["--t-offset".into(), value(&mut k)]),
            "--sync_method" => {
                let method = match value(&mut k).as_str() {
                    "interpolation" => "interpolate",
                    "nearest_time" => "nearest",
                    other => panic!("sync method {other}"),
                };
                args.extend(["--associate".into(), method.into()]);
            }
            "--delta" => args.extend(["--delta".into(), value(&mut k)]),
            "--delta_unit" => {
                let unit = match value(&mut k).as_str() {
                    "f" => "frames",
                    "m" => "meters",
                    "d" => "degrees",
                    "r" => "radians",
                    other => panic!("delta unit {other}"),
                };
                args.extend(["--delta-unit".into(), unit.into()]);
            }
            "--all_pairs" => args.push("--all-pairs".into()),
            "--pairs_from_reference" => args.push("--pairs-from-reference".into()),
            "-r" | "--pose_relation" => {
                relation = match value(&mut k).as_str() {
                    "trans_part" => "translation_m",
                    "angle_deg" => "rotation_deg",
                    other => panic!("pose relation {other} has no section in posegauge's report"),
                }
            }
            other => panic!("evo flag {other} has no posegauge counterpart here"),
        }
        k += 1;
    }
    args.extend(["--align".into(), align.into()]);
    let section = match tool {
        Tool::Ape => "ape",
        Tool::Rpe => "rpe",
    };
    (args, format!("/{section}/{relation}"))
}

/// evo's statistics and error count for one command line, or its refusal.
type EvoResult = Result<(BTreeMap<String, f64>, u64), String>;

/// Runs every command line through tests/fixtures/evo_runner.py, split over `workers` processes.
fn run_evo(commands: &[(&'static str, Vec<String>)], workers: usize) -> Vec<EvoResult> {
    let chunk = commands.len().div_ceil(workers.max(1)).max(1);
    let children: Vec<_> = commands
        .chunks(chunk)
        .map(|part| {
            let json = serde_json::to_string(&part.iter().map(|(t, a)| (t, a)).collect::<Vec<_>>()).expect("JSON");
            let mut child = runner()
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start python3");
            child.stdin.take().expect("stdin").write_all(json.as_bytes()).expect("write to python3");
            (part.len(), child)
        })
        .collect();
    let mut results = Vec::new();
    for (n, child) in children {
        let out = child.wait_with_output().expect("python3");
        assert!(out.status.success(), "evo_runner.py failed: {}", String::from_utf8_lossy(&out.stderr));
        let lines: Vec<&str> = std::str::from_utf8(&out.stdout).expect("utf-8").lines().collect();
        assert_eq!(lines.len(), n, "evo_runner.py answered {} of {n} command lines", lines.len());
        for line in lines {
            let v: serde_json::Value = serde_json::from_str(line).expect("evo_runner.py JSON");
            results.push(match v.get("error") {
                Some(e) => Err(e.to_string()),
                None => {
                    let stats = v["stats"].as_object().expect("stats");
                    let stats = stats.iter().map(|(k, x)| (k.clone(), x.as_f64().unwrap_or(f64::NAN))).collect();
                    Ok((stats, v["count"].as_u64().expect("count")))
                }
            });
        }
    }
    results
}

#[test]
fn posegauge_eval_agrees_with_the_evo_cli_on_options_the_csv_lacks() {
    let Some(data) = common::shared_data() else { return };
    if !common::evo_available() {
        return;
    }
    let scratch = common::Scratch::new("evo-cli");
    let pairs = pairs(&data, &scratch);
    let pair = |name: &str| pairs.iter().find(|p| p.name == name).unwrap_or_else(|| panic!("pair {name}"));

    // evo command lines, and the posegauge runs they map to (several cases share one run).
    let mut evo_commands = Vec::new();
    let mut runs: Vec<Vec<String>> = Vec::new();
    let mut case_run = Vec::new();
    for &(name, tool, flags) in CASES {
        let p = pair(name);
        let mut argv = vec![p.evo.0.to_string(), p.evo.1.display().to_string(), p.evo.2.display().to_string()];
        argv.extend(flags.split_whitespace().map(String::from));
        evo_commands.push((if tool == Tool::Ape { "ape" } else { "rpe" }, argv));
        let (mut args, section) = posegauge_args(tool, flags);
        let mut full = vec!["eval".to_string()];
        full.extend(p.posegauge.iter().cloned());
        full.append(&mut args);
        full.extend(["--json".into(), "-".into()]);
        let run = runs.iter().position(|r| *r == full).unwrap_or_else(|| {
            runs.push(full);
            runs.len() - 1
        });
        case_run.push((run, section));
    }

    // evo in two Python processes, posegauge on the other threads meanwhile.
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(2, 8);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (evo, reports) = std::thread::scope(|scope| {
        let reports: Vec<_> = (0..workers.saturating_sub(2).max(1))
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(argv) = runs.get(k) else { break mine };
                        mine.push((k, common::posegauge().args(argv).output().expect("run posegauge")));
                    }
                })
            })
            .collect();
        let evo = run_evo(&evo_commands, 2);
        let mut all: Vec<_> = reports.into_iter().flat_map(|h| h.join().expect("posegauge thread")).collect();
        all.sort_by_key(|(k, _)| *k);
        (evo, all)
    });
    let reports: Vec<Result<serde_json::Value, String>> = reports
        .into_iter()
        .map(|(_, out)| {
            if !out.status.success() {
                return Err(format!("exit {:?}: {}", out.status.code(), String::from_utf8_lossy(&out.stderr).trim()));
            }
            let report: serde_json::Value =
                serde_json::from_slice(&out.stdout).map_err(|e| format!("JSON report does not parse: {e}"))?;
            common::compare::checked(&report, "evo_cli report");
            Ok(report)
        })
        .collect();

    let mut failures = Vec::new();
    let mut worst = (0.0f64, String::new());
    for ((&(name, tool, flags), (run, section)), evo) in CASES.iter().zip(&case_run).zip(&evo) {
        let label = format!("{name} evo_{} {flags}", if tool == Tool::Ape { "ape" } else { "rpe" });
        let (evo_stats, evo_count) = match evo {
            Ok(x) => x,
            Err(e) => {
                failures.push(format!("{label}: evo refused it: {e}"));
                continue;
            }
        };
        let report = match &reports[*run] {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{label}: posegauge {}: {e}", runs[*run].join(" ")));
                continue;
            }
        };
        let count = report.pointer(&format!("{section}/count")).and_then(|c| c.as_u64());
        if count != Some(*evo_count) {
            failures.push(format!("{label}: {section}/count {count:?} vs evo {evo_count}"));
        }
        for name in ["rmse", "mean", "median", "std", "min", "max", "sse"] {
            let theirs = evo_stats.get(name).copied().unwrap_or(f64::NAN);
            // A missing or null field reads as NaN, which `agrees` rejects.
            let ours = report.pointer(&format!("{section}/{name}")).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
            let r = if (ours - theirs).abs() <= ABSOLUTE { 0.0 } else { common::rel(ours, theirs) };
            if r.is_nan() || r > worst.0 {
                worst = (r, format!("{label} {name}"));
            }
            if !agrees(ours, theirs) {
                failures.push(format!("{label}: {section}/{name} {ours:.17e} vs evo {theirs:.17e} (rel {r:.1e})"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} comparisons with evo's CLI differ:\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n")
    );
    eprintln!(
        "{} evo command lines ({} posegauge runs) agree within {RELATIVE:e}; worst {:.1e} ({})",
        CASES.len(),
        runs.len(),
        worst.0,
        worst.1
    );
}
