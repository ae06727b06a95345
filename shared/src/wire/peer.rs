//! What is on this host: posegauge's services as iceoryx2 sees them, their nodes, and how a
//! service differs from what this build speaks (WIRE.md). `posegauge doctor` prints it, and
//! every opener that is refused ([`crate::wire::WireError::Incompatible`]) explains itself with it.

use crate::wire::{
    HEALTH_BUFFER, HealthEvent, LINK_BUFFER, LinkSnapshot, MAX_LISTENERS, MAX_NODES, MAX_NOTIFIERS, MAX_PUBLISHERS,
    MAX_SUBSCRIBERS, METRICS_BUFFER, MetricsSnapshot, POSE_BUFFER, PoseSample, VERSION_ATTRIBUTE, WIRE_VERSION, events,
};
use iceoryx2::node::{NodeState, NodeView as _};
use iceoryx2::prelude::*;
use iceoryx2::service::ServiceDetails;
use iceoryx2::service::attribute::AttributeKey;
use iceoryx2::service::static_config::StaticConfig;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;

/// A node attached to a service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// iceoryx2's unique node id.
    pub id: u128,
    /// Node name (`posegauge-publish`, `posegauge-listen`, a producer's own name…).
    pub name: String,
    /// Process id.
    pub pid: i64,
    /// Executable name.
    pub executable: String,
    /// `alive`, `dead` (its process died; cleaned up by the next posegauge process),
    /// `inaccessible` or `undefined`.
    pub state: &'static str,
}

/// The publish-subscribe half of a service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PubSubInfo {
    /// Payload type name.
    pub type_name: String,
    /// Payload size, bytes.
    pub size: usize,
    /// Payload alignment, bytes.
    pub alignment: usize,
    /// Maximum publishers.
    pub max_publishers: usize,
    /// Maximum subscribers.
    pub max_subscribers: usize,
    /// Maximum nodes.
    pub max_nodes: usize,
    /// Subscriber buffer, samples.
    pub subscriber_max_buffer_size: usize,
    /// History.
    pub history_size: usize,
    /// Safe overflow (oldest overwritten).
    pub safe_overflow: bool,
}

/// The event half of a service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventInfo {
    /// Maximum notifiers.
    pub max_notifiers: usize,
    /// Maximum listeners.
    pub max_listeners: usize,
    /// Maximum nodes.
    pub max_nodes: usize,
    /// Event sent when a notifier is dropped.
    pub notifier_dropped_event: Option<usize>,
    /// Event sent when a notifier's process died.
    pub notifier_dead_event: Option<usize>,
}

/// What either half of a service is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Pattern {
    /// Publish-subscribe.
    PubSub(PubSubInfo),
    /// Event.
    Event(EventInfo),
    /// Another messaging pattern (not posegauge's).
    Other(String),
}

/// One iceoryx2 service named `posegauge/…`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceInfo {
    /// Service name.
    pub name: String,
    /// `posegauge.wire_version` attribute (`None`: absent).
    pub version: Option<String>,
    /// The messaging pattern and its settings.
    pub pattern: Pattern,
    /// Nodes attached.
    pub nodes: Vec<NodeInfo>,
}

/// One way a service differs from this build's contract.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// What differs (`payload size`, `subscriber_max_buffer_size`, …).
    pub what: &'static str,
    /// The service's value.
    pub theirs: String,
    /// This build's value.
    pub ours: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} is {} (posegauge expects {})", self.what, self.theirs, self.ours)
    }
}

/// The publish-subscribe settings a posegauge service named `name` must have, by its last
/// element: `reference`/`estimate` (poses), `metrics` or `health`; `None` for other names.
pub fn expected_pubsub(name: &str) -> Option<PubSubInfo> {
    let leaf = name.rsplit('/').next()?;
    let (type_name, size, alignment, buffer, safe_overflow) = match leaf {
        "reference" | "estimate" => (
            "posegauge::PoseSample",
            core::mem::size_of::<PoseSample>(),
            core::mem::align_of::<PoseSample>(),
            POSE_BUFFER,
            false,
        ),
        "metrics" => (
            "posegauge::MetricsSnapshot",
            core::mem::size_of::<MetricsSnapshot>(),
            core::mem::align_of::<MetricsSnapshot>(),
            METRICS_BUFFER,
            true,
        ),
        "link" => (
            "posegauge::LinkSnapshot",
            core::mem::size_of::<LinkSnapshot>(),
            core::mem::align_of::<LinkSnapshot>(),
            LINK_BUFFER,
            true,
        ),
        "health" => (
            "posegauge::HealthEvent",
            core::mem::size_of::<HealthEvent>(),
            core::mem::align_of::<HealthEvent>(),
            HEALTH_BUFFER,
            true,
        ),
        _ => return None,
    };
    Some(PubSubInfo {
        type_name: type_name.into(),
        size,
        alignment,
        max_publishers: MAX_PUBLISHERS,
        max_subscribers: MAX_SUBSCRIBERS,
        max_nodes: MAX_NODES,
        subscriber_max_buffer_size: buffer,
        history_size: 0,
        safe_overflow,
    })
}

