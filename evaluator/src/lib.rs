//! posegauge's evaluation engine: time association, alignment, APE/RPE as evo computes them,
//! KITTI and rpg drift, the SubT-MRS robustness metric, motion statistics, and the report.
//!
//! Data path: two [`posegauge_shared::Trajectory`] → [`associate`] (matched pairs) →
//! [`align`] (Umeyama from sufficient statistics) → [`relative`] (APE/RPE errors) and
//! [`drift`] → [`stats`]; in parallel, each trajectory → [`robustness`] (knots → spline window →
//! accumulator). [`eval::evaluate`] runs the whole batch into a [`report::Report`] ([`eval::evaluate_with_series`]
//! also keeps the per-sample values for the figures, [`series`]);
//! [`stream::StreamEngine`] computes the same metrics one sample at a time in bounded memory
//! (the live evaluator), into the same report with its `stream` section; [`live`] runs it on
//! iceoryx2 subscribers and [`timing`] records where every microsecond goes (the `timing` section).

pub mod align;
pub mod associate;
pub mod drift;
pub mod error;
pub mod eval;
pub mod health;
pub mod live;
pub mod names;
pub mod offset;
pub mod options;
pub mod poses;
pub mod relative;
pub mod report;
mod ring;
pub mod robustness;
pub mod series;
mod stages;
pub mod stats;
pub mod stream;
pub mod subt;
pub mod timing;
pub mod validate;
