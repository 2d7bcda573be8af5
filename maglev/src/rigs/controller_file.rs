//! Controller files for every rig: a linear controller as state space, its
//! inputs and outputs named by the rig's controller interface
//! ([`super::interface`]), or a rig's own parametrised law, in one format.
//!
//! ```toml
//! format = "maglev-controller"
//! version = 1
//!
//! [rig]
//! kind = "suspension"          # the rig kind it is for
//! name = "suspension"          # informational: [rig] name of the rig file
//! control_rate_hz = 5000.0     # the rig's control rate
//!
//! [provenance]                 # optional, informational
//! method = "LQR, python-control"
//!
//! [signals]                    # the interface's names and units
//! inputs = ["gap_meas_m", "velocity_meas_m_s", "current_meas_a", "reference_m"]
//! input_units = ["m", "m/s", "A", "m"]
//! input_operating = [0.006, 0.0, 0.7224, 0.006]
//! outputs = ["command_v"]
//! output_units = ["V"]
//! output_operating = [25.718]
//!
//! [continuous]                 # dx/dt = A x + B (y - y0), u = u0 + C x + D (y - y0)
//! method = "zoh"               # how the stack discretises it: "tustin" or "zoh"
//! d = [[-1.2e4, -300.0, -40.0, 1.3e4]]   # a, b, c may be left out: no states
//!
//! # or [discrete], what runs: x[k+1] = A x[k] + B (y - y0), sample_time_s = 1/rate,
//! # with method = "direct" (designed discrete) or, beside [continuous], the
//! # method it was obtained by, checked against it.
//! ```
//!
//! Feedback is positive in deviations: the file's sign is the
//! controller's own. Inputs may be any of the rig's measurements and its
//! reference, in any order; outputs are every command, each once. A rig's
//! own law is a `[law]` table with a `name` and its parameters, which the
//! rig reads ([`ControllerFile::law`]).
//!
//! [`check`] refuses, naming the problem: an unknown name or unit, a
//! missing command, inconsistent shapes, a non-finite entry, a rate or
//! sample time other than the rig's, a file for another kind, a discrete
//! part that is not the transform its method names, and a controller whose
//! sampled closed loop with the rig's linearised plant (held by a
//! zero-order hold, one period of delay, as the stack runs it) is
//! unstable, naming the eigenvalue.

use super::interface::{ControllerInterface, Signal};
use crate::lti::linalg::C64;
use crate::lti::sampled::{self, Runner, SampledLoop, Timing};
use crate::lti::{c2d_tustin, c2d_zoh, StateSpace};
use nalgebra::DMatrix;
use serde::Deserialize;
use std::fmt::Write as _;
use thiserror::Error;

/// `format = ...` of every controller file.
pub const FORMAT: &str = "maglev-controller";
/// `version = ...` this loader reads.
pub const VERSION: u32 = 1;
/// The timing the stability check assumes: the stack's.
pub const CHECK_TIMING: Timing = Timing::OneStepDelay;
/// How a `[continuous]` part is run: discretised at the control rate.
pub const CONTINUOUS_METHODS: [&str; 2] = ["tustin", "zoh"];
/// How a `[discrete]` part was obtained.
pub const DISCRETE_METHODS: [&str; 3] = ["tustin", "zoh", "direct"];

#[derive(Debug, Error)]
pub enum FileError {
    #[error("cannot read controller file {path}: {error}")]
    Read { path: String, error: std::io::Error },
    #[error(
        "controller file {origin} is malformed: {message}\na controller file is what \
         `supervisor design --rig RIG --out FILE` writes; docs/controllers.md describes it"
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
    #[error(
        "controller file {origin}: [discrete] says method = {method:?} but is not the {method} \
         transform of [continuous] at {sample_time_s} s (relative difference {difference:.2e} \
         at {frequency_hz:.1} Hz); write the discrete part again from the continuous one, or \
         name its method \"direct\""
    )]
    Inconsistent {
        origin: String,
        method: String,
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
    /// The condition of the plant it was closed with, if it names one
    /// ([`super::interface::LinearPlant::condition`]).
    pub condition: Option<String>,
    pub sample_time_s: f64,
    pub timing: &'static str,
    /// The eigenvalue of largest modulus, `z = re + i im`.
    pub re: f64,
    pub im: f64,
    pub modulus: f64,
    /// `s = ln z / T`, rad/s.
    pub s_re: f64,
    pub s_im: f64,
    /// How the mode grows, in words.
    pub mode: String,
    /// Eigenvalues on or outside the unit circle, of `total`.
    pub unstable: usize,
    pub total: usize,
}

impl UnstableLoop {
    fn of(origin: &str, rig: &str, condition: Option<&str>, l: &SampledLoop) -> UnstableLoop {
        let s = l.worst_as_continuous();
        UnstableLoop {
            origin: origin.to_string(),
            rig: rig.to_string(),
            condition: condition.map(str::to_string),
            sample_time_s: l.sample_time_s,
            timing: l.timing.name(),
            re: l.worst.re,
            im: l.worst.im,
            modulus: l.worst.norm(),
            s_re: s.re,
            s_im: s.im,
            mode: describe_mode(s, l.worst),
            unstable: l.unstable_count(),
            total: l.eigenvalues.len(),
        }
    }
}

