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
//! the text readers (METRICS.md section 0, shared code in [`crate::input`]): non-finite values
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
//!
//! Layout: this module reads a topic ([`read_bag`]); `scan` walks the MCAP records of a file and
//! hands over the messages of the topic; `messages` turns each into pose rows with the input
//! rules; [`cdr`] decodes the message types. Errors are [`crate::input`]'s (re-exported here).

pub mod cdr;
mod messages;
mod scan;
#[cfg(test)]
mod tests;

use std::fmt;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use self::cdr::PoseType;
use self::messages::{TfVisit, new_builder, sample, visit_tf};
use self::messages::{cdr_error, channel_type};
use self::scan::{ChannelInfo, lossy, scan};
use crate::input::builder::TrajectoryBuilder;
use crate::input::builder::finish_stamps;
pub use crate::input::{BagErrorKind, FramePairs, TopicList};
use crate::input::{ReadError, ReadErrorKind, natural_cmp};
use crate::trajectory::Trajectory;

/// The 8 bytes every MCAP file starts with.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Largest MCAP record, or compressed chunk, read (256 MiB): a corrupt length cannot make the
/// reader allocate more. rosbag2 writes chunks of about 1 MiB.
pub const RECORD_LENGTH_LIMIT: usize = 256 << 20;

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

impl fmt::Display for BagStamps {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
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
