//! A rig kind's auto-tuning, for `supervisor tune`: a sequence that reads
//! each measurement and sends the control process the laws it decides on
//! (over the rig's param topic), in lock-step in one process or against
//! the rig's processes in real time. A kind says here what its tuning is;
//! the supervisor drives any kind's the same way. A kind without one says
//! so with [`NoTuner`] and `TUNES = false`.

use super::{KindOptions, Rig};
use crate::figure::Figure;

/// A rig kind's tuning.
pub trait RigTuning: Rig {
    /// `supervisor tune`'s flags of this kind ([`super::NoOptions`] for
    /// none), under names of its own.
    type TuneOptions: KindOptions;
    /// The sequence as it runs against the processes.
    type Tuner: Tuner<Self>;
    /// Whether the kind tunes at all.
    const TUNES: bool = false;

    /// The sequence for `options`, refusing bad values before anything runs.
    fn tuner(&self, _options: &Self::TuneOptions) -> anyhow::Result<Self::Tuner> {
        anyhow::bail!("a {} rig has no tuning", Self::KIND.as_str())
    }

    /// The whole sequence in lock-step in this process, on the rig's own
    /// plant and sensor models, `on_stage` told as each stage ends.
    fn tune_lockstep(
        &self,
        _options: &Self::TuneOptions,
        _on_stage: &mut dyn FnMut(&StageEnd),
    ) -> anyhow::Result<TuneOutcome> {
        anyhow::bail!("a {} rig has no tuning", Self::KIND.as_str())
    }

    /// The stages' names, in order (the first is under way at the start).
    fn tune_stages(&self) -> &'static [&'static str] {
        &[]
    }

    /// The longest the sequence can take, s (beyond it a real-time run is
    /// ended as failed).
    fn tune_bound_s(&self) -> f64 {
        0.0
    }

    /// The options as numbers, for the recording's metadata.
    fn tune_info(_options: &Self::TuneOptions) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// A stage that ended: its line for the user, and the stage that follows.
#[derive(Debug, Clone, PartialEq)]
pub struct StageEnd {
    pub line: String,
    pub next: Option<&'static str>,
}

/// The tuning sequence against the rig's processes.
pub trait Tuner<R: Rig> {
    /// The stage under way.
    fn stage(&self) -> &'static str;

    /// `missing` measurements never reached the tuner (deadlines the
    /// sensor skipped, or samples the bus lost while it lagged).
    fn note_gap(&mut self, missing: u64);

    /// Measurement `m`, the `k`-th since the first the tuner read, with the
    /// newest state: the new law for the control process, if any.
    fn step(&mut self, k: u64, m: &R::Measurement, state: &R::State) -> Option<R::Param>;

    /// The stages that ended since the last call.
    fn ended(&mut self) -> Vec<StageEnd>;

    /// Whether the sequence is done (its result is then held a while).
    fn finished(&self) -> bool;

    /// What it found; `problem` (a child exited, the time ran out) makes it
    /// a failure.
    fn outcome(self, problem: Option<String>) -> anyhow::Result<TuneOutcome>;
}

/// What a tuning found, as `supervisor tune` reports, records and writes it.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneOutcome {
    pub succeeded: bool,
    /// Why it failed, for the exit message.
    pub failure: Option<String>,
    pub json: serde_json::Value,
    /// The lines printed at the end.
    pub summary: String,
    /// Each tick as a row of the rig's columns (NaN where the sequence
    /// traced nothing).
    pub rows: Vec<Vec<f64>>,
    /// Each stage's end: the row of its last tick (`None`: it had none),
    /// and its line.
    pub stage_ends: Vec<(Option<usize>, String)>,
    pub figure: Figure,
    /// The tuned law as a controller file, where the tuning succeeded.
    pub controller_file: Option<String>,
}

/// The tuner of a kind without tuning: there is none.
pub enum NoTuner {}

impl<R: Rig> Tuner<R> for NoTuner {
    fn stage(&self) -> &'static str {
        match *self {}
    }

    fn note_gap(&mut self, _missing: u64) {
        match *self {}
    }

    fn step(&mut self, _k: u64, _m: &R::Measurement, _s: &R::State) -> Option<R::Param> {
        match *self {}
    }

    fn ended(&mut self) -> Vec<StageEnd> {
        match *self {}
    }

    fn finished(&self) -> bool {
        match *self {}
    }

    fn outcome(self, _problem: Option<String>) -> anyhow::Result<TuneOutcome> {
        match self {}
    }
}
