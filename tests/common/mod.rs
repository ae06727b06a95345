//! Helpers shared by the integration tests.
#![allow(dead_code)]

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

/// Relative difference `|a − b| / max(|b|, tiny)`.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// The `posegauge` binary built for this test run.
pub fn posegauge() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_posegauge"))
}
