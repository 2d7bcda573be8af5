//! The channels a bridge serves from a stack's telemetry, with their
//! schemas and messages, in one place for every transport: the rig's own
//! ([`maglev::rigs::RigRecording::CHANNELS`]: `/state`, `/measurement`, `/command`,
//! `/drive`, the topics of an MCAP recording, messages by
//! [`maglev::channels::write_message`]) and two of the stack's,
//! `/processes` (the process table) and `/latency` (the latency
//! summaries). Every message is one JSON object with the row's `t_s`;
//! its timestamp is that time, in ns ([`timestamp_ns`]).
//!
//! `/processes` and `/latency` key their entries by path-safe names
//! (`plant_proc`, `hops_sensor_to_actuator`), so that a viewer plots
//! `/latency.hops_sensor_to_actuator.p99_us` without configuration.

use crate::monitor::{state_name, PROC_NAMES};
use maglev::channels::{self, Channel};
use maglev::rig::RigKind;
use maglev::rigs::registry::Presentation;
use maglev_bus::samples::Telemetry;
use maglev_stack::output::f32_value;
use serde_json::{json, Map, Value};

/// What a topic's messages carry.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Content {
    /// Columns of the rig's row.
    Rig(Channel),
    /// [`Telemetry::procs`] and [`Telemetry::run_state`].
    Processes,
    /// [`Telemetry::latency`].
    Latency,
}

/// One served topic.
#[derive(Debug, Clone, PartialEq)]
pub struct Topic {
    /// `/state`, …, `/processes`, `/latency`.
    pub name: String,
    /// `maglev.<rig kind>.<topic>`.
    pub schema_name: String,
    /// The JSON schema of its messages.
    pub schema: Value,
    content: Content,
}

/// The topics of a stack, for the rig kind its telemetry names.
#[derive(Debug, Clone, PartialEq)]
pub struct Topics {
    pub kind: RigKind,
    columns: &'static [&'static str],
    topics: Vec<Topic>,
}

pub use maglev_stack::record::key;

/// A row's time as a message timestamp, ns (0 for a time that is not a
/// finite non-negative number).
pub fn timestamp_ns(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e9).round() as u64
    } else {
        0
    }
}

fn number() -> Value {
    json!({ "type": ["number", "null"] })
}

fn object(properties: Map<String, Value>) -> Value {
    json!({ "type": "object", "properties": properties })
}

fn processes_schema() -> Value {
    let mut props = Map::new();
    props.insert("t_s".into(), json!({ "type": "number" }));
    props.insert("run_state".into(), json!({ "type": "string" }));
    for name in PROC_NAMES {
        let mut p = Map::new();
        p.insert("pid".into(), json!({ "type": "integer" }));
        p.insert("state".into(), json!({ "type": "string" }));
        p.insert("restarts".into(), json!({ "type": "integer" }));
        p.insert("cpu_percent".into(), number());
        props.insert(key(name), object(p));
    }
    let mut s = object(props);
    s["required"] = json!(["t_s"]);
    s
}

fn t_s_value(t: &Telemetry) -> Value {
    maglev_stack::output::json_number(t.t_s())
}

fn processes_message(t: &Telemetry) -> Value {
    let mut v = Map::new();
    v.insert("t_s".into(), t_s_value(t));
    v.insert("run_state".into(), json!(state_name(t.run_state)));
    for (p, name) in t.procs.iter().zip(PROC_NAMES) {
        v.insert(
            key(name),
            json!({
                "pid": p.pid,
                "state": state_name(p.state),
                "restarts": p.restarts,
                "cpu_percent": f32_value(p.cpu_percent),
            }),
        );
    }
    Value::Object(v)
}

