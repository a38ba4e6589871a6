//! `mpf-bench inference`: MPFNet single-sample latency and batch throughput, beside PyTorch (CPU)
//! running the same weights on the same inputs, outputs checked equal.

use anyhow::{bail, Context};
use mpfnet::checkpoint::{ModelFile, ObjectModel};
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct InferenceArgs {
    #[arg(long, default_value = "models/mpfnet-7d-k100.safetensors")]
    pub model: PathBuf,
    /// Object whose network is timed (default: the one with the most classes).
    #[arg(long)]
    pub object: Option<u32>,
    /// Inputs timed one by one, and the number of batch repetitions.
    #[arg(long, default_value_t = 5000)]
    pub samples: usize,
    #[arg(long, default_value_t = 1024)]
    pub batch: usize,
    /// The Python with PyTorch (see bench/python/README.md); without it only mpf is measured.
    #[arg(long, env = "MPF_BENCH_PYTHON")]
    pub python: Option<PathBuf>,
    #[arg(long, default_value = "/tmp/mpf-bench/inference")]
    pub work_dir: PathBuf,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Inputs near the classes' own wrist poses (2 cm, ~0.05 quaternion noise), encoded through the
/// model contract (quaternion first, canonical sign) as online, and normalised.
fn sample_inputs(model: &ModelFile, object: &ObjectModel, samples: usize) -> anyhow::Result<Vec<Vec<f32>>> {
    let mut rng = mpfnet::training_rng(7);
    let mut inputs: Vec<Vec<f32>> = Vec::with_capacity(samples);
    for _ in 0..samples {
        let c = (rng.next_u64() % object.classes() as u64) as usize;
        let t = object.class_translation[c];
        let q = object.class_rotation[c];
        let translation = t.map(|v| f64::from(v) + 0.02 * rng.normal());
        let noisy = q.map(|v| f64::from(v) + 0.05 * rng.normal());
        let norm = noisy.iter().map(|v| v * v).sum::<f64>().sqrt();
        let raw = grasp_model::encode(translation, noisy.map(|v| v / norm), model.input)?;
        debug_assert_eq!(raw.len(), model.input.dims());
        inputs.push(object.normalise(&raw));
    }
    Ok(inputs)
}

/// mpf's single-sample p50 (us, `forward_one`, the online path, each call timed after a warm-up),
/// its batch rate (points/s, faer matmuls over `batch` columns, at most one per input; median of 30) and its logits.
fn time_mpf(object: &ObjectModel, inputs: &[Vec<f32>], batch: usize) -> (f64, f64, Vec<Vec<f32>>) {
    let mut scratch = (Vec::new(), Vec::new());
    let mut logits: Vec<Vec<f32>> = Vec::with_capacity(inputs.len());
    for x in inputs.iter().take(200) {
        std::hint::black_box(object.network.forward_one(x, &mut scratch));
    }
    let mut single_us = Vec::with_capacity(inputs.len());
    for x in inputs {
        let started = Instant::now();
        let out = object.network.forward_one(x, &mut scratch);
        single_us.push(started.elapsed().as_secs_f64() * 1e6);
        logits.push(out);
    }
    let dims = inputs.first().map(Vec::len).unwrap_or(0);
    let x = faer::Mat::<f32>::from_fn(dims, batch, |i, j| inputs[j][i]);
    let mut batch_rates = Vec::new();
    for _ in 0..30 {
        let started = Instant::now();
        std::hint::black_box(object.network.forward(x.as_ref()));
        batch_rates.push(batch as f64 / started.elapsed().as_secs_f64());
    }
    (median(single_us), median(batch_rates), logits)
}

pub fn run(args: InferenceArgs) -> anyhow::Result<()> {
    let model = ModelFile::load(&args.model)?;
    let object = match args.object {
        Some(id) => model.object(id).with_context(|| format!("the model has no object {id}"))?,
        None => model.objects.iter().max_by_key(|o| o.classes()).context("the model has no objects")?,
    };
    let dims = model.input.dims();
    let inputs = sample_inputs(&model, object, args.samples)?;
    let batch = args.batch.min(inputs.len());
    let (mpf_single, mpf_batch, logits) = time_mpf(object, &inputs, batch);

    std::fs::create_dir_all(&args.work_dir)?;
    let io = args.work_dir.join("io.bin");
    // Inputs then mpf's logits, f32 little-endian, row-major; the script reads the shapes from argv.
    let mut bytes = Vec::new();
    for row in inputs.iter().chain(logits.iter()) {
        for v in row {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(&io, bytes)?;
    println!(
        "Object {} ({}), {} classes, input {}, widths {:?}; {} samples, batch {batch}.\n",
        object.object_id,
        object.object_name,
        object.classes(),
        model.input.name(),
        object.network.widths(),
        inputs.len()
    );
    println!("| implementation | threads | single sample p50 (us) | batch (points/s) | outputs vs mpf |");
    println!("|---|---|---|---|---|");
    println!("| mpf (faer, `forward_one` / `forward`) | 1 | {mpf_single:.2} | {mpf_batch:.0} | - |");
    let Some(python) = &args.python else {
        eprintln!("no --python with PyTorch given: PyTorch not measured (see bench/python/README.md)");
        return Ok(());
    };
    let script = crate::workspace_file("bench/python/torch_mpfnet.py");
    let out = Command::new(python)
        .arg(&script)
        .arg("--model")
        .arg(&args.model)
        .args(["--object", &object.object_id.to_string(), "--samples", &inputs.len().to_string()])
        .args(["--dims", &dims.to_string(), "--classes", &object.classes().to_string(), "--batch", &batch.to_string()])
        .arg("--io")
        .arg(&io)
        .output()
        .with_context(|| format!("cannot run {}", python.display()))?;
    if !out.status.success() {
        bail!("the PyTorch benchmark failed:\n{}", String::from_utf8_lossy(&out.stderr));
    }
    let result: serde_json::Value = serde_json::from_slice(&out.stdout).context("the PyTorch benchmark's output")?;
    let torch_single = result["single_us_p50"].as_f64().unwrap_or(f64::NAN);
    let torch_batch = result["batch_points_per_s"].as_f64().unwrap_or(f64::NAN);
    let num = |k: &str| result[k].as_f64().unwrap_or(f64::NAN);
    let (abs, rel, prob, argmax) = (num("max_abs_diff"), num("max_rel_diff"), num("max_prob_diff"), num("same_argmax"));
    println!(
        "| PyTorch {} (CPU, `torch.no_grad`) | 1 | {torch_single:.2} | {torch_batch:.0} | logits: max abs {abs:.1e} (scale {:.0}), relative {rel:.1e}; probabilities: max abs {prob:.1e}; same class {:.2} % |",
        result["torch"].as_str().unwrap_or("?"),
        num("logit_scale"),
        100.0 * argmax
    );
    let within = rel <= 1e-5 && prob <= 1e-5;
    println!(
        "\nmpf vs PyTorch: single sample {:.1}x faster, batch {:.2}x the throughput; outputs {} the 1e-5 target (relative logits, probabilities).",
        torch_single / mpf_single,
        mpf_batch / torch_batch,
        if within { "within" } else { "OVER" }
    );
    Ok(())
}
