//! Trajectory views at equal aspect (one metre is as many pixels across as up): the reference in
//! grey, the aligned estimate coloured by its APE translation with a colour bar.
//!
//! Which plane is "top": the reference's extent along x, y and z decides. The axis along which
//! it extends least is taken as the vertical (z for TUM and EuRoC ground truth, y for KITTI's
//! camera frame) and the top view shows the other two. A side view (the wider of those two
//! against the vertical) is drawn only when the vertical extent matters, see
//! [`needs_side_view`].

use super::decimate::{decimate, gap_limit, split_at_gaps};
use super::style::{self, LegendEntry, Mark};
use super::{DrawResult, Figure, MAX_POINTS, RunData, extent};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use posegauge_evaluator::series::PositionSample;

/// A side view needs a vertical extent of at least this (a storey, roughly: stairs, ramps,
/// a drone's climb).
pub const SIDE_VIEW_MIN_RISE_M: f64 = 2.0;
/// … and at least this fraction of the widest horizontal extent, so that the height is visible
/// at equal aspect (KITTI 00's 25 m over 560 m of road is not).
pub const SIDE_VIEW_MIN_RISE_RATIO: f64 = 0.1;

const AXIS: [&str; 3] = ["x", "y", "z"];

/// The reference's extent along x, y, z, m.
fn extents(points: &[PositionSample]) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            if p.position_m[k].is_finite() {
                lo[k] = lo[k].min(p.position_m[k]);
                hi[k] = hi[k].max(p.position_m[k]);
            }
        }
    }
    std::array::from_fn(|k| if hi[k] >= lo[k] { hi[k] - lo[k] } else { 0.0 })
}

/// `(u, v, vertical)`: the top view's axes (in x, y, z order) and the axis of least extent.
fn plane_axes(e: [f64; 3]) -> (usize, usize, usize) {
    let w = (0..3).min_by(|&a, &b| e[a].total_cmp(&e[b])).unwrap_or(2);
    let mut others = (0..3).filter(|&k| k != w);
    (others.next().unwrap_or(0), others.next().unwrap_or(1), w)
}

/// Whether a trajectory with these reference positions gets a side view: its vertical extent
/// is at least [`SIDE_VIEW_MIN_RISE_M`] and at least [`SIDE_VIEW_MIN_RISE_RATIO`] of its widest
/// horizontal extent.
pub fn needs_side_view(reference: &[PositionSample]) -> bool {
    let e = extents(reference);
    let (u, v, w) = plane_axes(e);
    let horizontal = e[u].max(e[v]);
    e[w] >= SIDE_VIEW_MIN_RISE_M && e[w] >= SIDE_VIEW_MIN_RISE_RATIO * horizontal
}

/// One view: two axes of the positions.
pub(crate) struct TrajectoryView {
    title: String,
    axes: (usize, usize),
    reference: Vec<Vec<(f64, f64)>>,
    /// Estimate polylines, each in one colour (APE bin).
    estimate: Vec<(RGBColor, Vec<(f64, f64)>)>,
    /// `[lo, hi]` of the colour bar, m.
    ape_range: (f64, f64),
    /// Data extent to show: `(u0, u1, v0, v1)`.
    bounds: (f64, f64, f64, f64),
    start: Option<(f64, f64)>,
}

/// Colour bins of the APE colouring: consecutive segments of one bin are one polyline.
const COLOR_BINS: usize = 64;
const WIDTH: u32 = 1250;
// Space around the plot at scale 1 (`style::px` scales it with the fonts).
const COLORBAR_WIDTH: u32 = 170;
const MARGIN: u32 = 15;
const Y_LABELS: u32 = 105;
const X_LABELS: u32 = 66;
const TITLE: u32 = 50;

