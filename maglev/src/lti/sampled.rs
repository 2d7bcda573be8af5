//! A discrete controller in a loop: running it one sample at a time
//! without allocating ([`Runner`]), and the eigenvalues of its sampled
//! closed loop with a continuous plant held by a zero-order hold
//! ([`sampled_loop`]), with the timing the stack runs it at.
//!
//! Feedback is positive, `u = K y`, as everywhere in this toolkit: a
//! controller's sign is its own.

use nalgebra::{DMatrix, DVector};

use super::discretize::c2d_zoh;
use super::error::{dim_err, LtiError, Result};
use super::linalg::{self, C64};
use super::ss::StateSpace;

/// When the command computed from the sample taken at `t_k` acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timing {
    /// Over `[t_k, t_k+1)`: a discrete design's own assumption (zero
    /// computing time).
    Immediate,
    /// Over `[t_k+1, t_k+2)`, zero before: as the multi-process stack runs
    /// it (the command answering sample k reaches the plant at tick k + 1).
    OneStepDelay,
}

impl Timing {
    /// How the timing is named in messages and files.
    pub fn name(self) -> &'static str {
        match self {
            Timing::Immediate => "immediate",
            Timing::OneStepDelay => "one-step delay",
        }
    }
}

/// Runs `x[k+1] = A x[k] + B y[k]`, `u[k] = C x[k] + D y[k]` one sample at
/// a time; every buffer is made by [`Runner::new`], so a step allocates
/// nothing.
#[derive(Debug, Clone)]
pub struct Runner {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    x: DVector<f64>,
    x_next: DVector<f64>,
    y: DVector<f64>,
    u: DVector<f64>,
}

impl Runner {
    /// A runner of `k` (discrete) from a zero state.
    pub fn new(k: &StateSpace) -> Result<Runner> {
        if !k.is_discrete() {
            return Err(LtiError::InvalidParameter(
                "a runner steps a discrete controller; discretise it first".into(),
            ));
        }
        Ok(Runner::from_matrices(k.a(), k.b(), k.c(), k.d()))
    }

    /// A runner of matrices whose shapes the caller has checked.
    pub fn from_matrices(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
        d: &DMatrix<f64>,
    ) -> Runner {
        let (n, m, p) = (a.nrows(), b.ncols(), c.nrows());
        Runner {
            a: a.clone(),
            b: b.clone(),
            c: c.clone(),
            d: d.clone(),
            x: DVector::zeros(n),
            x_next: DVector::zeros(n),
            y: DVector::zeros(m),
            u: DVector::zeros(p),
        }
    }

    pub fn reset(&mut self) {
        self.x.fill(0.0);
    }

    pub fn inputs(&self) -> usize {
        self.y.len()
    }

    pub fn outputs(&self) -> usize {
        self.u.len()
    }

    /// `u[k] = C x[k] + D y[k]`, then `x[k+1] = A x[k] + B y[k]`; `y` has
    /// [`Runner::inputs`] entries.
    pub fn step(&mut self, y: &[f64]) -> &[f64] {
        self.y.copy_from_slice(y);
        self.u.gemv(1.0, &self.c, &self.x, 0.0);
        self.u.gemv(1.0, &self.d, &self.y, 1.0);
        self.x_next.gemv(1.0, &self.a, &self.x, 0.0);
        self.x_next.gemv(1.0, &self.b, &self.y, 1.0);
        std::mem::swap(&mut self.x, &mut self.x_next);
        self.u.as_slice()
    }

    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// Sets the state so that the next output, for input `y`, is `u`, in
    /// the least-squares sense where `C` cannot reach `u - D y` (a
    /// controller without states keeps its zero state): how a controller
    /// takes over from another without a jump.
    pub fn align(&mut self, y: &[f64], u: &[f64]) {
        if self.x.is_empty() {
            return;
        }
        let target = DVector::from_column_slice(u) - &self.d * DVector::from_column_slice(y);
        let svd = self.c.clone().svd(true, true);
        if let Ok(x) = svd.solve(&target, 1e-12) {
            self.x.copy_from(&x);
        }
    }
}

/// A sampled closed loop's eigenvalues.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledLoop {
    pub sample_time_s: f64,
    pub timing: Timing,
    pub eigenvalues: Vec<C64>,
    /// The eigenvalue of largest modulus.
    pub worst: C64,
}

impl SampledLoop {
    pub fn spectral_radius(&self) -> f64 {
        self.worst.norm()
    }

