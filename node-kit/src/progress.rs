//! How far a node got, kept in its run directory so a restarted node resumes instead of
//! starting over (a replay source would otherwise send its recording again from frame 0).

use anyhow::Context;
use std::fs::{File, OpenOptions};
use std::os::unix::fs::FileExt;
use std::path::Path;

/// A counter in a file, rewritten in place (one `pwrite` per update).
#[derive(Debug)]
pub struct Progress {
    file: File,
}

impl Progress {
    /// Opens (creating) the counter at `path`; returns it and the value an earlier start left
    /// (0 when there is none, or when `fresh` says this is a first start).
    pub fn open(path: &Path, fresh: bool) -> anyhow::Result<(Progress, u64)> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        let mut bytes = [0u8; 8];
        let previous = match file.read_exact_at(&mut bytes, 0) {
            Ok(()) if !fresh => u64::from_le_bytes(bytes),
            _ => 0,
        };
        let mut progress = Progress { file };
        progress.record(previous).with_context(|| format!("cannot write {}", path.display()))?;
        Ok((progress, previous))
    }

    /// Stores `value`.
    pub fn record(&mut self, value: u64) -> std::io::Result<()> {
        self.file.write_all_at(&value.to_le_bytes(), 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_start_reads_what_the_first_recorded() {
        let path = std::env::temp_dir().join(format!("mpf-progress-{}", std::process::id())).join("source.progress");
        let (mut first, previous) = Progress::open(&path, true).unwrap();
        assert_eq!(previous, 0);
        first.record(41).unwrap();
        first.record(965).unwrap();
        drop(first);
        assert_eq!(Progress::open(&path, false).unwrap().1, 965, "a restart resumes");
        assert_eq!(Progress::open(&path, true).unwrap().1, 0, "a first start starts over");
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }
}
