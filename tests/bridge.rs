//! Across hosts (issue 16), end to end on real processes: every "host" is its own iceoryx2 domain
//! (`common::domain`: a working folder whose `config/iceoryx2.toml` has a prefix of its own, so
//! no service of one is visible in another), and the only path between them is `posegauge bridge
//! export` on the robot and `posegauge bridge import` on the station, over Zenoh on 127.0.0.1 TCP.
//!
//! 1. A real pair published on the robot, evaluated by `listen` on the station: the report equals
//!    `posegauge eval` on the same files (METRICS.md section 7), with nothing lost.
//! 2. Two robots into one station (one import, a topic glob), evaluated side by side.
//! 3. The robot bridge SIGKILLed mid-stream, or frozen (a silent link): the station's `listen`
//!    exits 3 with a partial report (`publisher_died`); with `--await-reconnect` a restarted
//!    bridge lets it go on. A slow station never blocks the robot, and counts what it lost.
//! 4. Bytes on the link that are not a sample: the import rejects and counts them; samples with
//!    bad numbers reach the evaluator, which rejects them by reason as it does locally.
#![cfg(feature = "bridge")]

mod common;

use common::compare::{assert_same, eval_report, json};
use common::domain::{Domain, Proc};
use common::{shared_data, unique_topic};
use serde_json::Value;
use std::process::ExitStatus;
use std::time::{Duration, Instant};

/// Longest any process of these tests may run before it is killed as hung.
const HANG_GUARD: Duration = Duration::from_secs(180);
/// How long a process gets to react to a fault (the station declares a killed bridge gone when
/// its TCP session closes, a silent link after the 2 s lease).
const REACT_GUARD: Duration = Duration::from_secs(30);

/// A TCP port on 127.0.0.1 that was free a moment ago.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

fn code(status: Option<ExitStatus>) -> Option<i32> {
    status.and_then(|s| s.code())
}

fn import(station: &Domain, name: &str, topics: &[&str], port: u16, extra: &[&str]) -> Proc {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut args = vec!["bridge", "import", "--listen", &endpoint];
    for t in topics {
        args.extend(["--topic", t]);
    }
    args.extend_from_slice(extra);
    station.start(name, &args)
}

fn export(robot: &Domain, name: &str, topic: &str, port: u16, extra: &[&str]) -> Proc {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut args = vec!["bridge", "export", "--topic", topic, "--connect", &endpoint];
    args.extend_from_slice(extra);
    robot.start(name, &args)
}

/// A robot and a station (two domains), a topic, and the two bridges between them on a free port.
struct Bridged {
    robot: Domain,
    station: Domain,
    topic: String,
    port: u16,
    importer: Proc,
    exporter: Proc,
}

fn bridged(name: &str, import_extra: &[&str], export_extra: &[&str]) -> Bridged {
    let (robot, station) = (Domain::new(&format!("{name}-robot")), Domain::new(&format!("{name}-station")));
    let topic = unique_topic(name);
    let port = free_port();
    let importer = import(&station, "import", &[&topic], port, import_extra);
    let exporter = export(&robot, "export", &topic, port, export_extra);
    Bridged { robot, station, topic, port, importer, exporter }
}

/// Stops a bridge as a user would (SIGINT) and checks that it stopped cleanly.
fn stop(mut bridge: Proc) {
    bridge.signal(libc::SIGINT);
    let status = bridge.wait(REACT_GUARD);
    assert_eq!(code(status), Some(0), "{} did not stop cleanly on SIGINT: {}", bridge.what, bridge.stderr());
}

/// The station's report equals eval's, every sample crossed, nothing was lost.
fn assert_bridged(name: &str, batch: &Value, live: &Value) {
    assert_same(name, batch, live, false);
    let t = &live["stream"]["transport"];
    assert_eq!(t["complete"], Value::Bool(true), "{name}: {t}");
    for stream in ["reference", "estimate"] {
        assert_eq!(t[stream]["lost"], 0, "{name}: {stream} samples lost across the bridge");
        assert_eq!(t[stream]["missed_before_join"], 0, "{name}: {stream} samples missed");
    }
}

