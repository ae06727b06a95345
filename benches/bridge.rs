//! `posegauge bridge` on loopback, side by side with the same stream on one host, in one run. Two
//! iceoryx2 domains (folders whose `config/iceoryx2.toml` gives each its own prefix) stand for the
//! robot and the station, joined only by `bridge export` and `bridge import` over Zenoh on
//! 127.0.0.1 TCP; the local baseline runs producer and `listen` in one domain.
//!
//! 1. Throughput, lossless, as fast as possible: samples/s through the bridge and locally.
//! 2. Latency at 1 kHz: the link's p50/p99 (the import's `link`: export send → import receive, the
//!    robot clock carried over by round trips; on one host the estimate's error is below half the
//!    shortest round trip, printed), beside the station's and the local `timing.transport`.
//! 3. Memory, lossless at full speed over POSEGAUGE_BENCH_BRIDGE_SAMPLES samples (default
//!    10 000 000, every one through both bridges): the resident set of both bridges sampled every
//!    0.5 s, after the first 10 % of the run against the end.
//!
//! The producer is this bench binary run again with `POSEGAUGE_BENCH_BRIDGE_PRODUCE` set (it
//! links `posegauge-publisher`, so it sends any number of samples without a trajectory in memory).
//! `cargo bench --bench bridge`; `POSEGAUGE_BENCH_BRIDGE_THROUGHPUT` sets run 1's samples (default
//! 1 000 000).

use posegauge_publisher::producer::{Delivery, OutPose, Producer, ProducerOptions};
use posegauge_shared::wire::Stream;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_posegauge");

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// A folder that is its own iceoryx2 domain.
fn domain(root: &Path, name: &str) -> PathBuf {
    let dir = root.join(name);
    std::fs::create_dir_all(dir.join("config")).expect("domain folder");
    let prefix = format!("pgb{}{name}_", std::process::id());
    std::fs::write(dir.join("config/iceoryx2.toml"), format!("[global]\nprefix = \"{prefix}\"\n")).expect("config");
    dir
}

fn start(dir: &Path, args: &[&str]) -> Child {
    Command::new(EXE).current_dir(dir).args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("start")
}

/// The producer role: `count` estimate poses (no reference: reference-free monitoring), lossless,
/// as fast as possible or at `rate_hz`.
fn produce() {
    let var = |k: &str| std::env::var(k).expect(k);
    let (topic, count): (String, u64) =
        (var("POSEGAUGE_BENCH_BRIDGE_TOPIC"), var("POSEGAUGE_BENCH_BRIDGE_COUNT").parse().expect("count"));
    let rate_hz: u64 = var("POSEGAUGE_BENCH_BRIDGE_RATE").parse().expect("rate");
    let opts = ProducerOptions {
        delivery: Delivery::Lossless,
        connect_timeout_ns: 60_000_000_000,
        node_name: "posegauge-bench-producer".into(),
        ..ProducerOptions::default()
    };
    let mut producer = Producer::open(&topic, Stream::Estimate, opts).expect("producer");
    // The clock starts once the chain is connected end to end (the evaluator's subscription
    // reached this host): samples/s, not the time to connect.
    assert!(producer.wait_for_evaluator(60_000_000_000).expect("wait"), "no evaluator within 60 s");
    let start = Instant::now();
    for k in 0..count {
        if let Some(offset_ns) = (k * 1_000_000_000).checked_div(rate_hz) {
            let due = start + Duration::from_nanos(offset_ns);
            if let Some(d) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
        }
        let a = k as f64 * 1e-3;
        let pose = OutPose::new([a.cos(), a.sin(), 0.0], [0.0, 0.0, (a / 2.0).sin(), (a / 2.0).cos()]);
        producer.send(k as i64 * 1_000_000, &pose).expect("send");
    }
    producer.finish().expect("finish");
    println!("{}", start.elapsed().as_secs_f64());
}

