//! ROS 2 bags (rosbag2 with MCAP storage, its default) read as trajectories, without ROS.
//!
//! A bag is either one `.mcap` file or a rosbag2 folder. Detection is by content: a folder is a
//! folder, and a file is MCAP when it starts with the magic bytes `\x89MCAP0\r\n`
//! ([`MCAP_MAGIC`]); anything else is a text trajectory ([`crate::formats`]). In a folder every
//! `*.mcap` file is read, in natural name order (digit runs compared as numbers, so `bag_2.mcap`
//! comes before `bag_10.mcap`: the order rosbag2 writes a split bag in). `metadata.yaml` is not
//! parsed. A folder of sqlite3 storage (`*.db3`) is refused with how to convert it.
//!
//! The MCAP container (chunks, zstd or lz4 compression, chunk CRCs) is Foxglove's `mcap` crate;
//! the messages are decoded here ([`cdr`]) for five types: `nav_msgs/msg/Odometry` (`pose.pose`),
//! `geometry_msgs/msg/PoseStamped` (`pose`), `geometry_msgs/msg/PoseWithCovarianceStamped`
//! (`pose.pose`), `geometry_msgs/msg/TransformStamped` (`transform`) and `tf2_msgs/msg/TFMessage`.
//! The type comes from the channel's schema name, `pkg/msg/Type` or `pkg/Type`.
//!
//! **Topics.** [`read_bag`] reads one topic, every channel of that name, in file order. A
//! `TFMessage` topic carries many transforms, so it is named with the transform to follow:
//! `/tf:PARENT.CHILD`. The topic is what comes before the **last** `:` (ROS 2 names cannot hold
//! a `:`); `PARENT.CHILD` is split at a `.` into `header.frame_id` and `child_frame_id`, compared
//! exactly. Frame names may themselves hold `.` or `/`, so every `.` is tried: the split that
//! matches a transform in the bag is taken, and when more than one does the read fails as
//! ambiguous, naming them. Every matching transform is a pose (several in one message share its
//! index).
//!
//! **Stamps** are `header.stamp` (`sec` and `nanosec` to integer nanoseconds exactly, `nanosec`
//! below 1e9) or, with [`BagStamps::Log`], the MCAP log time of the message.
//!
//! **Input rules.** A bag is untrusted input: nothing here panics on it. The rules are those of
//! the text readers (METRICS.md section 0, shared code in [`crate::formats`]): non-finite values
//! and quaternions of norm below 1e-6 are errors, other quaternions are normalized (norms off by
//! more than 1e-3 counted), stamps must not decrease unless sorting is asked for, equal stamps
//! are recorded. A message that is cut short or corrupt rejects the bag, as a bad line rejects a
//! text file. [`crate::Trajectory::lines`] holds the 1-based message index within the topic,
//! and errors read `bag.mcap: topic /odom message 17 (log time 12.5 s): ...`.
//!
//! The whole file is read in one pass; messages of other topics are skipped without being copied.
//! Memory beyond the trajectory is bounded by one chunk as stored plus, when compressed, as
//! decompressed: no record is read that is longer than the file or than [`RECORD_LENGTH_LIMIT`],
//! a declared decompressed size is believed up to 1024 times the compressed one (at least
//! 16 MiB), and names kept for messages are cut to 256 bytes.

pub mod cdr;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use nalgebra::Vector3;

use self::cdr::{CdrError, PoseType, StampedPose};
use crate::formats::{
    Format, ReadError, ReadErrorKind, RowKind, TrajectoryBuilder, finish_stamps, natural_cmp, unit_quaternion_pose,
};
use crate::time::NANOS_PER_SEC;
use crate::trajectory::Trajectory;

/// The 8 bytes every MCAP file starts with.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Largest MCAP record, or compressed chunk, read (256 MiB): a corrupt length cannot make the
/// reader allocate more. rosbag2 writes chunks of about 1 MiB.
pub const RECORD_LENGTH_LIMIT: usize = 256 << 20;

/// Frame pairs remembered for error messages (a bound on memory for hostile `/tf` topics).
const MAX_FRAME_PAIRS: usize = 256;
/// Longest topic, type or frame name kept for messages (longer ones are cut, marked `…`): the
/// names come from the file, and a compressed chunk can hold megabytes of them.
const MAX_NAME_BYTES: usize = 256;
/// Largest ratio of a chunk's declared uncompressed size to its compressed size that is believed
/// (above a 16 MiB floor): rosbag2's pose topics compress by far less, and a corrupt size must not
/// make a tiny file allocate [`RECORD_LENGTH_LIMIT`].
const MAX_COMPRESSION_RATIO: usize = 1024;
/// Frame pairs or topics listed in one message.
const MAX_LISTED: usize = 30;

/// Which stamp a pose read from a bag gets.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum BagStamps {
    /// `header.stamp` of the message (of the transform, for `TFMessage`): sensor time.
    #[default]
    Header,
    /// The MCAP log time of the message: when the recorder received it.
    Log,
}

impl BagStamps {
    /// The command-line name: `"header"` or `"log"`.
    pub fn name(self) -> &'static str {
        match self {
            BagStamps::Header => "header",
            BagStamps::Log => "log",
        }
    }
}

