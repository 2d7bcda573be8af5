//! Control of a running stack: the children's placement and start-up
//! (`placement`, `launch`), the one driver of a run for every rig (`run`),
//! fault detection and the restart policy (`watch`), the command channel
//! (`ctl`, and `stop` on top of it), what a run tells its terminal
//! (`status`), the detached daemon and its log (`daemon`, `logs`), the
//! info file by which `list` finds a running stack (`info`), the
//! recording, CSV or MCAP (`record`), and its conversion back (`export`).
//! Nothing here imports
//! [`crate::tools`].

pub mod ctl;
pub mod daemon;
pub mod export;
pub mod info;
pub mod launch;
pub mod logs;
pub mod placement;
pub mod record;
pub mod run;
pub mod status;
pub mod switching;
pub mod watch;