#[test]
fn a_real_pair_through_two_bridges_gives_the_batch_report_on_the_station() {
    let Some(data) = shared_data() else { return };
    let evo = data.join("evo");
    let pairs = [
        ("fr1_rgbdslam", evo.join("freiburg1_xyz-groundtruth.txt"), evo.join("freiburg1_xyz-rgbdslam.txt")),
        ("V102_euroc", evo.join("V102_groundtruth.csv"), evo.join("V102.txt")),
    ];
    let Bridged { robot, station, topic, importer, exporter, .. } =
        bridged("bridge-pair", &["--lossless"], &["--lossless", "--return-health"]);
    // The same bridges carry one run after the other: each new evaluator is found again.
    for (name, reference, estimate) in &pairs {
        let (mut listen, live_json) = station.listen(&topic, &format!("listen-{name}"), &["--idle-timeout", "60"]);
        let mut publish = robot.publish(
            &topic,
            &format!("publish-{name}"),
            &[
                "--max",
                "--lossless",
                "--ref",
                &reference.display().to_string(),
                "--est",
                &estimate.display().to_string(),
            ],
        );
        let p = publish.wait(HANG_GUARD);
        let l = listen.wait(HANG_GUARD);
        assert_eq!(code(l), Some(0), "{name}: station listen: {}", listen.stderr());
        // --return-health: the station's final snapshot came back, so the robot's producer saw
        // its end of stream taken.
        assert_eq!(code(p), Some(0), "{name}: robot publish: {}", publish.stderr());
        assert!(publish.stderr().contains("evaluator confirmed end of stream"), "{name}: {}", publish.stderr());
        let batch = eval_report(reference, estimate, &station.path(&format!("batch-{name}.json")));
        let live = json(&live_json);
        assert_bridged(name, &batch, &live);
        // The link's own latency, on no mixed clocks: every sample measured, with the bound.
        let link = &live["timing"]["link"];
        let received = |s: &str| live["stream"]["transport"][s]["received"].as_u64().unwrap_or(0);
        assert!(
            link["count"].as_u64().is_some_and(|n| n > 0 && n <= received("reference") + received("estimate") + 2),
            "{name}: {link}"
        );
        assert!(link["p50"].as_u64().is_some(), "{name}: {link}");
        assert!(link["note"].as_str().is_some_and(|n| n.contains("round trip")), "{name}: {link}");
    }
    stop(exporter);
    stop(importer);
    robot.assert_clean("robot, after the bridge stopped");
    station.assert_clean("station, after the bridge stopped");
}

