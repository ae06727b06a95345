//! `--t-offset auto` on real trajectories (../shared/data): ORB-SLAM on fr2_desk, rgbdslam on
//! fr1_xyz (as recorded and with the stamps shifted by known amounts), the EuRoC V1_02 estimate
//! of evo's test data and the rpg real-time VI-SLAM runs.
//!
//! The recorded pairs are not all in sync. Each offset below was checked independently of
//! posegauge (Python, scipy's Slerp, correlating the body-frame angular-velocity *vectors* after a
//! Procrustes rotation, 0.5–2 ms lag steps): fr2_desk ORB about −6…−10 ms (a flat top), fr1_xyz
//! rgbdslam −15 ms, rpg V1_02 −50 ms; a shift of the stamps must move the result by exactly it.

use posegauge_evaluator::offset::{OffsetOptions, estimate_offset, preferred_offset};
use posegauge_shared::Trajectory;
use posegauge_shared::formats::{ReadOptions, read_trajectory};
use std::path::PathBuf;
use std::time::Instant;

/// `../shared/data/evo`, or `None` (with a message) when absent; a failure when `CI=true`.
fn evo_data() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/evo");
    if dir.join("fr2_desk_groundtruth.txt").is_file() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{} is missing and CI=true: data tests must run in CI", dir.display());
    }
    eprintln!("skipping: {} is absent", dir.display());
    None
}

fn read(dir: &std::path::Path, name: &str) -> Trajectory {
    let path = dir.join(name);
    read_trajectory(&path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn shifted(t: &Trajectory, by_ns: i64) -> Trajectory {
    let mut t = t.clone();
    t.stamps_ns = t.stamps_ns.map(|s| s.iter().map(|x| x + by_ns).collect());
    t
}

#[test]
fn fr2_desk_orb_is_within_a_frame_of_sync() {
    let Some(dir) = evo_data() else { return };
    let reference = read(&dir, "fr2_desk_groundtruth.txt");
    let est = read(&dir, "fr2_desk_ORB.txt");
    // Best of 3 (other builds share the machine).
    let mut elapsed = std::time::Duration::MAX;
    let mut found = None;
    for _ in 0..3 {
        let start = Instant::now();
        found = Some(estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap());
        elapsed = elapsed.min(start.elapsed());
    }
    let e = found.unwrap();
    eprintln!("fr2_desk ORB: {e:?} in {elapsed:?}");
    // About −9 ms, not 0 (module doc), but well inside the warning tolerance of 2 frames.
    assert!((-12_000_000..=-5_000_000).contains(&e.offset_ns), "{e:?}");
    assert!(e.correlation > 0.9 && e.sharpness > 5.0, "{e:?}");
    assert!(preferred_offset(&est, &reference, 0, &OffsetOptions::default()).is_none());
    // With the estimate's stamps 0.3 s late, the warning names the offset that undoes it.
    let late = shifted(&est, 300_000_000);
    let p = preferred_offset(&late, &reference, 0, &OffsetOptions::default()).unwrap();
    eprintln!("fr2_desk ORB +0.3 s: {p:?}");
    assert!((p.offset_ns - e.offset_ns + 300_000_000).abs() <= 2_000_000, "{p:?}");
}

#[test]
fn fr1_xyz_rgbdslam_shifted_both_ways() {
    let Some(dir) = evo_data() else { return };
    let reference = read(&dir, "freiburg1_xyz-groundtruth.txt");
    let est = read(&dir, "freiburg1_xyz-rgbdslam.txt");
    let own = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap();
    eprintln!("fr1_xyz rgbdslam: {own:?}");
    assert!((-17_000_000..=-13_000_000).contains(&own.offset_ns), "{own:?}");
    for shift_ns in [300_000_000i64, -300_000_000, 123_456_700, -432_100_000, 2_500_000] {
        // Stamps moved by +d need an offset of −d more.
        let e = estimate_offset(&shifted(&est, shift_ns), &reference, &OffsetOptions::default()).unwrap();
        let err = e.offset_ns - (own.offset_ns - shift_ns);
        eprintln!("fr1_xyz rgbdslam shifted {shift_ns} ns: {e:?}, error {:.3} ms", err as f64 * 1e-6);
        assert!(err.abs() <= 2_000_000, "{e:?}");
    }
}

#[test]
fn euroc_v1_02_estimate_is_in_sync() {
    let Some(dir) = evo_data() else { return };
    let reference = read(&dir, "V102_groundtruth.csv");
    let est = read(&dir, "V102.txt");
    let e = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap();
    eprintln!("V1_02: {e:?}");
    assert!(e.offset_ns.abs() <= 2_000_000, "{e:?}");
}

#[test]
fn rpg_real_time_estimates_are_stamped_50_ms_late() {
    let Some(dir) = evo_data() else { return };
    let rpg = dir.join("../rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp");
    for seq in ["V1_02", "MH_04"] {
        let run = rpg.join(format!("laptop_vislam_rp_{seq}"));
        let reference = read(&run, "stamped_groundtruth.txt");
        let est = read(&run, "stamped_traj_estimate0.txt");
        let e = estimate_offset(&est, &reference, &OffsetOptions::default()).unwrap();
        eprintln!("rpg {seq}: {e:?}");
        assert!((e.offset_ns + 50_000_000).abs() <= 2_000_000, "{seq}: {e:?}");
        // The warning tolerance is two 20 Hz frames (100 ms), so offset 0 does not warn.
        let p = preferred_offset(&est, &reference, 0, &OffsetOptions::default());
        assert!(p.is_none(), "50 ms is below the tolerance of two 20 Hz frames: {p:?}");
    }
}
