//! `posegauge bridge export|import`: a topic's services across hosts over Zenoh
//! ([`crate::bridge`]). Each side runs until SIGINT/SIGTERM and then says what crossed.

use super::args::topic;
use super::failure::{Failure, bad_input, other, write_json};
use crate::bridge::export::{self, ExportOptions};
use crate::bridge::import::{self, ImportOptions};
use crate::bridge::{BridgeError, Link, topic_pattern};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

const LINK_HELP: &str = "Endpoints are Zenoh locators (tcp/HOST:PORT; tls/… and quic/… with the bridge-tls feature). Without --zenoh-config the session is a Zenoh peer that uses only the endpoints given (multicast and gossip scouting off), declares a link lost after 2 s of silence (lease), and retries connecting every 1-4 s, so either side may start first. --zenoh-config FILE (JSON5, Zenoh's own format) replaces those defaults: peers, TLS, scouting, lease; --connect/--listen are added to it.";

#[derive(Args, Debug)]
pub(crate) struct BridgeArgs {
    #[command(subcommand)]
    command: BridgeCommand,
}

#[derive(Subcommand, Debug)]
enum BridgeCommand {
    /// On the robot: forward the local posegauge/TOPIC/{reference,estimate} services to Zenoh.
    Export(ExportArgs),
    /// On the station: recreate the robots' topics locally, so listen, monitor and doctor work here.
    Import(ImportArgs),
}

/// Where a bridge meets the other side.
#[derive(Args, Debug)]
struct LinkArgs {
    /// Zenoh endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeat for several).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeat for several).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// A full Zenoh configuration (JSON5) instead of posegauge's defaults.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
}

impl LinkArgs {
    fn link(&self) -> Result<Link, Failure> {
        if self.connect.is_empty() && self.listen.is_empty() && self.zenoh_config.is_none() {
            return Err(bad_input(anyhow::anyhow!(
                "say where the other side is: --connect ENDPOINT, --listen ENDPOINT or --zenoh-config FILE"
            )));
        }
        Ok(Link { connect: self.connect.clone(), listen: self.listen.clone(), config: self.zenoh_config.clone() })
    }
}

#[derive(Args, Debug)]
#[command(after_help = format!("{LINK_HELP}\n\nThe producer's samples cross as their wire bytes (WIRE.md, \"Across hosts\"); the station's evaluator counts every loss on the way. Lossy by default: a slow station or link never blocks the robot.\n\nExit status: 0 stopped by SIGINT/SIGTERM, 2 bad usage, 1 other failure."))]
struct ExportArgs {
    /// Topic to forward (repeat for several).
    #[arg(long, value_parser = topic, required = true)]
    topic: Vec<String>,
    #[command(flatten)]
    link: LinkArgs,
    /// Backpressure instead of loss: a congested link blocks this bridge, and a lossless producer behind it.
    #[arg(long)]
    lossless: bool,
    /// Republish the station's metrics and health on this host (posegauge/TOPIC/{metrics,health}), so the robot can act on the station's verdicts and a lossless producer sees its end of stream taken.
    #[arg(long)]
    return_health: bool,
    /// Write what crossed as JSON to FILE (`-` for stdout) when stopped.
    #[arg(long, value_name = "FILE|-")]
    json: Option<PathBuf>,
    /// No status lines on stderr.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
#[command(after_help = format!("{LINK_HELP}\n\nA stream exists here while its robot producer is connected: a producer that dies, a killed robot bridge or a lost link ends it, and `listen` here reports publisher_died (exit 3). With --await-reconnect the streams stay open through an outage and go on when the robot bridge is back; what was sent meanwhile is counted lost. The station report's timing.transport is this host's hop and timing.link the link's (also in --json), on the robot clock carried over by round trips, so no latency mixes two hosts' clocks.\n\nExit status: 0 stopped by SIGINT/SIGTERM, 2 bad usage, 1 other failure."))]
struct ImportArgs {
    /// Topic to recreate, or a glob (`robot*`, `*`) for every matching robot (repeat for several).
    #[arg(long, value_parser = topic_pattern, required = true)]
    topic: Vec<String>,
    #[command(flatten)]
    link: LinkArgs,
    /// Never drop: a full queue or evaluator buffer backpressures the link (pair with export --lossless).
    #[arg(long)]
    lossless: bool,
    /// Keep a topic's streams open while its robot bridge is gone, and go on when it comes back.
    #[arg(long)]
    await_reconnect: bool,
    /// Write what crossed (counts, link latency, clock round trip) as JSON to FILE (`-` for stdout) when stopped.
    #[arg(long, value_name = "FILE|-")]
    json: Option<PathBuf>,
    /// No status lines on stderr.
    #[arg(long)]
    quiet: bool,
}

fn failure(e: BridgeError) -> Failure {
    match e {
        BridgeError::Config(_) => bad_input(e),
        other_error => other(other_error),
    }
}

/// Runs `posegauge bridge …`.
pub(crate) fn run(args: &BridgeArgs) -> Result<ExitCode, Failure> {
    match &args.command {
        BridgeCommand::Export(a) => {
            let opts = ExportOptions {
                topics: a.topic.clone(),
                link: a.link.link()?,
                lossless: a.lossless,
                return_health: a.return_health,
                quiet: a.quiet,
            };
            let summary = export::run(&opts).map_err(failure)?;
            if !a.quiet {
                for s in &summary.streams {
                    eprintln!(
                        "posegauge: bridge export: {}/{}: {} forwarded, {} refused by zenoh",
                        s.topic, s.stream, s.forwarded, s.refused
                    );
                }
            }
            if let Some(path) = &a.json {
                write_json(&summary, path)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        BridgeCommand::Import(a) => {
            let opts = ImportOptions {
                patterns: a.topic.clone(),
                link: a.link.link()?,
                lossless: a.lossless,
                await_reconnect: a.await_reconnect,
                quiet: a.quiet,
            };
            let summary = import::run(&opts).map_err(failure)?;
            if !a.quiet {
                for t in &summary.topics {
                    let (r, e) = (&t.reference, &t.estimate);
                    eprintln!(
                        "posegauge: bridge import: {}: republished {} reference, {} estimate; rejected {}, dropped {}; link p50 {} ns",
                        t.topic,
                        r.republished,
                        e.republished,
                        r.rejected + e.rejected,
                        r.dropped + e.dropped,
                        t.link.p50.map_or("-".to_string(), |v| v.to_string())
                    );
                }
            }
            if let Some(path) = &a.json {
                write_json(&summary, path)?;
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