#[test]
fn two_robots_into_one_station_are_evaluated_side_by_side() {
    let Some(data) = shared_data() else { return };
    let evo = data.join("evo");
    let reference = evo.join("freiburg1_xyz-groundtruth.txt");
    let estimates = [evo.join("freiburg1_xyz-rgbdslam.txt"), evo.join("freiburg1_xyz-rgbdslam_drift.txt")];
    let station = Domain::new("bridge-fleet-station");
    let robots = [Domain::new("bridge-fleet-robot-a"), Domain::new("bridge-fleet-robot-b")];
    let fleet = unique_topic("fleet");
    let topics = [format!("{fleet}-a"), format!("{fleet}-b")];
    let port = free_port();
    let pattern = format!("{fleet}-*");
    let importer = import(&station, "import", &[&pattern], port, &["--lossless"]);
    let exporters: Vec<Proc> = robots
        .iter()
        .zip(&topics)
        .map(|(robot, topic)| export(robot, "export", topic, port, &["--lossless", "--return-health"]))
        .collect();
    let listens: Vec<_> = topics
        .iter()
        .map(|topic| station.listen(topic, &format!("listen-{topic}"), &["--idle-timeout", "60"]))
        .collect();
    let publishes: Vec<Proc> = robots
        .iter()
        .zip(&topics)
        .zip(&estimates)
        .map(|((robot, topic), estimate)| {
            let (r, e) = (reference.display().to_string(), estimate.display().to_string());
            robot.publish(topic, "publish", &["--max", "--lossless", "--ref", &r, "--est", &e])
        })
        .collect();
    for (k, ((mut publish, (mut listen, live_json)), estimate)) in
        publishes.into_iter().zip(listens).zip(&estimates).enumerate()
    {
        let p = publish.wait(HANG_GUARD);
        let l = listen.wait(HANG_GUARD);
        assert_eq!(code(l), Some(0), "robot {k}: station listen: {}", listen.stderr());
        assert_eq!(code(p), Some(0), "robot {k}: publish: {}", publish.stderr());
        let batch = eval_report(&reference, estimate, &station.path(&format!("batch-{k}.json")));
        let live = json(&live_json);
        assert_eq!(live["stream"]["transport"]["topic"], topics[k].as_str());
        assert_bridged(&format!("robot {k}"), &batch, &live);
    }
    for e in exporters {
        stop(e);
    }
    stop(importer);
    station.assert_clean("station");
    for r in &robots {
        r.assert_clean("robot");
    }
}

/// A paced stream long enough to be cut: 60 s of the corridor scenario at real time.
const PACED_LONG: [&str; 6] = ["--scenario", "corridor", "--duration", "60", "--rate", "1"];

#[test]
fn a_robot_bridge_killed_mid_stream_ends_the_station_stream_as_publisher_died() {
    let Bridged { robot, station, topic, importer, exporter, .. } = bridged("bridge-kill", &[], &[]);
    let (mut listen, live_json) = station.listen(&topic, "listen", &[]);
    let _publish = robot.publish(&topic, "publish", &PACED_LONG);
    // Until samples cross: the report must be partial, not empty.
    wait_for(&station, &topic, Duration::from_secs(60));
    exporter.signal(libc::SIGKILL);
    let killed = Instant::now();
    let l = listen.wait(REACT_GUARD);
    eprintln!("station listen ended {:.3} s after the robot bridge was killed", killed.elapsed().as_secs_f64());
    assert_eq!(code(l), Some(3), "station listen must exit 3 (None: the hang guard killed it): {}", listen.stderr());
    let live = json(&live_json);
    let t = &live["stream"]["transport"];
    assert_eq!(t["end_reason"], "publisher_died", "{t}");
    assert_eq!(t["complete"], Value::Bool(false));
    assert!(t["reference"]["received"].as_u64().is_some_and(|n| n > 0), "{t}");
    assert!(listen.stderr().is_empty() || !listen.stderr().contains("panicked"));
    stop(importer);
    station.assert_clean("station, after the import stopped");
}

#[test]
fn a_silent_link_ends_the_station_stream_within_the_lease() {
    // SIGSTOP freezes the robot bridge with its TCP connection open: no data, no keep-alive, the
    // case of a link that drops without either process dying.
    let Bridged { robot, station, topic, importer, exporter, .. } = bridged("bridge-silent", &[], &[]);
    let (mut listen, live_json) = station.listen(&topic, "listen", &[]);
    let _publish = robot.publish(&topic, "publish", &PACED_LONG);
    wait_for(&station, &topic, Duration::from_secs(60));
    exporter.signal(libc::SIGSTOP);
    let l = listen.wait(REACT_GUARD);
    exporter.signal(libc::SIGCONT);
    assert_eq!(code(l), Some(3), "station listen must exit 3 (None: the hang guard killed it): {}", listen.stderr());
    let live = json(&live_json);
    assert_eq!(live["stream"]["transport"]["end_reason"], "publisher_died", "{}", live["stream"]["transport"]);
    stop(exporter);
    stop(importer);
}

