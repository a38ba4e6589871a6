//! A node's `realtime` table: CPUs, scheduling, memory locking, the wait strategy.

use super::checker::Checker;
use crate::realtime::{Realtime, Scheduling, WaitStrategy};
use crate::tree::{At, Entry, SvKind};

const REALTIME_KEYS: &[&str] = &["cpus", "policy", "priority", "nice", "lock_memory", "wait", "spin_us"];

/// `realtime = { cpus = [1], policy = "fifo", priority = 20, nice = -5, lock_memory = true,
/// wait = "spin", spin_us = 200 }`, or `realtime = false`.
pub(super) fn parse_realtime(c: &mut Checker<'_>, entry: &Entry, node: Option<&str>) -> Realtime {
    let mut rt = Realtime::default();
    // `realtime = false` (`--set infer.realtime=false`) switches a shipped table off.
    match entry.value.kind {
        SvKind::Boolean(false) => return rt,
        SvKind::Boolean(true) => {
            c.report(entry.value.at, node, "`realtime = true` asks for nothing; write a table (`realtime = { policy = \"fifo\", priority = 20 }`) or `false`");
            return rt;
        }
        _ => {}
    }
    let Some(table) = c.table(entry, node) else { return rt };
    c.known_keys(table, REALTIME_KEYS, "`realtime`", node);
    let (mut policy, mut priority, mut wait, mut spin_us) = (None, None, None, None);
    for e in table.entries().unwrap_or_default() {
        match e.key.as_str() {
            "cpus" => rt.cpus = parse_cpus(c, e, node),
            "policy" => policy = c.string(e, node).map(|p| (p, e.value.at)),
            "priority" => priority = c.count(e, node, (1, 99)).map(|p| (p as u8, e.value.at)),
            "nice" => rt.nice = signed(c, e, node, (-20, 19)).map(|v| v as i32).or(rt.nice),
            "lock_memory" => rt.lock_memory = c.boolean(e, node).unwrap_or(rt.lock_memory),
            "wait" => wait = c.string(e, node).map(|w| (w, e.value.at)),
            "spin_us" => spin_us = c.count(e, node, (1, 1_000_000)).map(|s| (s, e.value.at)),
            _ => {}
        }
    }
    if let Some(scheduling) = scheduling(c, policy, priority, node) {
        rt.scheduling = scheduling;
    }
    if let Some(strategy) = wait_strategy(c, wait, spin_us, node) {
        rt.wait = strategy;
    }
    rt
}

/// `cpus = [1, 3]`: distinct CPU numbers.
fn parse_cpus(c: &mut Checker<'_>, e: &Entry, node: Option<&str>) -> Vec<usize> {
    let SvKind::Array(items) = &e.value.kind else {
        c.report(e.value.at, node, format!("`cpus` must be an array of CPU numbers, found a {}", e.value.type_name()));
        return Vec::new();
    };
    let mut cpus = Vec::new();
    for item in items {
        match item.kind {
            SvKind::Integer(cpu) if (0..=4095).contains(&cpu) => {
                if cpus.contains(&(cpu as usize)) {
                    c.report(item.at, node, format!("cpu {cpu} is listed twice in `cpus`"));
                } else {
                    cpus.push(cpu as usize);
                }
            }
            _ => c.report(item.at, node, "`cpus` lists CPU numbers, 0 to 4095"),
        }
    }
    cpus
}

/// `policy` with its `priority`: FIFO needs one, the default policy takes none.
fn scheduling(
    c: &mut Checker<'_>,
    policy: Option<(String, At)>,
    priority: Option<(u8, At)>,
    node: Option<&str>,
) -> Option<Scheduling> {
    match policy.as_ref().map(|(p, at)| (p.as_str(), *at)) {
        None | Some(("other", _)) => {
            if let Some((_, at)) = priority {
                c.report(at, node, "`priority` applies to `policy = \"fifo\"` only (SCHED_OTHER has nice values)");
            }
            None
        }
        Some(("fifo", at)) => match priority {
            Some((p, _)) => Some(Scheduling::Fifo { priority: p }),
            None => {
                c.report(at, node, "`policy = \"fifo\"` needs a `priority` from 1 (lowest) to 99");
                None
            }
        },
        Some((other, at)) => {
            c.report(at, node, format!("unknown scheduling policy `{other}`, expected one of: other, fifo"));
            None
        }
    }
}

/// `wait` with its `spin_us`: only spinning takes one.
fn wait_strategy(
    c: &mut Checker<'_>,
    wait: Option<(String, At)>,
    spin_us: Option<(u64, At)>,
    node: Option<&str>,
) -> Option<WaitStrategy> {
    match wait.as_ref().map(|(w, at)| (w.as_str(), *at)) {
        None | Some(("park", _)) => {
            if let Some((_, at)) = spin_us {
                c.report(at, node, "`spin_us` applies to `wait = \"spin\"` only");
            }
            None
        }
        Some(("spin", _)) => Some(WaitStrategy::Spin { spin_us: spin_us.map(|(s, _)| s).unwrap_or(100) }),
        Some((other, at)) => {
            c.report(at, node, format!("unknown wait strategy `{other}`, expected one of: park, spin"));
            None
        }
    }
}

/// A signed integer in `min..=max`.
fn signed(c: &mut Checker<'_>, entry: &Entry, node: Option<&str>, (min, max): (i64, i64)) -> Option<i64> {
    match entry.value.kind {
        SvKind::Integer(v) if (min..=max).contains(&v) => Some(v),
        SvKind::Integer(v) => {
            c.report(entry.value.at, node, format!("`{}` must be from {min} to {max}, found {v}", entry.key));
            None
        }
        _ => {
            c.report(
                entry.value.at,
                node,
                format!("`{}` must be an integer, found a {}", entry.key, entry.value.type_name()),
            );
            None
        }
    }
}
