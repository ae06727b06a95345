//! `posegauge table`: the leaderboard of the SubT-MRS paper's Tables 3–4 from saved reports.
//!
//! One row per `run.method`, one column per `run.sequence`, each entry the mean of the chosen
//! metric over the runs of that method on that sequence, its rank within the column, the row's
//! average over the sequences it has and its overall rank. A row is incomplete (`*`) when a
//! sequence is missing, a run failed or a run lacks the metric (a report without stamps has no
//! `R_p`); incomplete rows rank after every complete one, as in the paper.

use crate::runs::{FailedRun, RUNS_SCHEMA, SavedRuns, mean};
use posegauge_evaluator::report::{Report, SCHEMA};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

/// The metric of a leaderboard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TableMetric {
    /// APE translation RMSE, m (lower is better).
    Ate,
    /// RPE translation RMSE, m (lower is better).
    Rpe,
    /// Robustness `R_p`, linear velocity (higher is better).
    #[value(name = "r_p")]
    RP,
    /// Robustness `R_r`, angular velocity (higher is better).
    #[value(name = "r_r")]
    RR,
    /// The SubT-MRS released scorer's translation area (`--subt-scorer`; higher is better).
    #[value(name = "subt_r_p", alias = "subt_scorer")]
    SubtRP,
    /// The SubT-MRS released scorer's rotation area (higher is better).
    #[value(name = "subt_r_r")]
    SubtRR,
}

impl TableMetric {
    /// The options that change this metric's number, each with its report key and how to read
    /// it from a report: runs that differ in one of them are not comparable (APE depends on the
    /// association and the alignment, RPE also on its pair selection, robustness on the
    /// association and its own options; the released scorer has fixed rules of its own).
    fn options(self) -> Vec<OptionOf> {
        let mut options: Vec<OptionOf> = ASSOCIATION_OPTIONS.to_vec();
        match self {
            TableMetric::SubtRP | TableMetric::SubtRR => options.clear(),
            TableMetric::Ate => options.push(ALIGNMENT_OPTION),
            TableMetric::Rpe => {
                options.push(ALIGNMENT_OPTION);
                options.extend(RPE_OPTIONS);
            }
            TableMetric::RP | TableMetric::RR => options.extend(ROBUSTNESS_OPTIONS),
        }
        options
    }

    /// The metric options of one report, by key, as the messages show them.
    fn options_of(self, report: &Report) -> Vec<(&'static str, String)> {
        self.options().into_iter().map(|(key, read)| (key, read(report))).collect()
    }

    fn higher_is_better(self) -> bool {
        matches!(self, TableMetric::RP | TableMetric::RR | TableMetric::SubtRP | TableMetric::SubtRR)
    }

    fn title(self) -> &'static str {
        match self {
            TableMetric::Ate => "ATE: APE translation RMSE (m), lower is better",
            TableMetric::Rpe => "RPE: translation RMSE (m), lower is better",
            TableMetric::RP => "R_p: robustness on linear velocity, higher is better",
            TableMetric::RR => "R_r: robustness on angular velocity, higher is better",
            TableMetric::SubtRP => "SubT-MRS released scorer R_p: per-frame RPE translation, higher is better",
            TableMetric::SubtRR => "SubT-MRS released scorer R_r: per-frame RPE rotation, higher is better",
        }
    }

    /// The metric of one report: `None` when the report has none (`robustness: null` without
    /// stamps), an error naming its report key when it holds something no posegauge report holds.
    fn value(self, report: &Report) -> Result<Option<f64>, String> {
        let rmse = |stats: &Option<posegauge_evaluator::stats::ErrorStats>| stats.as_ref().map(|s| s.rmse);
        let (key, value) = match self {
            TableMetric::Ate => ("ape.translation_m.rmse", rmse(&report.ape.translation_m)),
            TableMetric::Rpe => ("rpe.translation_m.rmse", rmse(&report.rpe.translation_m)),
            TableMetric::RP => ("robustness.r_p", report.robustness.as_ref().and_then(|r| r.section()).map(|r| r.r_p)),
            TableMetric::RR => ("robustness.r_r", report.robustness.as_ref().and_then(|r| r.section()).map(|r| r.r_r)),
            TableMetric::SubtRP => ("subt_scorer.r_p", report.subt_scorer.as_ref().map(|s| s.r_p)),
            TableMetric::SubtRR => ("subt_scorer.r_r", report.subt_scorer.as_ref().map(|s| s.r_r)),
        };
        let Some(x) = value else { return Ok(None) };
        let range = if self.higher_is_better() { 0.0..=1.0 } else { 0.0..=f64::MAX };
        if range.contains(&x) {
            Ok(Some(x))
        } else {
            Err(format!("{key} is {}, not a value a posegauge report holds", Value::from(x)))
        }
    }
}

