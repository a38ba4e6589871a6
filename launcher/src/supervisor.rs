//! Node processes: spawn, reap, restart with back-off, ordered shutdown with drain.

use anyhow::{bail, Context};
use pipeline_spec::{RestartPolicy, RestartWhen};
use std::fs::OpenOptions;
use std::io::Write;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How a node process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitKind {
    Success,
    Code(i32),
    Signal(i32),
}

impl ExitKind {
    fn from_status(status: std::process::ExitStatus) -> Self {
        match (status.code(), status.signal()) {
            (Some(0), _) => ExitKind::Success,
            (Some(code), _) => ExitKind::Code(code),
            (None, Some(signal)) => ExitKind::Signal(signal),
            (None, None) => ExitKind::Code(-1),
        }
    }
}

impl core::fmt::Display for ExitKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ExitKind::Success => write!(f, "exited cleanly"),
            ExitKind::Code(code) => write!(f, "exited with status {code}"),
            ExitKind::Signal(9) => write!(f, "was killed (SIGKILL)"),
            ExitKind::Signal(signal) => write!(f, "was killed by signal {signal}"),
        }
    }
}

/// What to do after a node exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    Restart {
        after: Duration,
    },
    /// Done for good, successfully.
    Finished,
    /// Done for good, failed.
    Failed,
}

/// Longest wait between restarts.
pub const MAX_BACKOFF: Duration = Duration::from_secs(10);

/// How long a recorder may take to close its file after a repeated stop request.
pub const RECORDER_BOUND: Duration = Duration::from_secs(5);

/// The restart policy as a pure function: `restarts` is how many restarts happened within the
/// policy's window (see [`ManagedNode::restarts_in_window`]).
pub fn decide(policy: &RestartPolicy, exit: ExitKind, restarts: u32) -> Decision {
    let can_restart = restarts < policy.max_restarts;
    let backoff = Duration::from_millis(policy.backoff_ms.saturating_mul(1u64 << restarts.min(20))).min(MAX_BACKOFF);
    match (policy.when, exit) {
        (RestartWhen::Always, _) if can_restart => Decision::Restart { after: backoff },
        (_, ExitKind::Success) => Decision::Finished,
        (RestartWhen::OnFailure, _) if can_restart => Decision::Restart { after: backoff },
        _ => Decision::Failed,
    }
}

/// Where a managed node stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeStatus {
    NotStarted,
    Running,
    RestartPending,
    Finished,
    Failed,
}

/// One node process under supervision.
pub struct ManagedNode {
    pub id: String,
    pub binary: PathBuf,
    pub paths: NodePaths,
    pub policy: NodePolicy,
    pub status: NodeStatus,
    pub restarts: u32,
    pub last_exit: Option<ExitKind>,
    child: Option<Child>,
    restart_at: Option<Instant>,
    starts: u32,
    /// When each restart happened (pruned to the policy's window).
    restart_times: std::collections::VecDeque<Instant>,
}

/// The files of one node's launch: its spec, its log and the ready file it writes.
#[derive(Debug, Clone)]
pub struct NodePaths {
    pub spec: PathBuf,
    pub log: PathBuf,
    pub ready: PathBuf,
}

/// How the supervisor treats one node: restarts, whether the run needs it, its stop order.
#[derive(Debug, Clone)]
pub struct NodePolicy {
    pub restart: RestartPolicy,
    pub required: bool,
    pub is_source: bool,
    /// Records every topic (a logger): stopped last, and spared a repeated stop request.
    pub is_recorder: bool,
    /// CPU set and scheduling applied before exec.
    pub realtime: pipeline_spec::Realtime,
    /// How long it may drain after SIGTERM.
    pub grace: Duration,
}

impl ManagedNode {
    pub fn new(id: String, binary: PathBuf, paths: NodePaths, policy: NodePolicy) -> Self {
        Self {
            id,
            binary,
            paths,
            policy,
            status: NodeStatus::NotStarted,
            restarts: 0,
            last_exit: None,
            child: None,
            restart_at: None,
            starts: 0,
            restart_times: std::collections::VecDeque::new(),
        }
    }

    /// Restarts within the policy's window before `now` (older ones no longer count).
    pub fn restarts_in_window(&mut self, now: Instant) -> u32 {
        let window = Duration::from_secs(self.policy.restart.window_s);
        self.restart_times.retain(|t| now.duration_since(*t) < window);
        self.restart_times.len() as u32
    }

