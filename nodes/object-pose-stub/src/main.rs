//! `mpf-object-pose-stub`: started by the launcher; see the library for the logic.

use bus_types::{MocapFrame, ObjectPoseEstimate, TrialAnnotation};
use mpf_object_pose_stub::{PoseEstimatorStub, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut stub = PoseEstimatorStub::new(ctx.config()?);
        let mocap = ctx.subscribe::<MocapFrame>("mocap")?;
        let trials = ctx.subscribe_optional::<TrialAnnotation>("trials")?;
        let object = ctx.publish::<ObjectPoseEstimate>("object")?;
        let mut inputs: Vec<&dyn node_kit::Waitable<_>> = vec![&mocap];
        if let Some(t) = &trials {
            inputs.push(t);
        }
        ctx.run(&inputs, |_wake| {
            while let Some(trial) = trials.as_ref().map(|t| t.receive()).transpose()?.flatten() {
                stub.on_trial(&trial.sample);
            }
            while let Some(frame) = mocap.receive()? {
                for estimate in stub.on_frame(&frame.sample) {
                    object.send(estimate, frame.recv_ns)?;
                }
            }
            Ok(Next::Wait)
        })
    })
}
