//! Latency histograms in bounded memory, and the two files the HdrHistogram ecosystem reads.
//!
//! * [`Series`]: one named distribution in nanoseconds, an HdrHistogram with a fixed range
//!   ([`LOWEST_NS`] … [`HIGHEST_NS`], [`SIGNIFICANT_DIGITS`] significant digits, auto-resize off),
//!   allocated once and pre-faulted, so that recording (a few nanoseconds: an index computation
//!   and an increment) never allocates nor touches a fresh page. Values above the range are
//!   recorded as [`HIGHEST_NS`] and counted ([`Series::saturated`]).
//! * Coordinated omission ([`Series::record_correct`]): when a value `v` exceeds the interval `T`
//!   at which values were expected, the values that a stall kept from being measured are added
//!   as `v − T, v − 2T, …` down to `T` (HdrHistogram's `recordValueWithExpectedInterval`),
//!   at most [`MAX_SYNTHETIC_PER_SAMPLE`] per value, and counted ([`Series::synthetic`]).
//! * [`write_hgrm`]: HdrHistogram's percentile distribution text (`outputPercentileDistribution`,
//!   5 ticks per half distance, values divided by the scaling ratio [`HGRM_SCALING_RATIO`]: µs);
//!   the `.hgrm` files HdrHistogram's plotter reads.
//! * [`IntervalLog`]: an HdrHistogram interval log (format 1.3: one tagged histogram per series
//!   per interval, V2 encoding compressed with DEFLATE, base64), the format HistogramLogProcessor
//!   and HistogramLogAnalyzer read. Each series keeps an interval histogram beside its total; once
//!   an interval is over, [`IntervalLog::rotate`] swaps the interval histograms for cleared spares
//!   (no allocation, no I/O) and a writer thread encodes and writes them, then hands them back.

use crossbeam_channel::{Receiver, Sender, TryRecvError};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use crate::clock::elapsed_ns;

/// Lowest value told apart from zero, nanoseconds.
pub const LOWEST_NS: u64 = 1;
/// Highest value recorded as itself, nanoseconds (60 s); larger values saturate to it.
pub const HIGHEST_NS: u64 = 60_000_000_000;
/// Significant decimal digits kept: every value is recorded to within 0.1 %.
pub const SIGNIFICANT_DIGITS: u8 = 3;
/// Most synthetic values added to correct one value for coordinated omission: a 60 s stall of a
/// 1 kHz stream needs 60 000; beyond this the interval is widened (a producer's stamps are
/// untrusted input, and a tiny interval must not turn one sample into billions of records).
pub const MAX_SYNTHETIC_PER_SAMPLE: u64 = 65_536;
/// Percentile ticks per half distance to 100 % in a `.hgrm` file (HdrHistogram's default).
pub const HGRM_TICKS_PER_HALF_DISTANCE: u32 = 5;
/// Values in a `.hgrm` file are nanoseconds divided by this: microseconds.
pub const HGRM_SCALING_RATIO: f64 = 1000.0;
/// Length of one interval of an interval log, nanoseconds.
pub const LOG_INTERVAL_NS: i64 = 1_000_000_000;
/// The interval log's `Interval_Max` column is nanoseconds divided by this: milliseconds, as the
/// Java `HistogramLogWriter` writes it.
pub const LOG_MAX_VALUE_DIVISOR: f64 = 1e6;

/// A histogram with the fixed range of every series, auto-resize off, its counts written once so
/// that every page is resident before the first value arrives.
pub fn bounded_histogram() -> Histogram<u64> {
    // The bounds are constants that HdrHistogram accepts (1 ≤ low, 2·low ≤ high, digits ≤ 5):
    // this cannot fail.
    let mut h = Histogram::new_with_bounds(LOWEST_NS, HIGHEST_NS, SIGNIFICANT_DIGITS).expect("valid constant bounds");
    h.auto(false);
    h.reset();
    h
}

