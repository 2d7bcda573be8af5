//! Quantities with units and time profiles (`const:6mm`, `step:6mm:5.5mm@2s`,
//! `square:6mm:0.75mm:1Hz`, `sine:6mm:0.1mm:2Hz`), as given on the command line.
//!
//! Units are required: a bare number is refused, so that `6` never silently
//! means 6 m.

use thiserror::Error;

/// The physical dimension a quantity must have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimension {
    Length,
    Force,
    Time,
    Frequency,
}

impl Dimension {
    fn units(self) -> &'static [(&'static str, f64)] {
        match self {
            Dimension::Length => &[
                ("um", 1e-6),
                ("µm", 1e-6),
                ("mm", 1e-3),
                ("cm", 1e-2),
                ("m", 1.0),
            ],
            Dimension::Force => &[("mN", 1e-3), ("kN", 1e3), ("N", 1.0)],
            Dimension::Time => &[("ms", 1e-3), ("us", 1e-6), ("s", 1.0)],
            Dimension::Frequency => &[("kHz", 1e3), ("Hz", 1.0)],
        }
    }

    /// The SI unit, whose scale is 1: a value written in it reads back
    /// bit for bit.
    pub fn si_unit(self) -> &'static str {
        match self {
            Dimension::Length => "m",
            Dimension::Force => "N",
            Dimension::Time => "s",
            Dimension::Frequency => "Hz",
        }
    }

    fn name(self) -> &'static str {
        match self {
            Dimension::Length => "a length (um, mm, cm, m)",
            Dimension::Force => "a force (mN, N, kN)",
            Dimension::Time => "a time (us, ms, s)",
            Dimension::Frequency => "a frequency (Hz, kHz)",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpecError {
    #[error("'{text}' is not {expected}: write a number with its unit, e.g. {example}")]
    BadQuantity {
        text: String,
        expected: &'static str,
        example: &'static str,
    },
    #[error("'{0}' is not finite")]
    NotFinite(String),
    #[error("unknown profile '{0}': use const:V, step:V0:V1@T, square:MEAN:AMP:FREQ or sine:MEAN:AMP:FREQ")]
    UnknownProfile(String),
    #[error("profile '{text}' is malformed: {why}")]
    Malformed { text: String, why: String },
    #[error("{what} {value_desc} lies outside the allowed range {lo_desc} .. {hi_desc}")]
    OutOfRange {
        what: String,
        value_desc: String,
        lo_desc: String,
        hi_desc: String,
    },
    #[error("{what}: {freq} Hz is not below {nyquist} Hz, the Nyquist limit of the {rate} Hz sample rate (half of it); a faster profile cannot be sampled")]
    AboveNyquist {
        what: String,
        freq: String,
        nyquist: String,
        rate: String,
    },
    #[error("{what} {seconds} {why}")]
    BadDuration {
        what: String,
        seconds: String,
        why: String,
    },
}

/// A number as messages and SPECs write it: plain for everyday
/// magnitudes, with an exponent for huge or tiny ones; either form parses
/// back to the same `f64`.
pub fn show(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn example(dim: Dimension) -> &'static str {
    match dim {
        Dimension::Length => "6mm",
        Dimension::Force => "2.5N",
        Dimension::Time => "2s",
        Dimension::Frequency => "1Hz",
    }
}

/// Parses `6mm`, `2.5N`, `2s`, `1Hz` into SI units.
pub fn parse_quantity(text: &str, dim: Dimension) -> Result<f64, SpecError> {
    let t = text.trim();
    let bad = || SpecError::BadQuantity {
        text: text.to_string(),
        expected: dim.name(),
        example: example(dim),
    };
    for (suffix, scale) in dim.units() {
        if let Some(num) = t.strip_suffix(suffix) {
            let num = num.trim();
            // "mm" also ends in "m": only accept if what is left is a number.
            if let Ok(v) = num.parse::<f64>() {
                // Scaled, as a huge value in kN can overflow.
                let si = v * scale;
                if !si.is_finite() {
                    return Err(SpecError::NotFinite(text.to_string()));
                }
                return Ok(si);
            }
        }
    }
    Err(bad())
}

/// `v` written in `dim`'s SI unit, as [`parse_quantity`] reads it back.
pub fn format_quantity(v: f64, dim: Dimension) -> String {
    format!("{}{}", show(v), dim.si_unit())
}

/// The longest span the clocks count: 2^64 ns (about 584 years), as
/// every tick's time is a u64 of nanoseconds.
pub const MAX_SECONDS: f64 = u64::MAX as f64 * 1e-9;

/// Checks a span of `seconds` given as `what` (`--duration`): positive,
/// finite, and within what the clock counts.
pub fn check_seconds(what: &str, seconds: f64) -> Result<std::time::Duration, SpecError> {
    let refuse = |why: String| SpecError::BadDuration {
        what: what.to_string(),
        seconds: show(seconds),
        why,
    };
    if !seconds.is_finite() || seconds <= 0.0 {
        return Err(refuse(
            "must be a positive, finite number of seconds".into(),
        ));
    }
    if seconds >= MAX_SECONDS {
        return Err(refuse(format!(
            "is beyond what the clock counts: below {} s (2^64 ns, about 584 years)",
            MAX_SECONDS.floor()
        )));
    }
    Ok(std::time::Duration::from_nanos((seconds * 1e9) as u64))
}

/// The whole ticks of `period_s` (`period_ns` in nanoseconds) in a span of
/// `seconds` given as `what`: at least one, and the last tick's time in
/// nanoseconds within a u64.
pub fn duration_ticks(
    what: &str,
    seconds: f64,
    period_s: f64,
    period_ns: u64,
) -> Result<u64, SpecError> {
    check_seconds(what, seconds)?;
    let refuse = |why: String| SpecError::BadDuration {
        what: what.to_string(),
        seconds: show(seconds),
        why,
    };
    let ticks = (seconds / period_s).round();
    if ticks < 1.0 {
        return Err(refuse(format!(
            "is shorter than one tick ({} s)",
            show(period_s)
        )));
    }
    let n = ticks as u64;
    if n.checked_mul(period_ns).is_none() {
        return Err(refuse(format!(
            "is beyond what the clock counts: {n} ticks of {period_ns} ns overflow 2^64 ns"
        )));
    }
    Ok(n)
}

/// A time profile of one quantity, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Profile {
    Const(f64),
    /// `from` until `at` seconds, then `to`.
    Step {
        from: f64,
        to: f64,
        at: f64,
    },
    /// `mean + amp` for the first half period, `mean − amp` for the second.
    Square {
        mean: f64,
        amp: f64,
        freq: f64,
    },
    Sine {
        mean: f64,
        amp: f64,
        freq: f64,
    },
}

