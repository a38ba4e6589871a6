//! `mpf eval --protocol shift`: what each shift of the reaches costs a model.

use super::eval::EvalArgs;
use super::train::{stub_error_model, InputChoice, NoiseChoice};
use evaluation::shift::{markdown, run, ShiftSettings};
use evaluation::training::TrainSettings;
use std::process::ExitCode;
use synthetic_rig::KinematicFamily;

pub fn execute(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let noise = args.noises.first().copied().unwrap_or(NoiseChoice::None);
    let input = args.inputs.first().copied().unwrap_or(InputChoice::SevenD);
    let settings = ShiftSettings {
        train_on: args.train_on.iter().filter_map(|n| KinematicFamily::from_name(n)).collect(),
        train_seed: args.model.seed,
        train_trials: args.train_trials,
        test_seed: args.test_seed,
        test_trials: args.test_trials,
        objects: args.objects.clone(),
        train: TrainSettings {
            k: args.ks.first().copied().unwrap_or(100),
            input: input.kind(),
            noise: noise.options(args.model.seed),
            config: args.model.train_config(),
            sequence_hidden: Some(args.sequence_hidden.clone()),
        },
        reach: args.reach.config(),
        score_every: args.score_every as usize,
        estimator: stub_error_model(args.model.seed),
    };
    anyhow::ensure!(
        settings.test_seed != settings.train_seed,
        "--test-seed must differ from the training seed (--seed {}): the test sessions must be unseen",
        settings.train_seed
    );
    let given = match &args.model_file {
        Some(path) => {
            let file = mpfnet::checkpoint::ModelFile::load(path).map_err(|e| {
                anyhow::anyhow!("mpf eval cannot use {}: {e}; train one with `mpf train`", path.display())
            })?;
            Some((format!("`{}`", path.display()), file))
        }
        None => None,
    };
    anyhow::ensure!(given.is_some() || !settings.train_on.is_empty(), "nothing to score: give --train-on or --model");
    let bar = indicatif::ProgressBar::new_spinner()
        .with_style(indicatif::ProgressStyle::with_template("{spinner} {elapsed} {msg}").expect("valid template"));
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let table = run(&settings, given, |step| bar.set_message(step.to_string()))?;
    bar.finish_and_clear();
    let mut md = format!(
        "# mpf eval --protocol shift\n\nCommand: `mpf {}`\n\nEach model trained on a synthetic session of one kinematic family (seed {}, {} trials), scored on a session of every family it did not see (seed {}, {} trials each: the same trials, only the family differs). A reach is scored as the inference node answers it (the sequence head fused, the commit rule; a reach never committed counts as wrong). Object poses are mocap-grade except in the `estimator` family. In brackets: the cost against the model's own score on the reference family (minimum-jerk).\n\n",
        std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        settings.train_seed,
        settings.train_trials.map(|n| n.to_string()).unwrap_or_else(|| "4200".into()),
        settings.test_seed,
        settings.test_trials
    );
    md.push_str(&markdown(&table));
    std::fs::create_dir_all(&args.out_dir)?;
    std::fs::write(args.out_dir.join("shift.md"), &md)?;
    print!("{md}");
    println!("written to {}", args.out_dir.display());
    Ok(ExitCode::SUCCESS)
}
