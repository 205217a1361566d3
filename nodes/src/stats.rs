//! Loop-latency statistics (fixed-size histogram: no allocation per sample).

use pendubot_msgs::diagnostic_msgs::KeyValue;

/// Latency histogram with 1 µs bins up to 100 ms.
#[derive(Debug, Clone)]
pub struct Latency {
    bins: Vec<u32>,
    overflow: u64,
    count: u64,
    max_ns: u64,
    sum_ns: u128,
}

const BINS: usize = 100_000;

impl Default for Latency {
    fn default() -> Self {
        Self {
            bins: vec![0; BINS],
            overflow: 0,
            count: 0,
            max_ns: 0,
            sum_ns: 0,
        }
    }
}

impl Latency {
    #[inline]
    pub fn record(&mut self, ns: u64) {
        let us = (ns / 1000) as usize;
        if us < BINS {
            self.bins[us] += 1;
        } else {
            self.overflow += 1;
        }
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns += ns as u128;
    }
    pub fn count(&self) -> u64 {
        self.count
    }
    /// Percentile in µs (upper edge of the bin).
    pub fn percentile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let target = ((self.count as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (i, c) in self.bins.iter().enumerate() {
            seen += *c as u64;
            if seen >= target {
                return (i + 1) as f64;
            }
        }
        self.max_ns as f64 / 1000.0
    }
    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1000.0
    }
    pub fn mean_us(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            self.sum_ns as f64 / self.count as f64 / 1000.0
        }
    }
    pub fn summary(&self) -> String {
        self.snap().summary()
    }
    /// The percentiles as a `Copy` value (what /diagnostics reports; no allocation).
    pub fn snap(&self) -> LatSnap {
        LatSnap {
            count: self.count,
            p50: self.percentile_us(0.5),
            p99: self.percentile_us(0.99),
            p999: self.percentile_us(0.999),
            max: self.max_us(),
            mean: self.mean_us(),
        }
    }
    /// Counts at or below each edge [µs] (cumulative is not needed: each bucket is
    /// (previous edge, edge]); the last entry counts everything above the last edge.
    pub fn buckets<const N: usize>(&self, edges_us: [usize; N]) -> [u64; N] {
        let mut out = [0u64; N];
        let mut lo = 0usize;
        let mut below = 0u64;
        for (i, &e) in edges_us.iter().enumerate() {
            let hi = e.min(BINS);
            out[i] = self.bins[lo.min(hi)..hi].iter().map(|&c| c as u64).sum();
            below += out[i];
            lo = hi;
        }
        // The caller's last edge is "above": put the rest there.
        if N > 0 {
            out[N - 1] += self.count - below;
        }
        out
    }
    pub fn key_values(&self, prefix: &str) -> Vec<KeyValue> {
        self.snap().key_values(prefix)
    }
}

/// Percentiles of a [`Latency`] at one moment [µs].
#[derive(Debug, Clone, Copy)]
pub struct LatSnap {
    pub count: u64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub mean: f64,
}

impl LatSnap {
    pub fn summary(&self) -> String {
        format!(
            "n={} p50={:.0}us p99={:.0}us p99.9={:.0}us max={:.0}us mean={:.1}us",
            self.count, self.p50, self.p99, self.p999, self.max, self.mean
        )
    }
    pub fn key_values(&self, prefix: &str) -> Vec<KeyValue> {
        let kv = |k: &str, v: String| KeyValue {
            key: format!("{prefix}{k}"),
            value: v,
        };
        vec![
            kv("samples", self.count.to_string()),
            kv("p50_us", format!("{:.0}", self.p50)),
            kv("p99_us", format!("{:.0}", self.p99)),
            kv("max_us", format!("{:.0}", self.max)),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut l = Latency::default();
        for us in 1..=100u64 {
            l.record(us * 1000 - 500);
        }
        assert_eq!(l.percentile_us(0.5), 50.0);
        assert_eq!(l.percentile_us(0.99), 99.0);
        assert_eq!(l.count(), 100);
        assert!((l.max_us() - 99.5).abs() < 1e-9);
        assert_eq!(l.snap().p99, 99.0);
        // (0, 10], (10, 50], above 50 (the last edge collects the rest).
        assert_eq!(l.buckets([10, 50, 100_000]), [10, 40, 50]);
    }
}
