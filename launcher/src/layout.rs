//! The run directory: one type names every file and folder in it.
//!
//! ```text
//! <run root>/<run id>/
//!   run.json            the run record (`mpf attach`, `mpf runs`)
//!   specs/<node>.json   each node's spec; specs/<node>.ready once its ports are open
//!   logs/<node>.log     each node's stdout and stderr
//!   summaries/<node>.md what a node tells the user at exit (`mpf run` prints them)
//!   scores/<node>.json  figures a node leaves for a program (`mpf eval --online`)
//!   losses/<node>.json  what a recorder lost (`mpf run` fails the run when it lost samples)
//!   announcements/      what the launcher prints once the graph is up (a live view's URL)
//!   alerts              lines nodes append while the run goes, forwarded to the console
//!   state/<node>.progress  a node's progress counter, kept across its restarts
//!   <attach id>/        an `mpf attach` into this run: its own specs and logs
//! ```
//!
//! The launcher owns the layout; a node is handed its own paths in its spec
//! ([`node_kit::NodeFiles`]) and derives none of them.

use node_kit::NodeFiles;
use std::path::{Path, PathBuf};

/// The files and folders of one launch (a run, or an attach into one).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunLayout {
    dir: PathBuf,
}

impl RunLayout {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The launch's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn specs_dir(&self) -> PathBuf {
        self.dir.join("specs")
    }

    pub fn logs_dir(&self) -> PathBuf {
        self.dir.join("logs")
    }

    pub fn summaries_dir(&self) -> PathBuf {
        self.dir.join("summaries")
    }

    pub fn scores_dir(&self) -> PathBuf {
        self.dir.join("scores")
    }

    pub fn announcements_dir(&self) -> PathBuf {
        self.dir.join("announcements")
    }

    pub fn losses_dir(&self) -> PathBuf {
        self.dir.join("losses")
    }

    pub fn alerts_file(&self) -> PathBuf {
        self.dir.join("alerts")
    }

    pub fn spec_file(&self, node: &str) -> PathBuf {
        self.specs_dir().join(format!("{node}.json"))
    }

    pub fn ready_file(&self, node: &str) -> PathBuf {
        self.specs_dir().join(format!("{node}.ready"))
    }

    pub fn log_file(&self, node: &str) -> PathBuf {
        self.logs_dir().join(format!("{node}.log"))
    }

    pub fn progress_file(&self, node: &str) -> PathBuf {
        self.dir.join("state").join(format!("{node}.progress"))
    }

    /// The paths a node is handed in its spec.
    pub fn node_files(&self, node: &str) -> NodeFiles {
        let text = |path: PathBuf| path.to_string_lossy().into_owned();
        NodeFiles {
            ready: text(self.ready_file(node)),
            summaries_dir: text(self.summaries_dir()),
            scores_dir: text(self.scores_dir()),
            announcements_dir: text(self.announcements_dir()),
            alerts: text(self.alerts_file()),
            progress: text(self.progress_file(node)),
            losses_dir: text(self.losses_dir()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_node_is_handed_its_own_files_inside_the_run() {
        let layout = RunLayout::new("/tmp/mpf/runs/r1");
        let files = layout.node_files("infer");
        assert_eq!(files.ready, "/tmp/mpf/runs/r1/specs/infer.ready");
        assert_eq!(files.summaries_dir, "/tmp/mpf/runs/r1/summaries");
        assert_eq!(files.scores_dir, "/tmp/mpf/runs/r1/scores");
        assert_eq!(files.progress, "/tmp/mpf/runs/r1/state/infer.progress");
        assert_eq!(layout.log_file("infer"), Path::new("/tmp/mpf/runs/r1/logs/infer.log"));
        assert_eq!(layout.spec_file("infer"), Path::new("/tmp/mpf/runs/r1/specs/infer.json"));
    }
}
