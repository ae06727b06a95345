//! Fonts, colours, tick labels and legends shared by every figure.

use super::DrawResult;
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// The font family every text uses; registered by [`register_fonts`].
pub(crate) const FONT: &str = "sans-serif";

/// Registers the embedded Noto Sans (regular and bold) as [`FONT`], once per process.
pub(crate) fn register_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Cannot fail for these fonts (checked by every figure test); if it ever did, plotters
        // would report "font unavailable" on the first text, naming the figure.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, ttf_noto_sans::REGULAR);
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, ttf_noto_sans::BOLD);
    });
}

/// Figure title.
pub(crate) fn title_font() -> TextStyle<'static> {
    (FONT, 24).into_font().style(FontStyle::Bold).color(&BLACK)
}

/// Panel title or axis description.
pub(crate) fn label_font() -> TextStyle<'static> {
    (FONT, 19).into_font().color(&BLACK)
}

/// Tick labels and legends.
pub(crate) fn tick_font() -> TextStyle<'static> {
    (FONT, 16).into_font().color(&RGBColor(40, 40, 40))
}

/// The reference trajectory and reference series.
pub(crate) const REFERENCE: RGBColor = RGBColor(150, 150, 150);
/// The reference trajectory drawn wide under the estimate.
pub(crate) const REFERENCE_LIGHT: RGBColor = RGBColor(185, 185, 185);
/// The estimate of a single run.
pub(crate) const ESTIMATE: RGBColor = RGBColor(31, 119, 180);
/// Dropouts and other marks of something missing.
pub(crate) const MISSING: RGBColor = RGBColor(214, 39, 40);
/// Stretches where nothing was scored (the reference had no valid knot).
pub(crate) const NOT_SCORED: RGBColor = RGBColor(160, 160, 160);
/// Summary lines (RMSE).
pub(crate) const SUMMARY: RGBColor = RGBColor(255, 127, 14);

/// Line colours of several runs: matplotlib's tab10 without its grey (the reference's), then
/// darker and bolder hues, 16 in all before they repeat.
pub(crate) fn run_color(k: usize) -> RGBColor {
    const PALETTE: [RGBColor; 16] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
        RGBColor(0, 0, 0),
        RGBColor(0, 0, 139),
        RGBColor(139, 0, 0),
        RGBColor(0, 100, 0),
        RGBColor(218, 165, 32),
        RGBColor(75, 0, 130),
        RGBColor(0, 128, 128),
    ];
    PALETTE[k % PALETTE.len()]
}

/// Viridis at `s` ∈ [0, 1] (clamped), stopping at 0.9 so the top colour stays visible on white.
pub(crate) fn colormap(s: f64) -> RGBColor {
    // Viridis sampled at 0, 0.1, …, 0.9 (matplotlib's table).
    const STOPS: [(u8, u8, u8); 10] = [
        (68, 1, 84),
        (72, 36, 117),
        (65, 68, 135),
        (53, 95, 141),
        (42, 120, 142),
        (33, 145, 140),
        (34, 168, 132),
        (68, 191, 112),
        (122, 209, 81),
        (189, 223, 38),
    ];
    let s = if s.is_finite() { s.clamp(0.0, 1.0) } else { 0.0 };
    let x = s * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Tick label of `v` on an axis spanning `span`: as many decimals as the span needs (three
/// significant digits of the span), trailing zeros dropped, no `-0`.
pub(crate) fn tick(v: f64, span: f64) -> String {
    let digits = if span > 0.0 && span.is_finite() { 3 - span.log10().ceil() as i32 } else { 3 };
    let decimals = digits.clamp(0, 9) as usize;
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if s == "-0" { "0".to_string() } else { s }
}

/// A value for a legend: four significant digits.
pub(crate) fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (3 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    format!("{v:.decimals$}")
}

/// How a legend entry is drawn.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Mark {
    /// A line sample.
    Line,
    /// A filled box (bands and spans).
    Box,
    /// A filled dot (markers).
    Dot,
}

/// One legend entry.
#[derive(Debug, Clone)]
pub(crate) struct LegendEntry {
    pub(crate) label: String,
    pub(crate) color: RGBColor,
    pub(crate) mark: Mark,
}

/// Draws `entries` in one row, left to right, vertically centred in `area` (a strip above a
/// panel, so the legend never hides data).
pub(crate) fn legend_row<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, entries: &[LegendEntry]) -> DrawResult<DB> {
    let (_, h) = area.dim_in_pixel();
    let y = h as i32 / 2;
    let font = tick_font();
    let mut x = 80;
    for e in entries {
        match e.mark {
            Mark::Line => area.draw(&PathElement::new(vec![(x, y), (x + 26, y)], e.color.stroke_width(3)))?,
            Mark::Box => area.draw(&Rectangle::new([(x, y - 7), (x + 26, y + 7)], e.color.mix(0.35).filled()))?,
            Mark::Dot => area.draw(&Circle::new((x + 13, y), 6, e.color.filled()))?,
        }
        let text_x = x + 32;
        area.draw(&Text::new(e.label.clone(), (text_x, y - 9), font.clone()))?;
        let (w, _) = area.estimate_text_size(&e.label, &font)?;
        x = text_x + w as i32 + 28;
    }
    Ok(())
}

