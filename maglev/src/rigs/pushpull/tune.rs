//! The auto-tuning sequence of seed 001 (Fig. 1) for the push-pull axis:
//! (a) sensor calibration, (b) relay identification of wn0, (c)
//! auto-levitation, (d) bias-current adjustment, (e) PD tuning towards a
//! reference model. A step-by-step state machine: one call per
//! measurement, one current command back, so the same code runs in
//! lock-step and against a live rig.
//!
//! The tuner knows only what a user would enter: the nominal gap Xg, the
//! bias Ib, the touch-down clearance and the current limit; it never sees
//! the mass, the force constant or the mismatch.

use crate::rigs::pushpull::{Law, LawRunner, PushPullRig, SensorCalibration, TuningSection};
use serde::Serialize;
use std::f64::consts::PI;

/// Upward crossings the relay stage keeps (a few hundred cycles).
const MAX_CROSSINGS: usize = 512;

/// The five stages, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Calibration,
    Relay,
    Levitation,
    BiasAdjustment,
    PdTuning,
}

impl Stage {
    pub const ALL: [Stage; 5] = [
        Stage::Calibration,
        Stage::Relay,
        Stage::Levitation,
        Stage::BiasAdjustment,
        Stage::PdTuning,
    ];

    pub const fn label(self) -> &'static str {
        match self {
            Stage::Calibration => "(a) sensor calibration",
            Stage::Relay => "(b) relay identification",
            Stage::Levitation => "(c) auto-levitation",
            Stage::BiasAdjustment => "(d) bias adjustment",
            Stage::PdTuning => "(e) PD tuning",
        }
    }
}

/// The reference model of stage (e).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Targets {
    pub zeta: f64,
    pub wn_star: f64,
}

impl Targets {
    pub const PAPER: Targets = Targets {
        zeta: 0.5,
        wn_star: 1.0,
    };

    pub fn validate(&self) -> Result<(), String> {
        if !self.zeta.is_finite() || self.zeta <= 0.05 || self.zeta > 2.0 {
            return Err(format!(
                "target zeta = {} must lie between 0.05 and 2",
                self.zeta
            ));
        }
        if !self.wn_star.is_finite() || self.wn_star < 0.3 || self.wn_star > 5.0 {
            return Err(format!(
                "target wn* = {} must lie between 0.3 and 5 (times the identified wn0)",
                self.wn_star
            ));
        }
        Ok(())
    }
}

/// What the tuner asks of the amplifiers this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Actuation {
    /// Coil current commands of magnets p and n, A.
    Currents { ip: f64, in_: f64 },
    /// Both coils off: the rotor comes down on a touch-down bearing.
    Safe,
}

/// How a stage ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageOutcome {
    pub stage: Stage,
    pub duration_s: f64,
    pub ok: bool,
    pub message: String,
}

/// One measured initial-value response of stage (e).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Iteration {
    pub kp_star: f64,
    pub kd_star: f64,
    pub measured_zeta: f64,
    pub measured_wn_star: f64,
}

/// Everything the sequence found; `None` where a stage did not get there.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Report {
    pub sensor_offset_m: Option<f64>,
    pub sensor_gain: Option<f64>,
    pub relay_period_s: Option<f64>,
    pub relay_amplitude_m: Option<f64>,
    pub identified_wn0_hz: Option<f64>,
    pub offset_before_m: Option<f64>,
    pub offset_after_m: Option<f64>,
    pub bias_before_a: Option<f64>,
    pub bias_after_a: Option<f64>,
    pub kp_star: Option<f64>,
    pub kd_star: Option<f64>,
    pub target_zeta: f64,
    pub target_wn_star: f64,
    pub measured_zeta: Option<f64>,
    pub measured_wn_star: Option<f64>,
    pub iterations: Vec<Iteration>,
    pub stages: Vec<StageOutcome>,
    /// Times (s since the start) at which each stage began.
    pub stage_starts_s: Vec<(Stage, f64)>,
    pub succeeded: bool,
    pub failure: Option<String>,
}

/// Measurements between a tuner's decision and the tick its new law acts
/// on (100 ms at 5 kHz): time for the law to reach `control-proc` over
/// the bus even when the decision took a response fit of some tens of
/// milliseconds, during which the tuner's measurements queue up. The same
/// in lock-step, so that both clocks run the same sequence.
pub const LAW_DELAY_TICKS: u64 = 500;

/// The state of the running stage.
#[derive(Debug)]
enum Phase {
    /// Pull with magnet p (`first`) or n, average the readings of the
    /// last third.
    Calibrate {
        first: bool,
        sum: f64,
        n: u32,
    },
    Relay(Box<RelayPhase>),
    Levitate,
    /// The bias integrator runs (timed from when its law acts).
    Bias,
    Tune(TunePhase),
    /// The sequence is over; PD keeps levitating (success) or the coils
    /// are off (failure).
    Finished,
}

#[derive(Debug)]
struct RelayPhase {
    /// `law_elapsed` when this measurement began (later than 0 once a
    /// host stall made it begin again).
    from_s: f64,
    /// A host stall fell into it (see [`Tuner::note_gap`]).
    disturbed: bool,
    min: f64,
    max: f64,
    /// Upward crossings of the window's running mean, s.
    crossings: Vec<f64>,
    last: Option<(f64, f64)>,
    /// Extremes since the last crossing, and the sum of complete cycles'
    /// peak-to-peak values (the mean of those is the amplitude: a slowly
    /// wandering cycle would inflate max - min).
    cycle_min: f64,
    cycle_max: f64,
    p2p_sum: f64,
    cycles: u32,
}

