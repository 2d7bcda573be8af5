//! What one sensor tick of the stack costs: the controller step, the plant
//! step (one 200 µs tick with the chopper), the sensor step, and one hop of
//! a `Measurement` through iceoryx2; each reported as a median with its
//! spread and as a ratio to a baseline measured in the same run.
//!
//! Compute steps run in batches of N iterations; one batch gives one sample
//! (ns per step), and the batches of a step and of its baseline (an empty
//! step that fetches the same inputs and hands them to
//! [`std::hint::black_box`]) are interleaved, so that drift of the machine
//! hits both alike. The inputs are a recorded closed-loop run of the rig
//! levitating at its nominal gap, so every step works on realistic values.
//!
//! The bearing (rig 3): one step of the 36-state `K_LSDP` (`k_lsdp_step`) as a controller
//! process runs it (`ControllerRunner::step`, the Tustin discretisation
//! loaded from its controller file, fed the gaps of a recorded lock-step
//! run), against one 36×36 matrix-vector product; and the whole `K_LSDP`
//! design (appendix B), against one channel's pair of Riccati equations
//! (`ncf_riccati` of the 12-state shaped vertical plant), its core.
//!
//! The hop is half a ping-pong round trip between two threads, each with
//! its own node and ports (ports of `ipc::Service` are not `Send`), both
//! busy-polling; the baseline is the same ping-pong over a Unix datagram
//! socket pair.

pub mod design;
pub mod synthesis;

use std::hint::black_box;
use std::io::ErrorKind;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use maglev::lti::ncf_riccati;
use maglev::rigs::bearing::controller_file;
use maglev::rigs::bearing::{
    k_lsdp, run_closed_loop, BearingRig, BearingSim, ControllerRunner, EndForces, Timing,
};
use maglev::rigs::suspension::control::SuspensionController;
use maglev::rigs::suspension::sensors::{Reading, SensorSuite, Truth};
use maglev::rigs::suspension::sim::SuspensionSim;
use maglev::rigs::suspension::SuspensionMeasurement;
use maglev::rigs::suspension::SuspensionRig;
use maglev_bus::bus::Topic;
use maglev_bus::{BusNode, Rx, StackName, Tx};
use nalgebra::DVector;
use serde_json::{json, Value};

// ---------------------------------------------------------------------------
// Statistics

/// Median and spread of a set of samples, in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    pub median_ns: f64,
    pub p10_ns: f64,
    pub p90_ns: f64,
    pub p99_ns: f64,
    pub min_ns: f64,
    pub max_ns: f64,
    /// How many samples the statistics are of.
    pub samples: usize,
}

impl Stats {
    /// The statistics of `samples` (sorted in place). Percentiles
    /// interpolate linearly between the closest ranks (NumPy's default):
    /// the p-th of n sorted values sits at rank p·(n−1). `None` for an empty
    /// slice or one with a non-finite value.
    pub fn from_samples(samples: &mut [f64]) -> Option<Stats> {
        if samples.is_empty() || samples.iter().any(|v| !v.is_finite()) {
            return None;
        }
        samples.sort_by(f64::total_cmp);
        let sorted = &*samples;
        Some(Stats {
            median_ns: percentile(sorted, 0.5),
            p10_ns: percentile(sorted, 0.1),
            p90_ns: percentile(sorted, 0.9),
            p99_ns: percentile(sorted, 0.99),
            min_ns: sorted[0],
            max_ns: sorted[sorted.len() - 1],
            samples: sorted.len(),
        })
    }
}

/// The `p`-quantile (0..=1) of sorted, non-empty `v`.
fn percentile(v: &[f64], p: f64) -> f64 {
    let pos = p * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

// ---------------------------------------------------------------------------
// Batched timing of compute steps

/// Runs `n` iterations of a step from a fresh state and returns how long
/// the iterations took (the setup and the drop of the state are not timed).
pub type Batch<'a> = Box<dyn FnMut(u64) -> Duration + 'a>;

/// A [`Batch`] of `step`: `setup` makes the state of each batch, untimed;
/// `step(state, k)` is iteration k of the batch. The loop is generic, so the
/// step is inlined; only the batch call is dynamic.
pub fn batch<'a, S: 'a>(
    mut setup: impl FnMut() -> S + 'a,
    mut step: impl FnMut(&mut S, u64) + 'a,
) -> Batch<'a> {
    Box::new(move |n| {
        let mut state = setup();
        let t0 = Instant::now();
        for k in 0..n {
            step(&mut state, k);
        }
        let elapsed = t0.elapsed();
        black_box(&state);
        elapsed
    })
}

/// Iterations of `batch` that take about `target`: doubles from 1 until a
/// batch takes at least a tenth of the target, then scales; at most `max`.
pub fn calibrate(batch: &mut Batch<'_>, target: Duration, max: u64) -> u64 {
    let max = max.max(1);
    let mut n = 1u64;
    loop {
        let t = batch(n);
        if t * 10 >= target || n >= max {
            let per_step = t.as_secs_f64() / n as f64;
            if per_step <= 0.0 {
                return max;
            }
            let wanted = (target.as_secs_f64() / per_step).round();
            return (wanted as u64).clamp(1, max);
        }
        n = n.saturating_mul(2).min(max);
    }
}

