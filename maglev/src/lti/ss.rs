//! State-space models `ẋ = A x + B u, y = C x + D u` (or `x[k+1] = …` with a
//! sample time), their interconnections, frequency response and poles.

use nalgebra::DMatrix;

use super::error::{check_finite, dim_err, LtiError, Result};
use super::linalg::{self, C64};

/// A linear time-invariant system. Continuous when `ts` is `None`, else
/// discrete with sample time `ts` seconds. Fields are private so that every
/// model in circulation has consistent dimensions and finite entries.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    ts: Option<f64>,
}

impl StateSpace {
    /// Continuous-time model; checks dimensions and finiteness.
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>, c: DMatrix<f64>, d: DMatrix<f64>) -> Result<Self> {
        Self::build(a, b, c, d, None)
    }

    /// Discrete-time model with sample time `ts` (> 0, s).
    pub fn new_discrete(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        ts: f64,
    ) -> Result<Self> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(LtiError::InvalidParameter(format!(
                "sample time must be positive and finite, got {ts}"
            )));
        }
        Self::build(a, b, c, d, Some(ts))
    }

    fn build(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        ts: Option<f64>,
    ) -> Result<Self> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(dim_err(
                "state-space model",
                format!("A is {}x{}, must be square", a.nrows(), a.ncols()),
            ));
        }
        if b.nrows() != n {
            return Err(dim_err(
                "state-space model",
                format!("B has {} rows, A has {n}", b.nrows()),
            ));
        }
        if c.ncols() != n {
            return Err(dim_err(
                "state-space model",
                format!("C has {} columns, A has {n}", c.ncols()),
            ));
        }
        if d.nrows() != c.nrows() || d.ncols() != b.ncols() {
            return Err(dim_err(
                "state-space model",
                format!(
                    "D is {}x{}, expected {}x{} (outputs x inputs)",
                    d.nrows(),
                    d.ncols(),
                    c.nrows(),
                    b.ncols()
                ),
            ));
        }
        check_finite("A", &a)?;
        check_finite("B", &b)?;
        check_finite("C", &c)?;
        check_finite("D", &d)?;
        Ok(StateSpace { a, b, c, d, ts })
    }

    /// Static gain `y = D u`.
    pub fn gain(d: DMatrix<f64>) -> Result<Self> {
        let (p, m) = d.shape();
        Self::new(
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, m),
            DMatrix::zeros(p, 0),
            d,
        )
    }

    /// `k · I` of size `n`.
    pub fn scalar_gain(k: f64, n: usize) -> Result<Self> {
        Self::gain(DMatrix::identity(n, n) * k)
    }

    /// Proper SISO transfer function `num(s)/den(s)`, coefficients highest
    /// power first (as in SciPy), in observable canonical form.
    pub fn from_tf(num: &[f64], den: &[f64]) -> Result<Self> {
        if num.iter().chain(den).any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite {
                what: "transfer-function coefficients".into(),
            });
        }
        let den: Vec<f64> = den.iter().cloned().skip_while(|v| *v == 0.0).collect();
        let num: Vec<f64> = num.iter().cloned().skip_while(|v| *v == 0.0).collect();
        if den.is_empty() {
            return Err(LtiError::InvalidParameter(
                "denominator of a transfer function is zero".into(),
            ));
        }
        let n = den.len() - 1;
        if num.len() > den.len() {
            return Err(LtiError::InvalidParameter(format!(
                "improper transfer function: numerator degree {} > denominator degree {n}",
                num.len() - 1
            )));
        }
        let a0 = den[0];
        let den: Vec<f64> = den.iter().map(|v| v / a0).collect();
        let mut nump = vec![0.0; n + 1 - num.len()];
        nump.extend(num.iter().map(|v| v / a0));
        let d0 = nump[0];
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, 1);
        let mut c = DMatrix::zeros(1, n);
        for i in 0..n {
            a[(i, 0)] = -den[i + 1];
            if i + 1 < n {
                a[(i, i + 1)] = 1.0;
            }
            b[(i, 0)] = nump[i + 1] - den[i + 1] * d0;
        }
        if n > 0 {
            c[(0, 0)] = 1.0;
        }
        Self::new(a, b, c, DMatrix::from_element(1, 1, d0))
    }

    /// `k · Π(1 + s/(2π z_i)) / Π(1 + s/(2π p_j))`, zeros and poles in Hz
    /// (thesis eq. 4.3–4.4): `k` is the DC gain. Realised as a cascade of
    /// first-order sections, which stays well conditioned where the
    /// polynomial form would carry coefficients of 1e11.
    pub fn lead_lag_hz(k: f64, zeros_hz: &[f64], poles_hz: &[f64]) -> Result<Self> {
        if !k.is_finite() || zeros_hz.iter().chain(poles_hz).any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite {
                what: "compensator gain, zeros or poles".into(),
            });
        }
        if zeros_hz.iter().chain(poles_hz).any(|v| *v == 0.0) {
            return Err(LtiError::InvalidParameter(
                "a zero or pole at 0 Hz has no (1 + s/(2π f)) form".into(),
            ));
        }
        if zeros_hz.len() > poles_hz.len() {
            return Err(LtiError::InvalidParameter(format!(
                "improper compensator: {} zeros, {} poles",
                zeros_hz.len(),
                poles_hz.len()
            )));
        }
        let tau = 2.0 * std::f64::consts::PI;
        let mut sys = Self::gain(DMatrix::from_element(1, 1, k))?;
        for (i, p) in poles_hz.iter().enumerate() {
            let wp = tau * p;
            // (1 + s/wz)/(1 + s/wp) = (wp/wz) + wp (1 - wp/wz)/(s + wp).
            let (bb, dd) = match zeros_hz.get(i) {
                Some(z) => {
                    let wz = tau * z;
                    (wp * (1.0 - wp / wz), wp / wz)
                }
                None => (wp, 0.0),
            };
            let sec = Self::new(
                DMatrix::from_element(1, 1, -wp),
                DMatrix::from_element(1, 1, bb),
                DMatrix::from_element(1, 1, 1.0),
                DMatrix::from_element(1, 1, dd),
            )?;
            sys = series(&sys, &sec)?;
        }
        Ok(sys)
    }

    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }
    pub fn b(&self) -> &DMatrix<f64> {
        &self.b
    }
    pub fn c(&self) -> &DMatrix<f64> {
        &self.c
    }
    pub fn d(&self) -> &DMatrix<f64> {
        &self.d
    }
    /// `None` for continuous time, else the sample time in seconds.
    pub fn sample_time(&self) -> Option<f64> {
        self.ts
    }
    pub fn is_discrete(&self) -> bool {
        self.ts.is_some()
    }
    pub fn nstates(&self) -> usize {
        self.a.nrows()
    }
    pub fn ninputs(&self) -> usize {
        self.b.ncols()
    }
    pub fn noutputs(&self) -> usize {
        self.c.nrows()
    }
    /// `(A, B, C, D)`.
    pub fn into_parts(self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        (self.a, self.b, self.c, self.d)
    }

    /// Poles (eigenvalues of `A`), sorted by real then imaginary part.
    pub fn poles(&self) -> Result<Vec<C64>> {
        linalg::eigenvalues(&self.a)
    }

    /// Largest real part (continuous) or modulus (discrete) of the poles,
    /// `-inf` / `0` for a static gain.
    pub fn stability_abscissa(&self) -> Result<f64> {
        Ok(self.abscissa_of(&self.poles()?))
    }

    /// [`stability_abscissa`](Self::stability_abscissa) from poles already
    /// computed.
    pub fn abscissa_of(&self, poles: &[C64]) -> f64 {
        if self.is_discrete() {
            poles.iter().map(|z| z.norm()).fold(0.0, f64::max)
        } else {
            poles.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max)
        }
    }

    /// Asymptotic stability: all poles strictly in the left half plane (or
    /// inside the unit circle).
    pub fn is_stable(&self) -> Result<bool> {
        let s = self.stability_abscissa()?;
        Ok(if self.is_discrete() { s < 1.0 } else { s < 0.0 })
    }

    /// Response `G(jω)` (continuous) or `G(e^{jωT})` (discrete) at `w`
    /// rad/s. Errors at a pole.
    pub fn freq_resp(&self, w: f64) -> Result<DMatrix<C64>> {
        self.eval(response_point(w, self.ts)?)
    }

    /// `G(s)` at a complex point.
    pub fn eval(&self, s: C64) -> Result<DMatrix<C64>> {
        let n = self.nstates();
        let d = linalg::to_complex(&self.d);
        if n == 0 {
            return Ok(d);
        }
        let mut m = linalg::to_complex(&self.a) * C64::new(-1.0, 0.0);
        for i in 0..n {
            m[(i, i)] += s;
        }
        let x = linalg::solve_c(
            &m,
            &linalg::to_complex(&self.b),
            "sI - A (evaluation at a pole)",
        )?;
        Ok(linalg::to_complex(&self.c) * x + d)
    }

    /// Responses at each of `ws` (rad/s), through one Hessenberg reduction
    /// (O(n²) per frequency instead of O(n³)).
    pub fn freq_resp_many(&self, ws: &[f64]) -> Result<Vec<DMatrix<C64>>> {
        let ev = FreqEvaluator::new(self);
        ws.iter().map(|w| ev.freq_resp(*w)).collect()
    }

    /// Steady-state gain `G(0)` (continuous) or `G(1)` (discrete).
    pub fn dc_gain(&self) -> Result<DMatrix<f64>> {
        let g = self.freq_resp(0.0)?;
        Ok(g.map(|z| z.re))
    }

    /// The subsystem from `inputs` to `outputs` (indices), all states kept.
    pub fn select(&self, outputs: &[usize], inputs: &[usize]) -> Result<Self> {
        if let Some(i) = outputs.iter().find(|i| **i >= self.noutputs()) {
            return Err(dim_err(
                "output selection",
                format!("output {i} of a {}-output system", self.noutputs()),
            ));
        }
        if let Some(i) = inputs.iter().find(|i| **i >= self.ninputs()) {
            return Err(dim_err(
                "input selection",
                format!("input {i} of a {}-input system", self.ninputs()),
            ));
        }
        let b = self.b.select_columns(inputs);
        let c = self.c.select_rows(outputs);
        let d = self.d.select_rows(outputs).select_columns(inputs);
        Self::build(self.a.clone(), b, c, d, self.ts)
    }

    /// Drops the states that are structurally unreachable from the inputs or
    /// unobservable from the outputs (zero pattern of `A`, `B`, `C`). Exact:
    /// no tolerance, so a decoupled channel of a block-diagonal plant comes
    /// out with precisely its own states whatever their order.
    pub fn prune_structural(&self) -> Result<Self> {
        let keep = self.structural_states();
        Self::build(
            self.a.select_rows(&keep).select_columns(&keep),
            self.b.select_rows(&keep),
            self.c.select_columns(&keep),
            self.d.clone(),
            self.ts,
        )
    }

    /// Indices of the states [`Self::prune_structural`] keeps.
    pub fn structural_states(&self) -> Vec<usize> {
        let n = self.nstates();
        // Reached from an input: j → i where a_ij ≠ 0; seen by an output:
        // i → j where a_ij ≠ 0.
        let reach = closure(
            n,
            (0..n).filter(|i| self.b.row(*i).iter().any(|v| *v != 0.0)),
            |from, to| self.a[(to, from)] != 0.0,
        );
        let obs = closure(
            n,
            (0..n).filter(|j| self.c.column(*j).iter().any(|v| *v != 0.0)),
            |from, to| self.a[(from, to)] != 0.0,
        );
        (0..n).filter(|i| reach[*i] && obs[*i]).collect()
    }

    /// State transformation `x = T x̃`: `(T⁻¹AT, T⁻¹B, CT, D)`.
    pub fn similarity(&self, t: &DMatrix<f64>) -> Result<Self> {
        let n = self.nstates();
        if t.shape() != (n, n) {
            return Err(dim_err(
                "similarity transform",
                format!("T is {}x{}, system has {n} states", t.nrows(), t.ncols()),
            ));
        }
        check_finite("similarity transform", t)?;
        let ti_a = linalg::solve(t, &(&self.a * t), "similarity transform T")?;
        let ti_b = linalg::solve(t, &self.b, "similarity transform T")?;
        Self::build(ti_a, ti_b, &self.c * t, self.d.clone(), self.ts)
    }

    /// `self · rhs` as transfer matrices (signal goes through `rhs` first).
    pub fn mul(&self, rhs: &StateSpace) -> Result<Self> {
        series(rhs, self)
    }

    /// `-G`.
    pub fn neg(&self) -> Self {
        StateSpace {
            a: self.a.clone(),
            b: self.b.clone(),
            c: -&self.c,
            d: -&self.d,
            ts: self.ts,
        }
    }

    /// `Gᵀ` (the dual system).
    pub fn transpose(&self) -> Self {
        StateSpace {
            a: self.a.transpose(),
            b: self.c.transpose(),
            c: self.b.transpose(),
            d: self.d.transpose(),
            ts: self.ts,
        }
    }

    pub(crate) fn with_ts(&self, ts: Option<f64>) -> Self {
        StateSpace { ts, ..self.clone() }
    }

    pub(crate) fn from_parts(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        ts: Option<f64>,
    ) -> Result<Self> {
        Self::build(a, b, c, d, ts)
    }
}

