//! Rig 1: the DC electromagnet suspension of seed 000 — its nonlinear
//! physics (eq. 3), normalisation (eq. 4–5) and the design procedure of
//! Table 2 (Table 1, eq. 18, eq. 11').

use super::{AmplifierPolarity, SuspensionRig};
use crate::rig::RigError;
use crate::rigs::design_check::{check_finite, check_reachable, Figure, Limit};

/// Physical values of the magnet and mass, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Magnet {
    pub mass: f64,
    /// Design gap X0.
    pub x0: f64,
    pub r: f64,
    pub l00: f64,
    pub l0: f64,
    pub g: f64,
}

impl Magnet {
    pub fn from_rig(rig: &SuspensionRig) -> Magnet {
        let m = &rig.magnet;
        Magnet {
            mass: m.mass_kg,
            x0: m.nominal_gap_m,
            r: m.resistance_ohm,
            l00: m.leakage_inductance_h,
            l0: m.gap_inductance_h,
            g: m.gravity_m_s2,
        }
    }

    /// L(x) = L00 + L0 X0 / x.
    pub fn inductance(&self, x: f64) -> f64 {
        self.l00 + self.l0 * self.x0 / x
    }

    /// Upward magnetic pull L0 X0 i² / (2 x²), N.
    pub fn pull(&self, x: f64, i: f64) -> f64 {
        self.l0 * self.x0 * i * i / (2.0 * x * x)
    }

    /// Eq. (3): time derivative of (x, v, i) for coil voltage `e` and
    /// downward external force `f`.
    pub fn derivative(&self, s: &State, e: f64, f: f64) -> State {
        let k = self.l0 * self.x0;
        State {
            x: s.v,
            v: self.g + f / self.mass - k * s.i * s.i / (2.0 * self.mass * s.x * s.x),
            i: (e - self.r * s.i + k * s.v * s.i / (s.x * s.x)) / self.inductance(s.x),
        }
    }

    /// Base quantities of eq. (4) and the similarity parameters of eq. (5).
    pub fn base(&self) -> Base {
        let t0 = self.l0 / self.r;
        let i0 = (2.0 * self.mass * self.g * self.x0 / self.l0).sqrt();
        Base {
            t0,
            v0: self.g * t0,
            i0,
            e0: self.r * i0,
            x0: self.x0,
            f0: self.mass * self.g,
            h: self.g * t0 * t0 / (2.0 * self.x0),
            a: self.l00 / self.l0 + 1.0,
        }
    }
}

/// State of the suspended mass: gap x (grows downward), v = dx/dt, coil current i.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    pub x: f64,
    pub v: f64,
    pub i: f64,
}

impl State {
    fn add_scaled(&self, d: &State, h: f64) -> State {
        State {
            x: self.x + h * d.x,
            v: self.v + h * d.v,
            i: self.i + h * d.i,
        }
    }
}

/// The base quantities (eq. 4) and similarity parameters H, a (eq. 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Base {
    pub t0: f64,
    pub v0: f64,
    pub i0: f64,
    pub e0: f64,
    pub x0: f64,
    /// Force base M g.
    pub f0: f64,
    pub h: f64,
    pub a: f64,
}

impl Base {
    /// The normalised equations (eq. 5) in normalised time.
    pub fn normalised_derivative(&self, s: &State, e0: f64, f0: f64) -> State {
        let (h, a) = (self.h, self.a);
        State {
            x: 2.0 * h * s.v,
            v: 1.0 + f0 - s.i * s.i / (s.x * s.x),
            i: (s.x * s.x * (e0 - s.i) + 2.0 * h * s.v * s.i) / (s.x * ((a - 1.0) * s.x + 1.0)),
        }
    }

    pub fn normalise(&self, s: &State) -> State {
        State {
            x: s.x / self.x0,
            v: s.v / self.v0,
            i: s.i / self.i0,
        }
    }

    pub fn denormalise(&self, s: &State) -> State {
        State {
            x: s.x * self.x0,
            v: s.v * self.v0,
            i: s.i * self.i0,
        }
    }
}

/// Mechanical limits: the support below, the magnet face above.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub rest_gap: f64,
    pub min_gap: f64,
}