/// The event settings of every posegauge service.
pub fn expected_event() -> EventInfo {
    EventInfo {
        max_notifiers: MAX_NOTIFIERS,
        max_listeners: MAX_LISTENERS,
        max_nodes: MAX_NODES,
        notifier_dropped_event: Some(events::NOTIFIER_DROPPED.as_value()),
        notifier_dead_event: Some(events::NOTIFIER_DEAD.as_value()),
    }
}

impl ServiceInfo {
    /// The pattern's name as iceoryx2 says it.
    pub fn pattern_name(&self) -> &str {
        match &self.pattern {
            Pattern::PubSub(_) => "publish-subscribe",
            Pattern::Event(_) => "event",
            Pattern::Other(name) => name,
        }
    }

    /// Every way this service differs from what this build speaks (empty: compatible).
    pub fn differences(&self) -> Vec<Difference> {
        let mut out = Vec::new();
        let mut check = |what: &'static str, theirs: String, ours: String| {
            if theirs != ours {
                out.push(Difference { what, theirs, ours });
            }
        };
        check(
            "wire version (attribute posegauge.wire_version)",
            self.version.clone().unwrap_or_else(|| "absent".into()),
            WIRE_VERSION.to_string(),
        );
        match &self.pattern {
            Pattern::PubSub(p) => {
                let Some(e) = expected_pubsub(&self.name) else { return out };
                check("payload type name", p.type_name.clone(), e.type_name);
                check("payload size", format!("{} B", p.size), format!("{} B", e.size));
                check("payload alignment", format!("{} B", p.alignment), format!("{} B", e.alignment));
                check("max_publishers", p.max_publishers.to_string(), e.max_publishers.to_string());
                check("max_subscribers", p.max_subscribers.to_string(), e.max_subscribers.to_string());
                check("max_nodes", p.max_nodes.to_string(), e.max_nodes.to_string());
                check(
                    "subscriber_max_buffer_size",
                    p.subscriber_max_buffer_size.to_string(),
                    e.subscriber_max_buffer_size.to_string(),
                );
                check("history_size", p.history_size.to_string(), e.history_size.to_string());
                check("safe overflow", p.safe_overflow.to_string(), e.safe_overflow.to_string());
            }
            Pattern::Event(v) => {
                let e = expected_event();
                let id = |v: Option<usize>| v.map_or("none".to_string(), |v| v.to_string());
                check("max_notifiers", v.max_notifiers.to_string(), e.max_notifiers.to_string());
                check("max_listeners", v.max_listeners.to_string(), e.max_listeners.to_string());
                check("max_nodes", v.max_nodes.to_string(), e.max_nodes.to_string());
                check("notifier_dropped_event", id(v.notifier_dropped_event), id(e.notifier_dropped_event));
                check("notifier_dead_event", id(v.notifier_dead_event), id(e.notifier_dead_event));
            }
            Pattern::Other(name) => {
                check("messaging pattern", name.clone(), "publish-subscribe and event".into());
            }
        }
        out
    }
}

/// How to fix a service that differs: one sentence per kind of difference.
pub fn advice(differences: &[Difference]) -> Vec<&'static str> {
    let mut out = Vec::new();
    let mut add = |s: &'static str| {
        if !out.contains(&s) {
            out.push(s);
        }
    };
    for d in differences {
        match d.what {
            "payload type name" => add(
                "give the payload the iceoryx2 type name posegauge::PoseSample (posegauge::MetricsSnapshot for metrics, posegauge::HealthEvent for health): Rust #[type_name(...)], Python a type_name() static method, C/C++ use libposegauge_publisher",
            ),
            "payload size" | "payload alignment" => add(
                "lay the payload out exactly as WIRE.md's PoseSample table (104 B, 8-byte aligned, #[repr(C)] / ctypes.Structure in that field order), or run the same posegauge version on both sides",
            ),
            "wire version (attribute posegauge.wire_version)" => add(
                "create and open the service with the attribute posegauge.wire_version set to this build's version, or run the same posegauge version on both sides",
            ),
            _ => add(
                "open the service with WIRE.md's QoS values exactly: the creator fixes them and iceoryx2 refuses any other opener",
            ),
        }
    }
    if !differences.is_empty() {
        add(
            "the service keeps the first creator's settings while any of its nodes lives: stop that process (the service then disappears) and start it again fixed",
        );
    }
    out
}