impl Topics {
    /// The topics of a rig as its presentation describes it.
    pub fn of(p: Presentation) -> Topics {
        let mut topics: Vec<Topic> = p
            .channels
            .iter()
            .map(|ch| Topic {
                name: format!("/{}", ch.topic),
                schema_name: channels::schema_name_of(p.kind, ch.topic),
                schema: channels::schema(ch),
                content: Content::Rig(*ch),
            })
            .collect();
        for (topic, schema_name, schema, content) in [
            (
                "processes",
                channels::schema_name_of(p.kind, "processes"),
                processes_schema(),
                Content::Processes,
            ),
            (
                maglev_stack::record::LATENCY,
                maglev_stack::record::LATENCY_SCHEMA.to_string(),
                maglev_stack::record::latency_schema(),
                Content::Latency,
            ),
        ] {
            topics.push(Topic {
                name: maglev_stack::record::topic(topic),
                schema_name,
                schema,
                content,
            });
        }
        Topics {
            kind: p.kind,
            columns: p.columns,
            topics,
        }
    }

    /// The topics of the rig that telemetry sample `t` comes from.
    pub fn for_telemetry(t: &Telemetry) -> anyhow::Result<Topics> {
        let kind = RigKind::from_code(t.kind).ok_or_else(|| {
            anyhow::anyhow!(
                "the stack's telemetry names rig kind {}, which this supervisor does not know: run the bridge of the same build as the stack",
                t.kind
            )
        })?;
        Ok(Topics::of(Presentation::for_kind(kind)))
    }

    pub fn len(&self) -> usize {
        self.topics.len()
    }

