//! WIRE.md against the code: every table of the wire contract that names a constant, a flag, an
//! event id, a QoS setting, a field, a health level or rule or a reject reason is parsed and compared with what
//! `posegauge-shared` (and the evaluator's validator) actually define. A change on either side
//! alone fails here, naming the document's line and the code's value.
//!
//! Tables are found by the heading above them (a case-insensitive substring) and their first
//! header cell; rows by their first cell (the `field` column of the payload tables). Cells are
//! compared with backticks removed and whitespace collapsed; `\|` inside a cell is a literal `|`.
//! Numbers are decimal, `0x` hexadecimal (`_` separators allowed) or `a^b`.
//!
//! The last test opens a topic's services the way posegauge does and compares the QoS iceoryx2
//! actually stored with the tables (it needs iceoryx2 shared memory, nothing else).

mod common;

use posegauge_evaluator::report::EndReason;
use posegauge_evaluator::validate::{RejectCounts, StreamValidator};
use posegauge_shared::peer;
use posegauge_shared::trajectory::{QUATERNION_NORM_MIN, QUATERNION_NORM_WARN};
use posegauge_shared::wire::{
    self, HEALTH_BUFFER, HEALTH_MAGIC, HealthEvent, LINK_BUFFER, LINK_MAGIC, LinkSnapshot, MAX_LISTENERS, MAX_NODES,
    MAX_NOTIFIERS, MAX_POSITION_M, MAX_PUBLISHERS, MAX_STAMP_NS, MAX_SUBSCRIBERS, MAX_TOPIC_LEN, METRICS_BUFFER,
    METRICS_MAGIC, MetricsSnapshot, POSE_BUFFER, POSE_MAGIC, PoseSample, Stream, VERSION_ATTRIBUTE, WIRE_VERSION,
    events, flags, health_levels, health_rules, metrics_flags,
};
use std::collections::BTreeSet;
use std::fmt::Debug;
use std::path::PathBuf;

// ---------------------------------------------------------------------------------------------
// Markdown tables

/// One table row: its cells normalised (backticks removed, whitespace collapsed) and as written.
#[derive(Debug, Clone)]
struct Row {
    /// 1-based line in WIRE.md.
    line: usize,
    cells: Vec<String>,
    raw: Vec<String>,
}

#[derive(Debug, Clone)]
struct Table {
    /// The nearest heading above, normalised.
    heading: String,
    /// 1-based line of the header row.
    line: usize,
    header: Vec<String>,
    rows: Vec<Row>,
}

struct Doc {
    tables: Vec<Table>,
}

fn wire_md_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("WIRE.md")
}

/// Splits `| a | b \| c |` into `["a", "b | c"]` (raw, trimmed).
fn split_cells(line: &str) -> Vec<String> {
    let line = line.trim();
    let line = line.strip_prefix('|').unwrap_or(line);
    let mut cells = Vec::new();
    let mut cell = String::new();
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\\' if chars.peek() == Some(&'|') => {
                cell.push('|');
                chars.next();
            }
            '|' => cells.push(std::mem::take(&mut cell).trim().to_string()),
            _ => cell.push(c),
        }
    }
    // Text after the last `|` (a row without its closing pipe) is a cell too.
    if !cell.trim().is_empty() {
        cells.push(cell.trim().to_string());
    }
    cells
}

/// Backticks removed, whitespace collapsed.
fn normalise(s: &str) -> String {
    s.replace('`', "").split_whitespace().collect::<Vec<_>>().join(" ")
}

fn is_separator(cells: &[String]) -> bool {
    !cells.is_empty()
        && cells.iter().all(|c| !c.is_empty() && c.chars().all(|ch| matches!(ch, '-' | ':' | ' ')) && c.contains('-'))
}

impl Doc {
    fn parse(text: &str) -> Doc {
        let mut tables = Vec::new();
        let mut heading = String::new();
        let mut in_code = false;
        let lines: Vec<&str> = text.lines().collect();
        let mut i = 0;
        while i < lines.len() {
            let trimmed = lines[i].trim();
            if trimmed.starts_with("```") {
                in_code = !in_code;
                i += 1;
                continue;
            }
            if in_code {
                i += 1;
                continue;
            }
            if trimmed.starts_with('#') {
                heading = normalise(trimmed.trim_start_matches('#'));
                i += 1;
                continue;
            }
            if trimmed.starts_with('|') {
                let start = i;
                while i < lines.len() && lines[i].trim().starts_with('|') {
                    i += 1;
                }
                let block = &lines[start..i];
                let header_raw = split_cells(block[0]);
                let has_separator = block.len() >= 2 && is_separator(&split_cells(block[1]));
                assert!(
                    has_separator,
                    "WIRE.md line {}: a table without a `|---|` separator row under its header",
                    start + 1
                );
                let rows = block[2..]
                    .iter()
                    .enumerate()
                    .map(|(k, l)| {
                        let raw = split_cells(l);
                        Row { line: start + 3 + k, cells: raw.iter().map(String::as_str).map(normalise).collect(), raw }
                    })
                    .collect();
                tables.push(Table {
                    heading: heading.clone(),
                    line: start + 1,
                    header: header_raw.iter().map(String::as_str).map(normalise).collect(),
                    rows,
                });
                continue;
            }
            i += 1;
        }
        Doc { tables }
    }

    fn load() -> Doc {
        let path = wire_md_path();
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        Doc::parse(&text)
    }

    /// The one table under a heading containing `heading` whose first header cell is `first`.
    fn table(&self, heading: &str, first: &str) -> &Table {
        let found: Vec<&Table> = self
            .tables
            .iter()
            .filter(|t| {
                t.heading.to_lowercase().contains(&heading.to_lowercase())
                    && t.header.first().is_some_and(|h| h.eq_ignore_ascii_case(first))
            })
            .collect();
        match found.as_slice() {
            [t] => t,
            [] => panic!(
                "WIRE.md has no table with first column `{first}` under a heading containing `{heading}`; tables: {:?}",
                self.tables
                    .iter()
                    .map(|t| format!("line {} under `{}`: {:?}", t.line, t.heading, t.header))
                    .collect::<Vec<_>>()
            ),
            _ => panic!(
                "WIRE.md has {} tables with first column `{first}` under `{heading}` (lines {:?}): make the heading unique",
                found.len(),
                found.iter().map(|t| t.line).collect::<Vec<_>>()
            ),
        }
    }
}

