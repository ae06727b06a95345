//! `posegauge table`: the method × sequence leaderboard from saved reports, written to stdout or
//! `--output`. This module holds the command's arguments; the leaderboard itself (grouping,
//! ranking, the option checks, Markdown/CSV/LaTeX) is [`crate::table`].

use super::failure::{Failure, bad_input, other};
use crate::table;
use anyhow::Context as _;
use clap::Args;
use std::io::Write as _;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
#[command(
    after_help = "Reports are `posegauge eval`/`listen` JSON files (posegauge.report/1) or many-run documents (posegauge.runs/1); runs are grouped by run.method and run.sequence (set them with --method/--sequence when evaluating). Runs evaluated with different metric options (association, alignment, RPE delta and pairs, robustness settings: whatever changes the chosen metric) are refused in one table, naming the option and the reports on each side, unless --mixed-options.\n\nExit status: 0 success, 2 bad usage or a file that is not a report, 1 other failure."
)]
pub(crate) struct TableArgs {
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

/// Runs `posegauge table`: the leaderboard to stdout or `--output`, warnings on stderr.
pub(crate) fn run(args: &TableArgs) -> Result<(), Failure> {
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
    warnings.iter().for_each(crate::out::warn);
    match &args.output {
        Some(path) => std::fs::write(path, &text)
            .with_context(|| format!("writing the table to {}", path.display()))
            .map_err(other),
        None => std::io::stdout().lock().write_all(text.as_bytes()).map_err(other),
    }
}
