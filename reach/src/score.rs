//! Scores of predictions made along reaches, shared by `mpf eval` and the online-eval node so
//! the offline and the online figures are computed by the same lines.
//!
//! Progress is the share of the reach's duration (hand leaving rest to contact, from the
//! trial's truth) elapsed at the sample's capture time; tenths of it bin every figure.

use crate::calibration::Reliability;

/// One tenth of the reach.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tenth {
    pub samples: u64,
    pub preshape_right: u64,
    pub error_m_sum: f64,
    pub rotation_rad_sum: f64,
    /// Samples with a time-to-contact estimate, and the sum of its absolute errors (s).
    pub time_to_contact_samples: u64,
    pub time_to_contact_error_s_sum: f64,
}

impl Tenth {
    pub fn preshape_accuracy(&self) -> f64 {
        self.preshape_right as f64 / self.samples.max(1) as f64
    }
    pub fn error_cm(&self) -> f64 {
        100.0 * self.error_m_sum / self.samples.max(1) as f64
    }
    pub fn rotation_deg(&self) -> f64 {
        self.rotation_rad_sum.to_degrees() / self.samples.max(1) as f64
    }
    /// Mean absolute error of the time-to-contact estimate (ms); None without estimates.
    pub fn time_to_contact_error_ms(&self) -> Option<f64> {
        (self.time_to_contact_samples > 0)
            .then(|| 1e3 * self.time_to_contact_error_s_sum / self.time_to_contact_samples as f64)
    }
    fn merge(&mut self, other: &Tenth) {
        self.time_to_contact_samples += other.time_to_contact_samples;
        self.time_to_contact_error_s_sum += other.time_to_contact_error_s_sum;
        self.samples += other.samples;
        self.preshape_right += other.preshape_right;
        self.error_m_sum += other.error_m_sum;
        self.rotation_rad_sum += other.rotation_rad_sum;
    }
}

/// The tenth a progress in [0, 1] falls in.
pub fn tenth_of(progress: f64) -> usize {
    ((progress.clamp(0.0, 1.0) * 10.0) as usize).min(9)
}

/// One method's answers along reaches: pre-shape right, wrist error, and (when the method has
/// one) the confidence of its pre-shape for calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MethodScore {
    pub by_tenth: [Tenth; 10],
    pub reliability: Reliability,
}

impl Default for MethodScore {
    fn default() -> Self {
        Self { by_tenth: [Tenth::default(); 10], reliability: Reliability::new(10) }
    }
}

impl MethodScore {
    pub fn add(
        &mut self,
        progress: f64,
        preshape_right: bool,
        error_m: f64,
        rotation_rad: f64,
        confidence: Option<f64>,
    ) {
        let tenth = &mut self.by_tenth[tenth_of(progress)];
        tenth.samples += 1;
        tenth.preshape_right += u64::from(preshape_right);
        tenth.error_m_sum += error_m;
        tenth.rotation_rad_sum += rotation_rad;
        if let Some(c) = confidence {
            self.reliability.add(c, preshape_right);
        }
    }

    /// A time-to-contact estimate at `progress`, `error_s` off the truth.
    pub fn add_time_to_contact(&mut self, progress: f64, error_s: f64) {
        let tenth = &mut self.by_tenth[tenth_of(progress)];
        tenth.time_to_contact_samples += 1;
        tenth.time_to_contact_error_s_sum += error_s.abs();
    }

    pub fn merge(&mut self, other: &MethodScore) {
        for (a, b) in self.by_tenth.iter_mut().zip(&other.by_tenth) {
            a.merge(b);
        }
        self.reliability.merge(&other.reliability);
    }

    /// Every tenth together.
    pub fn overall(&self) -> Tenth {
        let mut total = Tenth::default();
        self.by_tenth.iter().for_each(|t| total.merge(t));
        total
    }