impl Table {
    fn name(&self) -> String {
        format!("table `{}` under `{}` (WIRE.md line {})", self.header.join(" | "), self.heading, self.line)
    }

    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h.eq_ignore_ascii_case(name))
            .unwrap_or_else(|| panic!("{}: no column `{name}`", self.name()))
    }

    /// The rows' cells in column `col`, in order.
    fn column(&self, col: usize) -> Vec<String> {
        self.rows.iter().map(|r| r.cells.get(col).cloned().unwrap_or_default()).collect()
    }

    /// The first cells, in order.
    fn keys(&self) -> Vec<String> {
        self.column(0)
    }

    /// The row whose cell in column `key_col` is `key`.
    fn row_by(&self, key_col: usize, key: &str) -> &Row {
        let found: Vec<&Row> = self.rows.iter().filter(|r| r.cells.get(key_col).is_some_and(|c| c == key)).collect();
        match found.as_slice() {
            [r] => r,
            [] => panic!("{}: no row `{key}` (the code has it); rows: {:?}", self.name(), self.column(key_col)),
            _ => panic!("{}: row `{key}` appears {} times", self.name(), found.len()),
        }
    }

    fn row(&self, key: &str) -> &Row {
        self.row_by(0, key)
    }

    /// The cell of row `key` in column `col` (normalised) and the row's line.
    fn get(&self, key: &str, col: &str) -> (String, usize) {
        let c = self.col(col);
        let row = self.row(key);
        let cell =
            row.cells.get(c).unwrap_or_else(|| panic!("WIRE.md line {}: row `{key}` has no `{col}` cell", row.line));
        (cell.clone(), row.line)
    }

    /// Fails unless the first cells are exactly `expected` (as a set: missing and extra named).
    fn assert_keys(&self, expected: &[&str]) {
        let doc: BTreeSet<String> = self.keys().into_iter().collect();
        let code: BTreeSet<String> = expected.iter().map(|s| s.to_string()).collect();
        let missing: Vec<&String> = code.difference(&doc).collect();
        let extra: Vec<&String> = doc.difference(&code).collect();
        let keys = self.keys();
        let twice: BTreeSet<&String> = keys.iter().filter(|k| keys.iter().filter(|o| o == k).count() > 1).collect();
        assert!(
            missing.is_empty() && extra.is_empty() && twice.is_empty(),
            "{}: rows differ from the code: missing {missing:?}, not in the code {extra:?}, listed twice {twice:?}; the code has {code:?}",
            self.name()
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Values

/// The first word of a cell, without trailing punctuation.
fn first_word(cell: &str) -> String {
    cell.split_whitespace().next().unwrap_or("").trim_end_matches([',', ';', ':', '.']).to_string()
}

/// `123`, `1_024`, `0x5350_4750`, `2^62`: the first word of `cell`.
fn int(cell: &str, line: usize) -> u64 {
    let w = first_word(cell).replace('_', "");
    let parsed = if let Some(hex) = w.strip_prefix("0x").or_else(|| w.strip_prefix("0X")) {
        u64::from_str_radix(hex, 16).ok()
    } else if let Some((base, exp)) = w.split_once('^') {
        match (base.parse::<u64>(), exp.parse::<u32>()) {
            (Ok(b), Ok(e)) => b.checked_pow(e),
            _ => None,
        }
    } else {
        w.parse::<u64>().ok()
    };
    parsed.unwrap_or_else(|| panic!("WIRE.md line {line}: `{cell}` does not start with an integer"))
}

/// `1e8`, `1e-6`, `0.5`: the first word of `cell`.
fn float(cell: &str, line: usize) -> f64 {
    let w = first_word(cell);
    w.parse::<f64>().unwrap_or_else(|_| panic!("WIRE.md line {line}: `{cell}` does not start with a number"))
}

/// `on`/`off` (also yes/no, true/false).
fn boolean(cell: &str, line: usize) -> bool {
    match first_word(cell).to_lowercase().as_str() {
        "on" | "yes" | "true" => true,
        "off" | "no" | "false" => false,
        _ => panic!("WIRE.md line {line}: `{cell}` is not on/off"),
    }
}

/// Fails with the doc's line, what the doc says and what the code says.
#[track_caller]
fn same<T: PartialEq + Debug>(what: &str, line: usize, doc: T, code: T) {
    assert!(doc == code, "WIRE.md line {line}: {what} is {doc:?} in the document, but {code:?} in the code");
}

/// `[u8; 4]` magic as the ASCII bytes it is in memory (little-endian host).
fn magic_text(magic: u32) -> String {
    String::from_utf8_lossy(&magic.to_le_bytes()).into_owned()
}

/// The text between the first pair of double quotes in `cell`.
fn quoted(cell: &str) -> Option<&str> {
    let start = cell.find('"')? + 1;
    let len = cell[start..].find('"')?;
    Some(&cell[start..start + len])
}

// ---------------------------------------------------------------------------------------------
// Struct layouts

/// Size of the field a projection points at.
fn size_of_field<T, F>(_: fn(&T) -> &F) -> usize {
    core::mem::size_of::<F>()
}

/// Rust's name of the field's type (`u32`, `[f64; 3]`).
fn type_of_field<T, F>(_: fn(&T) -> &F) -> &'static str {
    std::any::type_name::<F>()
}

/// One field: name, offset, size, type.
type Field = (&'static str, usize, usize, &'static str);

/// Every field of a struct, in declaration order. The destructuring pattern has no `..`: a field
/// added to the struct and not listed here fails to compile (and a listed field that the struct
/// lacks, too), so this list is the struct's.
macro_rules! fields {
    ($ty:ident { $($field:ident),* $(,)? }) => {{
        #[allow(dead_code)]
        fn exhaustive(v: $ty) {
            let $ty { $($field: _),* } = v;
        }
        vec![$((
            stringify!($field),
            core::mem::offset_of!($ty, $field),
            size_of_field(|v: &$ty| &v.$field),
            type_of_field(|v: &$ty| &v.$field),
        )),*]
    }};
}

fn pose_sample_fields() -> Vec<Field> {
    fields!(PoseSample {
        magic,
        version,
        flags,
        reserved,
        sequence,
        stamp_ns,
        publish_ns,
        position,
        orientation_xyzw,
        confidence,
    })
}

fn metrics_snapshot_fields() -> Vec<Field> {
    fields!(MetricsSnapshot {
        magic,
        version,
        flags,
        reserved,
        sequence,
        estimate_received,
        reference_received,
        estimate_lost,
        reference_lost,
        rejected,
        matched,
        reference_knots,
        matched_knots,
        last_estimate_stamp_ns,
        ate_rmse_m,
        rpe_translation_rmse_m,
        rpe_rotation_rmse_deg,
        r_p,
        r_r,
        latency_p50_ns,
        latency_p99_ns,
        window_ns,
        win_drift_translation_m_per_s,
        win_drift_rotation_deg_per_s,
        win_velocity_error_median_m_per_s,
        win_angular_velocity_error_median_deg_per_s,
        win_r_p,
        win_r_r,
        win_estimate_rate_hz,
        win_longest_estimate_gap_s,
        win_latency_p99_ns,
        confidence_last,
        win_confidence_min,
        health_level,
        health_active,
    })
}

fn health_event_fields() -> Vec<Field> {
    fields!(HealthEvent {
        magic,
        version,
        rule,
        level,
        previous_level,
        reserved,
        sequence,
        stamp_ns,
        raised_ns,
        value,
        threshold,
    })
}

fn link_snapshot_fields() -> Vec<Field> {
    fields!(LinkSnapshot {
        magic,
        version,
        flags,
        reserved,
        p50_ns,
        p90_ns,
        p99_ns,
        p999_ns,
        max_ns,
        mean_ns,
        count,
        skipped,
        saturated,
        clock_rtt_ns,
        rejected,
        dropped,
    })
}

/// The field table of `ty` against the struct: the same fields in the same order, each with the
/// code's offset and type, laid end to end up to the struct's size.
fn check_layout(doc: &Doc, ty: &str, code: &[Field], size: usize) {
    let t = doc.table(ty, "offset");
    let (f, o, ty_col) = (t.col("field"), t.col("offset"), t.col("type"));
    let doc_names = t.column(f);
    let code_names: Vec<String> = code.iter().map(|c| c.0.to_string()).collect();
    let missing: Vec<&String> = code_names.iter().filter(|n| !doc_names.contains(n)).collect();
    let extra: Vec<&String> = doc_names.iter().filter(|n| !code_names.contains(n)).collect();
    assert!(
        doc_names == code_names,
        "{}: the fields of {ty} differ from the struct: missing {missing:?}, not in the struct {extra:?}; the struct has, in order, {code_names:?}",
        t.name()
    );
    let mut end = 0;
    for &(name, offset, field_size, rust_type) in code {
        let row = t.row_by(f, name);
        same(&format!("the offset of {ty}.{name}"), row.line, int(&row.cells[o], row.line), offset as u64);
        same(&format!("the type of {ty}.{name}"), row.line, normalise(&row.cells[ty_col]), normalise(rust_type));
        assert_eq!(
            offset, end,
            "WIRE.md line {}: {ty}.{name} does not start where the previous field ends (padding)",
            row.line
        );
        end = offset + field_size;
    }
    assert_eq!(end, size, "{}: the fields of {ty} end at {end} B, but the struct is {size} B", t.name());
}

// ---------------------------------------------------------------------------------------------
// Tests

#[test]
fn the_wire_version_and_the_iceoryx2_version_are_the_documented_ones() {
    let doc = Doc::load();
    let t = doc.table("Overview", "item");
    let (v, line) = t.get("WIRE_VERSION", "value");
    same("WIRE_VERSION", line, int(&v, line), u64::from(WIRE_VERSION));

    // `0.10.x`: the version the lock file resolves iceoryx2 to must start with `0.10.`.
    let (ice, line) = t.get("iceoryx2", "value");
    let series = first_word(&ice);
    let prefix = series.strip_suffix('x').unwrap_or_else(|| panic!("WIRE.md line {line}: `{series}` is not `A.B.x`"));
    let lock_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock");
    let lock = std::fs::read_to_string(&lock_path).unwrap_or_else(|e| panic!("{}: {e}", lock_path.display()));
    let locked: Vec<&str> = lock
        .split("[[package]]")
        .filter(|p| p.lines().any(|l| l.trim() == "name = \"iceoryx2\""))
        .filter_map(|p| p.lines().find_map(|l| l.trim().strip_prefix("version = \"")?.strip_suffix('"')))
        .collect();
    assert!(!locked.is_empty(), "Cargo.lock has no iceoryx2 package");
    for version in locked {
        assert!(
            version.starts_with(prefix),
            "WIRE.md line {line}: iceoryx2 {series}, but Cargo.lock has iceoryx2 {version}"
        );
    }
}

#[test]
fn service_names_and_topic_rules_are_the_documented_ones() {
    let doc = Doc::load();
    let t = doc.table("Service names", "service");
    let topic = "<topic>";
    let names =
        [wire::service_name(topic, Stream::Reference.name()), wire::service_name(topic, Stream::Estimate.name())];
    for name in &names {
        let (payload, line) = t.get(name, "payload");
        same(&format!("the payload of {name}"), line, payload.as_str(), "PoseSample");
    }
    let metrics = wire::service_name(topic, "metrics");
    let (payload, line) = t.get(&metrics, "payload");
    same(&format!("the payload of {metrics}"), line, payload.as_str(), "MetricsSnapshot");
    let health = wire::service_name(topic, "health");
    let (payload, line) = t.get(&health, "payload");
    same(&format!("the payload of {health}"), line, payload.as_str(), "HealthEvent");
    let (publisher, line) = t.get(&health, "published by");
    same(&format!("the publisher of {health}"), line, publisher.as_str(), "the evaluator");
    let link = wire::service_name(topic, "link");
    let (payload, line) = t.get(&link, "payload");
    same(&format!("the payload of {link}"), line, payload.as_str(), "LinkSnapshot");
    t.assert_keys(&[names[0].as_str(), names[1].as_str(), metrics.as_str(), health.as_str(), link.as_str()]);

    let rules = doc.table("Service names", "rule");
    let (len, line) = rules.get("MAX_TOPIC_LEN", "value");
    same("MAX_TOPIC_LEN", line, int(&len, line), MAX_TOPIC_LEN as u64);
    // The longest topic gives a service name iceoryx2 takes, one byte more does not.
    let longest = wire::service_name(&"x".repeat(MAX_TOPIC_LEN), Stream::Reference.name());
    assert!(
        iceoryx2::prelude::ServiceName::new(&longest).is_ok(),
        "a {MAX_TOPIC_LEN}-byte topic is no iceoryx2 service"
    );
    let too_long = wire::service_name(&"x".repeat(MAX_TOPIC_LEN + 1), Stream::Reference.name());
    assert!(iceoryx2::prelude::ServiceName::new(&too_long).is_err(), "MAX_TOPIC_LEN is not the longest usable topic");
    assert!(wire::validate_topic("").is_err(), "WIRE.md line {line}: an empty topic must be refused");
    assert!(wire::validate_topic(&"x".repeat(MAX_TOPIC_LEN)).is_ok());
    assert!(wire::validate_topic(&"x".repeat(MAX_TOPIC_LEN + 1)).is_err());

    // `characters`: ASCII letters and digits, and the punctuation given as single-character
    // code spans. Every printable ASCII character is accepted exactly when the document says so.
    let row = rules.row("characters");
    let raw = &row.raw[rules.col("value")];
    let punctuation: BTreeSet<char> = raw
        .split('`')
        .skip(1)
        .step_by(2)
        .filter_map(|s| {
            let mut c = s.chars();
            match (c.next(), c.next()) {
                (Some(ch), None) => Some(ch),
                _ => None,
            }
        })
        .collect();
    assert!(!punctuation.is_empty(), "WIRE.md line {}: no `c` code spans in the characters rule", row.line);
    for b in 0x20u8..0x7f {
        let c = b as char;
        let doc_ok = c.is_ascii_alphanumeric() || punctuation.contains(&c);
        let code_ok = wire::validate_topic(&format!("a{c}b")).is_ok();
        same(&format!("whether topics may contain {c:?}"), row.line, doc_ok, code_ok);
    }
    assert!(wire::validate_topic("aüb").is_err(), "non-ASCII must be refused");
}

#[test]
fn the_qos_tables_are_the_constants_and_what_doctor_expects() {
    let doc = Doc::load();
    let expected = |leaf: &str, what: &str| {
        peer::expected_pubsub(&wire::service_name("t", leaf))
            .unwrap_or_else(|| panic!("peer::expected_pubsub knows no {what} service (posegauge/t/{leaf})"))
    };
    let poses = expected(Stream::Estimate.name(), "pose");
    let metrics = expected("metrics", "metrics");
    let health = expected("health", "health");
    let link = expected("link", "link");
    let reference = peer::expected_pubsub(&wire::service_name("t", Stream::Reference.name()));
    assert_eq!(reference.as_ref(), Some(&poses), "the two pose services must have the same QoS");

    // One column of the QoS tables: its services' constants and what doctor expects of them.
    struct Column<'a> {
        col: &'static str,
        what: &'static str,
        buffer: usize,
        safe_overflow: bool,
        doctor: &'a peer::PubSubInfo,
    }
    let columns = [
        Column { col: "poses", what: "the pose services", buffer: POSE_BUFFER, safe_overflow: false, doctor: &poses },
        Column {
            col: "metrics",
            what: "the metrics service",
            buffer: METRICS_BUFFER,
            safe_overflow: true,
            doctor: &metrics,
        },
        Column {
            col: "health",
            what: "the health service",
            buffer: HEALTH_BUFFER,
            safe_overflow: true,
            doctor: &health,
        },
        Column { col: "link", what: "the link service", buffer: LINK_BUFFER, safe_overflow: true, doctor: &link },
    ];

    let t = doc.table("Publish-subscribe QoS", "setting");
    let settings = ["max_publishers", "max_subscribers", "max_nodes", "subscriber_max_buffer_size", "history_size"];
    for c in &columns {
        let d = c.doctor;
        let rows: [(&str, usize, usize); 5] = [
            ("max_publishers", MAX_PUBLISHERS, d.max_publishers),
            ("max_subscribers", MAX_SUBSCRIBERS, d.max_subscribers),
            ("max_nodes", MAX_NODES, d.max_nodes),
            ("subscriber_max_buffer_size", c.buffer, d.subscriber_max_buffer_size),
            // No constant: every service has no history.
            ("history_size", 0, d.history_size),
        ];
        for (setting, constant, doctor) in rows {
            // The constants and doctor's expectations must agree before the document is compared.
            assert_eq!(constant, doctor, "{setting} of {}: wire constants and peer::expected_pubsub differ", c.what);
            let (v, line) = t.get(setting, c.col);
            same(&format!("publish-subscribe {setting} of {}", c.what), line, int(&v, line), constant as u64);
        }
        assert_eq!(
            c.safe_overflow, d.safe_overflow,
            "safe overflow of {}: wire.rs and peer::expected_pubsub differ",
            c.what
        );
        let (v, line) = t.get("enable_safe_overflow", c.col);
        same(&format!("enable_safe_overflow of {}", c.what), line, boolean(&v, line), c.safe_overflow);
    }
    let mut keys = settings.to_vec();
    keys.push("enable_safe_overflow");
    t.assert_keys(&keys);
    // The constant column names each column's buffer constant.
    let (constants, line) = t.get("subscriber_max_buffer_size", "constant");
    for name in ["POSE_BUFFER", "METRICS_BUFFER", "HEALTH_BUFFER", "LINK_BUFFER"] {
        assert!(constants.contains(name), "WIRE.md line {line}: the buffer constants should name {name}");
    }

    let e = doc.table("Event QoS", "setting");
    let expected = peer::expected_event();
    let dropped = events::NOTIFIER_DROPPED.as_value();
    let dead = events::NOTIFIER_DEAD.as_value();
    let rows: [(&str, usize, usize); 5] = [
        ("max_notifiers", MAX_NOTIFIERS, expected.max_notifiers),
        ("max_listeners", MAX_LISTENERS, expected.max_listeners),
        ("max_nodes", MAX_NODES, expected.max_nodes),
        ("notifier_dropped_event", dropped, expected.notifier_dropped_event.unwrap_or(usize::MAX)),
        ("notifier_dead_event", dead, expected.notifier_dead_event.unwrap_or(usize::MAX)),
    ];
    for (setting, constant, doctor) in rows {
        assert_eq!(constant, doctor, "{setting}: wire constants and peer::expected_event differ");
        for c in &columns {
            let (v, line) = e.get(setting, c.col);
            same(&format!("event {setting} ({})", c.col), line, int(&v, line), constant as u64);
        }
    }
    e.assert_keys(&rows.map(|r| r.0));
    // The relations the constant column states.
    let (_, line) = e.get("max_notifiers", "constant");
    same("MAX_NOTIFIERS = MAX_PUBLISHERS + 2", line, MAX_NOTIFIERS, MAX_PUBLISHERS + 2);
    let (_, line) = e.get("max_listeners", "constant");
    same("MAX_LISTENERS = MAX_SUBSCRIBERS", line, MAX_LISTENERS, MAX_SUBSCRIBERS);
}

