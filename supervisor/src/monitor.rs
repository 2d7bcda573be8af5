//! `supervisor monitor`: a read-only client of a running stack.
//!
//! It attaches to the stack as one more node (`monitor-<pid>`), subscribes
//! to [`TELEMETRY`] and shows it, either as one JSON object per sample
//! ([`run_json`]) or as a terminal UI ([`run_tui`]). It never publishes: the
//! telemetry topic overflows safely, so a slow or stopped monitor loses
//! samples and the stack never waits for it. Commands (`--control`) go
//! through a callback that the caller provides.
//!
//! Everything the UI shows is computed by pure functions and structs
//! ([`History`], [`proc_rows`], [`latency_rows`], [`header_line`],
//! [`footer_lines`], [`key_action`], [`App::render`]) that are tested
//! without a terminal.

use maglev_stack::output::f32_value;
use std::collections::VecDeque;
use std::io::{self, Write};
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use maglev::rig::RigKind;
use maglev::rigs::registry::Presentation;
use maglev_bus::bus::TELEMETRY;
use maglev_bus::samples::{proc_state, Telemetry, TELEMETRY_LATENCY};
use maglev_bus::{BusNode, Rx, StackName, Wake};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph, Row, Table};
use ratatui::Frame;
use serde_json::{json, Map, Value};

/// The children of a stack, in the order of [`Telemetry::procs`].
pub const PROC_NAMES: [&str; 3] = ["plant-proc", "sensor-proc", "control-proc"];

/// A monitor that has received nothing for this long gives up (`--json`)
/// or says so (UI); also how long it waits for the stack to appear.
pub const NO_TELEMETRY_TIMEOUT: Duration = Duration::from_secs(5);

/// The charts show this much run time.
pub const HISTORY_WINDOW_S: f64 = 10.0;

/// At most this many samples are kept (100 Hz × 10 s, with room for a
/// lock-step stack that runs faster than real time).
pub const HISTORY_CAPACITY: usize = 4096;

/// The UI redraws this often (20 Hz).
pub const REFRESH: Duration = Duration::from_millis(50);

/// The setpoint step of [`ControlKey::SetpointUp`]/[`ControlKey::SetpointDown`], m.
pub const SETPOINT_STEP_M: f64 = 0.1e-3;

/// The force step of [`ControlKey::ForceUp`]/[`ControlKey::ForceDown`], N.
pub const FORCE_STEP_N: f64 = 0.5;

/// Unread samples the monitor's subscriber keeps (of the topic's 64).
const SUBSCRIBER_BUFFER: usize = 16;

/// Node names of read-only clients (monitors, bridges) start with this; a
/// stack of such nodes only is no stack.
const NODE_PREFIX: &str = "monitor-";

/// A command key of `supervisor monitor --control`, handed to the caller's
/// callback, which sends the command and returns a message for the UI.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlKey {
    /// ↑: the gap reference +[`SETPOINT_STEP_M`].
    SetpointUp,
    /// ↓: the gap reference −[`SETPOINT_STEP_M`].
    SetpointDown,
    /// →: the external force +[`FORCE_STEP_N`].
    ForceUp,
    /// ←: the external force −[`FORCE_STEP_N`].
    ForceDown,
    /// 0: the external force back to 0 N.
    ForceZero,
}

/// What a key press asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Quit,
    Control(ControlKey),
}

/// What the stack is set to, as its newest telemetry shows it: the
/// reference (m) and the external force (N); NaN where the rig shows
/// none, or before the first sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setting {
    pub reference_m: f64,
    pub force_n: f64,
}

impl Setting {
    pub fn of(t: Option<&Telemetry>) -> Setting {
        let value = |name| {
            t.and_then(|t| presentation(t).map(|p| p.value(t.values(), name)))
                .unwrap_or(f64::NAN)
        };
        Setting {
            reference_m: value("reference_m"),
            force_n: value("force_n"),
        }
    }

    /// The `ctl` words of `key` from this setting (a force not shown
    /// counts from 0 N), or why there are none.
    pub fn words(&self, key: ControlKey) -> anyhow::Result<Vec<String>> {
        let setpoint = |step: f64| -> anyhow::Result<Vec<String>> {
            if !self.reference_m.is_finite() {
                anyhow::bail!("the stack shows no reference: this rig takes no setpoint");
            }
            Ok(vec![
                "setpoint".to_string(),
                format!("{}mm", (self.reference_m + step) * 1e3),
            ])
        };
        let force = if self.force_n.is_finite() {
            self.force_n
        } else {
            0.0
        };
        let force_words = |f: f64| vec!["force".to_string(), format!("{f}N")];
        Ok(match key {
            ControlKey::SetpointUp => setpoint(SETPOINT_STEP_M)?,
            ControlKey::SetpointDown => setpoint(-SETPOINT_STEP_M)?,
            ControlKey::ForceUp => force_words(force + FORCE_STEP_N),
            ControlKey::ForceDown => force_words(force - FORCE_STEP_N),
            ControlKey::ForceZero => force_words(0.0),
        })
    }
}

/// The callback of `--control`: sends the command of a key from the
/// stack's current setting, returns what to show.
pub type ControlFn<'a> = &'a mut dyn FnMut(ControlKey, Setting) -> anyhow::Result<String>;

/// The name of a [`proc_state`] value.
pub fn state_name(state: u32) -> &'static str {
    proc_state::NAMES
        .get(state as usize)
        .copied()
        .unwrap_or("unknown")
}