/// Why a timing file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum TimingWriteError {
    /// The file or folder could not be created or written.
    #[error("writing {path}: {source}")]
    Io {
        /// Path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A histogram could not be encoded.
    #[error("encoding a histogram into {path}: {detail}")]
    Encode {
        /// Path.
        path: PathBuf,
        /// The encoder's error.
        detail: String,
    },
    /// The interval log's writer thread panicked or could not start.
    #[error("the interval log writer of {path} stopped: {detail}")]
    Writer {
        /// Path.
        path: PathBuf,
        /// What happened.
        detail: String,
    },
}

/// A distribution in brief, nanoseconds (`None` when nothing was recorded): the one percentile set
/// of every latency series, serialized in this order as the `timing.<name>` values of the live
/// report (which adds its own keys around it, `posegauge_evaluator::report::SeriesStats`).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SeriesSummary {
    /// Median.
    pub p50: Option<u64>,
    /// 90th percentile.
    pub p90: Option<u64>,
    /// 99th percentile.
    pub p99: Option<u64>,
    /// 99.9th percentile.
    pub p999: Option<u64>,
    /// Largest (the highest value equivalent to it at the histogram's precision).
    pub max: Option<u64>,
    /// Mean.
    pub mean: Option<f64>,
    /// Values recorded, synthetic ones (coordinated omission) included.
    pub count: u64,
    /// Samples that gave no value (no usable time in them).
    pub skipped: u64,
    /// Values above [`HIGHEST_NS`], recorded as it.
    pub saturated: u64,
    /// Synthetic values added for coordinated omission; `None` (and no key) for a series that
    /// does not correct for it ([`Series::correcting_omission`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub synthetic: Option<u64>,
}

/// One named latency distribution: the whole run, and (with an interval log) the current interval.
#[derive(Debug, Clone)]
pub struct Series {
    name: &'static str,
    total: Histogram<u64>,
    interval: Option<Histogram<u64>>,
    skipped: u64,
    saturated: u64,
    synthetic: u64,
    /// Corrects for coordinated omission: its summary carries `synthetic`.
    corrects_omission: bool,
}

impl Series {
    /// An empty series; `name` is its report key, `.hgrm` file stem and interval-log tag (no
    /// commas, spaces or line breaks).
    pub fn new(name: &'static str) -> Self {
        debug_assert!(Tag::new(name).is_some(), "{name:?} is not a valid interval log tag");
        Self {
            name,
            total: bounded_histogram(),
            interval: None,
            skipped: 0,
            saturated: 0,
            synthetic: 0,
            corrects_omission: false,
        }
    }

    /// The same series, marked as one that corrects for coordinated omission
    /// ([`Series::record_correct`]): its [`SeriesSummary::synthetic`] is set even when zero.
    pub fn correcting_omission(mut self) -> Self {
        self.corrects_omission = true;
        self
    }

    /// Name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// The whole run's histogram.
    pub fn histogram(&self) -> &Histogram<u64> {
        &self.total
    }

    #[inline]
    fn clamp(&mut self, value_ns: u64) -> u64 {
        if value_ns > HIGHEST_NS {
            self.saturated += 1;
            HIGHEST_NS
        } else {
            value_ns
        }
    }

    /// Records one value, nanoseconds.
    #[inline]
    pub fn record(&mut self, value_ns: u64) {
        let v = self.clamp(value_ns);
        self.total.saturating_record(v);
        if let Some(h) = &mut self.interval {
            h.saturating_record(v);
        }
    }

    /// Records one value that was expected `expected_interval_ns` after the previous one, adding
    /// the values a stall kept from being measured (coordinated omission; no correction when the
    /// interval is 0).
    #[inline]
    pub fn record_correct(&mut self, value_ns: u64, expected_interval_ns: u64) {
        let v = self.clamp(value_ns);
        if expected_interval_ns == 0 || v < expected_interval_ns.saturating_mul(2) {
            // No synthetic value (the common case): a plain record.
            self.total.saturating_record(v);
            if let Some(h) = &mut self.interval {
                h.saturating_record(v);
            }
            return;
        }
        let interval = expected_interval_ns.max(v / MAX_SYNTHETIC_PER_SAMPLE);
        let before = self.total.len();
        // Cannot fail: `v` is within the range and every synthetic value is below it.
        if self.total.record_correct(v, interval).is_ok() {
            self.synthetic += (self.total.len() - before).saturating_sub(1);
        }
        if let Some(h) = &mut self.interval {
            let _ = h.record_correct(v, interval);
        }
    }

