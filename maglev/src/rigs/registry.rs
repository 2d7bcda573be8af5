//! The rig kinds, listed once: the built-in rig files, [`AnyRig`] (a rig
//! file of any kind, loaded by its `[rig] kind`), and the way generic code
//! reaches the rig a file describes ([`AnyRig::visit`]). Nothing else in
//! the crate imports the kinds all together, and no kind imports this.

use super::{Chart, Rig};
use crate::bearing::controller_file::{self, ControllerFileError, LoadedController};
use crate::channels::Channel;
use crate::rig::{RigError, RigFile, RigKind};
use serde::Deserialize;

/// The rig files that ship with the project, usable by name from anywhere.
pub const BUILT_IN: &[(&str, &str)] = &[
    ("suspension", crate::rig::BUILT_IN_TEXT),
    ("pushpull", crate::pushpull::BUILT_IN_TEXT),
    (crate::bearing::BUILT_IN_NAME, crate::bearing::BUILT_IN_TEXT),
];

/// Any of the rigs, as its file's `[rig] kind` says.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyRig {
    Suspension(Box<RigFile>),
    PushPull(Box<crate::pushpull::PushPullRig>),
    Bearing(Box<crate::bearing::BearingRig>),
}

impl AnyRig {
    /// A built-in rig by name, or else a rig file at that path, of any kind.
    pub fn load(name_or_path: &str) -> Result<AnyRig, RigError> {
        let (text, origin) = rig_text(name_or_path)?;
        Self::parse(&text, &origin)
    }

    /// [`AnyRig::load`] with the numbers at `values`' dotted TOML paths
    /// (`magnet.mass_kg`) set, then checked as any rig file is: a
    /// misspelt field is refused as unknown, a table the file lacks is
    /// named, so a sweep never varies nothing.
    pub fn load_with(name_or_path: &str, values: &[(String, f64)]) -> Result<AnyRig, RigError> {
        let (text, origin) = rig_text(name_or_path)?;
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| RigError::Parse {
            origin: origin.clone(),
            message: e.to_string(),
        })?;
        for (path, v) in values {
            set_number(&mut table, path, *v).map_err(|message| RigError::Parse {
                origin: origin.clone(),
                message,
            })?;
        }
        let text = toml::to_string(&table).map_err(|e| RigError::Parse {
            origin: origin.clone(),
            message: e.to_string(),
        })?;
        let origin = format!("{origin} with {}", describe_values(values));
        Self::parse(&text, &origin)
    }

    fn parse(text: &str, origin: &str) -> Result<AnyRig, RigError> {
        match peek_kind(text, origin)? {
            RigKind::Suspension => Ok(AnyRig::Suspension(Box::new(RigFile::parse(text, origin)?))),
            RigKind::PushPull => Ok(AnyRig::PushPull(Box::new(
                crate::pushpull::PushPullRig::parse(text, origin)?,
            ))),
            RigKind::Bearing => Ok(AnyRig::Bearing(Box::new(
                crate::bearing::BearingRig::parse(text, origin)?,
            ))),
        }
    }

    pub fn kind(&self) -> RigKind {
        match self {
            AnyRig::Suspension(_) => RigKind::Suspension,
            AnyRig::PushPull(_) => RigKind::PushPull,
            AnyRig::Bearing(_) => RigKind::Bearing,
        }
    }
}

/// `a.b = 1.5, c = 2`: how a set of values at TOML paths is named.
pub fn describe_values(values: &[(String, f64)]) -> String {
    let parts: Vec<String> = values
        .iter()
        .map(|(p, v)| format!("{p} = {}", crate::spec::show(*v)))
        .collect();
    parts.join(", ")
}

/// Sets the number at dotted `path` of `table` to `v`; an integer field
/// takes only a whole `v`.
fn set_number(table: &mut toml::Table, path: &str, v: f64) -> Result<(), String> {
    if !v.is_finite() {
        return Err(format!("{path} = {v}: not a finite number"));
    }
    let mut parts = path.split('.');
    let Some(mut key) = parts.next() else {
        return Err("an empty TOML path".into());
    };
    let mut here = table;
    for next in parts {
        here = match here.get_mut(key) {
            Some(toml::Value::Table(t)) => t,
            Some(_) => return Err(format!("{path}: '{key}' is not a table")),
            None => return Err(format!("{path}: there is no '{key}' in the rig file")),
        };
        key = next;
    }
    match here.get_mut(key) {
        Some(slot @ toml::Value::Float(_)) => *slot = toml::Value::Float(v),
        Some(slot @ toml::Value::Integer(_)) if v.fract() == 0.0 && v.abs() < 9.0e15 => {
            *slot = toml::Value::Integer(v as i64)
        }
        Some(toml::Value::Integer(_)) => {
            return Err(format!(
                "{path} is a whole number in the rig file; {v} is not"
            ))
        }
        Some(other) => {
            return Err(format!(
                "{path} is a {} in the rig file, not a number",
                other.type_str()
            ))
        }
        // An optional field the file leaves out: the rig's own parser
        // refuses a name it does not know.
        None => {
            here.insert(key.to_string(), toml::Value::Float(v));
        }
    }
    Ok(())
}

