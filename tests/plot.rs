//! `posegauge plot` and `listen --plot` on real data: every figure kind is written, decodes as an
//! image of the expected size (PNG) or parses as SVG, and holds real content: many colours and
//! inked pixels in the plot, the APE colours on the trajectory, long polylines, the axis units.

mod common;

use common::{Scratch, posegauge, shared_data, unique_topic, wait_or_kill};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::Duration;

const HANG_GUARD: Duration = Duration::from_secs(300);

fn run(args: &[&std::ffi::OsStr]) -> Output {
    posegauge().args(args).output().expect("posegauge")
}

/// Runs `posegauge plot ARGS` and asserts it succeeded; returns the files it says it wrote.
fn plot(args: &[&std::ffi::OsStr]) -> Vec<PathBuf> {
    let mut all: Vec<&std::ffi::OsStr> = vec!["plot".as_ref()];
    all.extend_from_slice(args);
    let out = run(&all);
    assert!(out.status.success(), "plot failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).lines().filter_map(|l| l.strip_prefix("wrote ")).map(PathBuf::from).collect()
}

/// `posegauge plot --out OUT --plot-format FORMAT --ref REFERENCE --est ESTIMATE`.
fn plot_pair(out: &Path, reference: &Path, estimate: &Path, format: &str) -> Vec<PathBuf> {
    let args: [&std::ffi::OsStr; 8] = [
        "--out".as_ref(),
        out.as_os_str(),
        "--plot-format".as_ref(),
        format.as_ref(),
        "--ref".as_ref(),
        reference.as_os_str(),
        "--est".as_ref(),
        estimate.as_os_str(),
    ];
    plot(&args)
}

fn os<'a>(v: &'a [&'a str]) -> Vec<&'a std::ffi::OsStr> {
    v.iter().map(|s| s.as_ref()).collect()
}

/// A decoded PNG: size and RGB pixels.
struct Png {
    width: u32,
    height: u32,
    rgb: Vec<[u8; 3]>,
}

fn decode_png(path: &Path) -> Png {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder.read_info().unwrap_or_else(|e| panic!("{}: not a PNG: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap_or_else(|e| panic!("{}: bad PNG data: {e}", path.display()));
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{}: {:?} is not RGB", path.display(), info.color_type);
    let rgb = buf[..info.buffer_size()].chunks(channels).map(|c| [c[0], c[1], c[2]]).collect();
    Png { width: info.width, height: info.height, rgb }
}

impl Png {
    fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        self.rgb[(y * self.width + x) as usize]
    }

    fn distinct_colours(&self) -> usize {
        self.rgb.iter().collect::<HashSet<_>>().len()
    }

    /// Distinct strongly coloured pixels (not grey, not white): data, not axes and text.
    fn saturated_colours(&self) -> usize {
        self.rgb
            .iter()
            .filter(|c| c.iter().max().unwrap_or(&0) - c.iter().min().unwrap_or(&0) > 60)
            .collect::<HashSet<_>>()
            .len()
    }

    /// Fraction of non-white pixels in the central region (where the plots are).
    fn inked_fraction_in_middle(&self) -> f64 {
        let (x0, x1, y0, y1) = (self.width / 8, self.width * 7 / 8, self.height / 8, self.height * 7 / 8);
        let mut inked = 0u64;
        for y in y0..y1 {
            for x in x0..x1 {
                if self.pixel(x, y) != [255, 255, 255] {
                    inked += 1;
                }
            }
        }
        inked as f64 / ((x1 - x0) as f64 * (y1 - y0) as f64)
    }
}

/// Asserts a PNG figure holds real content and returns it.
fn check_png(path: &Path, width: u32) -> Png {
    let img = decode_png(path);
    assert_eq!(img.width, width, "{}: width", path.display());
    assert!((400..=4000).contains(&img.height), "{}: height {}", path.display(), img.height);
    assert!(img.distinct_colours() >= 20, "{}: only {} colours", path.display(), img.distinct_colours());
    let ink = img.inked_fraction_in_middle();
    assert!(ink > 0.02, "{}: only {:.1} % of the plot area inked", path.display(), 100.0 * ink);
    img
}

/// A parsed SVG figure: its size, the texts and the point counts of its polylines and polygons.
struct Svg {
    width: u32,
    height: u32,
    texts: Vec<String>,
    polyline_points: Vec<usize>,
    polygons: usize,
}

fn parse_svg(path: &Path) -> Svg {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: not XML: {e}", path.display()));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg", "{}", path.display());
    let dim = |key: &str| root.attribute(key).and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("svg {key}"));
    let mut svg =
        Svg { width: dim("width"), height: dim("height"), texts: vec![], polyline_points: vec![], polygons: 0 };
    for node in root.descendants().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "text" => svg.texts.push(node.text().unwrap_or("").trim().to_string()),
            "polyline" | "path" => {
                let points = node.attribute("points").or(node.attribute("d")).unwrap_or("");
                svg.polyline_points.push(points.split_whitespace().count());
            }
            "polygon" => svg.polygons += 1,
            _ => {}
        }
    }
    svg
}

