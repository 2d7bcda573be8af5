//! `supervisor design --rig bearing --method hadamard [--alpha A]
//! [--order N] [--spin-rpm N]`: the Hadamard-weighted design of seed 002
//! (sections 2.3, 4.1-4.2), its reduction and the evaluation every bearing
//! controller gets, reported as JSON and text; the reduced controller as a
//! controller file.

use super::lsdp::{check_spin_rpm, evaluation_text, BearingDesign, PlotInputs};
use crate::rigs::bearing::controller_file;
use crate::rigs::bearing::{hadamard_design_on, BearingRig, HadamardOptions};
use crate::rigs::DesignProgress;
use anyhow::{bail, Context, Result};
use serde_json::{json, Value};

/// Checks `alpha` and `order` before a design that takes a minute starts.
pub fn check(alpha: f64, order: usize) -> Result<()> {
    if !alpha.is_finite() || alpha < 0.0 {
        bail!("--alpha {alpha}: the cross-coupling weight must be a finite number, 0 or more (the thesis: 0, 10, 100)");
    }
    if order == 0 {
        bail!("--order 0: the reduced K_h needs at least one state (the thesis: 24)");
    }
    Ok(())
}

/// The design spin of the Hadamard designs (thesis section 4.1).
pub const DESIGN_SPIN_RPM: f64 = 10000.0;

/// Designs the Hadamard-weighted controller for `rig` at 10000 rpm, reduces
/// `K_h` to `order` states and evaluates the reduced controller on the
/// plant at `spin_rpm` (see [`super::lsdp::evaluate`]).
pub fn design(
    rig: &BearingRig,
    alpha: f64,
    order: usize,
    spin_rpm: f64,
    progress: &mut dyn DesignProgress,
) -> Result<BearingDesign> {
    check(alpha, order)?;
    let spin_rpm = check_spin_rpm(spin_rpm)?;
    let opts = HadamardOptions::thesis(alpha, order);
    progress.message(&format!(
        "alpha = {alpha}: Hadamard-weighted synthesis, K_h reduced to {order} states"
    ));
    let d = hadamard_design_on(&rig.params(), &opts).with_context(|| {
        format!(
            "the Hadamard-weighted design (alpha = {alpha}, K_h reduced to {order} states) for rig '{}'",
            rig.rig.name
        )
    })?;
    let file = controller_file::hadamard_file(&d, opts.spin_rpm, rig)?;
    let hsv: Vec<f64> = d.hankel_singular_values.iter().take(40).copied().collect();
    let regularity = d.regularity.as_ref().map(|r| r.passed);
    let json = json!({
        "rig": rig.rig.name,
        "method": "hadamard",
        "alpha": d.alpha,
        "design_spin_rpm": opts.spin_rpm,
        "gamma_opt": d.gamma_opt,
        "gamma": d.gamma,
        "gamma_evaluations": d.gamma_evaluations,
        "regularity_checks_passed": regularity,
        "synthesis_order": d.synthesis_order,
        "controller_order_full": d.controller_order_full,
        "kh_numerical_order": d.kh_numerical_order,
        "reduced_order": d.reduced_order,
        "reduced_controller_order": d.reduced_controller_order,
        "hankel_singular_values": hsv,
        "error_bound": d.error_bound,
        "margin_full": d.margin_full,
        "margin_reduced": d.margin_reduced,
        "riccati_residual_max": d.riccati_residual_max,
        "design_seconds": d.timings.total,
    });
    let plot = PlotInputs {
        label: format!("alpha = {}", d.alpha),
        full: d.k_h.clone(),
        reduced: Some(d.k_hr.clone()),
        controller: d.controller.clone(),
        responses: Vec::new(),
    };
    progress.message(&format!(
        "alpha = {alpha}: evaluation: loops, sensitivities, step responses"
    ));
    BearingDesign::evaluated(rig, json, file, spin_rpm, plot)
}

/// The report as text.
pub fn text(v: &Value) -> String {
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let hsv = v["hankel_singular_values"]
        .as_array()
        .map(|a| {
            a.iter()
                .take(8)
                .map(|h| format!("{:.4}", h.as_f64().unwrap_or(f64::NAN)))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default();
    let mut s = format!(
        "rig {rig}: Hadamard-weighted loop shaping, alpha = {a}, designed at {ds} rpm\n\
         gamma_opt, gamma                  {go:.5}, {g:.5} ({ge} Riccati equations; regularity checks A.1-A.7 {reg})\n\
         orders                            K_h {so}, with compensators {co}; K_h numerically {km}\n\
         reduced                           K_h {ro}, controller {rco}\n\
         Hankel singular values            {hsv} ...\n\
         error bound (C.5)                 {eb:.3e}\n\
         margin (2.28) at {ds} rpm        full {mf:.4}, reduced {mr:.4}\n\
         plant evaluated at                {spin} rpm\n",
        rig = v["rig"].as_str().unwrap_or("?"),
        a = f("alpha"),
        ds = f("design_spin_rpm"),
        go = f("gamma_opt"),
        g = f("gamma"),
        ge = v["gamma_evaluations"],
        reg = match v["regularity_checks_passed"].as_bool() {
            Some(true) => "passed",
            Some(false) => "FAILED",
            None => "not run",
        },
        so = v["synthesis_order"],
        co = v["controller_order_full"],
        km = v["kh_numerical_order"],
        ro = v["reduced_order"],
        rco = v["reduced_controller_order"],
        eb = f("error_bound"),
        mf = f("margin_full"),
        mr = f("margin_reduced"),
        spin = f("spin_rpm"),
    );
    s.push_str(&evaluation_text(v));
    s.push_str(&format!(
        "design time                       {:.1} s\n",
        f("design_seconds")
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_alpha_and_order_are_refused_before_designing() {
        for a in [f64::NAN, -1.0, f64::INFINITY] {
            let e = check(a, 24).unwrap_err().to_string();
            assert!(e.contains("--alpha"), "{e}");
        }
        assert!(check(10.0, 0).unwrap_err().to_string().contains("--order"));
        assert!(check(0.0, 24).is_ok());
    }
}
