//! `posegauge publish`: replays trajectory files or a built-in scenario to a live evaluator over
//! shared memory ([`posegauge_publisher::replay`]), paced against absolute deadlines or as fast as
//! possible, lossy or lossless, and says what was published; `--truth` writes what a scenario
//! scripted. Its exit status says whether an evaluator received the stream.

use super::args::{
    InputArgs, ScenarioArgs, TimingArgs, non_negative_seconds, positive_factor, positive_seconds, topic,
};
use super::failure::{Failure, bad_input, other, write_json};
use clap::Args;
use posegauge_publisher::replay::{Delivery, Pacing, ReplayError, ReplayOptions, replay};
use posegauge_publisher::scenario::{ScenarioConfig, generate};
use posegauge_shared::clock::MonotonicClock;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
#[command(
    group(clap::ArgGroup::new("source").required(true).multiple(true).args(["reference", "estimate", "scenario"])),
    after_help = "Exit status: 0 success (a lossy replay that no evaluator received warns on stderr), 2 bad usage or bad input, 3 a lossless replay lost its evaluator, or --require-evaluator and no evaluator received any pose, 130 interrupted (SIGINT/SIGTERM to this process; the evaluator reports the stream as interrupted upstream), 1 other failure."
)]
pub(crate) struct PublishArgs {
    /// Topic: the services are posegauge/TOPIC/{reference,estimate,metrics}.
    #[arg(long, value_parser = topic)]
    topic: String,
    /// Reference (ground-truth) trajectory file to replay.
    #[arg(long = "ref", value_name = "REF", conflicts_with = "scenario")]
    reference: Option<PathBuf>,
    /// Estimated trajectory file to replay.
    #[arg(long = "est", value_name = "EST", conflicts_with = "scenario")]
    estimate: Option<PathBuf>,
    #[command(flatten)]
    input: InputArgs,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Replay speed as a factor of recorded time (1.0 = real time, against absolute deadlines).
    #[arg(long, value_name = "X", default_value = "1.0", value_parser = positive_factor, conflicts_with = "max")]
    rate: f64,
    /// Send as fast as possible.
    #[arg(long)]
    max: bool,
    /// Wait for the evaluator and block instead of dropping samples (backpressure).
    #[arg(long)]
    lossless: bool,
    /// Wait for an evaluator before the first sample, then never block (lossy).
    #[arg(long)]
    wait_for_evaluator: bool,
    /// Lossless: when the evaluator goes away, wait (up to --connect-timeout) for a new one and go
    /// on instead of exiting 3; the new evaluator reports what it missed.
    #[arg(long, requires = "lossless")]
    await_new_evaluator: bool,
    /// Exit 3 when no evaluator received any pose (lossy: nothing was subscribed while
    /// publishing); without it that is a warning on stderr and exit 0.
    #[arg(long)]
    require_evaluator: bool,
    /// How long a lossless replay waits for an evaluator, seconds.
    #[arg(long, value_name = "S", default_value = "30", value_parser = positive_seconds)]
    connect_timeout: i64,
    /// How long to stay after end of stream for the evaluator to confirm, seconds.
    #[arg(long, value_name = "S", default_value = "10", value_parser = non_negative_seconds)]
    linger: i64,
    /// Write what the scenario scripted (its faults, on the sensor clock) as JSON to FILE before
    /// publishing: {"scenario", "seed", "duration_ns", "events": [{"kind", "start_ns", "end_ns"}]}.
    // clap does not enforce `requires` when the required argument conflicts with one given, as
    // `--scenario` does with `--ref` and `--est`: hence the explicit conflicts.
    #[arg(long, value_name = "FILE", requires = "scenario", conflicts_with_all = ["reference", "estimate"])]
    truth: Option<PathBuf>,
    #[command(flatten)]
    timing: TimingArgs,
}

