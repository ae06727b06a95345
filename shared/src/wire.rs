//! What crosses shared memory: the pose sample, the live metrics snapshot, the service names and
//! the one place where every iceoryx2 service of a topic is opened (so that both sides ask for the
//! same QoS: iceoryx2 fixes it at creation and refuses an opener that asks for more).
//!
//! Every wire type is `#[repr(C)]` and made of plain numbers only, so that every bit pattern is a
//! valid value: another process wrote it, and the evaluator validates each field before use.
//! Services of a topic `T`:
//!
//! | service | pattern | payload |
//! |---|---|---|
//! | `posegauge/T/estimate`, `posegauge/T/reference` | publish-subscribe + event | [`PoseSample`] |
//! | `posegauge/T/metrics` | publish-subscribe + event | [`MetricsSnapshot`] |
//! | `posegauge/T/health` | publish-subscribe + event | [`HealthEvent`] |
//!
//! Each service carries the attribute `posegauge.wire_version`; a peer built with another
//! [`WIRE_VERSION`] (or another layout) fails to open it with an error naming both versions.

pub mod peer;

use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::port_factory::{event as event_factory, publish_subscribe as pubsub_factory};
// The bytes of a wire type off shared memory (`posegauge bridge` carries them across hosts):
// zerocopy proves at compile time that every type has no padding and that every bit pattern is a
// value, so reading one from bytes needs no `unsafe`.
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Version of the wire types; bumped whenever a field, its meaning or the layout changes
/// (2: windowed metrics and the health level in [`MetricsSnapshot`], the health service, 8
/// subscribers and 16 nodes per service).
pub const WIRE_VERSION: u32 = 2;
/// `"PGPS"`: marks a [`PoseSample`].
pub const POSE_MAGIC: u32 = 0x5350_4750;
/// `"PGMS"`: marks a [`MetricsSnapshot`].
pub const METRICS_MAGIC: u32 = 0x534D_4750;
/// `"PGHE"`: marks a [`HealthEvent`].
pub const HEALTH_MAGIC: u32 = 0x4548_4750;
/// `"PGLK"`: marks a [`LinkSnapshot`].
pub const LINK_MAGIC: u32 = 0x4B4C_4750;
/// Attribute key carrying the wire version.
pub const VERSION_ATTRIBUTE: &str = "posegauge.wire_version";

/// Subscriber buffer of the pose services, samples: what a briefly stalled evaluator can absorb.
pub const POSE_BUFFER: usize = 1024;
/// Subscriber buffer of the metrics service.
pub const METRICS_BUFFER: usize = 8;
/// Subscriber buffer of the health service: state changes a slow monitor can fall behind by
/// before the oldest are overwritten (it sees the gap in [`HealthEvent::sequence`]).
pub const HEALTH_BUFFER: usize = 64;
/// Subscriber buffer of the link service (latest value, like the metrics).
pub const LINK_BUFFER: usize = 8;
/// Publishers per pose service (the producer, a restarted producer whose dead predecessor is not
/// yet cleaned up, and room for a second source).
pub const MAX_PUBLISHERS: usize = 4;
/// Subscribers per service: the evaluator, a late or restarted one, monitors (`posegauge monitor`,
/// onboard software) and, on `metrics`, each producer from its end of stream until it leaves.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Nodes per service.
pub const MAX_NODES: usize = 16;
/// Notifiers per event service: one per publisher, plus the evaluator's reporter and one spare.
pub const MAX_NOTIFIERS: usize = MAX_PUBLISHERS + 2;
/// Listeners per event service.
pub const MAX_LISTENERS: usize = MAX_SUBSCRIBERS;

/// Largest accepted position component, metres: beyond any Earth-bound frame (UTM northings are
/// below 1e7 m) a coordinate is corrupt, and its square would swamp every sum it enters.
pub const MAX_POSITION_M: f64 = 1e8;
/// Largest accepted |stamp|, nanoseconds (±146 years: leaves room for offsets without overflow).
pub const MAX_STAMP_NS: i64 = 1 << 62;