impl RelayPhase {
    fn new(from_s: f64) -> Box<RelayPhase> {
        Box::new(RelayPhase::with_buffer(
            from_s,
            Vec::with_capacity(MAX_CROSSINGS),
        ))
    }

    /// A fresh measurement from `from_s`, its crossings kept in `crossings`
    /// (emptied).
    fn with_buffer(from_s: f64, mut crossings: Vec<f64>) -> RelayPhase {
        crossings.clear();
        RelayPhase {
            from_s,
            disturbed: false,
            min: f64::MAX,
            max: f64::MIN,
            crossings,
            last: None,
            cycle_min: f64::MAX,
            cycle_max: f64::MIN,
            p2p_sum: 0.0,
            cycles: 0,
        }
    }

    /// Begins the measurement again at `from_s`, keeping the buffer.
    fn restart(&mut self, from_s: f64) {
        let crossings = std::mem::take(&mut self.crossings);
        *self = RelayPhase::with_buffer(from_s, crossings);
    }
}

/// How many times the relay stage starts its settling and measuring again
/// after host stalls disturbed it, before it fails.
pub const RELAY_REMEASURES: u32 = 2;

/// A gap longer than this (in the plant's time) disturbs a measurement.
const GAP_DISTURBS_S: f64 = 1e-3;

#[derive(Debug)]
struct TunePhase {
    /// Samples of calibrated displacement since the step acted, m.
    samples: Vec<f64>,
    /// How many samples the response takes.
    needed: usize,
    /// Tick from which the step acts.
    from_tick: u64,
    /// Reference before and after the step, m.
    from: f64,
    to: f64,
    /// False once a measurement of the window went missing.
    whole: bool,
}

/// A law the tuner has decided on, and the tick it acts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawChange {
    /// Index of the measurement (0 = the first the tuner saw) it acts on.
    pub from_tick: u64,
    pub law: Law,
    pub calibration: SensorCalibration,
}

/// The auto-tuning sequence.
#[derive(Debug)]
pub struct Tuner {
    cfg: TuningSection,
    targets: Targets,
    gap: f64,
    bias: f64,
    touchdown: f64,
    dt: f64,
    t: f64,
    /// Measurements seen so far.
    ticks: u64,
    stage: Stage,
    stage_start: f64,
    phase: Phase,
    calibration: SensorCalibration,
    readings: [f64; 2],
    /// The law as `control-proc` runs it (a replica).
    runner: LawRunner,
    /// Decided, not yet acting.
    pending: Option<LawChange>,
    /// Decided since the last [`Tuner::take_change`].
    outbox: Option<LawChange>,
    /// Step responses of stage (e) measured again (disturbed or unfit).
    retries: u32,
    /// Times the relay measurement began again after host stalls.
    relay_remeasures: u32,
    /// When the acting law began to act, s.
    law_t: f64,
    /// t0 of the identified wn0, s.
    t0: f64,
    kp_star: f64,
    kd_star: f64,
    reference: f64,
    /// Mean calibrated displacement over a sliding window (levitation, bias).
    window: Window,
    pub report: Report,
}

/// A mean over the last `n` values.
#[derive(Debug, Clone)]
struct Window {
    values: Vec<f64>,
    next: usize,
    filled: bool,
}

impl Window {
    fn new(n: usize) -> Window {
        Window {
            values: vec![0.0; n.max(1)],
            next: 0,
            filled: false,
        }
    }
    fn push(&mut self, v: f64) {
        self.values[self.next] = v;
        self.next = (self.next + 1) % self.values.len();
        if self.next == 0 {
            self.filled = true;
        }
    }
    fn clear(&mut self) {
        self.next = 0;
        self.filled = false;
    }
    fn mean(&self) -> Option<f64> {
        self.filled
            .then(|| self.values.iter().sum::<f64>() / self.values.len() as f64)
    }
    fn spread(&self) -> Option<f64> {
        self.filled.then(|| {
            let hi = self.values.iter().cloned().fold(f64::MIN, f64::max);
            let lo = self.values.iter().cloned().fold(f64::MAX, f64::min);
            hi - lo
        })
    }
}

/// A tick's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TunerStep {
    pub actuation: Actuation,
    pub stage: Stage,
    /// Calibrated displacement as the tuner sees it, m (NaN before (a) ends).
    pub x: f64,
    pub reference: f64,
}

impl Tuner {
    pub fn new(rig: &PushPullRig, targets: Targets) -> Tuner {
        let rate = rig.sensors.rate_hz;
        let window = (0.05 * rate).round() as usize;
        let mut runner = LawRunner::new(rig);
        let bias = rig.rotor.bias_current_a;
        let first = Law::Open { ip: bias, in_: 0.0 };
        runner.set(first, SensorCalibration::IDENTITY);
        Tuner {
            cfg: rig.tuning.clone(),
            targets,
            gap: rig.rotor.nominal_gap_m,
            bias,
            touchdown: rig.rotor.touchdown_m,
            dt: 1.0 / rate,
            t: 0.0,
            ticks: 0,
            stage: Stage::Calibration,
            stage_start: 0.0,
            phase: Phase::Calibrate {
                first: true,
                sum: 0.0,
                n: 0,
            },
            calibration: SensorCalibration::IDENTITY,
            readings: [0.0; 2],
            runner,
            pending: None,
            outbox: Some(LawChange {
                from_tick: 0,
                law: first,
                calibration: SensorCalibration::IDENTITY,
            }),
            retries: 0,
            relay_remeasures: 0,
            law_t: 0.0,
            t0: f64::NAN,
            kp_star: rig.tuning.levitation_kp_star,
            kd_star: rig.tuning.levitation_kd_star,
            reference: 0.0,
            window: Window::new(window),
            report: Report {
                target_zeta: targets.zeta,
                target_wn_star: targets.wn_star,
                stage_starts_s: vec![(Stage::Calibration, 0.0)],
                ..Report::default()
            },
        }
    }

