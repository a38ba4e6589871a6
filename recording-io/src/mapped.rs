//! A recording mapped read-only into memory and read once, front to back, giving back what
//! was read: a pass over a file of any size keeps its resident memory flat.
//!
//! `std::fs::read` of a 2 GB session is 2 GB of heap; a mapping is paged in as it is read, and
//! [`MappedFile::passed`] drops the pages behind the reader (`madvise(MADV_DONTNEED)`: they stay
//! in the page cache, they leave this process). Hand-written over libc (already in the workspace)
//! because the crate needs only this much of `memmap2`.

use std::path::Path;

/// Released in steps of this much, so `madvise` runs once per few MiB, not per record.
const RELEASE_STEP: usize = 8 << 20;

/// A file mapped read-only.
pub struct MappedFile {
    ptr: *mut libc::c_void,
    len: usize,
    /// Everything before this offset has been given back. A `Cell`: releasing happens while
    /// the reader still holds the slice (the bytes never change: a refault reads them again).
    released: std::cell::Cell<usize>,
}

// SAFETY: the mapping is read-only and owned by this value; it can move between threads.
unsafe impl Send for MappedFile {}

impl MappedFile {
    /// Maps `path`. An empty file maps to an empty slice.
    pub fn open(path: &Path) -> std::io::Result<MappedFile> {
        use std::os::fd::AsRawFd;
        let file = std::fs::File::open(path)?;
        let len = usize::try_from(file.metadata()?.len())
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "file too large to map"))?;
        if len == 0 {
            return Ok(MappedFile { ptr: std::ptr::null_mut(), len: 0, released: Default::default() });
        }
        // SAFETY: a fresh read-only private mapping of an open file; the fd may close after.
        let ptr =
            unsafe { libc::mmap(std::ptr::null_mut(), len, libc::PROT_READ, libc::MAP_PRIVATE, file.as_raw_fd(), 0) };
        if ptr == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: the range is the mapping just made; the advice is only a hint.
        unsafe {
            libc::madvise(ptr, len, libc::MADV_SEQUENTIAL);
        }
        Ok(MappedFile { ptr, len, released: Default::default() })
    }

    /// The file's bytes. A file truncated by another process while mapped raises SIGBUS on
    /// access; the recordings read here are closed files (a logger's open segment is read by
    /// `mpf recover`, which copies).
    pub fn bytes(&self) -> &[u8] {
        if self.len == 0 {
            return &[];
        }
        // SAFETY: `ptr` maps `len` readable bytes for as long as `self` lives.
        unsafe { std::slice::from_raw_parts(self.ptr.cast::<u8>(), self.len) }
    }

    /// The reader is at `offset` and will not look back: the pages before it (in
    /// [`RELEASE_STEP`]s) leave this process's resident memory. `passed(0)`: a scan ahead of
    /// the reader is over; every page it touched leaves, and the reader starts from the top.
    pub fn passed(&self, offset: usize) {
        if offset == 0 {
            if self.len > 0 {
                // SAFETY: the whole mapping; file-backed read-only pages refault on access.
                unsafe {
                    libc::madvise(self.ptr, self.len, libc::MADV_DONTNEED);
                }
            }
            self.released.set(0);
            return;
        }
        let page = page_size();
        let end = offset.min(self.len) / page * page;
        let released = self.released.get();
        if end < released + RELEASE_STEP {
            return;
        }
        // SAFETY: `released..end` lies inside the mapping and is page-aligned; the pages are
        // file-backed and read-only, so dropping them loses nothing (a later read refaults).
        unsafe {
            libc::madvise(self.ptr.cast::<u8>().add(released).cast(), end - released, libc::MADV_DONTNEED);
        }
        self.released.set(end);
    }
}

impl Drop for MappedFile {
    fn drop(&mut self) {
        if self.len > 0 {
            // SAFETY: unmapping the mapping this value owns, once.
            unsafe {
                libc::munmap(self.ptr, self.len);
            }
        }
    }
}

fn page_size() -> usize {
    // SAFETY: plain query.
    let size = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    if size > 0 {
        size as usize
    } else {
        4096
    }
}

/// The resident set of this process (kB), from /proc, for the tests of flat memory.
pub fn resident_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find_map(|l| l.strip_prefix("VmRSS:"))?.split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pass_over_a_large_file_gives_its_pages_back() {
        let path = std::env::temp_dir().join(format!("mpf-mapped-{}.bin", std::process::id()));
        let data: Vec<u8> = (0..(96usize << 20)).map(|i| (i % 251) as u8).collect();
        std::fs::write(&path, &data).unwrap();
        drop(data);
        let mapped = MappedFile::open(&path).unwrap();
        let before = resident_kb().unwrap();
        let mut sum = 0u64;
        let mut peak = before;
        for (i, chunk) in mapped.bytes().chunks(1 << 20).enumerate() {
            sum += chunk.iter().map(|&b| u64::from(b)).sum::<u64>();
            mapped.passed((i + 1) << 20);
            peak = peak.max(resident_kb().unwrap());
        }
        assert!(sum > 0);
        // 96 MiB read; never more than a couple of release steps resident.
        assert!(peak - before < 3 * (RELEASE_STEP as u64 >> 10), "grew {} kB", peak - before);
        assert_eq!(MappedFile::open(&path).unwrap().bytes().len(), 96 << 20);
        std::fs::remove_file(&path).unwrap();
        let empty = std::env::temp_dir().join(format!("mpf-mapped-empty-{}.bin", std::process::id()));
        std::fs::write(&empty, b"").unwrap();
        assert!(MappedFile::open(&empty).unwrap().bytes().is_empty());
        std::fs::remove_file(&empty).unwrap();
    }
}
