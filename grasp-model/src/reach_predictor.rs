//! The reach so far: per-frame posteriors fused over the current reach, and the commit.
//!
//! One `ReachPredictor` per stream of hand samples. It finds the reach start causally
//! ([`reach::onset`]), fuses the per-frame class posteriors of that reach ([`reach::fusion`]) and
//! applies the commit rule ([`reach::commit`]). Posteriors of the last `replay_s` are kept, so
//! the samples between the true start and the moment the onset is recognised (the detector needs
//! `min_movement_s` of movement) still count. A new object resets everything; so does a new
//! reach. Memory is bounded whatever the stream.

use crate::end_pose::EndPoseConfig;
use crate::frame::FrameOutput;
use mpfnet::checkpoint::ObjectModel;
use reach::commit::{CommitConfig, CommitEvent, CommitRule};
use reach::fusion::{argmax, FusionConfig, PosteriorFilter};
use reach::onset::{InWorld, OnsetConfig, OnsetDetector, OnsetEvent, Phase};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Everything the reach predictor can be told.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReachConfig {
    pub fusion: FusionConfig,
    pub commit: CommitConfig,
    pub onset: OnsetConfig,
    /// Posteriors kept (s) for replay into a reach recognised late.
    pub replay_s: f64,
    /// How far the sequence head's regressed end pose is trusted.
    pub end_pose: EndPoseConfig,
}

impl Default for ReachConfig {
    fn default() -> Self {
        Self {
            fusion: FusionConfig::default(),
            commit: CommitConfig::default(),
            onset: OnsetConfig::default(),
            replay_s: 0.6,
            end_pose: EndPoseConfig::default(),
        }
    }
}

/// What the predictor says after one sample, while a reach is under way or has reached contact.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachOutput {
    /// Capture time of the reach start (recognised causally).
    pub reach_start_ns: u64,
    /// Whether the reach has reached contact (the fused answer no longer changes).
    pub at_contact: bool,
    /// The fused class and its probability.
    pub class: usize,
    pub class_probability: f64,
    /// The fused pre-shape (index into the model's pre-shapes) and its probability.
    pub preshape: u32,
    pub preshape_confidence: f64,
    /// The fused posterior per pre-shape.
    pub preshape_posterior: Vec<f64>,
    /// The committed pre-shape, if the rule has committed.
    pub committed: Option<u32>,
    pub event: CommitEvent,
    pub flips: u32,
}

/// The per-stream state.
#[derive(Debug, Clone)]
pub struct ReachPredictor {
    config: ReachConfig,
    preshapes: usize,
    object_id: Option<u32>,
    onset: OnsetDetector,
    filter: Option<PosteriorFilter>,
    commit: CommitRule,
    /// Recent (capture time, posterior, object-pose uncertainty at the hand) of usable frames,
    /// for replay at a late-recognised onset.
    recent: VecDeque<(u64, Vec<f32>, f64)>,
    last: Option<ReachOutput>,
    /// When on, every fusion step's (capture time, dt, pre-shape posterior), for an evaluation
    /// that replays other commit thresholds over the same posteriors; drained by `take_steps`.
    recorded_steps: Option<Vec<(u64, f64, Vec<f64>)>>,
}

impl ReachPredictor {
    pub fn new(config: ReachConfig, preshapes: usize) -> Self {
        Self {
            config,
            preshapes,
            object_id: None,
            onset: OnsetDetector::new(config.onset),
            filter: None,
            commit: CommitRule::new(config.commit),
            recent: VecDeque::new(),
            last: None,
            recorded_steps: None,
        }
    }

    /// Records every fusion step until `take_steps` (off by default: a node never drains them).
    pub fn record_steps(&mut self) {
        self.recorded_steps.get_or_insert_with(Vec::new);
    }