impl Svg {
    fn has_text(&self, needle: &str) -> bool {
        self.texts.iter().any(|t| t.contains(needle))
    }

    fn longest_polyline(&self) -> usize {
        self.polyline_points.iter().copied().max().unwrap_or(0)
    }
}

/// Asserts an SVG figure parses, has the PNG's size, long lines and every unit given.
fn check_svg(path: &Path, png: &Png, units: &[&str], min_points: usize) -> Svg {
    let svg = parse_svg(path);
    assert_eq!((svg.width, svg.height), (png.width, png.height), "{}: SVG and PNG sizes differ", path.display());
    assert!(svg.longest_polyline() >= min_points, "{}: longest polyline {}", path.display(), svg.longest_polyline());
    for unit in units {
        assert!(svg.has_text(unit), "{}: no text with {unit:?} in {:?}", path.display(), svg.texts);
    }
    svg
}

/// The legend's four significant digits (as the figures print AUC values).
fn sig(v: f64) -> String {
    let decimals = (3 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    format!("{v:.decimals$}")
}

fn figure(dir: &Path, stem: &str, ext: &str) -> PathBuf {
    let path = dir.join(format!("{stem}.{ext}"));
    assert!(path.is_file(), "{} was not written", path.display());
    path
}

#[test]
fn every_run_figure_of_a_real_tum_pair_is_a_valid_image_with_content_and_units() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("plot-fr2");
    let out = scratch.path("figures");
    let (reference, estimate) = (data.join("evo/fr2_desk_groundtruth.txt"), data.join("evo/fr2_desk_ORB.txt"));
    let written = plot_pair(&out, &reference, &estimate, "both");
    let label = "fr2_desk_ORB";
    // Run and sequence in every name: METHOD (= the label here) and the sequence, the reference's folder.
    let stem_of = |kind: &str| format!("{label}_evo_{kind}");
    let kinds: [(&str, u32, &[&str], usize); 6] = [
        ("trajectory_top", 1250, &["x (m)", "y (m)", "APE translation (m)"], 300),
        ("ape", 1200, &["APE translation (m)", "APE rotation (deg)", "(s)"], 300),
        ("rpe", 1200, &["RPE translation (m)", "RPE rotation (deg)", "(s)"], 300),
        ("velocity_error", 1200, &["(m/s)", "(rad/s)", "(s)", "dropout"], 300),
        ("motion", 1200, &["speed (m/s)", "angular rate (deg/s)", "acceleration (m/s²)", "(s)"], 300),
        ("robustness", 1500, &["F-score", "m/s", "rad/s", label], 50),
    ];
    for (kind, width, units, min_points) in kinds {
        let stem = stem_of(kind);
        let png = check_png(&figure(&out, &stem, "png"), width);
        check_svg(&figure(&out, &stem, "svg"), &png, units, min_points);
        assert!(written.contains(&out.join(format!("{stem}.png"))), "{stem} missing from the list written");
    }
    // The desk scene is flat (0.6 m of height): no side view.
    assert!(!out.join(format!("{}.png", stem_of("trajectory_side"))).exists(), "a flat trajectory got a side view");
    assert_eq!(written.len(), 12, "{written:?}");

    // The estimate is drawn in the colour map: many distinct strong colours along the path.
    let top = decode_png(&out.join(format!("{}.png", stem_of("trajectory_top"))));
    assert!(top.saturated_colours() >= 30, "only {} APE colours on the trajectory", top.saturated_colours());
}

