//! Trajectory file readers for the three formats SLAM benchmarks use, with the input rules of
//! METRICS.md section 0.
//!
//! * **TUM** (`timestamp tx ty tz qx qy qz qw`): one pose a line, separated by spaces or tabs (a
//!   line with a comma: by commas, a "TUM file with commas"), the stamp in decimal seconds (plain
//!   or `%.18e`), the quaternion scalar-last (`x y z w`).
//! * **KITTI** (`r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz`): the first three rows of the 4×4
//!   pose matrix, row-major, 12 numbers a line and no stamps. A separate times file (one time in
//!   seconds a line, as `KITTI_00_gt_times.txt`) can supply them, see [`ReadOptions::kitti_times`].
//!   The 3×3 block is used as given (no re-orthonormalization, as evo) but must be a rotation to
//!   within [`ROTATION_TOLERANCE`].
//! * **EuRoC csv** (`timestamp[ns], px, py, pz, qw, qx, qy, qz, ...`): comma-separated (spaces after
//!   the commas allowed), the stamp an integer count of nanoseconds taken as is, the quaternion
//!   scalar-**first**; columns past the eighth (velocities, biases) are ignored.
//!
//! In every format blank lines and lines starting with `#` are skipped (comment lines are skipped
//! unread, so their encoding does not matter; every data line must be UTF-8), a UTF-8 byte-order
//! mark on the first line is ignored, and `\r\n` line ends are accepted. Decimal-second stamps go
//! straight to integer nanoseconds through [`parse_seconds_ns`](crate::time::parse_seconds_ns), never through `f64`.
//!
//! [`detect_format`] decides the format by content, not by file extension. [`read_trajectory`]
//! reads a whole file into a [`Trajectory`]; [`RecordReader`] streams the same records one line at
//! a time for a file-replay publisher. Every failure is a [`ReadError`] naming the file, the
//! 1-based line and, where it helps, the 1-based column (field) of the offending token:
//! `evo/x.txt:12:3: non-finite number "nan" (expected a finite number)`.
//!
//! Common mistakes get the fix in the message (`hints`): a seconds stamp too large for seconds
//! whose magnitude is that of milliseconds, microseconds or nanoseconds since the epoch
//! ([`ReadErrorKind::StampUnit`]), decimal seconds in a EuRoC stamp
//! ([`ReadErrorKind::SecondsForNanoseconds`]), a header line without `#`
//! ([`ReadErrorKind::UncommentedHeader`]). A readable file with a likely mistake is read as
//! written, and [`InputStats::hints`] says what was seen: stamps spaced like another unit
//! (`stamps_look_like_milliseconds`, …), a comma-separated file read as TUM (`format_detected`).
//!
//! [`write_trajectory`] writes any of the three formats back (`write`), so that reading the
//! written file gives the same stamps and poses.
//!
//! Layout: [`detect`](detect_from) decides the format, `lines` hands out data lines, `rows` parses
//! them ([`RecordReader`]), and every reader (these and [`crate::bag`]) builds its trajectory
//! through the row checks of [`crate::input`] (stamp bound and order, quaternion norms), whose
//! errors it re-exports; `hints` and `write` as above.
//!
//! [`InputStats::hints`]: crate::trajectory::InputStats::hints