    /// Counts a sample that gave no value.
    #[inline]
    pub fn skip(&mut self) {
        self.skipped += 1;
    }

    /// Samples that gave no value.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Values above the range, recorded as [`HIGHEST_NS`].
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// Synthetic values added for coordinated omission.
    pub fn synthetic(&self) -> u64 {
        self.synthetic
    }

    /// The value at quantile `q` (0 … 1) of the whole run, `None` when empty.
    pub fn quantile_ns(&self, q: f64) -> Option<u64> {
        (!self.total.is_empty()).then(|| self.total.value_at_quantile(q))
    }

    /// The whole run in brief.
    pub fn summary(&self) -> SeriesSummary {
        let h = &self.total;
        let q = |q| self.quantile_ns(q);
        SeriesSummary {
            count: h.len(),
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p999: q(0.999),
            max: (!h.is_empty()).then(|| h.max()),
            mean: (!h.is_empty()).then(|| h.mean()),
            skipped: self.skipped,
            saturated: self.saturated,
            synthetic: (self.corrects_omission || self.synthetic > 0).then_some(self.synthetic),
        }
    }
}

/// HdrHistogram's sub-bucket count (2^⌈log₂(2·10^digits)⌉), which the crate does not expose.
fn sub_bucket_count(h: &Histogram<u64>) -> u64 {
    let largest_single_unit = 2 * 10u64.pow(u32::from(h.sigfig()));
    1 << (64 - (largest_single_unit - 1).leading_zeros())
}

/// Writes `h` as HdrHistogram's `outputPercentileDistribution(out, 5, 1000.0)` does: a header,
/// one row per percentile tick (value in µs, percentile, total count, 1/(1 − percentile)), and
/// the mean/standard deviation, max/total count and bucket footers. `comment` lines come first,
/// each behind `#`.
pub fn write_percentile_distribution(
    h: &Histogram<u64>,
    comment: &[&str],
    out: &mut impl std::io::Write,
) -> std::io::Result<()> {
    let ratio = HGRM_SCALING_RATIO;
    for line in comment {
        writeln!(out, "#{line}")?;
    }
    writeln!(out, "{:>12} {:>14} {:>10} {:>14}\n", "Value", "Percentile", "TotalCount", "1/(1-Percentile)")?;
    let mut total = 0u64;
    for v in h.iter_quantiles(HGRM_TICKS_PER_HALF_DISTANCE) {
        total += v.count_since_last_iteration();
        let value = v.value_iterated_to() as f64 / ratio;
        let percentile = v.quantile_iterated_to();
        if percentile < 1.0 {
            writeln!(out, "{value:12.3} {percentile:2.12} {total:10} {:14.2}", 1.0 / (1.0 - percentile))?;
        } else {
            writeln!(out, "{value:12.3} {percentile:2.12} {total:10}")?;
        }
    }
    let (mean, stdev, max) =
        if h.is_empty() { (0.0, 0.0, 0.0) } else { (h.mean() / ratio, h.stdev() / ratio, h.max() as f64 / ratio) };
    writeln!(out, "#[Mean    = {mean:12.3}, StdDeviation   = {stdev:12.3}]")?;
    writeln!(out, "#[Max     = {max:12.3}, Total count    = {:12}]", h.len())?;
    writeln!(out, "#[Buckets = {:12}, SubBuckets     = {:12}]", h.buckets(), sub_bucket_count(h))
}

