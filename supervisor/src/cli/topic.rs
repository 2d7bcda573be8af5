//! `supervisor topic list | hz TOPIC`: a running stack's topics, and how
//! often one is published.

use maglev::rig::RigKind;
use maglev::rigs::registry::{AnyRig, RigVisitor};
use maglev::rigs::Rig;
use maglev_bus::StackName;
use maglev_stack::{DEFAULT_STACK, STACK_ENV};
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct TopicCmd {
    #[command(subcommand)]
    pub what: TopicWhat,
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true, global = true)]
    pub name: String,
    /// One JSON document instead of the table.
    #[arg(long, global = true)]
    pub json: bool,
}

#[derive(Debug, clap::Subcommand)]
pub enum TopicWhat {
    /// Every topic of the stack: name, publisher, payload type and size.
    List,
    /// How often TOPIC is published, counted by a subscriber of its own.
    Hz {
        topic: String,
        /// Seconds to count for.
        #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
        duration: f64,
    },
}

impl TopicCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let stack = StackName::new(&self.name)?;
        let Some(info) = maglev_stack::info::running(&stack) else {
            return Err(maglev_stack::ctl::not_running(&self.name));
        };
        let Some(kind) = RigKind::ALL.into_iter().find(|k| k.as_str() == info.kind) else {
            anyhow::bail!(
                "stack {stack} runs a rig of kind '{}', which this supervisor does not know",
                info.kind
            );
        };
        let duration = match &self.what {
            TopicWhat::Hz { duration, .. } => {
                Some(maglev::spec::check_seconds("--duration", *duration)?)
            }
            TopicWhat::List => None,
        };
        AnyRig::built_in_of(kind)?.visit(Shown {
            cmd: &self,
            stack: &stack,
            duration,
        })
    }
}

/// The subcommand on a rig of the stack's kind.
struct Shown<'a> {
    cmd: &'a TopicCmd,
    stack: &'a StackName,
    duration: Option<Duration>,
}

impl RigVisitor for Shown<'_> {
    type Output = anyhow::Result<()>;

    fn visit<R: Rig>(self, _rig: R) -> anyhow::Result<()> {
        match (&self.cmd.what, self.duration) {
            (TopicWhat::Hz { topic, .. }, Some(d)) => {
                let rate = crate::topic::hz::<R>(self.stack, topic, d)?;
                if self.cmd.json {
                    maglev_stack::output::json(&serde_json::to_value(&rate)?)
                } else {
                    maglev_stack::output::println(&format!(
                        "{}: {:.1} Hz ({} samples in {:.2} s)",
                        rate.topic, rate.rate_hz, rate.samples, rate.seconds
                    ))
                }
            }
            _ => {
                let topics = crate::topic::topics::<R>();
                if self.cmd.json {
                    maglev_stack::output::json(&serde_json::json!({
                        "stack": self.stack.as_str(),
                        "kind": R::KIND.as_str(),
                        "topics": topics,
                    }))
                } else {
                    maglev_stack::output::print(&crate::topic::list_text(&topics))
                }
            }
        }
    }
}
