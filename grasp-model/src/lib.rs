//! The model contract, in one place.
//!
//! What a hand pose becomes before a network sees it (the encoding and its quaternion sign
//! rule, the normalisation), how an object's model is fitted, and how it answers — for one
//! frame ([`FramePredictor`]) and for the reach so far ([`ReachPredictor`]: the causal onset
//! detector, temporal fusion and the commit rule of the `reach` crate around the per-frame
//! network). Training (`mpf train`, `mpf eval`), the kNN baseline, `mpf-bench` and the
//! inference node all call this crate, so the offline figures and the online outputs come from
//! the same lines (a parity test checks it).
//!
//! Pure: no I/O beyond what `mpfnet` does with model files, no clock, no bus.

pub mod baselines;
mod encoding;
pub mod end_pose;
mod fit;
mod frame;
mod reach_eval;
mod reach_predictor;
pub mod sequence;

pub use encoding::{encode, encode_field, EncodeError};
pub use fit::{fit_normalisation, fit_object, predict_classes, FittedObject};
pub use frame::{FrameOutput, FramePredictor};
pub use mpfnet::checkpoint::{InputKind, ModelFile, ObjectModel};
pub use reach_eval::{evaluate_reaches, ReachEvalSetup, ReachEvaluation, METHODS};
pub use reach_predictor::{ReachConfig, ReachOutput, ReachPredictor};