/// Output format of a leaderboard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TableFormat {
    /// GitHub Markdown.
    Md,
    /// Comma-separated values (RFC 4180), full precision.
    Csv,
    /// LaTeX `tabular` (booktabs).
    Latex,
}

/// Entries of one (method, sequence) cell.
#[derive(Default)]
struct Cell {
    values: Vec<f64>,
    /// Runs without the metric or failed.
    missing: usize,
    /// Where each value came from (file, run) and the metric options it was evaluated with.
    origins: Vec<Origin>,
}

/// A run that put a value in a cell: its file, its place in the file and its metric options.
struct Origin {
    file: String,
    /// `None` for a single-run report, the index in `runs` for a many-run document.
    run: Option<usize>,
    options: Vec<(&'static str, String)>,
}

/// A metric option: its report key and its value in a report, as the messages show it.
type OptionOf = (&'static str, fn(&Report) -> String);

/// An option's value as the messages show it: strings bare, anything else as JSON, a value the
/// report does not record "not recorded".
fn option_text<T: Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(Value::Null) | Err(_) => "not recorded".into(),
        Ok(Value::String(s)) => s,
        Ok(other) => other.to_string(),
    }
}

/// A robustness option (`not recorded` when the report has no robustness section).
fn robustness_option<T: Serialize>(
    report: &Report,
    read: impl Fn(&posegauge_evaluator::report::RobustnessSection) -> T,
) -> String {
    report
        .robustness
        .as_ref()
        .and_then(|r| r.section())
        .map_or_else(|| "not recorded".into(), |r| option_text(&read(r)))
}

/// The association options: every metric depends on them.
const ASSOCIATION_OPTIONS: [OptionOf; 6] = [
    ("association.method", |r| option_text(&r.association.method)),
    ("association.max_dt_s", |r| option_text(&r.association.max_dt_s)),
    ("association.max_gap_s", |r| option_text(&r.association.max_gap_s)),
    ("association.t_offset_s", |r| option_text(&r.association.t_offset_s)),
    ("association.t_start_s", |r| option_text(&r.association.t_start_s)),
    ("association.t_end_s", |r| option_text(&r.association.t_end_s)),
];

/// The APE and RPE alignment.
const ALIGNMENT_OPTION: OptionOf = ("alignment.method", |r| option_text(&r.alignment.method));

/// The RPE pair selection.
const RPE_OPTIONS: [OptionOf; 4] = [
    ("rpe.delta", |r| option_text(&r.rpe.delta)),
    ("rpe.delta_unit", |r| option_text(&r.rpe.delta_unit)),
    ("rpe.all_pairs", |r| option_text(&r.rpe.all_pairs)),
    ("rpe.pairs_from", |r| option_text(&r.rpe.pairs_from)),
];

/// The robustness options.
const ROBUSTNESS_OPTIONS: [OptionOf; 8] = [
    ("robustness.method", |r| robustness_option(r, |s| s.method)),
    ("robustness.thresholds", |r| robustness_option(r, |s| s.thresholds)),
    ("robustness.knot_spacing_s", |r| robustness_option(r, |s| s.knot_spacing_s)),
    ("robustness.knot_max_gap_s", |r| robustness_option(r, |s| s.knot_max_gap_s)),
    ("robustness.spline", |r| robustness_option(r, |s| s.spline)),
    ("robustness.angular_frame", |r| robustness_option(r, |s| s.angular_frame)),
    ("robustness.align", |r| robustness_option(r, |s| s.align)),
    ("robustness.kappa", |r| robustness_option(r, |s| s.kappa)),
];

