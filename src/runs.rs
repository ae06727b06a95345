//! Many runs against one reference (`posegauge eval --est A --est B …` or `--est FOLDER`): which
//! files are runs, their names, the aggregate over runs (mean and standard deviation, as
//! rpg_trajectory_evaluation reports its ten trials) and the document that holds them all
//! (schema `posegauge.runs/1`).

use posegauge_evaluator::report::Report;
use posegauge_shared::formats::natural_cmp;
use serde::{Deserialize, Deserializer, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Schema name and version of the many-runs document.
pub const RUNS_SCHEMA: &str = "posegauge.runs/1";

/// Extensions of the trajectory files taken from an estimate folder.
const TRAJECTORY_EXTENSIONS: [&str; 5] = ["txt", "csv", "tum", "kitti", "mcap"];

/// Expands every folder among `estimates` into the trajectory files directly inside it (by
/// extension, hidden files and the reference itself left out, in natural order so `estimate2`
/// comes before `estimate10`). Files are kept as given, in the order given.
pub fn expand_estimates(estimates: &[PathBuf], reference: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let reference = std::fs::canonicalize(reference).ok();
    let mut out = Vec::new();
    for path in estimates {
        if !path.is_dir() || is_rosbag2_folder(path) {
            out.push(path.clone());
            continue;
        }
        let listing = |e: std::io::Error| anyhow::anyhow!("{}: cannot list the estimate folder: {e}", path.display());
        let mut files: Vec<PathBuf> = Vec::new();
        for entry in std::fs::read_dir(path).map_err(listing)? {
            let entry = entry.map_err(listing)?;
            let file = entry.path();
            let name = entry.file_name();
            let hidden = name.to_string_lossy().starts_with('.');
            let wanted = file
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| TRAJECTORY_EXTENSIONS.iter().any(|t| t.eq_ignore_ascii_case(e)));
            let is_reference = reference.is_some() && std::fs::canonicalize(&file).ok() == reference;
            if file.is_file() && wanted && !hidden && !is_reference {
                files.push(file);
            }
        }
        if files.is_empty() {
            anyhow::bail!(
                "{}: the estimate folder holds no trajectory file (.{})",
                path.display(),
                TRAJECTORY_EXTENSIONS.join(", .")
            );
        }
        files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
        out.extend(files);
    }
    Ok(out)
}

/// A rosbag2 folder is one estimate, not a folder of estimates.
fn is_rosbag2_folder(path: &Path) -> bool {
    path.join("metadata.yaml").is_file()
}

/// The default `run.sequence`: the reference's parent folder (a rosbag2 folder names itself).
pub fn default_sequence(reference: &Path) -> String {
    if reference.is_dir() {
        return file_name(reference).unwrap_or_else(|| reference.display().to_string());
    }
    let parent = reference.parent().filter(|p| !p.as_os_str().is_empty()).map(Path::to_path_buf);
    let parent = parent.or_else(|| std::env::current_dir().ok());
    parent
        .and_then(|p| std::fs::canonicalize(&p).ok().and_then(|p| file_name(&p)).or_else(|| file_name(&p)))
        .unwrap_or_else(|| {
            reference.file_stem().map_or_else(|| reference.display().to_string(), |s| s.to_string_lossy().into_owned())
        })
}

/// The default `run.method`: the estimate file's stem, or for a file found in an estimate
/// folder given as `--est FOLDER`, the folder's name (its files are trials of one method, as
/// rpg_trajectory_evaluation's `stamped_traj_estimate{0..9}.txt`).
pub fn default_method(estimate: &Path, given: &[PathBuf]) -> String {
    let from_folder = !given.iter().any(|g| g == estimate)
        && estimate.parent().is_some_and(|parent| given.iter().any(|g| g.is_dir() && same_path(g, parent)));
    let name = if from_folder { estimate.parent().and_then(|p| file_name(&canonical(p))) } else { None };
    name.unwrap_or_else(|| {
        estimate.file_stem().map_or_else(|| estimate.display().to_string(), |s| s.to_string_lossy().into_owned())
    })
}

