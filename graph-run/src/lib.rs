//! Pipelines run from a library: a pipeline file made ready for a run on this machine
//! ([`load_for_run`]: overrides, the settings of a fast replay, what it needs from the disk and
//! shared memory), and the online evaluation ([`evaluate_online`]: a recorded session replayed
//! through the graph and scored beside the same model offline). The CLI, Python and the
//! closed-loop evaluation call the same code; none of it parses arguments.

mod online;
mod preflight;
mod prepare;
mod report;

pub use online::{evaluate_online, OnlineEvaluation, OnlineRequest, DEFAULT_PIPELINE};
pub use prepare::{load, load_for_run};
pub use report::AGREEMENT_POINTS;
