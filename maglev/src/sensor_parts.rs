//! Sensor parts every rig can build its sensors from: an ideal ADC and a
//! low-pass biquad.

use std::f64::consts::PI;

/// Ideal ADC: clamps to [lo, hi] and rounds to 2^bits levels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adc {
    pub lo: f64,
    pub hi: f64,
    pub bits: u32,
}

impl Adc {
    pub fn lsb(&self) -> f64 {
        (self.hi - self.lo) / (2f64).powi(self.bits as i32)
    }

    pub fn convert(&self, v: f64) -> f64 {
        let q = self.lsb();
        let max_code = (2f64).powi(self.bits as i32) - 1.0;
        let code = ((v - self.lo) / q).round().clamp(0.0, max_code);
        self.lo + code * q
    }
}

/// A low-pass biquad (bilinear transform, Butterworth Q), direct form II transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
    z1: f64,
    z2: f64,
}

impl Biquad {
    pub fn lowpass(cutoff_hz: f64, sample_hz: f64) -> Biquad {
        let w = 2.0 * PI * cutoff_hz / sample_hz;
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let alpha = w.sin() / (2.0 * q);
        let cw = w.cos();
        let a0 = 1.0 + alpha;
        Biquad {
            b0: (1.0 - cw) / 2.0 / a0,
            b1: (1.0 - cw) / a0,
            b2: (1.0 - cw) / 2.0 / a0,
            a1: -2.0 * cw / a0,
            a2: (1.0 - alpha) / a0,
            z1: 0.0,
            z2: 0.0,
        }
    }

    pub fn step(&mut self, u: f64) -> f64 {
        let y = self.b0 * u + self.z1;
        self.z1 = self.b1 * u - self.a1 * y + self.z2;
        self.z2 = self.b2 * u - self.a2 * y;
        y
    }

    /// Sets the state to the steady state for a constant input `u`.
    pub fn settle(&mut self, u: f64) {
        // DC gain is 1: y = u; from the update equations at rest.
        self.z1 = self.b1 * u - self.a1 * u + self.b2 * u - self.a2 * u;
        self.z2 = self.b2 * u - self.a2 * u;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adc_quantises_and_clamps() {
        let adc = Adc {
            lo: 0.0,
            hi: 1.0,
            bits: 2,
        };
        assert_eq!(adc.lsb(), 0.25);
        assert_eq!(adc.convert(0.3), 0.25);
        assert_eq!(adc.convert(0.4), 0.5);
        assert_eq!(adc.convert(7.0), 0.75);
        assert_eq!(adc.convert(-1.0), 0.0);
    }

    #[test]
    fn biquad_has_unit_dc_gain_and_attenuates() {
        let mut f = Biquad::lowpass(500.0, 100_000.0);
        let mut y = 0.0;
        for _ in 0..20_000 {
            y = f.step(1.0);
        }
        assert!((y - 1.0).abs() < 1e-9);
        // 10 kHz sine: a 2nd-order 500 Hz low-pass passes about (0.5/10)² = 0.25 %.
        let mut f = Biquad::lowpass(500.0, 100_000.0);
        let mut peak: f64 = 0.0;
        for k in 0..20_000 {
            let y = f.step((2.0 * PI * 10_000.0 * k as f64 / 100_000.0).sin());
            if k > 10_000 {
                peak = peak.max(y.abs());
            }
        }
        assert!(peak > 0.001 && peak < 0.004, "{peak}");
    }
}