fn canonical(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

fn same_path(a: &Path, b: &Path) -> bool {
    a == b || canonical(a) == canonical(b)
}

fn file_name(path: &Path) -> Option<String> {
    path.file_name().map(|n| n.to_string_lossy().into_owned())
}

/// Short labels for runs, unique within the list: the file stem, or more of the path where
/// stems repeat (`MH_04/estimate0` and `V1_02/estimate0`).
pub fn labels(estimates: &[PathBuf]) -> Vec<String> {
    let components = |p: &Path, n: usize| -> String {
        let mut parts: Vec<String> = p
            .with_extension("")
            .components()
            .rev()
            .take(n)
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        parts.reverse();
        parts.join("/")
    };
    let mut depth = vec![1usize; estimates.len()];
    for _ in 0..16 {
        let names: Vec<String> = estimates.iter().zip(&depth).map(|(p, &n)| components(p, n)).collect();
        let mut changed = false;
        for i in 0..names.len() {
            if names.iter().enumerate().any(|(j, other)| j != i && *other == names[i]) {
                depth[i] += 1;
                changed = true;
            }
        }
        if !changed {
            return names;
        }
    }
    estimates.iter().map(|p| p.display().to_string()).collect()
}

/// Mean, standard deviation (population, `ddof = 0` as numpy's and evo's `std`), min and max of
/// one metric over the runs that have it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OverRuns {
    /// Runs that have the metric.
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl OverRuns {
    /// `None` when no run has the metric.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = mean(values);
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        // Deviations near f64::MAX overflow their squares: scaled first then.
        let var = if var.is_finite() { var } else { values.iter().map(|v| ((v - mean) / n.sqrt()).powi(2)).sum() };
        Some(Self {
            count: values.len(),
            mean,
            std: var.sqrt(),
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// The mean, also for values near `f64::MAX` (whose sum overflows).
pub(crate) fn mean(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let m = values.iter().sum::<f64>() / n;
    if m.is_finite() { m } else { values.iter().map(|v| v / n).sum() }
}

/// A headline metric: its name, its title and its value in a report (`None` when the report has
/// none, e.g. no stamps).
pub type Headline = (&'static str, &'static str, fn(&Report) -> Option<f64>);

/// The scalar metrics a leaderboard or an aggregate uses.
pub const HEADLINE: [Headline; 6] = [
    ("ape_translation_rmse_m", "ATE rmse (m)", |r| r.ape.translation_m.as_ref().map(|s| s.rmse)),
    ("ape_rotation_rmse_deg", "APE rotation rmse (deg)", |r| r.ape.rotation_deg.as_ref().map(|s| s.rmse)),
    ("rpe_translation_rmse_m", "RPE rmse (m)", |r| r.rpe.translation_m.as_ref().map(|s| s.rmse)),
    ("rpe_rotation_rmse_deg", "RPE rotation rmse (deg)", |r| r.rpe.rotation_deg.as_ref().map(|s| s.rmse)),
    ("r_p", "R_p", |r| r.robustness.as_ref().and_then(|r| r.section()).map(|r| r.r_p)),
    ("r_r", "R_r", |r| r.robustness.as_ref().and_then(|r| r.section()).map(|r| r.r_r)),
];

/// A run that produced no report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FailedRun {
    /// The estimate as given.
    pub estimate: String,
    /// Its `run.method`.
    pub method: String,
    /// Its `run.sequence`.
    pub sequence: String,
    /// Why, as the single-run error would say it.
    pub error: String,
}

/// The aggregate over runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Aggregate {
    /// Runs attempted.
    pub runs: usize,
    /// Runs that failed (listed in `failed`); they are not in the statistics.
    pub failed: usize,
    /// The method every run shares, or `null` when they differ.
    pub method: Option<String>,
    /// The sequence every run shares, or `null` when they differ.
    pub sequence: Option<String>,
    /// Each headline metric over the runs that have it (`null` when none has it), by name.
    #[serde(serialize_with = "as_map", deserialize_with = "from_map")]
    pub metrics: Vec<(&'static str, Option<OverRuns>)>,
}

fn as_map<S: serde::Serializer>(metrics: &[(&'static str, Option<OverRuns>)], s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(metrics.iter().map(|(name, value)| (name, value)))
}

/// The inverse of [`as_map`]: every key one of [`HEADLINE`]'s names, in its order.
fn from_map<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(&'static str, Option<OverRuns>)>, D::Error> {
    use serde::de::Error as _;
    let map = serde_json::Map::deserialize(d)?;
    let mut out = Vec::with_capacity(map.len());
    for (key, value) in map {
        let name = HEADLINE
            .iter()
            .map(|(name, _, _)| *name)
            .find(|name| *name == key)
            .ok_or_else(|| D::Error::custom(format_args!("aggregate.metrics has an unknown metric {key:?}")))?;
        out.push((name, Option::<OverRuns>::deserialize(value).map_err(D::Error::custom)?));
    }
    out.sort_by_key(|(name, _)| HEADLINE.iter().position(|(n, _, _)| n == name));
    Ok(out)
}

impl Aggregate {
    /// The aggregate of `reports` plus the `failed` runs.
    pub fn of(reports: &[Report], failed: &[FailedRun]) -> Self {
        let common = |names: Vec<&str>| -> Option<String> {
            let first = *names.first()?;
            names.iter().all(|n| *n == first).then(|| first.to_string())
        };
        let methods = reports.iter().map(|r| r.run.method.as_str()).chain(failed.iter().map(|f| f.method.as_str()));
        let sequences =
            reports.iter().map(|r| r.run.sequence.as_str()).chain(failed.iter().map(|f| f.sequence.as_str()));
        let metrics = HEADLINE
            .iter()
            .map(|&(name, _, value)| {
                let values: Vec<f64> = reports.iter().filter_map(value).collect();
                (name, OverRuns::of(&values))
            })
            .collect();
        Self {
            runs: reports.len() + failed.len(),
            failed: failed.len(),
            method: common(methods.collect()),
            sequence: common(sequences.collect()),
            metrics,
        }
    }

    /// The readable summary: one line per run, then mean ± std.
    pub fn summary(&self, labels: &[String], reports: &[Report], failed: &[FailedRun]) -> String {
        let mut o = String::new();
        let width = labels.iter().map(|l| l.chars().count()).max().unwrap_or(3).max(3);
        let _ = write!(o, "{:<width$}  {:>8}", "run", "matched");
        let shown = [HEADLINE[0], HEADLINE[2], HEADLINE[4], HEADLINE[5]];
        for (_, title, _) in shown {
            let _ = write!(o, "  {title:>12}");
        }
        let _ = writeln!(o);
        let cell = |v: Option<f64>| v.map_or_else(|| format!("{:>12}", "-"), |v| format!("{v:>12.6}"));
        for (label, report) in labels.iter().zip(reports) {
            let _ = write!(o, "{label:<width$}  {:>8}", report.association.matched);
            for (_, _, value) in shown {
                let _ = write!(o, "  {}", cell(value(report)));
            }
            let _ = writeln!(o);
        }
        for f in failed {
            let _ = writeln!(o, "{:<width$}  failed: {}", f.estimate, f.error);
        }
        let _ =
            writeln!(o, "aggregate over {} of {} runs (mean ± std, population):", self.runs - self.failed, self.runs);
        for ((_, title, _), (_, m)) in HEADLINE.iter().zip(&self.metrics) {
            if let Some(m) = m {
                let _ = writeln!(
                    o,
                    "  {title:<24} {:.6} ± {:.6}  (min {:.6}, max {:.6}, {} runs)",
                    m.mean, m.std, m.min, m.max, m.count
                );
            }
        }
        o
    }
}

/// The many-runs document (`--json` with several estimates).
#[derive(Serialize)]
pub struct RunsDocument<'a> {
    /// Always [`RUNS_SCHEMA`].
    pub schema: &'static str,
    /// Over all runs.
    pub aggregate: &'a Aggregate,
    /// One `posegauge.report/1` per run that produced one, in the order of the estimates.
    pub runs: &'a [Report],
    /// The runs that failed.
    pub failed: &'a [FailedRun],
}

/// A many-runs document as read back (`posegauge table`, `posegauge plot`): the owned form of
/// [`RunsDocument`], reading exactly what it writes.
#[derive(Debug, Clone, Deserialize)]
pub struct SavedRuns {
    /// Always [`RUNS_SCHEMA`] (checked; a reader needs nothing else from it).
    #[serde(rename = "schema", deserialize_with = "runs_schema")]
    _schema: posegauge_evaluator::report::Name,
    /// One report per run that produced one.
    pub runs: Vec<Report>,
    /// The runs that failed (checked to be well formed; the figures have no use for them).
    #[serde(rename = "failed")]
    _failed: Vec<FailedRun>,
    /// Over all runs (checked likewise; recomputed from `runs` where needed).
    #[serde(rename = "aggregate")]
    _aggregate: Aggregate,
}

fn runs_schema<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    use serde::de::Error as _;
    let text = String::deserialize(d)?;
    if text == RUNS_SCHEMA {
        Ok(RUNS_SCHEMA)
    } else {
        Err(D::Error::custom(format_args!("schema is {text:?}, not {RUNS_SCHEMA:?}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_grow_until_they_are_unique() {
        let p = |s: &str| PathBuf::from(s);
        let l = labels(&[p("x/MH_04/est0.txt"), p("x/V1_02/est0.txt"), p("x/V1_02/est1.txt")]);
        assert_eq!(l, ["MH_04/est0", "V1_02/est0", "est1"]);
    }

    #[test]
    fn over_runs_is_the_population_statistic() {
        let o = OverRuns::of(&[1.0, 2.0, 3.0, 4.0]).expect("values");
        assert_eq!((o.count, o.mean, o.min, o.max), (4, 2.5, 1.0, 4.0));
        assert!((o.std - 1.25f64.sqrt()).abs() < 1e-15);
        assert!(OverRuns::of(&[]).is_none());
    }
}
