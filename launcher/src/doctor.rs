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

/// Looks for (and with `fix`, removes) stale bus files. Files of live runs are never touched:
/// neither those of the live runs recorded under `run_root` nor any file a live process has
/// open or mapped, whichever run directory its run was started from.
pub fn examine(run_root: &Path, fix: bool) -> Findings {
    let runs = list_runs(run_root);
    let live: Vec<&RunRecord> = runs.iter().filter(|(_, alive)| *alive).map(|(r, _)| r).collect();
    let in_use = shm_files_in_use();
    let mut findings = Findings::default();
    for file in node_kit_shm_files("mpf_") {
        let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if !live.iter().any(|r| name.starts_with(&r.bus_prefix)) && !in_use.contains(&file) {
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

/// Files under /dev/shm that some live process has open or mapped (from /proc: every pid's
/// `fd/` links and `maps`); processes that vanish or that we may not read are skipped.
fn shm_files_in_use() -> std::collections::HashSet<PathBuf> {
    let mut in_use = std::collections::HashSet::new();
    let Ok(procs) = std::fs::read_dir("/proc") else { return in_use };
    for entry in procs.flatten() {
        let dir = entry.path();
        if !entry.file_name().to_string_lossy().bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if let Ok(fds) = std::fs::read_dir(dir.join("fd")) {
            for fd in fds.flatten() {
                if let Ok(target) = std::fs::read_link(fd.path()) {
                    if target.starts_with("/dev/shm") {
                        in_use.insert(target);
                    }
                }
            }
        }
        if let Ok(maps) = std::fs::read_to_string(dir.join("maps")) {
            for line in maps.lines() {
                // address perms offset dev inode path; a deleted file says so after its path.
                if let Some(path) = line.split_whitespace().nth(5).filter(|p| p.starts_with("/dev/shm/")) {
                    in_use.insert(PathBuf::from(path));
                }
            }
        }
    }
    in_use
}

fn node_kit_shm_files(prefix: &str) -> Vec<PathBuf> {
    node_kit::BusDomain { prefix: prefix.to_string(), root: PathBuf::new() }.shm_files()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_a_live_process_holds_is_never_removed_whatever_the_run_dir() {
        let path = PathBuf::from(format!("/dev/shm/mpf_doctortest_{}", std::process::id()));
        let held = std::fs::File::create(&path).unwrap();
        // A run directory that knows nothing of the run the file belongs to. (Listing only:
        // with --fix this test would clean other tests' stale files under their feet.)
        let empty_root = std::env::temp_dir().join(format!("mpf-doctor-test-{}", std::process::id()));
        assert!(!examine(&empty_root, false).stale_shm.contains(&path), "a held file is listed as stale");
        drop(held);
        assert!(examine(&empty_root, false).stale_shm.contains(&path), "an unheld file of no live run is stale");
        std::fs::remove_file(&path).unwrap();
    }
}
