//! Controller files for the bearing: what `supervisor design --rig bearing
//! --out FILE` writes and a controller process loads.
//!
//! The format is TOML, like the rig files: it carries comments (the file
//! states its own convention), `nan` and `inf` are TOML literals, so that a
//! non-finite entry reaches the loader and is refused by matrix, row and
//! column instead of failing as a syntax error, unknown fields are refused
//! by name (serde's `deny_unknown_fields`), and the `toml` crate is already
//! a dependency. Matrices are arrays of rows, one row per line; numbers are
//! written in Rust's shortest round-trip form, so a file reads back bit for
//! bit.
//!
//! A file holds the continuous controller (as designed), its
//! discretisation at the rig's control rate (what runs), the sample time,
//! the convention (positive feedback `u = K y`; input and output names and
//! units) and the provenance (method, γ values, spins). [`load`] refuses,
//! with a message naming the problem: a malformed file or an unknown field,
//! inconsistent matrix shapes or a controller that is not 4 inputs × 4
//! outputs, a NaN or infinite entry, a convention other than this stack's,
//! a sample time other than the rig's control period, a discrete part that
//! is not the Tustin transform its file says it is, and a controller whose
//! sampled closed loop with the rig's plant (at the rig's spin, the plant
//! held by a zero-order hold, one period of delay as the stack runs it) is
//! unstable, naming the eigenvalue.

use super::closed_loop::{ControllerRunner, DiscreteController, Timing};
use super::design::{rig_spins_rpm, sampled_closed_loop, timing_name, SampledLoop};
use super::hadamard::HadamardDesign;
use super::linear::{INPUT_NAMES, OUTPUT_NAMES};
use super::BearingRig;
use crate::lti::{c2d_tustin, LsdpDesign, StateSpace};
use crate::rig::RigError;
use crate::rigs::controller_file::{
    check_same_response, describe_mode, toml_f64, toml_str, toml_str_list, write_matrix,
};
use nalgebra::DMatrix;
use serde::Deserialize;
use std::fmt::Write as _;
use thiserror::Error;

/// `format = ...` of every controller file.
pub const FORMAT: &str = "maglev-bearing-controller";
/// `version = ...` this loader reads.
pub const VERSION: u32 = 1;
/// `convention.feedback`: the stack applies `u = K y`.
pub const FEEDBACK: &str = "positive";
/// `convention.input_unit` (gap deviations) and `output_unit` (coil voltage deviations).
pub const INPUT_UNIT: &str = "m";
pub const OUTPUT_UNIT: &str = "V";
/// The timing the stability check assumes: the stack's (the command
/// computed from the sample of tick k reaches the plant at tick k + 1).
pub const CHECK_TIMING: Timing = Timing::OneStepDelay;
/// Discretisation methods a file may name.
pub const METHODS: [&str; 3] = ["tustin", "zoh", "direct"];

