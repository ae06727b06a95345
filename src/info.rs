//! `posegauge info`: what is in trajectory files (evo_traj style), and conversion between formats.
//!
//! Per file: the format and why it was chosen, poses, stamp range, duration, mean rate, gaps
//! (intervals longer than `--gap-factor` × the median), the largest interval with its stamps,
//! path length, quaternion norms, duplicate stamps and the reader's hints. `--json` prints the same
//! as one document, schema `posegauge.info/1`. `--to FORMAT OUT` writes the one input file in
//! another format through [`posegauge_shared::formats::write_trajectory`].

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use posegauge_shared::Trajectory;
use posegauge_shared::bag::is_bag;
use posegauge_shared::formats::{Format, Written, detect, read_trajectory, write_trajectory};
use posegauge_shared::time::ns_to_s;
use posegauge_shared::trajectory::QUATERNION_NORM_WARN;
use serde::Serialize;

use crate::cli::args::InputArgs;
use crate::cli::failure::{Failure, bad_input, other};
use crate::out;
use crate::save::exact_seconds;

/// Schema name of `info --json`.
pub const SCHEMA: &str = "posegauge.info/1";

#[derive(Args, Debug)]
#[command(
    after_help = "Per file: the format and why it was detected (by content: 8 whitespace columns TUM, 12 KITTI, comma-separated EuRoC; 8 comma columns with a decimal stamp TUM with commas), poses, first and last stamp (seconds), duration, mean rate, gaps (intervals longer than --gap-factor times the median interval) and the largest interval with its stamps and lines, path length, quaternion norms, duplicate stamps, and hints: likely mistakes (stamps that look like milliseconds, an unexpected delimiter) that change no number. --json prints one document, schema posegauge.info/1.\n\n--to FORMAT OUT converts the one FILE: tum (`stamp tx ty tz qx qy qz qw`, exact decimal-second stamps), kitti (12 numbers a row; the stamps go to OUT's stem + _times.txt beside it, read them back with --kitti-times) or euroc (csv, integer nanosecond stamps, quaternion w x y z). Numbers are written in full precision: reading OUT back gives the same poses and stamps.\n\nExit status: 0 every file read (and converted), 2 bad usage or bad input (a file that cannot be read, with file:line; the other files are still shown), 1 other failure (writing OUT)."
)]
pub struct InfoArgs {
    /// Trajectory files (TUM, KITTI, EuRoC) or ROS 2 bags.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    #[command(flatten)]
    input: InputArgs,
    /// Topic to read when FILE is a ROS 2 bag (as eval's --ref-topic).
    #[arg(long, value_name = "TOPIC")]
    topic: Option<String>,
    /// An interval longer than K times the median interval counts as a gap.
    #[arg(long, value_name = "K", default_value_t = 3.0)]
    gap_factor: f64,
    /// Print JSON (schema posegauge.info/1) instead of text.
    #[arg(long)]
    json: bool,
    /// Convert the one FILE to FORMAT (tum, kitti or euroc), written to OUT.
    #[arg(long, num_args = 2, value_names = ["FORMAT", "OUT"])]
    to: Option<Vec<String>>,
}

/// One file's summary (the `files[]` entries of `posegauge.info/1`).
#[derive(Debug, Serialize)]
struct FileInfo {
    path: String,
    /// `tum`, `kitti`, `euroc` or `ros2-bag`.
    format: String,
    /// Why that format: detected from the content, given with --format, or a bag.
    format_reason: String,
    topic: Option<String>,
    poses: usize,
    /// 1-based lines (bags: message indices) of the first and last pose.
    lines: [u64; 2],
    /// `None` for a KITTI file read without a times file.
    stamps: Option<StampInfo>,
    path_length_m: f64,
    /// `None` for KITTI (matrices, no quaternions).
    quaternions: Option<QuaternionInfo>,
    duplicate_stamps: DuplicateInfo,
    sorted: bool,
    hints: Vec<HintInfo>,
}

