//! Helpers shared by the benchmarks: child-process timing and peak memory.
#![allow(dead_code)]

use std::process::{Child, Command, Stdio};
use std::time::Instant;

/// Wall time (s) and peak resident memory (MiB) of a finished child, from `wait4`.
pub fn wait_measured(child: Child, start: Instant) -> Option<(f64, f64)> {
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: `rusage` is plain data that wait4 fills; `pid` is our own child, not yet reaped
    // (std's Child does not reap on drop).
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let wall = start.elapsed().as_secs_f64();
    if rc != pid || !libc::WIFEXITED(status) || libc::WEXITSTATUS(status) != 0 {
        eprintln!("child {pid} failed (status {status})");
        return None;
    }
    Some((wall, usage.ru_maxrss as f64 / 1024.0))
}

/// Runs `cmd` to completion: wall time (s) and peak resident memory (MiB).
pub fn measure(cmd: &mut Command) -> Option<(f64, f64)> {
    let start = Instant::now();
    let child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().ok()?;
    wait_measured(child, start)
}
