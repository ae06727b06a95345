//! Replay of two trajectories as one stream in stamp order, paced against absolute deadlines,
//! through one [`Producer`] per stream.
//!
//! * Order: reference and estimate samples are interleaved by stamp (the reference first on a
//!   tie), as a recorder would have seen them.
//! * Confidence: each estimate pose may carry the estimator's confidence (`HAS_CONFIDENCE`), one
//!   value per estimate pose (a scenario's [`crate::scenario::Scenario::estimate_confidence`]).
//! * Pacing: sample `k` is due at `start + (stamp_k − stamp_0)/rate` on the injected [`Clock`]:
//!   absolute deadlines, so a late sample does not delay the next ones (hardware-in-the-loop).
//!   [`Pacing::Max`] sends as fast as the transport takes them.
//! * Delivery: [`Delivery::Lossless`] waits for a subscriber on every stream before the first
//!   sample and blocks while the evaluator's buffer is full (the producer re-sends; see
//!   [`Producer`]); [`Delivery::Lossy`] never blocks and the evaluator counts the gaps in the
//!   sequence numbers. End of stream is an explicit sample per stream; afterwards the replay stays
//!   until the evaluator's final metrics snapshot says it has everything (or the linger time ends).
//! * Timing: `pacing_error` (deadline → the moment the sample goes to the transport, on the
//!   injected clock) in a bounded HdrHistogram ([`posegauge_shared::timing`]), written as a
//!   `.hgrm` file and an interval log on request. It is not corrected for coordinated omission,
//!   on purpose: the deadlines are absolute, so the samples due during a stall are still sent,
//!   late, and each records its own lateness (`v`, then `v − T`, `v − 2T`, … by itself); adding
//!   HdrHistogram's synthetic `v − T, v − 2T, …` would count every stall twice.

use crate::producer::{OutPose, Producer, ProducerError, ProducerOptions};
use posegauge_shared::Trajectory;
use posegauge_shared::clock::{Clock, elapsed_ns, monotonic_now_ns};
use posegauge_shared::pose::Pose;
use posegauge_shared::timing::{IntervalLog, Series, SeriesSummary, TimingWriteError, write_hgrm};
use posegauge_shared::wire::{Stream, WireError};
use std::path::PathBuf;

/// How fast samples go out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// At `rate` × recorded speed (1.0 = real time).
    Rate(f64),
    /// As fast as possible.
    Max,
}

pub use crate::producer::Delivery;

/// Options of a replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Topic.
    pub topic: String,
    /// Pacing.
    pub pacing: Pacing,
    /// Delivery.
    pub delivery: Delivery,
    /// Wait for an evaluator on every stream before the first sample (always so when lossless).
    pub wait_for_evaluator: bool,
    /// Lossless: when the evaluator goes away, wait up to the connect timeout for a new one and
    /// go on (it reports what it missed) instead of failing with `EvaluatorGone`.
    pub await_new_evaluator: bool,
    /// How long the replay waits for an evaluator to connect, nanoseconds.
    pub connect_timeout_ns: i64,
    /// How long the publisher stays after end of stream for the evaluator to confirm, nanoseconds.
    pub linger_ns: i64,
    /// Notify the evaluator at least every this many samples when not paced (every sample when
    /// paced): fewer wake-ups at full speed.
    pub notify_every: u32,
    /// Write the pacing error's percentile distribution to `DIR/pacing_error.hgrm`.
    pub hgrm: Option<PathBuf>,
    /// Write an HdrHistogram interval log of the pacing error (one interval a second).
    pub hlog: Option<PathBuf>,
}