/// One telemetry sample as one line of JSON (no newline). Non-finite
/// values (a measurement that never arrived, in real time) are `null`.
pub fn json_line(t: &Telemetry) -> String {
    let procs: Vec<Value> = t
        .procs
        .iter()
        .zip(PROC_NAMES)
        .map(|(p, name)| {
            json!({
                "name": name,
                "pid": p.pid,
                "state": state_name(p.state),
                "restarts": p.restarts,
                "cpu_percent": f32_value(p.cpu_percent),
            })
        })
        .collect();
    let mut latency = Map::new();
    for (b, name) in t.latency.iter().zip(TELEMETRY_LATENCY) {
        latency.insert(
            name.to_string(),
            json!({
                "count": b.count,
                "p50_us": f32_value(b.p50_us),
                "p99_us": f32_value(b.p99_us),
                "max_us": f32_value(b.max_us),
                "misses": b.misses,
            }),
        );
    }
    let mut v = Map::new();
    v.insert("seq".into(), json!(t.seq));
    if let Some(p) = presentation(t) {
        v.insert("rig".into(), json!(p.kind.as_str()));
        v.extend(maglev_stack::run::values_json(
            p.columns,
            p.flags,
            t.values(),
        ));
    }
    v.insert("run_state".into(), json!(state_name(t.run_state)));
    v.insert("procs".into(), Value::Array(procs));
    v.insert("latency".into(), Value::Object(latency));
    v.insert("events".into(), json!(t.events));
    v.insert("last_event".into(), json!(t.event()));
    Value::Object(v).to_string()
}

/// How the rig of `t` names and draws its values (`None`: a kind this
/// monitor does not know).
pub fn presentation(t: &Telemetry) -> Option<Presentation> {
    RigKind::from_code(t.kind).map(Presentation::for_kind)
}

/// The stack is not there, or went silent: [`maglev_stack::Exit::NoStack`].
fn no_telemetry(name: &str) -> anyhow::Error {
    maglev_stack::Exit::NoStack.error(format!(
        "no telemetry from stack {name}: is `supervisor run --name {name}` running?"
    ))
}