    pub fn finished(&self) -> bool {
        matches!(self.phase, Phase::Finished)
    }

    pub fn stage(&self) -> Stage {
        self.stage
    }

    /// The law replica: the law acting now and its state.
    pub fn runner(&self) -> &LawRunner {
        &self.runner
    }

    /// `missing` measurements went missing before the next one (a host
    /// stall in real time): a relay cycle or a step response that loses
    /// more than a millisecond is measured again (a short gap costs
    /// nothing). While the controller misses its deadlines the plant runs
    /// on with the last command, which is a longer loop delay: the relay
    /// cycle grows, even to the bearings, and settles back afterwards.
    pub fn note_gap(&mut self, missing: u64) {
        if (missing as f64 * self.dt) <= GAP_DISTURBS_S {
            return;
        }
        match &mut self.phase {
            Phase::Tune(p) => p.whole = false,
            Phase::Relay(r) => r.disturbed = true,
            _ => {}
        }
    }

    /// Measurements the tuner has taken so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The law decided since the last call, for `control-proc`.
    pub fn take_change(&mut self) -> Option<LawChange> {
        self.outbox.take()
    }

    fn elapsed(&self) -> f64 {
        self.t - self.stage_start
    }

    /// Time the acting law has acted, s; `None` while a decided law is
    /// still on its way (a stage measures only what its own law does).
    fn law_elapsed(&self) -> Option<f64> {
        match self.pending {
            Some(_) => None,
            None => Some(self.t - self.law_t),
        }
    }

    /// Decides on `law`, acting `LAW_DELAY_TICKS` measurements from now
    /// (the safe state from the next one).
    fn decide(&mut self, law: Law) {
        let delay = if law == Law::Safe { 1 } else { LAW_DELAY_TICKS };
        let change = LawChange {
            from_tick: self.ticks + delay,
            law,
            calibration: self.calibration,
        };
        self.pending = Some(change);
        self.outbox = Some(change);
    }

    fn pd_law(&self, bias_p: Option<f64>, bias_gain: f64) -> Law {
        Law::Pd {
            kp_star: self.kp_star,
            kd_star: self.kd_star,
            t0_s: self.t0,
            bias_p_a: bias_p,
            bias_n_a: self.bias,
            bias_gain,
            reference_m: self.reference,
        }
    }

    fn end_stage(&mut self, ok: bool, message: String) {
        self.report.stages.push(StageOutcome {
            stage: self.stage,
            duration_s: self.elapsed(),
            ok,
            message: message.clone(),
        });
        if !ok {
            self.report.failure = Some(format!("stage {} failed: {message}", self.stage.label()));
            self.phase = Phase::Finished;
            self.decide(Law::Safe);
            return;
        }
        let next = Stage::ALL
            .iter()
            .position(|s| *s == self.stage)
            .map(|i| i + 1);
        match next.and_then(|i| Stage::ALL.get(i)) {
            Some(&s) => {
                self.stage = s;
                self.stage_start = self.t;
                self.report.stage_starts_s.push((s, self.t));
            }
            None => {
                self.report.succeeded = true;
                self.phase = Phase::Finished;
            }
        }
    }

    /// One measurement in, one actuation out: the acting law's, then the
    /// stage's decision on what law comes next.
    pub fn step(&mut self, reading: f64) -> TunerStep {
        if let Some(p) = self.pending.filter(|p| p.from_tick <= self.ticks) {
            self.runner.set(p.law, p.calibration);
            self.pending = None;
            self.law_t = self.t;
        }
        self.ticks += 1;
        self.t += self.dt;
        let stage = self.stage;
        let out = self.runner.step(reading);
        let actuation = if out.safe {
            Actuation::Safe
        } else {
            Actuation::Currents {
                ip: out.ip,
                in_: out.in_,
            }
        };
        let cal_done = !matches!(self.phase, Phase::Calibrate { .. });
        let x = if cal_done {
            self.calibration.displacement(reading)
        } else {
            f64::NAN
        };
        if !reading.is_finite() {
            if !self.finished() {
                self.end_stage(false, format!("the sensor read {reading}"));
            }
        } else {
            match std::mem::replace(&mut self.phase, Phase::Finished) {
                Phase::Calibrate { first, sum, n } => self.calibrate(reading, first, sum, n),
                Phase::Relay(r) => self.relay(x, r),
                Phase::Levitate => self.levitate(x),
                Phase::Bias => self.adjust_bias(x),
                Phase::Tune(p) => self.tune(x, p),
                Phase::Finished => {}
            }
        }
        TunerStep {
            actuation,
            stage,
            x,
            reference: self.reference,
        }
    }

