//! `supervisor design`'s flags and its files, for a rig of any kind: the
//! output paths checked before anything is designed (a design can take a
//! minute), each kind's own flags handed to its folder's design tools
//! (`maglev::rigs::RigDesign`), and the controller file and plot put in
//! place together or not at all.

use anyhow::{bail, Context, Result};
use maglev::rigs::registry::{AnyRig, DesignFlags};
use maglev::rigs::{Design, DesignProgress, DesignWants};
use std::path::{Path, PathBuf};

/// `supervisor design`'s flags beyond `--rig` and `--json`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct DesignArgs {
    /// Write the rig's controller as a controller file to FILE (the
    /// bearing's: continuous, and Tustin at the rig's control rate; for
    /// hadamard, the reduced one), checked by the loader a control process
    /// runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Draw the design into this PNG (the bearing's: the controller's
    /// singular values, full and reduced, the RGA number over frequency
    /// and the 100 N disturbance responses).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub options: DesignFlags,
}

impl DesignArgs {
    fn wants(&self) -> DesignWants {
        DesignWants {
            controller_file: self.out.is_some(),
            figure: self.plot.is_some(),
        }
    }

    /// Refuses an output path that cannot be written, before designing.
    fn check_paths(&self) -> Result<()> {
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
        Ok(())
    }
}

/// `supervisor design` of `rig` (`--rig rig_arg`): the design `args` ask
/// for, its controller file and plot written, and the report naming them.
pub fn run(rig_arg: &str, rig: &AnyRig, args: &DesignArgs) -> Result<maglev::rigs::DesignReport> {
    args.check_paths()?;
    let mut progress = Shown(maglev_stack::progress::Progress::spinner());
    let design = rig.design(&args.options, args.wants(), &mut progress)?;
    drop(progress);
    let report = write_outputs(rig, design, args.out.as_deref(), args.plot.as_deref())?;
    Ok(name_outputs(report, rig_arg, args))
}

/// A design's progress on a terminal's stderr; with stderr not a
/// terminal, each part of a design of several logged as one line.
struct Shown(maglev_stack::progress::Progress);

impl DesignProgress for Shown {
    fn message(&mut self, what: &str) {
        self.0.message(what)
    }

    fn step(&mut self, what: &str) {
        self.0.step(what)
    }
}

/// Checks the controller file by loading it back the way a controller
/// process will, draws the plot, and only when both succeeded puts both in
/// place: a file the loader would refuse (e.g. a rig whose sampled loop is
/// unstable), a plot that cannot be drawn or a file that cannot be written
/// leaves neither behind. The report then names them.
fn write_outputs(
    rig: &AnyRig,
    design: Design,
    out: Option<&Path>,
    plot: Option<&Path>,
) -> Result<maglev::rigs::DesignReport> {
    let Design {
        report,
        controller_file,
        figure,
    } = design;
    let mut staged = Staged::default();
    if let (Some(path), Some(text)) = (out, &controller_file) {
        staged.controller_file(path, text, |tmp| rig.load_controller(tmp))?;
    }
    if let (Some(path), Some(figure)) = (plot, &figure) {
        let tmp = staged.add(path);
        crate::plot::draw_figure(&tmp, figure)
            .with_context(|| format!("cannot draw the plot {}", path.display()))?;
    }
    staged.commit()?;
    Ok(report)
}

/// The report with the files written named in its JSON and text.
fn name_outputs(
    mut report: maglev::rigs::DesignReport,
    rig_arg: &str,
    args: &DesignArgs,
) -> maglev::rigs::DesignReport {
    if let Some(path) = &args.out {
        let p = path.display();
        report.json["out"] = serde_json::json!(p.to_string());
        report.text.push_str(&format!(
            "controller file written to {p} (run it with `supervisor run --rig {rig_arg} --controller {p}`)\n"
        ));
    }
    if let Some(path) = &args.plot {
        report.json["plot"] = serde_json::json!(path.display().to_string());
        report
            .text
            .push_str(&format!("plot written to {}\n", path.display()));
    }
    report
}

