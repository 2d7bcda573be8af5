//! `supervisor design --rig bearing [--spin-rpm N]`: the thesis's
//! `K_LSDP` (appendix B) for the bearing rig, its numbers, the margin
//! (B.9), stability and sensitivity peaks on the plant at the chosen spin,
//! and its controller file; and the evaluation every bearing controller
//! gets ([`evaluate`]).
//!
//! The design is always appendix B's (see `rigs::bearing::design`): the
//! rig file has no design section, and the spin only changes the plant it
//! is evaluated on, never the design (done at p = 0).

use super::figure::{DesignPlot, DisturbanceTrace, SigmaCurve};
use crate::figure::Figure;
use crate::lti::grid::log_grid;
use crate::lti::hadamard::{rga_curve, rga_numbers, sigma_curve};
use crate::lti::{four_block_positive, lsdp_margin, sensitivity_peaks, LtiError, SensitivityPoint};
use crate::rigs::bearing::controller_file;
use crate::rigs::bearing::design::{plant, sampled_closed_loop, timing_name};
use crate::rigs::bearing::{
    disturbance_response, k_lsdp, BearingRig, DisturbanceResponse, OUTPUT_NAMES,
};
use crate::rigs::controller_file::{ControllerFile, CHECK_TIMING};
use crate::rigs::DesignProgress;
use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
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

/// The design and what was evaluated of it.
pub struct BearingDesign {
    pub json: Value,
    pub file: ControllerFile,
    pub plot: PlotInputs,
    /// The spin of the plant it was evaluated on, rpm.
    pub spin_rpm: f64,
}

/// Spins of the 100 N left-end disturbance responses (thesis Figs. 5.1-5.8).
pub const DISTURBANCE_SPINS_RPM: [f64; 2] = [10000.0, 20000.0];
/// The disturbance: a 100 N downward step at the left bearing end.
pub const DISTURBANCE_FORCE_N: f64 = 100.0;

/// What is evaluated of any bearing controller (`u = K y`, `controller`
/// continuous, `discrete` what runs): the closed loop with the plant at
/// `spin_rpm`, its sensitivity peaks with their ISO 14839-3 zones and its
/// RGA numbers, the sampled loop as the stack runs it, and the linear
/// responses to the 100 N left-end step at 10000 and 20000 rpm.
pub fn evaluate(
    rig: &BearingRig,
    controller: &crate::lti::StateSpace,
    discrete: &crate::rigs::bearing::DiscreteController,
    spin_rpm: f64,
) -> Result<Evaluation> {
    let params = rig.params();
    let p = plant(&params, spin_rpm)?;
    let cl = four_block_positive(&p, controller)?;
    let abscissa = cl.stability_abscissa()?;
    let stable = abscissa < 0.0;
    let (peaks, rga) = if stable {
        let s = sensitivity_peaks(&p, controller, SensitivityPoint::Output)?;
        let peaks = Value::Array(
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
        );
        let r = rga_numbers(&p, controller)?;
        let rga = json!({
            "at_1hz": r.at_1hz,
            "at_10hz": r.at_10hz,
            "at_100hz": r.at_100hz,
            "peak": r.peak,
            "peak_hz": r.peak_hz,
        });
        (peaks, rga)
    } else {
        (Value::Null, Value::Null)
    };
    let ts = rig.control_period_s();
    let sampled = sampled_closed_loop(&params, spin_rpm, discrete, ts, CHECK_TIMING)?;
    let mut disturbance = Vec::new();
    let mut responses = Vec::new();
    for rpm in DISTURBANCE_SPINS_RPM {
        disturbance.push(
            match disturbance_response(&params, rpm, controller, DISTURBANCE_FORCE_N) {
                Ok(r) => {
                    let pk = r.peaks();
                    responses.push(r);
                    json!({
                        "spin_rpm": rpm,
                        "vertical_peak_m": pk.vertical_peak,
                        "horizontal_peak_m": pk.horizontal_peak,
                    })
                }
                Err(LtiError::Unstable { .. }) => json!({ "spin_rpm": rpm, "unstable": true }),
                Err(e) => return Err(e.into()),
            },
        );
    }
    let json = json!({
        "spin_rpm": spin_rpm,
        "controller_order": controller.nstates(),
        "closed_loop_stable": stable,
        "closed_loop_abscissa_rad_s": abscissa,
        "sampled": {
            "method": "tustin",
            "sample_time_s": ts,
            "control_rate_hz": rig.simulation.control_rate_hz,
            "timing": timing_name(CHECK_TIMING),
            "spectral_radius": sampled.spectral_radius(),
            "stable": sampled.is_stable(),
        },
        "sensitivity_peaks": peaks,
        "rga_number": rga,
        "disturbance_force_n": DISTURBANCE_FORCE_N,
        "disturbance": disturbance,
    });
    Ok(Evaluation { json, responses })
}

