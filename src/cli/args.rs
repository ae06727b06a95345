//! The options several commands share, as clap argument groups flattened into each command's
//! arguments: how trajectory files are read ([`InputArgs`]: `eval`, `plot`, `publish`, `info`),
//! every metric option ([`MetricArgs`]: `eval`, `plot`, `listen`), the run names
//! ([`RunNameArgs`]), a built-in scenario ([`ScenarioArgs`]: `publish`, `demo`), timing files
//! ([`TimingArgs`]), the health rules of `listen` ([`HealthArgs`]), the image format of figures
//! ([`PlotFormatArg`]), and the value parsers behind their flags (seconds parsed exactly into
//! nanoseconds, knot spacing, threshold sweeps, topics, factors, plot scale).

use super::failure::{Failure, bad_input, other};
use crate::plot::{ImageFormat, PlotOptions};
use clap::{Args, ValueEnum};
use posegauge_evaluator::align::AlignMethod;
use posegauge_evaluator::associate::{AssociationMethod, AssociationOptions};
use posegauge_evaluator::eval::{EvalOptions, RobustnessAlign};
use posegauge_evaluator::options::THRESHOLD_CAPACITY;
use posegauge_evaluator::relative::{DeltaUnit, PairOptions};
use posegauge_evaluator::report::WaitMode;
use posegauge_evaluator::robustness::{AngularFrame, RobustnessOptions, Thresholds};
use posegauge_publisher::scenario::ScenarioName;
use posegauge_shared::Trajectory;
use posegauge_shared::formats::{BagStamps, Format, ReadOptions, read_trajectory};
use posegauge_shared::spline::SplineKind;
use posegauge_shared::time::parse_seconds_ns;
use posegauge_shared::wire::validate_topic;
use std::path::{Path, PathBuf};

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum FormatArg {
    Auto,
    Tum,
    Kitti,
    Euroc,
}

impl FormatArg {
    pub(crate) fn format(self) -> Option<Format> {
        match self {
            FormatArg::Auto => None,
            FormatArg::Tum => Some(Format::Tum),
            FormatArg::Kitti => Some(Format::Kitti),
            FormatArg::Euroc => Some(Format::Euroc),
        }
    }
}

/// A command-line mirror of a library enum, with the same variants (clap names them in
/// kebab-case) and its conversion to the library's value.
macro_rules! value_enum {
    ($vis:vis $arg:ident => $lib:ident { $($variant:ident),+ }) => {
        #[derive(ValueEnum, Clone, Copy, Debug)]
        $vis enum $arg {
            $($variant),+
        }

        impl From<$arg> for $lib {
            fn from(arg: $arg) -> Self {
                match arg {
                    $($arg::$variant => $lib::$variant),+
                }
            }
        }
    };
}

value_enum!(AssociateArg => AssociationMethod { Nearest, Interpolate });
value_enum!(AlignArg => AlignMethod { None, Origin, Se3, Sim3, Scale, Posyaw });
value_enum!(DeltaUnitArg => DeltaUnit { Frames, Meters, Degrees, Radians, Seconds });
value_enum!(SplineArg => SplineKind { Se3, Split });
value_enum!(FrameArg => AngularFrame { World, Body });
value_enum!(RobustnessAlignArg => RobustnessAlign { None, Origin, Se3 });
value_enum!(pub(super) WaitArg => WaitMode { Event, Spin });

/// Seconds as given on the command line, parsed exactly into nanoseconds.
pub(super) fn seconds(s: &str) -> Result<i64, String> {
    parse_seconds_ns(s).map_err(|e| format!("{e}: expected seconds such as 0.01"))
}

/// `--t-offset`: seconds, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TOffset {
    Seconds(i64),
    Auto,
}

fn t_offset(s: &str) -> Result<TOffset, String> {
    if s == "auto" { Ok(TOffset::Auto) } else { seconds(s).map(TOffset::Seconds) }
}

pub(super) fn positive_seconds(s: &str) -> Result<i64, String> {
    let ns = seconds(s)?;
    if ns > 0 { Ok(ns) } else { Err("expected a positive number of seconds".into()) }
}

pub(super) fn non_negative_seconds(s: &str) -> Result<i64, String> {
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
    let th = Thresholds { start, end, step };
    if th.count() > THRESHOLD_CAPACITY {
        return Err(format!(
            "{} thresholds, more than {THRESHOLD_CAPACITY}: use a larger STEP (or leave out --thresholds for the exact closed form)",
            th.count()
        ));
    }
    Ok(th)
}