    pub fn is_stable(&self) -> bool {
        self.spectral_radius() < 1.0
    }

    /// Eigenvalues on or outside the unit circle.
    pub fn unstable_count(&self) -> usize {
        self.eigenvalues.iter().filter(|z| z.norm() >= 1.0).count()
    }

    /// `ln(z) / T` of the worst eigenvalue: its continuous-time equivalent, rad/s.
    pub fn worst_as_continuous(&self) -> C64 {
        self.worst.ln() / self.sample_time_s
    }
}

/// The state matrix of the loop of `plant` (continuous, strictly proper,
/// `nu` inputs → `ny` outputs) held by a zero-order hold at `ts`, with the
/// discrete controller `(ac, bc, cc, dc)` (`ny` inputs → `nu` outputs,
/// positive feedback) and the given timing. States: the plant's, the
/// controller's, and for [`Timing::OneStepDelay`] the `nu` commands
/// waiting for the next period.
pub fn sampled_loop_matrix(
    plant: &StateSpace,
    k: (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
    ts: f64,
    timing: Timing,
) -> Result<DMatrix<f64>> {
    let (ac, bc, cc, dc) = k;
    if plant.d().iter().any(|v| *v != 0.0) {
        return Err(dim_err(
            "sampled loop",
            "the plant must be strictly proper (D = 0)".to_string(),
        ));
    }
    let (ny, nu) = (plant.noutputs(), plant.ninputs());
    let nk = ac.nrows();
    let shapes = [
        ("Ac", ac.shape(), (nk, nk)),
        ("Bc", bc.shape(), (nk, ny)),
        ("Cc", cc.shape(), (nu, nk)),
        ("Dc", dc.shape(), (nu, ny)),
    ];
    for (name, got, want) in shapes {
        if got != want {
            return Err(dim_err(
                "sampled loop",
                format!(
                    "controller {name} is {}x{}, the plant needs {}x{}",
                    got.0, got.1, want.0, want.1
                ),
            ));
        }
    }
    let (ad, bd, cp, _) = c2d_zoh(plant, ts)?.into_parts();
    let np = ad.nrows();
    let bc_c = bc * &cp;
    let dc_c = dc * &cp;
    Ok(match timing {
        Timing::Immediate => {
            let mut a = DMatrix::zeros(np + nk, np + nk);
            a.view_mut((0, 0), (np, np)).copy_from(&(&ad + &bd * &dc_c));
            a.view_mut((0, np), (np, nk)).copy_from(&(&bd * cc));
            a.view_mut((np, 0), (nk, np)).copy_from(&bc_c);
            a.view_mut((np, np), (nk, nk)).copy_from(ac);
            a
        }
        Timing::OneStepDelay => {
            let n = np + nk + nu;
            let mut a = DMatrix::zeros(n, n);
            a.view_mut((0, 0), (np, np)).copy_from(&ad);
            a.view_mut((0, np + nk), (np, nu)).copy_from(&bd);
            a.view_mut((np, 0), (nk, np)).copy_from(&bc_c);
            a.view_mut((np, np), (nk, nk)).copy_from(ac);
            a.view_mut((np + nk, 0), (nu, np)).copy_from(&dc_c);
            a.view_mut((np + nk, np), (nu, nk)).copy_from(cc);
            a
        }
    })
}

/// The eigenvalues of [`sampled_loop_matrix`].
pub fn sampled_loop(
    plant: &StateSpace,
    k: (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
    ts: f64,
    timing: Timing,
) -> Result<SampledLoop> {
    let a = sampled_loop_matrix(plant, k, ts, timing)?;
    let eigenvalues = linalg::eigenvalues(&a)?;
    let worst = eigenvalues
        .iter()
        .copied()
        .max_by(|x, y| x.norm().total_cmp(&y.norm()))
        .unwrap_or(C64::new(0.0, 0.0));
    Ok(SampledLoop {
        sample_time_s: ts,
        timing,
        eigenvalues,
        worst,
    })
}

/// The poles of the continuous loop of `plant` (strictly proper) with the
/// continuous controller `k` (positive feedback), as python-control's
/// `feedback(plant, k, sign=+1)` has them.
pub fn continuous_loop_poles(plant: &StateSpace, k: &StateSpace) -> Result<Vec<C64>> {
    let (ap, bp, cp, dp) = (plant.a(), plant.b(), plant.c(), plant.d());
    if dp.iter().any(|v| *v != 0.0) {
        return Err(dim_err(
            "continuous loop",
            "the plant must be strictly proper (D = 0)".to_string(),
        ));
    }
    if k.ninputs() != plant.noutputs() || k.noutputs() != plant.ninputs() {
        return Err(dim_err(
            "continuous loop",
            format!(
                "the controller is {} inputs x {} outputs, the plant needs {} x {}",
                k.ninputs(),
                k.noutputs(),
                plant.noutputs(),
                plant.ninputs()
            ),
        ));
    }
    let (np, nk) = (ap.nrows(), k.nstates());
    let mut a = DMatrix::zeros(np + nk, np + nk);
    a.view_mut((0, 0), (np, np))
        .copy_from(&(ap + bp * k.d() * cp));
    a.view_mut((0, np), (np, nk)).copy_from(&(bp * k.c()));
    a.view_mut((np, 0), (nk, np)).copy_from(&(k.b() * cp));
    a.view_mut((np, np), (nk, nk)).copy_from(k.a());
    linalg::eigenvalues(&a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(rows, cols, v)
    }

    /// A double integrator under PD: the continuous loop's poles are the
    /// roots of s² + kd s + kp; sampled fast, the loop's eigenvalues
    /// approach e^{sT}.
    #[test]
    fn a_pd_on_a_double_integrator() {
        let plant = StateSpace::new(
            m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            m(2, 1, &[0.0, 1.0]),
            DMatrix::identity(2, 2),
            DMatrix::zeros(2, 1),
        )
        .unwrap();
        // u = -6 x - 5 v: s² + 5 s + 6, poles at -2 and -3.
        let k = StateSpace::gain(m(1, 2, &[-6.0, -5.0])).unwrap();
        let mut poles: Vec<f64> = continuous_loop_poles(&plant, &k)
            .unwrap()
            .iter()
            .map(|p| p.re)
            .collect();
        poles.sort_by(f64::total_cmp);
        assert!(
            (poles[0] + 3.0).abs() < 1e-9 && (poles[1] + 2.0).abs() < 1e-9,
            "{poles:?}"
        );
        let ts = 1e-4;
        let empty = DMatrix::zeros(0, 0);
        let (bc, cc) = (DMatrix::zeros(0, 2), DMatrix::zeros(1, 0));
        let l = sampled_loop(&plant, (&empty, &bc, &cc, k.d()), ts, Timing::Immediate).unwrap();
        assert!(l.is_stable());
        let s = l.worst_as_continuous();
        assert!((s.re + 2.0).abs() < 1e-3 && s.im.abs() < 1e-9, "{s}");
        // With the delay, one more state per command; still stable.
        let d = sampled_loop(&plant, (&empty, &bc, &cc, k.d()), ts, Timing::OneStepDelay).unwrap();
        assert_eq!(d.eigenvalues.len(), 3);
        assert!(d.is_stable());
        // Positive feedback of the same gains: unstable.
        let bad = m(1, 2, &[6.0, 5.0]);
        let u = sampled_loop(&plant, (&empty, &bc, &cc, &bad), ts, Timing::OneStepDelay).unwrap();
        assert!(!u.is_stable() && u.unstable_count() >= 1);
    }

    #[test]
    fn a_runner_steps_a_first_order_filter_and_aligns() {
        // x+ = 0.5 x + y, u = x + 2 y.
        let k = StateSpace::new_discrete(
            m(1, 1, &[0.5]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[2.0]),
            0.1,
        )
        .unwrap();
        let mut r = Runner::new(&k).unwrap();
        assert_eq!(r.step(&[1.0]), &[2.0]);
        assert_eq!(r.step(&[1.0]), &[3.0]);
        assert_eq!(r.step(&[0.0]), &[1.5]);
        r.align(&[1.0], &[10.0]);
        assert_eq!(r.step(&[1.0]), &[10.0]);
        assert!(Runner::new(&StateSpace::scalar_gain(1.0, 1).unwrap()).is_err());
    }

    #[test]
    fn shapes_are_checked() {
        let plant = StateSpace::new(
            m(1, 1, &[-1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[0.0]),
        )
        .unwrap();
        let e = DMatrix::zeros(0, 0);
        let err = sampled_loop(
            &plant,
            (
                &e,
                &DMatrix::zeros(0, 2),
                &DMatrix::zeros(1, 0),
                &DMatrix::zeros(1, 2),
            ),
            0.1,
            Timing::Immediate,
        )
        .unwrap_err();
        assert!(err.to_string().contains("Bc is 0x2"), "{err}");
    }
}