#[test]
fn long_kitti_and_euroc_runs_draw_every_figure_with_their_own_vertical_axis() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("plot-long");
    let evo = data.join("evo");
    let (kitti_out, euroc_out) = (scratch.path("kitti"), scratch.path("euroc"));
    let times = evo.join("KITTI_00_gt_times.txt");
    let (gt, est) = (evo.join("KITTI_00_gt.txt"), evo.join("KITTI_00_ORB.txt"));
    plot(&[
        "--out".as_ref(),
        kitti_out.as_os_str(),
        "--plot-format".as_ref(),
        "svg".as_ref(),
        "--ref".as_ref(),
        gt.as_os_str(),
        "--est".as_ref(),
        est.as_os_str(),
        "--kitti-times".as_ref(),
        times.as_os_str(),
    ]);
    // KITTI's camera frame has y down: the top view is x–z, and 25 m of climb over 560 m is flat.
    let top = parse_svg(&figure(&kitti_out, "KITTI_00_ORB_evo_trajectory_top", "svg"));
    assert!(top.has_text("x (m)") && top.has_text("z (m)"), "{:?}", top.texts);
    assert!(!kitti_out.join("KITTI_00_ORB_evo_trajectory_side.svg").exists());
    for kind in ["ape", "rpe", "velocity_error", "motion"] {
        let svg = parse_svg(&figure(&kitti_out, &format!("KITTI_00_ORB_evo_{kind}"), "svg"));
        assert!(svg.longest_polyline() >= 1000, "{kind}: {}", svg.longest_polyline());
        // Decimated: 4541 poses never make a polyline longer than the cap.
        assert!(svg.longest_polyline() <= 4000, "{kind}: {} points drawn", svg.longest_polyline());
    }

    let (gt, est) = (evo.join("V102_groundtruth.csv"), evo.join("V102.txt"));
    plot(&[
        "--out".as_ref(),
        euroc_out.as_os_str(),
        "--ref".as_ref(),
        gt.as_os_str(),
        "--est".as_ref(),
        est.as_os_str(),
    ]);
    for kind in ["trajectory_top", "ape", "rpe", "velocity_error", "motion"] {
        check_png(
            &figure(&euroc_out, &format!("V102_evo_{kind}"), "png"),
            if kind == "trajectory_top" { 1250 } else { 1200 },
        );
    }
    check_png(&figure(&euroc_out, "V102_evo_robustness", "png"), 1500);
    assert!(!euroc_out.join("V102_evo_trajectory_side.png").exists(), "1.2 m of height over 5 m is not a floor");
}

#[test]
fn three_trials_of_one_sequence_share_a_robustness_figure_and_a_motion_band() {
    let Some(data) = shared_data() else { return };
    let dir = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04");
    let scratch = Scratch::new("plot-trials");
    let out = scratch.path("figures");
    let gt = dir.join("stamped_groundtruth.txt");
    let trials: Vec<PathBuf> = (0..3).map(|k| dir.join(format!("stamped_traj_estimate{k}.txt"))).collect();
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "--out".as_ref(),
        out.as_os_str(),
        "--plot-format".as_ref(),
        "both".as_ref(),
        "--ref".as_ref(),
        gt.as_os_str(),
    ];
    for t in &trials {
        args.extend(["--est".as_ref(), t.as_os_str()]);
    }
    plot(&args);

    // The trials have different methods (their file stems) on one sequence (the reference's folder).
    let seq = "laptop_vislam_rp_MH_04";
    let png = check_png(&figure(&out, &format!("{seq}_robustness"), "png"), 1500);
    let svg = check_svg(&figure(&out, &format!("{seq}_robustness"), "svg"), &png, &["F-score"], 50);
    for (k, trial) in trials.iter().enumerate() {
        let label = format!("stamped_traj_estimate{k}");
        assert!(svg.texts.contains(&label), "legend lacks {label}: {:?}", svg.texts);
        // The AUC in the legend is the report's R_p and R_r.
        let json = scratch.path(&format!("{label}.json"));
        let status = posegauge()
            .args(["eval", "--ref"])
            .arg(&gt)
            .arg("--est")
            .arg(trial)
            .arg("--json")
            .arg(&json)
            .stdout(Stdio::null())
            .status()
            .expect("eval");
        assert!(status.success());
        let report = common::compare::json(&json);
        let (r_p, r_r) =
            (report["robustness"]["r_p"].as_f64().expect("r_p"), report["robustness"]["r_r"].as_f64().expect("r_r"));
        let auc = format!("R_p {}   R_r {}", sig(r_p), sig(r_r));
        assert!(svg.texts.contains(&auc), "legend lacks {auc:?} for {label}: {:?}", svg.texts);
    }
    let curves = svg.polyline_points.iter().filter(|&&n| n == 101).count();
    assert_eq!(curves, 6, "three runs × (R_p, R_r) curves of 101 points");

    let band_png = check_png(&figure(&out, &format!("{seq}_motion_band"), "png"), 1200);
    let band = check_svg(
        &figure(&out, &format!("{seq}_motion_band"), "svg"),
        &band_png,
        &["speed (m/s)", "angular rate (deg/s)", "acceleration (m/s²)", "std", "(s)"],
        300,
    );
    assert!(band.polygons >= 3, "no variance band: {} polygons", band.polygons);
    // MH_04 climbs 3.3 m over 19 m of hall: a side view per trial.
    for k in 0..3 {
        check_png(&figure(&out, &format!("stamped_traj_estimate{k}_{seq}_trajectory_side"), "png"), 1250);
    }

    // The same curves from saved reports: one figure, labelled by file stem.
    let from_reports = scratch.path("from-reports");
    let jsons: Vec<PathBuf> = (0..3).map(|k| scratch.path(&format!("stamped_traj_estimate{k}.json"))).collect();
    let mut args: Vec<&std::ffi::OsStr> =
        vec!["--out".as_ref(), from_reports.as_os_str(), "--plot-format".as_ref(), "svg".as_ref()];
    args.extend(jsons.iter().map(|j| j.as_os_str()));
    plot(&args);
    let again = parse_svg(&figure(&from_reports, &format!("{seq}_robustness"), "svg"));
    for k in 0..3 {
        assert!(again.has_text(&format!("stamped_traj_estimate{k}")));
    }
    assert_eq!(again.polyline_points.iter().filter(|&&n| n == 101).count(), 6);
}

