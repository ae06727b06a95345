//! The evaluation report: the JSON schema `posegauge.report/1` (a contract scripts rely on), read
//! back as the same types (`table`, `plot` and many runs read saved reports with [`Report`]'s
//! `Deserialize`), and its readable summary.
//!
//! * `sections`: what ran on what, association, APE, RPE, robustness, motion, input counts.
//! * `stream`: the streaming engine's bookkeeping, the transport and the coverage of a live run.
//! * `timing`: the live latency distributions ([`SeriesStats`] over the shared `SeriesSummary`).
//! * `summary`: the text `eval` and `listen` print.
//! * `names`: the closed vocabularies read back as the evaluator's own `&'static str`.

mod health;
mod sections;
mod stream;
mod summary;
mod timing;

pub use crate::names::Name;
pub use health::{Degradation, Episode, FailureAwareness, HealthSection, HealthSummary, RuleSummary, RuleThresholds};
pub use sections::{
    ApeSection, AssociationSection, Curve, FrameWarning, InputCounts, InputSection, Motion, MotionSection,
    RobustnessNotComputed, RobustnessSection, RpeSection, RunSection, SplineName, SubtScorerSection, SubtThreshold,
};
pub use stream::{
    Coverage, EndReason, LatencySummary, PerStream, StreamCapacities, StreamCoverage, StreamOverflow, StreamSection,
    StreamUnmatched, TransportSection, WaitMode,
};
pub use timing::{SeriesStats, TimingSection};

use crate::align::Alignment;
use crate::drift::{KittiDrift, RpgLength};
use posegauge_shared::Hint;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};

pub use crate::names::SCHEMA;

/// The whole report.
///
/// Serialized with every field below in this order, then `timing` (the live evaluator's latency
/// histograms, [`Report::timing`]; `null` for `posegauge eval`).
#[derive(Debug, Clone)]
pub struct Report {
    /// Always [`SCHEMA`].
    pub schema: &'static str,
    /// Which method ran on which sequence (set by the caller; empty from [`crate::eval::evaluate`]).
    pub run: RunSection,
    /// Time association.
    pub association: AssociationSection,
    /// Alignment applied for APE and RPE.
    pub alignment: Alignment,
    /// Absolute pose error.
    pub ape: ApeSection,
    /// Relative pose error.
    pub rpe: RpeSection,
    /// KITTI segment drift (`null` unless asked for).
    pub kitti: Option<KittiDrift>,
    /// rpg sub-trajectory relative errors (`null` unless asked for).
    pub rpg: Option<Vec<RpgLength>>,
    /// SubT-MRS robustness, or why it could not be computed (`null` only in a report read back
    /// that has it so).
    pub robustness: Option<Robustness>,
    /// The SubT-MRS released scorer (`--subt-scorer`, METRICS.md 5b; `null` unless asked for).
    pub subt_scorer: Option<SubtScorerSection>,
    /// Motion statistics (`null` without stamps).
    pub motion: Option<MotionSection>,
    /// What the readers counted.
    pub input: InputSection,
    /// Streaming bookkeeping and which statistics are exact (`null` for `posegauge eval`).
    pub stream: Option<StreamSection>,
    /// Likely mistakes in the input (the readers' hints, prefixed with the file, and the
    /// evaluation's own checks, [`crate::eval`]); never a change of any number. Top-level
    /// `warnings: [{"code": …, "message": …}]`, serialized after `failure_awareness`.
    pub warnings: Vec<Hint>,
}

impl Report {
    /// The live evaluator's latency histograms in brief (`None` for `posegauge eval`).
    pub fn timing(&self) -> Option<&TimingSection> {
        self.stream.as_ref()?.transport.as_ref()?.timing.as_ref()
    }

    /// The live evaluator's health section (`None` for `posegauge eval`).
    pub fn health(&self) -> Option<&HealthSection> {
        self.stream.as_ref()?.transport.as_ref()?.health.as_ref()
    }

    /// The live evaluator's failure-awareness section.
    pub fn failure_awareness(&self) -> Option<&FailureAwareness> {
        self.stream.as_ref()?.transport.as_ref()?.failure_awareness.as_ref()
    }
}

// Written out instead of derived so that `timing` is a top-level key, `null` in a batch report,
// although only the live evaluator (in `stream.transport`) holds it: the report's constructors
// stay as they are. The destructuring is exhaustive: a new field does not compile until it is
// serialized here.
impl Serialize for Report {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct as _;
        let Report {
            schema,
            run,
            association,
            alignment,
            ape,
            rpe,
            kitti,
            rpg,
            robustness,
            subt_scorer,
            motion,
            input,
            stream,
            warnings,
        } = self;
        let mut out = serializer.serialize_struct("Report", 17)?;
        out.serialize_field("schema", schema)?;
        out.serialize_field("run", run)?;
        out.serialize_field("association", association)?;
        out.serialize_field("alignment", alignment)?;
        out.serialize_field("ape", ape)?;
        out.serialize_field("rpe", rpe)?;
        out.serialize_field("kitti", kitti)?;
        out.serialize_field("rpg", rpg)?;
        out.serialize_field("robustness", robustness)?;
        out.serialize_field("subt_scorer", subt_scorer)?;
        out.serialize_field("motion", motion)?;
        out.serialize_field("input", input)?;
        out.serialize_field("stream", stream)?;
        out.serialize_field("timing", &self.timing())?;
        out.serialize_field("health", &self.health())?;
        out.serialize_field("failure_awareness", &self.failure_awareness())?;
        let warnings: Vec<WarningJson<'_>> =
            warnings.iter().map(|h| WarningJson { code: &h.code, message: &h.message }).collect();
        out.serialize_field("warnings", &warnings)?;
        out.end()
    }
}

