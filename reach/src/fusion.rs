//! Recursive Bayes over grasp classes with a sticky transition.
//!
//! State: the class the reach will end in. Between two observations `dt` apart the class stays
//! with probability `exp(-dt / switch_s)` and otherwise moves to any class uniformly (a subject
//! may change their mind; the network may have been wrong). Each frame's softmax output is taken
//! as a likelihood tempered by `dt / evidence_s`: consecutive frames of one reach are far from
//! independent, so 240 looks a second must not count as 240 independent votes.

use serde::{Deserialize, Serialize};

/// Parameters of the filter, in seconds so they mean the same at any frame rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// Mean time (s) between class switches of the transition model: the stickiness.
    pub switch_s: f64,
    /// Time (s) over which frames count as one independent observation.
    pub evidence_s: f64,
    /// Floor on a per-frame probability, so one confident wrong frame cannot zero a class.
    pub probability_floor: f64,
    /// The object-pose uncertainty (m, one sigma at the hand: see
    /// `HandInObject::position_uncertainty_m`) at which a frame's evidence counts half. A frame
    /// seen through an uncertain object frame is an unreliable look: its evidence is scaled by
    /// `1 / (1 + (sigma / uncertainty_scale_m)^2)`, so the posterior firms up, and the commit
    /// comes, later. 0 ignores the uncertainty.
    pub uncertainty_scale_m: f64,
    /// A moving object (a hand-over) adds its speed times this (s) to the uncertainty: where the
    /// hand will meet it is still open while it is carried, so the commit waits for it to slow.
    /// 0 ignores the object's motion. 0.2 s: on hand-over seed 41 (the design seed), 0.1-0.3 s
    /// moved the median first commit from 28 % to 68 % of the reach and the first commit's
    /// accuracy from 60 % to 94 %; 0.2 s keeps the commit before mid-reach.
    pub object_motion_s: f64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        Self {
            switch_s: 0.5,
            evidence_s: 0.05,
            probability_floor: 1e-4,
            uncertainty_scale_m: 0.15,
            object_motion_s: 0.2,
        }
    }
}

/// The fused posterior over classes of one reach.
#[derive(Debug, Clone, PartialEq)]
pub struct PosteriorFilter {
    config: FusionConfig,
    log_posterior: Vec<f64>,
    /// `exp` of each `log_posterior`, kept: the next update and every reader need it, and it
    /// was a third of the filter's cost to recompute.
    posterior: Vec<f64>,
    observations: usize,
}

impl PosteriorFilter {
    /// A filter over `classes` classes, starting uniform.
    pub fn new(classes: usize, config: FusionConfig) -> Self {
        let uniform = -(classes.max(1) as f64).ln();
        Self { config, log_posterior: vec![uniform; classes], posterior: vec![uniform.exp(); classes], observations: 0 }
    }

    /// Back to the uniform prior (a new reach).
    pub fn reset(&mut self) {
        let uniform = -(self.log_posterior.len().max(1) as f64).ln();
        self.log_posterior.iter_mut().for_each(|v| *v = uniform);
        self.posterior.iter_mut().for_each(|p| *p = uniform.exp());
        self.observations = 0;
    }

    /// Observations fused since the last reset.
    pub fn observations(&self) -> usize {
        self.observations
    }

    /// Fuses one frame's class probabilities, observed `dt_s` after the previous frame of the
    /// stream (for the first observation after a reset too: one frame of a 240 Hz stream is
    /// worth `1/240 / evidence_s` of an independent look, whenever it comes). Non-finite or
    /// mis-sized input is refused and leaves the state as it was.
    pub fn update(&mut self, probabilities: &[f32], dt_s: f64) -> Result<(), FusionError> {
        self.update_weighted(probabilities, dt_s, 1.0)
    }

    /// How much a frame seen with object-pose uncertainty `sigma_m` (at the hand) counts: 1 for
    /// a certain (mocap-tracked) object, falling towards 0 as the uncertainty grows.
    pub fn reliability(&self, sigma_m: f64) -> f64 {
        let scale = self.config.uncertainty_scale_m;
        if scale <= 0.0 || sigma_m <= 0.0 {
            return 1.0;
        }
        let ratio = sigma_m / scale;
        if ratio.is_finite() {
            1.0 / (1.0 + ratio * ratio)
        } else {
            0.0
        }
    }

