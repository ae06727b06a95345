//! The `posegauge` command line.
//!
//! Exit status: 0 success; 2 bad usage or bad input (with the message); 1 any other failure.

mod bench;
mod doctor;
mod info;
mod monitor;
mod out;
mod plot;
mod runs;
mod save;
mod table;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand, ValueEnum};
use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::associate::{AssociationMethod, AssociationOptions};
use posegauge_evaluator::eval::{EvalOptions, RobustnessAlign, evaluate, evaluate_with_series};
use posegauge_evaluator::live::{ListenError, ListenOptions, listen};
use posegauge_evaluator::relative::{DeltaUnit, PairOptions};
use posegauge_evaluator::report::{EndReason, Report, RunSection, WaitMode};
use posegauge_evaluator::robustness::{AngularFrame, RobustnessOptions, Thresholds};
use posegauge_evaluator::series::PlotSeries;
use posegauge_publisher::replay::{Delivery, Pacing, ReplayError, ReplayOptions, replay};
use posegauge_publisher::scenario::{ScenarioConfig, ScenarioName, generate};
use posegauge_shared::Trajectory;
use posegauge_shared::clock::MonotonicClock;
use posegauge_shared::formats::{BagStamps, Format, ReadOptions, read_trajectory};
use posegauge_shared::spline::SplineKind;
use posegauge_shared::time::{ns_to_s, parse_seconds_ns};
use posegauge_shared::wire::validate_topic;
use std::io::Write as _;
use std::path::{Path, PathBuf};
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
    Eval(EvalArgs),
    /// Build a leaderboard (method × sequence) from saved JSON reports.
    Table(TableArgs),
    /// Publish poses (files or a built-in scenario) to a live evaluator over shared memory.
    Publish(PublishArgs),
    /// Evaluate live: receive poses over shared memory and update every metric as they arrive.
    Listen(ListenArgs),
    /// Run a live evaluation of a built-in scenario: an evaluator and a publisher process.
    Demo(DemoArgs),
    /// Describe trajectory files (format, poses, stamps, rate, gaps, path length, hints) and convert between formats.
    Info(info::InfoArgs),
    /// Draw figures (PNG, SVG): trajectories, APE/RPE, velocity errors, motion, robustness curves, latency.
    Plot(PlotArgs),
    /// List the posegauge topics on this host and check each service against this build's wire contract.
    Doctor(DoctorArgs),
    /// Watch the health and live metrics of running evaluators (`listen`) on one or more topics.
    Monitor(MonitorArgs),
    /// Measure the pipeline's latency against bare iceoryx2, side by side, and its throughput.
    Bench(BenchArgs),
    /// One side of `posegauge bench`'s bare iceoryx2 measurement (started by `bench`).
    #[command(hide = true)]
    BenchPeer(BenchPeerArgs),
}

