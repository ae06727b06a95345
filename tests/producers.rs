//! The user's own estimator as a producer, in three languages, written only against the
//! documented ways in (WIRE.md): C programs built with `cc` against `publisher/include/posegauge.h`
//! and `libposegauge_publisher`, a C++ program built with `c++` against `posegauge.hpp`, and the
//! Python module `python/posegauge_producer.py` on the official iceoryx2 binding. Each runs as a
//! real process publishing a real pair from `../shared/data` into `posegauge listen`, whose report
//! must equal `posegauge eval` on the same files (METRICS.md section 7). Producers stamping on
//! `CLOCK_MONOTONIC` get `timing.estimator`; bad input through the C API gets codes and
//! messages; a Python producer with a wrong struct gets `doctor`'s explanation from `listen`.

mod common;

use common::compare::{assert_same, eval_report, json, num};
use common::{Scratch, posegauge, python, shared_data, unique_topic, wait_or_kill};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const HANG_GUARD: Duration = Duration::from_secs(300);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Where cargo put `libposegauge_publisher.so` for this test run: beside the test binary
/// (`target/<profile>/deps`), built from the same sources as everything else under test.
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let dir = exe.parent().expect("deps folder").to_path_buf();
    let so = dir.join("libposegauge_publisher.so");
    assert!(
        so.is_file(),
        "libposegauge_publisher.so is not in {} (crate-type cdylib of posegauge-publisher)",
        dir.display()
    );
    // `cargo test --test producers` builds the publisher as a dependency only (an rlib) and leaves
    // an older .so in place; `cargo test --workspace` (CI) builds both. Refuse a stale library.
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let newest_rlib = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libposegauge_publisher-") && n.ends_with(".rlib"))
        })
        .filter_map(|p| modified(&p))
        .max();
    if let (Some(rlib), Some(lib)) = (newest_rlib, modified(&so)) {
        assert!(
            rlib <= lib + Duration::from_secs(5),
            "{} is older than the publisher crate built for this test run: run `cargo test --workspace` or `cargo build -p posegauge-publisher` first",
            so.display()
        );
    }
    dir
}

/// Compiles `tests/producers/<source>` with `cc` (C11) or `c++` (C++17), all warnings as errors,
/// against the header and the shared library; returns the program.
fn build(scratch: &Scratch, source: &str) -> PathBuf {
    let cpp = source.ends_with(".cpp");
    let out = scratch.path(&source.replace('.', "_"));
    let lib = library_dir();
    let result = Command::new(if cpp { "c++" } else { "cc" })
        .arg(if cpp { "-std=c++17" } else { "-std=c11" })
        .args(["-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-pthread", "-I"])
        .arg(repo().join("publisher/include"))
        .arg(repo().join("tests/producers").join(source))
        .arg("-o")
        .arg(&out)
        .arg("-L")
        .arg(&lib)
        .arg("-lposegauge_publisher")
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .output()
        .expect("the C/C++ compiler (cc, c++) runs");
    assert!(result.status.success(), "{source} does not build:\n{}", String::from_utf8_lossy(&result.stderr));
    out
}

fn listen(topic: &str, report: &Path, extra: &[&str]) -> Child {
    posegauge()
        .args(["listen", "--topic", topic, "--quiet", "--idle-timeout", "60"])
        .args(extra)
        .arg("--json")
        .arg(report)
        .stdout(Stdio::null())
        .spawn()
        .expect("listen")
}

