//! Stacks on other machines, over Zenoh: what a bridge publishes and
//! answers (`supervisor bridge --zenoh-listen`, [`crate::bridge::zenoh`])
//! and what the remote clients read and ask (`--connect`: [`client`]).
//!
//! Under `maglev/<host>/<stack>/` ([`StackKeys`]):
//!
//! - `telemetry`: every telemetry sample the bridge passes on (at most
//!   `--zenoh-rate` a second, newest wins), encoded by
//!   [`maglev_bus::wire`], with the bridge's send time (ns since the Unix
//!   epoch, 8 bytes little-endian) as its attachment;
//! - `events`: what changed in the stack's process table and state, one
//!   JSON `/events` message of a recording each
//!   ([`maglev_stack::record::EventRecord`]);
//! - `latency`: the latency summaries, once a second, the `/latency`
//!   message of a recording;
//! - `info` (query): the stack's `list` entry, JSON;
//! - `ctl` (query): a `ctl` command, its words as a JSON array of strings;
//!   the answer is `{"ok": bool, "answer": text}`;
//!
//! and a liveliness token `maglev/<host>/<stack>` while the bridge serves
//! the stack, so a remote side sees stacks come and go.
//!
//! Nothing here touches shared memory: a remote client is a Zenoh session
//! and nothing else.

pub mod client;

use anyhow::Context;
use std::path::Path;
use std::time::Duration;
use zenoh::Wait;

/// The first chunk of every key.
pub const ROOT: &str = "maglev";

/// Where `--zenoh-listen` listens without an address: loopback only.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// How long a client waits to reach the endpoints it was given.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// How long a client waits for the answers to a query.
pub const QUERY_TIMEOUT: Duration = Duration::from_secs(3);

/// The keys of one stack.
#[derive(Debug, Clone, PartialEq)]
pub struct StackKeys {
    pub host: String,
    pub stack: String,
}

impl StackKeys {
    pub fn new(host: &str, stack: &str) -> StackKeys {
        StackKeys {
            host: host.to_string(),
            stack: stack.to_string(),
        }
    }

    /// `maglev/<host>/<stack>`: the liveliness token.
    pub fn token(&self) -> String {
        format!("{ROOT}/{}/{}", self.host, self.stack)
    }

    /// `maglev/<host>/<stack>/<what>`.
    pub fn key(&self, what: &str) -> String {
        format!("{}/{what}", self.token())
    }

    /// The stack a token or key names (`None`: not one of ours).
    pub fn parse(key: &str) -> Option<StackKeys> {
        let mut parts = key.split('/');
        if parts.next() != Some(ROOT) {
            return None;
        }
        let host = parts.next().filter(|h| !h.is_empty())?;
        let stack = parts.next().filter(|s| !s.is_empty())?;
        Some(StackKeys::new(host, stack))
    }
}

/// What `--name` selects of the stacks the network sees: `STACK` on any
/// host, or `HOST/STACK`. The key expression that matches its `what`.
pub fn selector(name: &str, what: &str) -> anyhow::Result<String> {
    Ok(format!("{}/{what}", token_selector(name)?))
}

/// The key expression of the liveliness tokens `--name` selects.
pub fn token_selector(name: &str) -> anyhow::Result<String> {
    let (host, stack) = match name.split_once('/') {
        Some((h, s)) => (h, s),
        None => ("*", name),
    };
    for (part, label) in [(host, "host"), (stack, "stack")] {
        if part.is_empty() || (part != "*" && !key_safe(part)) {
            anyhow::bail!(
                "--name '{name}': not a stack name: give STACK or HOST/STACK, names of letters, digits, '.', '_' and '-' (the {label} part)"
            );
        }
    }
    Ok(format!("{ROOT}/{host}/{stack}"))
}

/// A name Zenoh takes as one chunk of a key and a user reads as it is.
fn key_safe(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

/// This machine's name as one chunk of a key: its host name, with every
/// character Zenoh or a reader would trip on replaced by `_`.
pub fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname writes at
    // most that and we read up to the first NUL.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    let raw = if rc == 0 {
        let n = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        String::from_utf8_lossy(&buf[..n]).into_owned()
    } else {
        String::new()
    };
    let name: String = raw
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if name.is_empty() {
        "localhost".to_string()
    } else {
        name
    }
}

