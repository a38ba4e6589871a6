//! The online-eval node: when a source carries trial annotations (the synthetic rig, an
//! annotated recording), every live prediction is scored against the trial's truth — pre-shape
//! right or wrong, distance from the predicted wrist position to the true grasp — by tenth of
//! the reach (hand leaving rest to contact), plus end-to-end latency from the trace headers.
//! At exit it writes a Markdown summary into the run directory, which `mpf run` prints.

use bus_types::{GraspPrediction, Pose, ReachFlags, SampleFlags, TrialAnnotation};
use pipeline_spec::{validate_config_as, In, NodeKindDescriptor, NodeRole};
use reach::score::{CommitScore, MethodScore, TrialCommit};
use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// `[nodes.<id>.config]` of an online-eval node (no fields yet).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {}

/// The ports, declared once: the descriptor lists them and `main` opens them.
pub const TRIALS: In<TrialAnnotation> = In::new("trials");
pub const PREDICTION: In<GraspPrediction> = In::new("prediction");

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "online-eval",
    binary: "mpf-online-eval",
    role: NodeRole::Sink,
    summary: "scores live predictions against trial annotations; a summary at exit",
    inputs: &[TRIALS.descriptor(), PREDICTION.descriptor()],
    accepts_any_input: false,
    outputs: &[],
    validate_config: validate_config_as::<Config>,
};

#[derive(Debug, Default, Clone, Copy, PartialEq)]
struct Tenth {
    predictions: u64,
    preshape_right: u64,
    error_m_sum: f64,
}

/// One trial's score.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
struct TrialScore {
    predictions: u64,
    preshape_right: u64,
    error_m_sum: f64,
    /// Error of the latest scored prediction (the one nearest contact so far).
    last_error_m: f64,
    /// Progress of the latest wrong pre-shape (None: right throughout).
    last_wrong_at: Option<f64>,
    /// What the commit rule did in this trial's reach.
    commit: TrialCommit,
}

/// Trials listed one by one in the summary (the rest are in the totals).
const TRIALS_LISTED: usize = 40;

/// The running score.
#[derive(Debug, Default)]
pub struct OnlineEvaluation {
    trials: Vec<TrialAnnotation>,
    per_trial: Vec<TrialScore>,
    by_tenth: [Tenth; 10],
    outside_reach: u64,
    invalid: u64,
    /// End-to-end latencies, in constant memory.
    latencies_ns: node_kit::LatencyHistogram,
    /// Trials announced so far (old ones past the listed first few are folded into
    /// `folded_commits`, so memory stays flat over a long session).
    trials_seen: u64,
    folded_commits: CommitScore,
    /// The single-frame and the fused answers, scored by the same code as `mpf eval`'s reach
    /// evaluation (`reach::score`).
    frame_score: MethodScore,
    fused_score: MethodScore,
    /// Which start of the node this is (a restart sees only what came after it).
    start: u32,
    /// The first prediction's `origin_seq`: everything before it was never scored.
    first_seq: Option<u64>,
    predictions: u64,
    last_seq: Option<u64>,
    frames_missed: u64,
}

/// Translation (m) and rotation (rad) between a predicted and a true wrist pose.
fn pose_error(predicted: &Pose, truth: &Pose) -> (f64, f64) {
    let (p, g) = (predicted.translation, truth.translation);
    let m = ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2) + (p[2] - g[2]).powi(2)).sqrt();
    let dot: f64 = predicted.rotation_xyzw.iter().zip(&truth.rotation_xyzw).map(|(a, b)| a * b).sum();
    (m, 2.0 * dot.abs().min(1.0).acos())
}