    fn calibrate(&mut self, reading: f64, first: bool, sum: f64, n: u32) {
        let period = self.cfg.calibration_s;
        let Some(e) = self.law_elapsed() else {
            self.phase = Phase::Calibrate { first, sum, n };
            return;
        };
        let (mut sum, mut n) = (sum, n);
        if e > period * 2.0 / 3.0 {
            sum += reading;
            n += 1;
        }
        if e < period {
            self.phase = Phase::Calibrate { first, sum, n };
            return;
        }
        let mean = sum / n.max(1) as f64;
        if first {
            self.readings[0] = mean;
            self.phase = Phase::Calibrate {
                first: false,
                sum: 0.0,
                n: 0,
            };
            self.decide(Law::Open {
                ip: 0.0,
                in_: self.bias,
            });
            return;
        }
        self.readings[1] = mean;
        let [sp, sn] = self.readings;
        let gain = (sp - sn) / (2.0 * self.touchdown);
        if !(0.5..=2.0).contains(&gain) {
            self.end_stage(
                false,
                format!(
                    "pulled against magnet p the sensor read {sp:.4e} m, against magnet n {sn:.4e} m: \
                     a gain of {gain:.3} against a clearance of {:.3e} m; check the sensor and the magnets' wiring",
                    self.touchdown
                ),
            );
            return;
        }
        self.calibration = SensorCalibration {
            offset_m: (sp + sn) / 2.0,
            gain,
        };
        self.report.sensor_offset_m = Some(self.calibration.offset_m);
        self.report.sensor_gain = Some(gain);
        self.end_stage(
            true,
            format!(
                "offset {:.2} µm, gain {gain:.4}",
                self.calibration.offset_m * 1e6
            ),
        );
        let c = &self.cfg;
        self.decide(Law::Relay {
            current_a: c.relay_current_a,
            lead_s: c.relay_lead_s,
            hysteresis_m: c.relay_hysteresis_m,
            bias_a: self.bias,
        });
        self.phase = Phase::Relay(RelayPhase::new(0.0));
    }

    fn relay(&mut self, x: f64, mut r: Box<RelayPhase>) {
        let Some(el) = self.law_elapsed() else {
            self.phase = Phase::Relay(r);
            return;
        };
        if r.disturbed {
            if self.relay_remeasures >= RELAY_REMEASURES {
                self.end_stage(
                    false,
                    format!(
                        "host stalls disturbed the relay cycle {} times; run it again on a \
                         quieter machine (`supervisor latency` shows the stalls)",
                        RELAY_REMEASURES + 1
                    ),
                );
                return;
            }
            // Settle and measure again from now.
            self.relay_remeasures += 1;
            r.restart(el);
        }
        let el = el - r.from_s;
        let c = &self.cfg;
        if el > c.relay_settle_s {
            if x.abs() > 0.9 * self.touchdown {
                let msg = format!(
                    "the oscillation reached {:.1} µm, at the touch-down bearings ({:.1} µm): \
                     lower tuning.relay_hysteresis_m ({} m) or raise tuning.relay_lead_s",
                    x.abs() * 1e6,
                    self.touchdown * 1e6,
                    c.relay_hysteresis_m
                );
                self.end_stage(false, msg);
                return;
            }
            r.min = r.min.min(x);
            r.max = r.max.max(x);
            r.cycle_min = r.cycle_min.min(x);
            r.cycle_max = r.cycle_max.max(x);
            // Upward crossings of the centre found so far, interpolated.
            let centre = (r.min + r.max) / 2.0;
            if let Some((tl, xl)) = r.last {
                if xl < centre && x >= centre && r.crossings.len() < MAX_CROSSINGS {
                    let frac = (centre - xl) / (x - xl);
                    r.crossings.push(tl + frac * self.dt);
                    if r.crossings.len() > 2 {
                        r.p2p_sum += r.cycle_max - r.cycle_min;
                        r.cycles += 1;
                    }
                    r.cycle_min = f64::MAX;
                    r.cycle_max = f64::MIN;
                }
            }
            r.last = Some((self.t, x));
        }
        if el >= c.relay_settle_s + c.relay_measure_s {
            self.identify(&r);
            return;
        }
        self.phase = Phase::Relay(r);
    }

    /// Eq. (8)-(10) from the measured cycle, then stage (c).
    fn identify(&mut self, r: &RelayPhase) {
        // The first crossing may come from a centre still being found.
        let cs = if r.crossings.len() > 2 {
            &r.crossings[1..]
        } else {
            &r.crossings[..]
        };
        if cs.len() < 3 || r.cycles < 2 {
            self.end_stage(
                false,
                format!(
                    "no oscillation: {} crossings in {} s (amplitude {:.2} µm); raise tuning.relay_current_a",
                    cs.len(),
                    self.cfg.relay_measure_s,
                    (r.max - r.min) / 2.0 * 1e6
                ),
            );
            return;
        }
        let period = (cs[cs.len() - 1] - cs[0]) / (cs.len() - 1) as f64;
        let amplitude = r.p2p_sum / r.cycles as f64 / 2.0;
        let wd = 2.0 * PI / period;
        // N on the amplitude of x: the lead's gain on x and its phase,
        // which the loop's lags cancel at the cycle, leave eq. (10) as it is.
        let n = 4.0 * self.cfg.relay_current_a / (PI * amplitude);
        let q = n * self.gap / self.bias - 1.0;
        self.report.relay_period_s = Some(period);
        self.report.relay_amplitude_m = Some(amplitude);
        if q.is_nan() || q <= 0.0 || !wd.is_finite() {
            self.end_stage(
                false,
                format!(
                    "the cycle (period {:.2} ms, amplitude {:.1} µm) is too large for eq. (10): \
                     N Xg/Ib = {:.3} <= 1",
                    period * 1e3,
                    amplitude * 1e6,
                    q + 1.0
                ),
            );
            return;
        }
        let wn0 = wd / q.sqrt();
        self.report.identified_wn0_hz = Some(wn0 / (2.0 * PI));
        let again = match self.relay_remeasures {
            0 => String::new(),
            n => format!(" (measured again after {n} host stall(s))"),
        };
        self.end_stage(
            true,
            format!(
                "period {:.2} ms, amplitude {:.1} µm: wn0 = {:.2} Hz{again}",
                period * 1e3,
                amplitude * 1e6,
                wn0 / (2.0 * PI)
            ),
        );
        self.t0 = 1.0 / wn0;
        self.kp_star = self.cfg.levitation_kp_star;
        self.kd_star = self.cfg.levitation_kd_star;
        let law = self.pd_law(Some(self.bias), 0.0);
        self.decide(law);
        self.window.clear();
        self.phase = Phase::Levitate;
    }