#[derive(Args, Debug)]
#[command(
    after_help = "For each service (publish-subscribe and event halves of posegauge/T/{reference,estimate,metrics}): wire version, payload type name, size and alignment, QoS, and the processes of its publishers and subscribers; a service that differs from this build's contract (WIRE.md) is explained with the fix.\n\nExit status: 0 every service found is compatible, 3 a service differs (or --topic has no service), 2 bad usage, 1 other failure."
)]
struct DoctorArgs {
    /// Only this topic.
    #[arg(long, value_parser = topic)]
    topic: Option<String>,
    /// Print JSON (schema posegauge.doctor/1) instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
#[command(
    after_help = "Reads posegauge/TOPIC/metrics (the evaluator's snapshots, about every 100 ms) and posegauge/TOPIC/health (one event per change of a health rule) of every --topic; start order does not matter. On a terminal: one refreshed block per topic (NO_COLOR turns the colours off); otherwise one line per health change and at most one per snapshot a second. --json-lines: one JSON object per line, each with `type` (snapshot, health, gap, rejected, end) and `level` (ok, warn, error). A slow monitor never slows the evaluator: it loses old values, and says how many health events it lost.\n\nExit status: 0 every topic's evaluator finished (sent its final snapshot), 3 --idle-timeout passed without a message from a topic that had not finished, 4 --exit-on reached (the rule is named on stderr), 130 interrupted (SIGINT/SIGTERM), 2 bad usage, 1 other failure."
)]
struct MonitorArgs {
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

#[derive(Args, Debug)]
struct BenchArgs {
    /// Samples per latency run.
    #[arg(long, value_name = "N", default_value = "20000", value_parser = clap::value_parser!(u64).range(100..=100_000_000))]
    samples: u64,
    /// Sample rate of the latency runs, Hz.
    #[arg(long, value_name = "HZ", default_value = "1000", value_parser = positive_factor)]
    rate: f64,
    /// Pin the consumers to core 1 and the producers to core 0 (taskset).
    #[arg(long)]
    pin: bool,
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct BenchPeerArgs {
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

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum FormatArg {
    Auto,
    Tum,
    Kitti,
    Euroc,
}

impl FormatArg {
    fn format(self) -> Option<Format> {
        match self {
            FormatArg::Auto => None,
            FormatArg::Tum => Some(Format::Tum),
            FormatArg::Kitti => Some(Format::Kitti),
            FormatArg::Euroc => Some(Format::Euroc),
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum AssociateArg {
    Nearest,
    Interpolate,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum AlignArg {
    None,
    Origin,
    Se3,
    Sim3,
    Scale,
    Posyaw,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum DeltaUnitArg {
    Frames,
    Meters,
    Degrees,
    Radians,
    Seconds,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum SplineArg {
    Se3,
    Split,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum FrameArg {
    World,
    Body,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum RobustnessAlignArg {
    None,
    Origin,
    Se3,
}

/// Seconds as given on the command line, parsed exactly into nanoseconds.
fn seconds(s: &str) -> Result<i64, String> {
    parse_seconds_ns(s).map_err(|e| format!("{e}: expected seconds such as 0.01"))
}

fn positive_seconds(s: &str) -> Result<i64, String> {
    let ns = seconds(s)?;
    if ns > 0 { Ok(ns) } else { Err("expected a positive number of seconds".into()) }
}

fn non_negative_seconds(s: &str) -> Result<i64, String> {
    let ns = seconds(s)?;
    if ns >= 0 { Ok(ns) } else { Err("expected a number of seconds ≥ 0".into()) }
}

/// Knots at least 1 ms apart: the work per sample grows with the bridged gap divided by the
/// spacing, so a nanosecond spacing would turn a one-second gap into 10⁹ knots.
fn knot_spacing(s: &str) -> Result<i64, String> {
    let ns = seconds(s)?;
    if ns >= 1_000_000 { Ok(ns) } else { Err("expected a knot spacing of at least 0.001 s".into()) }
}

fn thresholds(s: &str) -> Result<Thresholds, String> {
    let parts: Vec<&str> = s.split(':').collect();
    let [a, b, c] = parts.as_slice() else {
        return Err("expected START:END:STEP, e.g. 0:1:0.01".into());
    };
    let num = |x: &str| x.trim().parse::<f64>().map_err(|_| format!("{x:?} is not a number"));
    let (start, end, step) = (num(a)?, num(b)?, num(c)?);
    if !(start.is_finite() && end.is_finite() && step.is_finite()) || start < 0.0 || step <= 0.0 || end < start {
        return Err("expected 0 ≤ START ≤ END and STEP > 0".into());
    }
    if (end - start) / step > 1e7 {
        return Err("more than 10 million thresholds: use a larger STEP".into());
    }
    Ok(Thresholds { start, end, step })
}

/// How trajectory files are read (shared by `eval` and `publish`).
#[derive(Args, Debug, Clone)]
struct InputArgs {
    /// Format of both files (auto: decided by content).
    #[arg(long, value_enum, default_value = "auto")]
    format: FormatArg,
    /// Format of the reference file (overrides --format).
    #[arg(long, value_enum)]
    ref_format: Option<FormatArg>,
    /// Format of the estimate file (overrides --format).
    #[arg(long, value_enum)]
    est_format: Option<FormatArg>,
    /// Times file (one time in seconds a line) for KITTI files, which have no stamps.
    #[arg(long, value_name = "FILE")]
    kitti_times: Option<PathBuf>,
    /// Accept files whose stamps are not in order by sorting them first.
    #[arg(long)]
    sort: bool,
    /// Topic to read when the reference is a ROS 2 bag (a rosbag2 folder or an .mcap file):
    /// nav_msgs/Odometry, geometry_msgs/PoseStamped, PoseWithCovarianceStamped or
    /// TransformStamped; for tf2_msgs/TFMessage `/tf:PARENT.CHILD`.
    #[arg(long, value_name = "TOPIC")]
    ref_topic: Option<String>,
    /// Topic to read when the estimate is a ROS 2 bag (as --ref-topic).
    #[arg(long, value_name = "TOPIC")]
    est_topic: Option<String>,
    /// Stamps of poses read from a ROS 2 bag: header (header.stamp, sensor time) or log (when
    /// the bag recorded the message).
    #[arg(long, value_name = "header|log", default_value = "header")]
    bag_stamps: BagStamps,
}

impl InputArgs {
    fn read(&self, path: &Path, format: Option<FormatArg>, topic: Option<&String>) -> Result<Trajectory, Failure> {
        let opts = ReadOptions {
            format: format.unwrap_or(self.format).format(),
            kitti_times: self.kitti_times.clone(),
            sort: self.sort,
            topic: topic.cloned(),
            bag_stamps: self.bag_stamps,
        };
        read_trajectory(path, &opts).map_err(bad_input)
    }

    /// Reads a reference with its format and topic options.
    fn read_reference(&self, path: &Path) -> Result<Trajectory, Failure> {
        self.read(path, self.ref_format, self.ref_topic.as_ref())
    }

    /// Reads an estimate with its format and topic options.
    fn read_estimate(&self, path: &Path) -> Result<Trajectory, Failure> {
        self.read(path, self.est_format, self.est_topic.as_ref())
    }

    /// Reads the two files on two threads (they are independent).
    fn read_pair(
        &self,
        reference: Option<&Path>,
        estimate: Option<&Path>,
    ) -> Result<(Option<Trajectory>, Option<Trajectory>), Failure> {
        std::thread::scope(|s| {
            let est = s.spawn(|| estimate.map(|p| self.read_estimate(p)).transpose());
            let reference = reference.map(|p| self.read_reference(p)).transpose();
            let est = est.join().unwrap_or_else(|_| Err(other(anyhow::anyhow!("the estimate reader panicked"))));
            Ok((reference?, est?))
        })
    }
}

/// Every metric option (shared by `eval` and `listen`).
#[derive(Args, Debug, Clone)]
struct MetricArgs {
    /// Time association.
    #[arg(long = "associate", value_enum, default_value = "nearest")]
    associate: AssociateArg,
    /// Largest |Δt| of a nearest pair, seconds.
    #[arg(long, value_name = "S", default_value = "0.01", value_parser = non_negative_seconds, allow_hyphen_values = true)]
    max_dt: i64,
    /// Largest reference bracket bridged by interpolation, seconds.
    #[arg(long, value_name = "S", default_value = "0.1", value_parser = positive_seconds, allow_hyphen_values = true)]
    max_gap: i64,
    /// Offset added to the estimate stamps, seconds.
    #[arg(long, value_name = "S", default_value = "0", value_parser = seconds, allow_hyphen_values = true)]
    t_offset: i64,
    /// Alignment of the estimate for APE/RPE.
    #[arg(long, value_enum, default_value = "se3")]
    align: AlignArg,
    /// Fit the alignment on the first N matched pairs only.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    n_to_align: Option<u64>,
    /// RPE delta.
    #[arg(long, value_name = "D", default_value = "1", allow_hyphen_values = true)]
    delta: f64,
    /// Unit of the RPE delta.
    #[arg(long, value_enum, default_value = "frames")]
    delta_unit: DeltaUnitArg,
    /// RPE over every start index instead of consecutive pairs.
    #[arg(long)]
    all_pairs: bool,
    /// Choose RPE pairs on the reference instead of the estimate.
    #[arg(long)]
    pairs_from_reference: bool,
    /// Robustness: the authors' discrete threshold sweep instead of the exact closed form.
    #[arg(long, value_name = "START:END:STEP", value_parser = thresholds)]
    thresholds: Option<Thresholds>,
    /// Robustness: spline on SE(3) or separate R³ and SO(3) splines (the authors' code).
    #[arg(long, value_enum, default_value = "se3")]
    spline: SplineArg,
    /// Robustness: frame of the angular velocity compared.
    #[arg(long, value_enum, default_value = "world")]
    angular_frame: FrameArg,
    /// Robustness: alignment of the estimate before fitting its spline.
    #[arg(long, value_enum, default_value = "none")]
    robustness_align: RobustnessAlignArg,
    /// Robustness: knot spacing, seconds (at least 0.001).
    #[arg(long, value_name = "S", default_value = "0.1", value_parser = knot_spacing, allow_hyphen_values = true)]
    knot_spacing: i64,
    /// Robustness: largest sample gap bridged by a control pose, seconds (inclusive).
    #[arg(long, value_name = "S", default_value = "0.3", value_parser = non_negative_seconds, allow_hyphen_values = true)]
    knot_max_gap: i64,
    /// Also compute KITTI odometry segment drift (100…800 m of reference path).
    #[arg(long)]
    kitti: bool,
    /// Also compute rpg_trajectory_evaluation sub-trajectory errors (10…50 % of the path).
    #[arg(long)]
    rpg: bool,
}

/// The names a report's `run` section carries (shared by `eval` and `listen`).
#[derive(Args, Debug, Clone)]
struct RunNameArgs {
    /// Method name in the report's run.method (default: the estimate file's stem, or the folder's
    /// name for the files of an estimate folder; live: the topic).
    #[arg(long, value_name = "NAME")]
    method: Option<String>,
    /// Sequence name in the report's run.sequence (default: the reference file's folder; live: the topic).
    #[arg(long, value_name = "NAME")]
    sequence: Option<String>,
}

#[derive(Args, Debug)]
#[command(
    after_help = "With several estimates (repeated --est, or a folder: its .txt/.csv/.tum/.kitti/.mcap files in natural order, the reference left out) every run is evaluated on all cores, a progress bar shows on a terminal, and --json writes one document (schema posegauge.runs/1) with each run's report and the aggregate (mean and population std over runs).\n\nExit status: 0 success, 2 bad usage or bad input (with several estimates: also when any run failed, after writing the others), 1 other failure."
)]
struct EvalArgs {
    /// Reference (ground-truth) trajectory file.
    #[arg(long = "ref", value_name = "REF")]
    reference: PathBuf,
    /// Estimated trajectory file, or a folder of them; repeat for several runs.
    #[arg(long = "est", value_name = "EST", required = true)]
    estimates: Vec<PathBuf>,
    #[command(flatten)]
    input: InputArgs,
    #[command(flatten)]
    metrics: MetricArgs,
    #[command(flatten)]
    names: RunNameArgs,
    /// Write the JSON report to FILE (`-` for stdout, which then gets no summary).
    #[arg(long, value_name = "FILE|-")]
    json: Option<PathBuf>,
    /// Threads for several runs (default: one per core).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    jobs: Option<u32>,
    /// Also write the figures of every run to DIR (as `posegauge plot --ref … --est …`).
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Image format of --plot.
    #[arg(long, value_enum, default_value = "png", requires = "plot")]
    plot_format: PlotFormatArg,
    /// Scale of the fonts and line widths of --plot (2: twice as large).
    #[arg(long, value_name = "X", default_value = "1", value_parser = plot_scale, requires = "plot")]
    plot_scale: f64,
    #[command(flatten)]
    crop: CropArgs,
    /// Write every APE error (one row per matched pose) and RPE error (one row per pair, with
    /// both stamps) to FILE.csv (evo's --save_results); with several estimates FILE is a folder
    /// that gets LABEL_errors.csv per run.
    #[arg(long, value_name = "FILE.csv")]
    save_errors: Option<PathBuf>,
    /// Write the estimate under the APE/RPE alignment, every pose stamped as evaluated (with
    /// --t-offset), in the estimate's format (a bag's as TUM) to FILE (evo's --save_as_tum); with
    /// several estimates FILE is a folder that gets LABEL_aligned.EXT per run.
    #[arg(long, value_name = "FILE")]
    save_aligned: Option<PathBuf>,
}

/// evo's `--t_start`/`--t_end` (shared by `eval` and `plot`).
#[derive(Args, Debug, Clone, Default)]
struct CropArgs {
    /// Evaluate only the poses from S seconds after the reference's first stamp on (evo's
    /// --t_start); estimate stamps count with --t-offset added.
    #[arg(long, value_name = "S", value_parser = seconds, allow_hyphen_values = true)]
    t_start: Option<i64>,
    /// Evaluate only the poses up to S seconds after the reference's first stamp (evo's --t_end).
    #[arg(long, value_name = "S", value_parser = seconds, allow_hyphen_values = true)]
    t_end: Option<i64>,
}

impl CropArgs {
    /// Both trajectories cut to the window, or `None` when no window was asked for.
    fn apply(
        &self,
        reference: &Trajectory,
        estimate: &Trajectory,
        t_offset_ns: i64,
        estimate_path: &Path,
        reference_path: &Path,
    ) -> anyhow::Result<Option<(Trajectory, Trajectory)>> {
        if self.t_start.is_none() && self.t_end.is_none() {
            return Ok(None);
        }
        let s = |ns: Option<i64>| ns.map_or("-".to_string(), |ns| ns_to_s(ns).to_string());
        if let (Some(a), Some(b)) = (self.t_start, self.t_end)
            && b <= a
        {
            anyhow::bail!("--t-end {} s is not after --t-start {} s", s(Some(b)), s(Some(a)));
        }
        let no_stamps = |path: &Path| {
            anyhow::anyhow!(
                "--t-start/--t-end need stamps, and {} has none (a KITTI file: give --kitti-times)",
                path.display()
            )
        };
        let stamps = reference.stamps_ns.as_deref().ok_or_else(|| no_stamps(reference_path))?;
        let (Some(&first), Some(&last)) = (stamps.first(), stamps.last()) else {
            anyhow::bail!("the reference {} has no pose", reference_path.display());
        };
        let from = self.t_start.map(|t| first.saturating_add(t));
        let to = self.t_end.map(|t| first.saturating_add(t));
        let window = match (self.t_start, self.t_end) {
            (Some(_), Some(_)) => format!("between {} s and {} s", s(self.t_start), s(self.t_end)),
            (Some(_), None) => format!("from {} s on", s(self.t_start)),
            _ => format!("up to {} s", s(self.t_end)),
        } + " after the reference's first stamp";
        let cut_reference = reference.within(from, to).ok_or_else(|| no_stamps(reference_path))?;
        if cut_reference.is_empty() {
            anyhow::bail!("no reference pose {window}: the reference spans {} s", ns_to_s(last.saturating_sub(first)));
        }
        let shift = |t: Option<i64>| t.map(|t| t.saturating_sub(t_offset_ns));
        let cut_estimate = estimate.within(shift(from), shift(to)).ok_or_else(|| no_stamps(estimate_path))?;
        if cut_estimate.is_empty() {
            anyhow::bail!("no pose of the estimate {} {window}", estimate_path.display());
        }
        Ok(Some((cut_reference, cut_estimate)))
    }
}

#[derive(Args, Debug)]
#[command(
    after_help = "Reports are `posegauge eval`/`listen` JSON files (posegauge.report/1) or many-run documents (posegauge.runs/1); runs are grouped by run.method and run.sequence (set them with --method/--sequence when evaluating). Runs evaluated with different metric options (association, alignment, RPE delta and pairs, robustness settings: whatever changes the chosen metric) are refused in one table, naming the option and the reports on each side, unless --mixed-options.\n\nExit status: 0 success, 2 bad usage or a file that is not a report, 1 other failure."
)]
struct TableArgs {
    /// JSON reports to rank.
    #[arg(value_name = "REPORT.json", required = true)]
    reports: Vec<PathBuf>,
    /// The metric in the cells.
    #[arg(long, value_enum, default_value = "ate")]
    metric: table::TableMetric,
    /// Output format.
    #[arg(long, value_enum, default_value = "md")]
    format: table::TableFormat,
    /// Decimals in Markdown and LaTeX (CSV keeps full precision).
    #[arg(long, value_name = "N", default_value = "3", value_parser = clap::value_parser!(u8).range(0..=17))]
    digits: u8,
    /// Write the table to FILE instead of stdout.
    #[arg(long, short, value_name = "FILE")]
    output: Option<PathBuf>,
    /// Show each entry's spread: `mean ± std (n=N)`, the population std over its runs (CSV: SEQ_std and SEQ_n columns).
    #[arg(long)]
    spread: bool,
    /// Combine runs evaluated with different metric options (alignment, association, RPE delta, robustness settings) in one table, with a warning, instead of refusing.
    #[arg(long)]
    mixed_options: bool,
}

impl MetricArgs {
    fn options(&self) -> EvalOptions {
        EvalOptions {
            association: AssociationOptions {
                method: match self.associate {
                    AssociateArg::Nearest => AssociationMethod::Nearest,
                    AssociateArg::Interpolate => AssociationMethod::Interpolate,
                },
                max_dt_ns: self.max_dt,
                max_gap_ns: self.max_gap,
                t_offset_ns: self.t_offset,
            },
            align: match self.align {
                AlignArg::None => AlignMethod::None,
                AlignArg::Origin => AlignMethod::Origin,
                AlignArg::Se3 => AlignMethod::Se3,
                AlignArg::Sim3 => AlignMethod::Sim3,
                AlignArg::Scale => AlignMethod::Scale,
                AlignArg::Posyaw => AlignMethod::Posyaw,
            },
            n_to_align: self.n_to_align.map(|n| n as usize),
            rpe: PairOptions {
                delta: self.delta,
                unit: match self.delta_unit {
                    DeltaUnitArg::Frames => DeltaUnit::Frames,
                    DeltaUnitArg::Meters => DeltaUnit::Meters,
                    DeltaUnitArg::Degrees => DeltaUnit::Degrees,
                    DeltaUnitArg::Radians => DeltaUnit::Radians,
                    DeltaUnitArg::Seconds => DeltaUnit::Seconds,
                },
                all_pairs: self.all_pairs,
            },
            pairs_from_reference: self.pairs_from_reference,
            robustness: RobustnessOptions {
                knot_spacing_ns: self.knot_spacing,
                knot_max_gap_ns: self.knot_max_gap,
                spline: match self.spline {
                    SplineArg::Se3 => SplineKind::Se3,
                    SplineArg::Split => SplineKind::Split,
                },
                angular_frame: match self.angular_frame {
                    FrameArg::World => AngularFrame::World,
                    FrameArg::Body => AngularFrame::Body,
                },
                ..RobustnessOptions::default()
            },
            robustness_align: match self.robustness_align {
                RobustnessAlignArg::None => RobustnessAlign::None,
                RobustnessAlignArg::Origin => RobustnessAlign::Origin,
                RobustnessAlignArg::Se3 => RobustnessAlign::Se3,
            },
            thresholds: self.thresholds,
            kitti: self.kitti,
            rpg: self.rpg,
            require_pairs: true,
        }
    }
}

fn topic(s: &str) -> Result<String, String> {
    validate_topic(s).map(|()| s.to_string()).map_err(|e| e.to_string())
}

fn scenario_name(s: &str) -> Result<ScenarioName, String> {
    s.parse::<ScenarioName>().map_err(|e| {
        let names: Vec<&str> = ScenarioName::ALL.iter().map(|n| n.name()).collect();
        format!("{e}; expected one of {}", names.join(", "))
    })
}

fn positive_factor(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err("expected a positive factor such as 1.0 (real time) or 10".into()),
    }
}

/// A built-in scenario (shared by `publish` and `demo`).
#[derive(Args, Debug, Clone)]
struct ScenarioArgs {
    /// Built-in synthetic scenario: corridor, multi-floor, drone, dropout, smoke or block-lidar.
    #[arg(long, value_name = "NAME", value_parser = scenario_name)]
    scenario: Option<ScenarioName>,
    /// Scenario duration, seconds.
    #[arg(long, value_name = "S", default_value = "60", value_parser = positive_seconds, allow_hyphen_values = true)]
    duration: i64,
    /// Scenario noise seed (the same seed gives the same trajectories).
    #[arg(long, value_name = "N", default_value = "1")]
    seed: u64,
}

#[derive(Args, Debug)]
#[command(
    group(clap::ArgGroup::new("source").required(true).multiple(true).args(["reference", "estimate", "scenario"])),
    after_help = "Exit status: 0 success (a lossy replay that no evaluator received warns on stderr), 2 bad usage or bad input, 3 a lossless replay lost its evaluator, or --require-evaluator and no evaluator received any pose, 130 interrupted (SIGINT/SIGTERM to this process; the evaluator reports the stream as interrupted upstream), 1 other failure."
)]
struct PublishArgs {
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

/// Timing files (shared by `publish` and `listen`).
#[derive(Args, Debug, Clone)]
struct TimingArgs {
    /// Write each latency histogram as an HdrHistogram percentile distribution, DIR/SERIES.hgrm (values in µs).
    #[arg(long, value_name = "DIR")]
    hgrm: Option<PathBuf>,
    /// Write an HdrHistogram interval log (one tagged histogram per series per second, compressed V2).
    #[arg(long, value_name = "FILE")]
    hlog: Option<PathBuf>,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum WaitArg {
    Event,
    Spin,
}

#[derive(Args, Debug)]
#[command(
    after_help = "Exit status: 0 the run is complete (stream.complete: every sample of both streams from the first to the end of stream was seen), 3 the stream scored is incomplete: a publisher vanished or was interrupted (end reason publisher_died, publisher_interrupted), samples were missed before this evaluator joined or lost in transport, or nothing arrived within --idle-timeout (the text then leads with a PARTIAL RUN / INTERRUPTED UPSTREAM / PUBLISHER DIED / IDLE TIMEOUT line, and the report's stream.coverage says what is missing), 130 this process was interrupted (SIGINT/SIGTERM), 2 bad usage, 1 other failure."
)]
struct ListenArgs {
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

/// The windowed metrics and health rules of `listen` (README, "Health").
#[derive(Args, Debug, Clone)]
struct HealthArgs {
    /// Window of the windowed metrics in the metrics snapshot, seconds of stream time.
    #[arg(long, value_name = "S", help_heading = "Health")]
    window: Option<f64>,
    /// Speed limit of the platform, m/s (rule speed: WARN above it, ERROR above 1.5×; default 10).
    #[arg(long, value_name = "M_PER_S", help_heading = "Health")]
    max_speed: Option<f64>,
    /// Angular-rate limit, degrees/s (rule angular_rate; default 720).
    #[arg(long, value_name = "DEG_PER_S", help_heading = "Health")]
    max_angular_rate: Option<f64>,
    /// Acceleration limit, m/s² (rule acceleration; default 30).
    #[arg(long, value_name = "M_PER_S2", help_heading = "Health")]
    max_acceleration: Option<f64>,
    /// Expected estimate rate, Hz (rule estimate_rate; default: learned from the first 32 intervals).
    #[arg(long, value_name = "HZ", help_heading = "Health")]
    expected_rate: Option<f64>,
    /// Every health setting from a TOML file: top-level keys and a `[RULE]` table per rule.
    #[arg(long, value_name = "FILE", help_heading = "Health")]
    health: Option<PathBuf>,
    /// One health setting, KEY=VALUE (the file's keys: drift_translation.warn=0.3, speed.hold_s=0.5,
    /// confidence.enabled=false, window_s=5, …); repeatable, applied after --health.
    #[arg(long = "health-set", value_name = "KEY=VALUE", help_heading = "Health")]
    health_set: Vec<String>,
}

impl HealthArgs {
    /// Defaults, then the file, then the flags.
    fn config(&self) -> Result<posegauge_evaluator::health::HealthConfig, Failure> {
        let mut c = posegauge_evaluator::health::HealthConfig::default();
        if let Some(path) = &self.health {
            c.load(path).map_err(bad_input)?;
        }
        let named = [
            ("window_s", self.window),
            ("max_speed", self.max_speed),
            ("max_angular_rate", self.max_angular_rate),
            ("max_acceleration", self.max_acceleration),
            ("expected_rate_hz", self.expected_rate),
        ];
        for (key, value) in named {
            if let Some(v) = value {
                c.set(key, &v.to_string()).map_err(bad_input)?;
            }
        }
        for pair in &self.health_set {
            c.set_pair(pair).map_err(bad_input)?;
        }
        c.validate().map_err(bad_input)?;
        Ok(c)
    }
}

/// Image formats of the figures.
#[derive(ValueEnum, Clone, Copy, Debug)]
enum PlotFormatArg {
    Png,
    Svg,
    Both,
}

impl PlotFormatArg {
    fn formats(self) -> Vec<plot::ImageFormat> {
        match self {
            PlotFormatArg::Png => vec![plot::ImageFormat::Png],
            PlotFormatArg::Svg => vec![plot::ImageFormat::Svg],
            PlotFormatArg::Both => vec![plot::ImageFormat::Png, plot::ImageFormat::Svg],
        }
    }

    /// These formats at `scale` (`--plot-scale`).
    fn options(self, scale: f64) -> plot::PlotOptions {
        plot::PlotOptions { formats: self.formats(), scale }
    }
}

/// `--plot-scale`: a positive factor of at most 10.
fn plot_scale(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 10.0 => Ok(v),
        _ => Err("expected a positive scale of at most 10, such as 1.5 (fonts and lines 1.5 times as large)".into()),
    }
}

#[derive(Args, Debug)]
#[command(
    group(clap::ArgGroup::new("plot_source").required(true).multiple(true).args(["estimate", "hgrm", "reports"])),
    after_help = "Figures: with --ref/--est, per estimate RUN_trajectory_top (RUN_trajectory_side when the reference climbs at least 2 m and 10 % of its width), RUN_ape, RUN_rpe, RUN_velocity_error, RUN_motion, and for all estimates of a sequence SEQ_robustness and (two or more) SEQ_motion_band and SEQ_overlay_top (every aligned estimate over the reference); with --hgrm, latency and inter_arrival; with REPORT.json files (reports or many-run documents, whose every run is a curve labelled METHOD/SEQUENCE), SEQ_robustness per sequence. RUN is METHOD_LABEL_SEQUENCE (LABEL: the estimate's file stem; a part the label already holds is left out: fr2_desk_ORB_evo), SEQ is METHOD_SEQUENCE when every run of the figure has one method, else SEQUENCE (set both with --method/--sequence); names keep ASCII letters, digits, . - and _, anything else becomes _. --plot-scale scales fonts and lines.\n\nExit status: 0 success, 2 bad usage or bad input, 1 other failure."
)]
struct PlotArgs {
    /// Folder for the figures (created when missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Image format.
    #[arg(long, value_enum, default_value = "png")]
    plot_format: PlotFormatArg,
    /// Scale of the fonts and line widths (2: twice as large; fonts also grow with a figure's width).
    #[arg(long, value_name = "X", default_value = "1", value_parser = plot_scale)]
    plot_scale: f64,
    /// Reference (ground-truth) trajectory file.
    #[arg(long = "ref", value_name = "REF", requires = "estimate")]
    reference: Option<PathBuf>,
    /// Estimated trajectory file or folder, evaluated against --ref as `eval` does; repeat it for
    /// several runs of one sequence (combined robustness curves and motion band).
    #[arg(long = "est", value_name = "EST", requires = "reference")]
    estimate: Vec<PathBuf>,
    #[command(flatten)]
    input: InputArgs,
    #[command(flatten)]
    metrics: MetricArgs,
    #[command(flatten)]
    crop: CropArgs,
    #[command(flatten)]
    names: RunNameArgs,
    /// Threads for several runs (default: one per core).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    jobs: Option<u32>,
    /// An HdrHistogram percentile distribution (`--hgrm` output of listen or publish), or a
    /// folder of `.hgrm` files; repeatable. All series go into one latency figure.
    #[arg(long, value_name = "FILE|DIR")]
    hgrm: Vec<PathBuf>,
    /// JSON reports (`eval --json`, `listen --json`) or many-run documents (`eval --est FOLDER
    /// --json`, every run a curve labelled METHOD/SEQUENCE): their robustness curves, one figure
    /// per sequence, a report labelled by file stem.
    #[arg(value_name = "REPORT.json")]
    reports: Vec<PathBuf>,
}

#[derive(Args, Debug)]
struct DemoArgs {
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

/// A failure with its exit status.
struct Failure {
    status: u8,
    error: anyhow::Error,
}

fn bad_input(error: impl Into<anyhow::Error>) -> Failure {
    Failure { status: 2, error: error.into() }
}

fn other(error: impl Into<anyhow::Error>) -> Failure {
    Failure { status: 1, error: error.into() }
}

fn write_json(report: &impl serde::Serialize, path: &Path) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(report).map_err(other)?;
    if path.as_os_str() == "-" {
        writeln!(std::io::stdout().lock(), "{text}").map_err(other)
    } else {
        std::fs::write(path, text + "\n")
            .with_context(|| format!("writing the report to {}", path.display()))
            .map_err(other)
    }
}

/// One estimate's evaluation: its report, and the per-sample series when figures are wanted.
type Evaluated = anyhow::Result<(Report, Option<PlotSeries>)>;

/// What `eval` and `plot` share: how each estimate becomes a report with its `run` names.
struct Evaluator<'a> {
    reference_path: &'a Path,
    /// The estimates as given (files and folders), for the default method names.
    given: &'a [PathBuf],
    opts: EvalOptions,
    names: &'a RunNameArgs,
    sequence: String,
    series: bool,
    crop: CropArgs,
}

impl<'a> Evaluator<'a> {
    fn new(
        reference_path: &'a Path,
        given: &'a [PathBuf],
        metrics: &MetricArgs,
        names: &'a RunNameArgs,
        series: bool,
    ) -> Self {
        let sequence = names.sequence.clone().unwrap_or_else(|| runs::default_sequence(reference_path));
        Self { reference_path, given, opts: metrics.options(), names, sequence, series, crop: CropArgs::default() }
    }

