//! `supervisor design --rig bearing [--spin-rpm N] [--json] [--out FILE]`:
//! the thesis's `K_LSDP` (appendix B) for the bearing rig, its numbers, the
//! margin (B.9), stability and sensitivity peaks on the plant at the chosen
//! spin, and optionally the controller file a controller process loads.
//!
//! The design is always appendix B's (see `maglev::bearing::design`): the
//! rig file has no design section, and the spin only changes the plant it
//! is evaluated on, never the design (done at p = 0).

use anyhow::{bail, Context, Result};
use maglev::bearing::controller_file::{self, ControllerFile, CHECK_TIMING};
use maglev::bearing::design::{plant, sampled_closed_loop, timing_name};
use maglev::bearing::{k_lsdp, BearingRig, OUTPUT_NAMES};
use maglev::lti::{four_block_positive, lsdp_margin, sensitivity_peaks, SensitivityPoint};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Checks `--spin-rpm`: any finite number (negative spins the rotor the
/// other way, which the model allows); NaN and infinities are refused.
pub fn check_spin_rpm(spin_rpm: f64) -> Result<f64> {
    if !spin_rpm.is_finite() {
        bail!(
            "--spin-rpm {spin_rpm}: must be a finite number of rev/min (e.g. 0, 10000; a \
             negative value spins the rotor the other way)"
        );
    }
    Ok(spin_rpm)
}

/// Refuses the bearing-only flags for another rig.
pub fn refuse_bearing_flags(kind: &str, spin_rpm: Option<f64>, out: Option<&Path>) -> Result<()> {
    if spin_rpm.is_some() {
        bail!("--spin-rpm is for the bearing rig (--rig bearing); this is a {kind} rig");
    }
    if out.is_some() {
        bail!(
            "--out writes a bearing controller file (--rig bearing); a {kind} rig's design is \
             its gains, printed by `supervisor design` (--json for a file)"
        );
    }
    Ok(())
}

/// The design and what was evaluated of it.
pub struct BearingDesign {
    pub json: Value,
    pub file: ControllerFile,
}

/// What `--rig` named, as the controller file records it: a built-in name
/// as is, a rig file by its absolute path (so that the file loads from
/// anywhere).
pub fn rig_source(rig_arg: &str) -> String {
    if maglev::rig::BUILT_IN.iter().any(|(n, _)| *n == rig_arg) {
        return rig_arg.to_string();
    }
    std::fs::canonicalize(rig_arg)
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| rig_arg.to_string())
}

/// Designs `K_LSDP` for `rig` and evaluates it on the plant at `spin_rpm`.
pub fn design(rig: &BearingRig, rig_arg: &str, spin_rpm: f64) -> Result<BearingDesign> {
    let spin_rpm = check_spin_rpm(spin_rpm)?;
    let t0 = Instant::now();
    let d = k_lsdp(rig).with_context(|| {
        format!(
            "designing K_LSDP (appendix B: its weights and gamma 7.0796 / 4.4222) for rig '{}'",
            rig.rig.name
        )
    })?;
    let design_seconds = t0.elapsed().as_secs_f64();
    let params = rig.params();
    let p = plant(&params, spin_rpm)?;
    let margin = lsdp_margin(&d, &p).context("margin (B.9)")?;
    let cl = four_block_positive(&p, &d.controller)?;
    let abscissa = cl.stability_abscissa()?;
    let stable = abscissa < 0.0;
    let peaks = if stable {
        let s = sensitivity_peaks(&p, &d.controller, SensitivityPoint::Output)?;
        Value::Array(
            s.iter()
                .map(|sp| {
                    json!({
                        "axis": OUTPUT_NAMES[sp.axis],
                        "peak": sp.peak,
                        "peak_db": sp.peak_db,
                        "frequency_hz": sp.frequency_hz,
                        "zone": sp.zone.as_str(),
                    })
                })
                .collect(),
        )
    } else {
        Value::Null
    };
    let file = ControllerFile::from_lsdp(&d, rig, &rig_source(rig_arg), Some((spin_rpm, margin)))?;
    let ts = file.discretisation.sample_time_s;
    let sampled = sampled_closed_loop(&params, spin_rpm, &file.discrete, ts, CHECK_TIMING)?;
    let poles: Vec<Value> = d
        .controller
        .poles()?
        .iter()
        .map(|z| json!([z.re, z.im]))
        .collect();
    let json = json!({
        "rig": rig.rig.name,
        "method": "McFarlane-Glover loop shaping, K_LSDP of appendix B (vertical and horizontal designed apart at p = 0, block-diagonal)",
        "spin_rpm": spin_rpm,
        "eps_max_vertical": d.eps_max_v,
        "eps_max_horizontal": d.eps_max_h,
        "gamma_min_vertical": d.gamma_min_v,
        "gamma_min_horizontal": d.gamma_min_h,
        "gamma_vertical": d.gamma_v,
        "gamma_horizontal": d.gamma_h,
        "controller_order": d.controller.nstates(),
        "controller_poles": poles,
        "margin": margin,
        "margin_design_plant": d.margin,
        "closed_loop_stable": stable,
        "closed_loop_abscissa_rad_s": abscissa,
        "sampled": {
            "method": file.discretisation.method,
            "sample_time_s": ts,
            "control_rate_hz": rig.simulation.control_rate_hz,
            "timing": timing_name(CHECK_TIMING),
            "spectral_radius": sampled.spectral_radius(),
            "stable": sampled.is_stable(),
        },
        "sensitivity_peaks": peaks,
        "design_seconds": design_seconds,
    });
    Ok(BearingDesign { json, file })
}