/// Every run of every file, grouped.
#[derive(Default)]
struct Runs {
    methods: Vec<String>,
    sequences: Vec<String>,
    cells: HashMap<(usize, usize), Cell>,
}

impl Runs {
    fn index(names: &mut Vec<String>, name: &str) -> usize {
        names.iter().position(|n| n == name).unwrap_or_else(|| {
            names.push(name.to_string());
            names.len() - 1
        })
    }

    fn cell(&mut self, method: &str, sequence: &str) -> &mut Cell {
        let key = (Self::index(&mut self.methods, method), Self::index(&mut self.sequences, sequence));
        self.cells.entry(key).or_default()
    }
}

/// The identity of a run, its whole report: the same report given twice (the same file, or a
/// single report also inside a runs document) counts once; two runs never compare equal.
fn run_key(run: &Report) -> String {
    serde_json::to_string(run).unwrap_or_default()
}

/// The failed runs of a many-run document (the rest of it is read as [`SavedRuns`]).
#[derive(Deserialize)]
struct FailedRuns {
    failed: Vec<FailedRun>,
}

/// Reads `doc` as a `T`, or says where it is not one: the first key (`runs[3].ape.translation_m.rmse`)
/// whose value does not read, and why (serde's own errors from a `Value` name no place).
fn read_as<T: serde::de::DeserializeOwned>(doc: &Value) -> Result<T, String> {
    serde_path_to_error::deserialize(doc).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        // A section that reads itself from a buffered value may name itself already.
        if path.is_empty() || path == "." || inner.starts_with(&format!("{path}: ")) {
            inner
        } else {
            format!("{path}: {inner}")
        }
    })
}

fn collect(paths: &[&Path], metric: TableMetric, warnings: &mut Vec<String>) -> anyhow::Result<Runs> {
    let mut runs = Runs::default();
    let mut seen = std::collections::HashSet::new();
    for path in paths {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|error| anyhow::anyhow!("{shown}: cannot read the report: {error}"))?;
        let doc: Value =
            serde_json::from_str(&text).map_err(|error| anyhow::anyhow!("{shown}: not a JSON report: {error}"))?;
        let not = |why: &str| anyhow::anyhow!("{shown}: {why}");
        let unreadable = |schema: &str, why: String| {
            not(&format!(
                "not a posegauge report: {why} (read as {schema}; written by an older posegauge? evaluate again)"
            ))
        };
        let mut add = |runs: &mut Runs, report: &Report, run: Option<usize>| -> anyhow::Result<()> {
            let what = run.map_or_else(|| "the report".to_string(), |k| format!("run {k}"));
            let (m, s) = (&report.run.method, &report.run.sequence);
            if !seen.insert(run_key(report)) {
                warnings.push(format!("{shown}: {what} ({m} on {s}) was given before: counted once"));
                return Ok(());
            }
            let value = metric.value(report).map_err(|why| not(&format!("{what}: {why}")))?;
            let cell = runs.cell(m, s);
            match value {
                Some(v) => {
                    cell.values.push(v);
                    cell.origins.push(Origin { file: shown.clone(), run, options: metric.options_of(report) });
                }
                None => cell.missing += 1,
            }
            Ok(())
        };
        match doc.get("schema").and_then(Value::as_str) {
            Some(s) if s == SCHEMA => {
                let report: Report = read_as(&doc).map_err(|why| unreadable(SCHEMA, why))?;
                add(&mut runs, &report, None)?;
            }
            Some(s) if s == RUNS_SCHEMA => {
                let saved: SavedRuns = read_as(&doc).map_err(|why| unreadable(RUNS_SCHEMA, why))?;
                let failed: FailedRuns = read_as(&doc).map_err(|why| unreadable(RUNS_SCHEMA, why))?;
                for (k, report) in saved.runs.iter().enumerate() {
                    add(&mut runs, report, Some(k))?;
                }
                for f in &failed.failed {
                    runs.cell(&f.method, &f.sequence).missing += 1;
                }
            }
            other => {
                return Err(not(&format!(
                    "not a posegauge report (schema {}; expected {SCHEMA} or {RUNS_SCHEMA})",
                    other.map_or_else(|| "missing".to_string(), |s| format!("{s:?}"))
                )));
            }
        }
    }
    if runs.methods.is_empty() {
        anyhow::bail!("(none): no report given");
    }
    Ok(runs)
}