fn same_domain(g1: &StateSpace, g2: &StateSpace, what: &str) -> Result<Option<f64>> {
    match (g1.ts, g2.ts) {
        (None, None) => Ok(None),
        (Some(a), Some(b)) if (a - b).abs() <= 1e-12 * a.abs().max(b.abs()) => Ok(Some(a)),
        (Some(a), Some(b)) => Err(LtiError::SampleTimeMismatch(format!(
            "{what}: {a} s and {b} s"
        ))),
        _ => Err(LtiError::SampleTimeMismatch(format!(
            "{what}: one system is continuous, the other discrete"
        ))),
    }
}

/// Series connection, signal through `first` then `second`: `G2 · G1`
/// (as MATLAB / python-control `series(sys1, sys2)`).
pub fn series(first: &StateSpace, second: &StateSpace) -> Result<StateSpace> {
    let ts = same_domain(first, second, "series connection")?;
    if first.noutputs() != second.ninputs() {
        return Err(dim_err(
            "series connection",
            format!(
                "first system has {} outputs, second has {} inputs",
                first.noutputs(),
                second.ninputs()
            ),
        ));
    }
    let (n1, n2) = (first.nstates(), second.nstates());
    let n = n1 + n2;
    let mut a = DMatrix::zeros(n, n);
    a.view_mut((0, 0), (n1, n1)).copy_from(&first.a);
    a.view_mut((n1, 0), (n2, n1))
        .copy_from(&(&second.b * &first.c));
    a.view_mut((n1, n1), (n2, n2)).copy_from(&second.a);
    let mut b = DMatrix::zeros(n, first.ninputs());
    b.view_mut((0, 0), (n1, first.ninputs()))
        .copy_from(&first.b);
    b.view_mut((n1, 0), (n2, first.ninputs()))
        .copy_from(&(&second.b * &first.d));
    let mut c = DMatrix::zeros(second.noutputs(), n);
    c.view_mut((0, 0), (second.noutputs(), n1))
        .copy_from(&(&second.d * &first.c));
    c.view_mut((0, n1), (second.noutputs(), n2))
        .copy_from(&second.c);
    let d = &second.d * &first.d;
    StateSpace::build(a, b, c, d, ts)
}

