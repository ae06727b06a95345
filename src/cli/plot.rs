//! `posegauge plot`: draws the figures ([`crate::plot`]) of estimates evaluated against a
//! reference as `eval` does (through [`super::eval::Evaluator`]), of `.hgrm` latency files, and of
//! the robustness curves of saved reports, into one folder, and lists the files written.

use super::args::{InputArgs, MetricArgs, PlotFormatArg, RunNameArgs, plot_scale};
use super::eval::{CropArgs, Evaluator};
use super::failure::{Failure, bad_input, other, plot_failure};
use crate::{plot, runs};
use anyhow::Context as _;
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
#[command(
    group(clap::ArgGroup::new("plot_source").required(true).multiple(true).args(["estimate", "hgrm", "reports"])),
    after_help = "Figures: with --ref/--est, per estimate RUN_trajectory_top (RUN_trajectory_side when the reference climbs at least 2 m and 10 % of its width), RUN_ape, RUN_rpe, RUN_velocity_error, RUN_motion, and for all estimates of a sequence SEQ_robustness and (two or more) SEQ_motion_band and SEQ_overlay_top (every aligned estimate over the reference); with --hgrm, latency and inter_arrival; with REPORT.json files (reports or many-run documents, whose every run is a curve labelled METHOD/SEQUENCE), SEQ_robustness per sequence. RUN is METHOD_LABEL_SEQUENCE (LABEL: the estimate's file stem; a part the label already holds is left out: fr2_desk_ORB_evo), SEQ is METHOD_SEQUENCE when every run of the figure has one method, else SEQUENCE (set both with --method/--sequence); names keep ASCII letters, digits, . - and _, anything else becomes _. --plot-scale scales fonts and lines.\n\nExit status: 0 success, 2 bad usage or bad input, 1 other failure."
)]
pub(crate) struct PlotArgs {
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

/// `.hgrm` files of a file or folder argument (a folder's, sorted by name).
pub(super) fn hgrm_files(path: &Path) -> Result<Vec<PathBuf>, Failure> {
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

/// Runs `posegauge plot`: every figure asked for, each file written listed on stdout.
pub(crate) fn run(args: &PlotArgs) -> Result<(), Failure> {
    let formats = args.plot_format.options(args.plot_scale);
    let mut written = Vec::new();
    let mut run_reports = Vec::new();
    if let (Some(reference_path), false) = (&args.reference, args.estimate.is_empty()) {
        let estimates = runs::expand_estimates(&args.estimate, reference_path).map_err(bad_input)?;
        let reference = args.input.read_reference(reference_path)?;
        let evaluator = Evaluator::new(reference_path, &args.estimate, &args.metrics, &args.names, &args.crop, true)?;
        let mut evaluated = Vec::new();
        for result in evaluator.evaluate_all(&args.input, &reference, &estimates, args.jobs, &|_, _, _, _, _| Ok(()))? {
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
            run_reports.extend(labels.into_iter().zip(evaluated.into_iter().map(|(report, _)| report)));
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
        let mut documents = Vec::new();
        for (label, path) in runs::labels(&args.reports).into_iter().zip(&args.reports) {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading the report {}", path.display()))
                .map_err(bad_input)?;
            let value: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("{} is not a JSON report", path.display()))
                .map_err(bad_input)?;
            documents.push((label, value));
        }
        // Every file is read before any is checked to be a report.
        for (label, value) in documents {
            run_reports.extend(plot::reports_of_document(&label, value).map_err(plot_failure)?);
        }
        written.extend(plot::curve_figures(&args.out, &run_reports, &formats).map_err(plot_failure)?);
    }
    let mut seen = std::collections::HashSet::new();
    written.retain(|p| seen.insert(p.clone()));
    crate::out::wrote(&written).map_err(other)
}