/// Writes `DIR/<name>.hgrm` for every series (creating `dir`); `describe` gives each series'
/// one-line description for the file's header comment.
pub fn write_hgrm(
    dir: &Path,
    series: &[Series],
    describe: impl Fn(&str) -> &'static str,
) -> Result<(), TimingWriteError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| TimingWriteError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    for s in series {
        let path = dir.join(format!("{}.hgrm", s.name));
        let file = std::fs::File::create(&path).map_err(io(&path))?;
        let mut out = std::io::BufWriter::new(file);
        let about = format!("[posegauge {}: {}]", s.name, describe(s.name));
        let unit = format!(
            "[Recorded in nanoseconds; values below are in microseconds (output value unit scaling ratio {HGRM_SCALING_RATIO}); {} skipped, {} saturated at {} s, {} synthetic (coordinated omission)]",
            s.skipped,
            s.saturated,
            HIGHEST_NS / 1_000_000_000,
            s.synthetic
        );
        write_percentile_distribution(&s.total, &[&about, &unit], &mut out).map_err(io(&path))?;
        out.flush().map_err(io(&path))?;
    }
    Ok(())
}

/// The interval histograms of every series over one interval, on their way to the writer.
struct Batch {
    start_ns: i64,
    end_ns: i64,
    histograms: Vec<Histogram<u64>>,
}

/// An HdrHistogram interval log being written: the recording side's handle.
///
/// Creating it gives each series an interval histogram and prepares one spare set; rotating
/// swaps the interval histograms for the spares and sends the full ones to the writer thread,
/// which writes one tagged histogram per series, clears them and hands them back as the next
/// spares. When the writer has not handed them back yet, the interval simply goes on (it is never
/// lost, only longer). Timestamps are seconds since the log's start, which is both its
/// `StartTime` and its `BaseTime` (the wall clock when it was created).
pub struct IntervalLog {
    path: PathBuf,
    to_writer: Option<Sender<Batch>>,
    spares: Receiver<Batch>,
    writer: Option<std::thread::JoinHandle<Result<(), TimingWriteError>>>,
    interval_start_ns: i64,
    late_rotations: u64,
}

impl IntervalLog {
    /// Creates the log file at `path` and starts its writer; `now_ns` is the log's start on the
    /// clock that later calls pass. `comment` goes into the header.
    pub fn create(path: &Path, series: &mut [Series], now_ns: i64, comment: &str) -> Result<Self, TimingWriteError> {
        let file =
            std::fs::File::create(path).map_err(|source| TimingWriteError::Io { path: path.to_path_buf(), source })?;
        for s in series.iter_mut() {
            s.interval = Some(bounded_histogram());
        }
        let names: Vec<&'static str> = series.iter().map(|s| s.name).collect();
        let (to_writer, batches) = crossbeam_channel::bounded::<Batch>(1);
        let (spare_tx, spares) = crossbeam_channel::bounded::<Batch>(1);
        let spare = Batch { start_ns: 0, end_ns: 0, histograms: series.iter().map(|_| bounded_histogram()).collect() };
        if spare_tx.try_send(spare).is_err() {
            return Err(TimingWriteError::Writer { path: path.to_path_buf(), detail: "no spare histograms".into() });
        }
        let header = LogHeader { start: SystemTime::now(), start_ns: now_ns, comment: comment.to_string() };
        let writer_path = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("posegauge-hlog".into())
            .spawn(move || write_log(&writer_path, file, &names, &header, &batches, &spare_tx))
            .map_err(|e| TimingWriteError::Writer { path: path.to_path_buf(), detail: e.to_string() })?;
        Ok(Self {
            path: path.to_path_buf(),
            to_writer: Some(to_writer),
            spares,
            writer: Some(writer),
            interval_start_ns: now_ns,
            late_rotations: 0,
        })
    }

