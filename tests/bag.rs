//! ROS 2 bags written by tools not written here read as the trajectories they hold: the Python
//! `rosbags` package (rosbag2 folders, MCAP storage, plain and zstd chunks, big-endian CDR, a
//! split bag) and Foxglove's `mcap` + `mcap-ros2-support` packages (lz4 chunks with CRCs, their
//! own CDR encoder), all through `tests/fixtures/write_bags.py`. Each bag holds the evo fr2_desk
//! trajectories (ground truth and ORB-SLAM), and `posegauge eval` on a bag must give the report of
//! `posegauge eval` on the same rows as TUM text, field for field. Bad bags exit 2 naming the
//! file, topic and message. A replay straight from a bag (`publish`) gives eval's counts live.
//!
//! Needs `python3` with `rosbags`, `mcap` and `mcap-ros2-support` (`.ci/run` installs them):
//! without them the tests say so and pass, except under `CI=true`, where they fail.

mod common;

use common::{Scratch, posegauge, shared_data, unique_topic, wait_or_kill};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

const HANG_GUARD: Duration = Duration::from_secs(300);

/// Removes the fixture folder when the test binary exits.
extern "C" fn remove_fixtures() {
    if let Some(Some(dir)) = FIXTURES.get() {
        let _ = std::fs::remove_dir_all(dir);
    }
}

static FIXTURES: OnceLock<Option<PathBuf>> = OnceLock::new();

/// The folder the fixture script wrote (once per test binary), or `None` when Python or its
/// packages are missing outside CI.
fn fixtures() -> Option<&'static Path> {
    FIXTURES.get_or_init(write_fixtures).as_deref()
}

