//! The bearing's design tools behind `supervisor design --rig bearing`:
//! K_LSDP (appendix B of seed 002, `lsdp`), the Hadamard-weighted design
//! (`hadamard`), both side by side (`compare`), each evaluated as any
//! bearing controller is (`lsdp::evaluate`) and drawn as one figure
//! (`figure`). This module holds their flags and which of them apply: one
//! place that refuses, before anything is designed, a flag the method would
//! ignore or a bad value.

pub mod compare;
pub mod figure;
pub mod hadamard;
pub mod lsdp;

use super::BearingRig;
use crate::rigs::{Design, DesignProgress, DesignReport, DesignWants, KindOptions};
use anyhow::{bail, Result};

/// `supervisor design --rig bearing`'s own flags.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
#[group(skip)]
pub struct BearingDesignOptions {
    /// Bearing only: spin of the plant the stability, sensitivity peaks
    /// and RGA numbers are evaluated on, rev/min (default 0 for lsdp,
    /// 10000, the design spin, for hadamard; --compare is always at
    /// 10000). The 100 N disturbance responses are always at 10000 and
    /// 20000 rpm.
    #[arg(long, allow_hyphen_values = true)]
    pub spin_rpm: Option<f64>,
    /// Bearing only: K_LSDP (appendix B, the default) or the
    /// Hadamard-weighted design.
    #[arg(long, value_enum)]
    pub method: Option<Method>,
    /// Bearing only: K_LSDP and the Hadamard designs for alpha = 0, 10,
    /// 100 side by side in one table, at 10000 rpm (several seconds).
    #[arg(long)]
    pub compare: bool,
    /// Hadamard: the weight on the vertical-horizontal cross terms
    /// (default 0).
    #[arg(long, allow_hyphen_values = true)]
    pub alpha: Option<f64>,
    /// Hadamard and --compare: the order K_h is reduced to (default 24).
    #[arg(long)]
    pub order: Option<usize>,
}

impl KindOptions for BearingDesignOptions {
    fn given(&self) -> Vec<&'static str> {
        [
            ("--spin-rpm", self.spin_rpm.is_some()),
            ("--method", self.method.is_some()),
            ("--compare", self.compare),
            ("--alpha", self.alpha.is_some()),
            ("--order", self.order.is_some()),
        ]
        .into_iter()
        .filter_map(|(flag, given)| given.then_some(flag))
        .collect()
    }
}

/// The design methods of `supervisor design --rig bearing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// McFarlane-Glover loop shaping, K_LSDP of appendix B.
    Lsdp,
    /// Hadamard-weighted H-infinity-Frobenius loop shaping, reduced.
    Hadamard,
}

/// What to design for the bearing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BearingChoice {
    Lsdp,
    Hadamard { alpha: f64, order: usize },
    Compare { order: usize },
}

/// The thesis's reduced order of `K_h`.
pub const DEFAULT_ORDER: usize = 24;

impl BearingDesignOptions {
    /// The design asked for, refusing flags it would ignore (with the
    /// files `wants` asks for) and bad values.
    pub fn choice(&self, wants: DesignWants) -> Result<BearingChoice> {
        if let Some(s) = self.spin_rpm {
            lsdp::check_spin_rpm(s)?;
        }
        if self.compare {
            for (flag, given) in [
                ("--method", self.method.is_some()),
                ("--alpha", self.alpha.is_some()),
                ("--out", wants.controller_file),
                ("--spin-rpm", self.spin_rpm.is_some()),
            ] {
                if given {
                    bail!(
                        "--compare designs K_LSDP and alpha = 0, 10, 100 and evaluates them at \
                         10000 rpm, the Hadamard design spin; {flag} does not apply to it \
                         (write one controller with --method ... --out FILE)"
                    );
                }
            }
            let order = self.order.unwrap_or(DEFAULT_ORDER);
            hadamard::check(0.0, order)?;
            return Ok(BearingChoice::Compare { order });
        }
        match self.method.unwrap_or(Method::Lsdp) {
            Method::Lsdp => {
                if self.alpha.is_some() || self.order.is_some() {
                    bail!(
                        "--alpha and --order are for --method hadamard (--order also for \
                         --compare); K_LSDP has neither"
                    );
                }
                Ok(BearingChoice::Lsdp)
            }
            Method::Hadamard => {
                let alpha = self.alpha.unwrap_or(0.0);
                let order = self.order.unwrap_or(DEFAULT_ORDER);
                hadamard::check(alpha, order)?;
                Ok(BearingChoice::Hadamard { alpha, order })
            }
        }
    }
}

