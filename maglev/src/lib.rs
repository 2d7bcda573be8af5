//! Models, controllers and design of the maglev stack: no IPC, no OS calls,
//! so that every piece is testable on its own and in lock-step.

pub mod amplifier;
pub mod analysis;
pub mod bearing;
pub mod control;
pub mod lockstep;
pub mod lti;
pub mod pushpull;
pub mod record;
pub mod rig;
pub mod rigs;
pub mod sensors;
pub mod sim;
pub mod spec;
pub mod suspension;
pub mod tune;