#[test]
fn the_version_attribute_is_the_documented_one() {
    let doc = Doc::load();
    let t = doc.table("Attribute", "key");
    t.assert_keys(&[VERSION_ATTRIBUTE]);
    let row = t.row(VERSION_ATTRIBUTE);
    let raw = &row.raw[t.col("value")];
    let value =
        quoted(raw).unwrap_or_else(|| panic!("WIRE.md line {}: the value `{raw}` is not a quoted string", row.line));
    same("the value of posegauge.wire_version", row.line, value.to_string(), WIRE_VERSION.to_string());
    let (kind, line) = t.get(VERSION_ATTRIBUTE, "type");
    same("the attribute's type", line, kind.as_str(), "string");
}

#[test]
fn payload_types_have_the_documented_names_sizes_alignments_and_magics() {
    use iceoryx2::service::static_config::message_type_details::{TypeDetail, TypeVariant};
    let doc = Doc::load();
    let t = doc.table("Payloads", "type");
    t.assert_keys(&["PoseSample", "MetricsSnapshot", "HealthEvent", "LinkSnapshot"]);
    let types = [
        ("PoseSample", TypeDetail::new::<PoseSample>(TypeVariant::FixedSize), POSE_MAGIC, "POSE_MAGIC"),
        ("MetricsSnapshot", TypeDetail::new::<MetricsSnapshot>(TypeVariant::FixedSize), METRICS_MAGIC, "METRICS_MAGIC"),
        ("HealthEvent", TypeDetail::new::<HealthEvent>(TypeVariant::FixedSize), HEALTH_MAGIC, "HEALTH_MAGIC"),
        ("LinkSnapshot", TypeDetail::new::<LinkSnapshot>(TypeVariant::FixedSize), LINK_MAGIC, "LINK_MAGIC"),
    ];
    for (ty, detail, magic, magic_name) in types {
        let (name, line) = t.get(ty, "iceoryx2 type name");
        same(&format!("the iceoryx2 type name of {ty}"), line, name, detail.type_name().to_string());
        let (size, line) = t.get(ty, "size");
        same(&format!("the size of {ty}"), line, int(&size, line), detail.size() as u64);
        let (align, line) = t.get(ty, "alignment");
        same(&format!("the alignment of {ty}"), line, int(&align, line), detail.alignment() as u64);
        let (m, line) = t.get(ty, "magic");
        same(magic_name, line, format!("{:#010x}", int(&m, line)), format!("{magic:#010x}"));
        assert!(m.contains(magic_name), "WIRE.md line {line}: the magic of {ty} should name {magic_name}");
        let bytes = quoted(&m).unwrap_or_else(|| panic!("WIRE.md line {line}: no quoted bytes in `{m}`"));
        same(&format!("the bytes of {magic_name}"), line, bytes.to_string(), magic_text(magic));
    }
}

