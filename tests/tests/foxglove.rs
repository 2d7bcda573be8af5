//! The Foxglove WebSocket bridge, seen by a WebSocket client: `supervisor
//! run --foxglove` and `supervisor bridge` serve a running lock-step stack's
//! channels, stream `/state` as Message Data frames, answer garbage with
//! status errors, and a churn of clients leaves the run's recording
//! byte-identical to the same run without a bridge.

use maglev::rigs::RigRecording;
use maglev_tests::{
    assert_nothing_left, lockstep_run, scratch, stop_run, supervisor_ok, unique_name, wait_for,
    Proc, PATIENCE,
};
use serde_json::Value;
use std::io::Write;
use std::net::TcpStream;

use std::time::Duration;
use tungstenite::client::IntoClientRequest;
use tungstenite::http::HeaderValue;
use tungstenite::{Message, WebSocket};

const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The address the bridge printed: `ws://HOST:PORT`.
fn ws_addr(p: &mut Proc) -> String {
    let line = p.line_with("ws://");
    let at = line.find("ws://").expect("ws://");
    line[at + 5..]
        .split_whitespace()
        .next()
        .expect("address")
        .to_string()
}

type Ws = WebSocket<TcpStream>;

/// A WebSocket client of `addr` offering the Foxglove subprotocol.
fn connect(addr: &str) -> Ws {
    let stream = TcpStream::connect(addr).expect("connect to the bridge");
    stream
        .set_read_timeout(Some(PATIENCE))
        .expect("read timeout");
    let mut req = format!("ws://{addr}")
        .into_client_request()
        .expect("request");
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static(SUBPROTOCOL),
    );
    let (ws, resp) = tungstenite::client(req, stream).expect("WebSocket handshake");
    assert_eq!(
        resp.headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok()),
        Some(SUBPROTOCOL)
    );
    ws
}