/// `stamp x y z qx qy qz qw` lines of a trajectory.
fn tum_text(t: &posegauge_shared::Trajectory) -> String {
    let stamps = t.stamps_ns.as_ref().expect("stamps");
    let mut out = String::new();
    for (s, p) in stamps.iter().zip(&t.poses) {
        let q = p.unit_quaternion();
        let c = q.coords;
        let v = p.translation;
        out.push_str(&format!(
            "{}.{:09} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}\n",
            s / 1_000_000_000,
            s % 1_000_000_000,
            v.x,
            v.y,
            v.z,
            c[0],
            c[1],
            c[2],
            c[3]
        ));
    }
    out
}

#[test]
fn a_multi_floor_run_gets_a_side_view_and_a_flat_corridor_does_not() {
    use posegauge_publisher::scenario::{ScenarioConfig, ScenarioName, generate};
    let scratch = Scratch::new("plot-side");
    for (name, scenario, side) in
        [("floors", ScenarioName::MultiFloor, true), ("corridor", ScenarioName::Corridor, false)]
    {
        let s = generate(&ScenarioConfig::new(scenario, 60_000_000_000, 3)).expect("scenario");
        let reference = scratch.file(&format!("{name}_gt.txt"), &tum_text(&s.reference));
        let estimate = scratch.file(&format!("{name}.txt"), &tum_text(&s.estimate));
        let out = scratch.path(name);
        plot_pair(&out, &reference, &estimate, "both");
        // The sequence is the reference's folder, the scratch folder.
        let seq = scratch.0.file_name().expect("name").to_string_lossy().into_owned();
        let stem = format!("{name}_{seq}_trajectory_side");
        assert_eq!(out.join(format!("{stem}.png")).exists(), side, "{name}: side view");
        if side {
            let png = check_png(&figure(&out, &stem, "png"), 1250);
            check_svg(&figure(&out, &stem, "svg"), &png, &["z (m)", "APE translation (m)", "vertical"], 100);
        }
        check_png(&figure(&out, &format!("{name}_{seq}_trajectory_top"), "png"), 1250);
    }
}

#[test]
fn a_live_run_with_plot_writes_its_robustness_curve_and_latency_percentiles() {
    let scratch = Scratch::new("plot-live");
    let out = scratch.path("figures");
    let topic = unique_topic("plot-live");
    let mut listener = posegauge()
        .args(["listen", "--topic", &topic, "--quiet", "--idle-timeout", "60", "--plot-format", "both"])
        .arg("--plot")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("listen");
    let publisher = posegauge()
        .args(["publish", "--topic", &topic, "--lossless", "--rate", "4", "--scenario", "dropout"])
        .args(["--duration", "12", "--seed", "5"])
        .stderr(Stdio::piped())
        .output()
        .expect("publish");
    assert!(publisher.status.success(), "publisher: {}", String::from_utf8_lossy(&publisher.stderr));
    let status = wait_or_kill(&mut listener, HANG_GUARD);
    let mut stderr = String::new();
    if let Some(mut e) = listener.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
    }
    assert!(status.is_some_and(|s| s.success()), "listener {status:?}: {stderr}");

    // listen wrote its .hgrm files under DIR/hgrm/ (no --hgrm given) and plotted them.
    let hgrm: Vec<PathBuf> = std::fs::read_dir(out.join("hgrm"))
        .expect("DIR/hgrm")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "hgrm"))
        .collect();
    assert!(hgrm.len() >= 5, "{hgrm:?}");
    let png = check_png(&figure(&out, "latency", "png"), 1450);
    let svg =
        check_svg(&figure(&out, "latency", "svg"), &png, &["latency (µs)", "99%", "99.9%", "50%", "transport"], 20);
    assert!(svg.has_text("compute") && svg.has_text("end_to_end"), "{:?}", svg.texts);
    // Live, method and sequence are both the topic: named once.
    let png = check_png(&figure(&out, &format!("{topic}_robustness"), "png"), 1500);
    check_svg(&figure(&out, &format!("{topic}_robustness"), "svg"), &png, &["F-score", &topic], 50);

    // The same files through `posegauge plot --hgrm DIR`.
    let again = scratch.path("again");
    let hgrm_dir = out.join("hgrm");
    plot(&["--out".as_ref(), again.as_os_str(), "--hgrm".as_ref(), hgrm_dir.as_os_str()]);
    check_png(&figure(&again, "latency", "png"), 1450);
}