/// A Zenoh endpoint as given (`tcp/HOST:PORT`), checked: refused by name
/// when Zenoh cannot parse it or it is not TCP (the only transport built in).
pub fn check_endpoint(flag: &str, text: &str) -> anyhow::Result<String> {
    let bad = |why: String| {
        anyhow::anyhow!(
            "{flag} '{text}': {why}; give tcp/HOST:PORT (e.g. {DEFAULT_LISTEN}, or tcp/0.0.0.0:7447 for every interface)"
        )
    };
    let ep: zenoh::config::EndPoint = text.parse().map_err(|e| bad(format!("{e}")))?;
    if ep.protocol().as_str() != "tcp" {
        return Err(bad(format!(
            "protocol '{}' is not built in (only tcp is)",
            ep.protocol().as_str()
        )));
    }
    let address = ep.address();
    let addr = address.as_str();
    match addr.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => {
            Ok(text.to_string())
        }
        _ => Err(bad(format!("'{addr}' is not HOST:PORT"))),
    }
}

/// How a session is configured: a full Zenoh config file, or endpoints to
/// listen on (a bridge) or to connect to (a client).
#[derive(Debug, Clone, PartialEq)]
pub enum SessionConfig {
    /// `--zenoh CONFIG.json5`: taken as it is.
    File(std::path::PathBuf),
    /// A peer that listens on these endpoints and connects nowhere.
    Listen(Vec<String>),
    /// A peer that connects to these endpoints and listens nowhere.
    Connect(Vec<String>),
}

fn json_list(items: &[String]) -> String {
    serde_json::Value::from(items.to_vec()).to_string()
}

impl SessionConfig {
    /// The Zenoh config: a peer, multicast scouting off (a lab network is
    /// reached by the endpoints given, not by whatever answers a multicast),
    /// listening or connecting only where it was told.
    pub fn build(&self) -> anyhow::Result<zenoh::Config> {
        let mut c = match self {
            SessionConfig::File(p) => return load_config(p),
            _ => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, key: &str, value: &str| {
            c.insert_json5(key, value)
                .map_err(|e| anyhow::anyhow!("the Zenoh config's {key} = {value}: {e}"))
        };
        set(&mut c, "mode", "\"peer\"")?;
        set(&mut c, "scouting/multicast/enabled", "false")?;
        match self {
            SessionConfig::Listen(eps) => {
                set(&mut c, "listen/endpoints", &json_list(eps))?;
                set(&mut c, "listen/exit_on_failure", "true")?;
                set(&mut c, "connect/endpoints", "[]")?;
            }
            SessionConfig::Connect(eps) => {
                set(&mut c, "listen/endpoints", "[]")?;
                set(&mut c, "connect/endpoints", &json_list(eps))?;
                set(
                    &mut c,
                    "connect/timeout_ms",
                    &CONNECT_TIMEOUT.as_millis().to_string(),
                )?;
                // One unreachable bridge of several is a warning
                // ([`SessionConfig::open`]), not a failure.
                set(&mut c, "connect/exit_on_failure", "false")?;
            }
            SessionConfig::File(_) => {}
        }
        Ok(c)
    }

    /// Opens the session, with an error that says where it could not
    /// listen or connect. A client that reached none of its endpoints
    /// fails; one that reached some says which it did not.
    pub fn open(&self) -> anyhow::Result<zenoh::Session> {
        let session = self.open_session()?;
        if let SessionConfig::Connect(eps) = self {
            let peers = session.info().peers_zid().wait().count();
            if peers == 0 {
                anyhow::bail!(
                    "cannot reach {}: is a bridge listening there? (`supervisor run --zenoh-listen` or `supervisor bridge --zenoh-listen` on that machine)",
                    eps.join(", ")
                );
            }
            if peers < eps.len() {
                tracing::warn!(
                    "reached {peers} of the {} endpoints {}: what the others serve is missing",
                    eps.len(),
                    eps.join(", ")
                );
            }
        }
        Ok(session)
    }

    fn open_session(&self) -> anyhow::Result<zenoh::Session> {
        let config = self.build()?;
        zenoh::open(config).wait().map_err(|e| {
            let what = match self {
                SessionConfig::File(p) => format!("with the Zenoh config {}", p.display()),
                SessionConfig::Listen(eps) => format!(
                    "listening on {} (is the port taken? give another with --zenoh-listen)",
                    eps.join(", ")
                ),
                SessionConfig::Connect(eps) => format!(
                    "connecting to {} within {} s (is a bridge listening there? `supervisor bridge --zenoh-listen` or `run --zenoh-listen`)",
                    eps.join(", "),
                    CONNECT_TIMEOUT.as_secs()
                ),
            };
            anyhow::anyhow!("cannot open a Zenoh session {what}: {e}")
        })
    }
}

fn load_config(path: &Path) -> anyhow::Result<zenoh::Config> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--zenoh {}: cannot read the Zenoh config", path.display()))?;
    let config = zenoh::Config::from_json5(&text).map_err(|e| {
        anyhow::anyhow!(
            "--zenoh {}: not a Zenoh config: {e} (see https://zenoh.io/docs/manual/configuration/)",
            path.display()
        )
    })?;
    let asked = serde_json::from_str(&config.to_string())
        .map(|v| beyond_this_build(&v))
        .unwrap_or_default();
    if !asked.is_empty() {
        anyhow::bail!(
            "--zenoh {}: it asks for {}, which this build of zenoh lacks (it has the TCP \
             transport only): nothing of it would take effect, so the config is refused; \
             leave it out, and reach the stack over tcp/ endpoints",
            path.display(),
            asked.join(", ")
        );
    }
    Ok(config)
}

