//! The live evaluator's latency histograms: what is recorded per sample, from which instant to
//! which, and how it becomes the report's `timing` section, `.hgrm` files and an interval log.
//!
//! Instants, all on this host's `CLOCK_MONOTONIC` (nanoseconds): the producer's publish time
//! (`PoseSample::publish_ns`), the receive time (taken as the sample leaves the subscriber), the
//! update time (taken once the engine has the sample), and, when the producer sets
//! `flags::MONOTONIC_STAMP`, the sensor stamp. Series (see [`TimingSection`]): `transport`
//! (publish → received), `compute` (received → updated, which includes the wait of a sample held
//! to merge the two streams by stamp), `end_to_end` (publish → updated), `estimator` (stamp →
//! publish, estimate stream only), `inter_arrival` (received → received within a stream).
//!
//! Coordinated omission (inter-arrival only): the expected interval of a sample is the stamp
//! delta to the previous accepted sample of its stream. Chosen over a rate estimated once (the
//! median stamp delta of the first samples) because a sensor dropout (a stamp gap, as in the
//! dropout scenario) is then expected and not turned into hundreds of synthetic arrivals, and a
//! producer whose rate changes is followed. It assumes real-time publishing, as a live estimator
//! does: a replay faster than real time (`--rate X`, `--max`) is under-corrected (a stall of the
//! replay still counts once, plus the few values it spans in stamp time), never over-corrected.
//! Resets and repeated stamps get no correction.
//!
//! Cost per sample: one more clock read (the update time) and five or six histogram records, each
//! an index computation and an increment (twice with an interval log); nothing allocates.

use crate::report::{SeriesStats, TimingSection};
use posegauge_shared::timing::SeriesSummary;
use posegauge_shared::timing::{IntervalLog, Series, TimingWriteError, write_hgrm};
use posegauge_shared::wire::{LINK_MAGIC, LinkSnapshot, PoseSample, WIRE_VERSION, flags};
use std::path::Path;

const TRANSPORT: usize = 0;
const COMPUTE: usize = 1;
const END_TO_END: usize = 2;
const ESTIMATOR: usize = 3;
const INTER_ARRIVAL: usize = 4;
/// `INTER_ARRIVAL_OF + stream` (0 reference, 1 estimate).
const INTER_ARRIVAL_OF: usize = 5;

/// The series in report order: name (also the `.hgrm` file stem and interval-log tag) and from
/// which instant to which it measures.
pub const SERIES: [(&str, &str); 7] = [
    ("transport", "publish -> received by the evaluator (CLOCK_MONOTONIC), every received sample"),
    ("compute", "received -> every metric updated, every accepted pose"),
    ("end_to_end", "publish -> every metric updated, every accepted pose"),
    ("estimator", "sensor stamp -> publish, estimate poses stamped on CLOCK_MONOTONIC"),
    ("inter_arrival", "received -> received, consecutive accepted poses of one stream, both streams"),
    ("inter_arrival_reference", "received -> received, consecutive accepted reference poses"),
    ("inter_arrival_estimate", "received -> received, consecutive accepted estimate poses"),
];

/// From which instant to which the series `name` measures.
fn measures(name: &str) -> &'static str {
    SERIES.iter().find(|(n, _)| *n == name).map_or("", |(_, m)| m)
}

/// What `timing.link` measures.
const LINK_MEASURES: &str = "robot bridge send -> station bridge import receive (posegauge bridge), the robot's CLOCK_MONOTONIC carried over to this host by the shortest of the last 32 clock round trips";

/// `timing.link` from the bridge import's latest [`LinkSnapshot`]; `None` for one that is not a
/// snapshot of this version (it came from shared memory: untrusted).
pub fn link_stats(s: &LinkSnapshot) -> Option<SeriesStats> {
    if s.magic != LINK_MAGIC || s.version != WIRE_VERSION {
        return None;
    }
    let value = |v: u64| (v != u64::MAX).then_some(v);
    let summary = SeriesSummary {
        p50: value(s.p50_ns),
        p90: value(s.p90_ns),
        p99: value(s.p99_ns),
        p999: value(s.p999_ns),
        max: value(s.max_ns),
        mean: s.mean_ns.is_finite().then_some(s.mean_ns),
        count: s.count,
        skipped: s.skipped,
        saturated: s.saturated,
        synthetic: None,
    };
    let clock = if s.clock_rtt_ns >= 0 {
        format!(
            "the clock estimate's round trip is {} ns, so each value is within ±{} ns",
            s.clock_rtt_ns,
            s.clock_rtt_ns / 2
        )
    } else {
        "no clock round trip was answered: nothing measured".to_string()
    };
    let note = format!(
        "{clock}; the import rejected {} messages that were not samples and dropped {} on a full queue",
        s.rejected, s.dropped
    );
    Some(SeriesStats { note: Some(note), ..SeriesStats::of(&summary, LINK_MEASURES) })
}