impl std::fmt::Display for UnstableLoop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "controller file {}: the sampled closed loop with the linearised plant of rig '{}'{} \
             (held by a zero-order hold at {} s, {} as the stack runs it) is unstable: \
             eigenvalue z = {:.6} {:+.6}i has |z| = {:.6} >= 1 (s = ln z / T = {:.1} {:+.1}i \
             rad/s: {}); {} of {} eigenvalues are on or outside the unit circle. Redesign the \
             controller for the plant `supervisor rig show` prints",
            self.origin,
            self.rig,
            self.condition
                .as_ref()
                .map_or(String::new(), |c| format!(" {c}")),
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

/// An unstable eigenvalue `z = e^{sT}` in words.
pub fn describe_mode(s: C64, z: C64) -> String {
    let f = s.im.abs() / (2.0 * std::f64::consts::PI);
    if z.re < 0.0 && z.im.abs() <= 1e-9 * z.norm() {
        format!(
            "a mode that alternates sign every sample and grows at {:.1} 1/s",
            s.re
        )
    } else if s.im.abs() <= 1e-9 * s.norm().max(1.0) {
        format!("a mode growing at {:.1} 1/s without oscillating", s.re)
    } else {
        format!(
            "a mode growing at {:.1} 1/s, oscillating at {f:.1} Hz",
            s.re
        )
    }
}

/// The rig a controller is for.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigRef {
    pub kind: String,
    #[serde(default)]
    pub name: Option<String>,
    pub control_rate_hz: f64,
}

/// Where the controller came from: informational, never read by the
/// stack.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    #[serde(default)]
    pub method: Option<String>,
    #[serde(default)]
    pub created_by: Option<String>,
    /// The design's own numbers (`[provenance.design]`: a γ, a margin, the
    /// spin it was designed at), by name.
    #[serde(default)]
    pub design: std::collections::BTreeMap<String, f64>,
}

/// The named inputs and outputs, their units and operating values.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Signals {
    pub inputs: Vec<String>,
    pub input_units: Vec<String>,
    pub input_operating: Vec<f64>,
    pub outputs: Vec<String>,
    pub output_units: Vec<String>,
    pub output_operating: Vec<f64>,
}

/// A linear controller: as designed (continuous) and what runs (discrete).
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    pub signals: Signals,
    /// The continuous part and the method that discretises it.
    pub continuous: Option<(StateSpace, String)>,
    /// The discrete part and how it was obtained.
    pub discrete: Option<(StateSpace, String)>,
}

/// What a file holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Body {
    Linear(Box<Linear>),
    /// A rig's own law: its name and parameters, read by the rig.
    Law {
        name: String,
        table: toml::Table,
    },
}

/// A controller file in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerFile {
    pub rig: RigRef,
    pub provenance: Provenance,
    pub body: Body,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    format: String,
    version: u32,
    rig: RigRef,
    #[serde(default)]
    provenance: Provenance,
    #[serde(default)]
    signals: Option<Signals>,
    #[serde(default)]
    continuous: Option<RawPart>,
    #[serde(default)]
    discrete: Option<RawPart>,
    #[serde(default)]
    law: Option<toml::Table>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPart {
    #[serde(default)]
    method: Option<String>,
    #[serde(default)]
    sample_time_s: Option<f64>,
    #[serde(default)]
    a: Vec<Vec<f64>>,
    #[serde(default)]
    b: Vec<Vec<f64>>,
    #[serde(default)]
    c: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
}

/// The `format` a controller file's text declares, if it parses as TOML
/// and has one: how a rig tells this format from a file of its own.
pub fn declared_format(text: &str) -> Option<String> {
    let table: toml::Table = text.parse().ok()?;
    table.get("format")?.as_str().map(str::to_string)
}

/// A `--controller` file as a rig gets it.
#[derive(Debug, Clone)]
pub enum RigFile {
    /// A linear controller, checked against the rig's interface.
    Linear(Box<CheckedLinear>),
    /// A rig's own law, the file's kind and rate checked; the rig reads
    /// its parameters ([`ControllerFile::law`]).
    Law(Box<ControllerFile>),
    /// A file of another format (the rig's own, if it has one): its text.
    Other(String),
}

/// Reads `path` for a rig of interface `iface`.
pub fn load_for(path: &str, iface: &ControllerInterface) -> Result<RigFile, FileError> {
    from_text(&read_text(path)?, path, iface)
}

/// A file's text, named `origin` in messages, for a rig of interface
/// `iface`.
pub fn from_text(
    text: &str,
    origin: &str,
    iface: &ControllerInterface,
) -> Result<RigFile, FileError> {
    match declared_format(text) {
        Some(f) if f == FORMAT => {}
        _ => return Ok(RigFile::Other(text.to_string())),
    }
    let file = parse(text, origin)?;
    match &file.body {
        Body::Linear(lin) => Ok(RigFile::Linear(Box::new(check_linear(
            &file, lin, origin, iface,
        )?))),
        Body::Law { .. } => {
            check_rig(&file, origin, iface)?;
            Ok(RigFile::Law(Box::new(file)))
        }
    }
}