#[derive(Debug, Serialize)]
struct StampInfo {
    first_s: f64,
    last_s: f64,
    first_ns: i64,
    last_ns: i64,
    duration_s: f64,
    /// `(poses − 1) / duration`; `None` when the duration is 0.
    mean_rate_hz: Option<f64>,
    /// Median of the positive intervals; `None` without any.
    median_interval_s: Option<f64>,
    gaps: GapInfo,
}

#[derive(Debug, Serialize)]
struct GapInfo {
    factor: f64,
    /// `factor` × the median interval; `None` without a median.
    threshold_s: Option<f64>,
    /// Intervals longer than the threshold.
    count: usize,
    /// The largest interval between consecutive poses.
    largest: Option<Interval>,
}

#[derive(Debug, Serialize)]
struct Interval {
    duration_s: f64,
    from_s: f64,
    to_s: f64,
    from_line: u64,
    to_line: u64,
    /// Index of the first pose of the interval.
    #[serde(skip)]
    index: usize,
}

#[derive(Debug, Serialize)]
struct QuaternionInfo {
    /// Norms off 1 by more than `warn_above`.
    norm_warnings: u64,
    max_norm_error: f64,
    warn_above: f64,
}

#[derive(Debug, Serialize)]
struct DuplicateInfo {
    count: usize,
    /// Lines of the first pair.
    first: Option<[u64; 2]>,
}

#[derive(Debug, Serialize)]
struct HintInfo {
    code: String,
    message: String,
}

#[derive(Debug, Serialize)]
struct Failed {
    path: String,
    error: String,
}

#[derive(Debug, Serialize)]
struct Converted {
    path: String,
    format: &'static str,
    poses: usize,
    times_file: Option<String>,
}

#[derive(Debug, Serialize)]
struct InfoDocument {
    schema: &'static str,
    files: Vec<FileInfo>,
    failed: Vec<Failed>,
    converted: Option<Converted>,
}

fn stamp_info(t: &Trajectory, stamps: &[i64], factor: f64) -> StampInfo {
    let (first, last) = (stamps[0], stamps[stamps.len() - 1]);
    let duration_s = ns_to_s(last - first);
    let mut positive: Vec<i64> = stamps.windows(2).map(|w| w[1] - w[0]).filter(|&d| d > 0).collect();
    let median_ns = (!positive.is_empty()).then(|| {
        let mid = positive.len() / 2;
        *positive.select_nth_unstable(mid).1
    });
    let median_interval_s = median_ns.map(ns_to_s);
    let threshold_s = median_interval_s.map(|m| m * factor);
    let count = threshold_s.map_or(0, |th| stamps.windows(2).filter(|w| ns_to_s(w[1] - w[0]) > th).count());
    let largest = (0..stamps.len().saturating_sub(1))
        .max_by_key(|&i| (stamps[i + 1] - stamps[i], std::cmp::Reverse(i)))
        .map(|i| Interval {
            duration_s: ns_to_s(stamps[i + 1] - stamps[i]),
            from_s: ns_to_s(stamps[i]),
            to_s: ns_to_s(stamps[i + 1]),
            from_line: t.lines[i].into(),
            to_line: t.lines[i + 1].into(),
            index: i,
        });
    StampInfo {
        first_s: ns_to_s(first),
        last_s: ns_to_s(last),
        first_ns: first,
        last_ns: last,
        duration_s,
        mean_rate_hz: (last > first).then(|| (stamps.len() - 1) as f64 / duration_s),
        median_interval_s,
        gaps: GapInfo { factor, threshold_s, count, largest },
    }
}

fn file_info(
    path: &Path,
    t: &Trajectory,
    format: String,
    format_reason: String,
    topic: Option<String>,
    factor: f64,
) -> FileInfo {
    let input = &t.input;
    FileInfo {
        path: path.display().to_string(),
        quaternions: (format != "kitti").then_some(QuaternionInfo {
            norm_warnings: input.quaternion_norm_warnings,
            max_norm_error: input.max_quaternion_norm_error,
            warn_above: QUATERNION_NORM_WARN,
        }),
        format,
        format_reason,
        topic,
        poses: t.len(),
        lines: [t.lines.first().map_or(0, |&l| l.into()), t.lines.last().map_or(0, |&l| l.into())],
        stamps: t.stamps_ns.as_deref().filter(|s| !s.is_empty()).map(|s| stamp_info(t, s, factor)),
        path_length_m: t.path_length_m(),
        duplicate_stamps: DuplicateInfo {
            count: input.duplicate_stamps.len(),
            first: input.duplicate_stamps.first().map(|&(a, b)| [a, b]),
        },
        sorted: input.sorted,
        hints: input.hints.iter().map(|h| HintInfo { code: h.code.to_string(), message: h.message.clone() }).collect(),
    }
}

