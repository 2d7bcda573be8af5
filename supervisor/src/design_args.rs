//! The flags of `supervisor design` and which of them apply: one place
//! that refuses, before anything is designed or written, a flag the rig or
//! the method would ignore, a bad value, and an output path that cannot be
//! written.

use crate::hadamard_design::{self, Method};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// `supervisor design`'s flags beyond `--rig` and `--json`.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct DesignArgs {
    /// Bearing only: spin of the plant the stability, sensitivity peaks
    /// and RGA numbers are evaluated on, rev/min (default 0 for lsdp,
    /// 10000, the design spin, for hadamard; --compare is always at
    /// 10000). The 100 N disturbance responses are always at 10000 and
    /// 20000 rpm.
    #[arg(long, allow_hyphen_values = true)]
    pub spin_rpm: Option<f64>,
    /// Bearing only: write the controller (continuous, and Tustin at the
    /// rig's control rate) to this TOML file; for hadamard, the reduced one.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Bearing only: draw the controller's singular values (full and
    /// reduced), the RGA number over frequency and the 100 N disturbance
    /// responses into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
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

/// What to design for the bearing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BearingChoice {
    Lsdp,
    Hadamard { alpha: f64, order: usize },
    Compare { order: usize },
}

/// The thesis's reduced order of `K_h`.
pub const DEFAULT_ORDER: usize = 24;

impl DesignArgs {
    /// For a rig of `kind` other than the bearing: refuses every bearing
    /// flag by name.
    pub fn refuse_for(&self, kind: &str, writes_file: bool) -> Result<()> {
        let given = [
            ("--spin-rpm", self.spin_rpm.is_some()),
            ("--out", self.out.is_some() && !writes_file),
            ("--plot", self.plot.is_some()),
            ("--method", self.method.is_some()),
            ("--compare", self.compare),
            ("--alpha", self.alpha.is_some()),
            ("--order", self.order.is_some()),
        ];
        if let Some((flag, _)) = given.iter().find(|(_, g)| *g) {
            let hint = match *flag {
                "--out" => "; its gains are printed by `supervisor design` (--json), and `supervisor tune --out FILE` writes a gains file",
                "--plot" => "; `supervisor tune --plot` draws the push-pull tuning",
                _ => "",
            };
            if *flag == "--out" {
                bail!("--out: the {kind} rig's design writes no controller file{hint}");
            }
            bail!("{flag} is for the bearing rig (--rig bearing); this is a {kind} rig{hint}");
        }
        Ok(())
    }

    /// For the bearing: the design asked for, refusing flags it would
    /// ignore and bad values, and checking the output paths.
    pub fn bearing_choice(&self) -> Result<BearingChoice> {
        if let Some(s) = self.spin_rpm {
            crate::bearing_design::check_spin_rpm(s)?;
        }
        let choice = if self.compare {
            for (flag, given) in [
                ("--method", self.method.is_some()),
                ("--alpha", self.alpha.is_some()),
                ("--out", self.out.is_some()),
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
            hadamard_design::check(0.0, order)?;
            BearingChoice::Compare { order }
        } else {
            match self.method.unwrap_or(Method::Lsdp) {
                Method::Lsdp => {
                    if self.alpha.is_some() || self.order.is_some() {
                        bail!(
                            "--alpha and --order are for --method hadamard (--order also for \
                             --compare); K_LSDP has neither"
                        );
                    }
                    BearingChoice::Lsdp
                }
                Method::Hadamard => {
                    let alpha = self.alpha.unwrap_or(0.0);
                    let order = self.order.unwrap_or(DEFAULT_ORDER);
                    hadamard_design::check(alpha, order)?;
                    BearingChoice::Hadamard { alpha, order }
                }
            }
        };
        if let Some(p) = &self.plot {
            let png = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
            if !png {
                bail!(
                    "--plot {}: the plot is a PNG; give a file name ending in .png",
                    p.display()
                );
            }
            check_directory(p, "--plot")?;
        }
        if let Some(p) = &self.out {
            check_directory(p, "--out")?;
        }
        Ok(choice)
    }
}

/// `supervisor design` for the bearing: the report (JSON and text) of the
/// design `args` ask for, after checking every flag.
pub fn run_bearing(
    rig: &maglev::rigs::bearing::BearingRig,
    args: &DesignArgs,
) -> Result<maglev::rigs::DesignReport> {
    use crate::bearing_design;
    let (out, plot) = (args.out.as_deref(), args.plot.as_deref());
    let (json, text) =
        match args.bearing_choice()? {
            BearingChoice::Lsdp => bearing_design::design(rig, args.spin_rpm.unwrap_or(0.0))?
                .report(rig, out, plot, bearing_design::text)?,
            BearingChoice::Hadamard { alpha, order } => {
                let spin = args.spin_rpm.unwrap_or(hadamard_design::DESIGN_SPIN_RPM);
                hadamard_design::design(rig, alpha, order, spin)?.report(
                    rig,
                    out,
                    plot,
                    hadamard_design::text,
                )?
            }
            BearingChoice::Compare { order } => crate::bearing_compare::run(rig, order, plot)?,
        };
    Ok(maglev::rigs::DesignReport { json, text })
}

/// Writes a rig's controller file to `path` once the rig's own loader,
/// as a control process runs it, accepts it: a file that would be refused
/// is never left behind.
pub fn write_controller_file<R: maglev::rigs::Rig>(rig: &R, path: &Path, text: &str) -> Result<()> {
    check_directory(path, "--out")?;
    let mut staged = crate::bearing_design::Staged::default();
    let tmp = staged.add(path);
    std::fs::write(&tmp, text)
        .with_context(|| format!("cannot write the controller file {}", path.display()))?;
    let choice = maglev::rigs::ControllerChoice {
        file: Some(tmp.display().to_string()),
    };
    rig.controller(&choice).with_context(|| {
        format!(
            "the controller was not written to {}: the loader refuses it",
            path.display()
        )
    })?;
    staged.commit()
}

/// Refuses an output path whose directory does not exist (before a design
/// that can take a minute).
fn check_directory(path: &Path, flag: &str) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "{flag} {}: the directory {} does not exist; nothing was designed or written",
            path.display(),
            dir.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(a: &DesignArgs) -> String {
        a.bearing_choice().unwrap_err().to_string()
    }