impl ReplayOptions {
    /// Defaults for `topic`: real time, lossy, 30 s connect timeout, 10 s linger.
    pub fn new(topic: impl Into<String>) -> Self {
        Self {
            topic: topic.into(),
            pacing: Pacing::Rate(1.0),
            delivery: Delivery::Lossy,
            wait_for_evaluator: false,
            await_new_evaluator: false,
            connect_timeout_ns: 30_000_000_000,
            linger_ns: 10_000_000_000,
            notify_every: 64,
            hgrm: None,
            hlog: None,
        }
    }
}

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    /// Reference samples sent.
    pub reference_sent: u64,
    /// Estimate samples sent.
    pub estimate_sent: u64,
    /// Wall time from the first to the last sample, nanoseconds.
    pub duration_ns: i64,
    /// Largest lateness against the pacing deadline, nanoseconds (0 for `Max`).
    pub max_pacing_error_ns: i64,
    /// Lateness against the pacing deadline of every sample, nanoseconds (empty for `Max`).
    pub pacing_error: SeriesSummary,
    /// Poses that reached at least one evaluator ([`Producer::delivered`], both streams): 0
    /// after a lossy replay means no evaluator saw any of it.
    pub delivered: u64,
    /// An evaluator confirmed end of stream with its final snapshot, having consumed the end of
    /// stream (an evaluator stopped early does not confirm).
    pub confirmed: bool,
    /// The replay stopped early on SIGINT/SIGTERM.
    pub interrupted: bool,
}

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A trajectory has no stamps.
    #[error("{0} has no stamps: live replay needs stamps (give KITTI files --kitti-times)")]
    NoStamps(&'static str),
    /// Nothing to send.
    #[error("nothing to replay: give a reference, an estimate or a scenario")]
    Empty,
    /// The rate is unusable.
    #[error("invalid rate {0}: expected a positive, finite factor")]
    InvalidRate(f64),
    /// Wire set-up.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// A timing file (`hgrm`, `hlog`) could not be written.
    #[error(transparent)]
    Timing(#[from] TimingWriteError),
    /// No evaluator connected in time.
    #[error("no evaluator subscribed to {0} within the connect timeout")]
    NoEvaluator(String),
    /// A lossless replay lost its evaluator.
    #[error("the evaluator of {0} went away during a lossless replay")]
    EvaluatorGone(String),
    /// The estimate confidence does not have one value per estimate pose.
    #[error("{confidence} confidence values for {poses} estimate poses: expected one per pose")]
    ConfidenceLength {
        /// Number of confidence values given.
        confidence: usize,
        /// Number of estimate poses.
        poses: usize,
    },
    /// A stream's producer failed.
    #[error(transparent)]
    Producer(ProducerError),
}

impl From<ProducerError> for ReplayError {
    fn from(e: ProducerError) -> Self {
        match e {
            ProducerError::NoEvaluator(s) => ReplayError::NoEvaluator(s),
            ProducerError::EvaluatorGone(s) => ReplayError::EvaluatorGone(s),
            ProducerError::Wire(w) => ReplayError::Wire(w),
            other => ReplayError::Producer(other),
        }
    }
}

/// One sample of the merged stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item<'a> {
    /// Which stream.
    pub stream: Stream,
    /// Stamp, nanoseconds.
    pub stamp_ns: i64,
    /// Pose.
    pub pose: &'a Pose,
    /// The sample's index in its own trajectory.
    pub index: usize,
}

/// The samples of both trajectories in stamp order, reference first on ties.
pub fn merged<'a>(
    reference: Option<&'a Trajectory>,
    estimate: Option<&'a Trajectory>,
) -> Result<impl Iterator<Item = Item<'a>> + 'a, ReplayError> {
    let side = |t: Option<&'a Trajectory>, name: &'static str| -> Result<(&'a [i64], &'a [Pose]), ReplayError> {
        match t {
            None => Ok((&[], &[])),
            Some(t) => Ok((t.stamps_ns.as_deref().ok_or(ReplayError::NoStamps(name))?, &t.poses)),
        }
    };
    let (rs, rp) = side(reference, "the reference")?;
    let (es, ep) = side(estimate, "the estimate")?;
    if rs.is_empty() && es.is_empty() {
        return Err(ReplayError::Empty);
    }
    let (mut i, mut j) = (0, 0);
    Ok(std::iter::from_fn(move || {
        let take_reference = match (rs.get(i), es.get(j)) {
            (Some(a), Some(b)) => a <= b,
            (Some(_), None) => true,
            (None, Some(_)) => false,
            (None, None) => return None,
        };
        Some(if take_reference {
            i += 1;
            Item { stream: Stream::Reference, stamp_ns: rs[i - 1], pose: &rp[i - 1], index: i - 1 }
        } else {
            j += 1;
            Item { stream: Stream::Estimate, stamp_ns: es[j - 1], pose: &ep[j - 1], index: j - 1 }
        })
    }))
}

