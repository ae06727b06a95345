//! `posegauge listen`: the live evaluator. Receives poses over shared memory
//! ([`posegauge_evaluator::live`]), updates every metric as they arrive, publishes metrics
//! snapshots and health events, and at the end prints (or writes as JSON) the final report, with
//! `--plot` its robustness curve and latency figures. Its exit status says whether the stream
//! scored was complete.

use super::args::{
    HealthArgs, MetricArgs, PlotFormatArg, RunNameArgs, TimingArgs, WaitArg, plot_scale, positive_seconds, topic,
};
use super::failure::{Failure, bad_input, is_stdout, other, plot_failure};
use super::plot::hgrm_files;
use crate::{out, plot};
use clap::Args;
use posegauge_evaluator::live::{ListenError, ListenOptions, listen};
use posegauge_evaluator::report::{EndReason, Robustness};
use posegauge_shared::time::ns_to_s;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
#[command(
    after_help = "Exit status: 0 the run is complete (stream.complete: every sample of both streams from the first to the end of stream was seen), 3 the stream scored is incomplete: a publisher vanished or was interrupted (end reason publisher_died, publisher_interrupted), samples were missed before this evaluator joined or lost in transport, or nothing arrived within --idle-timeout (the text then leads with a PARTIAL RUN / INTERRUPTED UPSTREAM / PUBLISHER DIED / IDLE TIMEOUT line, and the report's stream.coverage says what is missing), 130 this process was interrupted (SIGINT/SIGTERM), 2 bad usage, 1 other failure."
)]
pub(crate) struct ListenArgs {
    /// Topic: the services are posegauge/TOPIC/{reference,estimate,metrics}.
    #[arg(long, value_parser = topic)]
    topic: String,
    #[command(flatten)]
    metrics: MetricArgs,
    #[command(flatten)]
    names: RunNameArgs,
    /// Sleep until notified (event, no CPU while idle) or busy-poll (spin, lowest latency).
    #[arg(long, value_enum, default_value = "event")]
    wait: WaitArg,
    /// Write the final JSON report to FILE (`-` for stdout, which then gets no summary).
    #[arg(long, value_name = "FILE|-")]
    json: Option<PathBuf>,
    /// No status line on stderr.
    #[arg(long)]
    quiet: bool,
    /// Give up when nothing arrives for this long, seconds.
    #[arg(long, value_name = "S", value_parser = positive_seconds)]
    idle_timeout: Option<i64>,
    /// Busy-wait this many microseconds per sample: simulates a slow evaluator (tests lossy delivery).
    #[arg(long, value_name = "US", default_value = "0")]
    simulate_load_us: u32,
    #[command(flatten)]
    timing: TimingArgs,
    /// After the stream ends, write the robustness curve of the final report and the latency
    /// figure to DIR (the .hgrm files go to DIR/hgrm/ unless --hgrm names a folder).
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Image format of --plot.
    #[arg(long, value_enum, default_value = "png", requires = "plot")]
    plot_format: PlotFormatArg,
    /// Scale of the fonts and line widths of --plot (2: twice as large).
    #[arg(long, value_name = "X", default_value = "1", value_parser = plot_scale, requires = "plot")]
    plot_scale: f64,
    #[command(flatten)]
    health: HealthArgs,
}

/// Runs `posegauge listen`: 0 a complete stream, 3 an incomplete one, 130 interrupted.
pub(crate) fn run(args: &ListenArgs) -> Result<ExitCode, Failure> {
    let mut opts = ListenOptions::new(args.topic.clone(), args.metrics.options()?);
    opts.wait = args.wait.into();
    opts.status = !args.quiet;
    opts.idle_timeout_ns = args.idle_timeout;
    opts.simulate_load_ns = i64::from(args.simulate_load_us) * 1000;
    opts.json = args.json.clone();
    opts.run.method = args.names.method.clone().unwrap_or_else(|| opts.run.method.clone());
    opts.run.sequence = args.names.sequence.clone().unwrap_or_else(|| opts.run.sequence.clone());
    opts.hgrm = args.timing.hgrm.clone();
    opts.hlog = args.timing.hlog.clone();
    opts.health = args.health.config()?;
    if let (Some(dir), None) = (&args.plot, &opts.hgrm) {
        opts.hgrm = Some(dir.join("hgrm"));
    }
    let outcome = listen(&opts).map_err(|e| match e {
        ListenError::Config(_) | ListenError::Health(_) => bad_input(e),
        other_error => other(other_error),
    })?;
    let json_to_stdout = is_stdout(args.json.as_deref());
    outcome.report.warnings.iter().for_each(|w| out::warn(&w.message));
    let t = &outcome.transport;
    let nothing = t.reference.received == 0 && t.estimate.received == 0 && !t.reference.ended && !t.estimate.ended;
    if nothing {
        // A report of zeros says nothing useful: say what happened instead (--json still has the report).
        let why = if outcome.publisher_seen {
            "a publisher was connected but sent nothing"
        } else {
            "no publisher was connected (is `posegauge publish --topic` running with this topic?)"
        };
        let when = match t.end_reason {
            EndReason::IdleTimeout => format!("within {} s", ns_to_s(args.idle_timeout.unwrap_or(0))),
            EndReason::Interrupted => "before this evaluator was interrupted".to_string(),
            _ => "before the stream ended".to_string(),
        };
        eprintln!("posegauge: nothing received on topic {} {when}: {why}", args.topic);
    } else if !json_to_stdout {
        out::print(&outcome.report.summary()).map_err(other)?;
    } else if let Some(line) = outcome.report.incomplete_line() {
        // stdout has the JSON: the warning goes to stderr.
        eprintln!("{line}");
    }
    if let (Some(dir), Some(hgrm)) = (&args.plot, &opts.hgrm) {
        let formats = args.plot_format.options(args.plot_scale);
        let mut written = Vec::new();
        if outcome.report.robustness.as_ref().is_some_and(|r| r.section().is_some()) {
            let report = [(args.topic.clone(), outcome.report.clone())];
            written.extend(plot::curve_figures(dir, &report, &formats).map_err(plot_failure)?);
        } else {
            let why = match &outcome.report.robustness {
                Some(Robustness::NotComputed(n)) => n.reason.as_str(),
                _ => "",
            };
            eprintln!("posegauge: no robustness curve to plot: robustness was not computed: {why}");
        }
        written.extend(plot::latency_figures(dir, &hgrm_files(hgrm)?, &formats).map_err(plot_failure)?);
        if !json_to_stdout {
            out::wrote(&written).map_err(other)?;
        }
    }
    // 130 only when this process was interrupted; any other incomplete stream is 3.
    Ok(match outcome.transport.end_reason {
        EndReason::Interrupted => ExitCode::from(130),
        _ if outcome.transport.complete => ExitCode::SUCCESS,
        _ => ExitCode::from(3),
    })
}