/// One classical RK4 step of any first-order system.
pub fn rk4(s: &State, h: f64, f: impl Fn(&State) -> State) -> State {
    let k1 = f(s);
    let k2 = f(&s.add_scaled(&k1, h / 2.0));
    let k3 = f(&s.add_scaled(&k2, h / 2.0));
    let k4 = f(&s.add_scaled(&k3, h));
    State {
        x: s.x + h / 6.0 * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x),
        v: s.v + h / 6.0 * (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v),
        i: s.i + h / 6.0 * (k1.i + 2.0 * k2.i + 2.0 * k3.i + k4.i),
    }
}

/// The suspension rig's nonlinear plant with its mechanical stops.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    pub magnet: Magnet,
    pub limits: Limits,
    pub state: State,
}

impl Plant {
    /// The mass lying on its support, no current.
    pub fn at_rest(magnet: Magnet, limits: Limits) -> Plant {
        Plant {
            magnet,
            limits,
            state: State {
                x: limits.rest_gap,
                v: 0.0,
                i: 0.0,
            },
        }
    }

    /// Whether the mass is held by a stop: lying on the support with the
    /// net force pressing it down, or stuck at the magnet face with the net
    /// force pulling it up.
    fn held(&self, s: &State, f: f64) -> bool {
        let acc =
            self.magnet.g + f / self.magnet.mass - self.magnet.pull(s.x, s.i) / self.magnet.mass;
        (s.x >= self.limits.rest_gap && s.v >= 0.0 && acc >= 0.0)
            || (s.x <= self.limits.min_gap && s.v <= 0.0 && acc <= 0.0)
    }

    /// Advances by `h` seconds with coil voltage `e` and downward force `f`.
    ///
    /// While a stop holds the mass, only the coil is integrated (v = 0);
    /// a step that would cross a stop ends on it with zero velocity.
    pub fn step(&mut self, h: f64, e: f64, f: f64) {
        let m = self.magnet;
        let mut next = if self.held(&self.state, f) {
            let x = self.state.x;
            let s0 = State {
                v: 0.0,
                ..self.state
            };
            let mut n = rk4(&s0, h, |s| {
                let d = m.derivative(&State { x, v: 0.0, i: s.i }, e, f);
                State {
                    x: 0.0,
                    v: 0.0,
                    i: d.i,
                }
            });
            n.x = x;
            n.v = 0.0;
            n
        } else {
            rk4(&self.state, h, |s| m.derivative(s, e, f))
        };
        if next.x >= self.limits.rest_gap {
            next.x = self.limits.rest_gap;
            next.v = next.v.min(0.0);
        }
        if next.x <= self.limits.min_gap {
            next.x = self.limits.min_gap;
            next.v = next.v.max(0.0);
        }
        // The amplifier drives no negative voltage and the coil freewheels,
        // so the current cannot reverse; RK4 may undershoot zero by rounding.
        next.i = next.i.max(0.0);
        self.state = next;
    }
}

/// The design of Table 2: everything from `M, X0, R, L00, L0` to the gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Design {
    pub base: Base,
    pub polarity: AmplifierPolarity,
    /// Normalised natural frequency wn.
    pub wn: f64,
    pub k0: f64,
    pub kv0: f64,
    pub ki0: f64,
    /// SI gains of eq. (11'): V/m, V/(m/s), V/A.
    pub k: f64,
    pub kv: f64,
    pub ki: f64,
}

impl Design {
    /// Table 1: the largest wn that keeps the closed loop within the
    /// amplifier's reach.
    pub fn table1_wn(h: f64, a: f64, polarity: AmplifierPolarity) -> f64 {
        match polarity {
            AmplifierPolarity::Positive if h * a * a > 0.25 => (4.0 * h / a).cbrt(),
            _ => 2.0 * h.sqrt(),
        }
    }

    /// Pole placement at a (s + wn)(s² + wn s + wn²), eq. (17)–(18), and
    /// the SI gains of eq. (11').
    pub fn new(magnet: &Magnet, polarity: AmplifierPolarity, wn: Option<f64>) -> Design {
        let base = magnet.base();
        let (h, a) = (base.h, base.a);
        let wn = wn.unwrap_or_else(|| Design::table1_wn(h, a, polarity));
        let k0 = a * wn * (wn * wn / (4.0 * h) + 2.0);
        let kv0 = a * wn * wn + 2.0 * h * (a - 1.0);
        let ki0 = 2.0 * a * wn - 1.0;
        Design {
            base,
            polarity,
            wn,
            k0,
            kv0,
            ki0,
            k: k0 * base.e0 / base.x0,
            kv: kv0 * base.e0 / base.v0,
            ki: ki0 * base.e0 / base.i0,
        }
    }

