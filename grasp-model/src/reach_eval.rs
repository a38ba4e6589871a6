//! Scoring every method along held-out reaches, frame by frame and causally, as the live graph
//! would make its predictions: MPFNet on each frame, MPFNet fused over the reach (with the
//! commit rule, and a sweep of its thresholds), kNN, and the kinematic baselines.

use crate::baselines::{constant_velocity, current_pose, minimum_jerk_endpoint};
use crate::encoding::encode_field;
use crate::frame::{FrameOutput, FramePredictor};
use crate::reach_predictor::{ReachConfig, ReachOutput, ReachPredictor};
use crate::sequence::{predict_sequence, window_features, SequenceOutput};
use motion_field::eval::ClassTable;
use motion_field::knn::{knn_classify, KnnPoint};
use motion_field::{FieldPose, PoseMetric, ReachTrack};
use mpfnet::checkpoint::{InputKind, ObjectModel};
use mpfnet::SequenceHead;
use reach::commit::{CommitConfig, CommitEvent, CommitRule};
use reach::onset::{InWorld, Phase};
use reach::score::{CommitScore, MethodScore, TrialCommit};

/// The methods scored, in report order.
pub const METHODS: [&str; 8] = [
    "mpfnet-frame",
    "mpfnet-fused",
    "knn",
    "current-pose",
    "constant-velocity",
    "min-jerk",
    "sequence",
    "sequence-fused",
];

/// Every method's figures over a set of reaches.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReachEvaluation {
    /// One per entry of [`METHODS`].
    pub methods: Vec<MethodScore>,
    /// The commit rule as configured.
    pub commit: CommitScore,
    /// The commit rule as configured, on the sequence model's fused posteriors.
    pub commit_sequence: CommitScore,
    /// The commit rule at each threshold of the sweep (same fused posteriors).
    pub sweep: Vec<(CommitConfig, CommitScore)>,
    /// The same sweep on the sequence model's fused posteriors (empty without one).
    pub sweep_sequence: Vec<(CommitConfig, CommitScore)>,
    pub trials: usize,
    /// Trials whose reach the onset detector never recognised before contact.
    pub onset_missed: usize,
}

impl ReachEvaluation {
    pub fn merge(&mut self, other: &ReachEvaluation) {
        if self.methods.is_empty() {
            *self = other.clone();
            return;
        }
        for (a, b) in self.methods.iter_mut().zip(&other.methods) {
            a.merge(b);
        }
        self.commit.merge(&other.commit);
        self.commit_sequence.merge(&other.commit_sequence);
        for ((_, a), (_, b)) in
            self.sweep.iter_mut().zip(&other.sweep).chain(self.sweep_sequence.iter_mut().zip(&other.sweep_sequence))
        {
            a.merge(b);
        }
        self.trials += other.trials;
        self.onset_missed += other.onset_missed;
    }
}

/// What the evaluation needs of one object.
pub struct ReachEvalSetup<'a> {
    pub model: &'a ObjectModel,
    pub input: InputKind,
    pub table: &'a ClassTable,
    pub knn_train: &'a [KnnPoint],
    pub knn_neighbours: usize,
    pub metric: PoseMetric,
    pub config: ReachConfig,
    pub preshapes: usize,
    pub sweep: &'a [CommitConfig],
    /// Score every n-th frame (all frames feed the predictor).
    pub score_every: usize,
    /// The sequence model, when one was fitted.
    pub sequence: Option<&'a SequenceHead>,
}

/// Follows what the commit rule did over one reach, from the fused outputs.
#[derive(Default)]
struct CommitTracker {
    reach: Option<u64>,
    commit: TrialCommit,
}