    /// Evaluates only the poses in the `--t-start`/`--t-end` window.
    fn cropped(self, crop: &CropArgs) -> Self {
        Self { crop: crop.clone(), ..self }
    }

    fn run_of(&self, estimate: &Path) -> RunSection {
        RunSection {
            method: self.names.method.clone().unwrap_or_else(|| runs::default_method(estimate, self.given)),
            sequence: self.sequence.clone(),
            reference: Some(self.reference_path.display().to_string()),
            estimate: Some(estimate.display().to_string()),
        }
    }

    fn evaluate(&self, reference: &Trajectory, estimate: &Trajectory, path: &Path) -> Evaluated {
        let context = || format!("evaluating {} against {}", path.display(), self.reference_path.display());
        let cut = self.crop.apply(reference, estimate, self.opts.association.t_offset_ns, path, self.reference_path)?;
        let (reference, estimate) = cut.as_ref().map_or((reference, estimate), |(r, e)| (r, e));
        let (mut report, series) = if self.series {
            let (report, series) = evaluate_with_series(reference, estimate, &self.opts).with_context(context)?;
            (report, Some(series))
        } else {
            (evaluate(reference, estimate, &self.opts).with_context(context)?, None)
        };
        report.run = self.run_of(path);
        report.association.t_start_s = self.crop.t_start.map(ns_to_s);
        report.association.t_end_s = self.crop.t_end.map(ns_to_s);
        Ok((report, series))
    }

