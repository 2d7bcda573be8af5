//! The iceoryx2 plumbing of the maglev stack: sample types, topics, clocks,
//! real-time setup and shutdown signals, shared by all four processes. The
//! loops themselves are `maglev-runtime`'s.
//!
//! Everything a control loop calls per tick (`Tx::send`, `Rx::latest`,
//! `Rx::wait`, `FixedRate::wait_next`) is free of allocation; errors
//! allocate only when they are built.

pub mod bus;
pub mod clock;
pub mod ctl;
pub mod error;
pub mod hops;
pub mod join;
pub mod rt;
pub mod samples;
pub mod signals;
pub mod stack;
pub mod stats;
pub mod wire;

pub use bus::{poll_until, quiet_iceoryx2, BusNode, Rx, Topic, Tx, Wake};
pub use clock::{monotonic_ns, sleep_until_ns, FixedRate, Slept, Tick};
pub use error::BusError;
pub use rt::{apply_rt, RtMode};
pub use samples::{Drive, LoopStats, Trigger};
pub use signals::{install_shutdown_handler, shutdown_requested};
pub use stack::{
    clean, footprint, leftovers, reclaim, CleanOnDrop, Footprint, Reclaimed, StackName,
    StackNameError,
};
