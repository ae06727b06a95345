//! Why an evaluation (batch or stream) cannot produce a report: a leaf both drivers import.

use crate::align::AlignError;
use crate::associate::AssociateError;
use crate::options::{OptionsError, PairError};

/// Why an evaluation cannot produce a report.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Options outside their limits.
    #[error(transparent)]
    Options(#[from] OptionsError),
    /// Association impossible.
    #[error(transparent)]
    Associate(#[from] AssociateError),
    /// `--t-offset auto` found no offset it can stand by.
    #[error("--t-offset auto: {0}")]
    Offset(#[from] crate::offset::OffsetError),
    /// `--subt-scorer` cannot run on this pair.
    #[error(transparent)]
    Subt(#[from] crate::subt::SubtError),
    /// No pose matched.
    #[error("no estimate pose matched the reference: {0}")]
    NoMatches(String),
    /// Alignment impossible.
    #[error(transparent)]
    Align(#[from] AlignError),
    /// RPE pairs impossible.
    #[error(transparent)]
    Pairs(#[from] PairError),
    /// The RPE delta, or the KITTI/rpg segment lengths, give no pair at all.
    #[error("{0}")]
    NoPairs(String),
    /// The robustness metric has no reference velocity.
    #[error(
        "the reference has no valid velocity sample: it needs 4 consecutive valid knots (knot spacing {spacing_s} s, max gap {gap_s} s)"
    )]
    NoReferenceVelocity {
        /// Knot spacing, s.
        spacing_s: f64,
        /// Max gap, s.
        gap_s: f64,
    },
}
