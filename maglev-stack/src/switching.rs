//! What controller a run's control-proc runs, and switching it while the
//! run goes on (`ctl controller`, `ctl controller load FILE`, `ctl set PATH
//! VALUE`). A file is checked as `run --controller` checks it (the rig's
//! own loader, the closed loop with the linearised plant) before anything
//! changes; it is kept as a snapshot in the stack's root, which
//! control-proc loads off its loop and swaps in bumplessly
//! (`maglev_runtime::switch`), and which a restarted control-proc starts
//! from. Each switch is an event once control-proc says it is done.

use crate::launch::{Children, CHILDREN, CONTROL_SLOT};
use crate::watch::{Event, EventKind};
use maglev::rigs::{ControllerChoice, Rig};
use maglev_bus::samples::ControllerSwitch;
use maglev_bus::{StackName, Tx};
use maglev_runtime::switch::{SWITCHED_WORD, SWITCH_REFUSED_WORD};

/// What control-proc runs.
#[derive(Debug, Clone, PartialEq)]
pub enum Running {
    /// The rig's built-in controller.
    BuiltIn,
    /// A controller file: what it is (`the controller file PATH`, or a
    /// file with a value set), and the snapshot control-proc loads.
    File { what: String, snapshot: String },
    /// A controller of one's own (`--controller-cmd`).
    Command(String),
}

impl Running {
    fn describe(&self) -> String {
        match self {
            Running::BuiltIn => "the rig's built-in controller".into(),
            Running::File { what, .. } => what.clone(),
            Running::Command(c) => format!("the controller command `{c}` (--controller-cmd)"),
        }
    }
}

/// A switch sent and not yet done.
#[derive(Debug, Clone)]
struct Pending {
    n: u64,
    to: Running,
}

/// The run's controller and its switches.
pub struct Switching {
    tx: Tx<ControllerSwitch>,
    stack: StackName,
    pub running: Running,
    /// Since when it runs, s of run time (`None`: since the start).
    since_s: Option<f64>,
    sent: u64,
    pending: Vec<Pending>,
}

impl Switching {
    pub fn new(tx: Tx<ControllerSwitch>, stack: StackName, running: Running) -> Switching {
        Switching {
            tx,
            stack,
            running,
            since_s: None,
            sent: 0,
            pending: Vec::new(),
        }
    }

    /// The controller file that runs (its snapshot), if one does.
    pub fn file(&self) -> Option<String> {
        match &self.running {
            Running::File { snapshot, .. } => Some(snapshot.clone()),
            Running::BuiltIn | Running::Command(_) => None,
        }
    }

    /// `ctl controller`: what runs, since when, and what is on its way.
    pub fn status(&self) -> String {
        let since = match self.since_s {
            None => "since the start".to_string(),
            Some(t) => format!("since {t:.3} s"),
        };
        let mut s = format!("control-proc runs {} {since}", self.running.describe());
        for p in &self.pending {
            s += &format!("; switch {} to {} is on its way", p.n, p.to.describe());
        }
        s
    }

