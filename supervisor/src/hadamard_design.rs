//! `supervisor design --rig bearing --method hadamard [--alpha A]
//! [--order N]`: the Hadamard-weighted design of seed 002 (sections 2.3,
//! 4.1-4.2) and its reduction, reported as JSON and text.

use anyhow::{bail, Result};
use maglev::lti::hadamard_design;
use serde_json::{json, Value};

/// The design methods of `supervisor design --rig bearing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// McFarlane-Glover loop shaping, K_LSDP of appendix B.
    Lsdp,
    /// Hadamard-weighted H-infinity-Frobenius loop shaping, reduced.
    Hadamard,
}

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

pub fn report(alpha: f64, order: usize) -> Result<(Value, String)> {
    check(alpha, order)?;
    let d = hadamard_design(alpha, order)?;
    let hsv: Vec<f64> = d.hankel_singular_values.iter().take(40).copied().collect();
    let v = json!({
        "method": "hadamard",
        "alpha": d.alpha,
        "gamma_opt": d.gamma_opt,
        "gamma": d.gamma,
        "synthesis_order": d.synthesis_order,
        "controller_order_full": d.controller_order_full,
        "reduced_order": d.reduced_order,
        "reduced_controller_order": d.reduced_controller_order,
        "hankel_singular_values": hsv,
        "error_bound": d.error_bound,
        "margin_full": d.margin_full,
        "margin_reduced": d.margin_reduced,
        "rga_number": {
            "at_1hz": d.rga.at_1hz,
            "at_10hz": d.rga.at_10hz,
            "at_100hz": d.rga.at_100hz,
            "peak": d.rga.peak,
            "peak_hz": d.rga.peak_hz,
        },
        "riccati_residual_max": d.riccati_residual_max,
        "design_seconds": d.timings.total,
    });
    let text = format!(
        "bearing: Hadamard-weighted loop shaping, alpha = {a}\n\
         gamma_opt {go:.5}, gamma {g:.5}\n\
         orders: K_h {so}, with compensators {co}; reduced K_h {ro}, controller {rco}\n\
         Hankel singular values {hsv}\n\
         error bound (C.5) {eb:.3e}\n\
         margin (2.28): full {mf:.4}, reduced {mr:.4}\n\
         RGA number: 1 Hz {r1:.4}, 10 Hz {r10:.4}, 100 Hz {r100:.4}, peak {rp:.4} at {rph:.1} Hz\n\
         designed in {t:.1} s\n",
        a = d.alpha,
        go = d.gamma_opt,
        g = d.gamma,
        so = d.synthesis_order,
        co = d.controller_order_full,
        ro = d.reduced_order,
        rco = d.reduced_controller_order,
        hsv = d
            .hankel_singular_values
            .iter()
            .take(8)
            .map(|h| format!("{h:.4}"))
            .collect::<Vec<_>>()
            .join(", "),
        eb = d.error_bound,
        mf = d.margin_full,
        mr = d.margin_reduced,
        r1 = d.rga.at_1hz,
        r10 = d.rga.at_10hz,
        r100 = d.rga.at_100hz,
        rp = d.rga.peak,
        rph = d.rga.peak_hz,
        t = d.timings.total,
    );
    Ok((v, text))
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