/// The views of one run: `trajectory_top` always, `trajectory_side` when [`needs_side_view`].
pub(crate) fn views(run: &RunData<'_>) -> Vec<(&'static str, TrajectoryView)> {
    let s = run.series;
    let e = extents(&s.reference);
    let (u, v, w) = plane_axes(e);
    let align = run.report.alignment.method.name();
    let mut out = vec![(
        "trajectory_top",
        TrajectoryView::new(
            format!(
                "{}: trajectory, top view ({}–{}), estimate after {align} alignment coloured by APE",
                run.label, AXIS[u], AXIS[v]
            ),
            run,
            (u, v),
        ),
    )];
    if needs_side_view(&s.reference) {
        let h = if e[u] >= e[v] { u } else { v };
        out.push((
            "trajectory_side",
            TrajectoryView::new(
                format!(
                    "{}: trajectory, side view ({}–{}): {} m vertical over {} m",
                    run.label,
                    AXIS[h],
                    AXIS[w],
                    style::sig(e[w]),
                    style::sig(e[h])
                ),
                run,
                (h, w),
            ),
        ));
    }
    out
}

impl TrajectoryView {
    fn new(title: String, run: &RunData<'_>, (a, b): (usize, usize)) -> Self {
        let s = run.series;
        let at: Vec<i64> = s.reference.iter().map(|p| p.at).collect();
        let reference = polylines(&at, &|i| (s.reference[i].position_m[a], s.reference[i].position_m[b]));

        let ape: Vec<f64> = s.ape.iter().map(|p| p.translation_m).collect();
        let (lo, hi) = match extent(ape.iter().copied()) {
            Some((lo, hi)) if hi > lo => (lo, hi),
            Some((lo, _)) => (lo, lo + 1e-6),
            None => (0.0, 1.0),
        };
        let bin =
            |e: f64| (((e - lo) / (hi - lo)) * COLOR_BINS as f64).floor().clamp(0.0, (COLOR_BINS - 1) as f64) as usize;
        let est = |i: usize| (s.ape[i].position_m[a], s.ape[i].position_m[b]);
        let est_at: Vec<i64> = s.ape.iter().map(|p| p.at).collect();
        let kept = decimate(s.ape.len(), &[&|i| est(i).0, &|i| est(i).1, &|i| ape[i]], MAX_POINTS);
        let mut estimate: Vec<(RGBColor, Vec<(f64, f64)>)> = Vec::new();
        for run in split_at_gaps(&est_at, &kept, gap_limit(&est_at)) {
            let mut current: Option<(usize, Vec<(f64, f64)>)> = None;
            for pair in run.windows(2) {
                let (i, j) = (pair[0], pair[1]);
                let b = bin(0.5 * (ape[i] + ape[j]));
                match &mut current {
                    Some((cb, line)) if *cb == b => line.push(est(j)),
                    _ => {
                        if let Some((cb, line)) = current.take() {
                            estimate.push((bin_color(cb), line));
                        }
                        current = Some((b, vec![est(i), est(j)]));
                    }
                }
            }
            match current {
                Some((cb, line)) => estimate.push((bin_color(cb), line)),
                None if run.len() == 1 => estimate.push((bin_color(bin(ape[run[0]])), vec![est(run[0])])),
                None => {}
            }
        }
        estimate.iter_mut().for_each(|(_, l)| l.retain(|p| p.0.is_finite() && p.1.is_finite()));

        let bounds = bounds(reference.iter().flatten().chain(estimate.iter().flat_map(|e| e.1.iter())));
        let start = reference.first().and_then(|l| l.first()).copied();
        Self { title, axes: (a, b), reference, estimate, ape_range: (lo, hi), bounds, start }
    }

    fn plot_width(&self) -> u32 {
        WIDTH.saturating_sub(style::px(COLORBAR_WIDTH) + 2 * style::px(MARGIN) + style::px(Y_LABELS)).max(100)
    }

    fn legend(&self) -> Vec<LegendEntry> {
        let mid = style::colormap(0.5);
        let mut entries = vec![
            LegendEntry { label: "reference".into(), color: style::REFERENCE_LIGHT, mark: Mark::Line },
            LegendEntry { label: "estimate, coloured by APE translation".into(), color: mid, mark: Mark::Line },
        ];
        if self.start.is_some() {
            entries.push(LegendEntry { label: "start".into(), color: BLACK, mark: Mark::Dot });
        }
        entries
    }
}

fn bin_color(b: usize) -> RGBColor {
    style::colormap((b as f64 + 0.5) / COLOR_BINS as f64)
}