    /// Ends the current interval when it has lasted [`LOG_INTERVAL_NS`]: hands the interval
    /// histograms of `series` (the same series, in the same order, as at creation) to the writer
    /// and continues with cleared ones. Allocation-free and without I/O. Returns whether it did.
    pub fn rotate(&mut self, series: &mut [Series], now_ns: i64) -> bool {
        // Saturating: the clock is the caller's, and a difference of two values must not overflow.
        if elapsed_ns(now_ns, self.interval_start_ns) < LOG_INTERVAL_NS {
            return false;
        }
        self.swap_out(series, now_ns, false)
    }

    /// Times the writer had not handed the spares back when an interval was over (each such
    /// interval was merged into the next).
    pub fn late_rotations(&self) -> u64 {
        self.late_rotations
    }

    fn swap_out(&mut self, series: &mut [Series], now_ns: i64, wait: bool) -> bool {
        let Some(to_writer) = &self.to_writer else { return false };
        let batch =
            if wait { self.spares.recv().map_err(|_| TryRecvError::Disconnected) } else { self.spares.try_recv() };
        let mut batch = match batch {
            Ok(batch) => batch,
            Err(TryRecvError::Empty) => {
                self.late_rotations += 1;
                return false;
            }
            // The writer stopped; `finish` reports why.
            Err(TryRecvError::Disconnected) => return false,
        };
        for (s, h) in series.iter_mut().zip(batch.histograms.iter_mut()) {
            if let Some(interval) = &mut s.interval {
                std::mem::swap(interval, h);
            }
        }
        batch.start_ns = self.interval_start_ns;
        batch.end_ns = now_ns;
        self.interval_start_ns = now_ns;
        // A full channel cannot happen (one batch circulates); a writer that stopped reports why
        // from `finish`.
        let _ = if wait { to_writer.send(batch).map_err(|_| ()) } else { to_writer.try_send(batch).map_err(|_| ()) };
        true
    }

    /// Writes the last interval (up to `now_ns`), closes the file and reports any write error.
    pub fn finish(mut self, series: &mut [Series], now_ns: i64) -> Result<(), TimingWriteError> {
        self.swap_out(series, now_ns, true);
        self.to_writer = None;
        let path = self.path.clone();
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(TimingWriteError::Writer { path, detail: "the writer thread panicked".into() }),
            None => Ok(()),
        }
    }
}

impl Drop for IntervalLog {
    /// An unfinished log (an error path) still ends with complete lines: the writer drains what it
    /// has and closes the file.
    fn drop(&mut self) {
        self.to_writer = None;
        if let Some(writer) = self.writer.take() {
            let _ = writer.join();
        }
    }
}

struct LogHeader {
    start: SystemTime,
    start_ns: i64,
    comment: String,
}

/// The time from `earlier_ns` to `later_ns` (zero when it is negative), without overflow.
fn span(earlier_ns: i64, later_ns: i64) -> Duration {
    Duration::from_nanos(elapsed_ns(later_ns, earlier_ns).max(0).unsigned_abs())
}

