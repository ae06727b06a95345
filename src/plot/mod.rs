//! Figures of `posegauge plot` (and `listen --plot`, `eval --plot`): PNG and SVG in pure Rust.
//!
//! plotters draws them with its bitmap and SVG backends; text goes through `ab_glyph` with Noto
//! Sans embedded in the binary (crate `ttf-noto-sans`), so no system font is ever looked up and
//! a bare robot or CI machine draws the same figures as a desktop.
//!
//! * [`run_figures`]: per run `RUN_trajectory_top`, `RUN_trajectory_side` (only for runs
//!   with a vertical extent, see [`trajectory::needs_side_view`]), `RUN_ape`, `RUN_rpe`,
//!   `RUN_velocity_error`, `RUN_motion` (these two need stamps); for all runs of a sequence
//!   together `SEQ_robustness` (of the runs with stamps) and, with two runs or more,
//!   `SEQ_motion_band` and `SEQ_overlay_top` (every aligned estimate over the reference).
//! * [`latency_figures`]: `latency` (the latency series of the `.hgrm` files) and
//!   `inter_arrival` (the `inter_arrival*` series: periods between samples, not latencies).
//! * [`curve_figures`]: `SEQ_robustness` from reports (saved ones read by
//!   [`reports_of_document`]: `posegauge.report/1` or every run of a `posegauge.runs/1`
//!   document), one figure per sequence.
//!
//! File names ([`run_stem`], [`group_stem`]): RUN is `METHOD_LABEL_SEQUENCE` with a part left out
//! when another one already holds it (`fr2_desk_ORB_evo`: the method is the label), SEQ is
//! `METHOD_SEQUENCE` when every run of the figure has one method, else `SEQUENCE`; both made
//! file-safe (ASCII letters, digits, `.`, `-`, `_`) and distinct (`_2`, `_3`, …).
//! `PlotOptions::scale` (`--plot-scale`) scales fonts, line widths and the space around text;
//! fonts also grow with the figure's width.
//!
//! Long series are decimated before drawing (at most [`MAX_POINTS`] points per polyline, keeping
//! each bucket's extremes, [`decimate`]), so a 20 000-pose ground truth draws as fast as a short one.

mod curves;
mod decimate;
mod latency;
mod style;
mod timeseries;
mod trajectory;

use anyhow::Context as _;
use plotters::coord::Shift;
use plotters::prelude::*;
use posegauge_evaluator::report::Report;
use posegauge_evaluator::series::PlotSeries;
use std::path::{Path, PathBuf};

/// Largest number of points drawn per polyline (after [`decimate::decimate`]).
pub const MAX_POINTS: usize = 4000;

/// Largest magnitude a figure draws (metres, seconds, m/s, µs, …): beyond it the axis arithmetic
/// (ranges, padding, equal aspect) could overflow to infinity, on which plotters never returns.
const LARGEST_PLOTTED: f64 = 1e100;

/// An image file format (`--plot-format png|svg|both`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImageFormat {
    /// Portable Network Graphics (bitmap).
    Png,
    /// Scalable Vector Graphics.
    Svg,
}

impl ImageFormat {
    /// File extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Svg => "svg",
        }
    }
}

/// How figures are written: image formats and the scale of fonts and lines (`--plot-scale`).
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// Every figure is written once per format.
    pub formats: Vec<ImageFormat>,
    /// Fonts, line widths and the space around text (1: the default; 2: twice as large).
    pub scale: f64,
}

/// One evaluated run: its label (file names and legends), report and per-sample series.
#[derive(Debug, Clone, Copy)]
pub struct RunData<'a> {
    /// Label of the run (the estimate file's stem); sanitized for file names.
    pub label: &'a str,
    /// The run's report.
    pub report: &'a Report,
    /// The run's series, from `posegauge_evaluator::eval::evaluate_with_series`.
    pub series: &'a PlotSeries,
}

