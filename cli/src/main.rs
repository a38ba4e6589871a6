//! `mpf`: the one user-facing binary. Thin: parse, call the library, print the error chain.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // `mpf check .. | head` ends quietly, as Unix tools do, instead of a panic on a closed pipe.
    // SAFETY: sets a signal disposition before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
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
