//! Quantities over time, in stacked panels sharing one time axis: APE, RPE, velocity errors with
//! the estimate's dropouts, the motion profile of one run, and the motion band of several runs.

use super::decimate::{decimate, gap_limit, split_at_gaps};
use super::style::{self, LegendEntry, Mark};
use super::{DrawResult, Figure, MAX_POINTS, RunData, extent};
use plotters::coord::Shift;
use plotters::prelude::*;
use posegauge_evaluator::series::{Abscissa, MotionSample, PlotSeries};
use posegauge_evaluator::stats::ErrorStats;
use std::collections::BTreeMap;

/// A polyline series (split at gaps) with its legend.
pub(crate) struct Line {
    label: String,
    color: RGBColor,
    width: u32,
    polylines: Vec<Vec<(f64, f64)>>,
}

/// A shaded band (mean ± std) as polygons, one per stretch without a gap.
pub(crate) struct Band {
    label: String,
    color: RGBColor,
    polygons: Vec<Vec<(f64, f64)>>,
    /// Smallest and largest value of the band's edges.
    extent: (f64, f64),
}

/// Shaded time spans (dropouts, reference gaps) with their legend.
#[derive(Clone)]
pub(crate) struct Spans {
    label: String,
    color: RGBColor,
    spans: Vec<(f64, f64)>,
}

/// One panel: a quantity with its unit.
pub(crate) struct Panel {
    y_desc: String,
    lines: Vec<Line>,
    bands: Vec<Band>,
    spans: Vec<Spans>,
    /// Horizontal reference lines (RMSE): label, colour, value.
    hlines: Vec<(String, RGBColor, f64)>,
}

impl Panel {
    fn new(y_desc: &str) -> Self {
        Self { y_desc: y_desc.to_string(), lines: Vec::new(), bands: Vec::new(), spans: Vec::new(), hlines: Vec::new() }
    }

    fn is_empty(&self) -> bool {
        self.lines.iter().all(|l| l.polylines.is_empty()) && self.bands.iter().all(|b| b.polygons.is_empty())
    }

    fn x_extent(&self) -> Option<(f64, f64)> {
        let xs = self.lines.iter().flat_map(|l| l.polylines.iter().flatten().map(|p| p.0));
        let xs = xs.chain(self.bands.iter().flat_map(|b| b.polygons.iter().flatten().map(|p| p.0)));
        extent(xs)
    }

    fn y_extent(&self) -> (f64, f64) {
        let ys = self.lines.iter().flat_map(|l| l.polylines.iter().flatten().map(|p| p.1));
        let ys = ys.chain(self.hlines.iter().map(|h| h.2));
        let ys = ys.chain(self.bands.iter().flat_map(|b| [b.extent.0, b.extent.1]));
        let (lo, hi) = extent(ys).unwrap_or((0.0, 1.0));
        // Every quantity drawn here is a norm or an error, ≥ 0: start at 0 so panels compare.
        let lo = lo.min(0.0);
        let hi = if hi > lo { hi + 0.05 * (hi - lo) } else { lo + 1.0 };
        (lo, hi)
    }

    fn legend(&self) -> Vec<LegendEntry> {
        let mut e = Vec::new();
        for b in &self.bands {
            e.push(LegendEntry { label: b.label.clone(), color: b.color, mark: Mark::Box });
        }
        for l in &self.lines {
            e.push(LegendEntry { label: l.label.clone(), color: l.color, mark: Mark::Line });
        }
        for h in &self.hlines {
            e.push(LegendEntry { label: h.0.clone(), color: h.1, mark: Mark::Line });
        }
        for s in &self.spans {
            e.push(LegendEntry { label: s.label.clone(), color: s.color, mark: Mark::Box });
        }
        e
    }
}

/// Stacked panels over one time axis.
pub(crate) struct PanelFigure {
    title: String,
    x_desc: String,
    panels: Vec<Panel>,
}

const WIDTH: u32 = 1200;
/// Height of a panel's plotting area, px (at every scale).
const PANEL_PLOT: u32 = 264;
/// Height of the text under a panel's plot (tick labels, axis description), px at scale 1.
const PANEL_TEXT: u32 = 70;
const TITLE_HEIGHT: u32 = 50;

