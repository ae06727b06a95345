//! [`BagErrorKind`]: why a ROS 2 bag could not be read as a trajectory, with the lists its
//! messages name (topics, frame pairs) and the CDR decoder's [`CdrError`]. They sit here, under
//! the readers, because [`super::ReadErrorKind::Bag`] carries them and `formats` words some of
//! them (a format or a times file given for a bag).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;

use super::Format;

/// Frame pairs or topics listed in one message.
const MAX_LISTED: usize = 30;

/// The topics of a bag with their types, for messages.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicList(pub BTreeMap<String, BTreeSet<String>>);

impl fmt::Display for TopicList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("none");
        }
        for (k, (topic, types)) in self.0.iter().take(MAX_LISTED).enumerate() {
            let sep = if k == 0 { "" } else { ", " };
            let types: Vec<&str> = types.iter().map(String::as_str).collect();
            write!(f, "{sep}{topic} ({})", types.join(" | "))?;
        }
        if self.0.len() > MAX_LISTED {
            write!(f, " and {} more", self.0.len() - MAX_LISTED)?;
        }
        Ok(())
    }
}

/// Frame pairs seen on a `TFMessage` topic, for messages: `parent -> child` (a `/tf` topic
/// names one as `/tf:parent.child`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FramePairs(pub BTreeSet<(String, String)>);

impl fmt::Display for FramePairs {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("none");
        }
        for (k, (parent, child)) in self.0.iter().take(MAX_LISTED).enumerate() {
            let sep = if k == 0 { "" } else { ", " };
            write!(f, "{sep}{parent} -> {child}")?;
        }
        if self.0.len() > MAX_LISTED {
            write!(f, " and more")?;
        }
        Ok(())
    }
}