    /// The fusion steps recorded since the last call (a new reach starts with its own).
    pub fn take_steps(&mut self) -> Vec<(u64, f64, Vec<f64>)> {
        self.recorded_steps.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// Forgets everything (a new object, a new trial).
    pub fn reset(&mut self) {
        let recording = self.recorded_steps.is_some();
        *self = Self::new(self.config, self.preshapes);
        if recording {
            self.record_steps();
        }
    }

    /// The reach phase the detector is in.
    pub fn phase(&self) -> Phase {
        self.onset.phase()
    }

    /// One hand sample of `model`'s object, captured at `t_ns`: its position in the object
    /// frame (None if not usable) and the network's answer for it (None if the sample was not
    /// usable or the output not finite). Returns the fused state while a reach is under way or
    /// at contact; None at rest, between reaches, or after a reach that timed out. The object
    /// pose is taken as certain (mocap-tracked); see [`observe_uncertain`](Self::observe_uncertain).
    pub fn observe(
        &mut self,
        model: &ObjectModel,
        t_ns: u64,
        position: Option<[f64; 3]>,
        frame: Option<&FrameOutput>,
    ) -> Option<ReachOutput> {
        self.observe_uncertain(model, t_ns, position, frame, 0.0)
    }

    /// As [`observe`](Self::observe), the object pose uncertain by `object_sigma_m` at the hand
    /// (`HandInObject::position_uncertainty_m`): the frame's evidence counts for less
    /// (`FusionConfig::uncertainty_scale_m`), so an uncertain object frame delays the commit.
    pub fn observe_uncertain(
        &mut self,
        model: &ObjectModel,
        t_ns: u64,
        position: Option<[f64; 3]>,
        frame: Option<&FrameOutput>,
        object_sigma_m: f64,
    ) -> Option<ReachOutput> {
        self.observe_in_world(model, t_ns, (position, None), frame, object_sigma_m)
    }

    /// As [`observe_uncertain`](Self::observe_uncertain), with where the hand and the object are
    /// in the world (`HandInObject::object_in_world`): a moving object (a hand-over) does not
    /// start a reach while the hand rests ([`reach::onset`]).
    pub fn observe_in_world(
        &mut self,
        model: &ObjectModel,
        t_ns: u64,
        (position, world): (Option<[f64; 3]>, Option<InWorld>),
        frame: Option<&FrameOutput>,
        object_sigma_m: f64,
    ) -> Option<ReachOutput> {
        if self.object_id != Some(model.object_id) {
            self.reset();
            self.object_id = Some(model.object_id);
        }
        let frame = frame.filter(|f| f.is_finite() && f.probabilities.len() == model.classes());
        // The interval since the previous usable frame: what this frame's evidence is worth.
        let frame_dt_s = self.recent.back().map(|(t, _, _)| t_ns.saturating_sub(*t) as f64 * 1e-9);
        let event = self.onset.update_in_world(t_ns, position, world);
        let object_sigma_m = self.with_object_motion(object_sigma_m);
        if let Some(f) = frame {
            self.recent.push_back((t_ns, f.probabilities.clone(), object_sigma_m));
        }
        let horizon = (self.config.replay_s * 1e9) as u64;
        while self.recent.front().is_some_and(|(t, _, _)| t_ns.saturating_sub(*t) > horizon) {
            self.recent.pop_front();
        }
        match event {
            OnsetEvent::ReachStarted { start_ns } => {
                let mut filter = PosteriorFilter::new(model.classes(), self.config.fusion);
                self.commit.reset();
                // Replay what was seen since the start, then carry on live.
                // Each frame's evidence is worth the interval since the frame before it.
                let replay: Vec<(u64, u64, Vec<f32>, f64)> = self
                    .recent
                    .iter()
                    .zip(self.recent.iter().skip(1))
                    .filter(|(_, (t, _, _))| *t >= start_ns)
                    .map(|((before, _, _), (t, p, sigma))| (*t, t - before, p.clone(), *sigma))
                    .collect();
                self.filter = None;
                self.last = None;
                for (t, dt_ns, p, sigma) in &replay {
                    self.fuse(&mut filter, model, *t, (*dt_ns as f64 * 1e-9, *sigma), p, start_ns);
                }
                self.filter = Some(filter);
                return self.last.clone();
            }
            OnsetEvent::TimedOut => {
                self.filter = None;
                self.last = None;
                return None;
            }
            OnsetEvent::Contact { .. } => {
                // The hand closes now: the rule takes the fused pre-shape (if so configured).
                let last = self.last.as_mut()?;
                let event = self.commit.decide_at_contact(&last.preshape_posterior);
                last.at_contact = true;
                last.event = event;
                last.committed = self.commit.committed();
                last.flips = self.commit.flips();
                return Some(last.clone());
            }
            OnsetEvent::None => {}
        }
        match self.onset.phase() {
            Phase::Reaching { start_ns } => {
                if let (Some(mut filter), Some(f), Some(dt)) = (self.filter.take(), frame, frame_dt_s) {
                    self.fuse(&mut filter, model, t_ns, (dt, object_sigma_m), &f.probabilities, start_ns);
                    self.filter = Some(filter);
                }
                self.last.clone()
            }
            Phase::Contact { .. } => self.last.as_mut().map(|l| {
                l.at_contact = true;
                l.event = l.committed.map(CommitEvent::Holding).unwrap_or(CommitEvent::Undecided);
                l.clone()
            }),
            Phase::Idle | Phase::TimedOut { .. } => None,
        }
    }

    /// The frame's uncertainty with a carried object's: where the hand will meet it is still
    /// open. A standing object's jitter is no motion: its frames keep their plain update, bit
    /// for bit.
    fn with_object_motion(&self, object_sigma_m: f64) -> f64 {
        let object_speed = self.onset.object_speed();
        if object_speed > self.config.onset.object_moving_speed {
            object_sigma_m + object_speed * self.config.fusion.object_motion_s
        } else {
            object_sigma_m
        }
    }

    fn fuse(
        &mut self,
        filter: &mut PosteriorFilter,
        model: &ObjectModel,
        t_ns: u64,
        (dt, object_sigma_m): (f64, f64),
        probabilities: &[f32],
        start_ns: u64,
    ) {
        let reliability = filter.reliability(object_sigma_m);
        if filter.update_weighted(probabilities, dt, reliability).is_err() {
            return;
        }
        let posterior = filter.posterior();
        let (class, class_probability) = argmax(posterior);
        let preshapes = reach::fusion::marginal(posterior, &model.class_preshape, self.preshapes);
        let (preshape, preshape_confidence) = argmax(&preshapes);
        let event = self.commit.update(&preshapes, dt);
        if let Some(steps) = &mut self.recorded_steps {
            steps.push((t_ns, dt, preshapes.clone()));
        }
        self.last = Some(ReachOutput {
            reach_start_ns: start_ns,
            at_contact: false,
            class,
            class_probability,
            preshape: preshape as u32,
            preshape_confidence,
            preshape_posterior: preshapes,
            committed: self.commit.committed(),
            event,
            flips: self.commit.flips(),
        });
    }
}