/// Parallel connection `G1 + G2` (same inputs, outputs summed).
pub fn parallel(g1: &StateSpace, g2: &StateSpace) -> Result<StateSpace> {
    let ts = same_domain(g1, g2, "parallel connection")?;
    if g1.ninputs() != g2.ninputs() || g1.noutputs() != g2.noutputs() {
        return Err(dim_err(
            "parallel connection",
            format!(
                "{}x{} and {}x{} systems",
                g1.noutputs(),
                g1.ninputs(),
                g2.noutputs(),
                g2.ninputs()
            ),
        ));
    }
    let mut s = block_diag(&[g1, g2])?;
    let (p, m) = (g1.noutputs(), g1.ninputs());
    let n = s.nstates();
    let mut b = DMatrix::zeros(n, m);
    b.view_mut((0, 0), (g1.nstates(), m)).copy_from(&g1.b);
    b.view_mut((g1.nstates(), 0), (g2.nstates(), m))
        .copy_from(&g2.b);
    let mut c = DMatrix::zeros(p, n);
    c.view_mut((0, 0), (p, g1.nstates())).copy_from(&g1.c);
    c.view_mut((0, g1.nstates()), (p, g2.nstates()))
        .copy_from(&g2.c);
    s.b = b;
    s.c = c;
    s.d = &g1.d + &g2.d;
    s.ts = ts;
    Ok(s)
}