    /// SIGKILL and reap it, if it runs; it counts as failed.
    fn kill(&mut self) {
        if self.child.is_some() {
            self.signal(libc::SIGKILL);
            if let Some(child) = self.child.as_mut() {
                let _ = child.wait();
            }
            self.child = None;
            self.status = NodeStatus::Failed;
            self.last_exit = Some(ExitKind::Signal(libc::SIGKILL));
        }
    }

    /// The process id while running.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|c| c.id())
    }

    fn spawn(&mut self) -> anyhow::Result<()> {
        self.starts += 1;
        let _ = std::fs::remove_file(&self.paths.ready);
        let mut log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.paths.log)
            .with_context(|| format!("cannot open log {}", self.paths.log.display()))?;
        writeln!(log, "--- mpf: start #{} of node `{}` ---", self.starts, self.id)?;
        let stderr = log.try_clone()?;
        let parent = std::process::id() as libc::pid_t;
        let mut command = Command::new(&self.binary);
        command.arg("--spec").arg(&self.paths.spec).stdin(Stdio::null()).stdout(log).stderr(stderr);
        // Which start of the node this is: a restarted recorder keeps what its earlier start wrote.
        command.env(node_kit::START_ENV, self.starts.to_string());
        let realtime = crate::realtime::plan(&self.policy.realtime)
            .with_context(|| format!("cannot prepare the realtime settings of node `{}`", self.id))?;
        let child_plan = realtime.as_ref().map(|(plan, _)| *plan);
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            command.pre_exec(move || {
                // Own process group: a terminal's Ctrl-C reaches the launcher only, which then
                // stops the nodes in graph order. Either failing is a node that could outlive
                // or escape its launcher: it does not start (spawn reports the error).
                if libc::setpgid(0, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // No node outlives the launcher: SIGTERM (drain and exit) when it dies.
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() != parent {
                    libc::_exit(1);
                }
                if let Some(plan) = &child_plan {
                    plan.apply();
                }
                Ok(())
            });
        }
        let child =
            command.spawn().with_context(|| format!("cannot start node `{}` ({})", self.id, self.binary.display()))?;
        tracing::debug!(node = %self.id, pid = child.id(), "spawned");
        if let Some((_, report)) = realtime {
            report.log(&self.id, child.id());
        }
        self.child = Some(child);
        self.status = NodeStatus::Running;
        self.restart_at = None;
        Ok(())
    }

    fn is_ready(&self) -> bool {
        self.paths.ready.exists()
    }

    /// The last lines the node wrote in its current (or last) start.
    pub fn log_tail(&self, lines: usize) -> Vec<String> {
        let text = std::fs::read_to_string(&self.paths.log).unwrap_or_default();
        let since_start = text
            .rsplit_once("--- mpf: start #")
            .map(|(_, rest)| rest.split_once('\n').map(|(_, r)| r).unwrap_or(""))
            .unwrap_or(&text);
        let all: Vec<&str> = since_start.lines().collect();
        all[all.len().saturating_sub(lines)..].iter().map(|s| s.to_string()).collect()
    }

    fn signal(&self, signal: libc::c_int) {
        if let Some(pid) = self.pid() {
            // SAFETY: plain syscall on a child we have not reaped yet (the pid is still ours).
            unsafe {
                libc::kill(pid as libc::pid_t, signal);
            }
        }
    }

    fn try_reap(&mut self) -> Option<ExitKind> {
        let child = self.child.as_mut()?;
        match child.try_wait() {
            Ok(Some(status)) => {
                self.child = None;
                let exit = ExitKind::from_status(status);
                self.last_exit = Some(exit);
                Some(exit)
            }
            Ok(None) => None,
            Err(_) => None,
        }
    }
}

/// Something the supervision loop should tell the user about.
#[derive(Debug, Clone, PartialEq)]
pub enum SupervisorEvent {
    Exited { node: String, exit: ExitKind, decision: Decision, log_tail: Vec<String> },
    Restarted { node: String, pid: u32, restarts: u32 },
}

/// Every node of one launch, in graph order (sources first).
pub struct Supervisor {
    pub nodes: Vec<ManagedNode>,
    /// A lock-stepped run: a node that exits breaks the gate (see `StopReason::LockstepNodeExited`).
    pub lockstep: bool,
}