impl Figure for TrajectoryView {
    fn size(&self) -> (u32, u32) {
        equal_aspect_size(self.bounds, self.plot_width(), &self.legend())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> DrawResult<DB> {
        let area = root.titled(&self.title, style::title_font_for(&self.title, root.dim_in_pixel().0))?;
        let area = style::legend_strip(&area, &self.legend())?;
        let (w, _) = area.dim_in_pixel();
        let (main, bar) = area.split_horizontally(w - style::px(COLORBAR_WIDTH).min(w / 3));
        let mut chart = equal_aspect_chart(&main, self.bounds, self.axes)?;
        // The reference wide and light under the estimate, so it shows on both sides of it.
        for line in &self.reference {
            style::polyline(chart.plotting_area(), line, style::REFERENCE_LIGHT, 5, vector)?;
        }
        for (color, line) in &self.estimate {
            style::polyline(chart.plotting_area(), line, *color, 2, vector)?;
        }
        if let Some(p) = self.start {
            chart.draw_series(std::iter::once(Circle::new(p, style::px(6), BLACK.filled())))?;
        }
        draw_colorbar(&bar, self.ape_range)
    }
}

/// The colour bar beside the plot, spanning the plotting area's height, with its ticks.
fn draw_colorbar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, (lo, hi): (f64, f64)) -> DrawResult<DB> {
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = (style::px(MARGIN) as i32, h as i32 - (style::px(MARGIN) + style::px(X_LABELS)) as i32);
    let (left, right) = (style::pxi(14), style::pxi(40));
    let span = hi - lo;
    let y_of = |v: f64| bottom - ((v - lo) / span * (bottom - top) as f64).round() as i32;
    let steps = (bottom - top).max(1);
    for k in 0..steps {
        let c = style::colormap((k as f64 + 0.5) / steps as f64);
        area.draw(&Rectangle::new([(left, bottom - k - 1), (right, bottom - k)], c.filled()))?;
    }
    area.draw(&Rectangle::new([(left, top), (right, bottom)], RGBColor(80, 80, 80).stroke_width(1)))?;
    let font = style::tick_font().pos(Pos::new(HPos::Left, VPos::Center));
    for v in nice_ticks(lo, hi, 7) {
        let y = y_of(v);
        let mark = vec![(right, y), (right + style::pxi(5), y)];
        area.draw(&PathElement::new(mark, RGBColor(80, 80, 80).stroke_width(style::px(1))))?;
        area.draw(&Text::new(style::tick(v, span), (right + style::pxi(8), y), font.clone()))?;
    }
    let desc = style::label_font().transform(FontTransform::Rotate270).pos(Pos::new(HPos::Center, VPos::Center));
    let (w, _) = area.dim_in_pixel();
    area.draw(&Text::new("APE translation (m)", (w as i32 - style::pxi(22), (top + bottom) / 2), desc))
}

/// The size of a figure whose plot, `plot_width` pixels wide, shows `bounds` at equal aspect
/// (its height kept within 320…820 px), under a title and the legend of `entries`.
fn equal_aspect_size(bounds: (f64, f64, f64, f64), plot_width: u32, entries: &[LegendEntry]) -> (u32, u32) {
    let (u0, u1, v0, v1) = bounds;
    let (du, dv) = ((u1 - u0).max(1e-9), (v1 - v0).max(1e-9));
    let ph = (plot_width as f64 * dv / du).clamp(320.0, 820.0).round() as u32;
    let legend = style::legend_height(entries, WIDTH);
    (WIDTH, style::px(TITLE) + legend + ph + 2 * style::px(MARGIN) + style::px(X_LABELS))
}

/// A chart with metres on both axes.
type MetreChart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

/// Polylines of one trajectory in the figure's plane: one per stretch between sample gaps.
type Polylines = Vec<Vec<(f64, f64)>>;

/// The positions `pos(i)` of the samples stamped `at`, decimated, as [`Polylines`] (non-finite
/// points left out).
fn polylines(at: &[i64], pos: &dyn Fn(usize) -> (f64, f64)) -> Polylines {
    let kept = decimate(at.len(), &[&|i| pos(i).0, &|i| pos(i).1], MAX_POINTS);
    split_at_gaps(at, &kept, gap_limit(at))
        .into_iter()
        .map(|run| run.into_iter().map(pos).filter(|p| p.0.is_finite() && p.1.is_finite()).collect())
        .collect()
}