impl Profile {
    /// Parses a SPEC whose values have dimension `dim`.
    pub fn parse(text: &str, dim: Dimension) -> Result<Profile, SpecError> {
        let malformed = |why: &str| SpecError::Malformed {
            text: text.to_string(),
            why: why.to_string(),
        };
        let (kind, rest) = text
            .split_once(':')
            .ok_or_else(|| SpecError::UnknownProfile(text.to_string()))?;
        let parts: Vec<&str> = rest.split(':').collect();
        match kind {
            "const" => {
                if parts.len() != 1 {
                    return Err(malformed("const takes one value, e.g. const:6mm"));
                }
                Ok(Profile::Const(parse_quantity(parts[0], dim)?))
            }
            "step" => {
                if parts.len() != 2 {
                    return Err(malformed("step takes FROM:TO@TIME, e.g. step:6mm:5.5mm@2s"));
                }
                let (to, at) = parts[1]
                    .split_once('@')
                    .ok_or_else(|| malformed("step needs @TIME after its second value"))?;
                let at = parse_quantity(at, Dimension::Time)?;
                if at < 0.0 {
                    return Err(malformed("the step time must not be negative"));
                }
                Ok(Profile::Step {
                    from: parse_quantity(parts[0], dim)?,
                    to: parse_quantity(to, dim)?,
                    at,
                })
            }
            "square" | "sine" => {
                if parts.len() != 3 {
                    return Err(malformed(
                        "takes MEAN:AMPLITUDE:FREQUENCY, e.g. square:6mm:0.75mm:1Hz",
                    ));
                }
                let mean = parse_quantity(parts[0], dim)?;
                let amp = parse_quantity(parts[1], dim)?;
                let freq = parse_quantity(parts[2], Dimension::Frequency)?;
                if freq <= 0.0 {
                    return Err(malformed("the frequency must be positive"));
                }
                if amp < 0.0 {
                    return Err(malformed("the amplitude must not be negative"));
                }
                Ok(if kind == "square" {
                    Profile::Square { mean, amp, freq }
                } else {
                    Profile::Sine { mean, amp, freq }
                })
            }
            _ => Err(SpecError::UnknownProfile(text.to_string())),
        }
    }