/// Block-diagonal join `diag(G1, G2, …)`: inputs and outputs stacked.
pub fn block_diag(systems: &[&StateSpace]) -> Result<StateSpace> {
    let Some(first) = systems.first() else {
        return Err(LtiError::InvalidParameter(
            "block_diag of an empty list".into(),
        ));
    };
    let mut ts = first.ts;
    for s in systems.iter().skip(1) {
        ts = same_domain(first, s, "block-diagonal join")?;
    }
    let n: usize = systems.iter().map(|s| s.nstates()).sum();
    let m: usize = systems.iter().map(|s| s.ninputs()).sum();
    let p: usize = systems.iter().map(|s| s.noutputs()).sum();
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, m);
    let mut c = DMatrix::zeros(p, n);
    let mut d = DMatrix::zeros(p, m);
    let (mut i, mut j, mut k) = (0, 0, 0);
    for s in systems {
        let (sn, sm, sp) = (s.nstates(), s.ninputs(), s.noutputs());
        a.view_mut((i, i), (sn, sn)).copy_from(&s.a);
        b.view_mut((i, j), (sn, sm)).copy_from(&s.b);
        c.view_mut((k, i), (sp, sn)).copy_from(&s.c);
        d.view_mut((k, j), (sp, sm)).copy_from(&s.d);
        i += sn;
        j += sm;
        k += sp;
    }
    StateSpace::build(a, b, c, d, ts)
}

