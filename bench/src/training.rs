//! `mpf-bench training`: MPFNet trained by mpf and by PyTorch (CPU, same thread count) on the same
//! data, from the same initial weights, with the same architecture, optimiser, batch size and
//! epochs; wall time and the held-out accuracy each reaches.

use anyhow::{bail, Context};
use motion_field::eval::{split, ClassTable, Protocol};
use motion_field::{FieldOptions, FieldPoint, PoseMetric};
use mpfnet::{train_with, Network, TrainConfig};
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct TrainingArgs {
    /// A recording with trial annotations (the full synthetic session for the published numbers).
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long, value_delimiter = ',', default_value = "025_mug,011_banana,003_cracker_box")]
    pub objects: Vec<String>,
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    #[arg(long, value_delimiter = ',', default_value = "128,128,128,128")]
    pub hidden: Vec<usize>,
    #[arg(long, default_value_t = 256)]
    pub batch_size: usize,
    #[arg(long, default_value_t = 100)]
    pub k: usize,
    #[arg(long, env = "MPF_BENCH_PYTHON")]
    pub python: Option<PathBuf>,
    #[arg(long, default_value = "/tmp/mpf-bench/training")]
    pub work_dir: PathBuf,
    /// Bench the sequence head instead (window inputs, classes and regressed end pose, the
    /// joint loss; `--hidden` then gives its widths, e.g. 64,64,64,64).
    #[arg(long)]
    pub sequence: bool,
}

fn f32s(out: &mut Vec<u8>, values: impl IntoIterator<Item = f32>) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

struct Prepared {
    name: String,
    train_x: Vec<Vec<f32>>,
    train_y: Vec<usize>,
    test_x: Vec<Vec<f32>>,
    test_y: Vec<usize>,
    classes: usize,
    /// Sequence head only: normalised regression targets (train, test).
    train_t: Vec<Vec<f32>>,
    test_t: Vec<Vec<f32>>,
}

fn prepare(points: &[&FieldPoint], object_id: u32, name: &str, k: usize, seed: u64) -> Prepared {
    let owned: Vec<FieldPoint> = points.iter().map(|p| (*p).clone()).collect();
    let (train_idx, test_idx) = split(&owned, Protocol::Point, 0.2, seed ^ object_id as u64);
    let train_points: Vec<&FieldPoint> = train_idx.iter().map(|&i| &owned[i]).collect();
    let (table, class_of_trial) = ClassTable::from_training(&train_points, k, &PoseMetric::default(), seed);
    let raw = |idx: &[usize]| -> Vec<Vec<f32>> {
        idx.iter().map(|&i| grasp_model::encode_field(&owned[i].pose, grasp_model::InputKind::SevenD)).collect()
    };
    let (train_raw, test_raw) = (raw(&train_idx), raw(&test_idx));
    let dims = train_raw[0].len();
    let n = train_raw.len() as f64;
    let mean: Vec<f64> = (0..dims).map(|d| train_raw.iter().map(|f| f[d] as f64).sum::<f64>() / n).collect();
    let std: Vec<f64> = (0..dims)
        .map(|d| (train_raw.iter().map(|f| (f[d] as f64 - mean[d]).powi(2)).sum::<f64>() / n).sqrt().max(1e-6))
        .collect();
    let norm = |rows: Vec<Vec<f32>>| -> Vec<Vec<f32>> {
        rows.into_iter()
            .map(|f| f.iter().enumerate().map(|(d, x)| ((*x as f64 - mean[d]) / std[d]) as f32).collect())
            .collect()
    };
    let labels = |idx: &[usize]| -> Vec<usize> { idx.iter().map(|&i| class_of_trial[&owned[i].trial]).collect() };
    Prepared {
        name: name.to_string(),
        train_y: labels(&train_idx),
        test_y: labels(&test_idx),
        train_x: norm(train_raw),
        test_x: norm(test_raw),
        classes: table.classes.len(),
        train_t: Vec::new(),
        test_t: Vec::new(),
    }
}

