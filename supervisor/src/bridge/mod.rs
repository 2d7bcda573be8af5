//! `supervisor bridge`: a read-only client of a running stack, as
//! `supervisor monitor` is, that serves its telemetry to other programs.
//!
//! Two parts: the telemetry reader ([`run`]) attaches to the stack as one
//! more node (`monitor-bridge-<pid>`), subscribes to its telemetry (which
//! overflows safely: the stack never waits for it), learns the rig's
//! channels ([`topics::Topics`]) from the first sample and hands every
//! sample to each [`Transport`], which must never block it. The
//! transports serve those channels: the Foxglove WebSocket protocol
//! ([`server::FoxgloveServer`], [`foxglove`]) and Zenoh ([`zenoh`], for
//! remote clients, which may also send `ctl` commands: the bridge hands
//! them to the stack through its own `ctl` channel).
//!
//! The bridge ends when the stack does (its nodes are gone), at SIGTERM
//! or SIGINT; `supervisor run --foxglove`/`--zenoh-listen` starts one
//! beside its stack.

pub mod ctl_worker;
pub mod foxglove;
pub mod origin;
pub mod server;
pub mod topics;
pub mod zenoh;

use crate::monitor::{attach_as, stack_alive, NO_TELEMETRY_TIMEOUT};
use anyhow::Context;
use maglev_bus::samples::Telemetry;
use maglev_bus::Wake;
use std::io::Write;
use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where `--foxglove` listens when no address is given: loopback only.
pub const DEFAULT_FOXGLOVE: &str = "127.0.0.1:8765";

/// Without telemetry this long, the bridge checks whether the stack still runs.
const STACK_CHECK: Duration = Duration::from_secs(1);

pub use ctl_worker::CtlWorker;

/// One way of serving the telemetry.
pub trait Transport {
    /// Starts serving `topics` of stack `stack` (known from the first
    /// sample, before any [`Transport::publish`]); returns a line that
    /// tells the user where.
    fn start(&mut self, stack: &str, topics: Arc<Topics>) -> anyhow::Result<String>;
    /// Hands on one sample. Must not block: the bridge reads the stack's
    /// telemetry at its own pace whatever the clients do.
    fn publish(&mut self, t: &Telemetry);
    /// Answers whatever clients asked since the last call; `ctl` commands
    /// go to the stack through `ctl`, off this loop. Must not block.
    fn serve(&mut self, _ctl: &CtlWorker) {}
    /// Stops serving: the stack ended or the bridge was told to stop.
    fn stop(&mut self);
}

pub use topics::Topics;

/// A line on stderr, prefixed; a closed stderr is no reason to stop.
pub(crate) fn note(text: &str) {
    let _ = writeln!(std::io::stderr(), "supervisor bridge: {text}");
}

/// `--foxglove ADDR`: `HOST:PORT` (a name or an IP address; port 0 picks a
/// free port) or `PORT` alone, on loopback.
pub fn parse_addr(text: &str) -> anyhow::Result<SocketAddr> {
    let bad = || {
        anyhow::anyhow!(
            "--foxglove '{text}': not an address to listen on; give HOST:PORT (e.g. {DEFAULT_FOXGLOVE}, or 0.0.0.0:8765 for every interface) or a port"
        )
    };
    if let Ok(port) = text.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    text.to_socket_addrs()
        .map_err(|_| bad())?
        .next()
        .ok_or_else(bad)
}

/// What `supervisor bridge` serves: Foxglove, Zenoh, or both.
#[derive(Debug, Clone)]
pub struct BridgeArgs {
    pub name: String,
    pub foxglove: Option<SocketAddr>,
    /// `--foxglove-origin`: the web pages besides the defaults that may
    /// open the Foxglove view.
    pub origins: origin::Origins,
    pub zenoh: Option<ZenohArgs>,
}

/// `--zenoh-listen ENDPOINT…` or `--zenoh CONFIG.json5`, with
/// `--allow-control` and `--zenoh-rate`.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohArgs {
    pub config: crate::remote::SessionConfig,
    pub allow_control: bool,
    pub rate_hz: f64,
}

impl ZenohArgs {
    /// The `supervisor bridge` flags that ask for these.
    pub fn flags(&self) -> Vec<String> {
        let mut f = Vec::new();
        match &self.config {
            crate::remote::SessionConfig::File(p) => {
                f.push("--zenoh".to_string());
                f.push(p.display().to_string());
            }
            crate::remote::SessionConfig::Listen(eps)
            | crate::remote::SessionConfig::Connect(eps) => {
                for e in eps {
                    f.push("--zenoh-listen".to_string());
                    f.push(e.clone());
                }
            }
        }
        if self.allow_control {
            f.push("--allow-control".to_string());
        }
        f.push("--zenoh-rate".to_string());
        f.push(self.rate_hz.to_string());
        f
    }
}

