//! The early-commit rule: when a controller may act on a pre-shape, and when it may change it.
//!
//! Commit once the fused pre-shape confidence reaches `confidence` and leads the runner-up by
//! `margin`, and the same pre-shape has kept that for `hold_s` (early in a reach the network can
//! be confidently wrong for a moment). After a commit the answer holds; it flips only when another pre-shape reaches
//! `flip_confidence` and keeps it for `flip_hold_s` (the evidence reversed strongly, not one
//! frame's noise). At contact the hand closes whatever the confidence: with `decide_at_contact`
//! the rule then takes the fused pre-shape (a commit if there was none, a flip if it differs),
//! which is when the evidence is strongest (the hand at its grasp).

use serde::{Deserialize, Serialize};

/// Thresholds of the rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CommitConfig {
    pub confidence: f64,
    pub margin: f64,
    pub hold_s: f64,
    pub flip_confidence: f64,
    pub flip_hold_s: f64,
    /// At contact, take the fused pre-shape whatever its confidence.
    pub decide_at_contact: bool,
}

impl Default for CommitConfig {
    fn default() -> Self {
        Self {
            confidence: 0.99,
            margin: 0.5,
            hold_s: 0.05,
            flip_confidence: 0.99,
            flip_hold_s: 0.1,
            decide_at_contact: true,
        }
    }
}

/// What the rule decided at one observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommitEvent {
    /// Not committed yet.
    Undecided,
    /// Committed now, to this pre-shape.
    Committed(u32),
    /// Still committed to this pre-shape.
    Holding(u32),
    /// The commitment changed to this pre-shape.
    Flipped(u32),
}

impl CommitEvent {
    /// The pre-shape committed to, if any.
    pub fn preshape(self) -> Option<u32> {
        match self {
            CommitEvent::Undecided => None,
            CommitEvent::Committed(p) | CommitEvent::Holding(p) | CommitEvent::Flipped(p) => Some(p),
        }
    }
}

/// The rule's state over one reach.
#[derive(Debug, Clone, PartialEq)]
pub struct CommitRule {
    config: CommitConfig,
    committed: Option<u32>,
    /// A challenger to the commitment and how long (s) it has led above `flip_confidence`.
    challenger: Option<(u32, f64)>,
    /// Before the commit: the pre-shape passing the test and for how long (s).
    candidate: Option<(u32, f64)>,
    flips: u32,
}

impl CommitRule {
    pub fn new(config: CommitConfig) -> Self {
        Self { config, committed: None, challenger: None, candidate: None, flips: 0 }
    }

    /// A new reach: nothing committed.
    pub fn reset(&mut self) {
        *self = Self::new(self.config);
    }

    pub fn committed(&self) -> Option<u32> {
        self.committed
    }

    /// Flips since the first commit of this reach.
    pub fn flips(&self) -> u32 {
        self.flips
    }

    /// Takes the fused pre-shape posterior, `dt_s` after the previous one.
    pub fn update(&mut self, preshape_posterior: &[f64], dt_s: f64) -> CommitEvent {
        let (best, runner_up) = top_two(preshape_posterior);
        let Some((best, p_best)) = best else { return self.hold() };
        let p_second = runner_up.map(|(_, p)| p).unwrap_or(0.0);
        match self.committed {
            None => {
                if p_best >= self.config.confidence && p_best - p_second >= self.config.margin {
                    let held = match self.candidate {
                        Some((candidate, held)) if candidate == best => held + dt_s,
                        _ => 0.0,
                    };
                    if held + 1e-9 >= self.config.hold_s {
                        self.committed = Some(best);
                        self.candidate = None;
                        return CommitEvent::Committed(best);
                    }
                    self.candidate = Some((best, held));
                } else {
                    self.candidate = None;
                }
                CommitEvent::Undecided
            }
            Some(current) if best != current && p_best >= self.config.flip_confidence => {
                let held = match self.challenger {
                    Some((challenger, held)) if challenger == best => held + dt_s,
                    _ => 0.0,
                };
                if held + 1e-9 >= self.config.flip_hold_s {
                    self.committed = Some(best);
                    self.challenger = None;
                    self.flips += 1;
                    CommitEvent::Flipped(best)
                } else {
                    self.challenger = Some((best, held));
                    CommitEvent::Holding(current)
                }
            }
            Some(_) => {
                self.challenger = None;
                self.hold()
            }
        }
    }

    /// Contact: with `decide_at_contact`, the fused pre-shape becomes the commitment (a commit
    /// if there was none, a flip if it differs); else nothing changes.
    pub fn decide_at_contact(&mut self, preshape_posterior: &[f64]) -> CommitEvent {
        let (best, _) = top_two(preshape_posterior);
        let (true, Some((best, _))) = (self.config.decide_at_contact, best) else { return self.hold() };
        match self.committed {
            None => {
                self.committed = Some(best);
                CommitEvent::Committed(best)
            }
            Some(current) if current != best => {
                self.committed = Some(best);
                self.flips += 1;
                CommitEvent::Flipped(best)
            }
            Some(current) => CommitEvent::Holding(current),
        }
    }

    fn hold(&self) -> CommitEvent {
        self.committed.map(CommitEvent::Holding).unwrap_or(CommitEvent::Undecided)
    }
}