/// One compute benchmark: its batch and its iterations per batch.
pub struct StepBench<'a> {
    pub name: &'static str,
    pub iterations: u64,
    pub batch: Batch<'a>,
}

/// Runs `batches` batches of every bench, interleaved (one batch of each in
/// turn, after one untimed warm-up batch of each), and returns each bench's
/// statistics of ns per step across its batches.
pub fn measure_interleaved(batches: usize, benches: &mut [StepBench<'_>]) -> Result<Vec<Stats>> {
    let mut samples = vec![Vec::with_capacity(batches); benches.len()];
    for b in benches.iter_mut() {
        black_box((b.batch)(b.iterations));
    }
    for _ in 0..batches {
        interrupted()?;
        for (b, s) in benches.iter_mut().zip(samples.iter_mut()) {
            let t = (b.batch)(b.iterations);
            s.push(t.as_nanos() as f64 / b.iterations as f64);
        }
    }
    benches
        .iter()
        .zip(samples.iter_mut())
        .map(|(b, s)| {
            Stats::from_samples(s)
                .ok_or_else(|| anyhow!("{}: no valid batch time (batches = {batches})", b.name))
        })
        .collect()
}

/// `batches` batches of `iters` iterations of `f(k)`, after one untimed
/// warm-up batch: the statistics of ns per step across batches.
pub fn measure(batches: usize, iters: u64, mut f: impl FnMut(u64)) -> Result<Stats> {
    let iters = iters.max(1);
    let mut bench = [StepBench {
        name: "measure",
        iterations: iters,
        batch: batch(|| (), move |_, k| f(k)),
    }];
    let mut stats = measure_interleaved(batches, &mut bench)?;
    stats.pop().ok_or_else(|| anyhow!("no statistics"))
}

fn interrupted() -> Result<()> {
    if maglev_bus::shutdown_requested() {
        bail!("interrupted by a signal");
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Recorded inputs

/// One sensor tick of a closed-loop run.
#[derive(Debug, Clone, Copy)]
pub struct TickRecord {
    /// Simulated time, s.
    pub t: f64,
    /// The plant's true state at the start of the tick.
    pub truth: Truth,
    /// What the sensors read from it.
    pub reading: Reading,
    /// The gap reference, m.
    pub xr: f64,
    /// The command (V) the plant receives at this tick: the controller's
    /// answer to the previous tick.
    pub command: f64,
}

/// A closed-loop run of the rig (plant, sensors, controller in the order of
/// `maglev::rigs::reference::run`, reference at the nominal gap, no force), with
/// the plant and the sensors as they were at the first recorded tick, so a
/// replay of the recorded commands retraces the recorded states.
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub plant: SuspensionSim,
    pub sensors: SensorSuite,
    pub controller: SuspensionController,
    pub ticks: Vec<TickRecord>,
}

impl Trajectory {
    /// Runs `warmup` ticks from rest, then records `len` ticks.
    pub fn record(rig: &SuspensionRig, seed: u64, warmup: u64, len: usize) -> Trajectory {
        let mut plant = SuspensionSim::new(rig);
        let mut sensors = SensorSuite::new(rig, seed);
        let mut controller = SuspensionController::from_rig(rig);
        let xr = rig.magnet.nominal_gap_m;
        let mut in_flight: Option<(f64, bool)> = None;
        let mut start = None;
        let mut ticks = Vec::with_capacity(len);
        for k in 0..warmup + len as u64 {
            if k == warmup {
                start = Some((plant.clone(), sensors.clone(), controller.clone()));
            }
            let t = plant.time_of(k);
            let command = in_flight.take();
            if let Some((voltage, safe)) = command {
                plant.receive(voltage, safe);
            }
            plant.latch();
            let s = plant.state();
            let truth = Truth {
                gap: s.x,
                velocity: s.v,
                current: s.i,
            };
            let reading = sensors.sample(&truth, t);
            let out =
                controller.on_measurement(k, reading.gap, reading.velocity, reading.current, xr);
            in_flight = Some((out.voltage, out.safe));
            if k >= warmup {
                ticks.push(TickRecord {
                    t,
                    truth,
                    reading,
                    xr,
                    command: command.map_or(0.0, |c| c.0),
                });
            }
            plant.advance(0.0);
        }
        let (plant0, sensors0, controller0) =
            start.unwrap_or((plant.clone(), sensors.clone(), controller.clone()));
        Trajectory {
            plant: plant0,
            sensors: sensors0,
            controller: controller0,
            ticks,
        }
    }

    /// Whether every recorded gap stays within `band` (m) of `gap`.
    pub fn stays_within(&self, gap: f64, band: f64) -> bool {
        !self.ticks.is_empty() && self.ticks.iter().all(|r| (r.truth.gap - gap).abs() <= band)
    }
}

/// The index after `i` in a buffer of `len`, wrapping (cheaper than `%`).
#[inline(always)]
fn next(i: usize, len: usize) -> usize {
    let j = i + 1;
    if j == len {
        0
    } else {
        j
    }
}

// ---------------------------------------------------------------------------
// IPC ping-pong

/// One direction pair of a ping-pong: send a sample, poll for one.
pub trait Link {
    fn send(&mut self, m: &SuspensionMeasurement) -> Result<()>;
    fn try_recv(&mut self) -> Result<Option<SuspensionMeasurement>>;
}

/// Two topics of the stack's bus: `tx` to the peer, `rx` from it.
pub struct BusLink {
    tx: Tx<SuspensionMeasurement>,
    rx: Rx<SuspensionMeasurement>,
    checked: bool,
}

impl Link for BusLink {
    fn send(&mut self, m: &SuspensionMeasurement) -> Result<()> {
        let reached = self.tx.send(m)?;
        if !self.checked {
            if reached == 0 {
                bail!(
                    "topic {:?} reached no subscriber: the peer's port is missing",
                    self.tx.topic()
                );
            }
            self.checked = true;
        }
        Ok(())
    }
    fn try_recv(&mut self) -> Result<Option<SuspensionMeasurement>> {
        Ok(self.rx.try_recv()?)
    }
}

const PING: Topic<SuspensionMeasurement> = Topic::new("bench/ping");
const PONG: Topic<SuspensionMeasurement> = Topic::new("bench/pong");

/// Subscriber buffer of the ping-pong topics: one sample is in flight.
const HOP_BUFFER: usize = 4;

impl BusLink {
    /// Creates `node` on `stack` with a publisher on `tx` and a subscriber
    /// on `rx`. Call it in the thread that uses the link.
    fn open(
        stack: &StackName,
        node: &str,
        tx: Topic<SuspensionMeasurement>,
        rx: Topic<SuspensionMeasurement>,
    ) -> Result<(BusNode, BusLink)> {
        let bus = BusNode::new(stack, node)?;
        // Subscriber first: the peer may send as soon as both exist.
        let rx = bus.subscriber(rx, HOP_BUFFER)?;
        let tx = bus.publisher(tx)?;
        Ok((
            bus,
            BusLink {
                tx,
                rx,
                checked: false,
            },
        ))
    }
}

/// A Unix datagram socket (non-blocking), one end of a pair.
pub struct SocketLink {
    sock: UnixDatagram,
}

const WIRE: usize = std::mem::size_of::<SuspensionMeasurement>();

fn encode(m: &SuspensionMeasurement) -> [u8; WIRE] {
    let mut b = [0u8; WIRE];
    let words = [
        m.seq,
        m.t_sim_ns,
        m.state_seq,
        m.t_plant_publish_ns,
        m.t_sensor_sample_ns,
        m.gap_m.to_bits(),
        m.velocity_m_s.to_bits(),
        m.current_a.to_bits(),
    ];
    for (chunk, w) in b.chunks_exact_mut(8).zip(words) {
        chunk.copy_from_slice(&w.to_ne_bytes());
    }
    b
}

fn decode(b: &[u8; WIRE]) -> SuspensionMeasurement {
    let mut w = [0u64; WIRE / 8];
    for (v, chunk) in w.iter_mut().zip(b.chunks_exact(8)) {
        let mut a = [0u8; 8];
        a.copy_from_slice(chunk);
        *v = u64::from_ne_bytes(a);
    }
    SuspensionMeasurement {
        seq: w[0],
        t_sim_ns: w[1],
        state_seq: w[2],
        t_plant_publish_ns: w[3],
        t_sensor_sample_ns: w[4],
        gap_m: f64::from_bits(w[5]),
        velocity_m_s: f64::from_bits(w[6]),
        current_a: f64::from_bits(w[7]),
    }
}

impl Link for SocketLink {
    fn send(&mut self, m: &SuspensionMeasurement) -> Result<()> {
        let n = self.sock.send(&encode(m)).context("socket send")?;
        if n != WIRE {
            bail!("socket sent {n} of {WIRE} bytes");
        }
        Ok(())
    }
    fn try_recv(&mut self) -> Result<Option<SuspensionMeasurement>> {
        let mut b = [0u8; WIRE];
        match self.sock.recv(&mut b) {
            Ok(WIRE) => Ok(Some(decode(&b))),
            Ok(n) => bail!("socket received {n} bytes, expected {WIRE}"),
            Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e).context("socket recv"),
        }
    }
}

/// `seq` of the sample that tells the echo thread to stop.
const STOP: u64 = u64::MAX;

/// Polls between two looks at the clock and the abort flag.
const POLLS_PER_CHECK: u32 = 64;

/// Busy-polls `link` until a sample arrives, `timeout` passes since `since`,
/// or `abort` is set.
fn poll_recv(
    link: &mut impl Link,
    since: Instant,
    timeout: Duration,
    abort: &AtomicBool,
    what: &str,
) -> Result<SuspensionMeasurement> {
    let mut polls = 0u32;
    loop {
        if let Some(m) = link.try_recv()? {
            return Ok(m);
        }
        polls += 1;
        if polls == POLLS_PER_CHECK {
            polls = 0;
            if abort.load(Ordering::Relaxed) {
                bail!("{what}: the other side failed");
            }
            if since.elapsed() > timeout {
                bail!("{what}: nothing arrived within {timeout:?}");
            }
            interrupted()?;
        }
    }
}

fn echo(link: &mut impl Link, idle_timeout: Duration, abort: &AtomicBool) -> Result<()> {
    loop {
        let m = poll_recv(
            link,
            Instant::now(),
            idle_timeout,
            abort,
            "echo: waiting for a ping",
        )?;
        if m.seq == STOP {
            return Ok(());
        }
        link.send(&m)?;
    }
}

/// `warmup` untimed round trips, then `round_trips` timed ones: the round
/// trip times, ns. Sends STOP at the end (also after a failure, best effort).
fn ping(
    link: &mut impl Link,
    warmup: usize,
    round_trips: usize,
    timeout: Duration,
    abort: &AtomicBool,
) -> Result<Vec<f64>> {
    let result = (|| {
        let mut rtts = Vec::with_capacity(round_trips);
        let mut m = SuspensionMeasurement {
            gap_m: 0.006,
            velocity_m_s: 1e-4,
            current_a: 0.75,
            ..SuspensionMeasurement::default()
        };
        for i in 0..(warmup + round_trips) as u64 {
            m.seq = i;
            m.state_seq = i;
            m.t_sim_ns = i * 200_000;
            let t0 = Instant::now();
            link.send(&m)?;
            let back = poll_recv(link, t0, timeout, abort, "ping: waiting for the echo")?;
            let rtt = t0.elapsed();
            if back.seq != i {
                bail!("ping: sent seq {i}, the echo returned {}", back.seq);
            }
            if i >= warmup as u64 {
                rtts.push(rtt.as_nanos() as f64);
            }
        }
        Ok(rtts)
    })();
    let stop = SuspensionMeasurement {
        seq: STOP,
        ..SuspensionMeasurement::default()
    };
    let _ = link.send(&stop);
    result
}

/// How long a hop may take before the ping-pong gives up, and how long the
/// echo thread waits for the next ping.
#[derive(Debug, Clone, Copy)]
pub struct HopLimits {
    pub reply_timeout: Duration,
    pub idle_timeout: Duration,
    pub ready_timeout: Duration,
}

impl Default for HopLimits {
    fn default() -> Self {
        HopLimits {
            reply_timeout: Duration::from_secs(1),
            idle_timeout: Duration::from_secs(5),
            ready_timeout: Duration::from_secs(10),
        }
    }
}

/// A ping-pong between this thread and an echo thread. `open_echo` runs in
/// the echo thread and builds its link (with whatever must stay alive
/// beside it, `K`); `open_ping` runs here, after the echo side is ready.
/// Returns the round-trip times, ns. The echo thread is always joined.
fn ping_pong<KE, LE, KP, LP>(
    open_echo: impl FnOnce() -> Result<(KE, LE)> + Send,
    open_ping: impl FnOnce() -> Result<(KP, LP)>,
    warmup: usize,
    round_trips: usize,
    limits: HopLimits,
) -> Result<Vec<f64>>
where
    LE: Link,
    LP: Link,
{
    let abort = AtomicBool::new(false);
    let (ready_tx, ready_rx) = mpsc::channel::<std::result::Result<(), String>>();
    std::thread::scope(|s| {
        let abort = &abort;
        let echo_thread = s.spawn(move || -> Result<()> {
            let (keep, mut link) = match open_echo() {
                Ok(v) => v,
                Err(e) => {
                    let _ = ready_tx.send(Err(format!("{e:#}")));
                    return Err(e.context("echo thread: creating its ports"));
                }
            };
            let _ = ready_tx.send(Ok(()));
            let r = echo(&mut link, limits.idle_timeout, abort);
            if r.is_err() {
                abort.store(true, Ordering::Relaxed);
            }
            drop(link);
            drop(keep);
            r
        });
        let pinged = (|| -> Result<Vec<f64>> {
            match ready_rx.recv_timeout(limits.ready_timeout) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => bail!("echo thread could not start: {e}"),
                Err(_) => bail!("echo thread not ready within {:?}", limits.ready_timeout),
            }
            let (keep, mut link) = open_ping().context("ping thread: creating its ports")?;
            let r = ping(&mut link, warmup, round_trips, limits.reply_timeout, abort);
            drop(link);
            drop(keep);
            r
        })();
        if pinged.is_err() {
            abort.store(true, Ordering::Relaxed);
        }
        let echoed = echo_thread
            .join()
            .map_err(|_| anyhow!("echo thread panicked"))?;
        let rtts = pinged?;
        echoed?;
        Ok(rtts)
    })
}

