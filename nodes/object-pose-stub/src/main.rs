//! `mpf-object-pose-stub`: started by the launcher; see the library for the logic.

use mpf_object_pose_stub::{PoseEstimatorStub, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut stub = PoseEstimatorStub::new(ctx.config()?);
        // A restart continues the estimates' numbering (its camera frames) where it stopped.
        let mut progress = match ctx.progress()? {
            Some((progress, previous)) => {
                if previous > 0 {
                    tracing::warn!(camera_frames = previous, "restarted: estimate numbering continues");
                    stub.continue_numbering(previous);
                }
                Some((progress, previous))
            }
            None => None,
        };
        let mocap = ctx.input(&mpf_object_pose_stub::MOCAP)?;
        let trials = ctx.optional_input(&mpf_object_pose_stub::TRIALS)?;
        let object = ctx.output(&mpf_object_pose_stub::ESTIMATES)?;
        let mut inputs: Vec<&dyn node_kit::Waitable<_>> = vec![&mocap];
        if let Some(t) = &trials {
            inputs.push(t);
        }
        ctx.run(&inputs, |_wake| {
            // Annotations on their own too: a lock-stepped source waits for them to be taken
            // before it sends the trial's first frame.
            node_kit::drain_side_input(trials.as_ref(), |t| stub.on_trial(t))?;
            while let Some(frame) = mocap.receive()? {
                node_kit::drain_side_input(trials.as_ref(), |t| stub.on_trial(t))?;
                let estimates = stub.on_frame(&frame.sample);
                for estimate in &estimates {
                    object.send(*estimate, frame.recv_ns)?;
                }
                // Recorded when a camera frame is taken, so no number is ever handed out twice.
                if let Some((p, recorded)) = &mut progress {
                    if *recorded != stub.camera_frames() {
                        *recorded = stub.camera_frames();
                        p.record(*recorded)?;
                    }
                }
            }
            Ok(Next::Wait)
        })
    })
}