/// What `supervisor rig check` says of a file the rig accepted: for a
/// linear controller, its closed loops with the linearised plant; JSON,
/// and the text a person reads.
pub fn check_report(
    path: &str,
    iface: &ControllerInterface,
) -> Result<(serde_json::Value, String), FileError> {
    let pair = |z: &C64| serde_json::json!([z.re, z.im]);
    let mut text = String::new();
    let json = match load_for(path, iface)? {
        RigFile::Linear(k) => {
            let l = &k.sampled;
            let _ = writeln!(
                text,
                "{path}: a linear controller of {} states, accepted by rig '{}'",
                k.discrete.nstates(),
                iface.rig
            );
            let plants = std::iter::once(&iface.plant).chain(&iface.also_checked_at);
            for (l, plant) in std::iter::once(l).chain(&k.other_loops).zip(plants) {
                let at = plant
                    .condition
                    .as_ref()
                    .map_or(String::new(), |c| format!(" {c}"));
                let _ = writeln!(
                    text,
                    "sampled closed loop{at} ({} s, {}): spectral radius {:.6}, {} eigenvalues",
                    l.sample_time_s,
                    l.timing.name(),
                    l.spectral_radius(),
                    l.eigenvalues.len()
                );
            }
            if let Some(poles) = &k.continuous_poles {
                let _ = writeln!(text, "continuous closed-loop poles (rad/s):");
                for p in sorted(poles) {
                    let _ = writeln!(text, "  {:.6} {:+.6}i", p.re, p.im);
                }
            }
            serde_json::json!({
                "file": path,
                "rig": iface.rig,
                "kind": iface.kind,
                "body": "linear",
                "states": k.discrete.nstates(),
                "sample_time_s": l.sample_time_s,
                "timing": l.timing.name(),
                "spectral_radius": l.spectral_radius(),
                "sampled_eigenvalues": sorted(&l.eigenvalues).iter().map(pair).collect::<Vec<_>>(),
                "continuous_poles": k.continuous_poles.as_ref().map(|p| sorted(p).iter().map(pair).collect::<Vec<_>>()),
                "condition": iface.plant.condition,
                "other_loops": k.other_loops.iter().zip(&iface.also_checked_at).map(|(l, p)| serde_json::json!({
                    "condition": p.condition,
                    "spectral_radius": l.spectral_radius(),
                })).collect::<Vec<_>>(),
            })
        }
        RigFile::Law(file) => {
            let name = match &file.body {
                Body::Law { name, .. } => name.clone(),
                Body::Linear(_) => String::new(),
            };
            let _ = writeln!(
                text,
                "{path}: law {name:?} of rig '{}', accepted",
                iface.rig
            );
            serde_json::json!({ "file": path, "rig": iface.rig, "kind": iface.kind, "body": "law", "law": name })
        }
        RigFile::Other(_) => {
            let _ = writeln!(
                text,
                "{path}: a file of the own format of rig '{}', accepted",
                iface.rig
            );
            serde_json::json!({ "file": path, "rig": iface.rig, "kind": iface.kind, "body": "own" })
        }
    };
    Ok((json, text))
}

/// Poles by real part, then imaginary part.
fn sorted(p: &[C64]) -> Vec<C64> {
    let mut v = p.to_vec();
    v.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    v
}

/// The error for a file a rig cannot read: `what` says what it takes.
pub fn not_for_rig(path: &str, iface: &ControllerInterface, what: &str) -> FileError {
    FileError::Invalid {
        origin: path.to_string(),
        field: "format".to_string(),
        value: "(not a controller file of this rig)".to_string(),
        why: format!(
            "cannot run on rig '{}' ({}): it takes {what}; `supervisor design --rig {} --out \
             FILE` writes one",
            iface.rig, iface.kind, iface.kind
        ),
    }
}

/// The parameters of law `name` of a `[law]` file (all but `name`), read
/// into `T` (whose serde attributes refuse unknown fields).
pub fn law_params<T: serde::de::DeserializeOwned>(
    file: &ControllerFile,
    origin: &str,
    iface: &ControllerInterface,
    name: &str,
) -> Result<T, FileError> {
    let table = file.law(name).ok_or_else(|| FileError::Invalid {
        origin: origin.to_string(),
        field: "law.name".to_string(),
        value: match &file.body {
            Body::Law { name, .. } => format!("{name:?}"),
            Body::Linear(_) => "(none)".to_string(),
        },
        why: format!("is not a law of rig '{}': it runs {name:?}", iface.rig),
    })?;
    let mut params = table.clone();
    params.remove("name");
    params
        .try_into()
        .map_err(|e: toml::de::Error| FileError::Parse {
            origin: origin.to_string(),
            message: format!("[law]: {}", e.message()),
        })
}

/// Reads a file: its text and how to name it.
pub fn read_text(path: &str) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|error| FileError::Read {
        path: path.to_string(),
        error,
    })
}

/// Parses everything that needs no rig: syntax and fields, shapes and
/// finiteness, sample time against the file's own rate, and that a
/// discrete part is the transform its method names.
pub fn parse(text: &str, origin: &str) -> Result<ControllerFile, FileError> {
    let raw: RawFile = toml::from_str(text).map_err(|e| FileError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })?;
    let invalid = |field: &str, value: String, why: String| FileError::Invalid {
        origin: origin.to_string(),
        field: field.to_string(),
        value,
        why,
    };
    if raw.format != FORMAT {
        return Err(invalid(
            "format",
            format!("{:?}", raw.format),
            format!("is not a controller file of this format (format = {FORMAT:?})"),
        ));
    }
    if raw.version != VERSION {
        return Err(invalid(
            "version",
            raw.version.to_string(),
            format!("is not supported: this loader reads version {VERSION}"),
        ));
    }
    let rate = raw.rig.control_rate_hz;
    if !rate.is_finite() || rate <= 0.0 {
        return Err(invalid(
            "rig.control_rate_hz",
            rate.to_string(),
            "must be a positive, finite number".to_string(),
        ));
    }
    let body = match (raw.law, raw.signals) {
        (Some(table), None) if raw.continuous.is_none() && raw.discrete.is_none() => {
            let name = match table.get("name").and_then(|v| v.as_str()) {
                Some(n) => n.to_string(),
                None => {
                    return Err(invalid(
                        "law.name",
                        "(missing)".to_string(),
                        "must name the rig's law (`supervisor rig show` lists its laws)"
                            .to_string(),
                    ))
                }
            };
            Body::Law { name, table }
        }
        (Some(_), _) => {
            return Err(invalid(
                "law",
                "(a table)".to_string(),
                "cannot stand beside [signals], [continuous] or [discrete]: a file holds a \
                 rig's law or a linear controller"
                    .to_string(),
            ))
        }
        (None, None) => {
            return Err(invalid(
                "signals",
                "(missing)".to_string(),
                "is needed: a linear controller names its inputs and outputs".to_string(),
            ))
        }
        (None, Some(signals)) => Body::Linear(Box::new(linear(
            origin,
            rate,
            signals,
            raw.continuous,
            raw.discrete,
        )?)),
    };
    Ok(ControllerFile {
        rig: raw.rig,
        provenance: raw.provenance,
        body,
    })
}

