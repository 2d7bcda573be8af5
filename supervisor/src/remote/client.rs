//! The remote side (`--connect`): `list`, `ctl`, `monitor` and `record` of
//! stacks that bridges serve over Zenoh. A client is a Zenoh peer that
//! connects to the endpoints it is given and listens nowhere; it maps no
//! shared memory and writes nothing but its own output.

use super::{selector, SessionConfig, StackKeys, QUERY_TIMEOUT};
use crate::monitor::{Source, NO_TELEMETRY_TIMEOUT};
use anyhow::Context;
use maglev::rig::RigKind;
use maglev::rigs::registry::Presentation;
use maglev_bus::join::{Row, MAX_COLUMNS};
use maglev_bus::samples::Telemetry;
use maglev_bus::Wake;
use maglev_stack::exit::Exit;
use maglev_stack::info::StackInfo;
use maglev_stack::record::{EventRecord, Recorder, RunInfo};
use std::cell::RefCell;
use std::io::Write;
use std::path::Path;
use std::rc::Rc;
use std::time::{Duration, Instant};
use zenoh::handlers::{FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

/// How many telemetry samples a client keeps while it is busy: newest win.
const RING: usize = 64;

/// A session connected to `endpoints` (each checked first).
pub fn connect(endpoints: &[String]) -> anyhow::Result<Session> {
    if endpoints.is_empty() {
        anyhow::bail!("--connect: give at least one endpoint, tcp/HOST:PORT");
    }
    let checked = endpoints
        .iter()
        .map(|e| super::check_endpoint("--connect", e))
        .collect::<anyhow::Result<Vec<_>>>()?;
    SessionConfig::Connect(checked).open()
}

fn where_(endpoints: &[String]) -> String {
    endpoints.join(", ")
}

/// A stack the network sees.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteStack {
    pub keys: StackKeys,
    pub info: StackInfo,
}

/// The stacks whose bridges hold a liveliness token matching `tokens`
/// (a [`super::token_selector`]), each once.
fn alive(session: &Session, tokens: &str) -> anyhow::Result<Vec<StackKeys>> {
    let replies = session
        .liveliness()
        .get(tokens)
        .timeout(QUERY_TIMEOUT)
        .wait()
        .map_err(|e| anyhow::anyhow!("Zenoh liveliness query {tokens}: {e}"))?;
    let mut alive = Vec::new();
    while let Ok(reply) = replies.recv() {
        if let Some(k) = reply
            .result()
            .ok()
            .and_then(|s| StackKeys::parse(s.key_expr().as_str()))
        {
            if !alive.contains(&k) {
                alive.push(k);
            }
        }
    }
    Ok(alive)
}

/// Every stack whose bridge is alive (its liveliness token) and answers
/// `info`, sorted by host and name.
pub fn list(session: &Session) -> anyhow::Result<Vec<RemoteStack>> {
    let zerr = |what: &str, e: zenoh::Error| anyhow::anyhow!("Zenoh {what}: {e}");
    let alive = alive(session, &format!("{}/*/*", super::ROOT))?;
    let infos = session
        .get(format!("{}/*/*/info", super::ROOT))
        .timeout(QUERY_TIMEOUT)
        .wait()
        .map_err(|e| zerr("info query", e))?;
    let mut stacks = Vec::new();
    while let Ok(reply) = infos.recv() {
        let Ok(sample) = reply.result() else { continue };
        let Some(keys) = StackKeys::parse(sample.key_expr().as_str()) else {
            continue;
        };
        if !alive.contains(&keys) || stacks.iter().any(|s: &RemoteStack| s.keys == keys) {
            continue;
        }
        if let Ok(info) = serde_json::from_slice::<StackInfo>(&sample.payload().to_bytes()) {
            stacks.push(RemoteStack { keys, info });
        }
    }
    stacks.sort_by(|a, b| (&a.keys.host, &a.keys.stack).cmp(&(&b.keys.host, &b.keys.stack)));
    Ok(stacks)
}

/// `list --connect --json`: `{"stacks": [...]}`, each with its `host`.
pub fn list_json(stacks: &[RemoteStack], now_unix_s: f64) -> serde_json::Value {
    let entries: Vec<serde_json::Value> = stacks
        .iter()
        .map(|s| {
            let mut v = s.info.json(now_unix_s);
            v["host"] = serde_json::json!(s.keys.host);
            v
        })
        .collect();
    serde_json::json!({ "stacks": entries })
}