use std::fs::File;
use std::io::{BufRead, BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::bag;
pub use crate::bag::BagStamps;
use crate::input::builder::{StampOrder, TrajectoryBuilder, finish_stamps};
pub use crate::input::{
    BagErrorKind, BagPlace, Format, ParseFormatError, ReadError, ReadErrorKind, RowKind, natural_cmp,
};
pub use crate::time::TimeUnit;
pub use crate::trajectory::ROTATION_TOLERANCE;
use crate::trajectory::Trajectory;
pub use detect::{Detection, detect, detect_format, detect_format_from, detect_from};
use hints::{StampSource, stamp_unit_hint};
use lines::{DataLines, split_whitespace_into};
use rows::{LineError, header_error, parse_stamp_seconds};
pub use rows::{Record, RecordReader};
pub use write::{WriteError, WriteErrorKind, Written, kitti_times_path, write_trajectory, write_trajectory_to};

mod detect;
mod hints;
mod lines;
mod rows;
#[cfg(test)]
mod test_support;
mod write;

/// Read buffer size for files: large enough that a line rarely straddles two reads.
const READ_BUFFER_BYTES: usize = 1 << 16;
/// What a line of a KITTI times file holds.
const TIMES_EXPECTED: &str = "1 (a time in seconds)";

/// How [`read_trajectory`] reads a file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// The file's format; `None` detects it from the content ([`detect_format`]). Text files only.
    pub format: Option<Format>,
    /// For KITTI files only: a file with one time in decimal seconds a line, one per pose.
    pub kitti_times: Option<PathBuf>,
    /// Sort the poses by stamp (stably) instead of rejecting decreasing stamps (`--sort`).
    pub sort: bool,
    /// For ROS 2 bags (required there, refused for text files): the topic to read, or
    /// `/tf:PARENT.CHILD` for a `tf2_msgs/msg/TFMessage` topic (see [`crate::bag`]).
    pub topic: Option<String>,
    /// For ROS 2 bags: which stamp a pose gets.
    pub bag_stamps: BagStamps,
}

fn open(path: &Path) -> Result<BufReader<File>, ReadError> {
    let open_error = |error| ReadError::new(path, None, None, ReadErrorKind::Open { error });
    let file = File::open(path).map_err(open_error)?;
    // Linux opens a directory for reading; say so here rather than failing at "line 1".
    if file.metadata().is_ok_and(|m| m.is_dir()) {
        return Err(open_error(std::io::Error::new(std::io::ErrorKind::IsADirectory, "is a directory, not a file")));
    }
    Ok(BufReader::with_capacity(READ_BUFFER_BYTES, file))
}

/// Reads a whole trajectory file or ROS 2 bag, applying the input rules of METRICS.md section 0.
///
/// A folder, or a file that starts with the MCAP magic, is a ROS 2 bag: [`crate::bag`] reads
/// `opts.topic` from it (a topic is then required, and `opts.format` and `opts.kitti_times` are
/// refused). Anything else is a text file, and a topic is refused.
///
/// The format of a text file is `opts.format` or detected from the content. Stamps must not
/// decrease (the error names both lines) unless `opts.sort`, which sorts the poses stably by
/// stamp first. Equal consecutive stamps are kept and recorded in
/// [`InputStats::duplicate_stamps`]; quaternion norms off 1 by more than
/// [`QUATERNION_NORM_WARN`] are counted in [`InputStats::quaternion_norm_warnings`]. KITTI files
/// get stamps only from `opts.kitti_times`. Every stamp must be within
/// [`MAX_STAMP_NS`](crate::wire::MAX_STAMP_NS) ([`ReadErrorKind::StampBeyondBound`]).
///
/// [`InputStats::duplicate_stamps`]: crate::trajectory::InputStats::duplicate_stamps
/// [`InputStats::quaternion_norm_warnings`]: crate::trajectory::InputStats::quaternion_norm_warnings
/// [`QUATERNION_NORM_WARN`]: crate::trajectory::QUATERNION_NORM_WARN
pub fn read_trajectory(path: &Path, opts: &ReadOptions) -> Result<Trajectory, ReadError> {
    if bag::is_bag(path)? {
        let refuse = |kind: BagErrorKind| Err(ReadError::in_bag(path, None, None, None, kind));
        if let Some(format) = opts.format {
            return refuse(BagErrorKind::FormatForBag { format });
        }
        if opts.kitti_times.is_some() {
            return refuse(BagErrorKind::TimesForBag);
        }
        let Some(topic) = &opts.topic else {
            return refuse(BagErrorKind::TopicRequired { topics: bag::list_topics(path)? });
        };
        return bag::read_bag(path, topic, opts.bag_stamps, opts.sort);
    }
    if let Some(topic) = &opts.topic {
        let kind = BagErrorKind::TopicForTextFile { topic: topic.clone() };
        return Err(ReadError::new(path, None, None, kind.into()));
    }
    let mut reader = open(path)?;
    let mut hints = Vec::new();
    let format = match opts.format {
        Some(format) => format,
        None => {
            let detection = detect_from(&mut reader, path)?;
            reader
                .seek(SeekFrom::Start(0))
                .map_err(|error| ReadError::new(path, None, None, ReadErrorKind::Io { error }))?;
            hints.extend(detection.hint);
            detection.format
        }
    };
    if opts.kitti_times.is_some() && format.has_stamps() {
        return Err(ReadError::new(path, None, None, ReadErrorKind::TimesWithoutKitti { format }));
    }
    let mut trajectory = collect(RecordReader::new(reader, format, path), opts.sort)?;
    if let Some(times_path) = &opts.kitti_times {
        let stamps = read_times(times_path, opts.sort)?;
        if stamps.len() != trajectory.len() {
            return Err(ReadError::new(
                path,
                None,
                None,
                ReadErrorKind::TimesCountMismatch {
                    pose_file: path.into(),
                    poses: trajectory.len(),
                    times_file: times_path.as_path().into(),
                    times: stamps.len(),
                },
            ));
        }
        trajectory.stamps_ns = Some(stamps);
    }
    finish_stamps(&mut trajectory, opts.sort);
    if let Some(stamps) = &trajectory.stamps_ns {
        let source = match format {
            Format::Tum => StampSource::Tum { commas: false },
            Format::Euroc => StampSource::Euroc,
            Format::Kitti => StampSource::Times,
        };
        hints.extend(stamp_unit_hint(stamps, source));
    }
    trajectory.input.hints = hints;
    Ok(trajectory)
}

