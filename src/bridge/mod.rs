//! `posegauge bridge`: a topic's services carried across hosts over Zenoh. `export` on the robot
//! subscribes to the local `posegauge/T/{reference,estimate}` services and puts every sample, as
//! its wire bytes, on the Zenoh keys of the same names; `import` on the station validates each one
//! again and republishes it on the station's own services, so `listen`, `monitor` and `doctor`
//! work there unchanged. WIRE.md, "Across hosts", is the contract; this module is its one
//! implementation.
//!
//! What else crosses the link, under `posegauge-bridge/T/…` (liveliness tokens and a queryable,
//! never data):
//!
//! | key | declared by | meaning |
//! |---|---|---|
//! | `posegauge-bridge/T/export` | export, token | the robot bridge is alive and serves T |
//! | `posegauge-bridge/T/reference`, `…/estimate` | export, token | a producer of that stream is connected on the robot |
//! | `posegauge-bridge/T/clock` | export, queryable | replies with the robot's monotonic clock: the station's round-trip clock estimate |
//!
//! Presence is mirrored both ways. The station's import publishes a stream only while its robot
//! producer is there (its token), so a producer that dies on the robot, a killed export or a lost
//! link ends the station's stream as `publisher_died`. The export subscribes on the robot only
//! while a station evaluator is subscribed (Zenoh's matching status, which the import keeps in step
//! with its local subscribers), so a lossless producer waits for an evaluator end to end.

pub(crate) mod clock;
pub(crate) mod export;
pub(crate) mod import;

use posegauge_shared::wire::{self, WireError};
use std::path::PathBuf;
use zenoh::Wait as _;

#[cfg(target_endian = "big")]
compile_error!("the bridge carries the wire types' little-endian bytes (WIRE.md, \"Across hosts\")");

/// Where a bridge meets the other side.
#[derive(Debug, Clone, Default)]
pub(crate) struct Link {
    /// Zenoh endpoints to connect to (`tcp/HOST:PORT`).
    pub(crate) connect: Vec<String>,
    /// Zenoh endpoints to listen on.
    pub(crate) listen: Vec<String>,
    /// A full Zenoh configuration file (JSON5); the endpoints above are added to it.
    pub(crate) config: Option<PathBuf>,
}

/// Why a bridge cannot run.
#[derive(Debug, thiserror::Error)]
pub(crate) enum BridgeError {
    /// The Zenoh configuration (file or endpoint) is unusable.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// Zenoh refused an operation.
    #[error("zenoh: cannot {what}: {detail}")]
    Zenoh {
        /// What was attempted.
        what: String,
        /// Zenoh's error.
        detail: String,
    },
    /// A local service could not be opened, or iceoryx2 refused a port operation.
    #[error(transparent)]
    Wire(#[from] WireError),
}

pub(crate) fn zenoh_error(what: impl Into<String>, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh { what: what.into(), detail: zenoh_message(e) }
}

/// A Zenoh error's text without the source location Zenoh appends (` at /…/lib.rs:1486.`),
/// which tells a user nothing.
fn zenoh_message(e: impl std::fmt::Display) -> String {
    let text = e.to_string();
    match text.rfind(" at /") {
        Some(at) if text.trim_end_matches('.').rsplit(':').next().is_some_and(|l| l.parse::<u32>().is_ok()) => {
            text[..at].to_string()
        }
        _ => text,
    }
}

pub(crate) fn port_error(what: &'static str, service: &str, e: impl std::fmt::Debug) -> BridgeError {
    BridgeError::Wire(wire::ipc_error(what, service, e))
}

/// First chunk of the bridges' control keys.
pub(crate) const CONTROL_ROOT: &str = "posegauge-bridge";

/// `posegauge-bridge/<topic>/<what>`: the bridges' control keys.
pub(crate) fn control_key(topic: &str, what: &str) -> String {
    format!("{CONTROL_ROOT}/{topic}/{what}")
}

/// The topic of a key `<root>/<topic>/<leaf>`, when it is a valid topic (keys come off the
/// network: a peer's typo or a hostile key must not become a service name).
pub(crate) fn topic_of_key<'a>(key: &'a str, root: &str) -> Option<(&'a str, &'a str)> {
    let rest = key.strip_prefix(root)?.strip_prefix('/')?;
    let (topic, leaf) = rest.rsplit_once('/')?;
    wire::validate_topic(topic).ok()?;
    Some((topic, leaf))
}