/// The text block of one file.
fn text(info: &FileInfo, t: &Trajectory) -> String {
    let mut s = format!("{}\n", info.path);
    let mut row = |key: &str, value: String| s.push_str(&format!("  {key:<12} {value}\n"));
    let topic = info.topic.as_ref().map(|t| format!(", topic {t}")).unwrap_or_default();
    row("format", format!("{}{topic} ({})", info.format, info.format_reason));
    let (unit, units) = if info.format == "ros2-bag" { ("message", "messages") } else { ("line", "lines") };
    row("poses", format!("{} ({units} {}–{})", info.poses, info.lines[0], info.lines[1]));
    match (&info.stamps, t.stamps_ns.as_deref()) {
        (Some(st), Some(stamps)) => {
            row("stamps", format!("{} … {} s", exact_seconds(stamps[0]), exact_seconds(stamps[stamps.len() - 1])));
            row("duration", format!("{:.3} s", st.duration_s));
            let rate = st.mean_rate_hz.map_or("-".to_owned(), |r| format!("{r:.2} Hz mean"));
            let median = st.median_interval_s.map(|m| format!(", median interval {m:.4} s")).unwrap_or_default();
            row("rate", format!("{rate}{median}"));
            let gaps = match st.gaps.threshold_s {
                Some(th) => {
                    format!("{} intervals longer than {} × the median ({th:.4} s)", st.gaps.count, st.gaps.factor)
                }
                None => "-".to_owned(),
            };
            row("gaps", gaps);
            if let Some(g) = &st.gaps.largest {
                let i = g.index;
                row(
                    "largest gap",
                    format!(
                        "{:.4} s, from {} s ({unit} {}) to {} s ({unit} {})",
                        g.duration_s,
                        exact_seconds(stamps[i]),
                        g.from_line,
                        exact_seconds(stamps[i + 1]),
                        g.to_line
                    ),
                );
            }
        }
        _ => row("stamps", "none (KITTI rows carry no stamps; --kitti-times FILE supplies them)".to_owned()),
    }
    row("path length", format!("{:.2} m", info.path_length_m));
    if let Some(q) = &info.quaternions {
        row(
            "quaternions",
            format!(
                "max | |q| − 1 | = {:.1e}, {} off by more than {:e} (normalized and used)",
                q.max_norm_error, q.norm_warnings, q.warn_above
            ),
        );
    }
    let d = &info.duplicate_stamps;
    let dups = match d.first {
        Some([a, b]) => format!("{} (first: {units} {a} and {b}; both poses kept)", d.count),
        None => "0".to_owned(),
    };
    if info.stamps.is_some() {
        row("duplicates", dups);
    }
    if info.sorted {
        row("sorted", "yes (--sort: the stamps were out of order)".to_owned());
    }
    for h in &info.hints {
        row("hint", format!("[{}] {}", h.code, h.message));
    }
    s
}

/// Reads one file the way `eval` would, and how its format was decided.
fn read(args: &InfoArgs, path: &Path) -> Result<(Trajectory, String, String, Option<String>), Failure> {
    let mut opts = args.input.read_options(None, args.topic.as_ref());
    if is_bag(path).map_err(bad_input)? {
        let t = read_trajectory(path, &opts).map_err(bad_input)?;
        return Ok((t, "ros2-bag".to_owned(), "a ROS 2 bag (rosbag2 MCAP)".to_owned(), args.topic.clone()));
    }
    let (format, reason) = match opts.format {
        Some(format) => (format, "given with --format".to_owned()),
        None => {
            let d = detect(path).map_err(bad_input)?;
            (d.format, format!("detected: {}", d.reason))
        }
    };
    // The times file belongs to KITTI files: with several files, the others are read without it.
    if format != Format::Kitti && args.files.len() > 1 {
        opts.kitti_times = None;
    }
    let t = read_trajectory(path, &opts).map_err(bad_input)?;
    Ok((t, format.name().to_owned(), reason, None))
}

