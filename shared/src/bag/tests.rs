//! Bags written by the `mcap` crate's writer, read back, cut, flipped and misnamed.

use super::*;
use crate::time::NANOS_PER_SEC;
use nalgebra::Vector3;
use std::collections::BTreeMap;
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
        e.to_string().contains("topic /odom: no such topic in the bag; topics: /other (std_msgs/msg/String), /pose"),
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
    assert!(matches!(e.kind, ReadErrorKind::Bag(ref b) if matches!(**b, BagErrorKind::FramesForNonTf { .. })), "{e:?}");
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
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: 0, log_time: 0, publish_time: 0 };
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
fn a_log_stamp_beyond_the_wire_bound_names_the_topic_and_message() {
    let options = mcap::WriteOptions::new().compression(None);
    let mut writer = options.create(Cursor::new(Vec::new())).expect("writer");
    let schema = writer.add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", b"").expect("schema");
    let channel = writer.add_channel(schema, "/pose", "cdr", &BTreeMap::new()).expect("channel");
    for (k, log_time) in [1u64, 1 << 62, (1 << 62) + 1].into_iter().enumerate() {
        let header =
            mcap::records::MessageHeader { channel_id: channel, sequence: k as u32, log_time, publish_time: 0 };
        writer.write_to_known_channel(&header, &pose_stamped(NANOS_PER_SEC, 0.0)).expect("message");
    }
    writer.finish().expect("finish");
    let dir = TempDir::new();
    let path = dir.write("far.mcap", &writer.into_inner().into_inner());
    assert_eq!(read_bag(&path, "/pose", BagStamps::Header, false).map(|t| t.len()).ok(), Some(3));
    let e = read_bag(&path, "/pose", BagStamps::Log, false).expect_err("beyond the bound");
    assert_eq!(e.line, Some(3));
    assert!(matches!(e.kind, ReadErrorKind::StampBeyondBound { stamp_ns } if stamp_ns == (1 << 62) + 1), "{e:?}");
    assert!(e.to_string().contains("far.mcap: topic /pose message 3 (log time 4611686018.427387905 s): stamp 4611686018.427387905 s is beyond the largest accepted magnitude"), "{e}");
}

#[test]
fn a_corrupt_message_names_the_topic_index_and_log_time() {
    let options = mcap::WriteOptions::new().compression(None);
    let mut writer = options.create(Cursor::new(Vec::new())).expect("writer");
    let schema = writer.add_schema("nav_msgs/Odometry", "ros2msg", b"").expect("schema");
    let channel = writer.add_channel(schema, "/odom", "cdr", &BTreeMap::new()).expect("channel");
    for (k, data) in [pose_stamped(NANOS_PER_SEC, 0.0), pose_stamped(2 * NANOS_PER_SEC, 0.0)].iter().enumerate() {
        let header =
            mcap::records::MessageHeader { channel_id: channel, sequence: 0, log_time: k as u64 + 7, publish_time: 0 };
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
