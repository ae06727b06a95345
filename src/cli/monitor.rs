//! `posegauge monitor`: the arguments of the separate process that watches the metrics and health
//! of running evaluators on one or more topics ([`crate::monitor`]: terminal view, JSON lines,
//! `--exit-on`); its exit status is the monitor's outcome.

use super::args::{positive_seconds, topic};
use super::failure::{Failure, other};
use crate::monitor;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
#[command(
    after_help = "Reads posegauge/TOPIC/metrics (the evaluator's snapshots, about every 100 ms) and posegauge/TOPIC/health (one event per change of a health rule) of every --topic; start order does not matter. On a terminal: one refreshed block per topic (NO_COLOR turns the colours off); otherwise one line per health change and at most one per snapshot a second. --json-lines: one JSON object per line, each with `type` (snapshot, health, gap, rejected, end) and `level` (ok, warn, error). A slow monitor never slows the evaluator: it loses old values, and says how many health events it lost.\n\nExit status: 0 every topic's evaluator finished (sent its final snapshot), 3 --idle-timeout passed without a message from a topic that had not finished, 4 --exit-on reached (the rule is named on stderr), 130 interrupted (SIGINT/SIGTERM), 2 bad usage, 1 other failure."
)]
pub(crate) struct MonitorArgs {
    /// Topic to watch; repeat for several.
    #[arg(long = "topic", value_name = "TOPIC", value_parser = topic, required = true)]
    topics: Vec<String>,
    /// Write one JSON object per line to FILE (`-` for stdout, which then gets nothing else).
    #[arg(long, value_name = "FILE|-")]
    json_lines: Option<PathBuf>,
    /// Exit 4 as soon as any topic reaches this health level.
    #[arg(long, value_enum, value_name = "LEVEL")]
    exit_on: Option<monitor::ExitOn>,
    /// Exit 3 when a topic that has not finished sends nothing for this long, seconds.
    #[arg(long, value_name = "S", value_parser = positive_seconds)]
    idle_timeout: Option<i64>,
}

/// Runs `posegauge monitor` on the topics given (each once); the outcome is the exit status.
pub(crate) fn run(args: &MonitorArgs) -> Result<ExitCode, Failure> {
    let mut topics = args.topics.clone();
    let mut seen = std::collections::HashSet::new();
    topics.retain(|t| seen.insert(t.clone()));
    let opts = monitor::MonitorOptions {
        topics,
        json_lines: args.json_lines.clone(),
        exit_on: args.exit_on,
        idle_timeout_ns: args.idle_timeout,
    };
    monitor::run(&opts).map(|outcome| ExitCode::from(outcome.status())).map_err(other)
}