    /// Fails the stage if the rotor is near a touch-down bearing.
    fn touched_down(&mut self, x: f64, what: &str) -> bool {
        if x.abs() > 0.8 * self.touchdown {
            let msg = format!(
                "the rotor reached {:.1} µm during {what}, near the touch-down bearings ({:.1} µm)",
                x * 1e6,
                self.touchdown * 1e6
            );
            self.end_stage(false, msg);
            true
        } else {
            false
        }
    }

    fn levitate(&mut self, x: f64) {
        self.phase = Phase::Levitate;
        let settle = self.cfg.levitation_s;
        let Some(el) = self.law_elapsed() else {
            return;
        };
        if el > settle / 3.0 && self.touched_down(x, "auto-levitation") {
            return;
        }
        if el > settle - 0.05 {
            self.window.push(x);
        }
        if el < settle {
            return;
        }
        let (Some(mean), Some(spread)) = (self.window.mean(), self.window.spread()) else {
            return;
        };
        // Levitating: the rotor holds still, well inside the clearance.
        if spread > 0.1 * self.touchdown {
            self.end_stage(
                false,
                format!(
                    "the rotor did not settle: it moved {:.1} µm in the last 50 ms",
                    spread * 1e6
                ),
            );
            return;
        }
        self.report.offset_before_m = Some(mean);
        self.report.bias_before_a = Some(self.runner.pd.bias_p);
        self.end_stage(true, format!("levitating, offset {:.2} µm", mean * 1e6));
        self.window.clear();
        let law = self.pd_law(None, self.cfg.bias_gain);
        self.decide(law);
        self.phase = Phase::Bias;
    }

    fn adjust_bias(&mut self, x: f64) {
        if self.touched_down(x, "bias adjustment") {
            return;
        }
        let Some(el) = self.law_elapsed() else {
            self.phase = Phase::Bias;
            return;
        };
        self.window.push(x);
        let before = self.report.offset_before_m.unwrap_or(0.0).abs();
        // Below the noise floor of a 50 ms mean there is nothing to remove.
        let goal = (self.cfg.bias_tolerance * before).max(2e-8);
        let mean = self.window.mean();
        if let Some(m) = mean {
            if m.abs() <= goal && el > 0.1 {
                // The integrator stops where it is: the law's bias is the
                // replica's now, sent with the law that starts stage (e).
                let bias = self.runner.pd.bias_p;
                self.report.offset_after_m = Some(m);
                self.report.bias_after_a = Some(bias);
                self.end_stage(
                    true,
                    format!(
                        "offset {:.3} µm -> {:.3} µm, bias of magnet p {:.4} A -> {:.4} A",
                        before * 1e6,
                        m * 1e6,
                        self.report.bias_before_a.unwrap_or(f64::NAN),
                        bias
                    ),
                );
                let step = self.start_step(true, Some(bias));
                self.phase = Phase::Tune(step);
                return;
            }
        }
        if el > self.cfg.bias_max_s {
            let msg = format!(
                "the offset did not fall below {:.3} µm within {} s (now {:.3} µm)",
                goal * 1e6,
                self.cfg.bias_max_s,
                mean.unwrap_or(f64::NAN) * 1e6
            );
            self.end_stage(false, msg);
            return;
        }
        self.phase = Phase::Bias;
    }

    /// Response window, in samples: long enough for the slowest expected
    /// decay of the current gains, exp(-zeta wn t) with zeta wn = Kd*/2.
    fn response_samples(&self) -> usize {
        let decay = 0.5 * self.kd_star.max(0.2) / self.t0;
        ((10.0 / decay).clamp(0.02, 0.5) / self.dt).round() as usize
    }

    /// Decides the next reference step (up or back to 0) with the current
    /// gains; `bias_p`: the bias to fix, `None` to keep it.
    fn start_step(&mut self, up: bool, bias_p: Option<f64>) -> TunePhase {
        let from = self.reference;
        let to = if up { self.cfg.step_m } else { 0.0 };
        self.reference = to;
        let law = self.pd_law(bias_p, 0.0);
        self.decide(law);
        let needed = self.response_samples();
        TunePhase {
            samples: Vec::with_capacity(needed),
            needed,
            from_tick: self.ticks + LAW_DELAY_TICKS,
            from,
            to,
            whole: true,
        }
    }

