//! The online forward pass: one layer applied to one sample or to a few queued together.
//!
//! Each output is summed in one fixed order: its bias, then input 0, 1, 2, ... times its weight,
//! a multiply and an add each (no fused multiply-add), an input that is exactly zero skipped (a
//! ReLU zeroes about half of them). The order never depends on how many samples go through
//! together, so a batch gives the same bits as its samples one by one, and the AVX-512 kernel
//! gives the same bits as the portable loop: the node batches what is queued under
//! backpressure without changing a single output.

use faer::MatRef;

/// Samples (columns) one AVX-512 tile holds: 6 samples x 64 outputs are 24 accumulator
/// registers, with 4 for the weights and 1 for the input (of 32).
#[cfg(target_arch = "x86_64")]
const TILE_SAMPLES: usize = 6;

/// Whether this CPU runs the crate's AVX-512 code (F and DQ; detected once, then a load): the
/// one place that decides, for the online kernel, the softmax's exps, the loss and Adam.
#[cfg(target_arch = "x86_64")]
pub(crate) fn avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512dq")
}

/// `out = relu?(W x + b)` for `samples` inputs stored one after another in `x` (each
/// `W.ncols()` long); `out` gets the samples' outputs one after another (each `W.nrows()` long).
/// `relu` clamps negatives to 0 (a NaN or a -0.0 stays as it is).
pub(crate) fn layer(weight: MatRef<'_, f32>, bias: &[f32], x: &[f32], samples: usize, relu: bool, out: &mut Vec<f32>) {
    let (outputs, inputs) = (weight.nrows(), weight.ncols());
    assert!(x.len() == inputs * samples && bias.len() == outputs, "layer: input or bias of the wrong size");
    out.clear();
    out.resize(outputs * samples, 0.0);
    #[cfg(target_arch = "x86_64")]
    if weight.row_stride() == 1 && avx512() {
        // SAFETY: the CPU has AVX-512F (checked just above); the weight is column-major with
        // `outputs` values from each column's start (row stride 1), and the sizes are checked.
        unsafe { avx512::layer(weight, bias, x, samples, relu, out) };
        return;
    }
    portable_layer(weight, bias, x, samples, relu, out);
}