/// A bag-stamp name that is neither `header` nor `log`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown bag stamps {0:?} (expected header or log)")]
pub struct ParseBagStampsError(pub String);

impl FromStr for BagStamps {
    type Err = ParseBagStampsError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [BagStamps::Header, BagStamps::Log]
            .into_iter()
            .find(|b| b.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| ParseBagStampsError(s.to_owned()))
    }
}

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
    /// A log time beyond the range of `i64` nanoseconds.
    #[error("log time {log_time_ns} ns is out of range (expected at most 9.2e18 ns)")]
    LogTimeOutOfRange {
        /// The log time.
        log_time_ns: u64,
    },
    /// A message on a channel that no Channel record defined, or conflicting Channel records.
    #[error("{0}")]
    BadChannel(String),
}

/// Whether `path` is a ROS 2 bag: a folder, or a file that starts with [`MCAP_MAGIC`]. A path
/// that cannot be opened is not a bag here (the text reader then reports why).
pub fn is_bag(path: &Path) -> Result<bool, ReadError> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => Ok(true),
        Ok(_) => {
            let mut start = Vec::with_capacity(MCAP_MAGIC.len());
            let Ok(file) = File::open(path) else { return Ok(false) };
            match file.take(MCAP_MAGIC.len() as u64).read_to_end(&mut start) {
                Ok(_) => Ok(start == MCAP_MAGIC),
                Err(_) => Ok(false),
            }
        }
        Err(_) => Ok(false),
    }
}

/// The MCAP files of a bag, in reading order: the file itself, or a folder's `*.mcap` files in
/// natural name order.
pub fn bag_files(path: &Path) -> Result<Vec<PathBuf>, ReadError> {
    let fail = |kind: BagErrorKind| ReadError::in_bag(path, None, None, None, kind);
    let io = |error| ReadError::in_bag(path, None, None, None, ReadErrorKind::Open { error });
    if !std::fs::metadata(path).map_err(io)?.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut mcap = Vec::new();
    let (mut db3, mut compressed) = (false, None);
    for entry in std::fs::read_dir(path).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_file = entry.file_type().is_ok_and(|t| t.is_file() || t.is_symlink());
        if !is_file {
            continue;
        }
        if name.ends_with(".mcap") {
            mcap.push((name, entry.path()));
        } else if name.ends_with(".db3") {
            db3 = true;
        } else if name.contains(".mcap.") {
            compressed = Some(name);
        }
    }
    if mcap.is_empty() {
        return Err(fail(match (db3, compressed) {
            (true, _) => BagErrorKind::Sqlite3,
            (false, Some(name)) => BagErrorKind::FileCompressed { name },
            (false, None) => BagErrorKind::NoMcapFiles,
        }));
    }
    mcap.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    Ok(mcap.into_iter().map(|(_, p)| p).collect())
}

/// Every topic of the bag with its types.
pub fn list_topics(path: &Path) -> Result<TopicList, ReadError> {
    let mut topics = TopicList::default();
    for file in bag_files(path)? {
        scan(&file, &mut topics, None, |_: &ChannelInfo, _: u64, _: &[u8]| Ok(()))
            .map_err(|e| e.into_read_error(&file, None))?;
    }
    Ok(topics)
}

/// A channel as the reader needs it.
struct ChannelInfo {
    /// The topic, cut to [`MAX_NAME_BYTES`] (for messages).
    topic: String,
    type_name: Option<String>,
    encoding: String,
    /// The topic, in full, is the one asked for.
    wanted: bool,
}

/// A failure while scanning one file: of the container, or one the visitor returned.
enum ScanError {
    /// The MCAP reader failed.
    Mcap(mcap::McapError),
    /// Reading the file failed.
    Io(std::io::Error),
    /// A channel problem.
    Channel(String),
    /// The visitor's error, already complete.
    Visitor(Box<ReadError>),
}

impl ScanError {
    /// The error, naming `file` and `topic` when known.
    fn into_read_error(self, file: &Path, at: Option<&Progress<'_>>) -> ReadError {
        let (topic, message, log_time) = match at {
            Some(p) => (Some(p.topic_arg), (p.index > 0).then_some(p.index), p.last_log_time_ns),
            None => (None, None, None),
        };
        let context = match at {
            None => "",
            Some(p) if p.index > 0 => " after this message",
            Some(_) => " before the topic's first message",
        };
        match self {
            ScanError::Mcap(error) => {
                let mut reason = match &error {
                    mcap::McapError::BadMagic => {
                        "not an MCAP file (it does not start with the MCAP magic bytes)".into()
                    }
                    other => other.to_string(),
                };
                if matches!(error, mcap::McapError::UnexpectedEof) {
                    reason.push_str(
                        " (the file is cut short; a recording that was stopped abruptly can be repaired with `mcap recover`)",
                    );
                }
                ReadError::in_bag(file, topic, message, log_time, BagErrorKind::Mcap { context, reason })
            }
            ScanError::Io(error) => ReadError::in_bag(file, topic, message, log_time, ReadErrorKind::Io { error }),
            ScanError::Channel(what) => {
                ReadError::in_bag(file, topic, message, log_time, BagErrorKind::BadChannel(what))
            }
            ScanError::Visitor(e) => *e,
        }
    }
}