/// The writer thread: one tagged histogram per series per batch, then the batch back as spares.
fn write_log(
    path: &Path,
    file: std::fs::File,
    names: &[&'static str],
    header: &LogHeader,
    batches: &Receiver<Batch>,
    spares: &Sender<Batch>,
) -> Result<(), TimingWriteError> {
    let io = |source| TimingWriteError::Io { path: path.to_path_buf(), source };
    let mut out = std::io::BufWriter::new(file);
    let mut serializer = V2DeflateSerializer::new();
    {
        let mut log = IntervalLogWriterBuilder::new()
            .add_comment("[Histogram log format version 1.3]")
            .add_comment(&header.comment)
            .add_comment("[Values in nanoseconds; Interval_Max in milliseconds (MaxValueDivisor 1e6)]")
            .with_start_time(header.start)
            .with_base_time(header.start)
            .with_max_value_divisor(LOG_MAX_VALUE_DIVISOR)
            .begin_log_with(&mut out, &mut serializer)
            .map_err(io)?;
        for mut batch in batches.iter() {
            for (name, h) in names.iter().zip(&batch.histograms) {
                log.write_histogram(
                    h,
                    span(header.start_ns, batch.start_ns),
                    span(batch.start_ns, batch.end_ns),
                    Tag::new(name),
                )
                .map_err(|e| TimingWriteError::Encode { path: path.to_path_buf(), detail: e.to_string() })?;
            }
            for h in &mut batch.histograms {
                h.reset();
            }
            // The recording side has gone when this fails: nothing more to write.
            let _ = spares.try_send(batch);
        }
    }
    out.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_beyond_the_range_saturate_and_are_counted() {
        let mut s = Series::new("x");
        s.record(0);
        s.record(5);
        s.record(HIGHEST_NS * 3);
        assert_eq!(s.summary().count, 3);
        assert_eq!(s.saturated(), 1);
        assert!(s.histogram().equivalent(s.histogram().max(), HIGHEST_NS));
        assert!(!s.histogram().is_auto_resize());
    }

    #[test]
    fn coordinated_omission_adds_the_values_a_stall_hid_like_hdrhistogram() {
        let mut s = Series::new("x");
        let mut reference = bounded_histogram();
        for v in [1_000u64, 1_500, 10_000, 999] {
            s.record_correct(v, 1_000);
            reference.record_correct(v, 1_000).expect("in range");
        }
        assert_eq!(s.histogram(), &reference);
        // 10 000 at 1 000: 9 000, 8 000, …, 1 000 added.
        assert_eq!(s.synthetic(), 9);
        assert_eq!(s.summary().count, 4 + 9);
    }

    #[test]
    fn a_tiny_interval_on_a_huge_value_adds_a_bounded_number_of_values() {
        let mut s = Series::new("x");
        s.record_correct(HIGHEST_NS, 1);
        assert!(s.synthetic() <= MAX_SYNTHETIC_PER_SAMPLE, "{}", s.synthetic());
        assert!(s.synthetic() > MAX_SYNTHETIC_PER_SAMPLE / 2);
    }

    #[test]
    fn spans_between_clock_values_saturate_and_never_go_negative() {
        assert_eq!(span(1, 3), Duration::from_nanos(2));
        assert_eq!(span(3, 1), Duration::ZERO);
        assert_eq!(span(i64::MIN, i64::MAX), Duration::from_nanos(i64::MAX as u64));
        assert_eq!(span(i64::MAX, i64::MIN), Duration::ZERO);
    }

    #[test]
    fn rotating_with_clock_values_at_the_ends_of_i64_does_not_overflow() {
        let path = std::env::temp_dir().join(format!("posegauge-timing-ends-{}.hlog", std::process::id()));
        let mut series = [Series::new("x")];
        let mut log = IntervalLog::create(&path, &mut series, i64::MIN, "test").expect("create the log");
        series[0].record(5);
        assert!(log.rotate(&mut series, i64::MAX), "the interval is over");
        // A clock that went back (or a stamp from far away): the interval simply goes on.
        assert!(!log.rotate(&mut series, i64::MIN));
        log.finish(&mut series, i64::MIN).expect("finish the log");
        let text = std::fs::read_to_string(&path).expect("read the log");
        let _ = std::fs::remove_file(&path);
        assert!(text.contains("[Histogram log format version 1.3]"), "{text}");
    }

    #[test]
    fn the_sub_bucket_count_is_hdrhistogram_s() {
        let h = bounded_histogram();
        assert_eq!(sub_bucket_count(&h), 2048);
        // counts = (buckets + 1) · sub_buckets / 2
        assert_eq!(h.distinct_values() as u64, (u64::from(h.buckets()) + 1) * 1024);
    }

    #[test]
    fn an_empty_distribution_still_has_its_header_and_footers() {
        let mut out = Vec::new();
        write_percentile_distribution(&bounded_histogram(), &[], &mut out).expect("write");
        let text = String::from_utf8(out).expect("utf-8");
        assert!(text.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)\n\n"), "{text}");
        assert!(text.contains("#[Max     =        0.000, Total count    =            0]"), "{text}");
    }
}