    pub fn is_empty(&self) -> bool {
        self.topics.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = &Topic> {
        self.topics.iter()
    }

    pub fn get(&self, i: usize) -> Option<&Topic> {
        self.topics.get(i)
    }

    /// Writes (replacing `out`) topic `i`'s message of sample `t`; nothing
    /// for a topic that does not exist.
    pub fn write(&self, i: usize, t: &Telemetry, out: &mut String) {
        out.clear();
        let Some(topic) = self.topics.get(i) else {
            return;
        };
        match &topic.content {
            Content::Rig(ch) => channels::write_message(self.columns, ch, t.values(), out),
            Content::Processes => out.push_str(&processes_message(t).to_string()),
            Content::Latency => {
                out.push_str(&maglev_stack::record::latency_message(t.t_s(), &t.latency))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::registry::DefaultRig;
    use maglev::rigs::{RigRecording, RigSamples};
    use maglev_bus::samples::{proc_state, LatencyBrief, ProcInfo};

    fn default_rig() -> Topics {
        Topics::of(Presentation::of::<DefaultRig>())
    }

    /// A sample of the default rig at `t_s` whose values are their column
    /// index.
    fn sample(t_s: f64) -> Telemetry {
        let cols = DefaultRig::COLUMNS;
        let mut t = Telemetry {
            kind: DefaultRig::KIND.code(),
            len: cols.len() as u32,
            ..Telemetry::default()
        };
        for (i, v) in t.values.iter_mut().enumerate().take(cols.len()) {
            *v = i as f64;
        }
        t.values[0] = t_s;
        t.procs[1] = ProcInfo {
            pid: 42,
            state: proc_state::RESTARTING,
            restarts: 3,
            cpu_percent: 12.5,
        };
        t.latency[4] = LatencyBrief {
            count: 10,
            misses: 1,
            p50_us: 20.5,
            p99_us: 80.25,
            max_us: 300.0,
            _pad: 0,
        };
        t
    }

    #[test]
    fn every_rig_serves_its_channels_then_processes_and_latency() {
        for kind in RigKind::ALL {
            let p = Presentation::for_kind(kind);
            let topics = Topics::of(p);
            let names: Vec<&str> = topics.iter().map(|t| t.name.as_str()).collect();
            let mut want: Vec<String> =
                p.channels.iter().map(|c| format!("/{}", c.topic)).collect();
            want.extend(["/processes".to_string(), "/latency".to_string()]);
            assert_eq!(names, want, "{kind:?}");
            for t in topics.iter() {
                assert!(
                    t.schema_name
                        .starts_with(&format!("maglev.{}.", kind.as_str()))
                        || t.schema_name == maglev_stack::record::LATENCY_SCHEMA,
                    "{}",
                    t.schema_name
                );
                assert_eq!(t.schema["type"], "object");
            }
        }
    }

    #[test]
    fn a_rig_topic_carries_its_columns_and_the_time() {
        let topics = default_rig();
        let cols = DefaultRig::COLUMNS;
        let mut out = String::from("stale");
        topics.write(0, &sample(1.5), &mut out);
        let v: Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["t_s"], 1.5);
        let state = DefaultRig::CHANNELS[0];
        assert_eq!(v.as_object().unwrap().len(), state.columns.len() + 1);
        for c in state.columns {
            let i = cols.iter().position(|x| x == c).unwrap();
            assert_eq!(v[*c], i as f64, "{c}");
        }
        // Every field the message has, the schema names.
        let props = topics.get(0).unwrap().schema["properties"]
            .as_object()
            .unwrap()
            .clone();
        for k in v.as_object().unwrap().keys() {
            assert!(props.contains_key(k), "{k}");
        }
        topics.write(99, &sample(1.5), &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn processes_and_latency_follow_their_schemas() {
        let topics = default_rig();
        let mut out = String::new();
        let t = sample(2.0);
        topics.write(4, &t, &mut out);
        let v: Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["t_s"], 2.0);
        assert_eq!(v["run_state"], "running");
        assert_eq!(v["sensor_proc"]["pid"], 42);
        assert_eq!(v["sensor_proc"]["state"], "restarting");
        assert_eq!(v["sensor_proc"]["restarts"], 3);
        assert_eq!(v["sensor_proc"]["cpu_percent"], 12.5);
        assert_eq!(v["plant_proc"]["pid"], 0);
        topics.write(5, &t, &mut out);
        let l: Value = serde_json::from_str(&out).unwrap();
        let h = &l["hops_sensor_to_actuator"];
        assert_eq!(h["count"], 10);
        assert_eq!(h["misses"], 1);
        assert_eq!(h["p99_us"], 80.25);
        // No samples, no quantiles.
        assert!(l["loops_plant_wakeup"]["p50_us"].is_null());
        for (i, msg) in [(4, v), (5, l)] {
            let schema = &topics.get(i).unwrap().schema;
            let props = schema["properties"].as_object().unwrap();
            for (k, field) in msg.as_object().unwrap() {
                let s = props
                    .get(k)
                    .unwrap_or_else(|| panic!("{k} not in the schema"));
                if let Some(inner) = field.as_object() {
                    let inner_props = s["properties"].as_object().unwrap();
                    for k2 in inner.keys() {
                        assert!(inner_props.contains_key(k2), "{k}.{k2}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_missing_time_writes_null_and_stamps_zero() {
        let topics = default_rig();
        let mut t = sample(0.0);
        t.values[0] = f64::NAN;
        let mut out = String::new();
        topics.write(4, &t, &mut out);
        let v: Value = serde_json::from_str(&out).unwrap();
        assert!(v["t_s"].is_null());
        assert_eq!(timestamp_ns(f64::NAN), 0);
        assert_eq!(timestamp_ns(-1.0), 0);
        assert_eq!(timestamp_ns(f64::INFINITY), 0);
        assert_eq!(timestamp_ns(1.0002), 1_000_200_000);
        assert_eq!(timestamp_ns(0.0), 0);
    }

    #[test]
    fn an_unknown_kind_is_refused_by_name() {
        let t = Telemetry {
            kind: 77,
            ..Telemetry::default()
        };
        let e = Topics::for_telemetry(&t).unwrap_err().to_string();
        assert!(e.contains("rig kind 77"), "{e}");
        let t = sample(0.0);
        assert_eq!(Topics::for_telemetry(&t).unwrap(), default_rig());
    }
}