impl CommitTracker {
    /// Takes one fused output at `progress`; true when it belongs to a new reach.
    fn observe(&mut self, out: &crate::ReachOutput, progress: f64) -> bool {
        let new_reach = self.reach != Some(out.reach_start_ns);
        if new_reach {
            // A new reach (an earlier one was spurious): its own commit only.
            self.reach = Some(out.reach_start_ns);
            self.commit = TrialCommit::default();
        }
        // The first commit may have happened inside a replay at the onset: take the first
        // sample that shows one.
        if let (None, Some(p)) = (self.commit.first_commit_at, out.committed) {
            self.commit.first_commit_at = Some(progress.clamp(0.0, 1.0));
            self.commit.first_preshape = Some(p);
        }
        self.commit.final_preshape = out.committed;
        self.commit.flips = out.flips;
        new_reach
    }
}

/// Scores every method along `tracks`.
pub fn evaluate_reaches(setup: &ReachEvalSetup, tracks: &[&ReachTrack]) -> ReachEvaluation {
    let mut eval = ReachEvaluation {
        methods: vec![MethodScore::default(); METHODS.len()],
        sweep: setup.sweep.iter().map(|c| (*c, CommitScore::default())).collect(),
        sweep_sequence: match setup.sequence {
            Some(_) => setup.sweep.iter().map(|c| (*c, CommitScore::default())).collect(),
            None => Vec::new(),
        },
        ..Default::default()
    };
    for track in tracks {
        evaluate_track(setup, track, &mut eval);
    }
    eval
}

fn nearest_preshape(table: &ClassTable, pose: &FieldPose, metric: &PoseMetric) -> Option<u32> {
    table
        .classes
        .iter()
        .min_by(|a, b| metric.distance(&a.pose, pose).total_cmp(&metric.distance(&b.pose, pose)))
        .map(|c| c.preshape)
}

fn evaluate_track(setup: &ReachEvalSetup, track: &ReachTrack, eval: &mut ReachEvaluation) {
    let mut run = TrackRun::new(setup);
    for (i, (t_ns, pose)) in track.samples.iter().enumerate() {
        let progress = track.progress(*t_ns);
        let world = track.in_world.get(i).copied().flatten().map(|(hand, object)| InWorld { hand, object });
        let answers = run.advance(*t_ns, (pose.as_ref(), world), progress);
        let (Some(pose), Some(frame)) = (pose, &answers.frame) else { continue };
        if !(0.0..=1.0).contains(&progress) || i % setup.score_every.max(1) != 0 {
            continue;
        }
        let sample = ScoredSample { setup, track, t_ns: *t_ns, progress };
        let frame_answer = sample.frame_and_fused(frame, answers.fused.as_ref(), eval);
        if let Some(class) =
            knn_classify(setup.knn_train, pose, setup.knn_neighbours, setup.input == InputKind::SevenD, &setup.metric)
        {
            let (right, m, rad) = sample.class_answer(class);
            eval.methods[2].add(progress, right, m, rad, None);
        }
        if let Some(out) = &answers.sequence {
            sample.sequence(out, eval);
        }
        if setup.sequence.is_some() {
            sample.sequence_fused(answers.sequence_fused.as_ref(), answers.sequence.as_ref(), frame_answer, eval);
        }
        sample.baselines(&run.causal_history(), eval);
    }
    run.finish(track, eval);
}

/// What each predictor answered at one sample of a reach.
struct Answers {
    /// MPFNet on this frame alone (where the frame has a pose).
    frame: Option<FrameOutput>,
    /// MPFNet fused over the reach so far.
    fused: Option<ReachOutput>,
    /// The sequence head on the window up to this frame.
    sequence: Option<SequenceOutput>,
    /// The sequence head fused over the reach so far.
    sequence_fused: Option<ReachOutput>,
}

/// One fused predictor over a reach, with the commit it made and its fusion steps (for the sweep).
struct FusedRun {
    predictor: ReachPredictor,
    /// (progress, dt, fused pre-shape posterior) of every fusion step.
    steps: Vec<(f64, f64, Vec<f64>)>,
    commit: CommitTracker,
}

