//! What `posegauge monitor` is asked to do ([`MonitorOptions`], [`ExitOn`]) and how it ended
//! ([`Outcome`], with the exit status of each end).

use posegauge_shared::wire::health_levels;
use std::path::PathBuf;

/// `--exit-on`: the health level at which the monitor exits 4.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExitOn {
    /// WARN or ERROR.
    Warn,
    /// ERROR.
    Error,
}

impl ExitOn {
    pub(super) fn level(self) -> u32 {
        match self {
            ExitOn::Warn => health_levels::WARN,
            ExitOn::Error => health_levels::ERROR,
        }
    }
}

/// Options of `posegauge monitor`.
#[derive(Debug, Clone)]
pub struct MonitorOptions {
    /// Topics to watch (validated, without duplicates).
    pub topics: Vec<String>,
    /// Write JSON lines here (`-`: stdout).
    pub json_lines: Option<PathBuf>,
    /// Exit 4 when a topic reaches this level.
    pub exit_on: Option<ExitOn>,
    /// Exit 3 when an unfinished topic sends nothing (valid) for this long, nanoseconds.
    pub idle_timeout_ns: Option<i64>,
}

/// Why the monitor ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Every topic's evaluator sent its final snapshot.
    Finished,
    /// A topic that had not finished sent nothing for the idle timeout.
    IdleTimeout {
        /// That topic.
        topic: String,
    },
    /// A topic reached the `--exit-on` level.
    ExitOn {
        /// That topic.
        topic: String,
        /// What reached it (rule, level, value).
        what: String,
    },
    /// SIGINT or SIGTERM.
    Interrupted,
}

impl Outcome {
    /// The exit status (after_help of `posegauge monitor`).
    pub fn status(&self) -> u8 {
        match self {
            Outcome::Finished => 0,
            Outcome::IdleTimeout { .. } => 3,
            Outcome::ExitOn { .. } => 4,
            Outcome::Interrupted => 130,
        }
    }

    pub(super) fn reason(&self) -> &'static str {
        match self {
            Outcome::Finished => "finished",
            Outcome::IdleTimeout { .. } => "idle_timeout",
            Outcome::ExitOn { .. } => "exit_on",
            Outcome::Interrupted => "interrupted",
        }
    }

    pub(super) fn topic(&self) -> Option<&str> {
        match self {
            Outcome::IdleTimeout { topic } | Outcome::ExitOn { topic, .. } => Some(topic),
            Outcome::Finished | Outcome::Interrupted => None,
        }
    }
}
