//! The trace header every sample carries: where it was captured and when each stage touched it.

use iceoryx2::prelude::ZeroCopySend;

/// How many stages a trace header can record; later stages overwrite the last slot.
pub const MAX_STAGES: usize = 8;

/// A short, NUL-padded ASCII name (a node id or rigid-body name) stored inline.
///
/// Longer names are truncated to 16 bytes; the bus never carries heap strings.
#[derive(Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct FixedName {
    pub bytes: [u8; 16],
}

impl FixedName {
    /// Stores `name`, truncated to 16 bytes on a character boundary.
    pub fn new(name: &str) -> Self {
        let mut bytes = [0u8; 16];
        let mut end = name.len().min(16);
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&name.as_bytes()[..end]);
        Self { bytes }
    }

    /// The stored name; bytes that are not UTF-8 (from a foreign writer) are replaced.
    pub fn as_string(&self) -> String {
        let len = self.bytes.iter().position(|b| *b == 0).unwrap_or(16);
        String::from_utf8_lossy(&self.bytes[..len]).into_owned()
    }
}

impl core::fmt::Debug for FixedName {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_string())
    }
}

/// One stage's visit: when it received its input and when it sent this sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct StageStamp {
    /// The node id of the stage (truncated to 16 bytes).
    pub node: FixedName,
    /// Host time (ns since the Unix epoch) at which the stage took its input.
    pub recv_ns: u64,
    /// Host time (ns since the Unix epoch) at which the stage sent this sample.
    pub send_ns: u64,
}

/// Carried by every sample so latency can be read off any sample anywhere downstream.
///
/// `origin_seq` is the source's frame sequence number and is copied, not renumbered, by every
/// stage: a consumer that sees it jump knows exactly how many source frames were lost upstream.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct TraceHeader {
    /// Sequence number of the source frame this sample derives from (starts at 0 per run).
    pub origin_seq: u64,
    /// Capture time of that frame (ns, host clock; mid-exposure where the source gives it).
    pub capture_ns: u64,
    /// How many entries of `stamps` are filled.
    pub n_stamps: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// One stamp per stage, in the order the sample travelled.
    pub stamps: [StageStamp; MAX_STAGES],
}

impl TraceHeader {
    /// A header for a fresh source sample.
    pub fn new(origin_seq: u64, capture_ns: u64) -> Self {
        Self { origin_seq, capture_ns, ..Default::default() }
    }

    /// Appends a stage's stamp; when full, the last slot is overwritten so the final hop stays
    /// visible.
    pub fn push_stamp(&mut self, stamp: StageStamp) {
        let slot = (self.n_stamps as usize).min(MAX_STAGES - 1);
        self.stamps[slot] = stamp;
        self.n_stamps = (slot + 1) as u32;
    }

    /// The filled stamps (a corrupt count from a foreign writer is clamped).
    pub fn stamps(&self) -> &[StageStamp] {
        &self.stamps[..(self.n_stamps as usize).min(MAX_STAGES)]
    }

    /// Nanoseconds from the first stage's receive to the last stage's send, if any stage
    /// stamped the sample.
    pub fn end_to_end_ns(&self) -> Option<u64> {
        let stamps = self.stamps();
        let first = stamps.first()?;
        let last = stamps.last()?;
        Some(last.send_ns.saturating_sub(first.recv_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{offset_of, size_of};

    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<FixedName>(), 16);
        assert_eq!(size_of::<StageStamp>(), 32);
        assert_eq!(offset_of!(StageStamp, recv_ns), 16);
        assert_eq!(offset_of!(StageStamp, send_ns), 24);
        assert_eq!(size_of::<TraceHeader>(), 24 + 32 * MAX_STAGES);
        assert_eq!(offset_of!(TraceHeader, capture_ns), 8);
        assert_eq!(offset_of!(TraceHeader, n_stamps), 16);
        assert_eq!(offset_of!(TraceHeader, stamps), 24);
    }

    #[test]
    fn names_truncate_on_char_boundary() {
        assert_eq!(FixedName::new("transformer").as_string(), "transformer");
        assert_eq!(FixedName::new("a-very-long-node-identifier").as_string(), "a-very-long-node");
        // 'é' is two bytes; 15 ASCII + 'é' must not split it
        assert_eq!(FixedName::new("aaaaaaaaaaaaaaaé").as_string(), "aaaaaaaaaaaaaaa");
    }

    #[test]
    fn stamps_saturate_in_last_slot() {
        let mut trace = TraceHeader::new(7, 100);
        for i in 0..(MAX_STAGES as u64 + 3) {
            trace.push_stamp(StageStamp { node: FixedName::new("n"), recv_ns: 100 + i, send_ns: 110 + i });
        }
        assert_eq!(trace.stamps().len(), MAX_STAGES);
        assert_eq!(trace.stamps().last().unwrap().send_ns, 110 + MAX_STAGES as u64 + 2);
        assert_eq!(trace.end_to_end_ns(), Some(10 + MAX_STAGES as u64 + 2));
    }
}