/// Round trips of a `Measurement` over two iceoryx2 topics of `stack`
/// (two nodes, one per thread), ns.
pub fn iceoryx2_round_trips(
    stack: &StackName,
    warmup: usize,
    round_trips: usize,
    limits: HopLimits,
) -> Result<Vec<f64>> {
    ping_pong(
        || BusLink::open(stack, "bench-echo", PONG, PING),
        || BusLink::open(stack, "bench-ping", PING, PONG),
        warmup,
        round_trips,
        limits,
    )
}

/// Round trips of a `Measurement`-sized datagram over a socket pair, ns.
pub fn socket_round_trips(
    warmup: usize,
    round_trips: usize,
    limits: HopLimits,
) -> Result<Vec<f64>> {
    let (a, b) = UnixDatagram::pair().context("creating a Unix datagram socket pair")?;
    a.set_nonblocking(true).context("socket set_nonblocking")?;
    b.set_nonblocking(true).context("socket set_nonblocking")?;
    ping_pong(
        move || Ok(((), SocketLink { sock: b })),
        move || Ok(((), SocketLink { sock: a })),
        warmup,
        round_trips,
        limits,
    )
}

/// One-way times (RTT/2) of round trips in ns.
pub fn one_way(rtts: &[f64]) -> Vec<f64> {
    rtts.iter().map(|r| r / 2.0).collect()
}

