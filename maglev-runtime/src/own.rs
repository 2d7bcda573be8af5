//! A controller of one's own in Rust, as its own small binary on the
//! runtime's [`Controller`] trait: `supervisor run --controller-cmd
//! PROGRAM` starts it in control-proc's place, with the stack in its
//! environment (`maglev::rigs::contract::env`), and it runs the same loop
//! control-proc runs (the handshake, the lock-step rule, the stale-input
//! safe state, the statistics).
//!
//! ```no_run
//! # use maglev::rigs::suspension::SuspensionRig;
//! # fn make(rig: &SuspensionRig) -> anyhow::Result<maglev::rigs::suspension::runtime::SuspensionControl> { unimplemented!() }
//! fn main() {
//!     maglev_runtime::own::main(SuspensionRig::load, make)
//! }
//! ```

use crate::child::{die_with_parent, ChildArgs, ClockMode};
use anyhow::{bail, Context};
use maglev::rig::RigError;
use maglev::rigs::contract::env;
use maglev::rigs::{Controller, Rig};
use maglev_bus::{BusNode, RtMode, StackName, Trigger};

/// Runs the controller `make` makes for the rig `load` loads (the file the
/// stack names), until the run ends; exits 0, or 1 with the cause.
pub fn main<R, C>(
    load: impl FnOnce(&str) -> Result<R, RigError>,
    make: impl FnOnce(&R) -> anyhow::Result<C>,
) -> !
where
    R: Rig,
    C: Controller<R> + Send + 'static,
{
    maglev_bus::quiet_iceoryx2();
    match run(load, make) {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            eprintln!("controller: {e:#}");
            std::process::exit(1);
        }
    }
}

fn run<R, C>(
    load: impl FnOnce(&str) -> Result<R, RigError>,
    make: impl FnOnce(&R) -> anyhow::Result<C>,
) -> anyhow::Result<()>
where
    R: Rig,
    C: Controller<R> + Send + 'static,
{
    let var = |name: &str| {
        std::env::var(name).with_context(|| {
            format!(
                "{name} is not set: this program is a controller the stack starts; run it with \
                 `supervisor run --controller-cmd PROGRAM`"
            )
        })
    };
    let clock = match var(env::CLOCK)?.as_str() {
        "lockstep" => ClockMode::Lockstep,
        "realtime" => ClockMode::Realtime,
        other => bail!("{}={other}: neither lockstep nor realtime", env::CLOCK),
    };
    let args = ChildArgs {
        rig: var(env::RIG)?,
        name: var(env::STACK)?,
        clock,
        seed: None,
        // The supervisor placed the process (core, SCHED_FIFO); the loop
        // locks its memory and says what it could not do.
        rt: RtMode::Warn,
        priority: None,
        cpu: None,
        trigger: Trigger::Event,
        controller: None,
    };
    die_with_parent();
    maglev_bus::install_shutdown_handler()?;
    let rig = load(&args.rig)?;
    let stack = StackName::new(&args.name)?;
    let node = BusNode::new(&stack, "controller")?;
    let ctrl = make(&rig)?;
    crate::control::run_with(&rig, &args, &node, ctrl, |_, _| {
        bail!("a controller of one's own takes no controller file")
    })
}
