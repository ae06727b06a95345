//! posegauge's vocabulary, shared by the publisher, the evaluator and the CLI.
//!
//! * [`time`]: integer-nanosecond time and exact decimal-seconds parsing;
//! * [`pose`]: `world_from_body` poses with evo-compatible conversions;
//! * [`se3`]: SO(3)/SE(3) exp, log and interpolation;
//! * [`spline`]: the cumulative cubic B-spline on SE(3) of the SubT-MRS seed and its derivatives;
//! * [`trajectory`] and [`formats`]: trajectories and their file readers (TUM, KITTI, EuRoC).
//!
//! Nothing here does I/O except [`formats`]; the math modules allocate nothing.

pub mod formats;
pub mod pose;
pub mod se3;
pub mod spline;
pub mod time;
pub mod trajectory;

pub use pose::Pose;
pub use trajectory::Trajectory;
