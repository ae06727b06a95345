//! A reader that goes away (`posegauge eval … | head`) ends posegauge quietly, as Unix tools do:
//! no panic, no error line, status 0.

mod common;

use std::fmt::Write as _;

/// A circle of `n` poses at 50 Hz, TUM text; `wobble` moves the estimate off the reference.
fn circle(n: usize, wobble: f64) -> String {
    let mut s = String::new();
    for i in 0..n {
        let t = 1_000.0 + i as f64 * 0.02;
        let a = 0.3 * i as f64 * 0.02;
        let (x, y) = (2.0 * a.cos() + wobble * (7.0 * a).sin(), 2.0 * a.sin());
        let (qz, qw) = ((a / 2.0).sin(), (a / 2.0).cos());
        let _ = writeln!(s, "{t:.6} {x:.6} {y:.6} 0.5 0 0 {qz:.9} {qw:.9}");
    }
    s
}

/// Runs posegauge with stdout on a pipe whose reading end is already closed: every write to
/// stdout fails with EPIPE. Returns the exit status and stderr.
fn run_into_closed_pipe(args: &[&std::ffi::OsStr]) -> (Option<i32>, String) {
    use std::os::fd::{FromRawFd as _, OwnedFd};
    let mut fds = [0; 2];
    // SAFETY: `fds` has room for the two descriptors pipe(2) writes.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe(2) failed");
    // SAFETY: both descriptors were just returned by pipe(2) and are owned by nobody else.
    let (reader, writer) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(reader);
    let out = common::posegauge().args(args).stdout(writer).output().expect("run posegauge");
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn a_closed_pipe_ends_every_output_quietly() {
    let dir = common::Scratch::new("closed-pipe");
    let reference = dir.file("gt.txt", &circle(600, 0.0));
    let runs = dir.path("runs");
    std::fs::create_dir_all(&runs).expect("runs folder");
    for k in 0..3 {
        std::fs::write(runs.join(format!("est{k}.txt")), circle(600, 0.01 * (k + 1) as f64)).expect("estimate");
    }
    let single = runs.join("est0.txt");
    let report = dir.path("report.json");
    let ok = common::posegauge()
        .args(["eval", "--ref"])
        .arg(&reference)
        .arg("--est")
        .arg(&single)
        .arg("--json")
        .arg(&report)
        .output()
        .expect("eval");
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));

    let cases: Vec<(&str, Vec<&std::ffi::OsStr>)> = vec![
        (
            "eval summary",
            vec!["eval".as_ref(), "--ref".as_ref(), reference.as_os_str(), "--est".as_ref(), single.as_os_str()],
        ),
        (
            "eval of a folder, JSON to stdout",
            vec![
                "eval".as_ref(),
                "--ref".as_ref(),
                reference.as_os_str(),
                "--est".as_ref(),
                runs.as_os_str(),
                "--json".as_ref(),
                "-".as_ref(),
            ],
        ),
        (
            "eval of a folder, summary",
            vec!["eval".as_ref(), "--ref".as_ref(), reference.as_os_str(), "--est".as_ref(), runs.as_os_str()],
        ),
        ("table", vec!["table".as_ref(), report.as_os_str()]),
    ];
    for (name, args) in cases {
        let (status, stderr) = run_into_closed_pipe(&args);
        assert_eq!(status, Some(0), "{name}: exit status {status:?}, stderr:\n{stderr}");
        assert!(!stderr.contains("panicked"), "{name} panicked:\n{stderr}");
        assert!(!stderr.contains("error"), "{name} printed an error on a closed pipe:\n{stderr}");
    }
}