    /// Reads and evaluates every estimate on `jobs` threads (default one per core), in order,
    /// with a progress bar that is drawn only when stderr is a terminal.
    fn evaluate_all(
        &self,
        input: &InputArgs,
        reference: &Trajectory,
        estimates: &[PathBuf],
        jobs: Option<u32>,
    ) -> Result<Vec<Evaluated>, Failure> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs.map_or(0, |n| n as usize))
            .build()
            .context("starting the worker threads")
            .map_err(other)?;
        let progress = indicatif::ProgressBar::new(estimates.len() as u64).with_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {pos}/{len} runs [{bar:30}] {elapsed} (eta {eta}) {wide_msg}",
            )
            .map_err(other)?
            .progress_chars("=> "),
        );
        let results = pool.install(|| {
            use rayon::prelude::*;
            estimates
                .par_iter()
                .map(|path| {
                    let result = input
                        .read_estimate(path)
                        .map_err(|f| f.error)
                        .and_then(|estimate| self.evaluate(reference, &estimate, path));
                    progress
                        .set_message(path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()));
                    progress.inc(1);
                    result
                })
                .collect()
        });
        progress.finish_and_clear();
        Ok(results)
    }
}

/// Writes the run figures of `runs` to `dir`, and says which files.
fn write_run_figures(
    dir: &Path,
    opts: &plot::PlotOptions,
    runs: &[plot::RunData<'_>],
    quiet: bool,
) -> Result<(), Failure> {
    let written = plot::run_figures(dir, runs, opts).map_err(plot_failure)?;
    if !quiet {
        let mut out = std::io::stdout().lock();
        for path in &written {
            writeln!(out, "wrote {}", path.display()).map_err(other)?;
        }
    }
    Ok(())
}

/// `--save-errors` and `--save-aligned` of one run: FILE for a single estimate (`label` `None`),
/// FOLDER/LABEL_errors.csv and FOLDER/LABEL_aligned.EXT for one of several. `estimate` is the
/// trajectory when already read (it is read again otherwise).
fn save_run(
    args: &EvalArgs,
    label: Option<&str>,
    path: &Path,
    estimate: Option<&Trajectory>,
    report: &Report,
    series: Option<&PlotSeries>,
) -> Result<(), Failure> {
    if let (Some(target), Some(series)) = (&args.save_errors, series) {
        let file = match label {
            None => target.clone(),
            Some(label) => save::per_run_path(target, label, "errors.csv").map_err(other)?,
        };
        save::write_errors(&file, series).map_err(other)?;
    }
    let Some(target) = &args.save_aligned else { return Ok(()) };
    let read;
    let estimate = match estimate {
        Some(e) => e,
        None => {
            read = args.input.read_estimate(path)?;
            &read
        }
    };
    let forced = args.input.est_format.unwrap_or(args.input.format).format();
    let format = forced.unwrap_or_else(|| posegauge_shared::formats::detect_format(path).unwrap_or(Format::Tum));
    let file = match label {
        None => target.clone(),
        Some(label) => {
            let ext = if format == Format::Euroc { "csv" } else { "txt" };
            save::per_run_path(target, label, &format!("aligned.{ext}")).map_err(other)?
        }
    };
    let offset = args.metrics.t_offset;
    let written = save::write_aligned(&file, estimate, &report.alignment, offset, format).map_err(other)?;
    if let Some(times) = &written.times_file {
        eprintln!("posegauge: the aligned estimate's stamps went to {} (KITTI rows have none)", times.display());
    }
    Ok(())
}

fn run_eval(args: &EvalArgs) -> Result<ExitCode, Failure> {
    let estimates = runs::expand_estimates(&args.estimates, &args.reference).map_err(bad_input)?;
    let evaluator = Evaluator::new(
        &args.reference,
        &args.estimates,
        &args.metrics,
        &args.names,
        args.plot.is_some() || args.save_errors.is_some(),
    )
    .cropped(&args.crop);
    let json_to_stdout = args.json.as_deref().is_some_and(|p| p.as_os_str() == "-");
    let several = estimates.len() > 1 || args.estimates.iter().any(|e| e.is_dir() && estimates.first() != Some(e));
    let labels = runs::labels(&estimates);
    if !several {
        // One pair: both files are read at once, on two threads.
        let (reference, estimate) = args.input.read_pair(Some(&args.reference), Some(&estimates[0]))?;
        let (Some(reference), Some(estimate)) = (reference, estimate) else {
            return Err(other(anyhow::anyhow!("both files were read but one is missing")));
        };
        let (report, series) = evaluator.evaluate(&reference, &estimate, &estimates[0]).map_err(bad_input)?;
        for w in &report.warnings {
            eprintln!("posegauge: warning: {}", w.message);
        }
        if !json_to_stdout {
            out::print(&report.summary()).map_err(other)?;
        }
        if let Some(path) = &args.json {
            write_json(&report, path)?;
        }
        save_run(args, None, &estimates[0], Some(&estimate), &report, series.as_ref())?;
        if let (Some(dir), Some(series)) = (&args.plot, &series) {
            let run = plot::RunData { label: &labels[0], report: &report, series };
            write_run_figures(dir, &args.plot_format.options(args.plot_scale), &[run], json_to_stdout)?;
        }
        return Ok(ExitCode::SUCCESS);
    }

    let reference = args.input.read_reference(&args.reference)?;
    let results = evaluator.evaluate_all(&args.input, &reference, &estimates, args.jobs)?;
    let mut reports = Vec::new();
    let mut kept = Vec::new();
    let mut failed = Vec::new();
    for ((path, label), result) in estimates.iter().zip(labels).zip(results) {
        match result {
            Ok(run) => {
                reports.push(run);
                kept.push(label);
            }
            Err(error) => {
                let run = evaluator.run_of(path);
                failed.push(runs::FailedRun {
                    estimate: path.display().to_string(),
                    method: run.method,
                    sequence: run.sequence,
                    error: format!("{error:#}"),
                });
            }
        }
    }
    let (reports, series): (Vec<Report>, Vec<Option<PlotSeries>>) = reports.into_iter().unzip();
    for (label, report) in kept.iter().zip(&reports) {
        for w in &report.warnings {
            eprintln!("posegauge: warning: {label}: {}", w.message);
        }
    }
    if args.save_errors.is_some() || args.save_aligned.is_some() {
        for ((label, report), series) in kept.iter().zip(&reports).zip(&series) {
            let path = report.run.estimate.as_deref().map(PathBuf::from).unwrap_or_default();
            save_run(args, Some(label), &path, None, report, series.as_ref())?;
        }
    }
    let aggregate = runs::Aggregate::of(&reports, &failed);
    if !json_to_stdout {
        out::print(&aggregate.summary(&kept, &reports, &failed)).map_err(other)?;
    }
    if let Some(path) = &args.json {
        let doc =
            runs::RunsDocument { schema: runs::RUNS_SCHEMA, aggregate: &aggregate, runs: &reports, failed: &failed };
        write_json(&doc, path)?;
    }
    if let Some(dir) = &args.plot {
        let runs: Vec<plot::RunData<'_>> = kept
            .iter()
            .zip(&reports)
            .zip(&series)
            .filter_map(|((label, report), series)| Some(plot::RunData { label, report, series: series.as_ref()? }))
            .collect();
        if !runs.is_empty() {
            write_run_figures(dir, &args.plot_format.options(args.plot_scale), &runs, json_to_stdout)?;
        }
    }
    if !failed.is_empty() {
        let first = &failed[0];
        return Err(bad_input(anyhow::anyhow!(
            "{} of {} runs failed (the others are reported); first: {}",
            failed.len(),
            estimates.len(),
            first.error
        )));
    }
    Ok(ExitCode::SUCCESS)
}

fn run_table(args: &TableArgs) -> Result<(), Failure> {
    let paths: Vec<&Path> = args.reports.iter().map(PathBuf::as_path).collect();
    let mut warnings = Vec::new();
    let opts = table::TableOptions {
        metric: args.metric,
        format: args.format,
        digits: usize::from(args.digits),
        spread: args.spread,
        mixed_options: args.mixed_options,
    };
    let text = table::table(&paths, opts, &mut warnings).map_err(bad_input)?;
    for warning in &warnings {
        eprintln!("posegauge: warning: {warning}");
    }
    match &args.output {
        Some(path) => std::fs::write(path, &text)
            .with_context(|| format!("writing the table to {}", path.display()))
            .map_err(other),
        None => std::io::stdout().lock().write_all(text.as_bytes()).map_err(other),
    }
}

fn run_publish(args: &PublishArgs) -> Result<ExitCode, Failure> {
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

fn run_listen(args: &ListenArgs) -> Result<ExitCode, Failure> {
    let mut opts = ListenOptions::new(args.topic.clone(), args.metrics.options());
    opts.wait = match args.wait {
        WaitArg::Event => WaitMode::Event,
        WaitArg::Spin => WaitMode::Spin,
    };
    opts.status = !args.quiet;
    opts.idle_timeout_ns = args.idle_timeout;
    opts.simulate_load_ns = i64::from(args.simulate_load_us) * 1000;
    opts.json = args.json.clone();
    if let Some(method) = &args.names.method {
        opts.run.method = method.clone();
    }
    if let Some(sequence) = &args.names.sequence {
        opts.run.sequence = sequence.clone();
    }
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
    let json_to_stdout = args.json.as_deref().is_some_and(|p| p.as_os_str() == "-");
    for w in &outcome.report.warnings {
        eprintln!("posegauge: warning: {}", w.message);
    }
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
        if outcome.report.robustness.is_some() {
            let report = serde_json::to_value(&outcome.report).map_err(other)?;
            written.extend(plot::curve_figures(dir, &[(args.topic.clone(), report)], &formats).map_err(plot_failure)?);
        } else {
            let why = outcome.report.robustness_not_computed.as_ref().map_or("", |n| n.reason.as_str());
            eprintln!("posegauge: no robustness curve to plot: robustness was not computed: {why}");
        }
        written.extend(plot::latency_figures(dir, &hgrm_files(hgrm)?, &formats).map_err(plot_failure)?);
        if !json_to_stdout {
            for path in &written {
                out::outln!("wrote {}", path.display()).map_err(other)?;
            }
        }
    }
    // 130 only when this process was interrupted; any other incomplete stream is 3.
    Ok(match outcome.transport.end_reason {
        EndReason::Interrupted => ExitCode::from(130),
        _ if outcome.transport.complete => ExitCode::SUCCESS,
        _ => ExitCode::from(3),
    })
}

/// A figure that could not be drawn: exit 2 when its input was bad, 1 otherwise.
fn plot_failure(error: anyhow::Error) -> Failure {
    let status = if error.is::<plot::PlotInputError>() { 2 } else { 1 };
    Failure { status, error }
}

/// `.hgrm` files of a file or folder argument (a folder's, sorted by name).
fn hgrm_files(path: &Path) -> Result<Vec<PathBuf>, Failure> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let entries = std::fs::read_dir(path)
        .with_context(|| format!("listing the hgrm folder {}", path.display()))
        .map_err(bad_input)?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "hgrm") && p.is_file())
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(bad_input(anyhow::anyhow!("no .hgrm file in {}", path.display())));
    }
    Ok(files)
}