/// How trajectory files are read (shared by `eval` and `publish`).
#[derive(Args, Debug, Clone)]
pub(crate) struct InputArgs {
    /// Format of both files (auto: decided by content).
    #[arg(long, value_enum, default_value = "auto")]
    pub(crate) format: FormatArg,
    /// Format of the reference file (overrides --format).
    #[arg(long, value_enum)]
    pub(crate) ref_format: Option<FormatArg>,
    /// Format of the estimate file (overrides --format).
    #[arg(long, value_enum)]
    pub(crate) est_format: Option<FormatArg>,
    /// Times file (one time in seconds a line) for KITTI files, which have no stamps.
    #[arg(long, value_name = "FILE")]
    pub(crate) kitti_times: Option<PathBuf>,
    /// Accept files whose stamps are not in order by sorting them first.
    #[arg(long)]
    pub(crate) sort: bool,
    /// Topic to read when the reference is a ROS 2 bag (a rosbag2 folder or an .mcap file):
    /// nav_msgs/Odometry, geometry_msgs/PoseStamped, PoseWithCovarianceStamped or
    /// TransformStamped; for tf2_msgs/TFMessage `/tf:PARENT.CHILD`.
    #[arg(long, value_name = "TOPIC")]
    pub(crate) ref_topic: Option<String>,
    /// Topic to read when the estimate is a ROS 2 bag (as --ref-topic).
    #[arg(long, value_name = "TOPIC")]
    pub(crate) est_topic: Option<String>,
    /// Stamps of poses read from a ROS 2 bag: header (header.stamp, sensor time) or log (when
    /// the bag recorded the message).
    #[arg(long, value_name = "header|log", default_value = "header")]
    pub(crate) bag_stamps: BagStamps,
}

impl InputArgs {
    /// The reader's options, with `format` (default `--format`) and `topic`.
    pub(crate) fn read_options(&self, format: Option<FormatArg>, topic: Option<&String>) -> ReadOptions {
        ReadOptions {
            format: format.unwrap_or(self.format).format(),
            kitti_times: self.kitti_times.clone(),
            sort: self.sort,
            topic: topic.cloned(),
            bag_stamps: self.bag_stamps,
        }
    }

    fn read(&self, path: &Path, format: Option<FormatArg>, topic: Option<&String>) -> Result<Trajectory, Failure> {
        read_trajectory(path, &self.read_options(format, topic)).map_err(bad_input)
    }

    /// Reads a reference with its format and topic options.
    pub(super) fn read_reference(&self, path: &Path) -> Result<Trajectory, Failure> {
        self.read(path, self.ref_format, self.ref_topic.as_ref())
    }

    /// Reads an estimate with its format and topic options.
    pub(super) fn read_estimate(&self, path: &Path) -> Result<Trajectory, Failure> {
        self.read(path, self.est_format, self.est_topic.as_ref())
    }

