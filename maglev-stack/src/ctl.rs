//! `supervisor ctl`: the words a user types, the request they become, and
//! what the running supervisor does with it. A request that is malformed,
//! unknown or outside the rig's limits is refused and changes nothing.

use crate::exit::Exit;
use crate::launch::CHILDREN;
use anyhow::bail;
use maglev::rigs::Rig;
use maglev::spec::{format_quantity, parse_quantity, Dimension};
use maglev_bus::ctl::{kind, CtlRequest};

/// The usage line, for errors.
pub const USAGE: &str = "supervisor ctl [--name STACK] status [--json] | setpoint 5.5mm | force 2N | stop | restart plant-proc|sensor-proc|control-proc | controller [load FILE] | set PATH VALUE";

/// Parses the words after `supervisor ctl` into a request.
pub fn parse(words: &[String]) -> anyhow::Result<CtlRequest> {
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    let req = |k, target, value| CtlRequest {
        kind: k,
        target,
        value,
        ..CtlRequest::default()
    };
    let with_text = |k, value, text: &str| {
        CtlRequest::with_text(k, value, text).ok_or_else(|| {
            anyhow::anyhow!(
                "'{text}' is longer than {} bytes",
                maglev_bus::ctl::REQUEST_TEXT
            )
        })
    };
    Ok(match w.as_slice() {
        ["status"] => req(kind::STATUS, 0, 0.0),
        // `target` 1: the answer as one JSON object.
        ["status", "--json"] | ["--json", "status"] => req(kind::STATUS, 1, 0.0),
        ["stop"] => req(kind::STOP, 0, 0.0),
        ["setpoint", v] => req(kind::SETPOINT, 0, parse_quantity(v, Dimension::Length)?),
        ["force", v] => req(kind::FORCE, 0, parse_quantity(v, Dimension::Force)?),
        ["restart", p] => match CHILDREN.iter().position(|c| c == p) {
            Some(i) => req(kind::RESTART, i as u32, 0.0),
            None => bail!(
                "unknown process '{p}': restart one of {}",
                CHILDREN.join(", ")
            ),
        },
        ["controller"] => req(kind::CONTROLLER, 0, 0.0),
        ["controller", "load", file] => {
            // The supervisor reads it: a path from here, not from its
            // working directory.
            let path = std::path::absolute(file)
                .map_err(|e| anyhow::anyhow!("controller load {file}: {e}"))?;
            let Some(path) = path.to_str() else {
                bail!("controller load {file}: the path is not UTF-8");
            };
            with_text(kind::CONTROLLER_LOAD, 0.0, path)?
        }
        ["set", path, value] => {
            let v: f64 = value.parse().map_err(|_| {
                anyhow::anyhow!("set {path} {value}: the value is not a number (give it in SI units: `set law.k 2.5e4`)")
            })?;
            if !v.is_finite() {
                bail!("set {path} {value}: the value is not a finite number");
            }
            with_text(kind::SET, v, path)?
        }
        [] => bail!("no command given; usage: {USAGE}"),
        _ => bail!("unknown command '{}'; usage: {USAGE}", w.join(" ")),
    })
}

/// The words [`parse`] reads as `req`, for a request it makes; `None`
/// for one it cannot (an unknown kind or process number).
pub fn words(req: &CtlRequest) -> Option<Vec<String>> {
    let w = match req.kind {
        kind::STATUS if req.target == 1 => vec!["status".to_string(), "--json".to_string()],
        kind::STATUS => vec!["status".to_string()],
        kind::STOP => vec!["stop".to_string()],
        kind::SETPOINT => vec![
            "setpoint".to_string(),
            format_quantity(req.value, Dimension::Length),
        ],
        kind::FORCE => vec![
            "force".to_string(),
            format_quantity(req.value, Dimension::Force),
        ],
        kind::RESTART => vec![
            "restart".to_string(),
            CHILDREN.get(req.target as usize)?.to_string(),
        ],
        kind::CONTROLLER => vec!["controller".to_string()],
        kind::CONTROLLER_LOAD => vec![
            "controller".to_string(),
            "load".to_string(),
            req.text()?.to_string(),
        ],
        kind::SET => vec![
            "set".to_string(),
            req.text()?.to_string(),
            format!("{:?}", req.value),
        ],
        _ => return None,
    };
    Some(w)
}