#[derive(Debug, Error)]
pub enum ControllerFileError {
    #[error(
        "cannot read controller file {path}: {error}; give the path of a file written by \
         `supervisor design --rig bearing --out FILE`"
    )]
    Read { path: String, error: std::io::Error },
    #[error(
        "controller file {origin} is malformed: {message}\na bearing controller file is what \
         `supervisor design --rig bearing --out FILE` writes"
    )]
    Parse { origin: String, message: String },
    #[error("controller file {origin}: {field} = {value} {why}")]
    Invalid {
        origin: String,
        field: String,
        value: String,
        why: String,
    },
    #[error(
        "controller file {origin}: row {row} of {matrix} has {len} entries, row 0 has \
         {expected}; every row of a matrix must have the same number of entries"
    )]
    Ragged {
        origin: String,
        matrix: String,
        row: usize,
        len: usize,
        expected: usize,
    },
    #[error("controller file {origin}: {matrix} is {rows}x{cols}, expected {expected}: {why}")]
    Shape {
        origin: String,
        matrix: String,
        rows: usize,
        cols: usize,
        expected: String,
        why: String,
    },
    #[error(
        "controller file {origin}: {matrix}[{row}][{col}] = {value} is not a finite number; \
         recompute or re-export the controller"
    )]
    NotFinite {
        origin: String,
        matrix: String,
        row: usize,
        col: usize,
        value: f64,
    },
    #[error("controller file {origin} is for rig '{rig}', which cannot be loaded: {error}")]
    Rig {
        origin: String,
        rig: String,
        error: Box<RigError>,
    },
    #[error(
        "controller file {origin}: [discrete] says method = \"tustin\" but is not the Tustin \
         transform of [continuous] at {sample_time_s} s (relative difference {difference:.2e} \
         at {frequency_hz:.1} Hz); write the discrete part again from the continuous one, or \
         name its method \"direct\""
    )]
    Inconsistent {
        origin: String,
        sample_time_s: f64,
        difference: f64,
        frequency_hz: f64,
    },
    #[error("controller file {origin}: {message}")]
    Check { origin: String, message: String },
    #[error("{0}")]
    Unstable(Box<UnstableLoop>),
}

/// An unstable sampled closed loop, with its worst eigenvalue.
#[derive(Debug, Clone, PartialEq)]
pub struct UnstableLoop {
    pub origin: String,
    pub rig: String,
    pub spin_rpm: f64,
    pub sample_time_s: f64,
    pub timing: &'static str,
    /// The eigenvalue of largest modulus, `z = re + i im`.
    pub re: f64,
    pub im: f64,
    pub modulus: f64,
    /// `s = ln z / T`, rad/s.
    pub s_re: f64,
    pub s_im: f64,
    pub frequency_hz: f64,
    /// How the mode grows, in words.
    pub mode: String,
    /// Eigenvalues on or outside the unit circle, of `total`.
    pub unstable: usize,
    pub total: usize,
}

impl std::fmt::Display for UnstableLoop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "controller file {}: the sampled closed loop with rig '{}' at {} rpm (plant held by \
             a zero-order hold at {} s, {} as the stack runs it) is unstable: eigenvalue z = \
             {:.6} {:+.6}i has |z| = {:.6} >= 1 (s = ln z / T = {:.1} {:+.1}i rad/s: {}); {} of \
             {} eigenvalues are on or outside the unit circle. Redesign the controller for this \
             rig (e.g. `supervisor design --rig bearing --out FILE`)",
            self.origin,
            self.rig,
            self.spin_rpm,
            self.sample_time_s,
            self.timing,
            self.re,
            self.im,
            self.modulus,
            self.s_re,
            self.s_im,
            self.mode,
            self.unstable,
            self.total
        )
    }
}

/// The rig a controller was made for.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigRef {
    /// `[rig] name` of the rig file.
    pub name: String,
    /// What `--rig` named: a built-in name, or the rig file's absolute path.
    /// [`load`] checks the controller against this rig.
    pub source: String,
    /// The rig's control rate; `discrete.sample_time_s` is its inverse.
    pub control_rate_hz: f64,
}

/// Where the controller came from (informational, except that its fields
/// are checked for being known).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    pub method: String,
    /// Spin of the plant the controller was designed on, rpm.
    pub design_spin_rpm: f64,
    #[serde(default)]
    pub gamma_vertical: Option<f64>,
    #[serde(default)]
    pub gamma_horizontal: Option<f64>,
    #[serde(default)]
    pub gamma_min_vertical: Option<f64>,
    #[serde(default)]
    pub gamma_min_horizontal: Option<f64>,
    #[serde(default)]
    pub eps_max_vertical: Option<f64>,
    #[serde(default)]
    pub eps_max_horizontal: Option<f64>,
    /// Hadamard designs: the cross-coupling weight, `γopt` and `γ` of
    /// (2.22), and the order `K_h` was reduced to.
    #[serde(default)]
    pub alpha: Option<f64>,
    #[serde(default)]
    pub gamma_opt: Option<f64>,
    #[serde(default)]
    pub gamma: Option<f64>,
    #[serde(default)]
    pub reduced_order: Option<u32>,
    /// The stability margin (B.9 / 2.28) at `margin_spin_rpm`.
    #[serde(default)]
    pub margin: Option<f64>,
    #[serde(default)]
    pub margin_spin_rpm: Option<f64>,
    #[serde(default)]
    pub created_by: Option<String>,
}

