//! `mpf-wrist-controller`: started by `mpf attach` (or the launcher); see the library.

use mpf_wrist_controller::{WristController, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut controller = WristController::new(ctx.config()?);
        let predictions = ctx.input(&mpf_wrist_controller::PREDICTION)?;
        let hand = ctx.input(&mpf_wrist_controller::HAND)?;
        let commands = ctx.output(&mpf_wrist_controller::COMMAND)?;
        ctx.run(&[&predictions, &hand], |_wake| {
            while let Some(sample) = hand.receive()? {
                controller.on_hand(&sample.sample);
            }
            while let Some(sample) = predictions.receive()? {
                if let Some(command) = controller.on_prediction(&sample.sample) {
                    commands.send(command, sample.recv_ns)?;
                }
            }
            Ok(Next::Wait)
        })
    })
}