#[test]
fn pose_sample_fields_are_the_documented_ones() {
    let doc = Doc::load();
    check_layout(&doc, "PoseSample", &pose_sample_fields(), core::mem::size_of::<PoseSample>());
    let t = doc.table("Payloads", "type");
    let (size, line) = t.get("PoseSample", "size");
    same("the size of PoseSample", line, int(&size, line), core::mem::size_of::<PoseSample>() as u64);
    let (align, line) = t.get("PoseSample", "alignment");
    same("the alignment of PoseSample", line, int(&align, line), core::mem::align_of::<PoseSample>() as u64);
}

#[test]
fn metrics_snapshot_fields_are_the_documented_ones() {
    let doc = Doc::load();
    check_layout(&doc, "MetricsSnapshot", &metrics_snapshot_fields(), core::mem::size_of::<MetricsSnapshot>());
    let t = doc.table("Payloads", "type");
    let (size, line) = t.get("MetricsSnapshot", "size");
    same("the size of MetricsSnapshot", line, int(&size, line), core::mem::size_of::<MetricsSnapshot>() as u64);
    let (align, line) = t.get("MetricsSnapshot", "alignment");
    same("the alignment of MetricsSnapshot", line, int(&align, line), core::mem::align_of::<MetricsSnapshot>() as u64);
    // The default snapshot is what "unknown" means in the table's preamble.
    let d = MetricsSnapshot::default();
    assert_eq!(
        (d.magic, d.version, d.health_level, d.health_active),
        (METRICS_MAGIC, WIRE_VERSION, health_levels::OK, 0)
    );
    assert_eq!((d.window_ns, d.win_latency_p99_ns), (0, -1), "unknown window and windowed latency");
    for (name, v) in [
        ("win_drift_translation_m_per_s", d.win_drift_translation_m_per_s),
        ("win_r_p", d.win_r_p),
        ("confidence_last", d.confidence_last),
        ("win_confidence_min", d.win_confidence_min),
    ] {
        assert!(v.is_nan(), "MetricsSnapshot::default().{name} is {v}, WIRE.md says unknown floats are NaN");
    }
}