impl Figure for PanelFigure {
    fn size(&self) -> (u32, u32) {
        // Panels keep their plotting height; the text around them grows with the scale.
        let legends: u32 = self.panels.iter().map(|p| style::legend_height(&p.legend(), WIDTH)).sum();
        let text = style::px(TITLE_HEIGHT) + style::px(PANEL_TEXT) * self.panels.len() as u32;
        (WIDTH, text + legends + PANEL_PLOT * self.panels.len() as u32 + 20)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> DrawResult<DB> {
        let area = root.titled(&self.title, style::title_font_for(&self.title, root.dim_in_pixel().0))?;
        let x = extent(self.panels.iter().filter_map(Panel::x_extent).flat_map(|(a, b)| [a, b])).unwrap_or((0.0, 1.0));
        // Time runs from the start (0) unless data comes before it.
        let x = (x.0.min(0.0), x.1);
        let x = if x.1 > x.0 { x } else { (x.0, x.0 + 1.0) };
        let (w, _) = area.dim_in_pixel();
        let heights: Vec<u32> = self
            .panels
            .iter()
            .map(|p| style::legend_height(&p.legend(), w) + style::px(PANEL_TEXT) + PANEL_PLOT)
            .collect();
        let mut rest = area;
        for (k, panel) in self.panels.iter().enumerate() {
            let last = k + 1 == self.panels.len();
            let (cell, below) = if last { (rest.clone(), rest.clone()) } else { rest.split_vertically(heights[k]) };
            draw_panel(&cell, panel, x, if last { Some(&self.x_desc) } else { None }, vector)?;
            rest = below;
        }
        Ok(())
    }
}

fn draw_panel<DB: DrawingBackend>(
    cell: &DrawingArea<DB, Shift>,
    panel: &Panel,
    (x0, x1): (f64, f64),
    x_desc: Option<&str>,
    vector: bool,
) -> DrawResult<DB> {
    let plot_area = style::legend_strip(cell, &panel.legend())?;
    let (y0, y1) = panel.y_extent();
    let mut chart = ChartBuilder::on(&plot_area)
        .margin_left(style::px(12))
        .margin_right(style::px(30))
        .margin_bottom(style::px(6))
        .x_label_area_size(style::px(if x_desc.is_some() { 64 } else { 36 }))
        .y_label_area_size(style::px(100))
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let (xspan, yspan) = (x1 - x0, y1 - y0);
    chart
        .configure_mesh()
        .x_desc(x_desc.unwrap_or(""))
        .y_desc(panel.y_desc.as_str())
        .x_labels(12)
        .y_labels(6)
        .x_label_formatter(&|v| style::tick(*v, xspan))
        .y_label_formatter(&|v| style::tick(*v, yspan))
        .label_style(style::tick_font())
        .axis_desc_style(style::label_font())
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(210, 210, 210))
        .draw()?;
    for s in &panel.spans {
        let min_width = xspan / 600.0;
        chart.draw_series(s.spans.iter().map(|&(a, b)| {
            let mid = 0.5 * (a + b);
            let half = (0.5 * (b - a)).max(0.5 * min_width);
            Rectangle::new([(mid - half, y0), (mid + half, y1)], s.color.mix(0.3).filled())
        }))?;
    }
    for b in &panel.bands {
        chart.draw_series(b.polygons.iter().map(|p| Polygon::new(p.clone(), b.color.mix(0.28).filled())))?;
    }
    for (_, color, y) in &panel.hlines {
        style::polyline(chart.plotting_area(), &[(x0, *y), (x1, *y)], *color, 2, vector)?;
    }
    for l in &panel.lines {
        for p in &l.polylines {
            style::polyline(chart.plotting_area(), p, l.color, l.width, vector)?;
        }
    }
    Ok(())
}

/// Seconds since the run's start (the first reference sample), or the index itself.
fn time_axis(series: &PlotSeries) -> (impl Fn(i64) -> f64 + Copy + use<>, &'static str) {
    let t0 = series.reference.first().map_or(0, |p| p.at);
    let stamped = series.abscissa == Abscissa::StampNs;
    let x = move |at: i64| if stamped { at.saturating_sub(t0) as f64 * 1e-9 } else { at as f64 };
    (x, if stamped { "time since the reference's first pose (s)" } else { "pose index (the files have no stamps)" })
}

