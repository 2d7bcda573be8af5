//! Continuous → discrete: zero-order hold (exact for piecewise-constant
//! inputs, what a DAC does) and Tustin with optional pre-warping (keeps the
//! response exact at one frequency, e.g. a controller's crossover).

use nalgebra::DMatrix;

use super::error::{LtiError, Result};
use super::linalg;
use super::ss::StateSpace;

fn check(sys: &StateSpace, ts: f64) -> Result<()> {
    if sys.is_discrete() {
        return Err(LtiError::InvalidParameter(
            "system is already discrete".into(),
        ));
    }
    if !(ts.is_finite() && ts > 0.0) {
        return Err(LtiError::InvalidParameter(format!(
            "sample time must be positive and finite, got {ts}"
        )));
    }
    Ok(())
}

/// Zero-order hold: `[Ad Bd; 0 I] = exp([A B; 0 0] T)`, `C`, `D` unchanged.
pub fn c2d_zoh(sys: &StateSpace, ts: f64) -> Result<StateSpace> {
    check(sys, ts)?;
    let (n, m) = (sys.nstates(), sys.ninputs());
    let mut big = DMatrix::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(sys.a() * ts));
    big.view_mut((0, n), (n, m)).copy_from(&(sys.b() * ts));
    // Past this the discretisation means nothing (an unstable mode's
    // e^(|A|T) overflows, a stable one's precision is gone), and the
    // scaling and squaring of a non-finite matrix never ends.
    let norm = big.iter().fold(0.0f64, |s, v| s + v.abs());
    if !norm.is_finite() || norm > 1e12 {
        return Err(LtiError::InvalidParameter(format!(
            "the ZOH discretisation needs |A|·T below 1e12, got {norm:.3e}: the sample time \
             {ts} s is too long for this system"
        )));
    }
    let e = if n + m == 0 { big } else { big.exp() };
    if e.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "matrix exponential of the ZOH discretisation (A·T too large)".into(),
        });
    }
    let ad = e.view((0, 0), (n, n)).into_owned();
    let bd = e.view((0, n), (n, m)).into_owned();
    StateSpace::new_discrete(ad, bd, sys.c().clone(), sys.d().clone(), ts)
}

/// Tustin (bilinear) `s = (2/T')(z − 1)/(z + 1)` with `T' = T`, or with
/// pre-warping at `prewarp` rad/s `T' = 2 tan(ω T/2)/ω`, so that the discrete
/// response equals the continuous one at that frequency. Same realisation
/// as SciPy `cont2discrete(method="bilinear")` / python-control
/// `sample_system(..., prewarp_frequency=ω)`.
pub fn c2d_tustin(sys: &StateSpace, ts: f64, prewarp: Option<f64>) -> Result<StateSpace> {
    check(sys, ts)?;
    let dt = match prewarp {
        None => ts,
        Some(w) => {
            if !(w.is_finite() && w > 0.0 && w * ts < std::f64::consts::PI) {
                return Err(LtiError::InvalidParameter(format!(
                    "pre-warp frequency must be in (0, π/T) = (0, {:.6e}) rad/s, got {w}",
                    std::f64::consts::PI / ts
                )));
            }
            2.0 * (w * ts / 2.0).tan() / w
        }
    };
    let n = sys.nstates();
    let eye = DMatrix::<f64>::identity(n, n);
    let ima = &eye - sys.a() * (0.5 * dt);
    let what = "I − A T/2 (a pole at s = 2/T)";
    let ad = linalg::solve(&ima, &(&eye + sys.a() * (0.5 * dt)), what)?;
    let bd = linalg::solve(&ima, &(sys.b() * dt), what)?;
    let cd = linalg::solve(&ima.transpose(), &sys.c().transpose(), what)?.transpose();
    let dd = sys.d() + sys.c() * &bd * 0.5;
    StateSpace::new_discrete(ad, bd, cd, dd, ts)
}
