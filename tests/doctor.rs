//! `posegauge doctor`: a healthy topic lists its services with the processes behind their ports;
//! a service created with other QoS and no version attribute is explained setting by setting,
//! and `listen` refuses it with the same explanation.

mod common;

use common::{posegauge, unique_topic, wait_or_kill};
use iceoryx2::prelude::*;
use posegauge_shared::wire::{self, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS, PoseSample};
use serde_json::Value;
use std::process::Stdio;
use std::time::Duration;

fn doctor(topic: &str) -> (Option<i32>, Value) {
    let out = posegauge().args(["doctor", "--json", "--topic", topic]).output().expect("doctor");
    let v = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("doctor --json is not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)));
    (out.status.code(), v)
}

#[test]
fn a_running_topic_is_listed_with_the_processes_of_its_ports() {
    let topic = unique_topic("doctor-ok");
    let mut listener = posegauge()
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "30"])
        .stdout(Stdio::null())
        .spawn()
        .expect("listen");
    let mut publisher = posegauge()
        .args(["publish", "--topic", &topic, "--scenario", "corridor", "--duration", "20", "--rate", "1"])
        .stderr(Stdio::null())
        .spawn()
        .expect("publish");
    let names = |v: &Value, key: &str| -> Vec<String> {
        v[key].as_array().map_or_else(Vec::new, |a| {
            a.iter().filter_map(|n| Some(format!("{}:{}", n["name"].as_str()?, n["pid"].as_i64()?))).collect()
        })
    };
    let (mut code, mut report) = (None, Value::Null);
    for _ in 0..500 {
        (code, report) = doctor(&topic);
        let services = report["services"].as_array().cloned().unwrap_or_default();
        let estimate = services
            .iter()
            .find(|s| s["service"] == format!("posegauge/{topic}/estimate") && s["pattern"] == "publish-subscribe");
        // The evaluator's reporter thread opens metrics and health a moment after its subscribers.
        if services.len() == 8
            && estimate.is_some_and(|s| !names(s, "senders").is_empty() && !names(s, "receivers").is_empty())
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = publisher.kill();
    let _ = publisher.wait();
    let _ = wait_or_kill(&mut listener, Duration::from_secs(30));
    assert_eq!(code, Some(0), "{report:#}");
    assert_eq!(report["healthy"], Value::Bool(true));
    let services = report["services"].as_array().expect("services");
    // Both halves of reference, estimate, metrics and health.
    assert_eq!(services.len(), 8, "{report:#}");
    for s in services {
        assert_eq!(s["compatible"], Value::Bool(true), "{s:#}");
        assert_eq!(s["wire_version"], wire::WIRE_VERSION.to_string(), "{s:#}");
    }
    let estimate = services
        .iter()
        .find(|s| s["service"] == format!("posegauge/{topic}/estimate") && s["pattern"] == "publish-subscribe")
        .expect("estimate service");
    assert_eq!(estimate["settings"]["type_name"], "posegauge::PoseSample");
    assert_eq!(estimate["settings"]["size"], core::mem::size_of::<PoseSample>());
    let (senders, receivers) = (names(estimate, "senders"), names(estimate, "receivers"));
    assert_eq!(senders, [format!("posegauge-publish:{}", publisher.id())], "{estimate:#}");
    assert_eq!(receivers, [format!("posegauge-listen:{}", listener.id())], "{estimate:#}");
}

#[test]
fn a_service_with_other_qos_and_no_version_is_explained_by_doctor_and_refused_by_listen() {
    let topic = unique_topic("doctor-qos");
    let node = NodeBuilder::new().create::<ipc::Service>().expect("node");
    let name: ServiceName = wire::service_name(&topic, "estimate").as_str().try_into().expect("service name");
    // What a foreign producer might create: iceoryx2's default buffer of 2, and no attribute.
    let _rogue = node
        .service_builder(&name)
        .publish_subscribe::<PoseSample>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(2)
        .history_size(0)
        .enable_safe_overflow(false)
        .create()
        .expect("rogue service");
    let (code, report) = doctor(&topic);
    assert_eq!(code, Some(3), "{report:#}");
    assert_eq!(report["healthy"], Value::Bool(false));
    let service = &report["services"][0];
    assert_eq!(service["compatible"], Value::Bool(false), "{report:#}");
    let differences: Vec<(String, String, String)> = service["differences"]
        .as_array()
        .expect("differences")
        .iter()
        .map(|d| {
            let s = |k: &str| d[k].as_str().unwrap_or_default().to_string();
            (s("what"), s("theirs"), s("expected"))
        })
        .collect();
    assert_eq!(
        differences,
        [
            ("wire version (attribute posegauge.wire_version)".into(), "absent".into(), wire::WIRE_VERSION.to_string()),
            ("subscriber_max_buffer_size".into(), "2".into(), wire::POSE_BUFFER.to_string()),
        ]
    );
    assert!(service["advice"].as_array().is_some_and(|a| a.len() >= 2), "{service:#}");
    let out =
        posegauge().args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "2"]).output().expect("listen");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let version =
        format!("wire version (attribute posegauge.wire_version) is absent (posegauge expects {})", wire::WIRE_VERSION);
    for needle in [
        "subscriber_max_buffer_size is 2 (posegauge expects 1024)",
        version.as_str(),
        "fix: open the service with WIRE.md's QoS values exactly",
    ] {
        assert!(stderr.contains(needle), "listen does not say {needle:?}:\n{stderr}");
    }
}
