//! A reach's kinematics as the reach-to-grasp literature measures them, so the rig and any
//! recording can be set beside published values: the wrist's path low-pass filtered at 8 Hz
//! (second-order Butterworth, run forwards and backwards: no phase lag), speed by central
//! differences, onset and end where the speed crosses 5 % of its peak.
//!
//! - movement time: onset to end;
//! - time of peak speed, as a fraction of the movement time;
//! - peak over mean speed (1.875 for minimum-jerk);
//! - index of curvature: the path's length over the straight distance from onset to end.

/// One reach's statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachStatistics {
    pub movement_time_s: f64,
    pub peak_time_fraction: f64,
    pub peak_over_mean: f64,
    pub index_of_curvature: f64,
    pub peak_speed_m_s: f64,
    /// Speed peaks after the main one, before the end (each at least 10 % of the main peak and
    /// rising from a dip to under 80 % of itself): corrective sub-movements.
    pub secondary_peaks: usize,
}

/// The measuring rule's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasureRule {
    pub cutoff_hz: f64,
    /// Onset and end: the speed's crossing of this share of its peak.
    pub threshold: f64,
}

impl Default for MeasureRule {
    fn default() -> Self {
        Self { cutoff_hz: 8.0, threshold: 0.05 }
    }
}

/// How far before the annotated start and after the annotated contact (ns) the movement may
/// begin and end.
const LEAD_NS: u64 = 200_000_000;

/// Gaps longer than this (s) are not bridged: the reach is not measured.
const MAX_GAP_S: f64 = 0.1;

/// The statistics of the reach whose speed peak lies within `[from_ns, to_ns]` (the reach as
/// annotated: the return to rest is not taken for it), from positions (m) at capture times
/// (ns; None where untracked). None when the samples are too few, have a long gap, or the reach
/// does not start and end inside them.
pub fn measure_reach(
    samples: &[(u64, Option<[f64; 3]>)],
    (from_ns, to_ns): (u64, u64),
    rule: &MeasureRule,
) -> Option<ReachStatistics> {
    let (times, positions) = bridged(samples)?;
    if times.len() < 16 {
        return None;
    }
    let duration_s = (times[times.len() - 1] - times[0]) as f64 * 1e-9;
    let rate_hz = (times.len() - 1) as f64 / duration_s;
    let filtered: Vec<[f64; 3]> = {
        let axes: Vec<Vec<f64>> = (0..3)
            .map(|k| filtfilt(&positions.iter().map(|p| p[k]).collect::<Vec<_>>(), rule.cutoff_hz, rate_hz))
            .collect();
        (0..positions.len()).map(|i| [axes[0][i], axes[1][i], axes[2][i]]).collect()
    };
    let speed: Vec<f64> = (0..filtered.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(filtered.len() - 1));
            let dt = (times[b] - times[a]) as f64 * 1e-9;
            if dt <= 0.0 {
                0.0
            } else {
                distance(&filtered[a], &filtered[b]) / dt
            }
        })
        .collect();
    let window: Vec<usize> = (0..times.len()).filter(|&i| (from_ns..=to_ns).contains(&times[i])).collect();
    let peak_index = *window.iter().max_by(|&&a, &&b| speed[a].total_cmp(&speed[b]))?;
    let peak = speed[peak_index];
    if !(peak.is_finite() && peak > 0.0) {
        return None;
    }
    // The movement: from the first rise above the threshold to the last fall below it, so a
    // hesitation or a corrective sub-movement is part of the reach it belongs to.
    let cut = rule.threshold * peak;
    let first_above =
        (0..=peak_index).rev().take_while(|&i| times[i] + LEAD_NS >= from_ns).filter(|&i| speed[i] >= cut).last()?;
    let last_above =
        (peak_index..speed.len()).take_while(|&i| times[i] <= to_ns + LEAD_NS).filter(|&i| speed[i] >= cut).last()?;
    let onset = first_above.checked_sub(1)?;
    let end = (last_above + 1 < speed.len()).then_some(last_above + 1)?;
    let movement_time_s = (times[end] - times[onset]) as f64 * 1e-9;
    let path: f64 = (onset..end).map(|i| distance(&filtered[i], &filtered[i + 1])).sum();
    let straight = distance(&filtered[onset], &filtered[end]);
    if movement_time_s <= 0.0 || straight <= 0.0 {
        return None;
    }
    Some(ReachStatistics {
        secondary_peaks: secondary_peaks(&speed[peak_index..=end], peak),
        movement_time_s,
        peak_time_fraction: (times[peak_index] - times[onset]) as f64 * 1e-9 / movement_time_s,
        peak_over_mean: peak / (path / movement_time_s),
        index_of_curvature: path / straight,
        peak_speed_m_s: peak,
    })
}

