//! What every rig file (TOML) shares: its `[rig]` section and kind, the
//! error every kind's checks report, and the optional real-time and
//! supervision sections. Each kind's own sections live in its folder
//! under `rigs/`. Unknown fields and non-physical values are refused with
//! the field's name, so that a typo never runs a rig with a default in
//! its place.

use serde::{Deserialize, Serialize};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RigError {
    #[error("cannot read rig file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("rig file {origin} is malformed: {message}")]
    Parse { origin: String, message: String },
    #[error("rig file {origin}: {field} = {value} {why}")]
    Invalid {
        origin: String,
        field: &'static str,
        value: String,
        why: String,
    },
    #[error("no rig named '{0}': give a path to a rig file, or one of: {1}")]
    UnknownName(String, String),
    #[error("rig {origin} is a {found} rig; {wanted}")]
    WrongKind {
        origin: String,
        found: &'static str,
        wanted: String,
    },
}

impl RigError {
    /// A field of rig file `origin` whose `value` is refused, and why: the
    /// one constructor every kind of rig file validates with.
    pub fn invalid(origin: &str, field: &'static str, value: f64, why: &str) -> RigError {
        RigError::Invalid {
            origin: origin.to_string(),
            field,
            value: format!("{value}"),
            why: why.to_string(),
        }
    }
}

/// What each number of a list in a rig file must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    Positive,
    NonNegative,
    Finite,
}

impl Bound {
    fn holds(self, v: f64) -> bool {
        match self {
            Bound::Positive => v.is_finite() && v > 0.0,
            Bound::NonNegative => v.is_finite() && v >= 0.0,
            Bound::Finite => v.is_finite(),
        }
    }

    fn why(self) -> &'static str {
        match self {
            Bound::Positive => "must be a positive, finite number",
            Bound::NonNegative => "must be a finite number, zero or more",
            Bound::Finite => "must be finite",
        }
    }
}

/// The first of `fields` (name, value) of rig file `origin` that breaks
/// `bound`, as the error that names it: one rule table of a kind's checks.
pub fn check_bound(
    origin: &str,
    bound: Bound,
    fields: &[(&'static str, f64)],
) -> Result<(), RigError> {
    match fields.iter().find(|(_, v)| !bound.holds(*v)) {
        Some(&(field, v)) => Err(RigError::invalid(origin, field, v, bound.why())),
        None => Ok(()),
    }
}

/// Restart policy: a child that exits, or whose samples stop advancing for
/// `stall_ms` while its inputs arrive, is restarted at once if it had run
/// healthy for `healthy_s`, else after `backoff_ms` doubling with each
/// failure since; a child that fails more than `max_restarts` times
/// within `restart_window_s` stops the run.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisionSection {
    /// Longer than the host's own stalls (up to about 130 ms on these VMs),
    /// which freeze every process alike.
    pub stall_ms: f64,
    /// Restarts of one child allowed within `restart_window_s`.
    pub max_restarts: u32,
    pub restart_window_s: f64,
    pub backoff_ms: f64,
    /// Running this long without a fault resets a child's backoff: a
    /// child that fails later than this is no crash loop, and a longer
    /// time doubles the backoff of a child killed twice by chance (a soak
    /// with 10 s: recovery p99 3.5 s, docs/timing.md).
    pub healthy_s: f64,
}

impl Default for SupervisionSection {
    fn default() -> Self {
        SupervisionSection {
            stall_ms: 500.0,
            max_restarts: 3,
            restart_window_s: 60.0,
            backoff_ms: 100.0,
            healthy_s: 2.0,
        }
    }
}

/// The slowest input the real-time watch sees, Hz: the supervisor's drive
/// and every child's output arrive at least this often.
pub const SLOWEST_INPUT_HZ: f64 = 500.0;

/// The shortest `stall_ms`: the watch takes an input as stopped once it is
/// older than a quarter of `stall_ms`, so a quarter must span several of
/// the slowest input's periods (5), or the gap between two samples would
/// read as a stop and a child as stalled.
pub const MIN_STALL_MS: f64 = 4.0 * 5.0 * 1e3 / SLOWEST_INPUT_HZ;

impl SupervisionSection {
    /// Checks the section of rig file `origin`.
    pub fn validate(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        // (field, value, seconds per unit): at most a day, longer is a
        // typo, and its nanoseconds must fit the clock.
        for (field, v, unit_s) in [
            ("supervision.stall_ms", self.stall_ms, 1e-3),
            ("supervision.backoff_ms", self.backoff_ms, 1e-3),
            ("supervision.restart_window_s", self.restart_window_s, 1.0),
            ("supervision.healthy_s", self.healthy_s, 1.0),
        ] {
            if !v.is_finite() || v <= 0.0 || v * unit_s > 86_400.0 {
                return Err(invalid(
                    field,
                    v,
                    "must be a positive duration of at most a day",
                ));
            }
        }
        if self.stall_ms < MIN_STALL_MS {
            return Err(invalid(
                "supervision.stall_ms",
                self.stall_ms,
                &format!(
                    "must be at least {MIN_STALL_MS} ms: the watch takes an input as stopped after a quarter of it, and inputs arrive every {} ms, so a shorter one would take the gap between two samples for a stall",
                    1e3 / SLOWEST_INPUT_HZ
                ),
            ));
        }
        Ok(())
    }
}

/// SCHED_FIFO priority of the children's loops and the cores they use:
/// the plant on the first, sensor and controller on the second.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    pub priority: i32,
    pub cores: Vec<usize>,
}