/// `supervisor bridge`: binds every transport (so that a taken port fails
/// at once), waits up to [`NO_TELEMETRY_TIMEOUT`] for the stack (an error
/// if it does not appear), then serves its telemetry, from its first
/// sample (however long its children take to start) until the stack ends
/// or SIGTERM/SIGINT (both exit 0).
pub fn run(args: &BridgeArgs) -> anyhow::Result<()> {
    maglev_bus::install_shutdown_handler()?;
    let mut transports: Vec<Box<dyn Transport>> = Vec::new();
    if let Some(addr) = args.foxglove {
        transports.push(Box::new(server::FoxgloveServer::bind(
            addr,
            args.origins.clone(),
        )?));
    }
    if let Some(z) = &args.zenoh {
        transports.push(Box::new(zenoh::ZenohTransport::open(
            &z.config,
            z.allow_control,
            z.rate_hz,
        )?));
    }
    if transports.is_empty() {
        anyhow::bail!("supervisor bridge: give --foxglove ADDR, --zenoh-listen ENDPOINT or --zenoh CONFIG.json5 (what to serve the stack on)");
    }
    let name = args.name.as_str();
    let ctl = {
        let name = name.to_string();
        CtlWorker::spawn(move |words| maglev_stack::ctl::send(&name, words))?
    };
    let start = Instant::now();
    let role = format!("bridge-{}", std::process::id());
    let Some(att) = attach_as(name, &role, start + NO_TELEMETRY_TIMEOUT)? else {
        return Ok(());
    };
    let mut started = false;
    let mut last_sample = Instant::now();
    let mut last_check = Instant::now();
    let why = loop {
        if maglev_bus::shutdown_requested() {
            break "stopped";
        }
        match att.rx.wait(Duration::from_millis(100))? {
            Wake::Interrupted => break "stopped",
            Wake::TimedOut if maglev_bus::signals::poll_shutdown() => break "stopped",
            Wake::TimedOut | Wake::Notified => {}
        }
        let mut failed: Option<anyhow::Error> = None;
        let n = att.rx.drain(|t| {
            if failed.is_some() {
                return;
            }
            if !started {
                match start_all(name, t, &mut transports) {
                    Ok(()) => started = true,
                    Err(e) => {
                        failed = Some(e);
                        return;
                    }
                }
            }
            for tr in transports.iter_mut() {
                tr.publish(t);
            }
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        if started {
            for tr in transports.iter_mut() {
                tr.serve(&ctl);
            }
        }
        let now = Instant::now();
        if n > 0 {
            last_sample = now;
            continue;
        }
        if now.duration_since(last_sample) >= STACK_CHECK
            && now.duration_since(last_check) >= STACK_CHECK
        {
            last_check = now;
            if !stack_alive(&att.stack) {
                break "the stack ended";
            }
        }
    };
    for tr in transports.iter_mut() {
        tr.stop();
    }
    note(&format!("stack {name}: {why}; the bridge ends"));
    Ok(())
}

/// Starts every transport on the channels of the rig that `first` names.
fn start_all(
    name: &str,
    first: &Telemetry,
    transports: &mut [Box<dyn Transport>],
) -> anyhow::Result<()> {
    let topics = Arc::new(Topics::for_telemetry(first)?);
    for tr in transports.iter_mut() {
        let where_ = tr
            .start(name, topics.clone())
            .with_context(|| format!("serving stack {name}"))?;
        note(&format!(
            "stack {name} ({}): {where_}",
            topics.kind.as_str()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_and_a_bare_port_is_loopback() {
        assert_eq!(
            parse_addr("127.0.0.1:8765").unwrap(),
            "127.0.0.1:8765".parse::<SocketAddr>().unwrap()
        );
        assert_eq!(
            parse_addr("9000").unwrap(),
            "127.0.0.1:9000".parse::<SocketAddr>().unwrap()
        );
        assert_eq!(
            parse_addr("0.0.0.0:1").unwrap(),
            "0.0.0.0:1".parse::<SocketAddr>().unwrap()
        );
        assert_eq!(parse_addr("[::1]:5").unwrap().port(), 5);
        assert!(parse_addr(DEFAULT_FOXGLOVE).unwrap().ip().is_loopback());
        for bad in ["", "nonsense", "1.2.3.4", "1.2.3.4:99999", "70000"] {
            let e = parse_addr(bad).unwrap_err().to_string();
            assert!(e.contains("HOST:PORT"), "{bad}: {e}");
        }
    }
}
