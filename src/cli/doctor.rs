//! `posegauge doctor`: the arguments of the check of this host's posegauge services against this
//! build's wire contract, done by [`crate::doctor`]; exit 3 when a service differs.

use super::args::topic;
use super::failure::{Failure, other};
use clap::Args;
use std::process::ExitCode;

#[derive(Args, Debug)]
#[command(
    after_help = "For each service (publish-subscribe and event halves of posegauge/T/{reference,estimate,metrics}): wire version, payload type name, size and alignment, QoS, and the processes of its publishers and subscribers; a service that differs from this build's contract (WIRE.md) is explained with the fix.\n\nExit status: 0 every service found is compatible, 3 a service differs (or --topic has no service), 2 bad usage, 1 other failure."
)]
pub(crate) struct DoctorArgs {
    /// Only this topic.
    #[arg(long, value_parser = topic)]
    topic: Option<String>,
    /// Print JSON (schema posegauge.doctor/1) instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `posegauge doctor`: 0 every service compatible, 3 one differs.
pub(crate) fn run(args: &DoctorArgs) -> Result<ExitCode, Failure> {
    crate::doctor::run(args.topic.as_deref(), args.json)
        .map(|healthy| if healthy { ExitCode::SUCCESS } else { ExitCode::from(3) })
        .map_err(other)
}