impl RealtimeSection {
    /// Checks the section of rig file `origin`.
    pub fn validate(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        if !(1..=99).contains(&self.priority) {
            return Err(invalid(
                "realtime.priority",
                self.priority as f64,
                "must be a SCHED_FIFO priority, 1 to 99",
            ));
        }
        if self.cores.is_empty() {
            return Err(invalid(
                "realtime.cores",
                0.0,
                "must name at least one core, e.g. [0, 1]",
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    pub name: String,
    pub kind: RigKind,
}

/// The kinds are declared once, in `rigs/kind.rs`.
pub use crate::rigs::kind::RigKind;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bound_names_the_first_field_that_breaks_it() {
        let fields = [("a", 1.0), ("b", 0.0), ("c", f64::NAN)];
        let named = |bound| match check_bound("r.toml", bound, &fields) {
            Err(RigError::Invalid { field, why, .. }) => Some((field, why)),
            _ => None,
        };
        assert_eq!(
            named(Bound::Positive),
            Some(("b", "must be a positive, finite number".to_string()))
        );
        assert_eq!(named(Bound::NonNegative).map(|n| n.0), Some("c"));
        assert_eq!(named(Bound::Finite).map(|n| n.0), Some("c"));
        assert!(check_bound("r.toml", Bound::NonNegative, &fields[..2]).is_ok());
        let e = check_bound("r.toml", Bound::Finite, &[("x", f64::INFINITY)]).unwrap_err();
        assert_eq!(e.to_string(), "rig file r.toml: x = inf must be finite");
    }

    #[test]
    fn stall_ms_must_span_several_periods_of_the_slowest_input() {
        let ok = SupervisionSection::default();
        assert!(ok.validate("t").is_ok());
        for (stall_ms, good) in [
            (MIN_STALL_MS, true),
            (39.9, false),
            (0.5, false),
            (-1.0, false),
        ] {
            let s = SupervisionSection {
                stall_ms,
                ..ok.clone()
            };
            let r = s.validate("t");
            assert_eq!(r.is_ok(), good, "{stall_ms}: {r:?}");
            if let Err(e) = r {
                assert!(e.to_string().contains("supervision.stall_ms"), "{e}");
            }
        }
        assert_eq!(MIN_STALL_MS, 40.0);
    }
}