/// The text of a built-in rig or of a rig file, and how to name it.
fn rig_text(name_or_path: &str) -> Result<(String, String), RigError> {
    if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
        return Ok((text.to_string(), format!("built-in '{name_or_path}'")));
    }
    let path = std::path::Path::new(name_or_path);
    if !path.exists() && !name_or_path.contains('/') && !name_or_path.ends_with(".toml") {
        let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
        return Err(RigError::UnknownName(
            name_or_path.to_string(),
            names.join(", "),
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|source| RigError::Read {
        path: name_or_path.to_string(),
        source,
    })?;
    Ok((text, name_or_path.to_string()))
}

/// `[rig] kind` of a rig file, read before the rest so that each kind's
/// own parser reports its own fields.
fn peek_kind(text: &str, origin: &str) -> Result<RigKind, RigError> {
    #[derive(Deserialize)]
    struct Head {
        rig: Kind,
    }
    #[derive(Deserialize)]
    struct Kind {
        kind: RigKind,
    }
    let v: toml::Table = toml::from_str(text).map_err(|e| RigError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })?;
    let head: Head = toml::Value::Table(v)
        .try_into()
        .map_err(|e: toml::de::Error| RigError::Parse {
            origin: origin.to_string(),
            message: format!("[rig] kind: {e}"),
        })?;
    Ok(head.rig.kind)
}

impl RigFile {
    /// A built-in suspension rig by name, or else a rig file at that path;
    /// a rig of another kind is refused with its kind named.
    pub fn load(name_or_path: &str) -> Result<RigFile, RigError> {
        match AnyRig::load(name_or_path)? {
            AnyRig::Suspension(r) => Ok(*r),
            other => Err(RigError::WrongKind {
                origin: name_or_path.to_string(),
                found: other.kind().as_str(),
                wanted: "this needs a suspension rig (`supervisor run`, `supervisor design` \
                         and `supervisor latency` take every kind)"
                    .to_string(),
            }),
        }
    }
}

/// Reads and checks a bearing controller file (a path, or the text
/// itself), and checks its closed loop with the rig it names (`[rig]
/// source`, a built-in name or a rig file).
pub fn load_controller(path_or_text: &str) -> Result<LoadedController, ControllerFileError> {
    let (file, origin) = controller_file::read(path_or_text)?;
    let rig = match AnyRig::load(&file.rig.source) {
        Ok(AnyRig::Bearing(r)) => *r,
        Ok(other) => {
            return Err(ControllerFileError::Rig {
                origin,
                rig: file.rig.source.clone(),
                error: Box::new(RigError::WrongKind {
                    origin: file.rig.source.clone(),
                    found: other.kind().as_str(),
                    wanted: "a bearing controller needs a bearing rig".to_string(),
                }),
            })
        }
        Err(error) => {
            return Err(ControllerFileError::Rig {
                origin,
                rig: file.rig.source.clone(),
                error: Box::new(error),
            })
        }
    };
    controller_file::finish(file, rig, origin)
}

/// Generic code to run on whichever rig a file describes.
pub trait RigVisitor {
    type Output;
    fn visit<R: Rig>(self, rig: R) -> Self::Output;
}

impl AnyRig {
    /// Runs `v` on this rig, as its own type.
    pub fn visit<V: RigVisitor>(self, v: V) -> V::Output {
        match self {
            AnyRig::Suspension(r) => v.visit(*r),
            AnyRig::PushPull(r) => v.visit(*r),
            AnyRig::Bearing(r) => v.visit(*r),
        }
    }
}

/// How a rig's values are named, drawn and grouped into channels, for
/// tools that know only its kind (a monitor or a bridge reading telemetry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Presentation {
    pub kind: RigKind,
    pub columns: &'static [&'static str],
    pub flags: &'static [&'static str],
    pub safe_flag: Option<&'static str>,
    pub charts: &'static [Chart],
    /// The columns by topic, as recordings and live views carry them.
    pub channels: &'static [Channel],
}

impl Presentation {
    pub fn of<R: Rig>() -> Presentation {
        Presentation {
            kind: R::KIND,
            columns: R::COLUMNS,
            flags: R::FLAGS,
            safe_flag: R::SAFE_FLAG,
            charts: R::CHARTS,
            channels: R::CHANNELS,
        }
    }

    /// The presentation of `kind`.
    pub fn for_kind(kind: RigKind) -> Presentation {
        match kind {
            RigKind::Suspension => Presentation::of::<crate::rig::RigFile>(),
            RigKind::PushPull => Presentation::of::<crate::pushpull::PushPullRig>(),
            RigKind::Bearing => Presentation::of::<crate::bearing::BearingRig>(),
        }
    }

    /// The value of column `name` in `values` (NaN if it has none).
    pub fn value(&self, values: &[f64], name: &str) -> f64 {
        self.column(name)
            .and_then(|i| values.get(i).copied())
            .unwrap_or(f64::NAN)
    }

    /// Index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| *c == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bearing_rig_loads_by_name_as_any_rig() {
        let rig = match AnyRig::load("bearing").unwrap() {
            AnyRig::Bearing(r) => r,
            other => panic!("built-in 'bearing' loaded as a {:?} rig", other.kind()),
        };
        assert_eq!(rig.rotor.mass_kg, 13.9);
        assert_eq!(
            *rig,
            crate::bearing::BearingRig::built_in().unwrap(),
            "the built-in list and BearingRig::built_in are the same file"
        );
        assert_eq!(AnyRig::Bearing(rig).kind(), RigKind::Bearing);
    }

    #[test]
    fn every_kind_names_its_columns_and_draws_only_those() {
        for kind in RigKind::ALL {
            let p = Presentation::for_kind(kind);
            assert_eq!(RigKind::from_code(kind.code()), Some(kind));
            assert_eq!(p.kind, kind);
            assert_eq!(p.columns.first(), Some(&"t_s"), "{kind:?}");
            assert!(p.columns.len() <= 16, "{kind:?}");
            for name in p.flags.iter().chain(p.safe_flag.iter()) {
                assert!(p.column(name).is_some(), "{kind:?}: flag {name}");
            }
            for chart in p.charts {
                for (name, _) in chart.traces {
                    assert!(p.column(name).is_some(), "{kind:?}: chart column {name}");
                }
            }
        }
        assert_eq!(RigKind::from_code(3), None);
    }
}
