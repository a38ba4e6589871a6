//! Finding approach-grasp segments in a stream of hand positions.
//!
//! From annotations, a segment is the frames between the hand leaving rest and contact. From
//! kinematics alone: the hand is at rest while its (smoothed) speed stays under
//! `rest_speed`; a movement starts at the last rest frame before the speed exceeds
//! `move_speed`, and it is a reach (not a return) when it ends near the object; contact is the
//! first speed minimum after the peak that falls under `contact_fraction` of the peak.

/// Thresholds of the kinematic segmenter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmenterOptions {
    pub rest_speed: f64,
    pub move_speed: f64,
    pub contact_fraction: f64,
    /// A reach must end within this distance (m) of the object's origin.
    pub near_object: f64,
    /// Frames of the centred moving average applied to positions before differentiating.
    pub smoothing: usize,
}

impl Default for SegmenterOptions {
    fn default() -> Self {
        Self { rest_speed: 0.03, move_speed: 0.15, contact_fraction: 0.05, near_object: 0.30, smoothing: 9 }
    }
}

/// A segment: frame indices of the reach start and of contact (inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    pub start: usize,
    pub contact: usize,
}

/// Speeds (m/s) of a position track sampled at `rate_hz`, after a centred moving average.
pub fn speeds(positions: &[[f64; 3]], rate_hz: f64, smoothing: usize) -> Vec<f64> {
    let n = positions.len();
    let half = smoothing / 2;
    let smooth: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + half).min(n.saturating_sub(1)));
            let mut acc = [0.0; 3];
            for p in &positions[lo..=hi] {
                for k in 0..3 {
                    acc[k] += p[k];
                }
            }
            acc.map(|v| v / (hi - lo + 1) as f64)
        })
        .collect();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n.saturating_sub(1)));
            if a == b {
                return 0.0;
            }
            let d: f64 = (0..3).map(|k| (smooth[b][k] - smooth[a][k]).powi(2)).sum::<f64>().sqrt();
            d * rate_hz / (b - a) as f64
        })
        .collect()
}

/// Reach segments found from kinematics alone. `object_distance[i]` is the hand's distance to
/// the object at frame `i`.
pub fn kinematic_segments(positions: &[[f64; 3]], object_distance: &[f64], rate_hz: f64, options: &SegmenterOptions) -> Vec<Segment> {
    let v = speeds(positions, rate_hz, options.smoothing);
    let mut segments = Vec::new();
    let mut i = 0;
    while i < v.len() {
        // Next movement onset.
        let Some(onset) = (i..v.len()).find(|&k| v[k] > options.move_speed) else { break };
        let start = (i..onset).rev().find(|&k| v[k] < options.rest_speed).unwrap_or(i);
        // Peak, then the first minimum under a fraction of it.
        let mut peak_index = onset;
        let mut k = onset;
        while k + 1 < v.len() && v[k + 1] >= v[k] {
            k += 1;
        }
        peak_index = peak_index.max(k);
        let peak = v[peak_index];
        let mut contact = None;
        let mut k = peak_index;
        while k + 1 < v.len() {
            if v[k] < options.contact_fraction * peak && v[k + 1] >= v[k] {
                contact = Some(k);
                break;
            }
            k += 1;
        }
        let Some(contact) = contact else { break };
        if object_distance[contact] < options.near_object {
            segments.push(Segment { start, contact });
        }
        // Skip past this movement: wait until the speed settles under rest again.
        i = (contact..v.len()).find(|&k| v[k] < options.rest_speed).unwrap_or(v.len()).max(contact + 1);
    }
    segments
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_reaches_not_returns() {
        // Rest at 0, reach to 0.4 m (object at 0.45), hold, return, rest, reach again.
        let rate = 240.0;
        let mut x = Vec::new();
        let mj = |t: f64| t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
        let push = |x: &mut Vec<f64>, from: f64, to: f64, seconds: f64| {
            let n = (seconds * rate) as usize;
            for i in 0..n {
                x.push(from + (to - from) * mj(i as f64 / n as f64));
            }
        };
        for _ in 0..2 {
            push(&mut x, 0.0, 0.0, 0.5);
            push(&mut x, 0.0, 0.4, 0.9);
            push(&mut x, 0.4, 0.4, 0.3);
            push(&mut x, 0.4, 0.0, 0.8);
        }
        push(&mut x, 0.0, 0.0, 0.5);
        let positions: Vec<[f64; 3]> = x.iter().map(|&v| [v, 0.0, 0.0]).collect();
        let distance: Vec<f64> = x.iter().map(|&v| (0.45 - v).abs()).collect();
        let segments = kinematic_segments(&positions, &distance, rate, &SegmenterOptions::default());
        assert_eq!(segments.len(), 2, "{segments:?}");
        let period = ((0.5 + 0.9 + 0.3 + 0.8) * rate) as usize;
        for (j, s) in segments.iter().enumerate() {
            let true_start = j * period + (0.5 * rate) as usize;
            let true_contact = true_start + (0.9 * rate) as usize;
            assert!((s.start as i64 - true_start as i64).abs() < 15, "{s:?} vs {true_start}");
            assert!((s.contact as i64 - true_contact as i64).abs() < 15, "{s:?} vs {true_contact}");
        }
    }
}