/// The runs behind one option value: each file once, with its runs (`runs 0–9`) when it is a
/// many-run document, and the cell when `with_cell` (the table-wide check); at most four files.
fn side_text(origins: &[(&Origin, &str)], with_cell: bool) -> String {
    let mut files: Vec<(&str, &str, Vec<usize>)> = Vec::new();
    for &(o, cell) in origins {
        let at = files.iter().position(|f| f.0 == o.file && f.1 == cell);
        let at = at.unwrap_or_else(|| {
            files.push((&o.file, cell, Vec::new()));
            files.len() - 1
        });
        files[at].2.extend(o.run);
    }
    let shown: Vec<String> = files
        .iter()
        .take(4)
        .map(|(file, cell, ks)| {
            let mut parts = Vec::new();
            if with_cell {
                parts.push(cell.to_string());
            }
            match ks.as_slice() {
                [] => {}
                [k] => parts.push(format!("run {k}")),
                [first, .., last] if ks.windows(2).all(|w| w[1] == w[0] + 1) => {
                    parts.push(format!("runs {first}–{last}"))
                }
                _ => parts.push(format!("runs {}", ks.iter().map(usize::to_string).collect::<Vec<_>>().join(", "))),
            }
            if parts.is_empty() { file.to_string() } else { format!("{file} ({})", parts.join(", ")) }
        })
        .collect();
    let more = files.len().saturating_sub(4);
    if more > 0 { format!("{} and {more} more", shown.join(", ")) } else { shown.join(", ") }
}

/// Which metric options differ among `origins`: `KEY is A in FILES, B in FILES` for every
/// differing key, or `None` when they all agree.
fn differences(origins: &[(&Origin, &str)], with_cell: bool) -> Option<String> {
    let first = origins.first()?;
    let mut out = Vec::new();
    for (i, (key, _)) in first.0.options.iter().enumerate() {
        let mut sides: Vec<(&str, Vec<(&Origin, &str)>)> = Vec::new();
        for &(o, cell) in origins {
            let v = o.options[i].1.as_str();
            match sides.iter_mut().find(|s| s.0 == v) {
                Some(side) => side.1.push((o, cell)),
                None => sides.push((v, vec![(o, cell)])),
            }
        }
        if sides.len() > 1 {
            let each: Vec<String> =
                sides.iter().map(|(v, side)| format!("{v} in {}", side_text(side, with_cell))).collect();
            out.push(format!("{key} is {}", each.join(" but ")));
        }
    }
    (!out.is_empty()).then(|| out.join("; "))
}

/// Refuses runs evaluated with different metric options in one cell, and then in one table (a
/// leaderboard whose rows or columns used different options ranks what does not compare):
/// the error names each differing option and the files on each side. With `mixed` they are
/// combined, with a warning each.
fn check_options(runs: &Runs, mixed: bool, warnings: &mut Vec<String>) -> anyhow::Result<()> {
    let mut keys: Vec<(usize, usize)> = runs.cells.keys().copied().collect();
    keys.sort_unstable();
    let name = |(m, s): (usize, usize)| format!("{} on {}", runs.methods[m], runs.sequences[s]);
    let names: Vec<String> = keys.iter().map(|&k| name(k)).collect();
    let mut problems = Vec::new();
    for (key, cell_name) in keys.iter().zip(&names) {
        let origins: Vec<(&Origin, &str)> = runs.cells[key].origins.iter().map(|o| (o, cell_name.as_str())).collect();
        if let Some(diff) = differences(&origins, false) {
            problems.push(format!("runs evaluated with different metric options in one cell ({cell_name}): {diff}"));
        }
    }
    if problems.is_empty() {
        let origins: Vec<(&Origin, &str)> = keys
            .iter()
            .zip(&names)
            .flat_map(|(key, cell_name)| runs.cells[key].origins.iter().map(move |o| (o, cell_name.as_str())))
            .collect();
        if let Some(diff) = differences(&origins, true) {
            problems.push(format!("runs evaluated with different metric options in one table: {diff}"));
        }
    }
    if problems.is_empty() {
        return Ok(());
    }
    if mixed {
        warnings.extend(problems.into_iter().map(|p| format!("{p} (combined anyway: --mixed-options)")));
        return Ok(());
    }
    anyhow::bail!(
        "{}; the entries would not compare: evaluate them again with the same options, or give --mixed-options to combine them anyway",
        problems.join("; ")
    )
}

