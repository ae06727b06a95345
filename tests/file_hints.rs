//! Common file mistakes get the fix in the message: files written here with the mistake, run
//! through the real binary (`info` and `eval`). Errors keep their `file:line:column:` form and
//! exit 2; a readable file with a likely mistake is read as written, with a hint.

mod common;

use common::{Scratch, posegauge};
use serde_json::Value;
use std::path::Path;
use std::process::Output;

/// Poses of a small helix (not collinear, so every alignment works).
const N: usize = 40;

/// Position and quaternion (x y z w) of pose `i`.
fn pose(i: usize) -> ([f64; 3], [f64; 4]) {
    let s = i as f64 * 0.05;
    let half = 0.01 * i as f64;
    ([s.cos(), s.sin(), 0.01 * i as f64], [0.0, 0.0, half.sin(), half.cos()])
}

/// `N` lines, each `stamp(i)` and the pose joined by `sep`.
fn lines(stamp: impl Fn(usize) -> String, sep: &str) -> String {
    (0..N)
        .map(|i| {
            let (t, q) = pose(i);
            let fields = [stamp(i), t[0].to_string(), t[1].to_string(), t[2].to_string()]
                .into_iter()
                .chain(q.iter().map(f64::to_string))
                .collect::<Vec<_>>();
            fields.join(sep) + "\n"
        })
        .collect()
}

/// Seconds stamps at 20 Hz from 1403715524 s.
fn seconds(i: usize) -> String {
    format!("{}.{:02}", 1_403_715_524 + i / 20, (i % 20) * 5)
}

