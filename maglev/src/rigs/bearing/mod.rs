//! Rig 3: the horizontal-shaft magnetic bearing (seed 002), its linear
//! 12-state model as a function of spin and its nonlinear simulation.
//!
//! Conventions, shared by the linear model, the simulation and the
//! controllers (the thesis's, chapter 3 and appendix A):
//!
//! - Four control axes, in this order: left vertical (magnet l1 above, l2
//!   below), right vertical (r1/r2), left horizontal (l3 on the +Y side,
//!   l4 opposite), right horizontal (r3/r4). Magnets 1 and 3 are the
//!   axis's *primary* magnets.
//! - The output of axis `a` is `g'_a`, the deviation of its primary
//!   magnet's gap from the steady gap W, in metres: a positive vertical
//!   deviation means the rotor has moved down, a positive horizontal one
//!   that it has moved away from magnet 3.
//! - The input of axis `a` is `e'_a`, volts added to the primary coil's
//!   steady voltage and taken from the opposite coil's (eq. A.17).
//! - Controllers close the loop with positive feedback, `u = K y`.
//!
//! `lm = 0` and the motor's unbalanced pull `α = 0`, as Table 3.2 implies;
//! small tilt angles (within the retainer bearings' play the rotor tilts by
//! at most 2 clearance / (ll + lr) ≈ 2 mrad).

pub mod closed_loop;
pub mod controller_file;
pub mod design;
mod design_report;
pub mod hadamard;
pub mod linear;
pub mod runtime;
mod samples;
pub mod sim;
pub mod tools;
pub mod touchdown;

pub use closed_loop::{
    run_closed_loop, ClosedLoopTrace, ControllerError, ControllerRunner, DiscreteController, Timing,
};
pub use design::{k_lsdp, sampled_closed_loop, SampledLoop};
pub use hadamard::{
    bearing_hadamard_weight, disturbance_peaks, disturbance_response, hadamard_design,
    hadamard_design_on, hadamard_design_with, DisturbancePeaks, DisturbanceResponse,
    HadamardDesign, HadamardOptions, DISTURBANCE_DURATION_S, DISTURBANCE_STEP_S,
};
pub use linear::{
    gyroscopic_block, horizontal_block, linear_model, vertical_block, LinearModel, INPUT_NAMES,
    OUTPUT_NAMES, STATE_NAMES,
};
pub use samples::{BearingCommand, BearingMeasurement, BearingState};
pub use sim::{BearingSim, EndForces};

use crate::rig::{check_bound, Bound, RigError};
use crate::rigs::design_check::{check_finite, Figure};
use serde::{Deserialize, Serialize};

/// The built-in rig's name, for `--rig bearing`.
pub const BUILT_IN_NAME: &str = "bearing";

/// The built-in rig file (Table 3.1 with `Jy` corrected).
pub const BUILT_IN_TEXT: &str = include_str!("../../../../rigs/bearing.toml");

/// The thesis's disturbance test (Figs. 5.1-5.8): its left-end step, N,
/// where the built-in rig has a load K_LSDP rides out.
pub const THESIS_STEP_N: f64 = 100.0;

/// The built-in rig with the thesis's step, as `supervisor run --rig
/// bearing --set disturbance.0.down_n=100` runs it.
pub fn thesis_rig_text() -> String {
    let text = BUILT_IN_TEXT.replace("down_n = 30.0", &format!("down_n = {THESIS_STEP_N:.1}"));
    debug_assert_ne!(text, BUILT_IN_TEXT, "the built-in rig's step is 30 N");
    text
}

/// The eight coils, in the order of every `[f64; 8]` of this module: the
/// primary magnet of each axis, then the opposite magnet of each axis.
pub const COIL_NAMES: [&str; 8] = ["l1", "r1", "l3", "r3", "l2", "r2", "l4", "r4"];