/// `list --connect`: the table of `list` with a HOST column.
pub fn list_text(stacks: &[RemoteStack], now_unix_s: f64) -> String {
    let rows: Vec<(Option<&str>, &StackInfo)> = stacks
        .iter()
        .map(|s| (Some(s.keys.host.as_str()), &s.info))
        .collect();
    maglev_stack::info::stacks_text(&rows, now_unix_s)
}

/// `ctl --connect`: sends `words` to stack `name` (`STACK` or
/// `HOST/STACK`) and returns its answer (`true`: done). The bridge checks
/// the words as the local `ctl` does and the stack's supervisor decides.
/// No stack of that name: [`Exit::NoStack`]; several: refused, naming them.
pub fn ctl(
    session: &Session,
    endpoints: &[String],
    name: &str,
    words: &[String],
) -> anyhow::Result<(bool, String)> {
    // The same parser as the bridge's and the local ctl's: a typo is
    // refused here, before anything goes out.
    maglev_stack::ctl::parse(words)?;
    // Resolved first, so that a name two hosts share is refused before
    // any of them receives the command.
    let no_stack = || {
        Exit::NoStack.error(format!(
            "no stack '{name}' answered over Zenoh at {} within {} s: is its bridge running (`supervisor list --connect {}`)?",
            where_(endpoints),
            QUERY_TIMEOUT.as_secs(),
            endpoints.first().map_or("tcp/HOST:PORT", String::as_str)
        ))
    };
    let target = match alive(session, &super::token_selector(name)?)?.as_slice() {
        [] => return Err(no_stack()),
        [one] => one.clone(),
        many => {
            let names: Vec<String> = many
                .iter()
                .map(|k| format!("{}/{}", k.host, k.stack))
                .collect();
            return Err(Exit::Refused.error(format!(
                "--name {name}: {} stacks have that name ({}): give --name HOST/STACK; nothing was sent",
                names.len(),
                names.join(", ")
            )));
        }
    };
    let key = target.key("ctl");
    let replies = session
        .get(&key)
        .payload(serde_json::Value::from(words.to_vec()).to_string())
        .timeout(QUERY_TIMEOUT)
        .wait()
        .map_err(|e| anyhow::anyhow!("Zenoh query {key}: {e}"))?;
    let Ok(reply) = replies.recv() else {
        return Err(no_stack());
    };
    let answer = match reply.result() {
        Ok(sample) => parse_answer(&sample.payload().to_bytes()),
        Err(e) => Err(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
    };
    answer.map_err(|e| anyhow::anyhow!("stack '{name}': {e}"))
}

/// A `ctl` answer as the bridge sends it: `{"ok": bool, "answer": text}`.
pub fn parse_answer(bytes: &[u8]) -> Result<(bool, String), String> {
    let v: serde_json::Value = serde_json::from_slice(bytes)
        .map_err(|e| format!("the bridge's answer is not JSON: {e}"))?;
    match (v["ok"].as_bool(), v["answer"].as_str()) {
        (Some(ok), Some(text)) => Ok((ok, text.to_string())),
        _ => Err(format!("the bridge's answer has no ok and answer: {v}")),
    }
}

/// A stack's telemetry as a remote client receives it: a monitor's
/// [`Source`]. It follows the first stack that matches `name` (another of
/// the same name on another host is left out).
pub struct RemoteTelemetry {
    sub: Subscriber<RingChannelHandler<Sample>>,
    /// What it knows of the sample it hands on.
    pub meta: Rc<RefCell<SampleMeta>>,
    pending: Option<Sample>,
    /// Samples that were not telemetry (another version, another program).
    pub foreign: u64,
}

/// What [`RemoteTelemetry`] knows of the sample it hands on.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampleMeta {
    /// The stack it follows, from its first sample.
    pub keys: Option<StackKeys>,
    /// Receipt minus the supervisor's publication (the whole way from the
    /// stack: iceoryx2 to the bridge, the bridge, Zenoh), µs. On one host
    /// both read one clock; across hosts it includes their offset. `None`:
    /// not stamped.
    pub delay_us: Option<f64>,
    /// Receipt minus the bridge's send time (Zenoh's part), µs, likewise.
    pub bridge_delay_us: Option<f64>,
}