/// Per-run figures (for each run) and the combined ones of each sequence: the robustness
/// curves of its runs (`SEQ_robustness`) and, with several runs, the motion mean ± std band
/// (`SEQ_motion_band`) and the overlay of every aligned estimate on the reference
/// (`SEQ_overlay_top`). Returns the files written, in `formats` order per figure.
pub fn run_figures(dir: &Path, runs: &[RunData<'_>], opts: &PlotOptions) -> anyhow::Result<Vec<PathBuf>> {
    anyhow::ensure!(!runs.is_empty(), "no run to plot");
    for run in runs {
        plottable(run).map_err(input_error)?;
    }
    let mut out = Vec::new();
    let names: Vec<String> =
        runs.iter().map(|r| run_stem(r.label, &r.report.run.method, &r.report.run.sequence)).collect();
    let stems = file_stems(names.iter().map(String::as_str));
    for (run, stem) in runs.iter().zip(&stems) {
        for (suffix, view) in trajectory::views(run) {
            out.extend(write_figure(dir, &format!("{stem}_{suffix}"), &view, opts)?);
        }
        for (suffix, fig) in timeseries::run_figures(run) {
            out.extend(write_figure(dir, &format!("{stem}_{suffix}"), &fig, opts)?);
        }
    }
    let groups = by_sequence(runs.iter().map(|r| (r.report.run.method.as_str(), r.report.run.sequence.as_str())));
    let group_stems = file_stems(groups.iter().map(|g| g.0.as_str()));
    for ((_, members), stem) in groups.iter().zip(&group_stems) {
        let group: Vec<RunData<'_>> = members.iter().map(|&k| runs[k]).collect();
        let curves: Vec<curves::CurveRun> =
            group.iter().filter_map(|r| curves::CurveRun::of_report(r.label, r.report)).collect();
        if !curves.is_empty() {
            let fig = curves::RobustnessFigure { runs: curves, kind: curves::CurveKind::Robustness };
            out.extend(write_figure(dir, &format!("{stem}_robustness"), &fig, opts)?);
        }
        let subt: Vec<curves::CurveRun> =
            group.iter().filter_map(|r| curves::CurveRun::of_subt(r.label, r.report)).collect();
        if !subt.is_empty() {
            let fig = curves::RobustnessFigure { runs: subt, kind: curves::CurveKind::SubtScorer };
            out.extend(write_figure(dir, &format!("{stem}_subt_scorer"), &fig, opts)?);
        }
        if group.len() >= 2 {
            if let Some(fig) = timeseries::motion_band(&group) {
                out.extend(write_figure(dir, &format!("{stem}_motion_band"), &fig, opts)?);
            }
            let fig = trajectory::OverlayView::new(&group);
            out.extend(write_figure(dir, &format!("{stem}_overlay_top"), &fig, opts)?);
        }
    }
    Ok(out)
}

/// The file-name stem of one run's figures: `METHOD_LABEL_SEQUENCE`, leaving out the method
/// when the label holds it (a file's stem is its default method) and the sequence when the label
/// or method holds it or it is empty. Not yet file-safe ([`file_stems`] makes it so).
pub fn run_stem(label: &str, method: &str, sequence: &str) -> String {
    let mut parts: Vec<&str> = Vec::new();
    if !method.is_empty() && !label.contains(method) {
        parts.push(method);
    }
    parts.push(label);
    if !sequence.is_empty() && !label.contains(sequence) && !method.contains(sequence) {
        parts.push(sequence);
    }
    parts.join("_")
}

/// The file-name stem of a figure of several runs of one sequence: `METHOD_SEQUENCE` when they
/// share one method (that is not the sequence itself, as live runs named after their topic),
/// else `SEQUENCE`; `runs` when the sequence has no name.
pub fn group_stem<'a>(methods: impl IntoIterator<Item = &'a str>, sequence: &str) -> String {
    let methods: Vec<&str> = methods.into_iter().collect();
    let common = methods.first().filter(|m| !m.is_empty() && methods.iter().all(|n| n == *m));
    let sequence = if sequence.is_empty() { "runs" } else { sequence };
    match common {
        Some(m) if *m != sequence => format!("{m}_{sequence}"),
        _ => sequence.to_string(),
    }
}