/// The extent `(u0, u1, v0, v1)` of `points`, `(0, 1, 0, 1)` without any.
fn bounds<'a>(points: impl Iterator<Item = &'a (f64, f64)>) -> (f64, f64, f64, f64) {
    let (mut u0, mut u1, mut v0, mut v1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in points {
        (u0, u1, v0, v1) = (u0.min(x), u1.max(x), v0.min(y), v1.max(y));
    }
    if u1 >= u0 && v1 >= v0 { (u0, u1, v0, v1) } else { (0.0, 1.0, 0.0, 1.0) }
}

/// A chart on `main` whose two axes have the same metres per pixel, showing `bounds`, with its
/// mesh, ticks and axis descriptions drawn.
fn equal_aspect_chart<'a, DB: DrawingBackend>(
    main: &'a DrawingArea<DB, Shift>,
    bounds: (f64, f64, f64, f64),
    axes: (usize, usize),
) -> Result<MetreChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    // Measure the plotting area first, then give both axes the same metres per pixel.
    fn layout<'a, 'b, DB: DrawingBackend>(area: &'a DrawingArea<DB, Shift>) -> ChartBuilder<'a, 'b, DB> {
        let mut b = ChartBuilder::on(area);
        b.margin(style::px(MARGIN)).x_label_area_size(style::px(X_LABELS)).y_label_area_size(style::px(Y_LABELS));
        b
    }
    let (pw, ph) = layout(main).build_cartesian_2d(0.0..1.0, 0.0..1.0)?.plotting_area().dim_in_pixel();
    let (u0, u1, v0, v1) = bounds;
    let (cu, cv) = (0.5 * (u0 + u1), 0.5 * (v0 + v1));
    let m_per_px = ((u1 - u0) / pw.max(1) as f64).max((v1 - v0) / ph.max(1) as f64).max(1e-9) * 1.06;
    let (hu, hv) = (0.5 * m_per_px * pw as f64, 0.5 * m_per_px * ph as f64);
    let mut chart = layout(main).build_cartesian_2d((cu - hu)..(cu + hu), (cv - hv)..(cv + hv))?;
    let (su, sv) = (2.0 * hu, 2.0 * hv);
    chart
        .configure_mesh()
        .x_desc(format!("{} (m)", AXIS[axes.0]))
        .y_desc(format!("{} (m)", AXIS[axes.1]))
        .x_labels(10)
        .y_labels(10)
        .x_label_formatter(&|v| style::tick(*v, su))
        .y_label_formatter(&|v| style::tick(*v, sv))
        .label_style(style::tick_font())
        .axis_desc_style(style::label_font())
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    Ok(chart)
}

/// Every run's aligned estimate (as its report aligned it for APE) over the reference, top view,
/// one colour per run with a legend: `SEQ_overlay_top`. The plane is the first run's reference's
/// (runs of one sequence share it).
pub(crate) struct OverlayView {
    title: String,
    axes: (usize, usize),
    reference: Polylines,
    /// Per run: label and polylines.
    estimates: Vec<(String, Polylines)>,
    bounds: (f64, f64, f64, f64),
}

