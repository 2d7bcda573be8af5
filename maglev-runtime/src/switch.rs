//! Switching the controller of a running loop (`supervisor ctl controller
//! load`, `ctl set`). The supervisor sends the path of a controller file it
//! has checked; a loader thread makes the controller off the loop (the
//! file, the design, every allocation), the loop swaps it in at a
//! measurement boundary and hands the old one back to the loader to be
//! dropped there. The take-over is bumpless: the new controller's first
//! command equals the old one's last, and the difference fades
//! ([`TAKE_OVER_S`]). The loader says on stdout what it switched, for the
//! supervisor's events: `SWITCHED <n> <seq>` or `SWITCH-REFUSED <n>`.

use crossbeam::channel::{bounded, Receiver, RecvTimeoutError, Sender, TryRecvError};
use maglev::rigs::{CommandSample, Rig, MAX_OUTPUTS};
use maglev_bus::bus::CONTROLLER_SWITCH;
use maglev_bus::samples::ControllerSwitch;
use maglev_bus::{BusNode, Rx};
use std::io::Write as _;
use std::time::Duration;

/// The line the loader prints once a switch is done: `SWITCHED <n> <seq>`,
/// `seq` the first measurement the new controller answered.
pub const SWITCHED_WORD: &str = "SWITCHED";
/// The line it prints when it could not make the controller:
/// `SWITCH-REFUSED <n>` (the running controller goes on).
pub const SWITCH_REFUSED_WORD: &str = "SWITCH-REFUSED";

/// The difference between the old controller's last command and the new
/// one's first is added to the new one's commands and fades by e in this
/// time: slower than a tick, faster than the rigs' mechanics.
pub const TAKE_OVER_S: f64 = 0.05;

/// Switches that may be on their way at once.
const QUEUE: usize = 8;

// A load is sent once per switch; boxing it would allocate on the loop.
#[allow(clippy::large_enum_variant)]
enum Job<C> {
    Load(ControllerSwitch),
    /// The old controller, to drop off the loop, and what to report.
    Done {
        old: Box<C>,
        n: u64,
        seq: u64,
    },
}

struct Loaded<C> {
    switch: ControllerSwitch,
    /// `None`: it could not be made (said on stderr).
    ctrl: Option<Box<C>>,
}

/// How a controller of type `C` is made from a controller file.
pub type Make<R, C> = fn(&R, &str) -> anyhow::Result<C>;

/// The loop's side of switching, for controllers of type `C`.
pub struct Switcher<R: Rig, C> {
    requests: Rx<ControllerSwitch>,
    jobs: Sender<Job<C>>,
    loaded: Receiver<Loaded<C>>,
    /// The first measurements of the switches asked for and not swapped
    /// in or refused yet, oldest first (a ring of [`QUEUE`]).
    due: [u64; QUEUE],
    head: usize,
    in_flight: usize,
    take_over: TakeOver,
    last_sent: Option<R::Command>,
}

/// The fading difference of a take-over: after [`TakeOver::arm`], the next
/// command is moved onto the last one sent, and the difference fades by
/// `decay` a command.
#[derive(Debug, Clone, Copy)]
pub struct TakeOver {
    offset: [f64; MAX_OUTPUTS],
    decay: f64,
    /// The next command is the new controller's first.
    armed: bool,
    active: bool,
}

impl TakeOver {
    /// Fading by e in `time_s` at one command every `period_s`.
    pub fn new(period_s: f64, time_s: f64) -> TakeOver {
        TakeOver {
            offset: [0.0; MAX_OUTPUTS],
            decay: (-period_s / time_s).exp(),
            armed: false,
            active: false,
        }
    }

    /// A new controller took over: its first command is moved onto the
    /// last one sent.
    pub fn arm(&mut self) {
        self.armed = true;
    }

    /// The end of a take-over (the safe state was sent meanwhile).
    pub fn cancel(&mut self) {
        self.armed = false;
        self.active = false;
    }

    /// The command to send for `c`, given `last`, the last one sent.
    pub fn blend<C: CommandSample>(&mut self, last: Option<C>, c: C) -> C {
        if self.armed {
            self.armed = false;
            self.active = false;
            if let Some(last) = last.filter(|l| !l.is_safe() && !c.is_safe()) {
                let ((old, n), (new, _)) = (last.outputs(), c.outputs());
                for (o, (a, b)) in self.offset.iter_mut().zip(old.iter().zip(new)).take(n) {
                    *o = a - b;
                }
                self.active = self.offset[..n].iter().all(|v| v.is_finite());
            }
        }
        if !self.active || c.is_safe() {
            return c;
        }
        let (mut u, n) = c.outputs();
        for (v, o) in u.iter_mut().zip(self.offset.iter_mut()).take(n) {
            *v += *o;
            *o *= self.decay;
        }
        self.active = self.offset[..n].iter().any(|v| v.abs() > 1e-12);
        c.with_outputs(&u)
    }
}