/// One `warnings[]` entry.
#[derive(Serialize)]
struct WarningJson<'a> {
    code: &'a str,
    message: &'a str,
}

/// SubT-MRS robustness: the section, written with `"computed": true` first, or why it could not
/// be computed, `{"computed": false, "reason": …, "fix": …}`.
#[derive(Debug, Clone)]
pub enum Robustness {
    /// Computed.
    Computed(Box<RobustnessSection>),
    /// Not computed, and the flag that fixes it.
    NotComputed(RobustnessNotComputed),
}

impl Robustness {
    /// The section, when computed.
    pub fn section(&self) -> Option<&RobustnessSection> {
        match self {
            Robustness::Computed(section) => Some(section),
            Robustness::NotComputed(_) => None,
        }
    }
}

impl From<Result<RobustnessSection, RobustnessNotComputed>> for Robustness {
    fn from(r: Result<RobustnessSection, RobustnessNotComputed>) -> Self {
        r.map_or_else(Robustness::NotComputed, |section| Robustness::Computed(Box::new(section)))
    }
}

impl Serialize for Robustness {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Computed<'a> {
            computed: bool,
            #[serde(flatten)]
            section: &'a RobustnessSection,
        }
        match self {
            Robustness::Computed(section) => Computed { computed: true, section }.serialize(serializer),
            Robustness::NotComputed(why) => why.serialize(serializer),
        }
    }
}

impl<'de> Deserialize<'de> for Robustness {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // Buffered once to look at `computed` first: the two forms share no other key.
        let value = serde_json::Value::deserialize(d)?;
        let fail = |e: serde_json::Error| D::Error::custom(format_args!("robustness: {e}"));
        match value.get("computed") {
            Some(serde_json::Value::Bool(true)) => {
                RobustnessSection::deserialize(&value).map(|r| Robustness::Computed(Box::new(r))).map_err(fail)
            }
            Some(serde_json::Value::Bool(false)) => {
                RobustnessNotComputed::deserialize(&value).map(Robustness::NotComputed).map_err(fail)
            }
            _ => Err(D::Error::custom("robustness has no `computed` (true or false)")),
        }
    }
}

/// One `warnings[]` entry as read.
#[derive(Deserialize)]
struct WarningIn {
    code: String,
    message: String,
}

/// The report as written: [`Report`]'s fields, with `robustness` in either form and the live
/// sections (`timing`, `health`, `failure_awareness`) at the top level.
#[derive(Deserialize)]
struct ReportJson {
    #[serde(deserialize_with = "crate::names::schema")]
    schema: Name,
    run: RunSection,
    association: AssociationSection,
    alignment: Alignment,
    ape: ApeSection,
    rpe: RpeSection,
    kitti: Option<KittiDrift>,
    rpg: Option<Vec<RpgLength>>,
    robustness: Option<Robustness>,
    /// Reports written before `--subt-scorer` existed have none.
    #[serde(default)]
    subt_scorer: Option<SubtScorerSection>,
    motion: Option<MotionSection>,
    input: InputSection,
    stream: Option<StreamSection>,
    timing: Option<TimingSection>,
    health: Option<HealthSection>,
    failure_awareness: Option<FailureAwareness>,
    /// Reports written before `warnings` existed have none.
    #[serde(default)]
    warnings: Vec<WarningIn>,
}

// Accepts exactly what `Serialize` writes (and reads it back to an equal JSON text): the live
// sections go back into `stream.transport`, where the live evaluator keeps them.
impl<'de> Deserialize<'de> for Report {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let j = ReportJson::deserialize(d)?;
        let mut stream = j.stream;
        match stream.as_mut().and_then(|s| s.transport.as_mut()) {
            Some(transport) => {
                transport.timing = j.timing;
                transport.health = j.health;
                transport.failure_awareness = j.failure_awareness;
            }
            None if j.timing.is_some() || j.health.is_some() || j.failure_awareness.is_some() => {
                return Err(D::Error::custom(
                    "`timing`, `health` or `failure_awareness` is set but `stream.transport` is null (only a live report has them)",
                ));
            }
            None => {}
        }
        let warnings = j
            .warnings
            .into_iter()
            .map(|w| {
                Ok(Hint {
                    code: crate::names::warning_code(w.code).map_err(D::Error::custom)?.into(),
                    message: w.message,
                })
            })
            .collect::<Result<Vec<_>, D::Error>>()?;
        Ok(Report {
            schema: j.schema,
            run: j.run,
            association: j.association,
            alignment: j.alignment,
            ape: j.ape,
            rpe: j.rpe,
            kitti: j.kitti,
            rpg: j.rpg,
            robustness: j.robustness,
            subt_scorer: j.subt_scorer,
            motion: j.motion,
            input: j.input,
            stream,
            warnings,
        })
    }
}
