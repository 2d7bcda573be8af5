//! The supervisor's logic as a library; `main.rs` only parses the command
//! line.
//!
//! - [`stack`]: control of a running stack: start and watch the children,
//!   restart them, drive the run in either clock, record it, serve `ctl`
//!   and the telemetry, detach as a daemon.
//! - [`tools`]: what is built on top: designs and their reports and plots,
//!   the push-pull tuner, the latency report and its baselines, the monitor.
//!
//! Both are re-exported here by module name (`supervisor::run`, …).

pub mod log;
pub mod output;
pub mod progress;
pub mod stack;
pub mod tools;

pub use stack::{ctl, daemon, launch, placement, run, status, watch};
pub use tools::{
    baseline, bearing_compare, bearing_design, bearing_plot, design, design_args, hadamard_design,
    latency, monitor, plot, soak, sweep, tune,
};