/// [`evaluate`]'s numbers, and the disturbance responses behind them (at
/// the spins where the loop is stable) for the plot.
pub struct Evaluation {
    pub json: Value,
    pub responses: Vec<DisturbanceResponse>,
}

/// Adds every key of `extra` to the object `v`.
pub fn merge(v: &mut Value, extra: Value) {
    if let (Some(o), Value::Object(e)) = (v.as_object_mut(), extra) {
        o.extend(e);
    }
}

/// Designs `K_LSDP` for `rig` and evaluates it on the plant at `spin_rpm`.
pub fn design(
    rig: &BearingRig,
    spin_rpm: f64,
    progress: &mut dyn DesignProgress,
) -> Result<BearingDesign> {
    let spin_rpm = check_spin_rpm(spin_rpm)?;
    progress.message("K_LSDP: loop-shaping design (appendix B)");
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
    let file = controller_file::lsdp_file(&d, rig, Some((spin_rpm, margin)))?;
    let poles: Vec<Value> = d
        .controller
        .poles()?
        .iter()
        .map(|z| json!([z.re, z.im]))
        .collect();
    let json = json!({
        "rig": rig.rig.name,
        "method": "McFarlane-Glover loop shaping, K_LSDP of appendix B (vertical and horizontal designed apart at p = 0, block-diagonal)",
        "eps_max_vertical": d.eps_max_v,
        "eps_max_horizontal": d.eps_max_h,
        "gamma_min_vertical": d.gamma_min_v,
        "gamma_min_horizontal": d.gamma_min_h,
        "gamma_vertical": d.gamma_v,
        "gamma_horizontal": d.gamma_h,
        "controller_poles": poles,
        "margin": margin,
        "margin_design_plant": d.margin,
        "design_seconds": design_seconds,
    });
    let plot = PlotInputs {
        label: "K_LSDP".to_string(),
        full: d.k_inf.clone(),
        reduced: None,
        controller: d.controller.clone(),
        responses: Vec::new(),
    };
    progress.message("K_LSDP: evaluation: loops, sensitivities, step responses");
    BearingDesign::evaluated(rig, json, file, spin_rpm, plot)
}

impl BearingDesign {
    /// A design's own report `json` completed by [`evaluate`] of
    /// `plot.controller` (whose responses the plot then draws).
    pub fn evaluated(
        rig: &BearingRig,
        mut json: Value,
        file: ControllerFile,
        spin_rpm: f64,
        mut plot: PlotInputs,
    ) -> Result<BearingDesign> {
        let discrete = controller_file::discrete_part(&file)
            .context("the design's controller file has no 4x4 discrete part")?;
        let e = evaluate(rig, &plot.controller, &discrete, spin_rpm)?;
        merge(&mut json, e.json);
        plot.responses = e.responses;
        Ok(BearingDesign {
            json,
            file,
            plot,
            spin_rpm,
        })
    }
}

/// What `--plot` draws of one design: the singular values of the
/// shaped-plant controller as designed (`full`: `K_inf` of `K_LSDP`, `K_h`
/// of a Hadamard design) and reduced, as Figs. 4.3-4.5 draw them (the
/// compensators `Cpre`, `Cpost` are common to all designs and would only
/// hide the difference), and the RGA number and disturbance responses of
/// `controller` (`u = K y` on the bearing).
pub struct PlotInputs {
    pub label: String,
    pub full: crate::lti::StateSpace,
    pub reduced: Option<crate::lti::StateSpace>,
    pub controller: crate::lti::StateSpace,
    /// From [`evaluate`].
    pub responses: Vec<DisturbanceResponse>,
}

/// Frequency range and points of the plotted curves, Hz.
const PLOT_HZ: (f64, f64, usize) = (0.1, 1000.0, 200);

impl PlotInputs {
    /// The curves of the plot, RGA number at `spin_rpm`.
    pub fn curves(&self, rig: &BearingRig, spin_rpm: f64) -> Result<DesignPlot> {
        let hz = log_grid(PLOT_HZ.0, PLOT_HZ.1, PLOT_HZ.2);
        let sigma = |sys: &crate::lti::StateSpace| -> Result<SigmaCurve> {
            Ok(hz.iter().copied().zip(sigma_curve(sys, &hz)?).collect())
        };
        let rga = rga_curve(&plant(&rig.params(), spin_rpm)?, &self.controller, &hz)?;
        let disturbance = self
            .responses
            .iter()
            .map(|r| DisturbanceTrace {
                spin_rpm: r.spin_rpm,
                t_s: r.t_s(),
                gaps_m: r.gaps_m.clone(),
            })
            .collect();
        Ok(DesignPlot {
            label: self.label.clone(),
            sigma_full: sigma(&self.full)?,
            sigma_reduced: self.reduced.as_ref().map(sigma).transpose()?,
            rga: hz.iter().copied().zip(rga).collect(),
            disturbance,
        })
    }
}

