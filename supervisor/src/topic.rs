//! `supervisor topic`: a running stack's topics, as a ROS 2 or dora user
//! lists them, and how often each is published (`topic hz`), read from
//! the topic itself by a subscriber of its own.

use maglev::rigs::Rig;
use maglev_bus::bus::{
    BusPayload, Topic, CONTROLLER_SWITCH, CONTROL_STATS, DRIVE, PLANT_STATS, SENSOR_STATS,
    TELEMETRY,
};
use maglev_bus::{BusNode, StackName};
use serde::Serialize;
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

/// A topic of the stack, and how to count its samples.
struct Entry {
    info: TopicInfo,
    count: Counter,
}

fn entry<T: BusPayload>(topic: Topic<T>, publisher: &'static str) -> Entry {
    let full = std::any::type_name::<T>();
    Entry {
        info: TopicInfo {
            name: topic.name(),
            publisher,
            payload: full.rsplit("::").next().unwrap_or(full),
            bytes: std::mem::size_of::<T>(),
        },
        count: Box::new(move |stack, duration| count(stack, topic, duration)),
    }
}

/// Every topic of a stack of rig `R`, the rig's samples then the stack's
/// own: the one list `topic list` prints and `topic hz` counts from.
fn entries<R: Rig>() -> Vec<Entry> {
    let mut t = vec![
        entry(maglev_runtime::state_topic::<R>(), "plant-proc"),
        entry(maglev_runtime::measurement_topic::<R>(), "sensor-proc"),
        entry(maglev_runtime::command_topic::<R>(), "control-proc"),
    ];
    if let Some(p) = maglev_runtime::param_topic::<R>() {
        t.push(entry(p, "supervisor"));
    }
    t.extend([
        entry(DRIVE, "supervisor"),
        entry(TELEMETRY, "supervisor"),
        entry(PLANT_STATS, "plant-proc"),
        entry(SENSOR_STATS, "sensor-proc"),
        entry(CONTROL_STATS, "control-proc"),
        entry(CONTROLLER_SWITCH, "supervisor"),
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

/// Counts the samples of `topic` on `stack` for `duration`, polling every
/// millisecond (a rig topic's buffer holds 0.2 s at 5 kHz).
fn count<T: BusPayload>(
    stack: &StackName,
    topic: Topic<T>,
    duration: Duration,
) -> anyhow::Result<Rate> {
    let node = BusNode::new(stack, "topic-hz")?;
    let rx = node.subscriber(topic, topic.max_buffer())?;
    let start = Instant::now();
    let mut samples = 0u64;
    while start.elapsed() < duration && !maglev_bus::shutdown_requested() {
        samples += rx.drain(|_| {})? as u64;
        std::thread::sleep(Duration::from_millis(1));
    }
    samples += rx.drain(|_| {})? as u64;
    let seconds = start.elapsed().as_secs_f64();
    Ok(Rate {
        topic: topic.name(),
        samples,
        seconds,
        rate_hz: samples as f64 / seconds,
    })
}

/// How often `name` (one of [`topics`]) is published on `stack`, over
/// `duration`; a name that is not a topic of the stack is refused, naming
/// those that are.
pub fn hz<R: Rig>(stack: &StackName, name: &str, duration: Duration) -> anyhow::Result<Rate> {
    let all = entries::<R>();
    match all.iter().find(|e| e.info.name == name) {
        Some(e) => (e.count)(stack, duration),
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
    use maglev::rigs::pushpull::PushPullRig;
    use maglev::rigs::suspension::SuspensionRig;

    #[test]
    fn a_stack_has_its_rigs_topics_then_its_own() {
        let t = topics::<SuspensionRig>();
        let names: Vec<&str> = t.iter().map(|t| t.name).collect();
        assert_eq!(
            names[..3],
            [
                "suspension/state",
                "suspension/measurement",
                "suspension/command"
            ]
        );
        assert!(names.contains(&"drive") && names.contains(&"telemetry"));
        assert!(t.iter().all(|t| t.bytes > 0 && !t.payload.contains("::")));
        // The push-pull axis's controller takes laws on a param topic.
        let p = topics::<PushPullRig>();
        assert_eq!(p.len(), t.len() + 1);
        assert_eq!(p[3].publisher, "supervisor");
        let text = list_text(&t);
        assert_eq!(text.lines().count(), t.len() + 1);
    }
}
