//! Control of a running stack: the children's placement and start-up
//! (`placement`, `launch`), the one driver of a run for every rig (`run`),
//! fault detection and the restart policy (`watch`), the command channel
//! (`ctl`), what a run tells its terminal (`status`) and the detached
//! daemon (`daemon`). Nothing here imports
//! [`crate::tools`].

pub mod ctl;
pub mod daemon;
pub mod launch;
pub mod placement;
pub mod run;
pub mod status;
pub mod watch;