// ---------------------------------------------------------------------------
// The whole benchmark

/// What to run.
#[derive(Debug, Clone)]
pub struct Config {
    /// Rig name or file.
    pub rig: String,
    /// Batches per compute step.
    pub batches: usize,
    /// Target duration of one batch.
    pub batch_target: Duration,
    /// Timed round trips per IPC benchmark.
    pub round_trips: usize,
    /// Untimed round trips before them.
    pub warmup_round_trips: usize,
    /// The bench's own stack (reclaimed before, cleaned after).
    pub stack: String,
    pub limits: HopLimits,
}

impl Config {
    /// The full run: 31 batches of ~10 ms, 20,000 round trips.
    pub fn full(stack: String) -> Config {
        Config {
            rig: "suspension".into(),
            batches: 31,
            batch_target: Duration::from_millis(10),
            round_trips: 20_000,
            warmup_round_trips: 2_000,
            stack,
            limits: HopLimits::default(),
        }
    }

    /// For CI smoke runs: 7 batches of ~2 ms, 2,000 round trips.
    pub fn quick(stack: String) -> Config {
        Config {
            batches: 7,
            batch_target: Duration::from_millis(2),
            round_trips: 2_000,
            warmup_round_trips: 200,
            ..Config::full(stack)
        }
    }