    /// `ctl controller load PATH`: checks the file against the rig and
    /// sends the switch from measurement `from_seq` on. Err: refused,
    /// nothing changed.
    pub fn load<R: Rig>(
        &mut self,
        rig: &R,
        path: &str,
        from_seq: u64,
        children: &mut Children,
    ) -> Result<String, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("refused: cannot read {path}: {e}; nothing changed"))?;
        self.switch_to(
            rig,
            format!("the controller file {path}"),
            &text,
            from_seq,
            children,
        )
    }

    /// `ctl set PATH VALUE`: the running controller file (the built-in
    /// one's file, where the rig writes one) with the number at `path`
    /// set, checked and switched to as a file is.
    pub fn set<R: Rig>(
        &mut self,
        rig: &R,
        path: &str,
        value: f64,
        from_seq: u64,
        children: &mut Children,
    ) -> Result<String, String> {
        let (text, origin) = match &self.running {
            Running::Command(_) => return Err(self.not_ours()),
            Running::File { what, snapshot } => (
                std::fs::read_to_string(snapshot)
                    .map_err(|e| format!("refused: cannot read {snapshot}: {e}; nothing changed"))?,
                what.clone(),
            ),
            Running::BuiltIn => match rig.controller_file() {
                Ok(Some(t)) => (t, Running::BuiltIn.describe()),
                Ok(None) => {
                    return Err(format!(
                        "refused: the {} rig's built-in controller has no file form to set a value in; load a controller file first (`ctl controller load FILE`); nothing changed",
                        R::KIND.as_str()
                    ))
                }
                Err(e) => return Err(format!("refused: {e:#}; nothing changed")),
            },
        };
        let mut table: toml::Table = toml::from_str(&text)
            .map_err(|e| format!("refused: the running controller file does not parse: {e}"))?;
        maglev::rigs::registry::set_number(&mut table, path, value)
            .map_err(|e| format!("refused: {e}; nothing changed"))?;
        let changed = toml::to_string(&table)
            .map_err(|e| format!("refused: cannot write the changed file: {e}"))?;
        let what = format!("{origin} with {path} = {}", maglev::spec::show(value));
        self.switch_to(rig, what, &changed, from_seq, children)
    }

    fn not_ours(&self) -> String {
        format!(
            "refused: control-proc's place is {}: change the controller there; nothing changed",
            self.running.describe()
        )
    }

    fn switch_to<R: Rig>(
        &mut self,
        rig: &R,
        what: String,
        text: &str,
        from_seq: u64,
        children: &mut Children,
    ) -> Result<String, String> {
        if let Running::Command(_) = self.running {
            return Err(self.not_ours());
        }
        let n = self.sent + 1;
        let name = format!("controller-{n}.toml");
        let snapshot = crate::launch::snapshot(&self.stack, &name, text)
            .map_err(|e| format!("refused: {e:#}; nothing changed"))?;
        let refuse = |why: String| {
            let _ = std::fs::remove_file(&snapshot);
            why
        };
        rig.controller(&ControllerChoice {
            file: Some(snapshot.clone()),
        })
        .map_err(|e| refuse(format!("refused: {what}: {e:#}; nothing changed")))?;
        let switch = ControllerSwitch::new(n, from_seq, &snapshot).ok_or_else(|| {
            refuse(format!(
                "refused: the stack's root path {snapshot} is too long"
            ))
        })?;
        self.tx
            .send(&switch)
            .map_err(|e| refuse(format!("refused: cannot send the switch: {e}")))?;
        self.sent = n;
        // A control-proc started from now on starts with it.
        children.set_controller(Some(snapshot.clone()));
        self.pending.push(Pending {
            n,
            to: Running::File {
                what: what.clone(),
                snapshot,
            },
        });
        Ok(format!(
            "switching to {what} from tick {from_seq} (switch {n}), bumplessly; `ctl controller` says when it runs"
        ))
    }

    /// control-proc's lines about switches, read by the children's
    /// [`Children::poll_started`]: the events of those done (at
    /// run time `seq × period_s`) or refused (at `now_s`; a control-proc
    /// started later then starts with what runs).
    pub fn lines(
        &mut self,
        period_s: f64,
        now_s: f64,
        children: &mut Children,
        events: &mut Vec<Event>,
    ) {
        for line in children.take_switch_lines() {
            let mut w = line.split_whitespace();
            let (word, n, seq) = (
                w.next(),
                w.next().and_then(|n| n.parse::<u64>().ok()),
                w.next().and_then(|s| s.parse::<u64>().ok()),
            );
            let Some(i) = n.and_then(|n| self.pending.iter().position(|p| p.n == n)) else {
                continue;
            };
            let p = self.pending.remove(i);
            let event = |t_s: f64, what: String| Event {
                t_s,
                process: CHILDREN[CONTROL_SLOT],
                kind: EventKind::Controller,
                what,
            };
            match (word, seq) {
                (Some(SWITCHED_WORD), Some(seq)) => {
                    let t = seq as f64 * period_s;
                    events.push(event(
                        t,
                        format!(
                            "switched to {} at tick {seq} (switch {})",
                            p.to.describe(),
                            p.n
                        ),
                    ));
                    self.running = p.to;
                    self.since_s = Some(t);
                }
                (Some(SWITCH_REFUSED_WORD), _) => {
                    children.set_controller(self.file());
                    events.push(event(
                        now_s,
                        format!(
                            "switch {} to {} failed in control-proc (see its message); the running controller goes on",
                            p.n,
                            p.to.describe()
                        ),
                    ));
                }
                _ => {}
            }
        }
    }
}
