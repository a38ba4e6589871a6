//! `mpf-mpfnet-infer`: started by the launcher; see the library for the logic.

use anyhow::Context;
use mpf_mpfnet_infer::{Config, GraspPredictor, DESCRIPTOR};
use mpfnet::checkpoint::ModelFile;
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        // A model that does not load (missing, not ours, dimensions that do not chain) stops
        // the node at start-up with the reason, before any sample is touched.
        let model = ModelFile::load(&config.model).with_context(|| {
            format!("mpfnet-infer cannot use {}; train one with `mpf train`", config.model.display())
        })?;
        tracing::info!(model = %config.model.display(), objects = model.objects.len(), input = model.input.name(), k = model.k, "model loaded");
        let mut predictor = GraspPredictor::new(model, config.reach)
            .map_err(|e| anyhow::anyhow!("mpfnet-infer cannot use {}: {e}", config.model.display()))?;
        let hand = ctx.input(&mpf_mpfnet_infer::HAND)?;
        let prediction = ctx.output(&mpf_mpfnet_infer::PREDICTION)?;
        ctx.run(&[&hand], |_wake| {
            while let Some(sample) = hand.receive()? {
                prediction.send(predictor.predict(&sample.sample), sample.recv_ns)?;
            }
            Ok(Next::Wait)
        })?;
        tracing::info!(?predictor.stats, "inference done");
        Ok(())
    })
}
