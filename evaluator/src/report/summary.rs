//! The readable text of a report: the summary `posegauge eval` and `posegauge listen` print, and
//! the line a live report leads with when the run is not whole.

use super::sections::SplineName;
use super::stream::{EndReason, StreamCoverage};
use super::timing::TimingSection;
use super::{Report, Robustness};
use crate::associate::AssociationMethod;
use crate::robustness::AngularFrame;
use crate::stats::ErrorStats;
use std::fmt::{self, Write as _};

/// One statistics line; `binned`: the median is a live report's histogram value (printed `~`,
/// marked "binned"), not the batch's exact one.
fn stats_line(out: &mut String, name: &str, unit: &str, s: &Option<ErrorStats>, binned: bool) -> fmt::Result {
    match s {
        Some(s) => writeln!(
            out,
            "  {name:<16} rmse {:.6} {unit}  mean {:.6}  median {}  std {:.6}  min {:.6}  max {:.6}  (n = {})",
            s.rmse,
            s.mean,
            s.median.map_or("-".to_string(), |m| if binned { format!("~{m:.6} (binned)") } else { format!("{m:.6}") }),
            s.std,
            s.min,
            s.max,
            s.count
        ),
        None => writeln!(out, "  {name:<16} no samples"),
    }
}

fn us(v: Option<u64>) -> String {
    v.map_or("-".to_string(), |v| format!("{:.1}", v as f64 / 1e3))
}

fn timing_lines(out: &mut String, t: &TimingSection) -> fmt::Result {
    let link = t.link.as_ref().map(|l| ("link", l));
    for (i, (name, s)) in t.series().into_iter().chain(link).enumerate() {
        let head = if i == 0 { "timing" } else { "" };
        if s.comparable == Some(false) {
            writeln!(out, "{head:<12} {name:<23} clocks not comparable ({} samples)", s.not_comparable.unwrap_or(0))?;
            continue;
        }
        writeln!(
            out,
            "{head:<12} {name:<23} p50 {} us  p90 {}  p99 {}  p99.9 {}  max {} us  (n = {}{})",
            us(s.summary.p50),
            us(s.summary.p90),
            us(s.summary.p99),
            us(s.summary.p999),
            us(s.summary.max),
            s.summary.count,
            s.summary.synthetic.filter(|&n| n > 0).map_or(String::new(), |n| format!(", {n} synthetic"))
        )?;
    }
    Ok(())
}

impl Report {
    /// The line a live report's summary leads with when the run is not whole (cut short, joined
    /// late, samples lost): what happened and what is missing, in samples and seconds. `None`
    /// for a complete live run and for `posegauge eval`.
    pub fn incomplete_line(&self) -> Option<String> {
        let st = self.stream.as_ref()?;
        let t = st.transport.as_ref()?;
        if t.complete {
            return None;
        }
        let c = st.coverage.unwrap_or_default();
        let streams = [("reference", &c.reference), ("estimate", &c.estimate)];
        let counted = |f: fn(&StreamCoverage) -> (u64, Option<f64>)| -> Option<String> {
            let items: Vec<String> = streams
                .iter()
                .filter_map(|(name, s)| {
                    let (n, secs) = f(s);
                    (n > 0).then(|| {
                        format!("{n} {name} samples{}", secs.map_or(String::new(), |s| format!(" (about {s:.1} s)")))
                    })
                })
                .collect();
            (!items.is_empty()).then(|| items.join(" and "))
        };
        let mut parts = Vec::new();
        if let Some(missed) = counted(|s| (s.missed_before_join, s.missed_before_join_s)) {
            parts.push(format!("the evaluator joined late and missed {missed}"));
        }
        if let Some(lost) = counted(|s| (s.lost, s.lost_s)) {
            parts.push(format!("lost {lost} in transport"));
        }
        parts.push(format!(
            "scored {:.1} s of the reference ({} samples) and {:.1} s of the estimate ({} samples); the metrics cover only that",
            c.reference.seconds_scored, c.reference.samples_scored, c.estimate.seconds_scored, c.estimate.samples_scored
        ));
        let head = match t.end_reason {
            EndReason::EndOfStream => "PARTIAL RUN",
            EndReason::Interrupted => {
                "INTERRUPTED: this evaluator was stopped (SIGINT/SIGTERM) before the end of stream"
            }
            EndReason::PublisherInterrupted => {
                "INTERRUPTED UPSTREAM: the publisher was stopped (SIGINT/SIGTERM) and ended its stream early"
            }
            EndReason::PublisherDied => "PUBLISHER DIED: a producer vanished without sending its end of stream",
            EndReason::IdleTimeout => "IDLE TIMEOUT: nothing arrived within --idle-timeout and the stream did not end",
        };
        let sep = if t.end_reason == EndReason::EndOfStream { ": " } else { "; " };
        Some(format!("{head}{sep}{}", parts.join("; ")))
    }

