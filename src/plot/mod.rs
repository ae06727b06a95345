//! Figures of `posegauge plot` (and `listen --plot`, `eval --plot`): PNG and SVG in pure Rust.
//!
//! plotters draws them with its bitmap and SVG backends; text goes through `ab_glyph` with Noto
//! Sans embedded in the binary (crate `ttf-noto-sans`), so no system font is ever looked up and
//! a bare robot or CI machine draws the same figures as a desktop.
//!
//! * [`run_figures`]: per run `<label>_trajectory_top`, `<label>_trajectory_side` (only for runs
//!   with a vertical extent, see [`trajectory::needs_side_view`]), `<label>_ape`, `<label>_rpe`,
//!   `<label>_velocity_error`, `<label>_motion` (these two need stamps); for all runs together
//!   `robustness` (of the runs with stamps) and, with two runs or more, `motion_band`.
//! * [`latency_figures`]: `latency`, every `.hgrm` percentile distribution in one figure.
//! * [`curve_figures`]: `robustness` from saved JSON reports.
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

/// Per-run figures (for each run) and the combined ones: the robustness curves of all runs
/// (`robustness`) and, with several runs, the motion mean ± std band (`motion_band`). Returns the
/// files written, in `formats` order per figure.
pub fn run_figures(dir: &Path, runs: &[RunData<'_>], formats: &[ImageFormat]) -> anyhow::Result<Vec<PathBuf>> {
    anyhow::ensure!(!runs.is_empty(), "no run to plot");
    for run in runs {
        plottable(run).map_err(input_error)?;
    }
    let mut out = Vec::new();
    let stems = file_stems(runs.iter().map(|r| r.label));
    for (run, stem) in runs.iter().zip(&stems) {
        for (suffix, view) in trajectory::views(run) {
            out.extend(write_figure(dir, &format!("{stem}_{suffix}"), &view, formats)?);
        }
        for (suffix, fig) in timeseries::run_figures(run) {
            out.extend(write_figure(dir, &format!("{stem}_{suffix}"), &fig, formats)?);
        }
    }
    let curves: Vec<curves::CurveRun> =
        runs.iter().filter_map(|r| curves::CurveRun::of_report(r.label, r.report)).collect();
    if !curves.is_empty() {
        out.extend(write_figure(dir, "robustness", &curves::RobustnessFigure { runs: curves }, formats)?);
    }
    if runs.len() >= 2 {
        if let Some(fig) = timeseries::motion_band(runs) {
            out.extend(write_figure(dir, "motion_band", &fig, formats)?);
        }
    }
    Ok(out)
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

/// The HdrHistogram percentile plot of `.hgrm` files (as `posegauge listen/publish --hgrm DIR`
/// writes them): every series in one figure, `latency`, against a log `1/(1−p)` axis labelled
/// 50 %, 90 %, 99 %, 99.9 %, …, latency in µs. A file that cannot be read or parsed is an error
/// naming it.
pub fn latency_figures(dir: &Path, hgrm_files: &[PathBuf], formats: &[ImageFormat]) -> anyhow::Result<Vec<PathBuf>> {
    let fig = latency::LatencyFigure::read(hgrm_files).map_err(input_error)?;
    write_figure(dir, "latency", &fig, formats)
}

/// The robustness curves of saved JSON reports (`robustness.curve`: `tau`, `x`, `f_p`, `f_r`;
/// with `r_p`, `r_r` and `kappa`): one curve per report with its label, `robustness`. A report
/// without a robustness curve is an error naming its label.
pub fn curve_figures(
    dir: &Path,
    reports: &[(String, serde_json::Value)],
    formats: &[ImageFormat],
) -> anyhow::Result<Vec<PathBuf>> {
    anyhow::ensure!(!reports.is_empty(), "no report to plot");
    let runs = reports
        .iter()
        .map(|(label, v)| curves::CurveRun::of_json(label, v))
        .collect::<anyhow::Result<Vec<_>>>()
        .map_err(input_error)?;
    write_figure(dir, "robustness", &curves::RobustnessFigure { runs }, formats)
}

/// The input of a figure is unusable (an unreadable or malformed `.hgrm` file, a report without
/// a robustness curve): the message names the file or label. `posegauge plot` exits 2 on it.
#[derive(Debug)]
pub struct PlotInputError(pub String);

impl std::fmt::Display for PlotInputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PlotInputError {}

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
fn write_figure(dir: &Path, stem: &str, fig: &impl Figure, formats: &[ImageFormat]) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating the plot folder {}", dir.display()))?;
    write_paths(&dir.join(stem), fig, formats)
}

fn write_paths(path_stem: &Path, fig: &impl Figure, formats: &[ImageFormat]) -> anyhow::Result<Vec<PathBuf>> {
    style::register_fonts();
    let mut written = Vec::new();
    for &format in formats {
        // Appended, not `with_extension`: a label may hold a `.` (`run.v1`).
        let mut name = path_stem.as_os_str().to_owned();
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
        let mut stem: String = label
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') { c } else { '_' })
            .collect();
        let stem_trimmed = stem.trim_matches('.').to_string();
        stem = if stem_trimmed.is_empty() { "run".to_string() } else { stem_trimmed };
        let base = stem.clone();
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
}