/// The design `options` ask for, evaluated, with its controller file and
/// figure where `wants` asks for them.
pub fn design(
    rig: &BearingRig,
    options: &BearingDesignOptions,
    wants: DesignWants,
    progress: &mut dyn DesignProgress,
) -> Result<Design> {
    let (one, text): (lsdp::BearingDesign, fn(&serde_json::Value) -> String) =
        match options.choice(wants)? {
            BearingChoice::Compare { order } => {
                return compare::run(rig, order, wants.figure, progress)
            }
            BearingChoice::Lsdp => (
                lsdp::design(rig, options.spin_rpm.unwrap_or(0.0), progress)?,
                lsdp::text,
            ),
            BearingChoice::Hadamard { alpha, order } => {
                let spin = options.spin_rpm.unwrap_or(hadamard::DESIGN_SPIN_RPM);
                (
                    hadamard::design(rig, alpha, order, spin, progress)?,
                    hadamard::text,
                )
            }
        };
    let figure = match wants.figure {
        true => Some(lsdp::figure_of(rig, one.spin_rpm, &[&one.plot])?),
        false => None,
    };
    let controller_file = wants
        .controller_file
        .then(|| one.file.to_toml(super::controller_file::HEADER));
    let text = text(&one.json);
    Ok(Design {
        report: DesignReport {
            json: one.json,
            text,
        },
        controller_file,
        figure,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(a: &BearingDesignOptions, wants: DesignWants) -> String {
        a.choice(wants).unwrap_err().to_string()
    }

    #[test]
    fn the_bearing_takes_only_the_flags_of_its_method() {
        let none = DesignWants::default();
        assert_eq!(
            BearingDesignOptions::default().choice(none).unwrap(),
            BearingChoice::Lsdp
        );
        let e = err(
            &BearingDesignOptions {
                alpha: Some(100.0),
                ..Default::default()
            },
            none,
        );
        assert!(
            e.contains("--alpha and --order are for --method hadamard"),
            "{e}"
        );
        let h = BearingDesignOptions {
            method: Some(Method::Hadamard),
            alpha: Some(10.0),
            ..Default::default()
        };
        assert_eq!(
            h.choice(none).unwrap(),
            BearingChoice::Hadamard {
                alpha: 10.0,
                order: 24
            }
        );
        let c = BearingDesignOptions {
            compare: true,
            order: Some(20),
            ..Default::default()
        };
        assert_eq!(
            c.choice(none).unwrap(),
            BearingChoice::Compare { order: 20 }
        );
        let e = err(
            &c,
            DesignWants {
                controller_file: true,
                figure: false,
            },
        );
        assert!(e.contains("--out does not apply to it"), "{e}");
        let spun = BearingDesignOptions {
            compare: true,
            spin_rpm: Some(0.0),
            ..Default::default()
        };
        assert!(err(&spun, none).contains("--spin-rpm does not apply to it"));
        let e = err(
            &BearingDesignOptions {
                method: Some(Method::Hadamard),
                order: Some(0),
                ..Default::default()
            },
            none,
        );
        assert!(e.contains("--order 0"), "{e}");
    }

    #[test]
    fn given_names_each_flag_set() {
        assert!(BearingDesignOptions::default().given().is_empty());
        let o = BearingDesignOptions {
            compare: true,
            alpha: Some(1.0),
            ..Default::default()
        };
        assert_eq!(o.given(), ["--compare", "--alpha"]);
    }
}
