//! The stream's final report: every section of the batch schema and the `stream` section that
//! says what is exact, online or binned.

use super::*;

impl StreamEngine {
    /// Ends both streams and returns the report (schema of `posegauge eval`, with the `stream`
    /// section). Never fails: what cannot be computed is `null` with the reason in
    /// `stream.notes`.
    pub fn finish(mut self) -> Report {
        self.end_reference();
        self.end_estimate();
        self.rpe.end_segment();
        self.tracks.reference.motion.end_segment();
        self.tracks.estimate.motion.end_segment();
        let mut notes = Vec::new();
        let mut exact: Vec<&'static str> = vec![
            "association.matched",
            "association.unmatched_by_reason",
            "alignment",
            "ape.translation_sse_closed_form",
            "rpe.rotation_deg.rmse",
            "rpe.rotation_deg.mean",
            "rpe.rotation_deg.std",
            "rpe.rotation_deg.min",
            "rpe.rotation_deg.max",
            "rpe.rotation_deg.sse",
            "rpe.rotation_deg.count",
            "robustness.r_p",
            "robustness.r_r",
            "robustness.reference_samples",
            "robustness.matched_samples",
            "robustness.unverifiable_estimate_samples",
            "robustness.curve",
            "robustness.linear_error_m_per_s (but the median)",
            "robustness.angular_error_rad_per_s (but the median)",
            "motion.*.duration_s",
            "motion.*.length_m",
            "motion.*.knots",
            "motion.*.max_*",
            "motion.*.mean_speed_m_per_s",
        ];
        let mut online: Vec<&'static str> = Vec::new();
        let mut binned: Vec<&'static str> = vec![
            "rpe.rotation_deg.median",
            "robustness.linear_error_m_per_s.median",
            "robustness.angular_error_rad_per_s.median",
            "motion.*.p95_*",
        ];

        // Alignment and APE.
        let a = &self.assoc;
        let (alignment, ape) = match self.ape.final_alignment() {
            Ok((alignment, fitted_sse)) => {
                let all_fitted = self.ape.n_to_align.is_none_or(|n| n >= a.matched);
                let result = self.ape.finish(&alignment, fitted_sse);
                if result.all_final {
                    exact.push("ape (every statistic, median included: every error under the final alignment)");
                } else {
                    binned.extend(["ape.translation_m.median", "ape.rotation_deg.median"]);
                    let early = self.ape.translation.run.count();
                    if self.ape.fitted() {
                        exact.extend(["ape.translation_m.rmse", "ape.translation_m.sse", "ape.translation_m.count"]);
                        online.extend(["ape.translation_m.mean", "ape.translation_m.std", "ape.translation_m.min"]);
                        online.extend(["ape.translation_m.max", "ape.rotation_deg (but the count)"]);
                        notes.push(format!(
                            "APE: {early} of {} errors were taken under the running alignment when they left the deferred buffer ({APE_DEFERRED_PAIRS} pairs), the rest under the final one",
                            a.matched
                        ));
                    } else {
                        exact.push("ape (but the medians: the running alignment is the final one)");
                    }
                }
                let ape = ApeSection {
                    translation_m: result.translation,
                    rotation_deg: result.rotation,
                    translation_sse_closed_form: if self.ape.fitted() && all_fitted { fitted_sse } else { None },
                };
                (alignment, ape)
            }
            Err(why) => {
                notes.push(format!("no alignment, so no APE: {why}"));
                let ape = ApeSection { translation_m: None, rotation_deg: None, translation_sse_closed_form: None };
                (Alignment::identity(self.opts.align), ape)
            }
        };

        // RPE.
        let rpe_translation = match &self.rpe.scores.scaled {
            None => self.rpe.scores.translation.stats(),
            Some(scaled) if alignment.fitted_pairs > 0 => {
                if scaled.online.count() > 0 {
                    online.extend(["rpe.translation_m.mean", "rpe.translation_m.std", "rpe.translation_m.min"]);
                    online.push("rpe.translation_m.max");
                    notes.push(format!(
                        "{} of {} RPE pairs left the scaled-pair buffer ({RPE_SCALED_PAIRS}): their translation errors are under the running scale; rmse and sse are exact, the median is not reported",
                        scaled.online.count(),
                        scaled.n
                    ));
                }
                scaled.stats(alignment.scale)
            }
            Some(_) => {
                notes.push("no RPE translation: a scaled alignment is needed and there is none".into());
                None
            }
        };
        let scaled_exact = self.rpe.scores.scaled.as_ref().is_some_and(|s| s.online.count() == 0);
        if scaled_exact {
            exact.push("rpe.translation_m (median included: every pair kept for the final scale)");
        } else {
            exact.extend(["rpe.translation_m.rmse", "rpe.translation_m.sse", "rpe.translation_m.count"]);
            if self.rpe.scores.scaled.is_none() {
                exact.extend(["rpe.translation_m.mean", "rpe.translation_m.std", "rpe.translation_m.min"]);
                exact.push("rpe.translation_m.max");
                binned.push("rpe.translation_m.median");
            }
        }
        if matches!(self.opts.rpe.delta, Delta::Meters(_) | Delta::Radians(_) | Delta::Degrees { .. })
            && !self.opts.pairs_from_reference
        {
            notes.push(
                "RPE pairs by path length or angle are chosen on the unaligned estimate: the batch's aligned path up to rounding for rigid alignments; for sim3/scale the batch measures the scaled path"
                    .into(),
            );
        }
        if self.rpe.selector.exceeds_store {
            notes.push(format!(
                "the RPE delta spans more matched pairs than the RPE window ({RPE_WINDOW}): {} starts could not form their pair",
                self.rpe.selector.starts_lost
            ));
        }
        let rpe = stages::rpe_section(&self.opts, rpe_translation, self.rpe.scores.rotation.stats());

        // Robustness.
        let mut warnings = Vec::new();
        let robustness = self.robustness_section(&mut notes).map(|mut r| {
            r.frame_warning = self.frame_warning();
            if let Some(fw) = &r.frame_warning {
                warnings.push(Hint { code: "robustness_frames_apart".into(), message: fw.message.clone() });
            }
            r
        });
        if self.opts.thresholds.is_some() {
            exact.push("robustness.r_p/r_r discrete sum (exact counters on the threshold grid)");
        }

        // Association.
        let reference_poses = self.received.reference - self.ignored.reference;
        let estimate_poses = self.received.estimate - self.ignored.estimate;
        if a.method == AssociationMethod::Nearest && estimate_poses > reference_poses {
            notes.push(format!(
                "the estimate has more samples ({estimate_poses}) than the reference ({reference_poses}): evo's rule (and posegauge eval) would walk the reference, the stream walked the estimate, so the pairs may differ"
            ));
        }
        if a.lost_to_window + a.dropped_pending + a.reference_overflow > 0 {
            notes.push(format!(
                "bounded buffers: {} reference samples left the window ({REFERENCE_WINDOW}), {} estimates lost their reference candidate, {} estimates dropped from the pending buffer ({ESTIMATE_PENDING})",
                a.reference_overflow, a.lost_to_window, a.dropped_pending
            ));
        }
        if a.matched == 0 {
            notes.push(
                EvalError::NoMatches(stages::explain_unmatched(
                    &a.unmatched,
                    &self.opts.association,
                    a.lost_to_window + a.dropped_pending,
                ))
                .to_string(),
            );
        }
        let association = stages::association_section(
            &self.opts.association,
            a.method,
            (reference_poses, estimate_poses),
            a.matched,
            (a.unmatched_total(), a.unmatched),
            "estimate",
        );
        let stream = StreamSection {
            transport: None,
            complete: None,
            end_reason: None,
            rejected: None,
            coverage: None,
            walked: "estimate",
            walk_note: "batch (evo) walks the shorter trajectory; with an estimate sparser than its reference both give the same pairs".into(),
            received: self.received,
            ignored: self.ignored,
            duplicate_stamps: self.duplicates,
            matched: a.matched,
            unmatched_by_reason: StreamUnmatched {
                before_reference: a.unmatched.before_reference,
                after_reference: a.unmatched.after_reference,
                reference_gap: a.unmatched.reference_gap,
                no_reference_within_max_dt: a.unmatched.no_reference_within_max_dt,
                lost_to_reference_window: a.lost_to_window,
                dropped_pending_overflow: a.dropped_pending,
            },
            decided_at_reset: self.decided_at_reset,
            max_pending_estimates: a.max_pending,
            max_reference_window: a.max_window,
            overflow: StreamOverflow {
                reference_window: a.reference_overflow,
                estimate_pending: a.dropped_pending,
                knot_queue: self.merge.overflow,
                rpe_starts_lost_to_window: self.rpe.selector.starts_lost,
                rpe_scaled_pairs_online: self.rpe.scores.scaled.as_ref().map_or(0, |s| s.online.count()),
            },
            rpe_delta_exceeds_window: self.rpe.selector.exceeds_store,
            knots_out_of_order: self.merge.out_of_order,
            resets: self.resets,
            capacities: StreamCapacities {
                reference_window: REFERENCE_WINDOW as u64,
                estimate_pending: ESTIMATE_PENDING as u64,
                rpe_window: RPE_WINDOW as u64,
                rpe_scaled_pairs: RPE_SCALED_PAIRS as u64,
                knot_queue: KNOT_QUEUE as u64,
                align_refresh_pairs: ALIGN_REFRESH,
                histogram_relative_bin_width: f64::powi(2.0, -(HISTOGRAM_BITS_PER_OCTAVE as i32)),
            },
            exact: exact.into_iter().map(Into::into).collect(),
            online: online.into_iter().map(Into::into).collect(),
            binned: binned.into_iter().map(Into::into).collect(),
            notes,
        };
        Report {
            schema: SCHEMA,
            run: RunSection::default(),
            association,
            alignment,
            ape,
            rpe,
            kitti: None,
            rpg: None,
            robustness: Some(robustness.into()),
            subt_scorer: None,
            motion: Some(MotionSection {
                reference: self.tracks.reference.motion.motion(),
                estimate: self.tracks.estimate.motion.motion(),
            }),
            input: InputSection::default(),
            stream: Some(stream),
            warnings,
        }
    }

    /// With `--robustness-align none`: the running alignment's rotation beyond
    /// [`crate::eval::FRAME_WARN_ROTATION_DEG`] (the stream has no translation bound: its running
    /// alignment keeps none).
    fn frame_warning(&self) -> Option<FrameWarning> {
        if self.opts.robustness_align != RobustnessAlign::None {
            return None;
        }
        let (rotation, _, fitted) = self.running_alignment();
        if fitted == 0 {
            return None;
        }
        let rotation_deg = posegauge_shared::pose::rotation_angle_rad(&rotation).to_degrees();
        (rotation_deg > crate::stages::FRAME_WARN_ROTATION_DEG).then(|| FrameWarning {
            rotation_deg,
            translation_m: None,
            message: format!(
                "the estimate's world frame is rotated {rotation_deg:.1} deg from the reference's (running alignment, {fitted} pairs), and robustness compares world-frame velocities unaligned (--robustness-align none): R_p and R_r measure the frame difference too; use --robustness-align origin unless the estimate is meant to be in the reference frame"
            ),
        })
    }

    fn robustness_section(&self, notes: &mut Vec<String>) -> Result<RobustnessSection, RobustnessNotComputed> {
        let m = &self.merge;
        let r = &self.opts.robustness;
        if m.needs_g && m.g.is_none() {
            let why = "--robustness-align origin needs a matched pair, and there is none";
            notes.push(format!("no robustness: {why}"));
            return Err(RobustnessNotComputed::new(why, None));
        }
        if let Some(section) = stages::knots::robustness_section(&self.opts, &m.score, &m.counters) {
            return Ok(section);
        }
        let why =
            EvalError::NoReferenceVelocity { spacing_s: ns_to_s(r.knot_spacing_ns), gap_s: ns_to_s(r.knot_max_gap_ns) };
        notes.push(format!("no robustness: {why}"));
        let largest = self.tracks.reference.max_interval_ns;
        if largest == 0 {
            return Err(RobustnessNotComputed::new(
                format!("{why}; no reference sample arrived after the first"),
                None,
            ));
        }
        let gap = crate::stages::tidy_ceil_s(ns_to_s(largest)).max(ns_to_s(r.knot_max_gap_ns));
        Err(RobustnessNotComputed::new(
            format!("{why}, and the reference's samples were up to {} s apart", ns_to_s(largest)),
            Some(format!(
                "--knot-spacing {} --knot-max-gap {gap} bridge its largest sample interval (with at least 4 knots in its duration)",
                ns_to_s(r.knot_spacing_ns)
            )),
        ))
    }
}
