//! `mpf-frame-transformer`: started by the launcher; see the library for the logic.

use mpf_frame_transformer::{FrameTransformer, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut transformer = FrameTransformer::new(ctx.config()?);
        let mocap = ctx.input(&mpf_frame_transformer::MOCAP)?;
        let trials = ctx.optional_input(&mpf_frame_transformer::TRIALS)?;
        let estimates = ctx.optional_input(&mpf_frame_transformer::ESTIMATES)?;
        if estimates.is_some() {
            transformer.use_estimates();
        }
        let hand_in_object = ctx.output(&mpf_frame_transformer::HAND_IN_OBJECT)?;
        let mut inputs: Vec<&dyn node_kit::Waitable<_>> = vec![&mocap];
        if let Some(t) = &trials {
            inputs.push(t);
        }
        if let Some(e) = &estimates {
            inputs.push(e);
        }
        // Samples decided, with their frames' receive times (several at once when frames were
        // held for the estimator: `wait_for_estimates`).
        let mut decided = Vec::new();
        let mut drain = |transformer: &mut FrameTransformer| -> anyhow::Result<()> {
            // Which trial and which estimate a frame uses is decided by capture times (the
            // library), so the order in which the three queues are drained does not change the
            // output: lock-stepped replays stay deterministic, and a transformer that fell
            // behind still joins each frame with the newest estimate released before it. The
            // side inputs are taken again before every frame: under backpressure the frame
            // queue never empties.
            let side_inputs = |transformer: &mut FrameTransformer, decided: &mut Vec<_>| -> anyhow::Result<()> {
                node_kit::drain_side_input(trials.as_ref(), |t| transformer.on_trial(t))?;
                node_kit::drain_side_input(estimates.as_ref(), |e| transformer.accept_estimate(e, decided))
            };
            side_inputs(transformer, &mut decided)?;
            while let Some(frame) = mocap.receive()? {
                side_inputs(transformer, &mut decided)?;
                transformer.accept_frame(&frame.sample, frame.recv_ns, &mut decided);
                for (sample, recv_ns) in decided.drain(..) {
                    hand_in_object.send(sample, recv_ns)?;
                }
            }
            for (sample, recv_ns) in decided.drain(..) {
                hand_in_object.send(sample, recv_ns)?;
            }
            Ok(())
        };
        ctx.run(&inputs, |_wake| {
            drain(&mut transformer)?;
            Ok(Next::Wait)
        })?;
        // What arrived after the last wake, then every frame still held for the estimator:
        // no input is left behind at exit.
        drain(&mut transformer)?;
        let mut held = Vec::new();
        transformer.flush(&mut held);
        for (sample, recv_ns) in held {
            hand_in_object.send(sample, recv_ns)?;
        }
        tracing::info!(?transformer.stats, "transformer done");
        Ok(())
    })
}