fn linear(
    origin: &str,
    rate: f64,
    signals: Signals,
    continuous: Option<RawPart>,
    discrete: Option<RawPart>,
) -> Result<Linear, FileError> {
    let invalid = |field: &str, value: String, why: String| FileError::Invalid {
        origin: origin.to_string(),
        field: field.to_string(),
        value,
        why,
    };
    let (m, p) = (signals.inputs.len(), signals.outputs.len());
    for (field, len, want) in [
        ("signals.input_units", signals.input_units.len(), m),
        ("signals.input_operating", signals.input_operating.len(), m),
        ("signals.output_units", signals.output_units.len(), p),
        (
            "signals.output_operating",
            signals.output_operating.len(),
            p,
        ),
    ] {
        if len != want {
            return Err(invalid(
                field,
                format!("({len} entries)"),
                format!("must have one entry per name ({want})"),
            ));
        }
    }
    for (field, values) in [
        ("signals.input_operating", &signals.input_operating),
        ("signals.output_operating", &signals.output_operating),
    ] {
        if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(
                &format!("{field}[{i}]"),
                v.to_string(),
                "is not a finite number".to_string(),
            ));
        }
    }
    let ts = 1.0 / rate;
    let continuous = match continuous {
        None => None,
        Some(part) => {
            let method = part.method.clone().unwrap_or_default();
            if !CONTINUOUS_METHODS.contains(&method.as_str()) {
                return Err(invalid(
                    "continuous.method",
                    format!("{method:?}"),
                    format!(
                        "must be one of {CONTINUOUS_METHODS:?}: how the stack discretises the \
                         controller at the control rate"
                    ),
                ));
            }
            if let Some(t) = part.sample_time_s {
                return Err(invalid(
                    "continuous.sample_time_s",
                    t.to_string(),
                    "has no meaning for a continuous part; put it in [discrete]".to_string(),
                ));
            }
            let (a, b, c, d) = matrices(origin, "continuous", &part, m, p)?;
            let ss = StateSpace::new(a, b, c, d).map_err(|e| FileError::Check {
                origin: origin.to_string(),
                message: format!("[continuous]: {e}"),
            })?;
            Some((ss, method))
        }
    };
    let discrete = match discrete {
        None => None,
        Some(part) => {
            let method = part.method.clone().unwrap_or_else(|| "direct".to_string());
            if !DISCRETE_METHODS.contains(&method.as_str()) {
                return Err(invalid(
                    "discrete.method",
                    format!("{method:?}"),
                    format!("must be one of {DISCRETE_METHODS:?}"),
                ));
            }
            if method != "direct" && continuous.is_none() {
                return Err(invalid(
                    "discrete.method",
                    format!("{method:?}"),
                    "names a transform of a [continuous] part the file does not have; name it \
                     \"direct\""
                        .to_string(),
                ));
            }
            let t = part.sample_time_s.unwrap_or(f64::NAN);
            if !t.is_finite() || t <= 0.0 || (t * rate - 1.0).abs() > 1e-9 {
                return Err(invalid(
                    "discrete.sample_time_s",
                    t.to_string(),
                    format!(
                        "must be 1 / rig.control_rate_hz = {ts} s: the controller runs once per \
                         control period"
                    ),
                ));
            }
            let (a, b, c, d) = matrices(origin, "discrete", &part, m, p)?;
            let ss = StateSpace::new_discrete(a, b, c, d, ts).map_err(|e| FileError::Check {
                origin: origin.to_string(),
                message: format!("[discrete]: {e}"),
            })?;
            Some((ss, method))
        }
    };
    if continuous.is_none() && discrete.is_none() {
        return Err(invalid(
            "continuous",
            "(missing)".to_string(),
            "or [discrete] is needed: the controller's matrices".to_string(),
        ));
    }
    let lin = Linear {
        signals,
        continuous,
        discrete,
    };
    if let (Some((c, _)), Some((d, method))) = (&lin.continuous, &lin.discrete) {
        if method != "direct" {
            let want = discretise(c, method, ts).map_err(|e| FileError::Check {
                origin: origin.to_string(),
                message: format!("cannot discretise [continuous] by {method}: {e}"),
            })?;
            check_same_response(&want, d, ts).map_err(|(difference, frequency_hz)| {
                FileError::Inconsistent {
                    origin: origin.to_string(),
                    method: method.clone(),
                    sample_time_s: ts,
                    difference,
                    frequency_hz,
                }
            })?;
        }
    }
    Ok(lin)
}

fn discretise(c: &StateSpace, method: &str, ts: f64) -> crate::lti::Result<StateSpace> {
    match method {
        "zoh" => c2d_zoh(c, ts),
        _ => c2d_tustin(c, ts, None),
    }
}

