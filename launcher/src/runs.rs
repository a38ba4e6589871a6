//! Run directories and the record that lets other commands join a running pipeline.

use anyhow::{anyhow, bail, Context};
use node_kit::{BusDomain, TopicRef};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `run.json`: what `mpf ps`, `mpf attach` and `mpf echo` need to know of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub run_id: String,
    pub pipeline: String,
    pub pipeline_file: String,
    pub launcher_pid: u32,
    pub started_unix_ms: u64,
    pub bus_prefix: String,
    pub bus_root: String,
    pub buffer_size: usize,
    pub topics: Vec<TopicRef>,
    pub nodes: Vec<String>,
}

impl RunRecord {
    /// The run's bus domain.
    pub fn domain(&self) -> BusDomain {
        BusDomain { prefix: self.bus_prefix.clone(), root: PathBuf::from(&self.bus_root) }
    }

    /// Whether the launcher process is still alive.
    pub fn is_alive(&self) -> bool {
        process_alive(self.launcher_pid)
    }
}

/// Whether a process with this pid exists (and is not a zombie).
pub fn process_alive(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return false };
    // Field 3 (after the parenthesised command) is the state; Z = zombie, X = dead.
    let state = stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().next());
    !matches!(state, Some("Z") | Some("X") | None)
}

/// `$MPF_RUN_DIR`, or `/tmp/mpf/runs`.
pub fn default_run_root() -> PathBuf {
    std::env::var_os("MPF_RUN_DIR").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/tmp/mpf/runs"))
}

/// A fresh run id: short, unique per machine and time.
pub fn new_run_id() -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let mixed = (nanos as u64) ^ ((std::process::id() as u64) << 40);
    format!("{:08x}", (mixed ^ (mixed >> 29)) as u32)
}

/// The directory of a run.
pub fn run_dir(root: &Path, run_id: &str) -> PathBuf {
    root.join(run_id)
}

/// Every run with a record under `root`, with whether its launcher is alive.
pub fn list_runs(root: &Path) -> Vec<(RunRecord, bool)> {
    let Ok(entries) = std::fs::read_dir(root) else { return Vec::new() };
    let mut runs: Vec<(RunRecord, bool)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_to_string(e.path().join("run.json")).ok())
        .filter_map(|text| serde_json::from_str::<RunRecord>(&text).ok())
        .map(|record| {
            let alive = record.is_alive();
            (record, alive)
        })
        .collect();
    runs.sort_by_key(|(r, _)| r.started_unix_ms);
    runs
}

/// The live run named by `query`: its id, a unique id prefix, or a unique pipeline name.
pub fn find_run(root: &Path, query: &str) -> anyhow::Result<RunRecord> {
    let live: Vec<RunRecord> = list_runs(root).into_iter().filter(|(_, alive)| *alive).map(|(r, _)| r).collect();
    if live.is_empty() {
        bail!("no pipeline is running (under {}); start one with `mpf run PIPELINE`", root.display());
    }
    let matches: Vec<&RunRecord> = live.iter().filter(|r| r.run_id == query).collect();
    let matches = if matches.is_empty() {
        live.iter().filter(|r| r.run_id.starts_with(query) || r.pipeline == query).collect()
    } else {
        matches
    };
    match matches.as_slice() {
        [one] => Ok((*one).clone()),
        [] => Err(anyhow!("no running pipeline matches `{query}`; running: {}", describe(&live))),
        many => Err(anyhow!(
            "`{query}` matches {} runs ({}); give the run id",
            many.len(),
            describe(&many.iter().map(|r| (*r).clone()).collect::<Vec<_>>())
        )),
    }
}

fn describe(runs: &[RunRecord]) -> String {
    runs.iter().map(|r| format!("{} ({})", r.run_id, r.pipeline)).collect::<Vec<_>>().join(", ")
}

/// Writes `run.json` atomically (a reader never sees half a record).
pub fn write_record(dir: &Path, record: &RunRecord) -> anyhow::Result<()> {
    let tmp = dir.join("run.json.tmp");
    std::fs::write(&tmp, serde_json::to_vec_pretty(record)?)
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, dir.join("run.json"))
        .with_context(|| format!("cannot write the run record in {}", dir.display()))
}
