//! `mpf`: the one user-facing binary. Thin: parse, call the library, print the error chain.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    node_kit::init_tracing();
    let cli = mpf::Cli::parse();
    match mpf::execute(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", node_kit::error_chain(&e));
            ExitCode::from(2)
        }
    }
}