    /// The default stack name of this process, `bench-<pid>`.
    pub fn default_stack() -> String {
        format!("bench-{}", std::process::id())
    }
}

/// One benchmark's result.
#[derive(Debug, Clone)]
pub struct Entry {
    pub name: &'static str,
    /// What one sample is.
    pub unit: &'static str,
    pub stats: Stats,
    /// Samples (batches, or round trips for a hop).
    pub batches: usize,
    /// Iterations per sample (1 for a hop: one round trip, halved).
    pub iterations: u64,
    /// Name of the baseline, `None` for a baseline itself.
    pub baseline: Option<&'static str>,
    /// Median over the baseline's median.
    pub ratio_to_baseline: Option<f64>,
}

/// Everything one run measured.
#[derive(Debug, Clone)]
pub struct Report {
    pub rig: String,
    pub sensor_period_ns: u64,
    pub stack: String,
    /// Whether the recorded inputs levitate (within 0.3 mm of the nominal gap).
    pub levitating: bool,
    pub entries: Vec<Entry>,
    /// What the bench stack left on disk after its clean-up (should be empty).
    pub leftovers: Vec<PathBuf>,
}

/// Recorded ticks: the plant step replays at most this many per batch.
const TRAJECTORY_TICKS: usize = 25_000;
/// Ticks from rest before recording: 1 s, lifted and settled.
const WARMUP_TICKS: u64 = 5_000;