fn convert(args: &InfoArgs, to: &[String], t: &Trajectory) -> Result<Written, Failure> {
    let format: Format = to[0].parse().map_err(bad_input)?;
    let out = PathBuf::from(&to[1]);
    let input = &args.files[0];
    if std::fs::canonicalize(&out).ok().is_some_and(|o| std::fs::canonicalize(input).ok() == Some(o)) {
        return Err(bad_input(anyhow::anyhow!("--to {}: OUT is the input file {}", to[1], input.display())));
    }
    if format.has_stamps() && t.stamps_ns.is_none() {
        return Err(bad_input(anyhow::anyhow!(
            "{} has no stamps (KITTI rows carry none): pass --kitti-times FILE to convert it to {format}",
            input.display()
        )));
    }
    write_trajectory(&out, t, format).map_err(other)
}

/// Runs `posegauge info`.
pub fn run(args: &InfoArgs) -> Result<ExitCode, Failure> {
    let refused = [
        ("--ref-format", args.input.ref_format.is_some()),
        ("--est-format", args.input.est_format.is_some()),
        ("--ref-topic", args.input.ref_topic.is_some()),
        ("--est-topic", args.input.est_topic.is_some()),
    ];
    if let Some((flag, _)) = refused.iter().find(|(_, given)| *given) {
        return Err(bad_input(anyhow::anyhow!(
            "{flag} applies to eval: info reads every FILE with --format and --topic"
        )));
    }
    if !(args.gap_factor.is_finite() && args.gap_factor > 0.0) {
        return Err(bad_input(anyhow::anyhow!("--gap-factor must be a positive number, not {}", args.gap_factor)));
    }
    if let Some(to) = &args.to {
        to[0].parse::<Format>().map_err(bad_input)?;
        if args.files.len() != 1 {
            return Err(bad_input(anyhow::anyhow!("--to converts one FILE, {} were given", args.files.len())));
        }
    }
    let mut doc = InfoDocument { schema: SCHEMA, files: Vec::new(), failed: Vec::new(), converted: None };
    let mut status = ExitCode::SUCCESS;
    for path in &args.files {
        match read(args, path) {
            Ok((t, format, reason, topic)) => {
                let info = file_info(path, &t, format, reason, topic, args.gap_factor);
                if args.json {
                    info.hints.iter().for_each(|h| out::warn(format_args!("{}: {}", info.path, h.message)));
                } else {
                    let separator = if doc.files.is_empty() { "" } else { "\n" };
                    out::print(&format!("{separator}{}", text(&info, &t))).map_err(other)?;
                }
                if let Some(to) = &args.to {
                    let written = convert(args, to, &t)?;
                    let times = match &written.times_file {
                        Some(times) => format!(
                            "; stamps to {} (read them back with --kitti-times {})",
                            times.display(),
                            times.display()
                        ),
                        None if written.format == Format::Kitti => "; the input has no stamps, none written".to_owned(),
                        None => String::new(),
                    };
                    eprintln!(
                        "posegauge: wrote {} poses to {} ({}){times}",
                        written.poses,
                        written.path.display(),
                        written.format
                    );
                    doc.converted = Some(Converted {
                        path: written.path.display().to_string(),
                        format: written.format.name(),
                        poses: written.poses,
                        times_file: written.times_file.as_ref().map(|p| p.display().to_string()),
                    });
                }
                doc.files.push(info);
            }
            Err(f) => {
                if args.to.is_some() {
                    return Err(f);
                }
                eprintln!("posegauge: error: {:#}", f.error);
                status = ExitCode::from(f.status);
                doc.failed.push(Failed { path: path.display().to_string(), error: format!("{:#}", f.error) });
            }
        }
    }
    if args.json {
        out::outln!("{}", serde_json::to_string_pretty(&doc).map_err(other)?).map_err(other)?;
    }
    Ok(status)
}
