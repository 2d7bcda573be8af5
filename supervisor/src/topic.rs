//! `supervisor topic`: a running stack's topics, as a ROS 2 or dora user
//! lists them, how often each is published (`topic hz`) and what it
//! carries (`topic echo`), read from the topic itself by a subscriber of
//! its own.

use maglev::rigs::Rig;
use maglev_bus::bus::{
    BusPayload, Topic, CONTROLLER_SWITCH, CONTROL_STATS, DRIVE, PLANT_STATS, SENSOR_STATS,
    TELEMETRY,
};
use maglev_bus::samples::{ControllerSwitch, LoopStats, Telemetry};
use maglev_bus::{BusNode, StackName};
use serde::Serialize;
use serde_json::Value;
use std::time::{Duration, Instant};

/// One topic of a stack: its name, who publishes it, its payload type and
/// size.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicInfo {
    pub name: &'static str,
    pub publisher: &'static str,
    pub payload: &'static str,
    pub bytes: usize,
}

/// Counts one topic's samples on a stack for a while.
type Counter = Box<dyn Fn(&StackName, Duration) -> anyhow::Result<Rate>>;

/// One sample as JSON text, on one line or pretty.
type ToText<T> = fn(&T, Layout) -> String;

/// Hands each sample of one topic, as JSON text, to the caller until
/// `Until` says so; the number handed.
type Echoer = Box<
    dyn Fn(
        &StackName,
        Until,
        Layout,
        &mut dyn FnMut(&str) -> anyhow::Result<bool>,
    ) -> anyhow::Result<u64>,
>;

/// How `topic echo` lays out each sample's JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// One line.
    Line,
    /// Indented, a field per line.
    Pretty,
}

/// A topic of the stack, and how to count and show its samples.
struct Entry {
    info: TopicInfo,
    count: Counter,
    echo: Echoer,
}

fn entry<T: BusPayload>(topic: Topic<T>, publisher: &'static str, to_text: ToText<T>) -> Entry {
    let full = std::any::type_name::<T>();
    Entry {
        info: TopicInfo {
            name: topic.name(),
            publisher,
            payload: full.rsplit("::").next().unwrap_or(full),
            bytes: std::mem::size_of::<T>(),
        },
        count: Box::new(move |stack, duration| count(stack, topic, duration)),
        echo: Box::new(move |stack, until, layout, out| {
            echo(stack, topic, |s| to_text(s, layout), until, out)
        }),
    }
}

/// A sample by its fields' names, in their order (a non-finite number is
/// `null`).
fn fields<T: Serialize>(sample: &T, layout: Layout) -> String {
    let text = match layout {
        Layout::Line => serde_json::to_string(sample),
        Layout::Pretty => serde_json::to_string_pretty(sample),
    };
    // Plain structs of numbers and strings always serialise.
    text.unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// A loop's statistics as the latency report sums them up, not their
/// thousands of histogram buckets.
fn loop_stats(s: &LoopStats, layout: Layout) -> String {
    let v = serde_json::json!({
        "seq": s.seq,
        "trigger": maglev_bus::samples::Trigger::from_u32(s.trigger).map(|t| t.as_str()),
        "rt": s.rt,
        "wakeup": s.wakeup.summary(),
        "compute": s.compute.summary(),
    });
    fields(&v, layout)
}

fn controller_switch(s: &ControllerSwitch, layout: Layout) -> String {
    let v = serde_json::json!({ "n": s.n, "from_seq": s.from_seq, "path": s.path() });
    fields(&v, layout)
}

/// Telemetry as `monitor --json` prints it.
fn telemetry(t: &Telemetry, layout: Layout) -> String {
    let line = crate::monitor::json_line(t);
    match layout {
        Layout::Line => line,
        Layout::Pretty => serde_json::from_str::<Value>(&line).map_or(line, |v| fields(&v, layout)),
    }
}

/// Every topic of a stack of rig `R`, the rig's samples then the stack's
/// own: the one list `topic list` prints and `topic hz` counts from.
fn entries<R: Rig>() -> Vec<Entry> {
    let mut t = vec![
        entry(maglev_runtime::state_topic::<R>(), "plant-proc", fields),
        entry(
            maglev_runtime::measurement_topic::<R>(),
            "sensor-proc",
            fields,
        ),
        entry(maglev_runtime::command_topic::<R>(), "control-proc", fields),
    ];
    if let Some(p) = maglev_runtime::param_topic::<R>() {
        t.push(entry(p, "supervisor", fields));
    }
    t.extend([
        entry(DRIVE, "supervisor", fields),
        entry(TELEMETRY, "supervisor", telemetry),
        entry(PLANT_STATS, "plant-proc", loop_stats),
        entry(SENSOR_STATS, "sensor-proc", loop_stats),
        entry(CONTROL_STATS, "control-proc", loop_stats),
        entry(CONTROLLER_SWITCH, "supervisor", controller_switch),
    ]);
    t
}

/// Every topic of a stack of rig `R`.
pub fn topics<R: Rig>() -> Vec<TopicInfo> {
    entries::<R>().into_iter().map(|e| e.info).collect()
}

/// What `topic hz` measured of one topic.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rate {
    pub topic: &'static str,
    pub samples: u64,
    pub seconds: f64,
    pub rate_hz: f64,
}

