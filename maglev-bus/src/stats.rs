//! Latency statistics that can leave a real-time loop: a fixed-size
//! histogram of 1 µs buckets (the resolution and format of cyclictest's
//! histogram), with exact count, min, max and overflows, `#[repr(C)]` so it
//! travels over the bus as it is. Recording is a few integer operations:
//! no allocation, no lock.
//!
//! We use this rather than hdrhistogram because the loops must publish
//! their histogram zero-copy and cyclictest's output needs 1 µs buckets;
//! hdrhistogram's buckets are heap-allocated and logarithmic.

use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;

/// 1 µs buckets from 0 to 10 ms; later samples count as overflows (their
/// maximum is still exact).
pub const HIST_BUCKETS: usize = 10_000;

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("maglev::LatencyHistogram")]
#[repr(C)]
pub struct LatencyHistogram {
    pub count: u64,
    pub min_ns: u64,
    pub max_ns: u64,
    pub sum_ns: u64,
    /// Samples of 10 ms or more (in no bucket).
    pub overflows: u64,
    /// Budget misses, counted by whoever records (see each loop).
    pub misses: u64,
    pub buckets: [u32; HIST_BUCKETS],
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
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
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
            None => self.overflows += 1,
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
    }

    /// The q-quantile (0..=1) in µs: the upper edge of the bucket that holds
    /// it, clamped to the exact min and max; in the overflow, the max.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (us, n) in self.buckets.iter().enumerate() {
            seen += u64::from(*n);
            if seen >= rank {
                let edge = (us + 1) as f64;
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
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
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
    }
}