/// One entry of the leaderboard: the mean over the cell's runs, its rank in the column, and
/// the spread (`--spread`).
struct Entry {
    mean: f64,
    rank: usize,
    /// Population standard deviation over the runs, as the aggregate of many runs has it.
    std: f64,
    /// Runs with the metric.
    n: usize,
    /// Runs in the cell, with or without the metric.
    runs: usize,
}

/// One row of the leaderboard.
struct Row {
    method: String,
    /// Per sequence (`None`: no run has it).
    entries: Vec<Option<Entry>>,
    average: Option<f64>,
    complete: bool,
    rank: usize,
}

/// Competition ranks ("1224") of `values` (`None` unranked), best first.
fn ranks(values: &[Option<f64>], higher_is_better: bool, tier: &[bool]) -> Vec<usize> {
    let better = |a: f64, b: f64| if higher_is_better { a > b } else { a < b };
    values
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let Some(v) = *v else { return 0 };
            1 + values
                .iter()
                .enumerate()
                .filter(|&(j, w)| w.is_some_and(|w| (tier[j] && !tier[i]) || (tier[j] == tier[i] && better(w, v))))
                .count()
        })
        .collect()
}

fn rows(runs: &Runs, metric: TableMetric) -> Vec<Row> {
    let n_seq = runs.sequences.len();
    let means: Vec<Vec<Option<f64>>> = (0..runs.methods.len())
        .map(|m| {
            (0..n_seq)
                .map(|s| {
                    let c = runs.cells.get(&(m, s))?;
                    (!c.values.is_empty()).then(|| mean(&c.values))
                })
                .collect()
        })
        .collect();
    let complete: Vec<bool> = (0..runs.methods.len())
        .map(|m| (0..n_seq).all(|s| runs.cells.get(&(m, s)).is_some_and(|c| c.missing == 0 && !c.values.is_empty())))
        .collect();
    let all = vec![true; runs.methods.len()];
    let column_ranks: Vec<Vec<usize>> = (0..n_seq)
        .map(|s| ranks(&means.iter().map(|row| row[s]).collect::<Vec<_>>(), metric.higher_is_better(), &all))
        .collect();
    let averages: Vec<Option<f64>> = means
        .iter()
        .map(|row| {
            let have: Vec<f64> = row.iter().flatten().copied().collect();
            (!have.is_empty()).then(|| mean(&have))
        })
        .collect();
    let overall = ranks(&averages, metric.higher_is_better(), &complete);
    let mut rows: Vec<Row> = (0..runs.methods.len())
        .map(|m| Row {
            method: runs.methods[m].clone(),
            entries: (0..n_seq)
                .map(|s| {
                    let mean = means[m][s]?;
                    let cell = runs.cells.get(&(m, s))?;
                    let std = crate::runs::OverRuns::of(&cell.values).map_or(0.0, |o| o.std);
                    let (n, all) = (cell.values.len(), cell.values.len() + cell.missing);
                    Some(Entry { mean, rank: column_ranks[s][m], std, n, runs: all })
                })
                .collect(),
            average: averages[m],
            complete: complete[m],
            rank: overall[m],
        })
        .collect();
    // Unranked rows (no value at all) last; the sort is stable, so ties keep the files' order.
    rows.sort_by_key(|r| if r.rank == 0 { usize::MAX } else { r.rank });
    rows
}

