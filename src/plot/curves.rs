//! The robustness curves (the seed's Figures 11–13): the F-score of the linear (`R_p`) and angular
//! (`R_r`) velocity errors against `x = exp(−κτ)`, several runs in one figure, each run's area
//! under the curve in the legend; and the same figure for the SubT-MRS released scorer's ten
//! bands (`--subt-scorer`: per-frame RPE F-scores at `h = exp(−10τ)`).

use super::style;
use super::{DrawResult, Figure};
use anyhow::Context as _;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use posegauge_evaluator::report::{Report, Robustness};

/// One run's curve.
pub(crate) struct CurveRun {
    label: String,
    kappa: f64,
    x: Vec<f64>,
    f_p: Vec<f64>,
    f_r: Vec<f64>,
    r_p: f64,
    r_r: f64,
}

impl CurveRun {
    /// From a report; `None` when it has no robustness section (no stamps).
    pub(crate) fn of_report(label: &str, report: &Report) -> Option<Self> {
        let r = report.robustness.as_ref()?.section()?;
        Some(Self {
            label: label.to_string(),
            kappa: r.kappa,
            x: r.curve.x.clone(),
            f_p: r.curve.f_p.clone(),
            f_r: r.curve.f_r.clone(),
            r_p: r.r_p,
            r_r: r.r_r,
        })
    }

    /// The released scorer's bands of a report (`None` without `--subt-scorer`): its F-scores at
    /// `h = exp(−10τ)`, the same axis as the robustness curve with κ = 10.
    pub(crate) fn of_subt(label: &str, report: &Report) -> Option<Self> {
        let s = report.subt_scorer.as_ref()?;
        let bands = |f: fn(&posegauge_evaluator::report::SubtThreshold) -> f64| s.thresholds.iter().map(f).collect();
        Some(Self {
            label: label.to_string(),
            kappa: 10.0,
            x: bands(|b| b.h),
            f_p: bands(|b| b.f_t),
            f_r: bands(|b| b.f_r),
            r_p: s.r_p,
            r_r: s.r_r,
        })
    }

    /// From a saved report: its `robustness` section (`kappa`, `r_p`, `r_r`, `curve.{x, f_p, f_r}`);
    /// an error naming `label` when the report has none or its curve is unusable.
    pub(crate) fn of_saved(label: &str, report: &Report) -> anyhow::Result<Self> {
        if let Some(Robustness::NotComputed(why)) = &report.robustness {
            anyhow::bail!("{label}: robustness was not computed ({}): the report has no robustness curve", why.reason);
        }
        let r = report
            .robustness
            .as_ref()
            .and_then(Robustness::section)
            .with_context(|| format!("{label}: the report has no robustness section (the files had no stamps)"))?;
        let c = &r.curve;
        anyhow::ensure!(
            !c.x.is_empty() && c.x.len() == c.f_p.len() && c.x.len() == c.f_r.len(),
            "{label}: robustness.curve.x, f_p and f_r differ in length or are empty"
        );
        let scalars = [r.kappa, r.r_p, r.r_r];
        for (key, v) in
            [("curve.x", &c.x[..]), ("curve.f_p", &c.f_p), ("curve.f_r", &c.f_r), ("kappa, r_p and r_r", &scalars)]
        {
            anyhow::ensure!(v.iter().all(|x| x.is_finite()), "{label}: robustness.{key} holds a non-finite number");
        }
        Ok(Self::of_report(label, report).expect("a robustness section"))
    }
}

/// Which curves a figure shows.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum CurveKind {
    /// The seed's robustness metric (spline velocities).
    Robustness,
    /// The SubT-MRS released scorer (per-frame RPE).
    SubtScorer,
}

/// All runs' curves: two panels (`R_p`, `R_r`) and one legend beside them.
pub(crate) struct RobustnessFigure {
    pub(crate) runs: Vec<CurveRun>,
    pub(crate) kind: CurveKind,
}

const LEGEND_WIDTH: u32 = 330;
/// Height of a panel's plotting area, px (at every scale).
const PANEL: u32 = 480;
/// Height of the text around a panel (caption, ticks, axis description), px at scale 1.
const PANEL_TEXT: u32 = 200;

