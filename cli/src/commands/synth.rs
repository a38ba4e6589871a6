//! `mpf synth`: a synthetic capture session written to MCAP.

use anyhow::Context;
use bus_types::{BusJson, TopicType};
use object_catalogue::Catalogue;
use recording_io::{RecordingWriter, WriterOptions};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use synthetic_rig::{Session, SessionOptions};

/// Generate a synthetic capture session (human reach-to-grasp trials) as an MCAP recording.
///
/// Writes the mocap frames (`/rig/mocap`, our schema), Foxglove views (`/tf`, `/pose/hand`,
/// `/pose/object`) and one trial annotation per trial (`/rig/trials`: subject, object,
/// pre-shape, grasp id and pose, placement, start and contact times). The same seed gives a
/// byte-identical file.
///
/// Examples:
///   mpf synth --out recordings/full.mcap                       # the full 4200-trial session
///   mpf synth --out small.mcap --objects mug,tomato_soup_can --trials 12
///   mpf synth --out raw.mcap --trials 40 --no-annotations --protocol-out raw.protocol.toml
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct SynthArgs {
    /// Output MCAP file.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Seed of everything random (grasps, plan, motions, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of virtual subjects.
    #[arg(long, default_value_t = 8)]
    pub subjects: u32,
    /// Objects to include, comma separated (full YCB names or short ones like `mug`); default all 19.
    #[arg(long, value_delimiter = ',')]
    pub objects: Vec<String>,
    /// Keep only the first N trials of the shuffled plan (default: every grasp once).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Grasp poses per (object, pre-shape) pair.
    #[arg(long, default_value_t = 100)]
    pub grasps_per_pair: usize,
    /// Frame rate in Hz (120, 240 or 360).
    #[arg(long, default_value_t = 240.0)]
    pub rate: f64,
    /// The reaches' speed profiles: minimum-jerk (the rig's original, symmetric), human
    /// (asymmetric by the grasp's precision: the peak at 25-50 % of the reach, corrective
    /// sub-movements, hesitations; synthetic-rig/KINEMATICS.md) or mixture (half each).
    #[arg(long, default_value = "minimum-jerk", value_parser = ["minimum-jerk", "human", "mixture"])]
    pub kinematics: String,
    /// Where the object is: on the table (table), or handed over (handover: a giver carries it
    /// to the receiver, who grasps it while it still moves; its hand is a third body, `giver`).
    #[arg(long, default_value = "table", value_parser = ["table", "handover"])]
    pub scene: String,
    /// Leave out the Foxglove views (smaller files for training data).
    #[arg(long)]
    pub no_views: bool,
    /// Leave out the trial annotations: the session as a capture without a console gives it,
    /// for `mpf annotate` to find the trials (the frames are the same as with them).
    #[arg(long)]
    pub no_annotations: bool,
    /// How the sample channels are encoded: protobuf (default; Foxglove and Python's
    /// mcap-protobuf-support decode it) or json.
    #[arg(long, default_value = "protobuf", value_parser = |s: &str| s.parse::<recording_io::SampleEncoding>())]
    pub encoding: recording_io::SampleEncoding,
    /// Also write the capture protocol the session followed (every trial in order: subject,
    /// object, pre-shape), for `mpf annotate --protocol`.
    #[arg(long, value_name = "P.toml")]
    pub protocol_out: Option<PathBuf>,
}

impl SynthArgs {
    /// The same options the live `synthetic` source takes, so both produce the same trials.
    pub fn session_options(&self) -> SessionOptions {
        mpf_mocap_source::SyntheticConfig {
            seed: self.seed,
            subjects: self.subjects,
            objects: self.objects.clone(),
            trials: self.trials,
            grasps_per_pair: self.grasps_per_pair,
            rate_hz: self.rate,
            speed: 1.0,
            loop_playback: false,
            kinematics: self.kinematics.clone(),
            scene: self.scene.clone(),
        }
        .session_options()
    }
}

pub fn execute(args: SynthArgs) -> anyhow::Result<ExitCode> {
    let catalogue = Catalogue::ycb();
    let session = Session::new(&catalogue, args.session_options())?;
    let n_trials = session.trial_count();
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let options =
        WriterOptions { foxglove_views: !args.no_views, sample_encoding: args.encoding, ..Default::default() };
    let mut writer = RecordingWriter::create(&args.out, options)?;
    let mut metadata = BTreeMap::from([
        ("seed".to_string(), args.seed.to_string()),
        ("subjects".to_string(), args.subjects.to_string()),
        ("trials".to_string(), n_trials.to_string()),
        ("rate_hz".to_string(), args.rate.to_string()),
        ("grasps_per_pair".to_string(), args.grasps_per_pair.to_string()),
        ("objects".to_string(), if args.objects.is_empty() { "all".into() } else { args.objects.join(",") }),
        ("generator".to_string(), concat!("mpf synth ", env!("CARGO_PKG_VERSION")).to_string()),
    ]);
    metadata.insert("preshapes".into(), catalogue.preshapes.join(","));
    if args.kinematics != "minimum-jerk" {
        // Only then, so a minimum-jerk session stays byte-identical to earlier ones.
        metadata.insert("kinematics".into(), args.kinematics.clone());
    }
    if args.scene != "table" {
        metadata.insert("scene".into(), args.scene.clone());
    }
    if args.no_annotations {
        // Only then, so an annotated session stays byte-identical to earlier ones.
        metadata.insert("annotations".into(), "none".into());
    }
    metadata
        .insert("object_names".into(), catalogue.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(","));
    writer.write_metadata("mpf.synth", metadata)?;

    let progress = indicatif::ProgressBar::new(n_trials as u64).with_style(
        indicatif::ProgressStyle::with_template("{spinner} {bar:40} {pos}/{len} trials  {elapsed} (eta {eta})")
            .expect("valid template"),
    );
    let mut frames = 0u64;
    let mut planned = Vec::new();
    for trial in session {
        let a = &trial.annotation;
        planned.push(capture_protocol::PlannedTrial {
            index: a.trial,
            subject: a.subject,
            object_id: a.object_id,
            preshape: a.preshape,
        });
        if !args.no_annotations {
            writer.write_sample("rig.trials", TopicType::TrialAnnotation, &a.to_json(), a.rest_start_ns)?;
        }
        for frame in &trial.frames {
            writer.write_sample("rig.mocap", TopicType::MocapFrame, &frame.to_json(), frame.trace.capture_ns)?;
        }
        frames += trial.frames.len() as u64;
        progress.inc(1);
    }
    progress.finish_and_clear();
    let messages = writer.finish()?;
    if let Some(path) = &args.protocol_out {
        let protocol = capture_protocol::Protocol {
            name: format!("mpf synth --seed {}", args.seed),
            rest_s: 1.0,
            hold_s: 0.5,
            catalogue: catalogue.clone(),
            trials: planned,
        };
        std::fs::write(path, protocol.to_toml()).with_context(|| format!("cannot write {}", path.display()))?;
        println!("{}: the protocol of its {} trials", path.display(), protocol.trials.len());
    }
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "{}: {n_trials} trials, {frames} frames, {messages} messages, {:.1} MB",
        args.out.display(),
        size as f64 / 1e6
    );
    Ok(ExitCode::SUCCESS)
}