/// Runs `producer` (a command publishing `reference` and `estimate` on `topic`) against a
/// listener; asserts both exit 0 and the live report equals eval's; returns the live report.
fn live_equals_batch(name: &str, mut producer: Command, topic: &str, reference: &Path, estimate: &Path) -> Value {
    let scratch = Scratch::new(name);
    let (batch_json, live_json) = (scratch.path("batch.json"), scratch.path("live.json"));
    let mut listener = listen(topic, &live_json, &[]);
    let mut child = producer.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("producer");
    let p = wait_or_kill(&mut child, HANG_GUARD);
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
    }
    let l = wait_or_kill(&mut listener, HANG_GUARD);
    assert!(p.is_some_and(|s| s.success()), "{name}: producer {p:?}:\n{stderr}");
    assert!(l.is_some_and(|s| s.success()), "{name}: listener {l:?}");
    let batch = eval_report(reference, estimate, &batch_json);
    let live = json(&live_json);
    assert_same(name, &batch, &live, false);
    let t = &live["stream"]["transport"];
    assert_eq!(t["complete"], Value::Bool(true), "{name}: {t}");
    for stream in ["reference", "estimate"] {
        assert_eq!(num(&t[stream], "lost") + num(&t[stream], "missed_before_join"), 0.0, "{name}: {stream} {t}");
        assert_eq!(num(&t[stream], "rejected.bad_header"), 0.0, "{name}: {stream}");
    }
    live
}

/// The estimate poses a TUM file holds (lines that are neither blank nor comments).
fn poses_in(path: &Path) -> f64 {
    let text = std::fs::read_to_string(path).expect("trajectory");
    text.lines().filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#')).count() as f64
}

/// `timing.estimator` exists and covers every estimate pose (all stamped on CLOCK_MONOTONIC).
fn assert_estimator_latency(name: &str, live: &Value, estimate: &Path) {
    let e = &live["timing"]["estimator"];
    assert_eq!(e["comparable"], Value::Bool(true), "{name}: timing.estimator {e}");
    assert_eq!(num(e, "count"), poses_in(estimate), "{name}: timing.estimator.count {e}");
    assert!(num(e, "p50") >= 0.0 && num(e, "max") < 5e9, "{name}: estimator latency out of bounds {e}");
}

