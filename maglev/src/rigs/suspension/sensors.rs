//! The rig's sensors as they read at 5 kHz: a differential transformer
//! (carrier, full-wave rectifier, smoothing filter: the reading lags and
//! ripples), a velocity coil with its vibration pick-up or the
//! differentiated displacement, a current shunt; each with gain, offset,
//! seeded noise and ADC quantisation.

use super::{SuspensionRig, VelocityKind};
use crate::sensor_parts::{Adc, Biquad};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// Substeps per sensor sample at which the carrier is simulated.
const CARRIER_SUBSTEPS: usize = 20;

/// Differential transformer: the gap modulates a carrier, a full-wave
/// rectifier and a smoothing filter recover it.
#[derive(Debug, Clone)]
pub struct DifferentialTransformer {
    carrier_hz: f64,
    sample_s: f64,
    filter: Biquad,
    /// Static calibration: makes a constant gap read as itself.
    scale: f64,
    last_x: Option<f64>,
}

impl DifferentialTransformer {
    pub fn new(carrier_hz: f64, filter_hz: f64, sample_hz: f64) -> DifferentialTransformer {
        let sub_hz = sample_hz * CARRIER_SUBSTEPS as f64;
        let mut dt = DifferentialTransformer {
            carrier_hz,
            sample_s: 1.0 / sample_hz,
            filter: Biquad::lowpass(filter_hz, sub_hz),
            scale: 1.0,
            last_x: None,
        };
        // Calibrate as one would on the bench: hold a known gap, read, scale.
        let mut cal = dt.clone();
        let mut y = 0.0;
        for k in 0..(sample_hz as usize).max(1000) {
            y = cal.read(1.0, k as f64 * dt.sample_s);
        }
        dt.scale = 1.0 / y;
        dt
    }

    /// Reads the gap at time `t`, the gap having moved linearly from the
    /// previous reading's value to `x` over the last sample period.
    pub fn read(&mut self, x: f64, t: f64) -> f64 {
        let x_prev = match self.last_x {
            Some(p) => p,
            None => {
                // Start as if the gap had been still for 50 samples, so the
                // first reading carries no start-up transient.
                self.filter.settle(x * 2.0 / PI);
                self.last_x = Some(x);
                for j in (1..=50).rev() {
                    self.read(x, t - j as f64 * self.sample_s);
                }
                x
            }
        };
        let mut y = 0.0;
        for n in 1..=CARRIER_SUBSTEPS {
            let frac = n as f64 / CARRIER_SUBSTEPS as f64;
            let ts = t - self.sample_s * (1.0 - frac);
            let xs = x_prev + (x - x_prev) * frac;
            let carrier = (2.0 * PI * self.carrier_hz * ts).sin();
            y = self.filter.step((xs * carrier).abs());
        }
        self.last_x = Some(x);
        y * self.scale
    }
}

/// True values the sensors look at.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    pub gap: f64,
    pub velocity: f64,
    pub current: f64,
}

/// What the sensors report, after gain, offset, noise and the ADC.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    pub gap: f64,
    pub velocity: f64,
    pub current: f64,
}

#[derive(Debug, Clone)]
pub struct SensorSuite {
    transformer: DifferentialTransformer,
    rng: ChaCha8Rng,
    gap_noise: f64,
    vel_noise: f64,
    cur_noise: f64,
    gap_gain: f64,
    gap_offset: f64,
    gap_adc: Adc,
    vel_kind: VelocityKind,
    vel_gain: f64,
    vibration: f64,
    vibration_hz: f64,
    vel_adc: Adc,
    /// Differentiator: previous gap reading and low-pass state.
    prev_gap: Option<f64>,
    vel_filtered: f64,
    vel_alpha: f64,
    cur_gain: f64,
    cur_offset: f64,
    cur_adc: Adc,
    cur_average: MovingAverage,
    sample_s: f64,
}

/// Mean of the last `n` values (n ≤ 64), fixed storage, no allocation.
#[derive(Debug, Clone)]
pub struct MovingAverage {
    buf: [f64; 64],
    n: usize,
    next: usize,
    filled: usize,
    sum: f64,
}

impl MovingAverage {
    pub const MAX: usize = 64;

    pub fn new(n: usize) -> MovingAverage {
        MovingAverage {
            buf: [0.0; 64],
            n: n.clamp(1, Self::MAX),
            next: 0,
            filled: 0,
            sum: 0.0,
        }
    }

    pub fn push(&mut self, v: f64) -> f64 {
        if self.filled == self.n {
            self.sum -= self.buf[self.next];
        } else {
            self.filled += 1;
        }
        self.buf[self.next] = v;
        self.sum += v;
        self.next = (self.next + 1) % self.n;
        // Re-summing keeps rounding from drifting; n is small.
        self.sum = self.buf[..self.filled].iter().sum();
        self.sum / self.filled as f64
    }
}