/// The evaluation's figures, for a program to read after the run
/// (`<run dir>/scores/<node>.json`; `mpf eval --online` writes its tables from them).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OnlineScores {
    /// Trials announced.
    pub trials: u64,
    /// Predictions received, valid or not, and the frames between them that none came for
    /// (gaps in the frames' `origin_seq`).
    pub predictions: u64,
    pub frames_missed: u64,
    /// Valid predictions scored during reaches, outside them, and predictions not valid.
    pub scored: u64,
    pub outside_reach: u64,
    pub invalid: u64,
    /// The single-frame answer (`best`) along the reach.
    pub frame: MethodScore,
    /// The reach-so-far answer (`reach`): the fused MPFNet posteriors, or the sequence head's
    /// where the model has one; the single frame's until the reach is recognised.
    pub fused: MethodScore,
    /// The node's commit rule, per reach with scored predictions.
    pub commit: CommitScore,
    /// End-to-end latency (source receive to this node), microseconds.
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    /// Which start of the node this is (above 1: earlier predictions were missed).
    pub start: u32,
}

impl OnlineEvaluation {
    pub fn on_trial(&mut self, trial: &TrialAnnotation) {
        self.trials.push(*trial);
        self.per_trial.push(TrialScore::default());
        self.trials_seen += 1;
    }

    /// Folds trials that ended before `now_ns`, past the first [`TRIALS_LISTED`] (which the
    /// summary lists), into the totals: no prediction can score them any more. `now_ns` is a
    /// prediction's capture time, not a new trial's start: a replay's annotations run ahead of
    /// the predictions still in the graph, whose trials must stay until they are scored.
    fn fold_finished(&mut self, now_ns: u64) {
        let mut index = TRIALS_LISTED;
        while index < self.trials.len() {
            if self.trials[index].end_ns < now_ns {
                let (trial, score) = (self.trials.remove(index), self.per_trial.remove(index));
                if score.predictions > 0 {
                    self.folded_commits.add(trial.preshape, &score.commit);
                }
            } else {
                index += 1;
            }
        }
    }

    /// A restarted evaluation (start 2, 3, ...) says so in its summary, with what it missed.
    pub fn set_start(&mut self, start: u32) {
        self.start = start;
    }

