//! `mpf session`: a capture at the rig, run from a terminal console.

mod screen;

use super::annotate::load_protocol;
use super::{default_bin_dir, PipelineArgs};
use anyhow::{bail, Context};
use bus_types::{MocapFrame, TopicType};
use capture_protocol::{Console, ConsoleOptions, Decided, Decision};
use node_kit::{IpcService, NodeContext};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use session_recording::SessionRecorder;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Run a capture session: the console asks for each trial and records the reach.
///
/// PIPELINE streams the rig (a live OptiTrack source, or natnet-sim),
/// the console asks for each trial of PROTOCOL in turn ("trial 3 of 40: subject 2, mug, power
/// grasp"), shows whether the hand and the object are tracked and where the reach is (at
/// rest, reaching, contact, returning, back at rest), and, once the hand is back at rest,
/// the reach it found and any doubt about it (the `mpf annotate` checks: too short or long,
/// a wrist far from the object, tracking lost at contact, a pause that suggests a trial left
/// out or a repeat). Keys:
///   a  accept the reach as this trial     f  accept it, flagged for review
///   r  redo: discard it, ask the trial again
///   s  skip this trial (a waiting reach becomes the next trial's)
///   p  pause / resume (frames are still recorded, no reach is taken)
///   q  finish (also Ctrl-C); a reach not yet decided is not kept
/// When the pipeline stops (a replay's end), the console stays open until q.
///
/// OUT holds every frame, the protocol, each accepted trial's annotation and every decision;
/// it is flushed after each decision, so a crash keeps every decided trial. Run the same
/// command again to resume where it stopped: the next segment (`<stem>-1.mcap`, ...) is
/// written beside OUT, and `mpf train --data OUT` reads them all.
///
/// Examples:
///   mpf session lab.protocol.toml --pipeline pipelines/session-sim.toml --out captures/day1.mcap
///   mpf session lab.protocol.toml --pipeline pipelines/session.toml --out captures/day1.mcap \
///       --set source.config.server=192.168.1.20
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct SessionArgs {
    /// The capture protocol (subjects, objects, pre-shapes, repetitions, order).
    pub protocol: PathBuf,
    /// The pipeline that streams the rig; the console reads its mocap frames.
    #[arg(long = "pipeline", value_name = "PIPELINE")]
    pub pipeline_file: PathBuf,
    /// Override a pipeline field: NODE.KEY=VALUE; repeatable.
    #[arg(long = "set", value_name = "NODE.KEY=VALUE")]
    pub overrides: Vec<String>,
    /// The session recording (resumed when it exists).
    #[arg(long, short)]
    pub out: PathBuf,
    /// The topic of mocap frames to read (default: the pipeline's only MocapFrame topic).
    #[arg(long)]
    pub topic: Option<String>,
    /// The rigid body of the hand.
    #[arg(long, default_value = "hand")]
    pub hand_body: String,
    /// The rigid body of the object.
    #[arg(long, default_value = "object")]
    pub object_body: String,
    /// Directory of the node binaries (default: beside this `mpf`).
    #[arg(long, env = "MPF_BIN_DIR")]
    pub bin_dir: Option<PathBuf>,
}

/// The console's one input: the rig's mocap frames, read as an attached reader.
const FRAMES: pipeline_spec::In<MocapFrame> = pipeline_spec::In::new("frames");

/// The frames topic: the one named, or the pipeline's only MocapFrame topic.
fn frames_topic(pipeline: &pipeline_spec::Pipeline, wanted: Option<&str>) -> anyhow::Result<String> {
    let frames: Vec<&str> =
        pipeline.topics.iter().filter(|t| t.ty == TopicType::MocapFrame).map(|t| t.name.as_str()).collect();
    match wanted {
        Some(name) => {
            let name = name.trim_start_matches('/').replace('/', ".");
            if frames.contains(&name.as_str()) {
                Ok(name)
            } else {
                bail!("the pipeline has no MocapFrame topic `{name}`; it has: {}", frames.join(", "))
            }
        }
        None => match frames.as_slice() {
            [one] => Ok(one.to_string()),
            [] => bail!("the pipeline publishes no mocap frames (MocapFrame): give it a mocap-source"),
            many => bail!("the pipeline has several MocapFrame topics ({}): choose one with --topic", many.join(", ")),
        },
    }
}