    /// The SPEC of this profile with values of dimension `dim`, in SI
    /// units: [`Profile::parse`] reads it back to the same values.
    pub fn spec(&self, dim: Dimension) -> String {
        let q = |v| format_quantity(v, dim);
        let hz = |v| format_quantity(v, Dimension::Frequency);
        match *self {
            Profile::Const(v) => format!("const:{}", q(v)),
            Profile::Step { from, to, at } => format!(
                "step:{}:{}@{}",
                q(from),
                q(to),
                format_quantity(at, Dimension::Time)
            ),
            Profile::Square { mean, amp, freq } => {
                format!("square:{}:{}:{}", q(mean), q(amp), hz(freq))
            }
            Profile::Sine { mean, amp, freq } => {
                format!("sine:{}:{}:{}", q(mean), q(amp), hz(freq))
            }
        }
    }

    /// The profile's frequency, Hz; `None`: it has none.
    pub fn frequency(&self) -> Option<f64> {
        match *self {
            Profile::Square { freq, .. } | Profile::Sine { freq, .. } => Some(freq),
            Profile::Const(_) | Profile::Step { .. } => None,
        }
    }

    /// Refuses a profile (given as `what`) whose frequency is not below the
    /// Nyquist limit of a signal sampled at `rate_hz`.
    pub fn check_sampled(&self, what: &str, rate_hz: f64) -> Result<(), SpecError> {
        let nyquist = rate_hz / 2.0;
        match self.frequency() {
            Some(f) if f >= nyquist => Err(SpecError::AboveNyquist {
                what: what.to_string(),
                freq: show(f),
                nyquist: show(nyquist),
                rate: show(rate_hz),
            }),
            _ => Ok(()),
        }
    }

    /// Value at time `t` seconds.
    pub fn at(&self, t: f64) -> f64 {
        match *self {
            Profile::Const(v) => v,
            Profile::Step { from, to, at } => {
                if t < at {
                    from
                } else {
                    to
                }
            }
            Profile::Square { mean, amp, freq } => {
                let phase = (t * freq).fract();
                if phase < 0.5 {
                    mean + amp
                } else {
                    mean - amp
                }
            }
            Profile::Sine { mean, amp, freq } => {
                mean + amp * (2.0 * std::f64::consts::PI * freq * t).sin()
            }
        }
    }

    /// Smallest and largest value the profile ever takes.
    pub fn range(&self) -> (f64, f64) {
        match *self {
            Profile::Const(v) => (v, v),
            Profile::Step { from, to, .. } => (from.min(to), from.max(to)),
            Profile::Square { mean, amp, .. } | Profile::Sine { mean, amp, .. } => {
                (mean - amp, mean + amp)
            }
        }
    }

