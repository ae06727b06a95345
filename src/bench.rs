//! `posegauge bench`: how close the full pipeline comes to the transport's own limit, measured in
//! one run on this machine.
//!
//! 1. **bare**: a publisher process sends `PoseSample`s at a fixed rate through the same iceoryx2
//!    services and QoS posegauge uses, and a subscriber process records publish → receive latency;
//!    nothing else happens.
//! 2. **pipeline**: `posegauge publish` → `posegauge listen` with every metric on, at the same
//!    sample rate; the latency is the evaluator's `end_to_end` series (publish → every metric
//!    updated).
//!
//! Both run busy-polling (`spin`) and event-driven (`event`), each in alternating rounds (bare,
//! pipeline, bare, pipeline, …: `--rounds`, the samples split among them) so that a shared host
//! whose speed drifts within a minute weighs on both sides alike; a ratio is the median of the
//! rounds' ratios, a side's percentile the median of its rounds'. Then a lossless replay at full
//! speed gives the sustained throughput. With `--pin`, subscribers and evaluators run on core 1 and
//! producers on core 0 (`taskset`), as IPC-NOTES.md recommends for spinning.
//!
//! Beside that default the bench reports the best configuration measured on the 2-core VM
//! (`best`): busy-polling with the consumer pinned to core 1 and the producer to core 0, where
//! two busy-polling processes do not compete for one core with the scheduler (unpinned, the
//! ratio has a floor from that contention; BENCHMARKS.md). Without `--pin` it is one more bare
//! and pipeline pair, pinned; with `--pin` it is the default's busy-polling pair. `--no-best`
//! skips it.

use anyhow::{Context as _, bail};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use posegauge_shared::clock::{Clock, MonotonicClock, monotonic_now_ns};
use posegauge_shared::wire::{PoseSample, Stream, create_node, events, flags, pose_channel};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Latency percentiles of one run, nanoseconds.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Samples.
    pub count: u64,
}

impl Percentiles {
    /// Read from the JSON object `v` with these keys for p50, p99, p99.9 and the count (0 where
    /// one is missing).
    fn from_json(v: &Value, [p50, p99, p999, count]: [&str; 4]) -> Self {
        let get = |key: &str| v[key].as_u64().unwrap_or(0);
        Self { p50_ns: get(p50), p99_ns: get(p99), p999_ns: get(p999), count: get(count) }
    }

    /// `p50 … us  p99 … us  p99.9 … us  (n = N)`.
    fn text(&self) -> String {
        let [p50, p99, p999] = [self.p50_ns, self.p99_ns, self.p999_ns].map(|ns| ns as f64 / 1e3);
        format!("p50 {p50:>8.2} us  p99 {p99:>8.2} us  p99.9 {p999:>8.2} us  (n = {})", self.count)
    }
}

/// Role of a bench peer process.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeerRole {
    /// Sends samples at a fixed rate.
    BarePub,
    /// Receives them and records latency.
    BareSub,
}

/// Waiting of a bench peer.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeerWait {
    /// Busy-poll.
    Spin,
    /// Sleep on a WaitSet until notified.
    Event,
}

impl PeerWait {
    fn name(self) -> &'static str {
        match self {
            PeerWait::Spin => "spin",
            PeerWait::Event => "event",
        }
    }
}

const MAX_LATENCY_NS: u64 = 10_000_000_000;