    /// Scores one prediction; `recv_ns` is when this node took it (for end-to-end latency).
    pub fn on_prediction(&mut self, prediction: &GraspPrediction, recv_ns: u64) {
        let seq = prediction.trace.origin_seq;
        self.first_seq.get_or_insert(seq);
        self.predictions += 1;
        if let Some(last) = self.last_seq.replace(seq) {
            self.frames_missed += seq.saturating_sub(last + 1);
        }
        if let Some(first) = prediction.trace.stamps().first() {
            self.latencies_ns.record(recv_ns.saturating_sub(first.recv_ns));
        }
        if !prediction.flags.contains(SampleFlags::VALID) {
            self.invalid += 1;
            return;
        }
        let t = prediction.trace.capture_ns;
        self.fold_finished(t);
        let Some(index) = self.trials.iter().rposition(|a| a.rest_start_ns <= t && t <= a.end_ns) else {
            self.outside_reach += 1;
            return;
        };
        let trial = self.trials[index];
        if t < trial.reach_start_ns || t > trial.contact_ns || trial.contact_ns <= trial.reach_start_ns {
            self.outside_reach += 1;
            return;
        }
        let progress = (t - trial.reach_start_ns) as f64 / (trial.contact_ns - trial.reach_start_ns) as f64;
        self.score_reach(index, progress, prediction);
        let tenth = &mut self.by_tenth[((progress * 10.0) as usize).min(9)];
        tenth.predictions += 1;
        tenth.preshape_right += (prediction.best.preshape == trial.preshape) as u64;
        let (p, g) = (prediction.best.wrist_pose.translation, trial.grasp_in_object.translation);
        let error_m = ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2) + (p[2] - g[2]).powi(2)).sqrt();
        tenth.error_m_sum += error_m;
        let right = prediction.best.preshape == trial.preshape;
        let score = &mut self.per_trial[index];
        score.predictions += 1;
        score.preshape_right += right as u64;
        score.error_m_sum += error_m;
        score.last_error_m = error_m;
        if !right {
            score.last_wrong_at = Some(progress);
        }
    }

    /// The fused answer and the commit, scored as `mpf eval` scores them.
    fn score_reach(&mut self, index: usize, progress: f64, prediction: &GraspPrediction) {
        let trial = self.trials[index];
        let best = &prediction.best;
        let (m, rad) = pose_error(&best.wrist_pose, &trial.grasp_in_object);
        let right = best.preshape == trial.preshape;
        self.frame_score.add(progress, right, m, rad, None);
        let reach = &prediction.reach;
        // A reach state of this trial's reach (not one recognised before the trial began).
        if reach.flags.contains(ReachFlags::IN_REACH) && reach.reach_start_ns >= trial.rest_start_ns {
            let (m, rad) = pose_error(&reach.wrist_pose, &trial.grasp_in_object);
            self.fused_score.add(
                progress,
                reach.preshape == trial.preshape,
                m,
                rad,
                Some(f64::from(reach.preshape_confidence)),
            );
            if reach.flags.contains(ReachFlags::HAS_TIME_TO_CONTACT) {
                let truth = trial.contact_ns.saturating_sub(prediction.trace.capture_ns) as f64 * 1e-9;
                self.fused_score.add_time_to_contact(progress, f64::from(reach.time_to_contact_s) - truth);
            }
            let commit = &mut self.per_trial[index].commit;
            if reach.flags.contains(ReachFlags::COMMITTED) {
                if commit.first_commit_at.is_none() {
                    commit.first_commit_at = Some(progress.clamp(0.0, 1.0));
                    commit.first_preshape = Some(reach.committed_preshape);
                }
                commit.final_preshape = Some(reach.committed_preshape);
                commit.flips = reach.flips;
            }
        } else {
            // Before the reach is recognised the node's answer is the single frame's.
            self.fused_score.add(progress, right, m, rad, None);
        }
    }

    /// Every figure, for `<run dir>/scores`.
    pub fn scores(&self) -> OnlineScores {
        OnlineScores {
            trials: self.trials_seen,
            predictions: self.predictions,
            frames_missed: self.frames_missed,
            scored: self.by_tenth.iter().map(|t| t.predictions).sum(),
            outside_reach: self.outside_reach,
            invalid: self.invalid,
            frame: self.frame_score.clone(),
            fused: self.fused_score.clone(),
            commit: self.commit_score(),
            latency_p50_us: self.percentile_us(0.5),
            latency_p99_us: self.percentile_us(0.99),
            start: self.start,
        }
    }

    /// The commit figures over every trial with scored predictions.
    pub fn commit_score(&self) -> CommitScore {
        let mut score = self.folded_commits.clone();
        for (trial, s) in self.trials.iter().zip(&self.per_trial).filter(|(_, s)| s.predictions > 0) {
            score.add(trial.preshape, &s.commit);
        }
        score
    }

    /// Fused pre-shape accuracy over the whole reach (None before any scored prediction).
    pub fn fused_preshape_accuracy(&self) -> Option<f64> {
        let all = self.fused_score.overall();
        (all.samples > 0).then(|| all.preshape_accuracy())
    }

    /// Pre-shape accuracy over the whole reach (None before any scored prediction).
    pub fn preshape_accuracy(&self) -> Option<f64> {
        let (n, right) = self.by_tenth.iter().fold((0, 0), |(n, r), t| (n + t.predictions, r + t.preshape_right));
        (n > 0).then(|| right as f64 / n as f64)
    }

    /// A latency percentile in microseconds (NaN before any).
    fn percentile_us(&self, p: f64) -> f64 {
        self.latencies_ns.percentile(p).map(|ns| ns as f64 / 1000.0).unwrap_or(f64::NAN)
    }

    /// The Markdown summary.
    pub fn summary(&self, node: &str) -> String {
        let scored: u64 = self.by_tenth.iter().map(|t| t.predictions).sum();
        let mut md = String::new();
        let _ = writeln!(md, "## Online evaluation (`{node}`)\n");
        if self.start > 1 {
            let _ = writeln!(
                md,
                "> **Restarted** (start {}): only predictions from frame {} on are scored here; the {} before it were missed by this evaluation.\n",
                self.start,
                self.first_seq.unwrap_or(0),
                self.first_seq.unwrap_or(0)
            );
        }
        let _ = writeln!(
            md,
            "{} trials, {scored} predictions during reaches, {} outside them (rest, hold, return), {} not valid.",
            self.trials_seen, self.outside_reach, self.invalid
        );
        if let Some(acc) = self.preshape_accuracy() {
            let _ = writeln!(md, "Pre-shape accuracy over the reach: {:.1} %.", 100.0 * acc);
        }
        if let Some(acc) = self.fused_preshape_accuracy() {
            let _ = writeln!(md, "Fused pre-shape accuracy over the reach: {:.1} %.", 100.0 * acc);
        }
        let commit = self.commit_score();
        if commit.trials > 0 {
            let _ = writeln!(
                md,
                "Commit: {:.1} % of reaches committed, committed pre-shape right in {:.1} %, median first commit at {:.0} % of the reach, {:.2} flips per reach.",
                100.0 * commit.committed_share(),
                100.0 * commit.committed_accuracy(),
                100.0 * commit.median_commit_at(),
                commit.flips_per_trial()
            );
        }
        let _ = writeln!(
            md,
            "End-to-end latency (source receive -> this node): p50 {:.0} us, p99 {:.0} us.\n",
            self.percentile_us(0.5),
            self.percentile_us(0.99)
        );
        self.write_tenths(&mut md);
        self.write_per_trial(&mut md);
        md
    }

    /// The table of the reach by tenth: single-frame and fused scores.
    fn write_tenths(&self, md: &mut String) {
        let _ = writeln!(md, "| reach progress | predictions | pre-shape right % | error distance cm | fused pre-shape right % | fused error cm | fused error deg | time-to-contact error ms |");
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
        for (i, t) in self.by_tenth.iter().enumerate() {
            if t.predictions == 0 {
                continue;
            }
            let fused = &self.fused_score.by_tenth[i];
            let _ = writeln!(
                md,
                "| {}-{} % | {} | {:.1} | {:.2} | {:.1} | {:.2} | {:.1} | {} |",
                i * 10,
                i * 10 + 10,
                t.predictions,
                100.0 * t.preshape_right as f64 / t.predictions as f64,
                100.0 * t.error_m_sum / t.predictions as f64,
                100.0 * fused.preshape_accuracy(),
                fused.error_cm(),
                fused.rotation_deg(),
                fused.time_to_contact_error_ms().map(|v| format!("{v:.0}")).unwrap_or_else(|| "-".into())
            );
        }
    }

    /// The first trials scored, one line each.
    fn write_per_trial(&self, md: &mut String) {
        let catalogue = object_catalogue::Catalogue::ycb();
        let scored_trials: Vec<(usize, &TrialScore)> =
            self.per_trial.iter().enumerate().filter(|(_, s)| s.predictions > 0).collect();
        if !scored_trials.is_empty() {
            let _ = writeln!(md, "\n### Per trial\n");
            let _ = writeln!(
                md,
                "| trial | object | pre-shape | predictions | pre-shape right % | mean error cm | last error cm | right from |"
            );
            let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
            for (index, score) in scored_trials.iter().take(TRIALS_LISTED) {
                let trial = &self.trials[*index];
                let object = catalogue.objects.get(trial.object_id as usize).map(|o| o.name.as_str()).unwrap_or("?");
                let right_from = match score.last_wrong_at {
                    None => "start".to_string(),
                    Some(p) if score.preshape_right > 0 && p < 1.0 => format!("{:.0} %", 100.0 * p),
                    Some(_) => "never".to_string(),
                };
                let _ = writeln!(
                    md,
                    "| {} | {object} | {} | {} | {:.1} | {:.2} | {:.2} | {right_from} |",
                    trial.trial,
                    catalogue.preshape_name(trial.preshape),
                    score.predictions,
                    100.0 * score.preshape_right as f64 / score.predictions as f64,
                    100.0 * score.error_m_sum / score.predictions as f64,
                    100.0 * score.last_error_m
                );
            }
            if scored_trials.len() > TRIALS_LISTED {
                let _ = writeln!(md, "\n({} more trials in the totals above.)", scored_trials.len() - TRIALS_LISTED);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{GraspCandidate, Pose, StageStamp, TraceHeader};

    #[test]
    fn scores_by_progress_of_the_reach() {
        let mut eval = OnlineEvaluation::default();
        let grasp = Pose { translation: [0.1, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        eval.on_trial(&TrialAnnotation {
            preshape: 2,
            rest_start_ns: 0,
            reach_start_ns: 1000,
            contact_ns: 2000,
            end_ns: 3000,
            grasp_in_object: grasp,
            ..Default::default()
        });
        let prediction = |t: u64, preshape: u32, x: f64| {
            let mut trace = TraceHeader::new(0, t);
            trace.push_stamp(StageStamp { recv_ns: t, send_ns: t + 10, ..Default::default() });
            GraspPrediction {
                trace,
                flags: SampleFlags::VALID,
                best: GraspCandidate {
                    preshape,
                    wrist_pose: Pose { translation: [x, 0.0, 0.0], ..grasp },
                    ..Default::default()
                },
                ..Default::default()
            }
        };
        eval.on_prediction(&prediction(500, 2, 0.1), 600); // at rest: not scored
        eval.on_prediction(&prediction(1050, 1, 0.2), 1100); // 5 % into the reach, wrong, 10 cm off
        eval.on_prediction(&prediction(1950, 2, 0.1), 2000); // 95 %, right, exact
        assert_eq!(eval.outside_reach, 1);
        assert_eq!(eval.preshape_accuracy(), Some(0.5));
        assert_eq!(eval.by_tenth[0].predictions, 1);
        assert!((eval.by_tenth[0].error_m_sum - 0.1).abs() < 1e-12);
        let summary = eval.summary("eval");
        assert!(
            summary.contains("Pre-shape accuracy over the reach: 50.0 %")
                && summary.contains("| 90-100 % | 1 | 100.0 | 0.00 | 100.0 | 0.00 | 0.0 |"),
            "{summary}"
        );
        assert!(!summary.contains("Restarted"));
        eval.set_start(2);
        assert!(eval.summary("eval").contains("> **Restarted** (start 2): only predictions from frame 0 on"));
        // Per trial: wrong at 5 %, right from then on; the last prediction is exact.
        assert!(summary.contains("| 0 | 002_master_chef_can | tripod | 2 | 50.0 | 5.00 | 0.00 | 5 % |"), "{summary}");
    }

    #[test]
    fn a_long_session_keeps_memory_flat_and_its_totals_whole() {
        let mut eval = OnlineEvaluation::default();
        let trials = 500u64;
        for k in 0..trials {
            let base = k * 10_000;
            eval.on_trial(&TrialAnnotation {
                trial: k as u32,
                preshape: 1,
                rest_start_ns: base,
                reach_start_ns: base + 1000,
                contact_ns: base + 2000,
                end_ns: base + 3000,
                ..Default::default()
            });
            for t in [1100, 1500, 1900] {
                let mut trace = TraceHeader::new(k, base + t);
                trace.push_stamp(StageStamp { recv_ns: base + t, send_ns: base + t + 5, ..Default::default() });
                let prediction = GraspPrediction {
                    trace,
                    flags: SampleFlags::VALID,
                    best: GraspCandidate { preshape: 1, ..Default::default() },
                    ..Default::default()
                };
                eval.on_prediction(&prediction, base + t + 250_000);
            }
        }
        assert!(eval.trials.len() <= TRIALS_LISTED + 1, "{} trials held", eval.trials.len());
        assert_eq!(eval.commit_score().trials, trials, "folded trials still count");
        assert_eq!(eval.preshape_accuracy(), Some(1.0));
        let summary = eval.summary("eval");
        assert!(summary.contains("500 trials, 1500 predictions during reaches"), "{summary}");
        // 250 us end to end, within the histogram's 3 %.
        let p50 = eval.percentile_us(0.5);
        assert!((p50 - 250.0).abs() < 8.0, "{p50}");
    }
}
