//! Helpers for the multi-process tests: build the binaries once, run `mpf` in an isolated run
//! directory, make small recordings, read MCAP files back. Every child is killed and reaped
//! when its handle drops.

pub mod terminal;

use bus_types::{BusJson, MocapFrame, Pose, TopicType};
use nalgebra::{Isometry3, Vector3};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The workspace root (test-support owns it).
pub use test_support::workspace_root;

/// The directory with `mpf` and the node binaries of this profile, built once per test run.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // target/<profile>/deps/<test-binary> -> target/<profile>
        let exe = std::env::current_exe().expect("test binary path");
        let dir = exe.parent().and_then(Path::parent).expect("target/<profile>").to_path_buf();
        let release = dir.ends_with("release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut build = Command::new(cargo);
        // `--tests` too: it makes cargo resolve features as `cargo test` did (dev-dependencies
        // unified), so the libraries the test run built are reused and only the binaries link.
        // Without it every dependency whose features differ (zenoh's stack among them) is
        // compiled a second time, about six minutes on a 2-core machine.
        build.current_dir(workspace_root()).args(["build", "--workspace", "--bins", "--tests"]);
        without_this_tests_cargo_env(&mut build);
        if release {
            build.arg("--release");
        }
        let status = build.status().expect("cargo build runs");
        assert!(status.success(), "building the node binaries failed");
        dir
    })
}

/// Removes from a command the variables cargo set for this test binary: build scripts that
/// watch them (ring's watches CARGO_MANIFEST_DIR and CARGO_PKG_*) would see them changed and
/// rebuild, with everything above them.
pub fn without_this_tests_cargo_env(command: &mut Command) {
    for (name, _) in std::env::vars_os() {
        let name = name.to_string_lossy();
        let set_for_this_test = ["CARGO_PKG_", "CARGO_MANIFEST_", "CARGO_BIN_", "CARGO_CRATE_"]
            .iter()
            .any(|prefix| name.starts_with(prefix))
            || ["CARGO_PRIMARY_PACKAGE", "CARGO_TARGET_TMPDIR", "CARGO_RUSTC_CURRENT_DIR", "OUT_DIR"]
                .contains(&name.as_ref());
        if set_for_this_test {
            command.env_remove(name.as_ref());
        }
    }
}

/// A scratch directory removed on drop.
pub struct Scratch {
    pub path: PathBuf,
}

