//! Which trial a sample belongs to, decided by capture time.
//!
//! A trial's annotation is sent before its first frame, so a node that has fallen behind holds
//! the next trial's annotation while frames of the previous trial are still queued. Applying
//! an annotation when it arrives would label those frames with the next trial's object; the
//! timeline applies it from the trial's first capture time (`rest_start_ns`) on instead.

use crate::TrialAnnotation;
use std::collections::VecDeque;

/// The announced trials, in order, and the one the latest sample fell in.
#[derive(Debug, Default, Clone)]
pub struct TrialTimeline {
    current: Option<TrialAnnotation>,
    upcoming: VecDeque<TrialAnnotation>,
}

impl TrialTimeline {
    /// An annotation arrived (annotations arrive in trial order).
    pub fn announce(&mut self, trial: TrialAnnotation) {
        self.upcoming.push_back(trial);
    }

    /// The trial a sample captured at `capture_ns` belongs to: the latest announced trial that
    /// started no later than it. Samples must be asked in capture order.
    pub fn at(&mut self, capture_ns: u64) -> Option<&TrialAnnotation> {
        while self.upcoming.front().is_some_and(|next| next.rest_start_ns <= capture_ns) {
            self.current = self.upcoming.pop_front();
        }
        self.current.as_ref()
    }

    /// The trial of the latest sample, without advancing.
    pub fn current(&self) -> Option<&TrialAnnotation> {
        self.current.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(index: u32, rest_start_ns: u64) -> TrialAnnotation {
        TrialAnnotation { trial: index, object_id: 10 + index, rest_start_ns, ..Default::default() }
    }

    #[test]
    fn an_early_annotation_applies_from_its_first_frame_on() {
        let mut timeline = TrialTimeline::default();
        assert!(timeline.at(5).is_none(), "nothing announced yet");
        timeline.announce(trial(0, 0));
        timeline.announce(trial(1, 1000)); // arrives while frames of trial 0 are still queued
        assert_eq!(timeline.at(999).map(|t| t.trial), Some(0));
        assert_eq!(timeline.at(1000).map(|t| t.trial), Some(1));
        assert_eq!(timeline.current().map(|t| t.object_id), Some(11));
    }
}