/// Why the numbers of a pose cannot be used: the evaluator's content checks (WIRE.md §9), in
/// the order it makes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFault {
    /// A NaN or infinity in the position or the quaternion.
    NonFinite,
    /// A position component beyond [`MAX_POSITION_M`] or a stamp beyond [`MAX_STAMP_NS`].
    AbsurdMagnitude,
    /// A quaternion of norm below [`crate::trajectory::QUATERNION_NORM_MIN`].
    ZeroQuaternion,
}

/// Checks the numbers of a pose as the evaluator does; returns the quaternion's norm, scaled so
/// that large components do not overflow to infinity. The one check both the validator and every
/// producer run.
pub fn check_pose(stamp_ns: i64, position: &[f64; 3], orientation_xyzw: &[f64; 4]) -> Result<f64, PoseFault> {
    if !position.iter().chain(orientation_xyzw).all(|v| v.is_finite()) {
        return Err(PoseFault::NonFinite);
    }
    if position.iter().any(|v| v.abs() > MAX_POSITION_M) || stamp_ns.unsigned_abs() > MAX_STAMP_NS as u64 {
        return Err(PoseFault::AbsurdMagnitude);
    }
    let [x, y, z, w] = *orientation_xyzw;
    let scale = x.abs().max(y.abs()).max(z.abs()).max(w.abs());
    let norm = if scale == 0.0 {
        0.0
    } else {
        let (a, b, c, d) = (x / scale, y / scale, z / scale, w / scale);
        scale * (a * a + b * b + c * c + d * d).sqrt()
    };
    if norm < crate::trajectory::QUATERNION_NORM_MIN {
        return Err(PoseFault::ZeroQuaternion);
    }
    Ok(norm)
}

/// Bits of [`PoseSample::flags`].
pub mod flags {
    /// Last sample of the stream: no pose in it, only the final sequence number.
    pub const END_OF_STREAM: u32 = 1 << 0;
    /// The producer restarted or its clock jumped: start a new segment at this sample.
    pub const RESET: u32 = 1 << 1;
    /// `confidence` holds a value.
    pub const HAS_CONFIDENCE: u32 = 1 << 2;
    /// `stamp_ns` is on this host's `CLOCK_MONOTONIC`, comparable with `publish_ns`.
    pub const MONOTONIC_STAMP: u32 = 1 << 3;
    /// With `END_OF_STREAM`: the producer stopped early (SIGINT/SIGTERM), the stream is cut.
    pub const INTERRUPTED: u32 = 1 << 4;
    /// Every bit defined in this version.
    pub const KNOWN: u32 = END_OF_STREAM | RESET | HAS_CONFIDENCE | MONOTONIC_STAMP | INTERRUPTED;
}

/// Bits of [`MetricsSnapshot::flags`].
pub mod metrics_flags {
    /// The evaluator's last snapshot: it wrote its report and stops. It has every end of stream
    /// only when `REFERENCE_ENDED` and `ESTIMATE_ENDED` are set too (an evaluator stopped by a
    /// signal sends `FINAL` without them).
    pub const FINAL: u32 = 1 << 0;
    /// The reference stream ended.
    pub const REFERENCE_ENDED: u32 = 1 << 1;
    /// The estimate stream ended.
    pub const ESTIMATE_ENDED: u32 = 1 << 2;
}

/// Event ids on the pose event services.
pub mod events {
    use super::EventId;
    /// New samples are waiting.
    pub const DATA: EventId = EventId::new(1);
    /// A notifier of the service was dropped (the producer left).
    pub const NOTIFIER_DROPPED: EventId = EventId::new(2);
    /// A notifier's process died.
    pub const NOTIFIER_DEAD: EventId = EventId::new(3);
}

/// One pose of one stream, as the producer publishes it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[repr(C)]
#[type_name("posegauge::PoseSample")]
pub struct PoseSample {
    /// [`POSE_MAGIC`].
    pub magic: u32,
    /// [`WIRE_VERSION`] of the producer.
    pub version: u32,
    /// [`flags`] bits.
    pub flags: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Per-stream sequence number, from 0 without gaps: the evaluator counts losses from gaps.
    pub sequence: u64,
    /// Stamp of the pose on the sensor clock, nanoseconds.
    pub stamp_ns: i64,
    /// `CLOCK_MONOTONIC` when the producer sent it, nanoseconds (latency).
    pub publish_ns: i64,
    /// Position `p` of `world_from_body`, metres.
    pub position: [f64; 3],
    /// Orientation of `world_from_body`, quaternion `x y z w`.
    pub orientation_xyzw: [f64; 4],
    /// Estimator confidence, when `HAS_CONFIDENCE` is set.
    pub confidence: f64,
}