/// Local speed maxima after the main peak that rise from a real dip (see
/// [`ReachStatistics::secondary_peaks`]).
fn secondary_peaks(after_peak: &[f64], peak: f64) -> usize {
    let mut count = 0;
    let mut dip = f64::INFINITY;
    for w in after_peak.windows(3) {
        dip = dip.min(w[1]);
        if w[1] > w[0] && w[1] >= w[2] && w[1] >= 0.1 * peak && dip < 0.8 * w[1] {
            count += 1;
            dip = f64::INFINITY;
        }
    }
    count
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The tracked samples with short gaps filled linearly (a filter needs an unbroken signal).
fn bridged(samples: &[(u64, Option<[f64; 3]>)]) -> Option<(Vec<u64>, Vec<[f64; 3]>)> {
    let first = samples.iter().position(|(_, p)| p.is_some())?;
    let last = samples.iter().rposition(|(_, p)| p.is_some())?;
    let samples = &samples[first..=last];
    let (mut times, mut positions) = (Vec::with_capacity(samples.len()), Vec::with_capacity(samples.len()));
    let mut i = 0;
    while i < samples.len() {
        let (t, p) = samples[i];
        match p {
            Some(p) => {
                times.push(t);
                positions.push(p);
                i += 1;
            }
            None => {
                // samples[i - 1] is tracked (the slice starts and ends tracked).
                let next = (i..samples.len()).find(|&j| samples[j].1.is_some())?;
                let (t0, p0) = (times[times.len() - 1], positions[positions.len() - 1]);
                let (t1, p1) = (samples[next].0, samples[next].1?);
                if (t1 - t0) as f64 * 1e-9 > MAX_GAP_S {
                    return None;
                }
                for (t, _) in &samples[i..next] {
                    let w = (t - t0) as f64 / (t1 - t0) as f64;
                    times.push(*t);
                    positions.push([0, 1, 2].map(|k| p0[k] + w * (p1[k] - p0[k])));
                }
                i = next;
            }
        }
    }
    Some((times, positions))
}

/// A second-order Butterworth low-pass (bilinear transform, cut-off pre-warped) run forwards
/// then backwards, the ends padded with their first and last values so the filter starts at
/// rest. Written out here: it is twelve lines, and the measuring rule must be exactly this.
fn filtfilt(signal: &[f64], cutoff_hz: f64, rate_hz: f64) -> Vec<f64> {
    let k = (std::f64::consts::PI * (cutoff_hz / rate_hz).min(0.49)).tan();
    let q = std::f64::consts::FRAC_1_SQRT_2;
    let norm = 1.0 / (1.0 + k / q + k * k);
    let b0 = k * k * norm;
    let (b1, b2) = (2.0 * b0, b0);
    let a1 = 2.0 * (k * k - 1.0) * norm;
    let a2 = (1.0 - k / q + k * k) * norm;
    let pass = |x: &[f64]| -> Vec<f64> {
        let (mut x1, mut x2, mut y1, mut y2) = (x[0], x[0], x[0], x[0]);
        x.iter()
            .map(|&x0| {
                let y0 = b0 * x0 + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
                (x2, x1, y2, y1) = (x1, x0, y1, y0);
                y0
            })
            .collect()
    };
    let pad = (3.0 * rate_hz / cutoff_hz).ceil() as usize;
    let (first, last) = (signal[0], signal[signal.len() - 1]);
    let padded: Vec<f64> =
        std::iter::repeat_n(first, pad).chain(signal.iter().copied()).chain(std::iter::repeat_n(last, pad)).collect();
    let mut forward = pass(&padded);
    forward.reverse();
    let mut both = pass(&forward);
    both.reverse();
    both[pad..pad + signal.len()].to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight minimum-jerk reach of 0.3 m over 0.9 s, with 0.4 s of rest either side.
    fn min_jerk_reach(rate: f64) -> Vec<(u64, Option<[f64; 3]>)> {
        let n = (1.7 * rate) as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 / rate;
                let s = ((t - 0.4) / 0.9).clamp(0.0, 1.0);
                let x = 0.3 * s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                ((t * 1e9) as u64, Some([x, 0.1, 0.0]))
            })
            .collect()
    }

    #[test]
    fn minimum_jerk_measures_as_the_textbook_says() {
        let stats = measure_reach(&min_jerk_reach(240.0), (0, 2_000_000_000), &MeasureRule::default()).unwrap();
        // The 5 % threshold trims the tails: the measured movement is shorter than 0.9 s, its
        // peak still in the middle; the filter lowers the peak a little.
        assert!((stats.peak_time_fraction - 0.5).abs() < 0.02, "{stats:?}");
        assert!((0.7..0.85).contains(&stats.movement_time_s), "{stats:?}");
        // Over the trimmed movement the mean speed is higher: 1.67, not the full profile's 1.875.
        assert!((1.62..1.72).contains(&stats.peak_over_mean), "{stats:?}");
        assert!((stats.index_of_curvature - 1.0).abs() < 1e-3, "{stats:?}");
        assert_eq!(stats.secondary_peaks, 0);
        // The same at another rate, and with a short gap bridged.
        let at_100 = measure_reach(&min_jerk_reach(100.0), (0, 2_000_000_000), &MeasureRule::default()).unwrap();
        assert!((at_100.peak_time_fraction - stats.peak_time_fraction).abs() < 0.02);
        let mut gappy = min_jerk_reach(240.0);
        gappy[200..210].iter_mut().for_each(|s| s.1 = None);
        let bridged = measure_reach(&gappy, (0, 2_000_000_000), &MeasureRule::default()).unwrap();
        assert!((bridged.peak_over_mean - stats.peak_over_mean).abs() < 0.02);
        gappy[200..260].iter_mut().for_each(|s| s.1 = None);
        assert!(measure_reach(&gappy, (0, 2_000_000_000), &MeasureRule::default()).is_none(), "a 250 ms gap");
    }
}