fn run(args: &[&str]) -> Output {
    posegauge().args(args).output().expect("run posegauge")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn info_json(path: &Path) -> Value {
    let o = run(&["info", "--json", path.to_str().expect("utf-8 path")]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("info JSON")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn nanosecond_stamps_in_a_tum_file_are_an_error_naming_the_unit_and_the_fix() {
    let dir = Scratch::new("hints_ns_tum");
    let ns = dir.file("ns.txt", &lines(|i| (1_403_715_524_000_000_000u64 + i as u64 * 50_000_000).to_string(), " "));
    let good = dir.file("good.txt", &lines(seconds, " "));
    let expected = format!(
        "posegauge: error: {}:1:1: stamp \"1403715524000000000\" out of range for seconds (expected at most ±4611686018.427387904 s = 2^62 ns, the bound on every input stamp): it looks like nanoseconds since the Unix epoch (1403715524.000 s, 2014-06-25); TUM stamps are seconds: divide them by 1e9",
        ns.display()
    );
    for o in [run(&["info", s(&ns)]), run(&["eval", "--ref", s(&good), "--est", s(&ns)])] {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(&expected), "{}", stderr(&o));
    }
    // Milliseconds since the epoch: the same error, for milliseconds.
    let ms = dir.file("ms.txt", &lines(|i| (1_403_715_524_000u64 + i as u64 * 50).to_string(), "\t"));
    let o = run(&["info", s(&ms)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("it looks like milliseconds since the Unix epoch (1403715524.000 s, 2014-06-25); TUM stamps are seconds: divide them by 1e3"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn stamps_in_range_that_look_like_milliseconds_are_read_as_written_with_a_hint() {
    let dir = Scratch::new("hints_ms_tum");
    // Milliseconds from the start at 20 Hz: 0, 50, 100, … "seconds".
    let ms = dir.file("ms.txt", &lines(|i| (i * 50).to_string(), " "));
    let info = info_json(&ms);
    let file = &info["files"][0];
    assert_eq!(file["stamps"]["duration_s"], 1950.0, "the numbers are the file's");
    assert_eq!(file["hints"][0]["code"], "stamps_look_like_milliseconds");
    let message = file["hints"][0]["message"].as_str().expect("message");
    assert_eq!(
        message,
        "stamps look like milliseconds: the median interval between poses is 50 s (0.02 Hz) read as seconds, 50 ms (20 Hz) if they are milliseconds; TUM stamps are seconds: divide them by 1e3 (posegauge uses the stamps as written)"
    );
    let o = run(&["info", s(&ms)]);
    assert_eq!(o.status.code(), Some(0));
    assert!(stdout(&o).contains(&format!("hint         [stamps_look_like_milliseconds] {message}")), "{}", stdout(&o));
}

#[test]
fn a_comma_separated_tum_file_is_read_as_tum_and_says_so() {
    let dir = Scratch::new("hints_comma_tum");
    let commas = dir.file("commas.txt", &format!("# t,x,y,z,qx,qy,qz,qw\n{}", lines(seconds, ",")));
    let spaces = dir.file("spaces.txt", &lines(seconds, " "));
    let info = info_json(&commas);
    let file = &info["files"][0];
    assert_eq!(file["format"], "tum");
    assert_eq!(file["poses"], N);
    let reason = "line 2 has 8 comma-separated columns and a decimal stamp \"1403715524.00\", as do the lines after it (EuRoC stamps are integer nanoseconds)";
    assert_eq!(file["format_reason"], format!("detected: {reason}"));
    assert_eq!(file["hints"][0]["code"], "format_detected");
    assert_eq!(
        file["hints"][0]["message"],
        format!(
            "read as TUM with commas as the delimiter (timestamp tx ty tz qx qy qz qw, stamps in seconds, quaternion x y z w): {reason}; TUM files are space-separated, and evo reads only those"
        )
    );
    // The same poses as the space-separated file: eval of one against the other is exact.
    let o = run(&["eval", "--ref", s(&spaces), "--est", s(&commas), "--json", "-"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let report: Value = common::compare::parse(&String::from_utf8_lossy(&o.stdout), "eval report");
    assert_eq!(report["association"]["matched"], N);
    assert!(report["ape"]["translation_m"]["max"].as_f64().expect("ape max") < 1e-9);
}

#[test]
fn a_header_without_a_hash_is_an_error_that_says_to_add_one() {
    let dir = Scratch::new("hints_header");
    let header = dir.file("header.txt", &format!("timestamp tx ty tz qx qy qz qw\n{}", lines(seconds, " ")));
    let good = dir.file("good.txt", &lines(seconds, " "));
    let expected = format!(
        "posegauge: error: {}:1: line looks like a header without a leading \"#\" (\"timestamp tx ty tz qx qy qz qw\"): add \"#\" at its start to make it a comment",
        header.display()
    );
    for o in [
        run(&["info", s(&header)]),
        run(&["eval", "--ref", s(&header), "--est", s(&good)]),
        run(&["eval", "--ref", s(&good), "--est", s(&header), "--format", "tum"]),
    ] {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(&expected), "{}", stderr(&o));
    }
    // A EuRoC header without '#', too.
    let csv = dir.file("header.csv", "timestamp,px,py,pz,qw,qx,qy,qz\n1403715524000000000,0,0,0,1,0,0,0\n");
    let o = run(&["info", s(&csv)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o)
            .contains(":1: line looks like a header without a leading \"#\" (\"timestamp,px,py,pz,qw,qx,qy,qz\")"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_euroc_file_with_decimal_second_stamps_is_an_error_naming_the_unit() {
    let dir = Scratch::new("hints_euroc_seconds");
    let tail = ",0,0,0,1,0,0,0,0,0,0,0,0,0,0,0,0";
    let csv = dir.file("sec.csv", &format!("#timestamp [ns],...\n1403715524.907143{tail}\n1403715524.957143{tail}\n"));
    let o = run(&["info", s(&csv)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains(&format!(
            "{}:2:1: unparsable token \"1403715524.907143\" (expected integer nanoseconds): it looks like decimal seconds; EuRoC stamps are integer nanoseconds, so multiply them by 1e9 (or pass --format tum if it is a TUM file with commas, 8 columns)",
            csv.display()
        )),
        "{}",
        stderr(&o)
    );
}