fn producer(dir: &Path, topic: &str, count: u64, rate_hz: u64) -> Child {
    Command::new(std::env::current_exe().expect("bench exe"))
        .current_dir(dir)
        .env("POSEGAUGE_BENCH_BRIDGE_PRODUCE", "1")
        .env("POSEGAUGE_BENCH_BRIDGE_TOPIC", topic)
        .env("POSEGAUGE_BENCH_BRIDGE_COUNT", count.to_string())
        .env("POSEGAUGE_BENCH_BRIDGE_RATE", rate_hz.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("producer")
}

fn listen(dir: &Path, topic: &str, report: &Path) -> Child {
    let report = report.display().to_string();
    start(dir, &["listen", "--topic", topic, "--quiet", "--idle-timeout", "120", "--json", &report])
}

fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

fn stop(child: &mut Child) {
    // SAFETY: kill has no memory-safety preconditions; the pid is our own unreaped child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let _ = child.wait();
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .expect("json")
}

/// One stream from `robot` to `station` (the same folder: local), with bridges when they differ.
/// Returns (producer seconds, listen report, import summary, bridge RSS samples [export, import]).
struct Run {
    seconds: f64,
    report: Value,
    import: Option<Value>,
    rss: Vec<[u64; 2]>,
}

fn run(root: &Path, name: &str, bridged: bool, count: u64, rate_hz: u64) -> Run {
    let (robot, station) = if bridged {
        (domain(root, &format!("{name}r")), domain(root, &format!("{name}s")))
    } else {
        let d = domain(root, name);
        (d.clone(), d)
    };
    let topic = format!("bench-bridge-{}-{name}", std::process::id());
    let report = root.join(format!("{name}.json"));
    let import_json = root.join(format!("{name}-import.json"));
    let mut listener = listen(&station, &topic, &report);
    let mut bridges = None;
    if bridged {
        let port = std::net::TcpListener::bind("127.0.0.1:0").expect("port").local_addr().expect("addr").port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let import_arg = import_json.display().to_string();
        let import_args = [
            "bridge",
            "import",
            "--quiet",
            "--lossless",
            "--topic",
            &topic,
            "--listen",
            &endpoint,
            "--json",
            &import_arg,
        ];
        let export_args =
            ["bridge", "export", "--quiet", "--lossless", "--topic", &topic, "--connect", &endpoint, "--return-health"];
        bridges = Some((start(&robot, &export_args), start(&station, &import_args)));
    }
    let mut p = producer(&robot, &topic, count, rate_hz);
    let mut rss = Vec::new();
    let mut next_sample = Instant::now();
    while p.try_wait().expect("producer").is_none() {
        if let Some((e, i)) = &bridges
            && Instant::now() >= next_sample
        {
            next_sample += Duration::from_millis(500);
            if let (Some(a), Some(b)) = (rss_kib(e.id()), rss_kib(i.id())) {
                rss.push([a, b]);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut out = String::new();
    std::io::Read::read_to_string(p.stdout.as_mut().expect("stdout"), &mut out).expect("producer output");
    let seconds: f64 = out.trim().parse().unwrap_or(f64::NAN);
    let _ = listener.wait();
    let import = bridges.map(|(mut e, mut i)| {
        stop(&mut e);
        stop(&mut i);
        read_json(&import_json)
    });
    Run { seconds, report: read_json(&report), import, rss }
}

fn us(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN) / 1e3
}

fn main() {
    if std::env::var_os("POSEGAUGE_BENCH_BRIDGE_PRODUCE").is_some() {
        produce();
        return;
    }
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let root = std::env::temp_dir().join(format!("posegauge-bench-bridge-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).expect("bench folder");

    let n = env_u64("POSEGAUGE_BENCH_BRIDGE_THROUGHPUT", 1_000_000);
    println!("bridge on loopback (zenoh tcp/127.0.0.1), side by side with one host");
    let local = run(&root, "tl", false, n, 0);
    let bridged = run(&root, "tb", true, n, 0);
    let received = |r: &Run| r.report["stream"]["transport"]["estimate"]["received"].as_u64().unwrap_or(0);
    let rate = |r: &Run| received(r) as f64 / r.seconds;
    println!("1. throughput, lossless, {n} samples as fast as possible");
    println!("   local   {:>10.0} samples/s ({} received)", rate(&local), received(&local));
    println!("   bridged {:>10.0} samples/s ({} received)", rate(&bridged), received(&bridged));
    println!("   bridged / local {:.3}", rate(&bridged) / rate(&local));

    let local = run(&root, "ll", false, 10_000, 1000);
    let bridged = run(&root, "lb", true, 10_000, 1000);
    let t = |r: &Run| r.report["timing"]["transport"].clone();
    let link = bridged.import.as_ref().map(|i| i["topics"][0].clone()).unwrap_or_default();
    println!("2. latency at 1 kHz, 10 000 samples, µs");
    println!(
        "   link (export → import)  p50 {:>8.1}  p99 {:>8.1}  (clock round trip {:.1} µs)",
        us(&link["link"]["p50"]),
        us(&link["link"]["p99"]),
        us(&link["clock_rtt_ns"])
    );
    println!("   station transport       p50 {:>8.1}  p99 {:>8.1}", us(&t(&bridged)["p50"]), us(&t(&bridged)["p99"]));
    println!("   local transport         p50 {:>8.1}  p99 {:>8.1}", us(&t(&local)["p50"]), us(&t(&local)["p99"]));

    let big = env_u64("POSEGAUGE_BENCH_BRIDGE_SAMPLES", 10_000_000);
    let memory = run(&root, "mb", true, big, 0);
    let t = &memory.report["stream"]["transport"]["estimate"];
    println!("3. memory, lossless at full speed, {big} samples in {:.1} s", memory.seconds);
    println!("   station received {} lost {} missed before join {}", t["received"], t["lost"], t["missed_before_join"]);
    let skip = memory.rss.len() / 10;
    if let (Some(first), Some(last)) = (memory.rss.get(skip), memory.rss.last()) {
        let max = |k: usize| memory.rss.iter().map(|s| s[k]).max().unwrap_or(0);
        for (k, side) in ["export", "import"].iter().enumerate() {
            println!(
                "   {side} RSS after 10 %: {:.1} MiB, at the end {:.1} MiB, max {:.1} MiB ({} samples, growth {:+.2} %)",
                first[k] as f64 / 1024.0,
                last[k] as f64 / 1024.0,
                max(k) as f64 / 1024.0,
                memory.rss.len(),
                100.0 * (last[k] as f64 - first[k] as f64) / first[k] as f64
            );
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    remove_domains();
}

/// Removes what iceoryx2 leaves of this run's domains once every process is gone: the 16-byte
/// node counter each domain keeps in `/dev/shm` by design (`*.global_mgmt`).
fn remove_domains() {
    let prefix = format!("pgb{}", std::process::id());
    let root = iceoryx2::config::Config::default().global.root_path().to_string();
    for dir in [PathBuf::from("/dev/shm"), PathBuf::from(root)] {
        for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            if entry.file_name().to_string_lossy().starts_with(&prefix) && entry.path().is_file() {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
}
