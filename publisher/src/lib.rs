//! posegauge's pose producer: file replay at real-time pace, synthetic scenarios and the iceoryx2
//! publisher. Filled by the live-pipeline issue; it depends only on `posegauge-shared`.
//!
//! * [`scenario`]: seeded, reproducible synthetic scenarios modelled on SubT-MRS sequences
//!   (ground truth plus a degraded estimate).

pub mod scenario;