/// The same sums with plain loops (any CPU; the reference the kernel is tested against).
pub(crate) fn portable_layer(
    weight: MatRef<'_, f32>,
    bias: &[f32],
    x: &[f32],
    samples: usize,
    relu: bool,
    out: &mut [f32],
) {
    let (outputs, inputs) = (weight.nrows(), weight.ncols());
    for s in 0..samples {
        let acc = &mut out[s * outputs..(s + 1) * outputs];
        acc.copy_from_slice(bias);
        for (i, &xi) in x[s * inputs..(s + 1) * inputs].iter().enumerate() {
            if xi == 0.0 {
                continue;
            }
            // Column i is contiguous in the column-major weight: as a slice the loop has no
            // bounds checks and vectorises (indexing the faer column did neither: 3x slower).
            match weight.col(i).try_as_col_major() {
                Some(column) => {
                    for (a, &w) in acc.iter_mut().zip(column.as_slice()) {
                        *a += w * xi;
                    }
                }
                None => {
                    let column = weight.col(i);
                    for (o, a) in acc.iter_mut().enumerate() {
                        *a += column[o] * xi;
                    }
                }
            }
        }
        if relu {
            for v in acc.iter_mut() {
                if *v < 0.0 {
                    *v = 0.0;
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::TILE_SAMPLES;
    use faer::MatRef;
    use std::arch::x86_64::*;

    /// Outputs of one tile: four 16-lane registers.
    const TILE_OUTPUTS: usize = 64;

    /// See [`super::layer`].
    ///
    /// # Safety
    /// The CPU must have AVX-512F; `weight` must have row stride 1; `x` and `out` must hold
    /// `samples` inputs and outputs and `bias` one value per output (as `super::layer` checks).
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn layer(
        weight: MatRef<'_, f32>,
        bias: &[f32],
        x: &[f32],
        samples: usize,
        relu: bool,
        out: &mut [f32],
    ) {
        let outputs = weight.nrows();
        let mut first_output = 0;
        while first_output < outputs {
            let lanes = outputs - first_output;
            let masks: [__mmask16; 4] = std::array::from_fn(|k| {
                let n = lanes.saturating_sub(16 * k).min(16);
                ((1u32 << n) - 1) as __mmask16
            });
            let mut first_sample = 0;
            while first_sample < samples {
                let tile = Tile { weight, bias, x, out, first_output, first_sample, masks, relu };
                // SAFETY: as this function's own contract; the tile stays inside `samples`.
                unsafe {
                    match samples - first_sample {
                        1 => tile.run::<1>(),
                        2 => tile.run::<2>(),
                        3 => tile.run::<3>(),
                        4 => tile.run::<4>(),
                        5 => tile.run::<5>(),
                        _ => tile.run::<TILE_SAMPLES>(),
                    }
                }
                first_sample += TILE_SAMPLES;
            }
            first_output += TILE_OUTPUTS;
        }
    }

    /// Up to 64 outputs (the lanes `masks` select) of up to `TILE_SAMPLES` samples.
    struct Tile<'a, 'w> {
        weight: MatRef<'w, f32>,
        bias: &'a [f32],
        x: &'a [f32],
        out: &'a mut [f32],
        first_output: usize,
        first_sample: usize,
        masks: [__mmask16; 4],
        relu: bool,
    }

    impl Tile<'_, '_> {
        /// # Safety
        /// AVX-512F; `first_sample + J <= samples` of the layer.
        #[target_feature(enable = "avx512f")]
        unsafe fn run<const J: usize>(self) {
            let (outputs, inputs) = (self.weight.nrows(), self.weight.ncols());
            let (w, col_stride) = (self.weight.as_ptr(), self.weight.col_stride() as usize);
            let masks = self.masks;
            // Addresses past a slice's end are only formed (wrapping) for lanes the mask turns
            // off: a masked load or store never touches them.
            let lane_ptr = |base: *const f32, k: usize| base.wrapping_add(self.first_output + 16 * k);
            let mut acc = [[_mm512_setzero_ps(); 4]; J];
            for row in acc.iter_mut() {
                for (k, a) in row.iter_mut().enumerate() {
                    // SAFETY: the mask selects outputs that exist in `bias`.
                    *a = unsafe { _mm512_maskz_loadu_ps(masks[k], lane_ptr(self.bias.as_ptr(), k)) };
                }
            }
            let x = &self.x[self.first_sample * inputs..(self.first_sample + J) * inputs];
            for i in 0..inputs {
                let column = w.wrapping_add(i * col_stride);
                // SAFETY: the mask selects rows of column i, which has `outputs` contiguous values.
                let wv: [__m512; 4] =
                    std::array::from_fn(|k| unsafe { _mm512_maskz_loadu_ps(masks[k], lane_ptr(column, k)) });
                for (s, row) in acc.iter_mut().enumerate() {
                    let xs = x[s * inputs + i];
                    let take: __mmask16 = if xs != 0.0 { 0xFFFF } else { 0 };
                    let xv = _mm512_set1_ps(xs);
                    for (a, wk) in row.iter_mut().zip(&wv) {
                        *a = _mm512_mask_add_ps(*a, take, *a, _mm512_mul_ps(*wk, xv));
                    }
                }
            }
            let zero = _mm512_setzero_ps();
            for (s, row) in acc.iter().enumerate() {
                let base = self.out.as_mut_ptr().wrapping_add((self.first_sample + s) * outputs);
                for (k, a) in row.iter().enumerate() {
                    let mut v = *a;
                    if self.relu {
                        // Ordered less-than: a NaN and a -0.0 stay, as `v < 0.0` leaves them.
                        let negative = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(v, zero);
                        v = _mm512_mask_mov_ps(v, negative, zero);
                    }
                    // SAFETY: the mask selects outputs of sample first_sample + s, inside `out`.
                    unsafe { _mm512_mask_storeu_ps(lane_ptr(base, k).cast_mut(), masks[k], v) };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }

    #[test]
    fn every_batch_size_gives_the_bits_of_the_portable_loop_one_sample_at_a_time() {
        let mut rng = crate::training_rng(4);
        // Outputs that fill a tile, leave a tail, or fit in one register.
        for (outputs, inputs) in [(128, 7), (300, 64), (5, 3), (70, 16)] {
            let weight = Mat::from_fn(outputs, inputs, |_, _| rng.normal() as f32);
            let bias: Vec<f32> = (0..outputs).map(|_| rng.normal() as f32).collect();
            for samples in 1..=14 {
                let x: Vec<f32> = (0..inputs * samples)
                    .map(|i| match i % 5 {
                        0 => 0.0, // skipped, as a ReLU's zeros are
                        1 => -0.0,
                        _ => rng.normal() as f32,
                    })
                    .collect();
                for relu in [false, true] {
                    let mut batched = Vec::new();
                    layer(weight.as_ref(), &bias, &x, samples, relu, &mut batched);
                    let mut one_by_one = vec![0.0; outputs * samples];
                    for s in 0..samples {
                        portable_layer(
                            weight.as_ref(),
                            &bias,
                            &x[s * inputs..(s + 1) * inputs],
                            1,
                            relu,
                            &mut one_by_one[s * outputs..(s + 1) * outputs],
                        );
                    }
                    assert_eq!(bits(&batched), bits(&one_by_one), "{outputs}x{inputs}, {samples} samples, relu {relu}");
                }
            }
        }
    }

    #[test]
    fn relu_keeps_nan_and_negative_zero_as_the_scalar_rule_does() {
        let weight = Mat::from_fn(3, 1, |i, _| [1.0f32, 1.0, 1.0][i]);
        let bias = [f32::NAN, -0.0, -2.0];
        let mut out = Vec::new();
        layer(weight.as_ref(), &bias, &[0.0], 1, true, &mut out);
        assert!(out[0].is_nan());
        assert_eq!(out[1].to_bits(), (-0.0f32).to_bits());
        assert_eq!(out[2].to_bits(), 0.0f32.to_bits());
    }
}