/// Runs grouped by sequence, in order of first appearance: the group's stem ([`group_stem`])
/// and the indices of its runs.
fn by_sequence<'a>(runs: impl Iterator<Item = (&'a str, &'a str)>) -> Vec<(String, Vec<usize>)> {
    let mut groups: Vec<(&str, Vec<&str>, Vec<usize>)> = Vec::new();
    for (k, (method, sequence)) in runs.enumerate() {
        match groups.iter_mut().find(|g| g.0 == sequence) {
            Some(g) => {
                g.1.push(method);
                g.2.push(k);
            }
            None => groups.push((sequence, vec![method], vec![k])),
        }
    }
    groups.into_iter().map(|(sequence, methods, members)| (group_stem(methods, sequence), members)).collect()
}

/// The smallest and largest finite value, `None` without any.
fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// Every value of a run's figures is at most [`LARGEST_PLOTTED`] in magnitude.
fn plottable(run: &RunData<'_>) -> anyhow::Result<()> {
    let s = run.series;
    let positions = s.reference.iter().map(|p| &p.position_m).chain(s.ape.iter().map(|a| &a.position_m));
    let values = positions
        .flat_map(|p| p.iter().copied())
        .chain(s.ape.iter().flat_map(|a| [a.translation_m, a.rotation_deg]))
        .chain(s.rpe.iter().flat_map(|r| [r.translation_m, r.rotation_deg]))
        .chain(s.velocity_error.iter().flat_map(|v| [v.linear_m_per_s, v.angular_rad_per_s]))
        .chain(
            s.motion_reference
                .iter()
                .chain(&s.motion_estimate)
                .flat_map(|m| [m.speed_m_per_s, m.angular_rate_deg_per_s, m.acceleration_m_per_s2]),
        );
    match values.map(f64::abs).find(|v| *v > LARGEST_PLOTTED) {
        Some(v) => anyhow::bail!("{}: a value of {v:e} is too large to plot (at most {LARGEST_PLOTTED:e})", run.label),
        None => Ok(()),
    }
}

/// The HdrHistogram percentile plots of `.hgrm` files (as `posegauge listen/publish --hgrm DIR`
/// writes them) against a log `1/(1−p)` axis labelled 50 %, 90 %, 99 %, 99.9 %, …: the latency
/// series (`transport`, `compute`, `end_to_end`, `estimator`, …) in `latency`, latency in µs,
/// and the `inter_arrival*` series in `inter_arrival`, the period between samples in µs (a
/// figure without a series with samples is left out). A file that cannot be read or parsed is
/// an error naming it.
pub fn latency_figures(dir: &Path, hgrm_files: &[PathBuf], opts: &PlotOptions) -> anyhow::Result<Vec<PathBuf>> {
    let figs = latency::LatencyFigure::read(hgrm_files).map_err(input_error)?;
    let mut out = Vec::new();
    for (stem, fig) in figs {
        out.extend(write_figure(dir, stem, &fig, opts)?);
    }
    Ok(out)
}

