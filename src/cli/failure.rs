//! How a command fails: [`Failure`] is an error with the exit status it maps to (2 bad usage or
//! bad input, 1 anything else, and the statuses a command documents in its `after_help`), and the
//! helpers every command uses to build one: [`bad_input`], [`other`], [`plot_failure`] for a
//! figure, and [`write_json`] for a report written to a file or stdout. `main` prints the error and
//! exits with the status.

use anyhow::Context as _;
use std::io::Write as _;
use std::path::Path;

/// A failure with its exit status.
pub(crate) struct Failure {
    pub(crate) status: u8,
    pub(crate) error: anyhow::Error,
}

/// Exit 2: bad usage or bad input; the message says what was wrong.
pub(crate) fn bad_input(error: impl Into<anyhow::Error>) -> Failure {
    Failure { status: 2, error: error.into() }
}

/// Exit 1: any other failure.
pub(crate) fn other(error: impl Into<anyhow::Error>) -> Failure {
    Failure { status: 1, error: error.into() }
}

/// Whether `--json PATH` is `-`: the report goes to stdout, which then gets nothing else.
pub(super) fn is_stdout(path: Option<&Path>) -> bool {
    path.is_some_and(|p| p.as_os_str() == "-")
}

/// Writes `report` as pretty JSON to `path` (`-`: stdout).
pub(super) fn write_json(report: &impl serde::Serialize, path: &Path) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(report).map_err(other)?;
    if is_stdout(Some(path)) {
        writeln!(std::io::stdout().lock(), "{text}").map_err(other)
    } else {
        std::fs::write(path, text + "\n")
            .with_context(|| format!("writing the report to {}", path.display()))
            .map_err(other)
    }
}

/// A figure that could not be drawn: exit 2 when its input was bad, 1 otherwise.
pub(super) fn plot_failure(error: anyhow::Error) -> Failure {
    let status = if error.is::<crate::plot::PlotInputError>() { 2 } else { 1 };
    Failure { status, error }
}
