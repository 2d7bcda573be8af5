//! Models, controllers and design of the maglev stack: no IPC, no OS calls,
//! so that every piece is testable on its own and in lock-step.
//!
//! Each rig is one folder under `rigs/`, reached by its path
//! (`maglev::rigs::suspension`); what every rig shares (the rig file's
//! common sections and errors, sensor parts, recordings, channels) sits
//! beside `rigs/`.

pub mod analysis;
pub mod channels;
pub mod figure;
pub mod lti;
pub mod record;
pub mod rig;
pub mod rigs;
pub mod sensor_parts;
pub mod spec;