impl PoseSample {
    /// A pose sample of this wire version.
    pub fn new(sequence: u64, stamp_ns: i64, position: [f64; 3], orientation_xyzw: [f64; 4]) -> Self {
        Self {
            magic: POSE_MAGIC,
            version: WIRE_VERSION,
            flags: 0,
            reserved: 0,
            sequence,
            stamp_ns,
            publish_ns: 0,
            position,
            orientation_xyzw,
            confidence: f64::NAN,
        }
    }

    /// The end-of-stream marker with the next sequence number.
    pub fn end_of_stream(sequence: u64) -> Self {
        Self { flags: flags::END_OF_STREAM, ..Self::new(sequence, 0, [0.0; 3], [0.0, 0.0, 0.0, 1.0]) }
    }
}

/// The evaluator's live results, published on `posegauge/T/metrics` for onboard monitors.
/// Unknown values are NaN (floats) or zero (counts).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[repr(C)]
#[type_name("posegauge::MetricsSnapshot")]
pub struct MetricsSnapshot {
    /// [`METRICS_MAGIC`].
    pub magic: u32,
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// [`metrics_flags`] bits.
    pub flags: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Snapshot counter.
    pub sequence: u64,
    /// Estimate samples received.
    pub estimate_received: u64,
    /// Reference samples received.
    pub reference_received: u64,
    /// Estimate samples lost (sequence gaps, before the evaluator joined included).
    pub estimate_lost: u64,
    /// Reference samples lost.
    pub reference_lost: u64,
    /// Samples rejected by validation, both streams.
    pub rejected: u64,
    /// Matched pairs.
    pub matched: u64,
    /// `|G|` of the robustness metric.
    pub reference_knots: u64,
    /// `|E|` of the robustness metric.
    pub matched_knots: u64,
    /// Stamp of the newest estimate sample, nanoseconds.
    pub last_estimate_stamp_ns: i64,
    /// ATE RMSE under the current alignment, metres.
    pub ate_rmse_m: f64,
    /// RPE translation RMSE, metres.
    pub rpe_translation_rmse_m: f64,
    /// RPE rotation RMSE, degrees.
    pub rpe_rotation_rmse_deg: f64,
    /// `R_p`.
    pub r_p: f64,
    /// `R_r`.
    pub r_r: f64,
    /// Transport latency median, nanoseconds (−1 when unknown).
    pub latency_p50_ns: i64,
    /// Transport latency 99th percentile, nanoseconds (−1 when unknown).
    pub latency_p99_ns: i64,
    /// Length of the window of the `win_*` values, nanoseconds of stream time.
    pub window_ns: i64,
    /// Windowed drift rate: RMSE over the window of the drift pairs' translation error per
    /// second (pairs 0.5 s apart; WIRE.md, rule `drift_translation`), m/s.
    pub win_drift_translation_m_per_s: f64,
    /// Windowed drift rate of the rotation, the same way, degrees/s.
    pub win_drift_rotation_deg_per_s: f64,
    /// Median of the window's knot linear-velocity errors `|v_est − v_ref|`, m/s.
    pub win_velocity_error_median_m_per_s: f64,
    /// Median of the window's knot angular-velocity errors, degrees/s.
    pub win_angular_velocity_error_median_deg_per_s: f64,
    /// `R_p` over the window's knots.
    pub win_r_p: f64,
    /// `R_r` over the window's knots.
    pub win_r_r: f64,
    /// Estimate samples per second of stream time over the window, Hz.
    pub win_estimate_rate_hz: f64,
    /// Longest gap between consecutive estimate stamps in the window, seconds.
    pub win_longest_estimate_gap_s: f64,
    /// Transport latency 99th percentile over the window, nanoseconds (−1 when unknown).
    pub win_latency_p99_ns: i64,
    /// Confidence of the newest estimate that carried one (NaN: none sent).
    pub confidence_last: f64,
    /// Lowest confidence in the window (NaN: none sent).
    pub win_confidence_min: f64,
    /// Highest [`health_levels`] value of the rules now active.
    pub health_level: u32,
    /// Bit `r` set: rule `r` ([`health_rules`]) is active (WARN or ERROR).
    pub health_active: u32,
}