impl Figure for RobustnessFigure {
    fn size(&self) -> (u32, u32) {
        // Each legend entry takes two lines; the figure grows when there are many runs.
        let legend = style::px(90) + style::px(56) * self.runs.len() as u32;
        (1500, legend.max(PANEL + style::px(PANEL_TEXT)))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> DrawResult<DB> {
        let title = match self.kind {
            CurveKind::Robustness => {
                "Robustness: F-score of the spline velocity errors against exp(−κτ); area under the curve (AUC) in the legend"
            }
            CurveKind::SubtScorer => {
                "SubT-MRS released scorer: F-score of the per-frame RPE at its ten thresholds exp(−10τ); band areas in the legend"
            }
        };
        let area = root.titled(title, style::title_font_for(title, root.dim_in_pixel().0))?;
        let (w, _) = area.dim_in_pixel();
        // As wide as the longest label needs, within a third of the figure.
        let longest = self.runs.iter().map(|r| style::tick_text_width(&r.label)).max().unwrap_or(0);
        let legend_w = (style::px(LEGEND_WIDTH)).max(longest + style::px(60)).min(w / 3);
        let (panels, legend) = area.split_horizontally(w - legend_w);
        let (_, panel_h) = panels.dim_in_pixel();
        // Square-ish panels at the top; a tall figure (many runs) leaves room below them.
        let panels = panels.split_vertically(panel_h.min(PANEL + style::px(PANEL_TEXT))).0;
        let cells = panels.split_evenly((1, 2));
        let kappa = self.runs[0].kappa;
        let same_kappa = self.runs.iter().all(|r| r.kappa == kappa);
        let (names, units) = match self.kind {
            CurveKind::Robustness => (["R_p: linear velocity", "R_r: angular velocity"], ["m/s", "rad/s"]),
            CurveKind::SubtScorer => (["R_p: RPE translation", "R_r: RPE rotation"], ["m", "rad"]),
        };
        let sides = [
            (names[0], units[0], (|r: &CurveRun| &r.f_p) as fn(&CurveRun) -> &Vec<f64>),
            (names[1], units[1], |r: &CurveRun| &r.f_r),
        ];
        for (cell, (name, unit, f)) in cells.iter().zip(sides) {
            let x_desc = if self.kind == CurveKind::SubtScorer {
                format!("error threshold h = exp(−10·τ) ({unit}), the scorer's τ on top")
            } else if same_kappa {
                format!(
                    "exp(−{}·τ), error threshold τ ({unit}) on top",
                    style::sig(kappa).trim_end_matches('0').trim_end_matches('.')
                )
            } else {
                format!("exp(−κ·τ), τ the error threshold in {unit}")
            };
            let desc_font = style::label_font_for(&x_desc, cell.dim_in_pixel().0.saturating_sub(style::px(116)));
            let mut chart = ChartBuilder::on(cell)
                .caption(name, style::label_font())
                .margin(style::px(12))
                .margin_right(style::px(24))
                .x_label_area_size(style::px(64))
                .y_label_area_size(style::px(80))
                .build_cartesian_2d(0.0..1.0, 0.0..1.1)?;
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .y_desc("F-score")
                .x_labels(((6.0 / style::scale()).round() as usize).clamp(3, 6))
                .y_labels(6)
                .x_label_formatter(&|v| style::tick(*v, 1.0))
                .y_label_formatter(&|v| if *v <= 1.0 + 1e-9 { style::tick(*v, 1.0) } else { String::new() })
                .label_style(style::tick_font())
                .axis_desc_style(desc_font)
                .light_line_style(RGBColor(240, 240, 240))
                .bold_line_style(RGBColor(215, 215, 215))
                .draw()?;
            if same_kappa {
                // τ along the top: where common thresholds fall on the exp(−κτ) axis.
                let (plot_w, _) = chart.plotting_area().dim_in_pixel();
                let mut last: Option<f64> = None;
                for tau in [0.01, 0.02, 0.05, 0.1, 0.2, 0.3] {
                    let x = (-kappa * tau).exp();
                    let text = format!("τ {}", style::tick(tau, 1.0));
                    // Left out where it would overlap the one before (large fonts, close thresholds).
                    let room = last.map_or(f64::INFINITY, |l: f64| (l - x).abs() * plot_w as f64);
                    if !(0.03..=0.97).contains(&x) || room < 1.1 * style::tick_text_width(&text) as f64 {
                        continue;
                    }
                    last = Some(x);
                    style::polyline(chart.plotting_area(), &[(x, 0.0), (x, 1.0)], RGBColor(200, 200, 200), 1, vector)?;
                    chart.draw_series(std::iter::once(Text::new(
                        text,
                        (x, 1.07),
                        style::tick_font().pos(Pos::new(HPos::Center, VPos::Center)),
                    )))?;
                }
            }
            for (k, run) in self.runs.iter().enumerate() {
                let points: Vec<(f64, f64)> = run.x.iter().copied().zip(f(run).iter().copied()).collect();
                style::polyline(chart.plotting_area(), &points, style::run_color(k), 3, vector)?;
            }
        }
        let aucs = self
            .runs
            .iter()
            .map(|r| (r.label.clone(), format!("R_p {}   R_r {}", style::sig(r.r_p), style::sig(r.r_r))));
        style::side_legend(&legend, "run: AUC", aucs)
    }
}