/// The robustness curves of reports (`robustness.curve`: `tau`, `x`, `f_p`, `f_r`; with `r_p`,
/// `r_r` and `kappa`): one curve per report with its label, one figure per `run.sequence`,
/// `SEQ_robustness` ([`group_stem`]). A report without a usable robustness curve is an error
/// naming its label.
pub fn curve_figures(dir: &Path, reports: &[(String, Report)], opts: &PlotOptions) -> anyhow::Result<Vec<PathBuf>> {
    anyhow::ensure!(!reports.is_empty(), "no report to plot");
    let runs = reports
        .iter()
        .map(|(label, r)| curves::CurveRun::of_saved(label, r))
        .collect::<anyhow::Result<Vec<_>>>()
        .map_err(input_error)?;
    let groups = by_sequence(reports.iter().map(|(_, r)| (r.run.method.as_str(), r.run.sequence.as_str())));
    let stems = file_stems(groups.iter().map(|g| g.0.as_str()).collect::<Vec<_>>());
    let mut runs: Vec<Option<curves::CurveRun>> = runs.into_iter().map(Some).collect();
    let mut out = Vec::new();
    for ((_, members), stem) in groups.iter().zip(&stems) {
        let group: Vec<curves::CurveRun> = members.iter().filter_map(|&k| runs[k].take()).collect();
        let fig = curves::RobustnessFigure { runs: group, kind: curves::CurveKind::Robustness };
        out.extend(write_figure(dir, &format!("{stem}_robustness"), &fig, opts)?);
        let subt: Vec<curves::CurveRun> =
            members.iter().filter_map(|&k| curves::CurveRun::of_subt(&reports[k].0, &reports[k].1)).collect();
        if !subt.is_empty() {
            let fig = curves::RobustnessFigure { runs: subt, kind: curves::CurveKind::SubtScorer };
            out.extend(write_figure(dir, &format!("{stem}_subt_scorer"), &fig, opts)?);
        }
    }
    Ok(out)
}

/// The reports of a saved JSON document: the runs of a `posegauge.runs/1` document (`eval --est
/// FOLDER --json`), each labelled `METHOD/SEQUENCE` (then by its estimate's file stem, then `#k`,
/// where labels repeat), or the one report of any other, labelled `label`; an error naming
/// `label` when it is not a report.
pub fn reports_of_document(label: &str, doc: serde_json::Value) -> anyhow::Result<Vec<(String, Report)>> {
    use serde::Deserialize as _;
    let is_runs = doc.get("schema").and_then(serde_json::Value::as_str) == Some(crate::runs::RUNS_SCHEMA);
    match crate::runs::SavedRuns::deserialize(&doc) {
        Ok(saved) if is_runs => Ok(run_labels(&saved.runs).into_iter().zip(saved.runs).collect()),
        _ => Report::deserialize(&doc).map(|r| vec![(label.to_string(), r)]).map_err(|e| {
            input_error(anyhow::anyhow!("{label}: not a {} report: {e}", posegauge_evaluator::report::SCHEMA))
        }),
    }
}

/// Labels of the runs of one document: `METHOD/SEQUENCE`, then `: STEM` of the estimate, then
/// ` #k` where they still repeat.
pub fn run_labels(runs: &[Report]) -> Vec<String> {
    let base: Vec<String> = runs.iter().map(|r| format!("{}/{}", r.run.method, r.run.sequence)).collect();
    let repeats = |labels: &[String], k: usize| labels.iter().filter(|l| **l == labels[k]).count() > 1;
    let with_stem: Vec<String> = (0..runs.len())
        .map(|k| {
            let estimate = runs[k].run.estimate.as_deref().unwrap_or("");
            let stem = Path::new(estimate).file_stem().map(|s| s.to_string_lossy().into_owned());
            match stem {
                Some(stem) if repeats(&base, k) && !stem.is_empty() => format!("{}: {stem}", base[k]),
                _ => base[k].clone(),
            }
        })
        .collect();
    (0..runs.len())
        .map(|k| if repeats(&with_stem, k) { format!("{} #{k}", with_stem[k]) } else { with_stem[k].clone() })
        .collect()
}

/// The input of a figure is unusable (an unreadable or malformed `.hgrm` file, a report without
/// a robustness curve): the message names the file or label. `posegauge plot` exits 2 on it.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PlotInputError(pub String);

/// Wraps an input error so that callers can tell it from a failure to write ([`PlotInputError`]).
fn input_error(e: anyhow::Error) -> anyhow::Error {
    anyhow::Error::new(PlotInputError(format!("{e:#}")))
}