impl Default for MetricsSnapshot {
    fn default() -> Self {
        Self {
            magic: METRICS_MAGIC,
            version: WIRE_VERSION,
            flags: 0,
            reserved: 0,
            sequence: 0,
            estimate_received: 0,
            reference_received: 0,
            estimate_lost: 0,
            reference_lost: 0,
            rejected: 0,
            matched: 0,
            reference_knots: 0,
            matched_knots: 0,
            last_estimate_stamp_ns: 0,
            ate_rmse_m: f64::NAN,
            rpe_translation_rmse_m: f64::NAN,
            rpe_rotation_rmse_deg: f64::NAN,
            r_p: f64::NAN,
            r_r: f64::NAN,
            latency_p50_ns: -1,
            latency_p99_ns: -1,
            window_ns: 0,
            win_drift_translation_m_per_s: f64::NAN,
            win_drift_rotation_deg_per_s: f64::NAN,
            win_velocity_error_median_m_per_s: f64::NAN,
            win_angular_velocity_error_median_deg_per_s: f64::NAN,
            win_r_p: f64::NAN,
            win_r_r: f64::NAN,
            win_estimate_rate_hz: f64::NAN,
            win_longest_estimate_gap_s: f64::NAN,
            win_latency_p99_ns: -1,
            confidence_last: f64::NAN,
            win_confidence_min: f64::NAN,
            health_level: health_levels::OK,
            health_active: 0,
        }
    }
}

/// Levels of a health rule ([`HealthEvent::level`], [`MetricsSnapshot::health_level`]).
pub mod health_levels {
    /// Within bounds.
    pub const OK: u32 = 0;
    /// Beyond the warning threshold for the hold time.
    pub const WARN: u32 = 1;
    /// Beyond the error threshold for the hold time.
    pub const ERROR: u32 = 2;

    /// `ok`, `warn` or `error` (`unknown` for another value).
    pub fn name(level: u32) -> &'static str {
        match level {
            OK => "ok",
            WARN => "warn",
            ERROR => "error",
            _ => "unknown",
        }
    }
}

/// Ids of the health rules ([`HealthEvent::rule`], bits of [`MetricsSnapshot::health_active`]).
pub mod health_rules {
    /// No estimate while stream time goes on.
    pub const ESTIMATE_DROPOUT: u32 = 0;
    /// Estimate rate below the expected rate.
    pub const ESTIMATE_RATE: u32 = 1;
    /// Estimate stamps going backwards.
    pub const STAMP_BACKWARDS: u32 = 2;
    /// Estimate stamps ahead of stream time (the reference, or `CLOCK_MONOTONIC`).
    pub const STAMP_FUTURE: u32 = 3;
    /// A one-step position jump of the estimate.
    pub const POSITION_JUMP: u32 = 4;
    /// A one-step attitude jump of the estimate.
    pub const ATTITUDE_JUMP: u32 = 5;
    /// Estimated speed beyond the limit.
    pub const SPEED: u32 = 6;
    /// Estimated angular rate beyond the limit.
    pub const ANGULAR_RATE: u32 = 7;
    /// Estimated acceleration beyond the limit.
    pub const ACCELERATION: u32 = 8;
    /// Transport latency beyond the bound.
    pub const LATENCY: u32 = 9;
    /// The estimator's confidence below the bound.
    pub const CONFIDENCE: u32 = 10;
    /// Translation drift rate over the last 0.5 s beyond the bound (needs a reference).
    pub const DRIFT_TRANSLATION: u32 = 11;
    /// Rotation drift rate over the last 0.5 s beyond the bound (needs a reference).
    pub const DRIFT_ROTATION: u32 = 12;
    /// Median knot velocity error of the last second beyond the bound (needs a reference).
    pub const VELOCITY_ERROR: u32 = 13;
    /// Every rule's name, by id.
    pub const NAMES: [&str; 14] = [
        "estimate_dropout",
        "estimate_rate",
        "stamp_backwards",
        "stamp_future",
        "position_jump",
        "attitude_jump",
        "speed",
        "angular_rate",
        "acceleration",
        "latency",
        "confidence",
        "drift_translation",
        "drift_rotation",
        "velocity_error",
    ];