#[test]
fn health_event_fields_are_the_documented_ones() {
    let doc = Doc::load();
    check_layout(&doc, "HealthEvent", &health_event_fields(), core::mem::size_of::<HealthEvent>());
    let t = doc.table("Payloads", "type");
    let (size, line) = t.get("HealthEvent", "size");
    same("the size of HealthEvent", line, int(&size, line), core::mem::size_of::<HealthEvent>() as u64);
    let (align, line) = t.get("HealthEvent", "alignment");
    same("the alignment of HealthEvent", line, int(&align, line), core::mem::align_of::<HealthEvent>() as u64);
    let e = HealthEvent::new(health_rules::LATENCY, health_levels::WARN, health_levels::OK, 7);
    assert_eq!((e.magic, e.version, e.reserved), (HEALTH_MAGIC, WIRE_VERSION, 0), "HealthEvent::new's header");
}

#[test]
fn link_snapshot_fields_are_the_documented_ones() {
    let doc = Doc::load();
    check_layout(&doc, "LinkSnapshot", &link_snapshot_fields(), core::mem::size_of::<LinkSnapshot>());
    let d = LinkSnapshot::default();
    assert_eq!((d.magic, d.version, d.flags, d.reserved), (LINK_MAGIC, WIRE_VERSION, 0, 0), "LinkSnapshot's header");
    assert!(d.p50_ns == u64::MAX && d.mean_ns.is_nan() && d.clock_rtt_ns == -1, "WIRE.md: unknown values");
}

