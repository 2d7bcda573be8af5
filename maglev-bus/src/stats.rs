//! Latency statistics that can leave a real-time loop: a fixed-size
//! histogram of 1 µs buckets up to 10 ms (the resolution and format of
//! cyclictest's histogram), then log-spaced buckets up to 10 s for the
//! tail a stalled host makes, with exact count, min, max and overflows,
//! `#[repr(C)]` so it travels over the bus as it is. Recording is a few
//! integer operations (a logarithm for a sample past 10 ms): no
//! allocation, no lock.
//!
//! We use this rather than hdrhistogram because the loops must publish
//! their histogram zero-copy and cyclictest's output needs 1 µs buckets;
//! hdrhistogram's buckets are heap-allocated and logarithmic.

use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;

/// 1 µs buckets from 0 to 10 ms; later samples count as overflows, as in
/// cyclictest, and go to the tail buckets.
pub const HIST_BUCKETS: usize = 10_000;
/// Log-spaced buckets from 10 ms to 10 s, [`TAIL_PER_DECADE`] a decade
/// (each 4.7 % wide): a stall's quantiles are figures, not the maximum.
/// Samples of 10 s or more are only overflows (the maximum stays exact).
pub const TAIL_BUCKETS: usize = 3 * TAIL_PER_DECADE;
pub const TAIL_PER_DECADE: usize = 50;
/// Where the tail starts: the end of the 1 µs buckets.
const TAIL_START_NS: f64 = HIST_BUCKETS as f64 * 1000.0;

/// The upper edge of tail bucket `i`, µs.
pub fn tail_edge_us(i: usize) -> f64 {
    TAIL_START_NS / 1000.0 * 10f64.powf((i + 1) as f64 / TAIL_PER_DECADE as f64)
}

/// The tail bucket of a sample of `ns` (≥ 10 ms), if below 10 s.
fn tail_bucket(ns: u64) -> Option<usize> {
    let i = (TAIL_PER_DECADE as f64 * (ns as f64 / TAIL_START_NS).log10()).floor();
    (i >= 0.0 && i < TAIL_BUCKETS as f64).then_some(i as usize)
}

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("maglev::LatencyHistogram")]
#[repr(C)]
pub struct LatencyHistogram {
    pub count: u64,
    pub min_ns: u64,
    pub max_ns: u64,
    pub sum_ns: u64,
    /// Samples of 10 ms or more (in no 1 µs bucket).
    pub overflows: u64,
    /// Budget misses, counted by whoever records (see each loop).
    pub misses: u64,
    pub buckets: [u32; HIST_BUCKETS],
    /// The overflows below 10 s, by [`tail_edge_us`].
    pub tail: [u32; TAIL_BUCKETS],
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// What a report shows of one histogram.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    pub count: u64,
    pub min_us: f64,
    /// The samples' mean, as cyclictest's `Avg` (for a cyclictest
    /// baseline, its whole-µs averages weighted by their counts).
    pub mean_us: f64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub p9999_us: f64,
    pub max_us: f64,
    pub misses: u64,
}

impl LatencyHistogram {
    pub const fn new() -> Self {
        LatencyHistogram {
            count: 0,
            min_ns: u64::MAX,
            max_ns: 0,
            sum_ns: 0,
            overflows: 0,
            misses: 0,
            buckets: [0; HIST_BUCKETS],
            tail: [0; TAIL_BUCKETS],
        }
    }

    pub fn record(&mut self, ns: u64) {
        self.count += 1;
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns = self.sum_ns.saturating_add(ns);
        let us = (ns / 1000) as usize;
        match self.buckets.get_mut(us) {
            Some(b) => *b = b.saturating_add(1),
            None => {
                self.overflows += 1;
                if let Some(t) = tail_bucket(ns).and_then(|i| self.tail.get_mut(i)) {
                    *t = t.saturating_add(1);
                }
            }
        }
    }

    /// Records `ns` and counts a miss when it exceeds `budget_ns`.
    pub fn record_against(&mut self, ns: u64, budget_ns: u64) {
        self.record(ns);
        if ns > budget_ns {
            self.misses += 1;
        }
    }

    pub fn record_miss(&mut self) {
        self.misses += 1;
    }

    pub fn merge(&mut self, other: &LatencyHistogram) {
        self.count += other.count;
        self.min_ns = self.min_ns.min(other.min_ns);
        self.max_ns = self.max_ns.max(other.max_ns);
        self.sum_ns = self.sum_ns.saturating_add(other.sum_ns);
        self.overflows += other.overflows;
        self.misses += other.misses;
        for (a, b) in self.buckets.iter_mut().zip(other.buckets.iter()) {
            *a = a.saturating_add(*b);
        }
        for (a, b) in self.tail.iter_mut().zip(other.tail.iter()) {
            *a = a.saturating_add(*b);
        }
    }