/// The sequence head's data for one object: the window samples of every reach (every 4th
/// frame, as `mpf train --sequence`), 80 % of them to train on, 20 % held out.
fn prepare_sequence(
    points: &[&FieldPoint],
    tracks: &[motion_field::ReachTrack],
    object_id: u32,
    name: &str,
    k: usize,
) -> Option<Prepared> {
    let (table, class_of_trial) = ClassTable::from_training(points, k, &PoseMetric::default(), 1);
    let object_tracks: Vec<&motion_field::ReachTrack> = tracks.iter().filter(|t| t.object_id == object_id).collect();
    let set = grasp_model::sequence::training_set(&object_tracks, &class_of_trial, 4)?;
    let n = set.labels.len();
    let mut order: Vec<usize> = (0..n).collect();
    mpfnet::training_rng(object_id as u64).shuffle_modulo(&mut order);
    let (test, train) = order.split_at(n / 5);
    let pick = |rows: &[Vec<f32>], idx: &[usize]| -> Vec<Vec<f32>> { idx.iter().map(|&i| rows[i].clone()).collect() };
    Some(Prepared {
        name: name.to_string(),
        train_x: pick(&set.features, train),
        test_x: pick(&set.features, test),
        train_y: train.iter().map(|&i| set.labels[i]).collect(),
        test_y: test.iter().map(|&i| set.labels[i]).collect(),
        train_t: pick(&set.targets, train),
        test_t: pick(&set.targets, test),
        classes: table.classes.len(),
    })
}

/// Mean squared error of the regressed outputs (normalised targets).
fn regression_mse(net: &Network, classes: usize, x: &[Vec<f32>], t: &[Vec<f32>]) -> f64 {
    let mut scratch = (Vec::new(), Vec::new());
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (f, target) in x.iter().zip(t) {
        let out = net.forward_one(f, &mut scratch);
        for (o, y) in out[classes..].iter().zip(target) {
            sum += f64::from(o - y).powi(2);
            count += 1;
        }
    }
    sum / count.max(1) as f64
}

fn accuracy(net: &Network, classes: usize, x: &[Vec<f32>], y: &[usize]) -> f64 {
    let mut scratch = (Vec::new(), Vec::new());
    let right = x
        .iter()
        .zip(y)
        .filter(|(f, &label)| {
            let logits = net.forward_one(f, &mut scratch);
            logits[..classes].iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i) == Some(label)
        })
        .count();
    right as f64 / y.len().max(1) as f64
}

/// PyTorch's inputs, as little-endian f32s: mpf's initial weights and biases layer by layer,
/// then the train and test inputs, labels and regression targets.
fn write_torch_inputs(file: &std::path::Path, initial: &Network, data: &Prepared) -> anyhow::Result<()> {
    let mut bytes = Vec::new();
    for layer in &initial.layers {
        let w = layer.weight.as_ref();
        f32s(&mut bytes, (0..w.nrows()).flat_map(|i| (0..w.ncols()).map(move |j| w[(i, j)])));
        f32s(&mut bytes, layer.bias.iter().copied());
    }
    for rows in [&data.train_x, &data.test_x] {
        f32s(&mut bytes, rows.iter().flatten().copied());
    }
    for labels in [&data.train_y, &data.test_y] {
        f32s(&mut bytes, labels.iter().map(|&l| l as f32));
    }
    for rows in [&data.train_t, &data.test_t] {
        f32s(&mut bytes, rows.iter().flatten().copied());
    }
    std::fs::write(file, bytes)?;
    Ok(())
}

/// The same training in PyTorch (`bench/python/torch_train.py`), from the same start.
struct TorchRun<'a> {
    python: &'a std::path::Path,
    file: &'a std::path::Path,
    widths: &'a [usize],
    regressed: usize,
    weight: f32,
}

impl TorchRun<'_> {
    /// Seconds, test accuracy and regression MSE, as the script reports them.
    fn train(&self, data: &Prepared, args: &TrainingArgs) -> anyhow::Result<(f64, f64, f64)> {
        let widths_arg = self.widths.iter().map(|w| w.to_string()).collect::<Vec<_>>().join(",");
        let out = Command::new(self.python)
            .arg(crate::workspace_file("bench/python/torch_train.py"))
            .arg("--data")
            .arg(self.file)
            .args(["--widths", &widths_arg])
            .args(["--train", &data.train_y.len().to_string(), "--test", &data.test_y.len().to_string()])
            .args(["--epochs", &args.epochs.to_string(), "--batch-size", &args.batch_size.to_string()])
            .args(["--regressed", &self.regressed.to_string(), "--weight", &self.weight.to_string()])
            .output()
            .with_context(|| format!("cannot run {}", self.python.display()))?;
        if !out.status.success() {
            bail!("PyTorch training failed:\n{}", String::from_utf8_lossy(&out.stderr));
        }
        let r: serde_json::Value = serde_json::from_slice(&out.stdout)?;
        let number = |key: &str| r[key].as_f64().unwrap_or(f64::NAN);
        Ok((number("seconds"), number("accuracy"), number("mse")))
    }
}

