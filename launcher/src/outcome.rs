//! How a launch ended: why it stopped and how each node fared.

use crate::layout::RunLayout;
use crate::supervisor::{NodeStatus, Supervisor};
use std::path::{Path, PathBuf};

/// Why a launch stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StopReason {
    /// Every source finished (a replay reached its end).
    SourcesFinished,
    /// Every node finished.
    AllNodesFinished,
    DurationElapsed,
    Signal,
    /// A required node failed for good.
    RequiredNodeFailed(String),
    /// `mpf attach`: the pipeline it joined stopped.
    TargetRunEnded,
    /// A node of a lock-stepped run exited: its counters restart from zero and the gate could
    /// never balance again, so the run stops at once, naming it (not the source that would stall).
    LockstepNodeExited {
        node: String,
        exit: String,
    },
    /// Start-up failed (a node exited or never opened its ports).
    StartupFailed(String),
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::SourcesFinished => write!(f, "every source finished"),
            StopReason::AllNodesFinished => write!(f, "every node finished"),
            StopReason::DurationElapsed => write!(f, "the --duration elapsed"),
            StopReason::Signal => write!(f, "interrupted (Ctrl-C or a signal)"),
            StopReason::RequiredNodeFailed(node) => write!(f, "required node `{node}` failed"),
            StopReason::TargetRunEnded => write!(f, "the run it was attached to stopped"),
            StopReason::LockstepNodeExited { node, exit } => write!(
                f,
                "node `{node}` {exit} in a lock-stepped run, which cannot survive a restart (the gate \
                 counts every sample since the start); rerun, or run without bus.lockstep to let it restart"
            ),
            StopReason::StartupFailed(node) => write!(f, "node `{node}` failed during start-up"),
        }
    }
}

/// The result of a launch.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub run_id: String,
    pub run_dir: PathBuf,
    pub reason: StopReason,
    /// Per node: restarts and how it ended.
    pub nodes: Vec<NodeReport>,
}

/// How one node fared.
#[derive(Debug, Clone)]
pub struct NodeReport {
    pub id: String,
    pub required: bool,
    pub restarts: u32,
    pub failed: bool,
    pub last_exit: Option<String>,
    pub log: PathBuf,
}

impl RunOutcome {
    /// The files of the run (or attach) this outcome is of.
    pub fn layout(&self) -> RunLayout {
        RunLayout::new(&self.run_dir)
    }

    /// True unless a required node failed.
    pub fn success(&self) -> bool {
        !self.nodes.iter().any(|n| n.required && n.failed)
            && !matches!(
                self.reason,
                StopReason::RequiredNodeFailed(_)
                    | StopReason::LockstepNodeExited { .. }
                    | StopReason::StartupFailed(_)
            )
    }
}

pub(crate) fn outcome(run_id: &str, run_dir: &Path, reason: StopReason, supervisor: &Supervisor) -> RunOutcome {
    RunOutcome {
        run_id: run_id.to_string(),
        run_dir: run_dir.to_path_buf(),
        reason,
        nodes: supervisor
            .nodes
            .iter()
            .map(|n| NodeReport {
                id: n.id.clone(),
                required: n.policy.required,
                restarts: n.restarts,
                failed: n.status == NodeStatus::Failed,
                last_exit: n.last_exit.map(|e| e.to_string()),
                log: n.paths.log.clone(),
            })
            .collect(),
    }
}

/// The table a person reads: why the run stopped, then each node's restarts, status and last
/// exit, then where the logs are.
impl std::fmt::Display for RunOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "run {} stopped: {}", self.run_id, self.reason)?;
        writeln!(f, "{:<20} {:>8}  {:<10} last exit", "node", "restarts", "status")?;
        for node in &self.nodes {
            let status = match (node.failed, node.required) {
                (true, true) => "FAILED",
                (true, false) => "failed",
                (false, _) => "ok",
            };
            writeln!(
                f,
                "{:<20} {:>8}  {:<10} {}",
                node.id,
                node.restarts,
                status,
                node.last_exit.as_deref().unwrap_or("-")
            )?;
        }
        write!(f, "logs: {}", self.layout().logs_dir().display())
    }
}