fn static_info(config: &StaticConfig) -> (Option<String>, Pattern) {
    let mut version = None;
    if let Ok(key) = AttributeKey::try_from(VERSION_ATTRIBUTE) {
        config.attributes().iter_key_values(&key, |v| {
            version = Some(v.to_string());
            CallbackProgression::Stop
        });
    }
    let pattern = match config.messaging_pattern() {
        StaticPattern::PublishSubscribe(_) => {
            let p = config.publish_subscribe();
            let t = &p.message_type_details().payload;
            Pattern::PubSub(PubSubInfo {
                type_name: t.type_name().to_string(),
                size: t.size(),
                alignment: t.alignment(),
                max_publishers: p.max_publishers(),
                max_subscribers: p.max_subscribers(),
                max_nodes: p.max_nodes(),
                subscriber_max_buffer_size: p.subscriber_max_buffer_size(),
                history_size: p.history_size(),
                safe_overflow: p.has_safe_overflow(),
            })
        }
        StaticPattern::Event(_) => {
            let e = config.event();
            Pattern::Event(EventInfo {
                max_notifiers: e.max_notifiers(),
                max_listeners: e.max_listeners(),
                max_nodes: e.max_nodes(),
                notifier_dropped_event: e.notifier_dropped_event().map(|id| id.as_value()),
                notifier_dead_event: e.notifier_dead_event().map(|id| id.as_value()),
            })
        }
        other => Pattern::Other(format!("{other:?}")),
    };
    (version, pattern)
}

fn node_info(state: &NodeState<ipc::Service>) -> NodeInfo {
    let (details, state_name) = match state {
        NodeState::Alive(view) => (view.details().clone(), "alive"),
        NodeState::Dead(view) => (view.details().clone(), "dead"),
        NodeState::Inaccessible(_) => (None, "inaccessible"),
        NodeState::Undefined(_) => (None, "undefined"),
    };
    let id = match state {
        NodeState::Alive(view) => *view.id(),
        NodeState::Dead(view) => *view.id(),
        NodeState::Inaccessible(id) | NodeState::Undefined(id) => *id,
    };
    let pid = id.pid::<ipc::Service>().map_or(-1, |p| i64::from(p.value()));
    match details {
        Some(d) => NodeInfo {
            id: id.value(),
            name: d.name().as_str().to_string(),
            pid,
            executable: d.executable().to_string(),
            state: state_name,
        },
        None => NodeInfo { id: id.value(), name: "?".into(), pid, executable: "?".into(), state: state_name },
    }
}

fn info_of(details: ServiceDetails<ipc::Service>) -> ServiceInfo {
    let (version, pattern) = static_info(&details.static_details);
    let nodes = details.dynamic_details.map_or_else(Vec::new, |d| d.nodes.iter().map(node_info).collect());
    ServiceInfo { name: details.static_details.name().to_string(), version, pattern, nodes }
}

/// Every service named `posegauge/…` on this host (both patterns of each name), sorted by
/// name, publish-subscribe first.
pub fn list_services() -> Result<Vec<ServiceInfo>, String> {
    let mut out = Vec::new();
    ipc::Service::list(Config::global_config(), |details| {
        if details.static_details.name().as_str().starts_with("posegauge/") {
            out.push(info_of(details));
        }
        CallbackProgression::Continue
    })
    .map_err(|e| format!("listing iceoryx2 services: {e:?}"))?;
    out.sort_by(|a, b| (&a.name, a.pattern_name() == "event").cmp(&(&b.name, b.pattern_name() == "event")));
    Ok(out)
}

/// The service `name` with `pattern`, when it exists.
pub fn inspect(name: &ServiceName, pattern: MessagingPattern) -> Option<ServiceInfo> {
    match ipc::Service::details(name, Config::global_config(), pattern) {
        Ok(Some(details)) => Some(info_of(details)),
        _ => None,
    }
}

