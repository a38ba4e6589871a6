//! The file under a [`crate::RecordingWriter`]: a valid MCAP file at every moment.
//!
//! The mcap crate writes a chunk in one piece when seeking is off (it builds the chunk in memory).
//! What it writes is kept here until the recording writer says a record boundary has been
//! reached ([`PrefixFile::commit`]), and is then written at once, followed by a `DataEnd` record
//! and a `Footer` whose summary offset is 0 (no summary: readers then read the data section
//! from the start). The next commit writes over that trailer. So a writer killed with SIGKILL
//! leaves a complete file holding everything up to its last commit, which Python's `mcap`
//! reader and Foxglove open without `mpf recover`. Only a kill in the middle of the commit's
//! own `write` (the kernel may stop a large write between pages) can leave a broken tail, which
//! `mpf recover` then mends.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::sync::{Arc, Mutex, MutexGuard};

/// `DataEnd` (opcode 0x0f, length 4, data section crc 0 = not computed), `Footer` (opcode 0x02,
/// length 20, summary start 0, summary offset start 0, summary crc 0), then the closing magic.
const TRAILER: [u8; 13 + 29 + 8] = {
    let mut t = [0u8; 50];
    t[0] = 0x0f;
    t[1] = 4;
    t[13] = 0x02;
    t[14] = 20;
    let magic = *b"\x89MCAP0\r\n";
    let mut i = 0;
    while i < 8 {
        t[42 + i] = magic[i];
        i += 1;
    }
    t
};

#[derive(Debug)]
struct State {
    file: File,
    /// Bytes of real records on disk; the trailer, if any, follows them.
    committed: u64,
    /// Written by the mcap writer since the last commit.
    pending: Vec<u8>,
}

/// The mcap writer's end of the file: it appends to memory.
#[derive(Debug, Clone)]
pub(crate) struct PrefixFile {
    state: Arc<Mutex<State>>,
}

impl PrefixFile {
    pub(crate) fn new(file: File) -> Self {
        Self { state: Arc::new(Mutex::new(State { file, committed: 0, pending: Vec::new() })) }
    }

    fn state(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock leaves plain bytes behind: still usable.
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Bytes waiting for a commit.
    pub(crate) fn pending_len(&self) -> usize {
        self.state().pending.len()
    }

    /// Writes what is pending, which must end at a record boundary, followed by the trailer
    /// that makes the file complete.
    pub(crate) fn commit(&self) -> io::Result<()> {
        self.write_pending(true)
    }

    /// Writes what is pending (the mcap writer's own summary and footer): the file's last bytes.
    pub(crate) fn commit_final(&self) -> io::Result<()> {
        self.write_pending(false)
    }

    fn write_pending(&self, trailer: bool) -> io::Result<()> {
        let mut state = self.state();
        let State { file, committed, pending } = &mut *state;
        let end = *committed + pending.len() as u64;
        if trailer {
            pending.extend_from_slice(&TRAILER);
        }
        // One write: the records and the trailer that closes them reach the file together.
        file.seek(SeekFrom::Start(*committed))?;
        file.write_all(pending)?;
        if !trailer {
            file.set_len(end)?;
        }
        file.flush()?;
        *committed = end;
        pending.clear();
        Ok(())
    }
}

impl Write for PrefixFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.state().pending.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        // The mcap writer may flush between the pieces of a record: only `commit` writes.
        Ok(())
    }
}

impl Seek for PrefixFile {
    /// The mcap writer with seeking off asks only where it is.
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let state = self.state();
        let here = state.committed + state.pending.len() as u64;
        match to {
            SeekFrom::Current(0) | SeekFrom::End(0) => Ok(here),
            SeekFrom::Start(at) if at == here => Ok(here),
            _ => Err(io::Error::new(io::ErrorKind::Unsupported, "a recording is written front to back")),
        }
    }
}
