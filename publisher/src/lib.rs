//! posegauge's pose producer: file replay at real-time pace, synthetic scenarios and the iceoryx2
//! publisher. It depends only on `posegauge-shared`, never on the evaluator.
//!
//! * [`producer`]: one stream of one topic, published to a live evaluator (sequence numbers,
//!   flags, validation, lossy or lossless delivery, end of stream): the one code path behind
//!   `posegauge publish`, the C API and any Rust estimator;
//! * [`ffi`]: the C API of `include/posegauge.h` (`libposegauge_publisher.so` / `.a`);
//! * [`scenario`]: seeded, reproducible synthetic scenarios modelled on SubT-MRS sequences
//!   (ground truth plus a degraded estimate);
//! * [`replay`]: both streams in stamp order, paced on an injected clock, through two producers.

pub mod ffi;
pub mod producer;
pub mod replay;
pub mod scenario;
