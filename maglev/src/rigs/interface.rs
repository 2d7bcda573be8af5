//! What a controller of a rig reads and writes: the rig's controller
//! interface (as ros2_control's state and command interfaces). Each rig
//! declares it in its own folder ([`RigInterface`]); `supervisor rig show`
//! prints it and the controller files and external controllers are held
//! to it.

use crate::lti::{LtiError, StateSpace};
use nalgebra::DMatrix;
use serde::Serialize;
use std::fmt::Write as _;

/// One signal of the interface: a field of the rig's measurement or
/// command sample, recorded as the column of the same name.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Signal {
    /// The recording's column (and the sample's value) it is.
    pub name: &'static str,
    pub unit: &'static str,
    /// What it is, in words.
    pub what: &'static str,
    /// The range it can take, in `unit`: a sensor's full scale, an
    /// amplifier's output.
    pub min: f64,
    pub max: f64,
    /// Its value at the operating point.
    pub operating: f64,
}

/// A rig's controller interface.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControllerInterface {
    pub rig: String,
    pub kind: &'static str,
    /// The rate the controller runs at, Hz (the suspension's may be a
    /// fraction of its sensors' rate; the others step every measurement).
    pub rate_hz: f64,
    /// What the operating point is, in words.
    pub operating_point: String,
    /// What the controller reads, in the order of the measurement sample.
    pub measurements: Vec<Signal>,
    /// What it writes, in the order of the command sample.
    pub commands: Vec<Signal>,
    /// The reference it gets with each measurement (the drive's), if the
    /// rig takes one.
    pub reference: Option<Signal>,
    /// The plant a controller closes the loop around, linearised at the
    /// operating point.
    pub plant: LinearPlant,
    /// Other conditions the rig runs in (a spin profile's other spins),
    /// each with its linearised plant: a controller file's loop is checked
    /// with these too.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub also_checked_at: Vec<LinearPlant>,
}

/// A rig's plant linearised at its operating point, in the interface's
/// signals and units: `dx/dt = A x + B u`, `y = C x`, where `u` are the
/// commands and `y` the measurements, in their order, both as deviations
/// from their operating values. A controller file's closed loop is checked
/// with it, and a controller designed from it (python-control's `ss`,
/// `lqr`) sees the same numbers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinearPlant {
    /// The states, as `name (unit)`.
    pub states: Vec<&'static str>,
    pub a: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
    pub c: Vec<Vec<f64>>,
    /// What the model leaves out of the rig, in words.
    pub leaves_out: &'static str,
    /// The condition it is linearised at, where the operating point leaves
    /// one open ("at 3000 rpm"), in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub condition: Option<String>,
}

impl LinearPlant {
    /// From row-major matrices of a strictly proper model.
    pub fn new(
        states: Vec<&'static str>,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
        leaves_out: &'static str,
    ) -> LinearPlant {
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
            (0..m.nrows())
                .map(|r| (0..m.ncols()).map(|c| m[(r, c)]).collect())
                .collect()
        };
        LinearPlant {
            states,
            a: rows(a),
            b: rows(b),
            c: rows(c),
            leaves_out,
            condition: None,
        }
    }

    /// The same plant, named by the condition it holds at.
    pub fn at(self, condition: String) -> LinearPlant {
        LinearPlant {
            condition: Some(condition),
            ..self
        }
    }

    /// The model as a continuous state space (D = 0).
    pub fn state_space(&self) -> Result<StateSpace, LtiError> {
        let n = self.states.len();
        let matrix = |rows: &[Vec<f64>], r: usize, c: usize| {
            DMatrix::from_fn(r, c, |i, j| {
                rows.get(i)
                    .and_then(|x| x.get(j))
                    .copied()
                    .unwrap_or(f64::NAN)
            })
        };
        let m = self.b.first().map_or(0, Vec::len);
        let p = self.c.len();
        StateSpace::new(
            matrix(&self.a, n, n),
            matrix(&self.b, n, m),
            matrix(&self.c, p, n),
            DMatrix::zeros(p, m),
        )
    }
}

/// A rig's controller interface, from its rig file.
pub trait RigInterface {
    fn controller_interface(&self) -> ControllerInterface;
}

impl ControllerInterface {
    /// The interface as `supervisor rig show` prints it.
    pub fn text(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(
            t,
            "rig {} ({}): the controller runs at {} Hz",
            self.rig, self.kind, self.rate_hz
        );
        let _ = writeln!(t, "operating point: {}", self.operating_point);
        let mut table = |title: &str, signals: &[Signal]| {
            let _ = writeln!(t, "{title}");
            for s in signals {
                let _ = writeln!(
                    t,
                    "  {:<18} {:<5} {:>12} .. {:<12} at {:<12} {}",
                    s.name,
                    s.unit,
                    short(s.min),
                    short(s.max),
                    short(s.operating),
                    s.what
                );
            }
        };
        table("reads (measurement):", &self.measurements);
        table("writes (command):", &self.commands);
        match &self.reference {
            Some(r) => table(
                "reference (with each measurement):",
                std::slice::from_ref(r),
            ),
            None => table("reference: none", &[]),
        }
        let p = &self.plant;
        let _ = writeln!(
            t,
            "plant, linearised at the operating point (dx/dt = A x + B u, y = C x, in deviations; \
             it leaves out {}):",
            p.leaves_out
        );
        let _ = writeln!(t, "  states: {}", p.states.join(", "));
        for (name, m) in [("A", &p.a), ("B", &p.b), ("C", &p.c)] {
            for (i, row) in m.iter().enumerate() {
                let cells: Vec<String> = row.iter().map(|v| format!("{:>12}", short(*v))).collect();
                let label = if i == 0 { name } else { "" };
                let _ = writeln!(t, "  {label:<2}[{} ]", cells.join(""));
            }
        }
        if !self.also_checked_at.is_empty() {
            let at: Vec<&str> = self
                .also_checked_at
                .iter()
                .filter_map(|p| p.condition.as_deref())
                .collect();
            let _ = writeln!(
                t,
                "a controller file's loop is also checked with the plant {} (`--json` has them)",
                at.join(", ")
            );
        }
        t
    }
}

/// Six significant digits, in the shortest form that reads back to them.
fn short(v: f64) -> String {
    let rounded: f64 = format!("{v:.5e}").parse().unwrap_or(v);
    if rounded == 0.0 || !rounded.is_finite() || (1e-3..1e6).contains(&rounded.abs()) {
        format!("{rounded}")
    } else {
        format!("{rounded:e}")
    }
}
