//! `eval --save-errors` and `--save-aligned`: the per-pose values behind a report, and the
//! aligned estimate, written to files (evo's `--save_results` and `--save_as_tum`).

use anyhow::Context as _;
use posegauge_evaluator::align::Alignment;
use posegauge_evaluator::series::{Abscissa, PlotSeries};
use posegauge_shared::Trajectory;
use posegauge_shared::formats::{Format, Written, write_trajectory};
use std::fmt::Write as _;
use std::path::Path;

/// Header of `--save-errors`: one row per APE pose, then one per RPE pair.
pub const ERRORS_HEADER: &str = "metric,start,end,translation_m,rotation_deg";

/// A stamp in seconds written exactly: the nanoseconds as a decimal (`-1.500000000`).
pub fn exact_seconds(ns: i64) -> String {
    let sign = if ns < 0 { "-" } else { "" };
    let abs = ns.unsigned_abs();
    format!("{sign}{}.{:09}", abs / 1_000_000_000, abs % 1_000_000_000)
}

/// A stamp as [`exact_seconds`], or an index.
fn abscissa_text(at: i64, abscissa: Abscissa) -> String {
    match abscissa {
        Abscissa::Index => at.to_string(),
        Abscissa::StampNs => exact_seconds(at),
    }
}

/// The CSV of `--save-errors`: `metric` is `ape` (start = the pose's stamp, end empty) or
/// `rpe` (the pair's two stamps); stamps in seconds with every nanosecond digit, or indices
/// when a file has no stamps (KITTI without a times file). Errors as the shortest text that
/// reads back to the same `f64`.
pub fn errors_csv(series: &PlotSeries) -> String {
    let mut out = String::with_capacity(64 * (series.ape.len() + series.rpe.len()) + 64);
    let _ = writeln!(out, "{ERRORS_HEADER}");
    for s in &series.ape {
        let _ = writeln!(out, "ape,{},,{},{}", abscissa_text(s.at, series.abscissa), s.translation_m, s.rotation_deg);
    }
    for s in &series.rpe {
        let _ = writeln!(
            out,
            "rpe,{},{},{},{}",
            abscissa_text(s.from, series.abscissa),
            abscissa_text(s.at, series.abscissa),
            s.translation_m,
            s.rotation_deg
        );
    }
    out
}

/// Writes [`errors_csv`] to `path`.
pub fn write_errors(path: &Path, series: &PlotSeries) -> anyhow::Result<()> {
    std::fs::write(path, errors_csv(series)).with_context(|| format!("writing the errors to {}", path.display()))
}

/// `--save-aligned`: every estimate pose under the report's APE/RPE alignment, stamped as it was
/// evaluated (`--t-offset` added), in `format`. Says where the KITTI times went, if anywhere.
pub fn write_aligned(
    path: &Path,
    estimate: &Trajectory,
    alignment: &Alignment,
    t_offset_ns: i64,
    format: Format,
) -> anyhow::Result<Written> {
    let aligned = Trajectory {
        stamps_ns: estimate.stamps_ns.as_ref().map(|s| s.iter().map(|&t| t.saturating_add(t_offset_ns)).collect()),
        poses: estimate.poses.iter().map(|p| alignment.apply(p)).collect(),
        lines: estimate.lines.clone(),
        input: Default::default(),
    };
    Ok(write_trajectory(path, &aligned, format)?)
}

/// Where the file of one of several runs goes: `DIR/LABEL_SUFFIX`, the folder created.
pub fn per_run_path(dir: &Path, label: &str, suffix: &str) -> anyhow::Result<std::path::PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating the folder {}", dir.display()))?;
    Ok(dir.join(format!("{label}_{suffix}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_keep_every_nanosecond_and_the_sign() {
        assert_eq!(abscissa_text(1_305_031_102_175_304_000, Abscissa::StampNs), "1305031102.175304000");
        assert_eq!(abscissa_text(-1_500_000_000, Abscissa::StampNs), "-1.500000000");
        assert_eq!(abscissa_text(7, Abscissa::StampNs), "0.000000007");
        assert_eq!(abscissa_text(42, Abscissa::Index), "42");
    }
}