fn write_fixtures() -> Option<PathBuf> {
    let data = shared_data()?;
    let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let probe = Command::new("python3").args(["-c", "import rosbags, mcap, mcap_ros2"]).output();
    if !probe.as_ref().is_ok_and(|o| o.status.success()) {
        let why = match &probe {
            Ok(o) => String::from_utf8_lossy(&o.stderr).trim().to_owned(),
            Err(e) => format!("python3: {e}"),
        };
        assert!(
            !in_ci,
            "CI=true but the bag fixtures cannot be written (pip install rosbags mcap mcap-ros2-support): {why}"
        );
        eprintln!("skipping: python3 with rosbags, mcap and mcap-ros2-support is needed for the bag fixtures ({why})");
        return None;
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("bag-fixtures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/write_bags.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&dir)
        .arg(data.join("evo/fr2_desk_groundtruth.txt"))
        .arg(data.join("evo/fr2_desk_ORB.txt"))
        .output()
        .expect("run python3");
    assert!(out.status.success(), "{} failed:\n{}", script.display(), String::from_utf8_lossy(&out.stderr));
    // SAFETY: `remove_fixtures` is a plain function that only reads a set `OnceLock`; atexit
    // keeps the pointer for the life of the process.
    unsafe {
        libc::atexit(remove_fixtures);
    }
    Some(dir)
}

/// `posegauge eval ARGS --json -`: the report, or the exit status and stderr on failure.
fn eval(dir: &Path, args: &[&str]) -> Result<Value, (Option<i32>, String)> {
    let out = posegauge().current_dir(dir).arg("eval").args(args).args(["--json", "-"]).output().expect("eval");
    if !out.status.success() {
        return Err((out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned()));
    }
    Ok(common::compare::parse(&String::from_utf8_lossy(&out.stdout), "bag report"))
}

/// The report without its `run` section, which names the sources (a bag path is not a TUM path).
fn report(dir: &Path, args: &[&str]) -> Value {
    let mut report = eval(dir, args).unwrap_or_else(|(code, stderr)| panic!("eval {args:?} exited {code:?}: {stderr}"));
    assert!(report["run"]["method"].is_string(), "{args:?}: the report names its run");
    if let Some(map) = report.as_object_mut() {
        map.remove("run");
    }
    report
}

/// The stderr of an eval that must exit 2.
fn refused(dir: &Path, args: &[&str]) -> String {
    match eval(dir, args) {
        Ok(_) => panic!("eval {args:?} succeeded"),
        Err((code, stderr)) => {
            assert_eq!(code, Some(2), "eval {args:?}: {stderr}");
            stderr
        }
    }
}

fn bag_pair<'a>(reference: &'a str, ref_topic: &'a str, estimate: &'a str, est_topic: &'a str) -> Vec<&'a str> {
    vec!["--ref", reference, "--ref-topic", ref_topic, "--est", estimate, "--est-topic", est_topic]
}

#[test]
fn every_message_type_in_a_bag_gives_the_report_of_the_same_tum_file() {
    let Some(dir) = fixtures() else { return };
    let tum = report(dir, &["--ref", "gt.txt", "--est", "est.txt"]);
    assert!(tum["association"]["matched"].as_u64().is_some_and(|n| n > 2000), "{}", tum["association"]);
    let cases = [
        // Every type; the reference from the folder, the estimate from its .mcap file.
        ("Odometry", bag_pair("types", "/gt/odom", "types/types.mcap", "/est/odom")),
        ("PoseStamped", bag_pair("types", "/gt/pose", "types/types.mcap", "/est/pose")),
        ("PoseWithCovarianceStamped", bag_pair("types", "/gt/cov", "types/types.mcap", "/est/cov")),
        ("TransformStamped", bag_pair("types", "/gt/transform", "types/types.mcap", "/est/transform")),
        ("zstd chunks and a 12-file split bag", bag_pair("zstd", "/gt/odom", "split", "/est/odom")),
        ("big-endian CDR", bag_pair("big_endian", "/gt/pose", "big_endian", "/est/pose")),
        ("mcap package, lz4 chunks", bag_pair("mcap_lz4.mcap", "/gt", "mcap_lz4.mcap", "/odom")),
    ];
    for (name, args) in &cases {
        assert_eq!(report(dir, args), tum, "{name}: the bag's report differs from the TUM file's");
    }
}

#[test]
fn a_folder_and_its_mcap_file_read_the_same() {
    let Some(dir) = fixtures() else { return };
    let folder = report(dir, &bag_pair("zstd", "/gt/odom", "zstd", "/est/odom"));
    let file = report(dir, &bag_pair("zstd/zstd.mcap", "/gt/odom", "zstd/zstd.mcap", "/est/odom"));
    assert_eq!(folder, file);
}

#[test]
fn a_tf_transform_is_selected_by_its_frames_among_other_transforms() {
    let Some(dir) = fixtures() else { return };
    let tum = report(dir, &["--ref", "gt.txt", "--est", "est.txt"]);
    // Frame names with '/' and '.': `map.robot1/base.link` also splits as `map.robot1/base` + `link`.
    let mut tf = report(dir, &bag_pair("types", "/tf:world.gt_body", "types", "/tf:map.robot1/base.link"));
    // Poses of a /tf topic are numbered by /tf message, which interleaves both trajectories, so
    // only the duplicate-stamp line numbers differ from the TUM file's: count them, then compare.
    for side in ["reference", "estimate"] {
        let bag_pairs = tf["input"][side]["duplicate_stamps"].take();
        let tum_pairs = &tum["input"][side]["duplicate_stamps"];
        assert_eq!(bag_pairs.as_array().map(Vec::len), tum_pairs.as_array().map(Vec::len), "{side}");
        tf["input"][side]["duplicate_stamps"] = tum_pairs.clone();
    }
    assert_eq!(tf, tum);

    let e = refused(dir, &["--ref", "types", "--ref-topic", "/tf:a.b.c", "--est", "est.txt"]);
    assert!(e.contains("types: topic /tf:a.b.c: a.b.c is ambiguous") && e.contains("a -> b.c, a.b -> c"), "{e}");
    let e = refused(dir, &["--ref", "types", "--ref-topic", "/tf:world.camera", "--est", "est.txt"]);
    assert!(e.contains("no transform world.camera on the topic") && e.contains("odom -> camera"), "{e}");
    let e = refused(dir, &["--ref", "types", "--ref-topic", "/tf", "--est", "est.txt"]);
    assert!(e.contains("name the transform to follow as TOPIC:PARENT.CHILD"), "{e}");
    assert!(e.contains("map -> robot1/base.link") && e.contains("world -> gt_body"), "{e}");
}

#[test]
fn log_time_stamps_give_the_report_of_the_tum_file_with_log_times() {
    let Some(dir) = fixtures() else { return };
    let tum = report(dir, &["--ref", "gt_log.txt", "--est", "est_log.txt"]);
    let mut args = bag_pair("types", "/gt/odom", "types", "/est/pose");
    args.extend(["--bag-stamps", "log"]);
    assert_eq!(report(dir, &args), tum);
    let header = report(dir, &bag_pair("types", "/gt/odom", "types", "/est/pose"));
    assert_ne!(header["ape"], tum["ape"], "log times must give another association: no test");
}

#[test]
fn bad_bags_exit_2_naming_the_file_topic_and_message() {
    let Some(dir) = fixtures() else { return };
    let scratch = Scratch::new("bag-truncated");
    let whole = std::fs::read(dir.join("zstd/zstd.mcap")).expect("read the zstd bag");
    let cut = scratch.path("cut.mcap");
    std::fs::write(&cut, &whole[..whole.len() / 2]).expect("write the cut bag");
    let cut = cut.display().to_string();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["--ref", "types", "--est", "est.txt"],
            vec!["types: is a ROS 2 bag: give --ref-topic/--est-topic; topics: /camera/image (sensor_msgs/msg/Image)"],
        ),
        (
            vec!["--ref", "types", "--ref-topic", "/gt", "--est", "est.txt"],
            vec!["types: topic /gt: no such topic in the bag; topics:", "/gt/odom (nav_msgs/msg/Odometry)"],
        ),
        (
            vec!["--ref", "types", "--ref-topic", "/camera/image", "--est", "est.txt"],
            vec!["types/types.mcap: topic /camera/image message 1", "type sensor_msgs/msg/Image is not supported"],
        ),
        (
            vec!["--ref", &cut, "--ref-topic", "/gt/odom", "--est", "est.txt"],
            vec!["cut.mcap: topic /gt/odom message ", "cannot read the MCAP data after this message", "mcap recover"],
        ),
        (
            vec!["--ref", "sqlite", "--ref-topic", "/gt/pose", "--est", "est.txt"],
            vec!["sqlite: this rosbag2 folder uses sqlite3 storage (.db3): only MCAP storage", "ros2 bag convert"],
        ),
        (
            vec!["--ref", "message_zstd", "--ref-topic", "/gt/pose", "--est", "est.txt"],
            vec!["message_zstd.mcap: topic /gt/pose message 1 (log time ", "zstd-compressed"],
        ),
        (
            vec!["--ref", "gt.txt", "--ref-topic", "/gt/odom", "--est", "est.txt"],
            vec!["gt.txt: a topic (/gt/odom) applies to ROS 2 bags only"],
        ),
        (
            vec!["--ref", "types", "--ref-topic", "/gt/odom:world.body", "--est", "est.txt"],
            vec!["selects a transform of a tf2_msgs/msg/TFMessage topic, and this topic is nav_msgs/msg/Odometry"],
        ),
        (
            vec!["--ref", "bad", "--ref-topic", "/unsorted", "--est", "est.txt"],
            vec!["bad/bad.mcap: topic /unsorted message 4 (log time ", "on message 3 (expected non-decreasing stamps"],
        ),
        (
            vec!["--ref", "bad", "--ref-topic", "/nan", "--est", "est.txt"],
            vec!["bad/bad.mcap: topic /nan message 4 (log time ", "pose.position.x is NaN (expected a finite number)"],
        ),
        (
            vec!["--ref", "bad", "--ref-topic", "/zero_quaternion", "--est", "est.txt"],
            vec!["topic /zero_quaternion message 4 ", "quaternion norm 0e0 has no rotation"],
        ),
        (
            vec!["--ref", "bad", "--ref-topic", "/bad_nanosec", "--est", "est.txt"],
            vec!["topic /bad_nanosec message 4 ", "header.stamp.nanosec is 1000000000 (expected below 1000000000)"],
        ),
        (
            vec!["--ref", "types", "--ref-topic", "/gt/odom", "--format", "tum", "--est", "est.txt"],
            vec!["types: the text format tum was given, but this is a ROS 2 bag"],
        ),
    ];
    for (args, expected) in &cases {
        let stderr = refused(dir, args);
        for text in expected {
            assert!(stderr.contains(text), "eval {args:?}: stderr lacks {text:?}:\n{stderr}");
        }
    }
    // The unsorted topic is accepted, and sorted, on request.
    let args = ["--ref", "gt.txt", "--est", "bad", "--est-topic", "/unsorted", "--sort", "--align", "none"];
    let sorted = report(dir, &args);
    assert_eq!(sorted["input"]["estimate"]["sorted"], Value::Bool(true));
    assert_eq!(sorted["association"]["matched"], 6);
}

