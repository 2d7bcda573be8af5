//! The nonlinear plant of rig 3 for the processes and lock-step tests:
//! magnet forces `f = k (i/g)²`, voltage-driven coils `v = R i + L di/dt`,
//! a rigid rotor with gyroscopic coupling, gravity, end forces and the
//! retainer bearings' stops. Fixed-step RK4; `advance` allocates nothing
//! (it runs inside a 5 kHz loop).
//!
//! The rotor is described, like the linear model, by the four gap
//! deviations and their rates (small tilt angles make the map from the
//! rotor's position and tilts to the gaps linear); the eight coils are
//! integrated separately, so that a saturated amplifier or a coil whose
//! current has fallen to zero is simulated as it is, not as the
//! differential pair of eq. (A.17)–(A.18).

use super::linear::state_index;
use super::{
    profile_at, rpm_to_rad_s, BearingParams, BearingRig, DisturbanceStep, End, MagnetModel,
};
use nalgebra::SVector;

/// 4 gap deviations (m), 4 gap rates (m/s), 8 coil currents (A, absolute).
type State = SVector<f64, 16>;
const RATE: usize = 4;
const CUR: usize = 8;

/// Forces at the bearing ends' magnet planes, N.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EndForces {
    /// Downward.
    pub left_down: f64,
    pub right_down: f64,
    /// Towards magnet 3 (+Y).
    pub left_lateral: f64,
    pub right_lateral: f64,
}

