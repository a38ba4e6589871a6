//! The object-pose-stub node: the object pose as an RGB pose estimator would report it,
//! derived from the mocap object pose with the error model of NOTES.md: a per-trial constant
//! bias (1-5 cm, 1-5 degrees), per-frame jitter, a 30 Hz camera, about 33 ms latency and
//! dropouts, all seeded. `passthrough` forwards mocap-grade poses at the mocap rate.
//!
//! The logic runs on capture time only (no wall clock): camera frames are taken on the mocap
//! clock and released once a mocap frame shows the latency has passed.

use bus_types::{MocapFrame, ObjectPoseEstimate, Pose, SampleFlags, TraceHeader, TrialAnnotation, TrialTimeline};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use pipeline_spec::{In, NodeKindDescriptor, NodeRole, OptIn, Out};
use seeded::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// What the stub gives: the RGB estimator's error model, or mocap-grade poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StubMode {
    /// Per-trial bias, per-frame jitter, the camera's rate, latency and dropouts.
    #[default]
    Estimated,
    /// The mocap object pose, every frame, without error.
    Passthrough,
}

/// `[nodes.<id>.config]` of an object-pose-stub; a field left out takes its default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub mode: StubMode,
    pub object_body: String,
    pub rate_hz: f64,
    pub latency_ms: f64,
    /// Per-trial bias ranges: translation (m) and rotation (degrees), drawn uniformly.
    pub bias_translation_m: [f64; 2],
    pub bias_rotation_deg: [f64; 2],
    /// Per-frame jitter sigmas.
    pub jitter_translation_m: f64,
    pub jitter_rotation_deg: f64,
    /// Share of camera frames with no estimate.
    pub dropout_probability: f64,
    /// How well the estimator knows its own error. Each estimate reports an uncertainty (one
    /// sigma of position and of rotation): the trial's bias size times a factor drawn per trial,
    /// log-normal with this sigma, plus the jitter's sigma. 0 reports the bias exactly; large
    /// values make the report carry little of the truth (a real estimator's score correlates
    /// with its error, not perfectly).
    pub uncertainty_spread: f64,
    pub seed: u64,
    /// Catalogue index of the object the estimator looks at, until a trial annotation
    /// (optional `trials` input) names the object of the current trial. A live rig without
    /// annotations sets it to the transformer's `object_id`: the transformer joins only
    /// estimates of the object it expresses the hand in.
    pub object_id: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            mode: StubMode::Estimated,
            object_body: "object".into(),
            rate_hz: 30.0,
            latency_ms: 33.0,
            bias_translation_m: [0.01, 0.05],
            bias_rotation_deg: [1.0, 5.0],
            jitter_translation_m: 0.003,
            jitter_rotation_deg: 0.5,
            dropout_probability: 0.03,
            uncertainty_spread: 0.5,
            seed: 1,
            object_id: 0,
        }
    }
}

impl pipeline_spec::CheckRanges for Config {
    fn check_ranges(&self) -> Result<(), pipeline_spec::ConfigIssue> {
        use pipeline_spec::check_range;
        check_range("rate_hz", self.rate_hz, 0.1, 10_000.0)?;
        check_range("latency_ms", self.latency_ms, 0.0, 10_000.0)?;
        for (i, v) in self.bias_translation_m.iter().enumerate() {
            check_range(&format!("bias_translation_m.{i}"), *v, 0.0, 1.0)?;
        }
        for (i, v) in self.bias_rotation_deg.iter().enumerate() {
            check_range(&format!("bias_rotation_deg.{i}"), *v, 0.0, 180.0)?;
        }
        check_range("bias_translation_m.1", self.bias_translation_m[1], self.bias_translation_m[0], 1.0)?;
        check_range("bias_rotation_deg.1", self.bias_rotation_deg[1], self.bias_rotation_deg[0], 180.0)?;
        check_range("jitter_translation_m", self.jitter_translation_m, 0.0, 1.0)?;
        check_range("jitter_rotation_deg", self.jitter_rotation_deg, 0.0, 180.0)?;
        check_range("dropout_probability", self.dropout_probability, 0.0, 1.0)?;
        check_range("uncertainty_spread", self.uncertainty_spread, 0.0, 10.0)
    }
}