fn run_plot(args: &PlotArgs) -> Result<(), Failure> {
    let formats = args.plot_format.options(args.plot_scale);
    let mut written = Vec::new();
    let mut run_reports = Vec::new();
    if let (Some(reference_path), false) = (&args.reference, args.estimate.is_empty()) {
        let estimates = runs::expand_estimates(&args.estimate, reference_path).map_err(bad_input)?;
        let reference = args.input.read_reference(reference_path)?;
        let evaluator =
            Evaluator::new(reference_path, &args.estimate, &args.metrics, &args.names, true).cropped(&args.crop);
        let mut evaluated = Vec::new();
        for result in evaluator.evaluate_all(&args.input, &reference, &estimates, args.jobs)? {
            match result {
                Ok((report, Some(series))) => evaluated.push((report, series)),
                Ok((_, None)) => return Err(other(anyhow::anyhow!("an evaluation returned no series"))),
                Err(error) => return Err(bad_input(error)),
            }
        }
        let labels = runs::labels(&estimates);
        let runs: Vec<plot::RunData<'_>> = labels
            .iter()
            .zip(&evaluated)
            .map(|(label, (report, series))| plot::RunData { label, report, series })
            .collect();
        written.extend(plot::run_figures(&args.out, &runs, &formats).map_err(plot_failure)?);
        if !args.reports.is_empty() {
            for (label, (report, _)) in labels.iter().zip(&evaluated) {
                run_reports.push((label.clone(), serde_json::to_value(report).map_err(other)?));
            }
        }
    }
    if !args.hgrm.is_empty() {
        let mut files = Vec::new();
        for path in &args.hgrm {
            files.extend(hgrm_files(path)?);
        }
        written.extend(plot::latency_figures(&args.out, &files, &formats).map_err(plot_failure)?);
    }
    if !args.reports.is_empty() {
        // With --est as well, one robustness figure holds the evaluated runs and the reports.
        for (label, path) in runs::labels(&args.reports).into_iter().zip(&args.reports) {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading the report {}", path.display()))
                .map_err(bad_input)?;
            let value: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("{} is not a JSON report", path.display()))
                .map_err(bad_input)?;
            run_reports.extend(plot::reports_of_document(&label, value));
        }
        written.extend(plot::curve_figures(&args.out, &run_reports, &formats).map_err(plot_failure)?);
    }
    let mut seen = std::collections::HashSet::new();
    written.retain(|p| seen.insert(p.clone()));
    let mut out = std::io::stdout().lock();
    for path in &written {
        writeln!(out, "wrote {}", path.display()).map_err(other)?;
    }
    Ok(())
}