/// A class index and its value.
type Ranked = Option<(u32, f64)>;

/// The best and second-best (index, value), as u32 indices.
fn top_two(values: &[f64]) -> (Ranked, Ranked) {
    let mut best: Option<(u32, f64)> = None;
    let mut second: Option<(u32, f64)> = None;
    for (i, &v) in values.iter().enumerate() {
        if !v.is_finite() {
            continue;
        }
        let entry = (i as u32, v);
        if best.is_none_or(|b| v > b.1) {
            second = best;
            best = Some(entry);
        } else if second.is_none_or(|s| v > s.1) {
            second = Some(entry);
        }
    }
    (best, second)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 240.0;

    /// The thresholds these cases are written for (not the shipped defaults, which are tuned).
    fn config() -> CommitConfig {
        CommitConfig {
            confidence: 0.9,
            margin: 0.5,
            hold_s: 0.0,
            flip_confidence: 0.99,
            flip_hold_s: 0.1,
            decide_at_contact: false,
        }
    }

    fn run(rule: &mut CommitRule, sequence: &[[f64; 2]]) -> Vec<CommitEvent> {
        sequence.iter().map(|p| rule.update(p, DT)).collect()
    }

    #[test]
    fn commits_once_confident_with_a_margin_and_then_holds() {
        let mut rule = CommitRule::new(config());
        let events = run(&mut rule, &[[0.6, 0.4], [0.85, 0.15], [0.93, 0.07], [0.8, 0.2], [0.95, 0.05]]);
        assert_eq!(
            events,
            vec![
                CommitEvent::Undecided,
                CommitEvent::Undecided,
                CommitEvent::Committed(0),
                CommitEvent::Holding(0),
                CommitEvent::Holding(0)
            ]
        );
    }

    #[test]
    fn a_short_or_moderate_reversal_does_not_flip_a_strong_one_does() {
        let mut rule = CommitRule::new(config());
        rule.update(&[0.95, 0.05], DT);
        // A moderate reversal (0.9 for the other) never flips.
        assert!(run(&mut rule, &[[0.1, 0.9]; 100]).iter().all(|e| *e == CommitEvent::Holding(0)));
        // A strong one for less than the hold time does not either.
        assert!(run(&mut rule, &[[0.001, 0.999]; 20]).iter().all(|e| *e == CommitEvent::Holding(0)));
        rule.update(&[0.5, 0.5], DT); // the challenge lapses
        let events = run(&mut rule, &[[0.001, 0.999]; 30]);
        assert_eq!(events.iter().filter(|e| matches!(e, CommitEvent::Flipped(1))).count(), 1, "{events:?}");
        assert_eq!((rule.committed(), rule.flips()), (Some(1), 1));
        rule.reset();
        assert_eq!((rule.committed(), rule.flips()), (None, 0));
    }

    #[test]
    fn a_hold_time_waits_for_the_same_answer_to_last() {
        let mut rule = CommitRule::new(CommitConfig { hold_s: 0.05, ..config() });
        // A confident blip of the wrong pre-shape, then the right one for long enough.
        let mut events = run(&mut rule, &[[0.02, 0.98]; 6]);
        events.extend(run(&mut rule, &[[0.97, 0.03]; 14]));
        assert!(events[..6].iter().all(|e| *e == CommitEvent::Undecided), "{events:?}");
        let committed: Vec<usize> =
            events.iter().enumerate().filter(|(_, e)| matches!(e, CommitEvent::Committed(_))).map(|(i, _)| i).collect();
        // 0.05 s at 240 Hz is 12 steps after the first passing one.
        assert_eq!(committed, vec![6 + 12]);
        assert_eq!(rule.committed(), Some(0));
    }

    #[test]
    fn non_finite_posteriors_commit_nothing() {
        let mut rule = CommitRule::new(config());
        assert_eq!(rule.update(&[f64::NAN, f64::NAN], DT), CommitEvent::Undecided);
        assert_eq!(rule.update(&[], DT), CommitEvent::Undecided);
    }

    #[test]
    fn contact_decides_what_the_rule_left_open_or_wrong() {
        let mut rule = CommitRule::new(CommitConfig::default());
        // Never confident enough to commit during the reach...
        assert_eq!(rule.update(&[0.6, 0.4], 0.1), CommitEvent::Undecided);
        // ...contact commits to the fused answer.
        assert_eq!(rule.decide_at_contact(&[0.6, 0.4]), CommitEvent::Committed(0));
        // A commitment the contact posterior contradicts flips (and counts).
        let mut rule = CommitRule::new(CommitConfig { hold_s: 0.0, ..CommitConfig::default() });
        assert_eq!(rule.update(&[0.995, 0.005], 0.1), CommitEvent::Committed(0));
        assert_eq!(rule.decide_at_contact(&[0.3, 0.7]), CommitEvent::Flipped(1));
        assert_eq!(rule.flips(), 1);
        // Switched off, contact changes nothing.
        let mut rule = CommitRule::new(CommitConfig { decide_at_contact: false, ..CommitConfig::default() });
        assert_eq!(rule.decide_at_contact(&[0.6, 0.4]), CommitEvent::Undecided);
    }
}
