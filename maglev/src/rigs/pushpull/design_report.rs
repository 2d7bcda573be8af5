//! The push-pull axis's design report: the model's own constants, to
//! compare with what tuning identifies (seed 001).

use super::{Params, PushPullRig};
use crate::rigs::{DesignReport, RigDesign};
use serde_json::json;
use std::f64::consts::PI;

impl RigDesign for PushPullRig {
    type DesignOptions = crate::rigs::NoOptions;

    fn elsewhere(flag: &str) -> &'static str {
        match flag {
            "--plot" => "; `supervisor tune --plot` draws the push-pull tuning",
            _ => "",
        }
    }

    /// The rig file's PD law, calibrated from the rig file: runs as the
    /// built-in controller.
    fn controller_file(&self) -> anyhow::Result<Option<String>> {
        let header = "The push-pull axis's PD law (rig 2, seed 001) for maglev, the rig file's\n\
                      [controller] gains with the rig file's sensor calibration and balancing bias,\n\
                      as `supervisor design --rig pushpull --out FILE` writes it: run it with\n\
                      `supervisor run --controller FILE`; `supervisor tune --out FILE` writes the\n\
                      gains and calibration tuning measures.";
        let method =
            "PD of eq. (5)-(7) with the rig file's normalised gains Kp*, Kd*, T0 = 1/wn0, \
             the sensor read through the rig file's gain and offset, magnet p at the bias \
             that balances the mismatch (eq. 15)";
        Ok(Some(
            super::Gains::of_rig(self)
                .to_controller_file(self, method)
                .to_toml(header),
        ))
    }

    fn design_report(&self) -> anyhow::Result<DesignReport> {
        let json = report(self);
        let text = text(&json);
        Ok(DesignReport { json, text })
    }
}

fn report(rig: &PushPullRig) -> serde_json::Value {
    let p = rig.params();
    let wn0 = p.wn0();
    let beta = rig.rotor.mismatch_beta;
    let kp_star = rig.tuning.levitation_kp_star;
    json!({
        "rig": rig.rig.name,
        "kind": "pushpull",
        "wn0_rad_s": wn0,
        "wn0_hz": wn0 / (2.0 * PI),
        "t0_s": 1.0 / wn0,
        "ks_n_per_m": p.ks(),
        "ki_n_per_a": p.ki(),
        "Kp0_a_per_m": p.kp0(),
        "mismatch_beta": beta,
        "levitation_kp_star": kp_star,
        "predicted_offset_m": Params::predicted_offset_star(beta, kp_star) * p.gap,
        "balancing_bias_a": p.bias * (1.0 - beta).sqrt(),
    })
}

fn text(v: &serde_json::Value) -> String {
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    format!(
        "rig {rig}: push-pull axis (seed 001)\n\
         open-loop natural frequency  wn0 = {hz:.3} Hz ({rad:.2} rad/s), t0 = {t0:.3} ms\n\
         linearised (eq. 1)           ks = {ks:.4e} N/m   ki = {ki:.3} N/A   Kp0 = Ib/Xg = {kp0:.4} A/mm\n\
         mismatch beta = {beta}        offset at Kp* = {kps} (eq. 15): {off:.3} µm; balancing bias {bias:.4} A\n",
        rig = v["rig"].as_str().unwrap_or("?"),
        hz = f("wn0_hz"),
        rad = f("wn0_rad_s"),
        t0 = f("t0_s") * 1e3,
        ks = f("ks_n_per_m"),
        ki = f("ki_n_per_a"),
        kp0 = f("Kp0_a_per_m") * 1e-3,
        beta = f("mismatch_beta"),
        kps = f("levitation_kp_star"),
        off = f("predicted_offset_m") * 1e6,
        bias = f("balancing_bias_a"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn design_report_gives_the_papers_wn0_and_eq_15() {
        let rig = PushPullRig::built_in().expect("rig");
        let v = rig.design_report().expect("report").json;
        let hz = v["wn0_hz"].as_f64().unwrap_or(0.0);
        assert!((hz - 34.0).abs() < 0.05, "{hz}");
        // beta = 0.024 needs the paper's 0.2964 A.
        let bias = v["balancing_bias_a"].as_f64().unwrap_or(0.0);
        assert!((bias - 0.2964).abs() < 0.0002, "{bias}");
    }
}