/// What a Zenoh config (as JSON) asks for that this build has not
/// compiled in: transports other than TCP in its endpoints, TLS settings,
/// user/password or public-key authentication. Each is named by its key.
fn beyond_this_build(v: &serde_json::Value) -> Vec<String> {
    let mut asked = Vec::new();
    for side in ["listen", "connect"] {
        let endpoints = v[side]["endpoints"].as_array().into_iter().flatten();
        for e in endpoints.filter_map(|e| e.as_str()) {
            if !e.starts_with("tcp/") {
                asked.push(format!("{side}/endpoints \"{e}\""));
            }
        }
    }
    let set = |x: &serde_json::Value| match x {
        serde_json::Value::Null | serde_json::Value::Bool(false) => false,
        serde_json::Value::Object(o) => !o.is_empty(),
        _ => true,
    };
    let sections = [
        ("transport/auth/usrpwd", &v["transport"]["auth"]["usrpwd"]),
        ("transport/auth/pubkey", &v["transport"]["auth"]["pubkey"]),
        ("transport/link/tls", &v["transport"]["link"]["tls"]),
    ];
    for (key, section) in sections {
        let given: Vec<&String> = section
            .as_object()
            .into_iter()
            .flatten()
            .filter(|(_, x)| set(x))
            .map(|(k, _)| k)
            .collect();
        if let Some(first) = given.first() {
            asked.push(format!("{key}/{first}"));
        }
    }
    asked
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_host_and_stack_and_parse_back() {
        let k = StackKeys::new("rig-1", "maglev");
        assert_eq!(k.token(), "maglev/rig-1/maglev");
        assert_eq!(k.key("telemetry"), "maglev/rig-1/maglev/telemetry");
        assert_eq!(StackKeys::parse(&k.key("ctl")), Some(k.clone()));
        assert_eq!(StackKeys::parse(&k.token()), Some(k));
        for other in ["", "maglev", "maglev/h", "other/h/s", "maglev//s"] {
            assert_eq!(StackKeys::parse(other), None, "{other}");
        }
    }

    #[test]
    fn a_name_selects_a_stack_on_any_host_or_on_one() {
        assert_eq!(selector("a", "ctl").unwrap(), "maglev/*/a/ctl");
        assert_eq!(selector("h1/a", "info").unwrap(), "maglev/h1/a/info");
        for bad in ["", "/a", "h/", "a*", "h/a/b", "a b", "**"] {
            let e = selector(bad, "ctl").unwrap_err().to_string();
            assert!(e.contains("HOST/STACK"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_host_name_is_one_key_chunk() {
        let h = host_name();
        assert!(key_safe(&h), "{h}");
    }

    #[test]
    fn endpoints_are_checked_by_name() {
        assert_eq!(
            check_endpoint("--connect", "tcp/127.0.0.1:7447").unwrap(),
            "tcp/127.0.0.1:7447"
        );
        check_endpoint("--connect", "tcp/rig-7.lab:7447").unwrap();
        check_endpoint("--connect", "tcp/[::1]:7447").unwrap();
        for bad in [
            "",
            "127.0.0.1:7447",
            "udp/1.2.3.4:5",
            "tcp/1.2.3.4",
            "tcp/:5",
            "tcp/h:99999",
        ] {
            let e = check_endpoint("--connect", bad).unwrap_err().to_string();
            assert!(
                e.contains("tcp/HOST:PORT") && e.contains("--connect"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn sessions_listen_or_connect_only_where_told() {
        let c = SessionConfig::Listen(vec![DEFAULT_LISTEN.into()])
            .build()
            .unwrap();
        let text = format!("{c}");
        assert!(text.contains("127.0.0.1:7447"), "{text}");
        let c = SessionConfig::Connect(vec!["tcp/10.0.0.9:7447".into()])
            .build()
            .unwrap();
        let v: serde_json::Value = serde_json::from_str(&format!("{c}")).unwrap();
        assert_eq!(
            v["connect"]["endpoints"],
            serde_json::json!(["tcp/10.0.0.9:7447"])
        );
        assert_eq!(v["listen"]["endpoints"], serde_json::json!([]));
        assert_eq!(
            v["scouting"]["multicast"]["enabled"],
            serde_json::json!(false)
        );
    }

    #[test]
    fn a_config_that_asks_for_what_the_build_lacks_is_refused_by_name() {
        let p =
            std::env::temp_dir().join(format!("maglev-zenoh-lacks-{}.json5", std::process::id()));
        for (config, names) in [
            (
                r#"{ listen: { endpoints: ["tls/127.0.0.1:7448"] } }"#,
                "listen/endpoints \"tls/127.0.0.1:7448\"",
            ),
            (
                r#"{ transport: { auth: { usrpwd: { user: "a", password: "b" } } } }"#,
                "transport/auth/usrpwd/",
            ),
            (
                r#"{ transport: { link: { tls: { root_ca_certificate: "/x/ca.pem" } } } }"#,
                "transport/link/tls/root_ca_certificate",
            ),
            (
                r#"{ connect: { endpoints: ["unixsock-stream//tmp/z.sock"] } }"#,
                "connect/endpoints",
            ),
        ] {
            std::fs::write(&p, config).unwrap();
            let e = SessionConfig::File(p.clone())
                .build()
                .unwrap_err()
                .to_string();
            assert!(e.contains(names) && e.contains("lacks"), "{config}: {e}");
        }
        // A TCP peer with nothing beyond the build is taken as it is.
        std::fs::write(
            &p,
            r#"{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:17999"] } }"#,
        )
        .unwrap();
        assert!(SessionConfig::File(p.clone()).build().is_ok());
        std::fs::remove_file(&p).unwrap();
    }

    #[test]
    fn a_bad_config_file_is_refused_by_name() {
        let p = std::env::temp_dir().join(format!("maglev-zenoh-{}.json5", std::process::id()));
        std::fs::write(&p, "{ mode: \"nonsense\" }").unwrap();
        let e = SessionConfig::File(p.clone())
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a Zenoh config"), "{e}");
        std::fs::remove_file(&p).unwrap();
        let e = SessionConfig::File(p.clone())
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read"), "{e}");
    }
}