    fn tune(&mut self, x: f64, mut p: TunePhase) {
        if self.touched_down(x, "PD tuning") {
            return;
        }
        if self.ticks > p.from_tick {
            p.samples.push(x);
        }
        if p.samples.len() < p.needed {
            self.phase = Phase::Tune(p);
            return;
        }
        let fit = fit_second_order(&p.samples, p.from, p.to, self.dt / self.t0)
            .filter(|f| p.whole && f.plausible());
        let Some(SecondOrderFit { zeta, wn, .. }) = fit else {
            // A disturbed or unfit response is measured again with the same
            // gains, never integrated into them.
            self.retries += 1;
            if self.retries > self.cfg.tune_max_iterations {
                self.end_stage(
                    false,
                    format!(
                        "{} step responses were disturbed (missing measurements) or fitted no second-order model",
                        self.retries
                    ),
                );
                return;
            }
            let up = p.to == 0.0;
            let next = self.start_step(up, None);
            self.phase = Phase::Tune(next);
            return;
        };
        let (kp, kd) = (self.kp_star, self.kd_star);
        self.report.iterations.push(Iteration {
            kp_star: kp,
            kd_star: kd,
            measured_zeta: zeta,
            measured_wn_star: wn,
        });
        self.report.measured_zeta = Some(zeta);
        self.report.measured_wn_star = Some(wn);
        self.report.kp_star = Some(kp);
        self.report.kd_star = Some(kd);
        let tg = self.targets;
        let e_wn2 = tg.wn_star.powi(2) - wn.powi(2);
        let e_zw = tg.zeta * tg.wn_star - zeta * wn;
        let tol = self.cfg.tune_tolerance;
        if e_wn2.abs() <= tol * tg.wn_star.powi(2) && e_zw.abs() <= tol * tg.zeta * tg.wn_star {
            self.reference = 0.0;
            let law = self.pd_law(None, 0.0);
            self.decide(law);
            let msg = format!(
                "Kp* = {kp:.3}, Kd* = {kd:.3}: zeta = {zeta:.3}, wn* = {wn:.3} after {} responses",
                self.report.iterations.len()
            );
            self.end_stage(true, msg);
            return;
        }
        if self.report.iterations.len() as u32 >= self.cfg.tune_max_iterations {
            let msg = format!(
                "no convergence in {} responses: zeta = {zeta:.3}, wn* = {wn:.3} against {} and {}",
                self.cfg.tune_max_iterations, tg.zeta, tg.wn_star
            );
            self.end_stage(false, msg);
            return;
        }
        // Eq. (18)-(19): integrate the error of wn*² into Kp* and of
        // zeta wn* into Kd* (Kd* = 2 zeta wn*, hence the 2).
        let k1 = self.cfg.tune_gain;
        let (nkp, nkd) = (kp + k1 * e_wn2, kd + 2.0 * k1 * e_zw);
        if nkp.is_nan() || nkd.is_nan() || nkp <= 1.05 || nkd <= 0.05 {
            let msg = format!(
                "the rule asks for Kp* = {nkp:.3}, Kd* = {nkd:.3}, which would not levitate (Kp* > 1, Kd* > 0)"
            );
            self.end_stage(false, msg);
            return;
        }
        self.kp_star = nkp;
        self.kd_star = nkd;
        let up = p.to == 0.0;
        let next = self.start_step(up, None);
        self.phase = Phase::Tune(next);
    }
}

/// Fits `x(t) = from + (to - from) s(t - tau)` with `s` the unit step
/// response of `wn² / (s² + 2 zeta wn s + wn²)` and a dead time tau (the
/// sensor, amplifier and sample lags, which are not part of the reference
/// model), to samples `dt` apart (normalised time), by Nelder–Mead on
/// (zeta, wn, tau) with the final value and start as free linear terms.
/// Returns zeta and wn in the same normalised time, with the fit's rms
/// residual relative to the step.
pub fn fit_second_order(samples: &[f64], from: f64, to: f64, dt: f64) -> Option<SecondOrderFit> {
    if samples.len() < 20 || (to - from).abs() == 0.0 {
        return None;
    }
    let y: Vec<f64> = samples.iter().map(|x| (x - from) / (to - from)).collect();
    let cost = |p: &[f64; 3]| -> f64 {
        let (zeta, wn, tau) = (p[0], p[1], p[2]);
        if !(0.02..5.0).contains(&zeta) || !(0.05..20.0).contains(&wn) || !(0.0..2.0).contains(&tau)
        {
            return f64::INFINITY;
        }
        let s = step_response(zeta, wn, tau, dt, y.len());
        // Least squares for y ≈ a + b s (offset and gain free).
        let n = y.len() as f64;
        let (sy, ss, sss, ssy) = y.iter().zip(&s).fold((0.0, 0.0, 0.0, 0.0), |a, (yi, si)| {
            (a.0 + yi, a.1 + si, a.2 + si * si, a.3 + si * yi)
        });
        let det = n * sss - ss * ss;
        if det.abs() < 1e-12 {
            return f64::INFINITY;
        }
        let b = (n * ssy - ss * sy) / det;
        let a = (sy - b * ss) / n;
        y.iter()
            .zip(&s)
            .map(|(yi, si)| (yi - a - b * si).powi(2))
            .sum()
    };
    let mut best: Option<([f64; 3], f64)> = None;
    for z0 in [0.3, 0.6, 1.0] {
        for w0 in [0.6, 1.2, 2.4] {
            let (p, c) = nelder_mead(&cost, [z0, w0, 0.1], [0.1, 0.2, 0.05], 400);
            if best.is_none_or(|(_, bc)| c < bc) {
                best = Some((p, c));
            }
        }
    }
    let n = y.len() as f64;
    best.filter(|(_, c)| c.is_finite())
        .map(|(p, c)| SecondOrderFit {
            zeta: p[0],
            wn: p[1],
            tau: p[2],
            rms_residual: (c / n).sqrt(),
        })
}

/// What [`fit_second_order`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrderFit {
    pub zeta: f64,
    pub wn: f64,
    /// Dead time, normalised.
    pub tau: f64,
    /// Root-mean-square residual, as a fraction of the step.
    pub rms_residual: f64,
}