impl OverlayView {
    pub(crate) fn new(runs: &[RunData<'_>]) -> Self {
        let s = runs[0].series;
        let (a, b, _) = plane_axes(extents(&s.reference));
        let polylines = |at: &[i64], pos: &dyn Fn(usize) -> (f64, f64)| -> Polylines {
            polylines(at, pos).into_iter().filter(|l| !l.is_empty()).collect()
        };
        let ref_at: Vec<i64> = s.reference.iter().map(|p| p.at).collect();
        let reference = polylines(&ref_at, &|i| (s.reference[i].position_m[a], s.reference[i].position_m[b]));
        let estimates: Vec<(String, Polylines)> = runs
            .iter()
            .map(|r| {
                let ape = &r.series.ape;
                let at: Vec<i64> = ape.iter().map(|p| p.at).collect();
                let lines = polylines(&at, &|i| (ape[i].position_m[a], ape[i].position_m[b]));
                let align = r.report.alignment.method.name();
                (format!("{} ({align})", r.label), lines)
            })
            .collect();
        let bounds = bounds(reference.iter().flatten().chain(estimates.iter().flat_map(|e| e.1.iter().flatten())));
        let sequence = &runs[0].report.run.sequence;
        let title = format!(
            "{}: {} estimates over the reference, top view ({}–{}), each aligned as in its report",
            if sequence.is_empty() { "runs" } else { sequence },
            runs.len(),
            AXIS[a],
            AXIS[b]
        );
        Self { title, axes: (a, b), reference, estimates, bounds }
    }

    fn legend(&self) -> Vec<LegendEntry> {
        let mut entries =
            vec![LegendEntry { label: "reference".into(), color: style::REFERENCE_LIGHT, mark: Mark::Line }];
        for (k, (label, _)) in self.estimates.iter().enumerate() {
            entries.push(LegendEntry { label: label.clone(), color: style::run_color(k), mark: Mark::Line });
        }
        entries
    }
}

impl Figure for OverlayView {
    fn size(&self) -> (u32, u32) {
        let pw = WIDTH.saturating_sub(2 * style::px(MARGIN) + style::px(Y_LABELS)).max(100);
        equal_aspect_size(self.bounds, pw, &self.legend())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> DrawResult<DB> {
        let area = root.titled(&self.title, style::title_font_for(&self.title, root.dim_in_pixel().0))?;
        let main = style::legend_strip(&area, &self.legend())?;
        let chart = equal_aspect_chart(&main, self.bounds, self.axes)?;
        for line in &self.reference {
            style::polyline(chart.plotting_area(), line, style::REFERENCE_LIGHT, 5, vector)?;
        }
        for (k, (_, lines)) in self.estimates.iter().enumerate() {
            for line in lines {
                style::polyline(chart.plotting_area(), line, style::run_color(k), 2, vector)?;
            }
        }
        Ok(())
    }
}

/// About `n` round values (1, 2 or 5 × 10^k apart) in `[lo, hi]`, so from about `n/1.6` to `1.6·n`.
fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let raw = (hi - lo) / n.max(1) as f64;
    if !(raw > 0.0 && raw.is_finite()) {
        return vec![lo];
    }
    let mag = 10f64.powf(raw.log10().floor());
    // The round step nearest to `raw` on a log scale.
    let off = |s: &f64| (s / raw).ln().abs();
    let step =
        [1.0, 2.0, 5.0, 10.0].map(|m| m * mag).into_iter().min_by(|a, b| off(a).total_cmp(&off(b))).unwrap_or(mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(f: impl Fn(f64) -> [f64; 3]) -> Vec<PositionSample> {
        (0..1000)
            .map(|i| {
                let p = f(i as f64 / 1000.0);
                let mut position_m = posegauge_shared::Pose::IDENTITY.translation;
                (position_m.x, position_m.y, position_m.z) = (p[0], p[1], p[2]);
                PositionSample { at: i, position_m }
            })
            .collect()
    }

    #[test]
    fn side_views_go_to_trajectories_that_climb_and_not_to_flat_ones() {
        let stairs = points(|s| [30.0 * s, 10.0 * (6.0 * s).sin(), 9.0 * s]);
        let flat_desk = points(|s| [4.0 * s, 4.0 * (3.0 * s).sin(), 0.5 * s]);
        let long_road = points(|s| [560.0 * s, 25.0 * s, 500.0 * (2.0 * s).sin()]);
        assert!(needs_side_view(&stairs));
        assert!(!needs_side_view(&flat_desk), "0.5 m of height is not a storey");
        assert!(!needs_side_view(&long_road), "25 m over 560 m is flat at equal aspect");
        assert_eq!(plane_axes(extents(&long_road)), (0, 2, 1), "KITTI's vertical is y");
    }

    #[test]
    fn colour_bar_ticks_are_round_and_inside_the_range() {
        let t = nice_ticks(0.0013, 0.0241, 7);
        let want = [0.005, 0.01, 0.015, 0.02];
        assert!(t.len() == want.len() && t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-15), "{t:?}");
        let t = nice_ticks(-3.0, 12.0, 7);
        assert_eq!((t[0], *t.last().expect("ticks"), t.len()), (-2.0, 12.0, 8));
    }
}