    /// As [`update`](Self::update), the frame's evidence scaled by `reliability` (in [0, 1]; see
    /// [`reliability`](Self::reliability)).
    pub fn update_weighted(&mut self, probabilities: &[f32], dt_s: f64, reliability: f64) -> Result<(), FusionError> {
        let n = self.log_posterior.len();
        if probabilities.len() != n {
            return Err(FusionError::Classes { expected: n, got: probabilities.len() });
        }
        if !dt_s.is_finite() || dt_s < 0.0 {
            return Err(FusionError::Interval(dt_s));
        }
        if let Some(i) = probabilities.iter().position(|p| !p.is_finite() || *p < 0.0) {
            return Err(FusionError::Probability { class: i, value: probabilities[i] });
        }
        if !(0.0..=1.0).contains(&reliability) {
            return Err(FusionError::Reliability(reliability));
        }
        let weight = (dt_s / self.config.evidence_s).min(1.0) * reliability;
        let stay = if self.observations == 0 { 1.0 } else { (-dt_s / self.config.switch_s).exp() };
        let switch = (1.0 - stay) / n as f64;
        let floor = self.config.probability_floor;
        let log_floor = floor.ln(); // most of hundreds of classes are below the floor
        for ((log_p, p), observed) in self.log_posterior.iter_mut().zip(&self.posterior).zip(probabilities) {
            let predicted = (stay * p + switch).max(f64::MIN_POSITIVE).ln();
            let observed = f64::from(*observed);
            *log_p = predicted + weight * if observed > floor { observed.ln() } else { log_floor };
        }
        let max = self.log_posterior.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let log_sum = max + self.log_posterior.iter().map(|v| (v - max).exp()).sum::<f64>().ln();
        for (v, p) in self.log_posterior.iter_mut().zip(&mut self.posterior) {
            *v -= log_sum;
            *p = v.exp();
        }
        self.observations += 1;
        Ok(())
    }

    /// The fused class probabilities.
    pub fn posterior(&self) -> &[f64] {
        &self.posterior
    }

    /// The most probable class and its probability.
    pub fn best(&self) -> (usize, f64) {
        argmax(self.posterior())
    }

    /// The fused posterior summed per pre-shape (`class_preshape[c]` names class c's).
    pub fn preshape_posterior(&self, class_preshape: &[u32], preshapes: usize) -> Vec<f64> {
        marginal(self.posterior(), class_preshape, preshapes)
    }
}

/// Class probabilities summed per pre-shape.
pub fn marginal(class_probabilities: &[f64], class_preshape: &[u32], preshapes: usize) -> Vec<f64> {
    let mut out = vec![0.0; preshapes];
    for (p, &s) in class_probabilities.iter().zip(class_preshape) {
        if let Some(slot) = out.get_mut(s as usize) {
            *slot += p;
        }
    }
    out
}

/// Index and value of the largest entry (the first on ties; (0, 0) when empty).
pub fn argmax(values: &[f64]) -> (usize, f64) {
    let best =
        values.iter().copied().enumerate().fold((0, f64::NEG_INFINITY), |b, (i, v)| if v > b.1 { (i, v) } else { b });
    if values.is_empty() {
        (0, 0.0)
    } else {
        best
    }
}