/// The next text message, as JSON (binary frames before it are skipped).
fn next_json(ws: &mut Ws) -> Value {
    loop {
        match ws.read().expect("read from the bridge") {
            Message::Text(t) => return serde_json::from_str(t.as_str()).expect("JSON text"),
            Message::Binary(_) | Message::Ping(_) | Message::Pong(_) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// The next status message (others skipped).
fn next_status(ws: &mut Ws) -> Value {
    loop {
        let v = next_json(ws);
        if v["op"] == "status" {
            return v;
        }
    }
}

/// The next Message Data frame: (subscription, timestamp ns, payload).
fn next_frame(ws: &mut Ws) -> (u32, u64, Value) {
    loop {
        match ws.read().expect("read from the bridge") {
            Message::Binary(b) => {
                assert!(b.len() >= 13, "a frame of {} bytes", b.len());
                assert_eq!(b[0], 0x01, "opcode");
                let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
                let ts = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
                let v: Value = serde_json::from_slice(&b[13..]).expect("a JSON payload");
                return (sub, ts, v);
            }
            Message::Text(_) | Message::Ping(_) | Message::Pong(_) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// serverInfo, then advertise: the advertised channels by topic → id.
fn hello(ws: &mut Ws) -> Vec<(String, u64, Value)> {
    let info = next_json(ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(info["capabilities"], serde_json::json!([]));
    assert!(info["supportedEncodings"].is_array());
    assert_eq!(info["metadata"]["rig"], "suspension");
    let adv = next_json(ws);
    assert_eq!(adv["op"], "advertise", "{adv}");
    adv["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .map(|c| {
            assert_eq!(c["encoding"], "json");
            assert_eq!(c["schemaEncoding"], "jsonschema");
            let schema: Value =
                serde_json::from_str(c["schema"].as_str().expect("schema text")).expect("schema");
            (
                c["topic"].as_str().expect("topic").to_string(),
                c["id"].as_u64().expect("id"),
                schema,
            )
        })
        .collect()
}

fn subscribe(ws: &mut Ws, pairs: &[(u64, u64)]) {
    let subs: Vec<Value> = pairs
        .iter()
        .map(|(id, ch)| serde_json::json!({ "id": id, "channelId": ch }))
        .collect();
    let msg = serde_json::json!({ "op": "subscribe", "subscriptions": subs });
    ws.send(Message::text(msg.to_string())).expect("subscribe");
}

/// Frames of subscription `sub` (others skipped): checks each against the
/// state channel and that their times do not go back.
fn state_frames(ws: &mut Ws, sub: u32, n: usize) -> Vec<f64> {
    let state = maglev::rigs::suspension::SuspensionRig::CHANNELS[0];
    assert_eq!(state.topic, "state");
    let mut times = vec![];
    let mut last_ts = 0u64;
    while times.len() < n {
        let (s, ts, v) = next_frame(ws);
        if s != sub {
            continue;
        }
        let t_s = v["t_s"].as_f64().unwrap_or_else(|| panic!("no t_s in {v}"));
        for c in state.columns {
            assert!(v.get(*c).is_some(), "no {c} in {v}");
        }
        assert_eq!(
            ts,
            (t_s * 1e9).round() as u64,
            "the timestamp is the row's time"
        );
        assert!(ts >= last_ts, "time went back: {ts} after {last_ts}");
        last_ts = ts;
        times.push(t_s);
    }
    times
}

#[test]
fn a_client_subscribes_to_state_and_garbage_breaks_nothing() {
    let name = unique_name("fg-state");
    let mut run = lockstep_run(&name, &["--foxglove", "127.0.0.1:0"]);
    let addr = ws_addr(&mut run);
    let mut ws = connect(&addr);
    let channels = hello(&mut ws);
    let topics: Vec<&str> = channels.iter().map(|(t, _, _)| t.as_str()).collect();
    assert_eq!(
        topics,
        [
            "/state",
            "/measurement",
            "/command",
            "/drive",
            "/processes",
            "/latency"
        ]
    );
    let (_, state_id, schema) = &channels[0];
    for c in maglev::rigs::suspension::SuspensionRig::CHANNELS[0].columns {
        assert!(schema["properties"].get(*c).is_some(), "schema lacks {c}");
    }
    subscribe(&mut ws, &[(7, *state_id)]);
    let times = state_frames(&mut ws, 7, 20);
    assert!(times.windows(2).all(|w| w[1] >= w[0]), "{times:?}");

    // Garbage from the client: a status error each, and the stream goes on.
    ws.send(Message::text("this is not JSON")).expect("send");
    let st = next_status(&mut ws);
    assert_eq!(st["level"], 2, "{st}");
    assert!(
        st["message"]
            .as_str()
            .unwrap_or("")
            .contains("not a JSON message"),
        "{st}"
    );
    ws.send(Message::binary(vec![0xde, 0xad, 0xbe, 0xef]))
        .expect("send");
    assert_eq!(next_status(&mut ws)["level"], 2);
    subscribe(&mut ws, &[(8, 999)]);
    let st = next_status(&mut ws);
    assert!(
        st["message"]
            .as_str()
            .unwrap_or("")
            .contains("no channel 999"),
        "{st}"
    );
    ws.send(Message::text(r#"{"op":"setParameters","parameters":[]}"#))
        .expect("send");
    assert_eq!(next_status(&mut ws)["level"], 2);
    let later = state_frames(&mut ws, 7, 5);
    assert!(later[0] >= times[19]);

    // Not WebSocket at all, and WebSocket without the subprotocol: turned
    // away, the bridge still serves.
    let mut raw = TcpStream::connect(&addr).expect("connect");
    let _ = raw.write_all(b"\x00\xffGARBAGE\r\n\r\n\x16\x03\x01 not http at all");
    drop(raw);
    let plain = TcpStream::connect(&addr).expect("connect");
    let req = format!("ws://{addr}")
        .into_client_request()
        .expect("request");
    match tungstenite::client(req, plain) {
        Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(resp))) => {
            assert_eq!(resp.status(), 400)
        }
        Err(e) => panic!("refused otherwise: {e}"),
        Ok(_) => panic!("a client without the subprotocol was accepted"),
    }
    state_frames(&mut ws, 7, 5);
    let mut second = connect(&addr);
    assert_eq!(hello(&mut second).len(), 6);
    drop(second);
    drop(ws);
    assert!(
        !run.stderr().contains("panicked"),
        "a panic: {}",
        run.stderr()
    );
    stop_run(&mut run, &name);
}

#[test]
fn a_bridge_attaches_to_a_running_stack_and_ends_with_it() {
    let name = unique_name("fg-attach");
    let mut run = lockstep_run(&name, &[]);
    assert!(
        wait_for(|| maglev_tests::children_of(&name).len() == 3, PATIENCE),
        "the stack did not start: {}",
        run.stderr()
    );
    let mut bridge = Proc::start(
        &["bridge", "--name", &name, "--foxglove", "127.0.0.1:0"],
        "supervisor bridge",
    );
    let addr = ws_addr(&mut bridge);
    let mut ws = connect(&addr);
    let channels = hello(&mut ws);
    let (_, procs_id, _) = channels
        .iter()
        .find(|(t, _, _)| t == "/processes")
        .expect("/processes")
        .clone();
    subscribe(&mut ws, &[(1, procs_id)]);
    let plant = maglev_tests::pid_of(&name, "plant-proc");
    let (sub, _, v) = next_frame(&mut ws);
    assert_eq!(sub, 1);
    assert_eq!(v["plant_proc"]["pid"], plant, "{v}");
    assert_eq!(v["plant_proc"]["state"], "running", "{v}");
    supervisor_ok(&["ctl", "--name", &name, "stop"]);
    assert!(run.wait(PATIENCE).success(), "{}", run.stderr());
    // The stack is gone: the bridge says so, to its client too, and ends
    // by itself.
    let bye = loop {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(t.as_str()).expect("JSON");
                if v["op"] == "status" {
                    break v;
                }
            }
            Ok(Message::Close(_)) | Err(_) => panic!("closed without a goodbye"),
            Ok(_) => {}
        }
    };
    assert_eq!(bye["level"], 0, "{bye}");
    assert!(
        bye["message"]
            .as_str()
            .unwrap_or("")
            .contains("the stack ended"),
        "{bye}"
    );
    let st = bridge.wait(PATIENCE);
    assert!(st.success(), "the bridge failed: {}", bridge.stderr());
    assert!(
        bridge.stderr().contains("the stack ended"),
        "{}",
        bridge.stderr()
    );
    assert_nothing_left(&name);
}

#[test]
fn a_bridge_without_a_stack_fails_clearly_and_leaves_nothing() {
    let name = unique_name("fg-none");
    let mut bridge = Proc::start(
        &["bridge", "--name", &name, "--foxglove", "127.0.0.1:0"],
        "supervisor bridge",
    );
    let st = bridge.wait(PATIENCE);
    assert!(!st.success());
    assert!(
        bridge.stderr().contains("no telemetry from stack"),
        "{}",
        bridge.stderr()
    );
    assert_nothing_left(&name);
    // A port in use, and an address that is none, are refused at once.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = taken.local_addr().expect("addr").to_string();
    let out = maglev_tests::supervisor(&["bridge", "--name", &name, "--foxglove", &port]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("cannot listen"),
        "{err}"
    );
    maglev_tests::assert_refused(
        &["bridge", "--name", &name, "--foxglove", "nowhere"],
        "HOST:PORT",
    );
    maglev_tests::assert_refused(
        &[
            "run",
            "--name",
            &name,
            "--clock",
            "sim",
            "--duration",
            "0.1",
            "--foxglove",
        ],
        "--clock sim run has no telemetry",
    );
    assert_nothing_left(&name);
}

/// Clients must not change the run: a lock-step run whose bridge sees ten
/// clients connect, subscribe to every channel and vanish without a
/// goodbye, and one that subscribes and never reads, records exactly what
/// the same run without a bridge records. Both go on until `ctl stop`, so
/// the recordings agree on the rows both have (as in the monitors' test).
#[test]
fn a_churn_of_clients_changes_nothing_in_the_recording() {
    let dir = scratch("fg-churn");
    let record = |tag: &str, bridge: bool| -> Vec<u8> {
        let name = unique_name(tag);
        let csv = dir.join(format!("{tag}.csv"));
        let csv_arg = csv.to_str().expect("path").to_string();
        let mut extra = vec!["--reference", "square:6mm:0.5mm:1Hz", "--record", &csv_arg];
        if bridge {
            extra.extend(["--foxglove", "127.0.0.1:0"]);
        }
        let mut run = lockstep_run(&name, &extra);
        let mut stuck = None;
        if bridge {
            let addr = ws_addr(&mut run);
            let all: Vec<(u64, u64)> = (1..=6).map(|i| (i, i)).collect();
            for _ in 0..10 {
                let mut ws = connect(&addr);
                assert_eq!(hello(&mut ws).len(), 6);
                subscribe(&mut ws, &all);
                next_frame(&mut ws);
                // Gone without a close frame.
                let _ = ws.get_mut().shutdown(std::net::Shutdown::Both);
                drop(ws);
            }
            let mut ws = connect(&addr);
            hello(&mut ws);
            subscribe(&mut ws, &all);
            stuck = Some(ws);
        } else {
            std::thread::sleep(Duration::from_secs(2));
        }
        let on_disk =
            || std::fs::read(&csv).map_or(0, |b| b.iter().filter(|c| **c == b'\n').count());
        assert!(
            wait_for(|| on_disk() > 10_001, Duration::from_secs(300)),
            "{tag}: fewer than 10000 rows recorded in 300 s"
        );
        stop_run(&mut run, &name);
        drop(stuck);
        std::fs::read(&csv).expect("recording")
    };
    let alone = record("fg-alone", false);
    let watched = record("fg-watched", true);
    let (common, same) = maglev_tests::common_rows(&alone, &watched);
    assert!(common > 10_000, "only {common} rows in common");
    assert!(same, "the bridge's clients changed the recording");
}
