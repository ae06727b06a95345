//! The `posegauge` command line: the commands and their dispatch. Each command's arguments and
//! driver are in [`cli`] (one module per command); the engines they drive are the modules below.
//!
//! Exit status: 0 success; 2 bad usage or bad input (with the message); 1 any other failure.

mod bench;
#[cfg(feature = "bridge")]
mod bridge;
mod cli;
mod doctor;
mod info;
mod monitor;
mod out;
mod plot;
mod runs;
mod save;
mod table;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "posegauge",
    version,
    about = "Evaluate SLAM and odometry trajectories: evo-exact ATE/RPE, KITTI drift and the SubT-MRS robustness metric."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Evaluate one or many estimates against a reference trajectory read from files.
    Eval(cli::eval::EvalArgs),
    /// Build a leaderboard (method × sequence) from saved JSON reports.
    Table(cli::table::TableArgs),
    /// Publish poses (files or a built-in scenario) to a live evaluator over shared memory.
    Publish(cli::publish::PublishArgs),
    /// Evaluate live: receive poses over shared memory and update every metric as they arrive.
    Listen(cli::listen::ListenArgs),
    /// Run a live evaluation of a built-in scenario: an evaluator and a publisher process.
    Demo(cli::demo::DemoArgs),
    /// Describe trajectory files (format, poses, stamps, rate, gaps, path length, hints) and convert between formats.
    Info(info::InfoArgs),
    /// Draw figures (PNG, SVG): trajectories, APE/RPE, velocity errors, motion, robustness curves, latency.
    Plot(cli::plot::PlotArgs),
    /// List the posegauge topics on this host and check each service against this build's wire contract.
    Doctor(cli::doctor::DoctorArgs),
    /// Watch the health and live metrics of running evaluators (`listen`) on one or more topics.
    Monitor(cli::monitor::MonitorArgs),
    /// Measure the pipeline's latency against bare iceoryx2, side by side, and its throughput.
    Bench(cli::bench::BenchArgs),
    /// Carry topics between hosts over Zenoh: `export` on the robot, `import` on the station.
    #[cfg(feature = "bridge")]
    Bridge(cli::bridge::BridgeArgs),
    /// One side of `posegauge bench`'s bare iceoryx2 measurement (started by `bench`).
    #[command(hide = true)]
    BenchPeer(cli::bench::BenchPeerArgs),
}

/// glibc raises its mmap threshold (up to 32 MiB) each time a large block is freed; blocks of that
/// size then come from the allocating thread's arena and stay there when freed. A batch run frees
/// and allocates per-pose vectors on several threads: at 1M poses it peaked 35 MiB higher. A fixed
/// threshold (glibc's default, 128 KiB) keeps every large block mmapped, returned when freed.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn fix_mmap_threshold() {
    // SAFETY: mallopt sets an allocator parameter and touches no memory of ours; it is called
    // before any other thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

fn main() -> ExitCode {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fix_mmap_threshold();
    let parsed = Cli::parse();
    let result = match &parsed.command {
        Command::Eval(args) => cli::eval::run(args),
        Command::Table(args) => cli::table::run(args).map(|()| ExitCode::SUCCESS),
        Command::Publish(args) => cli::publish::run(args),
        Command::Listen(args) => cli::listen::run(args),
        Command::Demo(args) => cli::demo::run(args),
        Command::Plot(args) => cli::plot::run(args).map(|()| ExitCode::SUCCESS),
        Command::Info(args) => info::run(args),
        Command::Doctor(args) => cli::doctor::run(args),
        Command::Monitor(args) => cli::monitor::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::BenchPeer(args) => cli::bench::run_peer(args),
        #[cfg(feature = "bridge")]
        Command::Bridge(args) => cli::bridge::run(args),
    };
    match result {
        Ok(code) => code,
        Err(f) if out::is_broken_pipe(&f.error) => out::quiet_exit(),
        Err(f) => {
            eprintln!("posegauge: error: {:#}", f.error);
            ExitCode::from(f.status)
        }
    }
}