/// The figure of `designs` (their RGA numbers at `spin_rpm`).
pub fn figure_of(rig: &BearingRig, spin_rpm: f64, designs: &[&PlotInputs]) -> Result<Figure> {
    let curves = designs
        .iter()
        .map(|d| {
            d.curves(rig, spin_rpm)
                .with_context(|| format!("the curves of {} for the plot", d.label))
        })
        .collect::<Result<Vec<_>>>()?;
    super::figure::figure(&curves)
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
         margin (B.9)                      {margin:.4}   (design plant, 0 rpm: {m0:.4})\n",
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
    );
    s.push_str(&evaluation_text(v));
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
    s
}

/// The lines of [`evaluate`]'s keys in a report.
pub fn evaluation_text(v: &Value) -> String {
    let f = |x: &Value| x.as_f64().unwrap_or(f64::NAN);
    let stable = |x: &Value| {
        if x.as_bool() == Some(true) {
            "stable"
        } else {
            "UNSTABLE"
        }
    };
    let sm = &v["sampled"];
    let mut s = format!(
        "closed loop                       {st} (largest pole real part {abs:.2} rad/s)\n\
         sampled loop                      {sst} ({method} at {rate} Hz, {timing}: spectral radius {rho:.6})\n",
        st = stable(&v["closed_loop_stable"]),
        abs = f(&v["closed_loop_abscissa_rad_s"]),
        sst = stable(&sm["stable"]),
        method = sm["method"].as_str().unwrap_or("?"),
        rate = f(&sm["control_rate_hz"]),
        timing = sm["timing"].as_str().unwrap_or("?"),
        rho = f(&sm["spectral_radius"]),
    );
    match v["sensitivity_peaks"].as_array() {
        Some(peaks) => {
            s.push_str("sensitivity peaks (ISO 14839-3 zone)\n");
            for p in peaks {
                s.push_str(&format!(
                    "  {:<5} {:.3} ({:.2} dB) at {:.2} Hz, zone {}\n",
                    p["axis"].as_str().unwrap_or("?"),
                    f(&p["peak"]),
                    f(&p["peak_db"]),
                    f(&p["frequency_hz"]),
                    p["zone"].as_str().unwrap_or("?"),
                ));
            }
        }
        None => s.push_str("sensitivity peaks                 none: the closed loop is unstable\n"),
    }
    let r = &v["rga_number"];
    if r.is_object() {
        s.push_str(&format!(
            "RGA number of (I-PK)^-1 P         1 Hz {:.4}, 10 Hz {:.4}, 100 Hz {:.4}, peak {:.4} at {:.1} Hz\n",
            f(&r["at_1hz"]),
            f(&r["at_10hz"]),
            f(&r["at_100hz"]),
            f(&r["peak"]),
            f(&r["peak_hz"]),
        ));
    }
    if let Some(ds) = v["disturbance"].as_array() {
        s.push_str(&format!(
            "{} N step at the left end          peak gap deviation, vertical / horizontal\n",
            f(&v["disturbance_force_n"])
        ));
        for d in ds {
            if d["unstable"].as_bool() == Some(true) {
                s.push_str(&format!(
                    "  {:>6} rpm                      UNSTABLE\n",
                    f(&d["spin_rpm"])
                ));
            } else {
                s.push_str(&format!(
                    "  {:>6} rpm                      {:.2} µm / {:.3} µm\n",
                    f(&d["spin_rpm"]),
                    f(&d["vertical_peak_m"]) * 1e6,
                    f(&d["horizontal_peak_m"]) * 1e6,
                ));
            }
        }
    }
    s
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
    fn the_report_of_an_unstable_spin_says_so() {
        let rig = BearingRig::built_in().unwrap();
        let d = design(&rig, 200000.0, &mut |_: &str| {}).unwrap();
        assert_eq!(d.json["closed_loop_stable"], false);
        assert_eq!(d.json["sampled"]["stable"], false);
        let t = text(&d.json);
        assert!(t.contains("UNSTABLE"), "{t}");
        assert!(t.contains("none: the closed loop is unstable"), "{t}");
        // The design is the same at any spin; only its evaluation changes.
        assert_eq!(d.json["controller_order"], 36);
        let stable = design(&rig, 0.0, &mut |_: &str| {}).unwrap();
        assert_eq!(d.json["controller_poles"], stable.json["controller_poles"]);
    }
}
