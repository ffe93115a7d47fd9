//! One latency distribution: a linear range of buckets and an
//! `hdrhistogram` tail, merged into one summary when the report is made.

use hdrhistogram::Histogram;
use schemars::JsonSchema;
use serde::Serialize;

/// [cycles] Latencies below this are counted in [`LatencyLog::linear`].
pub const LINEAR_CYCLES: usize = 2048;

/// One latency distribution, in cycles.
#[derive(Clone, Debug)]
pub struct LatencyLog {
    /// Counts of each latency below its length (empty for logs recorded
    /// rarely, which go straight to the histogram).
    linear: Vec<u64>,
    /// Everything at or above the linear range.
    tail: Histogram<u64>,
    /// [cycles] The longest recorded in the tail, exactly (the histogram
    /// keeps three significant digits).
    tail_max: u64,
}

impl Default for LatencyLog {
    fn default() -> Self {
        LatencyLog::new(0)
    }
}

impl LatencyLog {
    /// A log counting latencies below `linear` cycles in plain buckets.
    pub fn new(linear: usize) -> Self {
        LatencyLog {
            linear: vec![0; linear],
            tail: Histogram::new(3).expect("3 significant digits are valid"),
            tail_max: 0,
        }
    }

    /// Record one latency of `cycles`.
    #[inline(always)]
    pub fn record(&mut self, cycles: u64) {
        match self.linear.get_mut(cycles as usize) {
            Some(n) => *n += 1,
            None => {
                record_n(&mut self.tail, cycles, 1);
                self.tail_max = self.tail_max.max(cycles);
            }
        }
    }

    /// Add `other`'s samples to this log.
    pub fn merge(&mut self, other: &LatencyLog) {
        if self.linear.len() < other.linear.len() {
            self.linear.resize(other.linear.len(), 0);
        }
        for (n, &m) in self.linear.iter_mut().zip(&other.linear) {
            *n += m;
        }
        self.tail
            .add(&other.tail)
            .expect("histograms of one precision that resize");
        self.tail_max = self.tail_max.max(other.tail_max);
    }

    /// The whole distribution as one histogram.
    pub fn histogram(&self) -> Histogram<u64> {
        let mut h = self.tail.clone();
        for (v, &n) in self.linear.iter().enumerate() {
            if n > 0 {
                record_n(&mut h, v as u64, n);
            }
        }
        h
    }

    pub fn summary(&self) -> LatencySummary {
        let mut s = LatencySummary::of(&self.histogram());
        let linear_max = self.linear.iter().rposition(|&n| n > 0).unwrap_or(0) as u64;
        if s.count > 0 {
            // A percentile is its bucket's highest value: never above the max.
            s.max_cycles = self.tail_max.max(linear_max);
            s.p50_cycles = s.p50_cycles.min(s.max_cycles);
            s.p90_cycles = s.p90_cycles.min(s.max_cycles);
            s.p99_cycles = s.p99_cycles.min(s.max_cycles);
        }
        s
    }
}

/// Record `n` samples of `v`, growing the histogram's range as needed (a
/// `saturating_record` would clip to the current range).
fn record_n(h: &mut Histogram<u64>, v: u64, n: u64) {
    if h.record_n(v, n).is_err() {
        h.saturating_record_n(v, n);
    }
}

/// p50, p90, p99 and max of a distribution, in cycles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, JsonSchema)]
pub struct LatencySummary {
    /// [samples] Latencies recorded.
    pub count: u64,
    /// [cycles] Mean latency.
    pub mean_cycles: f64,
    /// [cycles] Median: half the samples took at most this.
    pub p50_cycles: u64,
    /// [cycles] 90th percentile.
    pub p90_cycles: u64,
    /// [cycles] 99th percentile.
    pub p99_cycles: u64,
    /// [cycles] The longest.
    pub max_cycles: u64,
}

impl LatencySummary {
    /// The summary of `h` (values exact to three significant digits).
    pub fn of(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return LatencySummary::default();
        }
        LatencySummary {
            count: h.len(),
            mean_cycles: h.mean(),
            p50_cycles: h.value_at_quantile(0.5),
            p90_cycles: h.value_at_quantile(0.9),
            p99_cycles: h.value_at_quantile(0.99),
            max_cycles: h.max(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_and_tail_merge_into_one_distribution() {
        let mut log = LatencyLog::new(16);
        for v in 0..10 {
            log.record(v);
        }
        log.record(1000);
        log.record(123_456);
        let s = log.summary();
        assert_eq!(s.count, 12);
        assert_eq!(s.p50_cycles, 5);
        // The max exactly, however long.
        assert_eq!(s.max_cycles, 123_456);
    }

    #[test]
    fn merged_logs_hold_both_samples() {
        let (mut a, mut b) = (LatencyLog::new(8), LatencyLog::new(8));
        a.record(3);
        a.record(5000);
        b.record(3);
        b.record(7);
        b.record(90_000);
        a.merge(&b);
        let s = a.summary();
        assert_eq!((s.count, s.p50_cycles, s.max_cycles), (5, 7, 90_000));
    }
}