    pub fn from_rig(rig: &SuspensionRig) -> Design {
        Design::new(
            &Magnet::from_rig(rig),
            rig.controller.amplifier,
            rig.controller.wn,
        )
    }

    /// The design of rig file `origin`, or why it cannot hold the mass:
    /// the equilibrium voltage E0 must lie within the chopper's mean
    /// output when on (below it the mass is pulled onto the magnet face,
    /// above it never held), and every figure of the design, its gains
    /// and closed-loop poles among them, must be finite.
    pub fn check(rig: &SuspensionRig, origin: &str) -> Result<Design, RigError> {
        let d = Design::from_rig(rig);
        let a = &rig.amplifier;
        check_reachable(
            origin,
            Figure {
                name: "E0 (the equilibrium voltage R I0 at magnet.nominal_gap_m)",
                value: d.base.e0,
            },
            "V",
            Limit {
                field: "amplifier.min_output_v",
                value: a.min_output_v,
            },
            Limit {
                field: "amplifier.max_output_v",
                value: a.max_output_v,
            },
            "so the mass is never held at the design gap",
        )?;
        let b = &d.base;
        let figure = |name, value| Figure { name, value };
        check_finite(
            origin,
            &[
                figure("T0 (the time base L0/R, s)", b.t0),
                figure("V0 (the velocity base, m/s)", b.v0),
                figure("I0 (the equilibrium current, A)", b.i0),
                figure("F0 (the weight M g, N)", b.f0),
                figure("H (the similarity parameter g T0^2 / 2 X0)", b.h),
                figure("a (the similarity parameter L00/L0 + 1)", b.a),
                figure("wn (the normalised natural frequency)", d.wn),
                figure("K0 (the normalised position gain)", d.k0),
                figure("Kv0 (the normalised velocity gain)", d.kv0),
                figure("Ki0 (the normalised current gain)", d.ki0),
                figure("K (the position gain, V/m)", d.k),
                figure("Kv (the velocity gain, V/(m/s))", d.kv),
                figure("Ki (the current gain, V/A)", d.ki),
                figure(
                    "wn/T0 (the closed-loop poles' magnitude, rad/s)",
                    d.natural_frequency_rad_s(),
                ),
                figure(
                    "the force limit (N)",
                    crate::rigs::RigLimits::force_limit(rig).unwrap_or(0.0),
                ),
            ],
        )?;
        Ok(d)
    }

    /// The closed loop's natural angular frequency in real time, rad/s.
    pub fn natural_frequency_rad_s(&self) -> f64 {
        self.wn / self.base.t0
    }

    /// Static force sensitivity dx0/dF0 at F0 = 0, eq. (32).
    pub fn force_sensitivity(&self) -> f64 {
        (self.ki0 + 1.0) / (2.0 * (self.k0 - self.ki0 - 1.0))
    }

    /// Equilibrium gap (normalised) under a static normalised force F0 with
    /// reference x_r0 = 1: the crossing of eq. (30) and eq. (31). `None`
    /// when the lines no longer cross (the force is too large to hold).
    pub fn equilibrium_gap0(&self, f0: f64) -> Option<f64> {
        let c = self.k0 / (1.0 + self.ki0);
        let s = (1.0 + f0).sqrt();
        let denom = c - s;
        if denom <= 0.0 {
            return None;
        }
        Some((c - 1.0) / denom)
    }

    /// Eq. (24): normalised time from switch-on to lift-off when the
    /// amplifier sits at its upper limit `eup0` with the mass resting at
    /// normalised gap `x_rest0`; `None` if it never lifts (eq. 25).
    pub fn lift_off_time0(&self, x_rest0: f64, eup0: f64) -> Option<f64> {
        if eup0 <= x_rest0 {
            return None;
        }
        Some((self.base.a - 1.0 + 1.0 / x_rest0) * (1.0 / (1.0 - x_rest0 / eup0)).ln())
    }
}

/// The state feedback of eq. (10) with the reference feed-forward:
/// e = K (x − xr) + Kv v + Ki (I0 xr / X0 − i) + E0 xr / X0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateFeedback {
    pub k: f64,
    pub kv: f64,
    pub ki: f64,
    pub i0: f64,
    pub e0: f64,
    pub x0: f64,
}

