//! Any discrete linear controller in closed loop with [`BearingSim`], in
//! lock-step at the control rate: what a designed controller (e.g. the
//! loop-shaping `K_LSDP`) is checked with before `control-proc` runs it.
//!
//! The controller is `x[k+1] = Ac x[k] + Bc y[k]`, `u[k] = Cc x[k] + Dc y[k]`,
//! already discretised at the control rate, with the thesis's positive
//! feedback: `u` (coil voltage deviations, V) `= K y` (gap deviations, m).

use super::sim::BearingSim;
use crate::lti::sampled::Runner;
use nalgebra::{DMatrix, DVector};
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControllerError {
    #[error(
        "controller matrix {matrix} is {rows}x{cols}, expected {expected}: a bearing controller \
         takes the 4 gaps and gives the 4 coil voltages (Ac n×n, Bc n×4, Cc 4×n, Dc 4×4)"
    )]
    Shape {
        matrix: &'static str,
        rows: usize,
        cols: usize,
        expected: String,
    },
    #[error(
        "controller matrix {matrix} has a non-finite entry {value} at ({row}, {col}): \
         recompute or re-export the controller"
    )]
    NotFinite {
        matrix: &'static str,
        row: usize,
        col: usize,
        value: f64,
    },
}

/// A checked discrete controller: 4 inputs, 4 outputs, finite entries.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteController {
    pub ac: DMatrix<f64>,
    pub bc: DMatrix<f64>,
    pub cc: DMatrix<f64>,
    pub dc: DMatrix<f64>,
}

impl DiscreteController {
    pub fn new(
        ac: DMatrix<f64>,
        bc: DMatrix<f64>,
        cc: DMatrix<f64>,
        dc: DMatrix<f64>,
    ) -> Result<DiscreteController, ControllerError> {
        let n = ac.nrows();
        for (matrix, m, rows, cols) in [
            ("Ac", &ac, n, n),
            ("Bc", &bc, n, 4),
            ("Cc", &cc, 4, n),
            ("Dc", &dc, 4, 4),
        ] {
            if m.nrows() != rows || m.ncols() != cols {
                return Err(ControllerError::Shape {
                    matrix,
                    rows: m.nrows(),
                    cols: m.ncols(),
                    expected: format!("{rows}x{cols}"),
                });
            }
            for r in 0..rows {
                for c in 0..cols {
                    let value = m[(r, c)];
                    if !value.is_finite() {
                        return Err(ControllerError::NotFinite {
                            matrix,
                            row: r,
                            col: c,
                            value,
                        });
                    }
                }
            }
        }
        Ok(DiscreteController { ac, bc, cc, dc })
    }

    pub fn order(&self) -> usize {
        self.ac.nrows()
    }
}

/// Runs a [`DiscreteController`] one sample at a time without allocating.
#[derive(Debug, Clone)]
pub struct ControllerRunner {
    inner: Runner,
}

impl ControllerRunner {
    /// Starts from a zero controller state.
    pub fn new(k: &DiscreteController) -> ControllerRunner {
        ControllerRunner {
            inner: Runner::from_matrices(&k.ac, &k.bc, &k.cc, &k.dc),
        }
    }

    pub fn reset(&mut self) {
        self.inner.reset();
    }

    /// `u[k] = Cc x[k] + Dc y[k]`, then `x[k+1] = Ac x[k] + Bc y[k]`.
    pub fn step(&mut self, y: [f64; 4]) -> [f64; 4] {
        let u = self.inner.step(&y);
        [u[0], u[1], u[2], u[3]]
    }

    pub fn state(&self) -> &DVector<f64> {
        self.inner.state()
    }
}

pub use crate::lti::sampled::Timing;

/// One row per control period: the state sampled at `t_s[k]` and the
/// voltage deviations applied over the period that starts there.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClosedLoopTrace {
    pub t_s: Vec<f64>,
    /// g'_l1, g'_r1, g'_l3, g'_r3, m.
    pub gaps: Vec<[f64; 4]>,
    /// i'_l1, i'_r1, i'_l3, i'_r3, A.
    pub current_deviations: Vec<[f64; 4]>,
    /// e'_l1, e'_r1, e'_l3, e'_r3, V (before the amplifier's limits).
    pub voltages: Vec<[f64; 4]>,
    /// Impacts on the retainer bearings during the run.
    pub touchdowns: u64,
}

impl ClosedLoopTrace {
    /// Largest |gap deviation| of each axis over the run, m.
    pub fn peak_gaps(&self) -> [f64; 4] {
        let mut peak = [0.0f64; 4];
        for g in &self.gaps {
            for a in 0..4 {
                peak[a] = peak[a].max(g[a].abs());
            }
        }
        peak
    }
}

/// Runs `periods` control periods (the rig's) of `controller`, from a zero
/// controller state, on `sim` from its present state. The trace is allocated before the loop.
pub fn run_closed_loop(
    sim: &mut BearingSim,
    controller: &DiscreteController,
    periods: usize,
    timing: Timing,
) -> ClosedLoopTrace {
    let dt = sim.control_period_s();
    let mut trace = ClosedLoopTrace {
        t_s: Vec::with_capacity(periods),
        gaps: Vec::with_capacity(periods),
        current_deviations: Vec::with_capacity(periods),
        voltages: Vec::with_capacity(periods),
        touchdowns: 0,
    };
    let mut runner = ControllerRunner::new(controller);
    let start_touchdowns = sim.touchdowns();
    let mut pending = [0.0; 4];
    for _ in 0..periods {
        let y = sim.gaps();
        let u = runner.step(y);
        let applied = match timing {
            Timing::Immediate => u,
            Timing::OneStepDelay => std::mem::replace(&mut pending, u),
        };
        trace.t_s.push(sim.time_s());
        trace.gaps.push(y);
        trace.current_deviations.push(sim.current_deviations());
        trace.voltages.push(applied);
        sim.advance(applied, dt);
    }
    trace.touchdowns = sim.touchdowns() - start_touchdowns;
    trace
}
