//! `mpf kinematics`: a recording's reaches measured as the reach literature measures them.

use evaluation::dataset::{data_label, load_fields};
use motion_field::reach_statistics::{measure_reach, MeasureRule, ReachStatistics};
use motion_field::FieldOptions;
use object_catalogue::Catalogue;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Measure a recording's reaches as the reach literature does (peak speed, curvature).
///
/// Time of peak speed, peak/mean speed, movement time, index of curvature and the share of
/// reaches with a corrective sub-movement (a second speed peak), by the rule of the
/// reach-to-grasp literature: the wrist path low-pass filtered at 8 Hz, the movement from the
/// first rise of the speed above 5 % of its peak to its last fall below it (the peak taken
/// between the annotated start and contact). Prints the median and interquartile range per
/// pre-shape: the rig's reaches beside published values (synthetic-rig/KINEMATICS.md), or a
/// lab's own takes checked.
///
/// Examples:
///   mpf synth --out human.mcap --kinematics human --trials 600 --no-views
///   mpf kinematics --data human.mcap
///   mpf kinematics --data day1.annotated.mcap --out-dir results/kinematics/day1
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct KinematicsArgs {
    /// Annotated recordings (`mpf synth`, or `mpf annotate`'s output).
    #[arg(long, required = true, num_args = 1.., value_delimiter = ',')]
    pub data: Vec<PathBuf>,
    /// Also write `kinematics.md` and every reach's figures (`reaches.csv`) here.
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
}

/// Median and interquartile range.
fn quartiles(mut values: Vec<f64>) -> (f64, f64, f64) {
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.25), at(0.75))
}

fn row(label: &str, reaches: &[ReachStatistics]) -> String {
    let column = |f: fn(&ReachStatistics) -> f64, scale: f64, digits: usize| {
        let (m, lo, hi) = quartiles(reaches.iter().map(|r| f(r) * scale).collect());
        format!("{m:.digits$} ({lo:.digits$}-{hi:.digits$})")
    };
    let corrective = reaches.iter().filter(|r| r.secondary_peaks > 0).count() as f64 / reaches.len() as f64;
    format!(
        "| {label} | {} | {} | {} | {} | {} | {:.0} % |",
        reaches.len(),
        column(|r| r.peak_time_fraction, 100.0, 0),
        column(|r| r.peak_over_mean, 1.0, 2),
        column(|r| r.movement_time_s, 1.0, 2),
        column(|r| r.index_of_curvature, 1.0, 3),
        corrective * 100.0
    )
}

pub fn execute(args: KinematicsArgs) -> anyhow::Result<ExitCode> {
    let catalogue = Catalogue::ycb();
    let bar = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", data_label(&args.data)));
    let dataset = load_fields(&args.data, &FieldOptions::default(), &bar)?;
    bar.finish_and_clear();
    let rule = MeasureRule::default();
    let mut by_preshape: BTreeMap<String, Vec<ReachStatistics>> = BTreeMap::new();
    let mut csv = String::from("trial,subject,object,preshape,movement_time_s,peak_time_fraction,peak_over_mean,index_of_curvature,peak_speed_m_s,secondary_peaks\n");
    let mut unmeasured = 0;
    for track in &dataset.tracks {
        let samples: Vec<(u64, Option<[f64; 3]>)> =
            track.samples.iter().map(|(t, p)| (*t, p.map(|p| p.translation))).collect();
        let Some(stats) = measure_reach(&samples, (track.reach_start_ns, track.contact_ns), &rule) else {
            unmeasured += 1;
            continue;
        };
        let preshape =
            catalogue.preshapes.get(track.preshape as usize).cloned().unwrap_or_else(|| track.preshape.to_string());
        let object = catalogue.objects.get(track.object_id as usize).map(|o| o.name.clone()).unwrap_or_default();
        let _ = writeln!(
            csv,
            "{},{},{object},{preshape},{:.4},{:.4},{:.4},{:.4},{:.4},{}",
            track.trial,
            track.subject,
            stats.movement_time_s,
            stats.peak_time_fraction,
            stats.peak_over_mean,
            stats.index_of_curvature,
            stats.peak_speed_m_s,
            stats.secondary_peaks
        );
        by_preshape.entry(preshape).or_default().push(stats);
    }
    let all: Vec<ReachStatistics> = by_preshape.values().flatten().copied().collect();
    if all.is_empty() {
        anyhow::bail!("no reach of {} could be measured (each needs rest before and after it, without a gap over 100 ms); is it annotated? `mpf annotate` labels a take", data_label(&args.data));
    }
    let mut md = format!(
        "# Reach kinematics of {}\n\nCommand: `mpf kinematics --data {}`\n\nMedian (interquartile range); the wrist path low-pass filtered at 8 Hz, onset and end at 5 % of the peak speed. {} reaches measured, {unmeasured} not (a gap over 100 ms, or no rest around them).\n\n",
        data_label(&args.data),
        data_label(&args.data),
        all.len()
    );
    md.push_str("| pre-shape | reaches | time of peak speed, % of the movement | peak / mean speed | movement time, s | index of curvature | with a corrective sub-movement |\n|---|---|---|---|---|---|---|\n");
    for (preshape, reaches) in &by_preshape {
        md.push_str(&row(preshape, reaches));
        md.push('\n');
    }
    md.push_str(&row("**all**", &all));
    md.push('\n');
    print!("{md}");
    if let Some(dir) = &args.out_dir {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("kinematics.md"), &md)?;
        std::fs::write(dir.join("reaches.csv"), &csv)?;
        println!("written to {}", dir.display());
    }
    Ok(ExitCode::SUCCESS)
}