impl BearingDesign {
    /// Writes the controller file after loading it back the way a
    /// controller process will: a file the loader would refuse (e.g. a
    /// rig whose sampled loop is unstable) is not written.
    pub fn write(&mut self, path: &Path) -> Result<()> {
        let text = self.file.to_toml();
        controller_file::load(&text).with_context(|| {
            format!(
                "the controller was not written to {}: the loader refuses it",
                path.display()
            )
        })?;
        std::fs::write(path, &text)
            .with_context(|| format!("cannot write the controller file {}", path.display()))?;
        self.json["out"] = json!(path.display().to_string());
        Ok(())
    }
}

/// The report as text, one quantity per line.
pub fn text(v: &Value) -> String {
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let mut s = format!(
        "rig {rig}: K_LSDP (thesis appendix B), McFarlane-Glover loop shaping\n\
         eps_max (vertical, horizontal)    {ev:.4}  {eh:.4}\n\
         gamma_min (vertical, horizontal)  {gmv:.4}  {gmh:.4}\n\
         gamma (vertical, horizontal)      {gv:.4}  {gh:.4}\n\
         controller order                  {order}\n\
         plant evaluated at                {spin} rpm\n\
         margin (B.9)                      {margin:.4}   (design plant, 0 rpm: {m0:.4})\n\
         closed loop                       {stable} (largest pole real part {abs:.2} rad/s)\n\
         sampled loop                      {sstable} ({method} at {rate} Hz, {timing}: spectral radius {rho:.6})\n",
        rig = v["rig"].as_str().unwrap_or("?"),
        ev = f("eps_max_vertical"),
        eh = f("eps_max_horizontal"),
        gmv = f("gamma_min_vertical"),
        gmh = f("gamma_min_horizontal"),
        gv = f("gamma_vertical"),
        gh = f("gamma_horizontal"),
        order = v["controller_order"],
        spin = f("spin_rpm"),
        margin = f("margin"),
        m0 = f("margin_design_plant"),
        stable = if v["closed_loop_stable"].as_bool() == Some(true) {
            "stable"
        } else {
            "UNSTABLE"
        },
        abs = f("closed_loop_abscissa_rad_s"),
        method = v["sampled"]["method"].as_str().unwrap_or("?"),
        rate = v["sampled"]["control_rate_hz"].as_f64().unwrap_or(f64::NAN),
        timing = v["sampled"]["timing"].as_str().unwrap_or("?"),
        sstable = if v["sampled"]["stable"].as_bool() == Some(true) {
            "stable"
        } else {
            "UNSTABLE"
        },
        rho = v["sampled"]["spectral_radius"].as_f64().unwrap_or(f64::NAN),
    );
    match v["sensitivity_peaks"].as_array() {
        Some(peaks) => {
            s.push_str("sensitivity peaks (ISO 14839-3 zone)\n");
            for p in peaks {
                s.push_str(&format!(
                    "  {:<5} {:.3} ({:.2} dB) at {:.2} Hz, zone {}\n",
                    p["axis"].as_str().unwrap_or("?"),
                    p["peak"].as_f64().unwrap_or(f64::NAN),
                    p["peak_db"].as_f64().unwrap_or(f64::NAN),
                    p["frequency_hz"].as_f64().unwrap_or(f64::NAN),
                    p["zone"].as_str().unwrap_or("?"),
                ));
            }
        }
        None => s.push_str("sensitivity peaks                 none: the closed loop is unstable\n"),
    }
    s.push_str("controller poles (rad/s)\n");
    if let Some(poles) = v["controller_poles"].as_array() {
        for chunk in poles.chunks(4) {
            let row: Vec<String> = chunk
                .iter()
                .map(|p| {
                    let re = p[0].as_f64().unwrap_or(f64::NAN);
                    let im = p[1].as_f64().unwrap_or(f64::NAN);
                    if im.abs() <= 1e-9 * re.abs() {
                        format!("{re:.5e}")
                    } else {
                        format!("{re:.5e} {im:+.5e}i")
                    }
                })
                .collect();
            s.push_str(&format!("  {}\n", row.join("   ")));
        }
    }
    s.push_str(&format!(
        "design time                       {:.1} ms\n",
        f("design_seconds") * 1e3
    ));
    if let Some(out) = v["out"].as_str() {
        s.push_str(&format!("controller written to             {out}\n"));
    }
    s
}