/// How the discrete controller was obtained from the continuous one.
#[derive(Debug, Clone, PartialEq)]
pub struct Discretisation {
    /// One of [`METHODS`]: `tustin` (checked against the continuous part),
    /// `zoh`, or `direct` (designed discrete; not checked against it).
    pub method: String,
    pub sample_time_s: f64,
}

/// A controller file in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerFile {
    pub rig: RigRef,
    pub provenance: Provenance,
    /// `ẋ = A x + B y`, `u = C x + D y`, as designed.
    pub continuous: StateSpace,
    pub discretisation: Discretisation,
    /// `x[k+1] = A x[k] + B y[k]`, `u[k] = C x[k] + D y[k]`: what runs.
    pub discrete: DiscreteController,
}

/// A loaded and checked controller.
#[derive(Debug, Clone)]
pub struct LoadedController {
    /// The file's path, or "(given as text)".
    pub origin: String,
    pub file: ControllerFile,
    /// The rig it was checked against.
    pub rig: BearingRig,
    /// The sampled closed loop at each of the rig's spins, all stable.
    pub checks: Vec<SampledLoop>,
}

impl LoadedController {
    pub fn discrete(&self) -> &DiscreteController {
        &self.file.discrete
    }

    pub fn sample_time_s(&self) -> f64 {
        self.file.discretisation.sample_time_s
    }

    /// A runner from a zero controller state (allocation-free per step).
    pub fn runner(&self) -> ControllerRunner {
        ControllerRunner::new(&self.file.discrete)
    }

    /// The largest spectral radius over the checked spins.
    pub fn worst_spectral_radius(&self) -> f64 {
        self.checks
            .iter()
            .map(|c| c.spectral_radius())
            .fold(0.0, f64::max)
    }
}

impl ControllerFile {
    /// The file of a loop-shaping design on `rig` (`rig_source` as `--rig`
    /// named it), discretised by Tustin at the rig's control rate;
    /// `margin` is `(spin rpm, B.9 margin)` if evaluated.
    pub fn from_lsdp(
        design: &LsdpDesign,
        rig: &BearingRig,
        rig_source: &str,
        margin: Option<(f64, f64)>,
    ) -> Result<ControllerFile, crate::lti::LtiError> {
        let provenance = Provenance {
            method: "McFarlane-Glover H-infinity loop shaping (LSDP), thesis appendix B: \
                     K = Cpre Kinf Cpost, vertical and horizontal designed apart at p = 0, \
                     joined block-diagonally"
                .to_string(),
            design_spin_rpm: 0.0,
            gamma_vertical: Some(design.gamma_v),
            gamma_horizontal: Some(design.gamma_h),
            gamma_min_vertical: Some(design.gamma_min_v),
            gamma_min_horizontal: Some(design.gamma_min_h),
            eps_max_vertical: Some(design.eps_max_v),
            eps_max_horizontal: Some(design.eps_max_h),
            margin: margin.map(|m| m.1),
            margin_spin_rpm: margin.map(|m| m.0),
            ..Provenance::default()
        };
        Self::tustin(&design.controller, provenance, rig, rig_source)
    }

