//! The synthetic motion-capture rig: human reach-to-grasp trials for the 19 YCB objects.
//!
//! The paper's capture data is not public, so every accuracy number of mpf is measured on
//! this rig's output. Every parameter comes from `NOTES.md` (of the paper folder) and was fixed
//! before anything was trained on it. Pure code: no I/O, no clock; the same
//! [`SessionOptions`] give the same frames.
//!
//! - [`grasps`]: 100 distinct wrist grasp poses per (object, pre-shape) pair.
//! - [`protocol`]: subjects, placements, the trial plan.
//! - [`kinematics`]: rest, reach (minimum-jerk transport through a pre-grasp via-point,
//!   rotation leading translation, wobble), contact hold, return.
//! - [`speed_profile`]: the kinematic families: the original minimum-jerk profile, and human
//!   profiles (asymmetric by the grasp's precision, corrective sub-movements, hesitations).
//! - [`handover`]: hand-over trials, the object carried by a giver until the receiver grasps it.
//! - [`session`]: the measurement model (noise, dropouts) and the frames of each trial.

pub mod grasps;
pub mod handover;
pub mod kinematics;
pub mod protocol;
pub mod random;
pub mod session;
pub mod speed_profile;

pub use handover::Scene;
pub use protocol::{SessionError, SessionOptions, TrialPlan};
pub use session::{Session, TrialRecording};
pub use speed_profile::KinematicFamily;
