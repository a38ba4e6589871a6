//! The host clock every stamp uses.

/// Nanoseconds since the Unix epoch on the host's realtime clock.
///
/// One clock for every process on the machine, so stamps from different stages subtract.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}