/// Two discrete systems against each other by frequency response
/// (independent of the realisation), from 0.1 Hz to 90 % of the Nyquist
/// frequency: `Err((relative difference, Hz))` where they differ by more
/// than 1e-6.
pub fn check_same_response(want: &StateSpace, got: &StateSpace, ts: f64) -> Result<(), (f64, f64)> {
    let nyquist = 0.5 / ts;
    let (f0, f1) = (0.1f64, 0.9 * nyquist);
    let points = 24;
    for i in 0..points {
        let f = f0 * (f1 / f0).powf(i as f64 / (points - 1) as f64);
        let w = 2.0 * std::f64::consts::PI * f;
        let (kw, kg) = match (want.freq_resp(w), got.freq_resp(w)) {
            (Ok(a), Ok(b)) => (a, b),
            // On a pole of one of them: the other must have it too; compare elsewhere.
            _ => continue,
        };
        let scale = kw.iter().map(|z: &C64| z.norm()).fold(0.0, f64::max);
        let diff = (&kw - &kg).iter().map(|z| z.norm()).fold(0.0, f64::max);
        let rel = if scale == 0.0 && diff == 0.0 {
            0.0
        } else {
            diff / scale.max(f64::MIN_POSITIVE)
        };
        if rel.is_nan() || rel > 1e-6 {
            return Err((rel, f));
        }
    }
    Ok(())
}

/// A state space as its four matrices `(A, B, C, D)`.
pub type Abcd = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// `[section] a, b, c, d` as matrices: rows of equal length, `A` n×n,
/// `B` n×m, `C` p×n, `D` p×m, finite entries. With no states, `a`, `b`
/// and `c` may be left out (or `c` given as p empty rows).
fn matrices(
    origin: &str,
    section: &str,
    part: &RawPart,
    m: usize,
    p: usize,
) -> Result<Abcd, FileError> {
    let n = part.a.len();
    let empty_c: Vec<Vec<f64>> = vec![Vec::new(); p];
    let c = if n == 0 && part.c.is_empty() {
        &empty_c
    } else {
        &part.c
    };
    let specs = [
        (
            "a",
            &part.a,
            n,
            n,
            "A is square, one row and column per controller state",
        ),
        (
            "b",
            &part.b,
            n,
            m,
            "B has a row per state of A and a column per input",
        ),
        (
            "c",
            c,
            p,
            n,
            "C has a row per output and a column per state of A",
        ),
        (
            "d",
            &part.d,
            p,
            m,
            "D has a row per output and a column per input",
        ),
    ];
    let mut out: Vec<DMatrix<f64>> = Vec::with_capacity(4);
    for (key, rows, want_r, want_c, why) in specs {
        out.push(matrix(
            origin,
            &format!("{section}.{key}"),
            rows,
            want_r,
            want_c,
            why,
            n,
        )?);
    }
    let d = out.pop().unwrap_or_default();
    let c = out.pop().unwrap_or_default();
    let b = out.pop().unwrap_or_default();
    let a = out.pop().unwrap_or_default();
    Ok((a, b, c, d))
}

/// One matrix of a file: rows of equal length, `want_r` × `want_c`, finite
/// entries; `why` says what the shape is for, `n` the states of `A`.
pub(crate) fn matrix(
    origin: &str,
    name: &str,
    rows: &[Vec<f64>],
    want_r: usize,
    want_c: usize,
    why: &str,
    n: usize,
) -> Result<DMatrix<f64>, FileError> {
    let cols = rows.first().map_or(want_c, |r| r.len());
    if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
        return Err(FileError::Ragged {
            origin: origin.to_string(),
            matrix: name.to_string(),
            row,
            len: r.len(),
            expected: cols,
        });
    }
    if rows.len() != want_r || cols != want_c {
        let key = name.rsplit('.').next().unwrap_or(name);
        let section = name.split('.').next().unwrap_or(name);
        return Err(FileError::Shape {
            origin: origin.to_string(),
            matrix: name.to_string(),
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
            return Err(FileError::NotFinite {
                origin: origin.to_string(),
                matrix: name.to_string(),
                row: r,
                col: c,
                value,
            });
        }
    }
    Ok(DMatrix::from_fn(want_r, want_c, |r, c| rows[r][c]))
}

/// Where an input of the controller comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// The measurement's value at this index of the interface's list.
    Measurement(usize),
    /// The reference that comes with the measurement.
    Reference,
}

/// A linear controller checked against a rig: what runs, wired to the
/// rig's signals, and the loop it was judged by.
#[derive(Debug, Clone)]
pub struct CheckedLinear {
    pub origin: String,
    /// What runs, at the control rate.
    pub discrete: StateSpace,
    pub inputs: Vec<Input>,
    /// For each of the interface's commands, the controller output it is.
    pub outputs: Vec<usize>,
    pub input_operating: Vec<f64>,
    pub output_operating: Vec<f64>,
    /// The sampled closed loop with the rig's linearised plant.
    pub sampled: SampledLoop,
    /// The sampled closed loops with its plants at the interface's other
    /// conditions (`also_checked_at`), in its order.
    pub other_loops: Vec<SampledLoop>,
    /// The continuous closed loop's poles, for a file with a continuous part.
    pub continuous_poles: Option<Vec<C64>>,
}