    /// Reads the two files on two threads (they are independent).
    pub(super) fn read_pair(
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
pub(super) struct MetricArgs {
    /// Time association.
    #[arg(long = "associate", value_enum, default_value = "nearest")]
    associate: AssociateArg,
    /// Largest |Δt| of a nearest pair, seconds.
    #[arg(long, value_name = "S", default_value = "0.01", value_parser = non_negative_seconds, allow_hyphen_values = true)]
    max_dt: i64,
    /// Unmatched estimate poses between two reference poses more than this apart are counted as
    /// in a reference gap (the report's reasons; no pair depends on it), seconds.
    #[arg(long, value_name = "S", default_value = "0.1", value_parser = positive_seconds, allow_hyphen_values = true)]
    max_gap: i64,
    /// Offset added to the estimate stamps, seconds; `auto`: estimated from the data (the
    /// angular rates of the two trajectories correlated, within --t-offset-search; batch only).
    #[arg(long, value_name = "S|auto", default_value = "0", value_parser = t_offset, allow_hyphen_values = true)]
    t_offset: TOffset,
    /// With --t-offset auto: offsets searched, ± this many seconds.
    #[arg(long, value_name = "S", default_value = "1", value_parser = positive_seconds)]
    t_offset_search: i64,
    /// Also run the SubT-MRS released scorer (its per-frame RPE F-score areas, METRICS.md 5b) into
    /// the report's `subt_scorer` section.
    #[arg(long)]
    subt_scorer: bool,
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

impl MetricArgs {
    /// The `--t-offset` given, ns (0 with `auto`: the report holds the one estimated).
    pub(super) fn t_offset_ns(&self) -> i64 {
        match self.t_offset {
            TOffset::Seconds(ns) => ns,
            TOffset::Auto => 0,
        }
    }

    /// The options of the flags, checked once by [`EvalOptions::validate`] (the same limits the
    /// library and the streaming engine apply): a bad combination is bad input.
    pub(super) fn options(&self) -> Result<EvalOptions, Failure> {
        let opts = EvalOptions {
            association: AssociationOptions {
                method: self.associate.into(),
                max_dt_ns: self.max_dt,
                max_gap_ns: self.max_gap,
                t_offset_ns: self.t_offset_ns(),
            },
            align: self.align.into(),
            n_to_align: self.n_to_align.map(|n| n as usize),
            rpe: PairOptions::new(self.delta, self.delta_unit.into(), self.all_pairs).map_err(bad_input)?,
            pairs_from_reference: self.pairs_from_reference,
            robustness: RobustnessOptions {
                knot_spacing_ns: self.knot_spacing,
                knot_max_gap_ns: self.knot_max_gap,
                spline: self.spline.into(),
                angular_frame: self.angular_frame.into(),
                ..RobustnessOptions::default()
            },
            robustness_align: self.robustness_align.into(),
            thresholds: self.thresholds,
            kitti: self.kitti,
            rpg: self.rpg,
            require_pairs: true,
            t_offset_search_ns: (self.t_offset == TOffset::Auto).then_some(self.t_offset_search),
            subt_scorer: self.subt_scorer,
        };
        opts.validate().map_err(bad_input)?;
        Ok(opts)
    }
}

/// The names a report's `run` section carries (shared by `eval` and `listen`).
#[derive(Args, Debug, Clone)]
pub(super) struct RunNameArgs {
    /// Method name in the report's run.method (default: the estimate file's stem, or the folder's
    /// name for the files of an estimate folder; live: the topic).
    #[arg(long, value_name = "NAME")]
    pub(super) method: Option<String>,
    /// Sequence name in the report's run.sequence (default: the reference file's folder; live: the topic).
    #[arg(long, value_name = "NAME")]
    pub(super) sequence: Option<String>,
}

pub(super) fn topic(s: &str) -> Result<String, String> {
    validate_topic(s).map(|()| s.to_string()).map_err(|e| e.to_string())
}

fn scenario_name(s: &str) -> Result<ScenarioName, String> {
    s.parse::<ScenarioName>().map_err(|e| {
        let names: Vec<&str> = ScenarioName::ALL.iter().map(|n| n.name()).collect();
        format!("{e}; expected one of {}", names.join(", "))
    })
}

pub(super) fn positive_factor(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err("expected a positive factor such as 1.0 (real time) or 10".into()),
    }
}

/// A built-in scenario (shared by `publish` and `demo`).
#[derive(Args, Debug, Clone)]
pub(super) struct ScenarioArgs {
    /// Built-in synthetic scenario: corridor, multi-floor, drone, dropout, smoke or block-lidar.
    #[arg(long, value_name = "NAME", value_parser = scenario_name)]
    pub(super) scenario: Option<ScenarioName>,
    /// Scenario duration, seconds.
    #[arg(long, value_name = "S", default_value = "60", value_parser = positive_seconds, allow_hyphen_values = true)]
    pub(super) duration: i64,
    /// Scenario noise seed (the same seed gives the same trajectories).
    #[arg(long, value_name = "N", default_value = "1")]
    pub(super) seed: u64,
}

/// Timing files (shared by `publish` and `listen`).
#[derive(Args, Debug, Clone)]
pub(super) struct TimingArgs {
    /// Write each latency histogram as an HdrHistogram percentile distribution, DIR/SERIES.hgrm (values in µs).
    #[arg(long, value_name = "DIR")]
    pub(super) hgrm: Option<PathBuf>,
    /// Write an HdrHistogram interval log (one tagged histogram per series per second, compressed V2).
    #[arg(long, value_name = "FILE")]
    pub(super) hlog: Option<PathBuf>,
}

/// The windowed metrics and health rules of `listen` (README, "Health").
#[derive(Args, Debug, Clone)]
pub(super) struct HealthArgs {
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
    pub(super) fn config(&self) -> Result<posegauge_evaluator::health::HealthConfig, Failure> {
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
pub(super) enum PlotFormatArg {
    Png,
    Svg,
    Both,
}

impl PlotFormatArg {
    /// These formats at `scale` (`--plot-scale`).
    pub(super) fn options(self, scale: f64) -> PlotOptions {
        let formats = match self {
            PlotFormatArg::Png => vec![ImageFormat::Png],
            PlotFormatArg::Svg => vec![ImageFormat::Svg],
            PlotFormatArg::Both => vec![ImageFormat::Png, ImageFormat::Svg],
        };
        PlotOptions { formats, scale }
    }
}

/// `--plot-scale`: a positive factor of at most 10.
pub(super) fn plot_scale(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 10.0 => Ok(v),
        _ => Err("expected a positive scale of at most 10, such as 1.5 (fonts and lines 1.5 times as large)".into()),
    }
}