#[test]
fn plot_without_a_source_or_with_a_bad_hgrm_file_exits_2_naming_it() {
    let scratch = Scratch::new("plot-bad");
    let out = scratch.path("figures");
    let none = run(&["plot".as_ref(), "--out".as_ref(), out.as_os_str()]);
    assert_eq!(none.status.code(), Some(2), "{}", String::from_utf8_lossy(&none.stderr));

    let missing = scratch.path("nowhere.hgrm");
    let gone = run(&os(&["plot", "--out"])
        .into_iter()
        .chain([out.as_os_str(), "--hgrm".as_ref(), missing.as_os_str()])
        .collect::<Vec<_>>());
    assert_eq!(gone.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&gone.stderr).contains("nowhere.hgrm"),
        "{}",
        String::from_utf8_lossy(&gone.stderr)
    );

    let garbage =
        scratch.file("garbage.hgrm", "       Value     Percentile TotalCount 1/(1-Percentile)\n\n  12.0 zero 1 1.0\n");
    let bad = run(&os(&["plot", "--out"])
        .into_iter()
        .chain([out.as_os_str(), "--hgrm".as_ref(), garbage.as_os_str()])
        .collect::<Vec<_>>());
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("garbage.hgrm:3"), "{stderr}");

    let not_json = scratch.file("report.json", "{ not json");
    let bad =
        run(&os(&["plot", "--out"]).into_iter().chain([out.as_os_str(), not_json.as_os_str()]).collect::<Vec<_>>());
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("report.json"));

    let no_curve = scratch.file("empty.json", "{\"schema\": \"posegauge.report/1\", \"robustness\": null}");
    let bad =
        run(&os(&["plot", "--out"]).into_iter().chain([out.as_os_str(), no_curve.as_os_str()]).collect::<Vec<_>>());
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("empty"), "{}", String::from_utf8_lossy(&bad.stderr));
    let written: Vec<_> = std::fs::read_dir(&out).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    assert!(written.is_empty(), "a figure was written from bad input: {written:?}");
}

#[test]
fn eval_with_plot_writes_the_figures_plot_writes_for_a_folder_of_trials() {
    let Some(data) = shared_data() else { return };
    let dir = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_ba/laptop_vislam_ba_V1_02");
    let gt = data.join(
        "rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_V1_02/stamped_groundtruth.txt",
    );
    let scratch = Scratch::new("plot-eval");
    let (from_eval, from_plot) = (scratch.path("eval"), scratch.path("plot"));
    let out = posegauge()
        .args(["eval", "--plot-format", "svg", "--ref"])
        .arg(&gt)
        .arg("--est")
        .arg(&dir)
        .arg("--plot")
        .arg(&from_eval)
        .output()
        .expect("eval");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let listed = |d: &Path| {
        let mut names: Vec<String> = std::fs::read_dir(d)
            .expect("figures")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    };
    plot_pair(&from_plot, &gt, &dir, "svg");
    let names = listed(&from_eval);
    assert_eq!(names, listed(&from_plot));
    // Ten trials: five run figures each (V1_02 is flat: no side view), the robustness curves, the
    // band and the overlay.
    assert_eq!(names.len(), 10 * 5 + 3, "{names:?}");
    // One method (the folder) on one sequence (the reference's folder).
    let seq = "laptop_vislam_ba_V1_02_laptop_vislam_rp_V1_02";
    for kind in ["robustness", "motion_band", "overlay_top"] {
        assert!(names.contains(&format!("{seq}_{kind}.svg")), "{kind}: {names:?}");
    }
    // Per run METHOD_LABEL_SEQUENCE.
    let run3 = "laptop_vislam_ba_V1_02_stamped_ba_estimate3_laptop_vislam_rp_V1_02_ape.svg";
    assert!(names.iter().any(|n| n == run3), "{names:?}");
    for name in &names {
        let (a, b) = (std::fs::read(from_eval.join(name)), std::fs::read(from_plot.join(name)));
        assert!(a.expect("eval figure") == b.expect("plot figure"), "{name}: eval --plot and plot differ");
    }
    let svg = parse_svg(&from_eval.join(format!("{seq}_robustness.svg")));
    for k in 0..10 {
        assert!(svg.has_text(&format!("stamped_ba_estimate{k}")), "legend lacks trial {k}");
    }
}

#[test]
fn the_demo_runs_both_processes_and_writes_its_report_and_figures() {
    let scratch = Scratch::new("plot-demo");
    let (out, json) = (scratch.path("figures"), scratch.path("demo.json"));
    let mut demo = posegauge()
        .args(["demo", "--duration", "6", "--rate", "6", "--scenario", "drone", "--json"])
        .arg(&json)
        .arg("--plot")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("demo");
    let status = wait_or_kill(&mut demo, HANG_GUARD);
    assert!(status.is_some_and(|s| s.success()), "demo {status:?}");
    let report = common::compare::json(&json);
    assert_eq!(report["stream"]["transport"]["complete"], true);
    let topic = report["run"]["method"].as_str().expect("run.method").to_string();
    assert!(topic.starts_with("demo-"), "the live default method is the topic: {topic}");
    check_png(&figure(&out, "latency", "png"), 1450);
    check_png(&figure(&out, &format!("{topic}_robustness"), "png"), 1500);
}