    /// The file of a Hadamard-weighted design (its reduced controller
    /// `K_r = Cpre K_h,r Cpost`), discretised like [`Self::from_lsdp`]; the
    /// margin recorded is (2.28) of the reduced `K_h` at the design spin.
    pub fn from_hadamard(
        design: &HadamardDesign,
        design_spin_rpm: f64,
        rig: &BearingRig,
        rig_source: &str,
    ) -> Result<ControllerFile, crate::lti::LtiError> {
        let provenance = Provenance {
            method: format!(
                "Hadamard-weighted H-infinity-Frobenius loop shaping, thesis sections 2.3, 4.1-4.2: \
                 K = Cpre K_h,r Cpost, K_h balanced-truncated to {} states, alpha = {}",
                design.reduced_order, design.alpha
            ),
            design_spin_rpm,
            alpha: Some(design.alpha),
            gamma_opt: Some(design.gamma_opt),
            gamma: Some(design.gamma),
            reduced_order: u32::try_from(design.reduced_order).ok(),
            margin: Some(design.margin_reduced),
            margin_spin_rpm: Some(design_spin_rpm),
            ..Provenance::default()
        };
        Self::tustin(&design.controller, provenance, rig, rig_source)
    }

    /// `controller` with its Tustin transform at `rig`'s control period.
    fn tustin(
        controller: &StateSpace,
        mut provenance: Provenance,
        rig: &BearingRig,
        rig_source: &str,
    ) -> Result<ControllerFile, crate::lti::LtiError> {
        let ts = rig.control_period_s();
        let discrete = super::design::tustin(controller, ts)?;
        provenance.created_by = Some(format!(
            "supervisor design (maglev {})",
            env!("CARGO_PKG_VERSION")
        ));
        Ok(ControllerFile {
            rig: RigRef {
                name: rig.rig.name.clone(),
                source: rig_source.to_string(),
                control_rate_hz: rig.simulation.control_rate_hz,
            },
            provenance,
            continuous: controller.clone(),
            discretisation: Discretisation {
                method: "tustin".to_string(),
                sample_time_s: ts,
            },
            discrete,
        })
    }

