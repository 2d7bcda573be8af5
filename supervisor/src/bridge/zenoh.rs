//! The bridge's Zenoh transport (`--zenoh-listen`, `--zenoh`): publishes a
//! stack's telemetry, events and latency summaries under
//! `maglev/<host>/<stack>/`, holds its liveliness token and answers `info`
//! and `ctl` queries ([`crate::remote`] has the keys and formats).
//!
//! Nothing waits on the network: telemetry and summaries are put with
//! congestion control "drop" (a slow link loses samples; the newest
//! arrive), and commands are answered from the bridge's loop, one at a
//! time, through the stack's own `ctl` channel.

use super::{CtlWorker, Topics, Transport};
use crate::remote::StackKeys;
use maglev::rigs::registry::Presentation;
use maglev_bus::clock::unix_now_ns;
use maglev_bus::ctl::kind;
use maglev_bus::samples::{proc_state, Telemetry};
use maglev_stack::record::{latency_message, EventRecord};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};
use zenoh::{Session, Wait};

/// How often the latency summaries go out.
const LATENCY_PERIOD: Duration = Duration::from_secs(1);

/// The default `--zenoh-rate`: every sample of the stack's 100 Hz telemetry.
pub const DEFAULT_RATE_HZ: f64 = 100.0;

/// A `--zenoh-rate` the limit can keep: finite and above 0.
pub fn check_rate(rate_hz: f64) -> anyhow::Result<()> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        anyhow::bail!(
            "--zenoh-rate {rate_hz}: give a rate in Hz above 0 (the telemetry comes at 100 Hz)"
        );
    }
    Ok(())
}

/// What the transport serves once it knows the stack.
struct Serving {
    keys: StackKeys,
    telemetry: Publisher<'static>,
    events: Publisher<'static>,
    latency: Publisher<'static>,
    info: Queryable<FifoChannelHandler<Query>>,
    ctl: Queryable<FifoChannelHandler<Query>>,
    _token: LivelinessToken,
}

/// `supervisor bridge --zenoh-listen`.
pub struct ZenohTransport {
    session: Session,
    host: String,
    allow_control: bool,
    rate: RateLimit,
    serving: Option<Serving>,
    changes: Changes,
    last_latency: Option<Instant>,
    /// Where it listens, for the start line.
    listening: String,
}

impl ZenohTransport {
    /// Opens the session now, so that a taken port or a bad config fails
    /// before the bridge waits for its stack.
    pub fn open(
        config: &crate::remote::SessionConfig,
        allow_control: bool,
        rate_hz: f64,
    ) -> anyhow::Result<ZenohTransport> {
        check_rate(rate_hz)?;
        let session = config.open()?;
        let listening = match config {
            crate::remote::SessionConfig::Listen(eps)
            | crate::remote::SessionConfig::Connect(eps) => eps.join(", "),
            crate::remote::SessionConfig::File(p) => format!("the endpoints of {}", p.display()),
        };
        Ok(ZenohTransport {
            session,
            host: crate::remote::host_name(),
            allow_control,
            rate: RateLimit::new(rate_hz),
            serving: None,
            changes: Changes::default(),
            last_latency: None,
            listening,
        })
    }

    fn declare(&self, stack: &str) -> anyhow::Result<Serving> {
        let keys = StackKeys::new(&self.host, stack);
        let z = |what: &str, e: zenoh::Error| anyhow::anyhow!("Zenoh {what}: {e}");
        let publisher = |what: &str, express: bool| {
            self.session
                .declare_publisher(keys.key(what))
                .congestion_control(CongestionControl::Drop)
                .express(express)
                .wait()
                .map_err(|e| z(&format!("publisher {}", keys.key(what)), e))
        };
        let queryable = |what: &str| {
            self.session
                .declare_queryable(keys.key(what))
                .wait()
                .map_err(|e| z(&format!("queryable {}", keys.key(what)), e))
        };
        Ok(Serving {
            telemetry: publisher("telemetry", true)?,
            events: publisher("events", false)?,
            latency: publisher("latency", false)?,
            info: queryable("info")?,
            ctl: queryable("ctl")?,
            _token: self
                .session
                .liveliness()
                .declare_token(keys.token())
                .wait()
                .map_err(|e| z("liveliness token", e))?,
            keys,
        })
    }
}

impl Transport for ZenohTransport {
    fn start(&mut self, stack: &str, topics: Arc<Topics>) -> anyhow::Result<String> {
        let serving = self.declare(stack)?;
        let line = format!(
            "Zenoh on {} as {} (commands {}; rate {:.0} Hz)",
            self.listening,
            serving.keys.token(),
            if self.allow_control {
                "allowed"
            } else {
                "refused: no --allow-control"
            },
            self.rate.rate_hz
        );
        self.changes = Changes::new(Presentation::for_kind(topics.kind));
        self.serving = Some(serving);
        Ok(line)
    }