    /// Refuses a profile that leaves `[lo, hi]` at any time.
    pub fn check_within(
        &self,
        what: &str,
        lo: f64,
        hi: f64,
        unit: &str,
        scale: f64,
    ) -> Result<(), SpecError> {
        let (min, max) = self.range();
        for v in [min, max] {
            if !(lo..=hi).contains(&v) {
                return Err(SpecError::OutOfRange {
                    what: what.to_string(),
                    value_desc: format!("{:.4}{unit}", v / scale),
                    lo_desc: format!("{:.4}{unit}", lo / scale),
                    hi_desc: format!("{:.4}{unit}", hi / scale),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantities_need_units_and_scale() {
        assert_eq!(parse_quantity("6mm", Dimension::Length), Ok(0.006));
        assert!((parse_quantity("0.75mm", Dimension::Length).unwrap() - 0.00075).abs() < 1e-15);
        assert_eq!(parse_quantity("2.5N", Dimension::Force), Ok(2.5));
        assert_eq!(parse_quantity("2s", Dimension::Time), Ok(2.0));
        assert_eq!(parse_quantity("1Hz", Dimension::Frequency), Ok(1.0));
        assert_eq!(parse_quantity("0.006m", Dimension::Length), Ok(0.006));
        assert!(parse_quantity("6", Dimension::Length).is_err());
        assert!(parse_quantity("6N", Dimension::Length).is_err());
        assert!(parse_quantity("mm", Dimension::Length).is_err());
        assert!(parse_quantity("NaNmm", Dimension::Length).is_err());
        assert!(parse_quantity("infmm", Dimension::Length).is_err());
    }

    #[test]
    fn profiles_parse_and_evaluate() {
        let p = Profile::parse("step:6mm:5.5mm@2s", Dimension::Length).unwrap();
        assert_eq!(p.at(1.999), 0.006);
        assert_eq!(p.at(2.0), 0.0055);
        let sq = Profile::parse("square:6mm:0.75mm:1Hz", Dimension::Length).unwrap();
        assert!((sq.at(0.1) - 0.00675).abs() < 1e-12);
        assert!((sq.at(0.6) - 0.00525).abs() < 1e-12);
        assert!((sq.at(1.1) - 0.00675).abs() < 1e-12);
        let s = Profile::parse("sine:6mm:0.1mm:2Hz", Dimension::Length).unwrap();
        assert!((s.at(0.125) - 0.0061).abs() < 1e-12);
        let f = Profile::parse("step:0N:2.5N@2s", Dimension::Force).unwrap();
        assert_eq!(f.range(), (0.0, 2.5));
    }

    #[test]
    fn malformed_profiles_are_refused() {
        for bad in [
            "6mm",
            "const:",
            "const:6",
            "step:6mm:5mm",
            "step:6mm@2s",
            "square:6mm:1mm",
            "square:6mm:1mm:0Hz",
            "sine:6mm:-1mm:1Hz",
            "ramp:6mm:7mm",
            "step:6mm:5.5mm@-1s",
        ] {
            assert!(
                Profile::parse(bad, Dimension::Length).is_err(),
                "{bad} accepted"
            );
        }
    }

    #[test]
    fn huge_scaled_values_are_not_finite() {
        assert!(matches!(
            parse_quantity("1e308kN", Dimension::Force),
            Err(SpecError::NotFinite(_))
        ));
    }

    #[test]
    fn specs_write_back_what_they_read() {
        for (text, dim) in [
            ("const:6mm", Dimension::Length),
            ("step:0N:2.5kN@2ms", Dimension::Force),
            ("square:6mm:0.75mm:1Hz", Dimension::Length),
            ("sine:6mm:1e-300mm:2kHz", Dimension::Length),
        ] {
            let p = Profile::parse(text, dim).unwrap();
            assert_eq!(Profile::parse(&p.spec(dim), dim), Ok(p), "{text}");
        }
        assert_eq!(
            Profile::parse("sine:6mm:0.1mm:2Hz", Dimension::Length)
                .unwrap()
                .spec(Dimension::Length),
            "sine:0.006m:0.0001m:2Hz"
        );
    }

    #[test]
    fn profiles_above_nyquist_are_refused() {
        let p = Profile::parse("sine:6mm:0.1mm:1e300Hz", Dimension::Length).unwrap();
        let e = p
            .check_sampled("--reference", 5000.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("1e300 Hz") && e.contains("2500 Hz"), "{e}");
        let p = Profile::parse("square:6mm:0.1mm:2499Hz", Dimension::Length).unwrap();
        assert!(p.check_sampled("--reference", 5000.0).is_ok());
        assert!(Profile::Const(1.0).check_sampled("x", 1.0).is_ok());
    }

    #[test]
    fn durations_fit_the_clock() {
        assert_eq!(duration_ticks("--duration", 2.0, 2e-4, 200_000), Ok(10_000));
        for bad in [-1.0, 0.0, f64::NAN, f64::INFINITY, 1e30, 1e-9, MAX_SECONDS] {
            let e = duration_ticks("--duration", bad, 2e-4, 200_000).unwrap_err();
            assert!(e.to_string().starts_with("--duration "), "{e}");
        }
        assert!(check_seconds("--duration", 1e30)
            .unwrap_err()
            .to_string()
            .contains("1e30 is beyond what the clock counts"));
    }

    #[test]
    fn range_check_names_the_value() {
        let p = Profile::parse("square:6mm:7mm:1Hz", Dimension::Length).unwrap();
        let e = p
            .check_within("reference", 0.0002, 0.012, "mm", 1e-3)
            .unwrap_err();
        assert!(e.to_string().contains("-1.0000mm"), "{e}");
        assert!(Profile::Const(0.006)
            .check_within("reference", 0.0002, 0.012, "mm", 1e-3)
            .is_ok());
    }
}
