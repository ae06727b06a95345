//! `posegauge eval` on bad input (METRICS.md section 0 and the command line): every class of bad
//! input runs the real binary on a small file written here and checks the exit status (2), that
//! stderr names the file, the line (and the column where the reader gives one) and the reason, and
//! that accepted oddities (equal stamps, quaternions off unit norm) are counted in the report.

mod common;

use serde_json::Value;
use std::path::Path;
use std::process::Output;

use common::Scratch;

/// Number of poses in the generated trajectories.
const N: usize = 60;

/// Stamp of pose `i` in seconds, as written (20 Hz from 1000 s).
fn stamp(i: usize) -> String {
    format!("{}.{:02}", 1000 + i / 20, (i % 20) * 5)
}

/// Position and unit quaternion (x y z w) of pose `i`: a helix (not collinear) turning about z.
fn pose(i: usize) -> ([f64; 3], [f64; 4]) {
    let s = i as f64 * 0.05;
    let half = 0.02 * i as f64 / 2.0;
    ([s.cos(), s.sin(), 0.01 * i as f64], [0.0, 0.0, half.sin(), half.cos()])
}

/// One TUM line for pose `i` with its quaternion scaled by `q_scale` (1 for a unit quaternion).
fn tum_line(stamp: &str, i: usize, q_scale: f64) -> String {
    let (p, q) = pose(i);
    format!(
        "{stamp} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
        p[0],
        p[1],
        p[2],
        q[0] * q_scale,
        q[1] * q_scale,
        q[2] * q_scale,
        q[3] * q_scale
    )
}

/// A TUM file: one header line (line 1), then poses `0..N` on lines 2..=N+1.
fn tum_lines() -> Vec<String> {
    let mut lines = vec!["# timestamp tx ty tz qx qy qz qw".to_string()];
    lines.extend((0..N).map(|i| tum_line(&stamp(i), i, 1.0)));
    lines
}

/// A KITTI file: poses `0..N` on lines 1..=N.
fn kitti_lines() -> Vec<String> {
    (0..N)
        .map(|i| {
            let (p, _) = pose(i);
            let a = 0.02 * i as f64;
            let (s, c) = a.sin_cos();
            format!("{c:.9} {:.9} 0 {:.9} {s:.9} {c:.9} 0 {:.9} 0 0 1 {:.9}", -s, p[0], p[1], p[2])
        })
        .collect()
}

/// A EuRoC file: one header line (line 1), then poses `0..N` on lines 2..=N+1 (w x y z).
fn euroc_lines() -> Vec<String> {
    let mut lines = vec!["#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_w, q_x, q_y, q_z".to_string()];
    lines.extend((0..N).map(|i| {
        let (p, q) = pose(i);
        let ns = 1_403_715_524_000_000_000_i64 + i as i64 * 50_000_000;
        format!("{ns},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}", p[0], p[1], p[2], q[3], q[0], q[1], q[2])
    }));
    lines
}

fn text(lines: &[String]) -> String {
    lines.iter().map(|l| format!("{l}\n")).collect()
}

/// A TUM file with line `line` (1-based) replaced by `replacement`.
fn tum_with(line: usize, replacement: &str) -> String {
    let mut lines = tum_lines();
    lines[line - 1] = replacement.to_string();
    text(&lines)
}

