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

use super::{Format, Seconds};
use crate::pose::matrix_to_quaternion;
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
