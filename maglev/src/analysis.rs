//! Step-response figures read off a recording: overshoot and 2 % settling
//! time, as one reads them off the paper's Fig. 11.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepMetrics {
    pub initial: f64,
    pub final_value: f64,
    /// Peak excursion past the final value, as a fraction of the step.
    pub overshoot: f64,
    /// Time from the step until the response stays within 2 % of the step
    /// around its final value, s.
    pub settling_time: f64,
}

/// Mean of `y` over samples with `t` in `[a, b)`.
fn mean_between(t: &[f64], y: &[f64], a: f64, b: f64) -> Option<f64> {
    let (sum, n) = t
        .iter()
        .zip(y)
        .filter(|(tt, _)| **tt >= a && **tt < b)
        .fold((0.0, 0usize), |(s, n), (_, yy)| (s + yy, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Metrics of the step at `t_step` observed until `t_end`; the initial and
/// final values are the means over the 20 ms before the step and before
/// `t_end`.
pub fn step_metrics(t: &[f64], y: &[f64], t_step: f64, t_end: f64) -> Option<StepMetrics> {
    let initial = mean_between(t, y, t_step - 0.02, t_step)?;
    let final_value = mean_between(t, y, t_end - 0.02, t_end)?;
    let size = final_value - initial;
    if size == 0.0 {
        return None;
    }
    let dir = size.signum();
    let mut peak: f64 = 0.0;
    let mut last_out = t_step;
    for (tt, yy) in t.iter().zip(y) {
        if *tt < t_step || *tt >= t_end {
            continue;
        }
        peak = peak.max((yy - final_value) * dir);
        if (yy - final_value).abs() > 0.02 * size.abs() {
            last_out = *tt;
        }
    }
    Some(StepMetrics {
        initial,
        final_value,
        overshoot: peak / size.abs(),
        settling_time: last_out - t_step,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_order_step_has_its_textbook_overshoot_and_settling() {
        // ζ = 0.5, ωn = 10 rad/s: overshoot exp(−πζ/√(1−ζ²)) = 16.3 %.
        let (z, w): (f64, f64) = (0.5, 10.0);
        let wd = w * (1.0 - z * z).sqrt();
        let dt = 1e-4;
        let t: Vec<f64> = (0..30_000).map(|k| k as f64 * dt).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&tt| {
                if tt < 0.5 {
                    0.0
                } else {
                    let s = tt - 0.5;
                    1.0 - (-z * w * s).exp()
                        * ((wd * s).cos() + z / (1.0 - z * z).sqrt() * (wd * s).sin())
                }
            })
            .collect();
        let m = step_metrics(&t, &y, 0.5, 3.0).unwrap();
        assert!((m.overshoot - 0.163).abs() < 0.002, "{}", m.overshoot);
        // 2 % settling of this response is about 0.81 s (envelope 4/(ζω) = 0.8 s).
        assert!(
            m.settling_time > 0.6 && m.settling_time < 0.9,
            "{}",
            m.settling_time
        );
        assert!((m.final_value - 1.0).abs() < 1e-3);
    }
}