/// rev/min to rad/s.
pub fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * std::f64::consts::PI / 30.0
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BearingRig {
    pub rig: RigHeader,
    pub rotor: RotorSection,
    pub magnets: MagnetsSection,
    pub amplifier: AmplifierSection,
    pub touchdown: TouchdownSection,
    pub spin: SpinSection,
    pub simulation: SimulationSection,
    /// Optional: step forces at the bearing ends.
    #[serde(default)]
    pub disturbance: Vec<DisturbanceStep>,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RigHeader {
    pub name: String,
    pub kind: BearingKind,
}

/// Only one kind: the field is there so that a rig file says what it is.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BearingKind {
    Bearing,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RotorSection {
    pub mass_kg: f64,
    /// Jx, about the spin axis.
    pub polar_inertia_kg_m2: f64,
    /// Jy (= Jz), about a transverse axis through the centre of mass.
    pub transverse_inertia_kg_m2: f64,
    /// ll: centre of mass to the left magnets' plane.
    pub left_distance_m: f64,
    /// lr: centre of mass to the right magnets' plane.
    pub right_distance_m: f64,
    pub gravity_m_s2: f64,
}

/// Steady forces and currents are `[left, right]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MagnetsSection {
    pub nominal_gap_m: f64,
    pub resistance_ohm: f64,
    pub inductance_h: f64,
    pub upper_force_n: [f64; 2],
    pub upper_current_a: [f64; 2],
    pub lower_force_n: [f64; 2],
    pub lower_current_a: [f64; 2],
    /// Both magnets of a horizontal pair: equal, since nothing loads them.
    pub side_force_n: [f64; 2],
    pub side_current_a: [f64; 2],
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AmplifierSection {
    /// Each coil's terminal voltage is limited to ±supply_v.
    pub supply_v: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TouchdownSection {
    /// Largest gap deviation of any axis, either way.
    pub clearance_m: f64,
    /// The largest load pressing an axis onto its stop that the controller
    /// lifts and holds, N: the touch-down guard gives a lift up above it
    /// before that axis leaves its stop (`touchdown::TouchdownGuard`).
    /// Optional, [`DEFAULT_LIFT_LIMIT_N`] when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lift_limit_n: Option<f64>,
}

/// What `K_LSDP` lifts from the stops and holds on the built-in rig:
/// 60 N at the left end (a 70 N load defeats its lift), measured by
/// `maglev/tests/touchdown.rs`.
pub const DEFAULT_LIFT_LIMIT_N: f64 = 65.0;

impl TouchdownSection {
    pub fn lift_limit(&self) -> f64 {
        self.lift_limit_n.unwrap_or(DEFAULT_LIFT_LIMIT_N)
    }
}

/// Exactly one of `rpm` and `profile`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpinSection {
    #[serde(default)]
    pub rpm: Option<f64>,
    /// `(time s, rpm)` points, times increasing; linear in between, held
    /// before the first and after the last.
    #[serde(default)]
    pub profile: Option<Vec<[f64; 2]>>,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimulationSection {
    pub control_rate_hz: f64,
    pub internal_step_s: f64,
    /// Optional, default `nonlinear`.
    #[serde(default)]
    pub magnets: MagnetModel,
}

/// The force law the simulation uses.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum MagnetModel {
    /// `f = k (i/g)²`: the physics.
    #[default]
    Nonlinear,
    /// `f = F (1 + 2 i'/I − 2 g'/W)` per magnet (eq. A.23), and coil
    /// currents free to reverse: the thesis's own (linear) simulations.
    /// With it the simulation reproduces the linear model exactly while
    /// the voltages stay within the supply and the rotor off the stops.
    Linearised,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum End {
    Left,
    Right,
}

/// A step of force at one bearing end, active from `at_s` until `until_s`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceStep {
    pub end: End,
    /// Downward, N.
    pub down_n: f64,
    /// Towards magnet 3 (+Y), N.
    pub lateral_n: f64,
    pub at_s: f64,
    #[serde(default)]
    pub until_s: Option<f64>,
}

impl DisturbanceStep {
    /// The force this step applies at time `t`: `(end, down, lateral)`.
    pub fn at(&self, t: f64) -> (End, f64, f64) {
        let active = t >= self.at_s && self.until_s.is_none_or(|u| t < u);
        if active {
            (self.end, self.down_n, self.lateral_n)
        } else {
            (self.end, 0.0, 0.0)
        }
    }
}

/// Physical values of the rotor and magnets, SI, in the module's coil
/// order ([`COIL_NAMES`]): what the linear model and the simulation use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BearingParams {
    pub mass: f64,
    pub jx: f64,
    pub jy: f64,
    pub ll: f64,
    pub lr: f64,
    pub gravity: f64,
    /// Steady gap W.
    pub gap: f64,
    pub resistance: f64,
    pub inductance: f64,
    /// Steady force of each coil's magnet, N.
    pub force: [f64; 8],
    /// Steady current of each coil, A.
    pub current: [f64; 8],
}

