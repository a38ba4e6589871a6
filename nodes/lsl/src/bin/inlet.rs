//! `mpf-lsl-inlet`: started by the launcher; see `mpf_lsl::inlet`.

use mpf_lsl::{InletConfig, InletRecorder, INLET_DESCRIPTOR};
use node_kit::{Next, Wake};
use std::collections::BTreeMap;
use std::time::Duration;

fn main() -> std::process::ExitCode {
    node_kit::run_node(INLET_DESCRIPTOR.kind, |ctx| {
        let config: InletConfig = ctx.config()?;
        let path = config.path_for(&ctx.spec.run_id, &ctx.spec.node_id);
        let metadata = BTreeMap::from([
            ("run_id".to_string(), ctx.spec.run_id.clone()),
            ("node".to_string(), ctx.spec.node_id.clone()),
            ("query".to_string(), config.query.clone()),
        ]);
        let mut recorder = Some(InletRecorder::create(config, &path, metadata)?);
        tracing::info!(file = %path.display(), "recording LSL streams");
        ctx.run(&[], |wake| {
            let Some(active) = recorder.as_mut() else { return Ok(Next::Stop) };
            active.step()?;
            if wake == Wake::Shutdown {
                let done = recorder.take().expect("present");
                let counts = done.counts();
                let file = done.finish()?;
                tracing::info!(file = %file.display(), ?counts, "LSL recording closed");
                return Ok(Next::Stop);
            }
            Ok(Next::WaitFor(Duration::from_millis(2)))
        })
    })
}
