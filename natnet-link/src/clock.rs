//! Host capture time of a NatNet frame without the SDK.
//!
//! The frame carries camera ticks (mid-exposure, data received, transmit) of the server's
//! high-resolution clock. The offset between that clock and the host's is the running minimum
//! of `host receive time - transmit / f` over a window (the minimum is the sample with the least
//! network and scheduling delay); the capture time is then `mid_exposure / f + offset`. Cameras
//! that report no mid-exposure (0) fall back to the receive time minus the software latency.

use std::collections::VecDeque;

/// How many frames the running minimum spans (about 4 s at 240 Hz).
pub const OFFSET_WINDOW: usize = 1024;

/// Maps server ticks to host nanoseconds.
#[derive(Debug, Clone)]
pub struct CaptureClock {
    ticks_per_s: f64,
    /// (frame index, offset ns) candidates for the sliding minimum, offsets increasing.
    window: VecDeque<(u64, f64)>,
    frames: u64,
}

/// Where a capture time came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureSource {
    /// Camera mid-exposure ticks plus the clock offset.
    MidExposure,
    /// Receive time minus the software latency (no mid-exposure reported).
    ReceiveTime,
}

impl CaptureClock {
    /// A clock for a server whose ticks run at `ticks_per_s` (from its server info).
    pub fn new(ticks_per_s: u64) -> Self {
        Self { ticks_per_s: ticks_per_s.max(1) as f64, window: VecDeque::new(), frames: 0 }
    }

    fn ns(&self, ticks: u64) -> f64 {
        ticks as f64 / self.ticks_per_s * 1e9
    }

    /// Forgets the offset (Motive restarted, or its playback jumped).
    pub fn reset(&mut self) {
        self.window.clear();
    }

    /// The host capture time of a frame received at `received_ns` (host clock).
    pub fn capture_ns(
        &mut self,
        received_ns: u64,
        mid_exposure: u64,
        data_received: u64,
        transmit: u64,
    ) -> (u64, CaptureSource) {
        self.frames += 1;
        if transmit == 0 {
            return (received_ns, CaptureSource::ReceiveTime);
        }
        let offset = received_ns as f64 - self.ns(transmit);
        while self.window.back().is_some_and(|&(_, o)| o >= offset) {
            self.window.pop_back();
        }
        self.window.push_back((self.frames, offset));
        while self.window.front().is_some_and(|&(i, _)| i + OFFSET_WINDOW as u64 <= self.frames) {
            self.window.pop_front();
        }
        let min_offset = self.window.front().map(|&(_, o)| o).unwrap_or(offset);
        if mid_exposure == 0 || mid_exposure > transmit {
            let software =
                if data_received > 0 && data_received <= transmit { self.ns(transmit - data_received) } else { 0.0 };
            return ((received_ns as f64 - software).max(0.0) as u64, CaptureSource::ReceiveTime);
        }
        ((self.ns(mid_exposure) + min_offset).max(0.0) as u64, CaptureSource::MidExposure)
    }

    /// Offset currently applied (host ns minus server ns), if any frame was seen.
    pub fn offset_ns(&self) -> Option<f64> {
        self.window.front().map(|&(_, o)| o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_is_the_least_delayed_frame_and_capture_precedes_transmit() {
        // Server clock 10 MHz, running 5 s behind the host; exposure 4 ms before transmit.
        let mut clock = CaptureClock::new(10_000_000);
        let host_minus_server = 5_000_000_000u64;
        let delays = [900_000u64, 150_000, 2_000_000, 400_000];
        let mut last = 0;
        for (i, delay) in delays.iter().enumerate() {
            let server_transmit_ns = 1_000_000_000 + i as u64 * 4_166_667;
            let transmit = server_transmit_ns / 100;
            let mid = (server_transmit_ns - 4_000_000) / 100;
            let received = server_transmit_ns + host_minus_server + delay;
            let (capture, source) = clock.capture_ns(received, mid, transmit - 10, transmit);
            assert_eq!(source, CaptureSource::MidExposure);
            last = capture;
            let true_capture = server_transmit_ns - 4_000_000 + host_minus_server;
            let min_delay = *delays[..=i].iter().min().unwrap();
            assert!((capture as i64 - (true_capture + min_delay) as i64).abs() < 200, "{capture} vs {true_capture}");
        }
        assert!(last > 0);
        assert!((clock.offset_ns().unwrap() - (host_minus_server + 150_000) as f64).abs() < 200.0);
    }

    #[test]
    fn no_mid_exposure_falls_back_to_receive_time() {
        let mut clock = CaptureClock::new(1_000_000);
        let (capture, source) = clock.capture_ns(10_000_000_000, 0, 9_000, 11_000);
        assert_eq!(source, CaptureSource::ReceiveTime);
        assert_eq!(capture, 10_000_000_000 - 2_000_000);
        let (capture, _) = clock.capture_ns(10_000_000_000, 0, 0, 0);
        assert_eq!(capture, 10_000_000_000);
    }

    #[test]
    fn old_minima_leave_the_window() {
        let mut clock = CaptureClock::new(1_000_000_000);
        clock.capture_ns(1_000, 0, 0, 100); // offset 900
        for i in 0..OFFSET_WINDOW as u64 {
            clock.capture_ns(10_000 + i, 0, 0, 5_000 + i); // offset 5000
        }
        assert_eq!(clock.offset_ns(), Some(5_000.0));
    }
}
