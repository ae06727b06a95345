//! Real processes in isolated iceoryx2 domains, for the tests that start `posegauge` processes
//! and check what they leave behind (faults, the bridge).
//!
//! A [`Domain`] is a scratch folder holding `config/iceoryx2.toml` (the project-local config file
//! iceoryx2 0.10 reads first) with a prefix unique to the test, so every file iceoryx2 creates for
//! the processes started in it (in `/dev/shm` and `/tmp/iceoryx2`) starts with that prefix, and
//! `Node::list` on that config sees only their nodes: "no stale resources" can be checked exactly,
//! and two domains are two hosts as far as iceoryx2 can tell. A [`Proc`] is killed (and reaped)
//! if the test ends before it does. Each domain's files are removed when it is dropped.

use super::{Scratch, posegauge, wait_or_kill};
use iceoryx2::node::NodeView as _;
use iceoryx2::prelude::*;
use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A child process that is killed (and reaped) if the test ends before it does.
pub struct Proc {
    pub child: Child,
    pub what: String,
    pub stderr: PathBuf,
    pub reaped: bool,
}

impl Proc {
    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    pub fn signal(&self, signal: i32) {
        // SAFETY: `kill` has no memory-safety preconditions; the pid is our own unreaped child.
        let rc = unsafe { libc::kill(self.pid(), signal) };
        assert_eq!(rc, 0, "kill({}, {signal}) failed", self.what);
    }

