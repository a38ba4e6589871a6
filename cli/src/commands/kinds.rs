//! `mpf kinds`: the node kinds this build knows.

use std::process::ExitCode;

/// List node kinds with their inputs, outputs and binaries.
#[derive(Debug, clap::Args)]
pub struct KindsArgs {}

pub fn execute(_args: KindsArgs) -> anyhow::Result<ExitCode> {
    for kind in crate::node_kinds() {
        println!("{}  ({:?}, binary {})\n    {}", kind.kind, kind.role, kind.binary, kind.summary);
        for port in kind.inputs {
            println!("    input  {:<16} {}{}", port.name, port.ty, if port.required { "" } else { " (optional)" });
        }
        if kind.accepts_any_input {
            println!("    inputs: any names and types, `*` for every topic");
        }
        for port in kind.outputs {
            println!("    output {:<16} {}", port.name, port.ty);
        }
    }
    Ok(ExitCode::SUCCESS)
}