impl Scratch {
    pub fn new(name: &str) -> Self {
        // Short: a run's bus directory lives in here, and iceoryx2's event sockets must fit a
        // Unix socket path (107 bytes).
        let short: String = name.chars().take(6).collect();
        let path = std::env::temp_dir().join(format!("mi-{short}-{}-{}", std::process::id(), unique()));
        std::fs::create_dir_all(&path).unwrap();
        Self { path }
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

fn unique() -> u64 {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    COUNTER.fetch_add(1, std::sync::atomic::Ordering::SeqCst)
}

/// A unique run id for a test (ids also name the bus domain).
pub fn run_id(name: &str) -> String {
    let short: String = name.chars().take(6).collect();
    format!("t{}{}{}", short, std::process::id() % 100_000, unique())
}

/// `mpf` with the test's run directory. The shipped pipelines' real-time settings are off
/// (`MPF_REALTIME=off`): SCHED_FIFO debug builds on a 2-CPU test machine would starve the
/// harness; `tests/tests/realtime.rs` turns them on and checks them.
pub fn mpf(run_root: &Path) -> Command {
    let mut command = Command::new(bin_dir().join("mpf"));
    command
        .current_dir(workspace_root())
        .env("MPF_RUN_DIR", run_root)
        .env("MPF_REALTIME", "off")
        .env_remove("RUST_LOG");
    command
}

/// A child process killed and reaped on drop.
pub struct Running {
    pub child: Option<Child>,
}

impl Running {
    pub fn spawn(mut command: Command) -> Self {
        let child = command.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
        Self { child: Some(child) }
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().unwrap().id()
    }

    pub fn signal(&self, signal: i32) {
        // SAFETY: plain syscall on our own unreaped child.
        unsafe {
            libc::kill(self.pid() as i32, signal);
        }
    }

    /// Waits for exit (at most `timeout`), returning its output.
    pub fn wait(mut self, timeout: Duration) -> Output {
        let mut child = self.child.take().unwrap();
        let deadline = Instant::now() + timeout;
        loop {
            if child.try_wait().unwrap().is_some() {
                return child.wait_with_output().unwrap();
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let output = child.wait_with_output().unwrap();
                panic!(
                    "process did not exit within {timeout:?}\nstdout:\n{}\nstderr:\n{}",
                    String::from_utf8_lossy(&output.stdout),
                    String::from_utf8_lossy(&output.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Polls `condition` until it holds or `timeout` passes.
pub fn wait_until(timeout: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if condition() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    condition()
}

/// Writes a recording of `n_frames` mocap frames at `rate_hz`: a hand moving in a straight
/// line towards a fixed object, both tracked.
pub fn write_reach_recording(path: &Path, n_frames: u64, rate_hz: f64) {
    let mut writer = recording_io::RecordingWriter::create(path, recording_io::WriterOptions::default()).unwrap();
    let period_ns = (1e9 / rate_hz) as u64;
    let object = Isometry3::new(Vector3::new(0.5, 0.3, 0.0), Vector3::new(0.0, 0.0, 0.7));
    for i in 0..n_frames {
        let s = i as f64 / n_frames.max(1) as f64;
        let hand = Isometry3::new(
            Vector3::new(0.1 + 0.35 * s, 0.1 + 0.2 * s, 0.2 - 0.1 * s),
            Vector3::new(0.1 * s, 0.2, 0.3 * s),
        );
        let capture = 1_700_000_000_000_000_000 + i * period_ns;
        let bodies = [(1, "hand", Pose::from_isometry(&hand)), (2, "object", Pose::from_isometry(&object))];
        let frame = MocapFrame { frame_number: 1000 + i, ..MocapFrame::of_bodies(i, capture, &bodies) };
        writer.write_sample("rig.mocap", TopicType::MocapFrame, &frame.to_json(), capture).unwrap();
        if i % 240 == 239 {
            writer.flush().unwrap();
        }
    }
    writer.finish().unwrap();
}

/// Every message of a recording with the given MCAP topic (one of our JSON channels), as JSON.
pub fn messages_on(recording: &recording_io::Recording, topic: &str) -> Vec<serde_json::Value> {
    recording.messages.iter().filter(|m| m.topic == topic).map(|m| m.json().unwrap()).collect()
}

/// How many messages a recording holds on an MCAP topic (any encoding: the Foxglove views are
/// protobuf).
pub fn count_on(recording: &recording_io::Recording, topic: &str) -> usize {
    recording.messages.iter().filter(|m| m.topic == topic).count()
}

/// A pipeline file written for a test.
pub fn write_pipeline(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Process ids of live processes whose command line contains `needle`.
pub fn processes_with(needle: &str) -> Vec<u32> {
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else { continue };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        let stat = std::fs::read_to_string(entry.path().join("stat")).unwrap_or_default();
        let zombie = stat.rsplit_once(')').and_then(|(_, r)| r.split_whitespace().next()) == Some("Z");
        if cmdline.contains(needle) && !zombie {
            pids.push(pid);
        }
    }
    pids
}

/// Runs `tests/python/check_mcap.py` on a file; fails with set-up advice if Python lacks the
/// packages (`pip install -r tests/python/requirements.txt`).
pub fn python_check(file: &std::path::Path, args: &[&str]) {
    let script = workspace_root().join("tests/python/check_mcap.py");
    let out = std::process::Command::new("python3").arg(&script).arg(file).args(args).output().expect("python3 runs");
    assert!(
        out.status.success(),
        "python check failed (install its packages with `python3 -m pip install -r tests/python/requirements.txt`):\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