/// Reads every record through a [`TrajectoryBuilder`].
fn collect<R: BufRead>(mut records: RecordReader<R>, sort: bool) -> Result<Trajectory, ReadError> {
    let mut builder = TrajectoryBuilder::new(sort, RowKind::Line);
    let name = records.name().to_path_buf();
    for record in records.by_ref() {
        let record = record?;
        builder
            .push(record.line, record.stamp_ns, record.pose, record.quaternion_norm)
            .map_err(|kind| ReadError::new(&name, Some(record.line), Some(1), kind))?;
    }
    if builder.is_empty() {
        return Err(ReadError::new(&name, None, None, ReadErrorKind::NoPoses));
    }
    Ok(builder.finish(records.format().has_stamps()))
}

/// Reads a KITTI times file: one decimal-seconds time a line.
fn read_times(path: &Path, sort: bool) -> Result<Vec<i64>, ReadError> {
    let mut lines = DataLines::new(open(path)?);
    let mut stamps = Vec::new();
    let mut order = StampOrder::new(sort, RowKind::Line);
    loop {
        let first = stamps.is_empty();
        let parsed = match lines.next_data() {
            None => return Ok(stamps),
            Some(Err(kind)) => Err(LineError { column: None, kind }),
            Some(Ok(text)) => {
                let mut f = [""; 1];
                match split_whitespace_into(text, &mut f) {
                    1 => parse_stamp_seconds(f[0], 1, StampSource::Times),
                    found => Err(LineError::columns(found, TIMES_EXPECTED)),
                }
                .map_err(|e| header_error(first, text).unwrap_or(e))
            }
        };
        let line = lines.line;
        let stamp_ns = parsed.map_err(|e| ReadError::new(path, Some(line), e.column, e.kind))?;
        order.check(stamp_ns, line).map_err(|kind| ReadError::new(path, Some(line), Some(1), kind))?;
        stamps.push(stamp_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::*;
    use super::*;
    use crate::time::NANOS_PER_SEC;
    use nalgebra::{Matrix3, Vector3};
    use std::io;

    #[test]
    fn reader_rejects_an_empty_file_as_no_poses() {
        for opts in [ReadOptions::default(), tum()] {
            let e = read_err("empty.txt", "", &opts);
            assert!(matches!(e.kind, ReadErrorKind::NoPoses), "{e:?}");
            assert_eq!(e.line, None);
            assert!(e.to_string().contains("empty.txt: no poses"), "{e}");
        }
    }

    #[test]
    fn reader_rejects_a_comment_only_file_as_no_poses() {
        for format in [None, Some(Format::Tum), Some(Format::Kitti), Some(Format::Euroc)] {
            let opts = ReadOptions { format, ..ReadOptions::default() };
            let e = read_err("header.csv", "#timestamp, x, y, z\n\n   \n# end\n", &opts);
            assert!(matches!(e.kind, ReadErrorKind::NoPoses), "{format:?}: {e:?}");
        }
    }

    #[test]
    fn reader_rejects_a_quaternion_with_norm_below_minimum_naming_line() {
        let e = read_err("zero.txt", format!("1 {IDENTITY_TAIL}\n2 0 0 0 0 0 0 0\n"), &tum());
        assert_eq!((e.line, e.column), (Some(2), Some(5)));
        assert!(matches!(e.kind, ReadErrorKind::QuaternionNorm { norm } if norm == 0.0), "{e:?}");
        let e = read_err("tiny.txt", "1 0 0 0 0 0 0 1e-7\n", &tum());
        assert!(matches!(e.kind, ReadErrorKind::QuaternionNorm { .. }), "{e:?}");
        // Just above the minimum is usable, and counted.
        let t = read_str("small.txt", "1 0 0 0 0 0 0 2e-6\n", &tum());
        assert_close(&t.poses[0].rotation, &Matrix3::identity());
        assert_eq!(t.input.quaternion_norm_warnings, 1);
    }

    #[test]
    fn reader_counts_but_normalizes_and_uses_quaternions_off_unit_norm() {
        let t = read_str("norms.txt", "1 0 0 0 0 0 0 1.0002\n2 0 0 0 0 0 0 1.01\n3 0 0 0 0 0 0.002 0.5\n", &tum());
        assert_eq!(t.len(), 3);
        assert_eq!(t.input.quaternion_norm_warnings, 2);
        let expected = (0.002f64.powi(2) + 0.25).sqrt();
        assert!((t.input.max_quaternion_norm_error - (1.0 - expected)).abs() < 1e-12);
        assert_close(&t.poses[1].rotation, &Matrix3::identity());
        assert!((t.poses[2].rotation.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn reader_rejects_decreasing_stamps_naming_both_lines() {
        let e = read_err("order.txt", tum_lines(&["1", "2", "# gap", "1.5"]), &tum());
        assert_eq!((e.line, e.column), (Some(4), Some(1)));
        assert!(
            matches!(
                e.kind,
                ReadErrorKind::DecreasingStamp {
                    row: RowKind::Line,
                    earlier_line: 2,
                    earlier_stamp_ns: 2_000_000_000,
                    stamp_ns: 1_500_000_000
                }
            ),
            "{e:?}"
        );
        let message = e.to_string();
        assert!(message.starts_with(&format!("{}:4:1: ", e.file.display())), "{message}");
        assert!(message.contains("stamp 1.500000000 s is earlier than stamp 2.000000000 s on line 2"), "{message}");
    }

    #[test]
    fn sort_option_sorts_stably_and_keeps_lines_consistent() {
        let text = "3 3 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 20 0 0 0 0 0 1\n2 21 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n";
        let t = read_str("unsorted.txt", text, &sorted());
        let s = NANOS_PER_SEC;
        assert_eq!(t.stamps_ns, Some(vec![0, s, 2 * s, 2 * s, 3 * s]));
        assert_eq!(t.lines, vec![5, 2, 3, 4, 1]);
        let xs: Vec<f64> = t.poses.iter().map(|p| p.translation.x).collect();
        assert_eq!(xs, vec![0.0, 1.0, 20.0, 21.0, 3.0]);
        assert!(t.input.sorted);
        assert_eq!(t.input.duplicate_stamps, vec![(3, 4)]);
    }

    #[test]
    fn sort_option_leaves_a_sorted_file_unflagged() {
        let t = read_str("inorder.txt", &tum_lines(&["1", "2", "3"]), &sorted());
        assert!(!t.input.sorted);
        assert_eq!(t.lines, vec![1, 2, 3]);
    }

    #[test]
    fn equal_consecutive_stamps_are_kept_and_recorded_with_their_lines() {
        let text = "1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n# c\n2 2 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n";
        let t = read_str("dups.txt", text, &ReadOptions::default());
        assert_eq!(t.len(), 6);
        assert_eq!(t.poses[1].translation.x, 1.0);
        assert_eq!(t.poses[2].translation.x, 2.0);
        assert_eq!(t.input.duplicate_stamps, vec![(2, 4), (5, 6), (6, 7)]);
        assert!(!t.input.sorted);
    }

    #[test]
    fn duplicate_stamps_are_recorded_after_sorting() {
        let t = read_str("dupsort.txt", &tum_lines(&["2", "1", "2"]), &sorted());
        assert_eq!(t.lines, vec![2, 1, 3]);
        assert_eq!(t.input.duplicate_stamps, vec![(1, 3)]);
    }

    #[test]
    fn missing_file_error_names_the_path_and_the_os_error() {
        let path = std::env::temp_dir().join("posegauge-formats-no-such-dir/missing.txt");
        let e = read_trajectory(&path, &ReadOptions::default()).expect_err("missing file");
        let ReadErrorKind::Open { error } = &e.kind else { panic!("{e:?}") };
        assert_eq!(error.kind(), io::ErrorKind::NotFound);
        let message = e.to_string();
        assert!(message.starts_with(&path.display().to_string()), "{message}");
        assert!(message.contains(&error.to_string()), "{message}");
        assert!(detect_format(&path).is_err());
    }

    #[test]
    fn kitti_reader_attaches_stamps_from_a_times_file() {
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "0.000000e+00\n1.037359e-01\n\n2.073381e-01\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let t = read(&poses.path, &opts);
        assert_eq!(t.stamps_ns, Some(vec![0, 103_735_900, 207_338_100]));
        assert_eq!(t.lines, vec![1, 2, 3]);
    }

    #[test]
    fn kitti_times_count_mismatch_names_both_files_and_counts() {
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "0\n0.1\n0.2\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_trajectory(&poses.path, &opts).expect_err("count mismatch");
        assert!(matches!(e.kind, ReadErrorKind::TimesCountMismatch { poses: 2, times: 3, .. }), "{e:?}");
        let message = e.to_string();
        assert!(message.contains(&format!("2 poses in {}", poses.path.display())), "{message}");
        assert!(message.contains(&format!("3 times in {}", times.path.display())), "{message}");
    }

    #[test]
    fn kitti_times_file_errors_name_the_times_file_and_line() {
        let poses = TempFile::new("kitti.txt", format!("{KITTI_IDENTITY}\n{KITTI_IDENTITY}\n"));
        let times = TempFile::new("times.txt", "0.5\n0.1\n");
        let mut opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_trajectory(&poses.path, &opts).expect_err("decreasing times");
        assert_eq!((e.file.as_path(), e.line), (times.path.as_path(), Some(2)));
        assert!(matches!(e.kind, ReadErrorKind::DecreasingStamp { earlier_line: 1, .. }), "{e:?}");
        opts.sort = true;
        let t = read(&poses.path, &opts);
        assert_eq!(t.stamps_ns, Some(vec![100_000_000, 500_000_000]));
        assert_eq!(t.lines, vec![2, 1]);
        assert!(t.input.sorted);
        let bad = TempFile::new("times.txt", "0.5 1\n");
        opts.kitti_times = Some(bad.path.clone());
        let e = read_trajectory(&poses.path, &opts).expect_err("two columns");
        assert_eq!((e.file.as_path(), e.line), (bad.path.as_path(), Some(1)));
        assert!(matches!(e.kind, ReadErrorKind::ColumnCount { found: 2, .. }), "{e:?}");
    }

    #[test]
    fn a_times_file_with_a_stamped_format_is_rejected() {
        let times = TempFile::new("times.txt", "0\n");
        let opts = ReadOptions { kitti_times: Some(times.path.clone()), ..ReadOptions::default() };
        let e = read_err("tum.txt", tum_lines(&["1"]), &opts);
        assert!(matches!(e.kind, ReadErrorKind::TimesWithoutKitti { format: Format::Tum }), "{e:?}");
    }

    #[test]
    fn reader_parses_a_generated_file_exactly() {
        const N: usize = 20_000;
        let base_ns: i64 = 1_700_000_000_123_456_789;
        let step_ns: i64 = 3_333_333;
        let mut text = String::from("# timestamp tx ty tz qx qy qz qw\n");
        let pose_of = |i: usize| {
            let a = i as f64 * 1e-3;
            let t = Vector3::new(i as f64 * 1e-3, -(i as f64) * 0.5, 1e5 + i as f64 / 7.0);
            (t, [0.0, 0.0, (a / 2.0).sin(), (a / 2.0).cos()], a)
        };
        for i in 0..N {
            let ns = base_ns + i as i64 * step_ns;
            let (t, q, _) = pose_of(i);
            let sep = if i % 2 == 0 { " " } else { "\t" };
            let stamp = if i % 3 == 0 {
                format!("{}.{:09}", ns / NANOS_PER_SEC, ns % NANOS_PER_SEC)
            } else {
                format!("{}.{:09}e0", ns / NANOS_PER_SEC, ns % NANOS_PER_SEC)
            };
            text.push_str(&format!(
                "{stamp}{sep}{:e}{sep}{}{sep}{:.17e}{sep}{:.18e}{sep}{:.18e}{sep}{:.18e}{sep}{:.18e}\n",
                t.x, t.y, t.z, q[0], q[1], q[2], q[3]
            ));
        }
        let file = TempFile::new("generated.txt", &text);
        let t = read(&file.path, &ReadOptions::default());
        assert_eq!(t.len(), N);
        let stamps = t.stamps_ns.as_ref().expect("stamps");
        for (i, ((&stamp, &line), pose)) in stamps.iter().zip(&t.lines).zip(&t.poses).enumerate() {
            assert_eq!(stamp, base_ns + i as i64 * step_ns, "stamp {i}");
            assert_eq!(u64::from(line), i as u64 + 2);
            let (tr, _, a) = pose_of(i);
            // Shortest round-trip and 18 significant digits both parse back exactly.
            assert_eq!(pose.translation, tr);
            let (s, c) = a.sin_cos();
            assert_close(&pose.rotation, &Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0));
        }
        assert!(t.input.max_quaternion_norm_error < 1e-15);
        assert_eq!(t.input.quaternion_norm_warnings, 0);
        assert!(t.input.duplicate_stamps.is_empty());
        // The streaming reader sees the same records.
        let streamed = RecordReader::new(open(&file.path).expect("open"), Format::Tum, &file.path)
            .collect::<Result<Vec<_>, _>>()
            .expect("valid");
        assert_eq!(streamed.len(), N);
        assert!(streamed.iter().zip(&t.poses).all(|(r, p)| r.pose == *p));
    }

    #[test]
    fn real_data_files_parse_with_the_documented_pose_counts() {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"));
        if !root.is_dir() {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true but the shared data folder {} is missing",
                root.display()
            );
            println!("skipping: shared data folder {} not found", root.display());
            return;
        }
        let rp = "rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp";
        let mh04 = format!("{rp}/laptop_vislam_rp_MH_04/stamped_groundtruth.txt");
        let v102 = format!("{rp}/laptop_vislam_rp_V1_02/stamped_groundtruth.txt");
        let files: [(&str, Format, usize); 16] = [
            ("evo/KITTI_00_ORB.txt", Format::Kitti, 4541),
            ("evo/KITTI_00_SPTAM.txt", Format::Kitti, 4541),
            ("evo/KITTI_00_gt.txt", Format::Kitti, 4541),
            ("evo/V102.txt", Format::Tum, 807),
            ("evo/V102_groundtruth.csv", Format::Euroc, 16702),
            ("evo/fr2_desk_ORB.txt", Format::Tum, 2893),
            ("evo/fr2_desk_ORB_kf_mono.txt", Format::Tum, 157),
            ("evo/fr2_desk_groundtruth.txt", Format::Tum, 20957),
            ("evo/freiburg1_xyz-ORB_kf_mono.txt", Format::Tum, 32),
            ("evo/freiburg1_xyz-groundtruth.txt", Format::Tum, 3000),
            ("evo/freiburg1_xyz-rgbdslam.txt", Format::Tum, 788),
            ("evo/freiburg1_xyz-rgbdslam_drift.txt", Format::Tum, 788),
            ("evo/freiburg1_xyz-rgbdslam_drift_short.txt", Format::Tum, 40),
            ("evo/georeferenced.tum", Format::Tum, 1000),
            (&mh04, Format::Tum, 19753),
            (&v102, Format::Tum, 16702),
        ];
        for (name, format, count) in files {
            let path = root.join(name);
            assert_eq!(detect_format(&path).unwrap_or_else(|e| panic!("{e}")), format, "{name}");
            let t = read(&path, &ReadOptions::default());
            assert_eq!(t.len(), count, "{name}");
            assert_eq!(t.stamps_ns.is_some(), format.has_stamps(), "{name}");
            assert_eq!(t.input.quaternion_norm_warnings, 0, "{name}");
            assert!(t.input.hints.is_empty(), "{name}: {:?}", t.input.hints);
            assert!(t.input.max_quaternion_norm_error < 3e-4, "{name}");
            assert!(t.path_length_m() > 0.0, "{name}");
        }
        // The KITTI times file is a one-column file: no pose format.
        let times = detect_format(&root.join("evo/KITTI_00_gt_times.txt")).expect_err("times");
        assert!(matches!(times.kind, ReadErrorKind::UnknownLayout { found: 1 }), "{times:?}");

        let kitti = ReadOptions { kitti_times: Some(root.join("evo/KITTI_00_gt_times.txt")), ..ReadOptions::default() };
        let t = read(&root.join("evo/KITTI_00_gt.txt"), &kitti);
        let stamps = t.stamps_ns.as_ref().expect("stamps from the times file");
        assert_eq!(stamps.len(), 4541);
        assert_eq!(&stamps[..2], &[0, 103_735_900]);

        let t = read(&root.join("evo/V102.txt"), &ReadOptions::default());
        assert_eq!(t.input.duplicate_stamps, vec![(432, 433), (683, 684), (735, 736), (787, 788)]);
        let t = read(&root.join("evo/fr2_desk_groundtruth.txt"), &ReadOptions::default());
        assert_eq!(t.input.duplicate_stamps, vec![(10862, 10863)]);
        let t = read(&root.join("evo/V102_groundtruth.csv"), &ReadOptions::default());
        assert_eq!(t.stamps_ns.as_ref().map(|s| s[0]), Some(1_403_715_524_907_143_168));
        let tum_gt = read(&root.join(&v102), &ReadOptions::default());
        assert!((t.poses[0].rotation - tum_gt.poses[0].rotation).norm() < 1e-6);

        // Every rpg estimate parses.
        let mut estimates = 0;
        for seq in [
            "vislam_rp/laptop_vislam_rp_MH_04",
            "vislam_rp/laptop_vislam_rp_V1_02",
            "vislam_ba/laptop_vislam_ba_MH_04",
            "vislam_ba/laptop_vislam_ba_V1_02",
        ] {
            let dir = root.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop").join(seq);
            for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
                let path = entry.expect("dir entry").path();
                let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
                if name.starts_with("stamped_") && name.contains("estimate") {
                    let t = read(&path, &ReadOptions::default());
                    assert!((179..=1452).contains(&t.len()), "{}: {}", path.display(), t.len());
                    assert!(t.input.hints.is_empty(), "{}: {:?}", path.display(), t.input.hints);
                    estimates += 1;
                }
            }
        }
        assert_eq!(estimates, 40);
    }
}
