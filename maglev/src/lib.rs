//! Models, controllers and design of the maglev stack: no IPC, no OS calls,
//! so that every piece is testable on its own and in lock-step.
//!
//! Each rig is one folder under `rigs/`; the names below the rigs' are
//! their modules, re-exported here by the names the rest of the workspace
//! uses.

pub mod analysis;
pub mod channels;
pub mod lti;
pub mod record;
pub mod rig;
pub mod rigs;
pub mod spec;

pub use rigs::bearing;
pub use rigs::pushpull;
pub use rigs::pushpull::tune;
pub use rigs::suspension::model as suspension;
pub use rigs::suspension::{amplifier, control, sensors, sim};
