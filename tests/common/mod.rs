//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod compare;
pub mod domain;
pub mod schema;

use std::path::PathBuf;

/// `../shared/data` beside the repository, or `None` (with a message) when it is absent.
/// Panics when absent and `CI=true`: CI must run every data test.
pub fn shared_data() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if dir.join("evo_reference_results.csv").is_file() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("../shared/data is missing at {} and CI=true: data tests must run in CI", dir.display());
    }
    eprintln!("skipping: ../shared/data is absent ({})", dir.display());
    None
}

/// `python3` with the iceoryx2 binding and the repository's `python/` on the path, or `None`
/// (with a message) when the binding is missing; a failure instead when `CI=true` (.ci/run
/// installs `iceoryx2==0.10.*`).
pub fn python() -> Option<std::process::Command> {
    let probe = std::process::Command::new("python3").args(["-c", "import iceoryx2"]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("python3 with the iceoryx2 binding is missing and CI=true (.ci/run installs iceoryx2==0.10.*)");
        }
        eprintln!("skipping: python3 cannot import iceoryx2 (pip install 'iceoryx2==0.10.*')");
        return None;
    }
    let mut cmd = std::process::Command::new("python3");
    cmd.env("PYTHONPATH", PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python")).env("PYTHONDONTWRITEBYTECODE", "1");
    Some(cmd)
}

/// Whether python3 imports evo 1.38 with its command-line and RPE modules, with a message when
/// not; a failure instead when `CI=true` (.ci/run installs evo==1.38.0).
pub fn evo_available() -> bool {
    let probe = std::process::Command::new("python3")
        .args([
            "-c",
            "import evo, evo.cli.ape, evo.cli.rpe, evo.main_rpe; assert evo.__version__.lstrip('v').startswith('1.38'), evo.__version__",
        ])
        .output();
    if probe.as_ref().is_ok_and(|o| o.status.success()) {
        return true;
    }
    let why = probe.map_or_else(|e| e.to_string(), |o| String::from_utf8_lossy(&o.stderr).into_owned());
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("python3 cannot import evo 1.38 and CI=true (.ci/run installs evo==1.38.0): {why}");
    }
    eprintln!("skipping: python3 cannot import evo 1.38 (pip install evo==1.38.0): {why}");
    false
}

/// Relative difference `|a − b| / max(|b|, tiny)`.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// The `posegauge` binary built for this test run.
pub fn posegauge() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_posegauge"))
}

/// A topic no other test (or test run) uses: process id, a counter and the test's name.
pub fn unique_topic(name: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    format!("test-{}-{}-{name}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// Waits for `child`, killing it after `limit` (a hang guard for tests that start processes, not a
/// timing assertion): returns its exit status, or `None` when it had to be killed.
pub fn wait_or_kill(child: &mut std::process::Child, limit: std::time::Duration) -> Option<std::process::ExitStatus> {
    let start = std::time::Instant::now();
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// A scratch folder for one test, removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A new empty folder named after the test.
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("posegauge-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch folder");
        Self(dir)
    }

    /// A path inside the folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }

    /// Writes `contents` to `file` in the folder and returns its path.
    pub fn file(&self, file: &str, contents: &str) -> PathBuf {
        let path = self.path(file);
        std::fs::write(&path, contents).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A uniform draw in `[−1, 1)` from the project's one generator.
pub fn unit(rng: &mut posegauge_shared::rng::SplitMix64) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// Appends a TUM line to `out`: the stamp exact to the ns, the position, and the quaternion
/// `x y z w` of intrinsic yaw, pitch, roll angles `ypr` (radians).
pub fn tum_line(out: &mut String, t_ns: i64, p: [f64; 3], ypr: [f64; 3]) {
    use std::fmt::Write as _;
    let (y, pi, r) = (ypr[0] / 2.0, ypr[1] / 2.0, ypr[2] / 2.0);
    let (cy, sy, cp, sp, cr, sr) = (y.cos(), y.sin(), pi.cos(), pi.sin(), r.cos(), r.sin());
    let q = [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ];
    let (s, ns) = (t_ns.div_euclid(1_000_000_000), t_ns.rem_euclid(1_000_000_000));
    let _ = writeln!(
        out,
        "{s}.{ns:09} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}",
        p[0], p[1], p[2], q[0], q[1], q[2], q[3]
    );
}