impl RemoteTelemetry {
    pub fn subscribe(session: &Session, name: &str) -> anyhow::Result<RemoteTelemetry> {
        let key = selector(name, "telemetry")?;
        let sub = session
            .declare_subscriber(&key)
            .with(RingChannel::new(RING))
            .wait()
            .map_err(|e| anyhow::anyhow!("Zenoh subscriber {key}: {e}"))?;
        Ok(RemoteTelemetry {
            sub,
            meta: Rc::default(),
            pending: None,
            foreign: 0,
        })
    }

    /// The stack it follows, once a sample has come.
    pub fn keys(&self) -> Option<StackKeys> {
        self.meta.borrow().keys.clone()
    }

    /// Decodes a sample of the followed stack (`None`: another's, or not
    /// telemetry).
    fn decode(&mut self, s: &Sample) -> Option<Telemetry> {
        let keys = StackKeys::parse(s.key_expr().as_str())?;
        let mut meta = self.meta.borrow_mut();
        match &meta.keys {
            Some(k) if *k != keys => return None,
            Some(_) => {}
            None => meta.keys = Some(keys),
        }
        let t = match maglev_bus::wire::decode(&s.payload().to_bytes()) {
            Ok(t) => t,
            Err(_) => {
                self.foreign += 1;
                return None;
            }
        };
        let now = maglev_bus::clock::unix_now_ns() as f64;
        let since = |stamp: u64| (stamp != 0).then(|| (now - stamp as f64) / 1e3);
        meta.delay_us = since(t.published_unix_ns);
        meta.bridge_delay_us = s.attachment().and_then(|a| {
            let b: [u8; 8] = a.to_bytes().as_ref().try_into().ok()?;
            since(u64::from_le_bytes(b))
        });
        Some(t)
    }
}

impl Source for RemoteTelemetry {
    fn wait(&mut self, timeout: Duration) -> anyhow::Result<Wake> {
        if self.pending.is_some() {
            return Ok(Wake::Notified);
        }
        match self.sub.recv_timeout(timeout) {
            Ok(Some(s)) => {
                self.pending = Some(s);
                Ok(Wake::Notified)
            }
            Ok(None) => Ok(Wake::TimedOut),
            Err(e) => anyhow::bail!("the Zenoh subscriber ended: {e}"),
        }
    }

    fn drain(&mut self, f: &mut dyn FnMut(&Telemetry)) -> anyhow::Result<usize> {
        let mut n = 0;
        let mut next = self.pending.take();
        loop {
            let s = match next.take() {
                Some(s) => s,
                None => match self.sub.try_recv() {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(e) => anyhow::bail!("the Zenoh subscriber ended: {e}"),
                },
            };
            if let Some(t) = self.decode(&s) {
                f(&t);
                n += 1;
            }
        }
        Ok(n)
    }
}

/// `monitor --connect --json`: a local monitor's line with the sample's
/// `host`, `stack`, `delay_us` and `bridge_delay_us` (see [`SampleMeta`]).
pub fn json_line(t: &Telemetry, meta: &SampleMeta) -> String {
    let line = crate::monitor::json_line(t);
    let Ok(serde_json::Value::Object(mut v)) = serde_json::from_str::<serde_json::Value>(&line)
    else {
        return line;
    };
    if let Some(k) = &meta.keys {
        v.insert("host".into(), serde_json::json!(k.host));
        v.insert("stack".into(), serde_json::json!(k.stack));
    }
    let us = |d: Option<f64>| d.map_or(serde_json::Value::Null, maglev_stack::output::json_number);
    v.insert("delay_us".into(), us(meta.delay_us));
    v.insert("bridge_delay_us".into(), us(meta.bridge_delay_us));
    serde_json::Value::Object(v).to_string()
}

/// No telemetry came: [`Exit::NoStack`].
fn no_telemetry(name: &str) -> anyhow::Error {
    Exit::NoStack.error(format!(
        "no telemetry from stack '{name}' over Zenoh within {} s: is its bridge running (`supervisor list --connect …`)?",
        NO_TELEMETRY_TIMEOUT.as_secs()
    ))
}

