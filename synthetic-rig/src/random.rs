//! The rig's random numbers: the shared seeded generator ([`seeded::Rng`]), and the Halton
//! sequence that spreads grasps over their parameters.

pub use seeded::Rng;

/// The `index`-th point of the Halton sequence in base `base`, in [0, 1): spreads the grasps of
/// a pair evenly over their parameter space, so the 100 are distinct and cover it.
pub fn halton(mut index: u64, base: u64) -> f64 {
    let mut f = 1.0;
    let mut r = 0.0;
    index += 1;
    while index > 0 {
        f /= base as f64;
        r += f * (index % base) as f64;
        index /= base;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halton_halves_then_quarters() {
        assert!((halton(0, 2) - 0.5).abs() < 1e-12 && (halton(1, 2) - 0.25).abs() < 1e-12);
        assert!((halton(2, 2) - 0.75).abs() < 1e-12 && (halton(0, 3) - 1.0 / 3.0).abs() < 1e-12);
    }
}