    fn publish(&mut self, t: &Telemetry) {
        let Some(s) = &self.serving else { return };
        for e in self.changes.seen(t) {
            let _ = s.events.put(e.message()).wait();
        }
        let now = Instant::now();
        if !self.rate.admit(now) {
            return;
        }
        // Zenoh takes the buffer: one per sample.
        let mut bytes = Vec::new();
        maglev_bus::wire::encode(t, &mut bytes);
        let _ = s
            .telemetry
            .put(bytes)
            .attachment(unix_now_ns().to_le_bytes().to_vec())
            .wait();
        if self
            .last_latency
            .is_none_or(|l| now.duration_since(l) >= LATENCY_PERIOD)
        {
            self.last_latency = Some(now);
            let _ = s.latency.put(latency_message(t.t_s(), &t.latency)).wait();
        }
    }

    fn serve(&mut self, ctl: &CtlWorker) {
        let Some(s) = &self.serving else { return };
        while let Ok(Some(q)) = s.info.try_recv() {
            let stack = maglev_bus::StackName::new(&s.keys.stack).ok();
            if let Some(info) = stack.and_then(|n| maglev_stack::info::running(&n)) {
                if let Ok(text) = serde_json::to_string(&info) {
                    let _ = q.reply(s.keys.key("info"), text).wait();
                }
            }
        }
        while let Ok(Some(q)) = s.ctl.try_recv() {
            let words = q
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            let key = s.keys.key("ctl");
            let reply = move |(ok, answer): (bool, String)| {
                let reply = serde_json::json!({ "ok": ok, "answer": answer }).to_string();
                let _ = q.reply(key, reply).wait();
            };
            match command(&words, self.allow_control) {
                Ok(words) => ctl.submit(words, Box::new(reply)),
                Err(why) => reply((false, why)),
            }
        }
    }

    fn stop(&mut self) {
        // Undeclares the token first: remote lists drop the stack at once.
        self.serving = None;
    }
}

/// At most `rate_hz` samples a second on average, in bursts of at most a
/// tenth of a second's worth (a token bucket): samples that come at the
/// rate, with jitter, all pass; faster ones are thinned to it.
#[derive(Debug, Clone)]
pub struct RateLimit {
    pub rate_hz: f64,
    burst: f64,
    tokens: f64,
    refilled: Option<Instant>,
}

impl RateLimit {
    pub fn new(rate_hz: f64) -> RateLimit {
        let burst = (rate_hz * 0.1).max(1.0);
        RateLimit {
            rate_hz,
            burst,
            tokens: burst,
            refilled: None,
        }
    }

    /// Whether a sample arriving at `now` goes out.
    pub fn admit(&mut self, now: Instant) -> bool {
        if let Some(l) = self.refilled {
            let earned = now.saturating_duration_since(l).as_secs_f64() * self.rate_hz;
            self.tokens = (self.tokens + earned).min(self.burst);
        }
        self.refilled = Some(now);
        if self.tokens < 1.0 {
            return false;
        }
        self.tokens -= 1.0;
        true
    }
}

/// The command a `ctl` query whose payload is `payload` asks the stack
/// for, or why it is refused here: the words are parsed as the local `ctl`
/// parses them, and anything but `status` is refused without
/// `--allow-control`.
pub fn command(payload: &[u8], allow_control: bool) -> Result<Vec<String>, String> {
    let words: Vec<String> = serde_json::from_slice(payload)
        .map_err(|e| format!("a ctl query carries its words as a JSON array of strings: {e}"))?;
    let req = maglev_stack::ctl::parse(&words).map_err(|e| format!("{e:#}"))?;
    if req.kind != kind::STATUS && !allow_control {
        return Err(format!(
            "'{}' refused: this bridge serves commands from the network only when started with --allow-control; nothing changed",
            words.join(" ")
        ));
    }
    Ok(words)
}

/// Events seen in successive telemetry samples: each child's state and
/// restarts, the run's state, the rig's safe-state flag.
#[derive(Debug, Default)]
pub struct Changes {
    rig: Option<Presentation>,
    last: Option<Telemetry>,
}

impl Changes {
    pub fn new(rig: Presentation) -> Changes {
        Changes {
            rig: Some(rig),
            last: None,
        }
    }

    fn safe(&self, t: &Telemetry) -> Option<bool> {
        let rig = self.rig.as_ref()?;
        let v = rig.value(t.values(), rig.safe_flag?);
        v.is_finite().then_some(v != 0.0)
    }

