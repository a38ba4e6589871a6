//! LSL's clock beside mpf's. LSL stamps samples on `lsl::local_clock()` (seconds on a monotonic
//! clock); mpf stamps on the host's realtime clock (`node_kit::now_ns`, ns since the epoch).
//! The offset between them is measured by bracketing one LSL reading between two of ours, and
//! measured again from time to time: the realtime clock can be slewed by NTP.

use node_kit::now_ns;

/// How the two clocks relate at one moment: `mpf_ns = lsl_s * 1e9 + mpf_minus_lsl_ns`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ClockMap {
    /// mpf's clock minus LSL's, in ns.
    pub mpf_minus_lsl_ns: i64,
    /// When it was measured, on mpf's clock.
    pub measured_ns: u64,
    /// Half the width of the tightest bracket: how far off the offset can be.
    pub uncertainty_ns: u64,
}

impl ClockMap {
    /// Measures the offset now: the tightest of a few brackets.
    pub fn measure() -> ClockMap {
        let mut best: Option<ClockMap> = None;
        for _ in 0..7 {
            let before = now_ns();
            let lsl = lsl::local_clock();
            let after = now_ns();
            let middle = before / 2 + after / 2;
            let map = ClockMap {
                mpf_minus_lsl_ns: middle as i64 - (lsl * 1e9).round() as i64,
                measured_ns: middle,
                uncertainty_ns: after.saturating_sub(before) / 2,
            };
            if best.is_none_or(|b| map.uncertainty_ns < b.uncertainty_ns) {
                best = Some(map);
            }
        }
        best.expect("measured at least once")
    }

    /// An instant on mpf's clock (a capture time) as LSL time, in seconds.
    pub fn lsl_time(&self, mpf_ns: u64) -> f64 {
        (mpf_ns as i64 - self.mpf_minus_lsl_ns) as f64 / 1e9
    }

    /// An LSL time (seconds, this host's LSL clock) on mpf's clock; 0 before the epoch.
    pub fn mpf_ns(&self, lsl_s: f64) -> u64 {
        let ns = (lsl_s * 1e9).round() as i64 + self.mpf_minus_lsl_ns;
        ns.max(0) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_capture_time_maps_to_lsl_time_and_back_within_a_microsecond() {
        let map = ClockMap::measure();
        assert!(map.uncertainty_ns < 1_000_000, "{map:?}");
        // Now on both clocks: the mapped mpf time is within the measurement's bracket (and the
        // time it takes to read the clocks again) of mpf's own reading.
        let (lsl_now, mpf_now) = (lsl::local_clock(), now_ns());
        let mapped = map.mpf_ns(lsl_now);
        assert!(mapped.abs_diff(mpf_now) < 1_000_000, "{mapped} vs {mpf_now}");
        let capture = mpf_now - 3_000_000;
        assert!(map.mpf_ns(map.lsl_time(capture)).abs_diff(capture) < 1_000, "round trip");
    }
}