/// True when a node of `stack` other than a monitor is alive. Only reads:
/// it creates nothing when the stack does not exist.
pub(crate) fn stack_alive(stack: &StackName) -> bool {
    if !stack.root_path().is_dir() {
        return false;
    }
    let Ok(cfg) = stack.iceoryx2_config() else {
        return false;
    };
    let mut alive = false;
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Alive(view) = state {
            let is_monitor = view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().to_string().starts_with(NODE_PREFIX));
            if !is_monitor {
                alive = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    alive
}

/// A monitor's attachment to a stack.
pub(crate) struct Attached {
    pub(crate) rx: Rx<Telemetry>,
    pub(crate) stack: StackName,
    _node: BusNode,
}

/// Where a monitor's samples come from: the stack's shared memory
/// ([`Attached`]) or a bridge across the network
/// ([`crate::remote::RemoteTelemetry`]).
pub trait Source {
    /// Waits up to `timeout` for a sample.
    fn wait(&mut self, timeout: Duration) -> anyhow::Result<Wake>;
    /// Hands every sample that has arrived to `f`, oldest first; returns
    /// how many.
    fn drain(&mut self, f: &mut dyn FnMut(&Telemetry)) -> anyhow::Result<usize>;
}

impl Source for Attached {
    fn wait(&mut self, timeout: Duration) -> anyhow::Result<Wake> {
        Ok(self.rx.wait(timeout)?)
    }
    fn drain(&mut self, f: &mut dyn FnMut(&Telemetry)) -> anyhow::Result<usize> {
        Ok(self.rx.drain(f)?)
    }
}

/// Waits until `name` runs (so that a monitor never creates a stack's
/// files for a stack that is not there, nor blocks its start), then
/// attaches as node `monitor-<pid>`. `None`: shutdown was requested while
/// waiting.
fn attach(name: &str, deadline: Instant) -> anyhow::Result<Option<Attached>> {
    attach_as(name, &std::process::id().to_string(), deadline)
}

/// [`attach`] as node `monitor-<role>`: another read-only client.
pub(crate) fn attach_as(
    name: &str,
    role: &str,
    deadline: Instant,
) -> anyhow::Result<Option<Attached>> {
    let stack = StackName::new(name)?;
    // Another user's stack: refused at once, with the path that refused.
    while !(maglev_bus::stack::accessible(&stack)? && stack_alive(&stack)) {
        if maglev_bus::signals::poll_shutdown() {
            return Ok(None);
        }
        if Instant::now() >= deadline {
            return Err(no_telemetry(name));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let node = BusNode::new(&stack, &format!("{NODE_PREFIX}{role}"))
        .with_context(|| format!("attaching to stack {name}"))?;
    let rx = node
        .subscriber(TELEMETRY, SUBSCRIBER_BUFFER)
        .with_context(|| format!("subscribing to the telemetry of stack {name}"))?;
    Ok(Some(Attached {
        rx,
        stack,
        _node: node,
    }))
}

/// When `monitor --json` stops of itself: after `duration`, or once it
/// has written `count` samples, whichever comes first.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JsonStop {
    pub duration: Option<Duration>,
    pub count: Option<u64>,
}

/// `supervisor monitor --json`: prints one [`json_line`] per sample to
/// stdout until SIGTERM/SIGINT, `stop`, or stdout closes (all exit 0).
/// Fails when no telemetry arrived for [`NO_TELEMETRY_TIMEOUT`].
pub fn run_json(name: &str, stop: JsonStop) -> anyhow::Result<()> {
    maglev_bus::install_shutdown_handler()?;
    let start = Instant::now();
    let Some(mut mon) = attach(name, start + NO_TELEMETRY_TIMEOUT)? else {
        return Ok(());
    };
    json_lines(&mut mon, name, start, stop, &mut |t, out| {
        writeln!(out, "{}", json_line(t))
    })
}

/// Writes `line(sample)` to stdout for every sample of `source` until
/// SIGTERM/SIGINT, `stop` (its duration counted from `start`), or stdout
/// closes (all Ok); fails when no sample came for [`NO_TELEMETRY_TIMEOUT`].
pub fn json_lines(
    source: &mut dyn Source,
    name: &str,
    start: Instant,
    stop: JsonStop,
    line: &mut dyn FnMut(&Telemetry, &mut io::StdoutLock<'_>) -> io::Result<()>,
) -> anyhow::Result<()> {
    let end = stop.duration.map(|d| start + d);
    let mut left = stop.count.unwrap_or(u64::MAX);
    let stdout = io::stdout();
    let mut out = stdout.lock();
    let mut last_sample = start;
    loop {
        if maglev_bus::shutdown_requested() {
            return Ok(());
        }
        let now = Instant::now();
        let mut timeout = Duration::from_millis(100);
        if let Some(end) = end {
            if now >= end {
                return Ok(());
            }
            timeout = timeout.min(end - now);
        }
        if now.duration_since(last_sample) >= NO_TELEMETRY_TIMEOUT {
            return Err(no_telemetry(name));
        }
        match source.wait(timeout)? {
            Wake::Interrupted => return Ok(()),
            Wake::TimedOut if maglev_bus::signals::poll_shutdown() => return Ok(()),
            Wake::TimedOut | Wake::Notified => {}
        }
        let mut failed: Option<io::Error> = None;
        let n = source.drain(&mut |t| {
            if failed.is_none() && left > 0 {
                let written = line(t, &mut out).and_then(|()| out.flush());
                failed = written.err();
                left -= 1;
            }
        })?;
        if n > 0 {
            last_sample = Instant::now();
        }
        match failed {
            // The reader went away (`| head`): nothing left to do.
            Some(e) if e.kind() == io::ErrorKind::BrokenPipe => return Ok(()),
            Some(e) => return Err(e).context("writing to stdout"),
            None if left == 0 => return Ok(()),
            None => {}
        }
    }
}

/// The last [`HISTORY_WINDOW_S`] of run time, at most `capacity` samples.
#[derive(Debug, Clone)]
pub struct History {
    window_s: f64,
    capacity: usize,
    samples: VecDeque<Telemetry>,
}

impl History {
    pub fn new(window_s: f64, capacity: usize) -> History {
        History {
            window_s,
            capacity: capacity.max(1),
            samples: VecDeque::with_capacity(capacity.max(1)),
        }
    }

    /// Appends `t`, dropping what fell out of the window or the capacity.
    /// A sample older than the newest one means a new run: starts over.
    pub fn push(&mut self, t: Telemetry) {
        if self.latest().is_some_and(|last| t.t_s() < last.t_s()) {
            self.samples.clear();
        }
        self.samples.push_back(t);
        while self.samples.len() > self.capacity {
            self.samples.pop_front();
        }
        let oldest = t.t_s() - self.window_s;
        while self.samples.front().is_some_and(|s| s.t_s() < oldest) {
            self.samples.pop_front();
        }
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn latest(&self) -> Option<&Telemetry> {
        self.samples.back()
    }

    pub fn iter(&self) -> impl Iterator<Item = &Telemetry> {
        self.samples.iter()
    }

    /// `(t_s, value(sample))` of every sample, oldest first, without the
    /// non-finite values.
    pub fn series(&self, value: impl Fn(&Telemetry) -> f64) -> Vec<(f64, f64)> {
        self.samples
            .iter()
            .map(|s| (s.t_s(), value(s)))
            .filter(|(t, v)| t.is_finite() && v.is_finite())
            .collect()
    }

    /// The time axis: the window ending at the newest sample (from 0 until
    /// the run is a window long).
    pub fn time_bounds(&self) -> [f64; 2] {
        let end = self
            .latest()
            .map_or(0.0, |t| t.t_s())
            .max(self.window_s)
            .max(0.0);
        [end - self.window_s, end]
    }
}

/// The value axis over `series`: their range with 5 % margin, never empty.
pub fn value_bounds(series: &[&[(f64, f64)]]) -> [f64; 2] {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, v) in series.iter().flat_map(|s| s.iter()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return [0.0, 1.0];
    }
    let span = hi - lo;
    let margin = if span > 1e-9 {
        span * 0.05
    } else {
        (hi.abs() * 0.01).max(1e-3)
    };
    [lo - margin, hi + margin]
}

/// Three axis labels (low, middle, high) with as many decimals as the span needs.
pub fn axis_labels(bounds: [f64; 2]) -> [String; 3] {
    let span = (bounds[1] - bounds[0]).abs();
    let decimals = if span > 0.0 {
        (2.0 - span.log10().floor()).clamp(0.0, 5.0) as usize
    } else {
        2
    };
    let mid = 0.5 * (bounds[0] + bounds[1]);
    [bounds[0], mid, bounds[1]].map(|v| format!("{v:.decimals$}"))
}

/// `v` with `decimals`, or "-" when it is not finite.
fn fmt_value(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "-".to_string()
    }
}

/// The process table: name, pid, state, restarts, CPU %.
pub fn proc_rows(t: &Telemetry) -> Vec<[String; 5]> {
    t.procs
        .iter()
        .zip(PROC_NAMES)
        .map(|(p, name)| {
            [
                name.to_string(),
                if p.pid == 0 {
                    "-".to_string()
                } else {
                    p.pid.to_string()
                },
                state_name(p.state).to_string(),
                p.restarts.to_string(),
                fmt_value(f64::from(p.cpu_percent), 1),
            ]
        })
        .collect()
}

/// The latency summary: name, count, p50, p99, max (µs), misses.
pub fn latency_rows(t: &Telemetry) -> Vec<[String; 6]> {
    t.latency
        .iter()
        .zip(TELEMETRY_LATENCY)
        .map(|(b, name)| {
            let us = |v: f32| {
                if b.count == 0 {
                    "-".to_string()
                } else {
                    fmt_value(f64::from(v), 1)
                }
            };
            [
                name.to_string(),
                b.count.to_string(),
                us(b.p50_us),
                us(b.p99_us),
                us(b.max_us),
                b.misses.to_string(),
            ]
        })
        .collect()
}

/// The header: stack name, run time, amplifier and run state, and how
/// long ago the last sample arrived when that is unusually long.
pub fn header_line(name: &str, latest: Option<&Telemetry>, age: Option<Duration>) -> Line<'static> {
    let bold = Style::default().add_modifier(Modifier::BOLD);
    let mut spans = vec![
        Span::raw("maglev monitor  stack "),
        Span::styled(name.to_string(), bold),
    ];
    match latest {
        None => spans.push(Span::styled(
            "  waiting for telemetry…",
            Style::default().fg(Color::Yellow),
        )),
        Some(t) => {
            spans.push(Span::raw(format!("  run {:.2} s", t.t_s())));
            let p = presentation(t);
            if let Some(flag) = p.and_then(|p| p.safe_flag.map(|f| p.value(t.values(), f))) {
                spans.push(Span::raw("  amplifier "));
                if flag != 0.0 {
                    spans.push(Span::styled("SAFE (off)", bold.fg(Color::Red)));
                } else {
                    spans.push(Span::styled("active", Style::default().fg(Color::Green)));
                }
            }
            if let Some(p) = p {
                spans.push(Span::raw(format!("  {}", p.kind.as_str())));
            }
            let run = state_name(t.run_state);
            let run = if t.run_state == proc_state::EXITED {
                "stopping"
            } else {
                run
            };
            spans.push(Span::raw(format!("  {run}")));
        }
    }
    if let Some(age) = age.filter(|a| *a >= Duration::from_secs(1)) {
        spans.push(Span::styled(
            format!("  no telemetry for {:.1} s", age.as_secs_f64()),
            bold.fg(Color::Red),
        ));
    }
    Line::from(spans)
}

/// The footer: the keys, then the last control message (if any).
pub fn footer_lines(control: bool, message: Option<&Message>) -> [Line<'static>; 2] {
    let keys = if control {
        "q quit   ↑/↓ setpoint ±0.1 mm   ←/→ force ∓/± 0.5 N   0 force zero".to_string()
    } else {
        "q quit   read-only (start with --control to send setpoint and force)".to_string()
    };
    let msg = match message {
        None => Line::from(""),
        Some(m) if m.error => Line::from(Span::styled(
            m.text.clone(),
            Style::default().fg(Color::Red),
        )),
        Some(m) => Line::from(m.text.clone()),
    };
    [
        Line::from(Span::styled(keys, Style::default().fg(Color::Cyan))),
        msg,
    ]
}

/// What a key press means; `None` for keys the monitor ignores.
pub fn key_action(key: &KeyEvent) -> Option<Action> {
    if key.kind != KeyEventKind::Press {
        return None;
    }
    let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
    match key.code {
        KeyCode::Char('c') if ctrl => Some(Action::Quit),
        KeyCode::Char('q') | KeyCode::Char('Q') | KeyCode::Esc => Some(Action::Quit),
        KeyCode::Up => Some(Action::Control(ControlKey::SetpointUp)),
        KeyCode::Down => Some(Action::Control(ControlKey::SetpointDown)),
        KeyCode::Right => Some(Action::Control(ControlKey::ForceUp)),
        KeyCode::Left => Some(Action::Control(ControlKey::ForceDown)),
        KeyCode::Char('0') => Some(Action::Control(ControlKey::ForceZero)),
        _ => None,
    }
}

/// A line for the footer from the control callback.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    pub text: String,
    pub error: bool,
}