/// `supervisor design` for the bearing rig: the report (JSON value and
/// text), after writing the controller to `out` if given.
pub fn run(
    rig: &BearingRig,
    rig_arg: &str,
    spin_rpm: Option<f64>,
    out: Option<&PathBuf>,
) -> Result<(Value, String)> {
    let mut d = design(rig, rig_arg, spin_rpm.unwrap_or(0.0))?;
    if let Some(p) = out {
        d.write(p)?;
    }
    let t = text(&d.json);
    Ok((d.json, t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spin_must_be_finite_and_may_be_negative() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = check_spin_rpm(bad).unwrap_err().to_string();
            assert!(e.contains("--spin-rpm") && e.contains("finite"), "{e}");
        }
        assert_eq!(check_spin_rpm(-10000.0).unwrap(), -10000.0);
        assert_eq!(check_spin_rpm(0.0).unwrap(), 0.0);
    }

    #[test]
    fn bearing_flags_are_refused_for_other_rigs_by_name() {
        assert!(refuse_bearing_flags("suspension", None, None).is_ok());
        let e = refuse_bearing_flags("pushpull", Some(1.0), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("pushpull") && e.contains("--spin-rpm"), "{e}");
        let e = refuse_bearing_flags("suspension", None, Some(Path::new("k.toml")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--out") && e.contains("suspension"), "{e}");
    }

    #[test]
    fn the_report_of_an_unstable_spin_says_so() {
        let rig = BearingRig::built_in().unwrap();
        let d = design(&rig, "bearing", 200000.0).unwrap();
        assert_eq!(d.json["closed_loop_stable"], false);
        assert_eq!(d.json["sampled"]["stable"], false);
        let t = text(&d.json);
        assert!(t.contains("UNSTABLE"), "{t}");
        assert!(t.contains("none: the closed loop is unstable"), "{t}");
        // The design is the same at any spin; only its evaluation changes.
        assert_eq!(d.json["controller_order"], 36);
        let stable = design(&rig, "bearing", 0.0).unwrap();
        assert_eq!(d.json["controller_poles"], stable.json["controller_poles"]);
        assert_eq!(rig_source("bearing"), "bearing");
    }
}