/// Counts the samples of `topic` on `stack` for `duration`.
fn count<T: BusPayload>(
    stack: &StackName,
    topic: Topic<T>,
    duration: Duration,
) -> anyhow::Result<Rate> {
    let start = Instant::now();
    let until = Until {
        count: None,
        duration: Some(duration),
    };
    let samples = follow(stack, "topic-hz", topic, until, |_| Ok(true))?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(Rate {
        topic: topic.name(),
        samples,
        seconds,
        rate_hz: samples as f64 / seconds,
    })
}

/// The entry of `name` among a stack's topics; a name that is not a topic
/// of the stack is refused, naming those that are.
fn find<R: Rig>(stack: &StackName, name: &str) -> anyhow::Result<Entry> {
    let mut all = entries::<R>();
    match all.iter().position(|e| e.info.name == name) {
        Some(i) => Ok(all.swap_remove(i)),
        None => {
            let names: Vec<&str> = all.iter().map(|e| e.info.name).collect();
            anyhow::bail!(
                "'{name}' is not a topic of stack {stack} (a {} rig); its topics: {}",
                R::KIND.as_str(),
                names.join(", ")
            )
        }
    }
}

/// How often `name` (one of [`topics`]) is published on `stack`, over
/// `duration`.
pub fn hz<R: Rig>(stack: &StackName, name: &str, duration: Duration) -> anyhow::Result<Rate> {
    (find::<R>(stack, name)?.count)(stack, duration)
}

/// When `topic echo` ends (besides Ctrl-C): after `count` samples, after
/// `duration`, whichever comes first; neither: only at Ctrl-C.
#[derive(Debug, Clone, Copy, Default)]
pub struct Until {
    pub count: Option<u64>,
    pub duration: Option<Duration>,
}

impl Until {
    fn reached(&self, n: u64) -> bool {
        self.count.is_some_and(|c| n >= c)
    }

    fn over(&self, n: u64, since: Instant) -> bool {
        self.reached(n) || self.duration.is_some_and(|d| since.elapsed() >= d)
    }
}

/// Hands each sample of `name` on `stack` that arrives from now on to
/// `out`, as JSON text of its fields, until `until` (or Ctrl-C, or `out`
/// returning `false`: the reader has gone); how many were handed.
pub fn echo_topic<R: Rig>(
    stack: &StackName,
    name: &str,
    until: Until,
    layout: Layout,
    out: &mut dyn FnMut(&str) -> anyhow::Result<bool>,
) -> anyhow::Result<u64> {
    (find::<R>(stack, name)?.echo)(stack, until, layout, out)
}