/// Reads every record of one MCAP file: records each channel's topic and type in `topics`, and
/// hands the messages of channels named `wanted` to `visit` with their log time, in file order.
///
/// Chunks are opened here rather than by the `mcap` reader: mcap 0.26's linear reader subtracts
/// without a check when a record inside an *uncompressed* chunk claims more bytes than the chunk
/// has (a panic in debug builds, a wrapped counter in release). Uncompressed chunks are walked
/// by [`each_record`], with bounds checks; compressed ones go back through a `LinearReader` of
/// their own, whose decompressing path checks its lengths against [`RECORD_LENGTH_LIMIT`].
fn scan(
    file: &Path,
    topics: &mut TopicList,
    wanted: Option<&str>,
    visit: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), ReadError>,
) -> Result<(), ScanError> {
    let handle = File::open(file).map_err(ScanError::Io)?;
    // No record is longer than the file: a corrupt length in a small file allocates nothing big.
    let file_len = handle.metadata().map_or(u64::MAX, |m| m.len());
    let limit = usize::try_from(file_len).map_or(RECORD_LENGTH_LIMIT, |n| n.min(RECORD_LENGTH_LIMIT));
    let source = BufReader::with_capacity(1 << 16, handle);
    let options = LinearReaderOptions::default().with_emit_chunks(true).with_record_length_limit(limit);
    let mut scanner = Scanner { topics, wanted, visit, schemas: HashMap::new(), channels: HashMap::new() };
    drive(LinearReader::new_with_options(options), source, &mut |opcode, data| {
        if opcode != op::CHUNK {
            return scanner.record(opcode, data);
        }
        let Record::Chunk { header, data: records } = mcap::parse_record(op::CHUNK, data).map_err(ScanError::Mcap)?
        else {
            return Ok(());
        };
        if header.compression.is_empty() {
            if header.uncompressed_crc != 0 {
                let calculated = crc32fast::hash(&records);
                if calculated != header.uncompressed_crc {
                    return Err(ScanError::Mcap(mcap::McapError::BadChunkCrc {
                        saved: header.uncompressed_crc,
                        calculated,
                    }));
                }
            }
            return each_record(&records, &mut |opcode, data| scanner.record(opcode, data));
        }
        // The chunk record alone, as a stream of one record, for a reader that decompresses it.
        let len = u64::try_from(data.len()).map_err(|_| ScanError::Mcap(mcap::McapError::UnexpectedEoc))?;
        let prefix: [u8; 9] = {
            let mut p = [op::CHUNK; 9];
            p[1..].copy_from_slice(&len.to_le_bytes());
            p
        };
        let believed = data.len().saturating_mul(MAX_COMPRESSION_RATIO).max(16 << 20);
        let options = LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(believed.min(RECORD_LENGTH_LIMIT));
        drive(LinearReader::new_with_options(options), prefix.chain(data), &mut |opcode, data| {
            scanner.record(opcode, data)
        })
    })
}

/// What is done with each record of a stream: `(opcode, body)`.
type OnRecord<'a> = dyn FnMut(u8, &[u8]) -> Result<(), ScanError> + 'a;

/// Feeds `source` to `reader` and hands each record to `on_record`.
fn drive(mut reader: LinearReader, mut source: impl Read, on_record: &mut OnRecord<'_>) -> Result<(), ScanError> {
    while let Some(event) = reader.next_event() {
        match event.map_err(ScanError::Mcap)? {
            LinearReadEvent::ReadRequest(need) => {
                let read = loop {
                    match source.read(reader.insert(need)) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(ScanError::Io(e)),
                    }
                };
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => on_record(opcode, data)?,
        }
    }
    Ok(())
}

/// Walks the records of an uncompressed chunk (`opcode: u8, length: u64 LE, body`), checking
/// every length against what is left.
fn each_record(mut records: &[u8], on_record: &mut OnRecord<'_>) -> Result<(), ScanError> {
    while let Some((&[opcode], rest)) = records.split_first_chunk::<1>() {
        let cut = || ScanError::Mcap(mcap::McapError::UnexpectedEoc);
        let (len, rest) = rest.split_first_chunk::<8>().ok_or_else(cut)?;
        let len = usize::try_from(u64::from_le_bytes(*len)).map_err(|_| cut())?;
        if len > rest.len() {
            return Err(cut());
        }
        let (body, rest) = rest.split_at(len);
        on_record(opcode, body)?;
        records = rest;
    }
    Ok(())
}

/// The channel bookkeeping of one file and what to do with its messages.
struct Scanner<'t, 'w, V> {
    topics: &'t mut TopicList,
    wanted: Option<&'w str>,
    visit: V,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, ChannelInfo>,
}