    /// The rule's name (`unknown` for another id).
    pub fn name(rule: u32) -> &'static str {
        NAMES.get(rule as usize).copied().unwrap_or("unknown")
    }
}

/// One change of a health rule's level, published on `posegauge/T/health` by the evaluator.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[repr(C)]
#[type_name("posegauge::HealthEvent")]
pub struct HealthEvent {
    /// [`HEALTH_MAGIC`].
    pub magic: u32,
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// [`health_rules`] id.
    pub rule: u32,
    /// The new [`health_levels`] value.
    pub level: u32,
    /// The level before this change.
    pub previous_level: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Event counter of this evaluator, from 0: a gap means a slow reader lost events.
    pub sequence: u64,
    /// Stream time at which the evaluator decided, nanoseconds on the sensor clock.
    pub stamp_ns: i64,
    /// Stream time at which the rule left OK for this episode (equal to `stamp_ns` when raised).
    pub raised_ns: i64,
    /// The measured value behind the decision (unit of the rule: WIRE.md).
    pub value: f64,
    /// The threshold of the higher of the two levels of the change.
    pub threshold: f64,
}

impl HealthEvent {
    /// An event of this wire version.
    pub fn new(rule: u32, level: u32, previous_level: u32, sequence: u64) -> Self {
        Self {
            magic: HEALTH_MAGIC,
            version: WIRE_VERSION,
            rule,
            level,
            previous_level,
            reserved: 0,
            sequence,
            stamp_ns: 0,
            raised_ns: 0,
            value: f64::NAN,
            threshold: f64::NAN,
        }
    }
}

/// What a station's `posegauge bridge import` measured of the link from a robot, published on
/// `posegauge/T/link` (latest value) for the evaluator's report (`timing.link`). The latency runs
/// from the robot bridge's send to the import's receive, the robot's clock carried over to this
/// host by round trips (WIRE.md §14); every value is HdrHistogram's. A percentile is `u64::MAX`
/// and `mean_ns` NaN before the first value.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[repr(C)]
#[type_name("posegauge::LinkSnapshot")]
pub struct LinkSnapshot {
    /// [`LINK_MAGIC`].
    pub magic: u32,
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Reserved, zero.
    pub flags: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Median link latency, ns.
    pub p50_ns: u64,
    /// 90th percentile, ns.
    pub p90_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// 99.9th percentile, ns.
    pub p999_ns: u64,
    /// Largest, ns.
    pub max_ns: u64,
    /// Mean, ns.
    pub mean_ns: f64,
    /// Samples measured.
    pub count: u64,
    /// Samples not measured (no clock estimate yet, or no send time).
    pub skipped: u64,
    /// Values above the histogram's range, recorded as its highest.
    pub saturated: u64,
    /// The shortest clock round trip of the estimate, ns (-1: none yet): every latency is within
    /// half of it.
    pub clock_rtt_ns: i64,
    /// Bytes off the link that were not a sample of this version (dropped by the import).
    pub rejected: u64,
    /// Samples the import dropped on a full queue (lossy; the evaluator sees them as gaps).
    pub dropped: u64,
}

impl Default for LinkSnapshot {
    fn default() -> Self {
        Self {
            magic: LINK_MAGIC,
            version: WIRE_VERSION,
            flags: 0,
            reserved: 0,
            p50_ns: u64::MAX,
            p90_ns: u64::MAX,
            p99_ns: u64::MAX,
            p999_ns: u64::MAX,
            max_ns: u64::MAX,
            mean_ns: f64::NAN,
            count: 0,
            skipped: 0,
            saturated: 0,
            clock_rtt_ns: -1,
            rejected: 0,
            dropped: 0,
        }
    }
}

/// Which pose stream of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// The pose estimate under test.
    Estimate,
    /// The reference (ground truth).
    Reference,
}

impl Stream {
    /// Both streams.
    pub const BOTH: [Stream; 2] = [Stream::Reference, Stream::Estimate];

    /// Last element of the service name.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Estimate => "estimate",
            Stream::Reference => "reference",
        }
    }
}