/// The UI's state: everything [`App::render`] draws.
pub struct App {
    name: String,
    history: History,
    last_sample: Option<Instant>,
    started: Instant,
    control: bool,
    message: Option<Message>,
}

impl App {
    pub fn new(name: &str, control: bool, now: Instant) -> App {
        App {
            name: name.to_string(),
            history: History::new(HISTORY_WINDOW_S, HISTORY_CAPACITY),
            last_sample: None,
            started: now,
            control,
            message: None,
        }
    }

    pub fn push(&mut self, t: Telemetry, now: Instant) {
        self.history.push(t);
        self.last_sample = Some(now);
    }

    pub fn history(&self) -> &History {
        &self.history
    }

    pub fn message(&self) -> Option<&Message> {
        self.message.as_ref()
    }

    /// Handles a key; true when the monitor should quit. Control keys go
    /// to `control` (when there is one) and its answer becomes the message.
    pub fn handle_key<'f>(
        &mut self,
        key: &KeyEvent,
        control: Option<&mut (dyn FnMut(ControlKey, Setting) -> anyhow::Result<String> + 'f)>,
    ) -> bool {
        match key_action(key) {
            Some(Action::Quit) => true,
            Some(Action::Control(k)) => {
                if let Some(send) = control {
                    let setting = Setting::of(self.history.latest());
                    self.message = Some(match send(k, setting) {
                        Ok(text) => Message { text, error: false },
                        Err(e) => Message {
                            text: format!("{k:?}: {e:#}"),
                            error: true,
                        },
                    });
                }
                false
            }
            None => false,
        }
    }

    /// How long ago the last sample arrived (since the start before the first).
    fn age(&self, now: Instant) -> Duration {
        now.saturating_duration_since(self.last_sample.unwrap_or(self.started))
    }

