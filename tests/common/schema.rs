//! The published JSON Schemas of the reports (`schema/` at the repository's root, draft 2020-12),
//! loaded from the repository at test time and compiled once: every report the tests read back
//! through [`super::compare::json`] or [`super::compare::parse`] is validated against its schema.

use jsonschema::error::ValidationErrorKind;
use jsonschema::{ValidationError, Validator};
use serde_json::Value;
use std::path::PathBuf;
use std::sync::OnceLock;

/// `schema` of a single-run report.
pub const REPORT: &str = "posegauge.report/1";
/// `schema` of a many-runs document.
pub const RUNS: &str = "posegauge.runs/1";
/// The schema file of [`REPORT`] documents, in `schema/`.
pub const REPORT_FILE: &str = "posegauge.report-1.schema.json";
/// The schema file of [`RUNS`] documents, in `schema/`.
pub const RUNS_FILE: &str = "posegauge.runs-1.schema.json";

/// `schema/FILE` of the repository.
pub fn path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("schema").join(file)
}

/// The schema file `schema/FILE`, parsed (panics naming the file when it is missing or not JSON).
pub fn load(file: &str) -> Value {
    let path = path(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// Serves the report schema to the runs schema's `$ref` (by its `$id`): the tests fetch nothing.
struct Local {
    report_id: String,
    report: Value,
}

impl jsonschema::Retrieve for Local {
    fn retrieve(&self, uri: &jsonschema::Uri<String>) -> Result<Value, Box<dyn std::error::Error + Send + Sync>> {
        if uri.as_str() == self.report_id {
            Ok(self.report.clone())
        } else {
            Err(format!("{uri}: not one of posegauge's schemas (the tests fetch no schema)").into())
        }
    }
}

/// A draft 2020-12 validator of `schema/FILE` (its `$ref` to the report schema served locally).
pub fn compile(file: &str) -> Validator {
    let schema = load(file);
    let report = load(REPORT_FILE);
    let report_id = report["$id"].as_str().unwrap_or_else(|| panic!("{REPORT_FILE} has no $id")).to_owned();
    jsonschema::draft202012::options()
        .with_retriever(Local { report_id, report })
        .build(&schema)
        .unwrap_or_else(|e| panic!("{file} does not compile as a JSON Schema: {e} (at {})", e.schema_path()))
}

/// The compiled validator of the documents whose `schema` is `name` ([`REPORT`] or [`RUNS`]),
/// `None` for any other document.
pub fn validator(name: &str) -> Option<&'static Validator> {
    static REPORT_VALIDATOR: OnceLock<Validator> = OnceLock::new();
    static RUNS_VALIDATOR: OnceLock<Validator> = OnceLock::new();
    match name {
        REPORT => Some(REPORT_VALIDATOR.get_or_init(|| compile(REPORT_FILE))),
        RUNS => Some(RUNS_VALIDATOR.get_or_init(|| compile(RUNS_FILE))),
        _ => None,
    }
}

/// Every violation of `doc` against `validator`, as `POINTER: message` (the JSON pointer of the
/// offending key: the missing one, the unknown one, the one of the wrong type or value; `/` for
/// the document itself). An `anyOf` (a nullable section, the two forms of
/// `robustness`) is opened up: the branches that fail only on the section's type or on a `const`
/// discriminator are left out, so the pointer names the key inside the section.
pub fn violations(validator: &Validator, doc: &Value) -> Vec<String> {
    let mut out = Vec::new();
    for error in validator.iter_errors(doc) {
        leaves(&error, &mut out);
    }
    out
}

fn leaves(error: &ValidationError<'_>, out: &mut Vec<String>) {
    if let ValidationErrorKind::AnyOf { context } | ValidationErrorKind::OneOfNotValid { context } = error.kind() {
        let here = error.instance_path().as_str();
        // A branch of another kind: the value's type is not the branch's, or a `const` key
        // directly inside it (`robustness.computed`) says it is the other form.
        let wrong_kind = |branch: &Vec<ValidationError<'static>>| {
            branch.iter().any(|e| {
                let at = e.instance_path().as_str();
                let child =
                    at.strip_prefix(here).and_then(|rest| rest.strip_prefix('/')).is_some_and(|k| !k.contains('/'));
                (matches!(e.kind(), ValidationErrorKind::Type { .. }) && at == here)
                    || (matches!(e.kind(), ValidationErrorKind::Constant { .. }) && child)
            })
        };
        let branches: Vec<_> = context.iter().filter(|b| !wrong_kind(b)).collect();
        if !branches.is_empty() {
            for e in branches.into_iter().flatten() {
                leaves(e, out);
            }
            return;
        }
    }
    // The pointer of the key itself where the error is about a key of an object: the one
    // missing, or each one not allowed.
    let at = error.instance_path().as_str();
    let key = |k: &str| format!("{at}/{}", k.replace('~', "~0").replace('/', "~1"));
    match error.kind() {
        ValidationErrorKind::Required { property } => {
            out.push(format!("{}: missing ({error})", key(property.as_str().unwrap_or_default())));
        }
        ValidationErrorKind::AdditionalProperties { unexpected } => {
            for k in unexpected {
                out.push(format!("{}: unknown key ({error})", key(k)));
            }
        }
        _ => out.push(format!("{}: {error}", if at.is_empty() { "/" } else { at })),
    }
}

/// Panics unless `doc` (a posegauge document, `what` naming where it came from) is valid against
/// the schema its `schema` key names; the message lists every offending key's JSON pointer and
/// what is wrong there. Documents of another `schema` (or none) are not checked.
pub fn assert_valid(doc: &Value, what: &str) {
    let Some(name) = doc.get("schema").and_then(Value::as_str) else { return };
    let Some(validator) = validator(name) else { return };
    let problems = violations(validator, doc);
    assert!(problems.is_empty(), "{what} does not validate against schema/ ({name}):\n  {}", problems.join("\n  "));
}