/// The bare subscriber: receives until end of stream, records publish → receive latency, and
/// writes its percentiles as JSON to `out`.
pub fn bare_subscriber(topic: &str, wait: PeerWait, out: &Path) -> anyhow::Result<()> {
    let node = create_node("posegauge-bench-sub")?;
    let channel = pose_channel(&node, topic, Stream::Estimate)?;
    let subscriber = channel.pubsub.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let listener = channel.event.listener_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let _guard = waitset.attach_notification(&listener).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut histogram = hdrhistogram::Histogram::<u64>::new_with_bounds(1, MAX_LATENCY_NS, 3)?;
    let mut done = false;
    let mut spins = 0u32;
    while !done {
        if wait == PeerWait::Event {
            match waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, Duration::from_millis(100))
            {
                Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => break,
                Ok(_) => {}
                Err(e) => bail!("wait: {e:?}"),
            }
            let _ = listener.try_wait(|_| {});
        } else {
            spins = spins.wrapping_add(1);
            if spins % 65536 == 0 && node.wait(Duration::ZERO).is_err() {
                break;
            }
        }
        while let Some(sample) = subscriber.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            let now = monotonic_now_ns();
            if sample.flags & flags::END_OF_STREAM != 0 {
                done = true;
                break;
            }
            if now >= sample.publish_ns {
                histogram.saturating_record((now - sample.publish_ns) as u64);
            }
        }
    }
    let p = Percentiles {
        p50_ns: histogram.value_at_quantile(0.5),
        p99_ns: histogram.value_at_quantile(0.99),
        p999_ns: histogram.value_at_quantile(0.999),
        count: histogram.len(),
    };
    std::fs::write(out, serde_json::to_string(&p)?).with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