#[test]
fn c_producers_replay_real_pairs_and_the_live_report_equals_eval() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("c-producer-build");
    let program = build(&scratch, "replay_tum.c");
    let evo = data.join("evo");
    let pairs = [
        ("c_fr1_rgbdslam", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"),
        ("c_fr1_ORB_kf_mono", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt"),
        ("c_fr2_desk_ORB", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
    ];
    for (name, reference, estimate) in pairs {
        let (reference, estimate) = (evo.join(reference), evo.join(estimate));
        let topic = unique_topic(name);
        let mut producer = Command::new(&program);
        producer.arg(&topic).arg(&reference).arg(&estimate).arg("--lossless");
        live_equals_batch(name, producer, &topic, &reference, &estimate);
    }
}

#[test]
fn the_c_api_answers_bad_input_with_codes_and_messages_never_a_crash() {
    let scratch = Scratch::new("c-bad-input");
    let program = build(&scratch, "bad_input.c");
    let out = Command::new(&program).arg(unique_topic("c-bad-input")).output().expect("bad_input runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "bad_input failed ({:?}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    for check in [
        "open with a NULL topic -> NULL",
        "open with topic \"a/b\" -> NULL",
        "NaN position -> PG_ERR_INVALID_ARGUMENT",
        "send after close -> PG_ERR_INVALID_ARGUMENT",
        "send from another thread -> PG_ERR_WRONG_THREAD",
        "stamp going backwards -> PG_ERR_STAMP_ORDER",
    ] {
        assert!(stdout.contains(&format!("ok: {check}")), "bad_input did not check {check:?}:\n{stdout}");
    }
}

#[test]
fn a_cpp_producer_on_the_monotonic_clock_gives_eval_and_the_estimator_latency() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("cpp-producer-build");
    let program = build(&scratch, "replay_tum.cpp");
    let (reference, estimate) =
        (data.join("evo/freiburg1_xyz-groundtruth.txt"), data.join("evo/freiburg1_xyz-rgbdslam.txt"));
    let topic = unique_topic("cpp-monotonic");
    let mut producer = Command::new(&program);
    producer.arg(&topic).arg(&reference).arg(&estimate).args(["--lossless", "--monotonic"]);
    let live = live_equals_batch("cpp_monotonic", producer, &topic, &reference, &estimate);
    assert_estimator_latency("cpp_monotonic", &live, &estimate);
}

#[test]
fn the_python_module_publishes_at_full_speed_and_on_the_monotonic_clock_and_gives_eval() {
    let Some(data) = shared_data() else { return };
    let evo = data.join("evo");
    let script = repo().join("python/replay_tum.py");
    let runs = [
        ("py_fr2_desk_ORB", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", false),
        ("py_fr1_monotonic", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", true),
    ];
    for (name, reference, estimate, monotonic) in runs {
        let Some(mut producer) = python() else { return };
        let (reference, estimate) = (evo.join(reference), evo.join(estimate));
        let topic = unique_topic(name);
        producer
            .arg(&script)
            .args(["--topic", &topic, "--lossless", "--ref"])
            .arg(&reference)
            .arg("--est")
            .arg(&estimate);
        if monotonic {
            producer.arg("--monotonic");
        }
        let live = live_equals_batch(name, producer, &topic, &reference, &estimate);
        if monotonic {
            assert_estimator_latency(name, &live, &estimate);
        }
    }
}

#[test]
fn a_python_producer_with_a_wrong_struct_gets_doctors_explanation_from_listen() {
    let Some(mut producer) = python() else { return };
    let topic = unique_topic("py-wrong-struct");
    let script = repo().join("python/replay_tum.py");
    let mut rogue = producer
        .arg(&script)
        .args(["--topic", &topic, "--wrong-struct"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python producer");
    // Until the rogue's service exists, doctor finds nothing for the topic (exit 3 either way).
    let mut doctor_text = String::new();
    for _ in 0..500 {
        let out = posegauge().args(["doctor", "--topic", &topic]).output().expect("doctor");
        doctor_text = String::from_utf8_lossy(&out.stdout).into_owned();
        if doctor_text.contains("INCOMPATIBLE") {
            assert_eq!(out.status.code(), Some(3), "doctor on an incompatible service:\n{doctor_text}");
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let expected = "payload size is 96 B (posegauge expects 104 B)";
    assert!(doctor_text.contains(expected), "doctor does not explain the wrong struct:\n{doctor_text}");
    assert!(doctor_text.contains("fix: lay the payload out exactly as WIRE.md"), "{doctor_text}");
    let scratch = Scratch::new("py-wrong-struct");
    let report = scratch.path("live.json");
    let out = posegauge()
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "5", "--json"])
        .arg(&report)
        .output()
        .expect("listen");
    let _ = rogue.kill();
    let _ = rogue.wait();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "listen on a wrong struct:\n{stderr}");
    for needle in
        [expected, "fix: lay the payload out exactly as WIRE.md", &format!("posegauge doctor --topic {topic}")]
    {
        assert!(stderr.contains(needle), "listen's error does not say {needle:?}:\n{stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!report.exists(), "a report from a wrong struct");
}

#[test]
fn the_python_module_has_the_wire_constants_and_layouts_of_the_code() {
    use posegauge_shared::wire::{
        self, HealthEvent, MetricsSnapshot, PoseSample, events, flags, health_levels, health_rules, metrics_flags,
    };
    let Some(mut python) = python() else { return };
    let probe = r#"
import ctypes, json, posegauge_producer as p
out = {k: getattr(p, k) for k in dir(p) if k.isupper() and isinstance(getattr(p, k), (int, float, str, tuple))}
for t in (p.PoseSample, p.MetricsSnapshot, p.HealthEvent):
    out[t.__name__] = {"size": ctypes.sizeof(t), "align": ctypes.alignment(t), "type_name": t.type_name(),
                       "fields": [[f, getattr(t, f).offset, getattr(t, f).size] for f, _ in t._fields_]}
print(json.dumps(out))
"#;
    let out = python.args(["-c", probe]).output().expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let py: Value = serde_json::from_slice(&out.stdout).expect("JSON from python");
    let int = |name: &str| py[name].as_i64().unwrap_or_else(|| panic!("python constant {name} missing: {py}"));
    let expected: [(&str, i64); 33] = [
        ("WIRE_VERSION", wire::WIRE_VERSION.into()),
        ("POSE_MAGIC", wire::POSE_MAGIC.into()),
        ("METRICS_MAGIC", wire::METRICS_MAGIC.into()),
        ("HEALTH_MAGIC", wire::HEALTH_MAGIC.into()),
        ("POSE_BUFFER", wire::POSE_BUFFER as i64),
        ("METRICS_BUFFER", wire::METRICS_BUFFER as i64),
        ("HEALTH_BUFFER", wire::HEALTH_BUFFER as i64),
        ("MAX_PUBLISHERS", wire::MAX_PUBLISHERS as i64),
        ("MAX_SUBSCRIBERS", wire::MAX_SUBSCRIBERS as i64),
        ("MAX_NODES", wire::MAX_NODES as i64),
        ("MAX_NOTIFIERS", wire::MAX_NOTIFIERS as i64),
        ("MAX_LISTENERS", wire::MAX_LISTENERS as i64),
        ("MAX_TOPIC_LEN", wire::MAX_TOPIC_LEN as i64),
        ("MAX_STAMP_NS", wire::MAX_STAMP_NS),
        ("FLAG_END_OF_STREAM", flags::END_OF_STREAM.into()),
        ("FLAG_RESET", flags::RESET.into()),
        ("FLAG_HAS_CONFIDENCE", flags::HAS_CONFIDENCE.into()),
        ("FLAG_MONOTONIC_STAMP", flags::MONOTONIC_STAMP.into()),
        ("FLAG_INTERRUPTED", flags::INTERRUPTED.into()),
        ("FLAGS_KNOWN", flags::KNOWN.into()),
        ("METRICS_FINAL", metrics_flags::FINAL.into()),
        ("METRICS_REFERENCE_ENDED", metrics_flags::REFERENCE_ENDED.into()),
        ("METRICS_ESTIMATE_ENDED", metrics_flags::ESTIMATE_ENDED.into()),
        ("EVENT_DATA", events::DATA.as_value() as i64),
        ("EVENT_NOTIFIER_DROPPED", events::NOTIFIER_DROPPED.as_value() as i64),
        ("EVENT_NOTIFIER_DEAD", events::NOTIFIER_DEAD.as_value() as i64),
        ("HEALTH_OK", health_levels::OK.into()),
        ("HEALTH_WARN", health_levels::WARN.into()),
        ("HEALTH_ERROR", health_levels::ERROR.into()),
        ("PoseSample_size", core::mem::size_of::<PoseSample>() as i64),
        ("MetricsSnapshot_size", core::mem::size_of::<MetricsSnapshot>() as i64),
        ("HealthEvent_size", core::mem::size_of::<HealthEvent>() as i64),
        ("PoseSample_align", core::mem::align_of::<PoseSample>() as i64),
    ];
    for (name, value) in expected {
        let got = match name.split_once('_') {
            Some((t, what)) if ["PoseSample", "MetricsSnapshot", "HealthEvent"].contains(&t) => {
                py[t][if what == "size" { "size" } else { "align" }].as_i64().expect("layout")
            }
            _ => int(name),
        };
        assert_eq!(got, value, "python/posegauge_producer.py {name}");
    }
    for (t, align) in [
        ("MetricsSnapshot", core::mem::align_of::<MetricsSnapshot>()),
        ("HealthEvent", core::mem::align_of::<HealthEvent>()),
    ] {
        assert_eq!(py[t]["align"].as_u64(), Some(align as u64), "python/posegauge_producer.py {t} alignment");
    }
    assert_eq!(py["VERSION_ATTRIBUTE"], wire::VERSION_ATTRIBUTE);
    assert_eq!(py["MAX_POSITION_M"].as_f64(), Some(wire::MAX_POSITION_M));
    assert_eq!(py["PoseSample"]["type_name"], "posegauge::PoseSample");
    assert_eq!(py["MetricsSnapshot"]["type_name"], "posegauge::MetricsSnapshot");
    assert_eq!(py["HealthEvent"]["type_name"], "posegauge::HealthEvent");
    // Names by id / by value, as wire.rs spells them.
    let strings = |name: &str| -> Vec<String> {
        py[name]
            .as_array()
            .unwrap_or_else(|| panic!("python constant {name} missing or not a tuple: {py}"))
            .iter()
            .map(|v| v.as_str().unwrap_or_default().to_string())
            .collect()
    };
    assert_eq!(strings("HEALTH_RULES"), health_rules::NAMES, "python/posegauge_producer.py HEALTH_RULES");
    let levels = [health_levels::OK, health_levels::WARN, health_levels::ERROR].map(health_levels::name);
    assert_eq!(strings("HEALTH_LEVELS"), levels, "python/posegauge_producer.py HEALTH_LEVELS");

    let py_fields = |t: &str| -> Vec<(String, usize, usize)> {
        py[t]["fields"]
            .as_array()
            .expect("fields")
            .iter()
            .map(|f| {
                (
                    f[0].as_str().unwrap_or_default().to_string(),
                    f[1].as_u64().unwrap_or(0) as usize,
                    f[2].as_u64().unwrap_or(0) as usize,
                )
            })
            .collect()
    };
    let owned = |fields: &[(&str, usize, usize)]| -> Vec<(String, usize, usize)> {
        fields.iter().map(|(n, o, s)| (n.to_string(), *o, *s)).collect()
    };
    // Field by field: name, offset and size as the Rust struct lays them out.
    let pose_fields = [
        ("magic", core::mem::offset_of!(PoseSample, magic), 4),
        ("version", core::mem::offset_of!(PoseSample, version), 4),
        ("flags", core::mem::offset_of!(PoseSample, flags), 4),
        ("reserved", core::mem::offset_of!(PoseSample, reserved), 4),
        ("sequence", core::mem::offset_of!(PoseSample, sequence), 8),
        ("stamp_ns", core::mem::offset_of!(PoseSample, stamp_ns), 8),
        ("publish_ns", core::mem::offset_of!(PoseSample, publish_ns), 8),
        ("position", core::mem::offset_of!(PoseSample, position), 24),
        ("orientation_xyzw", core::mem::offset_of!(PoseSample, orientation_xyzw), 32),
        ("confidence", core::mem::offset_of!(PoseSample, confidence), 8),
    ];
    assert_eq!(
        py_fields("PoseSample"),
        owned(&pose_fields),
        "PoseSample in python/posegauge_producer.py vs shared/src/wire.rs"
    );
    let health_fields = [
        ("magic", core::mem::offset_of!(HealthEvent, magic), 4),
        ("version", core::mem::offset_of!(HealthEvent, version), 4),
        ("rule", core::mem::offset_of!(HealthEvent, rule), 4),
        ("level", core::mem::offset_of!(HealthEvent, level), 4),
        ("previous_level", core::mem::offset_of!(HealthEvent, previous_level), 4),
        ("reserved", core::mem::offset_of!(HealthEvent, reserved), 4),
        ("sequence", core::mem::offset_of!(HealthEvent, sequence), 8),
        ("stamp_ns", core::mem::offset_of!(HealthEvent, stamp_ns), 8),
        ("raised_ns", core::mem::offset_of!(HealthEvent, raised_ns), 8),
        ("value", core::mem::offset_of!(HealthEvent, value), 8),
        ("threshold", core::mem::offset_of!(HealthEvent, threshold), 8),
    ];
    assert_eq!(
        py_fields("HealthEvent"),
        owned(&health_fields),
        "HealthEvent in python/posegauge_producer.py vs shared/src/wire.rs"
    );
    // MetricsSnapshot: the version 1 fields by name, in order (ctypes lays them out as Rust does,
    // which the offset of the first version 2 field checks as a block); the fields version 2
    // added, in order, each at the Rust offset.
    let metrics_v2 = [
        ("window_ns", core::mem::offset_of!(MetricsSnapshot, window_ns), 8),
        ("win_drift_translation_m_per_s", core::mem::offset_of!(MetricsSnapshot, win_drift_translation_m_per_s), 8),
        ("win_drift_rotation_deg_per_s", core::mem::offset_of!(MetricsSnapshot, win_drift_rotation_deg_per_s), 8),
        (
            "win_velocity_error_median_m_per_s",
            core::mem::offset_of!(MetricsSnapshot, win_velocity_error_median_m_per_s),
            8,
        ),
        (
            "win_angular_velocity_error_median_deg_per_s",
            core::mem::offset_of!(MetricsSnapshot, win_angular_velocity_error_median_deg_per_s),
            8,
        ),
        ("win_r_p", core::mem::offset_of!(MetricsSnapshot, win_r_p), 8),
        ("win_r_r", core::mem::offset_of!(MetricsSnapshot, win_r_r), 8),
        ("win_estimate_rate_hz", core::mem::offset_of!(MetricsSnapshot, win_estimate_rate_hz), 8),
        ("win_longest_estimate_gap_s", core::mem::offset_of!(MetricsSnapshot, win_longest_estimate_gap_s), 8),
        ("win_latency_p99_ns", core::mem::offset_of!(MetricsSnapshot, win_latency_p99_ns), 8),
        ("confidence_last", core::mem::offset_of!(MetricsSnapshot, confidence_last), 8),
        ("win_confidence_min", core::mem::offset_of!(MetricsSnapshot, win_confidence_min), 8),
        ("health_level", core::mem::offset_of!(MetricsSnapshot, health_level), 4),
        ("health_active", core::mem::offset_of!(MetricsSnapshot, health_active), 4),
    ];
    let metrics_v1 = [
        "magic",
        "version",
        "flags",
        "reserved",
        "sequence",
        "estimate_received",
        "reference_received",
        "estimate_lost",
        "reference_lost",
        "rejected",
        "matched",
        "reference_knots",
        "matched_knots",
        "last_estimate_stamp_ns",
        "ate_rmse_m",
        "rpe_translation_rmse_m",
        "rpe_rotation_rmse_deg",
        "r_p",
        "r_r",
        "latency_p50_ns",
        "latency_p99_ns",
    ];
    let metrics = py_fields("MetricsSnapshot");
    let first_new = metrics.iter().position(|f| f.0 == "window_ns").expect("MetricsSnapshot.window_ns in python");
    assert_eq!(
        metrics[..first_new].iter().map(|f| f.0.as_str()).collect::<Vec<_>>(),
        metrics_v1,
        "MetricsSnapshot (version 1 fields) in python/posegauge_producer.py vs shared/src/wire.rs"
    );
    assert_eq!(
        metrics[first_new..].to_vec(),
        owned(&metrics_v2),
        "MetricsSnapshot (version 2 fields) in python/posegauge_producer.py vs shared/src/wire.rs"
    );
    assert_eq!(
        metrics.iter().map(|f| f.2).sum::<usize>(),
        core::mem::size_of::<MetricsSnapshot>(),
        "MetricsSnapshot in python/posegauge_producer.py has padding or missing fields"
    );
}

/// WIRE.md's hardware-in-the-loop recipe: `posegauge publish --ref gt --rate X` replays only the
/// reference in real time (here 3× to keep the test short) while the estimator under test, a C
/// program, publishes only the estimate at the same pace; the report equals eval's.
#[test]
fn hardware_in_the_loop_reference_replay_plus_the_estimator_under_test_gives_eval() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("hil-build");
    let program = build(&scratch, "replay_tum.c");
    let (reference, estimate) =
        (data.join("evo/freiburg1_xyz-groundtruth.txt"), data.join("evo/freiburg1_xyz-rgbdslam.txt"));
    let text = std::fs::read_to_string(&reference).expect("reference");
    let t0 = text
        .lines()
        .find(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .and_then(|l| l.split_whitespace().next())
        .expect("first stamp");
    let topic = unique_topic("hil");
    let mut replay = posegauge()
        .args(["publish", "--topic", &topic, "--rate", "3", "--lossless", "--ref"])
        .arg(&reference)
        .stderr(Stdio::null())
        .spawn()
        .expect("publish --ref");
    let mut estimator = Command::new(&program);
    estimator.arg(&topic).arg("-").arg(&estimate).args(["--lossless", "--rate", "3", "--t0", t0]);
    live_equals_batch("hil", estimator, &topic, &reference, &estimate);
    let r = wait_or_kill(&mut replay, HANG_GUARD);
    assert!(r.is_some_and(|s| s.success()), "the reference replay {r:?}");
}