/// Closed loop `y = G (r + K y)`, i.e. `(I − G K)⁻¹ G`: the thesis's
/// positive-feedback convention, `K` in the return path.
pub fn feedback_positive(g: &StateSpace, k: &StateSpace) -> Result<StateSpace> {
    feedback_signed(g, k, 1.0)
}

/// Closed loop `y = G (r − K y)`, i.e. `(I + G K)⁻¹ G`.
pub fn feedback_negative(g: &StateSpace, k: &StateSpace) -> Result<StateSpace> {
    feedback_signed(g, k, -1.0)
}

fn feedback_signed(g: &StateSpace, k: &StateSpace, sign: f64) -> Result<StateSpace> {
    let ts = same_domain(g, k, "feedback connection")?;
    if g.noutputs() != k.ninputs() || g.ninputs() != k.noutputs() {
        return Err(dim_err(
            "feedback connection",
            format!(
                "G is {}x{}, K is {}x{} (K must be {}x{})",
                g.noutputs(),
                g.ninputs(),
                k.noutputs(),
                k.ninputs(),
                g.ninputs(),
                g.noutputs()
            ),
        ));
    }
    let (n1, n2) = (g.nstates(), k.nstates());
    let (p, m) = (g.noutputs(), g.ninputs());
    // u = r + s (Ck xk + Dk y), y = C x + D u  =>  (I - s D Dk) y = C x + D r + s D Ck xk.
    let e = DMatrix::identity(p, p) - &g.d * &k.d * sign;
    let ei = linalg::solve(
        &e,
        &DMatrix::identity(p, p),
        "I ∓ D·Dk (feedback loop not well posed)",
    )?;
    let cy_x = &ei * &g.c;
    let cy_xk = &ei * &g.d * &k.c * sign;
    let dy_r = &ei * &g.d;
    // u = r + s Ck xk + s Dk y
    let cu_x = &k.d * &cy_x * sign;
    let cu_xk = &k.c * sign + &k.d * &cy_xk * sign;
    let du_r = DMatrix::identity(m, m) + &k.d * &dy_r * sign;
    let n = n1 + n2;
    let mut a = DMatrix::zeros(n, n);
    a.view_mut((0, 0), (n1, n1))
        .copy_from(&(&g.a + &g.b * &cu_x));
    a.view_mut((0, n1), (n1, n2)).copy_from(&(&g.b * &cu_xk));
    a.view_mut((n1, 0), (n2, n1)).copy_from(&(&k.b * &cy_x));
    a.view_mut((n1, n1), (n2, n2))
        .copy_from(&(&k.a + &k.b * &cy_xk));
    let mut b = DMatrix::zeros(n, m);
    b.view_mut((0, 0), (n1, m)).copy_from(&(&g.b * &du_r));
    b.view_mut((n1, 0), (n2, m)).copy_from(&(&k.b * &dy_r));
    let mut c = DMatrix::zeros(p, n);
    c.view_mut((0, 0), (p, n1)).copy_from(&cy_x);
    c.view_mut((0, n1), (p, n2)).copy_from(&cy_xk);
    StateSpace::build(a, b, c, dy_r, ts)
}