/// Why a topic name or a service cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// The topic name is not usable.
    #[error("invalid topic {topic:?}: {why}")]
    InvalidTopic {
        /// The topic given.
        topic: String,
        /// What is wrong.
        why: &'static str,
    },
    /// The service exists with another wire version, layout or QoS than this build's.
    #[error("{0}")]
    Incompatible(Box<Incompatibility>),
    /// Any other iceoryx2 failure.
    #[error("{what} {service}: {detail}")]
    Ipc {
        /// What was attempted.
        what: &'static str,
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
}

/// Longest topic name: the longest service name (`posegauge/T/reference`) stays within
/// iceoryx2's 255 bytes.
pub const MAX_TOPIC_LEN: usize = 255 - "posegauge//reference".len();
const _: () = assert!(MAX_TOPIC_LEN == 235, "the InvalidTopic message names 235");

/// Checks a topic name: 1 to [`MAX_TOPIC_LEN`] ASCII letters, digits, `_`, `-` or `.`.
pub fn validate_topic(topic: &str) -> Result<(), WireError> {
    let invalid = |why| WireError::InvalidTopic { topic: topic.to_string(), why };
    if topic.is_empty() {
        return Err(invalid("it is empty"));
    }
    if topic.len() > MAX_TOPIC_LEN {
        return Err(invalid("it is longer than 235 bytes (MAX_TOPIC_LEN)"));
    }
    if !topic.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.')) {
        return Err(invalid("use only ASCII letters, digits, '_', '-' and '.'"));
    }
    Ok(())
}

/// `posegauge/<topic>/<leaf>`.
pub fn service_name(topic: &str, leaf: &str) -> String {
    format!("posegauge/{topic}/{leaf}")
}

/// The publish-subscribe and event services of one stream (or of the metrics) of a topic.
pub struct Channel<T: core::fmt::Debug + ZeroCopySend + 'static> {
    /// Service name.
    pub name: String,
    /// Publish-subscribe port factory.
    pub pubsub: pubsub_factory::PortFactory<ipc::Service, T, ()>,
    /// Event port factory (same name).
    pub event: event_factory::PortFactory<ipc::Service>,
}

/// An iceoryx2 failure on `service`, as [`WireError::Ipc`] (also for the ports other crates open).
pub fn ipc_error(what: &'static str, service: &str, e: impl core::fmt::Debug) -> WireError {
    WireError::Ipc { what, service: service.to_string(), detail: format!("{e:?}") }
}

fn version_verifier(service: &str) -> Result<AttributeVerifier, WireError> {
    let key = AttributeKey::try_from(VERSION_ATTRIBUTE).map_err(|e| ipc_error("attribute key for", service, e))?;
    let value = AttributeValue::try_from(WIRE_VERSION.to_string().as_str())
        .map_err(|e| ipc_error("attribute value for", service, e))?;
    AttributeVerifier::new().require(&key, &value).map_err(|e| ipc_error("attribute for", service, e))
}

/// How an existing service differs from this build's contract, for [`WireError::Incompatible`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Incompatibility {
    /// Service name.
    pub service: String,
    /// Its topic.
    pub topic: String,
    /// The service's version (`unknown` when not readable).
    pub peer: String,
    /// The service's payload size (`?` when not readable).
    pub peer_size: String,
    /// Ours.
    pub ours: u32,
    /// Our payload size.
    pub our_size: usize,
    /// What differs (empty when the service could not be read).
    pub differences: Vec<crate::peer::Difference>,
}

impl core::fmt::Display for Incompatibility {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "service {} speaks posegauge wire version {} ({} B samples); this build speaks version {} ({} B):",
            self.service, self.peer, self.peer_size, self.ours, self.our_size
        )?;
        for d in &self.differences {
            write!(f, "\n  - {d}")?;
        }
        for a in crate::peer::advice(&self.differences) {
            write!(f, "\n  fix: {a}")?;
        }
        write!(f, "\n  (`posegauge doctor --topic {}` lists every service of the topic and its processes)", self.topic)
    }
}

