//! The one `main` of the three child processes: it loads the rig (of any
//! kind), joins the stack and runs the role's loop on that rig's type.

use crate::child::{die_with_parent, ChildArgs};
use clap::Parser;
use maglev::rigs::registry::{AnyRig, RigVisitor};
use maglev::rigs::Rig;
use maglev_bus::{BusNode, StackName};

/// What a child process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Plant,
    Sensor,
    Control,
}

impl Role {
    /// The process's name, also its iceoryx2 node's.
    pub fn process(self) -> &'static str {
        match self {
            Role::Plant => "plant-proc",
            Role::Sensor => "sensor-proc",
            Role::Control => "control-proc",
        }
    }
}

/// A child's `main`: parses its command line, runs its role, and on error
/// prints the whole cause chain and exits with 1.
pub fn main(role: Role) -> ! {
    maglev_bus::quiet_iceoryx2();
    let args = ChildArgs::parse();
    match run(role, &args) {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            eprintln!("{}: {e:#}", role.process());
            std::process::exit(1);
        }
    }
}

/// Dies with the supervisor, takes SIGTERM as shutdown, loads the rig (of
/// any kind), joins the stack's bus and runs `role`'s loop on it.
pub fn run(role: Role, args: &ChildArgs) -> anyhow::Result<()> {
    die_with_parent();
    maglev_bus::install_shutdown_handler()?;
    let rig = AnyRig::load(&args.rig)?;
    let stack = StackName::new(&args.name)?;
    let node = BusNode::new(&stack, role.process())?;
    rig.visit(RoleRun {
        role,
        args,
        node: &node,
    })
}

struct RoleRun<'a> {
    role: Role,
    args: &'a ChildArgs,
    node: &'a BusNode,
}

impl RigVisitor for RoleRun<'_> {
    type Output = anyhow::Result<()>;

    fn visit<R: Rig>(self, rig: R) -> anyhow::Result<()> {
        match self.role {
            Role::Plant => crate::plant::run(&rig, self.args, self.node),
            Role::Sensor => crate::sensor::run(&rig, self.args, self.node),
            Role::Control => crate::control::run(&rig, self.args, self.node),
        }
    }
}
