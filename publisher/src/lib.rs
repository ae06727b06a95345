//! posegauge's pose producer: file replay at real-time pace, synthetic scenarios and the iceoryx2
//! publisher. It depends only on `posegauge-shared`, never on the evaluator.
//!
//! * [`scenario`]: seeded, reproducible synthetic scenarios modelled on SubT-MRS sequences
//!   (ground truth plus a degraded estimate);
//! * [`replay`]: both streams in stamp order, paced on an injected clock, over iceoryx2.

pub mod replay;
pub mod scenario;