impl FusedRun {
    fn new(setup: &ReachEvalSetup) -> Self {
        let mut predictor = ReachPredictor::new(setup.config, setup.preshapes);
        predictor.record_steps();
        Self { predictor, steps: Vec::new(), commit: CommitTracker::default() }
    }

    fn at_contact(&self) -> bool {
        matches!(self.predictor.phase(), Phase::Contact { .. })
    }
}

/// One reach being scored: both fused predictors (MPFNet frames, the sequence head) and the
/// histories the baselines and the head read.
struct TrackRun<'s, 'a> {
    setup: &'s ReachEvalSetup<'a>,
    frames: FramePredictor,
    mpfnet: FusedRun,
    sequence: FusedRun,
    /// The reach so far, from the recognised start on (the baselines' history).
    history: Vec<(u64, FieldPose)>,
    /// The last 0.25 s (the sequence head's window).
    window: Vec<(u64, FieldPose)>,
    /// Whether the onset detector recognised the reach.
    recognised: bool,
    scratch: (Vec<f32>, Vec<f32>),
}

impl<'s, 'a> TrackRun<'s, 'a> {
    fn new(setup: &'s ReachEvalSetup<'a>) -> Self {
        Self {
            setup,
            frames: FramePredictor::default(),
            mpfnet: FusedRun::new(setup),
            sequence: FusedRun::new(setup),
            history: Vec::new(),
            window: Vec::new(),
            recognised: false,
            scratch: (Vec::new(), Vec::new()),
        }
    }

    /// Feeds one sample to every predictor, causally, and returns their answers.
    fn advance(&mut self, t_ns: u64, (pose, world): (Option<&FieldPose>, Option<InWorld>), progress: f64) -> Answers {
        let setup = self.setup;
        let model = setup.model;
        let frame = pose.map(|p| self.frames.predict(model, &encode_field(p, setup.input)));
        let at = (pose.map(|p| p.translation), world);
        let fused = self.mpfnet.predictor.observe_in_world(model, t_ns, at, frame.as_ref(), 0.0);
        match self.mpfnet.predictor.phase() {
            Phase::Reaching { start_ns } | Phase::Contact { start_ns, .. } => {
                self.recognised = true;
                self.history.retain(|(t, _)| *t >= start_ns);
            }
            Phase::Idle | Phase::TimedOut { .. } => {
                self.history.retain(|(t, _)| t_ns.saturating_sub(*t) < 300_000_000);
            }
        }
        if let Some(p) = pose {
            self.history.push((t_ns, *p));
            self.window.push((t_ns, *p));
            let old = self.window.partition_point(|(t, _)| *t + crate::sequence::WINDOW_KEPT_NS < t_ns);
            self.window.drain(..old);
        }
        let sequence = setup.sequence.and_then(|head| {
            let now = pose?;
            let features = window_features(&self.window)?;
            Some(predict_sequence(model, head, &features, now, &setup.config.end_pose, &mut self.scratch))
        });
        let sequence_fused = setup.sequence.and_then(|_| {
            let output = sequence.as_ref().map(|o| &o.frame);
            self.sequence.predictor.observe_in_world(model, t_ns, at, output, 0.0)
        });
        let FusedRun { predictor, steps, commit } = &mut self.sequence;
        collect_steps(predictor, sequence_fused.as_ref(), progress, commit, steps);
        let FusedRun { predictor, steps, commit } = &mut self.mpfnet;
        collect_steps(predictor, fused.as_ref(), progress, commit, steps);
        Answers { frame, fused, sequence, sequence_fused }
    }

    /// The reach so far in seconds, as the kinematic baselines read it.
    fn causal_history(&self) -> Vec<(f64, FieldPose)> {
        self.history.iter().map(|(t, p)| (*t as f64 * 1e-9, *p)).collect()
    }

