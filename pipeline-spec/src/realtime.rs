//! A node's real-time treatment: `realtime = { cpus = [1], policy = "fifo", priority = 20, ... }`.
//!
//! Plain data. The launcher applies the CPU set and the scheduling between fork and exec; the
//! node applies the memory lock and the wait strategy once it has joined the bus (a memory lock
//! does not survive exec, and only the node knows how it waits). [`machine_warnings`] is what
//! `mpf check` and `mpf run` say about settings this machine cannot honour.

use serde::{Deserialize, Serialize};

/// How the kernel schedules a node's threads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scheduling {
    /// `SCHED_OTHER` (the default), optionally at a nice value (-20..=19; below 0 needs
    /// CAP_SYS_NICE or an `RLIMIT_NICE`).
    #[default]
    Other,
    /// `SCHED_FIFO` at `priority` 1..=99: runs before every `SCHED_OTHER` thread until it blocks.
    /// Needs CAP_SYS_NICE or an `RLIMIT_RTPRIO` (`ulimit -r`); refused otherwise, and the node
    /// then runs `SCHED_OTHER`.
    Fifo { priority: u8 },
}

/// What a node does while it has nothing to process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaitStrategy {
    /// Sleep on the wait set until a sample is announced (no CPU while idle).
    #[default]
    Park,
    /// Poll the inputs for `spin_us` microseconds after each step before parking: the next
    /// sample is seen without a wake-up, at the price of a core while it spins.
    Spin { spin_us: u64 },
}

/// A node's `realtime` table. The default asks for nothing.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Realtime {
    /// CPUs the node may run on (`sched_setaffinity`); empty = any.
    #[serde(default)]
    pub cpus: Vec<usize>,
    #[serde(default)]
    pub scheduling: Scheduling,
    /// Nice value for `SCHED_OTHER` (ignored by the kernel under `SCHED_FIFO`).
    #[serde(default)]
    pub nice: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` once the node has joined the bus: no page fault on
    /// the critical path.
    #[serde(default)]
    pub lock_memory: bool,
    #[serde(default)]
    pub wait: WaitStrategy,
}

impl Realtime {
    /// Whether anything is asked for.
    pub fn is_default(&self) -> bool {
        *self == Realtime::default()
    }

    /// One line naming what is asked for (`cpus [1], SCHED_FIFO 20, memory locked, spin 200 us`).
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if !self.cpus.is_empty() {
            parts.push(format!("cpus {:?}", self.cpus));
        }
        if let Scheduling::Fifo { priority } = self.scheduling {
            parts.push(format!("SCHED_FIFO {priority}"));
        }
        if let Some(nice) = self.nice {
            parts.push(format!("nice {nice}"));
        }
        if self.lock_memory {
            parts.push("memory locked".into());
        }
        if let WaitStrategy::Spin { spin_us } = self.wait {
            parts.push(format!("spin {spin_us} us"));
        }
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }
}

/// What cannot work as asked on a machine with `cpus_online` CPUs, one line per problem,
/// naming the node(s). A run still starts: the kernel would refuse or the nodes would starve
/// each other, so the user should know before the latency numbers say it.
pub fn machine_warnings(nodes: &[(&str, &Realtime)], cpus_online: usize) -> Vec<String> {
    let mut warnings = Vec::new();
    for (id, rt) in nodes {
        let missing: Vec<usize> = rt.cpus.iter().copied().filter(|&c| c >= cpus_online).collect();
        if !missing.is_empty() {
            warnings.push(format!(
                "node `{id}`: realtime cpus {missing:?} do not exist here (this machine has CPUs 0..={}); \
                 the affinity will be refused",
                cpus_online.saturating_sub(1)
            ));
        }
        if matches!(rt.wait, WaitStrategy::Spin { .. }) && rt.cpus.is_empty() && cpus_online <= 2 {
            warnings.push(format!(
                "node `{id}`: spins without a CPU of its own on a {cpus_online}-CPU machine; \
                 pin it (`cpus = [..]`) or its spinning competes with the graph it waits for"
            ));
        }
    }
    let pinned: Vec<&str> = nodes.iter().filter(|(_, rt)| rt.cpus.len() == 1).map(|(id, _)| *id).collect();
    if pinned.len() > cpus_online {
        warnings.push(format!(
            "{} nodes are pinned to one CPU each ({}) but this machine has {cpus_online}: some share a CPU",
            pinned.len(),
            pinned.join(", ")
        ));
    }
    // Two spinning nodes that can only run on the same single CPU take turns spinning.
    for cpu in 0..cpus_online {
        let spinners: Vec<&str> = nodes
            .iter()
            .filter(|(_, rt)| matches!(rt.wait, WaitStrategy::Spin { .. }) && rt.cpus == [cpu])
            .map(|(id, _)| *id)
            .collect();
        if spinners.len() > 1 {
            warnings.push(format!(
                "nodes {} spin on the same CPU {cpu}: each spins while the other needs the core; \
                 give them different CPUs or let one park (`wait = \"park\"`)",
                spinners.iter().map(|s| format!("`{s}`")).collect::<Vec<_>>().join(" and ")
            ));
        }
    }
    let fifo_spinners: Vec<&str> = nodes
        .iter()
        .filter(|(_, rt)| {
            matches!(rt.wait, WaitStrategy::Spin { .. }) && matches!(rt.scheduling, Scheduling::Fifo { .. })
        })
        .map(|(id, _)| *id)
        .collect();
    if fifo_spinners.len() >= cpus_online {
        warnings.push(format!(
            "{} SCHED_FIFO nodes spin on a {cpus_online}-CPU machine ({}): they can starve every other \
             process until the kernel's real-time throttling steps in",
            fifo_spinners.len(),
            fifo_spinners.join(", ")
        ));
    }
    warnings
}