#[test]
fn health_levels_and_rules_are_the_documented_ones() {
    let doc = Doc::load();
    let levels = doc.table("Health levels", "level");
    let code = [("OK", health_levels::OK), ("WARN", health_levels::WARN), ("ERROR", health_levels::ERROR)];
    levels.assert_keys(&code.map(|c| c.0));
    for (name, value) in code {
        let (v, line) = levels.get(name, "value");
        same(&format!("the health level {name}"), line, int(&v, line), u64::from(value));
        let (n, line) = levels.get(name, "name");
        same(&format!("the name of the health level {name}"), line, n.as_str(), health_levels::name(value));
    }

    let rules = doc.table("Health rules", "rule");
    // Every rule constant, by name: a rule added to NAMES without a constant (or the reverse) fails.
    let code: [(&str, u32); 14] = [
        ("estimate_dropout", health_rules::ESTIMATE_DROPOUT),
        ("estimate_rate", health_rules::ESTIMATE_RATE),
        ("stamp_backwards", health_rules::STAMP_BACKWARDS),
        ("stamp_future", health_rules::STAMP_FUTURE),
        ("position_jump", health_rules::POSITION_JUMP),
        ("attitude_jump", health_rules::ATTITUDE_JUMP),
        ("speed", health_rules::SPEED),
        ("angular_rate", health_rules::ANGULAR_RATE),
        ("acceleration", health_rules::ACCELERATION),
        ("latency", health_rules::LATENCY),
        ("confidence", health_rules::CONFIDENCE),
        ("drift_translation", health_rules::DRIFT_TRANSLATION),
        ("drift_rotation", health_rules::DRIFT_ROTATION),
        ("velocity_error", health_rules::VELOCITY_ERROR),
    ];
    assert_eq!(
        code.map(|c| c.0),
        health_rules::NAMES,
        "health_rules::NAMES is not the rule constants' names in id order"
    );
    rules.assert_keys(&health_rules::NAMES);
    let (value_col, needs_col) = (rules.col("value (unit)"), rules.col("needs"));
    let pose_flags = ["END_OF_STREAM", "RESET", "HAS_CONFIDENCE", "MONOTONIC_STAMP", "INTERRUPTED"];
    for (name, id) in code {
        same(&format!("health_rules::name({id})"), rules.line, health_rules::name(id), name);
        let (v, line) = rules.get(name, "id");
        same(&format!("the id of the health rule {name}"), line, int(&v, line), u64::from(id));
        // `health_active` is a u32 of rule bits.
        assert!(id < u32::BITS, "WIRE.md line {line}: rule {name} has id {id}, beyond the bits of health_active");
        let row = rules.row(name);
        assert!(
            row.cells.get(value_col).is_some_and(|c| !c.is_empty()),
            "WIRE.md line {}: the health rule {name} has no value (unit)",
            row.line
        );
        // A flag the rule needs is a pose flag of §6.
        let needs = &row.raw[needs_col];
        for code_span in needs.split('`').skip(1).step_by(2) {
            assert!(
                pose_flags.contains(&code_span),
                "WIRE.md line {}: the health rule {name} needs `{code_span}`, which is no pose flag",
                row.line
            );
        }
    }
}