#[test]
fn labels_with_dots_keep_their_own_files_and_values_beyond_plotting_are_bad_input() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("plot-dots");
    let folder = scratch.path("runs");
    std::fs::create_dir_all(&folder).expect("folder");
    for name in ["orb.v1.txt", "orb.v2.txt"] {
        std::fs::copy(data.join("evo/fr2_desk_ORB.txt"), folder.join(name)).expect("copy");
    }
    let out = scratch.path("figures");
    plot(&[
        "--out".as_ref(),
        out.as_os_str(),
        "--ref".as_ref(),
        data.join("evo/fr2_desk_groundtruth.txt").as_os_str(),
        "--est".as_ref(),
        folder.as_os_str(),
    ]);
    for label in ["orb.v1", "orb.v2"] {
        for (kind, width) in [("trajectory_top", 1250), ("ape", 1200), ("rpe", 1200), ("velocity_error", 1200)] {
            check_png(&figure(&out, &format!("runs_{label}_evo_{kind}"), "png"), width);
        }
    }

    // KITTI rows 1e308 m apart: every axis range would overflow to infinity. The readers refuse
    // them now (the wire's position bound, 1e8 m, holds for files too), still as bad input.
    let rows: String =
        (0..20).map(|i| format!("1 0 0 {}e308 0 1 0 0 0 0 1 0\n", if i % 2 == 0 { 1 } else { -1 })).collect();
    let huge = scratch.file("huge.txt", &rows);
    let mut child = posegauge()
        .args(["plot", "--align", "none", "--out"])
        .arg(scratch.path("huge"))
        .arg("--ref")
        .arg(&huge)
        .arg("--est")
        .arg(&huge)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("plot");
    let status = wait_or_kill(&mut child, HANG_GUARD);
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
    }
    assert_eq!(status.and_then(|s| s.code()), Some(2), "{stderr}");
    assert!(stderr.contains("position component 1e308 m is beyond the largest accepted magnitude 1e8 m"), "{stderr}");
}

/// `font-size` of every SVG text and `stroke-width` of every polyline, in pixels.
fn svg_sizes(path: &Path) -> (Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: not XML: {e}", path.display()));
    let number = |v: &str| v.trim_end_matches("px").parse::<f64>().ok();
    let mut fonts = Vec::new();
    let mut strokes = Vec::new();
    for node in doc.descendants().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "text" => fonts.extend(node.attribute("font-size").and_then(number)),
            "polyline" | "path" => strokes.extend(node.attribute("stroke-width").and_then(number)),
            _ => {}
        }
    }
    (fonts, strokes)
}

fn median(mut v: Vec<f64>) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn a_runs_document_plots_every_run_as_a_curve_labelled_by_method_and_sequence() {
    let Some(data) = shared_data() else { return };
    let rpg = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop");
    let scratch = Scratch::new("plot-runs-doc");
    let json = scratch.path("runs.json");
    let out = posegauge()
        .args(["eval", "--method", "vislam_rp", "--sequence", "MH_04", "--ref"])
        .arg(rpg.join("vislam_rp/laptop_vislam_rp_MH_04/stamped_groundtruth.txt"))
        .arg("--est")
        .arg(rpg.join("vislam_rp/laptop_vislam_rp_MH_04"))
        .arg("--json")
        .arg(&json)
        .output()
        .expect("eval");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let figures = scratch.path("figures");
    let out = run(&[
        "plot".as_ref(),
        "--out".as_ref(),
        figures.as_os_str(),
        "--plot-format".as_ref(),
        "svg".as_ref(),
        json.as_os_str(),
    ]);
    assert!(out.status.success(), "a runs document was refused: {}", String::from_utf8_lossy(&out.stderr));
    let svg = parse_svg(&figure(&figures, "vislam_rp_MH_04_robustness", "svg"));
    for k in 0..10 {
        let label = format!("vislam_rp/MH_04: stamped_traj_estimate{k}");
        assert!(svg.texts.contains(&label), "legend lacks {label}: {:?}", svg.texts);
    }
    assert_eq!(svg.polyline_points.iter().filter(|&&n| n == 101).count(), 20, "ten runs × (R_p, R_r)");
}

