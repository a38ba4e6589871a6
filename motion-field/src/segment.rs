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
    /// A reach must end within this distance (m) of the object's origin...
    pub near_object: f64,
    /// ...and this much (m) closer to it than where it started.
    pub min_approach: f64,
    /// Seconds of the centred moving average applied to positions before differentiating
    /// (37.5 ms: 9 frames at 240 Hz, 3 at 100 Hz), so the speed means the same at any rate.
    pub smoothing_s: f64,
    /// A movement must stay above `move_speed` this long (s); shorter spikes (a tracker
    /// glitch, a subject change between trials) are not reaches.
    pub min_movement_s: f64,
}

impl Default for SegmenterOptions {
    fn default() -> Self {
        Self {
            rest_speed: 0.03,
            move_speed: 0.15,
            contact_fraction: 0.05,
            near_object: 0.45,
            min_approach: 0.05,
            smoothing_s: 0.0375,
            min_movement_s: 0.15,
        }
    }
}

/// A segment: frame indices of the reach start and of contact (inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    pub start: usize,
    pub contact: usize,
}

/// Positions with tracking dropouts bridged by linear interpolation (`valid[i]` false marks a
/// dropout); a held last position would read as the hand stopping, an early "contact".
pub fn bridge_dropouts(positions: &[[f64; 3]], valid: &[bool]) -> Vec<[f64; 3]> {
    let mut out = positions.to_vec();
    let mut i = 0;
    while i < out.len() {
        if valid[i] {
            i += 1;
            continue;
        }
        let gap_start = i;
        while i < out.len() && !valid[i] {
            i += 1;
        }
        let before = gap_start.checked_sub(1).map(|b| positions[b]);
        let after = (i < positions.len()).then(|| positions[i]);
        for (k, slot) in out[gap_start..i].iter_mut().enumerate() {
            *slot = match (before, after) {
                (Some(a), Some(b)) => {
                    let w = (k + 1) as f64 / (i - gap_start + 1) as f64;
                    [a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w, a[2] + (b[2] - a[2]) * w]
                }
                (Some(a), None) => a,
                (None, Some(b)) => b,
                (None, None) => *slot,
            };
        }
    }
    out
}