impl BearingParams {
    pub fn from_rig(rig: &BearingRig) -> BearingParams {
        let r = &rig.rotor;
        let m = &rig.magnets;
        let (u, lo, s) = (m.upper_force_n, m.lower_force_n, m.side_force_n);
        let (iu, il, is) = (m.upper_current_a, m.lower_current_a, m.side_current_a);
        BearingParams {
            mass: r.mass_kg,
            jx: r.polar_inertia_kg_m2,
            jy: r.transverse_inertia_kg_m2,
            ll: r.left_distance_m,
            lr: r.right_distance_m,
            gravity: r.gravity_m_s2,
            gap: m.nominal_gap_m,
            resistance: m.resistance_ohm,
            inductance: m.inductance_h,
            force: [u[0], u[1], s[0], s[1], lo[0], lo[1], s[0], s[1]],
            current: [iu[0], iu[1], is[0], is[1], il[0], il[1], is[0], is[1]],
        }
    }

    /// Negative stiffness of axis `a`, 2 (F_p + F_o) / W, N/m (eq. A.24's C2).
    pub fn position_stiffness(&self, a: usize) -> f64 {
        2.0 * (self.force[a] + self.force[a + 4]) / self.gap
    }

    /// Force per ampere of axis `a`, 2 (F_p/I_p + F_o/I_o), N/A (C3).
    pub fn current_gain(&self, a: usize) -> f64 {
        2.0 * (self.force[a] / self.current[a] + self.force[a + 4] / self.current[a + 4])
    }

    /// The rigid rotor's compliance in gap coordinates, the same for both
    /// planes: gap accelerations per force at the two ends' magnet planes,
    /// `[[1/m + ll²/Jy, 1/m − ll lr/Jy], [1/m − ll lr/Jy, 1/m + lr²/Jy]]`
    /// (−A2 of eq. 3.1). Zero off-diagonal when `Jy = m ll lr`.
    pub fn compliance(&self) -> [[f64; 2]; 2] {
        let (m, jy, ll, lr) = (self.mass, self.jy, self.ll, self.lr);
        let off = 1.0 / m - ll * lr / jy;
        [[1.0 / m + ll * ll / jy, off], [off, 1.0 / m + lr * lr / jy]]
    }

    /// Jx / (Jy (ll + lr)): the gyroscopic coupling per rad/s of spin (eq. 3.1's A3).
    pub fn gyro_coefficient(&self) -> f64 {
        self.jx / (self.jy * (self.ll + self.lr))
    }

    /// The largest steady coil voltage R I, V: what the supply must exceed.
    pub fn largest_steady_voltage(&self) -> f64 {
        self.resistance * self.current.iter().fold(0.0f64, |a, &b| a.max(b))
    }

    /// The weight's share at each end, `[left, right]`, N.
    pub fn weight_share(&self) -> [f64; 2] {
        let w = self.mass * self.gravity;
        let s = self.ll + self.lr;
        [w * self.lr / s, w * self.ll / s]
    }
}

impl BearingRig {
    /// Parses and checks rig-file text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<BearingRig, RigError> {
        let rig: BearingRig = toml::from_str(text).map_err(|e| RigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        rig.validate(origin)?;
        Ok(rig)
    }