#[test]
fn two_sequences_plotted_into_one_folder_keep_their_own_combined_figures() {
    let Some(data) = shared_data() else { return };
    let rpg = data.join("rpg_trajectory_evaluation/results/euroc_vislam_mono/laptop/vislam_rp");
    let scratch = Scratch::new("plot-two-seq");
    let out = scratch.path("figures");
    let mut written = Vec::new();
    for (seq, name) in [("MH_04", "MH 04/hall"), ("V1_02", "V1_02")] {
        let dir = rpg.join(format!("laptop_vislam_rp_{seq}"));
        let gt = dir.join("stamped_groundtruth.txt");
        let mut args: Vec<std::ffi::OsString> =
            vec!["--out".into(), out.clone().into(), "--sequence".into(), name.into(), "--ref".into(), gt.into()];
        for k in 0..2 {
            args.extend(["--est".into(), dir.join(format!("stamped_traj_estimate{k}.txt")).into()]);
        }
        let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        written.push(plot(&args));
    }
    // The sequence name is made file-safe: `MH 04/hall` → `MH_04_hall`.
    for seq in ["MH_04_hall", "V1_02"] {
        for kind in ["robustness", "motion_band", "overlay_top"] {
            check_png(
                &figure(&out, &format!("{seq}_{kind}"), "png"),
                match kind {
                    "robustness" => 1500,
                    "overlay_top" => 1250,
                    _ => 1200,
                },
            );
        }
        check_png(&figure(&out, &format!("stamped_traj_estimate0_{seq}_ape"), "png"), 1200);
    }
    let (a, b): (HashSet<&PathBuf>, HashSet<&PathBuf>) = (written[0].iter().collect(), written[1].iter().collect());
    assert!(a.is_disjoint(&b), "the second sequence overwrote figures of the first: {:?}", a.intersection(&b));
    assert!(!out.join("robustness.png").exists() && !out.join("motion_band.png").exists());
}

#[test]
fn plot_scale_scales_fonts_and_lines_and_the_default_text_is_legible() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("plot-scale");
    let (reference, estimate) = (data.join("evo/fr2_desk_groundtruth.txt"), data.join("evo/fr2_desk_ORB.txt"));
    let one = scratch.path("one");
    plot_pair(&one, &reference, &estimate, "svg");
    let two = scratch.path("two");
    plot(&[
        "--out".as_ref(),
        two.as_os_str(),
        "--plot-format".as_ref(),
        "svg".as_ref(),
        "--plot-scale".as_ref(),
        "2".as_ref(),
        "--ref".as_ref(),
        reference.as_os_str(),
        "--est".as_ref(),
        estimate.as_os_str(),
    ]);
    for kind in ["trajectory_top", "ape", "robustness"] {
        let stem = format!("fr2_desk_ORB_evo_{kind}");
        let (fonts1, strokes1) = svg_sizes(&figure(&one, &stem, "svg"));
        let (fonts2, strokes2) = svg_sizes(&figure(&two, &stem, "svg"));
        // Ticks and legends (the median text) at least 16 SVG units by default on a 1200–1500 px
        // figure (plotters writes a font of 20 px as font-size 16.1; the ticks used to be 12.9).
        let (m1, m2) = (median(fonts1), median(fonts2));
        assert!(m1 >= 16.0, "{kind}: tick and legend text only font-size {m1}");
        assert!((m2 / m1 - 2.0).abs() < 0.15, "{kind}: --plot-scale 2 made the text {m2} px from {m1} px");
        let widest = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        assert!(widest(&strokes2) >= 1.8 * widest(&strokes1), "{kind}: lines {strokes1:?} → {strokes2:?}");
    }
    // eval --plot takes it too; a scale that is not a positive number is bad usage.
    let from_eval = scratch.path("eval");
    let out = posegauge()
        .args(["eval", "--plot-format", "svg", "--plot-scale", "2", "--ref"])
        .arg(&reference)
        .arg("--est")
        .arg(&estimate)
        .arg("--plot")
        .arg(&from_eval)
        .output()
        .expect("eval");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let same = |d: &Path| std::fs::read(d.join("fr2_desk_ORB_evo_ape.svg")).expect("figure");
    assert!(same(&from_eval) == same(&two), "eval --plot-scale 2 and plot --plot-scale 2 differ");
    for bad in ["0", "-1", "x"] {
        let out = posegauge()
            .args(["plot", "--plot-scale", bad, "--out"])
            .arg(&one)
            .arg("--ref")
            .arg(&reference)
            .arg("--est")
            .arg(&estimate)
            .output()
            .expect("plot");
        assert_eq!(out.status.code(), Some(2), "--plot-scale {bad}");
    }
    let out = posegauge().args(["listen", "--help"]).output().expect("listen");
    assert!(String::from_utf8_lossy(&out.stdout).contains("--plot-scale"));
}

