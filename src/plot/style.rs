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

/// The width at which a figure's fonts and lines have their base sizes ([`scale`] 1).
pub(crate) const BASE_WIDTH: f64 = 1250.0;

thread_local! {
    /// Scale of fonts, line widths and the space around text of the figure being drawn.
    static SCALE: std::cell::Cell<f64> = const { std::cell::Cell::new(1.0) };
}

/// Runs `f` with fonts, lines and text space scaled by `k` (restored afterwards): a figure is
/// sized and drawn on one thread, inside one call.
pub(crate) fn with_scale<R>(k: f64, f: impl FnOnce() -> R) -> R {
    let k = if k.is_finite() && k > 0.0 { k } else { 1.0 };
    let before = SCALE.with(|s| s.replace(k));
    let out = f();
    SCALE.with(|s| s.set(before));
    out
}

/// The current scale: `--plot-scale` times the figure's width over [`BASE_WIDTH`].
pub(crate) fn scale() -> f64 {
    SCALE.with(std::cell::Cell::get)
}

/// `v` pixels at the current scale, at least 1 (text space, margins, legend spacing, line widths).
pub(crate) fn px(v: u32) -> u32 {
    (v as f64 * scale()).round().max(1.0) as u32
}

/// `v` pixels at the current scale, signed (positions).
pub(crate) fn pxi(v: i32) -> i32 {
    (v as f64 * scale()).round() as i32
}

fn font_px(base: f64) -> f64 {
    (base * scale()).max(6.0)
}

/// The title font for `text` on a figure `width` pixels wide: bold, 28 px at 1250 px (scale
/// 1), smaller where the text would not fit.
pub(crate) fn title_font_for(text: &str, width: u32) -> TextStyle<'static> {
    let fit = 0.96 * width as f64 / (0.56 * text.chars().count().max(1) as f64);
    (FONT, font_px(28.0).min(fit).max(6.0)).into_font().style(FontStyle::Bold).color(&BLACK)
}

/// The axis-description font for `text` in `width` pixels: [`label_font`], smaller where the
/// text would not fit.
pub(crate) fn label_font_for(text: &str, width: u32) -> TextStyle<'static> {
    let fit = 0.92 * width as f64 / (0.55 * text.chars().count().max(1) as f64);
    (FONT, font_px(24.0).min(fit).max(font_px(17.0))).into_font().color(&BLACK)
}

/// A bold heading (legend titles, long figure titles).
pub(crate) fn heading_font() -> TextStyle<'static> {
    (FONT, font_px(22.0)).into_font().style(FontStyle::Bold).color(&BLACK)
}

/// Panel title or axis description: 24 px at 1250 px.
pub(crate) fn label_font() -> TextStyle<'static> {
    (FONT, font_px(24.0)).into_font().color(&BLACK)
}

/// Tick labels and legends: 21 px at 1250 px (about 10 pt on a 1250 px figure printed 17 cm wide is 6 pt;
/// at this size the figure stays legible at a column width).
pub(crate) fn tick_font() -> TextStyle<'static> {
    (FONT, font_px(21.0)).into_font().color(&RGBColor(40, 40, 40))
}

/// Width a text takes in the tick font, estimated without a backend (for sizes and wrapping).
pub(crate) fn tick_text_width(text: &str) -> u32 {
    (text.chars().count() as f64 * font_px(21.0) * 0.56).ceil() as u32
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

/// Height of one legend row.
fn legend_row_height() -> u32 {
    px(34)
}

/// Height of the legend `entries` in `width` pixels: its rows (at least 1), as [`legend_strip`]
/// wraps them.
pub(crate) fn legend_height(entries: &[LegendEntry], width: u32) -> u32 {
    let mut rows = 1;
    let mut x = pxi(80);
    for e in entries {
        let w = pxi(32) + tick_text_width(&e.label) as i32 + pxi(28);
        if x + w > width as i32 && x > pxi(80) {
            rows += 1;
            x = pxi(80);
        }
        x += w;
    }
    rows * legend_row_height()
}

/// Draws `entries` left to right in rows of [`legend_row_height`], wrapping at the area's
/// width, in a strip at the top of `area` (above a panel, so the legend never hides data);
/// returns the area below the strip.
pub(crate) fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (strip, rest) = area.split_vertically(legend_height(entries, area.dim_in_pixel().0));
    let (w, h) = strip.dim_in_pixel();
    let row_h = legend_row_height() as i32;
    // Vertically centred in the strip.
    let top = (h as i32 - legend_height(entries, w) as i32).max(0) / 2;
    let font = tick_font();
    let (mark_w, half) = (pxi(26), pxi(7));
    let mut x = pxi(80);
    let mut y = top + row_h / 2;
    for e in entries {
        let (tw, th) = strip.estimate_text_size(&e.label, &font)?;
        let width = pxi(32) + tw as i32 + pxi(28);
        if x + width > w as i32 && x > pxi(80) {
            x = pxi(80);
            y += row_h;
        }
        match e.mark {
            Mark::Line => strip.draw(&PathElement::new(vec![(x, y), (x + mark_w, y)], e.color.stroke_width(px(3))))?,
            Mark::Box => {
                strip.draw(&Rectangle::new([(x, y - half), (x + mark_w, y + half)], e.color.mix(0.35).filled()))?
            }
            Mark::Dot => strip.draw(&Circle::new((x + mark_w / 2, y), px(6), e.color.filled()))?,
        }
        let text_x = x + pxi(32);
        strip.draw(&Text::new(e.label.clone(), (text_x, y - th as i32 / 2), font.clone()))?;
        x += width;
    }
    Ok(rest)
}

/// A legend beside the panels: `heading`, then per run (`name`, `about`) a line sample in its
/// [`run_color`], its name and a second line about it.
pub(crate) fn side_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    heading: &str,
    runs: impl Iterator<Item = (String, String)>,
) -> DrawResult<DB> {
    area.draw(&Text::new(heading, (pxi(10), pxi(30)), heading_font()))?;
    for (k, (name, about)) in runs.enumerate() {
        let y = pxi(70) + pxi(56) * k as i32;
        let line = vec![(pxi(10), y + pxi(11)), (pxi(40), y + pxi(11))];
        area.draw(&PathElement::new(line, run_color(k).stroke_width(px(4))))?;
        area.draw(&Text::new(name, (pxi(48), y), tick_font()))?;
        area.draw(&Text::new(about, (pxi(48), y + pxi(25)), tick_font()))?;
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
    let width = px(width);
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
    let w = width.min(16) as i32;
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