    /// The built-in rig.
    pub fn built_in() -> Result<BearingRig, RigError> {
        BearingRig::parse(BUILT_IN_TEXT, &format!("built-in '{BUILT_IN_NAME}'"))
    }

    pub fn params(&self) -> BearingParams {
        BearingParams::from_rig(self)
    }

    pub fn control_period_s(&self) -> f64 {
        1.0 / self.simulation.control_rate_hz
    }

    /// RK4 steps per control period.
    pub fn steps_per_period(&self) -> u64 {
        (self.control_period_s() / self.simulation.internal_step_s).round() as u64
    }

    /// Spin at time `t`, rad/s.
    pub fn spin_rad_s_at(&self, t: f64) -> f64 {
        rpm_to_rad_s(spin_rpm_at(&self.spin, t))
    }

    /// Refuses non-physical values, naming the field and the reason.
    pub fn validate(&self, origin: &str) -> Result<(), RigError> {
        let r = &self.rotor;
        let m = &self.magnets;
        check_bound(
            origin,
            Bound::Positive,
            &[
                ("rotor.mass_kg", r.mass_kg),
                ("rotor.polar_inertia_kg_m2", r.polar_inertia_kg_m2),
                ("rotor.transverse_inertia_kg_m2", r.transverse_inertia_kg_m2),
                ("rotor.left_distance_m", r.left_distance_m),
                ("rotor.right_distance_m", r.right_distance_m),
                ("magnets.nominal_gap_m", m.nominal_gap_m),
                ("magnets.resistance_ohm", m.resistance_ohm),
                ("magnets.inductance_h", m.inductance_h),
                ("amplifier.supply_v", self.amplifier.supply_v),
                ("touchdown.clearance_m", self.touchdown.clearance_m),
                ("touchdown.lift_limit_n", self.touchdown.lift_limit()),
                (
                    "simulation.control_rate_hz",
                    self.simulation.control_rate_hz,
                ),
                (
                    "simulation.internal_step_s",
                    self.simulation.internal_step_s,
                ),
            ],
        )?;
        check_bound(
            origin,
            Bound::NonNegative,
            &[("rotor.gravity_m_s2", r.gravity_m_s2)],
        )?;
        self.check_biases(origin)?;
        self.check_geometry(origin)?;
        let p = self.params();
        self.check_figures(origin, &p)?;
        self.check_balance(origin, &p)?;
        self.check_simulation(origin, &p)?;
        self.check_spin(origin)?;
        self.check_disturbances(origin)
    }

    /// Every magnet's steady force and current: each carries a bias.
    fn check_biases(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let m = &self.magnets;
        let pairs: [(&'static str, [f64; 2]); 6] = [
            ("magnets.upper_force_n", m.upper_force_n),
            ("magnets.upper_current_a", m.upper_current_a),
            ("magnets.lower_force_n", m.lower_force_n),
            ("magnets.lower_current_a", m.lower_current_a),
            ("magnets.side_force_n", m.side_force_n),
            ("magnets.side_current_a", m.side_current_a),
        ];
        for (field, v) in pairs {
            for x in v {
                if !x.is_finite() || x <= 0.0 {
                    return Err(invalid(
                        field,
                        x,
                        "must be positive and finite ([left, right]): every magnet carries a bias",
                    ));
                }
            }
        }
        Ok(())
    }

    /// What no rigid body and no retainer bearing can be.
    fn check_geometry(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let (r, m) = (&self.rotor, &self.magnets);
        // Perpendicular-axis bound, true of every rigid body: Jx ≤ Jy + Jz = 2 Jy.
        if r.polar_inertia_kg_m2 > 2.0 * r.transverse_inertia_kg_m2 {
            return Err(invalid(
                "rotor.polar_inertia_kg_m2",
                r.polar_inertia_kg_m2,
                "must not exceed twice rotor.transverse_inertia_kg_m2 (no rigid body has Jx > 2 Jy)",
            ));
        }
        if self.touchdown.clearance_m >= m.nominal_gap_m {
            return Err(invalid(
                "touchdown.clearance_m",
                self.touchdown.clearance_m,
                &format!(
                    "must be below magnets.nominal_gap_m = {} m, so that the rotor never reaches a pole face",
                    m.nominal_gap_m
                ),
            ));
        }
        Ok(())
    }

    /// The operating point, an equilibrium of the weight the supply can hold.
    fn check_balance(&self, origin: &str, p: &BearingParams) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        // The operating point must be an equilibrium of the weight; the
        // trim force that makes it exact is kept small.
        let share = p.weight_share();
        for (end, &share_end) in share.iter().enumerate() {
            let carried = p.force[end] - p.force[end + 4];
            let miss = carried - share_end;
            if miss.abs() > 0.02 * share_end.max(1.0) {
                return Err(invalid(
                    "magnets.upper_force_n",
                    p.force[end],
                    &format!(
                        "leaves {:.2} N unbalanced at the {} end: upper − lower steady force \
                         ({carried:.2} N) must carry the weight's share there \
                         ({:.2} N = m g lr/(ll + lr) or m g ll/(ll + lr)) within 2 %",
                        miss,
                        if end == 0 { "left" } else { "right" },
                        share_end
                    ),
                ));
            }
        }
        if self.amplifier.supply_v <= p.largest_steady_voltage() {
            return Err(invalid(
                "amplifier.supply_v",
                self.amplifier.supply_v,
                "must exceed the largest steady coil voltage R I, or the bias cannot be held",
            ));
        }
        Ok(())
    }