/// How a leaderboard is built and rendered.
#[derive(Debug, Clone, Copy)]
pub struct TableOptions {
    /// The metric in the cells.
    pub metric: TableMetric,
    /// Output format.
    pub format: TableFormat,
    /// Decimals in Markdown and LaTeX (CSV keeps full precision).
    pub digits: usize,
    /// Show `± std (n=N)` in each entry (CSV: `_std` and `_n` columns).
    pub spread: bool,
    /// Combine runs evaluated with different metric options (with a warning) instead of refusing.
    pub mixed_options: bool,
}

/// Builds the leaderboard over the reports in `paths`. Runs evaluated with different metric
/// options ([`TableMetric::options`]) in one table are refused unless `mixed_options`.
/// Warnings (runs given twice, options combined anyway) are pushed to `warnings`.
pub fn table(paths: &[&Path], opts: TableOptions, warnings: &mut Vec<String>) -> anyhow::Result<String> {
    let TableOptions { metric, format, digits, spread, mixed_options } = opts;
    let runs = collect(paths, metric, warnings)?;
    check_options(&runs, mixed_options, warnings)?;
    let rows = rows(&runs, metric);
    let runs_per_entry: Vec<usize> = {
        let mut v: Vec<usize> = runs.cells.values().map(|c| c.values.len() + c.missing).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    Ok(match format {
        TableFormat::Md => markdown(&runs.sequences, &rows, metric, digits, &runs_per_entry, spread),
        TableFormat::Csv => csv(&runs.sequences, &rows, spread),
        TableFormat::Latex => latex(&runs.sequences, &rows, metric, digits, spread),
    })
}

/// `digits` decimals, in exponent notation from 10⁶ on (a fixed-point 1e300 has 300 digits).
fn number(v: f64, digits: usize) -> String {
    if v.abs() >= 1e6 { format!("{v:.digits$e}") } else { format!("{v:.digits$}") }
}

/// A rank, or `none` for an unranked row.
fn rank_text(rank: usize, none: &str) -> String {
    if rank == 0 { none.into() } else { rank.to_string() }
}

/// `n=10`, or `n=9 of 10` when a run of the cell lacks the metric.
fn count_text(e: &Entry) -> String {
    if e.n == e.runs { format!("n={}", e.n) } else { format!("n={} of {}", e.n, e.runs) }
}

/// An entry's value as Markdown and LaTeX show it: the mean, with `spread` followed by `pm`, the
/// std and [`count_text`].
fn entry_text(e: &Entry, digits: usize, spread: bool, pm: &str) -> String {
    let mean = number(e.mean, digits);
    if spread { format!("{mean} {pm} {} ({})", number(e.std, digits), count_text(e)) } else { mean }
}

/// A row's average (with the incomplete mark `star`), or `none` when it has none.
fn average_text(r: &Row, digits: usize, star: &str, none: &str) -> String {
    r.average.map_or_else(|| none.to_string(), |a| format!("{}{star}", number(a, digits)))
}

fn markdown(
    sequences: &[String],
    rows: &[Row],
    metric: TableMetric,
    digits: usize,
    per_entry: &[usize],
    spread: bool,
) -> String {
    let esc = |s: &str| s.replace('\\', "\\\\").replace('|', "\\|").replace(['\r', '\n'], " ");
    let mut o = String::new();
    let _ = write!(o, "| Rank | Method |");
    for s in sequences {
        let _ = write!(o, " {} |", esc(s));
    }
    let _ = writeln!(o, " Average |");
    let _ = writeln!(o, "| ---: | :--- |{} ---: |", " ---: |".repeat(sequences.len()));
    for r in rows {
        let star = if r.complete { "" } else { "*" };
        let _ = write!(o, "| {} | {}{star} |", rank_text(r.rank, "-"), esc(&r.method));
        for e in &r.entries {
            let cell = e
                .as_ref()
                .map_or_else(|| "-".into(), |e| format!("{} ({})", entry_text(e, digits, spread, "±"), e.rank));
            let _ = write!(o, " {cell} |");
        }
        let _ = writeln!(o, " {} |", average_text(r, digits, star, "-"));
    }
    let runs = per_entry.iter().map(usize::to_string).collect::<Vec<_>>().join(" or ");
    if spread {
        let _ = writeln!(
            o,
            "\n{}. Each entry is the mean ± population standard deviation over its n runs ({runs} per entry), then its rank in the column; `*` marks an incomplete submission.",
            metric.title()
        );
    } else {
        let _ = writeln!(
            o,
            "\n{}. Each entry is the mean over its runs ({runs} per entry), (n) its rank in the column; `*` marks an incomplete submission.",
            metric.title()
        );
    }
    o
}

fn csv(sequences: &[String], rows: &[Row], spread: bool) -> String {
    let field = |s: &str| {
        if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
    };
    let mut o = String::from("rank,method,complete");
    for s in sequences {
        let _ = write!(o, ",{},{}", field(s), field(&format!("{s}_rank")));
        if spread {
            let _ = write!(o, ",{},{}", field(&format!("{s}_std")), field(&format!("{s}_n")));
        }
    }
    o.push_str(",average\r\n");
    for r in rows {
        let _ = write!(o, "{},{},{}", rank_text(r.rank, ""), field(&r.method), r.complete);
        for e in &r.entries {
            match e {
                Some(e) => {
                    let _ = write!(o, ",{},{}", e.mean, e.rank);
                    if spread {
                        let _ = write!(o, ",{},{}", e.std, e.n);
                    }
                }
                None => o.push_str(if spread { ",,,," } else { ",," }),
            }
        }
        let _ = write!(o, ",{}\r\n", r.average.map_or_else(String::new, |a| a.to_string()));
    }
    o
}

fn latex_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' => o.push_str("\\textbackslash{}"),
            '~' => o.push_str("\\textasciitilde{}"),
            '^' => o.push_str("\\textasciicircum{}"),
            '\r' | '\n' => o.push(' '),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                o.push('\\');
                o.push(c);
            }
            c => o.push(c),
        }
    }
    o
}