    /// The q-quantile (0..=1) in µs: the upper edge of the bucket that holds
    /// it, clamped to the exact min and max; beyond the tail (10 s, or a
    /// histogram from cyclictest, which has no tail), the max.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let edges = self
            .buckets
            .iter()
            .enumerate()
            .map(|(us, n)| ((us + 1) as f64, *n))
            .chain(
                self.tail
                    .iter()
                    .enumerate()
                    .map(|(i, n)| (tail_edge_us(i), *n)),
            );
        let mut seen = 0u64;
        for (edge, n) in edges {
            seen += u64::from(n);
            if seen >= rank {
                // max/min, not clamp: a histogram from elsewhere may have min > max.
                return edge
                    .max(self.min_ns as f64 / 1000.0)
                    .min(self.max_ns as f64 / 1000.0);
            }
        }
        self.max_ns as f64 / 1000.0
    }

    pub fn summary(&self) -> Summary {
        let empty = self.count == 0;
        Summary {
            count: self.count,
            min_us: if empty {
                f64::NAN
            } else {
                self.min_ns as f64 / 1000.0
            },
            mean_us: if empty {
                f64::NAN
            } else {
                self.sum_ns as f64 / self.count as f64 / 1000.0
            },
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
            p9999_us: self.quantile_us(0.9999),
            max_us: if empty {
                f64::NAN
            } else {
                self.max_ns as f64 / 1000.0
            },
            misses: self.misses,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = LatencyHistogram::new();
        // 1000 samples: 1..=1000 µs (each in the middle of its bucket).
        for us in 1..=1000u64 {
            h.record(us * 1000 - 500);
        }
        let s = h.summary();
        assert_eq!(s.count, 1000);
        assert_eq!(s.min_us, 0.5);
        assert_eq!(s.mean_us, 500.0);
        assert_eq!(s.max_us, 999.5);
        assert_eq!(s.p50_us, 500.0);
        assert_eq!(s.p99_us, 990.0);
        assert_eq!(s.p999_us, 999.0);
        assert_eq!(s.misses, 0);
    }

    #[test]
    fn overflows_misses_and_merge() {
        let mut a = LatencyHistogram::new();
        a.record_against(50_000, 200_000);
        a.record_against(250_000, 200_000);
        a.record_against(30_000_000, 200_000);
        assert_eq!(a.overflows, 1);
        assert_eq!(a.misses, 2);
        assert_eq!(a.summary().max_us, 30_000.0);
        // The p99.9 of three samples is the overflowed one: the exact max.
        assert_eq!(a.quantile_us(0.999), 30_000.0);
        let mut b = LatencyHistogram::new();
        b.record(10_000);
        b.merge(&a);
        assert_eq!(b.count, 4);
        assert_eq!(b.summary().min_us, 10.0);
        assert_eq!(b.misses, 2);
        assert!(LatencyHistogram::new().summary().p50_us.is_nan());
        assert!(LatencyHistogram::new().summary().mean_us.is_nan());
        // The merged mean is over all four samples: (10 + 50 + 250 + 30000) / 4 µs.
        assert_eq!(b.summary().mean_us, 30_310.0 / 4.0);
        assert_eq!(b.tail.iter().sum::<u32>(), 1);
    }

    /// A host that stalls: 1 % of the samples between 20 and 120 ms. The
    /// p99.9 lies among them, below the max, within a tail bucket's width.
    #[test]
    fn the_tail_past_10_ms_has_quantiles() {
        let mut h = LatencyHistogram::new();
        for i in 0..99_000u64 {
            h.record(20_000 + i % 50_000);
        }
        for i in 0..1_000u64 {
            h.record(20_000_000 + i * 100_000);
        }
        let s = h.summary();
        assert_eq!(h.overflows, 1_000);
        assert_eq!(s.max_us, 119_900.0);
        // Rank 99 900 of 100 000: the 900th stalled sample, 109.9 ms.
        let exact = 109_900.0;
        assert!(s.p999_us < s.max_us, "{s:?}");
        assert!(
            s.p999_us >= exact && s.p999_us <= exact * 10f64.powf(1.0 / 50.0),
            "{s:?}"
        );
        assert!(s.p99_us < 10_000.0, "{s:?}");
        // Rank 99 990: the 990th stalled sample, 118.9 ms.
        assert!(s.p9999_us >= 118_900.0 && s.p9999_us <= s.max_us, "{s:?}");
        // The tail covers up to 10 s; past it, only the max is known.
        assert!((tail_edge_us(TAIL_BUCKETS - 1) - 10e6).abs() < 1.0);
        let mut long = LatencyHistogram::new();
        long.record(12_000_000_000);
        assert_eq!(long.tail.iter().sum::<u32>(), 0);
        assert_eq!(long.quantile_us(0.5), 12e6);
        // Each sample lands in the bucket whose edges hold it.
        for ns in [10_000_000u64, 10_500_000, 99_999_999, 9_999_999_999] {
            let i = tail_bucket(ns).expect("in the tail");
            let lo = if i == 0 { 1e4 } else { tail_edge_us(i - 1) };
            let us = ns as f64 / 1000.0;
            assert!(
                lo <= us * (1.0 + 1e-12) && us < tail_edge_us(i),
                "{ns}: {i}"
            );
        }
    }
}