impl<R: Rig, C: Send + 'static> Switcher<R, C> {
    /// Its subscription, and the loader thread, which makes controllers
    /// with `make` (started here, before the loop thread takes its
    /// real-time policy, which it does not share).
    pub fn new(rig: &R, node: &BusNode, make: Make<R, C>) -> anyhow::Result<Switcher<R, C>> {
        let requests = node.subscriber(CONTROLLER_SWITCH, 4)?;
        // Room for every switch on its way and the controllers it replaced.
        let (jobs, job_rx) = bounded(2 * QUEUE);
        let (loaded_tx, loaded) = bounded(1);
        let loader_rig = rig.clone();
        std::thread::Builder::new()
            .name("controller-loader".into())
            .spawn(move || loader(loader_rig, make, job_rx, loaded_tx))?;
        Ok(Switcher {
            requests,
            jobs,
            loaded,
            due: [0; QUEUE],
            head: 0,
            in_flight: 0,
            take_over: TakeOver::new(rig.period_s(), TAKE_OVER_S),
            last_sent: None,
        })
    }

    /// Hands new requests to the loader (each tick, with the drive).
    pub fn update(&mut self) -> anyhow::Result<()> {
        while let Some(sw) = self.requests.try_recv()? {
            // More than the queue holds at once are dropped: the
            // supervisor sends one per `ctl` request.
            if self.in_flight < QUEUE && self.jobs.try_send(Job::Load(sw)).is_ok() {
                self.due[(self.head + self.in_flight) % QUEUE] = sw.from_seq;
                self.in_flight += 1;
            }
        }
        Ok(())
    }

    /// Before measurement `seq` is stepped: swaps a controller made by now
    /// into `ctrl`, if one is due; in lock-step (`wait`) it waits for one
    /// due and still being made, so that the switch falls on `from_seq`
    /// whatever the machine's speed. False if it stopped waiting for a
    /// shutdown.
    pub fn before_step(&mut self, ctrl: &mut C, seq: u64, wait: bool) -> bool {
        while self.in_flight > 0 && seq >= self.due[self.head] {
            let got = if wait {
                match self.loaded.recv_timeout(Duration::from_millis(50)) {
                    Ok(l) => l,
                    Err(RecvTimeoutError::Timeout) if !maglev_bus::shutdown_requested() => continue,
                    Err(_) => return false,
                }
            } else {
                match self.loaded.try_recv() {
                    Ok(l) => l,
                    Err(TryRecvError::Empty) => return true,
                    Err(TryRecvError::Disconnected) => {
                        self.in_flight = 0;
                        return true;
                    }
                }
            };
            self.in_flight -= 1;
            self.head = (self.head + 1) % QUEUE;
            if let Some(mut fresh) = got.ctrl {
                std::mem::swap(ctrl, &mut *fresh);
                self.take_over.arm();
                // Dropped by the loader; should its queue be full, here.
                let _ = self.jobs.try_send(Job::Done {
                    old: fresh,
                    n: got.switch.n,
                    seq,
                });
            }
        }
        true
    }

    /// A command sent for the safe state (stale input): a take-over under
    /// way ends with it.
    pub fn safe_sent(&mut self, c: R::Command) {
        self.take_over.cancel();
        self.last_sent = Some(c);
    }

    /// The command to send for `c`, the controller's own: with the
    /// take-over's difference while it fades.
    pub fn blend(&mut self, c: R::Command) -> R::Command {
        let c = self.take_over.blend(self.last_sent, c);
        self.last_sent = Some(c);
        c
    }
}

/// Makes each controller asked for and drops each one replaced; ends when
/// the loop's side is dropped.
fn loader<R: Rig, C>(rig: R, make: Make<R, C>, jobs: Receiver<Job<C>>, loaded: Sender<Loaded<C>>) {
    let say = |line: String| {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{line}");
        let _ = out.flush();
    };
    for job in jobs {
        match job {
            Job::Load(switch) => {
                let made = match switch.path() {
                    Some(path) => make(&rig, path).map_err(|e| format!("{path}: {e:#}")),
                    None => Err("the path is not UTF-8".to_string()),
                };
                let ctrl = match made {
                    Ok(c) => Some(Box::new(c)),
                    Err(why) => {
                        eprintln!(
                            "control-proc: cannot switch to {why}; the running controller goes on"
                        );
                        say(format!("{SWITCH_REFUSED_WORD} {}", switch.n));
                        None
                    }
                };
                if loaded.send(Loaded { switch, ctrl }).is_err() {
                    return;
                }
            }
            Job::Done { old, n, seq } => {
                drop(old);
                say(format!("{SWITCHED_WORD} {n} {seq}"));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::suspension::SuspensionCommand;

    fn volts(v: f64) -> SuspensionCommand {
        SuspensionCommand {
            voltage_v: v,
            ..SuspensionCommand::default()
        }
    }

    #[test]
    fn a_take_over_starts_at_the_last_command_and_fades() {
        let mut t = TakeOver::new(2e-4, TAKE_OVER_S);
        // Not armed: commands pass.
        assert_eq!(t.blend(Some(volts(30.0)), volts(20.0)).voltage_v, 20.0);
        t.arm();
        let first = t.blend(Some(volts(30.0)), volts(20.0));
        assert_eq!(first.voltage_v, 30.0);
        // The 10 V difference fades by e in 50 ms: 250 commands at 5 kHz.
        let mut last = first;
        for _ in 0..250 {
            last = t.blend(Some(last), volts(20.0));
        }
        let want = 20.0 + 10.0 * (-1.0f64).exp();
        assert!((last.voltage_v - want).abs() < 0.03, "{}", last.voltage_v);
        // A safe command passes untouched, and ends the take-over.
        let safe = SuspensionCommand {
            safe: 1,
            ..volts(0.0)
        };
        assert_eq!(t.blend(Some(last), safe).voltage_v, 0.0);
        t.cancel();
        assert_eq!(t.blend(Some(last), volts(20.0)).voltage_v, 20.0);
    }

    #[test]
    fn a_take_over_after_the_safe_state_does_not_jump_to_it() {
        let mut t = TakeOver::new(2e-4, TAKE_OVER_S);
        t.arm();
        let safe = SuspensionCommand {
            safe: 1,
            ..volts(0.0)
        };
        assert_eq!(t.blend(Some(safe), volts(20.0)).voltage_v, 20.0);
        assert_eq!(t.blend(Some(volts(20.0)), volts(21.0)).voltage_v, 21.0);
    }
}