#[test]
fn a_slow_station_never_blocks_the_robot_and_counts_exactly_what_it_lost() {
    // Lossy bridges, a lossless producer (it blocks if anything on the robot does) and a station
    // evaluator slowed to 20 µs a sample: the producer finishes, the station counts every loss.
    let Bridged { robot, station, topic, importer, exporter, .. } = bridged("bridge-slow", &[], &[]);
    let (mut listen, live_json) =
        station.listen(&topic, "listen", &["--idle-timeout", "30", "--simulate-load-us", "20"]);
    let mut publish = robot.publish(
        &topic,
        "publish",
        &["--max", "--lossless", "--scenario", "corridor", "--duration", "120", "--seed", "3"],
    );
    let p = publish.wait(HANG_GUARD);
    assert_eq!(code(p), Some(0), "the robot's producer was held up: {}", publish.stderr());
    let l = listen.wait(HANG_GUARD);
    assert_eq!(code(l), Some(3), "{}", listen.stderr());
    let live = json(&live_json);
    let t = &live["stream"]["transport"];
    assert_eq!(t["end_reason"], "end_of_stream", "the end of stream crossed the congested link: {t}");
    let words: Vec<String> = publish.stderr().split_whitespace().map(str::to_string).collect();
    let at = words.iter().position(|w| w == "published").expect("publisher summary");
    for (stream, sent) in [("reference", &words[at + 1]), ("estimate", &words[at + 4])] {
        let sent: u64 = sent.parse().expect("count");
        let count = |k: &str| t[stream][k].as_u64().unwrap_or(u64::MAX);
        assert_eq!(
            count("received") + count("lost") + count("missed_before_join"),
            sent,
            "{stream}: every sample is received, lost or missed: {t}"
        );
    }
    assert!(t["reference"]["lost"].as_u64().is_some_and(|n| n > 0), "the slow station lost nothing: no test: {t}");
    stop(exporter);
    stop(importer);
}

#[test]
fn with_await_reconnect_a_restarted_robot_bridge_lets_the_station_stream_go_on() {
    let Bridged { robot, station, topic, importer, mut exporter, port } =
        bridged("bridge-back", &["--await-reconnect"], &[]);
    let (mut listen, live_json) = station.listen(&topic, "listen", &[]);
    let mut publish = robot.publish(&topic, "publish", &["--scenario", "corridor", "--duration", "12", "--rate", "1"]);
    wait_for(&station, &topic, Duration::from_secs(60));
    exporter.signal(libc::SIGKILL);
    let _ = exporter.wait(REACT_GUARD);
    std::thread::sleep(Duration::from_secs(3));
    let exporter = export(&robot, "export-2", &topic, port, &[]);
    let p = publish.wait(HANG_GUARD);
    let l = listen.wait(HANG_GUARD);
    assert_eq!(code(p), Some(0), "publish: {}", publish.stderr());
    let live = json(&live_json);
    let t = &live["stream"]["transport"];
    // The stream ran to its end of stream; what was sent while no bridge ran is lost and counted,
    // so the run is incomplete (exit 3), not cut.
    assert_eq!(t["end_reason"], "end_of_stream", "{t}\n{}", listen.stderr());
    assert!(t["reference"]["lost"].as_u64().is_some_and(|n| n > 0), "the outage lost nothing? {t}");
    assert!(t["reference"]["ended"].as_bool() == Some(true), "{t}");
    assert_eq!(code(l), Some(3), "{}", listen.stderr());
    stop(exporter);
    stop(importer);
}