#[test]
fn the_version_history_ends_with_this_version() {
    let doc = Doc::load();
    let t = doc.table("Versioning", "version");
    let versions: Vec<u64> = t.rows.iter().map(|r| int(&r.cells[0], r.line)).collect();
    let expected: Vec<u64> = (1..=u64::from(WIRE_VERSION)).collect();
    same("the versions of the version history", t.line, versions, expected);
}

/// A flag table against `(name, value)`: names, values and bit numbers.
fn check_flags(doc: &Doc, heading: &str, code: &[(&str, u32)]) -> u32 {
    let t = doc.table(heading, "flag");
    t.assert_keys(&code.iter().map(|c| c.0).collect::<Vec<_>>());
    let mut all = 0;
    for &(name, value) in code {
        assert!(value.is_power_of_two(), "{name} = {value:#x} is not one bit");
        let (v, line) = t.get(name, "value");
        same(&format!("the value of {name}"), line, format!("{:#x}", int(&v, line)), format!("{value:#x}"));
        let (bit, line) = t.get(name, "bit");
        same(&format!("the bit of {name}"), line, int(&bit, line), u64::from(value.trailing_zeros()));
        assert_eq!(all & value, 0, "{name} shares a bit with another flag");
        all |= value;
    }
    all
}

#[test]
fn pose_and_metrics_flags_are_the_documented_ones() {
    let doc = Doc::load();
    let pose = check_flags(
        &doc,
        "Pose flags",
        &[
            ("END_OF_STREAM", flags::END_OF_STREAM),
            ("RESET", flags::RESET),
            ("HAS_CONFIDENCE", flags::HAS_CONFIDENCE),
            ("MONOTONIC_STAMP", flags::MONOTONIC_STAMP),
            ("INTERRUPTED", flags::INTERRUPTED),
        ],
    );
    // KNOWN is what the evaluator accepts: a bit added there (or removed) must be documented.
    let t = doc.table("Pose flags", "flag");
    same(
        &format!("flags::KNOWN (the OR of {})", t.name()),
        t.line,
        format!("{pose:#x}"),
        format!("{:#x}", flags::KNOWN),
    );
    check_flags(
        &doc,
        "Metrics flags",
        &[
            ("FINAL", metrics_flags::FINAL),
            ("REFERENCE_ENDED", metrics_flags::REFERENCE_ENDED),
            ("ESTIMATE_ENDED", metrics_flags::ESTIMATE_ENDED),
        ],
    );
}

#[test]
fn event_ids_are_the_documented_ones() {
    let doc = Doc::load();
    let t = doc.table("Event ids", "event");
    let code = [
        ("DATA", events::DATA.as_value()),
        ("NOTIFIER_DROPPED", events::NOTIFIER_DROPPED.as_value()),
        ("NOTIFIER_DEAD", events::NOTIFIER_DEAD.as_value()),
    ];
    t.assert_keys(&code.map(|c| c.0));
    for (name, id) in code {
        let (v, line) = t.get(name, "id");
        same(&format!("the event id {name}"), line, int(&v, line), id as u64);
    }
}

/// The keys of a value serialized to a JSON object.
fn json_keys(value: impl serde::Serialize, what: &str) -> Vec<String> {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::Object(map)) => map.keys().cloned().collect(),
        other => panic!("{what} does not serialize to a JSON object: {other:?}"),
    }
}

#[test]
fn reject_reasons_limits_and_counts_are_the_documented_ones() {
    let doc = Doc::load();
    let reasons = json_keys(RejectCounts::default(), "RejectCounts");
    let t = doc.table("rejects", "reason");
    t.assert_keys(&reasons.iter().map(String::as_str).collect::<Vec<_>>());

    let limits = doc.table("rejects", "limit");
    limits.assert_keys(&["MAX_POSITION_M", "MAX_STAMP_NS", "QUATERNION_NORM_MIN", "QUATERNION_NORM_WARN"]);
    let (v, line) = limits.get("MAX_POSITION_M", "value");
    same("MAX_POSITION_M", line, float(&v, line), MAX_POSITION_M);
    let (v, line) = limits.get("MAX_STAMP_NS", "value");
    same("MAX_STAMP_NS", line, int(&v, line), MAX_STAMP_NS as u64);
    let (v, line) = limits.get("QUATERNION_NORM_MIN", "value");
    same("QUATERNION_NORM_MIN", line, float(&v, line), QUATERNION_NORM_MIN);
    let (v, line) = limits.get("QUATERNION_NORM_WARN", "value");
    same("QUATERNION_NORM_WARN", line, float(&v, line), QUATERNION_NORM_WARN);

    // `stream.transport.<stream>.*`: every counter the report has for a stream, and no other.
    let counts = doc.table("rejects", "key");
    let keys = json_keys(StreamValidator::default(), "StreamValidator");
    counts.assert_keys(&keys.iter().map(String::as_str).collect::<Vec<_>>());
}

/// Every end reason; a variant added to `EndReason` fails to compile here until it is listed.
fn end_reasons() -> [EndReason; 5] {
    let all = [
        EndReason::EndOfStream,
        EndReason::Interrupted,
        EndReason::PublisherInterrupted,
        EndReason::PublisherDied,
        EndReason::IdleTimeout,
    ];
    for r in all {
        match r {
            EndReason::EndOfStream
            | EndReason::Interrupted
            | EndReason::PublisherInterrupted
            | EndReason::PublisherDied
            | EndReason::IdleTimeout => {}
        }
    }
    all
}

#[test]
fn end_reasons_are_the_documented_ones() {
    let doc = Doc::load();
    let t = doc.table("lifecycle", "end reason");
    let names: Vec<String> = end_reasons()
        .iter()
        .map(|r| match serde_json::to_value(r) {
            Ok(serde_json::Value::String(s)) => s,
            other => panic!("{r:?} does not serialize to a string: {other:?}"),
        })
        .collect();
    t.assert_keys(&names.iter().map(String::as_str).collect::<Vec<_>>());
}