/// Checks a parsed file's kind and rate against the rig's.
pub fn check_rig(
    file: &ControllerFile,
    origin: &str,
    iface: &ControllerInterface,
) -> Result<(), FileError> {
    if file.rig.kind != iface.kind {
        return Err(FileError::Invalid {
            origin: origin.to_string(),
            field: "rig.kind".to_string(),
            value: format!("{:?}", file.rig.kind),
            why: format!(
                "is another kind of rig: this one is a {} rig ('{}'); write the controller for \
                 it (`supervisor rig show {}`)",
                iface.kind, iface.rig, iface.kind
            ),
        });
    }
    if (file.rig.control_rate_hz / iface.rate_hz - 1.0).abs() > 1e-9 {
        return Err(FileError::Invalid {
            origin: origin.to_string(),
            field: "rig.control_rate_hz".to_string(),
            value: file.rig.control_rate_hz.to_string(),
            why: format!(
                "differs from the control rate of rig '{}', {} Hz: discretise the controller at the \
                 rate the rig runs it",
                iface.rig, iface.rate_hz
            ),
        });
    }
    Ok(())
}

/// Checks a linear controller against the rig's interface and closes the
/// loop with its linearised plant.
pub fn check_linear(
    file: &ControllerFile,
    lin: &Linear,
    origin: &str,
    iface: &ControllerInterface,
) -> Result<CheckedLinear, FileError> {
    check_rig(file, origin, iface)?;
    let invalid = |field: String, value: String, why: String| FileError::Invalid {
        origin: origin.to_string(),
        field,
        value,
        why,
    };
    let s = &lin.signals;
    let names = |signals: &[Signal]| -> String {
        signals
            .iter()
            .map(|x| x.name)
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut inputs = Vec::with_capacity(s.inputs.len());
    for (i, name) in s.inputs.iter().enumerate() {
        let (input, signal) = match iface.measurements.iter().position(|m| m.name == name) {
            Some(j) => (Input::Measurement(j), &iface.measurements[j]),
            None => match &iface.reference {
                Some(r) if r.name == name => (Input::Reference, r),
                _ => {
                    let reference = iface
                        .reference
                        .as_ref()
                        .map_or(String::new(), |r| format!(" and the reference {}", r.name));
                    return Err(invalid(
                        format!("signals.inputs[{i}]"),
                        format!("{name:?}"),
                        format!(
                            "is not a signal of rig '{}': a controller reads its measurements \
                             ({}){reference}",
                            iface.rig,
                            names(&iface.measurements)
                        ),
                    ));
                }
            },
        };
        if inputs.contains(&input) {
            return Err(invalid(
                format!("signals.inputs[{i}]"),
                format!("{name:?}"),
                "is named twice".to_string(),
            ));
        }
        if s.input_units[i] != signal.unit {
            return Err(invalid(
                format!("signals.input_units[{i}]"),
                format!("{:?}", s.input_units[i]),
                format!("must be {:?}, the unit of {name}", signal.unit),
            ));
        }
        inputs.push(input);
    }
    let mut outputs = Vec::with_capacity(iface.commands.len());
    for (i, name) in s.outputs.iter().enumerate() {
        match iface.commands.iter().find(|c| c.name == name) {
            None => {
                return Err(invalid(
                    format!("signals.outputs[{i}]"),
                    format!("{name:?}"),
                    format!(
                        "is not a command of rig '{}': a controller writes {}",
                        iface.rig,
                        names(&iface.commands)
                    ),
                ))
            }
            Some(c) if s.output_units[i] != c.unit => {
                return Err(invalid(
                    format!("signals.output_units[{i}]"),
                    format!("{:?}", s.output_units[i]),
                    format!("must be {:?}, the unit of {name}", c.unit),
                ))
            }
            Some(_) => {}
        }
    }
    for c in &iface.commands {
        let at: Vec<usize> = (0..s.outputs.len())
            .filter(|&i| s.outputs[i] == c.name)
            .collect();
        if at.len() != 1 {
            return Err(invalid(
                "signals.outputs".to_string(),
                format!("{:?}", s.outputs),
                format!(
                    "must name each command of rig '{}' once ({}); {} is named {} times",
                    iface.rig,
                    names(&iface.commands),
                    c.name,
                    at.len()
                ),
            ));
        }
        outputs.push(at[0]);
    }
    let ts = 1.0 / iface.rate_hz;
    let discrete = match (&lin.discrete, &lin.continuous) {
        (Some((d, _)), _) => d.clone(),
        (None, Some((c, method))) => discretise(c, method, ts).map_err(|e| FileError::Check {
            origin: origin.to_string(),
            message: format!("cannot discretise [continuous] by {method} at {ts} s: {e}"),
        })?,
        (None, None) => {
            return Err(FileError::Check {
                origin: origin.to_string(),
                message: "has neither [continuous] nor [discrete]".to_string(),
            })
        }
    };
    let plant = iface.plant.state_space().map_err(|e| FileError::Check {
        origin: origin.to_string(),
        message: format!("the linearised plant of rig '{}': {e}", iface.rig),
    })?;
    let (ac, bc, cc, dc) = feedback_part(&discrete, &inputs, &outputs, iface.measurements.len());
    let mut loops = stable_loops(origin, iface, (&ac, &bc, &cc, &dc))?;
    let sampled = loops.remove(0);
    let continuous_poles = match &lin.continuous {
        None => None,
        Some((c, _)) => {
            let (a, b, cm, d) = feedback_part(c, &inputs, &outputs, iface.measurements.len());
            let k = StateSpace::new(a, b, cm, d).map_err(|e| FileError::Check {
                origin: origin.to_string(),
                message: format!("[continuous]: {e}"),
            })?;
            Some(
                sampled::continuous_loop_poles(&plant, &k).map_err(|e| FileError::Check {
                    origin: origin.to_string(),
                    message: format!("continuous closed-loop poles: {e}"),
                })?,
            )
        }
    };
    Ok(CheckedLinear {
        origin: origin.to_string(),
        discrete,
        inputs,
        outputs,
        input_operating: s.input_operating.clone(),
        output_operating: s.output_operating.clone(),
        sampled,
        other_loops: loops,
        continuous_poles,
    })
}

/// The sampled closed loops of controller `k` (in the interface's signals)
/// with the rig's plant at its operating point and at each of its other
/// conditions, all stable; refuses the first that is not.
fn stable_loops(
    origin: &str,
    iface: &ControllerInterface,
    k: (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
) -> Result<Vec<SampledLoop>, FileError> {
    let ts = 1.0 / iface.rate_hz;
    let mut loops = Vec::new();
    for plant in std::iter::once(&iface.plant).chain(&iface.also_checked_at) {
        let condition = plant.condition.as_deref();
        let at = condition.map_or(String::new(), |c| format!(" {c}"));
        let plant = plant.state_space().map_err(|e| FileError::Check {
            origin: origin.to_string(),
            message: format!("the linearised plant of rig '{}'{at}: {e}", iface.rig),
        })?;
        let l =
            sampled::sampled_loop(&plant, k, ts, CHECK_TIMING).map_err(|e| FileError::Check {
                origin: origin.to_string(),
                message: format!("closed-loop eigenvalues{at}: {e}"),
            })?;
        if !l.is_stable() {
            return Err(FileError::Unstable(Box::new(UnstableLoop::of(
                origin, &iface.rig, condition, &l,
            ))));
        }
        loops.push(l);
    }
    Ok(loops)
}

/// Checks a static law `u - u0 = D (y - y0)` of the interface's
/// measurements and commands (a rig's own law, in its feedback part)
/// by its sampled closed loop with the linearised plant.
pub fn check_static(
    origin: &str,
    iface: &ControllerInterface,
    d: &DMatrix<f64>,
) -> Result<SampledLoop, FileError> {
    let (a, b, c) = (
        DMatrix::zeros(0, 0),
        DMatrix::zeros(0, d.ncols()),
        DMatrix::zeros(d.nrows(), 0),
    );
    check_discrete(origin, iface, &(a, b, c, d.clone()))
}

/// Checks a discrete law of the interface's measurements and commands, in
/// deviations, run at the control rate (a rig's own law with states of
/// its own), by its sampled closed loops with the linearised plant.
pub fn check_discrete(
    origin: &str,
    iface: &ControllerInterface,
    k: &Abcd,
) -> Result<SampledLoop, FileError> {
    Ok(stable_loops(origin, iface, (&k.0, &k.1, &k.2, &k.3))?.remove(0))
}

/// `[provenance] created_by` of the files this program writes.
pub fn created_by() -> String {
    format!("supervisor design (maglev {})", env!("CARGO_PKG_VERSION"))
}

/// The part of controller `k` that closes the loop: from the interface's
/// `ny` measurements (a reference input left out, a measurement it does
/// not read given a zero column) to the interface's commands, in order.
fn feedback_part(k: &StateSpace, inputs: &[Input], outputs: &[usize], ny: usize) -> Abcd {
    let n = k.nstates();
    let nu = outputs.len();
    let mut b = DMatrix::zeros(n, ny);
    let mut d = DMatrix::zeros(nu, ny);
    for (q, input) in inputs.iter().enumerate() {
        if let Input::Measurement(j) = input {
            b.set_column(*j, &k.b().column(q));
            for (i, &r) in outputs.iter().enumerate() {
                d[(i, *j)] = k.d()[(r, q)];
            }
        }
    }
    let mut c = DMatrix::zeros(nu, n);
    for (i, &r) in outputs.iter().enumerate() {
        c.set_row(i, &k.c().row(r));
    }
    (k.a().clone(), b, c, d)
}

/// A checked linear controller as a control process runs it: inputs and
/// outputs in the interface's signals, every buffer made here, so a step
/// allocates nothing.
#[derive(Debug, Clone)]
pub struct LinearLaw {
    runner: Runner,
    inputs: Vec<Input>,
    outputs: Vec<usize>,
    y0: Vec<f64>,
    u0: Vec<f64>,
    y: Vec<f64>,
    u: Vec<f64>,
}

impl LinearLaw {
    pub fn new(k: &CheckedLinear) -> LinearLaw {
        let d = &k.discrete;
        LinearLaw {
            runner: Runner::from_matrices(d.a(), d.b(), d.c(), d.d()),
            inputs: k.inputs.clone(),
            outputs: k.outputs.clone(),
            y0: k.input_operating.clone(),
            u0: k.output_operating.clone(),
            y: vec![0.0; k.inputs.len()],
            u: vec![0.0; k.outputs.len()],
        }
    }

    /// Back to a zero state, as it started.
    pub fn reset(&mut self) {
        self.runner.reset();
    }

    /// One control period: the commands, in the interface's order, for
    /// the interface's measurements and the reference; `None` (and the
    /// state kept) when an input or a command is not finite.
    pub fn step(&mut self, measurements: &[f64], reference: f64) -> Option<&[f64]> {
        for (i, input) in self.inputs.iter().enumerate() {
            let v = match input {
                Input::Measurement(j) => measurements.get(*j).copied().unwrap_or(f64::NAN),
                Input::Reference => reference,
            };
            if !v.is_finite() {
                return None;
            }
            self.y[i] = v - self.y0[i];
        }
        let u = self.runner.step(&self.y);
        for (i, &r) in self.outputs.iter().enumerate() {
            self.u[i] = self.u0[r] + u[r];
        }
        self.u.iter().all(|v| v.is_finite()).then_some(&self.u[..])
    }
}

// ---------------------------------------------------------------------------
// Writing

impl CheckedLinear {
    /// What runs, from the interface's `measurements` measurements (in
    /// their order; a reference input left out) to its commands: the part
    /// that closes the loop.
    pub fn feedback(&self, measurements: usize) -> Abcd {
        feedback_part(&self.discrete, &self.inputs, &self.outputs, measurements)
    }
}

impl ControllerFile {
    /// The file's text (TOML), preceded by `header` (comment lines).
    pub fn to_toml(&self, header: &str) -> String {
        let mut s = String::new();
        for line in header.lines() {
            let _ = writeln!(s, "# {line}");
        }
        s.push('\n');
        let _ = writeln!(s, "format = {}", toml_str(FORMAT));
        let _ = writeln!(s, "version = {VERSION}\n");
        s.push_str("[rig]\n");
        let _ = writeln!(s, "kind = {}", toml_str(&self.rig.kind));
        if let Some(n) = &self.rig.name {
            let _ = writeln!(s, "name = {}", toml_str(n));
        }
        let _ = writeln!(
            s,
            "control_rate_hz = {}",
            toml_f64(self.rig.control_rate_hz)
        );
        let p = &self.provenance;
        if p.method.is_some() || p.created_by.is_some() || !p.design.is_empty() {
            s.push_str("\n[provenance]\n");
            if let Some(m) = &p.method {
                let _ = writeln!(s, "method = {}", toml_str(m));
            }
            if let Some(c) = &p.created_by {
                let _ = writeln!(s, "created_by = {}", toml_str(c));
            }
            if !p.design.is_empty() {
                s.push_str("\n[provenance.design]\n");
                for (k, v) in &p.design {
                    let _ = writeln!(s, "{} = {}", toml_key(k), toml_f64(*v));
                }
            }
        }
        match &self.body {
            Body::Law { table, .. } => {
                s.push_str("\n[law]\n");
                // `name` first, then the parameters in the table's order.
                if let Some(n) = table.get("name") {
                    let _ = writeln!(s, "name = {n}");
                }
                for (k, v) in table.iter().filter(|(k, _)| *k != "name") {
                    let value = match v.as_float() {
                        Some(f) => toml_f64(f),
                        None => v.to_string(),
                    };
                    let _ = writeln!(s, "{k} = {value}");
                }
            }
            Body::Linear(lin) => {
                let g = &lin.signals;
                s.push_str("\n[signals]\n");
                let _ = writeln!(s, "inputs = {}", toml_str_list(&g.inputs));
                let _ = writeln!(s, "input_units = {}", toml_str_list(&g.input_units));
                let _ = writeln!(s, "input_operating = {}", toml_f64_list(&g.input_operating));
                let _ = writeln!(s, "outputs = {}", toml_str_list(&g.outputs));
                let _ = writeln!(s, "output_units = {}", toml_str_list(&g.output_units));
                let _ = writeln!(
                    s,
                    "output_operating = {}",
                    toml_f64_list(&g.output_operating)
                );
                if let Some((c, method)) = &lin.continuous {
                    let _ = writeln!(s, "\n[continuous]  # {} states", c.nstates());
                    let _ = writeln!(s, "method = {}", toml_str(method));
                    write_abcd(&mut s, c);
                }
                if let Some((d, method)) = &lin.discrete {
                    let _ = writeln!(s, "\n[discrete]  # {} states", d.nstates());
                    let _ = writeln!(s, "method = {}", toml_str(method));
                    let ts = d.sample_time().unwrap_or(1.0 / self.rig.control_rate_hz);
                    let _ = writeln!(s, "sample_time_s = {}", toml_f64(ts));
                    write_abcd(&mut s, d);
                }
            }
        }
        s
    }

    /// The law's parameters as a rig reads them: `Some` for a `[law]`
    /// file of that name.
    pub fn law(&self, name: &str) -> Option<&toml::Table> {
        match &self.body {
            Body::Law { name: n, table } if n == name => Some(table),
            _ => None,
        }
    }
}

fn write_abcd(s: &mut String, k: &StateSpace) {
    write_matrix(s, "a", k.a());
    write_matrix(s, "b", k.b());
    write_matrix(s, "c", k.c());
    write_matrix(s, "d", k.d());
}

/// A bare key as is, anything else quoted.
fn toml_key(k: &str) -> String {
    let bare = !k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if bare {
        k.to_string()
    } else {
        toml_str(k)
    }
}

pub(crate) fn toml_str(v: &str) -> String {
    toml::Value::String(v.to_string()).to_string()
}

pub(crate) fn toml_str_list<S: AsRef<str>>(v: &[S]) -> String {
    let items: Vec<String> = v.iter().map(|x| toml_str(x.as_ref())).collect();
    format!("[{}]", items.join(", "))
}

fn toml_f64_list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| toml_f64(*x)).collect();
    format!("[{}]", items.join(", "))
}

/// Shortest round-trip form, always a TOML float.
pub(crate) fn toml_f64(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v:e}")
    }
}

/// A matrix as an array of rows, one row per line.
pub(crate) fn write_matrix(s: &mut String, key: &str, m: &DMatrix<f64>) {
    let _ = writeln!(s, "{key} = [  # {}x{}", m.nrows(), m.ncols());
    for r in 0..m.nrows() {
        let row: Vec<String> = (0..m.ncols()).map(|c| toml_f64(m[(r, c)])).collect();
        let _ = writeln!(s, "  [{}],", row.join(", "));
    }
    s.push_str("]\n");
}