fn run_demo(args: &DemoArgs) -> Result<ExitCode, Failure> {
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

fn run_monitor(args: &MonitorArgs) -> Result<ExitCode, Failure> {
    let mut topics: Vec<String> = Vec::with_capacity(args.topics.len());
    for t in &args.topics {
        if !topics.contains(t) {
            topics.push(t.clone());
        }
    }
    let opts = monitor::MonitorOptions {
        topics,
        json_lines: args.json_lines.clone(),
        exit_on: args.exit_on,
        idle_timeout_ns: args.idle_timeout,
    };
    monitor::run(&opts).map(|outcome| ExitCode::from(outcome.status())).map_err(other)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Eval(args) => run_eval(args),
        Command::Table(args) => run_table(args).map(|()| ExitCode::SUCCESS),
        Command::Publish(args) => run_publish(args),
        Command::Listen(args) => run_listen(args),
        Command::Demo(args) => run_demo(args),
        Command::Plot(args) => run_plot(args).map(|()| ExitCode::SUCCESS),
        Command::Info(args) => info::run(args),
        Command::Doctor(args) => doctor::run(args.topic.as_deref(), args.json)
            .map(|healthy| if healthy { ExitCode::SUCCESS } else { ExitCode::from(3) })
            .map_err(other),
        Command::Monitor(args) => run_monitor(args),
        Command::Bench(args) => bench::run(&bench::BenchOptions {
            samples: args.samples,
            rate_hz: args.rate,
            pin: args.pin,
            json: args.json.clone(),
        })
        .map(|_| ExitCode::SUCCESS)
        .map_err(other),
        Command::BenchPeer(args) => match args.role {
            bench::PeerRole::BarePub => bench::bare_publisher(&args.topic, args.samples, args.rate),
            bench::PeerRole::BareSub => match &args.out {
                Some(out) => bench::bare_subscriber(&args.topic, args.wait, out),
                None => Err(anyhow::anyhow!("--out is required for the bare subscriber")),
            },
        }
        .map(|()| ExitCode::SUCCESS)
        .map_err(other),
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
