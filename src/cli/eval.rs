//! `posegauge eval`: one or many estimates against a reference read from files. One pair is read
//! on two threads and printed as the report's summary; several estimates (repeated `--est`, or a
//! folder) are evaluated on all cores into the many-runs document of [`crate::runs`]. `--json`,
//! `--plot`, `--save-errors` and `--save-aligned` write the report, the figures and evo's saved
//! results. [`Evaluator`] (how an estimate becomes a report with its `run` names, cropped to
//! `--t-start`/`--t-end` by [`CropArgs`]) is shared with `posegauge plot`.

use super::args::{InputArgs, MetricArgs, PlotFormatArg, RunNameArgs, plot_scale, seconds};
use super::failure::{Failure, bad_input, is_stdout, other, plot_failure, write_json};
use crate::{out, plot, runs, save};
use anyhow::Context as _;
use clap::Args;
use posegauge_evaluator::eval::{EvalOptions, evaluate, evaluate_with_series};
use posegauge_evaluator::report::{Report, RunSection};
use posegauge_evaluator::series::PlotSeries;
use posegauge_shared::Trajectory;
use posegauge_shared::formats::Format;
use posegauge_shared::time::ns_to_s;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
#[command(
    after_help = "With several estimates (repeated --est, or a folder: its .txt/.csv/.tum/.kitti/.mcap files in natural order, the reference left out) every run is evaluated on all cores, a progress bar shows on a terminal, and --json writes one document (schema posegauge.runs/1) with each run's report and the aggregate (mean and population std over runs).\n\nExit status: 0 success, 2 bad usage or bad input (with several estimates: also when any run failed, after writing the others), 1 other failure."
)]
pub(crate) struct EvalArgs {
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
#[derive(Args, Debug, Clone)]
pub(super) struct CropArgs {
    /// Evaluate only the poses from S seconds after the reference's first stamp on (evo's
    /// --t_start); estimate stamps count with --t-offset added.
    #[arg(long, value_name = "S", value_parser = seconds, allow_hyphen_values = true)]
    t_start: Option<i64>,
    /// Evaluate only the poses up to S seconds after the reference's first stamp (evo's --t_end).
    #[arg(long, value_name = "S", value_parser = seconds, allow_hyphen_values = true)]
    t_end: Option<i64>,
}

/// One estimate's evaluation: its report, and the per-sample series when figures are wanted.
pub(super) type Evaluated = anyhow::Result<(Report, Option<PlotSeries>)>;

/// What `eval` and `plot` share: how each estimate becomes a report with its `run` names.
pub(super) struct Evaluator<'a> {
    reference_path: &'a Path,
    /// The estimates as given (files and folders), for the default method names.
    given: &'a [PathBuf],
    opts: EvalOptions,
    names: &'a RunNameArgs,
    sequence: String,
    series: bool,
    crop: &'a CropArgs,
}

impl<'a> Evaluator<'a> {
    /// Evaluates only the poses in the `crop` window, with the per-sample series when `series`.
    pub(super) fn new(
        reference_path: &'a Path,
        given: &'a [PathBuf],
        metrics: &MetricArgs,
        names: &'a RunNameArgs,
        crop: &'a CropArgs,
        series: bool,
    ) -> Result<Self, Failure> {
        let sequence = names.sequence.clone().unwrap_or_else(|| runs::default_sequence(reference_path));
        let opts = metrics.options()?;
        Ok(Self { reference_path, given, opts, names, sequence, series, crop })
    }

    fn run_of(&self, estimate: &Path) -> RunSection {
        RunSection {
            method: self.names.method.clone().unwrap_or_else(|| runs::default_method(estimate, self.given)),
            sequence: self.sequence.clone(),
            reference: Some(self.reference_path.display().to_string()),
            estimate: Some(estimate.display().to_string()),
        }
    }

