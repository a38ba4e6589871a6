//! The two kinds as a pipeline file names them: their configs and descriptors. No liblsl here,
//! so the registry of node kinds (`mpf`) knows them without building liblsl (`liblsl` feature).

use bus_types::GraspPrediction;
use pipeline_spec::{In, NodeKindDescriptor, NodeRole};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[nodes.<id>.config]` of an lsl-outlet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutletConfig {
    /// The streams are `<name>-predictions` and `<name>-commits`.
    pub name: String,
    /// Before the node reports ready, wait this long (s) for an LSL consumer of the
    /// predictions, so a recorder started first misses nothing (the launcher waits for
    /// readiness: give `mpf run --ready-timeout` at least as long). 0: do not wait.
    pub wait_for_consumers_s: f64,
    /// The pre-shape names, in index order; empty: the YCB catalogue's (the shipped model's).
    pub preshapes: Vec<String>,
}

impl Default for OutletConfig {
    fn default() -> Self {
        Self { name: "mpf".into(), wait_for_consumers_s: 0.0, preshapes: Vec::new() }
    }
}

impl pipeline_spec::CheckRanges for OutletConfig {
    fn check_ranges(&self) -> Result<(), pipeline_spec::ConfigIssue> {
        if self.name.is_empty() {
            return Err(pipeline_spec::ConfigIssue { path: vec!["name".into()], message: "must not be empty".into() });
        }
        pipeline_spec::check_range("wait_for_consumers_s", self.wait_for_consumers_s, 0.0, 3600.0)
    }
}

pub const PREDICTION: In<GraspPrediction> = In::new("prediction");

pub const OUTLET_DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "lsl-outlet",
    binary: "mpf-lsl-outlet",
    role: NodeRole::Sink,
    summary: "predictions and commits -> Lab Streaming Layer streams (capture time on LSL's clock)",
    inputs: &[PREDICTION.descriptor()],
    accepts_any_input: false,
    outputs: &[],
    validate_config: pipeline_spec::validate_checked_config_as::<OutletConfig>,
};

/// `[nodes.<id>.config]` of an lsl-inlet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InletConfig {
    /// The MCAP written; `{run_id}` and `{node}` are replaced. An existing file is never
    /// overwritten.
    pub file: String,
    /// An LSL XPath predicate choosing the streams (`type='EMG'`, `name='Tobii'`); empty: all.
    pub query: String,
    /// Also record mpf's own outlets (source id `mpf:...`).
    pub include_own: bool,
    /// How often (s) to look for new streams.
    pub resolve_every_s: f64,
    /// How often (s) to measure the clock mapping again.
    pub clock_every_s: f64,
    /// How much (s) each inlet buffers while the node is busy (LSL's `max_buflen`).
    pub max_buffer_s: u32,
    /// The most samples read from one stream in one wake.
    pub max_chunk: usize,
    /// How often (ms) the file is flushed: a crash loses at most this much.
    pub flush_interval_ms: u64,
}

impl Default for InletConfig {
    fn default() -> Self {
        Self {
            file: "recordings/runs/{run_id}-lsl.mcap".into(),
            query: String::new(),
            include_own: false,
            resolve_every_s: 1.0,
            clock_every_s: 5.0,
            max_buffer_s: 360,
            max_chunk: 4096,
            flush_interval_ms: 250,
        }
    }
}

impl InletConfig {
    /// The file for a run.
    pub fn path_for(&self, run_id: &str, node: &str) -> PathBuf {
        PathBuf::from(self.file.replace("{run_id}", run_id).replace("{node}", node))
    }
}

impl pipeline_spec::CheckRanges for InletConfig {
    fn check_ranges(&self) -> Result<(), pipeline_spec::ConfigIssue> {
        use pipeline_spec::check_range;
        check_range("resolve_every_s", self.resolve_every_s, 0.05, 3600.0)?;
        check_range("clock_every_s", self.clock_every_s, 0.1, 3600.0)?;
        check_range("max_buffer_s", f64::from(self.max_buffer_s), 1.0, 86_400.0)?;
        check_range("max_chunk", self.max_chunk as f64, 1.0, 1e7)?;
        check_range("flush_interval_ms", self.flush_interval_ms as f64, 10.0, 600_000.0)
    }
}

pub const INLET_DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "lsl-inlet",
    binary: "mpf-lsl-inlet",
    role: NodeRole::Source,
    summary: "records other Lab Streaming Layer streams (EMG, EEG, markers) beside the run, on mpf's clock",
    inputs: &[],
    accepts_any_input: false,
    outputs: &[],
    validate_config: pipeline_spec::validate_checked_config_as::<InletConfig>,
};