#[test]
fn bytes_on_the_link_that_are_not_samples_are_rejected_and_bad_numbers_reach_the_evaluator() {
    use posegauge_shared::wire::{POSE_MAGIC, PoseSample, WIRE_VERSION};
    use zenoh::Wait as _;
    let station = Domain::new("bridge-bytes-station");
    let topic = unique_topic("bridge-bytes");
    let port = free_port();
    let import_json = station.path("import.json");
    let importer = import(&station, "import", &[&topic], port, &["--json", &import_json.display().to_string()]);
    let (mut listen, live_json) = station.listen(&topic, "listen", &["--idle-timeout", "60"]);
    // This test is the robot: a raw Zenoh peer that speaks the bridge's keys (WIRE.md §14).
    let mut config = zenoh::Config::default();
    config.insert_json5("scouting/multicast/enabled", "false").expect("config");
    config.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).expect("config");
    let session = zenoh::open(config).wait().expect("zenoh session");
    let _alive = session.liveliness().declare_token(format!("posegauge-bridge/{topic}/export")).wait().expect("token");
    let _present =
        session.liveliness().declare_token(format!("posegauge-bridge/{topic}/estimate")).wait().expect("token");
    let publisher = session.declare_publisher(format!("posegauge/{topic}/estimate")).wait().expect("publisher");
    let start = Instant::now();
    while !publisher.matching_status().wait().expect("matching").matching() {
        assert!(start.elapsed() < REACT_GUARD, "the import never subscribed for the station's evaluator");
        std::thread::sleep(Duration::from_millis(20));
    }
    let put = |bytes: &[u8]| publisher.put(bytes.to_vec()).wait().expect("put");
    put(&[1, 2, 3]);
    let foreign = PoseSample { magic: 0x1234_5678, ..PoseSample::new(0, 0, [0.0; 3], [0.0, 0.0, 0.0, 1.0]) };
    put(zerocopy::IntoBytes::as_bytes(&foreign));
    let n = 50u64;
    for k in 0..n {
        let mut sample = PoseSample::new(k, k as i64 * 10_000_000, [k as f64 * 0.01, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
        if k == 20 {
            sample.position[1] = f64::NAN;
        }
        assert_eq!((sample.magic, sample.version), (POSE_MAGIC, WIRE_VERSION));
        put(zerocopy::IntoBytes::as_bytes(&sample));
    }
    put(zerocopy::IntoBytes::as_bytes(&PoseSample::end_of_stream(n)));
    let l = listen.wait(HANG_GUARD);
    drop(publisher);
    let live = json(&live_json);
    let t = &live["stream"]["transport"]["estimate"];
    assert_eq!(t["received"], n, "{t}\n{}", listen.stderr());
    assert_eq!(t["rejected"]["non_finite"], 1, "the evaluator counts the NaN pose by reason: {t}");
    assert_eq!(t["lost"], 0, "{t}");
    assert_eq!(code(l), Some(0), "{}", listen.stderr());
    stop(importer);
    let counts: Value =
        serde_json::from_str(&std::fs::read_to_string(&import_json).expect("import json")).expect("json");
    let e = &counts["topics"][0]["estimate"];
    assert_eq!(e["rejected"], 2, "not samples: too short, foreign magic: {counts}");
    assert_eq!(e["invalid"], 1, "{counts}");
    assert_eq!(e["republished"], n + 1, "{counts}");
}

/// Waits until the station's evaluator of `topic` has a publisher (the import's, which exists once
/// the robot's producer does) and a moment of samples.
fn wait_for(station: &Domain, topic: &str, limit: Duration) {
    use iceoryx2::prelude::*;
    let node = station.node("bridge-test-probe");
    let name = format!("posegauge/{topic}/reference");
    let service: ServiceName = name.as_str().try_into().expect("service name");
    let start = Instant::now();
    loop {
        let publishers = node
            .service_builder(&service)
            .publish_subscribe::<posegauge_shared::wire::PoseSample>()
            .open()
            .map(|s| s.dynamic_config().number_of_publishers())
            .unwrap_or(0);
        if publishers > 0 {
            std::thread::sleep(Duration::from_secs(2));
            return;
        }
        assert!(start.elapsed() < limit, "no sample crossed the bridge within {limit:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}