/// CPUs online on this machine.
pub fn cpus_online() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spin_on(cpus: Vec<usize>) -> Realtime {
        Realtime { cpus, wait: WaitStrategy::Spin { spin_us: 100 }, ..Default::default() }
    }

    #[test]
    fn two_spinners_on_one_core_and_too_many_pins_are_named() {
        let a = spin_on(vec![1]);
        let b = spin_on(vec![1]);
        let c = Realtime { cpus: vec![0], ..Default::default() };
        let warnings = machine_warnings(&[("infer", &a), ("stub", &b), ("logger", &c)], 2);
        assert!(warnings.iter().any(|w| w.contains("`infer` and `stub` spin on the same CPU 1")), "{warnings:?}");
        assert!(warnings.iter().any(|w| w.contains("3 nodes are pinned") && w.contains("has 2")), "{warnings:?}");
    }

    #[test]
    fn a_cpu_that_does_not_exist_and_an_unpinned_spinner_are_named() {
        let far = Realtime { cpus: vec![0, 7], ..Default::default() };
        let loose = spin_on(vec![]);
        let warnings = machine_warnings(&[("source", &far), ("infer", &loose)], 2);
        assert!(warnings.iter().any(|w| w.contains("`source`") && w.contains("[7] do not exist")), "{warnings:?}");
        assert!(warnings.iter().any(|w| w.contains("`infer`: spins without a CPU")), "{warnings:?}");
    }

    #[test]
    fn sensible_settings_draw_no_warning() {
        let source = Realtime { cpus: vec![0], scheduling: Scheduling::Fifo { priority: 20 }, ..Default::default() };
        let infer = Realtime { cpus: vec![1], lock_memory: true, ..spin_on(vec![1]) };
        assert!(machine_warnings(&[("source", &source), ("infer", &infer)], 2).is_empty());
        assert_eq!(infer.describe(), "cpus [1], memory locked, spin 100 us");
        assert_eq!(Realtime::default().describe(), "none");
    }
}