    /// The readable summary printed on stdout.
    pub fn summary(&self) -> String {
        let mut o = String::new();
        // Writing to a `String` does not fail.
        let _ = self.write_summary(&mut o);
        o
    }

    fn write_summary(&self, o: &mut String) -> fmt::Result {
        if let Some(line) = self.incomplete_line() {
            writeln!(o, "{line}")?;
        }
        if !self.run.method.is_empty() || !self.run.sequence.is_empty() {
            writeln!(o, "run          {} on {}", self.run.method, self.run.sequence)?;
        }
        let a = &self.association;
        let u = &a.unmatched_by_reason;
        let method = match a.method {
            AssociationMethod::Nearest => "nearest stamp",
            AssociationMethod::Interpolate => "nearest stamp, the longer trajectory interpolated at the matched stamps",
            AssociationMethod::Index => "by line index",
        };
        writeln!(
            o,
            "association  {method}: {} reference poses, {} estimate poses, {} matched, {} unmatched{}",
            a.reference_poses,
            a.estimate_poses,
            a.matched,
            a.unmatched,
            match (a.t_start_s, a.t_end_s) {
                (None, None) => String::new(),
                (from, to) => format!(
                    " (only {} s to {} s after the reference's first stamp)",
                    from.unwrap_or(0.0),
                    to.map_or("its end".to_string(), |t| t.to_string())
                ),
            }
        )?;
        if let Some(e) = &a.t_offset_estimate {
            writeln!(
                o,
                "             clock offset {:+.6} s estimated (--t-offset auto: angular rates correlate at {:.3}, {:.1}x the next peak, over {:.1} s of overlap)",
                e.offset_s, e.correlation, e.sharpness, e.overlap_s
            )?;
        }
        if a.unmatched > 0 {
            // Interpolation pairs exactly what nearest pairs (evo 1.38): the same reasons apply.
            writeln!(
                o,
                "             unmatched: {} before the reference, {} after it, {} in reference gaps (poses more than max-gap {} s apart), {} with no reference pose within max-dt {} s, {} not nearest",
                u.before_reference,
                u.after_reference,
                u.reference_gap,
                a.max_gap_s,
                u.no_reference_within_max_dt,
                a.max_dt_s,
                u.not_nearest
            )?;
        }
        let al = &self.alignment;
        writeln!(
            o,
            "alignment    {} on {} pairs: scale {:.9}, translation [{:.6}, {:.6}, {:.6}] m",
            al.method.name(),
            al.fitted_pairs,
            al.scale,
            al.translation.x,
            al.translation.y,
            al.translation.z
        )?;
        if let Some(h) = self.health() {
            let raised: Vec<String> = h
                .summary
                .rules
                .iter()
                .filter(|r| r.warn > 0)
                .map(|r| {
                    format!(
                        "{} {}×{}",
                        r.rule,
                        r.warn,
                        if r.error > 0 { format!(" ({} error)", r.error) } else { String::new() }
                    )
                })
                .collect();
            writeln!(
                o,
                "health       {} (max {}): {}",
                h.summary.final_level.to_uppercase(),
                h.summary.max_level,
                if raised.is_empty() { "no alarm".to_string() } else { raised.join(", ") }
            )?;
        }
        if let Some(f) = self.failure_awareness() {
            writeln!(
                o,
                "awareness    {} degradation(s), {} missed, {} false self-alarm(s), confidence drop {} after onset, confidence/drift correlation {}",
                f.degradations.len(),
                f.missed_failures,
                f.false_self_alarms,
                f.detection_delay_s.map_or("-".into(), |d| format!("{d:.2} s")),
                f.confidence_error_correlation.map_or("-".into(), |r| format!("{r:.2}"))
            )?;
        }
        let binned = |key: &str| self.stream.as_ref().is_some_and(|st| st.binned.iter().any(|b| b == key));
        writeln!(o, "APE")?;
        stats_line(o, "translation", "m", &self.ape.translation_m, binned("ape.translation_m.median"))?;
        stats_line(o, "rotation", "deg", &self.ape.rotation_deg, binned("ape.rotation_deg.median"))?;
        let r = &self.rpe;
        writeln!(
            o,
            "RPE          delta {} {} ({}, pairs from the {})",
            r.delta,
            r.delta_unit.name(),
            if r.all_pairs { "all pairs" } else { "consecutive" },
            r.pairs_from
        )?;
        stats_line(o, "translation", "m", &r.translation_m, binned("rpe.translation_m.median"))?;
        stats_line(o, "rotation", "deg", &r.rotation_deg, binned("rpe.rotation_deg.median"))?;
        if let Some(k) = &self.kitti {
            match (k.t_err_percent, k.r_err_deg_per_100m) {
                (Some(t), Some(rr)) => writeln!(
                    o,
                    "KITTI drift  t_err {t:.4} %  r_err {rr:.4} deg/100 m over {} segments of 100-800 m",
                    k.segments
                )?,
                _ => writeln!(o, "KITTI drift  no segment: the reference path is shorter than 100 m")?,
            }
        }
        for l in self.rpg.iter().flatten() {
            if let (Some(t), Some(r)) = (&l.translation_percent, &l.rotation_deg) {
                writeln!(
                    o,
                    "rpg {:>5} m   translation mean {:.4} %  rotation mean {:.4} deg  (n = {})",
                    l.length_m, t.mean, r.mean, t.count
                )?;
            }
        }
        match &self.robustness {
            Some(Robustness::Computed(rb)) => {
                writeln!(
                    o,
                    "robustness   R_p {:.6}  R_r {:.6}  ({}, {} spline, {} angular velocity, knots every {} s; |G| {} reference velocity samples, |E| {} matched by the estimate, {} estimate knots unverifiable)",
                    rb.r_p,
                    rb.r_r,
                    if rb.method == "closed_form" { "closed form" } else { rb.method },
                    match rb.spline {
                        SplineName::Se3 => "SE(3)",
                        SplineName::Split => "split R3 x SO(3)",
                    },
                    match rb.angular_frame {
                        AngularFrame::World => "world-frame",
                        AngularFrame::Body => "body-frame",
                    },
                    rb.knot_spacing_s,
                    rb.reference_samples,
                    rb.matched_samples,
                    rb.unverifiable_estimate_samples
                )?;
                if let Some(fw) = &rb.frame_warning {
                    writeln!(o, "             warning: {}", fw.message)?;
                }
            }
            Some(Robustness::NotComputed(why)) => match &why.fix {
                Some(fix) => writeln!(o, "robustness   not computed: {}; {fix}", why.reason)?,
                None => writeln!(o, "robustness   not computed: {}", why.reason)?,
            },
            None => writeln!(o, "robustness   not computed")?,
        }
        if let Some(s) = &self.subt_scorer {
            writeln!(
                o,
                "subt scorer  R_p {:.6}  R_r {:.6}  (SubT-MRS released scorer: per-frame RPE F-score areas over {} matched poses within {} s, the estimate's start moved by {:+.3} s)",
                s.r_p, s.r_r, s.matched, s.max_dt_s, s.t_offset_s
            )?;
        }
        if let Some(m) = &self.motion {
            for (name, t) in [("reference", &m.reference), ("estimate", &m.estimate)] {
                writeln!(
                    o,
                    "motion       {name:<9} {:.3} s, {:.3} m, max speed {} m/s, max angular rate {} deg/s",
                    t.duration_s,
                    t.length_m,
                    t.max_speed_m_per_s.map_or("-".into(), |v| format!("{v:.3}")),
                    t.max_angular_rate_deg_per_s.map_or("-".into(), |v| format!("{v:.1}"))
                )?;
            }
        }
        if let Some(st) = &self.stream {
            let lost =
                st.unmatched_by_reason.lost_to_reference_window + st.unmatched_by_reason.dropped_pending_overflow;
            // Missed before join and lost in transport first: "0 lost to buffers" alone would
            // read as "nothing lost".
            let c = st.coverage.unwrap_or_default();
            writeln!(
                o,
                "stream       {} reference / {} estimate samples received ({} missed before join, {} lost in transport), {} resets, {} estimate samples lost to buffers, {} RPE starts lost to the window",
                st.received.reference,
                st.received.estimate,
                c.reference.missed_before_join + c.estimate.missed_before_join,
                c.reference.lost + c.estimate.lost,
                st.resets.reference + st.resets.estimate,
                lost,
                st.overflow.rpe_starts_lost_to_window
            )?;
            for note in &st.notes {
                writeln!(o, "             {note}")?;
            }
            if !st.binned.is_empty() {
                writeln!(
                    o,
                    "             binned, within half a histogram bin ({:.1} %) of the batch value, not equal to it: {}",
                    50.0 * st.capacities.histogram_relative_bin_width,
                    st.binned.join(", ")
                )?;
            }
        }
        if let Some(t) = self.timing() {
            timing_lines(o, t)?;
        }
        // The frame warning is printed with the robustness line.
        for w in self.warnings.iter().filter(|w| w.code != "robustness_frames_apart") {
            writeln!(o, "warning      {}", w.message)?;
        }
        for (name, c) in [("reference", &self.input.reference), ("estimate", &self.input.estimate)] {
            if c.quaternion_norm_warnings > 0 || !c.duplicate_stamps.is_empty() || c.sorted {
                writeln!(
                    o,
                    "input        {name}: {} quaternions off unit norm by > 1e-3, {} duplicate stamps{}{}",
                    c.quaternion_norm_warnings,
                    c.duplicate_stamps.len(),
                    c.duplicate_stamps.first().map_or(String::new(), |(a, b)| format!(" (first at lines {a} and {b})")),
                    if c.sorted { ", sorted by stamp" } else { "" }
                )?;
            }
        }
        Ok(())
    }
}