/// The refusal of an opener, explained from the existing service's settings.
fn incompatible<T>(name: &str, service: &ServiceName, pattern: MessagingPattern) -> WireError {
    let topic = name.strip_prefix("posegauge/").and_then(|s| s.rsplit_once('/')).map_or(name, |(t, _)| t);
    let info = crate::peer::inspect(service, pattern);
    // The version and size come from the publish-subscribe half, whichever half was refused.
    let pubsub = match &info {
        Some(i) if matches!(i.pattern, crate::peer::Pattern::PubSub(_)) => info.clone(),
        _ => crate::peer::inspect(service, MessagingPattern::PublishSubscribe),
    };
    let peer = pubsub.as_ref().and_then(|i| i.version.clone()).unwrap_or_else(|| "unknown".into());
    let peer_size = match pubsub.as_ref().map(|i| &i.pattern) {
        Some(crate::peer::Pattern::PubSub(p)) => p.size.to_string(),
        _ => "?".into(),
    };
    WireError::Incompatible(Box::new(Incompatibility {
        service: name.to_string(),
        topic: topic.to_string(),
        peer,
        peer_size,
        ours: WIRE_VERSION,
        our_size: core::mem::size_of::<T>(),
        differences: info.map(|i| i.differences()).unwrap_or_default(),
    }))
}

/// Delivery when a subscriber's buffer is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Overflow {
    /// Nothing is overwritten: the publisher blocks or drops (its backpressure strategy), and
    /// the evaluator counts gaps. For poses.
    Off,
    /// The oldest sample is overwritten: latest-value semantics, so a monitor that reads slowly
    /// (or not at all) can never block the evaluator. For metrics snapshots.
    OverwriteOldest,
}

fn open_channel<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: String,
    buffer: usize,
    overflow: Overflow,
) -> Result<Channel<T>, WireError> {
    let service: ServiceName = name.as_str().try_into().map_err(|e| ipc_error("service name", &name, e))?;
    let verifier = version_verifier(&name)?;
    let pubsub = node
        .service_builder(&service)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(buffer)
        .history_size(0)
        // Poses: publishers discard on a full buffer (DiscardData) and a lossless producer re-sends;
        // both need overflow off, and the evaluator counts every gap.
        .enable_safe_overflow(overflow == Overflow::OverwriteOldest)
        .open_or_create_with_attributes(&verifier)
        .map_err(|e| {
            use iceoryx2::service::builder::publish_subscribe::{
                PublishSubscribeOpenError as O, PublishSubscribeOpenOrCreateError as E,
            };
            match e {
                E::PublishSubscribeOpenError(
                    O::IncompatibleTypes
                    | O::IncompatibleAttributes
                    | O::DoesNotSupportRequestedMinBufferSize
                    | O::DoesNotSupportRequestedMinHistorySize
                    | O::DoesNotSupportRequestedAmountOfPublishers
                    | O::DoesNotSupportRequestedAmountOfSubscribers
                    | O::DoesNotSupportRequestedAmountOfNodes
                    | O::IncompatibleOverflowBehavior,
                ) => incompatible::<T>(&name, &service, MessagingPattern::PublishSubscribe),
                other => ipc_error("cannot open the publish-subscribe service", &name, other),
            }
        })?;
    let event = node
        .service_builder(&service)
        .event()
        .max_notifiers(MAX_NOTIFIERS)
        .max_listeners(MAX_LISTENERS)
        .max_nodes(MAX_NODES)
        .notifier_dropped_event(events::NOTIFIER_DROPPED)
        .notifier_dead_event(events::NOTIFIER_DEAD)
        .open_or_create_with_attributes(&verifier)
        .map_err(|e| {
            use iceoryx2::service::builder::event::{EventOpenError as O, EventOpenOrCreateError as E};
            match e {
                E::EventOpenError(
                    O::IncompatibleAttributes
                    | O::IncompatibleNotifierDroppedEvent
                    | O::IncompatibleNotifierDeadEvent
                    | O::IncompatibleNotifierCreatedEvent
                    | O::IncompatibleDeadline
                    | O::DoesNotSupportRequestedAmountOfNotifiers
                    | O::DoesNotSupportRequestedAmountOfListeners
                    | O::DoesNotSupportRequestedAmountOfNodes,
                ) => incompatible::<T>(&name, &service, MessagingPattern::Event),
                other => ipc_error("cannot open the event service", &name, other),
            }
        })?;
    Ok(Channel { name, pubsub, event })
}

