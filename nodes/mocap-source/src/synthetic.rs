//! `backend = "synthetic"`: the synthetic rig streamed live, trial after trial.

use crate::schedule::SourceItem;
use serde::{Deserialize, Serialize};
use synthetic_rig::{KinematicFamily, Scene, Session, SessionOptions};

/// `backend = "synthetic"`: the same trials `mpf synth` writes for the same options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyntheticConfig {
    pub seed: u64,
    pub subjects: u32,
    /// Objects to include (names or short names); all 19 when empty.
    pub objects: Vec<String>,
    /// Stop after this many trials (default: the whole plan, every grasp once).
    pub trials: Option<usize>,
    pub grasps_per_pair: usize,
    /// Frame rate (120, 240 or 360 Hz).
    pub rate_hz: f64,
    /// Pace factor (1 = real time); 0 = as fast as possible.
    pub speed: f64,
    /// Start the session again when it ends.
    #[serde(rename = "loop")]
    pub loop_playback: bool,
    /// The reaches' speed profiles: `minimum-jerk` (the rig's original), `human` (asymmetric by
    /// the grasp's precision, corrective sub-movements, hesitations) or `mixture`.
    pub kinematics: String,
    /// `table` (the object stands still) or `handover` (a giver carries it to the receiver,
    /// who grasps it while it moves; a third body, `giver`, is the giver's hand).
    pub scene: String,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            subjects: 8,
            objects: Vec::new(),
            trials: None,
            grasps_per_pair: 100,
            rate_hz: 240.0,
            speed: 1.0,
            loop_playback: false,
            kinematics: KinematicFamily::MinimumJerk.name().to_string(),
            scene: Scene::Table.name().to_string(),
        }
    }
}

impl SyntheticConfig {
    pub fn session_options(&self) -> SessionOptions {
        SessionOptions {
            seed: self.seed,
            subjects: self.subjects,
            objects: self.objects.clone(),
            grasps_per_pair: self.grasps_per_pair,
            max_trials: self.trials,
            rate_hz: self.rate_hz,
            // An unknown name is refused by `check`.
            kinematics: KinematicFamily::from_name(&self.kinematics).unwrap_or_default(),
            scene: Scene::from_name(&self.scene).unwrap_or_default(),
            ..Default::default()
        }
    }

    /// Checks the options by planning the session (unknown objects, bad rates, unknown
    /// kinematics).
    pub fn check(&self) -> Result<(), synthetic_rig::SessionError> {
        if KinematicFamily::from_name(&self.kinematics).is_none() {
            return Err(synthetic_rig::SessionError::UnknownKinematics(self.kinematics.clone()));
        }
        if Scene::from_name(&self.scene).is_none() {
            return Err(synthetic_rig::SessionError::UnknownScene(self.scene.clone()));
        }
        Session::new(&object_catalogue::Catalogue::ycb(), self.session_options()).map(|_| ())
    }
}

/// The items of one trial: its annotation, then its frames.
pub fn trial_items(trial: &synthetic_rig::TrialRecording) -> Vec<SourceItem> {
    let mut items = Vec::with_capacity(trial.frames.len() + 1);
    items.push(SourceItem::Trial(trial.annotation));
    items.extend(trial.frames.iter().copied().map(SourceItem::Frame));
    items
}
