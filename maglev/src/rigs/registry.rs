//! What is made of the list of kinds (`kind.rs`): the built-in rig
//! files, [`AnyRig`] (a rig file of any kind, loaded by its `[rig]
//! kind`), each kind's `load`, and the way generic code reaches the rig a
//! file describes ([`AnyRig::visit`]). Nothing else in the crate imports
//! the kinds all together, and no kind imports this.

use super::kind::{for_each_kind, RigKind};
use super::tuning::RigTuning;
use super::{
    Chart, ControllerChoice, Design, DesignProgress, DesignWants, KindOptions, Rig, RigDesign,
    RigSamples,
};
use crate::channels::Channel;
use crate::rig::RigError;
use serde::Deserialize;

/// Makes, of the list of kinds ([`for_each_kind!`]), everything that
/// lists them beside [`RigKind`].
macro_rules! define_registry {
    ($(
        $(#[$doc:meta])*
        $variant:ident = $name:literal, $ty:ty, built_in [$(($file:expr, $text:expr)),* $(,)?];
    )*) => {
        // Each type says the kind it is registered as.
        $(const _: () = assert!(matches!(<$ty as RigSamples>::KIND, RigKind::$variant));)*

        /// The rig files that ship with the project, usable by name from anywhere.
        pub const BUILT_IN: &[(&str, &str)] = &[$($(($file, $text),)*)*];

        /// Any of the rigs, as its file's `[rig] kind` says.
        #[derive(Debug, Clone, PartialEq)]
        pub enum AnyRig {
            $($variant(Box<$ty>),)*
        }

        impl AnyRig {
            /// Rig-file text of any kind; `origin` names it in errors.
            pub fn parse(text: &str, origin: &str) -> Result<AnyRig, RigError> {
                match peek_kind(text, origin)? {
                    $(RigKind::$variant => Ok(AnyRig::$variant(Box::new(<$ty>::parse(text, origin)?))),)*
                }
            }

            /// The rig as rig-file text, which parses back to the same rig.
            pub fn to_toml(&self) -> Result<String, RigError> {
                let text = match self {
                    $(AnyRig::$variant(r) => toml::to_string(r.as_ref()),)*
                };
                text.map_err(|e| RigError::Parse {
                    origin: format!("the {} rig written as TOML", self.kind().as_str()),
                    message: e.to_string(),
                })
            }

            pub fn kind(&self) -> RigKind {
                match self {
                    $(AnyRig::$variant(_) => RigKind::$variant,)*
                }
            }

            /// Runs `v` on this rig, as its own type.
            pub fn visit<V: RigVisitor>(self, v: V) -> V::Output {
                match self {
                    $(AnyRig::$variant(r) => v.visit(*r),)*
                }
            }
        }

        /// `supervisor design`'s flags of every kind, each kind's under
        /// its own names (its folder's [`RigDesign::DesignOptions`]).
        #[derive(Debug, Clone, Default, clap::Args)]
        #[group(skip)]
        #[allow(non_snake_case)]
        pub struct DesignFlags {
            $(#[command(flatten)] pub $variant: <$ty as RigDesign>::DesignOptions,)*
        }

        impl DesignFlags {
            fn refuse_foreign(&self, kind: RigKind, hint: fn(&str) -> &'static str) -> anyhow::Result<()> {
                refuse_foreign(kind, &[$((RigKind::$variant, self.$variant.given()),)*], hint)
            }
        }

        /// `supervisor tune`'s flags of every kind, each kind's under its
        /// own names (its folder's [`RigTuning::TuneOptions`]).
        #[derive(Debug, Clone, Default, clap::Args)]
        #[group(skip)]
        #[allow(non_snake_case)]
        pub struct TuneFlags {
            $(#[command(flatten)] pub $variant: <$ty as RigTuning>::TuneOptions,)*
        }

        impl TuneFlags {
            fn refuse_foreign(&self, kind: RigKind) -> anyhow::Result<()> {
                refuse_foreign(kind, &[$((RigKind::$variant, self.$variant.given()),)*], |_| "")
            }
        }

        /// The kinds that tune, in the order of the list.
        pub fn tuning_kinds() -> Vec<RigKind> {
            let mut kinds = Vec::new();
            $(if <$ty as RigTuning>::TUNES { kinds.push(RigKind::$variant); })*
            kinds
        }

        /// The rig `supervisor tune` tunes without `--rig`: the first
        /// built-in file of the first kind that tunes.
        pub fn default_tuned_rig() -> &'static str {
            $(
                if <$ty as RigTuning>::TUNES {
                    if let Some(name) = [$($file),*].first() {
                        return name;
                    }
                }
            )*
            ""
        }

        impl AnyRig {
            /// `supervisor tune` of this rig (`origin`, as the user named
            /// it): refuses a kind that does not tune and a flag of
            /// another kind, then runs `v` on the rig with its options.
            pub fn tune<V: TuningVisitor>(
                self,
                origin: &str,
                flags: &TuneFlags,
                v: V,
            ) -> anyhow::Result<V::Output> {
                let kind = self.kind().as_str();
                if !tuning_kinds().contains(&self.kind()) {
                    let names: Vec<&str> = tuning_kinds().iter().map(|k| k.as_str()).collect();
                    anyhow::bail!(
                        "rig '{origin}' is a {kind} rig; tuning is for the {0} rig (--rig {0})",
                        names.join(" or ")
                    );
                }
                flags.refuse_foreign(self.kind())?;
                Ok(match self {
                    $(AnyRig::$variant(r) => v.visit(*r, &flags.$variant),)*
                })
            }
        }

        /// The kinds whose design draws a figure.
        fn drawing_kinds() -> Vec<RigKind> {
            let mut kinds = Vec::new();
            $(if <$ty as RigDesign>::DRAWS { kinds.push(RigKind::$variant); })*
            kinds
        }

        impl AnyRig {
            /// `supervisor design` of this rig with `flags`: refuses, before
            /// designing, a flag of another kind and a file this kind's
            /// design does not make, then designs.
            pub fn design(
                &self,
                flags: &DesignFlags,
                wants: DesignWants,
                progress: &mut dyn DesignProgress,
            ) -> anyhow::Result<Design> {
                let elsewhere = match self {
                    $(AnyRig::$variant(_) => <$ty as RigDesign>::elsewhere,)*
                };
                flags.refuse_foreign(self.kind(), elsewhere)?;
                match self {
                    $(AnyRig::$variant(r) => design_with(r.as_ref(), &flags.$variant, wants, progress),)*
                }
            }

            /// Loads the controller file at `path` as this rig's control
            /// process would, for a file about to be put in place.
            pub fn load_controller(&self, path: &str) -> anyhow::Result<()> {
                let choice = ControllerChoice {
                    file: Some(path.to_string()),
                };
                match self {
                    $(AnyRig::$variant(r) => r.controller(&choice).map(|_| ()),)*
                }
            }
        }

        impl AnyRig {
            /// A built-in rig of `kind` (its first built-in file): for what
            /// needs the kind's types, not a particular file.
            pub fn built_in_of(kind: RigKind) -> Result<AnyRig, RigError> {
                match kind {
                    $(RigKind::$variant => {
                        let files: &[(&str, &str)] = &[$(($file, $text)),*];
                        match files.first() {
                            Some((name, text)) => AnyRig::parse(text, name),
                            None => Err(RigError::UnknownName(
                                kind.as_str().to_string(),
                                "a kind without a built-in file".to_string(),
                            )),
                        }
                    })*
                }
            }
        }

        impl Presentation {
            /// The presentation of `kind`.
            pub fn for_kind(kind: RigKind) -> Presentation {
                match kind {
                    $(RigKind::$variant => Presentation::of::<$ty>(),)*
                }
            }
        }

        $(
            impl $ty {
                /// A built-in rig by name, or else a rig file at that path;
                /// a rig of another kind is refused with its kind named.
                pub fn load(name_or_path: &str) -> Result<$ty, RigError> {
                    match AnyRig::load(name_or_path)? {
                        AnyRig::$variant(r) => Ok(*r),
                        #[allow(unreachable_patterns)]
                        other => Err(wrong_kind(name_or_path, other.kind(), RigKind::$variant)),
                    }
                }
            }
        )*
    };
}

for_each_kind!(define_registry);

/// The rig a command runs without `--rig`: the first kind's first built-in
/// file (the suspension's).
pub const DEFAULT_RIG: &str = BUILT_IN[0].0;

/// Names the first kind's type [`DefaultRig`].
macro_rules! define_default_rig {
    (
        $(#[$doc:meta])*
        $variant:ident = $name:literal, $ty:ty, built_in [$(($file:expr, $text:expr)),* $(,)?];
        $($rest:tt)*
    ) => {
        /// The type of [`DEFAULT_RIG`]'s kind: for code that needs some rig
        /// type, not a particular one (a tool's tests, an example).
        pub type DefaultRig = $ty;
    };
}

for_each_kind!(define_default_rig);

/// Refuses, for a rig of `kind`, the first flag given (`given`, by the
/// kind it belongs to) of another kind, naming both kinds; `hint` adds
/// where `kind` offers what that flag would have given.
fn refuse_foreign(
    kind: RigKind,
    given: &[(RigKind, Vec<&'static str>)],
    hint: fn(&str) -> &'static str,
) -> anyhow::Result<()> {
    let foreign = given
        .iter()
        .filter(|(owner, _)| *owner != kind)
        .find_map(|(owner, flags)| flags.first().map(|f| (*f, *owner)));
    match foreign {
        Some((flag, owner)) => anyhow::bail!(
            "{flag} is for the {0} rig (--rig {0}); this is a {1} rig{2}",
            owner.as_str(),
            kind.as_str(),
            hint(flag)
        ),
        None => Ok(()),
    }
}

/// [`AnyRig::design`] of a rig of its own type: the rig's checks, then
/// the files its design cannot make refused by name, then the design.
fn design_with<R: Rig>(
    rig: &R,
    options: &R::DesignOptions,
    wants: DesignWants,
    progress: &mut dyn DesignProgress,
) -> anyhow::Result<Design> {
    rig.check_design(options, wants)?;
    let kind = R::KIND.as_str();
    if wants.figure && !R::DRAWS {
        let owners: Vec<&str> = drawing_kinds().iter().map(|k| k.as_str()).collect();
        anyhow::bail!(
            "--plot is for the {0} rig (--rig {0}); this is a {kind} rig{1}",
            owners.join(" or "),
            R::elsewhere("--plot")
        );
    }
    let design = rig.design(options, wants, progress)?;
    if wants.controller_file && design.controller_file.is_none() {
        anyhow::bail!(
            "--out: the {kind} rig's design writes no controller file{}",
            R::elsewhere("--out")
        );
    }
    Ok(design)
}

/// What `supervisor tune` does with a rig of a kind that tunes, as its
/// own type, with its own flags ([`AnyRig::tune`]).
pub trait TuningVisitor {
    type Output;
    fn visit<R: RigTuning>(self, rig: R, options: &R::TuneOptions) -> Self::Output;
}

/// A rig of kind `found` where `wanted` is needed.
fn wrong_kind(origin: &str, found: RigKind, wanted: RigKind) -> RigError {
    RigError::WrongKind {
        origin: origin.to_string(),
        found: found.as_str(),
        wanted: format!(
            "this needs a {} rig (`supervisor run`, `supervisor design` and \
             `supervisor latency` take every kind)",
            wanted.as_str()
        ),
    }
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
}

/// The rig as rig-file text, which parses back to the same rig (numbers
/// in their shortest round-trip form): what a stack's children load, so
/// that a restarted child runs the rig the run started with.
pub fn rig_file_text<R: Rig>(rig: &R) -> Result<String, RigError> {
    toml::to_string(rig).map_err(|e| RigError::Parse {
        origin: format!("the {} rig written as TOML", R::KIND.as_str()),
        message: e.to_string(),
    })
}

/// `a.b = 1.5, c = 2`: how a set of values at TOML paths is named.
pub fn describe_values(values: &[(String, f64)]) -> String {
    let parts: Vec<String> = values
        .iter()
        .map(|(p, v)| format!("{p} = {}", crate::spec::show(*v)))
        .collect();
    parts.join(", ")
}

/// Sets the number at dotted `path` of a TOML file's `table` (a rig file,
/// a controller file) to `v`: a float, or a whole number where the file
/// has one; a key the table lacks is added (the file's own parser refuses
/// one it does not know).
pub fn set_number(table: &mut toml::Table, path: &str, v: f64) -> Result<(), String> {
    if !v.is_finite() {
        return Err(format!("{path} = {v}: not a finite number"));
    }
    let parts: Vec<&str> = path.split('.').collect();
    let Some((&key, walk)) = parts.split_last() else {
        return Err("an empty TOML path".into());
    };
    let mut here = table;
    let mut steps = walk.iter();
    while let Some(&name) = steps.next() {
        here = match here.get_mut(name) {
            Some(toml::Value::Table(t)) => t,
            // A list of tables ([[disturbance]]): the next part is an index.
            Some(toml::Value::Array(list)) => {
                let len = list.len();
                let index = steps.next().and_then(|i| i.parse::<usize>().ok());
                match index.and_then(|i| list.get_mut(i)) {
                    Some(toml::Value::Table(t)) => t,
                    Some(_) => {
                        return Err(format!("{path}: the entries of '{name}' are not tables"))
                    }
                    None => {
                        return Err(format!(
                            "{path}: '{name}' is a list of {len}: name an entry by its index, \
                             0 to {}, as in {name}.0.…",
                            len.saturating_sub(1)
                        ))
                    }
                }
            }
            Some(_) => return Err(format!("{path}: '{name}' is not a table")),
            None => return Err(format!("{path}: there is no '{name}' in the file")),
        };
    }
    match here.get_mut(key) {
        Some(slot @ toml::Value::Float(_)) => *slot = toml::Value::Float(v),
        Some(slot @ toml::Value::Integer(_)) if v.fract() == 0.0 && v.abs() < 9.0e15 => {
            *slot = toml::Value::Integer(v as i64)
        }
        Some(toml::Value::Integer(_)) => {
            return Err(format!("{path} is a whole number in the file; {v} is not"))
        }
        Some(other) => {
            return Err(format!(
                "{path} is a {} in the file, not a number",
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

/// Generic code to run on whichever rig a file describes.
pub trait RigVisitor {
    type Output;
    fn visit<R: Rig>(self, rig: R) -> Self::Output;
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
    fn the_default_rig_type_is_the_default_rig_files_kind() {
        let rig = AnyRig::load(DEFAULT_RIG).expect("the default rig loads");
        assert_eq!(rig.kind(), <DefaultRig as RigSamples>::KIND);
    }

    #[test]
    fn the_bearing_rig_loads_by_name_as_any_rig() {
        let rig = match AnyRig::load("bearing").unwrap() {
            AnyRig::Bearing(r) => r,
            other => panic!("built-in 'bearing' loaded as a {:?} rig", other.kind()),
        };
        assert_eq!(rig.rotor.mass_kg, 13.9);
        assert_eq!(
            *rig,
            crate::rigs::bearing::BearingRig::built_in().unwrap(),
            "the built-in list and BearingRig::built_in are the same file"
        );
        assert_eq!(AnyRig::Bearing(rig).kind(), RigKind::Bearing);
    }

    /// `--set` reaches an entry of a list of tables by its index, and
    /// names the list's length when the index is missing or out of range.
    #[test]
    fn set_number_indexes_a_list_of_tables() {
        let mut t: toml::Table =
            toml::from_str("[[disturbance]]\ndown_n = 30.0\n[[disturbance]]\ndown_n = 1.0\n")
                .unwrap();
        set_number(&mut t, "disturbance.1.down_n", 100.0).unwrap();
        let list = t["disturbance"].as_array().unwrap();
        assert_eq!(list[0]["down_n"].as_float(), Some(30.0));
        assert_eq!(list[1]["down_n"].as_float(), Some(100.0));
        for bad in [
            "disturbance.2.down_n",
            "disturbance.x.down_n",
            "disturbance.down_n",
        ] {
            let e = set_number(&mut t, bad, 1.0).unwrap_err();
            assert!(
                e.contains("'disturbance' is a list of 2") && e.contains("0 to 1"),
                "{bad}: {e}"
            );
        }
    }

    /// Each built-in rig reports its design, named by the rig.
    #[test]
    fn every_built_in_rig_reports_its_design() {
        struct Report;
        impl RigVisitor for Report {
            type Output = anyhow::Result<crate::rigs::DesignReport>;
            fn visit<R: Rig>(self, rig: R) -> Self::Output {
                rig.design_report()
            }
        }
        for (name, text) in BUILT_IN {
            let rig = AnyRig::parse(text, name).unwrap();
            let report = rig.visit(Report).unwrap();
            assert_eq!(report.json["rig"], *name, "{name}");
            assert!(
                report.text.starts_with(&format!("rig {name}: ")),
                "{}",
                report.text
            );
            assert!(!report.text.contains("NaN"), "{name}: {}", report.text);
        }
    }

    /// Each built-in rig's controller interface names recorded columns:
    /// its measurements in the measurement channel (the bearing, whose
    /// sensors read without noise, in the state's), its commands in the
    /// command channel, each range holding its operating value.
    #[test]
    fn every_controller_interface_names_the_rigs_own_columns() {
        struct Check;
        impl RigVisitor for Check {
            type Output = ();
            fn visit<R: Rig>(self, rig: R) {
                let i = rig.controller_interface();
                let channel = |topic: &str| -> &'static [&'static str] {
                    R::CHANNELS
                        .iter()
                        .find(|c| c.topic == topic)
                        .map_or(&[], |c| c.columns)
                };
                let read = [channel("measurement"), channel("state")].concat();
                assert_eq!(i.kind, R::KIND.as_str());
                assert!(
                    (i.rate_hz - 1.0 / rig.period_s()).abs() < 1e-9,
                    "{}",
                    i.rate_hz
                );
                assert!(!i.measurements.is_empty() && !i.commands.is_empty());
                let range = rig.reference_range();
                assert_eq!(i.reference.is_some(), range.is_some(), "{}", i.kind);
                for (signals, columns) in [
                    (&i.measurements, read.as_slice()),
                    (&i.commands, channel("command")),
                ] {
                    for sig in signals {
                        assert!(columns.contains(&sig.name), "{}: {}", i.kind, sig.name);
                        assert!(sig.min < sig.max, "{}: {sig:?}", i.kind);
                        assert!(
                            (sig.min..=sig.max).contains(&sig.operating),
                            "{}: {sig:?}",
                            i.kind
                        );
                    }
                }
                if let (Some(r), Some((lo, hi))) = (&i.reference, range) {
                    assert_eq!((r.min, r.max), (lo, hi));
                    assert!(R::COLUMNS.contains(&r.name));
                }
                assert!(i.text().starts_with(&format!("rig {} ({})", i.rig, i.kind)));
            }
        }
        for (name, text) in BUILT_IN {
            AnyRig::parse(text, name).unwrap().visit(Check);
        }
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
        assert_eq!(RigKind::from_code(RigKind::ALL.len() as u32), None);
    }
}
