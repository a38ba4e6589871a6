//! `mpf-noise-augmenter`: started by the launcher; see the library for the logic.

use mpf_noise_augmenter::{NoiseAugmenter, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let mut augmenter = NoiseAugmenter::new(ctx.config()?);
        let input = ctx.input(&mpf_noise_augmenter::HAND_IN)?;
        let output = ctx.output(&mpf_noise_augmenter::HAND_OUT)?;
        ctx.run(&[&input], |_wake| {
            while let Some(sample) = input.receive()? {
                output.send(augmenter.augment(&sample.sample), sample.recv_ns)?;
            }
            Ok(Next::Wait)
        })
    })
}