/// [`echo_topic`] of one topic.
fn echo<T: BusPayload>(
    stack: &StackName,
    topic: Topic<T>,
    to_text: impl Fn(&T) -> String,
    until: Until,
    out: &mut dyn FnMut(&str) -> anyhow::Result<bool>,
) -> anyhow::Result<u64> {
    follow(stack, "topic-echo", topic, until, |s| out(&to_text(s)))
}

/// Hands each sample of `topic` on `stack` to `visit`, on a subscriber of
/// node `node` polled every millisecond (a rig topic's buffer holds 0.2 s
/// at 5 kHz), until `until`, Ctrl-C, or `visit` says `false` or fails;
/// how many it was handed.
fn follow<T: BusPayload>(
    stack: &StackName,
    node: &str,
    topic: Topic<T>,
    until: Until,
    mut visit: impl FnMut(&T) -> anyhow::Result<bool>,
) -> anyhow::Result<u64> {
    let node = BusNode::new(stack, node)?;
    let rx = node.subscriber(topic, topic.max_buffer())?;
    let start = Instant::now();
    let mut n = 0u64;
    let mut open = true;
    let mut failed = None;
    while open && !until.over(n, start) && !maglev_bus::shutdown_requested() {
        rx.drain(|s| {
            if open && failed.is_none() && !until.reached(n) {
                match visit(s) {
                    Ok(more) => {
                        n += 1;
                        open = more;
                    }
                    Err(e) => failed = Some(e),
                }
            }
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(n)
}

/// The topics as a table.
pub fn list_text(topics: &[TopicInfo]) -> String {
    let mut s = format!(
        "{:<24} {:<13} {:<22} {:>6}\n",
        "TOPIC", "PUBLISHER", "PAYLOAD", "BYTES"
    );
    for t in topics {
        s.push_str(&format!(
            "{:<24} {:<13} {:<22} {:>6}\n",
            t.name, t.publisher, t.payload, t.bytes
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rig::RigKind;
    use maglev::rigs::registry::{AnyRig, RigVisitor};

    /// The topics of a stack of the visited rig.
    struct TopicsOf;

    impl RigVisitor for TopicsOf {
        type Output = Vec<TopicInfo>;
        fn visit<R: Rig>(self, _rig: R) -> Vec<TopicInfo> {
            topics::<R>()
        }
    }

    #[test]
    fn a_stack_has_its_rigs_topics_then_its_own() {
        let mut lengths = Vec::new();
        for kind in RigKind::ALL {
            let t = AnyRig::built_in_of(kind).unwrap().visit(TopicsOf);
            let names: Vec<&str> = t.iter().map(|t| t.name).collect();
            let of_rig =
                ["state", "measurement", "command"].map(|s| format!("{}/{s}", kind.as_str()));
            assert_eq!(names[..3], of_rig, "{kind:?}");
            assert!(names.contains(&"drive") && names.contains(&"telemetry"));
            assert!(t.iter().all(|t| t.bytes > 0 && !t.payload.contains("::")));
            // A controller that takes laws on a param topic has it after
            // the rig's three, from the supervisor.
            let params = names[3].starts_with(&format!("{}/", kind.as_str()));
            if params {
                assert_eq!(t[3].publisher, "supervisor");
            }
            lengths.push((t.len(), params));
            let text = list_text(&t);
            assert_eq!(text.lines().count(), t.len() + 1);
        }
        // The stack's own topics are the same for every rig.
        let own: Vec<usize> = lengths.iter().map(|&(n, p)| n - usize::from(p)).collect();
        assert!(own.windows(2).all(|w| w[0] == w[1]), "{lengths:?}");
        assert!(
            lengths.iter().any(|&(_, p)| p),
            "some rig's controller takes a param topic"
        );
    }
}