/// What an accepted request changes.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// `true`: as JSON.
    Status(bool),
    Setpoint(f64),
    Force(f64),
    Stop,
    Restart(usize),
    /// What controller runs.
    Controller,
    /// Switch to the controller file at this absolute path.
    ControllerLoad(String),
    /// Set the number at this TOML path of the running controller file.
    Set(String, f64),
}

/// What a rig lets `ctl` (and the command line) set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// The rig's kind, for messages.
    pub rig: &'static str,
    /// The open interval a setpoint may take, m; `None`: no setpoint.
    pub reference: Option<(f64, f64)>,
    /// The largest |force|, N; `None`: no force.
    pub force: Option<f64>,
}

impl Limits {
    pub fn of<R: Rig>(rig: &R) -> Limits {
        Limits {
            rig: R::KIND.as_str(),
            reference: rig.reference_range(),
            force: rig.force_limit(),
        }
    }

    /// The one check of an external force, N, for `ctl force` and for
    /// every value of `run --force`: a number, on a rig that takes one,
    /// within the rig's limit.
    pub fn check_force(&self, force_n: f64) -> Result<f64, String> {
        match self.force {
            _ if !force_n.is_finite() => Err("the force is not a number".into()),
            None => Err(format!("the {} rig takes no external force", self.rig)),
            Some(limit) if force_n.abs() > limit => Err(format!(
                "force {force_n:.1} N exceeds ±{limit:.0} N, the {} rig's limit",
                self.rig
            )),
            Some(_) => Ok(force_n),
        }
    }
}

/// Checks a request against the rig, as the supervisor receives it (a
/// client of another build could send anything).
pub fn decide(req: &CtlRequest, limits: &Limits) -> Result<Change, String> {
    let rig = limits.rig;
    match req.kind {
        kind::STATUS => Ok(Change::Status(req.target == 1)),
        kind::STOP => Ok(Change::Stop),
        kind::SETPOINT if !req.value.is_finite() => Err("refused: the setpoint is not a number".into()),
        kind::SETPOINT => match limits.reference {
            None => Err(format!("refused: the {rig} rig takes no setpoint; nothing changed")),
            Some((lo, hi)) if req.value <= lo || req.value >= hi => Err(format!(
                "refused: setpoint {:.3} mm lies outside the gap ({:.3} mm at the magnet face to {:.3} mm on the support); nothing changed",
                req.value * 1e3,
                lo * 1e3,
                hi * 1e3
            )),
            Some(_) => Ok(Change::Setpoint(req.value)),
        },
        kind::FORCE => limits
            .check_force(req.value)
            .map(Change::Force)
            .map_err(|e| format!("refused: {e}; nothing changed")),
        kind::RESTART if (req.target as usize) < CHILDREN.len() => Ok(Change::Restart(req.target as usize)),
        kind::RESTART => Err(format!("refused: no process number {}", req.target)),
        kind::CONTROLLER => Ok(Change::Controller),
        kind::CONTROLLER_LOAD => match req.text() {
            Some(p) if std::path::Path::new(p).is_absolute() => Ok(Change::ControllerLoad(p.to_string())),
            _ => Err("refused: the controller file's path is not an absolute UTF-8 path; nothing changed".into()),
        },
        kind::SET if !req.value.is_finite() => Err("refused: the value is not a number; nothing changed".into()),
        kind::SET => match req.text() {
            Some(p) if !p.is_empty() => Ok(Change::Set(p.to_string(), req.value)),
            _ => Err("refused: no path to set; nothing changed".into()),
        },
        other => Err(format!("refused: unknown request kind {other}; this supervisor knows: {USAGE}")),
    }
}