    /// The reach's commits, onset and sweep, once every sample is in.
    fn finish(self, track: &ReachTrack, eval: &mut ReachEvaluation) {
        eval.trials += 1;
        eval.onset_missed += usize::from(!self.recognised);
        eval.commit.add(track.preshape, &self.mpfnet.commit.commit);
        if self.setup.sequence.is_some() {
            eval.commit_sequence.add(track.preshape, &self.sequence.commit.commit);
        }
        replay_sweep(&mut eval.sweep, &self.mpfnet.steps, self.mpfnet.at_contact(), track.preshape);
        replay_sweep(&mut eval.sweep_sequence, &self.sequence.steps, self.sequence.at_contact(), track.preshape);
    }
}

/// One scored sample of a reach: each method's answer against the reach's true grasp.
struct ScoredSample<'s, 'a> {
    setup: &'s ReachEvalSetup<'a>,
    track: &'s ReachTrack,
    t_ns: u64,
    progress: f64,
}

/// A method's answer as scored: (pre-shape right, wrist error m, rad).
type Answer = (bool, f64, f64);

impl ScoredSample<'_, '_> {
    fn classes(&self) -> &[motion_field::eval::GraspClass] {
        &self.setup.table.classes
    }

    /// A class as the answer: its pre-shape, and its centroid as the wrist.
    fn class_answer(&self, class: usize) -> Answer {
        let classes = self.classes();
        let c = &classes[class.min(classes.len() - 1)];
        let (m, rad) = c.pose.distance_to(&self.track.grasp);
        (c.preshape == self.track.preshape, m, rad)
    }

    /// MPFNet on the frame alone (method 0) and fused (method 1); returns the frame's answer
    /// and its pre-shape confidence, which the fused methods fall back on before the onset.
    fn frame_and_fused(
        &self,
        frame: &FrameOutput,
        fused: Option<&ReachOutput>,
        eval: &mut ReachEvaluation,
    ) -> (Answer, f64) {
        let setup = self.setup;
        let classes = self.classes();
        let frame_preshapes = reach::fusion::marginal(
            &frame.probabilities.iter().map(|p| f64::from(*p)).collect::<Vec<_>>(),
            &setup.model.class_preshape,
            setup.preshapes,
        );
        let best = frame.ranked()[0];
        let (right, m, rad) = self.class_answer(best);
        let confidence = frame_preshapes[classes[best].preshape as usize];
        eval.methods[0].add(self.progress, right, m, rad, Some(confidence));
        match fused {
            Some(out) => {
                let (_, m, rad) = self.class_answer(out.class);
                let right = out.preshape == self.track.preshape;
                eval.methods[1].add(self.progress, right, m, rad, Some(out.preshape_confidence));
            }
            // Before the reach is recognised the node publishes the single-frame answer alone.
            None => eval.methods[1].add(self.progress, right, m, rad, Some(confidence)),
        }
        ((right, m, rad), confidence)
    }

    /// The sequence head on this window (method 6), and its time to contact (methods 6 and 7).
    fn sequence(&self, out: &SequenceOutput, eval: &mut ReachEvaluation) {
        let setup = self.setup;
        let classes = self.classes();
        let best = out.frame.ranked()[0];
        // The wrist answered: the chosen class's centroid blended with the regressed end pose.
        let wrist = setup.config.end_pose.blend(Some(&classes[best].pose), out).unwrap_or(classes[best].pose);
        let (wm, wrad) = wrist.distance_to(&self.track.grasp);
        let preshapes = reach::fusion::marginal(
            &out.frame.probabilities.iter().map(|p| f64::from(*p)).collect::<Vec<_>>(),
            &setup.model.class_preshape,
            setup.preshapes,
        );
        let best_preshape = classes[best].preshape;
        let right = best_preshape == self.track.preshape;
        eval.methods[6].add(self.progress, right, wm, wrad, Some(preshapes[best_preshape as usize]));
        if let Some(ttc) = out.time_to_contact_s {
            let truth = self.track.contact_ns.saturating_sub(self.t_ns) as f64 * 1e-9;
            eval.methods[6].add_time_to_contact(self.progress, ttc - truth);
            eval.methods[7].add_time_to_contact(self.progress, ttc - truth);
        }
    }