impl Supervisor {
    /// Starts the nodes sinks-first, each only after the ones it feeds are listening.
    pub fn start_all(&mut self, ready_timeout: Duration) -> anyhow::Result<()> {
        for index in (0..self.nodes.len()).rev() {
            let node = &mut self.nodes[index];
            node.spawn()?;
            let deadline = Instant::now() + ready_timeout;
            loop {
                if node.is_ready() {
                    tracing::info!(node = %node.id, pid = node.pid().unwrap_or(0), "node started");
                    break;
                }
                if let Some(exit) = node.try_reap() {
                    node.status = NodeStatus::Failed;
                    bail!(
                        "node `{}` {exit} during start-up; its last lines ({}):\n{}",
                        node.id,
                        node.paths.log.display(),
                        node.log_tail(15).join("\n")
                    );
                }
                if Instant::now() > deadline {
                    node.status = NodeStatus::Failed;
                    bail!(
                        "node `{}` did not open its ports within {:?}; see {}",
                        node.id,
                        ready_timeout,
                        node.paths.log.display()
                    );
                }
                if crate::signals::stop_requests() > 0 {
                    bail!("interrupted during start-up");
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        Ok(())
    }

    /// Reaps exited nodes and restarts those whose back-off elapsed.
    pub fn poll(&mut self) -> Vec<SupervisorEvent> {
        let mut events = Vec::new();
        for node in &mut self.nodes {
            if node.status == NodeStatus::Running {
                if let Some(exit) = node.try_reap() {
                    let recent = node.restarts_in_window(Instant::now());
                    let decision = decide(&node.policy.restart, exit, recent);
                    let log_tail = if exit == ExitKind::Success { Vec::new() } else { node.log_tail(10) };
                    match decision {
                        Decision::Restart { after } => {
                            node.status = NodeStatus::RestartPending;
                            node.restart_at = Some(Instant::now() + after);
                        }
                        Decision::Finished => node.status = NodeStatus::Finished,
                        Decision::Failed => node.status = NodeStatus::Failed,
                    }
                    events.push(SupervisorEvent::Exited { node: node.id.clone(), exit, decision, log_tail });
                }
            }
            if node.status == NodeStatus::RestartPending && node.restart_at.is_some_and(|t| Instant::now() >= t) {
                node.restarts += 1;
                node.restart_times.push_back(Instant::now());
                match node.spawn() {
                    Ok(()) => events.push(SupervisorEvent::Restarted {
                        node: node.id.clone(),
                        pid: node.pid().unwrap_or(0),
                        restarts: node.restarts,
                    }),
                    Err(e) => {
                        tracing::error!("{}", node_kit::error_chain(&e));
                        node.status = NodeStatus::Failed;
                    }
                }
            }
        }
        events
    }

    /// Stops every node in graph order: SIGTERM, wait for it to drain and exit (up to its
    /// grace period), SIGKILL if it does not; then the next. A further stop request makes it
    /// kill everything at once.
    pub fn shutdown(&mut self) {
        for node in &mut self.nodes {
            if node.status == NodeStatus::RestartPending {
                node.status = NodeStatus::Finished;
            }
        }
        let escalate_at = crate::signals::stop_requests() + 1;
        for index in 0..self.nodes.len() {
            if crate::signals::stop_requests() >= escalate_at.max(2) {
                self.escalate(escalate_at.max(2) + 1);
                return;
            }
            let node = &mut self.nodes[index];
            if node.child.is_none() {
                continue;
            }
            node.signal(libc::SIGTERM);
            let deadline = Instant::now() + node.policy.grace;
            loop {
                if let Some(exit) = node.try_reap() {
                    tracing::info!(node = %node.id, "stopped ({exit})");
                    if node.status == NodeStatus::Running {
                        // Dying of the SIGTERM it was sent (a node still starting, before its
                        // handler is in place) is the stop it was asked for, not a failure.
                        let stopped = matches!(exit, ExitKind::Success | ExitKind::Signal(libc::SIGTERM));
                        node.status = if stopped { NodeStatus::Finished } else { NodeStatus::Failed };
                    }
                    break;
                }
                if Instant::now() > deadline {
                    tracing::warn!(node = %node.id, "did not stop within {:?}; killing it", node.policy.grace);
                    node.signal(libc::SIGKILL);
                    if let Some(child) = node.child.as_mut() {
                        let _ = child.wait();
                    }
                    node.child = None;
                    node.last_exit = Some(ExitKind::Signal(libc::SIGKILL));
                    node.status = NodeStatus::Failed;
                    break;
                }
                if crate::signals::stop_requests() >= escalate_at.max(2) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        self.kill_all();
    }

    /// A further stop request during the ordered stop: every node but the recorders is killed at
    /// once; the recorders get SIGTERM and up to `RECORDER_BOUND` to close their files (a file
    /// without its summary defeats the standard readers), unless stop request `kill_at` comes.
    fn escalate(&mut self, kill_at: usize) {
        self.nodes.iter_mut().filter(|n| !n.policy.is_recorder).for_each(ManagedNode::kill);
        let deadline = Instant::now() + RECORDER_BOUND;
        for node in self.nodes.iter_mut().filter(|n| n.policy.is_recorder && n.child.is_some()) {
            tracing::warn!(node = %node.id, "stopping at once; the recorder may close its file (up to {:?}, stop again to kill it)", RECORDER_BOUND);
            node.signal(libc::SIGTERM);
        }
        while self.nodes.iter().any(|n| n.child.is_some())
            && Instant::now() < deadline
            && crate::signals::stop_requests() < kill_at
        {
            for node in self.nodes.iter_mut().filter(|n| n.child.is_some()) {
                if let Some(exit) = node.try_reap() {
                    tracing::info!(node = %node.id, "stopped ({exit})");
                    if node.status == NodeStatus::Running {
                        node.status = if exit == ExitKind::Success { NodeStatus::Finished } else { NodeStatus::Failed };
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        self.kill_all();
    }

    /// SIGKILL and reap whatever is still running.
    pub fn kill_all(&mut self) {
        self.nodes.iter_mut().for_each(ManagedNode::kill);
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.kill_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(when: RestartWhen, max_restarts: u32) -> RestartPolicy {
        RestartPolicy { when, max_restarts, backoff_ms: 100, window_s: 600 }
    }

    #[test]
    fn the_restart_budget_counts_only_the_window() {
        let mut node = ManagedNode::new(
            "n".into(),
            "bin".into(),
            NodePaths { spec: "spec".into(), log: "log".into(), ready: "ready".into() },
            NodePolicy {
                restart: RestartPolicy { window_s: 60, ..policy(RestartWhen::OnFailure, 2) },
                required: true,
                is_source: false,
                is_recorder: false,
                realtime: Default::default(),
                grace: Duration::from_secs(1),
            },
        );
        let start = Instant::now();
        // Two crashes an hour ago and one a minute and a half ago: none counts any more.
        for ago in [3600, 3000, 90] {
            node.restart_times.push_back(start.checked_sub(Duration::from_secs(ago)).unwrap_or(start));
        }
        assert_eq!(node.restarts_in_window(start), 0);
        assert!(matches!(decide(&node.policy.restart, ExitKind::Signal(9), 0), Decision::Restart { .. }));
        node.restart_times.push_back(start);
        node.restart_times.push_back(start);
        assert_eq!(node.restarts_in_window(start + Duration::from_secs(10)), 2);
        assert_eq!(
            decide(&node.policy.restart, ExitKind::Signal(9), 2),
            Decision::Failed,
            "two in a minute exhaust it"
        );
    }

    #[test]
    fn restart_policy_table() {
        use Decision::*;
        let crash = ExitKind::Signal(9);
        assert_eq!(decide(&policy(RestartWhen::Never, 5), crash, 0), Failed);
        assert_eq!(decide(&policy(RestartWhen::Never, 5), ExitKind::Success, 0), Finished);
        assert_eq!(decide(&policy(RestartWhen::OnFailure, 5), ExitKind::Success, 0), Finished);
        assert_eq!(decide(&policy(RestartWhen::OnFailure, 5), crash, 0), Restart { after: Duration::from_millis(100) });
        assert_eq!(
            decide(&policy(RestartWhen::OnFailure, 5), ExitKind::Code(1), 3),
            Restart { after: Duration::from_millis(800) }
        );
        assert_eq!(decide(&policy(RestartWhen::OnFailure, 5), crash, 5), Failed);
        assert_eq!(
            decide(&policy(RestartWhen::Always, 2), ExitKind::Success, 1),
            Restart { after: Duration::from_millis(200) }
        );
        assert_eq!(decide(&policy(RestartWhen::Always, 2), ExitKind::Success, 2), Finished);
        assert_eq!(decide(&policy(RestartWhen::OnFailure, 100), crash, 30), Restart { after: MAX_BACKOFF });
    }
}
