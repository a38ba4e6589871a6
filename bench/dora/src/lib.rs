//! What the peer's three nodes share.

/// The sample size of the comparison (mpf's mocap frame is about this size).
pub const SAMPLE_BYTES: usize = 1024;

/// CLOCK_REALTIME in ns: the three processes compare stamps on one clock.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// A number from the environment, or `default`.
pub fn env_number(name: &str, default: f64) -> f64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}