/// The ports, declared once: the descriptor lists them and `main` opens them.
pub const MOCAP: In<MocapFrame> = In::new("mocap");
pub const TRIALS: OptIn<TrialAnnotation> = OptIn::new("trials");
pub const ESTIMATES: Out<ObjectPoseEstimate> = Out::new("object");

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "object-pose-stub",
    binary: "mpf-object-pose-stub",
    role: NodeRole::Transform,
    summary: "object pose as an RGB estimator would give it (bias, jitter, 30 Hz, latency, dropouts)",
    inputs: &[MOCAP.descriptor(), TRIALS.descriptor()],
    accepts_any_input: false,
    outputs: &[ESTIMATES.descriptor()],
    validate_config: pipeline_spec::validate_checked_config_as::<Config>,
};

/// The estimator stub's logic.
pub struct PoseEstimatorStub {
    config: Config,
    rng: Rng,
    bias: Isometry3<f64>,
    /// What the estimator reports of its own error this trial: sigmas of position (m) and
    /// rotation (rad).
    reported_sigma: (f32, f32),
    /// The trials announced; a camera frame belongs to the one its capture time falls in.
    timeline: TrialTimeline,
    /// The trial whose bias is drawn (a new trial draws a new one).
    bias_trial: Option<u32>,
    next_camera_ns: Option<u64>,
    /// Camera frames taken: the estimate stream is a source of its own (a 30 Hz camera), so its
    /// samples are numbered by camera frame and a consumer can count lost estimates.
    camera_frames: u64,
    pending: VecDeque<(u64, ObjectPoseEstimate)>,
    /// Biases drawn so far (each one's reported uncertainty has its own random stream).
    biases_drawn: u64,
}

impl PoseEstimatorStub {
    pub fn new(config: Config) -> Self {
        let mut stub = Self {
            rng: Rng::derive(config.seed, "object-pose-stub", 0),
            config,
            bias: Isometry3::identity(),
            reported_sigma: (0.0, 0.0),
            timeline: TrialTimeline::default(),
            bias_trial: None,
            next_camera_ns: None,
            camera_frames: 0,
            pending: VecDeque::new(),
            biases_drawn: 0,
        };
        stub.draw_bias();
        stub
    }

    fn draw_bias(&mut self) {
        let [t0, t1] = self.config.bias_translation_m;
        let [r0, r1] = self.config.bias_rotation_deg;
        let translation = self.rng.unit_vector() * self.rng.uniform(t0, t1);
        let rotation = UnitQuaternion::from_scaled_axis(self.rng.unit_vector() * self.rng.uniform(r0, r1).to_radians());
        self.bias = Isometry3::from_parts(translation.into(), rotation);
        // Its own random stream (per bias drawn), so the estimates are what they were before
        // the stub reported an uncertainty.
        let mut score = Rng::derive(self.config.seed, "object-pose-stub-uncertainty", self.biases_drawn);
        self.biases_drawn += 1;
        let factor = (self.config.uncertainty_spread * score.normal()).exp();
        let translation_sigma = translation.norm() * factor + self.config.jitter_translation_m;
        let rotation_sigma = rotation.angle() * factor + self.config.jitter_rotation_deg.to_radians();
        self.reported_sigma = (translation_sigma as f32, rotation_sigma as f32);
    }

    /// Continues the camera-frame numbering of an earlier start of this node (a restart), so a
    /// consumer counts what the restart lost instead of seeing numbers repeat.
    pub fn continue_numbering(&mut self, camera_frames: u64) {
        self.camera_frames = camera_frames;
    }

    /// Camera frames taken so far (the next estimate's `origin_seq`).
    pub fn camera_frames(&self) -> u64 {
        self.camera_frames
    }

    /// The current bias (for checks).
    pub fn bias(&self) -> &Isometry3<f64> {
        &self.bias
    }

    /// A trial was announced: from its first frame on, a new constant bias and its object.
    pub fn on_trial(&mut self, trial: &TrialAnnotation) {
        self.timeline.announce(*trial);
    }