    /// The plant's steps: a whole number per control period, fine enough for its fastest rate.
    fn check_simulation(&self, origin: &str, p: &BearingParams) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let sim = &self.simulation;
        let period = 1.0 / sim.control_rate_hz;
        if sim.internal_step_s > period / 2.0 {
            return Err(invalid(
                "simulation.internal_step_s",
                sim.internal_step_s,
                "must be at most half a control period (1 / simulation.control_rate_hz)",
            ));
        }
        let steps = period / sim.internal_step_s;
        if (steps - steps.round()).abs() > 1e-6 * steps {
            return Err(invalid(
                "simulation.internal_step_s",
                sim.internal_step_s,
                "must divide the control period into a whole number of steps",
            ));
        }
        // RK4 on the fastest open-loop pole (about 250 rad/s) and on the
        // coils (R/L) stays accurate below a step of 0.1 / rate.
        let fastest = (p.position_stiffness(0).max(p.position_stiffness(2))
            * (p.compliance()[0][0].max(p.compliance()[1][1])))
        .sqrt()
        .max(p.resistance / p.inductance);
        if sim.internal_step_s * fastest > 0.1 {
            return Err(invalid(
                "simulation.internal_step_s",
                sim.internal_step_s,
                &format!(
                    "is too coarse for this rig: keep it below {:.3e} s (0.1 / its fastest rate {fastest:.1} 1/s)",
                    0.1 / fastest
                ),
            ));
        }
        Ok(())
    }

    /// Exactly one of a constant spin and a profile, with finite values.
    fn check_spin(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        match (&self.spin.rpm, &self.spin.profile) {
            (Some(_), Some(_)) | (None, None) => {
                return Err(RigError::Invalid {
                    origin: origin.to_string(),
                    field: "spin",
                    value: if self.spin.rpm.is_some() {
                        "both rpm and profile".to_string()
                    } else {
                        "neither rpm nor profile".to_string()
                    },
                    why: "must give exactly one of spin.rpm (constant) and spin.profile \
                          ([[t_s, rpm], ...])"
                        .to_string(),
                })
            }
            (Some(rpm), None) => {
                if !rpm.is_finite() {
                    return Err(invalid("spin.rpm", *rpm, "must be finite"));
                }
            }
            (None, Some(profile)) => {
                if profile.is_empty() {
                    return Err(invalid(
                        "spin.profile",
                        0.0,
                        "must have at least one [t_s, rpm] point",
                    ));
                }
                let mut last_t = f64::NEG_INFINITY;
                for &[t, rpm] in profile {
                    if !t.is_finite() || t < 0.0 || t <= last_t {
                        return Err(invalid(
                            "spin.profile",
                            t,
                            "times must be finite, zero or more and strictly increasing",
                        ));
                    }
                    if !rpm.is_finite() {
                        return Err(invalid("spin.profile", rpm, "rpm values must be finite"));
                    }
                    last_t = t;
                }
            }
        }
        Ok(())
    }

    /// Each disturbance: finite forces, and a finite window in time.
    fn check_disturbances(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        for d in &self.disturbance {
            for (field, v) in [
                ("disturbance.down_n", d.down_n),
                ("disturbance.lateral_n", d.lateral_n),
            ] {
                if !v.is_finite() {
                    return Err(invalid(field, v, "must be finite"));
                }
            }
            if !d.at_s.is_finite() || d.at_s < 0.0 {
                return Err(invalid(
                    "disturbance.at_s",
                    d.at_s,
                    "must be a finite time, zero or more",
                ));
            }
            if let Some(u) = d.until_s {
                if !u.is_finite() || u <= d.at_s {
                    return Err(invalid(
                        "disturbance.until_s",
                        u,
                        "must be finite and after disturbance.at_s",
                    ));
                }
            }
        }
        Ok(())
    }
}

