//! `supervisor topic list | hz TOPIC | echo TOPIC`: a running stack's
//! topics, how often one is published, and what it carries.

use crate::topic::Layout;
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
    /// JSON instead of text: one document (list, hz), one line per sample
    /// (echo).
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
    /// Print each sample of TOPIC by its fields' names as it arrives
    /// (statistics topics: their quantiles), until Ctrl-C, --count or
    /// --duration.
    Echo {
        topic: String,
        /// Stop after this many samples.
        #[arg(long, allow_hyphen_values = true)]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long, allow_hyphen_values = true)]
        duration: Option<f64>,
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
            TopicWhat::Hz { duration, .. }
            | TopicWhat::Echo {
                duration: Some(duration),
                ..
            } => Some(maglev::spec::check_seconds("--duration", *duration)?),
            TopicWhat::Echo { count: Some(0), .. } => {
                anyhow::bail!("--count 0: echo at least one sample, or leave --count out")
            }
            TopicWhat::List | TopicWhat::Echo { .. } => None,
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
            (TopicWhat::Echo { topic, count, .. }, duration) => {
                let until = crate::topic::Until {
                    count: *count,
                    duration,
                };
                let (layout, end) = if self.cmd.json {
                    (Layout::Line, "\n")
                } else {
                    (Layout::Pretty, "\n---\n")
                };
                crate::topic::echo_topic::<R>(self.stack, topic, until, layout, &mut |text| {
                    maglev_stack::output::write(format!("{text}{end}").as_bytes())
                })
                .map(drop)
            }
            (TopicWhat::Hz { .. }, None) | (TopicWhat::List, _) => {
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
