//! The launcher behind `mpf run`, `mpf attach`, `mpf ps` and `mpf doctor`.
//!
//! - [`runs`]: a run's directory (`$MPF_RUN_DIR/<run_id>`: `run.json`, node specs, per-node
//!   logs, the bus root) and the listing of live runs.
//! - [`supervisor`]: spawns every node as its own process in its own process group (so a
//!   terminal's Ctrl-C reaches only the launcher) with a parent-death signal (so no node
//!   outlives a killed launcher), reaps every child, restarts per policy with doubling
//!   back-off, and shuts down in graph order with drain.
//! - [`launch`]: ties them together for a whole pipeline or an attached fragment.

pub mod doctor;
pub mod launch;
pub mod layout;
mod outcome;
mod realtime;
pub mod runs;
mod signals;
mod specs;
pub mod supervisor;

pub use launch::{attach_to_run, run_pipeline, LaunchOptions, RunOutcome};
pub use layout::RunLayout;
pub use runs::{default_run_root, find_run, list_runs, RunRecord};
pub use signals::{request_stop, stop_requests};