/// `supervisor ctl --name NAME WORDS…`: sends the request to the running
/// stack and returns its answer (`true`: done, `false`: refused).
pub fn send(name: &str, words: &[String]) -> anyhow::Result<(bool, String)> {
    let req = parse(words)?;
    let stack = maglev_bus::StackName::new(name)?;
    // Attaching to a stack that does not run would create its files;
    // another user's is refused with the path that refused.
    if !maglev_bus::stack::accessible(&stack)? {
        return Err(not_running(name));
    }
    // A stack still starting answers once its children run.
    crate::info::wait_running(&stack, std::time::Duration::from_secs(15));
    let node = maglev_bus::BusNode::new(&stack, &format!("ctl-{}", std::process::id()))?;
    let client = maglev_bus::ctl::CtlClient::new(&node)?;
    match client.call(req, std::time::Duration::from_secs(3))? {
        Some(r) => Ok((r.ok != 0, r.text().to_string())),
        None => Err(Exit::NoStack.error(format!(
            "no answer from stack '{name}' within 3 s: is its supervisor running (and not stopped)?"
        ))),
    }
}

/// "No stack named NAME is running": [`Exit::NoStack`].
pub fn not_running(name: &str) -> anyhow::Error {
    Exit::NoStack.error(format!(
        "no stack named '{name}' is running here: start one with `supervisor run --name {name}`"
    ))
}

/// What [`stop`] stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct Stopped {
    /// The supervisor's pid, when its info file named it.
    pub pid: Option<u32>,
    /// How long it took to be gone.
    pub waited: std::time::Duration,
}

