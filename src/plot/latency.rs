//! HdrHistogram percentile plots of `.hgrm` files: value (µs, log scale) against `1/(1−p)` on a
//! log axis labelled with the percentile itself (50 %, 90 %, 99 %, 99.9 %, …), as HdrHistogram's
//! own plotter draws them. Latencies (`transport`, `compute`, `end_to_end`, `estimator`) and
//! inter-arrival periods (`inter_arrival*`: the time between two samples, not a delay) are two
//! different quantities: each gets its own figure and axis, `latency` and `inter_arrival`.
//!
//! The files are the percentile distributions `posegauge listen/publish --hgrm DIR` write
//! (`shared::timing::write_percentile_distribution`): `#` comment lines, a header line, then
//! `Value Percentile TotalCount 1/(1-Percentile)` rows with values in microseconds.

use super::style;
use super::{DrawResult, Figure};
use anyhow::Context as _;
use plotters::coord::Shift;
use plotters::coord::combinators::BindKeyPoints as _;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One `.hgrm` file.
struct Distribution {
    name: String,
    /// `(1/(1−p), value µs)` for every row with `p < 1`.
    points: Vec<(f64, f64)>,
    count: u64,
    max_us: f64,
    median_us: Option<f64>,
}

/// Reads one percentile distribution; errors name the file (and the line).
fn read_hgrm(path: &Path) -> anyhow::Result<Distribution> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading the hgrm file {}", path.display()))?;
    let mut points = Vec::new();
    let (mut count, mut max_us, mut median_us) = (0u64, 0f64, None);
    let mut header = false;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.first() == Some(&"Value") {
            header = true;
            continue;
        }
        let bad = || format!("{}:{}: expected `Value Percentile TotalCount [1/(1-Percentile)]`", path.display(), n + 1);
        anyhow::ensure!(header && (3..=4).contains(&fields.len()), bad());
        let value: f64 =
            fields[0].parse().ok().filter(|v: &f64| (0.0..=super::LARGEST_PLOTTED).contains(v)).with_context(bad)?;
        let p: f64 = fields[1].parse().ok().filter(|p| (0.0..=1.0).contains(p)).with_context(bad)?;
        count = fields[2].parse().with_context(bad)?;
        max_us = max_us.max(value);
        if median_us.is_none() && p >= 0.5 {
            median_us = Some(value);
        }
        if p < 1.0 {
            points.push((1.0 / (1.0 - p), value));
        }
    }
    anyhow::ensure!(
        header,
        "{}: not an HdrHistogram percentile distribution (no `Value Percentile …` header)",
        path.display()
    );
    let name = path.file_stem().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned());
    Ok(Distribution { name, points, count, max_us, median_us })
}

/// The series of one percentile figure: latencies or inter-arrival periods.
pub(crate) struct LatencyFigure {
    title: &'static str,
    y_desc: &'static str,
    series: Vec<Distribution>,
}

impl LatencyFigure {
    /// Reads every file; at least one must hold samples. Returns `latency` (the latency series)
    /// and `inter_arrival` (the `inter_arrival*` series), each only when one of its series has
    /// samples.
    pub(crate) fn read(files: &[PathBuf]) -> anyhow::Result<Vec<(&'static str, Self)>> {
        anyhow::ensure!(!files.is_empty(), "no .hgrm file to plot");
        let series = files.iter().map(|f| read_hgrm(f)).collect::<anyhow::Result<Vec<_>>>()?;
        anyhow::ensure!(
            series.iter().any(|s| !s.points.is_empty()),
            "no latency sample in {}",
            files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
        );
        let (periods, latencies): (Vec<Distribution>, Vec<Distribution>) =
            series.into_iter().partition(|s| s.name.starts_with("inter_arrival"));
        let figures = [
            ("latency", "Latency percentiles (HdrHistogram)", "latency (µs)", latencies),
            (
                "inter_arrival",
                "Inter-arrival periods between samples, percentiles (HdrHistogram)",
                "inter-arrival period (µs)",
                periods,
            ),
        ];
        Ok(figures
            .into_iter()
            .filter(|f| f.3.iter().any(|s| !s.points.is_empty()))
            .map(|(stem, title, y_desc, series)| (stem, Self { title, y_desc, series }))
            .collect())
    }
}

/// `1/(1−p)` as the percentile it stands for: 2 → `50%`, 1000 → `99.9%`.
fn percentile_label(inv: f64) -> String {
    let percent = 100.0 * (1.0 - 1.0 / inv);
    let decimals = (inv.log10().round() as i32 - 2).clamp(0, 9) as usize;
    format!("{percent:.decimals$}%")
}

/// A latency tick: no more decimals than it needs.
fn latency_label(us: f64) -> String {
    if us >= 1.0 { format!("{us:.0}") } else { style::tick(us, us * 10.0) }
}

const LEGEND_WIDTH: u32 = 430;

impl Figure for LatencyFigure {
    fn size(&self) -> (u32, u32) {
        (1450, (style::px(110) + style::px(56) * self.series.len() as u32).max(760))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> DrawResult<DB> {
        let area = root.titled(self.title, style::title_font_for(self.title, root.dim_in_pixel().0))?;
        let (w, h) = area.dim_in_pixel();
        let (plot, legend) = area.split_horizontally(w - style::px(LEGEND_WIDTH).min(w / 2));
        let plot = plot.split_vertically(h.min(700)).0;
        let all = || self.series.iter().flat_map(|s| s.points.iter());
        let x_max = all().map(|p| p.0).fold(10.0, f64::max) * 1.5;
        let y_min = all().map(|p| p.1).filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min).min(1e9) / 1.5;
        let y_max = self.series.iter().map(|s| s.max_us).fold(y_min * 10.0, f64::max) * 1.5;
        // 0 %, 50 %, 90 %, 99 %, 99.9 %, … as far as the data goes.
        let mut keys = vec![1.0, 2.0];
        let mut k = 10.0;
        while k <= x_max {
            keys.push(k);
            k *= 10.0;
        }
        let mut chart = ChartBuilder::on(&plot)
            .margin(style::px(14))
            .margin_right(style::px(30))
            .x_label_area_size(style::px(64))
            .y_label_area_size(style::px(100))
            .build_cartesian_2d((1.0..x_max).log_scale().with_key_points(keys), (y_min..y_max).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("percentile (log scale of 1/(1 − p))")
            .y_desc(self.y_desc)
            .x_label_formatter(&|v| percentile_label(*v))
            .y_label_formatter(&|v| latency_label(*v))
            .label_style(style::tick_font())
            .axis_desc_style(style::label_font())
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()?;
        for (k, s) in self.series.iter().enumerate() {
            let floor = y_min;
            let points: Vec<(f64, f64)> = s.points.iter().map(|&(x, v)| (x, v.max(floor))).collect();
            if !points.is_empty() {
                style::polyline(chart.plotting_area(), &points, style::run_color(k), 3, vector)?;
            }
        }
        let about = |s: &Distribution| match s.median_us {
            Some(m) if s.count > 0 => {
                format!("n {}, p50 {} µs, max {} µs", s.count, style::sig(m), style::sig(s.max_us))
            }
            _ => "no samples".to_string(),
        };
        let series = self.series.iter().map(|s| (s.name.clone(), about(s)));
        style::side_legend(&legend, "series: samples, median, max", series)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_ticks_read_as_percentiles() {
        let labels: Vec<String> = [1.0, 2.0, 10.0, 100.0, 1000.0, 1e5].iter().map(|&v| percentile_label(v)).collect();
        assert_eq!(labels, ["0%", "50%", "90%", "99%", "99.9%", "99.999%"]);
    }
}