/// Runs every benchmark of `cfg`.
pub fn run(cfg: &Config) -> Result<Report> {
    let rig = SuspensionRig::load(&cfg.rig).map_err(|e| anyhow!("{e}"))?;
    let stack = StackName::new(&cfg.stack)?;
    let batches = cfg.batches.max(1);
    let traj = Trajectory::record(&rig, rig.sensors.seed, WARMUP_TICKS, TRAJECTORY_TICKS);
    let levitating = traj.stays_within(rig.magnet.nominal_gap_m, 0.3e-3);
    let ticks = &traj.ticks[..];
    let len = ticks.len();
    if len == 0 {
        bail!("the recorded trajectory is empty");
    }
    let period = rig.sensor_period_ns() as f64;

    let mut benches = vec![
        StepBench {
            name: "empty_step",
            iterations: 0,
            batch: batch(
                || 0usize,
                |i, k| {
                    let r = &ticks[*i];
                    black_box((
                        k,
                        r.reading.gap,
                        r.reading.velocity,
                        r.reading.current,
                        r.xr,
                    ));
                    *i = next(*i, len);
                },
            ),
        },
        StepBench {
            name: "controller_step",
            iterations: 0,
            batch: batch(
                || (traj.controller.clone(), 0usize),
                |(c, i), k| {
                    let r = &ticks[*i];
                    black_box(c.on_measurement(
                        k,
                        r.reading.gap,
                        r.reading.velocity,
                        r.reading.current,
                        r.xr,
                    ));
                    *i = next(*i, len);
                },
            ),
        },
        StepBench {
            name: "plant_step",
            iterations: 0,
            // Replays the recorded commands from the recorded start, so the
            // plant levitates; a batch never runs past the recording.
            batch: batch(
                || (traj.plant.clone(), 0usize),
                |(sim, i), _k| {
                    let r = &ticks[*i];
                    sim.receive(r.command, false);
                    black_box(sim.latch());
                    black_box(sim.state());
                    sim.advance(0.0);
                    *i = next(*i, len);
                },
            ),
        },
        StepBench {
            name: "sensor_step",
            iterations: 0,
            batch: batch(
                || (traj.sensors.clone(), 0usize),
                |(s, i), _k| {
                    let r = &ticks[*i];
                    black_box(s.sample(&r.truth, r.t));
                    *i = next(*i, len);
                },
            ),
        },
    ];
    for b in benches.iter_mut() {
        let max = if b.name == "plant_step" {
            len as u64
        } else {
            u64::MAX / 2
        };
        b.iterations = calibrate(&mut b.batch, cfg.batch_target, max);
    }
    let stats = measure_interleaved(batches, &mut benches)?;
    let iterations: Vec<u64> = benches.iter().map(|b| b.iterations).collect();
    drop(benches);

    let mut entries = Vec::new();
    let empty = stats[0];
    let names = ["empty_step", "controller_step", "plant_step", "sensor_step"];
    for (idx, name) in names.into_iter().enumerate() {
        let is_base = idx == 0;
        entries.push(Entry {
            name,
            unit: "ns per step",
            stats: stats[idx],
            batches,
            iterations: iterations[idx],
            baseline: (!is_base).then_some("empty_step"),
            ratio_to_baseline: (!is_base).then(|| stats[idx].median_ns / empty.median_ns),
        });
    }

    entries.extend(bearing_entries(cfg, batches)?);

    // IPC: the bench's own stack, reclaimed first, cleaned however it ends.
    maglev_bus::reclaim(&stack)?;
    let guard = StackGuard::new(stack.clone());
    let hop = iceoryx2_round_trips(&stack, cfg.warmup_round_trips, cfg.round_trips, cfg.limits);
    let leftovers = guard.finish();
    let hop = hop?;
    let leftovers = leftovers?;
    let socket = socket_round_trips(cfg.warmup_round_trips, cfg.round_trips, cfg.limits)?;
    let socket_stats = Stats::from_samples(&mut one_way(&socket))
        .ok_or_else(|| anyhow!("socket_hop: no valid round trip"))?;
    let hop_stats = Stats::from_samples(&mut one_way(&hop))
        .ok_or_else(|| anyhow!("iceoryx2_hop: no valid round trip"))?;
    entries.push(Entry {
        name: "socket_hop",
        unit: "ns one way (RTT/2)",
        stats: socket_stats,
        batches: socket.len(),
        iterations: 1,
        baseline: None,
        ratio_to_baseline: None,
    });
    entries.push(Entry {
        name: "iceoryx2_hop",
        unit: "ns one way (RTT/2)",
        stats: hop_stats,
        batches: hop.len(),
        iterations: 1,
        baseline: Some("socket_hop"),
        ratio_to_baseline: Some(hop_stats.median_ns / socket_stats.median_ns),
    });

    Ok(Report {
        rig: rig.rig.name.clone(),
        sensor_period_ns: period as u64,
        stack: stack.to_string(),
        levitating,
        entries,
        leftovers,
    })
}

/// Periods of the recorded bearing run whose gaps feed the controller step.
const BEARING_PERIODS: usize = 1500;

