//! `mpf recover`: a damaged recording's intact part as a complete MCAP.

use std::path::PathBuf;
use std::process::ExitCode;

/// Rewrite the intact part of a damaged recording as a complete MCAP file.
///
/// Rewrites the intact part of a damaged recording (cut off mid-write, a copy that stopped
/// short, or a killed logger's file from mpf before 2026-12-20: an unfinished chunk and no
/// footer, which Python `mcap`'s default reader refuses) as a complete MCAP file with a summary:
/// every intact message with its channel and schema, the metadata and attachments, and an
/// `mpf.recovered` record saying from where. The damaged file is only read.
///
/// Examples:
///   mpf recover recordings/runs/demo.mcap
///   mpf recover killed.mcap --out killed.recovered.mcap
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct RecoverArgs {
    /// The damaged recording.
    pub file: PathBuf,
    /// Where to write the complete file (default: `<stem>.recovered.mcap` beside it).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
}

pub fn execute(args: RecoverArgs) -> anyhow::Result<ExitCode> {
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        args.file.with_file_name(format!("{stem}.recovered.mcap"))
    });
    let report = recording_io::recover(&args.file, &out)?;
    match &report.damage {
        Some(damage) => println!("{}: {damage}", args.file.display()),
        None => println!("{}: complete already; copied as it is", args.file.display()),
    }
    println!(
        "{}: {} messages, {} metadata records, {} attachments",
        out.display(),
        report.messages,
        report.metadata,
        report.attachments
    );
    Ok(ExitCode::SUCCESS)
}