/// `monitor --connect --json`: one [`json_line`] per sample received.
pub fn monitor_json(
    session: &Session,
    name: &str,
    stop: crate::monitor::JsonStop,
) -> anyhow::Result<()> {
    maglev_bus::install_shutdown_handler()?;
    let start = Instant::now();
    let mut source = RemoteTelemetry::subscribe(session, name)?;
    // Set by `drain` just before it hands each sample on.
    let meta = source.meta.clone();
    let mut line = |t: &Telemetry, out: &mut std::io::StdoutLock<'_>| {
        writeln!(out, "{}", json_line(t, &meta.borrow()))
    };
    crate::monitor::json_lines(&mut source, name, start, stop, &mut line)
}

/// `monitor --connect`: the terminal UI on a remote stack.
pub fn monitor_tui(
    session: &Session,
    name: &str,
    control: Option<crate::monitor::ControlFn<'_>>,
) -> anyhow::Result<()> {
    maglev_bus::install_shutdown_handler()?;
    let start = Instant::now();
    let mut source = RemoteTelemetry::subscribe(session, name)?;
    // Wait for the first sample before taking over the terminal, so that
    // a stack that is not there reads as a plain error.
    loop {
        if maglev_bus::signals::poll_shutdown() {
            return Ok(());
        }
        if source.wait(Duration::from_millis(100))? == Wake::Notified {
            break;
        }
        if start.elapsed() >= NO_TELEMETRY_TIMEOUT {
            return Err(no_telemetry(name));
        }
    }
    crate::monitor::tui(&mut source, name, start, control)
}

/// What [`record`] recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded {
    pub keys: Option<StackKeys>,
    pub rows: u64,
    pub events: u64,
    /// Why it ended.
    pub why: &'static str,
}

/// A telemetry sample as a recorded row.
fn row_of(t: &Telemetry) -> Row {
    let v = t.values();
    let mut row = Row {
        seq: t.seq,
        values: [f64::NAN; MAX_COLUMNS],
        len: v.len().min(MAX_COLUMNS),
    };
    row.values[..row.len].copy_from_slice(&v[..row.len]);
    row
}

