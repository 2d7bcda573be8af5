//! Control of a running stack, as a library: the `supervisor` command and
//! its tools are built on it, and nothing here knows of them (the crate
//! boundary keeps it so).
//!
//! - The children's placement and start-up (`placement`, `launch`), the one
//!   driver of a run for every rig and clock (`run`), fault detection and
//!   the restart policy (`watch`), a controller changed while it runs
//!   (`switching`), touch-downs seen in the rows (`contacts`).
//! - The command channel (`ctl`, and `stop` on top of it), what a run tells
//!   its terminal (`status`), the detached daemon and its log (`daemon`,
//!   `logs`), the info file by which `list` finds a running stack (`info`).
//! - The recording, CSV or MCAP (`record`), and its conversion back
//!   (`export`).
//! - What this machine offers the real-time loops (`machine`).
//! - What every command shares: the exit codes and the typed error that
//!   carries one (`exit`), diagnostics (`log`), standard output that may be
//!   a closed pipe (`output`), progress of long work (`progress`).

pub mod clock;
pub mod contacts;
pub mod ctl;
pub mod daemon;
pub mod exit;
pub mod export;
pub mod info;
pub mod launch;
pub mod log;
pub mod logs;
pub mod machine;
pub mod mcap_file;
pub mod output;
pub mod placement;
pub mod progress;
pub mod proto;
pub mod record;
pub mod run;
pub mod status;
pub mod switching;
pub mod watch;

pub use exit::Exit;

/// The stack name every subcommand uses without `--name` and without
/// [`STACK_ENV`].
pub const DEFAULT_STACK: &str = "maglev";

/// The environment variable whose value, when set, is the stack name of
/// every subcommand without `--name`: a shell, a CI job or a tmux pane
/// sets its stack once.
pub const STACK_ENV: &str = "MAGLEV_STACK";
