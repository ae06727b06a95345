//! `posegauge bench` and its hidden helper `posegauge bench-peer`: the arguments of the latency
//! and throughput measurement of the pipeline against bare iceoryx2 ([`crate::bench`]), which
//! starts this executable again as the bare publisher and subscriber.

use super::args::{positive_factor, topic};
use super::failure::{Failure, other};
use crate::bench;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub(crate) struct BenchArgs {
    /// Samples per latency run, split among its rounds.
    #[arg(long, value_name = "N", default_value = "20000", value_parser = clap::value_parser!(u64).range(100..=100_000_000))]
    samples: u64,
    /// Alternating bare/pipeline rounds each latency run's samples are split into (a host whose
    /// speed drifts then weighs on both sides alike; ratios are the median of the rounds').
    #[arg(long, value_name = "N", default_value = "4", value_parser = clap::value_parser!(u32).range(1..=100))]
    rounds: u32,
    /// Sample rate of the latency runs, Hz.
    #[arg(long, value_name = "HZ", default_value = "1000", value_parser = positive_factor)]
    rate: f64,
    /// Pin the consumers to core 1 and the producers to core 0 (taskset).
    #[arg(long)]
    pin: bool,
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Skip the best configuration (busy-polling, consumers on core 1 and producers on core 0)
    /// that is otherwise reported beside the default (one more pinned pair without --pin).
    #[arg(long)]
    no_best: bool,
}

#[derive(Args, Debug)]
pub(crate) struct BenchPeerArgs {
    #[arg(long, value_enum)]
    role: bench::PeerRole,
    #[arg(long, value_parser = topic)]
    topic: String,
    #[arg(long, value_enum, default_value = "spin")]
    wait: bench::PeerWait,
    #[arg(long, default_value = "1000")]
    samples: u64,
    #[arg(long, default_value = "1000", value_parser = positive_factor)]
    rate: f64,
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `posegauge bench`.
pub(crate) fn run(args: &BenchArgs) -> Result<ExitCode, Failure> {
    bench::run(&bench::BenchOptions {
        samples: args.samples,
        rounds: args.rounds,
        rate_hz: args.rate,
        pin: args.pin,
        json: args.json.clone(),
        best: !args.no_best,
    })
    .map(|_| ExitCode::SUCCESS)
    .map_err(other)
}

/// One side of the bare iceoryx2 measurement, as `bench` started it.
pub(crate) fn run_peer(args: &BenchPeerArgs) -> Result<ExitCode, Failure> {
    match args.role {
        bench::PeerRole::BarePub => bench::bare_publisher(&args.topic, args.samples, args.rate),
        bench::PeerRole::BareSub => match &args.out {
            Some(out) => bench::bare_subscriber(&args.topic, args.wait, out),
            None => Err(anyhow::anyhow!("--out is required for the bare subscriber")),
        },
    }
    .map(|()| ExitCode::SUCCESS)
    .map_err(other)
}
