//! Prediction from the reach so far, not from one frame.
//!
//! A per-frame classifier (MPFNet) answers each hand pose on its own: it flickers and has no
//! notion of confidence over time. This crate turns its per-frame posteriors into what a
//! prosthesis controller can act on:
//! - [`fusion::PosteriorFilter`]: a recursive Bayes (HMM forward) filter over grasp classes with
//!   a sticky transition, parameterised in seconds so it behaves the same at 240 Hz online and
//!   on the field's resampled points offline; no training.
//! - [`commit::CommitRule`]: commit to a pre-shape once the fused confidence and its margin over
//!   the runner-up pass thresholds; after a commit, flip only when the evidence reverses
//!   strongly and for long enough.
//! - [`onset::OnsetDetector`]: the reach start found causally from kinematics (the segmenter's
//!   rules, run on the past only), so a live rig without annotations resets the filter per
//!   reach.
//! - [`calibration`]: expected calibration error and reliability bins.
//! - [`score`]: figures along reaches (by tenth, commit time and accuracy, flips), shared by
//!   `mpf eval` and the online-eval node.
//!
//! Pure code: no I/O, no clock, no bus. The inference node and `mpf eval` both call it, so the
//! online and the offline figures come from the same lines.

pub mod calibration;
pub mod commit;
pub mod fusion;
pub mod onset;
pub mod score;
