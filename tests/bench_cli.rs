//! `posegauge bench` runs both sides of its comparison and writes the JSON keys scripts rely on.

mod common;

use common::{Scratch, posegauge, wait_or_kill};
use std::process::Stdio;
use std::time::Duration;

#[test]
fn bench_measures_bare_and_pipeline_in_both_modes_and_writes_the_contract_keys() {
    let scratch = Scratch::new("bench-cli");
    let out = scratch.path("bench.json");
    let mut child = posegauge()
        .args(["bench", "--samples", "300", "--rate", "2000", "--json"])
        .arg(&out)
        .stdout(Stdio::null())
        .spawn()
        .expect("bench");
    let status = wait_or_kill(&mut child, Duration::from_secs(300));
    assert!(status.is_some_and(|s| s.success()), "bench {status:?}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("json")).expect("parse");
    for side in ["bare", "pipeline"] {
        for mode in ["spin", "event"] {
            for key in ["p50_ns", "p99_ns", "p999_ns"] {
                let x = v[side][mode][key].as_u64().unwrap_or_else(|| panic!("{side}.{mode}.{key} in {v}"));
                assert!(x > 0, "{side}.{mode}.{key} = 0");
            }
            assert!(v[side][mode]["p50_ns"].as_u64() <= v[side][mode]["p99_ns"].as_u64());
            assert_eq!(v[side][mode]["count"].as_u64().map(|c| c >= 300), Some(true), "{side}.{mode}.count");
        }
    }
    for key in ["spin_p50", "spin_p99", "event_p50", "event_p99"] {
        assert!(v["ratio"][key].as_f64().is_some_and(|r| r.is_finite() && r > 0.0), "ratio.{key}");
    }
    // 300 samples: three rounds of 100 (at least 100 a round), each with both sides' p50.
    for mode in ["spin", "event"] {
        let rounds = v["rounds"][mode].as_array().unwrap_or_else(|| panic!("rounds.{mode} in {v}"));
        assert_eq!(rounds.len(), 3, "rounds.{mode}");
        for r in rounds {
            assert!(
                r["bare_p50_ns"].as_u64().is_some_and(|x| x > 0)
                    && r["pipeline_p50_ns"].as_u64().is_some_and(|x| x > 0)
            );
        }
    }
    assert!(v["engine"]["update_ns"]["p50"].as_u64().is_some_and(|x| x > 0));
    assert!(v["engine"]["update_ns"]["p99"].as_u64().is_some());
    assert!(v["throughput"]["lossless_poses_per_s"].as_f64().is_some_and(|x| x > 0.0));
}