#[test]
fn a_replay_straight_from_a_bag_gives_the_counts_of_eval() {
    let Some(dir) = fixtures() else { return };
    let args = bag_pair("zstd", "/gt/odom", "zstd", "/est/odom");
    let batch = report(dir, &args);
    let scratch = Scratch::new("bag-live");
    let live_json = scratch.path("live.json");
    let topic = unique_topic("bag-replay");
    let mut listener = posegauge()
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "60", "--json"])
        .arg(&live_json)
        .stdout(Stdio::null())
        .spawn()
        .expect("listen");
    let mut publisher = posegauge()
        .current_dir(dir)
        .args(["publish", "--topic", &topic, "--max", "--lossless"])
        .args(&args)
        .stderr(Stdio::null())
        .spawn()
        .expect("publish");
    let p = wait_or_kill(&mut publisher, HANG_GUARD);
    let l = wait_or_kill(&mut listener, HANG_GUARD);
    assert!(p.is_some_and(|s| s.success()), "publisher {p:?}");
    assert!(l.is_some_and(|s| s.success()), "listener {l:?}");
    let text = std::fs::read_to_string(&live_json).expect("live report");
    let live: Value = common::compare::parse(&text, "live bag report");
    for key in [
        "association.matched",
        "ape.translation_m.count",
        "rpe.translation_m.count",
        "robustness.reference_samples",
        "robustness.matched_samples",
    ] {
        let get = |v: &Value| key.split('.').fold(v, |v, k| &v[k]).as_f64();
        assert!(get(&batch).is_some(), "{key} missing in the batch report");
        assert_eq!(get(&live), get(&batch), "{key}");
    }
    assert_eq!(live["stream"]["transport"]["complete"], Value::Bool(true));
}