/// A decimated line of `y` over `at`, broken where a step of `at` exceeds `max_step`.
fn line(label: String, color: RGBColor, at: &[i64], y: &[f64], x: impl Fn(i64) -> f64, max_step: i64) -> Line {
    let kept = decimate(at.len(), &[&|i| y[i]], MAX_POINTS);
    let polylines = split_at_gaps(at, &kept, max_step)
        .into_iter()
        .map(|run| run.into_iter().filter(|&i| y[i].is_finite()).map(|i| (x(at[i]), y[i])).collect::<Vec<_>>())
        .filter(|p: &Vec<(f64, f64)>| !p.is_empty())
        .collect::<Vec<_>>();
    // Dense series (more points than about half the pixels across) read best in thin lines.
    let points: usize = polylines.iter().map(Vec::len).sum();
    Line { label, color, width: if points > 600 { 1 } else { 2 }, polylines }
}

/// The per-run time figures: `ape`, `rpe`, and with stamps `velocity_error` and `motion`.
pub(crate) fn run_figures(run: &RunData<'_>) -> Vec<(&'static str, PanelFigure)> {
    let (s, report) = (run.series, run.report);
    let (x, x_desc) = time_axis(s);
    let mut out = Vec::new();

    let title = format!(
        "{}: absolute pose error, {} alignment, {} pairs",
        run.label,
        report.alignment.method.name(),
        s.ape.len()
    );
    let ape = s.ape.iter().map(|p| (p.at, p.translation_m, p.rotation_deg));
    let stats = [&report.ape.translation_m, &report.ape.rotation_deg];
    out.push(("ape", error_figure(title, "APE", "estimate", ape, stats, (x, x_desc))));
    let rpe = &report.rpe;
    let title = format!(
        "{}: relative pose error, delta {} {} ({} pairs{})",
        run.label,
        rpe.delta,
        rpe.delta_unit.name(),
        s.rpe.len(),
        if rpe.all_pairs { ", all pairs" } else { "" }
    );
    let pairs = s.rpe.iter().map(|p| (p.at, p.translation_m, p.rotation_deg));
    let stats = [&rpe.translation_m, &rpe.rotation_deg];
    out.push(("rpe", error_figure(title, "RPE", "pair, at its end", pairs, stats, (x, x_desc))));

    if s.abscissa == Abscissa::StampNs && !(s.velocity_error.is_empty() && s.dropouts_ns.is_empty()) {
        let dt = s.knot_spacing_ns.max(1);
        let at: Vec<i64> = s.velocity_error.iter().map(|v| v.t_ns).collect();
        let (lin, ang): (Vec<f64>, Vec<f64>) =
            s.velocity_error.iter().map(|v| (v.linear_m_per_s, v.angular_rad_per_s)).unzip();
        let n = s.dropouts_ns.len();
        let dropouts = Spans {
            label: format!("estimate has no knot (dropout): {n} of {} knots", n + s.velocity_error.len()),
            color: style::MISSING,
            spans: dropout_spans(&s.dropouts_ns, dt, x),
        };
        let mut scored: Vec<i64> = at.iter().chain(&s.dropouts_ns).copied().collect();
        scored.sort_unstable();
        let gaps = Spans {
            label: "reference has no knot (not scored)".into(),
            color: style::NOT_SCORED,
            spans: gap_spans(&scored, dt, x),
        };
        let panels = [
            ("linear velocity error (m/s)", "‖v_est − v_ref‖ at a knot", lin),
            ("angular velocity error (rad/s)", "‖ω_est − ω_ref‖ at a knot", ang),
        ];
        let panels = panels.map(|(y_desc, label, y)| {
            let mut panel = Panel::new(y_desc);
            panel.lines.push(line(label.into(), style::ESTIMATE, &at, &y, x, dt));
            panel.spans = [dropouts.clone(), gaps.clone()].into_iter().filter(|m| !m.spans.is_empty()).collect();
            panel
        });
        let robustness = report
            .robustness
            .as_ref()
            .and_then(|r| r.section())
            .map_or(String::new(), |r| format!(", R_p {} R_r {}", style::sig(r.r_p), style::sig(r.r_r)));
        let title = format!("{}: spline velocity errors, knots every {} s{robustness}", run.label, dt as f64 * 1e-9);
        out.push(("velocity_error", PanelFigure { title, x_desc: x_desc.into(), panels: panels.into() }));
    }

    if s.abscissa == Abscissa::StampNs && !(s.motion_reference.is_empty() && s.motion_estimate.is_empty()) {
        let dt = s.knot_spacing_ns.max(1);
        let mut panels = motion_panels();
        for (name, color, samples) in
            [("reference", style::REFERENCE, &s.motion_reference), ("estimate", style::ESTIMATE, &s.motion_estimate)]
        {
            let at: Vec<i64> = samples.iter().map(|m| m.t_ns).collect();
            for (panel, quantity) in panels.iter_mut().zip(MOTION) {
                let y: Vec<f64> = samples.iter().map(quantity.1).collect();
                let mut l = line(name.into(), color, &at, &y, x, dt);
                if name == "reference" {
                    // Wider, under the estimate: where both agree the grey shows at the edges.
                    l.width = 3;
                }
                panel.lines.push(l);
            }
        }
        let title = format!("{}: motion profile (spline at the knots, every {} s)", run.label, dt as f64 * 1e-9);
        out.push(("motion", PanelFigure { title, x_desc: x_desc.into(), panels }));
    }
    out.retain(|(_, f)| f.panels.iter().any(|p| !p.is_empty()));
    out
}