/// The bearing's benchmarks (see the crate docs), each pair interleaved
/// with its baseline.
fn bearing_entries(cfg: &Config, batches: usize) -> Result<Vec<Entry>> {
    let rig = BearingRig::built_in().map_err(|e| anyhow!("{e}"))?;
    let design = k_lsdp(&rig).map_err(|e| anyhow!("K_LSDP design: {e}"))?;
    let file = controller_file::lsdp_file(&design, &rig, None)
        .map_err(|e| anyhow!("K_LSDP controller file: {e}"))?;
    let checked = controller_file::check(&file.to_toml(controller_file::HEADER), "K_LSDP", &rig)
        .map_err(|e| anyhow!("{e}"))?;
    let k = controller_file::discrete_controller(&checked).map_err(|e| anyhow!("{e}"))?;
    // Recorded inputs: K_LSDP holding a 20 N step at the left end, at the
    // rig's 10000 rpm, one period of delay as the stack runs it.
    let mut sim = BearingSim::new(&rig);
    sim.clear_disturbances();
    sim.set_external_force(EndForces {
        left_down: 20.0,
        ..EndForces::default()
    });
    let trace = run_closed_loop(&mut sim, &k, BEARING_PERIODS, Timing::OneStepDelay);
    if trace.touchdowns != 0 {
        bail!("the recorded bearing run touched down: K_LSDP did not hold 20 N");
    }
    let gaps = &trace.gaps[..];
    let len = gaps.len();
    let n = k.order();
    let ac = &k.ac;
    let mut steps = vec![
        StepBench {
            name: "matvec_36x36",
            iterations: 0,
            batch: batch(
                || {
                    (
                        DVector::<f64>::zeros(n),
                        DVector::<f64>::from_element(n, 1e-6),
                        0usize,
                    )
                },
                |(out, x, i), _k| {
                    x[0] = gaps[*i][0];
                    out.gemv(1.0, ac, x, 0.0);
                    black_box(&*out);
                    *i = next(*i, len);
                },
            ),
        },
        StepBench {
            name: "k_lsdp_step",
            iterations: 0,
            batch: batch(
                || (ControllerRunner::new(&k), 0usize),
                |(r, i), _k| {
                    black_box(r.step(gaps[*i]));
                    *i = next(*i, len);
                },
            ),
        },
    ];
    for b in steps.iter_mut() {
        b.iterations = calibrate(&mut b.batch, cfg.batch_target, u64::MAX / 2);
    }
    let step_stats = measure_interleaved(batches, &mut steps)?;
    let step_iters: Vec<u64> = steps.iter().map(|b| b.iterations).collect();
    drop(steps);

    let shaped = &design.vertical.shaped_plant;
    let mut designs = vec![
        StepBench {
            name: "ncf_riccati_12",
            iterations: 0,
            batch: batch(
                || (),
                |_, _k| {
                    black_box(ncf_riccati(shaped).ok());
                },
            ),
        },
        StepBench {
            name: "lsdp_design",
            iterations: 0,
            batch: batch(
                || (),
                |_, _k| {
                    black_box(k_lsdp(&rig).ok());
                },
            ),
        },
    ];
    for b in designs.iter_mut() {
        b.iterations = calibrate(&mut b.batch, cfg.batch_target, 10_000);
    }
    let design_stats = measure_interleaved(batches, &mut designs)?;
    let design_iters: Vec<u64> = designs.iter().map(|b| b.iterations).collect();
    drop(designs);

    let pair = |names: [&'static str; 2], unit: &'static str, stats: &[Stats], iters: &[u64]| {
        [
            Entry {
                name: names[0],
                unit,
                stats: stats[0],
                batches,
                iterations: iters[0],
                baseline: None,
                ratio_to_baseline: None,
            },
            Entry {
                name: names[1],
                unit,
                stats: stats[1],
                batches,
                iterations: iters[1],
                baseline: Some(names[0]),
                ratio_to_baseline: Some(stats[1].median_ns / stats[0].median_ns),
            },
        ]
    };
    let mut out = Vec::with_capacity(4);
    out.extend(pair(
        ["matvec_36x36", "k_lsdp_step"],
        "ns per step",
        &step_stats,
        &step_iters,
    ));
    out.extend(pair(
        ["ncf_riccati_12", "lsdp_design"],
        "ns per design",
        &design_stats,
        &design_iters,
    ));
    Ok(out)
}

/// Cleans the stack when dropped, so an error or a panic leaves nothing.
struct StackGuard {
    stack: StackName,
    armed: bool,
}

impl StackGuard {
    fn new(stack: StackName) -> StackGuard {
        StackGuard { stack, armed: true }
    }

    /// Cleans now and returns what is still there.
    fn finish(mut self) -> Result<Vec<PathBuf>> {
        self.armed = false;
        maglev_bus::clean(&self.stack)
            .with_context(|| format!("cleaning the bench stack {}", self.stack))?;
        Ok(maglev_bus::leftovers(&self.stack))
    }
}

impl Drop for StackGuard {
    fn drop(&mut self) {
        if self.armed {
            if let Err(e) = maglev_bus::clean(&self.stack) {
                eprintln!("maglev-bench: cleaning stack {}: {e}", self.stack);
            }
        }
    }
}

impl Report {
    /// One object: run metadata and `benchmarks`, one object per benchmark
    /// with `median_ns, p10_ns, p90_ns, p99_ns, min_ns, max_ns, batches,
    /// iterations, baseline, ratio_to_baseline, budget_share, unit`.
    pub fn to_json(&self) -> Value {
        let mut benchmarks = serde_json::Map::new();
        for e in &self.entries {
            let s = &e.stats;
            benchmarks.insert(
                e.name.to_string(),
                json!({
                    "unit": e.unit,
                    "median_ns": s.median_ns,
                    "p10_ns": s.p10_ns,
                    "p90_ns": s.p90_ns,
                    "p99_ns": s.p99_ns,
                    "min_ns": s.min_ns,
                    "max_ns": s.max_ns,
                    "batches": e.batches,
                    "iterations": e.iterations,
                    "baseline": e.baseline,
                    "ratio_to_baseline": e.ratio_to_baseline,
                    "budget_share": s.median_ns / self.sensor_period_ns as f64,
                }),
            );
        }
        json!({
            "rig": self.rig,
            "sensor_period_ns": self.sensor_period_ns,
            "stack": self.stack,
            "levitating": self.levitating,
            "leftovers": self.leftovers.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "benchmarks": Value::Object(benchmarks),
        })
    }

    /// A plain table, one row per benchmark.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let budget = self.sensor_period_ns as f64;
        out.push_str(&format!(
            "maglev-bench: rig {}, sensor period {} ns{}\n",
            self.rig,
            self.sensor_period_ns,
            if self.levitating {
                ""
            } else {
                " (WARNING: the recorded inputs do not levitate)"
            }
        ));
        out.push_str(&format!(
            "{:<16} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>10} {:>9} {:>8}  {}\n",
            "benchmark",
            "median_ns",
            "p10_ns",
            "p90_ns",
            "p99_ns",
            "min_ns",
            "max_ns",
            "samples",
            "iters",
            "ratio",
            "budget",
            "baseline"
        ));
        for e in &self.entries {
            let s = &e.stats;
            let ratio = e
                .ratio_to_baseline
                .map_or_else(|| "-".to_string(), |r| format!("{r:.2}x"));
            out.push_str(&format!(
                "{:<16} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>10} {:>9} {:>7.3}%  {}\n",
                e.name,
                fmt_ns(s.median_ns),
                fmt_ns(s.p10_ns),
                fmt_ns(s.p90_ns),
                fmt_ns(s.p99_ns),
                fmt_ns(s.min_ns),
                fmt_ns(s.max_ns),
                e.batches,
                e.iterations,
                ratio,
                100.0 * s.median_ns / budget,
                e.baseline.unwrap_or("(baseline)"),
            ));
        }
        out.push_str(
            "steps: ns per step across batches of `iters` steps; hops: one way = RTT/2 across \
             round trips;\nratio = median / baseline median (same run); budget = median / sensor period.\n",
        );
        if self.leftovers.is_empty() {
            out.push_str(&format!(
                "stack {}: cleaned, nothing left in /dev/shm or /tmp/maglev\n",
                self.stack
            ));
        } else {
            out.push_str(&format!(
                "stack {}: LEFT BEHIND {:?}\n",
                self.stack, self.leftovers
            ));
        }
        out
    }
}

