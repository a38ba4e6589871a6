//! `mpf doctor`: stale bus files left by runs whose launcher died (kill -9, power loss).

use crate::runs::{list_runs, RunRecord};
use node_kit::IpcService;
use std::path::{Path, PathBuf};

/// What the doctor found.
#[derive(Debug, Default)]
pub struct Findings {
    /// Shared-memory files of runs that are not alive.
    pub stale_shm: Vec<PathBuf>,
    /// Bus root directories of runs that are not alive.
    pub stale_roots: Vec<PathBuf>,
    /// Dead bus nodes cleaned in live runs.
    pub dead_nodes_cleaned: usize,
}

/// Looks for (and with `fix`, removes) stale bus files. Files of live runs are never touched.
pub fn examine(run_root: &Path, fix: bool) -> Findings {
    let runs = list_runs(run_root);
    let live: Vec<&RunRecord> = runs.iter().filter(|(_, alive)| *alive).map(|(r, _)| r).collect();
    let mut findings = Findings::default();
    for file in node_kit_shm_files("mpf_") {
        let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if !live.iter().any(|r| name.starts_with(&r.bus_prefix)) {
            findings.stale_shm.push(file);
        }
    }
    for (record, alive) in &runs {
        let root = PathBuf::from(&record.bus_root);
        if !alive && root.exists() {
            findings.stale_roots.push(root);
        }
    }
    for record in &live {
        findings.dead_nodes_cleaned += record.domain().cleanup_dead_nodes::<IpcService>().unwrap_or(0);
    }
    if fix {
        for file in &findings.stale_shm {
            let _ = std::fs::remove_file(file);
        }
        for root in &findings.stale_roots {
            let _ = std::fs::remove_dir_all(root);
        }
    }
    findings
}

fn node_kit_shm_files(prefix: &str) -> Vec<PathBuf> {
    node_kit::BusDomain { prefix: prefix.to_string(), root: PathBuf::new() }.shm_files()
}