impl BearingRig {
    /// Refuses a rig whose derived figures are not finite: the weight's
    /// shares, the coils' steady voltages, each axis's linearised
    /// stiffness and current gain, the rotor's compliance and gyroscopic
    /// coupling (the linear model's entries, so its poles).
    fn check_figures(&self, origin: &str, p: &BearingParams) -> Result<(), RigError> {
        let [share_l, share_r] = p.weight_share();
        let [[g11, g12], [_, g22]] = p.compliance();
        let figure = |name, value| Figure { name, value };
        let largest = |f: &dyn Fn(usize) -> f64| (0..4).map(f).fold(0.0f64, |a, b| a.max(b.abs()));
        check_finite(
            origin,
            &[
                figure("the weight's share at the left end (N)", share_l),
                figure("the weight's share at the right end (N)", share_r),
                figure(
                    "the largest steady coil voltage R I (V)",
                    p.largest_steady_voltage(),
                ),
                figure(
                    "the largest position stiffness 2 (F_p + F_o) / W (N/m)",
                    largest(&|a| p.position_stiffness(a)),
                ),
                figure(
                    "the largest current gain 2 (F_p/I_p + F_o/I_o) (N/A)",
                    largest(&|a| p.current_gain(a)),
                ),
                figure("the compliance 1/m + ll^2/Jy (1/kg)", g11),
                figure("the compliance 1/m - ll lr/Jy (1/kg)", g12),
                figure("the compliance 1/m + lr^2/Jy (1/kg)", g22),
                figure(
                    "the gyroscopic coupling Jx / (Jy (ll + lr)) (1/m)",
                    p.gyro_coefficient(),
                ),
                figure("R/L (the coils' pole, 1/s)", p.resistance / p.inductance),
            ],
        )
    }
}

/// The spin at time `t`, rpm: constant, or the profile interpolated.
pub fn spin_rpm_at(spin: &SpinSection, t: f64) -> f64 {
    if let Some(rpm) = spin.rpm {
        return rpm;
    }
    let Some(profile) = spin.profile.as_deref() else {
        return 0.0;
    };
    profile_at(profile, t)
}

/// Piecewise-linear interpolation of `[t, value]` points, held outside.
/// Allocation-free: it runs in every RK4 stage.
pub(crate) fn profile_at(profile: &[[f64; 2]], t: f64) -> f64 {
    let (Some(first), Some(last)) = (profile.first(), profile.last()) else {
        return 0.0;
    };
    if t <= first[0] {
        return first[1];
    }
    if t >= last[0] {
        return last[1];
    }
    for w in profile.windows(2) {
        let ([t0, v0], [t1, v1]) = (w[0], w[1]);
        if t < t1 {
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0);
        }
    }
    last[1]
}
