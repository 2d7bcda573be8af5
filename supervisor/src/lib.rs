//! The supervisor's logic as a library: starting a stack's processes,
//! driving a run in either clock, recording it, and the design report.
//! `main.rs` only parses the command line.

pub mod baseline;
pub mod bearing_compare;
pub mod bearing_design;
pub mod bearing_plot;
pub mod bearing_run;
pub mod ctl;
pub mod daemon;
pub mod design;
pub mod design_args;
pub mod hadamard_design;
pub mod latency;
pub mod launch;
pub mod monitor;
pub mod output;
pub mod plot;
pub mod run;
pub mod tune;
pub mod watch;
