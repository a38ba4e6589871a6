//! What the test crates share, once: a command's output read with its failure shown, scratch
//! directories, a recording's mocap frames, and the real files of other labs that tests read
//! from `../shared/fixtures/` (never copied into the tree).

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `command`, asserts it succeeded (showing its stdout and stderr if not), returns stdout.
pub fn ok(command: &mut Command) -> String {
    let out = command.output().unwrap_or_else(|e| panic!("{command:?} could not start: {e}"));
    assert!(
        out.status.success(),
        "{command:?}:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `command`, asserts it failed (showing its stdout if not), returns stderr.
pub fn refused(command: &mut Command) -> String {
    let out = command.output().unwrap_or_else(|e| panic!("{command:?} could not start: {e}"));
    assert!(!out.status.success(), "{command:?} should fail:\n{}", String::from_utf8_lossy(&out.stdout));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// An empty directory `mpf-<name>-<pid>` under the temporary directory (emptied if a killed
/// run left it).
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mpf-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

/// Every mocap frame of the recording at `path`, in order, whatever its encoding.
pub fn mocap_frames(path: &Path) -> Vec<bus_types::MocapFrame> {
    let recording = recording_io::read_recording(path, |_| true).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    recording
        .messages
        .iter()
        .filter(|m| m.topic_type() == Some(bus_types::TopicType::MocapFrame))
        .map(|m| bus_types::BusJson::from_json(&m.json().expect("a JSON view")).expect("a mocap frame"))
        .collect()
}

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("test-support/ has a parent").to_path_buf()
}

/// Where the shared fixtures are: `../shared/fixtures/` beside the checkout (CI has it), or
/// `MPF_SHARED_FIXTURES`.
pub fn shared_fixtures_dir() -> PathBuf {
    std::env::var_os("MPF_SHARED_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/fixtures"))
}

/// A folder of the shared fixtures (`real-takes`, `ros2`), or `None` after saying on stderr
/// that `test` skipped and why: the folder is others' files, read where they are, and absent
/// from a user's fresh clone. A test that gets `None` returns at once; it never passes as if
/// it had checked.
pub fn shared_fixture_folder(folder: &str, test: &str) -> Option<PathBuf> {
    let dir = shared_fixtures_dir().join(folder);
    if dir.is_dir() {
        return Some(dir);
    }
    eprintln!(
        "SKIPPED {test}: the shared fixtures {} are not here (others' files, read from ../shared/fixtures/ \
         beside the checkout; CI has them; set MPF_SHARED_FIXTURES to their folder)",
        dir.display()
    );
    None
}
