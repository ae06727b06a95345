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
    pub lines: Vec<u64>,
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
}

/// A quaternion norm off 1 by more than this is a warning (real ground truth is off by up to 2e-4).
pub const QUATERNION_NORM_WARN: f64 = 1e-3;
/// A quaternion norm below this is an error: it has no rotation to normalize to.
pub const QUATERNION_NORM_MIN: f64 = 1e-6;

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
}
