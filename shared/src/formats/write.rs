//! Trajectory writers: the inverse of the readers, so that a written file reads back to the same
//! poses (rotations to the last bits of `f64`, translations exactly) and the same stamps (exact to
//! the nanosecond).
//!
//! * **TUM**: `# timestamp tx ty tz qx qy qz qw` then one line a pose, the stamp as exact decimal
//!   seconds (`1403715524.907143168`), numbers in the shortest form that parses back to the same
//!   `f64`, the quaternion scalar-last from [`crate::pose::matrix_to_quaternion`].
//! * **KITTI**: the 3×4 `[R | t]` row-major, 12 numbers a line, the matrix as stored. KITTI rows
//!   have no stamps: when the trajectory has them they go to a times file beside the pose file
//!   ([`kitti_times_path`]: `out.txt` → `out_times.txt`, one exact decimal-seconds time a line, the
//!   layout of `KITTI_00_gt_times.txt`; read them back with `--kitti-times`).
//! * **EuRoC csv**: the header `#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],
//!   q_RS_x [],q_RS_y [],q_RS_z []`, then `ns,px,py,pz,qw,qx,qy,qz` with integer nanosecond stamps.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use super::Format;
use crate::pose::matrix_to_quaternion;
use crate::time::Seconds;
use crate::trajectory::Trajectory;

/// The EuRoC header line the writer puts first (without the line end).
pub const EUROC_HEADER: &str =
    "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []";
/// The TUM header line the writer puts first (without the line end).
pub const TUM_HEADER: &str = "# timestamp tx ty tz qx qy qz qw";

/// What [`write_trajectory`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Written {
    /// The pose file.
    pub path: PathBuf,
    /// Its format.
    pub format: Format,
    /// Poses written.
    pub poses: usize,
    /// For KITTI: the times file written beside the pose file ([`kitti_times_path`]), when the
    /// trajectory had stamps; `None` when it had none (nothing was dropped).
    pub times_file: Option<PathBuf>,
}

/// A trajectory that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", .file.display())]
pub struct WriteError {
    /// The file at fault.
    pub file: PathBuf,
    /// Why.
    pub kind: WriteErrorKind,
}

/// Why a trajectory could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteErrorKind {
    /// The format needs stamps and the trajectory has none (a KITTI file read without a times file).
    #[error("cannot write {format}: the trajectory has no stamps (a KITTI file read without --kitti-times)")]
    NoStamps {
        /// The format asked for.
        format: Format,
    },
    /// Creating or writing the file failed.
    #[error("cannot write the file: {0}")]
    Io(io::Error),
}

/// Where [`write_trajectory`] puts the stamps of a KITTI file: beside it, the file stem with
/// `_times.txt` (`poses/out.kitti` → `poses/out_times.txt`, as `KITTI_00_gt.txt` and
/// `KITTI_00_gt_times.txt`).
pub fn kitti_times_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!("{stem}_times.txt"))
}

/// Writes `trajectory` to `path` in `format` (created or truncated), see the module docs. For
/// KITTI with stamps, also writes the times file [`kitti_times_path`]. TUM and EuRoC need stamps
/// ([`WriteErrorKind::NoStamps`] otherwise; nothing is created then).
pub fn write_trajectory(path: &Path, trajectory: &Trajectory, format: Format) -> Result<Written, WriteError> {
    let error = |file: &Path, kind| WriteError { file: file.to_path_buf(), kind };
    if format.has_stamps() && trajectory.stamps_ns.is_none() {
        return Err(error(path, WriteErrorKind::NoStamps { format }));
    }
    let create = |file: &Path| File::create(file).map(BufWriter::new).map_err(|e| error(file, WriteErrorKind::Io(e)));
    let finish = |file: &Path, out: BufWriter<File>| {
        out.into_inner()
            .map_err(io::IntoInnerError::into_error)
            .and_then(|f| f.sync_all())
            .map_err(|e| error(file, WriteErrorKind::Io(e)))
    };
    let mut out = create(path)?;
    write_trajectory_to(&mut out, trajectory, format).map_err(|e| error(path, e.kind))?;
    finish(path, out)?;
    let times_file = match (&trajectory.stamps_ns, format) {
        (Some(stamps), Format::Kitti) => {
            let times = kitti_times_path(path);
            let mut out = create(&times)?;
            stamps
                .iter()
                .try_for_each(|&ns| writeln!(out, "{}", Seconds(ns)))
                .map_err(|e| error(&times, WriteErrorKind::Io(e)))?;
            finish(&times, out)?;
            Some(times)
        }
        _ => None,
    };
    Ok(Written { path: path.to_path_buf(), format, poses: trajectory.len(), times_file })
}