    /// The tenths from `from` (0..10) on, together.
    pub fn from_tenth(&self, from: usize) -> Tenth {
        let mut total = Tenth::default();
        self.by_tenth.iter().skip(from).for_each(|t| total.merge(t));
        total
    }
}

/// What the commit rule did over one reach.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrialCommit {
    /// Progress at the first commit (None: never committed).
    pub first_commit_at: Option<f64>,
    /// The pre-shape committed to at the end of the reach.
    pub final_preshape: Option<u32>,
    /// The pre-shape first committed to.
    pub first_preshape: Option<u32>,
    pub flips: u32,
}

/// Commit figures over trials.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CommitScore {
    pub trials: u64,
    pub committed: u64,
    /// Trials whose final commitment is the true pre-shape.
    pub final_right: u64,
    /// Trials whose first commitment is the true pre-shape.
    pub first_right: u64,
    pub flips: u64,
    /// Progress of the first commit, per trial (1.0 for trials never committed).
    pub commit_at: Vec<f64>,
}

impl CommitScore {
    pub fn add(&mut self, true_preshape: u32, trial: &TrialCommit) {
        self.trials += 1;
        self.committed += u64::from(trial.first_commit_at.is_some());
        self.final_right += u64::from(trial.final_preshape == Some(true_preshape));
        self.first_right += u64::from(trial.first_preshape == Some(true_preshape));
        self.flips += u64::from(trial.flips);
        self.commit_at.push(trial.first_commit_at.unwrap_or(1.0));
    }

    pub fn merge(&mut self, other: &CommitScore) {
        self.trials += other.trials;
        self.committed += other.committed;
        self.final_right += other.final_right;
        self.first_right += other.first_right;
        self.flips += other.flips;
        self.commit_at.extend_from_slice(&other.commit_at);
    }

    /// Share of trials whose committed pre-shape (at contact) is right; a trial never committed
    /// counts as wrong.
    pub fn committed_accuracy(&self) -> f64 {
        self.final_right as f64 / self.trials.max(1) as f64
    }

    /// Share of trials committed by contact.
    pub fn committed_share(&self) -> f64 {
        self.committed as f64 / self.trials.max(1) as f64
    }

    /// Median progress of the first commit (never-committed trials count as 1.0).
    pub fn median_commit_at(&self) -> f64 {
        let mut v = self.commit_at.clone();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    pub fn flips_per_trial(&self) -> f64 {
        self.flips as f64 / self.trials.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_by_tenth_and_per_trial() {
        let mut m = MethodScore::default();
        m.add(0.05, false, 0.10, 0.5, Some(0.6));
        m.add(0.55, true, 0.02, 0.1, Some(0.9));
        m.add(0.95, true, 0.00, 0.0, None);
        assert_eq!(m.by_tenth[0].samples, 1);
        assert!((m.from_tenth(5).preshape_accuracy() - 1.0).abs() < 1e-12);
        assert!((m.overall().error_cm() - 4.0).abs() < 1e-9);
        assert_eq!(m.reliability.count(), 2);
        assert_eq!(m.overall().time_to_contact_error_ms(), None);
        m.add_time_to_contact(0.55, -0.05);
        m.add_time_to_contact(0.56, 0.03);
        assert!((m.by_tenth[5].time_to_contact_error_ms().unwrap() - 40.0).abs() < 1e-9);
        let mut c = CommitScore::default();
        c.add(
            2,
            &TrialCommit { first_commit_at: Some(0.3), final_preshape: Some(2), first_preshape: Some(1), flips: 1 },
        );
        c.add(2, &TrialCommit::default());
        c.add(
            0,
            &TrialCommit { first_commit_at: Some(0.2), final_preshape: Some(0), first_preshape: Some(0), flips: 0 },
        );
        assert!((c.committed_accuracy() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(c.median_commit_at(), 0.3);
        assert!((c.flips_per_trial() - 1.0 / 3.0).abs() < 1e-12);
    }
}