impl StateFeedback {
    pub fn from_design(d: &Design) -> StateFeedback {
        StateFeedback {
            k: d.k,
            kv: d.kv,
            ki: d.ki,
            i0: d.base.i0,
            e0: d.base.e0,
            x0: d.base.x0,
        }
    }

    /// Commanded coil voltage for measured gap, velocity, current and reference gap.
    pub fn voltage(&self, x: f64, v: f64, i: f64, xr: f64) -> f64 {
        let r = xr / self.x0;
        self.k * (x - xr) + self.kv * v + self.ki * (self.i0 * r - i) + self.e0 * r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> SuspensionRig {
        SuspensionRig::load("suspension").unwrap()
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        ((a - b) / b).abs() <= rel
    }

    #[test]
    fn design_reproduces_section_6_1() {
        let d = Design::from_rig(&rig());
        // The reference values (paper §6.1, recomputed).
        for (name, got, want) in [
            ("H", d.base.h, 0.853),
            ("a", d.base.a, 2.304),
            ("wn", d.wn, 1.140),
            ("K0", d.k0, 6.25),
            ("Kv0", d.kv0, 5.22),
            ("Ki0", d.ki0, 4.25),
            ("natural frequency", d.natural_frequency_rad_s(), 35.3),
            ("T0", d.base.t0, 0.0323),
            ("V0", d.base.v0, 0.316),
            ("I0", d.base.i0, 0.722),
            ("E0", d.base.e0, 25.7),
            // eq. (11') evaluated (the paper prints 2.74e4 and 433).
            ("K", d.k, 2.68e4),
            ("Kv", d.kv, 424.0),
            ("Ki", d.ki, 151.0),
        ] {
            assert!(close(got, want, 0.01), "{name}: {got} vs {want}");
        }
    }

    #[test]
    fn a_design_the_amplifier_cannot_hold_is_refused() {
        let mut r = rig();
        assert!(Design::check(&r, "t").is_ok());
        for (mass, says) in [
            (1e308, "beyond amplifier.max_output_v"),
            (5e-300, "below amplifier.min_output_v"),
            (1.0, "below amplifier.min_output_v"),
        ] {
            r.magnet.mass_kg = mass;
            let e = Design::check(&r, "t").unwrap_err().to_string();
            assert!(e.contains("E0") && e.contains(says), "{mass}: {e}");
        }
        // E0 within reach, a gain not finite.
        r = rig();
        r.controller.wn = Some(1e300);
        let e = Design::check(&r, "t").unwrap_err().to_string();
        assert!(e.contains("K0") && e.contains("not finite"), "{e}");
    }

    #[test]
    fn table1_picks_the_column() {
        assert!(
            (Design::table1_wn(0.853, 2.304, AmplifierPolarity::Positive) - 1.1397).abs() < 1e-3
        );
        assert!(
            (Design::table1_wn(0.853, 2.304, AmplifierPolarity::Bipolar) - 2.0 * 0.853f64.sqrt())
                .abs()
                < 1e-12
        );
        // H a² < 0.25: positive-only also takes 2 sqrt(H).
        assert_eq!(
            Design::table1_wn(0.1, 1.2, AmplifierPolarity::Positive),
            2.0 * 0.1f64.sqrt()
        );
    }

    #[test]
    fn gains_place_the_poles_of_eq_17() {
        // Linearised normalised loop around x0 = i0 = 1 with the feedback
        // of eq. (11); its characteristic polynomial must be
        // a (s + wn)(s² + wn s + wn²) / a, monic: s³ + 2wn s² + 2wn² s + wn³.
        let d = Design::from_rig(&rig());
        let (h, a) = (d.base.h, d.base.a);
        // x' = 2H v, v' = 2x − 2i, a i' = e − i + 2H v (linearised eq. 5,
        // (a−1)x+1 = a at x = 1), e = K0 x + Kv0 v − Ki0 i.
        // det(sI − A) coefficients for A = [[0,2H,0],[2,0,−2],[K0/a,(Kv0+2H)/a,−(1+Ki0)/a]].
        let c2 = (1.0 + d.ki0) / a;
        let c1 = -4.0 * h + 2.0 * (d.kv0 + 2.0 * h) / a;
        let c0 = (4.0 * h * d.k0 - 4.0 * h * (1.0 + d.ki0)) / a;
        let wn = d.wn;
        assert!((c2 - 2.0 * wn).abs() < 1e-9, "{c2}");
        assert!((c1 - 2.0 * wn * wn).abs() < 1e-9, "{c1}");
        assert!((c0 - wn * wn * wn).abs() < 1e-9, "{c0}");
    }

    #[test]
    fn force_sensitivity_equals_4h_over_wn2() {
        let d = Design::from_rig(&rig());
        assert!((d.force_sensitivity() - 4.0 * d.base.h / (d.wn * d.wn)).abs() < 1e-9);
        // The equilibrium of eq. (30)–(31) has the slope of eq. (32) at 0.
        let eps = 1e-6;
        let slope = (d.equilibrium_gap0(eps).unwrap() - 1.0) / eps;
        assert!(close(slope, d.force_sensitivity(), 1e-4), "{slope}");
    }

    #[test]
    fn lift_off_time_of_fig_8() {
        // a = 2, x0(0) = 2, Eup0 = 3: t10 = 1.5 ln 3 = 1.648.
        let mut d = Design::from_rig(&rig());
        d.base.a = 2.0;
        let t = d.lift_off_time0(2.0, 3.0).unwrap();
        assert!((t - 1.65).abs() < 0.005, "{t}");
        assert_eq!(d.lift_off_time0(2.0, 1.9), None);
    }

    #[test]
    fn normalised_and_si_forms_agree() {
        // Integrate both forms from the same off-equilibrium state with the
        // same voltage and force and compare after 20 ms.
        let m = Magnet::from_rig(&rig());
        let b = m.base();
        let s_si = State {
            x: 0.0065,
            v: -0.02,
            i: 0.7,
        };
        let (e, f) = (30.0, 3.0);
        let (e0, f0) = (e / b.e0, f / b.f0);
        let h = 1e-6;
        let mut a = s_si;
        let mut n = b.normalise(&s_si);
        for _ in 0..20_000 {
            a = rk4(&a, h, |s| m.derivative(s, e, f));
            n = rk4(&n, h / b.t0, |s| b.normalised_derivative(s, e0, f0));
        }
        let back = b.denormalise(&n);
        assert!((a.x - back.x).abs() < 1e-9, "{} {}", a.x, back.x);
        assert!((a.v - back.v).abs() < 1e-7, "{} {}", a.v, back.v);
        assert!((a.i - back.i).abs() < 1e-7, "{} {}", a.i, back.i);
        // And the state did move: the comparison is not trivial.
        assert!((a.x - s_si.x).abs() > 1e-5 && (a.v - s_si.v).abs() > 1e-3);
    }

    #[test]
    fn mass_rests_until_pull_exceeds_weight_then_lifts() {
        let rig = rig();
        let m = Magnet::from_rig(&rig);
        let limits = Limits {
            rest_gap: 0.012,
            min_gap: 0.0002,
        };
        let mut p = Plant::at_rest(m, limits);
        // Below the lift-off current the mass stays on the support.
        for _ in 0..1000 {
            p.step(1e-5, 10.0, 0.0);
        }
        assert_eq!(p.state.x, 0.012);
        assert_eq!(p.state.v, 0.0);
        assert!(p.state.i > 0.0);
        // Full voltage for long enough: it lifts and ends stuck at the face.
        for _ in 0..200_000 {
            p.step(1e-5, 60.0, 0.0);
        }
        assert_eq!(p.state.x, 0.0002);
        assert_eq!(p.state.v, 0.0);
        // Voltage off: the current decays (L/R is about 1 s at the face) and
        // the mass falls back to the support.
        for _ in 0..1_000_000 {
            p.step(1e-5, 0.0, 0.0);
        }
        assert_eq!(p.state.x, 0.012);
        assert!(p.state.i >= 0.0 && p.state.i < 1e-3);
    }

    #[test]
    fn lift_off_matches_eq_24_at_the_upper_limit() {
        let rig = rig();
        let m = Magnet::from_rig(&rig);
        let d = Design::from_rig(&rig);
        let limits = Limits {
            rest_gap: 0.012,
            min_gap: 0.0002,
        };
        let mut p = Plant::at_rest(m, limits);
        let h = 1e-6;
        let mut t = 0.0;
        while p.state.x >= limits.rest_gap && t < 1.0 {
            p.step(h, 60.0, 0.0);
            t += h;
        }
        let want = d.lift_off_time0(2.0, 60.0 / d.base.e0).unwrap() * d.base.t0;
        assert!((t - want).abs() < 1e-4, "{t} vs {want}");
    }
}