impl<V: FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), ReadError>> Scanner<'_, '_, V> {
    /// One record outside chunks or inside one.
    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<(), ScanError> {
        match opcode {
            op::SCHEMA => {
                if let Record::Schema { header, .. } = mcap::parse_record(op::SCHEMA, data).map_err(ScanError::Mcap)? {
                    self.schemas.insert(header.id, lossy(header.name.as_bytes()));
                }
            }
            op::CHANNEL => {
                let Record::Channel(c) = mcap::parse_record(op::CHANNEL, data).map_err(ScanError::Mcap)? else {
                    return Ok(());
                };
                let type_name = if c.schema_id == 0 { None } else { self.schemas.get(&c.schema_id).cloned() };
                if c.schema_id != 0 && type_name.is_none() {
                    return Err(ScanError::Channel(format!(
                        "channel {} ({}) names schema {}, which no Schema record before it defines",
                        c.id, c.topic, c.schema_id
                    )));
                }
                if let Some(known) = self.channels.get(&c.id) {
                    if known.topic != lossy(c.topic.as_bytes()) || known.type_name != type_name {
                        return Err(ScanError::Channel(format!(
                            "conflicting Channel records for channel {}: {} and {}",
                            c.id, known.topic, c.topic
                        )));
                    }
                    return Ok(());
                }
                let shown = type_name.clone().unwrap_or_else(|| "(no schema)".into());
                let topic = lossy(c.topic.as_bytes());
                self.topics.0.entry(topic.clone()).or_default().insert(shown);
                let wanted = self.wanted.is_some_and(|w| w == c.topic);
                let encoding = lossy(c.message_encoding.as_bytes());
                self.channels.insert(c.id, ChannelInfo { topic, type_name, encoding, wanted });
            }
            op::MESSAGE => {
                if self.wanted.is_none() {
                    return Ok(());
                }
                // The channel id leads the record: skip other topics without parsing them.
                let Some(&id) = data.first_chunk::<2>() else {
                    return Err(ScanError::Mcap(mcap::McapError::UnexpectedEoc));
                };
                let id = u16::from_le_bytes(id);
                let Some(channel) = self.channels.get(&id) else {
                    return Err(ScanError::Channel(format!(
                        "a message on channel {id}, which no Channel record before it defines"
                    )));
                };
                if !channel.wanted {
                    return Ok(());
                }
                if let Record::Message { header, data } =
                    mcap::parse_record(op::MESSAGE, data).map_err(ScanError::Mcap)?
                {
                    (self.visit)(channel, header.log_time, &data).map_err(|e| ScanError::Visitor(Box::new(e)))?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// The topic argument split into the topic and, for `TFMessage`, the frame pairs it may mean.
struct Selection<'a> {
    topic: &'a str,
    /// `PARENT.CHILD` as given, when the argument has a `:`.
    spec: Option<&'a str>,
    /// Every split of `spec` at a `.` with a name on both sides.
    candidates: Vec<(&'a str, &'a str)>,
}

impl<'a> Selection<'a> {
    fn parse(arg: &'a str) -> Self {
        match arg.rsplit_once(':') {
            None => Self { topic: arg, spec: None, candidates: Vec::new() },
            Some((topic, spec)) => {
                let candidates = spec
                    .match_indices('.')
                    .map(|(i, _)| (&spec[..i], &spec[i + 1..]))
                    .filter(|(parent, child)| !parent.is_empty() && !child.is_empty())
                    .collect();
                Self { topic, spec: Some(spec), candidates }
            }
        }
    }
}

/// One reading of the selection: its trajectory so far, or the first error in it.
struct Candidate<'a> {
    parent: &'a str,
    child: &'a str,
    builder: TrajectoryBuilder,
    matched: u64,
    error: Option<ReadError>,
}

/// Where the read is, for messages.
struct Progress<'a> {
    topic_arg: &'a str,
    /// 1-based index of the last message of the topic seen (0 before the first).
    index: u64,
    last_log_time_ns: Option<u64>,
}

/// Reads the topic `topic_arg` (`/odom`, or `/tf:PARENT.CHILD`) of the bag at `path` into a
/// trajectory; see the module documentation for the rules.
pub fn read_bag(path: &Path, topic_arg: &str, stamps: BagStamps, sort: bool) -> Result<Trajectory, ReadError> {
    let files = bag_files(path)?;
    let selection = Selection::parse(topic_arg);
    let mut topics = TopicList::default();
    let mut pairs = FramePairs::default();
    let mut progress = Progress { topic_arg, index: 0, last_log_time_ns: None };
    let mut kind: Option<PoseType> = None;
    let mut candidates: Vec<Candidate<'_>> = match selection.spec {
        None => vec![Candidate { parent: "", child: "", builder: new_builder(sort), matched: 0, error: None }],
        Some(_) => selection
            .candidates
            .iter()
            .map(|&(parent, child)| Candidate { parent, child, builder: new_builder(sort), matched: 0, error: None })
            .collect(),
    };
    for file in &files {
        let mut visit = |channel: &ChannelInfo, log_time_ns: u64, data: &[u8]| {
            progress.index += 1;
            progress.last_log_time_ns = Some(log_time_ns);
            let at = |kind: ReadErrorKind| {
                ReadError::in_bag(file, Some(topic_arg), Some(progress.index), Some(log_time_ns), kind)
            };
            let ty = channel_type(channel).map_err(|k| at(k.into()))?;
            match (ty, selection.spec) {
                (PoseType::TfMessage, Some(spec)) if selection.candidates.is_empty() => {
                    return Err(at(BagErrorKind::BadFrames { spec: spec.to_owned() }.into()));
                }
                (PoseType::TfMessage, _) => {}
                (other, Some(_)) => {
                    return Err(at(BagErrorKind::FramesForNonTf { type_name: other.name().to_owned() }.into()));
                }
                (_, None) => {}
            }
            kind = Some(ty);
            if ty == PoseType::TfMessage {
                let message = TfVisit { index: progress.index, log_time_ns, data, stamps };
                visit_tf(&message, &mut candidates, &mut pairs, &at)
            } else {
                let pose = cdr::decode_single(ty, data).map_err(|error| at(cdr_error(ty, data, error).into()))?;
                let sample = sample(ty, &pose, None, stamps, log_time_ns).map_err(&at)?;
                if let Some(c) = candidates.first_mut() {
                    c.matched += 1;
                    c.builder.push(progress.index, Some(sample.0), sample.1, Some(sample.2)).map_err(&at)?;
                }
                Ok(())
            }
        };
        scan(file, &mut topics, Some(selection.topic), &mut visit)
            .map_err(|e| e.into_read_error(file, Some(&progress)))?;
    }
    let fail = |kind: BagErrorKind| Err(ReadError::in_bag(path, Some(topic_arg), None, None, kind));
    // The list holds names as cut for messages (two topics alike in their first 256 bytes share
    // an entry there; messages are still selected by the full name).
    let Some(types) = topics.0.get(&lossy(selection.topic.as_bytes())) else {
        return fail(BagErrorKind::NoTopic { topics });
    };
    let Some(kind) = kind else {
        // The topic exists but has no message: say why it could not be read anyway, if it could not.
        let unsupported = types.iter().find(|t| PoseType::from_schema_name(t).is_none());
        return fail(match unsupported {
            Some(t) => BagErrorKind::UnsupportedType { type_name: t.clone() },
            None => BagErrorKind::NoMessages,
        });
    };
    if kind == PoseType::TfMessage {
        let Some(spec) = selection.spec else {
            return fail(BagErrorKind::FramesRequired { pairs });
        };
        candidates.retain(|c| c.matched > 0 || c.error.is_some());
        if candidates.len() > 1 {
            let matching = candidates.iter().map(|c| (c.parent.to_owned(), c.child.to_owned())).collect();
            return fail(BagErrorKind::AmbiguousFrames { spec: spec.to_owned(), pairs: FramePairs(matching) });
        }
        if candidates.is_empty() {
            return fail(BagErrorKind::NoTransform { spec: spec.to_owned(), pairs });
        }
    }
    let Some(candidate) = candidates.pop() else {
        return fail(BagErrorKind::NoMessages);
    };
    if let Some(error) = candidate.error {
        return Err(error);
    }
    let mut trajectory = candidate.builder.finish(true);
    finish_stamps(&mut trajectory, sort);
    Ok(trajectory)
}

fn new_builder(sort: bool) -> TrajectoryBuilder {
    TrajectoryBuilder::new(sort, RowKind::Message)
}

/// The pose type of a channel, or why it has none.
fn channel_type(channel: &ChannelInfo) -> Result<PoseType, BagErrorKind> {
    let type_name = channel.type_name.as_deref().unwrap_or("(no schema)");
    let ty = PoseType::from_schema_name(type_name)
        .ok_or_else(|| BagErrorKind::UnsupportedType { type_name: type_name.to_owned() })?;
    if channel.encoding != "cdr" {
        return Err(BagErrorKind::UnsupportedEncoding { encoding: channel.encoding.clone() });
    }
    Ok(ty)
}

/// A CDR failure as a bag error, recognizing zstd-compressed messages.
fn cdr_error(ty: PoseType, data: &[u8], error: CdrError) -> BagErrorKind {
    if data.starts_with(&[0x28, 0xB5, 0x2F, 0xFD]) {
        BagErrorKind::MessageCompressed
    } else {
        BagErrorKind::Cdr { type_name: ty.name(), error }
    }
}

/// One `TFMessage` to match against the candidate frame pairs.
struct TfVisit<'a> {
    /// 1-based index of the message within the topic.
    index: u64,
    log_time_ns: u64,
    data: &'a [u8],
    stamps: BagStamps,
}

