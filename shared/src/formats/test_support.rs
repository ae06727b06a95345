//! Temporary files and readers for the tests of the readers.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Matrix3;

use super::{Format, ReadError, ReadOptions, read_trajectory};
use crate::trajectory::Trajectory;

/// A file in its own fresh temporary directory, removed on drop.
pub(crate) struct TempFile {
    pub(crate) dir: PathBuf,
    pub(crate) path: PathBuf,
}

impl TempFile {
    pub(crate) fn new(name: &str, contents: impl AsRef<[u8]>) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "posegauge-formats-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).expect("create temp dir");
        let path = dir.join(name);
        std::fs::write(&path, contents).expect("write temp file");
        Self { dir, path }
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

pub(crate) fn read(path: &Path, opts: &ReadOptions) -> Trajectory {
    read_trajectory(path, opts).unwrap_or_else(|e| panic!("{e}"))
}

pub(crate) fn read_str(name: &str, contents: &str, opts: &ReadOptions) -> Trajectory {
    let file = TempFile::new(name, contents);
    read(&file.path, opts)
}

pub(crate) fn read_err(name: &str, contents: impl AsRef<[u8]>, opts: &ReadOptions) -> ReadError {
    let file = TempFile::new(name, contents);
    match read_trajectory(&file.path, opts) {
        Ok(t) => panic!("expected an error, read {} poses", t.len()),
        Err(e) => e,
    }
}

pub(crate) fn tum() -> ReadOptions {
    ReadOptions { format: Some(Format::Tum), ..ReadOptions::default() }
}

pub(crate) fn sorted() -> ReadOptions {
    ReadOptions { sort: true, ..ReadOptions::default() }
}

pub(crate) const IDENTITY_TAIL: &str = "0 0 0 0 0 0 1";
pub(crate) const KITTI_IDENTITY: &str = "1 0 0 0 0 1 0 0 0 0 1 0";
pub(crate) const EUROC_IDENTITY_TAIL: &str = "0,0,0,1,0,0,0";

pub(crate) fn tum_lines(stamps: &[&str]) -> String {
    stamps.iter().map(|s| format!("{s} {IDENTITY_TAIL}\n")).collect()
}

pub(crate) fn assert_close(a: &Matrix3<f64>, b: &Matrix3<f64>) {
    assert!((a - b).norm() < 1e-12, "{a} != {b}");
}

pub(crate) fn hint_codes(t: &Trajectory) -> Vec<&str> {
    t.input.hints.iter().map(|h| h.code.as_ref()).collect()
}
