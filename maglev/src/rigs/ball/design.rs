//! The tutorial's design: state feedback `u = -K x + N̄ r` placed at the
//! rig file's poles, an observer of the gap placed at its own, both for
//! the model linearised at the operating point. The stack runs it at the
//! tick: the plant discretised by ZOH and each pole `s` mapped to
//! `z = e^{sT}`, the observer in predictor form (the voltage that acts
//! during a tick is the one answering the previous sample).

use super::BallRig;
use crate::lti::linalg::C64;
use crate::lti::{acker, acker_observer, c2d_zoh, LtiError, StateSpace};
use crate::rigs::{DesignReport, RigDesign};
use nalgebra::{DMatrix, Matrix3, RowVector3, Vector3};
use serde_json::json;

/// Refuses poles that are not three, not finite, not in the left half
/// plane, or complex without their conjugate.
pub fn check_poles(poles: &[[f64; 2]]) -> Result<(), String> {
    if poles.len() != 3 {
        return Err(
            "must list three poles, one per state (gap, velocity, current), as [re, im]".into(),
        );
    }
    if poles.iter().flatten().any(|v| !v.is_finite()) {
        return Err("must be finite numbers".into());
    }
    if poles.iter().any(|p| p[0] >= 0.0) {
        return Err("must all have a negative real part (a stable loop)".into());
    }
    crate::lti::place::characteristic(&complex(poles))
        .map(|_| ())
        .map_err(|_| "must be real or in complex-conjugate pairs".into())
}

fn complex(poles: &[[f64; 2]]) -> Vec<C64> {
    poles.iter().map(|p| C64::new(p[0], p[1])).collect()
}

/// The design in continuous time (the tutorial's) and at the tick (what
/// control-proc runs).
#[derive(Debug, Clone, PartialEq)]
pub struct BallDesign {
    pub h0: f64,
    pub i0: f64,
    pub v0: f64,
    pub a: Matrix3<f64>,
    pub b: Vector3<f64>,
    pub k: RowVector3<f64>,
    pub nbar: f64,
    pub l: Vector3<f64>,
    pub tick_s: f64,
    pub ad: Matrix3<f64>,
    pub bd: Vector3<f64>,
    pub kd: RowVector3<f64>,
    pub nbar_d: f64,
    pub ld: Vector3<f64>,
}

impl BallDesign {
    pub fn of(rig: &BallRig) -> Result<BallDesign, LtiError> {
        let p = rig.params();
        let (a, b, c) = p.linear();
        let poles = complex(&rig.controller.state_poles);
        let observer = complex(&rig.controller.observer_poles);
        let k = acker(&a, &b, &poles)?;
        let l = acker_observer(&a, &c, &observer)?;
        let zero = || DMatrix::zeros(1, 1);
        // N̄ = 1 / G_cl(0): unit gain from r to h.
        let closed = StateSpace::new(&a - &b * &k, b.clone(), c.clone(), zero())?;
        let nbar = 1.0 / closed.dc_gain()?[(0, 0)];
        let tick = rig.tick_s();
        let sys = StateSpace::new(a.clone(), b.clone(), c.clone(), zero())?;
        let (ad, bd, _, _) = c2d_zoh(&sys, tick)?.into_parts();
        let map = |ps: &[C64]| -> Vec<C64> { ps.iter().map(|s| (s * tick).exp()).collect() };
        let kd = acker(&ad, &bd, &map(&poles))?;
        let ld = acker_observer(&ad, &c, &map(&observer))?;
        let closed_d =
            StateSpace::new_discrete(&ad - &bd * &kd, bd.clone(), c.clone(), zero(), tick)?;
        let nbar_d = 1.0 / closed_d.dc_gain()?[(0, 0)];
        let m3 = |m: &DMatrix<f64>| Matrix3::from_iterator(m.iter().copied());
        let v3 = |m: &[f64]| Vector3::from_iterator(m.iter().copied());
        let r3 = |m: &nalgebra::RowDVector<f64>| RowVector3::from_iterator(m.iter().copied());
        let d = BallDesign {
            h0: p.h0,
            i0: p.equilibrium_current(),
            v0: p.equilibrium_voltage(),
            a: m3(&a),
            b: v3(b.as_slice()),
            k: r3(&k),
            nbar,
            l: v3(l.as_slice()),
            tick_s: tick,
            ad: m3(&ad),
            bd: v3(bd.as_slice()),
            kd: r3(&kd),
            nbar_d,
            ld: v3(ld.as_slice()),
        };
        let figures =
            d.k.iter()
                .chain(d.kd.iter())
                .chain(d.l.iter())
                .chain(d.ld.iter())
                .chain([&d.nbar, &d.nbar_d]);
        if figures.into_iter().any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite {
                what: "the ball's gains".into(),
            });
        }
        Ok(d)
    }

    /// The closed loop's poles in continuous time: `A - B K` and the
    /// observer's `A - L C`.
    pub fn closed_loop_poles(&self) -> (Vec<C64>, Vec<C64>) {
        let c = RowVector3::new(1.0, 0.0, 0.0);
        let feedback = (self.a - self.b * self.k).complex_eigenvalues();
        let observer = (self.a - self.l * c).complex_eigenvalues();
        (
            feedback.iter().copied().collect(),
            observer.iter().copied().collect(),
        )
    }
}

/// `[law] name` of the tutorial's observer-based state feedback in a
/// controller file: its poles, designed as the built-in controller is.
pub const OBSERVER_FEEDBACK: &str = "observer-state-feedback";

/// A controller file's `[law]` for [`OBSERVER_FEEDBACK`]: poles as
/// `[re, im]`, rad/s.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolesLaw {
    pub state_poles: Vec<[f64; 2]>,
    pub observer_poles: Vec<[f64; 2]>,
}

