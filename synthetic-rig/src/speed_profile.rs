//! How fast a reach covers its path: the rig's kinematic families.
//!
//! `minimum-jerk` is the rig's original profile (symmetric about its peak, NOTES.md). `human`
//! follows what reach-to-grasp studies report (`synthetic-rig/KINEMATICS.md` has the sources and
//! the rig's statistics beside them):
//! - the speed peaks before mid-reach and the deceleration is long, the more so the more
//!   precision the grasp needs: a precision grasp of a small object peaks at about 30 % of the
//!   movement, a power grasp of a large one at about 45 % (Jeannerod 1984; Marteniuk et al.
//!   1987);
//! - a share of reaches end in a corrective sub-movement near the object (Meyer et al. 1988), and
//!   a few hesitate: the hand slows almost to a stop early in the reach, then goes on.
//!
//! A profile is a sum of sub-movements, each a Beta-shaped speed bump: the speed of
//! `u^(a-1) (1-u)^(b-1)` over its own time span, which peaks at `(a-1)/(a+b-2)` of the span. With
//! `a = b = 3` a sub-movement is exactly minimum-jerk (`30 u^2 (1-u)^2`).

use crate::random::Rng;

/// Which speed profiles a session's reaches follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum KinematicFamily {
    /// The rig's original: a minimum-jerk profile through a slow pre-grasp via-point.
    #[default]
    MinimumJerk,
    /// Asymmetric profiles set by the grasp's precision, corrective sub-movements, hesitations.
    Human,
    /// Each trial draws one of the two (half and half).
    Mixture,
}

impl KinematicFamily {
    /// The name on the command line and in a recording's metadata.
    pub fn name(self) -> &'static str {
        match self {
            KinematicFamily::MinimumJerk => "minimum-jerk",
            KinematicFamily::Human => "human",
            KinematicFamily::Mixture => "mixture",
        }
    }

    /// The family of a name (`minimum-jerk`, `human`, `mixture`).
    pub fn from_name(name: &str) -> Option<Self> {
        [KinematicFamily::MinimumJerk, KinematicFamily::Human, KinematicFamily::Mixture]
            .into_iter()
            .find(|f| f.name() == name)
    }
}

impl ReachDemand {
    /// The demand of grasping an object with the smallest graspable size `smallest_m` in the
    /// pre-shape `preshape` (a catalogue name): precision grips (tripod, pinch, lateral) need
    /// more than a spherical grasp, power and hook grasps least; small objects more than large.
    pub fn of_grasp(preshape: &str, smallest_m: f64) -> Self {
        let grip = match preshape {
            "tripod" | "pinch" | "lateral" => 1.0,
            "spherical" => 0.4,
            _ => 0.0,
        };
        let smallness = ((0.09 - smallest_m) / 0.07).clamp(0.0, 1.0);
        Self { precision: 0.65 * grip + 0.35 * smallness }
    }

    /// How much longer than the rig's nominal duration the reach takes: precision lengthens a
    /// reach (Marteniuk et al. 1987), and the long, slow end of a human profile is mostly under
    /// the measuring threshold.
    pub fn duration_scale(&self) -> f64 {
        1.1 + 0.35 * self.precision.clamp(0.0, 1.0)
    }
}

/// What sets a human reach's timing: how much precision the grasp needs, in [0, 1] (0 a power
/// grasp of a large object, 1 a precision grip on a small one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachDemand {
    pub precision: f64,
}

/// Share of human reaches with a corrective sub-movement, at no and at full precision.
const CORRECTION_SHARE: [f64; 2] = [0.15, 0.35];
/// Share of human reaches with a hesitation early on.
const HESITATION_SHARE: f64 = 0.08;

/// One Beta-shaped sub-movement: it covers `amplitude` of the path between reach-time fractions
/// `start` and `start + duration`.
#[derive(Debug, Clone, PartialEq)]
struct SubMovement {
    start: f64,
    duration: f64,
    amplitude: f64,
    /// Cumulative shape at `TABLE` even steps of the span, from 0 to 1; and the Beta exponents
    /// for the exact speed between the steps.
    cumulative: Vec<f64>,
    a: f64,
    b: f64,
    norm: f64,
}

const TABLE: usize = 256;

impl SubMovement {
    fn new(start: f64, duration: f64, amplitude: f64, a: f64, b: f64) -> Self {
        let shape = |u: f64| u.powf(a - 1.0) * (1.0 - u).powf(b - 1.0);
        // Simpson on each table step (8 sub-steps): the shape is smooth.
        let mut cumulative = Vec::with_capacity(TABLE + 1);
        let mut total = 0.0;
        cumulative.push(0.0);
        for i in 0..TABLE {
            let (u0, u1) = (i as f64 / TABLE as f64, (i + 1) as f64 / TABLE as f64);
            let n = 8;
            let h = (u1 - u0) / n as f64;
            let mut sum = shape(u0) + shape(u1);
            for k in 1..n {
                sum += shape(u0 + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
            }
            total += sum * h / 3.0;
            cumulative.push(total);
        }
        cumulative.iter_mut().for_each(|c| *c /= total);
        Self { start, duration, amplitude, cumulative, a, b, norm: total }
    }

    /// The share of the path this sub-movement has covered at reach-time fraction `tau`: a cubic
    /// Hermite between table steps, with the exact speed as its slopes (smooth speed, no steps).
    fn covered(&self, tau: f64) -> f64 {
        let u = ((tau - self.start) / self.duration).clamp(0.0, 1.0);
        let x = u * TABLE as f64;
        let i = (x.floor() as usize).min(TABLE - 1);
        let s = x - i as f64;
        let h = 1.0 / TABLE as f64;
        let speed = |u: f64| u.powf(self.a - 1.0) * (1.0 - u).powf(self.b - 1.0) / self.norm;
        let (p0, p1) = (self.cumulative[i], self.cumulative[i + 1]);
        let (m0, m1) = (speed(i as f64 * h) * h, speed((i + 1) as f64 * h) * h);
        let (s2, s3) = (s * s, s * s * s);
        let value =
            (2.0 * s3 - 3.0 * s2 + 1.0) * p0 + (s3 - 2.0 * s2 + s) * m0 + (-2.0 * s3 + 3.0 * s2) * p1 + (s3 - s2) * m1;
        self.amplitude * value
    }
}

/// A human reach's progress along its path over reach time.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanProfile {
    movements: Vec<SubMovement>,
    /// Reach-time fraction of the primary movement's speed peak (for checks and reports).
    pub peak_time: f64,
    pub corrective: bool,
    pub hesitant: bool,
}

