//! Declarative pipeline files (`pipelines/*.toml`).
//!
//! Three separate steps, as in dora's descriptors:
//! 1. **load** ([`load_pipeline`]): read a file and everything it includes into one spanned
//!    TOML tree, later files overriding earlier ones, then apply `--set node.key=value`
//!    overrides. Every value remembers the file, line and column it came from.
//! 2. **validate** (inside [`load_pipeline`]): turn the tree into a typed [`Pipeline`] against
//!    the node kinds the caller knows ([`NodeKindDescriptor`]), collecting *every* problem as a
//!    [`Diagnostic`] with its location and node id.
//! 3. **render** ([`graph`]): Mermaid and DOT pictures of a validated pipeline.
//!
//! This crate does no process or bus work; it only reads the files it is pointed at.

mod diagnostics;
pub mod graph;
pub mod hosts;
mod kinds;
mod load;
mod model;
mod ports;
mod realtime;
mod tree;
mod validate;

pub use diagnostics::{Diagnostic, Diagnostics, Location, SourceMap};
pub use kinds::{
    check_range, validate_checked_config_as, validate_config_as, validate_tagged_config, CheckRanges, ConfigIssue,
    NodeKindDescriptor, NodeRole, PortDescriptor, VariantValidator,
};
pub use load::{load_pipeline, parse_override, LoadOptions, Override, OverrideError};
pub use model::{BusSettings, Host, InputDecl, InputSource, NodeDecl, Pipeline, RestartPolicy, RestartWhen, Topic};
pub use ports::{In, OptIn, OptOut, Out};
pub use realtime::{cpus_online, machine_warnings, Realtime, Scheduling, WaitStrategy};

/// The TOML value type node configs are validated from (re-exported so node crates need no
/// TOML dependency of their own).
pub use toml::Value as TomlValue;