/// Why a ROS 2 bag could not be read as a trajectory.
#[derive(Debug, thiserror::Error)]
pub enum BagErrorKind {
    /// The MCAP container is corrupt or cut short (the `mcap` crate's reason).
    #[error("cannot read the MCAP data{context}: {reason}")]
    Mcap {
        /// Where, relative to the topic's messages.
        context: &'static str,
        /// What the MCAP reader said, with a hint.
        reason: String,
    },
    /// A folder that holds sqlite3 storage.
    #[error(
        "this rosbag2 folder uses sqlite3 storage (.db3): only MCAP storage is supported; convert it with `ros2 bag convert -i BAG -o out.yaml`, out.yaml holding `output_bags: [{{uri: BAG_mcap, storage_id: mcap}}]`"
    )]
    Sqlite3,
    /// A folder whose MCAP files are compressed whole (rosbag2 `--compression-mode file`).
    #[error(
        "the bag's files are compressed whole ({name}); decompress them first (`zstd -d`) or re-record with MCAP chunk compression"
    )]
    FileCompressed {
        /// The compressed file's name.
        name: String,
    },
    /// A folder without any `*.mcap` file.
    #[error("is a directory with no .mcap file (expected a trajectory file, or a rosbag2 folder with MCAP storage)")]
    NoMcapFiles,
    /// No topic was given for a bag.
    #[error("is a ROS 2 bag: give --ref-topic/--est-topic; topics: {topics}")]
    TopicRequired {
        /// The topics present.
        topics: TopicList,
    },
    /// A topic was given for a text trajectory file.
    #[error(
        "a topic ({topic}) applies to ROS 2 bags only, and this is a text trajectory file (a bag is a rosbag2 folder or an .mcap file)"
    )]
    TopicForTextFile {
        /// The topic given.
        topic: String,
    },
    /// A text format was forced on a bag.
    #[error(
        "the text format {format} was given, but this is a ROS 2 bag (formats apply to text files; set them per file with --ref-format/--est-format)"
    )]
    FormatForBag {
        /// The format given.
        format: Format,
    },
    /// A KITTI times file was given for a bag.
    #[error("a times file applies to KITTI files only; this is a ROS 2 bag (its messages have stamps)")]
    TimesForBag,
    /// The topic is not in the bag.
    #[error("no such topic in the bag; topics: {topics}")]
    NoTopic {
        /// The topics present.
        topics: TopicList,
    },
    /// The topic's type holds no pose posegauge reads.
    #[error(
        "type {type_name} is not supported (supported: nav_msgs/msg/Odometry, geometry_msgs/msg/PoseStamped, geometry_msgs/msg/PoseWithCovarianceStamped, geometry_msgs/msg/TransformStamped, tf2_msgs/msg/TFMessage as TOPIC:PARENT.CHILD)"
    )]
    UnsupportedType {
        /// The schema name (or `(no schema)`).
        type_name: String,
    },
    /// The channel's messages are not CDR.
    #[error("message encoding {encoding:?} is not supported (expected cdr, as ROS 2 writes)")]
    UnsupportedEncoding {
        /// The channel's message encoding.
        encoding: String,
    },
    /// The topic has no message.
    #[error("the topic has no message")]
    NoMessages,
    /// A `TFMessage` topic was named without the transform to follow.
    #[error(
        "the topic is tf2_msgs/msg/TFMessage: name the transform to follow as TOPIC:PARENT.CHILD (frame pairs on it: {pairs})"
    )]
    FramesRequired {
        /// Frame pairs seen on the topic.
        pairs: FramePairs,
    },
    /// Frames were given for a topic that is not `TFMessage`.
    #[error(":PARENT.CHILD selects a transform of a tf2_msgs/msg/TFMessage topic, and this topic is {type_name}")]
    FramesForNonTf {
        /// The topic's type.
        type_name: String,
    },
    /// `PARENT.CHILD` has no `.` with a frame name on both sides.
    #[error("{spec:?} is not PARENT.CHILD (expected two frame names joined by a '.')")]
    BadFrames {
        /// What followed the last `:`.
        spec: String,
    },
    /// No transform of the topic goes from PARENT to CHILD, for any split of `PARENT.CHILD`.
    #[error("no transform {spec} on the topic (frame pairs on it: {pairs})")]
    NoTransform {
        /// What followed the last `:`.
        spec: String,
        /// Frame pairs seen on the topic.
        pairs: FramePairs,
    },
    /// More than one split of `PARENT.CHILD` matches transforms of the topic.
    #[error("{spec} is ambiguous: it splits into frame pairs {pairs} that are all on the topic")]
    AmbiguousFrames {
        /// What followed the last `:`.
        spec: String,
        /// The splits that match.
        pairs: FramePairs,
    },
    /// The message is not a valid CDR message of its type.
    #[error("not a valid {type_name} message: {error}")]
    Cdr {
        /// The channel's type.
        type_name: &'static str,
        /// Why.
        error: CdrError,
    },
    /// The message is compressed (rosbag2 per-message compression).
    #[error(
        "the message is zstd-compressed (rosbag2 --compression-mode message), which is not supported; convert the bag to MCAP chunk compression with `ros2 bag convert`"
    )]
    MessageCompressed,
    /// A pose value is NaN or infinite.
    #[error("{field} is {value} (expected a finite number)")]
    NonFinite {
        /// The field path, e.g. `pose.pose.position.x`.
        field: String,
        /// The value.
        value: f64,
    },
    /// `header.stamp.nanosec` is not below 1e9.
    #[error("header.stamp.nanosec is {nanosec} (expected below 1000000000)")]
    Nanosec {
        /// The value.
        nanosec: u32,
    },
    /// A log time beyond the range of `i64` nanoseconds (so far beyond `wire::MAX_STAMP_NS`, the
    /// bound the message states: the one every input stamp is held to).
    #[error(
        "log time {log_time_ns} ns is out of range (expected at most {bound}, the bound on every input stamp)",
        bound = super::error::StampBound
    )]
    LogTimeOutOfRange {
        /// The log time.
        log_time_ns: u64,
    },
    /// A message on a channel that no Channel record defined, or conflicting Channel records.
    #[error("{0}")]
    BadChannel(String),
}

/// Why a message is not a valid CDR message of its type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// The message ends before a field does.
    #[error("cut short: {field} needs {needed} bytes at byte {offset}, but the message has {len} bytes")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Byte offset of the field in the message (the header counts).
        offset: usize,
        /// Bytes the field needs.
        needed: usize,
        /// Bytes in the message.
        len: usize,
    },
    /// The encapsulation header names a representation other than plain CDR.
    #[error(
        "unsupported CDR encapsulation {id:#06x} (expected 0x0000 CDR_BE or 0x0001 CDR_LE, the plain CDR that ROS 2 writes)"
    )]
    Encapsulation {
        /// The first two header bytes, big-endian.
        id: u16,
    },
}
