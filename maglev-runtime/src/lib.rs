//! The loops of the stack, once, for every rig: each child process hands
//! its role (plant, sensor, controller) to [`role::main`], which loads the
//! rig, joins the stack, does the start handshake and runs the role's loop
//! in the clock the supervisor asked for:
//!
//! - lock-step: one tick at a time, gated by the supervisor's drive (the
//!   plant) or by the upstream sample (sensor, controller), every sample
//!   in order, as fast as the machine allows and bit-for-bit reproducible;
//! - real time: absolute deadlines on the monotonic clock (the plant, a
//!   timer-clocked sensor, a timer-triggered controller) or wake-ups on
//!   each sample (event), or polling (busy), with statistics, the plant's
//!   watchdog and the controller's stale-input safe state.
//!
//! Nothing inside a loop allocates, locks, logs or blocks beyond its wait.

pub mod child;
pub mod control;
pub mod own;
pub mod plant;
pub mod role;
pub mod sensor;
pub mod switch;

use child::ClockMode;
use maglev::rigs::Rig;
use maglev_bus::bus::BusPayload;
use maglev_bus::{BusError, BusNode, Topic, Tx};

/// A publisher on one of the lock-step chain's topics (drive, state,
/// measurement, command) for `clock`: in lock-step their receivers
/// [`maglev_bus::Rx::poll`], so a send wakes nobody.
pub fn chain_publisher<T: BusPayload>(
    node: &BusNode,
    topic: Topic<T>,
    clock: ClockMode,
) -> Result<Tx<T>, BusError> {
    let tx = node.publisher(topic)?;
    Ok(match clock {
        ClockMode::Lockstep => tx.without_wakeups(),
        ClockMode::Realtime => tx,
    })
}

/// The rig's state topic.
pub fn state_topic<R: Rig>() -> Topic<R::State> {
    Topic::new(R::TOPICS.state)
}

/// The rig's measurement topic.
pub fn measurement_topic<R: Rig>() -> Topic<R::Measurement> {
    Topic::new(R::TOPICS.measurement)
}

/// The rig's command topic.
pub fn command_topic<R: Rig>() -> Topic<R::Command> {
    Topic::new(R::TOPICS.command)
}

/// The rig's parameter topic, if its controller takes parameters.
pub fn param_topic<R: Rig>() -> Option<Topic<R::Param>> {
    R::TOPICS.param.map(Topic::new)
}