#[test]
fn several_estimates_get_an_overlay_of_every_aligned_estimate_on_the_reference() {
    let Some(data) = shared_data() else { return };
    let scratch = Scratch::new("plot-overlay");
    let out = scratch.path("figures");
    let evo = data.join("evo");
    let (gt, a, b) =
        (evo.join("fr2_desk_groundtruth.txt"), evo.join("fr2_desk_ORB.txt"), evo.join("fr2_desk_ORB_kf_mono.txt"));
    let written = plot(&[
        "--out".as_ref(),
        out.as_os_str(),
        "--plot-format".as_ref(),
        "both".as_ref(),
        "--ref".as_ref(),
        gt.as_os_str(),
        "--est".as_ref(),
        a.as_os_str(),
        "--est".as_ref(),
        b.as_os_str(),
        "--align".as_ref(),
        "sim3".as_ref(),
    ]);
    assert!(written.contains(&out.join("evo_overlay_top.png")), "{written:?}");
    let png = check_png(&figure(&out, "evo_overlay_top", "png"), 1250);
    let svg = check_svg(&figure(&out, "evo_overlay_top", "svg"), &png, &["x (m)", "y (m)", "reference"], 300);
    for label in ["fr2_desk_ORB (sim3)", "fr2_desk_ORB_kf_mono (sim3)"] {
        assert!(svg.texts.iter().any(|t| t == label), "legend lacks {label}: {:?}", svg.texts);
    }
    // One colour each: the first two run colours and the reference's grey.
    let text = std::fs::read_to_string(figure(&out, "evo_overlay_top", "svg")).expect("svg").to_uppercase();
    for colour in ["#1F77B4", "#FF7F0E", "#B9B9B9"] {
        assert!(text.contains(&format!("STROKE=\"{colour}\"")), "no line in {colour}");
    }
    // With sim3, the monocular keyframes lie on the reference: the orange line is near the grey one.
    let is = |c: [u8; 3], want: [u8; 3]| c.iter().zip(want).all(|(a, b)| a.abs_diff(b) < 8);
    let orange: Vec<(u32, u32)> = (0..png.height)
        .flat_map(|y| (0..png.width).map(move |x| (x, y)))
        .filter(|&(x, y)| is(png.pixel(x, y), [255, 127, 14]))
        .collect();
    assert!(orange.len() > 500, "only {} orange pixels", orange.len());
    let near_grey = orange
        .iter()
        .filter(|&&(x, y)| {
            (x.saturating_sub(6)..(x + 7).min(png.width))
                .any(|u| (y.saturating_sub(6)..(y + 7).min(png.height)).any(|v| is(png.pixel(u, v), [185, 185, 185])))
        })
        .count();
    assert!(near_grey * 10 >= orange.len() * 8, "{near_grey} of {} orange pixels near the reference", orange.len());
}

#[test]
fn latency_and_inter_arrival_periods_are_on_separate_axes() {
    let scratch = Scratch::new("plot-latency");
    let hgrm = |scale: f64| {
        let mut text = String::from("       Value     Percentile TotalCount 1/(1-Percentile)\n\n");
        for (k, p) in [0.0, 0.5, 0.9, 0.99, 0.999, 1.0].iter().enumerate() {
            let inv = if *p < 1.0 { format!("{:.2}", 1.0 / (1.0 - p)) } else { String::new() };
            text.push_str(&format!("{:12.3} {:.12} {:10} {inv}\n", scale * (1.0 + k as f64), p, 100 * (k + 1)));
        }
        text.push_str("#[Mean    = 1, StdDeviation   = 1]\n");
        text
    };
    let dir = scratch.path("hgrm");
    std::fs::create_dir_all(&dir).expect("dir");
    for (name, scale) in
        [("transport", 20.0), ("end_to_end", 40.0), ("inter_arrival_estimate", 10_000.0), ("inter_arrival", 5_000.0)]
    {
        std::fs::write(dir.join(format!("{name}.hgrm")), hgrm(scale)).expect("write");
    }
    let out = scratch.path("figures");
    let written = plot(&[
        "--out".as_ref(),
        out.as_os_str(),
        "--plot-format".as_ref(),
        "both".as_ref(),
        "--hgrm".as_ref(),
        dir.as_os_str(),
    ]);
    assert_eq!(written.len(), 4, "{written:?}");
    let png = check_png(&figure(&out, "latency", "png"), 1450);
    let latency = check_svg(&figure(&out, "latency", "svg"), &png, &["latency (µs)", "transport", "end_to_end"], 4);
    assert!(!latency.has_text("inter_arrival"), "an inter-arrival period on the latency axis: {:?}", latency.texts);
    let png = check_png(&figure(&out, "inter_arrival", "png"), 1450);
    let periods = check_svg(
        &figure(&out, "inter_arrival", "svg"),
        &png,
        &["inter-arrival period (µs)", "inter_arrival_estimate", "inter_arrival"],
        4,
    );
    assert!(!periods.has_text("transport") && !periods.has_text("latency (µs)"), "{:?}", periods.texts);
}