    /// Draws the whole screen.
    pub fn render(&self, frame: &mut Frame, now: Instant) {
        let [header, gap, row2, tables, last_event, footer] = Layout::vertical([
            Constraint::Length(1),
            Constraint::Fill(3),
            Constraint::Fill(2),
            Constraint::Length(8),
            Constraint::Length(1),
            Constraint::Length(2),
        ])
        .areas(frame.area());
        let latest = self.history.latest();
        frame.render_widget(
            Paragraph::new(header_line(&self.name, latest, Some(self.age(now)))),
            header,
        );

        let [second, third] =
            Layout::horizontal([Constraint::Fill(1), Constraint::Fill(1)]).areas(row2);
        // The history holds one run (it starts over when time goes back),
        // so the newest sample's rig names the columns of all of them.
        let shown = latest.and_then(presentation);
        let charts = shown.map_or(&[][..], |p| p.charts);
        for (area, chart_spec) in [gap, second, third].into_iter().zip(charts) {
            let traces: Vec<Trace> = chart_spec
                .traces
                .iter()
                .zip(TRACE_COLORS.iter().cycle())
                .map(|((column, label), color)| {
                    let (scale, i) = (chart_spec.scale, shown.and_then(|p| p.column(column)));
                    Trace::new(
                        &self.history,
                        label,
                        chart_spec.unit,
                        chart_spec.decimals,
                        *color,
                        move |t| {
                            i.and_then(|i| t.values().get(i).copied())
                                .unwrap_or(f64::NAN)
                                * scale
                        },
                    )
                })
                .collect();
            frame.render_widget(chart(&traces, self.history.time_bounds()), area);
        }

        let [procs, latency] =
            Layout::horizontal([Constraint::Length(49), Constraint::Fill(1)]).areas(tables);
        let empty = Telemetry::default();
        let t = latest.unwrap_or(&empty);
        let bold = Style::default().add_modifier(Modifier::BOLD);
        let rows = proc_rows(t).into_iter().map(Row::new);
        frame.render_widget(
            Table::new(
                rows,
                [
                    Constraint::Length(13),
                    Constraint::Length(7),
                    Constraint::Length(10),
                    Constraint::Length(8),
                    Constraint::Length(5),
                ],
            )
            .header(Row::new(["process", "pid", "state", "restarts", "CPU %"]).style(bold))
            .block(Block::bordered().title(" processes ")),
            procs,
        );
        let rows = latency_rows(t).into_iter().map(Row::new);
        frame.render_widget(
            Table::new(
                rows,
                [
                    Constraint::Length(25),
                    Constraint::Length(9),
                    Constraint::Length(7),
                    Constraint::Length(7),
                    Constraint::Length(8),
                    Constraint::Length(6),
                ],
            )
            .header(
                Row::new(["latency", "count", "p50 µs", "p99 µs", "max µs", "misses"]).style(bold),
            )
            .block(Block::bordered().title(" latency ")),
            latency,
        );

        if let Some(e) = t.event() {
            frame.render_widget(
                Paragraph::new(format!("events {}, the newest: {e}", t.events)),
                last_event,
            );
        }
        let [keys, msg] = footer_lines(self.control, self.message.as_ref());
        let [k, m] = Layout::vertical([Constraint::Length(1), Constraint::Length(1)]).areas(footer);
        frame.render_widget(Paragraph::new(keys), k);
        frame.render_widget(Paragraph::new(msg), m);
    }
}

/// The colours of a chart's traces, in order.
const TRACE_COLORS: [Color; 4] = [Color::Cyan, Color::Yellow, Color::Green, Color::Magenta];

/// One line of a chart: its points and its newest value.
pub struct Trace {
    pub label: &'static str,
    pub unit: &'static str,
    pub decimals: usize,
    pub color: Color,
    pub data: Vec<(f64, f64)>,
    /// The newest sample's value (NaN when there is none or it is missing).
    pub latest: f64,
}

impl Trace {
    pub fn new(
        history: &History,
        label: &'static str,
        unit: &'static str,
        decimals: usize,
        color: Color,
        value: impl Fn(&Telemetry) -> f64,
    ) -> Trace {
        Trace {
            label,
            unit,
            decimals,
            color,
            latest: history.latest().map_or(f64::NAN, &value),
            data: history.series(value),
        }
    }
}

/// A chart's title, which is also its legend: each trace's name and newest
/// value in the trace's colour.
pub fn chart_title(traces: &[Trace]) -> Line<'static> {
    let mut spans = vec![Span::raw(" ")];
    for tr in traces {
        spans.push(Span::styled(
            format!(
                "{} {} {} ",
                tr.label,
                fmt_value(tr.latest, tr.decimals),
                tr.unit
            ),
            Style::default().fg(tr.color).add_modifier(Modifier::BOLD),
        ));
        spans.push(Span::raw(" "));
    }
    Line::from(spans)
}

/// A line chart of `traces` over the time axis `x`.
fn chart(traces: &[Trace], x: [f64; 2]) -> Chart<'_> {
    let all: Vec<&[(f64, f64)]> = traces.iter().map(|tr| tr.data.as_slice()).collect();
    let y = value_bounds(&all);
    let datasets = traces
        .iter()
        .map(|tr| {
            Dataset::default()
                .name(tr.label)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(tr.color))
                .data(&tr.data)
        })
        .collect();
    Chart::new(datasets)
        .block(Block::bordered().title(chart_title(traces)))
        .x_axis(
            Axis::default()
                .title("t (s)")
                .bounds(x)
                .labels(axis_labels(x).map(Line::from))
                .style(Style::default().fg(Color::Gray)),
        )
        .y_axis(
            Axis::default()
                .bounds(y)
                .labels(axis_labels(y).map(Line::from))
                .style(Style::default().fg(Color::Gray)),
        )
        // The title is the legend.
        .legend_position(None)
}

/// Raw mode and the alternate screen for as long as it lives; restored on
/// every way out (return, error, panic through ratatui's hook).
struct TerminalGuard {
    terminal: ratatui::DefaultTerminal,
}

impl TerminalGuard {
    fn new() -> anyhow::Result<TerminalGuard> {
        match ratatui::try_init() {
            Ok(terminal) => Ok(TerminalGuard { terminal }),
            Err(e) => {
                let _ = ratatui::try_restore();
                Err(e).context("cannot set up the terminal (use --json when not on a terminal)")
            }
        }
    }
}

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        let _ = ratatui::try_restore();
    }
}

/// `supervisor monitor`: the terminal UI, redrawn at 20 Hz, until q,
/// Ctrl-C or SIGTERM/SIGINT. With `control`, the arrow keys and 0 call it
/// and show its answer; without, they do nothing. The stack is left as it
/// was: the monitor only reads. Fails when the stack does not appear
/// within [`NO_TELEMETRY_TIMEOUT`] (before touching the terminal); once
/// attached, a silent stack is shown as such, not an error.
pub fn run_tui(name: &str, control: Option<ControlFn<'_>>) -> anyhow::Result<()> {
    maglev_bus::install_shutdown_handler()?;
    let start = Instant::now();
    // Attach before taking over the terminal, so that an error reads plainly.
    let Some(mut mon) = attach(name, start + NO_TELEMETRY_TIMEOUT)? else {
        return Ok(());
    };
    tui(&mut mon, name, start, control)
}

