//! The tools built on the stack ([`maglev_stack`]), one concern each;
//! `main.rs` and its `commands` only parse the command line and call them.
//!
//! - Designs: `design_args` (the files of `supervisor design`, whose
//!   designs each rig's folder makes), `plot` (draws any figure a rig's
//!   tools describe, and the latency plots).
//! - The push-pull tuner: `tune`.
//! - Timing: the latency report and its baselines (`latency`, `baseline`).
//! - Watching and serving a stack: the monitor (`monitor`), the bridge that
//!   serves the telemetry to Foxglove and Zenoh (`bridge`), remote stacks
//!   over Zenoh (`remote`).
//! - A running stack's topics and their rates (`topic`).
//! - Many runs: parameter sweeps (`sweep`), kill-and-recover (`soak`).

pub mod baseline;
pub mod bridge;
pub mod cli;
pub mod design_args;
pub mod latency;
pub mod monitor;
pub mod plot;
pub mod remote;
pub mod soak;
pub mod sweep;
pub mod topic;
pub mod tune;

/// `supervisor --version`: the workspace's version, and the git commit it
/// was built from when the build could tell (`build.rs`).
pub const VERSION: &str = env!("SUPERVISOR_VERSION");