/// `supervisor stop --name NAME`: `ctl stop`, then waits until the stack's
/// supervisor is gone (its process, else the stack's files), at most
/// `timeout`. No such stack: [`Exit::NoStack`]; one still there after
/// `timeout`: [`Exit::Failed`].
pub fn stop(name: &str, timeout: std::time::Duration) -> anyhow::Result<Stopped> {
    use std::time::{Duration, Instant};
    let stack = maglev_bus::StackName::new(name)?;
    let info = crate::info::running(&stack);
    let started = Instant::now();
    let (ok, text) = send(name, &["stop".to_string()])?;
    if !ok {
        return Err(Exit::Failed.error(format!("stack '{name}' refused to stop: {text}")));
    }
    let pid = info.as_ref().map(|i| i.pid);
    let gone = || match &info {
        Some(i) => crate::info::check_alive(i).is_err(),
        None => !maglev_bus::stack::accessible(&stack).unwrap_or(false),
    };
    while !gone() {
        if started.elapsed() > timeout {
            return Err(Exit::Failed.error(format!(
                "stack '{name}'{} did not end within {:.0} s of `ctl stop`",
                pid.map(|p| format!(" (supervisor pid {p})"))
                    .unwrap_or_default(),
                timeout.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(Stopped {
        pid,
        waited: started.elapsed(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_string).collect()
    }

    #[test]
    fn words_become_requests_or_clear_errors() {
        assert_eq!(
            parse(&words("setpoint 5.5mm")).unwrap(),
            CtlRequest {
                kind: kind::SETPOINT,
                target: 0,
                value: 0.0055,
                ..CtlRequest::default()
            }
        );
        assert_eq!(parse(&words("force 2N")).unwrap().value, 2.0);
        assert_eq!(parse(&words("restart control-proc")).unwrap().target, 2);
        assert_eq!(parse(&words("status")).unwrap().kind, kind::STATUS);
        assert_eq!(parse(&words("status --json")).unwrap().target, 1);
        for (bad, says) in [
            ("setpoint 5.5", "length"),
            ("setpoint 5.5N", "length"),
            ("force 2mm", "force"),
            ("restart control", "unknown process"),
            ("jump", "unknown command"),
            ("", "no command"),
            ("setpoint", "unknown command"),
        ] {
            let e = parse(&words(bad)).unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn controller_words_carry_an_absolute_path_or_a_toml_path_and_a_number() {
        let load = parse(&words("controller load k.toml")).unwrap();
        assert_eq!(load.kind, kind::CONTROLLER_LOAD);
        let path = load.text().unwrap();
        assert!(path.starts_with('/') && path.ends_with("/k.toml"), "{path}");
        let set = parse(&words("set law.k 2.5e4")).unwrap();
        assert_eq!(
            (set.kind, set.text(), set.value),
            (kind::SET, Some("law.k"), 2.5e4)
        );
        assert_eq!(parse(&words("controller")).unwrap().kind, kind::CONTROLLER);
        // What a remote client sends is what it parsed.
        for w in [
            "controller",
            "controller load /x/k.toml",
            "set law.kv 400.0",
        ] {
            let req = parse(&words(w)).unwrap();
            assert_eq!(super::words(&req).unwrap().join(" "), w);
        }
        for (bad, says) in [
            ("set law.k", "unknown command"),
            ("set law.k fast", "not a number"),
            ("set law.k NaN", "not a finite number"),
            ("controller load", "unknown command"),
        ] {
            let e = parse(&words(bad)).unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
        let long = format!("controller load /{}", "x".repeat(600));
        assert!(parse(&words(&long))
            .unwrap_err()
            .to_string()
            .contains("longer than 512"));
        let limits =
            &Limits::of(&maglev::rigs::suspension::SuspensionRig::load("suspension").unwrap());
        assert_eq!(decide(&set, limits), Ok(Change::Set("law.k".into(), 2.5e4)));
        let relative = CtlRequest::with_text(kind::CONTROLLER_LOAD, 0.0, "k.toml").unwrap();
        assert!(decide(&relative, limits)
            .unwrap_err()
            .contains("not an absolute"));
    }

    #[test]
    fn the_supervisor_refuses_what_the_rig_cannot_do() {
        let rig =
            &Limits::of(&maglev::rigs::suspension::SuspensionRig::load("suspension").unwrap());
        let r = |k, v| CtlRequest {
            kind: k,
            target: 0,
            value: v,
            ..CtlRequest::default()
        };
        assert_eq!(
            decide(&r(kind::SETPOINT, 0.0055), rig),
            Ok(Change::Setpoint(0.0055))
        );
        for v in [0.0001, 0.012, 0.013, -1.0, f64::NAN] {
            let e = decide(&r(kind::SETPOINT, v), rig).unwrap_err();
            assert!(e.starts_with("refused"), "{v}: {e}");
        }
        assert!(decide(&r(kind::FORCE, 1e4), rig).is_err());
        assert_eq!(decide(&r(kind::FORCE, -2.0), rig), Ok(Change::Force(-2.0)));
        assert!(decide(
            &CtlRequest {
                kind: kind::RESTART,
                target: 7,
                value: 0.0,
                ..CtlRequest::default()
            },
            rig
        )
        .is_err());
        assert!(decide(&r(99, 0.0), rig)
            .unwrap_err()
            .contains("unknown request"));
        // The bearing takes neither; the push-pull axis a force only.
        let bearing = Limits::of(&maglev::rigs::bearing::BearingRig::built_in().unwrap());
        for k in [kind::SETPOINT, kind::FORCE] {
            let e = decide(&r(k, 0.001), &bearing).unwrap_err();
            assert!(e.contains("bearing rig takes no"), "{e}");
        }
        let pushpull = Limits::of(&maglev::rigs::pushpull::PushPullRig::built_in().unwrap());
        assert!(decide(&r(kind::SETPOINT, 0.0), &pushpull).is_err());
        assert_eq!(
            decide(&r(kind::FORCE, 0.5), &pushpull),
            Ok(Change::Force(0.5))
        );
    }
}