/// Runs `posegauge publish`: 3 when a lossless replay lost its evaluator, or with `--require-evaluator`
/// none received a pose; 130 interrupted.
pub(crate) fn run(args: &PublishArgs) -> Result<ExitCode, Failure> {
    let (reference, estimate, confidence) = match args.scenario.scenario {
        Some(name) => {
            let cfg = ScenarioConfig::new(name, args.scenario.duration, args.scenario.seed);
            let s = generate(&cfg).map_err(bad_input)?;
            if let Some(path) = &args.truth {
                write_truth(&cfg, &s.events, path)?;
            }
            (Some(s.reference), Some(s.estimate), s.estimate_confidence)
        }
        None => {
            let (reference, estimate) = args.input.read_pair(args.reference.as_deref(), args.estimate.as_deref())?;
            (reference, estimate, None)
        }
    };
    let mut opts = ReplayOptions::new(args.topic.clone());
    opts.pacing = if args.max { Pacing::Max } else { Pacing::Rate(args.rate) };
    opts.delivery = if args.lossless { Delivery::Lossless } else { Delivery::Lossy };
    opts.wait_for_evaluator = args.wait_for_evaluator;
    opts.await_new_evaluator = args.await_new_evaluator;
    opts.connect_timeout_ns = args.connect_timeout;
    opts.linger_ns = args.linger;
    opts.hgrm = args.timing.hgrm.clone();
    opts.hlog = args.timing.hlog.clone();
    let report = replay(reference.as_ref(), estimate.as_ref(), confidence.as_deref(), &opts, &MonotonicClock);
    let report = report.map_err(|e| match e {
        ReplayError::NoStamps(_)
        | ReplayError::Empty
        | ReplayError::InvalidRate(_)
        | ReplayError::ConfidenceLength { .. } => bad_input(e),
        ReplayError::EvaluatorGone(_) | ReplayError::NoEvaluator(_) => Failure { status: 3, error: e.into() },
        other_error => other(other_error),
    })?;
    let us = |v: Option<u64>| v.map_or("-".to_string(), |v| format!("{:.1}", v as f64 / 1e3));
    let p = &report.pacing_error;
    eprintln!(
        "published {} reference and {} estimate poses in {:.3} s{}{}{}",
        report.reference_sent,
        report.estimate_sent,
        report.duration_ns as f64 * 1e-9,
        if p.count > 0 {
            format!(", pacing error p50 {} us p99 {} us max {} us", us(p.p50), us(p.p99), us(p.max))
        } else {
            String::new()
        },
        if report.confirmed { ", evaluator confirmed end of stream" } else { "" },
        if report.interrupted { " (interrupted)" } else { "" }
    );
    let sent = report.reference_sent + report.estimate_sent;
    let unreceived = sent > 0 && report.delivered == 0;
    if unreceived {
        eprintln!(
            "posegauge: {}: no evaluator received any of the {sent} poses published on topic {}: nothing was subscribed while publishing (start `posegauge listen --topic {}` first, or use --wait-for-evaluator or --lossless)",
            if args.require_evaluator { "error" } else { "warning" },
            args.topic,
            args.topic
        );
    }
    Ok(if report.interrupted {
        ExitCode::from(130)
    } else if unreceived && args.require_evaluator {
        ExitCode::from(3)
    } else {
        ExitCode::SUCCESS
    })
}

/// `publish --truth`: what the scenario scripted, on the sensor clock.
fn write_truth(
    cfg: &ScenarioConfig,
    events: &[posegauge_publisher::scenario::TruthEvent],
    path: &Path,
) -> Result<(), Failure> {
    #[derive(serde::Serialize)]
    struct Event {
        kind: &'static str,
        start_ns: i64,
        end_ns: i64,
    }
    #[derive(serde::Serialize)]
    struct Truth {
        scenario: &'static str,
        seed: u64,
        duration_ns: i64,
        events: Vec<Event>,
    }
    let events = events.iter().map(|e| Event { kind: e.kind, start_ns: e.start_ns, end_ns: e.end_ns }).collect();
    let doc = Truth { scenario: cfg.name.name(), seed: cfg.seed, duration_ns: cfg.duration_ns, events };
    write_json(&doc, path)
}