const CO_NOTE: &str = "corrected for coordinated omission; expected interval: the stamp delta to the previous pose of the same stream (assumes real-time publishing)";

/// Which stream a sample came on, as an index: 0 reference, 1 estimate.
pub type StreamIndex = usize;

/// The live evaluator's series and its optional interval log. Created once before the hot loop;
/// recording never allocates.
pub struct ListenTiming {
    series: [Series; SERIES.len()],
    log: Option<IntervalLog>,
    /// Per stream: (receive time, stamp) of the previous accepted pose.
    previous: [Option<(i64, i64)>; 2],
    not_comparable: u64,
    comparable: u64,
}

impl ListenTiming {
    /// Every series empty; with `hlog`, the interval log is created now (`now_ns` its start).
    pub fn new(hlog: Option<&Path>, now_ns: i64) -> Result<Self, TimingWriteError> {
        // The inter-arrival series correct for coordinated omission (their summaries carry
        // `synthetic`).
        let mut series = SERIES.map(|(name, _)| {
            let s = Series::new(name);
            if name.starts_with("inter_arrival") { s.correcting_omission() } else { s }
        });
        let log = match hlog {
            Some(path) => Some(IntervalLog::create(
                path,
                &mut series,
                now_ns,
                "posegauge listen: timing.* of the live report, one tagged histogram per series per second",
            )?),
            None => None,
        };
        Ok(Self { series, log, previous: [None; 2], not_comparable: 0, comparable: 0 })
    }

    /// A sample received at `received_ns` and not an end of stream: its transport time.
    #[inline]
    pub fn record_received(&mut self, sample: &PoseSample, received_ns: i64) {
        let s = &mut self.series[TRANSPORT];
        // Plain differences here and in `record_updated`: both instants positive, so they fit.
        if sample.publish_ns > 0 && received_ns >= sample.publish_ns {
            s.record((received_ns - sample.publish_ns) as u64);
        } else {
            s.skip();
        }
    }

    /// An accepted pose of `stream`, received at `received_ns`, that the engine had by
    /// `updated_ns`; `reset` when it starts a new segment.
    #[inline]
    pub fn record_updated(
        &mut self,
        stream: StreamIndex,
        sample: &PoseSample,
        reset: bool,
        received_ns: i64,
        updated_ns: i64,
    ) {
        self.series[COMPUTE].record(updated_ns.saturating_sub(received_ns).max(0) as u64);
        if sample.publish_ns > 0 && updated_ns >= sample.publish_ns {
            self.series[END_TO_END].record((updated_ns - sample.publish_ns) as u64);
        } else {
            self.series[END_TO_END].skip();
        }
        if stream == 1 {
            if sample.flags & flags::MONOTONIC_STAMP == 0 {
                self.not_comparable += 1;
            } else {
                self.comparable += 1;
                if sample.publish_ns > 0 && sample.publish_ns >= sample.stamp_ns {
                    // `publish_ns` is not validated: up to `i64::MAX` less a stamp of −2^62.
                    self.series[ESTIMATOR].record(sample.publish_ns.saturating_sub(sample.stamp_ns) as u64);
                } else {
                    self.series[ESTIMATOR].skip();
                }
            }
        }
        let stream = stream.min(1);
        if let Some((last_received_ns, last_stamp_ns)) = self.previous[stream] {
            let gap = received_ns.saturating_sub(last_received_ns).max(0) as u64;
            let expected = if reset { 0 } else { sample.stamp_ns.saturating_sub(last_stamp_ns).max(0) as u64 };
            self.series[INTER_ARRIVAL].record_correct(gap, expected);
            self.series[INTER_ARRIVAL_OF + stream].record_correct(gap, expected);
        }
        self.previous[stream] = Some((received_ns, sample.stamp_ns));
    }

    /// Called from time to time off the per-sample path: ends the interval log's interval when it
    /// has lasted a second (allocation-free; the log's thread writes it).
    pub fn tick(&mut self, now_ns: i64) {
        if let Some(log) = &mut self.log {
            log.rotate(&mut self.series, now_ns);
        }
    }

    /// The transport time at quantile `q`, nanoseconds (`None` before the first sample).
    pub fn transport_quantile_ns(&self, q: f64) -> Option<u64> {
        self.series[TRANSPORT].quantile_ns(q)
    }

    /// The end-to-end time at quantile `q`, nanoseconds.
    pub fn end_to_end_quantile_ns(&self, q: f64) -> Option<u64> {
        self.series[END_TO_END].quantile_ns(q)
    }