    /// The object seen at `capture_ns` (drawing a new bias when a new trial has begun).
    fn object_at(&mut self, capture_ns: u64) -> u32 {
        let trial = self.timeline.at(capture_ns).map(|t| (t.trial, t.object_id));
        match trial {
            Some((index, object_id)) => {
                if self.bias_trial != Some(index) {
                    self.bias_trial = Some(index);
                    self.draw_bias();
                }
                object_id
            }
            None => self.config.object_id,
        }
    }

    /// Estimates released by this frame's capture time (in order).
    pub fn on_frame(&mut self, frame: &MocapFrame) -> Vec<ObjectPoseEstimate> {
        let now = frame.trace.capture_ns;
        let passthrough = self.config.mode == StubMode::Passthrough;
        let body = frame.bodies().iter().find(|b| b.name.as_string() == self.config.object_body);
        let period_ns = (1e9 / self.config.rate_hz.max(1.0)) as u64;
        let camera_due = passthrough || self.next_camera_ns.is_none_or(|t| now >= t);
        if camera_due {
            let object_id = self.object_at(now);
            self.next_camera_ns = Some(self.next_camera_ns.map(|t| t + period_ns).unwrap_or(now + period_ns).max(now));
            let mut estimate = ObjectPoseEstimate {
                trace: TraceHeader::new(self.camera_frames, now),
                object_id,
                flags: SampleFlags::empty(),
                available_ns: 0,
                pose: Pose::IDENTITY,
                translation_sigma_m: 0.0,
                rotation_sigma_rad: 0.0,
            };
            self.camera_frames += 1;
            let measured = body.filter(|b| b.is_valid()).and_then(|b| b.pose.to_isometry().ok());
            let dropped = !passthrough && self.rng.unit() < self.config.dropout_probability;
            if let (Some(pose), false) = (measured, dropped) {
                let estimated = if passthrough {
                    pose
                } else {
                    let jt = Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal())
                        * self.config.jitter_translation_m;
                    let jr = Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal())
                        * self.config.jitter_rotation_deg.to_radians();
                    let jitter = Isometry3::from_parts(jt.into(), UnitQuaternion::from_scaled_axis(jr));
                    pose * self.bias * jitter
                };
                estimate.pose = Pose::from_isometry(&estimated);
                estimate.flags = SampleFlags::VALID;
                if !passthrough {
                    (estimate.translation_sigma_m, estimate.rotation_sigma_rad) = self.reported_sigma;
                }
            }
            let latency_ns = if passthrough { 0 } else { (self.config.latency_ms * 1e6) as u64 };
            self.pending.push_back((now + latency_ns, estimate));
        }
        let mut out = Vec::new();
        while self.pending.front().is_some_and(|(due, _)| *due <= now) {
            let mut estimate = self.pending.pop_front().expect("front").1;
            // Released by this frame: a consumer may join it with the frames after this one.
            estimate.available_ns = now;
            out.push(estimate);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{FixedName, RigidBody};

    fn frame(seq: u64, capture_ns: u64) -> MocapFrame {
        let mut f = MocapFrame { trace: TraceHeader::new(seq, capture_ns), n_bodies: 1, ..Default::default() };
        f.bodies[0] = RigidBody {
            id: 2,
            flags: SampleFlags::VALID,
            name: FixedName::new("object"),
            pose: Pose { translation: [0.5, 0.2, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
            ..Default::default()
        };
        f
    }

    #[test]
    fn thirty_hertz_with_latency_bias_and_jitter() {
        let mut stub = PoseEstimatorStub::new(Config { dropout_probability: 0.0, ..Config::default() });
        let period = 1_000_000_000 / 240;
        let mut released = Vec::new();
        for i in 0..2400u64 {
            for e in stub.on_frame(&frame(i, i * period)) {
                released.push((i * period, e));
            }
        }
        // 10 s at 30 Hz, the last 33 ms still pending.
        assert!((298..=300).contains(&released.len()), "{}", released.len());
        for (released_at, e) in &released {
            let age = released_at - e.trace.capture_ns;
            assert!((33_000_000..33_000_000 + period + 1).contains(&age), "latency {age}");
            assert_eq!(e.available_ns, *released_at, "stamped with the releasing frame's capture time");
            assert_eq!(e.flags, SampleFlags::VALID);
        }
        // The bias is constant within the trial: the mean error is the bias's 1-5 cm.
        let mean: Vec<f64> = (0..3)
            .map(|k| released.iter().map(|(_, e)| e.pose.translation[k]).sum::<f64>() / released.len() as f64)
            .collect();
        let error = ((mean[0] - 0.5).powi(2) + (mean[1] - 0.2).powi(2) + mean[2].powi(2)).sqrt();
        assert!((0.009..=0.051).contains(&error), "bias {error}");
    }

    #[test]
    fn each_estimate_reports_its_uncertainty_and_passthrough_reports_none() {
        let exact = Config { uncertainty_spread: 0.0, latency_ms: 0.0, dropout_probability: 0.0, ..Config::default() };
        let mut stub = PoseEstimatorStub::new(exact.clone());
        let e = stub.on_frame(&frame(0, 0))[0];
        let bias = *stub.bias();
        assert!((f64::from(e.translation_sigma_m) - (bias.translation.vector.norm() + 0.003)).abs() < 1e-6);
        assert!((f64::from(e.rotation_sigma_rad) - (bias.rotation.angle() + 0.5f64.to_radians())).abs() < 1e-6);
        // Reporting costs the estimates nothing: the same poses as without the report.
        let mut spread = PoseEstimatorStub::new(Config { uncertainty_spread: 2.0, ..exact });
        let f = spread.on_frame(&frame(0, 0))[0];
        assert_eq!(f.pose, e.pose);
        assert_ne!(f.translation_sigma_m, e.translation_sigma_m);
        let mut passthrough = PoseEstimatorStub::new(Config { mode: StubMode::Passthrough, ..Config::default() });
        let p = passthrough.on_frame(&frame(0, 0))[0];
        assert_eq!((p.translation_sigma_m, p.rotation_sigma_rad), (0.0, 0.0), "mocap-grade");
    }

    #[test]
    fn dropouts_and_untracked_objects_give_invalid_estimates() {
        let mut stub =
            PoseEstimatorStub::new(Config { dropout_probability: 1.0, latency_ms: 0.0, ..Config::default() });
        let e = stub.on_frame(&frame(0, 0));
        assert_eq!(e.len(), 1);
        assert!(!e[0].flags.contains(SampleFlags::VALID));
        let mut stub = PoseEstimatorStub::new(Config { mode: StubMode::Passthrough, ..Config::default() });
        let mut untracked = frame(1, 10);
        untracked.bodies[0].flags = SampleFlags::empty();
        assert!(!stub.on_frame(&untracked)[0].flags.contains(SampleFlags::VALID));
        let exact = stub.on_frame(&frame(2, 20));
        assert_eq!(exact[0].pose.translation, [0.5, 0.2, 0.0], "passthrough is exact");
    }

    #[test]
    fn a_restart_continues_the_numbering() {
        let mut stub = PoseEstimatorStub::new(Config { latency_ms: 0.0, ..Config::default() });
        stub.continue_numbering(100);
        let released = stub.on_frame(&frame(0, 0));
        assert_eq!(released[0].trace.origin_seq, 100);
        assert_eq!(stub.camera_frames(), 101);
    }

    #[test]
    fn config_is_checked() {
        let bad: toml::Value = toml::from_str("mode = \"guess\"").unwrap();
        assert_eq!((DESCRIPTOR.validate_config)(&bad).unwrap_err().path, vec!["mode".to_string()]);
        for (text, path) in [
            ("dropout_probability = 7.0", "dropout_probability"),
            ("rate_hz = -30.0", "rate_hz"),
            ("latency_ms = nan", "latency_ms"),
            ("bias_translation_m = [0.05, 0.01]", "bias_translation_m.1"),
        ] {
            let bad: toml::Value = toml::from_str(text).unwrap();
            let issue = (DESCRIPTOR.validate_config)(&bad).unwrap_err();
            assert_eq!(issue.path.join("."), path, "{text}: {}", issue.message);
        }
    }
}
