//! Latency percentiles in constant memory: a long run scores millions of samples, and a node
//! that kept each one grew by 7 MiB an hour (the soak benchmark).

/// Mantissa bits per power of two: a value lands in a bucket at most 1/32 (3 %) wide.
const SUB_BITS: u32 = 5;
const SUB: u64 = 1 << SUB_BITS;
const BUCKETS: usize = ((64 - SUB_BITS as usize) + 1) * SUB as usize;

/// A log-linear histogram of u64 values (nanoseconds): exact below 32, within 3 % above.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    counts: Vec<u64>,
    total: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { counts: vec![0; BUCKETS], total: 0 }
    }
}

fn bucket_of(value: u64) -> usize {
    if value < SUB {
        return value as usize;
    }
    let exponent = 63 - value.leading_zeros(); // >= SUB_BITS
    let mantissa = (value >> (exponent - SUB_BITS)) & (SUB - 1);
    ((exponent - SUB_BITS + 1) as u64 * SUB + mantissa) as usize
}

/// The middle of a bucket's value range.
fn value_of(bucket: usize) -> u64 {
    let bucket = bucket as u64;
    if bucket < SUB {
        return bucket;
    }
    let exponent = (bucket / SUB) as u32 + SUB_BITS - 1;
    let mantissa = bucket % SUB;
    let low = (SUB | mantissa) << (exponent - SUB_BITS);
    let width = 1u64 << (exponent - SUB_BITS);
    low + width / 2
}

impl LatencyHistogram {
    pub fn record(&mut self, value: u64) {
        self.counts[bucket_of(value)] += 1;
        self.total += 1;
    }

    /// Values recorded.
    pub fn len(&self) -> u64 {
        self.total
    }

    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// The `p`-quantile (0..=1), the middle of its bucket; None when empty.
    pub fn percentile(&self, p: f64) -> Option<u64> {
        if self.total == 0 {
            return None;
        }
        // The same rank as sorting every value and taking index round((n - 1) p).
        let rank = ((self.total - 1) as f64 * p.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0;
        for (bucket, &count) in self.counts.iter().enumerate() {
            seen += count;
            if seen > rank {
                return Some(value_of(bucket));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_within_three_percent_of_the_sorted_values() {
        let mut histogram = LatencyHistogram::default();
        let mut values: Vec<u64> = (0..20_000u64).map(|i| (i * 7919) % 3_000_000 + i % 17).collect();
        for v in &values {
            histogram.record(*v);
        }
        values.sort_unstable();
        for p in [0.0, 0.5, 0.9, 0.99, 0.999, 1.0] {
            let exact = values[((values.len() - 1) as f64 * p).round() as usize] as f64;
            let found = histogram.percentile(p).unwrap() as f64;
            assert!((found - exact).abs() <= 0.032 * exact + 1.0, "p{p}: {found} vs {exact}");
        }
        assert_eq!(histogram.len(), 20_000);
        assert_eq!(LatencyHistogram::default().percentile(0.5), None);
        let mut small = LatencyHistogram::default();
        small.record(5);
        assert_eq!(small.percentile(0.5), Some(5), "exact below 32");
        let mut big = LatencyHistogram::default();
        big.record(u64::MAX);
        assert!(big.percentile(1.0).unwrap() > u64::MAX / 2);
    }
}