    /// Both trajectories cut to the `--t-start`/`--t-end` window, or `None` when no window was
    /// asked for.
    fn crop(
        &self,
        reference: &Trajectory,
        estimate: &Trajectory,
        path: &Path,
    ) -> anyhow::Result<Option<(Trajectory, Trajectory)>> {
        let CropArgs { t_start, t_end } = *self.crop;
        let s = |ns: i64| ns_to_s(ns).to_string();
        let window = match (t_start, t_end) {
            (None, None) => return Ok(None),
            (Some(a), Some(b)) if b <= a => anyhow::bail!("--t-end {} s is not after --t-start {} s", s(b), s(a)),
            (Some(a), Some(b)) => format!("between {} s and {} s", s(a), s(b)),
            (Some(a), None) => format!("from {} s on", s(a)),
            (None, Some(b)) => format!("up to {} s", s(b)),
        } + " after the reference's first stamp";
        let no_stamps = |path: &Path| {
            anyhow::anyhow!(
                "--t-start/--t-end need stamps, and {} has none (a KITTI file: give --kitti-times)",
                path.display()
            )
        };
        let stamps = reference.stamps_ns.as_deref().ok_or_else(|| no_stamps(self.reference_path))?;
        let (Some(&first), Some(&last)) = (stamps.first(), stamps.last()) else {
            anyhow::bail!("the reference {} has no pose", self.reference_path.display());
        };
        let from = t_start.map(|t| first.saturating_add(t));
        let to = t_end.map(|t| first.saturating_add(t));
        let cut_reference = reference.within(from, to).ok_or_else(|| no_stamps(self.reference_path))?;
        if cut_reference.is_empty() {
            anyhow::bail!("no reference pose {window}: the reference spans {} s", ns_to_s(last.saturating_sub(first)));
        }
        let shift = |t: Option<i64>| t.map(|t| t.saturating_sub(self.opts.association.t_offset_ns));
        let cut_estimate = estimate.within(shift(from), shift(to)).ok_or_else(|| no_stamps(path))?;
        if cut_estimate.is_empty() {
            anyhow::bail!("no pose of the estimate {} {window}", path.display());
        }
        Ok(Some((cut_reference, cut_estimate)))
    }

    fn evaluate(&self, reference: &Trajectory, estimate: &Trajectory, path: &Path) -> Evaluated {
        let context = || format!("evaluating {} against {}", path.display(), self.reference_path.display());
        let cut = self.crop(reference, estimate, path)?;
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
    ///
    /// `after` runs on the worker for every run that gave a report, while its estimate is still
    /// in memory (`eval --save-aligned` writes it from there instead of reading the file again);
    /// its first failure is returned once every run is done.
    pub(super) fn evaluate_all(
        &self,
        input: &InputArgs,
        reference: &Trajectory,
        estimates: &[PathBuf],
        jobs: Option<u32>,
        after: &AfterRun<'_>,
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
        let results: Vec<(Evaluated, Result<(), Failure>)> = pool.install(|| {
            use rayon::prelude::*;
            estimates
                .par_iter()
                .enumerate()
                .map(|(k, path)| {
                    let mut saved = Ok(());
                    let result = input.read_estimate(path).map_err(|f| f.error).and_then(|estimate| {
                        let run = self.evaluate(reference, &estimate, path)?;
                        saved = after(k, path, &estimate, &run.0, run.1.as_ref());
                        Ok(run)
                    });
                    progress
                        .set_message(path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()));
                    progress.inc(1);
                    (result, saved)
                })
                .collect()
        });
        progress.finish_and_clear();
        let (results, saved): (Vec<Evaluated>, Vec<Result<(), Failure>>) = results.into_iter().unzip();
        saved.into_iter().collect::<Result<(), Failure>>()?;
        Ok(results)
    }
}

/// What [`Evaluator::evaluate_all`] does with each run that gave a report: (index of the
/// estimate, its path, the estimate, its report, its series).
pub(super) type AfterRun<'a> =
    dyn Fn(usize, &Path, &Trajectory, &Report, Option<&PlotSeries>) -> Result<(), Failure> + Sync + 'a;