fn fmt_ns(v: f64) -> String {
    if v < 100.0 {
        format!("{v:.2}")
    } else if v < 10_000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_known_samples() {
        // 1..=11 shuffled: ranks are exact for p10, p50, p90.
        let mut v = vec![7.0, 3.0, 11.0, 1.0, 9.0, 5.0, 2.0, 10.0, 4.0, 8.0, 6.0];
        let s = Stats::from_samples(&mut v).unwrap();
        assert_eq!(s.median_ns, 6.0);
        assert_eq!(s.p10_ns, 2.0);
        assert_eq!(s.p90_ns, 10.0);
        assert_eq!(s.min_ns, 1.0);
        assert_eq!(s.max_ns, 11.0);
        assert!((s.p99_ns - 10.9).abs() < 1e-12, "{}", s.p99_ns);
        assert_eq!(s.samples, 11);
        // Sorted in place.
        assert!(v.windows(2).all(|w| w[0] <= w[1]));
    }

    #[test]
    fn stats_interpolate_between_ranks() {
        let mut v = vec![40.0, 10.0, 30.0, 20.0];
        let s = Stats::from_samples(&mut v).unwrap();
        assert_eq!(s.median_ns, 25.0);
        assert!((s.p10_ns - 13.0).abs() < 1e-12, "{}", s.p10_ns);
        assert!((s.p90_ns - 37.0).abs() < 1e-12, "{}", s.p90_ns);
        assert_eq!((s.min_ns, s.max_ns), (10.0, 40.0));
        // An outlier moves max, not the median.
        let mut w = vec![5.0, 5.0, 5.0, 5.0, 1e9];
        let s = Stats::from_samples(&mut w).unwrap();
        assert_eq!(s.median_ns, 5.0);
        assert_eq!(s.max_ns, 1e9);
        let mut one = vec![3.5];
        let s = Stats::from_samples(&mut one).unwrap();
        assert_eq!((s.median_ns, s.p10_ns, s.p90_ns), (3.5, 3.5, 3.5));
    }

    #[test]
    fn stats_refuse_empty_and_nan() {
        assert_eq!(Stats::from_samples(&mut []), None);
        assert_eq!(Stats::from_samples(&mut [1.0, f64::NAN]), None);
    }

    #[test]
    fn measure_runs_every_iteration_of_every_batch() {
        let mut calls = 0u64;
        let s = measure(5, 100, |_| calls += 1).unwrap();
        // One warm-up batch plus five timed ones.
        assert_eq!(calls, 600);
        assert_eq!(s.samples, 5);
    }

    #[test]
    fn calibrate_respects_its_cap() {
        let mut b = batch(
            || (),
            |_, k| {
                black_box(k);
            },
        );
        let n = calibrate(&mut b, Duration::from_millis(50), 1000);
        assert!((1..=1000).contains(&n), "{n}");
    }

    #[test]
    fn socket_round_trip_survives_encoding() {
        let m = SuspensionMeasurement {
            seq: 7,
            t_sim_ns: 1,
            state_seq: 2,
            t_plant_publish_ns: 3,
            t_sensor_sample_ns: 4,
            gap_m: 0.006,
            velocity_m_s: -1e-4,
            current_a: 0.75,
        };
        assert_eq!(decode(&encode(&m)), m);
    }

    #[test]
    fn recorded_inputs_levitate_and_replay_exactly() {
        let rig = SuspensionRig::load("suspension").unwrap();
        let traj = Trajectory::record(&rig, 1, WARMUP_TICKS, 2000);
        assert_eq!(traj.ticks.len(), 2000);
        assert!(traj.stays_within(0.006, 0.3e-3));
        // The plant bench replays the commands open loop: it must retrace
        // the closed-loop states, so it runs on a levitating plant.
        let mut sim = traj.plant.clone();
        for r in &traj.ticks {
            sim.receive(r.command, false);
            sim.latch();
            let s = sim.state();
            assert_eq!(
                (s.x, s.v, s.i),
                (r.truth.gap, r.truth.velocity, r.truth.current)
            );
            sim.advance(0.0);
        }
    }

    #[test]
    fn socket_ping_pong_times_every_round_trip() {
        let rtts = socket_round_trips(10, 50, HopLimits::default()).unwrap();
        assert_eq!(rtts.len(), 50);
        assert!(rtts.iter().all(|r| *r > 0.0));
    }
}