impl SensorSuite {
    pub fn new(rig: &SuspensionRig, seed: u64) -> SensorSuite {
        let s = &rig.sensors;
        let sample_s = 1.0 / s.rate_hz;
        SensorSuite {
            transformer: DifferentialTransformer::new(
                s.displacement.carrier_hz,
                s.displacement.filter_hz,
                s.rate_hz,
            ),
            rng: ChaCha8Rng::seed_from_u64(seed),
            gap_noise: s.displacement.noise_m,
            vel_noise: s.velocity.noise_m_s,
            cur_noise: s.current.noise_a,
            gap_gain: s.displacement.gain,
            gap_offset: s.displacement.offset_m,
            gap_adc: Adc {
                lo: 0.0,
                hi: s.displacement.range_m,
                bits: s.displacement.adc_bits,
            },
            vel_kind: s.velocity.kind,
            vel_gain: s.velocity.gain,
            vibration: s.velocity.vibration_m_s,
            vibration_hz: s.velocity.vibration_hz,
            vel_adc: Adc {
                lo: -s.velocity.range_m_s,
                hi: s.velocity.range_m_s,
                bits: s.velocity.adc_bits,
            },
            prev_gap: None,
            vel_filtered: 0.0,
            vel_alpha: 1.0 - (-2.0 * PI * s.velocity.filter_hz * sample_s).exp(),
            cur_gain: s.current.gain,
            cur_offset: s.current.offset_a,
            cur_adc: Adc {
                lo: 0.0,
                hi: s.current.range_a,
                bits: s.current.adc_bits,
            },
            cur_average: MovingAverage::new(s.current.average_samples as usize),
            sample_s,
        }
    }

    /// Gaussian noise of rms `sigma` from the seeded generator.
    fn noise(&mut self, sigma: f64) -> f64 {
        let z: f64 = self.rng.sample(StandardNormal);
        sigma * z
    }

    /// One sample at time `t` of the true values `truth`.
    pub fn sample(&mut self, truth: &Truth, t: f64) -> Reading {
        let gap_raw = self.transformer.read(truth.gap, t);
        let gap_noise = self.noise(self.gap_noise);
        let gap = self
            .gap_adc
            .convert(self.gap_gain * gap_raw + self.gap_offset + gap_noise);
        let velocity = match self.vel_kind {
            VelocityKind::Coil => {
                let pickup = self.vibration * (2.0 * PI * self.vibration_hz * t).sin();
                let noise = self.noise(self.vel_noise);
                self.vel_adc
                    .convert(self.vel_gain * truth.velocity + pickup + noise)
            }
            VelocityKind::Differentiated => {
                let raw = match self.prev_gap {
                    Some(p) => (gap - p) / self.sample_s,
                    None => 0.0,
                };
                self.prev_gap = Some(gap);
                self.vel_filtered += self.vel_alpha * (raw - self.vel_filtered);
                self.vel_filtered
            }
        };
        let cur_noise = self.noise(self.cur_noise);
        let converted = self
            .cur_adc
            .convert(self.cur_gain * truth.current + self.cur_offset + cur_noise);
        let current = self.cur_average.push(converted);
        Reading {
            gap,
            velocity,
            current,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_averages_the_last_n() {
        let mut m = MovingAverage::new(3);
        assert_eq!(m.push(3.0), 3.0);
        assert_eq!(m.push(6.0), 4.5);
        assert_eq!(m.push(9.0), 6.0);
        assert_eq!(m.push(12.0), 9.0);
    }

    #[test]
    fn transformer_reads_a_still_gap_and_lags_a_moving_one() {
        let mut t = DifferentialTransformer::new(5000.0, 500.0, 5000.0);
        let mut y = 0.0;
        for k in 0..1000 {
            y = t.read(0.006, k as f64 * 2e-4);
        }
        assert!((y - 0.006).abs() < 1e-8, "{y}");
        // A ramp of 10 mm/s: the reading lags behind by the filter's delay
        // (a 2nd-order Butterworth at 500 Hz delays by about 0.45 ms).
        let mut t = DifferentialTransformer::new(5000.0, 500.0, 5000.0);
        let mut last = (0.0, 0.0);
        for k in 0..2000 {
            let x = 0.006 + 0.01 * k as f64 * 2e-4;
            last = (x, t.read(x, k as f64 * 2e-4));
        }
        let lag_s = (last.0 - last.1) / 0.01;
        assert!(lag_s > 0.3e-3 && lag_s < 0.6e-3, "{lag_s}");
    }

    #[test]
    fn same_seed_same_readings_other_seed_other_readings() {
        let rig = SuspensionRig::load("suspension").unwrap();
        let run = |seed| {
            let mut s = SensorSuite::new(&rig, seed);
            (0..100)
                .map(|k| {
                    let truth = Truth {
                        gap: 0.006,
                        velocity: 0.0,
                        current: 0.72,
                    };
                    s.sample(&truth, k as f64 * 2e-4)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        let r = run(3);
        let mean_gap: f64 = r.iter().map(|x| x.gap).sum::<f64>() / r.len() as f64;
        assert!((mean_gap - 0.006).abs() < 2e-6, "{mean_gap}");
        let mean_i: f64 = r.iter().map(|x| x.current).sum::<f64>() / r.len() as f64;
        assert!((mean_i - 0.72).abs() < 2e-3, "{mean_i}");
    }

    #[test]
    fn differentiated_velocity_follows_a_ramp() {
        let mut rig = SuspensionRig::load("suspension").unwrap();
        rig.sensors.velocity.kind = VelocityKind::Differentiated;
        rig.sensors.displacement.noise_m = 0.0;
        let mut s = SensorSuite::new(&rig, 1);
        let mut r = Reading::default();
        for k in 0..2000 {
            let t = k as f64 * 2e-4;
            r = s.sample(
                &Truth {
                    gap: 0.004 + 0.01 * t,
                    velocity: 0.01,
                    current: 0.5,
                },
                t,
            );
        }
        assert!((r.velocity - 0.01).abs() < 0.002, "{}", r.velocity);
    }
}
