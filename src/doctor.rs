//! `posegauge doctor`: the posegauge services on this host, each checked against this build's
//! wire contract (WIRE.md), with their processes, and what to change when a peer differs.

use posegauge_shared::peer::{self, NodeInfo, Pattern, ServiceInfo};
use posegauge_shared::wire::{self, WIRE_VERSION};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// One service with its differences and the nodes of its ports.
struct Checked {
    info: ServiceInfo,
    differences: Vec<peer::Difference>,
    /// Node ids of the publishers (notifiers) and subscribers (listeners), when it could be opened.
    ports: Option<(Vec<u128>, Vec<u128>)>,
}

/// The services of `topic` (all posegauge topics when `None`), checked.
fn collect(topic: Option<&str>) -> anyhow::Result<Vec<Checked>> {
    let node = wire::create_node("posegauge-doctor")?;
    // A process that died leaves its node behind; clean it up first so that the listing shows
    // only what is running (and a dead peer's service disappears).
    let _ = node.try_cleanup_dead_nodes();
    let services = peer::list_services().map_err(anyhow::Error::msg)?;
    let prefix = topic.map(|t| format!("posegauge/{t}/"));
    Ok(services
        .into_iter()
        .filter(|s| prefix.as_ref().is_none_or(|p| s.name.starts_with(p.as_str())))
        .map(|info| {
            let differences = info.differences();
            let ports = if differences.is_empty() { peer::ports(&node, &info) } else { None };
            Checked { info, differences, ports }
        })
        .collect())
}

fn topic_of(name: &str) -> &str {
    name.strip_prefix("posegauge/").and_then(|r| r.rsplit_once('/')).map_or(name, |(t, _)| t)
}

fn node_label(n: &NodeInfo) -> String {
    let state = if n.state == "alive" { String::new() } else { format!(", {}", n.state) };
    format!("{} (pid {}{state})", n.name, n.pid)
}