    /// Waits at most `limit`; `None` when the hang guard had to kill the process.
    pub fn wait(&mut self, limit: Duration) -> Option<ExitStatus> {
        let status = wait_or_kill(&mut self.child, limit);
        self.reaped = true;
        status
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Waits (at most `limit`) while sampling `VmHWM`; returns the exit code (`None`: killed by the
    /// guard or a signal), the peak RSS from `wait4` and the `VmHWM` samples, KiB.
    pub fn wait_measured(&mut self, limit: Duration) -> (Option<i32>, u64, Vec<u64>) {
        let start = Instant::now();
        let pid = self.pid();
        let mut samples = Vec::new();
        loop {
            let mut status = 0;
            // SAFETY: `rusage` is plain data that wait4 fills; `pid` is our own unreaped child.
            let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
            let rc = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
            if rc == pid {
                self.reaped = true;
                let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
                return (code, usage.ru_maxrss as u64, samples);
            }
            if let Some(hwm) = vm_hwm_kib(pid) {
                samples.push(hwm);
            }
            if start.elapsed() > limit {
                let _ = self.child.kill();
                let _ = self.child.wait();
                self.reaped = true;
                return (None, 0, samples);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if !self.reaped && matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

pub fn vm_hwm_kib(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// A scratch folder whose `config/iceoryx2.toml` gives every process started in it an iceoryx2
/// prefix of its own (see the module documentation).
pub struct Domain {
    pub scratch: Scratch,
    pub prefix: String,
    pub config: Config,
}

impl Domain {
    pub fn new(name: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let scratch = Scratch::new(&format!("domain-{name}"));
        let prefix = format!("pgd{}x{}_", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
        std::fs::create_dir_all(scratch.path("config")).expect("config folder");
        std::fs::write(scratch.path("config/iceoryx2.toml"), format!("[global]\nprefix = \"{prefix}\"\n"))
            .expect("iceoryx2 config");
        let mut config = Config::default();
        config.global.prefix = FileName::new(prefix.as_bytes()).expect("prefix is a file name");
        Self { scratch, prefix, config }
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.scratch.path(file)
    }

    /// Starts `posegauge ARGS` in the domain, stdout discarded, stderr to `<name>.stderr`.
    pub fn start(&self, name: &str, args: &[&str]) -> Proc {
        let stderr = self.path(&format!("{name}.stderr"));
        let file = std::fs::File::create(&stderr).expect("stderr file");
        let child = posegauge()
            .current_dir(&self.scratch.0)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::from(file))
            .spawn()
            .expect("start posegauge");
        Proc { child, what: name.to_string(), stderr, reaped: false }
    }

    /// `posegauge listen --topic TOPIC --json <name>.json EXTRA`; returns the process and the
    /// report path.
    pub fn listen(&self, topic: &str, name: &str, extra: &[&str]) -> (Proc, PathBuf) {
        let json = self.path(&format!("{name}.json"));
        let json_arg = json.display().to_string();
        let mut args = vec!["listen", "--topic", topic, "--quiet", "--json", &json_arg];
        args.extend_from_slice(extra);
        (self.start(name, &args), json)
    }

    /// `posegauge publish --topic TOPIC ARGS`.
    pub fn publish(&self, topic: &str, name: &str, extra: &[&str]) -> Proc {
        let mut args = vec!["publish", "--topic", topic];
        args.extend_from_slice(extra);
        self.start(name, &args)
    }

    /// A node of this test process in the domain (no signal handling: the test harness owns them).
    pub fn node(&self, name: &str) -> Node<ipc::Service> {
        NodeBuilder::new()
            .name(&NodeName::new(name).expect("node name"))
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .expect("test node")
    }

    /// Every node of the domain: "state id pid".
    pub fn nodes(&self) -> Vec<String> {
        let mut out = Vec::new();
        let listed = Node::<ipc::Service>::list(&self.config, |state| {
            let (kind, id) = match &state {
                NodeState::Alive(v) => ("alive", *v.id()),
                NodeState::Dead(v) => ("dead", *v.id()),
                NodeState::Inaccessible(id) => ("inaccessible", *id),
                NodeState::Undefined(id) => ("undefined", *id),
            };
            let pid = id.pid::<ipc::Service>().map_or(-1, |p| p.value());
            out.push(format!("{kind} node {id} of pid {pid}"));
            CallbackProgression::Continue
        });
        if let Err(e) = listed {
            out.push(format!("Node::list failed: {e:?}"));
        }
        out
    }

    /// Nodes of the domain that belong to process `pid`.
    pub fn nodes_of(&self, pid: i32) -> Vec<String> {
        self.nodes().into_iter().filter(|n| n.ends_with(&format!(" of pid {pid}"))).collect()
    }

    /// Every file of the domain in `/dev/shm` and under `/tmp/iceoryx2` with its mode, the
    /// global management segment included.
    pub fn files(&self) -> Vec<(PathBuf, u32)> {
        fn walk(dir: &Path, prefix: &str, out: &mut Vec<(PathBuf, u32)>) {
            let Ok(entries) = std::fs::read_dir(dir) else { return };
            for entry in entries.flatten() {
                let path = entry.path();
                let Ok(meta) = std::fs::symlink_metadata(&path) else { continue };
                if meta.is_dir() {
                    walk(&path, prefix, out);
                } else if entry.file_name().to_string_lossy().starts_with(prefix) {
                    out.push((path, meta.permissions().mode() & 0o7777));
                }
            }
        }
        let mut out = Vec::new();
        walk(Path::new("/dev/shm"), &self.prefix, &mut out);
        walk(&iceoryx2_root(), &self.prefix, &mut out);
        out.sort();
        out
    }

    /// Files of the domain that a clean shutdown must have removed.
    pub fn leftovers(&self) -> Vec<String> {
        self.files()
            .into_iter()
            .filter(|(p, _)| !p.to_string_lossy().ends_with(".global_mgmt"))
            .map(|(p, mode)| format!("{} ({mode:o})", p.display()))
            .collect()
    }

    /// No node and no file of the domain is left.
    pub fn assert_clean(&self, when: &str) {
        let nodes = self.nodes();
        let files = self.leftovers();
        assert!(
            nodes.is_empty() && files.is_empty(),
            "{when}: stale iceoryx2 resources left behind:\n  nodes: {nodes:#?}\n  files: {files:#?}"
        );
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        // Remove what the test left (dead nodes of killed processes, the node counter), so that
        // the machine does not collect one domain per test run.
        let mut dead = Vec::new();
        let mut alive = false;
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            match state {
                NodeState::Dead(view) => dead.push(view),
                NodeState::Alive(_) => alive = true,
                _ => {}
            }
            CallbackProgression::Continue
        });
        for view in dead {
            let _ = view.try_remove_stale_resources();
        }
        if !alive {
            for (path, _) in self.files() {
                let _ = std::fs::remove_file(path);
            }
        }
    }
}

pub fn iceoryx2_root() -> PathBuf {
    PathBuf::from(Config::default().global.root_path().to_string())
}
