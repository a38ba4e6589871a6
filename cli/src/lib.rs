//! The `mpf` command line: one module per subcommand, each turning its arguments into a call
//! of a library crate.

pub mod commands;
mod kinds;

pub use commands::{execute, Cli};
pub use kinds::{file_writers, node_kinds};
