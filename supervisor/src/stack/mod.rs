//! Control of a running stack: the children's placement and start-up
//! (`placement`, `launch`), the one driver of a run for every rig (`run`),
//! fault detection and the restart policy (`watch`), the command channel
//! (`ctl`, and `stop` on top of it), the detached daemon and its log
//! (`daemon`, `logs`), and the info file by which `list` finds a running
//! stack (`info`). Nothing here imports
//! [`crate::tools`].

pub mod ctl;
pub mod daemon;
pub mod info;
pub mod launch;
pub mod logs;
pub mod placement;
pub mod run;
pub mod watch;