/// The node ids of a compatible service's ports: (publishers or notifiers, subscribers or
/// listeners). Opens the service (never creates it) with this build's types; `None` when it
/// cannot be opened.
pub fn ports(node: &Node<ipc::Service>, info: &ServiceInfo) -> Option<(Vec<u128>, Vec<u128>)> {
    let name: ServiceName = info.name.as_str().try_into().ok()?;
    let (mut senders, mut receivers) = (Vec::new(), Vec::new());
    match &info.pattern {
        Pattern::PubSub(p) if p.type_name == "posegauge::PoseSample" => return pubsub_ports::<PoseSample>(node, &name),
        Pattern::PubSub(p) if p.type_name == "posegauge::MetricsSnapshot" => {
            return pubsub_ports::<MetricsSnapshot>(node, &name);
        }
        Pattern::PubSub(p) if p.type_name == "posegauge::HealthEvent" => {
            return pubsub_ports::<HealthEvent>(node, &name);
        }
        Pattern::Event(_) => {
            let service = node.service_builder(&name).event().open().ok()?;
            let d = service.dynamic_config();
            d.list_notifiers(|n| {
                senders.push(n.node_id.value());
                CallbackProgression::Continue
            });
            d.list_listeners(|l| {
                receivers.push(l.node_id.value());
                CallbackProgression::Continue
            });
        }
        _ => return None,
    }
    Some((senders, receivers))
}

fn pubsub_ports<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
) -> Option<(Vec<u128>, Vec<u128>)> {
    let service = node.service_builder(name).publish_subscribe::<T>().open().ok()?;
    let d = service.dynamic_config();
    let (mut publishers, mut subscribers) = (Vec::new(), Vec::new());
    d.list_publishers(|p| {
        publishers.push(p.node_id.value());
        CallbackProgression::Continue
    });
    d.list_subscribers(|s| {
        subscribers.push(s.node_id.value());
        CallbackProgression::Continue
    });
    Some((publishers, subscribers))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose_service(pubsub: PubSubInfo) -> ServiceInfo {
        ServiceInfo {
            name: "posegauge/t/estimate".into(),
            version: Some(WIRE_VERSION.to_string()),
            pattern: Pattern::PubSub(pubsub),
            nodes: Vec::new(),
        }
    }

    #[test]
    fn a_service_as_posegauge_creates_it_has_no_difference() {
        let Some(expected) = expected_pubsub("posegauge/t/estimate") else { panic!("pose service") };
        assert!(pose_service(expected).differences().is_empty());
        let event = ServiceInfo {
            name: "posegauge/t/metrics".into(),
            version: Some(WIRE_VERSION.to_string()),
            pattern: Pattern::Event(expected_event()),
            nodes: Vec::new(),
        };
        assert!(event.differences().is_empty());
        assert!(expected_pubsub("posegauge/t/other").is_none());
    }

    #[test]
    fn each_difference_is_named_with_both_values_and_advice() {
        let Some(expected) = expected_pubsub("posegauge/t/estimate") else { panic!("pose service") };
        let wrong = PubSubInfo { size: 96, subscriber_max_buffer_size: 2, ..expected };
        let mut service = pose_service(wrong);
        service.version = None;
        let d = service.differences();
        let text: Vec<String> = d.iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "wire version (attribute posegauge.wire_version) is absent (posegauge expects 2)",
                "payload size is 96 B (posegauge expects 104 B)",
                "subscriber_max_buffer_size is 2 (posegauge expects 1024)",
            ]
        );
        let advice = advice(&d);
        assert_eq!(advice.len(), 4, "{advice:?}");
        assert!(advice[1].contains("104 B"));
    }

    #[test]
    fn the_health_service_is_known_with_its_own_payload_and_qos() {
        let Some(expected) = expected_pubsub("posegauge/t/health") else { panic!("health service") };
        assert_eq!(expected.type_name, "posegauge::HealthEvent");
        assert_eq!(expected.size, core::mem::size_of::<HealthEvent>());
        assert_eq!(expected.alignment, core::mem::align_of::<HealthEvent>());
        assert_eq!(expected.subscriber_max_buffer_size, HEALTH_BUFFER);
        assert_eq!(expected.history_size, 0);
        assert!(expected.safe_overflow, "health overwrites the oldest event, as metrics");
        let service = |pubsub| ServiceInfo {
            name: "posegauge/t/health".into(),
            version: Some(WIRE_VERSION.to_string()),
            pattern: Pattern::PubSub(pubsub),
            nodes: Vec::new(),
        };
        assert!(service(expected.clone()).differences().is_empty());

        // A health service created with the metrics payload: named, with the health advice.
        let Some(metrics) = expected_pubsub("posegauge/t/metrics") else { panic!("metrics service") };
        let wrong = PubSubInfo { type_name: metrics.type_name, size: metrics.size, ..expected };
        let d = service(wrong).differences();
        let text: Vec<String> = d.iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "payload type name is posegauge::MetricsSnapshot (posegauge expects posegauge::HealthEvent)",
                "payload size is 256 B (posegauge expects 64 B)",
            ]
        );
        assert!(advice(&d)[0].contains("posegauge::HealthEvent for health"), "{:?}", advice(&d));
    }
}