/// `--plot`: the figures of `runs` (when there are any), and which files they went to (unless
/// stdout has the JSON).
fn write_run_figures(args: &EvalArgs, runs: &[plot::RunData<'_>]) -> Result<(), Failure> {
    let (Some(dir), false) = (&args.plot, runs.is_empty()) else { return Ok(()) };
    let written = plot::run_figures(dir, runs, &args.plot_format.options(args.plot_scale)).map_err(plot_failure)?;
    if is_stdout(args.json.as_deref()) { Ok(()) } else { out::wrote(&written).map_err(other) }
}

/// `--save-errors` and `--save-aligned` of one run: FILE for a single estimate (`label` `None`),
/// FOLDER/LABEL_errors.csv and FOLDER/LABEL_aligned.EXT for one of several.
fn save_run(
    args: &EvalArgs,
    label: Option<&str>,
    path: &Path,
    estimate: &Trajectory,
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
    let forced = args.input.est_format.unwrap_or(args.input.format).format();
    let format = forced.unwrap_or_else(|| posegauge_shared::formats::detect_format(path).unwrap_or(Format::Tum));
    let file = match label {
        None => target.clone(),
        Some(label) => {
            let ext = if format == Format::Euroc { "csv" } else { "txt" };
            save::per_run_path(target, label, &format!("aligned.{ext}")).map_err(other)?
        }
    };
    let offset = report.association.t_offset_estimate.map_or(args.metrics.t_offset_ns(), |e| e.offset_ns);
    let written = save::write_aligned(&file, estimate, &report.alignment, offset, format).map_err(other)?;
    if let Some(times) = &written.times_file {
        eprintln!("posegauge: the aligned estimate's stamps went to {} (KITTI rows have none)", times.display());
    }
    Ok(())
}

/// Runs `posegauge eval`: one pair, or every estimate on the worker threads (exit 2 when any run failed).
pub(crate) fn run(args: &EvalArgs) -> Result<ExitCode, Failure> {
    let estimates = runs::expand_estimates(&args.estimates, &args.reference).map_err(bad_input)?;
    let series = args.plot.is_some() || args.save_errors.is_some();
    let evaluator = Evaluator::new(&args.reference, &args.estimates, &args.metrics, &args.names, &args.crop, series)?;
    let json_to_stdout = is_stdout(args.json.as_deref());
    let several = estimates.len() > 1 || args.estimates.iter().any(|e| e.is_dir() && estimates.first() != Some(e));
    let labels = runs::labels(&estimates);
    if !several {
        // One pair: both files are read at once, on two threads.
        let (reference, estimate) = args.input.read_pair(Some(&args.reference), Some(&estimates[0]))?;
        let (Some(reference), Some(estimate)) = (reference, estimate) else {
            return Err(other(anyhow::anyhow!("both files were read but one is missing")));
        };
        let (report, series) = evaluator.evaluate(&reference, &estimate, &estimates[0]).map_err(bad_input)?;
        report.warnings.iter().for_each(|w| out::warn(&w.message));
        if !json_to_stdout {
            out::print(&report.summary()).map_err(other)?;
        }
        if let Some(path) = &args.json {
            write_json(&report, path)?;
        }
        save_run(args, None, &estimates[0], &estimate, &report, series.as_ref())?;
        if let Some(series) = &series {
            write_run_figures(args, &[plot::RunData { label: &labels[0], report: &report, series }])?;
        }
        return Ok(ExitCode::SUCCESS);
    }

    let reference = args.input.read_reference(&args.reference)?;
    let save = |k: usize, path: &Path, estimate: &Trajectory, report: &Report, series: Option<&PlotSeries>| {
        save_run(args, Some(&labels[k]), path, estimate, report, series)
    };
    let results = evaluator.evaluate_all(&args.input, &reference, &estimates, args.jobs, &save)?;
    let (mut kept, mut reports, mut series, mut failed) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for ((path, label), result) in estimates.iter().zip(&labels).zip(results) {
        match result {
            Ok((report, run_series)) => {
                report.warnings.iter().for_each(|w| out::warn(format_args!("{label}: {}", w.message)));
                kept.push(label.clone());
                reports.push(report);
                series.push(run_series);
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
    let aggregate = runs::Aggregate::of(&reports, &failed);
    if !json_to_stdout {
        out::print(&aggregate.summary(&kept, &reports, &failed)).map_err(other)?;
    }
    if let Some(path) = &args.json {
        let doc =
            runs::RunsDocument { schema: runs::RUNS_SCHEMA, aggregate: &aggregate, runs: &reports, failed: &failed };
        write_json(&doc, path)?;
    }
    let runs: Vec<plot::RunData<'_>> = kept
        .iter()
        .zip(&reports)
        .zip(&series)
        .filter_map(|((label, report), series)| Some(plot::RunData { label, report, series: series.as_ref()? }))
        .collect();
    write_run_figures(args, &runs)?;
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