impl SecondOrderFit {
    /// Inside the search's bounds (not stuck on one) and close to the data.
    pub fn plausible(&self) -> bool {
        self.zeta > 0.03
            && self.zeta < 4.5
            && self.wn > 0.06
            && self.wn < 19.0
            && self.tau < 1.9
            && self.rms_residual < 0.25
    }
}

/// Unit step response of the normalised second-order model with dead time,
/// exact at the sample instants (state transition of the 2x2 system).
fn step_response(zeta: f64, wn: f64, tau: f64, dt: f64, n: usize) -> Vec<f64> {
    // Sub-sample dead time by linear interpolation of a delayed grid.
    let mut out = Vec::with_capacity(n);
    let phi = transition(zeta, wn, dt);
    let (mut y, mut v) = (0.0, 0.0);
    let mut prev = 0.0;
    let mut t = 0.0;
    let mut k = 0usize;
    // y(t) for t = k dt (undelayed), then read at t - tau.
    let mut grid = Vec::with_capacity(n + 2);
    grid.push(0.0);
    while grid.len() < n + 2 {
        let e = y - 1.0;
        let (ne, nv) = (phi[0] * e + phi[1] * v, phi[2] * e + phi[3] * v);
        y = ne + 1.0;
        v = nv;
        grid.push(y);
    }
    while out.len() < n {
        let td = t - tau;
        let val = if td <= 0.0 {
            0.0
        } else {
            let i = (td / dt).floor() as usize;
            let f = td / dt - i as f64;
            let a = grid.get(i).copied().unwrap_or(prev);
            let b = grid.get(i + 1).copied().unwrap_or(a);
            a + f * (b - a)
        };
        prev = val;
        out.push(val);
        k += 1;
        t = k as f64 * dt;
    }
    out
}

/// exp(A dt) for A = [[0, 1], [-wn², -2 zeta wn]], row-major.
fn transition(zeta: f64, wn: f64, dt: f64) -> [f64; 4] {
    // Scaling and squaring with a Taylor series: small and exact enough.
    let a = [0.0, 1.0, -wn * wn, -2.0 * zeta * wn];
    let mut s = 0u32;
    let norm = a.iter().map(|v: &f64| v.abs()).fold(0.0, f64::max) * dt;
    let mut h = dt;
    while norm * h / dt > 0.1 {
        h /= 2.0;
        s += 1;
    }
    let m = [a[0] * h, a[1] * h, a[2] * h, a[3] * h];
    let mul = |x: &[f64; 4], y: &[f64; 4]| {
        [
            x[0] * y[0] + x[1] * y[2],
            x[0] * y[1] + x[1] * y[3],
            x[2] * y[0] + x[3] * y[2],
            x[2] * y[1] + x[3] * y[3],
        ]
    };
    let mut e = [1.0, 0.0, 0.0, 1.0];
    let mut term = [1.0, 0.0, 0.0, 1.0];
    for k in 1..=12 {
        term = mul(&term, &m);
        let inv = 1.0 / k as f64;
        term = [term[0] * inv, term[1] * inv, term[2] * inv, term[3] * inv];
        for j in 0..4 {
            e[j] += term[j];
        }
    }
    for _ in 0..s {
        e = mul(&e, &e);
    }
    e
}

/// Minimises `f` from `x0` with initial simplex steps `step`.
fn nelder_mead(
    f: &impl Fn(&[f64; 3]) -> f64,
    x0: [f64; 3],
    step: [f64; 3],
    iterations: usize,
) -> ([f64; 3], f64) {
    let mut pts: Vec<([f64; 3], f64)> = (0..4)
        .map(|i| {
            let mut p = x0;
            if i > 0 {
                p[i - 1] += step[i - 1];
            }
            (p, f(&p))
        })
        .collect();
    let comb = |a: &[f64; 3], b: &[f64; 3], t: f64| {
        [
            a[0] + t * (b[0] - a[0]),
            a[1] + t * (b[1] - a[1]),
            a[2] + t * (b[2] - a[2]),
        ]
    };
    for _ in 0..iterations {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        // Converged: the simplex has shrunk to nothing and so has the
        // spread of its values.
        let size = pts[1..]
            .iter()
            .flat_map(|p| p.0.iter().zip(&pts[0].0).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f64::max);
        if size < 1e-7 && (pts[3].1 - pts[0].1).abs() <= 1e-12 * (1.0 + pts[0].1.abs()) {
            break;
        }
        let mut c = [0.0; 3];
        for p in &pts[..3] {
            for (cj, pj) in c.iter_mut().zip(p.0) {
                *cj += pj / 3.0;
            }
        }
        let worst = pts[3];
        let r = comb(&c, &worst.0, -1.0);
        let fr = f(&r);
        if fr < pts[0].1 {
            let e = comb(&c, &worst.0, -2.0);
            let fe = f(&e);
            pts[3] = if fe < fr { (e, fe) } else { (r, fr) };
        } else if fr < pts[2].1 {
            pts[3] = (r, fr);
        } else {
            let k = comb(&c, &worst.0, 0.5);
            let fk = f(&k);
            if fk < worst.1 {
                pts[3] = (k, fk);
            } else {
                let best = pts[0].0;
                for p in pts.iter_mut().skip(1) {
                    p.0 = comb(&best, &p.0, 0.5);
                    p.1 = f(&p.0);
                }
            }
        }
    }
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    pts[0]
}

