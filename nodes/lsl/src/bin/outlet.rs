//! `mpf-lsl-outlet`: started by the launcher; see `mpf_lsl::outlet`.

use mpf_lsl::{OutletConfig, PredictionOutlet, OUTLET_DESCRIPTOR, PREDICTION};
use node_kit::{Next, Wake};

fn main() -> std::process::ExitCode {
    node_kit::run_node(OUTLET_DESCRIPTOR.kind, |ctx| {
        let config: OutletConfig = ctx.config()?;
        let source_id = format!("{}{}:{}", mpf_lsl::OWN_SOURCE_PREFIX, ctx.spec.run_id, ctx.spec.node_id);
        let mut outlet = PredictionOutlet::open(&config, &source_id)?;
        let predictions = ctx.input(&PREDICTION)?;
        if config.wait_for_consumers_s > 0.0 {
            tracing::info!(seconds = config.wait_for_consumers_s, "waiting for an LSL consumer before reporting ready");
            if !outlet.wait_for_consumers(config.wait_for_consumers_s) {
                tracing::warn!("no LSL consumer came; publishing anyway");
            }
        }
        tracing::info!(name = %config.name, "publishing predictions and commits over LSL");
        ctx.run(&[&predictions], |wake| {
            while let Some(sample) = predictions.receive()? {
                outlet.push(&sample.sample)?;
            }
            if wake == Wake::Shutdown {
                tracing::info!(pushed = outlet.pushed(), "done");
                return Ok(Next::Stop);
            }
            Ok(Next::Wait)
        })
    })
}