    /// The file's text (TOML).
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        s.push_str(
            "# A bearing controller (rig 3) for maglev, as `supervisor design --rig bearing --out FILE`\n\
             # writes it and maglev::rigs::bearing::controller_file::load reads it.\n\
             #\n\
             # Convention: positive feedback u = K y. Inputs: the 4 gap deviations g_l1, g_r1,\n\
             # g_l3, g_r3 (m; positive: the gap of the axis's primary magnet, l1/r1 above,\n\
             # l3/r3 on the +Y side, has opened). Outputs: the 4 coil voltage deviations e_l1,\n\
             # e_r1, e_l3, e_r3 (V; added to the primary coil's steady voltage, taken from the\n\
             # opposite coil's).\n\
             # [continuous]: dx/dt = A x + B y, u = C x + D y, as designed.\n\
             # [discrete]:   x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k], every\n\
             #               sample_time_s: what a controller process runs.\n\
             # Matrices are arrays of rows. Loading refuses unknown fields, wrong shapes,\n\
             # non-finite entries, and a controller whose sampled closed loop with the rig\n\
             # (at the rig's spin, one period of delay as the stack runs it) is unstable.\n\n",
        );
        let _ = writeln!(s, "format = {}", toml_str(FORMAT));
        let _ = writeln!(s, "version = {VERSION}\n");
        s.push_str("[convention]\n");
        let _ = writeln!(s, "feedback = {}  # u = K y", toml_str(FEEDBACK));
        let _ = writeln!(s, "inputs = {}", toml_str_list(&OUTPUT_NAMES));
        let _ = writeln!(s, "input_unit = {}", toml_str(INPUT_UNIT));
        let _ = writeln!(s, "outputs = {}", toml_str_list(&INPUT_NAMES));
        let _ = writeln!(s, "output_unit = {}\n", toml_str(OUTPUT_UNIT));
        s.push_str("[rig]\n");
        let _ = writeln!(s, "name = {}", toml_str(&self.rig.name));
        let _ = writeln!(
            s,
            "source = {}  # what --rig named; the loader checks against it",
            toml_str(&self.rig.source)
        );
        let _ = writeln!(
            s,
            "control_rate_hz = {}\n",
            toml_f64(self.rig.control_rate_hz)
        );
        let p = &self.provenance;
        s.push_str("[provenance]\n");
        let _ = writeln!(s, "method = {}", toml_str(&p.method));
        let _ = writeln!(s, "design_spin_rpm = {}", toml_f64(p.design_spin_rpm));
        for (key, v) in [
            ("gamma_vertical", p.gamma_vertical),
            ("gamma_horizontal", p.gamma_horizontal),
            ("gamma_min_vertical", p.gamma_min_vertical),
            ("gamma_min_horizontal", p.gamma_min_horizontal),
            ("eps_max_vertical", p.eps_max_vertical),
            ("eps_max_horizontal", p.eps_max_horizontal),
            ("alpha", p.alpha),
            ("gamma_opt", p.gamma_opt),
            ("gamma", p.gamma),
            ("margin", p.margin),
            ("margin_spin_rpm", p.margin_spin_rpm),
        ] {
            if let Some(v) = v {
                let _ = writeln!(s, "{key} = {}", toml_f64(v));
            }
        }
        if let Some(n) = p.reduced_order {
            let _ = writeln!(s, "reduced_order = {n}");
        }
        if let Some(c) = &p.created_by {
            let _ = writeln!(s, "created_by = {}", toml_str(c));
        }
        let c = &self.continuous;
        let _ = writeln!(s, "\n[continuous]  # {} states", c.nstates());
        write_matrix(&mut s, "a", c.a());
        write_matrix(&mut s, "b", c.b());
        write_matrix(&mut s, "c", c.c());
        write_matrix(&mut s, "d", c.d());
        let d = &self.discrete;
        let _ = writeln!(s, "\n[discrete]  # {} states", d.order());
        let _ = writeln!(s, "method = {}", toml_str(&self.discretisation.method));
        let _ = writeln!(
            s,
            "sample_time_s = {}",
            toml_f64(self.discretisation.sample_time_s)
        );
        write_matrix(&mut s, "a", &d.ac);
        write_matrix(&mut s, "b", &d.bc);
        write_matrix(&mut s, "c", &d.cc);
        write_matrix(&mut s, "d", &d.dc);
        s
    }
}

