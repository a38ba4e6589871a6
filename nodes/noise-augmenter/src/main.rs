//! `mpf-noise-augmenter`: started by the launcher; see the library for the logic.

use bus_types::HandInObject;
use mpf_noise_augmenter::{NoiseAugmenter, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut augmenter = NoiseAugmenter::new(ctx.config()?);
        let input = ctx.subscribe::<HandInObject>("hand")?;
        let output = ctx.publish::<HandInObject>("hand")?;
        ctx.run(&[&input], |_wake| {
            while let Some(sample) = input.receive()? {
                output.send(augmenter.augment(&sample.sample), sample.recv_ns)?;
            }
            Ok(Next::Wait)
        })
    })
}