    /// What the node publishes with a sequence head (method 7): the fused state, the wrist its
    /// class's centroid blended with the regression, and before the reach is recognised the
    /// single MPFNet frame's answer.
    fn sequence_fused(
        &self,
        fused: Option<&ReachOutput>,
        sequence: Option<&SequenceOutput>,
        (frame, frame_confidence): (Answer, f64),
        eval: &mut ReachEvaluation,
    ) {
        let Some(f) = fused else {
            let (right, m, rad) = frame;
            eval.methods[7].add(self.progress, right, m, rad, Some(frame_confidence));
            return;
        };
        let classes = self.classes();
        // The head's own wrist estimate where it answered (as the node sends it).
        let centroid = &classes[f.class.min(classes.len() - 1)].pose;
        let wrist = sequence.and_then(|o| {
            let best = o.frame.best().map(|c| classes[c].pose);
            self.setup.config.end_pose.blend(best.as_ref(), o)
        });
        let (wm, wrad) = wrist.unwrap_or(*centroid).distance_to(&self.track.grasp);
        eval.methods[7].add(self.progress, f.preshape == self.track.preshape, wm, wrad, Some(f.preshape_confidence))
    }

    /// The kinematic baselines (methods 3 to 5) on the reach so far.
    fn baselines(&self, causal: &[(f64, FieldPose)], eval: &mut ReachEvaluation) {
        let setup = self.setup;
        let baselines = [current_pose(causal), constant_velocity(causal, 0.05), minimum_jerk_endpoint(causal)];
        for (slot, predicted) in eval.methods[3..6].iter_mut().zip(baselines) {
            if let Some(predicted) = predicted {
                let (m, rad) = predicted.distance_to(&self.track.grasp);
                let right = nearest_preshape(setup.table, &predicted, &setup.metric) == Some(self.track.preshape);
                slot.add(self.progress, right, m, rad, None);
            }
        }
    }
}

/// After one sample: the commit tracker follows the fused output, and the fusion steps taken
/// (for the sweep) are kept with the sample's progress; a new reach starts a new list.
fn collect_steps(
    predictor: &mut ReachPredictor,
    fused: Option<&ReachOutput>,
    progress: f64,
    commit: &mut CommitTracker,
    steps: &mut Vec<(f64, f64, Vec<f64>)>,
) {
    let new_steps = predictor.take_steps();
    if let Some(out) = fused {
        if commit.observe(out, progress) {
            steps.clear();
        }
        if !out.at_contact {
            // A step replayed at the onset is acted on only now: it counts at this sample.
            steps.extend(new_steps.into_iter().map(|(_, dt, posterior)| (progress, dt, posterior)));
        }
    }
}

/// The commit rule at every threshold of `sweep`, over one reach's fusion steps.
fn replay_sweep(
    sweep: &mut [(CommitConfig, CommitScore)],
    steps: &[(f64, f64, Vec<f64>)],
    reached_contact: bool,
    true_preshape: u32,
) {
    for (config, score) in sweep {
        let mut rule = CommitRule::new(*config);
        let mut trial = TrialCommit::default();
        let mut commit_at = |event: CommitEvent, progress: f64| {
            if let (CommitEvent::Committed(p), None) = (event, trial.first_commit_at) {
                trial.first_commit_at = Some(progress.clamp(0.0, 1.0));
                trial.first_preshape = Some(p);
            }
        };
        for (progress, dt, posterior) in steps {
            commit_at(rule.update(posterior, *dt), *progress);
        }
        // Contact (the steps end there): the rule's decision at contact.
        if let (Some((progress, _, posterior)), true) = (steps.last(), reached_contact) {
            commit_at(rule.decide_at_contact(posterior), *progress);
        }
        trial.final_preshape = rule.committed();
        trial.flips = rule.flips();
        score.add(true_preshape, &trial);
    }
}