/// `record --connect --name X --out FILE`: records the remote stack's
/// telemetry (one row per sample received, at the bridge's rate), its
/// events and latency summaries, to CSV or MCAP by the extension, until
/// `duration`, `count` rows, SIGINT/SIGTERM, or the stack has sent nothing for
/// [`NO_TELEMETRY_TIMEOUT`] (it stopped, or its bridge did).
pub fn record(
    session: &Session,
    name: &str,
    out: &Path,
    duration: Option<Duration>,
    count: Option<u64>,
) -> anyhow::Result<Recorded> {
    maglev_stack::record::Format::of(out)?;
    maglev_bus::install_shutdown_handler()?;
    let mut telemetry = RemoteTelemetry::subscribe(session, name)?;
    let fifo = |what: &str| -> anyhow::Result<Subscriber<FifoChannelHandler<Sample>>> {
        let key = selector(name, what)?;
        session
            .declare_subscriber(&key)
            .wait()
            .map_err(|e| anyhow::anyhow!("Zenoh subscriber {key}: {e}"))
    };
    let events = fifo("events")?;
    let latency = fifo("latency")?;
    let start = Instant::now();
    let end = duration.map(|d| start + d);
    let mut recorder: Option<Recorder> = None;
    let mut last = start;
    let mut n_events = 0u64;
    let count = count.unwrap_or(u64::MAX);
    let why = loop {
        if maglev_bus::signals::poll_shutdown() {
            break "stopped";
        }
        if recorder.as_ref().is_some_and(|r| r.rows >= count) {
            break "its count of rows was reached";
        }
        let now = Instant::now();
        if end.is_some_and(|e| now >= e) {
            break "its duration ended";
        }
        if now.duration_since(last) >= NO_TELEMETRY_TIMEOUT {
            if recorder.is_none() {
                return Err(no_telemetry(name));
            }
            break "the stack sent nothing for 5 s";
        }
        let mut failed = None;
        telemetry.wait(Duration::from_millis(100))?;
        telemetry.drain(&mut |t| {
            if failed.is_some() {
                return;
            }
            if recorder.is_none() {
                match start_recorder(out, t) {
                    Ok(r) => recorder = Some(r),
                    Err(e) => {
                        failed = Some(e);
                        return;
                    }
                }
            }
            if let Some(r) = recorder.as_mut().filter(|r| r.rows < count) {
                r.row(&row_of(t));
            }
            last = Instant::now();
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        let Some(r) = recorder.as_mut() else { continue };
        while let Ok(Some(s)) = events.try_recv() {
            if from_followed(&s, telemetry.keys().as_ref()) {
                if let Ok(e) = EventRecord::parse(&s.payload().to_bytes()) {
                    r.event(e);
                    n_events += 1;
                }
            }
        }
        while let Ok(Some(s)) = latency.try_recv() {
            if from_followed(&s, telemetry.keys().as_ref()) {
                r.latency_message(&s.payload().to_bytes());
            }
        }
    };
    let rows = recorder.as_ref().map_or(0, |r| r.rows);
    if let Some(r) = recorder.as_mut() {
        r.finish()?;
    }
    Ok(Recorded {
        keys: telemetry.keys(),
        rows,
        events: n_events,
        why,
    })
}

fn from_followed(s: &Sample, keys: Option<&StackKeys>) -> bool {
    keys.is_some_and(|k| StackKeys::parse(s.key_expr().as_str()).as_ref() == Some(k))
}

fn start_recorder(out: &Path, first: &Telemetry) -> anyhow::Result<Recorder<'static>> {
    let kind = RigKind::from_code(first.kind).with_context(|| {
        format!(
            "the remote stack's telemetry names rig kind {}, which this supervisor does not know: is it a newer version?",
            first.kind
        )
    })?;
    let mut info = RunInfo::default();
    info.set("recorded_by", "supervisor record --connect")
        .set("kind", kind.as_str())
        .set("clock", "remote")
        .set("version", env!("CARGO_PKG_VERSION"));
    Recorder::create_for(
        Some(out),
        &Presentation::for_kind(kind),
        &info,
        maglev_stack::record::Delivery::Wait,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::registry::DefaultRig;
    use maglev::rigs::{RigRecording, RigSamples};

    #[test]
    fn answers_parse_or_say_what_is_wrong() {
        assert_eq!(
            parse_answer(br#"{"ok": true, "answer": "setpoint 5.5 mm"}"#),
            Ok((true, "setpoint 5.5 mm".to_string()))
        );
        assert_eq!(
            parse_answer(br#"{"ok": false, "answer": "refused"}"#),
            Ok((false, "refused".to_string()))
        );
        assert!(parse_answer(b"nope").unwrap_err().contains("not JSON"));
        assert!(parse_answer(br#"{"ok": 1}"#)
            .unwrap_err()
            .contains("no ok and answer"));
    }

    #[test]
    fn a_sample_becomes_the_row_it_carries() {
        let mut t = Telemetry {
            seq: 9,
            len: 3,
            ..Telemetry::default()
        };
        t.values[..3].copy_from_slice(&[0.5, 1.0, f64::NAN]);
        let r = row_of(&t);
        assert_eq!((r.seq, r.len), (9, 3));
        assert_eq!(&r.values()[..2], &[0.5, 1.0]);
        assert!(r.values()[2].is_nan());
    }

    #[test]
    fn a_remote_json_line_is_the_local_one_with_host_and_delay() {
        let mut t = Telemetry {
            kind: DefaultRig::KIND.code(),
            len: DefaultRig::COLUMNS.len() as u32,
            ..Telemetry::default()
        };
        t.values[0] = 1.25;
        let k = StackKeys::new("h", "s");
        let meta = SampleMeta {
            keys: Some(k),
            delay_us: Some(250.0),
            bridge_delay_us: Some(42.5),
        };
        let v: serde_json::Value = serde_json::from_str(&json_line(&t, &meta)).unwrap();
        let local: serde_json::Value =
            serde_json::from_str(&crate::monitor::json_line(&t)).unwrap();
        for (key, value) in local.as_object().unwrap() {
            assert_eq!(&v[key], value, "{key}");
        }
        assert_eq!(v["host"], "h");
        assert_eq!(v["stack"], "s");
        assert_eq!(v["delay_us"], 250.0);
        assert_eq!(v["bridge_delay_us"], 42.5);
        let unstamped = SampleMeta::default();
        let v: serde_json::Value = serde_json::from_str(&json_line(&t, &unstamped)).unwrap();
        assert!(v["delay_us"].is_null() && v["bridge_delay_us"].is_null());
        assert!(v.get("host").is_none());
    }
}