impl HumanProfile {
    /// Draws a profile for a reach of this demand.
    pub fn draw(demand: ReachDemand, rng: &mut Rng) -> Self {
        let precision = demand.precision.clamp(0.0, 1.0);
        // The primary movement's shape: Beta(3, 3.3) (peak at 47 % of its span) for a power
        // grasp of a large object, towards Beta(2.5, 8) (18 %) for a precision grip on a small
        // one; measured as the literature measures (onset and end at 5 % of the peak, which
        // trims the long tail), that is about 48 % and 28 % of the movement.
        let a = 3.0 - 0.5 * precision;
        let b = (3.3 + 4.7 * precision) * (0.1 * rng.normal().clamp(-2.0, 2.0)).exp();
        let peak_time = (a - 1.0) / (a + b - 2.0);
        let correction_share = CORRECTION_SHARE[0] + (CORRECTION_SHARE[1] - CORRECTION_SHARE[0]) * precision;
        let corrective = rng.unit() < correction_share;
        let hesitant = rng.unit() < HESITATION_SHARE;
        let mut movements = Vec::new();
        // A correction covers the last 2-6 % of the path, starting before the primary ends.
        let (primary_end, corrected) =
            if corrective { (rng.uniform(0.78, 0.9), rng.uniform(0.02, 0.06)) } else { (1.0, 0.0) };
        if hesitant {
            // The first 15-35 % of the path, a near-stop of 6-12 % of the reach, then the rest.
            let first = rng.uniform(0.15, 0.35);
            let split = rng.uniform(0.25, 0.35) * primary_end;
            let resume = split + rng.uniform(0.06, 0.12) * primary_end;
            movements.push(SubMovement::new(0.0, split, first * (1.0 - corrected), 3.0, 3.0));
            movements.push(SubMovement::new(resume, primary_end - resume, (1.0 - first) * (1.0 - corrected), a, b));
        } else {
            movements.push(SubMovement::new(0.0, primary_end, 1.0 - corrected, a, b));
        }
        if corrective {
            let start = primary_end - rng.uniform(0.0, 0.03);
            movements.push(SubMovement::new(start, 1.0 - start, corrected, 3.0, 3.0));
        }
        Self { movements, peak_time, corrective, hesitant }
    }

    /// The share of the path covered at reach-time fraction `tau` (0 at 0, 1 at 1).
    pub fn progress(&self, tau: f64) -> f64 {
        self.movements.iter().map(|m| m.covered(tau)).sum::<f64>().clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn speed(profile: &HumanProfile, tau: f64) -> f64 {
        let h = 1e-4;
        (profile.progress((tau + h).min(1.0)) - profile.progress((tau - h).max(0.0))) / (2.0 * h)
    }

    #[test]
    fn a_symmetric_sub_movement_is_minimum_jerk() {
        let m = SubMovement::new(0.0, 1.0, 1.0, 3.0, 3.0);
        for i in 0..=100 {
            let t = i as f64 / 100.0;
            let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
            assert!((m.covered(t) - s).abs() < 1e-9, "at {t}: {} vs {s}", m.covered(t));
        }
    }

    #[test]
    fn precision_moves_the_peak_earlier_and_every_profile_ends_at_its_grasp() {
        let peak_of = |p: &HumanProfile| {
            (0..1000).map(|i| i as f64 / 1000.0).fold((0.0, 0.0), |best, t| {
                let v = speed(p, t);
                if v > best.1 {
                    (t, v)
                } else {
                    best
                }
            })
        };
        let mut by_demand = Vec::new();
        for precision in [0.0, 1.0] {
            let mut peaks = Vec::new();
            for trial in 0..200 {
                let mut rng = Rng::derive(3, "profile-test", trial);
                let p = HumanProfile::draw(ReachDemand { precision }, &mut rng);
                assert_eq!(p.progress(0.0), 0.0);
                assert!((p.progress(1.0) - 1.0).abs() < 1e-9, "ends on the grasp");
                // Never backwards.
                assert!((1..=200).all(|i| p.progress(i as f64 / 200.0) + 1e-12 >= p.progress((i - 1) as f64 / 200.0)));
                if !p.hesitant {
                    peaks.push(peak_of(&p).0);
                }
            }
            peaks.sort_by(f64::total_cmp);
            by_demand.push(peaks[peaks.len() / 2]);
        }
        // The raw speed peak; measured by the literature's rule (5 % of the peak trims the long
        // tail) these are about 48 % and 28 % (motion-field's tests measure them so).
        let (power, precision) = (by_demand[0], by_demand[1]);
        assert!((0.42..=0.52).contains(&power), "power grasps peak at {power}");
        assert!((0.12..=0.22).contains(&precision), "precision grips peak at {precision}");
    }
}