/// A topic pattern of `import --topic`: a topic, or a glob whose `*` stands for any run of topic
/// characters (`robot*`, `*`). Returns the Zenoh key-expression chunk (`robot$*`, `*`).
pub(crate) fn topic_pattern(pattern: &str) -> Result<String, String> {
    if !pattern.contains('*') {
        wire::validate_topic(pattern).map_err(|e| e.to_string())?;
        return Ok(pattern.to_string());
    }
    if pattern.contains("**") {
        return Err(format!("topic pattern {pattern:?}: use one '*' for any run of characters"));
    }
    wire::validate_topic(&pattern.replace('*', "x")).map_err(|e| e.to_string())?;
    // Zenoh: `*` is a whole chunk, `$*` any run of characters inside one.
    Ok(if pattern == "*" { "*".to_string() } else { pattern.replace('*', "$*") })
}

/// The Zenoh configuration of a bridge: the file when given, else posegauge's defaults (peer
/// mode, no multicast or gossip scouting, so the session stays on the endpoints given; a 2 s lease
/// so a silent link is declared lost within 2 s; a 16-batch data queue for bursts; background connection retries (Zenoh: from 1 s, at most 4 s apart) so
/// either side may start first and a restarted peer is found again), then the endpoints given.
pub(crate) fn zenoh_config(link: &Link) -> Result<zenoh::Config, BridgeError> {
    let set = |config: &mut zenoh::Config, key: &str, value: &str| {
        config
            .insert_json5(key, value)
            .map_err(|e| BridgeError::Config(format!("{key} = {value}: {}", zenoh_message(e))))
    };
    let mut config = match &link.config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| BridgeError::Config(format!("cannot read {}: {}", path.display(), zenoh_message(e))))?,
        None => {
            let mut c = zenoh::Config::default();
            set(&mut c, "mode", "\"peer\"")?;
            set(&mut c, "scouting/multicast/enabled", "false")?;
            set(&mut c, "scouting/gossip/enabled", "false")?;
            set(&mut c, "listen/endpoints", "[]")?;
            set(&mut c, "connect/exit_on_failure", "false")?;
            set(&mut c, "transport/link/tx/lease", "2000")?;
            set(&mut c, "transport/link/tx/keep_alive", "4")?;
            // Room for a burst (a replay at full speed, a stalled link): 16 batches of the data
            // priority instead of 2 before a lossy put is dropped.
            set(&mut c, "transport/link/tx/queue/size/data", "16")?;
            c
        }
    };
    for (key, endpoints) in [("connect/endpoints", &link.connect), ("listen/endpoints", &link.listen)] {
        if endpoints.is_empty() {
            continue;
        }
        for e in endpoints {
            e.parse::<zenoh::config::EndPoint>().map_err(|err| {
                BridgeError::Config(format!(
                    "endpoint {e:?}: {} (expected e.g. tcp/192.168.1.10:7447)",
                    zenoh_message(err)
                ))
            })?;
        }
        let list = serde_json::to_string(endpoints).map_err(|e| BridgeError::Config(e.to_string()))?;
        set(&mut config, key, &list)?;
    }
    Ok(config)
}

/// Opens the Zenoh session of a bridge.
pub(crate) fn open_session(link: &Link) -> Result<zenoh::Session, BridgeError> {
    let config = zenoh_config(link)?;
    zenoh::open(config).wait().map_err(|e| zenoh_error("open the session (is the --listen port free?)", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_patterns_become_key_chunks() {
        assert_eq!(topic_pattern("robot1").as_deref(), Ok("robot1"));
        assert_eq!(topic_pattern("robot*").as_deref(), Ok("robot$*"));
        assert_eq!(topic_pattern("*").as_deref(), Ok("*"));
        assert!(topic_pattern("a/b").is_err());
        assert!(topic_pattern("**").is_err());
        assert!(topic_pattern("").is_err());
    }

    #[test]
    fn keys_off_the_network_give_valid_topics_only() {
        assert_eq!(topic_of_key("posegauge/r1/estimate", "posegauge"), Some(("r1", "estimate")));
        assert_eq!(topic_of_key("posegauge-bridge/r.1/export", CONTROL_ROOT), Some(("r.1", "export")));
        assert_eq!(topic_of_key("posegauge/a/b/estimate", "posegauge"), None);
        assert_eq!(topic_of_key("posegauge//estimate", "posegauge"), None);
        assert_eq!(topic_of_key("other/r1/estimate", "posegauge"), None);
    }

    #[test]
    fn zenoh_errors_lose_their_source_location_only() {
        assert_eq!(
            zenoh_message("No such file (os error 2) at /x/zenoh-config/src/lib.rs:1507."),
            "No such file (os error 2)"
        );
        assert_eq!(zenoh_message("bad value at /etc/peers"), "bad value at /etc/peers");
    }

    #[test]
    fn endpoints_are_checked_before_the_session_opens() {
        let link = Link { connect: vec!["nonsense".into()], ..Link::default() };
        assert!(matches!(zenoh_config(&link), Err(BridgeError::Config(_))));
        let link = Link { connect: vec!["tcp/127.0.0.1:7447".into()], ..Link::default() };
        assert!(zenoh_config(&link).is_ok());
    }
}