/// The longest the whole sequence can take, s: every stage's own limit
/// and the laws' delays, with a second to spare.
pub fn sequence_bound_s(rig: &PushPullRig) -> f64 {
    let c = &rig.tuning;
    let decisions = 6.0 + 2.0 * c.tune_max_iterations as f64;
    2.0 * c.calibration_s
        + (1.0 + RELAY_REMEASURES as f64) * (c.relay_settle_s + c.relay_measure_s)
        + c.levitation_s
        + c.bias_max_s
        + c.tune_max_iterations as f64
        + decisions * LAW_DELAY_TICKS as f64 * rig.sensor_period_s()
        + 1.0
}

/// One tick of a lock-step tuning run, for plots and checks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TraceRow {
    pub t_s: f64,
    pub stage: Stage,
    /// True displacement, m.
    pub x_m: f64,
    /// The tuner's calibrated reading, m.
    pub x_meas_m: f64,
    pub reference_m: f64,
    pub ip_a: f64,
    pub in_a: f64,
    pub in_contact: bool,
}

/// Runs the whole sequence in lock-step on the simulated rig, then holds
/// the result for `hold_s`, and returns the report with one row per tick.
pub fn run_lockstep(rig: &PushPullRig, targets: Targets, hold_s: f64) -> (Report, Vec<TraceRow>) {
    run_lockstep_reporting(rig, targets, hold_s, &mut |_| {})
}

/// [`run_lockstep`], calling `on_stage` as each stage ends.
pub fn run_lockstep_reporting(
    rig: &PushPullRig,
    targets: Targets,
    hold_s: f64,
    on_stage: &mut dyn FnMut(&StageOutcome),
) -> (Report, Vec<TraceRow>) {
    run_lockstep_stalled(rig, targets, hold_s, &[], on_stage)
}

/// A host stall of the controller side, in a lock-step run: from `at_s`
/// (the plant's time) on, `ticks` measurements are never taken while the
/// plant runs on with the last command, as when sensor-proc or
/// control-proc misses its deadlines in real time and plant-proc does not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    pub at_s: f64,
    pub ticks: u64,
}

/// [`run_lockstep_reporting`] with `stalls` (which the tuner learns of as
/// the real-time supervisor tells it: [`Tuner::note_gap`]).
pub fn run_lockstep_stalled(
    rig: &PushPullRig,
    targets: Targets,
    hold_s: f64,
    stalls: &[Stall],
    on_stage: &mut dyn FnMut(&StageOutcome),
) -> (Report, Vec<TraceRow>) {
    use crate::rigs::pushpull::{DisplacementSensor, PushPullSim};
    let mut plant = PushPullSim::new(rig);
    let mut sensor = DisplacementSensor::new(rig);
    let mut tuner = Tuner::new(rig, targets);
    let dt = rig.sensor_period_s();
    // Generous bound on the sequence, so that a bug cannot run forever.
    let max_s = sequence_bound_s(rig);
    let mut rows = Vec::new();
    let mut hold_until = None;
    let mut k = 0u64;
    loop {
        let t = k as f64 * dt;
        if tuner.finished() && hold_until.is_none() {
            hold_until = Some(t + hold_s);
        }
        if hold_until.is_some_and(|h| t >= h) || t > max_s + hold_s {
            break;
        }
        if let Some(st) = stalls
            .iter()
            .find(|st| (st.at_s / dt).round() as u64 == k && st.ticks > 0)
        {
            for _ in 0..st.ticks {
                plant.advance();
            }
            k += st.ticks;
            tuner.note_gap(st.ticks);
            continue;
        }
        let reading = sensor.read(plant.x());
        let ended = tuner.report.stages.len();
        let step = tuner.step(reading);
        for outcome in &tuner.report.stages[ended..] {
            on_stage(outcome);
        }
        let (ip, in_) = match step.actuation {
            Actuation::Currents { ip, in_ } => (ip, in_),
            Actuation::Safe => (0.0, 0.0),
        };
        rows.push(TraceRow {
            t_s: t,
            stage: step.stage,
            x_m: plant.x(),
            x_meas_m: step.x,
            reference_m: step.reference,
            ip_a: plant.state[2],
            in_a: plant.state[3],
            in_contact: plant.in_contact(),
        });
        // The command of tick k acts from tick k + 1 on, as over the bus.
        plant.advance();
        plant.command(ip, in_);
        k += 1;
    }
    if !tuner.finished() {
        tuner.report.failure = Some(format!(
            "stage {} did not finish within {max_s:.1} s",
            tuner.stage().label()
        ));
    }
    (tuner.report, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_known_second_order_response() {
        for (zeta, wn) in [(0.5, 1.0), (0.7, 1.5), (0.3, 0.8)] {
            let dt = 0.04;
            let s = step_response(zeta, wn, 0.1, dt, 600);
            let x: Vec<f64> = s.iter().map(|v| 2e-6 + 1e-5 * v).collect();
            let f = fit_second_order(&x, 2e-6, 1.2e-5, dt).expect("fits");
            let (z, w) = (f.zeta, f.wn);
            assert!(f.plausible() && f.rms_residual < 1e-3, "{f:?}");
            assert!((z / zeta - 1.0).abs() < 0.01, "zeta {z} vs {zeta}");
            assert!((w / wn - 1.0).abs() < 0.01, "wn {w} vs {wn}");
        }
    }

    #[test]
    fn transition_matches_the_closed_form() {
        // Undamped: exp(A t) = [[cos, sin/wn], [-wn sin, cos]].
        let (wn, t) = (2.0, 0.3);
        let e = transition(0.0, wn, t);
        let c = (wn * t).cos();
        let s = (wn * t).sin();
        for (a, b) in e.iter().zip([c, s / wn, -wn * s, c]) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }
}
