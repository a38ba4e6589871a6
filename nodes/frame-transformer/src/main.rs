//! `mpf-frame-transformer`: started by the launcher; see the library for the logic.

use bus_types::{HandInObject, MocapFrame};
use mpf_frame_transformer::{FrameTransformer, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut transformer = FrameTransformer::new(ctx.config()?);
        let mocap = ctx.subscribe::<MocapFrame>("mocap")?;
        let hand_in_object = ctx.publish::<HandInObject>("hand_in_object")?;
        ctx.run(&[&mocap], |_wake| {
            while let Some(frame) = mocap.receive()? {
                hand_in_object.send(transformer.on_frame(&frame.sample), frame.recv_ns)?;
            }
            Ok(Next::Wait)
        })?;
        tracing::info!(?transformer.stats, "transformer done");
        Ok(())
    })
}