/// Speeds (m/s) of a position track sampled at `rate_hz`, after a centred moving average over
/// `smoothing_s` seconds.
pub fn speeds(positions: &[[f64; 3]], rate_hz: f64, smoothing_s: f64) -> Vec<f64> {
    let n = positions.len();
    let half = (smoothing_s * rate_hz / 2.0).max(0.0) as usize;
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

/// Where a movement that the segmenter starts at `start` (its last frame under the rest
/// speed) really began: back to the speed's local minimum. The speed grows slowly at first, so
/// the rest threshold is crossed some 25 ms after the hand began to move (synthetic rig).
pub fn movement_start(speeds: &[f64], start: usize) -> usize {
    let mut k = start.min(speeds.len().saturating_sub(1));
    while k > 0 && speeds[k - 1] <= speeds[k] {
        k -= 1;
    }
    k
}

/// The object counts as moving during a movement when its smoothed speed passes this (m/s):
/// far above a tracked object's jitter (under 0.01 m/s on the rig), far below a giver's transport.
pub const OBJECT_MOVING_SPEED: f64 = 0.05;

/// Reach segments found from kinematics alone, from the hand's and the object's positions
/// (world, `object[i]` at frame `i`). A reach starts when the hand itself moves (its own
/// speed); it ends at contact, where the hand comes to rest on the object: on a standing object
/// where the hand's speed falls, and when the object moved during the movement (a hand-over)
/// where the hand's speed relative to the object falls.
pub fn kinematic_segments(
    positions: &[[f64; 3]],
    object: &[[f64; 3]],
    rate_hz: f64,
    options: &SegmenterOptions,
) -> Vec<Segment> {
    // One track per frame: a shorter one limits both.
    let n = positions.len().min(object.len());
    let (positions, object) = (&positions[..n], &object[..n]);
    let object_distance: Vec<f64> = positions
        .iter()
        .zip(object)
        .map(|(h, o)| ((h[0] - o[0]).powi(2) + (h[1] - o[1]).powi(2) + (h[2] - o[2]).powi(2)).sqrt())
        .collect();
    let relative: Vec<[f64; 3]> =
        positions.iter().zip(object).map(|(h, o)| [h[0] - o[0], h[1] - o[1], h[2] - o[2]]).collect();
    let object_speed = speeds(object, rate_hz, options.smoothing_s);
    let relative_speed = speeds(&relative, rate_hz, options.smoothing_s);
    let v = speeds(positions, rate_hz, options.smoothing_s);
    let mut segments = Vec::new();
    let mut i = 0;
    while i < v.len() {
        // Next movement onset: fast for long enough.
        let min_frames = ((options.min_movement_s * rate_hz) as usize).max(1);
        let Some(onset) = (i..v.len()).find(|&k| {
            v[k] > options.move_speed
                && k + min_frames <= v.len()
                && v[k..k + min_frames].iter().all(|&s| s > options.move_speed)
        }) else {
            break;
        };
        let start = (i..onset).rev().find(|&k| v[k] < options.rest_speed).unwrap_or(i);
        let mut contact = contact_after(&v, onset, options.contact_fraction);
        // Until the hand's own speed settles (or the data ends), did the object move?
        let until = contact.unwrap_or(v.len() - 1);
        if object_speed[start..=until].iter().any(|&s| s > OBJECT_MOVING_SPEED) {
            // The approach relative to the object: from where it is fast (the hand may set off
            // while the object already comes towards it).
            let fast = (onset..=until).find(|&k| relative_speed[k] > options.move_speed);
            contact = fast.and_then(|k| contact_after(&relative_speed, k, options.contact_fraction));
            if contact.is_none() {
                // The hand carried the object (a return after a hand-over): not a reach.
                i = (onset..v.len()).find(|&k| v[k] < options.rest_speed).unwrap_or(v.len()).max(onset + 1);
                continue;
            }
        }
        let Some(contact) = contact else { break };
        // A reach ends near the object, at least `min_approach` closer than it started (a
        // return moves away from it).
        if object_distance[contact] < options.near_object
            && object_distance[contact] < object_distance[start] - options.min_approach
        {
            segments.push(Segment { start, contact });
        }
        // Skip past this movement: wait until the speed settles under rest again.
        i = (contact..v.len()).find(|&k| v[k] < options.rest_speed).unwrap_or(v.len()).max(contact + 1);
    }
    segments
}

/// The first speed minimum under `fraction` of the peak that follows `onset`.
fn contact_after(v: &[f64], onset: usize, fraction: f64) -> Option<usize> {
    let mut k = onset;
    while k + 1 < v.len() && v[k + 1] >= v[k] {
        k += 1;
    }
    let peak = v[k];
    while k + 1 < v.len() {
        if v[k] < fraction * peak && v[k + 1] >= v[k] {
            return Some(k);
        }
        k += 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dropouts_are_bridged_linearly() {
        let p = [[0.0, 0.0, 0.0], [9.0, 9.0, 9.0], [9.0, 9.0, 9.0], [3.0, 0.0, 0.0]];
        let bridged = bridge_dropouts(&p, &[true, false, false, true]);
        assert_eq!(bridged[1], [1.0, 0.0, 0.0]);
        assert_eq!(bridged[2], [2.0, 0.0, 0.0]);
    }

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
        let object = vec![[0.45, 0.0, 0.0]; positions.len()];
        let segments = kinematic_segments(&positions, &object, rate, &SegmenterOptions::default());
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

#[cfg(test)]
mod rig_tests {
    use super::*;
    use synthetic_rig::{Session, SessionOptions};

    /// The kinematic segmenter, given only the hand and object tracks of a continuous
    /// session, finds the rig's own trial markers.
    #[test]
    fn kinematic_segments_match_the_rig_markers() {
        let options = SessionOptions { seed: 21, max_trials: Some(40), ..Default::default() };
        let trials: Vec<_> = Session::new(&object_catalogue::Catalogue::ycb(), options).unwrap().collect();
        let mut raw = Vec::new();
        let mut valid = Vec::new();
        let mut objects = Vec::new();
        let mut markers = Vec::new();
        for trial in &trials {
            let offset = raw.len();
            markers.push((offset + trial.reach_start_frame, offset + trial.contact_frame));
            for frame in &trial.frames {
                raw.push(frame.bodies[0].pose.translation);
                valid.push(frame.bodies[0].is_valid());
                objects.push(frame.bodies[1].pose.translation);
            }
        }
        let positions = bridge_dropouts(&raw, &valid);
        let found = kinematic_segments(&positions, &objects, 240.0, &SegmenterOptions::default());
        let tolerance = (0.08 * 240.0) as i64; // 80 ms
        let mut matched = 0;
        for (start, contact) in &markers {
            if found.iter().any(|s| {
                (s.start as i64 - *start as i64).abs() <= tolerance
                    && (s.contact as i64 - *contact as i64).abs() <= tolerance
            }) {
                matched += 1;
            }
        }
        if (matched as f64) < 0.9 * markers.len() as f64 {
            for (start, contact) in &markers {
                if let Some(near) = found.iter().min_by_key(|s| (s.start as i64 - *start as i64).abs()) {
                    eprintln!(
                        "MISS? start {} contact {}",
                        near.start as i64 - *start as i64,
                        near.contact as i64 - *contact as i64
                    );
                }
            }
        }
        assert!(
            matched as f64 >= 0.9 * markers.len() as f64,
            "{matched} of {} trials found within 80 ms ({} segments)",
            markers.len(),
            found.len()
        );
        assert!(found.len() <= markers.len() + 2, "returns are not taken for reaches: {} segments", found.len());
    }
}