/// The launched pipeline, run by the launcher on its own thread.
struct Rig {
    thread: Option<std::thread::JoinHandle<anyhow::Result<launcher::RunOutcome>>>,
    run: launcher::RunRecord,
}

impl Rig {
    fn start(
        pipeline: pipeline_spec::Pipeline,
        run_root: &Path,
        run_id: &str,
        bin_dir: PathBuf,
    ) -> anyhow::Result<Self> {
        let options = launcher::LaunchOptions {
            run_root: run_root.to_path_buf(),
            bin_dir,
            duration: None,
            run_id: Some(run_id.to_string()),
            ready_timeout: Duration::from_secs(10),
        };
        let thread = std::thread::spawn(move || launcher::run_pipeline(&pipeline, &crate::node_kinds(), &options));
        let started = Instant::now();
        loop {
            if let Ok(run) = launcher::find_run(run_root, run_id) {
                if run.is_alive() {
                    return Ok(Self { thread: Some(thread), run });
                }
            }
            if thread.is_finished() {
                let outcome = thread.join().map_err(|_| anyhow::anyhow!("the launcher thread panicked"))??;
                bail!("the pipeline stopped before the console could attach: {}", outcome.reason);
            }
            if started.elapsed() > Duration::from_secs(30) {
                bail!("the pipeline did not start within 30 s (see {})", run_root.join(run_id).display());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    fn stop(&mut self) -> Option<launcher::RunOutcome> {
        launcher::request_stop();
        let outcome = self.thread.take()?.join().ok()?;
        outcome.map_err(|e| tracing::error!("{}", node_kit::error_chain(&e))).ok()
    }
}

/// The launcher's and the nodes' log lines go to a file while the console owns the terminal.
struct StderrToFile {
    saved: libc::c_int,
}

impl StderrToFile {
    fn redirect(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        // SAFETY: dup/dup2 on valid descriptors; the file stays open as fd 2 after `file` drops.
        let saved = unsafe { libc::dup(2) };
        if saved < 0 || unsafe { libc::dup2(file.as_raw_fd(), 2) } < 0 {
            bail!("cannot send log lines to {}", path.display());
        }
        Ok(Self { saved })
    }
}

impl Drop for StderrToFile {
    fn drop(&mut self) {
        // SAFETY: `saved` is the descriptor dup'ed in `redirect`.
        unsafe {
            libc::dup2(self.saved, 2);
            libc::close(self.saved);
        }
    }
}

fn key_decision(code: KeyCode, paused: bool) -> Option<Decision> {
    match code {
        KeyCode::Char('a') => Some(Decision::Accept),
        KeyCode::Char('f') => Some(Decision::Flag),
        KeyCode::Char('r') => Some(Decision::Redo),
        KeyCode::Char('s') => Some(Decision::Skip),
        KeyCode::Char('p') if paused => Some(Decision::Resume),
        KeyCode::Char('p') => Some(Decision::Pause),
        _ => None,
    }
}

fn summary_of(decided: &Decided<MocapFrame>, console: &Console<MocapFrame>) -> String {
    let about = decided.record.planned.map(|p| screen::describe(console.protocol(), &p)).unwrap_or_default();
    let flags: Vec<&str> = decided.record.flags.iter().map(|f| f.code()).collect();
    let flags = if flags.is_empty() { String::new() } else { format!(" [{}]", flags.join(", ")) };
    format!("#{} {}: {about}{flags}", decided.record.number, decided.record.decision.code())
}

pub fn execute(args: SessionArgs, run_root: &Path) -> anyhow::Result<ExitCode> {
    let (protocol_text, protocol) = load_protocol(&args.protocol)?;
    let pipeline_args = PipelineArgs { file: args.pipeline_file.clone(), overrides: args.overrides.clone() };
    let pipeline = pipeline_args.load_for_run()?;
    let topic = frames_topic(&pipeline, args.topic.as_deref())?;
    // SAFETY: isatty only reads the descriptor's state.
    if unsafe { libc::isatty(1) } != 1 {
        bail!("mpf session is a terminal console: run it in a terminal (for a recording made without it, use `mpf annotate`)");
    }
    let planned = protocol.trials.len();
    let (mut recorder, resume) =
        SessionRecorder::open(&args.out, &protocol_text, planned, &topic, (&args.hand_body, &args.object_body))?;
    if resume.decisions > 0 {
        tracing::info!(
            next = resume.next_planned + 1,
            "resuming {} after {} decisions",
            args.out.display(),
            resume.decisions
        );
    }
    let run_id = format!("session-{}-{}", std::process::id(), node_kit::now_ns() / 1_000_000 % 1_000_000);
    let run_dir = launcher::runs::run_dir(run_root, &run_id);
    std::fs::create_dir_all(&run_dir).with_context(|| format!("cannot create {}", run_dir.display()))?;
    let log = run_dir.join("session.log");
    let redirect = StderrToFile::redirect(&log)?;
    let mut rig = Rig::start(pipeline, run_root, &run_id, args.bin_dir.clone().unwrap_or_else(default_bin_dir))?;

    let (context, inbox) = attach_frames(&rig, &topic)?;
    let mut console: Console<MocapFrame> = Console::new(protocol.clone(), ConsoleOptions::default(), resume);

    let mut terminal = ratatui::try_init().context("cannot take over the terminal")?;
    let out_label = recorder.path().map(|p| p.display().to_string()).unwrap_or_default();
    let mut operator = Operator::new(if resume.decisions > 0 { "resumed" } else { "" });
    let mut live = Live { context: &context, inbox: &inbox, rig: &rig, recorder: &mut recorder, args: &args };
    let result = operator.run(&mut live, &mut console, &protocol, &mut terminal, &out_label);
    ratatui::restore();
    let held = console.finish();
    let written = recorder.frames(&held);
    let tally = console.tally();
    let next = console.current().map(|t| t.index as usize).unwrap_or(planned);
    let finished = recorder.finish(tally, planned, next);
    drop(inbox);
    drop(context);
    let outcome = rig.stop();
    drop(redirect);
    let ended = result?;
    written?;
    let path = finished?;
    println!(
        "session {ended}: {} accepted, {} flagged, {} redone, {} skipped; next trial {} of {planned}",
        tally.accepted,
        tally.flagged,
        tally.redone,
        tally.skipped,
        (next + 1).min(planned)
    );
    print_recording(&path, &recorder, &args.out);
    println!("logs: {}", log.display());
    if let Some(outcome) = outcome {
        println!("pipeline {}: {}", outcome.run_id, outcome.reason);
    }
    Ok(ExitCode::SUCCESS)
}

/// The console's reader of the rig's frames topic, attached to the running graph.
fn attach_frames(
    rig: &Rig,
    topic: &str,
) -> anyhow::Result<(NodeContext<IpcService>, node_kit::Inbox<IpcService, MocapFrame>)> {
    let topic_ref =
        rig.run.topics.iter().find(|t| t.name == topic).cloned().context("the run lost its frames topic")?;
    let spec = super::attached_reader_spec(
        &rig.run,
        format!("session-{}", std::process::id()),
        "session",
        FRAMES.name(),
        topic_ref,
    );
    let context = NodeContext::<IpcService>::new(spec)?;
    let inbox = context.input(&FRAMES)?;
    Ok((context, inbox))
}

fn print_recording(path: &Path, recorder: &SessionRecorder, out: &Path) {
    println!(
        "recording: {} ({} frames, {} trial annotations)",
        path.display(),
        recorder.frames_written,
        recorder.annotations_written
    );
    if !recorder.earlier_segments.is_empty() {
        println!("  after {} earlier segment(s) of {}", recorder.earlier_segments.len(), out.display());
    }
}

/// What the console loop reads from and writes to while the session runs.
struct Live<'a> {
    context: &'a NodeContext<IpcService>,
    inbox: &'a node_kit::Inbox<IpcService, MocapFrame>,
    rig: &'a Rig,
    recorder: &'a mut SessionRecorder,
    args: &'a SessionArgs,
}

/// The operator's side of the screen: the answer to the last key, the latest decisions, and
/// what the frame stream looks like.
struct Operator {
    message: String,
    recent: Vec<String>,
    last_seq: Option<u64>,
    lost_frames: u64,
    last_frame_at: Option<Instant>,
    last_draw: Instant,
    stream_ended: bool,
}

impl Operator {
    fn new(message: &str) -> Self {
        Self {
            message: message.to_string(),
            recent: Vec::new(),
            last_seq: None,
            lost_frames: 0,
            last_frame_at: None,
            last_draw: Instant::now() - Duration::from_secs(1),
            stream_ended: false,
        }
    }

    /// Frames in, keys in, the screen out, until the operator ends the session or it is
    /// interrupted; returns how it ended.
    fn run(
        &mut self,
        live: &mut Live,
        console: &mut Console<MocapFrame>,
        protocol: &capture_protocol::Protocol,
        terminal: &mut ratatui::DefaultTerminal,
        out_label: &str,
    ) -> anyhow::Result<&'static str> {
        loop {
            self.take_frames(live, console)?;
            let mut redraw = false;
            if event::poll(Duration::from_millis(5))? {
                if let Event::Key(key) = event::read()? {
                    if key.kind == KeyEventKind::Press {
                        if let Some(ended) = self.key(key, live, console, protocol)? {
                            return Ok(ended);
                        }
                        redraw = true;
                    }
                }
            }
            if launcher::stop_requests() > 0 || live.context.termination_requested() {
                return Ok("interrupted");
            }
            if !live.rig.running() && !self.stream_ended {
                // A replay's end, or the rig's source gave up: what waits can still be decided.
                self.stream_ended = true;
                console.end_of_stream();
                self.message = "the pipeline stopped (its source finished): decide what waits, then q".into();
                redraw = true;
            }
            if redraw || self.last_draw.elapsed() >= Duration::from_millis(100) {
                self.last_draw = Instant::now();
                let view = screen::View {
                    console,
                    out: out_label,
                    lost_frames: self.lost_frames,
                    frame_age_ms: self.last_frame_at.map(|t| t.elapsed().as_secs_f64() * 1e3),
                    message: &self.message,
                    recent: &self.recent,
                };
                terminal.draw(|f| screen::draw(f, &view))?;
            }
        }
    }

    /// Every waiting frame into the console, and what it releases into the recording.
    fn take_frames(&mut self, live: &mut Live, console: &mut Console<MocapFrame>) -> anyhow::Result<()> {
        while let Some(received) = live.inbox.receive()? {
            let frame = received.sample;
            let seq = frame.trace.origin_seq;
            if let Some(last) = self.last_seq {
                self.lost_frames += seq.saturating_sub(last + 1);
            }
            self.last_seq = Some(seq);
            self.last_frame_at = Some(Instant::now());
            let position = |name: &str| {
                frame.bodies().iter().find(|b| b.name.as_string() == name && b.is_valid()).map(|b| b.pose.translation)
            };
            let (hand, object) = (position(&live.args.hand_body), position(&live.args.object_body));
            let out = console.push(frame.trace.capture_ns, hand, object, frame);
            live.recorder.frames(&out)?;
        }
        Ok(())
    }

    /// One key press: a decision (recorded, or refused with why), or the end of the session.
    fn key(
        &mut self,
        key: event::KeyEvent,
        live: &mut Live,
        console: &mut Console<MocapFrame>,
        protocol: &capture_protocol::Protocol,
    ) -> anyhow::Result<Option<&'static str>> {
        let ctrl_c = key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL);
        if ctrl_c || key.code == KeyCode::Char('q') || key.code == KeyCode::Esc {
            return Ok(Some("finished by the operator"));
        }
        let paused = console.phase() == capture_protocol::Phase::Paused;
        if let Some(decision) = key_decision(key.code, paused) {
            match console.decide(decision) {
                Ok(decided) => {
                    live.recorder.decided(&decided, protocol)?;
                    self.message = summary_of(&decided, console);
                    self.recent.push(self.message.clone());
                    if self.recent.len() > 5 {
                        self.recent.remove(0);
                    }
                }
                Err(why) => self.message = why.to_string(),
            }
        }
        Ok(None)
    }
}