// ---------------------------------------------------------------------------
// Reading

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    format: String,
    version: u32,
    convention: RawConvention,
    rig: RigRef,
    provenance: Provenance,
    continuous: RawMatrices,
    discrete: RawDiscrete,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConvention {
    feedback: String,
    inputs: Vec<String>,
    input_unit: String,
    outputs: Vec<String>,
    output_unit: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMatrices {
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDiscrete {
    method: String,
    sample_time_s: f64,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
}

/// The text of a file, or the text itself: a string with a line break is
/// taken as the file's contents, anything else as a path.
fn read_source(path_or_text: &str) -> Result<(String, String), ControllerFileError> {
    if path_or_text.contains('\n') {
        return Ok((path_or_text.to_string(), "(given as text)".to_string()));
    }
    let text =
        std::fs::read_to_string(path_or_text).map_err(|error| ControllerFileError::Read {
            path: path_or_text.to_string(),
            error,
        })?;
    Ok((text, path_or_text.to_string()))
}

/// Reads and parses a controller file (a path, or the text itself): the
/// file and how to name it. [`load`] then checks it against the rig it
/// names, [`load_for_rig`] against a given one.
pub fn read(path_or_text: &str) -> Result<(ControllerFile, String), ControllerFileError> {
    let (text, origin) = read_source(path_or_text)?;
    let file = parse(&text, &origin)?;
    Ok((file, origin))
}

/// Reads and checks a controller file (a path, or the text itself), and
/// checks its closed loop with the rig it names (`[rig] source`, a
/// built-in name or a rig file, which must be a bearing rig).
pub fn load(path_or_text: &str) -> Result<LoadedController, ControllerFileError> {
    let (file, origin) = read(path_or_text)?;
    let rig = BearingRig::load(&file.rig.source).map_err(|error| {
        // The loader's hint names the subcommands that take every kind;
        // here the file itself must name a bearing.
        let error = match error {
            RigError::WrongKind { origin, found, .. } => RigError::WrongKind {
                origin,
                found,
                wanted: "a bearing controller needs a bearing rig".to_string(),
            },
            other => other,
        };
        ControllerFileError::Rig {
            origin: origin.clone(),
            rig: file.rig.source.clone(),
            error: Box::new(error),
        }
    })?;
    finish(file, rig, origin)
}

/// Reads a controller file and checks it against `rig` (the rig a process runs) instead
/// of the one the file names.
pub fn load_for_rig(
    path_or_text: &str,
    rig: &BearingRig,
) -> Result<LoadedController, ControllerFileError> {
    let (file, origin) = read(path_or_text)?;
    finish(file, rig.clone(), origin)
}

fn finish(
    file: ControllerFile,
    rig: BearingRig,
    origin: String,
) -> Result<LoadedController, ControllerFileError> {
    let checks = check_against(&file, &rig, &origin)?;
    Ok(LoadedController {
        origin,
        file,
        rig,
        checks,
    })
}

/// Parses and checks everything that needs no rig: syntax and fields,
/// convention, shapes, finiteness, sample time, and that a `tustin`
/// discrete part is the Tustin transform of the continuous one.
pub fn parse(text: &str, origin: &str) -> Result<ControllerFile, ControllerFileError> {
    let raw: RawFile = toml::from_str(text).map_err(|e| ControllerFileError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })?;
    let invalid = |field: &str, value: String, why: String| ControllerFileError::Invalid {
        origin: origin.to_string(),
        field: field.to_string(),
        value,
        why,
    };
    if raw.format != FORMAT {
        return Err(invalid(
            "format",
            format!("{:?}", raw.format),
            format!("is not a bearing controller file (format = {FORMAT:?})"),
        ));
    }
    if raw.version != VERSION {
        return Err(invalid(
            "version",
            raw.version.to_string(),
            format!("is not supported: this loader reads version {VERSION}"),
        ));
    }
    let cv = &raw.convention;
    if cv.feedback != FEEDBACK {
        return Err(invalid(
            "convention.feedback",
            format!("{:?}", cv.feedback),
            "must be \"positive\": the stack applies u = K y (negate C and D of a u = -K y \
             controller)"
                .to_string(),
        ));
    }
    for (field, got, want, unit_field, unit, want_unit, what) in [
        (
            "convention.inputs",
            &cv.inputs,
            &OUTPUT_NAMES,
            "convention.input_unit",
            &cv.input_unit,
            INPUT_UNIT,
            "the rig's 4 gap deviations",
        ),
        (
            "convention.outputs",
            &cv.outputs,
            &INPUT_NAMES,
            "convention.output_unit",
            &cv.output_unit,
            OUTPUT_UNIT,
            "the rig's 4 coil voltage deviations",
        ),
    ] {
        if got.len() != want.len() || got.iter().zip(want.iter()).any(|(g, w)| g != w) {
            return Err(invalid(
                field,
                format!("{got:?}"),
                format!("must be {want:?} ({what}, in this order)"),
            ));
        }
        if unit != want_unit {
            return Err(invalid(
                unit_field,
                format!("{unit:?}"),
                format!("must be {want_unit:?} (SI)"),
            ));
        }
    }
    let rate = raw.rig.control_rate_hz;
    if !rate.is_finite() || rate <= 0.0 {
        return Err(invalid(
            "rig.control_rate_hz",
            rate.to_string(),
            "must be a positive, finite number".to_string(),
        ));
    }
    let ts = raw.discrete.sample_time_s;
    if !ts.is_finite() || ts <= 0.0 {
        return Err(invalid(
            "discrete.sample_time_s",
            ts.to_string(),
            "must be a positive, finite number of seconds".to_string(),
        ));
    }
    if (ts * rate - 1.0).abs() > 1e-9 {
        return Err(invalid(
            "discrete.sample_time_s",
            ts.to_string(),
            format!(
                "must be 1 / rig.control_rate_hz = {} s: the controller runs once per control period",
                1.0 / rate
            ),
        ));
    }
    if !METHODS.contains(&raw.discrete.method.as_str()) {
        return Err(invalid(
            "discrete.method",
            format!("{:?}", raw.discrete.method),
            format!("must be one of {METHODS:?}"),
        ));
    }
    let continuous = matrices(origin, "continuous", &raw.continuous.as_refs())?;
    let (ac, bc, cc, dc) = matrices(origin, "discrete", &raw.discrete.as_refs())?;
    let continuous = StateSpace::new(continuous.0, continuous.1, continuous.2, continuous.3)
        .map_err(|e| ControllerFileError::Check {
            origin: origin.to_string(),
            message: format!("[continuous]: {e}"),
        })?;
    let discrete =
        DiscreteController::new(ac, bc, cc, dc).map_err(|e| ControllerFileError::Check {
            origin: origin.to_string(),
            message: format!("[discrete]: {e}"),
        })?;
    let file = ControllerFile {
        rig: raw.rig,
        provenance: raw.provenance,
        continuous,
        discretisation: Discretisation {
            method: raw.discrete.method,
            sample_time_s: ts,
        },
        discrete,
    };
    if file.discretisation.method == "tustin" {
        check_tustin(&file, origin)?;
    }
    Ok(file)
}

impl RawMatrices {
    fn as_refs(&self) -> [&Vec<Vec<f64>>; 4] {
        [&self.a, &self.b, &self.c, &self.d]
    }
}

impl RawDiscrete {
    fn as_refs(&self) -> [&Vec<Vec<f64>>; 4] {
        [&self.a, &self.b, &self.c, &self.d]
    }
}

type Abcd = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// `[section] a, b, c, d` as matrices: rows of equal length, `A` n×n,
/// `B` n×4, `C` 4×n, `D` 4×4, finite entries.
fn matrices(
    origin: &str,
    section: &str,
    m: &[&Vec<Vec<f64>>; 4],
) -> Result<Abcd, ControllerFileError> {
    let n = m[0].len();
    let ny = OUTPUT_NAMES.len();
    let nu = INPUT_NAMES.len();
    let specs = [
        (
            "a",
            n,
            n,
            "A is square, one row and column per controller state",
        ),
        (
            "b",
            n,
            ny,
            "B has a row per state of A and a column per input (the 4 gaps g_l1, g_r1, g_l3, g_r3)",
        ),
        (
            "c",
            nu,
            n,
            "C has a row per output (the 4 coil voltages e_l1, e_r1, e_l3, e_r3) and a column \
             per state of A",
        ),
        ("d", nu, ny, "D maps the 4 gaps to the 4 coil voltages"),
    ];
    let mut out: Vec<DMatrix<f64>> = Vec::with_capacity(4);
    for (rows, (key, want_r, want_c, why)) in m.iter().zip(specs) {
        let name = format!("{section}.{key}");
        let cols = rows.first().map_or(want_c, |r| r.len());
        if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
            return Err(ControllerFileError::Ragged {
                origin: origin.to_string(),
                matrix: name,
                row,
                len: r.len(),
                expected: cols,
            });
        }
        if rows.len() != want_r || cols != want_c {
            return Err(ControllerFileError::Shape {
                origin: origin.to_string(),
                matrix: name,
                rows: rows.len(),
                cols,
                expected: format!("{want_r}x{want_c}"),
                why: if key == "b" || key == "c" {
                    format!("{why} ({section}.a has {n} rows)")
                } else {
                    why.to_string()
                },
            });
        }
        for (r, row) in rows.iter().enumerate() {
            if let Some((c, &value)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(ControllerFileError::NotFinite {
                    origin: origin.to_string(),
                    matrix: name,
                    row: r,
                    col: c,
                    value,
                });
            }
        }
        out.push(DMatrix::from_fn(want_r, want_c, |r, c| rows[r][c]));
    }
    let d = out.pop().unwrap_or_default();
    let c = out.pop().unwrap_or_default();
    let b = out.pop().unwrap_or_default();
    let a = out.pop().unwrap_or_default();
    Ok((a, b, c, d))
}