/// Input the filter refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FusionError {
    #[error("{got} class probabilities for a filter over {expected} classes (a model of other dimensions)")]
    Classes { expected: usize, got: usize },
    #[error("time since the last observation is {0} s")]
    Interval(f64),
    #[error("class {class} has probability {value}")]
    Probability { class: usize, value: f32 },
    #[error("a frame's reliability is {0}, not in [0, 1]")]
    Reliability(f64),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consistent_evidence_accumulates_and_a_reset_forgets_it() {
        let mut filter = PosteriorFilter::new(3, FusionConfig { switch_s: 2.0, ..FusionConfig::default() });
        let frame = [0.5f32, 0.3, 0.2];
        filter.update(&frame, 1.0 / 240.0).unwrap();
        let after_one = filter.best();
        for _ in 0..48 {
            filter.update(&frame, 1.0 / 240.0).unwrap();
        }
        let (class, p) = filter.best();
        assert_eq!((after_one.0, class), (0, 0));
        assert!(p > after_one.1 && p > 0.85, "0.2 s of the same evidence is confident: {p}");
        filter.reset();
        assert!((filter.best().1 - 1.0 / 3.0).abs() < 1e-12 && filter.observations() == 0);
    }

    #[test]
    fn a_single_wrong_frame_does_not_flip_the_fused_answer() {
        let mut filter = PosteriorFilter::new(2, FusionConfig::default());
        for i in 0..60 {
            let frame = if i == 40 { [0.0f32, 1.0] } else { [0.7, 0.3] };
            filter.update(&frame, 1.0 / 240.0).unwrap();
            assert_eq!(filter.best().0, 0, "frame {i}");
        }
    }

    #[test]
    fn evidence_counts_per_second_not_per_frame() {
        // The same 0.5 s of evidence at 240 Hz and at 60 Hz gives about the same posterior.
        let run = |rate: f64| {
            let mut filter = PosteriorFilter::new(2, FusionConfig::default());
            for _ in 0..(rate * 0.5) as usize {
                filter.update(&[0.6, 0.4], 1.0 / rate).unwrap();
            }
            filter.best().1
        };
        let (fast, slow) = (run(240.0), run(60.0));
        assert!((fast - slow).abs() < 0.02, "{fast} vs {slow}");
    }

    #[test]
    fn bad_input_is_refused_and_changes_nothing() {
        let mut filter = PosteriorFilter::new(2, FusionConfig::default());
        filter.update(&[0.9, 0.1], 0.01).unwrap();
        let before = filter.clone();
        assert!(matches!(filter.update(&[f32::NAN, 0.1], 0.01), Err(FusionError::Probability { class: 0, .. })));
        assert_eq!(filter.update(&[0.5, 0.3, 0.2], 0.01), Err(FusionError::Classes { expected: 2, got: 3 }));
        assert!(filter.update(&[0.5, 0.5], f64::NAN).is_err());
        assert_eq!(filter, before);
        let m = marginal(&[0.1, 0.2, 0.7], &[1, 0, 1], 2);
        assert!((m[0] - 0.2).abs() < 1e-12 && (m[1] - 0.8).abs() < 1e-12, "{m:?}");
    }

    #[test]
    fn an_unreliable_frame_counts_less_and_a_certain_one_as_before() {
        let filter = PosteriorFilter::new(2, FusionConfig::default());
        let scale = FusionConfig::default().uncertainty_scale_m;
        assert_eq!(filter.reliability(0.0), 1.0, "a mocap-tracked object");
        assert!((filter.reliability(scale) - 0.5).abs() < 1e-12);
        assert_eq!(filter.reliability(f64::INFINITY), 0.0);
        let off = PosteriorFilter::new(2, FusionConfig { uncertainty_scale_m: 0.0, ..FusionConfig::default() });
        assert_eq!(off.reliability(0.3), 1.0, "0 ignores the uncertainty");
        let run = |reliability: f64| {
            let mut filter = PosteriorFilter::new(2, FusionConfig::default());
            for _ in 0..48 {
                filter.update_weighted(&[0.8, 0.2], 1.0 / 240.0, reliability).unwrap();
            }
            filter
        };
        let mut plain = PosteriorFilter::new(2, FusionConfig::default());
        for _ in 0..48 {
            plain.update(&[0.8, 0.2], 1.0 / 240.0).unwrap();
        }
        assert_eq!(run(1.0), plain, "full reliability is the plain update, to the bit");
        let (certain, half, none) = (run(1.0).best().1, run(0.5).best().1, run(0.0).best().1);
        assert!(certain > half && half > none, "{certain} {half} {none}");
        assert!((none - 0.5).abs() < 1e-12, "no evidence leaves the prior");
        let mut filter = run(1.0);
        let before = filter.clone();
        assert_eq!(filter.update_weighted(&[0.5, 0.5], 0.01, 1.5), Err(FusionError::Reliability(1.5)));
        assert!(filter.update_weighted(&[0.5, 0.5], 0.01, f64::NAN).is_err());
        assert_eq!(filter, before);
    }
}
