//! The Foxglove WebSocket protocol (subprotocol `foxglove.websocket.v1`),
//! the part a read-only server needs: `serverInfo` and `advertise` on
//! connect, the client's `subscribe`/`unsubscribe`, binary Message Data
//! frames, and `status` messages for what a client got wrong. Pure: the
//! sockets are in [`super::server`].
//!
//! The protocol's text: <https://github.com/foxglove/ws-protocol>,
//! docs/spec.md (removed upstream in favour of the Foxglove SDK; Foxglove
//! still speaks it).

use super::topics::{timestamp_ns, Topics};
use maglev_bus::samples::Telemetry;
use serde_json::{json, Value};
use std::collections::BTreeMap;

/// The WebSocket subprotocol a client must offer.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The first byte of a Message Data frame.
pub const OP_MESSAGE_DATA: u8 = 0x01;

/// Bytes of a Message Data frame before its payload: opcode, u32
/// subscription id, u64 timestamp.
pub const MESSAGE_DATA_HEADER: usize = 13;

/// Topic `i` of [`Topics`] is advertised as channel `i + FIRST_CHANNEL_ID`.
pub const FIRST_CHANNEL_ID: u32 = 1;

/// How much of a client's text a status message quotes.
const QUOTE_CHARS: usize = 64;

/// The `level` of a status message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info = 0,
    Warning = 1,
    Error = 2,
}

/// The `serverInfo` message: no optional capability (a client can only
/// subscribe), no client-side encodings, the stack and rig as metadata.
pub fn server_info(stack: &str, topics: &Topics, session_id: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": format!("maglev supervisor bridge: stack {stack}"),
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": { "stack": stack, "rig": topics.kind.as_str() },
        "sessionId": session_id,
    })
    .to_string()
}