/// The discrete part against the Tustin transform of the continuous one,
/// by frequency response (independent of the realisation), from 0.1 Hz to
/// 90 % of the Nyquist frequency.
fn check_tustin(file: &ControllerFile, origin: &str) -> Result<(), ControllerFileError> {
    let ts = file.discretisation.sample_time_s;
    let fail = |message: String| ControllerFileError::Check {
        origin: origin.to_string(),
        message,
    };
    let want = c2d_tustin(&file.continuous, ts, None)
        .map_err(|e| fail(format!("cannot discretise [continuous] by Tustin: {e}")))?;
    let d = &file.discrete;
    let got = StateSpace::new_discrete(d.ac.clone(), d.bc.clone(), d.cc.clone(), d.dc.clone(), ts)
        .map_err(|e| fail(format!("[discrete]: {e}")))?;
    check_same_response(&want, &got, ts).map_err(|(difference, frequency_hz)| {
        ControllerFileError::Inconsistent {
            origin: origin.to_string(),
            sample_time_s: ts,
            difference,
            frequency_hz,
        }
    })
}

/// The checks that need the rig: its control rate, and the sampled closed
/// loop at each of its spins ([`rig_spins_rpm`]) with the stack's timing.
pub fn check_against(
    file: &ControllerFile,
    rig: &BearingRig,
    origin: &str,
) -> Result<Vec<SampledLoop>, ControllerFileError> {
    let rate = rig.simulation.control_rate_hz;
    if (file.rig.control_rate_hz / rate - 1.0).abs() > 1e-9 {
        return Err(ControllerFileError::Invalid {
            origin: origin.to_string(),
            field: "rig.control_rate_hz".to_string(),
            value: file.rig.control_rate_hz.to_string(),
            why: format!(
                "differs from rig '{}''s simulation.control_rate_hz = {rate}: discretise the \
                 controller at the rate the rig runs it",
                rig.rig.name
            ),
        });
    }
    let ts = file.discretisation.sample_time_s;
    let params = rig.params();
    let mut checks = Vec::new();
    for spin in rig_spins_rpm(rig) {
        let l =
            sampled_closed_loop(&params, spin, &file.discrete, ts, CHECK_TIMING).map_err(|e| {
                ControllerFileError::Check {
                    origin: origin.to_string(),
                    message: format!("closed-loop eigenvalues at {spin} rpm: {e}"),
                }
            })?;
        if !l.is_stable() {
            let s = l.worst_as_continuous();
            return Err(ControllerFileError::Unstable(Box::new(UnstableLoop {
                origin: origin.to_string(),
                rig: rig.rig.name.clone(),
                spin_rpm: spin,
                sample_time_s: ts,
                timing: timing_name(CHECK_TIMING),
                re: l.worst.re,
                im: l.worst.im,
                modulus: l.worst.norm(),
                s_re: s.re,
                s_im: s.im,
                frequency_hz: s.im.abs() / (2.0 * std::f64::consts::PI),
                mode: describe_mode(s, l.worst),
                unstable: l.unstable_count(),
                total: l.eigenvalues.len(),
            })));
        }
        checks.push(l);
    }
    Ok(checks)
}