/// Opens (or creates) the pose services of `stream` on `topic`.
pub fn pose_channel(node: &Node<ipc::Service>, topic: &str, stream: Stream) -> Result<Channel<PoseSample>, WireError> {
    validate_topic(topic)?;
    open_channel(node, service_name(topic, stream.name()), POSE_BUFFER, Overflow::Off)
}

/// Opens (or creates) the health services of `topic`.
pub fn health_channel(node: &Node<ipc::Service>, topic: &str) -> Result<Channel<HealthEvent>, WireError> {
    validate_topic(topic)?;
    open_channel(node, service_name(topic, "health"), HEALTH_BUFFER, Overflow::OverwriteOldest)
}

/// Opens (or creates) the link services of `topic` (the bridge import publishes them).
pub fn link_channel(node: &Node<ipc::Service>, topic: &str) -> Result<Channel<LinkSnapshot>, WireError> {
    validate_topic(topic)?;
    open_channel(node, service_name(topic, "link"), LINK_BUFFER, Overflow::OverwriteOldest)
}

/// Opens the link services of `topic` when a bridge import created them; `Ok(None)` otherwise
/// (an evaluator on a host without a bridge creates nothing it does not use).
pub fn open_link_channel(node: &Node<ipc::Service>, topic: &str) -> Result<Option<Channel<LinkSnapshot>>, WireError> {
    validate_topic(topic)?;
    let name = service_name(topic, "link");
    let service: ServiceName = name.as_str().try_into().map_err(|e| ipc_error("service name", &name, e))?;
    match node.service_builder(&service).publish_subscribe::<LinkSnapshot>().open() {
        Ok(_) => link_channel(node, topic).map(Some),
        Err(_) => Ok(None),
    }
}

/// Opens (or creates) the metrics services of `topic`.
pub fn metrics_channel(node: &Node<ipc::Service>, topic: &str) -> Result<Channel<MetricsSnapshot>, WireError> {
    validate_topic(topic)?;
    open_channel(node, service_name(topic, "metrics"), METRICS_BUFFER, Overflow::OverwriteOldest)
}

/// Creates a node named `name`, with iceoryx2's logging quietened to errors unless `IOX2_LOG_LEVEL`
/// says otherwise, and with SIGINT/SIGTERM caught so that waits return and ports are released.
pub fn create_node(name: &str) -> Result<Node<ipc::Service>, WireError> {
    create_node_with(name, SignalHandlingMode::HandleTerminationRequests)
}

/// [`create_node`] with a chosen signal handling: a library inside another program's process
/// (the C API) leaves that program's signals alone.
pub fn create_node_with(name: &str, signals: SignalHandlingMode) -> Result<Node<ipc::Service>, WireError> {
    set_log_level_from_env_or(LogLevel::Error);
    let node_name = NodeName::new(name).map_err(|e| ipc_error("node name", name, e))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(signals)
        .create::<ipc::Service>()
        .map_err(|e| ipc_error("cannot create the node", name, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_validated_before_they_become_service_names() {
        assert!(validate_topic("robot_1.slam-a").is_ok());
        assert!(validate_topic("").is_err());
        assert!(validate_topic("a/b").is_err());
        assert!(validate_topic("ümlaut").is_err());
        assert!(validate_topic(&"x".repeat(MAX_TOPIC_LEN)).is_ok());
        assert!(validate_topic(&"x".repeat(MAX_TOPIC_LEN + 1)).is_err());
        assert!(service_name(&"x".repeat(MAX_TOPIC_LEN), "reference").len() <= 255);
    }

    #[test]
    fn wire_types_have_a_fixed_layout() {
        assert_eq!(core::mem::size_of::<PoseSample>(), 104);
        assert_eq!(core::mem::align_of::<PoseSample>(), 8);
        assert_eq!(core::mem::size_of::<MetricsSnapshot>(), 256);
        assert_eq!(core::mem::size_of::<HealthEvent>(), 64);
        assert_eq!(core::mem::size_of::<LinkSnapshot>(), 112);
        assert_eq!(health_rules::NAMES.len(), health_rules::VELOCITY_ERROR as usize + 1);
    }
}