/// The `advertise` message of every topic, JSON messages with their JSON
/// schema (as a string, as the protocol wants it).
pub fn advertise(topics: &Topics) -> String {
    let channels: Vec<Value> = topics
        .iter()
        .zip(FIRST_CHANNEL_ID..)
        .map(|(t, id)| {
            json!({
                "id": id,
                "topic": t.name,
                "encoding": "json",
                "schemaName": t.schema_name,
                "schema": t.schema.to_string(),
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels }).to_string()
}

/// A `status` message; `id` lets a newer status replace an older one.
pub fn status(level: Level, message: &str, id: Option<&str>) -> String {
    let mut v = json!({ "op": "status", "level": level as u8, "message": message });
    if let Some(id) = id {
        v["id"] = json!(id);
    }
    v.to_string()
}

/// Writes (replacing `out`) a Message Data frame: opcode 0x01, the
/// subscription id (u32 LE), the timestamp (u64 LE, ns), the payload.
pub fn message_data(subscription: u32, timestamp_ns: u64, payload: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(MESSAGE_DATA_HEADER + payload.len());
    out.push(OP_MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&timestamp_ns.to_le_bytes());
    out.extend_from_slice(payload);
}

/// Reads a Message Data frame back: (subscription, timestamp ns, payload).
pub fn parse_message_data(frame: &[u8]) -> Option<(u32, u64, &[u8])> {
    let (head, payload) = frame.split_at_checked(MESSAGE_DATA_HEADER)?;
    if head[0] != OP_MESSAGE_DATA {
        return None;
    }
    let sub = u32::from_le_bytes(head[1..5].try_into().ok()?);
    let ts = u64::from_le_bytes(head[5..13].try_into().ok()?);
    Some((sub, ts, payload))
}

/// The first characters of a client's text, for a status message.
fn quote(text: &str) -> String {
    let mut q: String = text.chars().take(QUOTE_CHARS).collect();
    if text.chars().nth(QUOTE_CHARS).is_some() {
        q.push('…');
    }
    q
}

/// What a client asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientOp {
    /// (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u32)>),
    /// Subscription ids.
    Unsubscribe(Vec<u32>),
}

fn u32_field(v: &Value, name: &str) -> Result<u32, String> {
    v.get(name)
        .and_then(Value::as_u64)
        .and_then(|x| u32::try_from(x).ok())
        .ok_or_else(|| format!("'{name}' must be an integer from 0 to {}", u32::MAX))
}

/// Parses a client's text message; the error says what is wrong with it.
pub fn parse_client(text: &str) -> Result<ClientOp, String> {
    let v: Value = serde_json::from_str(text)
        .map_err(|e| format!("not a JSON message ({e}): '{}'", quote(text)))?;
    let op = v
        .get("op")
        .and_then(Value::as_str)
        .ok_or_else(|| format!("a message needs an 'op' string: '{}'", quote(text)))?;
    match op {
        "subscribe" => {
            let subs = v
                .get("subscriptions")
                .and_then(Value::as_array)
                .ok_or("subscribe: 'subscriptions' must be an array")?;
            let mut out = Vec::with_capacity(subs.len());
            for s in subs {
                let id = u32_field(s, "id").map_err(|e| format!("subscribe: {e}"))?;
                let ch = u32_field(s, "channelId").map_err(|e| format!("subscribe: {e}"))?;
                out.push((id, ch));
            }
            Ok(ClientOp::Subscribe(out))
        }
        "unsubscribe" => {
            let ids = v
                .get("subscriptionIds")
                .and_then(Value::as_array)
                .ok_or("unsubscribe: 'subscriptionIds' must be an array")?;
            ids.iter()
                .map(|x| {
                    x.as_u64()
                        .and_then(|x| u32::try_from(x).ok())
                        .ok_or_else(|| {
                            format!(
                                "unsubscribe: a subscription id must be an integer from 0 to {}",
                                u32::MAX
                            )
                        })
                })
                .collect::<Result<Vec<u32>, String>>()
                .map(ClientOp::Unsubscribe)
        }
        other => Err(format!(
            "op '{}' is not supported: this server is read-only (subscribe and unsubscribe only)",
            quote(other)
        )),
    }
}

/// One client's subscriptions and what it is told.
#[derive(Debug, Clone)]
pub struct Session {
    /// Subscription id → topic index.
    subs: BTreeMap<u32, usize>,
    /// Topic index → its subscription (one per channel, as the protocol says).
    by_topic: Vec<Option<u32>>,
    frame: Vec<u8>,
    text: String,
}

impl Session {
    pub fn new(topics: usize) -> Session {
        Session {
            subs: BTreeMap::new(),
            by_topic: vec![None; topics],
            frame: Vec::new(),
            text: String::new(),
        }
    }

    /// Handles a text message; returns the status messages to send back
    /// (none when all went well).
    pub fn on_text(&mut self, text: &str) -> Vec<String> {
        match parse_client(text) {
            Err(e) => vec![status(Level::Error, &e, None)],
            Ok(ClientOp::Subscribe(pairs)) => pairs
                .into_iter()
                .filter_map(|(id, ch)| self.subscribe(id, ch).err())
                .map(|e| status(Level::Error, &e, None))
                .collect(),
            Ok(ClientOp::Unsubscribe(ids)) => ids
                .into_iter()
                .filter_map(|id| self.unsubscribe(id).err())
                .map(|e| status(Level::Warning, &e, None))
                .collect(),
        }
    }

    /// The status answer to a binary message: this server takes none.
    pub fn on_binary(&self, data: &[u8]) -> String {
        status(
            Level::Error,
            &format!(
                "binary message (opcode {}) refused: this server is read-only and takes no client data",
                data.first().map_or("none".to_string(), |b| format!("0x{b:02x}"))
            ),
            None,
        )
    }

    fn subscribe(&mut self, id: u32, channel: u32) -> Result<(), String> {
        let topic = channel
            .checked_sub(FIRST_CHANNEL_ID)
            .map(|i| i as usize)
            .filter(|i| *i < self.by_topic.len())
            .ok_or_else(|| {
                format!("subscribe: no channel {channel} (see the advertised channels)")
            })?;
        if self.subs.contains_key(&id) {
            return Err(format!(
                "subscribe: subscription id {id} is in use; unsubscribe it first"
            ));
        }
        if let Some(old) = self.by_topic[topic] {
            return Err(format!(
                "subscribe: channel {channel} is already subscribed (subscription {old})"
            ));
        }
        self.subs.insert(id, topic);
        self.by_topic[topic] = Some(id);
        Ok(())
    }

    fn unsubscribe(&mut self, id: u32) -> Result<(), String> {
        let topic = self
            .subs
            .remove(&id)
            .ok_or_else(|| format!("unsubscribe: no subscription {id}"))?;
        self.by_topic[topic] = None;
        Ok(())
    }

    /// Whether anything is subscribed.
    pub fn any(&self) -> bool {
        !self.subs.is_empty()
    }

    /// Hands `send` the Message Data frame of each subscribed topic of
    /// sample `t`, in topic order.
    pub fn frames<E>(
        &mut self,
        topics: &Topics,
        t: &Telemetry,
        mut send: impl FnMut(&[u8]) -> Result<(), E>,
    ) -> Result<(), E> {
        let ts = timestamp_ns(t.t_s());
        for (i, sub) in self.by_topic.iter().enumerate() {
            let Some(sub) = sub else { continue };
            topics.write(i, t, &mut self.text);
            message_data(*sub, ts, self.text.as_bytes(), &mut self.frame);
            send(&self.frame)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::channels::schema_name_of;
    use maglev::rigs::registry::{DefaultRig, Presentation};
    use maglev::rigs::{RigRecording, RigSamples};

    fn topics() -> Topics {
        Topics::of(Presentation::of::<DefaultRig>())
    }

    fn parse(s: &str) -> Value {
        serde_json::from_str(s).unwrap()
    }

    fn sample(t_s: f64) -> Telemetry {
        let mut t = Telemetry {
            kind: 0,
            len: DefaultRig::COLUMNS.len() as u32,
            ..Telemetry::default()
        };
        t.values[0] = t_s;
        t
    }

    #[test]
    fn a_message_data_frame_is_laid_out_as_the_spec_says() {
        let mut out = vec![9; 3];
        message_data(0x0403_0201, 0x0c0b_0a09_0807_0605, b"{}", &mut out);
        assert_eq!(out, [1, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, b'{', b'}']);
        assert_eq!(
            parse_message_data(&out),
            Some((0x0403_0201, 0x0c0b_0a09_0807_0605, &b"{}"[..]))
        );
        assert_eq!(parse_message_data(&out[..12]), None);
        out[0] = 2;
        assert_eq!(parse_message_data(&out), None);
    }

    #[test]
    fn server_info_and_advertise_say_what_is_served() {
        let t = topics();
        let info = parse(&server_info("rig7", &t, "123"));
        assert_eq!(info["op"], "serverInfo");
        assert!(info["name"].as_str().unwrap().contains("rig7"));
        assert_eq!(info["capabilities"], json!([]));
        assert_eq!(info["supportedEncodings"], json!([]));
        assert_eq!(info["metadata"]["rig"], DefaultRig::KIND.as_str());
        assert_eq!(info["sessionId"], "123");
        let adv = parse(&advertise(&t));
        assert_eq!(adv["op"], "advertise");
        let chans = adv["channels"].as_array().unwrap();
        assert_eq!(chans.len(), t.len());
        for (i, c) in chans.iter().enumerate() {
            assert_eq!(c["id"], i as u64 + 1);
            assert_eq!(c["encoding"], "json");
            assert_eq!(c["schemaEncoding"], "jsonschema");
            // The schema is JSON text, not an object.
            let schema = parse(c["schema"].as_str().unwrap());
            assert_eq!(schema["type"], "object");
        }
        let first = DefaultRig::CHANNELS[0].topic;
        assert_eq!(chans[0]["topic"], format!("/{first}"));
        assert_eq!(
            chans[0]["schemaName"],
            schema_name_of(DefaultRig::KIND, first)
        );
    }

    #[test]
    fn status_carries_level_message_and_id() {
        let s = parse(&status(Level::Warning, "slow", Some("x")));
        assert_eq!(
            s,
            json!({"op": "status", "level": 1, "message": "slow", "id": "x"})
        );
        let s = parse(&status(Level::Error, "bad", None));
        assert_eq!(s["level"], 2);
        assert!(s.get("id").is_none());
    }

    #[test]
    fn client_messages_parse_or_say_why_not() {
        assert_eq!(
            parse_client(
                r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":7,"channelId":1}]}"#
            ),
            Ok(ClientOp::Subscribe(vec![(0, 3), (7, 1)]))
        );
        assert_eq!(
            parse_client(r#"{"op":"unsubscribe","subscriptionIds":[0,7]}"#),
            Ok(ClientOp::Unsubscribe(vec![0, 7]))
        );
        for (text, says) in [
            ("garbage", "not a JSON message"),
            ("[1,2]", "needs an 'op'"),
            (r#"{"op":5}"#, "needs an 'op'"),
            (r#"{"op":"subscribe"}"#, "'subscriptions' must be an array"),
            (
                r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]}"#,
                "'id' must be",
            ),
            (
                r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":4294967296}]}"#,
                "'channelId' must be",
            ),
            (
                r#"{"op":"subscribe","subscriptions":[{"id":1}]}"#,
                "'channelId'",
            ),
            (
                r#"{"op":"unsubscribe","subscriptionIds":["a"]}"#,
                "subscription id must be",
            ),
            (
                r#"{"op":"unsubscribe"}"#,
                "'subscriptionIds' must be an array",
            ),
            (
                r#"{"op":"getParameters","parameterNames":[]}"#,
                "op 'getParameters' is not supported",
            ),
        ] {
            let e = parse_client(text).unwrap_err();
            assert!(e.contains(says), "{text}: {e}");
        }
        // A long garbage message is quoted in part.
        let long = "x".repeat(10_000);
        assert!(parse_client(&long).unwrap_err().len() < 300);
    }

    #[test]
    fn a_session_streams_what_is_subscribed_and_refuses_the_rest() {
        let t = topics();
        let mut s = Session::new(t.len());
        assert!(!s.any());
        let collect = |s: &mut Session, sample: &Telemetry| {
            let mut got = vec![];
            s.frames(&t, sample, |f| {
                got.push(f.to_vec());
                Ok::<_, ()>(())
            })
            .unwrap();
            got
        };
        assert!(collect(&mut s, &sample(1.0)).is_empty());

        // /state and /latency.
        let r = s.on_text(r#"{"op":"subscribe","subscriptions":[{"id":10,"channelId":1},{"id":11,"channelId":6}]}"#);
        assert!(r.is_empty(), "{r:?}");
        assert!(s.any());
        let frames = collect(&mut s, &sample(1.25));
        assert_eq!(frames.len(), 2);
        let (sub, ts, payload) = parse_message_data(&frames[0]).unwrap();
        assert_eq!((sub, ts), (10, 1_250_000_000));
        let v: Value = serde_json::from_slice(payload).unwrap();
        assert_eq!(v["t_s"], 1.25);
        assert!(v.get("gap_m").is_some(), "{v}");
        let (sub, _, payload) = parse_message_data(&frames[1]).unwrap();
        assert_eq!(sub, 11);
        assert!(
            serde_json::from_slice::<Value>(payload).unwrap()["hops_sensor_to_actuator"]
                .is_object()
        );

        // Errors, one status each; what was valid still applies.
        let r = s.on_text(r#"{"op":"subscribe","subscriptions":[{"id":10,"channelId":2},{"id":12,"channelId":1},{"id":13,"channelId":0},{"id":14,"channelId":99},{"id":15,"channelId":3}]}"#);
        assert_eq!(r.len(), 4, "{r:?}");
        let msgs: Vec<Value> = r.iter().map(|m| parse(m)).collect();
        assert!(msgs.iter().all(|m| m["op"] == "status" && m["level"] == 2));
        assert!(msgs[0]["message"]
            .as_str()
            .unwrap()
            .contains("id 10 is in use"));
        assert!(msgs[1]["message"]
            .as_str()
            .unwrap()
            .contains("already subscribed (subscription 10)"));
        assert!(msgs[2]["message"]
            .as_str()
            .unwrap()
            .contains("no channel 0"));
        assert!(msgs[3]["message"]
            .as_str()
            .unwrap()
            .contains("no channel 99"));
        assert_eq!(collect(&mut s, &sample(2.0)).len(), 3);

        // Unsubscribing: an unknown id is a warning; the id is free again.
        let r = s.on_text(r#"{"op":"unsubscribe","subscriptionIds":[10,77]}"#);
        assert_eq!(r.len(), 1);
        assert_eq!(parse(&r[0])["level"], 1);
        let frames = collect(&mut s, &sample(2.0));
        let subs: Vec<u32> = frames
            .iter()
            .map(|f| parse_message_data(f).unwrap().0)
            .collect();
        assert_eq!(subs, [15, 11]);
        assert!(s
            .on_text(r#"{"op":"subscribe","subscriptions":[{"id":10,"channelId":1}]}"#)
            .is_empty());

        // Garbage and binary: a status error, the session unchanged.
        for junk in ["", "{", "\u{0}\u{1}", r#"{"op":"advertise","channels":[]}"#] {
            let r = s.on_text(junk);
            assert_eq!(r.len(), 1);
            assert_eq!(parse(&r[0])["level"], 2);
        }
        let b = parse(&s.on_binary(&[1, 0, 0]));
        assert_eq!(b["level"], 2);
        assert!(b["message"].as_str().unwrap().contains("0x01"));
        assert!(parse(&s.on_binary(&[]))["message"]
            .as_str()
            .unwrap()
            .contains("none"));
        assert_eq!(collect(&mut s, &sample(3.0)).len(), 3);
    }
}