    #[test]
    fn other_rigs_refuse_every_bearing_flag_by_name() {
        assert!(DesignArgs::default()
            .refuse_for("suspension", false)
            .is_ok());
        let cases: [(DesignArgs, &str); 5] = [
            (
                DesignArgs {
                    alpha: Some(1.0),
                    ..Default::default()
                },
                "--alpha",
            ),
            (
                DesignArgs {
                    order: Some(24),
                    ..Default::default()
                },
                "--order",
            ),
            (
                DesignArgs {
                    compare: true,
                    ..Default::default()
                },
                "--compare",
            ),
            (
                DesignArgs {
                    out: Some("k.toml".into()),
                    ..Default::default()
                },
                "--out",
            ),
            (
                DesignArgs {
                    plot: Some("p.png".into()),
                    ..Default::default()
                },
                "supervisor tune --plot",
            ),
        ];
        for (a, want) in cases {
            let e = a.refuse_for("pushpull", false).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("pushpull"), "{e}");
        }
        let out = DesignArgs {
            out: Some("k.toml".into()),
            ..Default::default()
        };
        assert!(out.refuse_for("ball", true).is_ok());
    }

    #[test]
    fn the_bearing_takes_only_the_flags_of_its_method() {
        assert_eq!(
            DesignArgs::default().bearing_choice().unwrap(),
            BearingChoice::Lsdp
        );
        let e = err(&DesignArgs {
            alpha: Some(100.0),
            ..Default::default()
        });
        assert!(
            e.contains("--alpha and --order are for --method hadamard"),
            "{e}"
        );
        let h = DesignArgs {
            method: Some(Method::Hadamard),
            alpha: Some(10.0),
            ..Default::default()
        };
        assert_eq!(
            h.bearing_choice().unwrap(),
            BearingChoice::Hadamard {
                alpha: 10.0,
                order: 24
            }
        );
        let c = DesignArgs {
            compare: true,
            order: Some(20),
            ..Default::default()
        };
        assert_eq!(
            c.bearing_choice().unwrap(),
            BearingChoice::Compare { order: 20 }
        );
        for bad in [
            DesignArgs {
                compare: true,
                spin_rpm: Some(0.0),
                ..Default::default()
            },
            DesignArgs {
                compare: true,
                out: Some("k.toml".into()),
                ..Default::default()
            },
        ] {
            assert!(err(&bad).contains("does not apply to it"), "{}", err(&bad));
        }
        let e = err(&DesignArgs {
            method: Some(Method::Hadamard),
            order: Some(0),
            ..Default::default()
        });
        assert!(e.contains("--order 0"), "{e}");
    }

    #[test]
    fn output_paths_are_checked_before_designing() {
        let e = err(&DesignArgs {
            plot: Some("plot.svg".into()),
            ..Default::default()
        });
        assert!(e.contains("ending in .png"), "{e}");
        let e = err(&DesignArgs {
            plot: Some("/nonexistent/dir/p.png".into()),
            ..Default::default()
        });
        assert!(e.contains("/nonexistent/dir does not exist"), "{e}");
        let e = err(&DesignArgs {
            out: Some("/nonexistent/dir/k.toml".into()),
            ..Default::default()
        });
        assert!(e.contains("--out") && e.contains("does not exist"), "{e}");
        // A bare file name is in the working directory.
        let ok = DesignArgs {
            plot: Some("p.PNG".into()),
            out: Some("k.toml".into()),
            ..Default::default()
        };
        assert!(ok.bearing_choice().is_ok());
    }
}