/// Writes a rig's controller file to `path` once the rig's own loader,
/// as a control process runs it, accepts it: a file that would be refused
/// is never left behind.
pub fn write_controller_file<R: maglev::rigs::Rig>(rig: &R, path: &Path, text: &str) -> Result<()> {
    check_directory(path, "--out")?;
    let mut staged = Staged::default();
    staged.controller_file(path, text, |tmp| {
        let choice = maglev::rigs::ControllerChoice {
            file: Some(tmp.to_string()),
        };
        rig.controller(&choice).map(|_| ())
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

/// Files written under a temporary name beside their own and renamed into
/// place together by [`Staged::commit`]; dropped uncommitted, it removes
/// them.
#[derive(Default)]
struct Staged {
    files: Vec<(PathBuf, PathBuf)>,
}

impl Staged {
    /// The temporary path for `path` (same directory and extension, so
    /// that the PNG encoder still recognises it).
    fn add(&mut self, path: &Path) -> PathBuf {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = path.with_file_name(format!(".{}-partial-{name}", std::process::id()));
        self.files.push((tmp.clone(), path.to_path_buf()));
        tmp
    }

    /// `text` as the controller file for `path`, under its temporary name,
    /// loaded back by `load` (given that name) as a control process loads
    /// it: a file the loader refuses is never put in place.
    fn controller_file(
        &mut self,
        path: &Path,
        text: &str,
        load: impl FnOnce(&str) -> Result<()>,
    ) -> Result<()> {
        let tmp = self.add(path);
        std::fs::write(&tmp, text)
            .with_context(|| format!("cannot write the controller file {}", path.display()))?;
        load(&tmp.display().to_string()).with_context(|| {
            format!(
                "the controller was not written to {}: the loader refuses it",
                path.display()
            )
        })
    }

    /// Renames each file into place; on a failure the ones not yet
    /// renamed are removed (by `drop`).
    fn commit(mut self) -> Result<()> {
        while let Some((tmp, path)) = self.files.first().cloned() {
            std::fs::rename(&tmp, &path)
                .with_context(|| format!("cannot write {}", path.display()))?;
            self.files.remove(0);
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        for (tmp, _) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn design_err(rig: &str, args: &DesignArgs) -> String {
        format!(
            "{:#}",
            run("r", &AnyRig::load(rig).unwrap(), args).unwrap_err()
        )
    }

    #[test]
    fn other_rigs_refuse_every_bearing_flag_by_name() {
        let mut alpha = DesignArgs::default();
        alpha.options.Bearing.alpha = Some(1.0);
        let mut order = DesignArgs::default();
        order.options.Bearing.order = Some(24);
        let mut compare = DesignArgs::default();
        compare.options.Bearing.compare = true;
        let plot = DesignArgs {
            plot: Some("p.png".into()),
            ..Default::default()
        };
        for (a, want) in [
            (alpha, "--alpha is for the bearing rig"),
            (order, "--order is for the bearing rig"),
            (compare, "--compare is for the bearing rig"),
            (plot, "supervisor tune --plot"),
        ] {
            let e = design_err("pushpull", &a);
            assert!(e.contains(want) && e.contains("pushpull"), "{e}");
        }
    }

    #[test]
    fn output_paths_are_checked_before_designing() {
        let e = design_err(
            "bearing",
            &DesignArgs {
                plot: Some("plot.svg".into()),
                ..Default::default()
            },
        );
        assert!(e.contains("ending in .png"), "{e}");
        let e = design_err(
            "bearing",
            &DesignArgs {
                plot: Some("/nonexistent/dir/p.png".into()),
                ..Default::default()
            },
        );
        assert!(e.contains("/nonexistent/dir does not exist"), "{e}");
        let e = design_err(
            "ball",
            &DesignArgs {
                out: Some("/nonexistent/dir/k.toml".into()),
                ..Default::default()
            },
        );
        assert!(e.contains("--out") && e.contains("does not exist"), "{e}");
    }
}
