//! Per-tick latency statistics without per-tick allocation: a 1 µs histogram up to
//! 100 ms (longer samples land in the last bin; the maximum is kept exactly).

use serde::Serialize;

const BINS: usize = 100_000;

#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    bins: Vec<u32>,
    count: u64,
    max_us: f64,
    sum_us: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram { bins: vec![0; BINS], count: 0, max_us: 0.0, sum_us: 0.0 }
    }
}

impl LatencyHistogram {
    pub fn record(&mut self, seconds: f64) {
        let us = (seconds * 1e6).max(0.0);
        let bin = (us as usize).min(BINS - 1);
        self.bins[bin] = self.bins[bin].saturating_add(1);
        self.count += 1;
        self.sum_us += us;
        self.max_us = self.max_us.max(us);
    }

    /// The q-quantile (bin centre, µs); 0 with no samples.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += c as u64;
            if seen >= rank {
                return (i as f64 + 0.5).min(self.max_us);
            }
        }
        self.max_us
    }

    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            count: self.count,
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            max_us: self.max_us,
            mean_us: if self.count == 0 { 0.0 } else { self.sum_us / self.count as f64 },
        }
    }
}