    /// What changed since the sample before `t` (nothing for the first).
    pub fn seen(&mut self, t: &Telemetry) -> Vec<EventRecord> {
        let mut out = Vec::new();
        let Some(last) = self.last.replace(*t) else {
            return out;
        };
        let ev = |kind: &str, child: &str, text: String| EventRecord {
            t_s: t.t_s(),
            kind: kind.to_string(),
            child: child.to_string(),
            text,
        };
        for (i, name) in crate::monitor::PROC_NAMES.iter().enumerate() {
            let (was, now) = (last.procs[i], t.procs[i]);
            if now.restarts > was.restarts {
                out.push(ev(
                    "restarted",
                    name,
                    format!("restart {} (pid {})", now.restarts, now.pid),
                ));
            }
            if now.state != was.state {
                let kind = match (was.state, now.state) {
                    (proc_state::RESTARTING, proc_state::RUNNING) => "recovered",
                    (_, proc_state::RESTARTING) => "restarting",
                    (_, proc_state::EXITED) => "exited",
                    _ => "state",
                };
                out.push(ev(
                    kind,
                    name,
                    format!(
                        "{} -> {}",
                        crate::monitor::state_name(was.state),
                        crate::monitor::state_name(now.state)
                    ),
                ));
            }
        }
        if t.run_state != last.run_state {
            out.push(ev(
                "run_state",
                "supervisor",
                format!(
                    "{} -> {}",
                    crate::monitor::state_name(last.run_state),
                    crate::monitor::state_name(t.run_state)
                ),
            ));
        }
        match (self.safe(&last), self.safe(t)) {
            (Some(false), Some(true)) => out.push(ev(
                "safe_state",
                "rig",
                "the amplifiers went to their safe state".into(),
            )),
            (Some(true), Some(false)) => out.push(ev(
                "safe_state_left",
                "rig",
                "the amplifiers left their safe state".into(),
            )),
            _ => {}
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::registry::DefaultRig;
    use maglev::rigs::RigSamples;

    fn sample(t_s: f64) -> Telemetry {
        let rig = Presentation::of::<DefaultRig>();
        let mut t = Telemetry {
            kind: DefaultRig::KIND.code(),
            len: rig.columns.len() as u32,
            ..Telemetry::default()
        };
        t.values[0] = t_s;
        if let Some(f) = rig.safe_flag {
            t.values[rig.column(f).unwrap()] = 0.0;
        }
        t
    }

    #[test]
    fn changes_in_the_process_table_and_the_safe_flag_are_events() {
        let rig = Presentation::of::<DefaultRig>();
        let mut c = Changes::new(rig);
        let a = sample(1.0);
        assert!(c.seen(&a).is_empty(), "the first sample is the baseline");
        assert!(c.seen(&sample(1.01)).is_empty(), "nothing changed");
        let mut b = sample(1.02);
        b.procs[2].state = proc_state::RESTARTING;
        b.procs[2].restarts = 1;
        let e = c.seen(&b);
        let kinds: Vec<(&str, &str)> = e
            .iter()
            .map(|e| (e.kind.as_str(), e.child.as_str()))
            .collect();
        assert_eq!(
            kinds,
            [
                ("restarted", "control-proc"),
                ("restarting", "control-proc")
            ]
        );
        assert!(e.iter().all(|e| e.t_s == 1.02));
        let mut d = b;
        d.values[0] = 1.03;
        d.procs[2].state = proc_state::RUNNING;
        if let Some(f) = rig.safe_flag {
            d.values[rig.column(f).unwrap()] = 1.0;
        }
        let kinds: Vec<String> = c.seen(&d).into_iter().map(|e| e.kind).collect();
        let mut want = vec!["recovered".to_string()];
        if rig.safe_flag.is_some() {
            want.push("safe_state".into());
        }
        assert_eq!(kinds, want);
        let mut s = d;
        s.run_state = proc_state::EXITED;
        let e = c.seen(&s);
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].kind, "run_state");
    }

    /// How many of 10 s of samples at 100 Hz, each up to 3 ms late or
    /// early, a limit of `rate_hz` lets through.
    fn admitted(rate_hz: f64) -> usize {
        let start = Instant::now();
        let mut limit = RateLimit::new(rate_hz);
        (0..1000u64)
            .filter(|i| {
                let jitter_us = (i * 7919 % 6001) as i64 - 3000;
                let at = (i * 10_000) as i64 + 3000 + jitter_us;
                limit.admit(start + Duration::from_micros(at as u64))
            })
            .count()
    }

    #[test]
    fn the_rate_limit_passes_a_jittered_stream_at_its_rate_and_thins_a_faster_one() {
        assert_eq!(
            admitted(100.0),
            1000,
            "nothing lost at the stream's own rate"
        );
        let at_20 = admitted(20.0);
        assert!((199..=203).contains(&at_20), "{at_20} of 1000 at 20 Hz");
        let at_1 = admitted(1.0);
        assert!((10..=11).contains(&at_1), "{at_1} of 1000 at 1 Hz");
    }

    #[test]
    fn commands_are_parsed_as_ctl_does_and_refused_without_allow_control() {
        let words = |v: &[&str]| v.iter().map(|w| w.to_string()).collect::<Vec<_>>();
        assert_eq!(command(br#"["status"]"#, false), Ok(words(&["status"])));
        let text = command(br#"["setpoint", "5.5mm"]"#, false).unwrap_err();
        assert!(text.contains("--allow-control"), "{text}");
        assert_eq!(
            command(br#"["setpoint", "5.5mm"]"#, true),
            Ok(words(&["setpoint", "5.5mm"]))
        );
        let text = command(br#"["jump"]"#, true).unwrap_err();
        assert!(!text.is_empty(), "{text}");
        let text = command(b"setpoint 5mm", true).unwrap_err();
        assert!(text.contains("JSON array"), "{text}");
    }
}