/// Writes the pose rows of `trajectory` in `format` to `out` (KITTI: the poses only, no stamps).
/// `Err` with [`WriteErrorKind::NoStamps`] (before writing anything) or an I/O error; the error's
/// `file` is empty.
pub fn write_trajectory_to(out: &mut impl Write, trajectory: &Trajectory, format: Format) -> Result<(), WriteError> {
    let error = |kind| WriteError { file: PathBuf::new(), kind };
    let stamps = match (format.has_stamps(), &trajectory.stamps_ns) {
        (true, None) => return Err(error(WriteErrorKind::NoStamps { format })),
        (_, stamps) => stamps.as_deref(),
    };
    let mut line = String::with_capacity(256);
    let io = |e| error(WriteErrorKind::Io(e));
    match format {
        Format::Tum => writeln!(out, "{TUM_HEADER}").map_err(io)?,
        Format::Euroc => writeln!(out, "{EUROC_HEADER}").map_err(io)?,
        Format::Kitti => {}
    }
    for (i, pose) in trajectory.poses.iter().enumerate() {
        line.clear();
        let t = &pose.translation;
        let stamp = stamps.map(|s| s[i]).unwrap_or_default();
        // `{:?}` of an f64 is its shortest form that parses back to the same value.
        let _ = match format {
            Format::Tum => {
                let q = matrix_to_quaternion(&pose.rotation);
                write!(line, "{} {:?} {:?} {:?} {:?} {:?} {:?} {:?}", Seconds(stamp), t.x, t.y, t.z, q.i, q.j, q.k, q.w)
            }
            Format::Euroc => {
                let q = matrix_to_quaternion(&pose.rotation);
                write!(line, "{stamp},{:?},{:?},{:?},{:?},{:?},{:?},{:?}", t.x, t.y, t.z, q.w, q.i, q.j, q.k)
            }
            Format::Kitti => {
                let r = &pose.rotation;
                write!(
                    line,
                    "{:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
                    r[(0, 0)],
                    r[(0, 1)],
                    r[(0, 2)],
                    t.x,
                    r[(1, 0)],
                    r[(1, 1)],
                    r[(1, 2)],
                    t.y,
                    r[(2, 0)],
                    r[(2, 1)],
                    r[(2, 2)],
                    t.z
                )
            }
        };
        line.push('\n');
        out.write_all(line.as_bytes()).map_err(io)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{ReadOptions, detect_format};
    use super::*;

    /// Reads `t` back after writing it as `format`: same stamps, translations and rotations.
    fn assert_round_trip(t: &Trajectory, format: Format, dir: &Path, rotation_tol: f64) {
        let out = dir.join(format!("out.{}", format.name()));
        let written = write_trajectory(&out, t, format).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(written.poses, t.len());
        let opts = ReadOptions { kitti_times: written.times_file.clone(), ..ReadOptions::default() };
        assert_eq!(detect_format(&out).expect("detect"), format);
        let back = read(&out, &opts);
        assert!(back.input.hints.is_empty(), "{:?}", back.input.hints);
        assert_eq!(back.stamps_ns, t.stamps_ns, "{format}");
        assert_eq!(back.len(), t.len());
        for (a, b) in t.poses.iter().zip(&back.poses) {
            assert_eq!(a.translation, b.translation, "{format}");
            assert!((a.rotation - b.rotation).norm() <= rotation_tol, "{format}: {}", (a.rotation - b.rotation).norm());
        }
    }

    #[test]
    fn writers_round_trip_every_format_exactly() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let text = format!(
            "-0.5 1e-7 -2.5e7 3 0 0 {h} {h}\n1403715524.907143168 0.1 0.2 0.30000000000000004 0.1 0.2 0.3 0.9\n1403715524.907143168 1 2 3 0 0 0 1\n"
        );
        let file = TempFile::new("src.txt", &text);
        let t = read(&file.path, &ReadOptions::default());
        for format in Format::ALL {
            assert_round_trip(&t, format, &file.dir, 1e-14);
        }
        // KITTI stamps go to the times file beside; without stamps, TUM and EuRoC are refused.
        let written = write_trajectory(&file.dir.join("k.kitti"), &t, Format::Kitti).expect("write");
        assert_eq!(written.times_file.as_deref(), Some(file.dir.join("k_times.txt").as_path()));
        let times = std::fs::read_to_string(file.dir.join("k_times.txt")).expect("times");
        assert_eq!(times.lines().collect::<Vec<_>>(), ["-0.500000000", "1403715524.907143168", "1403715524.907143168"]);
        let stampless = Trajectory { stamps_ns: None, ..t.clone() };
        let e = write_trajectory(&file.dir.join("x.txt"), &stampless, Format::Tum).expect_err("no stamps");
        assert!(matches!(e.kind, WriteErrorKind::NoStamps { format: Format::Tum }), "{e:?}");
        assert!(!file.dir.join("x.txt").exists());
        let written = write_trajectory(&file.dir.join("n.kitti"), &stampless, Format::Kitti).expect("write");
        assert_eq!(written.times_file, None);
        // The EuRoC header, and the TUM layout.
        let mut euroc = Vec::new();
        write_trajectory_to(&mut euroc, &t, Format::Euroc).expect("write");
        let euroc = String::from_utf8(euroc).expect("utf-8");
        assert!(euroc.starts_with("#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n-500000000,1e-7,-25000000.0,3.0,"), "{euroc}");
        let mut tum = Vec::new();
        write_trajectory_to(&mut tum, &t, Format::Tum).expect("write");
        let tum = String::from_utf8(tum).expect("utf-8");
        assert!(tum.lines().nth(3).expect("line 4").starts_with("1403715524.907143168 1.0 2.0 3.0 "), "{tum}");
    }

    #[test]
    fn writers_round_trip_the_real_data_files() {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"));
        if !root.is_dir() {
            println!("skipping: shared data folder {} not found", root.display());
            return;
        }
        let dir = TempFile::new("marker", "");
        let kitti_times =
            ReadOptions { kitti_times: Some(root.join("evo/KITTI_00_gt_times.txt")), ..ReadOptions::default() };
        for (name, opts) in [
            ("evo/V102.txt", ReadOptions::default()),
            ("evo/V102_groundtruth.csv", ReadOptions::default()),
            ("evo/fr2_desk_groundtruth.txt", ReadOptions::default()),
            ("evo/georeferenced.tum", ReadOptions::default()),
            ("evo/KITTI_00_gt.txt", kitti_times),
        ] {
            let t = read(&root.join(name), &opts);
            for format in Format::ALL {
                // KITTI rotations are orthonormal to ~1e-7 only: as a quaternion they become the
                // nearest rotation; stored as a matrix they stay as given.
                let tol = if name.contains("KITTI") && format != Format::Kitti { 1e-6 } else { 1e-14 };
                assert_round_trip(&t, format, &dir.dir, tol);
            }
        }
    }
}