impl EndForces {
    /// As forces towards each axis's primary magnet (the `φ` of the model).
    fn towards_primary(&self) -> [f64; 4] {
        [
            -self.left_down,
            -self.right_down,
            self.left_lateral,
            self.right_lateral,
        ]
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Spin {
    Constant(f64),
    /// `(t s, rad/s)` points.
    Profile(Vec<[f64; 2]>),
}

#[derive(Debug, Clone)]
pub struct BearingSim {
    p: BearingParams,
    /// Magnet constants k = F W² / I², coil order.
    k: [f64; 8],
    /// Steady coil voltages R I.
    bias_v: [f64; 8],
    model: MagnetModel,
    /// Net steady force of each axis towards its primary magnet: what the
    /// static loads balance at the operating point.
    steady: [f64; 4],
    trim: [f64; 2],
    compliance: [[f64; 2]; 2],
    clearance: f64,
    supply: f64,
    h: f64,
    period: f64,
    steps_per_s: f64,
    steps_done: u64,
    state: State,
    spin: Spin,
    disturbances: Vec<DisturbanceStep>,
    external: EndForces,
    coil_v: [f64; 8],
    held: [bool; 4],
    touchdowns: u64,
}

impl BearingSim {
    /// The rotor levitated at the operating point (steady gaps, currents
    /// and voltages), as the thesis's simulations start.
    pub fn new(rig: &BearingRig) -> BearingSim {
        let p = rig.params();
        let w = p.gap;
        let mut k = [0.0; 8];
        let mut bias_v = [0.0; 8];
        for j in 0..8 {
            k[j] = p.force[j] * w * w / (p.current[j] * p.current[j]);
            bias_v[j] = p.resistance * p.current[j];
        }
        let spin = match (&rig.spin.rpm, &rig.spin.profile) {
            (Some(rpm), _) => Spin::Constant(rpm_to_rad_s(*rpm)),
            (None, Some(profile)) => Spin::Profile(
                profile
                    .iter()
                    .map(|&[t, rpm]| [t, rpm_to_rad_s(rpm)])
                    .collect(),
            ),
            (None, None) => Spin::Constant(0.0),
        };
        let h = rig.simulation.internal_step_s;
        let per_s = 1.0 / h;
        let steps_per_s = if (per_s - per_s.round()).abs() < 1e-9 * per_s {
            per_s.round()
        } else {
            per_s
        };
        let mut state = State::zeros();
        for j in 0..8 {
            state[CUR + j] = p.current[j];
        }
        let mut sim = BearingSim {
            p,
            k,
            bias_v,
            model: rig.simulation.magnets,
            steady: [0.0; 4],
            trim: [0.0; 2],
            compliance: p.compliance(),
            clearance: rig.touchdown.clearance_m,
            supply: rig.amplifier.supply_v,
            h,
            period: rig.control_period_s(),
            steps_per_s,
            steps_done: 0,
            state,
            spin,
            disturbances: rig.disturbance.clone(),
            external: EndForces::default(),
            coil_v: bias_v,
            held: [false; 4],
            touchdowns: 0,
        };
        // Computed with the same expression the rates use, so that the
        // operating point is an equilibrium to the last bit.
        for a in 0..4 {
            let (pull_p, pull_o) = sim.pulls(a, 0.0, p.current[a], p.current[a + 4]);
            sim.steady[a] = pull_p - pull_o;
        }
        let share = p.weight_share();
        sim.trim = [sim.steady[0] - share[0], sim.steady[1] - share[1]];
        sim
    }

    pub fn params(&self) -> &BearingParams {
        &self.p
    }

    /// Advances by `dt` with coil voltage deviations `voltages` (V, e'_l1,
    /// e'_r1, e'_l3, e'_r3; added to the primary coil, taken from the
    /// opposite one) held constant. `dt` is rounded to a whole number of
    /// internal steps (at least one). Each coil's terminal voltage is
    /// limited to ±supply; a non-finite command counts as 0 V (the
    /// amplifier keeps the bias).
    pub fn advance(&mut self, voltages: [f64; 4], dt: f64) {
        let s = self.supply;
        for (a, &e) in voltages.iter().enumerate() {
            let e = if e.is_finite() { e } else { 0.0 };
            self.coil_v[a] = (self.bias_v[a] + e).clamp(-s, s);
            self.coil_v[a + 4] = (self.bias_v[a + 4] - e).clamp(-s, s);
        }
        let n = (dt / self.h).round().max(1.0) as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// One RK4 step with the stops held fixed over it.
    fn step(&mut self) {
        let h = self.h;
        let s0 = self.state;
        let t0 = self.steps_done as f64;
        let v = self.coil_v;
        let held = self.held_set(&s0, t0 / self.steps_per_s);
        // External forces are held over the step (taken at its start), so
        // that a step at a step boundary acts from exactly that boundary.
        let ext = self.external_at(t0 / self.steps_per_s);
        let at = |frac: f64| self.spin_at((t0 + frac) / self.steps_per_s);
        let k1 = self.rates(&s0, &v, at(0.0), &ext, &held);
        let k2 = self.rates(&(s0 + k1 * (h / 2.0)), &v, at(0.5), &ext, &held);
        let k3 = self.rates(&(s0 + k2 * (h / 2.0)), &v, at(0.5), &ext, &held);
        let k4 = self.rates(&(s0 + k3 * h), &v, at(1.0), &ext, &held);
        let mut next = s0 + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        // The current cannot reverse (freewheel diodes); RK4 may
        // undershoot zero by rounding.
        if self.diodes() {
            for j in 0..8 {
                next[CUR + j] = next[CUR + j].max(0.0);
            }
        }
        self.state = next;
        self.held = held;
        self.steps_done += 1;
        let c = self.clearance;
        self.enforce_stops(&[0, 1, 2, 3].map(|a| s0[a].abs() >= c));
    }

    /// Net force of each axis towards its primary magnet, with the static
    /// loads (weight, trim) and the external forces.
    fn net_forces(&self, s: &State, ext: &[f64; 4]) -> [f64; 4] {
        let mut phi = [0.0; 4];
        for (a, f) in phi.iter_mut().enumerate() {
            let (pull_p, pull_o) = self.pulls(a, s[a], s[CUR + a], s[CUR + a + 4]);
            *f = pull_p - pull_o - self.steady[a] + ext[a];
        }
        phi
    }

    /// Whether coil currents are kept from reversing: the physics; the
    /// linearised force law drops it, as the linear model does.
    fn diodes(&self) -> bool {
        self.model == MagnetModel::Nonlinear
    }

    /// Pulls of axis `a`'s primary and opposite magnets at gap deviation
    /// `g` with coil currents `ip`, `io`, N.
    fn pulls(&self, a: usize, g: f64, ip: f64, io: f64) -> (f64, f64) {
        let w = self.p.gap;
        match self.model {
            MagnetModel::Nonlinear => {
                // The stops keep |g| ≤ clearance < W; an RK4 stage may
                // overshoot slightly, never by W.
                let floor = 1e-3 * w;
                (
                    magnet_pull(self.k[a], ip, (w + g).max(floor)),
                    magnet_pull(self.k[a + 4], io, (w - g).max(floor)),
                )
            }
            MagnetModel::Linearised => {
                let (fp, fo) = (self.p.force[a], self.p.force[a + 4]);
                let (cp, co) = (self.p.current[a], self.p.current[a + 4]);
                (
                    fp * (1.0 + 2.0 * (ip - cp) / cp - 2.0 * g / w),
                    fo * (1.0 + 2.0 * (io - co) / co + 2.0 * g / w),
                )
            }
        }
    }

    /// Free gap accelerations (no stop holding the rotor).
    fn accelerations(&self, s: &State, spin: f64, ext: &[f64; 4]) -> [f64; 4] {
        let phi = self.net_forces(s, ext);
        let g = &self.compliance;
        let mut acc = [0.0; 4];
        for plane in 0..2 {
            let (l, r) = (2 * plane, 2 * plane + 1);
            acc[l] = -(g[0][0] * phi[l] + g[0][1] * phi[r]);
            acc[r] = -(g[1][0] * phi[l] + g[1][1] * phi[r]);
        }
        // Eq. (A.12): θ̈ ∋ −p Jx/Jy ψ̇, ψ̈ ∋ p Jx/Jy θ̇, in gap coordinates.
        let c = self.p.gyro_coefficient() * spin;
        let (ll, lr) = (self.p.ll, self.p.lr);
        let tilt_v = s[RATE + 1] - s[RATE]; // (ll + lr) θ̇
        let tilt_h = s[RATE + 3] - s[RATE + 2]; // (ll + lr) ψ̇
        acc[0] += ll * c * tilt_h;
        acc[1] -= lr * c * tilt_h;
        acc[2] -= ll * c * tilt_v;
        acc[3] += lr * c * tilt_v;
        acc
    }

    fn rates(&self, s: &State, v: &[f64; 8], spin: f64, ext: &[f64; 4], held: &[bool; 4]) -> State {
        let mut acc = self.accelerations(s, spin, ext);
        self.constrain(&mut acc, held);
        let mut d = State::zeros();
        for a in 0..4 {
            d[a] = if held[a] { 0.0 } else { s[RATE + a] };
            d[RATE + a] = acc[a];
        }
        let (r, l) = (self.p.resistance, self.p.inductance);
        for j in 0..8 {
            let i = s[CUR + j];
            let di = (v[j] - r * i) / l;
            d[CUR + j] = if self.diodes() && i <= 0.0 && di < 0.0 {
                0.0
            } else {
                di
            };
        }
        d
    }

    /// Removes the accelerations the stops take up: a held end does not
    /// move, and its contact force acts on the other end of its plane.
    fn constrain(&self, acc: &mut [f64; 4], held: &[bool; 4]) {
        let g = &self.compliance;
        for plane in 0..2 {
            let (l, r) = (2 * plane, 2 * plane + 1);
            match (held[l], held[r]) {
                (true, true) => {
                    acc[l] = 0.0;
                    acc[r] = 0.0;
                }
                (true, false) => {
                    let lam = acc[l] / g[0][0];
                    acc[r] -= g[1][0] * lam;
                    acc[l] = 0.0;
                }
                (false, true) => {
                    let lam = acc[r] / g[1][1];
                    acc[l] -= g[0][1] * lam;
                    acc[r] = 0.0;
                }
                (false, false) => {}
            }
        }
    }

    /// Which ends a stop holds for the next step: at the stop, not moving
    /// away, and the contact force needed pushes the rotor off the stop
    /// (a stop cannot pull).
    fn held_set(&self, s: &State, t: f64) -> [bool; 4] {
        let mut held = [false; 4];
        let c = self.clearance;
        let candidate = |a: usize| s[a].abs() >= c && s[a].signum() * s[RATE + a] >= 0.0;
        if !(0..4).any(candidate) {
            return held;
        }
        let ext = self.external_at(t);
        let acc = self.accelerations(s, self.spin_at(t), &ext);
        let g = &self.compliance;
        for plane in 0..2 {
            let (l, r) = (2 * plane, 2 * plane + 1);
            let mut hl = candidate(l);
            let mut hr = candidate(r);
            // Contact forces (towards the primary magnet) that hold the set.
            for _ in 0..2 {
                let (fl, fr) = match (hl, hr) {
                    (true, true) => {
                        let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
                        (
                            (g[1][1] * acc[l] - g[0][1] * acc[r]) / det,
                            (g[0][0] * acc[r] - g[1][0] * acc[l]) / det,
                        )
                    }
                    (true, false) => (acc[l] / g[0][0], 0.0),
                    (false, true) => (0.0, acc[r] / g[1][1]),
                    (false, false) => (0.0, 0.0),
                };
                let keep_l = !hl || s[l].signum() * fl >= 0.0;
                let keep_r = !hr || s[r].signum() * fr >= 0.0;
                if keep_l && keep_r {
                    break;
                }
                hl &= keep_l;
                hr &= keep_r;
            }
            held[l] = hl;
            held[r] = hr;
        }
        held
    }

    /// Puts any end past its stop back on it and stops it there: a fully
    /// inelastic impact, whose impulse also acts on the plane's other end.
    fn enforce_stops(&mut self, was_on: &[bool; 4]) {
        let c = self.clearance;
        let g = self.compliance;
        for plane in 0..2 {
            let (l, r) = (2 * plane, 2 * plane + 1);
            let mut hit = [false; 2];
            for (n, a) in [l, r].into_iter().enumerate() {
                if self.state[a].abs() >= c {
                    self.state[a] = c.copysign(self.state[a]);
                    hit[n] = self.state[a].signum() * self.state[RATE + a] > 0.0;
                }
            }
            match hit {
                [true, true] => {
                    self.state[RATE + l] = 0.0;
                    self.state[RATE + r] = 0.0;
                }
                [true, false] => {
                    let lam = self.state[RATE + l] / g[0][0];
                    self.state[RATE + r] -= g[1][0] * lam;
                    self.state[RATE + l] = 0.0;
                }
                [false, true] => {
                    let lam = self.state[RATE + r] / g[1][1];
                    self.state[RATE + l] -= g[0][1] * lam;
                    self.state[RATE + r] = 0.0;
                }
                [false, false] => {}
            }
            // An end that began the step on its stop is resting there,
            // pressed on by the load, not landing: only an arrival counts.
            self.touchdowns += [l, r]
                .iter()
                .zip(hit)
                .filter(|&(&a, h)| h && !was_on[a])
                .count() as u64;
        }
    }

    fn spin_at(&self, t: f64) -> f64 {
        match &self.spin {
            Spin::Constant(p) => *p,
            Spin::Profile(points) => profile_at(points, t),
        }
    }

    fn external_at(&self, t: f64) -> [f64; 4] {
        let mut f = self.external;
        for d in &self.disturbances {
            let (end, down, lateral) = d.at(t);
            match end {
                End::Left => {
                    f.left_down += down;
                    f.left_lateral += lateral;
                }
                End::Right => {
                    f.right_down += down;
                    f.right_lateral += lateral;
                }
            }
        }
        f.towards_primary()
    }

    /// Gap deviations g'_l1, g'_r1, g'_l3, g'_r3, m: the linear model's outputs.
    pub fn gaps(&self) -> [f64; 4] {
        [self.state[0], self.state[1], self.state[2], self.state[3]]
    }

    pub fn gap_rates(&self) -> [f64; 4] {
        [
            self.state[RATE],
            self.state[RATE + 1],
            self.state[RATE + 2],
            self.state[RATE + 3],
        ]
    }

    /// Current deviations of the primary coils i'_l1, i'_r1, i'_l3, i'_r3, A:
    /// the linear model's current states.
    pub fn current_deviations(&self) -> [f64; 4] {
        let mut d = [0.0; 4];
        for (a, x) in d.iter_mut().enumerate() {
            *x = self.state[CUR + a] - self.p.current[a];
        }
        d
    }

    /// All eight coil currents, A, in [`super::COIL_NAMES`] order.
    pub fn currents(&self) -> [f64; 8] {
        let mut c = [0.0; 8];
        for (j, x) in c.iter_mut().enumerate() {
            *x = self.state[CUR + j];
        }
        c
    }

    /// The coil terminal voltages applied in the last `advance`, V.
    pub fn coil_voltages(&self) -> [f64; 8] {
        self.coil_v
    }

    /// The state in the linear model's coordinates and order
    /// ([`super::STATE_NAMES`]); currents as the primary coils' deviations.
    pub fn linear_state(&self) -> [f64; 12] {
        let mut x = [0.0; 12];
        for a in 0..4 {
            let (gi, ri, ii) = state_index(a);
            x[gi] = self.state[a];
            x[ri] = self.state[RATE + a];
            x[ii] = self.state[CUR + a] - self.p.current[a];
        }
        x
    }

    /// Sets the state from the linear model's coordinates: each opposite
    /// coil gets the negative current deviation (eq. A.18). Gaps beyond the
    /// clearance are put on the stop.
    pub fn set_linear_state(&mut self, x: &[f64; 12]) {
        for a in 0..4 {
            let (gi, ri, ii) = state_index(a);
            self.state[a] = x[gi].clamp(-self.clearance, self.clearance);
            self.state[RATE + a] = x[ri];
            let floor = if self.diodes() {
                0.0
            } else {
                f64::NEG_INFINITY
            };
            self.state[CUR + a] = (self.p.current[a] + x[ii]).max(floor);
            self.state[CUR + a + 4] = (self.p.current[a + 4] - x[ii]).max(floor);
        }
        self.held = [false; 4];
    }

    /// Rates of the linear model's coordinates for state `x`, voltage
    /// deviations `u` and spin `spin_rad_s`, from the nonlinear equations
    /// (differential drive, no limits, no external forces): what a
    /// linearisation of this simulation is taken from.
    pub fn linear_coordinate_rates(
        &self,
        x: &[f64; 12],
        u: &[f64; 4],
        spin_rad_s: f64,
    ) -> [f64; 12] {
        let mut s = State::zeros();
        for a in 0..4 {
            let (gi, ri, ii) = state_index(a);
            s[a] = x[gi];
            s[RATE + a] = x[ri];
            s[CUR + a] = self.p.current[a] + x[ii];
            s[CUR + a + 4] = self.p.current[a + 4] - x[ii];
        }
        let acc = self.accelerations(&s, spin_rad_s, &[0.0; 4]);
        let (r, l) = (self.p.resistance, self.p.inductance);
        let mut dx = [0.0; 12];
        for a in 0..4 {
            let (gi, ri, ii) = state_index(a);
            dx[gi] = s[RATE + a];
            dx[ri] = acc[a];
            dx[ii] = (self.bias_v[a] + u[a] - r * s[CUR + a]) / l;
        }
        dx
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.steps_done as f64 / self.steps_per_s
    }

    /// Spin now, rad/s.
    pub fn spin_rad_s(&self) -> f64 {
        self.spin_at(self.time_s())
    }

    /// Replaces the rig's spin by a constant one.
    pub fn set_spin_rad_s(&mut self, spin: f64) {
        self.spin = Spin::Constant(spin);
    }

    /// Forces applied in addition to the rig's disturbance steps, from now on.
    pub fn set_external_force(&mut self, forces: EndForces) {
        self.external = forces;
    }

    /// Removes the rig file's disturbance steps (the external force stays).
    pub fn clear_disturbances(&mut self) {
        self.disturbances.clear();
    }

    /// Which gaps a stop holds (at the last step).
    pub fn held(&self) -> [bool; 4] {
        self.held
    }

    /// Impacts on a stop so far (an end arriving at it).
    pub fn touchdowns(&self) -> u64 {
        self.touchdowns
    }

    pub fn clearance_m(&self) -> f64 {
        self.clearance
    }

    /// Steady net vertical magnet force minus the weight's share at
    /// `[left, right]`, N: the constant force the simulation applies so that
    /// the rig file's operating point is an equilibrium (0.74 N per end for
    /// Table 3.1, whose forces carry 1.1 % more than m g).
    pub fn trim_force_n(&self) -> [f64; 2] {
        self.trim
    }

    pub fn internal_step_s(&self) -> f64 {
        self.h
    }

    /// The rig's control period, s.
    pub fn control_period_s(&self) -> f64 {
        self.period
    }
}

/// k (i/g)², N.
fn magnet_pull(k: f64, i: f64, g: f64) -> f64 {
    let r = i / g;
    k * r * r
}
