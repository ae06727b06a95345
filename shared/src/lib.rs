//! posegauge's vocabulary, shared by the publisher, the evaluator and the CLI.
//!
//! * [`time`]: integer-nanosecond time and exact decimal-seconds parsing;
//! * [`pose`]: `world_from_body` poses with evo-compatible conversions;
//! * [`se3`]: SO(3)/SE(3) exp, log and interpolation;
//! * [`spline`]: the cumulative cubic B-spline on SE(3) of the SubT-MRS seed and its derivatives;
//! * [`trajectory`] and [`formats`]: trajectories and their file readers (TUM, KITTI, EuRoC);
//! * [`bag`]: ROS 2 bags (rosbag2 MCAP) read as trajectories, with a hand-written CDR decoder;
//! * [`input`]: what every reader shares (the row checks, the input bounds, the read errors);
//! * [`wire`]: the shared-memory sample types, service names and QoS (WIRE.md); [`peer`]: the
//!   posegauge services on this host and how one differs from the contract; [`clock`]: injected clocks;
//! * [`timing`]: bounded latency histograms (HdrHistogram), `.hgrm` files and interval logs, used
//!   by the publisher and the evaluator alike.
//!
//! Only [`formats`] and [`bag`] (files), [`wire`] and [`peer`] (iceoryx2), [`clock`] and [`timing`] (its files and log
//! writer thread) touch the operating system; the math modules do no I/O and allocate nothing.

pub mod bag;
pub mod clock;
pub mod formats;
pub mod input;
pub mod pose;
pub mod rng;
pub mod se3;
pub mod spline;
pub mod time;
pub mod timing;
pub mod trajectory;
pub mod wire;

/// The posegauge services on this host, checked against the contract (a part of [`wire`]).
pub use wire::peer;

pub use pose::Pose;
pub use trajectory::{Hint, Trajectory};
