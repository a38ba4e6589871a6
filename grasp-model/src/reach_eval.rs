//! Scoring every method along held-out reaches, frame by frame and causally, as the live graph
//! would make its predictions: MPFNet on each frame, MPFNet fused over the reach (with the
//! commit rule, and a sweep of its thresholds), kNN, and the kinematic baselines.

use crate::baselines::{constant_velocity, current_pose, minimum_jerk_endpoint};
use crate::encoding::encode_field;
use crate::frame::FramePredictor;
use crate::reach_predictor::{ReachConfig, ReachOutput, ReachPredictor};
use crate::sequence::{predict_sequence, window_features};
use motion_field::eval::ClassTable;
use motion_field::knn::{knn_classify, KnnPoint};
use motion_field::{FieldPose, PoseMetric, ReachTrack};
use mpfnet::checkpoint::{InputKind, ObjectModel};
use mpfnet::SequenceHead;
use reach::commit::{CommitConfig, CommitEvent, CommitRule};
use reach::onset::Phase;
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
    let model = setup.model;
    let classes = &setup.table.classes;
    let mut predictor = ReachPredictor::new(setup.config, setup.preshapes);
    predictor.record_steps();
    let mut frames = FramePredictor::default();
    let mut history: Vec<(u64, FieldPose)> = Vec::new();
    // (progress, dt, fused pre-shape posterior) of every fusion step, for the sweep.
    let mut steps: Vec<(f64, f64, Vec<f64>)> = Vec::new();
    let mut commit = CommitTracker::default();
    let mut recognised = false;
    // The sequence model: its own window and its own fused state.
    let mut sequence_predictor = ReachPredictor::new(setup.config, setup.preshapes);
    sequence_predictor.record_steps();
    let mut sequence_steps: Vec<(f64, f64, Vec<f64>)> = Vec::new();
    let mut sequence_commit = CommitTracker::default();
    let mut window: Vec<(f64, FieldPose)> = Vec::new();
    let mut scratch = (Vec::new(), Vec::new());
    for (i, (t_ns, pose)) in track.samples.iter().enumerate() {
        let progress = track.progress(*t_ns);
        let frame = pose.map(|p| frames.predict(model, &encode_field(&p, setup.input)));
        let fused = predictor.observe(model, *t_ns, pose.map(|p| p.translation), frame.as_ref());
        // The reach so far, from the recognised start on (the baselines' history).
        match predictor.phase() {
            Phase::Reaching { start_ns } | Phase::Contact { start_ns, .. } => {
                recognised = true;
                history.retain(|(t, _)| *t >= start_ns);
            }
            Phase::Idle | Phase::TimedOut { .. } => {
                history.retain(|(t, _)| t_ns.saturating_sub(*t) < 300_000_000);
            }
        }
        if let Some(p) = pose {
            history.push((*t_ns, *p));
            window.push((*t_ns as f64 * 1e-9, *p));
            let old = window.partition_point(|(t, _)| *t < *t_ns as f64 * 1e-9 - 0.25);
            window.drain(..old);
        }
        let sequence = setup.sequence.and_then(|head| {
            let now = (*pose)?;
            let features = window_features(&window)?;
            Some((model, predict_sequence(model, head, &features, &now, &setup.config.end_pose, &mut scratch)))
        });
        let sequence_fused = setup.sequence.and_then(|_| {
            let output = sequence.as_ref().map(|(_, o)| &o.frame);
            sequence_predictor.observe(model, *t_ns, pose.map(|p| p.translation), output)
        });
        collect_steps(
            &mut sequence_predictor,
            sequence_fused.as_ref(),
            progress,
            &mut sequence_commit,
            &mut sequence_steps,
        );
        collect_steps(&mut predictor, fused.as_ref(), progress, &mut commit, &mut steps);
        let (Some(pose), Some(frame)) = (pose, &frame) else { continue };
        if !(0.0..=1.0).contains(&progress) || i % setup.score_every.max(1) != 0 {
            continue;
        }
        let score = |class: usize| {
            let c = &classes[class.min(classes.len() - 1)];
            let (m, rad) = c.pose.distance_to(&track.grasp);
            (c.preshape == track.preshape, m, rad)
        };
        let frame_preshapes = reach::fusion::marginal(
            &frame.probabilities.iter().map(|p| f64::from(*p)).collect::<Vec<_>>(),
            &model.class_preshape,
            setup.preshapes,
        );
        let best = frame.ranked()[0];
        let (right, m, rad) = score(best);
        let frame_confidence = frame_preshapes[classes[best].preshape as usize];
        let (frame_right, frame_m, frame_rad) = (right, m, rad);
        eval.methods[0].add(progress, right, m, rad, Some(frame_confidence));
        match &fused {
            Some(out) => {
                let (_, m, rad) = score(out.class);
                eval.methods[1].add(progress, out.preshape == track.preshape, m, rad, Some(out.preshape_confidence));
            }
            // Before the reach is recognised the node publishes the single-frame answer alone.
            None => {
                eval.methods[1].add(progress, right, m, rad, Some(frame_preshapes[classes[best].preshape as usize]))
            }
        }
        let seven_d = setup.input == InputKind::SevenD;
        if let Some(class) = knn_classify(setup.knn_train, pose, setup.knn_neighbours, seven_d, &setup.metric) {
            let (right, m, rad) = score(class);
            eval.methods[2].add(progress, right, m, rad, None);
        }
        let causal: Vec<(f64, FieldPose)> = history.iter().map(|(t, p)| (*t as f64 * 1e-9, *p)).collect();
        let baselines = [current_pose(&causal), constant_velocity(&causal, 0.05), minimum_jerk_endpoint(&causal)];
        if let Some((m, out)) = &sequence {
            let best = out.frame.ranked()[0];
            // The wrist answered: the chosen class's centroid blended with the regressed end pose.
            let end_pose = &setup.config.end_pose;
            let wrist = end_pose.blend(Some(&classes[best].pose), out).unwrap_or(classes[best].pose);
            let (wm, wrad) = wrist.distance_to(&track.grasp);
            let preshapes = reach::fusion::marginal(
                &out.frame.probabilities.iter().map(|p| f64::from(*p)).collect::<Vec<_>>(),
                &m.class_preshape,
                setup.preshapes,
            );
            let best_preshape = classes[best].preshape;
            let right = best_preshape == track.preshape;
            eval.methods[6].add(progress, right, wm, wrad, Some(preshapes[best_preshape as usize]));
            if let Some(ttc) = out.time_to_contact_s {
                let truth = track.contact_ns.saturating_sub(*t_ns) as f64 * 1e-9;
                eval.methods[6].add_time_to_contact(progress, ttc - truth);
                eval.methods[7].add_time_to_contact(progress, ttc - truth);
            }
        }
        // What the node publishes with a sequence head: the fused state (the wrist its class's
        // centroid blended with the regression), and before the reach is recognised the single
        // MPFNet frame's answer.
        if setup.sequence.is_some() {
            match &sequence_fused {
                Some(f) => {
                    // The head's own wrist estimate where it answered (as the node sends it).
                    let centroid = &classes[f.class.min(classes.len() - 1)].pose;
                    let regressed = sequence.as_ref().map(|(_, o)| o);
                    let wrist = regressed.and_then(|o| {
                        let best = o.frame.best().map(|c| classes[c].pose);
                        setup.config.end_pose.blend(best.as_ref(), o)
                    });
                    let (wm, wrad) = wrist.unwrap_or(*centroid).distance_to(&track.grasp);
                    eval.methods[7].add(progress, f.preshape == track.preshape, wm, wrad, Some(f.preshape_confidence))
                }
                None => eval.methods[7].add(progress, frame_right, frame_m, frame_rad, Some(frame_confidence)),
            }
        }
        for (slot, predicted) in eval.methods[3..6].iter_mut().zip(baselines) {
            if let Some(predicted) = predicted {
                let (m, rad) = predicted.distance_to(&track.grasp);
                let right = nearest_preshape(setup.table, &predicted, &setup.metric) == Some(track.preshape);
                slot.add(progress, right, m, rad, None);
            }
        }
    }
    eval.trials += 1;
    eval.onset_missed += usize::from(!recognised);
    eval.commit.add(track.preshape, &commit.commit);
    if setup.sequence.is_some() {
        eval.commit_sequence.add(track.preshape, &sequence_commit.commit);
    }
    let at_contact = |p: &ReachPredictor| matches!(p.phase(), Phase::Contact { .. });
    replay_sweep(&mut eval.sweep, &steps, at_contact(&predictor), track.preshape);
    replay_sweep(&mut eval.sweep_sequence, &sequence_steps, at_contact(&sequence_predictor), track.preshape);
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