/// The nodes of `0..n` reached from `seeds` along the edges `edge(from, to)`.
fn closure(
    n: usize,
    seeds: impl Iterator<Item = usize>,
    edge: impl Fn(usize, usize) -> bool,
) -> Vec<bool> {
    let mut seen = vec![false; n];
    let mut stack: Vec<usize> = seeds.collect();
    for i in &stack {
        seen[*i] = true;
    }
    while let Some(from) = stack.pop() {
        for (to, s) in seen.iter_mut().enumerate() {
            if !*s && edge(from, to) {
                *s = true;
                stack.push(to);
            }
        }
    }
    seen
}

/// The point a frequency response is evaluated at: `jω` (continuous) or
/// `e^{jωT}` (sample time `T`).
fn response_point(w: f64, ts: Option<f64>) -> Result<C64> {
    if !w.is_finite() {
        return Err(LtiError::NonFinite {
            what: "frequency".into(),
        });
    }
    Ok(match ts {
        None => C64::new(0.0, w),
        Some(t) => C64::new(0.0, w * t).exp(),
    })
}

/// Evaluates `C (sI − A)⁻¹ B + D` at many points: `A = Q H Qᵀ` with `H`
/// upper Hessenberg is computed once, each point then costs a Hessenberg
/// solve. For sweeps (RGA number over frequency, σ-plots) and the H∞ norm.
#[derive(Debug, Clone)]
pub struct FreqEvaluator {
    h: DMatrix<f64>,
    /// Largest |entry| of `H` off its diagonal: with the diagonal's
    /// `|s − hᵢᵢ|` it is the largest |entry| of `sI − H`, the scale of the
    /// singularity test, without n² moduli at every point.
    off_diagonal_max: f64,
    qtb: DMatrix<f64>,
    cq: DMatrix<f64>,
    d: DMatrix<f64>,
    ts: Option<f64>,
}

