//! Does a confidence of 0.8 mean right 80 % of the time? Expected calibration error over
//! equal-width confidence bins, and the bins themselves for a reliability plot.

/// One bin of a reliability diagram.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReliabilityBin {
    pub count: u64,
    pub confidence_sum: f64,
    pub correct: u64,
}

impl ReliabilityBin {
    pub fn mean_confidence(&self) -> f64 {
        self.confidence_sum / self.count.max(1) as f64
    }
    pub fn accuracy(&self) -> f64 {
        self.correct as f64 / self.count.max(1) as f64
    }
}

/// Confidence / correctness pairs gathered into bins.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reliability {
    pub bins: Vec<ReliabilityBin>,
}

impl Reliability {
    pub fn new(bins: usize) -> Self {
        Self { bins: vec![ReliabilityBin::default(); bins.max(1)] }
    }

    /// Adds one prediction of `confidence` in [0, 1] that was right or not (non-finite ignored).
    pub fn add(&mut self, confidence: f64, correct: bool) {
        if !confidence.is_finite() {
            return;
        }
        let n = self.bins.len();
        let bin = &mut self.bins[((confidence.clamp(0.0, 1.0) * n as f64) as usize).min(n - 1)];
        bin.count += 1;
        bin.confidence_sum += confidence;
        bin.correct += u64::from(correct);
    }

    pub fn merge(&mut self, other: &Reliability) {
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            a.count += b.count;
            a.confidence_sum += b.confidence_sum;
            a.correct += b.correct;
        }
    }

    pub fn count(&self) -> u64 {
        self.bins.iter().map(|b| b.count).sum()
    }

    /// Expected calibration error: the count-weighted mean gap between accuracy and confidence.
    pub fn expected_calibration_error(&self) -> f64 {
        let total = self.count().max(1) as f64;
        self.bins.iter().map(|b| b.count as f64 / total * (b.accuracy() - b.mean_confidence()).abs()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_calibrated_predictor_has_no_error_an_overconfident_one_has() {
        let mut calibrated = Reliability::new(10);
        let mut overconfident = Reliability::new(10);
        for i in 0..1000 {
            // Right 75 % of the time.
            let right = i % 4 != 0;
            calibrated.add(0.75, right);
            overconfident.add(0.99, right);
        }
        assert!(calibrated.expected_calibration_error() < 1e-9);
        assert!((overconfident.expected_calibration_error() - 0.24).abs() < 1e-9);
        calibrated.add(f64::NAN, true);
        assert_eq!(calibrated.count(), 1000);
    }
}