fn latex(sequences: &[String], rows: &[Row], metric: TableMetric, digits: usize, spread: bool) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "% posegauge table: {}", metric.title());
    if spread {
        let _ = writeln!(o, "% entry: mean $\\pm$ population std over n runs");
    }
    let _ = writeln!(o, "% superscript: rank in the column; $^*$: incomplete submission");
    let _ = writeln!(o, "\\begin{{tabular}}{{rl{}r}}", "r".repeat(sequences.len()));
    let _ = writeln!(o, "\\toprule");
    let _ = write!(o, "Rank & Method");
    for s in sequences {
        let _ = write!(o, " & {}", latex_escape(s));
    }
    let _ = writeln!(o, " & Average \\\\");
    let _ = writeln!(o, "\\midrule");
    for r in rows {
        let star = if r.complete { "" } else { "$^*$" };
        let _ = write!(o, "{} & {}{star}", rank_text(r.rank, "--"), latex_escape(&r.method));
        for e in &r.entries {
            let cell = e.as_ref().map_or_else(
                || "--".into(),
                |e| format!("{}\\textsuperscript{{{}}}", entry_text(e, digits, spread, "$\\pm$"), e.rank),
            );
            let _ = write!(o, " & {cell}");
        }
        let _ = writeln!(o, " & {} \\\\", average_text(r, digits, star, "--"));
    }
    let _ = writeln!(o, "\\bottomrule");
    let _ = writeln!(o, "\\end{{tabular}}");
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_are_competition_ranks_with_incomplete_rows_after_complete_ones() {
        let v = [Some(0.3), Some(0.1), None, Some(0.1), Some(0.05)];
        assert_eq!(ranks(&v, false, &[true; 5]), [4, 2, 0, 2, 1]);
        assert_eq!(ranks(&v, true, &[true; 5]), [1, 2, 0, 2, 4]);
        // The best value, incomplete, ranks after every complete row.
        assert_eq!(ranks(&v, false, &[true, true, true, true, false]), [3, 1, 0, 1, 4]);
    }

    #[test]
    fn latex_specials_are_escaped() {
        assert_eq!(
            latex_escape("a_b&c%d$e#f{g}h~i^j\\k"),
            "a\\_b\\&c\\%d\\$e\\#f\\{g\\}h\\textasciitilde{}i\\textasciicircum{}j\\textbackslash{}k"
        );
    }
}