/// What is trained, and the table's header.
fn print_header(args: &TrainingArgs, objects: usize) {
    let what = if args.sequence {
        "sequence head (window inputs, classes + 9 regressed outputs, cross-entropy + 10 x MSE)"
    } else {
        "MPFNet (7-D input)"
    };
    println!(
        "{} objects, K = {}, {what}, widths {:?}, batch {}, {} epochs, Adam (lr 1e-3), 80/20 split, one thread each.\n",
        objects, args.k, args.hidden, args.batch_size, args.epochs
    );
    println!("| object | classes | train / test samples | mpf time (s) | mpf accuracy % | PyTorch time (s) | PyTorch accuracy % | mpf speed-up |{}", if args.sequence { " mpf MSE | PyTorch MSE |" } else { "" });
    println!("|---|---|---|---|---|---|---|---|{}", if args.sequence { "---|---|" } else { "" });
}

pub fn run(args: TrainingArgs) -> anyhow::Result<()> {
    let catalogue = object_catalogue::Catalogue::ycb();
    let bar = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", args.data.display()));
    let dataset = evaluation::dataset::load_field(&args.data, &FieldOptions::default(), &bar)?;
    bar.finish_and_clear();
    let groups = evaluation::dataset::by_object(&dataset.points, &catalogue, &args.objects)?;
    let config = TrainConfig {
        hidden: args.hidden.clone(),
        batch_size: args.batch_size,
        max_epochs: args.epochs,
        learning_rate: 1e-3,
        // Every epoch runs, on all the training points, in both implementations.
        patience: args.epochs,
        validation_fraction: 0.0,
        seed: 1,
    };
    std::fs::create_dir_all(&args.work_dir)?;
    print_header(&args, groups.len());
    let (mut mpf_total, mut torch_total) = (0.0, 0.0);
    for (object_id, points) in &groups {
        let name = catalogue.objects[*object_id as usize].name.clone();
        let data = if args.sequence {
            prepare_sequence(points, &dataset.tracks, *object_id, &name, args.k)
                .with_context(|| format!("{name}: no reach tracks for a sequence head"))?
        } else {
            prepare(points, *object_id, &name, args.k, 1)
        };
        let regressed = data.train_t.first().map(Vec::len).unwrap_or(0);
        let dims = data.train_x[0].len();
        let mut widths = vec![dims];
        widths.extend(&args.hidden);
        widths.push(data.classes + regressed);
        // PyTorch starts from mpf's initial weights (mpf seeds its own the same way in `train`).
        let initial = Network::new(&widths, config.seed);
        let weight = grasp_model::sequence::REGRESSION_WEIGHT;
        let started = Instant::now();
        let regression = (regressed > 0).then_some(mpfnet::Regression { targets: &data.train_t, weight });
        let (net, _) = train_with(&data.train_x, &data.train_y, data.classes, regression, &config, |_, _, _| {});
        let mpf_seconds = started.elapsed().as_secs_f64();
        let mpf_acc = accuracy(&net, data.classes, &data.test_x, &data.test_y);
        let mpf_mse = regression_mse(&net, data.classes, &data.test_x, &data.test_t);
        mpf_total += mpf_seconds;

        let (torch_seconds, torch_acc, torch_mse) = match &args.python {
            Some(python) => {
                let file = args.work_dir.join(format!("obj{object_id}.bin"));
                write_torch_inputs(&file, &initial, &data)?;
                let run = TorchRun { python, file: &file, widths: &widths, regressed, weight };
                run.train(&data, &args)?
            }
            None => (f64::NAN, f64::NAN, f64::NAN),
        };
        torch_total += torch_seconds;
        let mse = if args.sequence { format!(" {mpf_mse:.4} | {torch_mse:.4} |") } else { String::new() };
        println!(
            "| {} | {} | {} / {} | {mpf_seconds:.2} | {:.1} | {torch_seconds:.2} | {:.1} | {:.2}x |{mse}",
            data.name,
            data.classes,
            data.train_y.len(),
            data.test_y.len(),
            100.0 * mpf_acc,
            100.0 * torch_acc,
            torch_seconds / mpf_seconds
        );
    }
    println!("\nTotal: mpf {mpf_total:.2} s, PyTorch {torch_total:.2} s ({:.2}x).", torch_total / mpf_total);
    Ok(())
}
