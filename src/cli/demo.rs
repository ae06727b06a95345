//! `posegauge demo`: a live evaluation of a built-in scenario in two processes of this executable,
//! `posegauge listen` and `posegauge publish --lossless`, on a topic of its own; it exits with the
//! evaluator's status.

use super::args::{ScenarioArgs, positive_factor};
use super::failure::{Failure, other};
use crate::out;
use anyhow::Context as _;
use clap::Args;
use posegauge_publisher::scenario::ScenarioName;
use posegauge_shared::time::ns_to_s;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub(crate) struct DemoArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Replay speed (1.0 = real time).
    #[arg(long, value_name = "X", default_value = "5", value_parser = positive_factor)]
    rate: f64,
    /// Also write the final JSON report to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Also write the evaluator's figures (robustness curves, latency percentiles) to DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

/// Runs `posegauge demo`: the evaluator and the publisher as child processes; the evaluator's status.
pub(crate) fn run(args: &DemoArgs) -> Result<ExitCode, Failure> {
    let exe = std::env::current_exe().context("locating the posegauge executable").map_err(other)?;
    let name = args.scenario.scenario.unwrap_or(ScenarioName::Corridor);
    let topic = format!("demo-{}", std::process::id());
    let json = args.json.clone();
    out::outln!(
        "posegauge demo: scenario {} ({}), {} s at {}x real time, topic {topic}",
        name.name(),
        name.description(),
        ns_to_s(args.scenario.duration),
        args.rate
    )
    .map_err(other)?;
    out::outln!("starting an evaluator and a publisher process over iceoryx2 shared memory...").map_err(other)?;
    let mut listen = std::process::Command::new(&exe);
    listen.args(["listen", "--topic", &topic, "--idle-timeout", "30"]);
    if let Some(path) = &json {
        listen.arg("--json").arg(path);
    }
    if let Some(dir) = &args.plot {
        listen.arg("--plot").arg(dir);
    }
    let mut listener = listen.spawn().context("starting the evaluator process").map_err(other)?;
    let publisher = std::process::Command::new(&exe)
        .args(["publish", "--topic", &topic, "--lossless", "--scenario", name.name()])
        .args(["--duration", &ns_to_s(args.scenario.duration).to_string()])
        .args(["--seed", &args.scenario.seed.to_string(), "--rate", &args.rate.to_string()])
        .status();
    let publisher_ok = publisher.as_ref().is_ok_and(|s| s.success());
    if !publisher_ok {
        let _ = listener.kill();
    }
    let listener_status = listener.wait().context("waiting for the evaluator").map_err(other)?;
    match publisher {
        Ok(s) if s.success() => {}
        Ok(s) => return Err(other(anyhow::anyhow!("the publisher process failed ({s})"))),
        Err(e) => return Err(other(anyhow::Error::new(e).context("starting the publisher process"))),
    }
    Ok(match listener_status.code() {
        Some(0) => ExitCode::SUCCESS,
        Some(code) => ExitCode::from(code.clamp(1, 255) as u8),
        None => ExitCode::FAILURE,
    })
}