/// The translation and rotation panels of APE or RPE (`metric`): the `(at, translation,
/// rotation)` samples in one line each (`label`), with the RMSE of `stats`.
fn error_figure(
    title: String,
    metric: &str,
    label: &str,
    samples: impl Iterator<Item = (i64, f64, f64)>,
    stats: [&Option<ErrorStats>; 2],
    (x, x_desc): (impl Fn(i64) -> f64 + Copy, &str),
) -> PanelFigure {
    let (at, (t, r)): (Vec<i64>, (Vec<f64>, Vec<f64>)) = samples.map(|(at, t, r)| (at, (t, r))).unzip();
    let gap = gap_limit(&at);
    let panels = [("translation (m)", "m", t, stats[0]), ("rotation (deg)", "deg", r, stats[1])];
    let panels = panels.map(|(quantity, unit, y, stats)| {
        let mut panel = Panel::new(&format!("{metric} {quantity}"));
        panel.lines.push(line(label.into(), style::ESTIMATE, &at, &y, x, gap));
        if let Some(st) = stats {
            panel.hlines.push((format!("RMSE {} {unit}", style::sig(st.rmse)), style::SUMMARY, st.rmse));
        }
        panel
    });
    PanelFigure { title, x_desc: x_desc.into(), panels: panels.into() }
}

