//! The bearing's design report: the thesis's `K_LSDP` (appendix B) for
//! this rig file, and its sampled closed loop at each of the rig's spins.
//! `supervisor design --rig bearing` designs with its tools (`tools`),
//! which evaluate and draw.

use super::controller_file;
use super::BearingRig;
use crate::rigs::controller_file::CheckedLinear;
use crate::rigs::{Design, DesignProgress, DesignReport, DesignWants, RigDesign};
use serde_json::json;

impl BearingRig {
    /// `K_LSDP` designed for this rig, written to its controller file and
    /// checked as `--controller` checks one: what the bearing runs without
    /// `--controller`.
    pub fn built_in_controller(&self) -> anyhow::Result<(crate::lti::LsdpDesign, CheckedLinear)> {
        let design = super::k_lsdp(self)?;
        let file = controller_file::lsdp_file(&design, self, None)?;
        let k = controller_file::check(
            &file.to_toml(controller_file::HEADER),
            "built-in K_LSDP",
            self,
        )?;
        Ok((design, k))
    }
}

impl RigDesign for BearingRig {
    type DesignOptions = super::tools::BearingDesignOptions;
    const DRAWS: bool = true;

    fn check_design(
        &self,
        options: &Self::DesignOptions,
        wants: DesignWants,
    ) -> anyhow::Result<()> {
        options.choice(wants).map(|_| ())
    }

    fn design(
        &self,
        options: &Self::DesignOptions,
        wants: DesignWants,
        progress: &mut dyn DesignProgress,
    ) -> anyhow::Result<Design> {
        super::tools::design(self, options, wants, progress)
    }

    fn design_report(&self) -> anyhow::Result<DesignReport> {
        let (d, k) = self.built_in_controller()?;
        // The loops in the order the interface checks them: its spins.
        let checked: Vec<(f64, f64)> = super::design::rig_spins_rpm(self)
            .into_iter()
            .zip(std::iter::once(&k.sampled).chain(&k.other_loops))
            .map(|(rpm, l)| (rpm, l.spectral_radius()))
            .collect();
        let sample_time_s = k.sampled.sample_time_s;
        let loops: Vec<_> = checked
            .iter()
            .map(|(rpm, rho)| json!({ "spin_rpm": rpm, "spectral_radius": rho }))
            .collect();
        let json = json!({
            "rig": self.rig.name,
            "kind": "bearing",
            "controller": "K_LSDP",
            "order": d.controller.nstates(),
            "gamma_v": d.gamma_v,
            "gamma_h": d.gamma_h,
            "eps_max_v": d.eps_max_v,
            "eps_max_h": d.eps_max_h,
            "margin": d.margin,
            "sample_time_s": sample_time_s,
            "sampled_loops": loops,
        });
        let spins: Vec<String> = checked
            .iter()
            .map(|(rpm, rho)| format!("{rpm} rpm: {rho:.4}"))
            .collect();
        let text = format!(
            "rig {}: K_LSDP of appendix B (seed 002), order {}\n\
             gamma_v = {:.4}  gamma_h = {:.4}  eps_max_v = {:.4}  eps_max_h = {:.4}  b(P,K) = {:.4}\n\
             sampled closed loop at {:.0} Hz, spectral radius  {}\n",
            self.rig.name,
            d.controller.nstates(),
            d.gamma_v,
            d.gamma_h,
            d.eps_max_v,
            d.eps_max_h,
            d.margin,
            1.0 / sample_time_s,
            spins.join("   "),
        );
        Ok(DesignReport { json, text })
    }
}

/// No auto-tuning: `supervisor tune` refuses this kind.
impl crate::rigs::tuning::RigTuning for BearingRig {
    type TuneOptions = crate::rigs::NoOptions;
    type Tuner = crate::rigs::tuning::NoTuner;
}
