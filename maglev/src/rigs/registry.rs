//! The rig kinds, listed once: code generic over [`Rig`] reaches the rig a
//! file describes through [`AnyRig::visit`].

use super::{Chart, Rig};
use crate::rig::{AnyRig, RigKind};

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

/// How a rig's values are named and drawn, for tools that know only its
/// kind (a monitor reading telemetry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Presentation {
    pub kind: RigKind,
    pub columns: &'static [&'static str],
    pub flags: &'static [&'static str],
    pub safe_flag: Option<&'static str>,
    pub charts: &'static [Chart],
}

impl Presentation {
    pub fn of<R: Rig>() -> Presentation {
        Presentation {
            kind: R::KIND,
            columns: R::COLUMNS,
            flags: R::FLAGS,
            safe_flag: R::SAFE_FLAG,
            charts: R::CHARTS,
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