type Quantity = (&'static str, fn(&MotionSample) -> f64);

const MOTION: [Quantity; 3] = [
    ("speed (m/s)", |m| m.speed_m_per_s),
    ("angular rate (deg/s)", |m| m.angular_rate_deg_per_s),
    ("acceleration (m/s²)", |m| m.acceleration_m_per_s2),
];

fn motion_panels() -> Vec<Panel> {
    MOTION.iter().map(|q| Panel::new(q.0)).collect()
}

/// Dropout knots as time spans: consecutive knots merge, each knot covering ±Δt/2.
fn dropout_spans(knots_ns: &[i64], dt: i64, x: impl Fn(i64) -> f64) -> Vec<(f64, f64)> {
    let mut spans: Vec<(i64, i64)> = Vec::new();
    for &t in knots_ns {
        match spans.last_mut() {
            Some(s) if t.saturating_sub(s.1) <= dt => s.1 = t,
            _ => spans.push((t, t)),
        }
    }
    spans.into_iter().map(|(a, b)| (x(a - dt / 2), x(b + dt / 2))).collect()
}

/// The stretches between scored knots (`sorted_ns`, each covering ±Δt/2) where the reference had
/// no valid knot, so nothing was scored there.
fn gap_spans(sorted_ns: &[i64], dt: i64, x: impl Fn(i64) -> f64) -> Vec<(f64, f64)> {
    sorted_ns.windows(2).filter(|w| w[1] - w[0] > dt).map(|w| (x(w[0] + dt / 2), x(w[1] - dt / 2))).collect()
}

/// Mean ± standard deviation (sample, n − 1; the band clipped at 0) over several runs per knot
/// time (runs of one sequence share the knot grid, so their knots align by time), where at least
/// two runs have a value: estimates in colour, references in grey; `None` when no knot time has
/// two runs.
pub(crate) fn motion_band(runs: &[RunData<'_>]) -> Option<PanelFigure> {
    let stamped: Vec<&RunData<'_>> = runs.iter().filter(|r| r.series.abscissa == Abscissa::StampNs).collect();
    let t0 = stamped.iter().filter_map(|r| r.series.reference.first().map(|p| p.at)).min()?;
    let dt = stamped.iter().map(|r| r.series.knot_spacing_ns).min()?.max(1);
    let x = move |t: i64| t.saturating_sub(t0) as f64 * 1e-9;
    let mut panels = motion_panels();
    let mut any = false;
    for (name, color, pick) in [
        ("references", style::REFERENCE, (|s: &PlotSeries| &s.motion_reference) as fn(&PlotSeries) -> &Vec<_>),
        ("estimates", style::ESTIMATE, |s: &PlotSeries| &s.motion_estimate),
    ] {
        for (panel, quantity) in panels.iter_mut().zip(MOTION) {
            let mut by_knot: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
            for r in &stamped {
                for m in pick(r.series) {
                    by_knot.entry(m.t_ns).or_default().push(quantity.1(m));
                }
            }
            let stats: Vec<(i64, f64, f64, usize)> = by_knot
                .into_iter()
                .filter(|(_, v)| v.len() >= 2)
                .map(|(t, v)| {
                    let (mean, std) = mean_std(&v);
                    (t, mean, std, v.len())
                })
                .collect();
            if stats.is_empty() {
                continue;
            }
            any = true;
            let at: Vec<i64> = stats.iter().map(|s| s.0).collect();
            let mean: Vec<f64> = stats.iter().map(|s| s.1).collect();
            // Clipped at 0: every quantity here is a magnitude.
            let (lo, hi): (Vec<f64>, Vec<f64>) = stats.iter().map(|s| ((s.1 - s.2).max(0.0), s.1 + s.2)).unzip();
            let most = stats.iter().map(|s| s.3).max().unwrap_or(0);
            let kept = decimate(at.len(), &[&|i| lo[i], &|i| hi[i]], MAX_POINTS);
            let polygons = split_at_gaps(&at, &kept, dt)
                .into_iter()
                .map(|run| {
                    let upper = run.iter().map(|&i| (x(at[i]), hi[i]));
                    upper.chain(run.iter().rev().map(|&i| (x(at[i]), lo[i]))).collect::<Vec<_>>()
                })
                .collect();
            let extent = extent(lo.iter().chain(&hi).copied()).unwrap_or((0.0, 1.0));
            panel.bands.push(Band { label: format!("{name}: ± 1 std"), color, polygons, extent });
            let mut mean_line = line(format!("{name}: mean of up to {most} runs"), color, &at, &mean, x, dt);
            if name == "references" {
                mean_line.width = 3;
            }
            panel.lines.push(mean_line);
        }
    }
    any.then(|| PanelFigure {
        title: format!(
            "Motion of {} runs: mean ± standard deviation per knot (knots where ≥ 2 runs have one)",
            stamped.len()
        ),
        x_desc: "time since the earliest reference pose (s)".into(),
        panels,
    })
}

/// Mean and sample standard deviation (n − 1) of at least two values.
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_gaps_are_the_stretches_between_scored_knots() {
        let spans = gap_spans(&[100, 200, 300, 700, 800, 1200], 100, |t| t as f64);
        assert_eq!(spans, vec![(350.0, 650.0), (850.0, 1150.0)]);
    }

    #[test]
    fn dropout_knots_merge_into_spans() {
        let spans = dropout_spans(&[100, 200, 300, 700], 100, |t| t as f64);
        assert_eq!(spans, vec![(50.0, 350.0), (650.0, 750.0)]);
    }

    #[test]
    fn the_band_is_the_sample_standard_deviation() {
        let (m, s) = mean_std(&[1.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((s - 2f64.sqrt()).abs() < 1e-15);
    }
}
