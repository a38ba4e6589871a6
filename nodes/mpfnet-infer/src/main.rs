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
        // What is queued (a replay at full speed, a stall) goes through the networks together:
        // the same bits as one by one, at a fraction of the cost per sample.
        let (mut queued, mut received_at, mut predictions) = (Vec::new(), Vec::new(), Vec::new());
        ctx.run(&[&hand], |_wake| loop {
            queued.clear();
            received_at.clear();
            while queued.len() < mpf_mpfnet_infer::MAX_QUEUED {
                let Some(sample) = hand.receive()? else { break };
                queued.push(sample.sample);
                received_at.push(sample.recv_ns);
            }
            if queued.is_empty() {
                return Ok(Next::Wait);
            }
            predictions.clear();
            predictor.predict_queued(&queued, &mut predictions);
            for (p, recv_ns) in predictions.drain(..).zip(&received_at) {
                prediction.send(p, *recv_ns)?;
            }
        })?;
        tracing::info!(?predictor.stats, "inference done");
        Ok(())
    })
}