/// The design for `rig`'s poles, refused (naming `origin`) when the poles
/// are not a stable conjugate set of three.
pub fn checked_design(rig: &BallRig, origin: &str) -> anyhow::Result<BallDesign> {
    for (field, poles) in [
        ("law.state_poles", &rig.controller.state_poles),
        ("law.observer_poles", &rig.controller.observer_poles),
    ] {
        check_poles(poles)
            .map_err(|why| anyhow::anyhow!("controller file {origin}: {field} {why}"))?;
    }
    Ok(BallDesign::of(rig)?)
}

impl RigDesign for BallRig {
    type DesignOptions = crate::rigs::NoOptions;

    /// The rig file's poles as a `[law]` file: runs as the built-in
    /// controller does.
    fn controller_file(&self) -> anyhow::Result<Option<String>> {
        use crate::rigs::controller_file::{self as cf, Body, ControllerFile, Provenance, RigRef};
        let poles = |p: &[[f64; 2]]| {
            toml::Value::Array(
                p.iter()
                    .map(|[re, im]| {
                        toml::Value::Array(vec![toml::Value::Float(*re), toml::Value::Float(*im)])
                    })
                    .collect(),
            )
        };
        let mut table = toml::Table::new();
        table.insert("name".into(), toml::Value::String(OBSERVER_FEEDBACK.into()));
        table.insert("state_poles".into(), poles(&self.controller.state_poles));
        table.insert(
            "observer_poles".into(),
            poles(&self.controller.observer_poles),
        );
        let file = ControllerFile {
            rig: RigRef {
                kind: crate::rig::RigKind::Ball.as_str().to_string(),
                name: Some(self.rig.name.clone()),
                control_rate_hz: 1.0 / self.tick_s(),
            },
            provenance: Provenance {
                method: Some(
                    "observer-based state feedback by pole placement (Ackermann), as the \
                     Control Tutorials for MATLAB and Simulink design it; poles [re, im] rad/s, \
                     mapped to the tick by z = e^{sT}"
                        .to_string(),
                ),
                created_by: Some(cf::created_by()),
                design: Default::default(),
            },
            body: Body::Law {
                name: OBSERVER_FEEDBACK.to_string(),
                table,
            },
        };
        let header = "The ball's observer-based state feedback (rig 4) for maglev, as `supervisor design\n\
                      --rig ball --out FILE` writes it: run it with `supervisor run --controller FILE`.";
        Ok(Some(file.to_toml(header)))
    }

    fn design_report(&self) -> anyhow::Result<DesignReport> {
        let d = BallDesign::of(self)?;
        let (a, b, c) = self.params().linear();
        let open = StateSpace::new(a, b, c, DMatrix::zeros(1, 1))?.poles()?;
        let mut open: Vec<f64> = open.iter().map(|p| p.re).collect();
        open.sort_by(f64::total_cmp);
        let json = json!({
            "rig": self.rig.name,
            "kind": "ball",
            "i0_a": d.i0,
            "v0_v": d.v0,
            "a": (0..3).map(|i| [d.a[(i, 0)], d.a[(i, 1)], d.a[(i, 2)]]).collect::<Vec<_>>(),
            "b": d.b.as_slice(),
            "open_loop_poles": open,
            "state_poles": self.controller.state_poles,
            "observer_poles": self.controller.observer_poles,
            "K": d.k.as_slice(),
            "Nbar": d.nbar,
            "L": d.l.as_slice(),
            "tick_s": d.tick_s,
            "Kd": d.kd.as_slice(),
            "Nbar_d": d.nbar_d,
            "Ld": d.ld.as_slice(),
        });
        let text = format!(
            "rig {name}: state-space design (Control Tutorials for MATLAB and Simulink)\n\
             operating point        h0 = {h0:.4} m   i0 = {i0:.4} A   V0 = {v0:.4} V\n\
             linear model           A21 = {a21:.2} 1/s^2   A23 = {a23:.4} m/(s^2 A)   A33 = {a33:.1} 1/s   B3 = {b3:.1} A/(V s)\n\
             open-loop poles        {o0:.4}  {o1:.4}  {o2:.4} 1/s\n\
             state feedback         K = [{k0:.4}  {k1:.4}  {k2:.4}]   Nbar = {nbar:.4}\n\
             observer               L = [{l0:.4}  {l1:.4}  {l2:.4}]\n\
             at the tick ({hz:.0} Hz)   Kd = [{kd0:.4}  {kd1:.4}  {kd2:.4}]   Nbar_d = {nbd:.4}   Ld = [{ld0:.6}  {ld1:.4}  {ld2:.4}]\n",
            name = self.rig.name,
            h0 = d.h0,
            i0 = d.i0,
            v0 = d.v0,
            a21 = d.a[(1, 0)],
            a23 = d.a[(1, 2)],
            a33 = d.a[(2, 2)],
            b3 = d.b[2],
            o0 = open[0],
            o1 = open[1],
            o2 = open[2],
            k0 = d.k[0],
            k1 = d.k[1],
            k2 = d.k[2],
            nbar = d.nbar,
            l0 = d.l[0],
            l1 = d.l[1],
            l2 = d.l[2],
            hz = 1.0 / d.tick_s,
            kd0 = d.kd[0],
            kd1 = d.kd[1],
            kd2 = d.kd[2],
            nbd = d.nbar_d,
            ld0 = d.ld[0],
            ld1 = d.ld[1],
            ld2 = d.ld[2],
        );
        Ok(DesignReport { json, text })
    }
}

/// No auto-tuning: `supervisor tune` refuses this kind.
impl crate::rigs::tuning::RigTuning for BallRig {
    type TuneOptions = crate::rigs::NoOptions;
    type Tuner = crate::rigs::tuning::NoTuner;
}