/// Draws a polyline `width` pixels wide on a chart's plotting area. A vector backend strokes it
/// natively; on a bitmap it is drawn as one-pixel lines over a `width × width` block of offsets,
/// because plotters fills wide bitmap lines as polygons whose miter joins spike far out at every
/// sharp turn (and noisy trajectories turn sharply all the time).
pub(crate) fn polyline<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    area: &DrawingArea<DB, CT>,
    points: &[(f64, f64)],
    color: RGBColor,
    width: u32,
    vector: bool,
) -> DrawResult<DB> {
    if points.len() == 1 {
        return area.draw(&Circle::new(points[0], (width / 2).max(2), color.filled()));
    }
    if vector || width <= 1 {
        return area.draw(&PathElement::new(points.to_vec(), color.stroke_width(width.max(1))));
    }
    let (bx, by) = area.get_base_pixel();
    let pixels: Vec<(i32, i32)> = points
        .iter()
        .map(|p| {
            let (x, y) = area.map_coordinate(p);
            (x - bx, y - by)
        })
        .collect();
    let flat = area.strip_coord_spec();
    let w = width.min(8) as i32;
    let first = -(w - 1) / 2;
    for dx in first..first + w {
        for dy in first..first + w {
            let corner = w >= 3 && (dx == first || dx == first + w - 1) && (dy == first || dy == first + w - 1);
            if !corner {
                let shifted: Vec<(i32, i32)> = pixels.iter().map(|&(x, y)| (x + dx, y + dy)).collect();
                flat.draw(&PathElement::new(shifted, color.stroke_width(1)))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_carry_the_decimals_the_axis_span_needs() {
        assert_eq!(tick(2.0, 10.0), "2");
        assert_eq!(tick(0.05, 0.3), "0.05");
        assert_eq!(tick(-0.0001, 1.0), "0");
        assert_eq!(tick(1234.6, 500.0), "1235");
        assert_eq!(tick(0.00125, 0.004), "0.00125");
        assert_eq!(sig(0.823456), "0.8235");
        assert_eq!(sig(12.3456), "12.35");
    }

    #[test]
    fn the_colormap_runs_from_dark_to_light() {
        let lum = |c: RGBColor| 0.2126 * c.0 as f64 + 0.7152 * c.1 as f64 + 0.0722 * c.2 as f64;
        let l: Vec<f64> = (0..=10).map(|k| lum(colormap(k as f64 / 10.0))).collect();
        assert!(l.windows(2).all(|w| w[0] < w[1]), "{l:?}");
        assert_eq!(colormap(f64::NAN), colormap(0.0));
    }
}