/// What one run of the binary did.
struct Run {
    status: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Run {
    fn of(output: Output) -> Self {
        Self {
            status: output.status.code(),
            stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        }
    }

    fn context(&self) -> String {
        format!("status {:?}\n--- stdout\n{}\n--- stderr\n{}", self.status, self.stdout, self.stderr)
    }

    /// Exit status 2, nothing on stdout, and a `posegauge: error:` message holding every piece of
    /// `needles`.
    fn assert_bad_input(&self, needles: &[&str]) {
        assert_eq!(self.status, Some(2), "{}", self.context());
        assert!(self.stdout.is_empty(), "no summary on bad input\n{}", self.context());
        assert!(self.stderr.starts_with("posegauge: error: "), "{}", self.context());
        for needle in needles {
            assert!(self.stderr.contains(needle), "stderr lacks {needle:?}\n{}", self.context());
        }
    }

    /// A bad-input error located at `file:line:column` (or `file:line` when the reader gives no
    /// column), followed by `reason`.
    fn assert_error_at(&self, file: &Path, line: usize, column: Option<usize>, reason: &str) {
        let location = match column {
            Some(column) => format!("posegauge: error: {}:{line}:{column}: ", file.display()),
            None => format!("posegauge: error: {}:{line}: ", file.display()),
        };
        self.assert_bad_input(&[&location, reason]);
    }

    fn assert_success(&self) {
        assert_eq!(self.status, Some(0), "{}", self.context());
        assert!(self.stderr.is_empty(), "{}", self.context());
    }

    /// The JSON report of a successful `--json -` run (stdout holds nothing else).
    fn report(&self) -> Value {
        self.assert_success();
        common::compare::parse(&self.stdout, &self.context())
    }
}

/// `posegauge eval --ref REF --est EST EXTRA...`.
fn eval(reference: &Path, estimate: &Path, extra: &[&str]) -> Run {
    let output = common::posegauge()
        .arg("eval")
        .arg("--ref")
        .arg(reference)
        .arg("--est")
        .arg(estimate)
        .args(extra)
        .output()
        .expect("run posegauge");
    Run::of(output)
}

/// `posegauge ARGS...`.
fn posegauge(args: &[&str]) -> Run {
    Run::of(common::posegauge().args(args).output().expect("run posegauge"))
}

/// `line` with its 1-based field `column` (fields separated by `sep`) replaced by `token`.
fn with_token(line: &str, sep: char, column: usize, token: &str) -> String {
    let mut fields: Vec<&str> = line.split(sep).collect();
    fields[column - 1] = token;
    fields.join(&sep.to_string())
}

/// A TUM file whose line 7 holds `token` in field `column` is rejected with `reason`, both as the
/// estimate and as the reference.
fn assert_tum_token_rejected(test: &str, column: usize, token: &str, reason: &str) {
    let s = Scratch::new(test);
    let good = s.file("good.txt", &text(&tum_lines()));
    let lines = tum_lines();
    let bad = s.file("bad.txt", &tum_with(7, &with_token(&lines[6], ' ', column, token)));
    eval(&good, &bad, &[]).assert_error_at(&bad, 7, Some(column), reason);
    // The same line in the reference names the reference.
    eval(&bad, &good, &[]).assert_error_at(&bad, 7, Some(column), reason);
}

#[test]
fn a_good_pair_succeeds_and_its_json_on_stdout_parses() {
    let s = Scratch::new("good_pair_json");
    let good = s.file("good.txt", &text(&tum_lines()));
    let report = eval(&good, &good, &["--json", "-"]).report();
    assert_eq!(report["schema"], "posegauge.report/1");
    assert_eq!(report["association"]["matched"], N as u64);
    assert_eq!(report["association"]["unmatched"], 0);
    assert_eq!(report["ape"]["translation_m"]["count"], N as u64);
    assert!(report["ape"]["translation_m"]["rmse"].as_f64().is_some_and(|v| v.abs() < 1e-9), "{report}");
    assert_eq!(report["input"]["estimate"]["quaternion_norm_warnings"], 0);
    // Without --json the summary goes to stdout.
    let run = eval(&good, &good, &[]);
    run.assert_success();
    assert!(run.stdout.contains("APE"), "{}", run.context());
}

#[test]
fn a_nan_or_infinite_position_is_rejected_naming_file_line_and_column() {
    for (column, token) in [(2, "nan"), (3, "inf"), (4, "-inf"), (3, "NaN"), (2, "1e999")] {
        let reason = format!("non-finite number \"{token}\" (expected a finite number)");
        assert_tum_token_rejected(&format!("non_finite_position_{column}"), column, token, &reason);
    }
}

#[test]
fn a_nan_or_infinite_quaternion_component_is_rejected_naming_file_line_and_column() {
    for (column, token) in [(5, "nan"), (6, "inf"), (7, "-inf"), (8, "nan")] {
        let reason = format!("non-finite number \"{token}\" (expected a finite number)");
        assert_tum_token_rejected(&format!("non_finite_quaternion_{column}"), column, token, &reason);
    }
}

#[test]
fn a_nan_or_infinite_stamp_is_rejected_naming_file_line_and_column() {
    for token in ["nan", "inf", "-inf"] {
        let reason = format!("non-finite number \"{token}\" (expected a finite number)");
        assert_tum_token_rejected("non_finite_stamp", 1, token, &reason);
    }
    // EuRoC stamps (integer nanoseconds) too.
    let s = Scratch::new("non_finite_stamp_euroc");
    let good = s.file("good.csv", &text(&euroc_lines()));
    let mut lines = euroc_lines();
    lines[3] = with_token(&lines[3], ',', 1, "nan");
    let bad = s.file("bad.csv", &text(&lines));
    eval(&good, &bad, &[]).assert_error_at(&bad, 4, Some(1), "non-finite number \"nan\"");
}

#[test]
fn a_non_finite_euroc_position_or_quaternion_is_rejected_naming_file_line_and_column() {
    let s = Scratch::new("non_finite_euroc");
    let good = s.file("good.csv", &text(&euroc_lines()));
    for (column, token) in [(3, "nan"), (5, "inf")] {
        let mut lines = euroc_lines();
        lines[9] = with_token(&lines[9], ',', column, token);
        let bad = s.file("bad.csv", &text(&lines));
        eval(&good, &bad, &[]).assert_error_at(&bad, 10, Some(column), &format!("non-finite number \"{token}\""));
    }
}

#[test]
fn a_tum_line_with_seven_columns_is_rejected_saying_found_and_expected() {
    let s = Scratch::new("tum_seven_columns");
    let good = s.file("good.txt", &text(&tum_lines()));
    let lines = tum_lines();
    let short = lines[11].rsplit_once(' ').expect("fields").0.to_string();
    let bad = s.file("bad.txt", &tum_with(12, &short));
    let reason = "found 7 columns, expected 8 (TUM: timestamp tx ty tz qx qy qz qw)";
    eval(&good, &bad, &[]).assert_error_at(&bad, 12, None, reason);
    // On the first data line, with the format given, the same; detected, it fits no format.
    let first = s.file("first.txt", &tum_with(2, &short));
    eval(&good, &first, &["--format", "tum"]).assert_error_at(&first, 2, None, reason);
    eval(&good, &first, &[]).assert_error_at(&first, 2, None, "cannot detect the format: found 7 columns");
}

#[test]
fn a_kitti_line_with_eleven_columns_is_rejected_saying_found_and_expected() {
    let s = Scratch::new("kitti_eleven_columns");
    let good = s.file("good.txt", &text(&kitti_lines()));
    let mut lines = kitti_lines();
    lines[20] = lines[20].rsplit_once(' ').expect("fields").0.to_string();
    let bad = s.file("bad.txt", &text(&lines));
    let reason = "found 11 columns, expected 12 (KITTI: r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz)";
    eval(&good, &bad, &[]).assert_error_at(&bad, 21, None, reason);
    eval(&bad, &good, &["--format", "kitti"]).assert_error_at(&bad, 21, None, reason);
}

#[test]
fn a_euroc_line_with_six_columns_is_rejected_saying_found_and_expected() {
    let s = Scratch::new("euroc_six_columns");
    let good = s.file("good.csv", &text(&euroc_lines()));
    let mut lines = euroc_lines();
    let fields: Vec<&str> = lines[5].split(',').take(6).collect();
    lines[5] = fields.join(",");
    let bad = s.file("bad.csv", &text(&lines));
    let reason = "found 6 columns, expected at least 8 (EuRoC: timestamp[ns], px, py, pz, qw, qx, qy, qz, ...)";
    eval(&good, &bad, &[]).assert_error_at(&bad, 6, None, reason);
}

#[test]
fn an_unparsable_token_is_rejected_naming_file_line_column_and_expectation() {
    let s = Scratch::new("unparsable_token");
    let good = s.file("good.txt", &text(&tum_lines()));
    let lines = tum_lines();
    let bad = s.file("bad.txt", &tum_with(9, &with_token(&lines[8], ' ', 6, "0x1")));
    eval(&good, &bad, &[]).assert_error_at(&bad, 9, Some(6), "unparsable token \"0x1\" (expected a decimal number)");
    let bad = s.file("stamp.txt", &tum_with(3, &with_token(&lines[2], ' ', 1, "1.2.3")));
    eval(&good, &bad, &[]).assert_error_at(
        &bad,
        3,
        Some(1),
        "unparsable token \"1.2.3\" (expected a time in decimal seconds)",
    );
    let bad = s.file("word.txt", &tum_with(4, &with_token(&lines[3], ' ', 3, "abc")));
    eval(&bad, &good, &[]).assert_error_at(&bad, 4, Some(3), "unparsable token \"abc\"");
}

#[test]
fn an_empty_file_is_rejected_as_having_no_poses() {
    let s = Scratch::new("empty_file");
    let good = s.file("good.txt", &text(&tum_lines()));
    let empty = s.file("empty.txt", "");
    let reason = "no poses (the file is empty or holds only comments and blank lines)";
    eval(&good, &empty, &[]).assert_bad_input(&[&format!("posegauge: error: {}: {reason}", empty.display())]);
    eval(&empty, &good, &["--format", "tum"])
        .assert_bad_input(&[&format!("posegauge: error: {}: {reason}", empty.display())]);
}

#[test]
fn a_file_of_only_headers_comments_and_blank_lines_is_rejected_as_having_no_poses() {
    let s = Scratch::new("header_only_file");
    let good = s.file("good.txt", &text(&tum_lines()));
    let header = s.file("header.txt", "# timestamp tx ty tz qx qy qz qw\n\n   \n# end\n");
    let csv = s.file("header.csv", "#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z\n");
    for (file, format) in [(&header, "auto"), (&header, "tum"), (&csv, "euroc"), (&csv, "auto")] {
        eval(&good, file, &["--est-format", format]).assert_bad_input(&[&format!(
            "posegauge: error: {}: no poses (the file is empty or holds only comments and blank lines)",
            file.display()
        )]);
    }
}

#[test]
fn an_all_zero_quaternion_is_rejected_as_a_norm_below_the_minimum() {
    let s = Scratch::new("zero_quaternion");
    let good = s.file("good.txt", &text(&tum_lines()));
    let (p, _) = pose(10);
    let zero = format!("{} {} {} {} 0 0 0 0", stamp(10), p[0], p[1], p[2]);
    let bad = s.file("bad.txt", &tum_with(12, &zero));
    let reason = "quaternion norm 0e0 has no rotation to normalize to (expected a unit quaternion, norm at least 1e-6)";
    eval(&good, &bad, &[]).assert_error_at(&bad, 12, Some(5), reason);
    // Below 1e-6 but not zero is rejected too.
    let tiny = format!("{} {} {} {} 0 0 0 1e-7", stamp(10), p[0], p[1], p[2]);
    let bad = s.file("tiny.txt", &tum_with(12, &tiny));
    eval(&good, &bad, &[]).assert_error_at(&bad, 12, Some(5), "quaternion norm 1e-7 has no rotation");
}

#[test]
fn decreasing_stamps_are_rejected_naming_both_lines_and_sort_accepts_them() {
    let s = Scratch::new("decreasing_stamps");
    let good = s.file("good.txt", &text(&tum_lines()));
    let mut lines = tum_lines();
    // Poses 9 and 10 swapped: line 12 (pose 9, 1000.45 s) is earlier than line 11 (pose 10).
    lines.swap(10, 11);
    let bad = s.file("bad.txt", &text(&lines));
    eval(&good, &bad, &[]).assert_error_at(
        &bad,
        12,
        Some(1),
        "stamp 1000.450000000 s is earlier than stamp 1000.500000000 s on line 11 (expected non-decreasing stamps; --sort sorts the file first)",
    );
    let report = eval(&good, &bad, &["--sort", "--json", "-"]).report();
    assert_eq!(report["input"]["estimate"]["sorted"], true, "{report}");
    assert_eq!(report["association"]["matched"], N as u64, "{report}");
    assert!(report["ape"]["translation_m"]["rmse"].as_f64().is_some_and(|v| v < 1e-6), "{report}");
    eval(&good, &bad, &["--sort"]).assert_success();
}

#[test]
fn equal_consecutive_stamps_are_accepted_and_reported_with_their_lines() {
    let s = Scratch::new("equal_stamps");
    let good = s.file("good.txt", &text(&tum_lines()));
    let mut lines = tum_lines();
    // Pose 20 (line 22) gets the stamp of pose 19 (line 21).
    lines[21] = tum_line(&stamp(19), 20, 1.0);
    let dup = s.file("dup.txt", &text(&lines));
    let report = eval(&good, &dup, &["--json", "-"]).report();
    assert_eq!(report["input"]["estimate"]["duplicate_stamps"], serde_json::json!([[21, 22]]), "{report}");
    assert_eq!(report["input"]["reference"]["duplicate_stamps"], serde_json::json!([]), "{report}");
    // Kept for APE exactly as evo keeps them: every estimate pose is matched.
    assert_eq!(report["association"]["estimate_poses"], N as u64, "{report}");
    let run = eval(&good, &dup, &[]);
    run.assert_success();
    assert!(run.stdout.contains("1 duplicate stamps (first at lines 21 and 22)"), "{}", run.context());
}

#[test]
fn quaternions_off_unit_norm_by_more_than_1e_3_are_accepted_and_counted() {
    let s = Scratch::new("quaternion_norm_warnings");
    let mut ref_lines = tum_lines();
    ref_lines[3] = tum_line(&stamp(2), 2, 1.01);
    let reference = s.file("ref.txt", &text(&ref_lines));
    let mut est_lines = tum_lines();
    est_lines[5] = tum_line(&stamp(4), 4, 0.998);
    est_lines[6] = tum_line(&stamp(5), 5, 1.0012);
    // 5e-4 off: within 1e-3, no warning (real ground truth is off by up to 2e-4).
    est_lines[7] = tum_line(&stamp(6), 6, 1.0005);
    let estimate = s.file("est.txt", &text(&est_lines));
    let report = eval(&reference, &estimate, &["--json", "-"]).report();
    assert_eq!(report["input"]["reference"]["quaternion_norm_warnings"], 1, "{report}");
    assert_eq!(report["input"]["estimate"]["quaternion_norm_warnings"], 2, "{report}");
    let max = report["input"]["reference"]["max_quaternion_norm_error"].as_f64().expect("number");
    assert!((max - 0.01).abs() < 1e-6, "{report}");
    // Normalized before use: the rotation error stays zero.
    let rot = report["ape"]["rotation_deg"]["max"].as_f64().expect("number");
    assert!(rot < 1e-4, "{report}");
}

#[test]
fn a_euroc_stamp_in_decimal_seconds_is_rejected_expecting_integer_nanoseconds() {
    let s = Scratch::new("euroc_decimal_stamp");
    let good = s.file("good.csv", &text(&euroc_lines()));
    let mut lines = euroc_lines();
    lines[1] = with_token(&lines[1], ',', 1, "1403715524.907143168");
    let bad = s.file("bad.csv", &text(&lines));
    eval(&good, &bad, &[]).assert_error_at(
        &bad,
        2,
        Some(1),
        "unparsable token \"1403715524.907143168\" (expected integer nanoseconds)",
    );
}

#[test]
fn a_kitti_times_file_with_a_different_count_is_rejected_naming_both_files_and_counts() {
    let s = Scratch::new("kitti_times_mismatch");
    let poses = s.file("poses.txt", &text(&kitti_lines()));
    let times: String = (0..N - 1).map(|i| format!("{}\n", stamp(i))).collect();
    let times = s.file("times.txt", &times);
    eval(&poses, &poses, &["--kitti-times", times.to_str().expect("utf-8 path")]).assert_bad_input(&[
        &format!("posegauge: error: {}: ", poses.display()),
        &format!("{N} poses in {}", poses.display()),
        &format!("{} times in {}", N - 1, times.display()),
        "expected one time per pose",
    ]);
    // The right count is accepted, and gives stamps (so robustness is computed).
    let times: String = (0..N).map(|i| format!("{}\n", stamp(i))).collect();
    let times = s.file("times.txt", &times);
    let report = eval(&poses, &poses, &["--kitti-times", times.to_str().expect("utf-8 path"), "--json", "-"]).report();
    assert!(report["robustness"].is_object(), "{report}");
}

#[test]
fn a_missing_file_is_rejected_naming_its_path() {
    let s = Scratch::new("missing_file");
    let good = s.file("good.txt", &text(&tum_lines()));
    let missing = s.path("no-such-trajectory.txt");
    eval(&good, &missing, &[])
        .assert_bad_input(&[&format!("posegauge: error: {}: cannot open the file", missing.display())]);
    eval(&missing, &good, &[])
        .assert_bad_input(&[&format!("posegauge: error: {}: cannot open the file", missing.display())]);
}

#[test]
fn a_directory_given_as_a_file_is_rejected_naming_its_path() {
    let s = Scratch::new("directory_as_file");
    let good = s.file("good.txt", &text(&tum_lines()));
    let run = eval(&good, &s.0, &[]);
    run.assert_bad_input(&[&format!("posegauge: error: {}", s.0.display())]);
    assert!(run.stderr.to_lowercase().contains("directory"), "{}", run.context());
}

#[test]
fn a_topic_given_for_a_text_file_is_rejected_naming_the_file() {
    let s = Scratch::new("topic_for_text");
    let good = s.file("good.txt", &text(&tum_lines()));
    eval(&good, &good, &["--est-topic", "/odom"]).assert_bad_input(&[&format!(
        "posegauge: error: {}: a topic (/odom) applies to ROS 2 bags only",
        good.display()
    )]);
}

#[test]
fn a_kitti_reference_with_a_tum_estimate_is_rejected_as_mixed_stamps() {
    let s = Scratch::new("mixed_stamps");
    let kitti = s.file("kitti.txt", &text(&kitti_lines()));
    let tum = s.file("tum.txt", &text(&tum_lines()));
    for (reference, estimate) in [(&kitti, &tum), (&tum, &kitti)] {
        eval(reference, estimate, &[])
            .assert_bad_input(&["one trajectory has stamps and the other has none", "--kitti-times"]);
    }
}

#[test]
fn two_kitti_files_of_different_lengths_are_rejected_saying_both_counts() {
    let s = Scratch::new("kitti_length_mismatch");
    let reference = s.file("ref.txt", &text(&kitti_lines()));
    let estimate = s.file("est.txt", &text(&kitti_lines()[..N - 5]));
    eval(&reference, &estimate, &[]).assert_bad_input(&[&format!(
        "KITTI files pair by line index, but the reference has {N} poses and the estimate {}",
        N - 5
    )]);
}

#[test]
fn an_estimate_entirely_after_the_reference_is_rejected_explaining_the_unmatched_counts() {
    let s = Scratch::new("no_matching_stamps");
    let reference = s.file("ref.txt", &text(&tum_lines()));
    let mut lines = vec!["# shifted by 1000 s".to_string()];
    lines.extend((0..N).map(|i| tum_line(&format!("{}.{:02}", 2000 + i / 20, (i % 20) * 5), i, 1.0)));
    let estimate = s.file("est.txt", &text(&lines));
    eval(&reference, &estimate, &[]).assert_bad_input(&[
        "no estimate pose matched the reference",
        &format!("0 before the reference, {N} after it, 0 in reference gaps"),
        "max-dt 0.01 s",
    ]);
    // The offset that undoes the shift matches them all.
    let report = eval(&reference, &estimate, &["--t-offset", "-1000", "--json", "-"]).report();
    assert_eq!(report["association"]["matched"], N as u64, "{report}");
}

#[test]
fn collinear_positions_with_se3_alignment_are_rejected_as_degenerate_never_nan() {
    let s = Scratch::new("collinear_se3");
    let mut lines = vec!["# a straight line".to_string()];
    lines.extend((0..N).map(|i| format!("{} {} 0 0 0 0 0 1", stamp(i), 0.1 * i as f64)));
    let line = s.file("line.txt", &text(&lines));
    let run = eval(&line, &line, &["--align", "se3"]);
    run.assert_bad_input(&["se3 alignment is degenerate", "collinear", "--align origin or none"]);
    assert!(!run.stderr.to_lowercase().contains("nan"), "{}", run.context());
    // Sim(3) needs non-collinear pairs too.
    let run = eval(&line, &line, &["--align", "sim3"]);
    run.assert_bad_input(&["sim3 alignment is degenerate"]);
    // The suggested alignments work on the same files.
    for align in ["origin", "none"] {
        let report = eval(&line, &line, &["--align", align, "--json", "-"]).report();
        assert!(report["ape"]["translation_m"]["rmse"].as_f64().is_some_and(|v| v < 1e-9), "{report}");
    }
}

#[test]
fn bad_option_values_are_rejected_with_exit_status_2() {
    let s = Scratch::new("bad_option_values");
    let good = s.file("good.txt", &text(&tum_lines()));
    let cases: [(&[&str], &str); 9] = [
        (&["--max-dt", "-1"], "-1"),
        (&["--max-dt=-1"], "expected a number of seconds ≥ 0"),
        (&["--max-dt", "abc"], "expected seconds such as 0.01"),
        (&["--delta", "0"], "invalid RPE delta 0 frames: it must be a positive number"),
        (&["--thresholds", "1:0:0.1"], "expected 0 ≤ START ≤ END and STEP > 0"),
        (&["--thresholds", "0:1"], "expected START:END:STEP"),
        (&["--format", "xml"], "invalid value 'xml' for '--format <FORMAT>'"),
        (&["--knot-spacing", "0"], "expected a knot spacing of at least 0.001 s"),
        (&["--knot-spacing", "0.000000001"], "expected a knot spacing of at least 0.001 s"),
    ];
    for (args, reason) in cases {
        let run = eval(&good, &good, args);
        assert_eq!(run.status, Some(2), "{args:?}\n{}", run.context());
        assert!(run.stdout.is_empty(), "{args:?}\n{}", run.context());
        assert!(run.stderr.contains(reason), "{args:?}: stderr lacks {reason:?}\n{}", run.context());
    }
}

#[test]
fn missing_required_arguments_are_bad_usage_with_exit_status_2() {
    for args in [&["eval", "--ref", "x.txt"][..], &["eval"], &[], &["frobnicate"]] {
        let run = posegauge(args);
        assert_eq!(run.status, Some(2), "{args:?}\n{}", run.context());
    }
}

#[test]
fn a_report_that_cannot_be_written_is_another_failure_with_exit_status_1() {
    let s = Scratch::new("unwritable_report");
    let good = s.file("good.txt", &text(&tum_lines()));
    let target = s.path("no-such-folder").join("report.json");
    let run = eval(&good, &good, &["--json", target.to_str().expect("utf-8 path")]);
    assert_eq!(run.status, Some(1), "{}", run.context());
    assert!(
        run.stderr.contains(&format!("posegauge: error: writing the report to {}", target.display())),
        "{}",
        run.context()
    );
}

#[test]
fn help_exits_0_and_lists_every_option() {
    let run = posegauge(&["eval", "--help"]);
    run.assert_success();
    for option in [
        "--ref",
        "--est",
        "--format",
        "--ref-format",
        "--est-format",
        "--kitti-times",
        "--sort",
        "--ref-topic",
        "--est-topic",
        "--bag-stamps",
        "--associate",
        "--max-dt",
        "--max-gap",
        "--t-offset",
        "--align",
        "--n-to-align",
        "--delta",
        "--delta-unit",
        "--all-pairs",
        "--pairs-from-reference",
        "--thresholds",
        "--spline",
        "--angular-frame",
        "--robustness-align",
        "--knot-spacing",
        "--knot-max-gap",
        "--json",
        "--method",
        "--sequence",
        "--jobs",
        "--help",
    ] {
        assert!(run.stdout.contains(option), "help lacks {option}\n{}", run.context());
    }
    assert!(
        run.stdout.contains(
            "Exit status: 0 success, 2 bad usage or bad input (with several estimates: also when any run failed"
        ),
        "{}",
        run.context()
    );
    let top = posegauge(&["--help"]);
    top.assert_success();
    for command in ["eval", "table", "publish", "listen", "demo", "bench"] {
        assert!(top.stdout.contains(command), "{command}\n{}", top.context());
    }
}