/// Adds the transforms of one `TFMessage` that match each candidate frame pair to it, and
/// remembers the frame pairs seen (for messages).
fn visit_tf(
    message: &TfVisit<'_>,
    candidates: &mut [Candidate<'_>],
    pairs: &mut FramePairs,
    at: &dyn Fn(ReadErrorKind) -> ReadError,
) -> Result<(), ReadError> {
    let ty = PoseType::TfMessage;
    let data = message.data;
    let transforms = cdr::tf_transforms(data).map_err(|error| at(cdr_error(ty, data, error).into()))?;
    // With one reading an error is final at once; with several it waits for the end, where the
    // reading that matches is chosen.
    let immediate = candidates.len() == 1;
    for (k, transform) in transforms.enumerate() {
        let transform = transform.map_err(|error| at(cdr_error(ty, data, error).into()))?;
        if pairs.0.len() < MAX_FRAME_PAIRS {
            let pair = (lossy(transform.frame_id), lossy(transform.child_frame_id));
            pairs.0.insert(pair);
        }
        for c in candidates.iter_mut() {
            if c.error.is_some()
                || transform.frame_id != c.parent.as_bytes()
                || transform.child_frame_id != c.child.as_bytes()
            {
                continue;
            }
            c.matched += 1;
            let pushed = sample(ty, &transform, Some(k), message.stamps, message.log_time_ns)
                .and_then(|(stamp, pose, norm)| c.builder.push(message.index, Some(stamp), pose, Some(norm)));
            if let Err(kind) = pushed {
                let error = at(kind);
                if immediate {
                    return Err(error);
                }
                c.error = Some(error);
            }
        }
    }
    Ok(())
}

/// A name from the file for messages: lossy UTF-8, cut to [`MAX_NAME_BYTES`].
fn lossy(bytes: &[u8]) -> String {
    let cut = bytes.len() > MAX_NAME_BYTES;
    let mut name = String::from_utf8_lossy(&bytes[..bytes.len().min(MAX_NAME_BYTES)]).into_owned();
    if cut {
        name.push('…');
    }
    name
}

/// `(stamp, pose, quaternion norm)` of a decoded pose, with the input rules applied. `transform`
/// is the index of the transform within a `TFMessage` (for field names).
fn sample(
    ty: PoseType,
    pose: &StampedPose<'_>,
    transform: Option<usize>,
    stamps: BagStamps,
    log_time_ns: u64,
) -> Result<(i64, crate::Pose, f64), ReadErrorKind> {
    let (position, orientation) = ty.pose_fields();
    let fields = pose.pose.translation.iter().zip(["x", "y", "z"]).map(|(v, axis)| (*v, position, axis));
    let rotation = pose.pose.rotation_xyzw.iter().zip(["x", "y", "z", "w"]).map(|(v, axis)| (*v, orientation, axis));
    if let Some((value, prefix, axis)) = fields.chain(rotation).find(|(v, _, _)| !v.is_finite()) {
        let field = match transform {
            Some(k) => format!("transforms[{k}].{prefix}.{axis}"),
            None => format!("{prefix}.{axis}"),
        };
        return Err(BagErrorKind::NonFinite { field, value }.into());
    }
    let stamp_ns = match stamps {
        BagStamps::Header => {
            let cdr::Time { sec, nanosec } = pose.stamp;
            if i64::from(nanosec) >= NANOS_PER_SEC {
                return Err(BagErrorKind::Nanosec { nanosec }.into());
            }
            // |sec| < 2^31, so this is within ±2.2e18 ns: no overflow.
            i64::from(sec) * NANOS_PER_SEC + i64::from(nanosec)
        }
        BagStamps::Log => i64::try_from(log_time_ns).map_err(|_| BagErrorKind::LogTimeOutOfRange { log_time_ns })?,
    };
    let [tx, ty_, tz] = pose.pose.translation;
    let (pose, norm) = unit_quaternion_pose(Vector3::new(tx, ty_, tz), pose.pose.rotation_xyzw)?;
    Ok((stamp_ns, pose, norm))
}

impl fmt::Display for BagStamps {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;
    use std::sync::atomic::{AtomicUsize, Ordering as AtomicOrdering};

    /// A fresh temporary folder, removed on drop.
    struct TempDir(PathBuf);

    impl TempDir {
        fn new() -> Self {
            static COUNTER: AtomicUsize = AtomicUsize::new(0);
            let n = COUNTER.fetch_add(1, AtomicOrdering::Relaxed);
            let dir = std::env::temp_dir().join(format!("posegauge-bag-{}-{n}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).expect("temp dir");
            Self(dir)
        }

        fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
            let path = self.0.join(name);
            std::fs::write(&path, bytes).expect("write");
            path
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A little-endian `PoseStamped` at `stamp_ns` with position `(x, 0, 0)` and identity rotation.
    fn pose_stamped(stamp_ns: i64, x: f64) -> Vec<u8> {
        let mut out = vec![0x00, 0x01, 0x00, 0x00];
        out.extend_from_slice(&((stamp_ns / NANOS_PER_SEC) as i32).to_le_bytes());
        out.extend_from_slice(&((stamp_ns % NANOS_PER_SEC) as u32).to_le_bytes());
        out.extend_from_slice(&6u32.to_le_bytes());
        out.extend_from_slice(b"world\0");
        out.extend_from_slice(&[0; 6]); // body offset 18 → 24, a multiple of 8
        for v in [x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// An MCAP file written by the `mcap` crate's writer: `/pose` (PoseStamped, stamps 1 s, 2 s,
    /// … with log times 0.5 s later) and `/other` (an unsupported type).
    fn bag_bytes(compression: Option<mcap::Compression>, messages: usize) -> Vec<u8> {
        let options = mcap::WriteOptions::new().compression(compression).profile("ros2");
        let mut writer = options.create(Cursor::new(Vec::new())).expect("writer");
        let pose = writer.add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", b"").expect("schema");
        let other = writer.add_schema("std_msgs/msg/String", "ros2msg", b"").expect("schema");
        let none = BTreeMap::new();
        let pose_channel = writer.add_channel(pose, "/pose", "cdr", &none).expect("channel");
        let other_channel = writer.add_channel(other, "/other", "cdr", &none).expect("channel");
        for k in 0..messages {
            let stamp_ns = (k as i64 + 1) * NANOS_PER_SEC;
            let log_time = (stamp_ns + NANOS_PER_SEC / 2) as u64;
            for (channel_id, data) in [(pose_channel, pose_stamped(stamp_ns, k as f64)), (other_channel, vec![0; 9])] {
                let header =
                    mcap::records::MessageHeader { channel_id, sequence: k as u32, log_time, publish_time: log_time };
                writer.write_to_known_channel(&header, &data).expect("message");
            }
        }
        writer.finish().expect("finish");
        writer.into_inner().into_inner()
    }

    #[test]
    fn a_pose_topic_reads_with_header_or_log_stamps_and_message_indices() {
        for compression in [None, Some(mcap::Compression::Zstd), Some(mcap::Compression::Lz4)] {
            let dir = TempDir::new();
            let path = dir.write("a.mcap", &bag_bytes(compression, 3));
            assert!(is_bag(&path).expect("detect"));
            let t = read_bag(&path, "/pose", BagStamps::Header, false).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(t.stamps_ns, Some(vec![NANOS_PER_SEC, 2 * NANOS_PER_SEC, 3 * NANOS_PER_SEC]));
            assert_eq!(t.lines, vec![1, 2, 3]);
            assert_eq!(t.poses[2].translation, Vector3::new(2.0, 0.0, 0.0));
            let t = read_bag(&path, "/pose", BagStamps::Log, false).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(t.stamps_ns.as_ref().map(|s| s[0]), Some(1_500_000_000));
            let topics = list_topics(&path).expect("topics");
            assert_eq!(topics.to_string(), "/other (std_msgs/msg/String), /pose (geometry_msgs/msg/PoseStamped)");
        }
    }

    #[test]
    fn a_bag_cut_at_any_byte_is_an_error_naming_the_file_never_a_panic() {
        let bytes = bag_bytes(Some(mcap::Compression::Zstd), 3);
        let dir = TempDir::new();
        for cut in 0..bytes.len() {
            let path = dir.write("cut.mcap", &bytes[..cut]);
            let e = match read_bag(&path, "/pose", BagStamps::Header, false) {
                Ok(t) => panic!("cut at {cut} of {}: read {} poses", bytes.len(), t.len()),
                Err(e) => e,
            };
            assert_eq!(e.file, path, "cut at {cut}: {e}");
            assert!(e.to_string().starts_with(&format!("{}: ", path.display())), "{e}");
        }
    }

    #[test]
    fn a_bag_with_any_byte_flipped_never_panics() {
        for compression in [None, Some(mcap::Compression::Lz4), Some(mcap::Compression::Zstd)] {
            let bytes = bag_bytes(compression, 2);
            let dir = TempDir::new();
            for at in 0..bytes.len() {
                let mut bad = bytes.clone();
                bad[at] ^= 0xFF;
                let path = dir.write("flip.mcap", &bad);
                // Either outcome is fine (a flipped pose value is still a pose); a panic is not.
                if let Ok(t) = read_bag(&path, "/pose", BagStamps::Header, false) {
                    assert!(t.len() <= 2, "flip at {at}: {} poses", t.len());
                }
            }
        }
    }

    #[test]
    fn topic_errors_list_what_the_bag_has() {
        let dir = TempDir::new();
        let path = dir.write("a.mcap", &bag_bytes(None, 2));
        let e = read_bag(&path, "/odom", BagStamps::Header, false).expect_err("missing");
        assert!(matches!(e.kind, ReadErrorKind::Bag(ref b) if matches!(**b, BagErrorKind::NoTopic { .. })), "{e:?}");
        assert!(
            e.to_string()
                .contains("topic /odom: no such topic in the bag; topics: /other (std_msgs/msg/String), /pose"),
            "{e}"
        );
        let e = read_bag(&path, "/other", BagStamps::Header, false).expect_err("unsupported");
        assert_eq!(e.line, Some(1));
        assert!(
            e.to_string()
                .contains("topic /other message 1 (log time 1.500000000 s): type std_msgs/msg/String is not supported"),
            "{e}"
        );
        let e = read_bag(&path, "/pose:a.b", BagStamps::Header, false).expect_err("frames");
        assert!(
            matches!(e.kind, ReadErrorKind::Bag(ref b) if matches!(**b, BagErrorKind::FramesForNonTf { .. })),
            "{e:?}"
        );
    }

    #[test]
    fn names_from_the_bag_are_cut_in_messages_and_the_full_topic_still_selects() {
        let long = format!("/{}", "n".repeat(100_000));
        let options = mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).profile("ros2");
        let mut writer = options.create(Cursor::new(Vec::new())).expect("writer");
        let schema = writer.add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", b"").expect("schema");
        let channel = writer.add_channel(schema, &long, "cdr", &BTreeMap::new()).expect("channel");
        for k in 0..3 {
            let stamp_ns = (k + 1) * NANOS_PER_SEC;
            let header =
                mcap::records::MessageHeader { channel_id: channel, sequence: 0, log_time: 0, publish_time: 0 };
            writer.write_to_known_channel(&header, &pose_stamped(stamp_ns, 0.0)).expect("message");
        }
        writer.finish().expect("finish");
        let dir = TempDir::new();
        let path = dir.write("long.mcap", &writer.into_inner().into_inner());
        let e = read_bag(&path, "/odom", BagStamps::Header, false).expect_err("missing");
        let message = e.to_string();
        assert!(message.len() < 1000 && message.contains("/nnnn") && message.contains('…'), "{}", message.len());
        assert_eq!(read_bag(&path, &long, BagStamps::Header, false).map(|t| t.len()).ok(), Some(3));
    }

    #[test]
    fn a_small_file_declaring_a_huge_record_is_cut_short_not_allocated() {
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.push(0x01); // a Header record claiming 250 MiB
        bytes.extend_from_slice(&(250u64 << 20).to_le_bytes());
        bytes.extend_from_slice(&[0; 40]);
        let dir = TempDir::new();
        let path = dir.write("huge.mcap", &bytes);
        let e = read_bag(&path, "/pose", BagStamps::Header, false).expect_err("refused");
        assert!(e.to_string().contains("exceeds limit"), "{e}");
    }

    #[test]
    fn a_corrupt_message_names_the_topic_index_and_log_time() {
        let options = mcap::WriteOptions::new().compression(None);
        let mut writer = options.create(Cursor::new(Vec::new())).expect("writer");
        let schema = writer.add_schema("nav_msgs/Odometry", "ros2msg", b"").expect("schema");
        let channel = writer.add_channel(schema, "/odom", "cdr", &BTreeMap::new()).expect("channel");
        for (k, data) in [pose_stamped(NANOS_PER_SEC, 0.0), pose_stamped(2 * NANOS_PER_SEC, 0.0)].iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: 0,
                log_time: k as u64 + 7,
                publish_time: 0,
            };
            writer.write_to_known_channel(&header, data).expect("message");
        }
        writer.finish().expect("finish");
        let dir = TempDir::new();
        let path = dir.write("odom.mcap", &writer.into_inner().into_inner());
        // A PoseStamped is too short for an Odometry: the first message is already cut short.
        let e = read_bag(&path, "/odom", BagStamps::Header, false).expect_err("short");
        let place = e.bag.as_deref().map(|p| (p.topic.as_str(), p.log_time_ns));
        assert_eq!((place, e.line), (Some(("/odom", Some(7))), Some(1)));
        assert!(e.to_string().contains("odom.mcap: topic /odom message 1 (log time 0.000000007 s): not a valid nav_msgs/msg/Odometry message: cut short: pose.covariance needs 288 bytes at byte 84, but the message has 84 bytes"), "{e}");
    }

    #[test]
    fn folders_read_their_mcap_files_in_natural_order_and_refuse_sqlite() {
        let dir = TempDir::new();
        let e = bag_files(&dir.0).expect_err("empty");
        assert!(matches!(e.kind, ReadErrorKind::Bag(ref b) if matches!(**b, BagErrorKind::NoMcapFiles)), "{e:?}");
        dir.write("bag_0.db3", b"SQLite format 3\0");
        let e = bag_files(&dir.0).expect_err("sqlite");
        assert!(
            e.to_string().contains("only MCAP storage is supported") && e.to_string().contains("ros2 bag convert"),
            "{e}"
        );
        for name in ["b_10.mcap", "b_2.mcap", "b_1.mcap", "b_02.mcap", "metadata.yaml"] {
            dir.write(name, b"");
        }
        let names: Vec<String> = bag_files(&dir.0)
            .expect("files")
            .iter()
            .map(|p| p.file_name().unwrap_or_default().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["b_1.mcap", "b_2.mcap", "b_02.mcap", "b_10.mcap"]);
    }

    #[test]
    fn natural_order_compares_digit_runs_as_numbers() {
        let mut names = ["x10", "x9", "x", "x09", "y1", "x1a", "x1", "10", "9"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["9", "10", "x", "x1", "x1a", "x9", "x09", "x10", "y1"]);
    }

    #[test]
    fn the_frames_of_a_tf_topic_split_at_the_last_colon_and_every_dot() {
        let s = Selection::parse("/tf:map.robot1/base.link");
        assert_eq!((s.topic, s.spec), ("/tf", Some("map.robot1/base.link")));
        assert_eq!(s.candidates, [("map", "robot1/base.link"), ("map.robot1/base", "link")]);
        let s = Selection::parse("/tf:.a.");
        assert_eq!(s.candidates, Vec::<(&str, &str)>::new());
        let s = Selection::parse("/odom");
        assert_eq!((s.topic, s.spec), ("/odom", None));
        let s = Selection::parse("/tf:x:a.b");
        assert_eq!((s.topic, s.candidates.as_slice()), ("/tf:x", &[("a", "b")][..]));
    }

    #[test]
    fn bag_stamps_parse_by_name() {
        assert_eq!("header".parse::<BagStamps>(), Ok(BagStamps::Header));
        assert_eq!("LOG".parse::<BagStamps>(), Ok(BagStamps::Log));
        assert!("receive".parse::<BagStamps>().is_err());
        assert_eq!(BagStamps::default(), BagStamps::Header);
    }

    #[test]
    fn text_files_and_missing_paths_are_not_bags() {
        let dir = TempDir::new();
        assert!(!is_bag(&dir.write("t.txt", b"1 0 0 0 0 0 0 1\n")).expect("detect"));
        assert!(!is_bag(&dir.write("short", b"\x89MC")).expect("detect"));
        assert!(!is_bag(&dir.0.join("missing")).expect("detect"));
        assert!(is_bag(&dir.0).expect("a folder"));
    }
}