impl FreqEvaluator {
    pub fn new(sys: &StateSpace) -> Self {
        let n = sys.nstates();
        if n == 0 {
            return FreqEvaluator {
                h: DMatrix::zeros(0, 0),
                off_diagonal_max: 0.0,
                qtb: sys.b.clone(),
                cq: sys.c.clone(),
                d: sys.d.clone(),
                ts: sys.ts,
            };
        }
        // Balance first (A = D Ab D⁻¹): an orthogonal reduction of the raw
        // bearing loops, entries from 1e-2 to 1e8, loses digits.
        let (ab, dsc) = linalg::balance(&sys.a);
        let mut b = sys.b.clone();
        let mut c = sys.c.clone();
        for i in 0..n {
            b.row_mut(i).unscale_mut(dsc[i]);
            c.column_mut(i).scale_mut(dsc[i]);
        }
        let (q, mut h) = nalgebra::Hessenberg::new(ab).unpack();
        for j in 0..n {
            for i in j + 2..n {
                h[(i, j)] = 0.0;
            }
        }
        let mut off_diagonal_max = 0.0_f64;
        for j in 0..n {
            for i in 0..n.min(j + 2) {
                if i != j {
                    off_diagonal_max = off_diagonal_max.max(h[(i, j)].abs());
                }
            }
        }
        FreqEvaluator {
            qtb: q.transpose() * &b,
            cq: &c * &q,
            h,
            off_diagonal_max,
            d: sys.d.clone(),
            ts: sys.ts,
        }
    }

    /// `G(jω)` or `G(e^{jωT})`.
    pub fn freq_resp(&self, w: f64) -> Result<DMatrix<C64>> {
        self.eval(response_point(w, self.ts)?)
    }

    /// `G(s)`; errors at a pole.
    pub fn eval(&self, s: C64) -> Result<DMatrix<C64>> {
        let n = self.h.nrows();
        let mut out = linalg::to_complex(&self.d);
        if n == 0 {
            return Ok(out);
        }
        let m = self.qtb.ncols();
        // M = sI − H, upper Hessenberg; Gaussian elimination with partial
        // pivoting between adjacent rows only.
        let mut mm = self.h.map(|v| C64::new(-v, 0.0));
        for i in 0..n {
            mm[(i, i)] += s;
        }
        let mut r = linalg::to_complex(&self.qtb);
        let scale = (0..n)
            .map(|i| mm[(i, i)].norm())
            .fold(self.off_diagonal_max, f64::max);
        for k in 0..n {
            if k + 1 < n && mm[(k + 1, k)].norm() > mm[(k, k)].norm() {
                for j in k..n {
                    mm.swap((k, j), (k + 1, j));
                }
                for j in 0..m {
                    r.swap((k, j), (k + 1, j));
                }
            }
            let piv = mm[(k, k)];
            if piv.norm() <= f64::EPSILON * scale * 1e-3 || piv.norm() == 0.0 {
                return Err(LtiError::Singular {
                    what: "sI - A (evaluation at a pole)".into(),
                    detail: format!("s = {s}"),
                });
            }
            if k + 1 < n {
                let l = mm[(k + 1, k)] / piv;
                if l.norm() != 0.0 {
                    for j in k..n {
                        let v = mm[(k, j)];
                        mm[(k + 1, j)] -= l * v;
                    }
                    for j in 0..m {
                        let v = r[(k, j)];
                        r[(k + 1, j)] -= l * v;
                    }
                }
            }
        }
        for j in 0..m {
            for i in (0..n).rev() {
                let mut acc = r[(i, j)];
                for k in i + 1..n {
                    acc -= mm[(i, k)] * r[(k, j)];
                }
                r[(i, j)] = acc / mm[(i, i)];
            }
        }
        if r.iter().any(|v| !v.re.is_finite() || !v.im.is_finite()) {
            return Err(LtiError::Singular {
                what: "sI - A (evaluation at a pole)".into(),
                detail: format!("s = {s}"),
            });
        }
        out += linalg::to_complex(&self.cq) * r;
        Ok(out)
    }
}