#[test]
fn the_services_posegauge_creates_have_the_documented_qos() {
    use iceoryx2::prelude::*;
    use iceoryx2::service::attribute::AttributeKey;
    let doc = Doc::load();
    let pubsub = doc.table("Publish-subscribe QoS", "setting");
    let event = doc.table("Event QoS", "setting");
    let types = doc.table("Payloads", "type");
    let attribute = doc.table("Attribute", "key");
    let names = doc.table("Service names", "service");
    let version = quoted(&attribute.row(VERSION_ATTRIBUTE).raw[attribute.col("value")]).map(str::to_string);
    let key = AttributeKey::try_from(VERSION_ATTRIBUTE).expect("attribute key");

    let topic = common::unique_topic("wire-doc");
    let node = wire::create_node("posegauge-wire-doc").expect("node");
    let reference = wire::pose_channel(&node, &topic, Stream::Reference).expect("reference services");
    let estimate = wire::pose_channel(&node, &topic, Stream::Estimate).expect("estimate services");
    let metrics = wire::metrics_channel(&node, &topic).expect("metrics services");
    let health = wire::health_channel(&node, &topic).expect("health services");
    let link = wire::link_channel(&node, &topic).expect("link services");

    struct Opened<'a> {
        name: &'a str,
        col: &'static str,
        ty: &'static str,
        pubsub: &'a iceoryx2::service::static_config::publish_subscribe::StaticConfig,
        event: &'a iceoryx2::service::static_config::event::StaticConfig,
        attributes: [&'a AttributeSet; 2],
    }
    let opened = [
        Opened {
            name: &reference.name,
            col: "poses",
            ty: "PoseSample",
            pubsub: reference.pubsub.static_config(),
            event: reference.event.static_config(),
            attributes: [reference.pubsub.attributes(), reference.event.attributes()],
        },
        Opened {
            name: &estimate.name,
            col: "poses",
            ty: "PoseSample",
            pubsub: estimate.pubsub.static_config(),
            event: estimate.event.static_config(),
            attributes: [estimate.pubsub.attributes(), estimate.event.attributes()],
        },
        Opened {
            name: &metrics.name,
            col: "metrics",
            ty: "MetricsSnapshot",
            pubsub: metrics.pubsub.static_config(),
            event: metrics.event.static_config(),
            attributes: [metrics.pubsub.attributes(), metrics.event.attributes()],
        },
        Opened {
            name: &health.name,
            col: "health",
            ty: "HealthEvent",
            pubsub: health.pubsub.static_config(),
            event: health.event.static_config(),
            attributes: [health.pubsub.attributes(), health.event.attributes()],
        },
        Opened {
            name: &link.name,
            col: "link",
            ty: "LinkSnapshot",
            pubsub: link.pubsub.static_config(),
            event: link.event.static_config(),
            attributes: [link.pubsub.attributes(), link.event.attributes()],
        },
    ];
    for o in &opened {
        let name = o.name;
        let documented = name.replacen(&topic, "<topic>", 1);
        let row = names.row(&documented);
        same(&format!("the payload of {documented}"), row.line, row.cells[names.col("payload")].as_str(), o.ty);

        let p = o.pubsub;
        let values: [(&str, usize); 5] = [
            ("max_publishers", p.max_publishers()),
            ("max_subscribers", p.max_subscribers()),
            ("max_nodes", p.max_nodes()),
            ("subscriber_max_buffer_size", p.subscriber_max_buffer_size()),
            ("history_size", p.history_size()),
        ];
        for (setting, actual) in values {
            let (v, line) = pubsub.get(setting, o.col);
            same(&format!("{setting} of the service {name} as created"), line, int(&v, line), actual as u64);
        }
        let (v, line) = pubsub.get("enable_safe_overflow", o.col);
        same(&format!("safe overflow of {name} as created"), line, boolean(&v, line), p.has_safe_overflow());

        let t = &p.message_type_details().payload;
        let (type_name, line) = types.get(o.ty, "iceoryx2 type name");
        same(&format!("the payload type name of {name}"), line, type_name, t.type_name().to_string());
        let (size, line) = types.get(o.ty, "size");
        same(&format!("the payload size of {name}"), line, int(&size, line), t.size() as u64);
        let (align, line) = types.get(o.ty, "alignment");
        same(&format!("the payload alignment of {name}"), line, int(&align, line), t.alignment() as u64);

        let e = o.event;
        let id = |v: Option<EventId>| v.map_or(u64::MAX, |id| id.as_value() as u64);
        let values: [(&str, u64); 5] = [
            ("max_notifiers", e.max_notifiers() as u64),
            ("max_listeners", e.max_listeners() as u64),
            ("max_nodes", e.max_nodes() as u64),
            ("notifier_dropped_event", id(e.notifier_dropped_event())),
            ("notifier_dead_event", id(e.notifier_dead_event())),
        ];
        for (setting, actual) in values {
            let (v, line) = event.get(setting, o.col);
            same(&format!("event {setting} of the service {name} as created"), line, int(&v, line), actual);
        }

        for (half, attributes) in ["publish-subscribe", "event"].iter().zip(o.attributes) {
            let actual = attributes.key_value(&key, 0).map(|v| v.to_string());
            same(
                &format!("{VERSION_ATTRIBUTE} on the {half} half of {name} as created"),
                attribute.row(VERSION_ATTRIBUTE).line,
                version.clone(),
                actual,
            );
            assert_eq!(attributes.number_of_attributes(), 1, "{name} ({half}) has attributes WIRE.md does not list");
        }

        // doctor (peer) reads the service back and finds nothing to complain about.
        let service = ServiceName::new(name).expect("service name");
        for pattern in [MessagingPattern::PublishSubscribe, MessagingPattern::Event] {
            let info =
                peer::inspect(&service, pattern).unwrap_or_else(|| panic!("doctor cannot read {name} ({pattern:?})"));
            let differences = info.differences();
            assert!(differences.is_empty(), "doctor finds {name} ({pattern:?}) as created different: {differences:?}");
        }
    }
}
