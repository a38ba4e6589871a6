//! `mpf-frame-transformer`: started by the launcher; see the library for the logic.

use bus_types::{HandInObject, MocapFrame, ObjectPoseEstimate, TrialAnnotation};
use mpf_frame_transformer::{FrameTransformer, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut transformer = FrameTransformer::new(ctx.config()?);
        let mocap = ctx.subscribe::<MocapFrame>("mocap")?;
        let trials = ctx.subscribe_optional::<TrialAnnotation>("trials")?;
        let estimates = ctx.subscribe_optional::<ObjectPoseEstimate>("object")?;
        if estimates.is_some() {
            transformer.use_estimates();
        }
        let hand_in_object = ctx.publish::<HandInObject>("hand_in_object")?;
        let mut inputs: Vec<&dyn node_kit::Waitable<_>> = vec![&mocap];
        if let Some(t) = &trials {
            inputs.push(t);
        }
        if let Some(e) = &estimates {
            inputs.push(e);
        }
        ctx.run(&inputs, |_wake| {
            // Which trial and which estimate a frame uses is decided by capture times (the
            // library), so the order in which the three queues are drained does not change the
            // output: lock-stepped replays stay deterministic, and a transformer that fell
            // behind still joins each frame with the newest estimate released before it.
            while let Some(trial) = trials.as_ref().map(|t| t.receive()).transpose()?.flatten() {
                transformer.on_trial(&trial.sample);
            }
            while let Some(estimate) = estimates.as_ref().map(|e| e.receive()).transpose()?.flatten() {
                transformer.on_estimate(&estimate.sample);
            }
            while let Some(frame) = mocap.receive()? {
                hand_in_object.send(transformer.on_frame(&frame.sample), frame.recv_ns)?;
            }
            Ok(Next::Wait)
        })?;
        tracing::info!(?transformer.stats, "transformer done");
        Ok(())
    })
}
