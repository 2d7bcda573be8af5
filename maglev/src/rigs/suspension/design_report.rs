//! The suspension's design report: Table 2 of seed 000 from the rig
//! file's values.

use super::model::Design;
use super::SuspensionRig;
use crate::rigs::{DesignReport, RigDesign};
use serde_json::json;

impl RigDesign for SuspensionRig {
    type DesignOptions = crate::rigs::NoOptions;

    /// Eq. (10) with the gains of Table 2: runs as the built-in controller.
    fn controller_file(&self) -> anyhow::Result<Option<String>> {
        let header = "The suspension's state feedback (rig 1, seed 000) for maglev, as `supervisor design\n\
                      --rig suspension --out FILE` writes it: run it with `supervisor run --controller FILE`.\n\
                      The operating point (X0, I0, E0) comes from the rig the file is run on.";
        Ok(Some(
            super::control::state_feedback_file(self).to_toml(header),
        ))
    }

    fn design_report(&self) -> anyhow::Result<DesignReport> {
        let json = report(self);
        let text = text(&json);
        Ok(DesignReport { json, text })
    }
}

fn report(rig: &SuspensionRig) -> serde_json::Value {
    let d = Design::from_rig(rig);
    let b = d.base;
    let x_rest0 = rig.mechanics.rest_gap_m / b.x0;
    let eup0 = rig.amplifier.max_output_v / b.e0;
    let wn_rad_s = d.natural_frequency_rad_s();
    json!({
        "rig": rig.rig.name,
        "T0_s": b.t0,
        "V0_m_s": b.v0,
        "I0_a": b.i0,
        "E0_v": b.e0,
        "H": b.h,
        "a": b.a,
        "amplifier": format!("{:?}", d.polarity).to_lowercase(),
        "wn": d.wn,
        "K0": d.k0,
        "Kv0": d.kv0,
        "Ki0": d.ki0,
        "K_v_per_m": d.k,
        "Kv_v_per_m_s": d.kv,
        "Ki_v_per_a": d.ki,
        "natural_frequency_rad_s": wn_rad_s,
        "natural_frequency_hz": wn_rad_s / (2.0 * std::f64::consts::PI),
        "settling_time_2pct_s": 6.6 / d.wn * b.t0,
        "force_sensitivity_dx0_dF0": d.force_sensitivity(),
        "rest_gap0": x_rest0,
        "upper_limit0": eup0,
        "lift_off_time_s": d.lift_off_time0(x_rest0, eup0).map(|t| t * b.t0),
    })
}

fn text(v: &serde_json::Value) -> String {
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let lift = match v["lift_off_time_s"].as_f64() {
        Some(t) => format!("{:.4} s", t),
        None => "never (upper limit below the rest gap's need, eq. 25)".to_string(),
    };
    format!(
        "rig {rig}: Table 2 of seed 000\n\
         base quantities (eq. 4)   T0 = {t0:.4} s   V0 = {v0:.4} m/s   I0 = {i0:.4} A   E0 = {e0:.3} V\n\
         similarity (eq. 5)        H = {h:.4}   a = {a:.4}\n\
         wn (Table 1, {amp})   wn = {wn:.4}\n\
         gains (eq. 18)            K0 = {k0:.4}   Kv0 = {kv0:.4}   Ki0 = {ki0:.4}\n\
         gains (eq. 11')           K = {k:.4e} V/m   Kv = {kv:.2} V/(m/s)   Ki = {ki:.2} V/A\n\
         natural frequency         {wr:.2} rad/s ({wh:.3} Hz), 2 % settling {ts:.3} s\n\
         force sensitivity (32)    dx0/dF0 = {fs:.4}\n\
         lift-off at upper limit   {lift} (eq. 24)\n",
        rig = v["rig"].as_str().unwrap_or("?"),
        amp = v["amplifier"].as_str().unwrap_or("?"),
        t0 = f("T0_s"),
        v0 = f("V0_m_s"),
        i0 = f("I0_a"),
        e0 = f("E0_v"),
        h = f("H"),
        a = f("a"),
        wn = f("wn"),
        k0 = f("K0"),
        kv0 = f("Kv0"),
        ki0 = f("Ki0"),
        k = f("K_v_per_m"),
        kv = f("Kv_v_per_m_s"),
        ki = f("Ki_v_per_a"),
        wr = f("natural_frequency_rad_s"),
        wh = f("natural_frequency_hz"),
        ts = f("settling_time_2pct_s"),
        fs = f("force_sensitivity_dx0_dF0"),
    )
}

/// No auto-tuning: `supervisor tune` refuses this kind.
impl crate::rigs::tuning::RigTuning for SuspensionRig {
    type TuneOptions = crate::rigs::NoOptions;
    type Tuner = crate::rigs::tuning::NoTuner;
}