    /// The report section.
    pub fn section(&self) -> TimingSection {
        let stats = |i: usize| SeriesStats::of(&self.series[i].summary(), SERIES[i].1);
        let corrected = |i: usize| SeriesStats { note: Some(CO_NOTE.to_string()), ..stats(i) };
        let comparable = self.comparable > 0;
        let estimator = SeriesStats {
            comparable: Some(comparable),
            not_comparable: Some(self.not_comparable),
            note: match (comparable, self.not_comparable) {
                (false, 0) => Some("no estimate pose received".to_string()),
                (false, n) => Some(format!(
                    "clocks not comparable: none of the {n} estimate poses was stamped on this host's CLOCK_MONOTONIC (flags::MONOTONIC_STAMP)"
                )),
                (true, 0) => None,
                (true, n) => Some(format!("{n} estimate poses without flags::MONOTONIC_STAMP are not included")),
            },
            ..stats(ESTIMATOR)
        };
        TimingSection {
            transport: stats(TRANSPORT),
            compute: stats(COMPUTE),
            end_to_end: stats(END_TO_END),
            estimator,
            inter_arrival: corrected(INTER_ARRIVAL),
            inter_arrival_reference: corrected(INTER_ARRIVAL_OF),
            inter_arrival_estimate: corrected(INTER_ARRIVAL_OF + 1),
            link: None,
        }
    }

    /// Ends the recording at `now_ns`: writes the interval log's last interval and closes it, and
    /// writes `DIR/<name>.hgrm` for every series when `hgrm` is given.
    pub fn finish(&mut self, now_ns: i64, hgrm: Option<&Path>) -> Result<(), TimingWriteError> {
        let logged = match self.log.take() {
            Some(log) => log.finish(&mut self.series, now_ns),
            None => Ok(()),
        };
        let written = match hgrm {
            Some(dir) => write_hgrm(dir, &self.series, measures),
            None => Ok(()),
        };
        logged.and(written)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(stamp_ns: i64, publish_ns: i64, flags: u32) -> PoseSample {
        PoseSample { publish_ns, flags, ..PoseSample::new(0, stamp_ns, [0.0; 3], [0.0, 0.0, 0.0, 1.0]) }
    }

    #[test]
    fn each_series_measures_between_its_two_instants() {
        let mut t = ListenTiming::new(None, 0).expect("timing");
        let s = sample(1_000, 1_500, flags::MONOTONIC_STAMP);
        t.record_received(&s, 2_000);
        t.record_updated(1, &s, false, 2_000, 2_700);
        let r = t.section();
        assert_eq!(r.transport.summary.max, Some(500));
        assert_eq!(r.compute.summary.max, Some(700));
        assert_eq!(r.end_to_end.summary.max, Some(1_200));
        assert_eq!(r.estimator.summary.max, Some(500));
        assert_eq!(r.estimator.comparable, Some(true));
        assert_eq!(r.inter_arrival.summary.count, 0, "one pose has no predecessor");
    }

    #[test]
    fn estimate_stamps_off_the_monotonic_clock_are_counted_as_not_comparable() {
        let mut t = ListenTiming::new(None, 0).expect("timing");
        for k in 0..3 {
            let s = sample(k, 10 + k, 0);
            t.record_received(&s, 20 + k);
            t.record_updated(1, &s, false, 20 + k, 30 + k);
        }
        // The reference stream never feeds `estimator`.
        t.record_updated(0, &sample(5, 10, flags::MONOTONIC_STAMP), false, 20, 30);
        let e = t.section().estimator;
        assert_eq!((e.comparable, e.not_comparable, e.summary.count, e.summary.p50), (Some(false), Some(3), 0, None));
        assert!(e.note.is_some_and(|n| n.contains("clocks not comparable")));
    }

    #[test]
    fn a_stalled_stream_gets_the_arrivals_it_hid_and_a_sensor_gap_does_not() {
        let mut t = ListenTiming::new(None, 0).expect("timing");
        let period = 5_000_000;
        let receive =
            |t: &mut ListenTiming, stamp: i64, at: i64| t.record_updated(0, &sample(stamp, at, 0), false, at, at);
        receive(&mut t, 0, 0);
        receive(&mut t, period, period);
        // Stalled: the next pose (due one period later) arrives 10 periods later.
        receive(&mut t, 2 * period, 11 * period);
        // A sensor gap of 40 periods, delivered on time: expected, no synthetic arrivals.
        receive(&mut t, 42 * period, 51 * period);
        let r = t.section();
        assert_eq!(r.inter_arrival_reference.summary.synthetic, Some(9));
        assert_eq!(r.inter_arrival_reference.summary.count, 3 + 9);
        assert_eq!(r.inter_arrival.summary.count, r.inter_arrival_reference.summary.count);
        assert_eq!(r.inter_arrival_estimate.summary.count, 0);
    }

    #[test]
    fn samples_without_a_usable_publish_time_are_skipped_not_recorded() {
        let mut t = ListenTiming::new(None, 0).expect("timing");
        t.record_received(&sample(0, 0, 0), 100);
        t.record_received(&sample(0, 200, 0), 100);
        let r = t.section();
        assert_eq!((r.transport.summary.count, r.transport.summary.skipped), (0, 2));
    }
}