/// The terminal UI on the samples of `source` until `q`, Esc, Ctrl-C or
/// SIGTERM.
pub fn tui(
    source: &mut dyn Source,
    name: &str,
    start: Instant,
    mut control: Option<ControlFn<'_>>,
) -> anyhow::Result<()> {
    let mut guard = TerminalGuard::new()?;
    let mut app = App::new(name, control.is_some(), start);
    loop {
        // Also asks iceoryx2, whose handler may have replaced ours.
        if maglev_bus::signals::poll_shutdown() {
            return Ok(());
        }
        let now = Instant::now();
        source.drain(&mut |t| app.push(*t, now))?;
        guard
            .terminal
            .draw(|frame| app.render(frame, now))
            .context("drawing the monitor")?;
        let next = now + REFRESH;
        loop {
            let left = next.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            let ready = match event::poll(left) {
                Ok(ready) => ready,
                // A signal: the outer loop checks for shutdown.
                Err(e) if e.kind() == io::ErrorKind::Interrupted => break,
                Err(e) => return Err(e).context("reading the keyboard"),
            };
            if !ready {
                break;
            }
            match event::read() {
                Ok(Event::Key(key)) => {
                    if app.handle_key(&key, control.as_deref_mut()) {
                        return Ok(());
                    }
                }
                // Resizes and the rest: the next frame draws the new size.
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => break,
                Err(e) => return Err(e).context("reading the keyboard"),
            }
            if maglev_bus::shutdown_requested() {
                return Ok(());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::registry::DefaultRig;
    use maglev::rigs::{RigRecording, RigSamples};
    use maglev_bus::samples::{LatencyBrief, ProcInfo};
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    /// Column `name` of the default rig's telemetry.
    fn idx(name: &str) -> usize {
        Presentation::of::<DefaultRig>().column(name).unwrap()
    }

    fn set(t: &mut Telemetry, name: &str, v: f64) {
        t.values[idx(name)] = v;
    }

    fn get(t: &Telemetry, name: &str) -> f64 {
        t.values[idx(name)]
    }

    fn sample(t_s: f64) -> Telemetry {
        let mut t = Telemetry {
            seq: (t_s * 100.0) as u64,
            kind: DefaultRig::KIND.code(),
            len: DefaultRig::COLUMNS.len() as u32,
            run_state: proc_state::RUNNING,
            ..Telemetry::default()
        };
        for (name, v) in [
            ("t_s", t_s),
            ("gap_m", 6.01e-3),
            ("velocity_m_s", -0.002),
            ("current_a", 3.25),
            ("voltage_v", 60.0),
            ("reference_m", 6.0e-3),
            ("force_n", 0.5),
            ("gap_meas_m", 6.02e-3),
            ("velocity_meas_m_s", -0.001),
            ("current_meas_a", 3.2),
            ("command_v", 17.5),
            ("amp_mean_v", 17.0),
            ("amp_safe", 0.0),
        ] {
            set(&mut t, name, v);
        }
        t.procs = [
            ProcInfo {
                pid: 101,
                state: proc_state::RUNNING,
                restarts: 0,
                cpu_percent: 12.3,
            },
            ProcInfo {
                pid: 102,
                state: proc_state::RESTARTING,
                restarts: 2,
                cpu_percent: 4.5,
            },
            ProcInfo {
                pid: 103,
                state: proc_state::EXITED,
                restarts: 1,
                cpu_percent: 0.0,
            },
        ];
        for (i, b) in t.latency.iter_mut().enumerate() {
            *b = LatencyBrief {
                count: 1000 * (i as u64 + 1),
                misses: i as u64,
                p50_us: 10.5 + i as f32,
                p99_us: 40.25 + i as f32,
                max_us: 900.0 + i as f32,
                _pad: 0,
            };
        }
        t
    }

    #[test]
    fn json_line_round_trips_every_field() {
        let t = sample(1.25);
        let line = json_line(&t);
        assert!(!line.contains('\n'));
        let v: Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["seq"], 125);
        assert_eq!(v["t_s"], 1.25);
        assert_eq!(v["gap_m"], 6.01e-3);
        assert_eq!(v["reference_m"], 6.0e-3);
        assert_eq!(v["velocity_m_s"], -0.002);
        assert_eq!(v["current_a"], 3.25);
        assert_eq!(v["voltage_v"], 60.0);
        assert_eq!(v["force_n"], 0.5);
        assert_eq!(v["gap_meas_m"], 6.02e-3);
        assert_eq!(v["velocity_meas_m_s"], -0.001);
        assert_eq!(v["current_meas_a"], 3.2);
        assert_eq!(v["command_v"], 17.5);
        assert_eq!(v["amp_mean_v"], 17.0);
        assert_eq!(v["amp_safe"], false);
        assert_eq!(v["run_state"], "running");
        let procs = v["procs"].as_array().unwrap();
        assert_eq!(procs.len(), 3);
        let names: Vec<&str> = procs.iter().map(|p| p["name"].as_str().unwrap()).collect();
        assert_eq!(names, PROC_NAMES);
        assert_eq!(procs[0]["pid"], 101);
        assert_eq!(procs[0]["cpu_percent"], 12.3);
        assert_eq!(procs[1]["state"], "restarting");
        assert_eq!(procs[1]["restarts"], 2);
        assert_eq!(procs[2]["state"], "exited");
        let lat = v["latency"].as_object().unwrap();
        assert_eq!(lat.len(), 5);
        for (i, name) in TELEMETRY_LATENCY.iter().enumerate() {
            let b = &lat[*name];
            assert_eq!(b["count"], 1000 * (i as u64 + 1));
            assert_eq!(b["misses"], i as u64);
            assert_eq!(b["p50_us"], 10.5 + i as f64);
            assert_eq!(b["p99_us"], 40.25 + i as f64);
            assert_eq!(b["max_us"], 900.0 + i as f64);
        }
    }

    #[test]
    fn json_line_writes_missing_values_as_null() {
        let mut t = sample(0.5);
        set(&mut t, "gap_meas_m", f64::NAN);
        set(&mut t, "command_v", f64::NAN);
        set(&mut t, "amp_safe", 1.0);
        t.procs[0].state = 7;
        t.latency[0].p99_us = f32::NAN;
        let v: Value = serde_json::from_str(&json_line(&t)).unwrap();
        assert!(v["gap_meas_m"].is_null());
        assert!(v["command_v"].is_null());
        assert_eq!(v["amp_safe"], true);
        assert_eq!(v["procs"][0]["state"], "unknown");
        assert!(v["latency"]["loops.plant.wakeup"]["p99_us"].is_null());
    }

    #[test]
    fn history_keeps_the_window_and_the_capacity() {
        let mut h = History::new(10.0, 100);
        assert!(h.is_empty());
        assert_eq!(h.time_bounds(), [0.0, 10.0]);
        for i in 0..50 {
            h.push(sample(f64::from(i) * 0.5)); // 0 … 24.5 s
        }
        // The last 10 s: 14.5 … 24.5.
        assert_eq!(h.len(), 21);
        assert_eq!(h.iter().next().unwrap().t_s(), 14.5);
        assert_eq!(h.latest().unwrap().t_s(), 24.5);
        assert_eq!(h.time_bounds(), [14.5, 24.5]);

        let mut h = History::new(10.0, 8);
        for i in 0..20 {
            h.push(sample(f64::from(i) * 0.01));
        }
        assert_eq!(h.len(), 8);
        assert_eq!(h.iter().next().unwrap().t_s(), 0.12);

        // A new run (time goes back) starts over.
        h.push(sample(0.0));
        assert_eq!(h.len(), 1);
    }

    #[test]
    fn history_series_skips_missing_values() {
        let mut h = History::new(10.0, 100);
        h.push(sample(0.0));
        let mut t = sample(0.01);
        set(&mut t, "gap_m", f64::NAN);
        h.push(t);
        h.push(sample(0.02));
        let s = h.series(|t| get(t, "gap_m") * 1e3);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0], (0.0, 6.01));
        assert_eq!(s[1].0, 0.02);
    }

    #[test]
    fn value_bounds_pad_and_never_collapse() {
        assert_eq!(value_bounds(&[]), [0.0, 1.0]);
        let a = [(0.0, 1.0), (1.0, 3.0)];
        let b = [(0.0, 2.0), (1.0, f64::NAN)];
        let [lo, hi] = value_bounds(&[&a, &b]);
        assert!((lo - 0.9).abs() < 1e-12 && (hi - 3.1).abs() < 1e-12);
        let flat = [(0.0, 6.0), (1.0, 6.0)];
        let [lo, hi] = value_bounds(&[&flat]);
        assert!(lo < 6.0 && hi > 6.0);
        assert_eq!(axis_labels([5.9, 6.1]), ["5.900", "6.000", "6.100"]);
        assert_eq!(axis_labels([0.0, 100.0]), ["0", "50", "100"]);
    }

    #[test]
    fn tables_format_procs_and_latency() {
        let t = sample(1.0);
        let rows = proc_rows(&t);
        assert_eq!(
            rows[0],
            ["plant-proc", "101", "running", "0", "12.3"].map(String::from)
        );
        assert_eq!(
            rows[1],
            ["sensor-proc", "102", "restarting", "2", "4.5"].map(String::from)
        );
        assert_eq!(rows[2][0], "control-proc");
        assert_eq!(rows[2][2], "exited");
        let empty = proc_rows(&Telemetry::default());
        assert_eq!(empty[0][1], "-");

        let rows = latency_rows(&t);
        assert_eq!(rows.len(), 5);
        assert_eq!(
            rows[0],
            ["loops.plant.wakeup", "1000", "10.5", "40.2", "900.0", "0"].map(String::from)
        );
        assert_eq!(rows[4][0], "hops.sensor_to_actuator");
        let none = latency_rows(&Telemetry::default());
        assert_eq!(none[0][2], "-");
    }

    #[test]
    fn header_footer_and_titles_say_what_matters() {
        let mut t = sample(12.345);
        let h = header_line("rig7", Some(&t), Some(Duration::from_millis(10))).to_string();
        assert!(
            h.contains("rig7") && h.contains("run 12.35 s") && h.contains("active"),
            "{h}"
        );
        assert!(!h.contains("no telemetry"));
        set(&mut t, "amp_safe", 1.0);
        t.run_state = proc_state::EXITED;
        let h = header_line("rig7", Some(&t), Some(Duration::from_secs(3))).to_string();
        assert!(h.contains("SAFE") && h.contains("stopping"), "{h}");
        assert!(h.contains("no telemetry for 3.0 s"), "{h}");
        let h = header_line("rig7", None, None).to_string();
        assert!(h.contains("waiting for telemetry"), "{h}");

        let [keys, msg] = footer_lines(false, None);
        assert!(keys.to_string().contains("read-only"));
        assert!(msg.to_string().is_empty());
        let m = Message {
            text: "setpoint 6.1 mm".into(),
            error: false,
        };
        let [keys, msg] = footer_lines(true, Some(&m));
        let keys = keys.to_string();
        assert!(
            keys.contains("q quit") && keys.contains("setpoint") && !keys.contains("read-only")
        );
        assert_eq!(msg.to_string(), "setpoint 6.1 mm");

        let mut h = History::new(10.0, 10);
        let empty = Trace::new(&h, "gap", "mm", 3, Color::Cyan, |t| get(t, "gap_m") * 1e3);
        assert_eq!(chart_title(&[empty]).to_string(), " gap - mm  ");
        h.push(sample(0.0));
        let traces = [
            Trace::new(&h, "gap", "mm", 3, Color::Cyan, |t| get(t, "gap_m") * 1e3),
            Trace::new(&h, "current", "A", 2, Color::Green, |t| get(t, "current_a")),
        ];
        assert_eq!(traces[0].data, [(0.0, 6.01)]);
        assert_eq!(
            chart_title(&traces).to_string(),
            " gap 6.010 mm  current 3.25 A  "
        );
    }

    fn key(code: KeyCode) -> KeyEvent {
        KeyEvent::new(code, KeyModifiers::NONE)
    }

    #[test]
    fn keys_map_to_actions() {
        assert_eq!(key_action(&key(KeyCode::Char('q'))), Some(Action::Quit));
        assert_eq!(
            key_action(&KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)),
            Some(Action::Quit)
        );
        assert_eq!(key_action(&key(KeyCode::Char('c'))), None);
        assert_eq!(
            key_action(&key(KeyCode::Up)),
            Some(Action::Control(ControlKey::SetpointUp))
        );
        assert_eq!(
            key_action(&key(KeyCode::Down)),
            Some(Action::Control(ControlKey::SetpointDown))
        );
        assert_eq!(
            key_action(&key(KeyCode::Left)),
            Some(Action::Control(ControlKey::ForceDown))
        );
        assert_eq!(
            key_action(&key(KeyCode::Right)),
            Some(Action::Control(ControlKey::ForceUp))
        );
        assert_eq!(
            key_action(&key(KeyCode::Char('0'))),
            Some(Action::Control(ControlKey::ForceZero))
        );
    }

    #[test]
    fn control_keys_call_the_callback_and_show_its_answer() {
        let now = Instant::now();
        let mut app = App::new("s", true, now);
        let mut sent = vec![];
        let mut send = |k: ControlKey, _: Setting| -> anyhow::Result<String> {
            sent.push(k);
            if k == ControlKey::ForceZero {
                anyhow::bail!("not connected")
            }
            Ok(format!("sent {k:?}"))
        };
        assert!(!app.handle_key(&key(KeyCode::Up), Some(&mut send)));
        assert_eq!(app.message().unwrap().text, "sent SetpointUp");
        assert!(!app.handle_key(&key(KeyCode::Char('0')), Some(&mut send)));
        let m = app.message().unwrap();
        assert!(m.error && m.text.contains("not connected"), "{m:?}");
        assert!(app.handle_key(&key(KeyCode::Char('q')), Some(&mut send)));
        assert_eq!(sent, [ControlKey::SetpointUp, ControlKey::ForceZero]);

        // Read-only: the keys do nothing.
        let mut app = App::new("s", false, now);
        assert!(!app.handle_key(&key(KeyCode::Up), None));
        assert!(app.message().is_none());
    }

    #[test]
    fn control_keys_step_from_what_the_stack_is_set_to() {
        let now = Instant::now();
        let mut app = App::new("s", true, now);
        let mut got = vec![];
        let mut send = |k: ControlKey, s: Setting| -> anyhow::Result<String> {
            let words = s.words(k)?;
            got.push(words.join(" "));
            Ok(String::new())
        };
        // Before any telemetry: no reference to step from; force from 0 N.
        app.handle_key(&key(KeyCode::Up), Some(&mut send));
        let m = app.message().unwrap();
        assert!(m.error && m.text.contains("no reference"), "{m:?}");
        app.handle_key(&key(KeyCode::Right), Some(&mut send));
        // The telemetry's reference (6 mm) and force (0.5 N).
        app.push(sample(1.0), now);
        app.handle_key(&key(KeyCode::Down), Some(&mut send));
        app.handle_key(&key(KeyCode::Left), Some(&mut send));
        app.handle_key(&key(KeyCode::Char('0')), Some(&mut send));
        assert_eq!(
            got,
            [
                "force 0.5N",
                "setpoint 5.8999999999999995mm",
                "force 0N",
                "force 0N"
            ]
        );
    }

    fn screen(app: &App, now: Instant) -> String {
        screen_of(app, now, 120, 40)
    }

    fn screen_of(app: &App, now: Instant, width: u16, height: u16) -> String {
        let mut term = Terminal::new(TestBackend::new(width, height)).unwrap();
        term.draw(|f| app.render(f, now)).unwrap();
        let buf = term.backend().buffer().clone();
        let mut text = String::new();
        for y in 0..buf.area.height {
            for x in 0..buf.area.width {
                text.push_str(buf[(x, y)].symbol());
            }
            text.push('\n');
        }
        text
    }

    #[test]
    fn render_shows_stack_charts_and_tables() {
        let now = Instant::now();
        let mut app = App::new("rig-ui", false, now);
        let waiting = screen(&app, now);
        assert!(waiting.contains("rig-ui") && waiting.contains("waiting for telemetry"));
        for i in 0..500 {
            let mut t = sample(f64::from(i) * 0.01);
            set(&mut t, "gap_m", 6e-3 + 0.5e-3 * (f64::from(i) * 0.05).sin());
            t.set_event(2, "1.790 s control-proc: switched to k.toml");
            app.push(t, now);
        }
        let s = screen(&app, now);
        for needle in [
            "events 2, the newest: 1.790 s control-proc: switched to k.toml",
            "stack rig-ui",
            "run 4.99 s",
            "gap 5.909 mm",
            "reference 6.000 mm",
            "current 3.250 A",
            "coil (mean) 17.00 V",
            "command 17.50 V",
            "plant-proc",
            "control-proc",
            "restarting",
            "loops.control.wakeup",
            "hops.sensor_to_controller",
            "hops.sensor_to_actuator",
            "read-only",
        ] {
            assert!(s.contains(needle), "{needle:?} missing:\n{s}");
        }
        // The chart drew a line.
        assert!(
            s.chars().any(|c| ('\u{2801}'..='\u{28ff}').contains(&c)),
            "{s}"
        );
        let later = screen(&app, now + Duration::from_secs(2));
        assert!(later.contains("no telemetry for 2.0 s"));
        // A small terminal shows less, but draws.
        for (w, h) in [(40, 12), (10, 3), (1, 1)] {
            let small = screen_of(&app, now, w, h);
            assert_eq!(small.lines().count(), usize::from(h));
        }
    }
}