/// A figure that any plotters backend can draw.
pub(crate) trait Figure {
    /// Canvas size in pixels (SVG user units).
    fn size(&self) -> (u32, u32);
    /// Draws the whole figure on `root` (already filled white); `vector` for an SVG backend.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> DrawResult<DB>;
}

/// What drawing on a backend returns.
pub(crate) type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Writes `fig` as `DIR/<stem>.<ext>` in every format.
fn write_figure(dir: &Path, stem: &str, fig: &impl Figure, opts: &PlotOptions) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating the plot folder {}", dir.display()))?;
    // Fonts and lines grow with the figure's width (its width never depends on the scale).
    let (width, _) = style::with_scale(opts.scale, || fig.size());
    let k = opts.scale * width as f64 / style::BASE_WIDTH;
    style::with_scale(k, || {
        style::register_fonts();
        let mut written = Vec::new();
        for &format in &opts.formats {
            // Appended, not `with_extension`: a label may hold a `.` (`run.v1`).
            let mut name = dir.join(stem).into_os_string();
            name.push(".");
            name.push(format.extension());
            let path = PathBuf::from(name);
            let size = fig.size();
            let drawn = match format {
                ImageFormat::Png => draw_on(BitMapBackend::new(&path, size).into_drawing_area(), fig, false),
                ImageFormat::Svg => draw_on(SVGBackend::new(&path, size).into_drawing_area(), fig, true),
            };
            drawn.with_context(|| format!("drawing {}", path.display()))?;
            if !written.contains(&path) {
                written.push(path);
            }
        }
        Ok(written)
    })
}

fn draw_on<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &impl Figure, vector: bool) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{e}");
    root.fill(&WHITE).map_err(err)?;
    fig.draw(&root, vector).map_err(err)?;
    root.present().map_err(err)
}

/// A file-safe stem for each label: ASCII letters, digits, `.`, `-` and `_` kept, anything else
/// `_`; an empty label is `run`; a stem already taken gets `_2`, `_3`, ….
pub(crate) fn file_stems<'a>(labels: impl IntoIterator<Item = &'a str>) -> Vec<String> {
    let mut stems: Vec<String> = Vec::new();
    for label in labels {
        let safe: String = label
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') { c } else { '_' })
            .collect();
        let base = match safe.trim_matches('.') {
            "" => "run".to_string(),
            trimmed => trimmed.to_string(),
        };
        let mut stem = base.clone();
        let mut k = 2;
        while stems.contains(&stem) {
            stem = format!("{base}_{k}");
            k += 1;
        }
        stems.push(stem);
    }
    stems
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_become_distinct_file_safe_stems() {
        let stems = file_stems(["a b/c", "a b/c", "", "..", "run", "ok-1.2_x"]);
        assert_eq!(stems, ["a_b_c", "a_b_c_2", "run", "run_2", "run_3", "ok-1.2_x"]);
    }

    #[test]
    fn run_and_sequence_are_in_every_stem_once() {
        assert_eq!(run_stem("fr2_desk_ORB", "fr2_desk_ORB", "evo"), "fr2_desk_ORB_evo");
        assert_eq!(run_stem("estimate0", "vislam_rp", "MH_04"), "vislam_rp_estimate0_MH_04");
        assert_eq!(run_stem("MH_04/estimate0", "vislam_rp", "MH_04"), "vislam_rp_MH_04/estimate0");
        assert_eq!(run_stem("topic", "topic", "topic"), "topic");
        assert_eq!(group_stem(["a", "b"], "MH_04"), "MH_04");
        assert_eq!(group_stem(["rp", "rp"], "MH_04"), "rp_MH_04");
        assert_eq!(group_stem(["t"], "t"), "t");
        assert_eq!(group_stem(["x"], ""), "x_runs");
    }
}