/// Replays `reference` and/or `estimate` on `opts.topic`, paced on `clock`. With
/// `estimate_confidence` (one value per estimate pose, else [`ReplayError::ConfidenceLength`]),
/// estimate pose `k` is sent with confidence `estimate_confidence[k]`; without, with none.
pub fn replay(
    reference: Option<&Trajectory>,
    estimate: Option<&Trajectory>,
    estimate_confidence: Option<&[f64]>,
    opts: &ReplayOptions,
    clock: &impl Clock,
) -> Result<ReplayReport, ReplayError> {
    if let Pacing::Rate(r) = opts.pacing
        && !(r.is_finite() && r > 0.0)
    {
        return Err(ReplayError::InvalidRate(r));
    }
    if let Some(confidence) = estimate_confidence {
        let poses = estimate.map_or(0, Trajectory::len);
        if confidence.len() != poses {
            return Err(ReplayError::ConfidenceLength { confidence: confidence.len(), poses });
        }
    }
    let items = merged(reference, estimate)?;
    let paced = matches!(opts.pacing, Pacing::Rate(_));
    let producer_opts = ProducerOptions {
        delivery: opts.delivery,
        connect_timeout_ns: opts.connect_timeout_ns,
        await_new_evaluator: opts.await_new_evaluator,
        linger_ns: opts.linger_ns,
        // Every paced sample is notified; at full speed, one wake-up per batch.
        notify_every: if paced { 1 } else { opts.notify_every.max(1) },
        handle_signals: true,
        node_name: "posegauge-publish".into(),
    };
    let mut producers: Vec<Producer> = Vec::new();
    for (stream, present) in [(Stream::Reference, reference.is_some()), (Stream::Estimate, estimate.is_some())] {
        if present {
            producers.push(Producer::open(&opts.topic, stream, producer_opts.clone())?);
        }
    }
    let mut report = ReplayReport::default();
    if opts.delivery == Delivery::Lossless || opts.wait_for_evaluator {
        // Every stream has its evaluator before the first sample of any.
        let deadline = clock.now_ns().saturating_add(opts.connect_timeout_ns);
        for p in producers.iter_mut() {
            match p.wait_for_evaluator(elapsed_ns(deadline, clock.now_ns()).max(0)) {
                Ok(true) => {}
                Ok(false) => return Err(ReplayError::NoEvaluator(p.service().to_string())),
                Err(ProducerError::Interrupted) => {
                    report.interrupted = true;
                    return Ok(report);
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    if let Some(dir) = &opts.hgrm {
        std::fs::create_dir_all(dir).map_err(|source| TimingWriteError::Io { path: dir.clone(), source })?;
    }
    // Allocated (and its pages touched) before the first sample; recording never allocates.
    let mut pacing = [Series::new("pacing_error")];
    let start_ns = clock.now_ns();
    let mut log = match &opts.hlog {
        Some(path) => Some(IntervalLog::create(
            path,
            &mut pacing,
            start_ns,
            "posegauge publish: pacing_error (deadline -> send), one histogram per second",
        )?),
        None => None,
    };
    let mut first_stamp = None;
    for (k, item) in items.enumerate() {
        let mut now_ns = None;
        if let Pacing::Rate(rate) = opts.pacing {
            let t0 = *first_stamp.get_or_insert(item.stamp_ns);
            // Saturating: a reference at −2^62 ns and an estimate at 2^62 ns are 2^63 ns apart,
            // one more than `i64` holds (the `f64` → `i64` cast saturates too).
            let due = start_ns.saturating_add((elapsed_ns(item.stamp_ns, t0) as f64 / rate) as i64);
            clock.sleep_until_ns(due);
            let now = clock.now_ns();
            let late = elapsed_ns(now, due);
            report.max_pacing_error_ns = report.max_pacing_error_ns.max(late);
            pacing[0].record(late.max(0).unsigned_abs());
            now_ns = Some(now);
        }
        if let Some(log) = &mut log
            && (paced || k % 1024 == 0)
        {
            log.rotate(&mut pacing, now_ns.unwrap_or_else(|| clock.now_ns()));
        }
        let Some(p) = producers.iter_mut().find(|p| p.stream() == item.stream) else { continue };
        // Signals: every paced sample (a paced replay sleeps anyway), every 1024 at full speed.
        if (paced || k % 1024 == 0) && p.interrupted() {
            report.interrupted = true;
            break;
        }
        let mut pose = OutPose::from(item.pose);
        if item.stream == Stream::Estimate {
            pose.confidence = estimate_confidence.map(|c| c[item.index]);
        }
        match p.send(item.stamp_ns, &pose) {
            Ok(()) => {}
            Err(ProducerError::Interrupted) => {
                report.interrupted = true;
                break;
            }
            Err(e) => return Err(e.into()),
        }
        match item.stream {
            Stream::Reference => report.reference_sent += 1,
            Stream::Estimate => report.estimate_sent += 1,
        }
    }
    let end_ns = clock.now_ns();
    report.duration_ns = elapsed_ns(end_ns, start_ns);
    report.delivered = producers.iter().map(Producer::delivered).sum();
    report.pacing_error = pacing[0].summary();
    // Written now, reported at the end: end of stream must still go out.
    let logged = log.map_or(Ok(()), |log| log.finish(&mut pacing, end_ns));
    let timing_written = logged.and(match &opts.hgrm {
        Some(dir) => write_hgrm(dir, &pacing, |_| "deadline -> send of every paced sample (posegauge publish)"),
        None => Ok(()),
    });
    for p in producers.iter_mut() {
        p.notify();
    }
    let linger_until = monotonic_now_ns().saturating_add(opts.linger_ns);
    let mut last_taken = None;
    for (k, p) in producers.iter_mut().enumerate() {
        match p.end_stream(report.interrupted) {
            Ok(ended) => {
                report.confirmed |= ended.final_seen;
                if ended.taken {
                    last_taken = Some(k);
                }
            }
            Err(ProducerError::Interrupted) => report.interrupted = true,
            Err(e) => return Err(e.into()),
        }
    }
    // Stay until the evaluator confirms with its final snapshot, or the linger time is over.
    if !report.interrupted
        && !report.confirmed
        && let Some(k) = last_taken
    {
        match producers[k].wait_final(linger_until) {
            Ok(confirmed) => report.confirmed = confirmed,
            Err(ProducerError::Interrupted) => report.interrupted = true,
            Err(e) => return Err(e.into()),
        }
    }
    timing_written?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn traj(stamps: &[i64]) -> Trajectory {
        Trajectory {
            stamps_ns: Some(stamps.to_vec()),
            poses: stamps.iter().map(|&t| Pose::new(Matrix3::identity(), Vector3::new(t as f64, 0.0, 0.0))).collect(),
            lines: (1..=stamps.len() as u32).collect(),
            input: Default::default(),
        }
    }

    #[test]
    fn streams_interleave_in_stamp_order_with_the_reference_first_on_ties() {
        let r = traj(&[0, 10, 20, 30]);
        let e = traj(&[5, 10, 25]);
        let order: Vec<(Stream, i64)> = merged(Some(&r), Some(&e)).unwrap().map(|i| (i.stream, i.stamp_ns)).collect();
        use Stream::*;
        assert_eq!(
            order,
            vec![
                (Reference, 0),
                (Estimate, 5),
                (Reference, 10),
                (Estimate, 10),
                (Reference, 20),
                (Estimate, 25),
                (Reference, 30)
            ]
        );
        assert!(matches!(merged(None, None), Err(ReplayError::Empty)));
        let no_stamps = Trajectory { stamps_ns: None, ..traj(&[1]) };
        assert!(matches!(merged(Some(&no_stamps), None), Err(ReplayError::NoStamps(_))));
        // Each item knows its index in its own trajectory (for the per-pose confidence).
        let indices: Vec<(Stream, usize)> = merged(Some(&r), Some(&e)).unwrap().map(|i| (i.stream, i.index)).collect();
        assert_eq!(
            indices,
            vec![
                (Reference, 0),
                (Estimate, 0),
                (Reference, 1),
                (Estimate, 1),
                (Reference, 2),
                (Estimate, 2),
                (Reference, 3)
            ]
        );
    }

    #[test]
    fn a_confidence_of_the_wrong_length_is_refused_before_anything_is_opened() {
        let (r, e) = (traj(&[0, 10]), traj(&[5, 15, 25]));
        let opts = ReplayOptions::new("never-opened");
        let clock = posegauge_shared::clock::MonotonicClock;
        for (confidence, estimate) in [(&[0.5, 0.5][..], Some(&e)), (&[0.5][..], None)] {
            match replay(Some(&r), estimate, Some(confidence), &opts, &clock) {
                Err(ReplayError::ConfidenceLength { confidence: c, poses }) => {
                    assert_eq!((c, poses), (confidence.len(), estimate.map_or(0, Trajectory::len)));
                }
                other => panic!("expected ConfidenceLength, got {other:?}"),
            }
        }
    }
}