/// The bare publisher: waits for a subscriber, sends `samples` samples at `rate_hz` against
/// absolute deadlines (notifying each one), then end of stream.
pub fn bare_publisher(topic: &str, samples: u64, rate_hz: f64) -> anyhow::Result<()> {
    let node = create_node("posegauge-bench-pub")?;
    let channel = pose_channel(&node, topic, Stream::Estimate)?;
    let publisher = channel
        .pubsub
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let notifier = channel.event.notifier_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let clock = MonotonicClock;
    let deadline = clock.now_ns() + 30_000_000_000;
    while channel.pubsub.dynamic_config().number_of_subscribers() == 0 {
        if clock.now_ns() > deadline || node.wait(Duration::from_millis(1)).is_err() {
            bail!("no bench subscriber connected");
        }
    }
    // Let the subscriber attach its side of the connection before timing starts.
    std::thread::sleep(Duration::from_millis(100));
    let period_ns = (1e9 / rate_hz) as i64;
    let start = clock.now_ns();
    for k in 0..samples {
        clock.sleep_until_ns(start + k as i64 * period_ns);
        let mut sample = PoseSample::new(k, k as i64 * period_ns, [k as f64, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
        sample.publish_ns = monotonic_now_ns();
        let loan = publisher.loan_uninit().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        loan.write_payload(sample).send().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let _ = notifier.notify_with_custom_event_id(events::DATA);
    }
    let loan = publisher.loan_uninit().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    loan.write_payload(PoseSample::end_of_stream(samples)).send().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let _ = notifier.notify_with_custom_event_id(events::DATA);
    // Stay until the subscriber has drained (it leaves after end of stream).
    let linger = clock.now_ns() + 5_000_000_000;
    while channel.pubsub.dynamic_config().number_of_subscribers() > 0 && clock.now_ns() < linger {
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// Options of `posegauge bench`.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Samples per latency run, split among its rounds.
    pub samples: u64,
    /// Alternating bare/pipeline rounds per latency run (at least 1).
    pub rounds: u32,
    /// Sample rate of the latency runs, Hz.
    pub rate_hz: f64,
    /// Pin consumers to core 1 and producers to core 0.
    pub pin: bool,
    /// Where to write the JSON result.
    pub json: Option<PathBuf>,
    /// Also measure (or, with `pin`, report) the best configuration: busy-polling, pinned.
    pub best: bool,
}

/// The configuration `best` reports.
const BEST_CONFIG: &str = "spin, consumers pinned to core 1, producers to core 0";

fn command(exe: &Path, pin: Option<u32>) -> Command {
    match pin {
        Some(cpu) => {
            let mut c = Command::new("taskset");
            c.arg("-c").arg(cpu.to_string()).arg(exe);
            c
        }
        None => Command::new(exe),
    }
}

fn wait_success(mut child: Child, what: &str) -> anyhow::Result<()> {
    let status = child.wait().with_context(|| format!("waiting for {what}"))?;
    if !status.success() {
        bail!("{what} failed ({status})");
    }
    Ok(())
}

fn bare_run(
    exe: &Path,
    opts: &BenchOptions,
    wait: PeerWait,
    dir: &Path,
    samples: u64,
    name: &str,
) -> anyhow::Result<Percentiles> {
    let topic = format!("bench-bare-{}-{name}", std::process::id());
    let out = dir.join(format!("bare-{name}.json"));
    let sub = command(exe, opts.pin.then_some(1))
        .args(["bench-peer", "--role", "bare-sub", "--topic", &topic, "--wait", wait.name()])
        .arg("--out")
        .arg(&out)
        .spawn()
        .context("starting the bare subscriber")?;
    let publisher = command(exe, opts.pin.then_some(0))
        .args(["bench-peer", "--role", "bare-pub", "--topic", &topic, "--wait", wait.name()])
        .args(["--samples", &samples.to_string(), "--rate", &opts.rate_hz.to_string()])
        .spawn()
        .context("starting the bare publisher")?;
    wait_success(publisher, "the bare publisher")?;
    wait_success(sub, "the bare subscriber")?;
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out)?)?;
    Ok(Percentiles::from_json(&v, ["p50_ns", "p99_ns", "p999_ns", "count"]))
}

/// The scenario the pipeline runs: 200 Hz reference + 20 Hz estimate = 220 samples per scenario
/// second.
const SCENARIO_SAMPLES_PER_S: f64 = 220.0;

fn listen_report(
    exe: &Path,
    opts: &BenchOptions,
    wait: PeerWait,
    dir: &Path,
    publish_args: &[String],
    name: &str,
) -> anyhow::Result<Value> {
    let topic = format!("bench-pipe-{}-{name}", std::process::id());
    let out = dir.join(format!("pipeline-{name}.json"));
    let listener = command(exe, opts.pin.then_some(1))
        .args(["listen", "--topic", &topic, "--quiet", "--wait", wait.name(), "--idle-timeout", "60"])
        .arg("--json")
        .arg(&out)
        .stdout(Stdio::null())
        .spawn()
        .context("starting the evaluator")?;
    let publisher = command(exe, opts.pin.then_some(0))
        .args(["publish", "--topic", &topic, "--lossless"])
        .args(publish_args)
        .stderr(Stdio::null())
        .spawn()
        .context("starting the publisher")?;
    wait_success(publisher, "the publisher")?;
    wait_success(listener, "the evaluator")?;
    Ok(serde_json::from_str(&std::fs::read_to_string(&out)?)?)
}

/// One timing series of a `listen --json` report.
fn series(report: &Value, name: &str) -> Percentiles {
    Percentiles::from_json(&report["timing"][name], ["p50", "p99", "p999", "count"])
}

/// `p50 / p99` of `a` over `b` (NaN where `b` is 0).
fn ratios(pipeline: &Percentiles, bare: &Percentiles) -> (f64, f64) {
    let ratio = |a: u64, b: u64| if b == 0 { f64::NAN } else { a as f64 / b as f64 };
    (ratio(pipeline.p50_ns, bare.p50_ns), ratio(pipeline.p99_ns, bare.p99_ns))
}

/// The paced scenario of `samples` samples (reference and estimate together) at `rate_hz`.
fn paced_scenario(samples: u64, rate_hz: f64) -> Vec<String> {
    let duration_s = samples as f64 / SCENARIO_SAMPLES_PER_S;
    let rate_factor = rate_hz / SCENARIO_SAMPLES_PER_S;
    ["--scenario", "corridor", "--seed", "1"]
        .iter()
        .map(|s| s.to_string())
        .chain(["--duration".into(), format!("{duration_s}"), "--rate".into(), format!("{rate_factor}")])
        .collect()
}

/// The middle value (the mean of the two middle ones for an even count; 0 for none).
fn median(mut v: Vec<f64>) -> f64 {
    posegauge_evaluator::stats::median(&mut v).unwrap_or(0.0)
}

/// Each percentile the median of the rounds' (rounded to ns), the counts summed.
fn median_percentiles(rounds: &[Percentiles]) -> Percentiles {
    let of = |f: fn(&Percentiles) -> u64| median(rounds.iter().map(|p| f(p) as f64).collect()).round() as u64;
    Percentiles {
        p50_ns: of(|p| p.p50_ns),
        p99_ns: of(|p| p.p99_ns),
        p999_ns: of(|p| p.p999_ns),
        count: rounds.iter().map(|p| p.count).sum(),
    }
}

/// One side-by-side measurement in mode `wait`: bare iceoryx2 and the pipeline's `end_to_end`
/// and `compute` (engine update) series, in alternating rounds.
struct LatencyPair {
    bare: Percentiles,
    pipeline: Percentiles,
    compute: Percentiles,
    /// Median over the rounds of each round's pipeline / bare ratio: p50, p99.
    ratio: (f64, f64),
    /// Each round's bare p50 and pipeline p50 (ns) and their ratio.
    rounds: Vec<(u64, u64, f64)>,
}

fn latency_pair(
    exe: &Path,
    opts: &BenchOptions,
    wait: PeerWait,
    dir: &Path,
    name: &str,
) -> anyhow::Result<LatencyPair> {
    let rounds = u64::from(opts.rounds);
    let (mut bare, mut pipeline, mut compute, mut ratios_p50, mut ratios_p99) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for r in 0..rounds {
        // The samples split as evenly as they go, the first rounds taking the remainder.
        let samples = opts.samples / rounds + u64::from(r < opts.samples % rounds);
        let round = format!("{name}-{r}");
        let b = bare_run(exe, opts, wait, dir, samples, &round)?;
        let report = listen_report(exe, opts, wait, dir, &paced_scenario(samples, opts.rate_hz), &round)?;
        let p = series(&report, "end_to_end");
        let (p50, p99) = ratios(&p, &b);
        ratios_p50.push(p50);
        ratios_p99.push(p99);
        bare.push(b);
        pipeline.push(p);
        compute.push(series(&report, "compute"));
    }
    Ok(LatencyPair {
        bare: median_percentiles(&bare),
        pipeline: median_percentiles(&pipeline),
        compute: median_percentiles(&compute),
        rounds: bare.iter().zip(&pipeline).zip(&ratios_p50).map(|((b, p), &r)| (b.p50_ns, p.p50_ns, r)).collect(),
        ratio: (median(ratios_p50), median(ratios_p99)),
    })
}

fn has_taskset() -> bool {
    Command::new("taskset").arg("--version").stdout(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// `1.23/1.45 us  …`: each round's bare and pipeline p50.
fn rounds_text(rounds: &[(u64, u64, f64)]) -> String {
    let us = |ns: u64| ns as f64 / 1e3;
    rounds.iter().map(|&(b, p, _)| format!("{:.2}/{:.2} us", us(b), us(p))).collect::<Vec<_>>().join("  ")
}

/// `[{"bare_p50_ns", "pipeline_p50_ns", "ratio_p50"}, …]`, one per round.
fn rounds_json(rounds: &[(u64, u64, f64)]) -> Value {
    rounds
        .iter()
        .map(|&(b, p, ratio)| serde_json::json!({ "bare_p50_ns": b, "pipeline_p50_ns": p, "ratio_p50": ratio }))
        .collect()
}

/// Runs the whole benchmark, prints it, and returns the JSON result.
pub fn run(opts: &BenchOptions) -> anyhow::Result<Value> {
    let exe = std::env::current_exe().context("locating the posegauge executable")?;
    // At least 100 samples a round: fewer say nothing about a percentile.
    let opts = &BenchOptions { rounds: opts.rounds.clamp(1, (opts.samples / 100).max(1) as u32), ..opts.clone() };
    if opts.pin && !has_taskset() {
        bail!("--pin needs taskset (util-linux)");
    }
    let dir = std::env::temp_dir().join(format!("posegauge-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    crate::out::outln!(
        "posegauge bench: {} samples at {} Hz per latency run in {} alternating bare/pipeline rounds{}",
        opts.samples,
        opts.rate_hz,
        opts.rounds,
        if opts.pin { ", consumers pinned to core 1, producers to core 0" } else { ", unpinned" }
    )?;
    let mut result = serde_json::json!({});
    let mut engine = Percentiles::default();
    let mut spin = None;
    for wait in [PeerWait::Spin, PeerWait::Event] {
        let w = wait.name();
        let pair = latency_pair(&exe, opts, wait, &dir, w)?;
        let (p50, p99) = pair.ratio;
        crate::out::outln!("  {w:<5} bare     {}", pair.bare.text())?;
        crate::out::outln!("  {w:<5} pipeline {}  ratio p50 {p50:.2}  p99 {p99:.2}", pair.pipeline.text())?;
        crate::out::outln!("  {w:<5} rounds (bare / pipeline p50): {}", rounds_text(&pair.rounds))?;
        result["bare"][w] = serde_json::to_value(pair.bare)?;
        result["pipeline"][w] = serde_json::to_value(pair.pipeline)?;
        result["ratio"][format!("{w}_p50")] = serde_json::json!(p50);
        result["ratio"][format!("{w}_p99")] = serde_json::json!(p99);
        result["rounds"][w] = rounds_json(&pair.rounds);
        result["engine"]["update_ns_by_mode"][w] =
            serde_json::json!({ "p50": pair.compute.p50_ns, "p99": pair.compute.p99_ns });
        match wait {
            PeerWait::Event => engine = pair.compute,
            PeerWait::Spin => spin = Some(pair),
        }
    }
    // `update_ns` is the event-driven run's (one sample per wake-up, caches cold after the wait).
    result["engine"]["update_ns"] = serde_json::json!({ "p50": engine.p50_ns, "p99": engine.p99_ns });
    crate::out::outln!(
        "  engine update (receive -> every metric updated): p50 {} ns  p99 {} ns",
        engine.p50_ns,
        engine.p99_ns
    )?;
    if let Some(pair) = &spin {
        crate::out::outln!(
            "  engine update, busy-polling (caches warm): p50 {} ns  p99 {} ns",
            pair.compute.p50_ns,
            pair.compute.p99_ns
        )?;
    }
    // The best configuration beside the default: busy-polling, pinned.
    let best = match (opts.best, opts.pin, spin) {
        (false, _, _) => None,
        (true, true, Some(pair)) => Some(pair),
        (true, false, _) if has_taskset() => {
            let pinned = BenchOptions { pin: true, ..opts.clone() };
            Some(latency_pair(&exe, &pinned, PeerWait::Spin, &dir, "spin-best")?)
        }
        (true, _, _) => {
            crate::out::outln!("  best ({BEST_CONFIG}): not measured, taskset (util-linux) is missing")?;
            None
        }
    };
    if let Some(LatencyPair { bare, pipeline, compute, ratio: (p50, p99), rounds }) = best {
        crate::out::outln!("  best ({BEST_CONFIG}):")?;
        crate::out::outln!("  spin  bare     {}", bare.text())?;
        crate::out::outln!("  spin  pipeline {}  ratio p50 {p50:.2}  p99 {p99:.2}", pipeline.text())?;
        crate::out::outln!("  spin  rounds (bare / pipeline p50): {}", rounds_text(&rounds))?;
        crate::out::outln!("  engine update, best: p50 {} ns  p99 {} ns", compute.p50_ns, compute.p99_ns)?;
        result["best"] = serde_json::json!({
            "config": BEST_CONFIG,
            "wait": PeerWait::Spin.name(),
            "pinned": true,
            "bare": bare,
            "pipeline": pipeline,
            "ratio": { "p50": p50, "p99": p99 },
            "rounds": rounds_json(&rounds),
            "engine": { "update_ns": { "p50": compute.p50_ns, "p99": compute.p99_ns } },
        });
    }
    // Throughput: a lossless replay as fast as possible.
    let flat_out: Vec<String> = ["--scenario", "corridor", "--seed", "1", "--duration", "2000", "--max"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let report = listen_report(&exe, opts, PeerWait::Event, &dir, &flat_out, "throughput")?;
    let t = &report["stream"]["transport"];
    let received =
        t["reference"]["received"].as_f64().unwrap_or(0.0) + t["estimate"]["received"].as_f64().unwrap_or(0.0);
    let seconds = t["duration_s"].as_f64().unwrap_or(f64::NAN);
    let throughput = received / seconds;
    result["throughput"]["lossless_poses_per_s"] = serde_json::json!(throughput);
    crate::out::outln!("  lossless throughput: {throughput:.0} poses/s ({received} poses in {seconds:.3} s)")?;
    let _ = std::fs::remove_dir_all(&dir);
    if let Some(path) = &opts.json {
        std::fs::write(path, serde_json::to_string_pretty(&result)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(result)
}
