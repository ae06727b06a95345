//! The `posegauge` command line.
//!
//! Exit status: 0 success; 2 bad usage or bad input (with the message); 1 any other failure.

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand, ValueEnum};
use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::associate::{AssociationMethod, AssociationOptions};
use posegauge_evaluator::eval::{EvalOptions, RobustnessAlign, evaluate};
use posegauge_evaluator::relative::{DeltaUnit, PairOptions};
use posegauge_evaluator::robustness::{AngularFrame, RobustnessOptions, Thresholds};
use posegauge_shared::formats::{Format, ReadOptions, read_trajectory};
use posegauge_shared::spline::SplineKind;
use posegauge_shared::time::parse_seconds_ns;
use std::io::Write as _;
use std::path::PathBuf;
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
    /// Evaluate an estimate against a reference trajectory read from files.
    Eval(EvalArgs),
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

#[derive(Args, Debug)]
#[command(after_help = "Exit status: 0 success, 2 bad usage or bad input, 1 other failure.")]
struct EvalArgs {
    /// Reference (ground-truth) trajectory file.
    #[arg(long = "ref", value_name = "REF")]
    reference: PathBuf,
    /// Estimated trajectory file.
    #[arg(long = "est", value_name = "EST")]
    estimate: PathBuf,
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
    /// Robustness: knot spacing, seconds.
    #[arg(long, value_name = "S", default_value = "0.1", value_parser = positive_seconds, allow_hyphen_values = true)]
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
    /// Write the JSON report to FILE (`-` for stdout, which then gets no summary).
    #[arg(long, value_name = "FILE|-")]
    json: Option<PathBuf>,
}

impl EvalArgs {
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
        }
    }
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

fn run_eval(args: &EvalArgs) -> Result<(), Failure> {
    let read = |path: &PathBuf, f: Option<FormatArg>| {
        let opts = ReadOptions {
            format: f.unwrap_or(args.format).format(),
            kitti_times: args.kitti_times.clone(),
            sort: args.sort,
        };
        read_trajectory(path, &opts).map_err(bad_input)
    };
    // The two files are independent: read them on two threads.
    let (reference, estimate) = std::thread::scope(|s| {
        let est = s.spawn(|| read(&args.estimate, args.est_format));
        let reference = read(&args.reference, args.ref_format);
        let est = est.join().unwrap_or_else(|_| Err(other(anyhow::anyhow!("the estimate reader panicked"))));
        (reference, est)
    });
    let (reference, estimate) = (reference?, estimate?);
    let report = evaluate(&reference, &estimate, &args.options())
        .with_context(|| format!("evaluating {} against {}", args.estimate.display(), args.reference.display()))
        .map_err(bad_input)?;
    let json_to_stdout = args.json.as_deref().is_some_and(|p| p.as_os_str() == "-");
    if !json_to_stdout {
        print!("{}", report.summary());
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report).map_err(other)?;
        if json_to_stdout {
            let mut out = std::io::stdout().lock();
            writeln!(out, "{text}").map_err(other)?;
        } else {
            std::fs::write(path, text + "\n")
                .with_context(|| format!("writing the report to {}", path.display()))
                .map_err(other)?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Eval(args) => run_eval(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("posegauge: error: {:#}", f.error);
            ExitCode::from(f.status)
        }
    }
}
