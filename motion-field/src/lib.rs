//! The motion prior field of the paper (NOTES.md, "The prior field"), as pure code.
//!
//! - [`segment`]: approach-grasp segments of a recording, from its trial annotations or from
//!   kinematics alone (the hand leaves rest; contact at the speed minimum near the object).
//! - [`field`]: each segment's retained window (first 10 % and last 30 % dropped), resampled
//!   uniformly in arc length, expressed in the object frame, labelled with its final grasp.
//! - [`cluster`]: the wrist grasp poses of each pre-shape into K manifolds (seeded k-means++
//!   under a pose metric; cluster pose = mean translation + eigenvector-averaged quaternion).
//! - [`augment`]: Gaussian noise on field points (the paper's) or an object-pose estimator's
//!   error model ([`estimator_error`]: a rigid bias per trial, jitter per camera frame).
//! - [`reach_statistics`]: a reach's kinematics as the literature measures them (time of peak
//!   speed, peak/mean speed, movement time, index of curvature).
//! - [`knn`]: the k-nearest-neighbour baseline under the same pose metric.
//! - [`eval`]: the `point`, `trial` and `subject` protocols and their metrics by progress.
//!
//! No I/O: recordings are read by the caller and handed in as frames and annotations.

pub mod augment;
pub mod cluster;
pub mod estimator_error;
pub mod eval;
pub mod field;
pub mod knn;
pub mod pose;
pub mod reach_statistics;
pub mod segment;

pub use cluster::{cluster_grasps, Clustering, PoseMetric};
pub use field::{build_field, FieldOptions, FieldPoint, ReachTrack, TrialData};
pub use pose::FieldPose;