/// The nodes of `ids`, `name (pid N)` each, counted when several ports share a node.
fn ports_text(ids: &[u128], nodes: &[NodeInfo]) -> String {
    if ids.is_empty() {
        return "none".into();
    }
    let mut count: BTreeMap<u128, usize> = BTreeMap::new();
    for id in ids {
        *count.entry(*id).or_default() += 1;
    }
    count
        .iter()
        .map(|(id, n)| {
            let label = nodes.iter().find(|x| x.id == *id).map_or_else(|| format!("node {id:x}"), node_label);
            if *n > 1 { format!("{n}× {label}") } else { label }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn describe(c: &Checked) -> String {
    let i = &c.info;
    let version = i.version.as_deref().unwrap_or("absent");
    let mut out = String::new();
    let verdict = if c.differences.is_empty() { "ok" } else { "INCOMPATIBLE" };
    let (settings, sender, receiver) = match &i.pattern {
        Pattern::PubSub(p) => (
            format!(
                "{} {} B align {}; publishers ≤ {}, subscribers ≤ {}, nodes ≤ {}, buffer {}, history {}, safe overflow {}",
                p.type_name,
                p.size,
                p.alignment,
                p.max_publishers,
                p.max_subscribers,
                p.max_nodes,
                p.subscriber_max_buffer_size,
                p.history_size,
                if p.safe_overflow { "on" } else { "off" }
            ),
            "publishers",
            "subscribers",
        ),
        Pattern::Event(e) => (
            format!(
                "notifiers ≤ {}, listeners ≤ {}, nodes ≤ {}, notifier dropped/dead events {}/{}",
                e.max_notifiers,
                e.max_listeners,
                e.max_nodes,
                e.notifier_dropped_event.map_or("none".into(), |v| v.to_string()),
                e.notifier_dead_event.map_or("none".into(), |v| v.to_string())
            ),
            "notifiers",
            "listeners",
        ),
        Pattern::Other(p) => (p.clone(), "ports", "ports"),
    };
    let _ = writeln!(out, "  {} [{}] wire version {version}: {verdict}", i.name, i.pattern_name());
    let _ = writeln!(out, "      {settings}");
    match &c.ports {
        Some((senders, receivers)) => {
            let _ = writeln!(out, "      {sender}: {}", ports_text(senders, &i.nodes));
            let _ = writeln!(out, "      {receiver}: {}", ports_text(receivers, &i.nodes));
        }
        None => {
            let nodes: Vec<String> = i.nodes.iter().map(node_label).collect();
            let nodes = if nodes.is_empty() { "none".to_string() } else { nodes.join(", ") };
            let _ = writeln!(out, "      nodes: {nodes}");
        }
    }
    for d in &c.differences {
        let _ = writeln!(out, "      differs: {d}");
    }
    for a in peer::advice(&c.differences) {
        let _ = writeln!(out, "      fix: {a}");
    }
    out
}

fn to_json(c: &Checked) -> Value {
    let i = &c.info;
    let nodes: Vec<Value> = i
        .nodes
        .iter()
        .map(|n| json!({"name": n.name, "pid": n.pid, "executable": n.executable, "state": n.state}))
        .collect();
    let settings = match &i.pattern {
        Pattern::PubSub(p) => json!({
            "type_name": p.type_name, "size": p.size, "alignment": p.alignment,
            "max_publishers": p.max_publishers, "max_subscribers": p.max_subscribers, "max_nodes": p.max_nodes,
            "subscriber_max_buffer_size": p.subscriber_max_buffer_size, "history_size": p.history_size,
            "safe_overflow": p.safe_overflow,
        }),
        Pattern::Event(e) => json!({
            "max_notifiers": e.max_notifiers, "max_listeners": e.max_listeners, "max_nodes": e.max_nodes,
            "notifier_dropped_event": e.notifier_dropped_event, "notifier_dead_event": e.notifier_dead_event,
        }),
        Pattern::Other(p) => json!({ "pattern": p }),
    };
    let names = |ids: &[u128]| -> Vec<Value> {
        ids.iter()
            .map(|id| {
                i.nodes.iter().find(|n| n.id == *id).map_or(Value::Null, |n| json!({"name": n.name, "pid": n.pid}))
            })
            .collect()
    };
    json!({
        "service": i.name,
        "topic": topic_of(&i.name),
        "pattern": i.pattern_name(),
        "wire_version": i.version,
        "compatible": c.differences.is_empty(),
        "settings": settings,
        "nodes": nodes,
        "senders": c.ports.as_ref().map(|(s, _)| names(s)),
        "receivers": c.ports.as_ref().map(|(_, r)| names(r)),
        "differences": c.differences.iter().map(|d| json!({"what": d.what, "theirs": d.theirs, "expected": d.ours})).collect::<Vec<_>>(),
        "advice": peer::advice(&c.differences),
    })
}

/// Runs the doctor; returns whether every service found is compatible (and, with a topic, that
/// the topic has services at all).
pub fn run(topic: Option<&str>, json_out: bool) -> anyhow::Result<bool> {
    if let Some(t) = topic {
        wire::validate_topic(t)?;
    }
    let checked = collect(topic)?;
    let healthy = checked.iter().all(|c| c.differences.is_empty()) && (topic.is_none() || !checked.is_empty());
    if json_out {
        let report = json!({
            "schema": "posegauge.doctor/1",
            "wire_version": WIRE_VERSION,
            "iceoryx2": "0.10",
            "healthy": healthy,
            "services": checked.iter().map(to_json).collect::<Vec<_>>(),
        });
        crate::out::outln!("{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(healthy);
    }
    let mut out = format!(
        "posegauge services on this host (this build: wire version {WIRE_VERSION}, iceoryx2 0.10; nodes of other iceoryx2 versions are invisible)\n"
    );
    if checked.is_empty() {
        match topic {
            Some(t) => {
                let _ = writeln!(
                    out,
                    "no service of topic {t}: nothing has opened posegauge/{t}/… yet (start `posegauge listen --topic {t}` or the producer), or it runs under another user or iceoryx2 version"
                );
            }
            None => out += "none: no posegauge producer or evaluator runs on this host\n",
        }
    }
    let mut current_topic = None;
    for c in &checked {
        let t = topic_of(&c.info.name);
        if current_topic != Some(t) {
            let _ = writeln!(out, "\ntopic {t}");
            current_topic = Some(t);
        }
        out += &describe(c);
    }
    let bad = checked.iter().filter(|c| !c.differences.is_empty()).count();
    if bad > 0 {
        let _ = writeln!(
            out,
            "\n{bad} service(s) differ from this build's wire contract (WIRE.md): posegauge refuses to open them until the peer is fixed"
        );
    }
    crate::out::print(&out)?;
    Ok(healthy)
}
