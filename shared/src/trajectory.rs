//! A trajectory as read from a file: poses, optional stamps, and what the reader noticed.

use crate::pose::Pose;

/// Poses of one trajectory in file order, with their stamps (integer nanoseconds) when the format
/// has them, and the 1-based source line (for a ROS 2 bag: message index within the topic) of
/// each pose for messages.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// Stamps in nanoseconds, one per pose; `None` for KITTI files read without a times file.
    pub stamps_ns: Option<Vec<i64>>,
    /// `world_from_body` of each sample.
    pub poses: Vec<Pose>,
    /// 1-based line in the source file of each pose; for a ROS 2 bag, the 1-based index of its
    /// message within the topic (the poses of one `TFMessage` share it).
    pub lines: Vec<u32>,
    /// What the reader counted while reading (warnings that are not errors).
    pub input: InputStats,
}

/// Warnings that a reader counts instead of failing (METRICS.md section 0).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InputStats {
    /// Quaternions whose norm was off 1 by more than [`QUATERNION_NORM_WARN`] (still normalized and used).
    pub quaternion_norm_warnings: u64,
    /// Largest `| |q| − 1 |` seen.
    pub max_quaternion_norm_error: f64,
    /// Pairs of consecutive lines with equal stamps: `(first line, second line)`.
    pub duplicate_stamps: Vec<(u64, u64)>,
    /// The file was sorted by stamp on request (`--sort`) because it was not in order.
    pub sorted: bool,
    /// Things about the file that look like a mistake but are not errors (a header line without
    /// `#`, a delimiter that decided the format, …): they go to the report's `warnings[]` and to
    /// stderr, and never change a number.
    pub hints: Vec<Hint>,
}

/// A likely mistake in the input, with the fix: a `warnings[]` entry of the report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hint {
    /// Stable machine-readable name (`uncommented_header`, `stamps_look_like_nanoseconds`, …):
    /// borrowed where posegauge raises it, owned when read back from a saved report.
    pub code: std::borrow::Cow<'static, str>,
    /// One sentence for a person: what was seen and what to do.
    pub message: String,
}

/// A quaternion norm off 1 by more than this is a warning (real ground truth is off by up to 2e-4).
pub const QUATERNION_NORM_WARN: f64 = 1e-3;
/// A quaternion norm below this is an error: it has no rotation to normalize to.
pub const QUATERNION_NORM_MIN: f64 = 1e-6;
/// Largest `‖RᵀR − I‖_F` a KITTI rotation block may have (real files are orthonormal to ~1e-7).
pub const ROTATION_TOLERANCE: f64 = 1e-2;

impl Trajectory {
    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether the trajectory has no pose.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Positions of every pose.
    pub fn positions(&self) -> impl Iterator<Item = nalgebra::Vector3<f64>> + '_ {
        self.poses.iter().map(|p| p.translation)
    }

    /// Path length in metres: the sum of distances between consecutive positions.
    pub fn path_length_m(&self) -> f64 {
        self.poses.windows(2).map(|w| (w[1].translation - w[0].translation).norm()).sum()
    }

    /// The poses stamped in `[from_ns, to_ns]` (either end open when `None`), with their lines
    /// and the reader's counts; `None` when the trajectory has no stamps.
    pub fn within(&self, from_ns: Option<i64>, to_ns: Option<i64>) -> Option<Trajectory> {
        let stamps = self.stamps_ns.as_ref()?;
        let keep = |t: i64| from_ns.is_none_or(|f| t >= f) && to_ns.is_none_or(|e| t <= e);
        let kept: Vec<usize> = (0..stamps.len()).filter(|&i| keep(stamps[i])).collect();
        Some(Trajectory {
            stamps_ns: Some(kept.iter().map(|&i| stamps[i]).collect()),
            poses: kept.iter().map(|&i| self.poses[i]).collect(),
            lines: kept.iter().map(|&i| self.lines.get(i).copied().unwrap_or(i as u32 + 1)).collect(),
            input: self.input.clone(),
        })
    }
}
