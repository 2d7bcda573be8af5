//! MCAP recordings as a user makes and reads them: `run --record r.mcap`
//! in lock-step for every rig, read with the `mcap` crate and with the
//! Python `mcap` reader and its protobuf decoder; `export` back to the very bytes of `--record
//! r.csv`; `--clock sim` giving lock-step's bytes; a real-time run with
//! its latency and a tuning run with its stages; bad files refused.

use maglev::rig::RigKind;
use maglev::rigs::registry::Presentation;
use maglev_tests::{run_ok, scratch, supervisor, supervisor_ok, unique_name};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The topics of a recording of `kind`: its rig's channels, then
/// `/events` and `/latency`.
fn topics(kind: &str) -> Vec<String> {
    let kind = RigKind::ALL
        .into_iter()
        .find(|k| k.as_str() == kind)
        .expect("a rig kind");
    let mut t: Vec<String> = Presentation::for_kind(kind)
        .channels
        .iter()
        .map(|c| format!("/{}", c.topic))
        .collect();
    t.extend(["/events".to_string(), "/latency".to_string()]);
    t
}

/// The rig's own topics (`/events` and `/latency` left out).
fn rig_topics(kind: &str) -> Vec<String> {
    let mut t = topics(kind);
    t.truncate(t.len() - 2);
    t
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The arguments of a short run of `rig`.
fn rig_args(rig: &str) -> Vec<String> {
    let k = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/k_lsdp.toml");
    let v: Vec<&str> = match rig {
        "bearing" => vec!["--rig", "bearing", "--controller", k, "--duration", "0.1"],
        "pushpull" => vec!["--rig", "pushpull", "--duration", "0.3"],
        _ => vec!["--duration", "0.4", "--reference", "square:6mm:0.5mm:5Hz"],
    };
    v.into_iter().map(String::from).collect()
}

/// Records `rig` with `clock` to `path`.
fn record(tag: &str, rig: &str, clock: &str, path: &Path) {
    let mut args = vec!["--clock", clock, "--record", s(path)];
    let extra = rig_args(rig);
    args.extend(extra.iter().map(String::as_str));
    run_ok(&unique_name(tag), &args);
}

/// The encodings of a channel: the rig's own are protobuf, the stack's
/// (`/events`, `/latency`) JSON.
fn encodings(topic: &str) -> (&'static str, &'static str) {
    if topic == "/events" || topic == "/latency" {
        ("jsonschema", "json")
    } else {
        ("protobuf", "protobuf")
    }
}

/// A message as a JSON object: a JSON message as it is, a protobuf one
/// decoded by the fields its schema names.
fn decoded(m: &mcap::Message) -> serde_json::Value {
    let ch = &m.channel;
    if ch.message_encoding != "protobuf" {
        return serde_json::from_slice(&m.data).expect("a JSON message");
    }
    let schema = ch.schema.as_ref().expect("a protobuf channel has a schema");
    let kind = RigKind::ALL
        .into_iter()
        .find(|k| schema.name.split('.').nth(1) == Some(k.as_str()))
        .expect("the schema names a rig");
    let p = Presentation::for_kind(kind);
    let c = p
        .channels
        .iter()
        .find(|c| format!("/{}", c.topic) == ch.topic)
        .expect("a rig channel");
    let fields = maglev_stack::proto::Fields::from_schema(p.columns, c, &schema.name, &schema.data)
        .expect("the schema reads");
    let mut row = vec![f64::NAN; p.columns.len()];
    fields
        .decode(&m.data, &mut row)
        .expect("a protobuf message");
    let mut v = serde_json::Map::new();
    for name in std::iter::once(&"t_s").chain(c.columns) {
        let i = p.columns.iter().position(|x| x == name).expect("a column");
        v.insert(name.to_string(), serde_json::json!(row[i]));
    }
    v.into()
}

/// One channel of a recording as the `mcap` crate reads it.
#[derive(Debug, Default)]
struct Read {
    schema: String,
    schema_encoding: String,
    message_encoding: String,
    log_times: Vec<u64>,
    first: Option<serde_json::Value>,
}

fn read(path: &Path) -> (BTreeMap<String, Read>, BTreeMap<String, String>) {
    let buf = std::fs::read(path).expect("recording");
    let mut channels: BTreeMap<String, Read> = BTreeMap::new();
    let summary = mcap::Summary::read(&buf)
        .expect("summary reads")
        .expect("a summary");
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        channels.insert(
            ch.topic.clone(),
            Read {
                schema: schema.name.clone(),
                schema_encoding: schema.encoding.clone(),
                message_encoding: ch.message_encoding.clone(),
                ..Read::default()
            },
        );
    }
    for m in mcap::MessageStream::new(&buf).expect("messages read") {
        let m = m.expect("a message");
        let c = channels.get_mut(&m.channel.topic).expect("a known channel");
        assert_eq!(m.log_time, m.publish_time);
        let v = decoded(&m);
        let t = v["t_s"].as_f64().expect("t_s");
        assert_eq!(
            m.log_time,
            (t * 1e9).round() as u64,
            "{}: {v}",
            m.channel.topic
        );
        c.log_times.push(m.log_time);
        c.first.get_or_insert(v);
    }
    let meta = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&buf, i).expect("metadata"))
        .find(|m| m.name == "maglev")
        .expect("a maglev metadata record")
        .metadata;
    (channels, meta)
}

fn rows_of(csv: &Path) -> usize {
    std::fs::read_to_string(csv).expect("csv").lines().count() - 1
}

fn export(mcap: &Path, csv: &Path) -> std::process::Output {
    supervisor(&["export", s(mcap), "--csv", s(csv)])
}

/// A lock-step `run --record r.mcap` of `rig`: every channel with its JSON
/// schema, one message per tick on each rig channel at strictly rising
/// log times equal to the rows' own times; `export` gives the bytes of
/// `--record r.csv`; `--clock sim` the bytes of lock-step.
fn check_rig(tag: &str, rig: &str, kind: &str) {
    let dir = scratch(tag);
    let (mcap, csv, sim) = (dir.join("r.mcap"), dir.join("r.csv"), dir.join("s.mcap"));
    record(&format!("{tag}-m"), rig, "lockstep", &mcap);
    record(&format!("{tag}-c"), rig, "lockstep", &csv);
    record(&format!("{tag}-s"), rig, "sim", &sim);
    let ticks = rows_of(&csv);
    assert!(ticks > 100, "{ticks} ticks");

    let (channels, meta) = read(&mcap);
    let found: Vec<&String> = channels.keys().collect();
    let mut want = topics(kind);
    want.sort();
    assert_eq!(found, want.iter().collect::<Vec<_>>());
    for (topic, c) in &channels {
        let (schema, message) = encodings(topic);
        assert_eq!(c.schema_encoding, schema, "{topic}");
        assert_eq!(c.message_encoding, message, "{topic}");
        if topic == "/events" {
            // Lock-step has no faults; the suspension's square wave
            // throws the mass onto its magnet face, which is an event.
            let kind = c.first.as_ref().map(|e| e["kind"].clone());
            assert!(
                kind.is_none() || kind == Some("contact".into()),
                "{topic}: {:?}",
                c.first
            );
            continue;
        }
        if topic == "/latency" {
            // Lock-step has no latency worth recording.
            assert!(c.log_times.is_empty(), "{topic}");
            continue;
        }
        assert_eq!(c.schema, format!("maglev.{kind}.{}", &topic[1..]));
        assert_eq!(c.log_times.len(), ticks, "{topic}: one message per tick");
        assert!(
            c.log_times.windows(2).all(|w| w[0] < w[1]),
            "{topic}: log times rise"
        );
    }
    let first = channels["/state"].first.as_ref().expect("a state message");
    assert_eq!(first["t_s"], 0.0);
    assert_eq!(meta["kind"], kind);
    assert_eq!(meta["clock"], "lockstep");
    assert!(!meta.contains_key("stack"), "{meta:?}");

    let (out_csv, out_events) = (dir.join("x.csv"), dir.join("x.events.csv"));
    let out = export(&mcap, &out_csv);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        std::fs::read(&out_csv).expect("exported") == std::fs::read(&csv).expect("recorded"),
        "{rig}: the exported CSV differs from --record's"
    );
    assert_eq!(
        std::fs::read(&out_events).expect("exported events"),
        std::fs::read(dir.join("r.events.csv")).expect("recorded events")
    );
    assert!(
        std::fs::read(&sim).expect("sim") == std::fs::read(&mcap).expect("lockstep"),
        "{rig}: --clock sim's MCAP differs from --clock lockstep's"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn suspension_mcap_has_every_channel_and_exports_to_its_csv() {
    check_rig("mcap-s", "suspension", "suspension");
}

#[test]
fn pushpull_mcap_has_every_channel_and_exports_to_its_csv() {
    check_rig("mcap-p", "pushpull", "pushpull");
}

#[test]
fn bearing_mcap_has_every_channel_and_exports_to_its_csv() {
    check_rig("mcap-b", "bearing", "bearing");
}

/// The Python `mcap` reader (what the "done when" names) opens
/// every rig's lock-step recording: every channel with its schema, one
/// message per tick on `/state`, log times rising and equal to `t_s`.
/// Each rig channel's first message, decoded by Python from the schema in
/// the file, is the CSV's first row. Without `python3` or its `mcap` and
/// `mcap_protobuf` modules (`pip install mcap mcap-protobuf-support`;
/// `.ci/run` installs them) the test says so and passes.
#[test]
fn the_python_mcap_reader_opens_every_rig_s_recording() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/read_mcap.py");
    let usable = std::process::Command::new("python3")
        .args(["-c", "import mcap.reader, mcap_protobuf.decoder"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !usable {
        eprintln!(
            "SKIPPED: python3 with the `mcap` and `mcap_protobuf` modules is not installed \
             (pip install mcap mcap-protobuf-support)"
        );
        return;
    }
    let dir = scratch("mcap-py");
    for (rig, kind) in [
        ("suspension", "suspension"),
        ("pushpull", "pushpull"),
        ("bearing", "bearing"),
    ] {
        let (mcap, csv): (PathBuf, PathBuf) = (dir.join("r.mcap"), dir.join("r.csv"));
        record(&format!("mpy-{kind}"), rig, "sim", &mcap);
        record(&format!("mpy-{kind}c"), rig, "sim", &csv);
        let ticks = rows_of(&csv) as u64;
        let out = std::process::Command::new("python3")
            .args([script, s(&mcap)])
            .output()
            .expect("python3 runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("a JSON summary");
        for topic in topics(kind) {
            let c = &v["channels"][&topic];
            let (schema, message) = encodings(&topic);
            assert_eq!(c["schema_encoding"], schema, "{kind} {topic}: {v}");
            assert_eq!(c["message_encoding"], message, "{kind} {topic}");
            assert_eq!(c["schema_ok"], true, "{kind} {topic}");
            assert_eq!(c["increasing"], true, "{kind} {topic}");
            assert_eq!(c["log_time_is_t_s"], true, "{kind} {topic}");
        }
        let rig_topics = rig_topics(kind);
        for topic in &rig_topics {
            assert_eq!(
                v["channels"][topic]["messages"].as_u64(),
                Some(ticks),
                "{kind} {topic}"
            );
        }
        // Each rig channel's first message, as Python decoded it from the
        // schema in the file: the channel's fields, with the CSV's values.
        let rec = maglev_tests::read_recording(&csv);
        let p = Presentation::for_kind(
            RigKind::ALL
                .into_iter()
                .find(|k| k.as_str() == kind)
                .expect("a kind"),
        );
        for ch in p.channels {
            let first = v["channels"][format!("/{}", ch.topic)]["first"]
                .as_object()
                .unwrap_or_else(|| panic!("{kind} {}: no first message: {v}", ch.topic));
            let names: Vec<&str> = std::iter::once("t_s")
                .chain(ch.columns.iter().copied())
                .collect();
            let mut want = names.clone();
            want.sort();
            let mut got: Vec<&str> = first.keys().map(String::as_str).collect();
            got.sort();
            assert_eq!(got, want, "{kind} {}", ch.topic);
            for name in names {
                let csv_value = maglev_tests::column(&rec, name)[0];
                let py = first[name].as_f64();
                assert!(
                    py.map(f64::to_bits) == Some(csv_value.to_bits())
                        || (py.is_none() && csv_value.is_nan()),
                    "{kind} {}: {name} is {:?} in Python, {csv_value} in the CSV",
                    ch.topic,
                    first[name]
                );
            }
        }
        assert_eq!(v["metadata"]["maglev"]["kind"], kind);
        let events = v["channels"]["/events"]["messages"].as_u64().unwrap_or(0);
        assert_eq!(
            v["message_count"].as_u64(),
            Some(rig_topics.len() as u64 * ticks + events)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// In real time the recording has the run's latency at the telemetry rate
/// and names the stack; its export is a CSV with a row per message.
#[test]
fn a_realtime_mcap_has_latency_and_exports() {
    let dir = scratch("mcap-rt");
    let (mcap, csv) = (dir.join("rt.mcap"), dir.join("rt.csv"));
    let name = unique_name("mcap-rt");
    run_ok(&name, &["--duration", "1", "--record", s(&mcap)]);
    let (channels, meta) = read(&mcap);
    assert_eq!(meta["clock"], "realtime");
    assert_eq!(meta["stack"], name);
    let latency = &channels["/latency"];
    assert!(latency.log_times.len() > 10, "{}", latency.log_times.len());
    let first = latency.first.as_ref().expect("a latency message");
    assert!(
        first["hops_sensor_to_actuator"]["count"].is_u64(),
        "{first}"
    );
    let rows = channels["/state"].log_times.len();
    assert!(rows > 1000, "{rows} rows");
    let out = export(&mcap, &csv);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(rows_of(&csv), rows);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `tune --record` puts every stage in one file: the push-pull rig's
/// channels, and one `stage` event per stage.
#[test]
fn a_tuning_run_records_its_stages_in_one_file() {
    let dir = scratch("mcap-tune");
    let (mcap, csv) = (dir.join("t.mcap"), dir.join("t.csv"));
    supervisor_ok(&["tune", "--record", s(&mcap)]);
    let (channels, meta) = read(&mcap);
    assert_eq!(meta["recorded_by"], "supervisor tune");
    assert_eq!(channels["/state"].schema, "maglev.pushpull.state");
    assert_eq!(channels["/events"].log_times.len(), 5);
    assert!(
        channels["/events"]
            .log_times
            .windows(2)
            .all(|w| w[0] <= w[1]),
        "stages in order"
    );
    let out = export(&mcap, &csv);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let events = std::fs::read_to_string(dir.join("t.events.csv")).expect("events");
    assert_eq!(events.lines().count(), 6, "{events}");
    assert!(events.contains(",tuner,\"(e) PD tuning"), "{events}");
    assert_eq!(rows_of(&csv), channels["/state"].log_times.len());
    let _ = std::fs::remove_dir_all(&dir);
}

fn assert_export_refused(mcap: &Path, csv: &Path, says: &str) {
    let out = export(mcap, csv);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(says), "wanted '{says}' in: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!csv.exists(), "a refused export leaves no CSV");
}

/// What is not a whole maglev MCAP recording is refused by name, and no
/// CSV is left; a recording format the extension does not name is refused
/// before the run.
#[test]
fn bad_recordings_are_refused_by_name() {
    let dir = scratch("mcap-bad");
    let (mcap, csv) = (dir.join("r.mcap"), dir.join("x.csv"));
    record("mcap-bad", "suspension", "sim", &mcap);
    let bytes = std::fs::read(&mcap).expect("recording");

    let not_mcap = dir.join("text.mcap");
    std::fs::write(&not_mcap, "t_s,gap_m\n0,0.006\n").expect("write");
    assert_export_refused(&not_mcap, &csv, "not an MCAP file");

    // Cut before its first chunk ends: no row can be recovered.
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len().min(4096)]).expect("write");
    assert_export_refused(&cut, &csv, "before its first complete chunk");

    // Valid MCAP files: of someone else's channels, and of the state
    // channel alone.
    let channel_of = |path: &Path, schema: (&str, &str, &[u8]), topic: &str, message: &[u8]| {
        let (name, encoding, data) = schema;
        let file = std::fs::File::create(path).expect("create");
        let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).expect("writer");
        let sid = w.add_schema(name, encoding, data).expect("schema");
        let message_encoding = if encoding == "jsonschema" {
            "json"
        } else {
            encoding
        };
        let cid = w
            .add_channel(sid, topic, message_encoding, &BTreeMap::new())
            .expect("channel");
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&header, message).expect("message");
        w.finish().expect("finish");
    };
    let one_channel = |path: &Path, schema: &str, topic: &str, message: &[u8]| {
        channel_of(path, (schema, "jsonschema", b"{}"), topic, message)
    };
    let other = dir.join("other.mcap");
    one_channel(&other, "pose", "/pose", b"{}");
    assert_export_refused(&other, &csv, "no maglev rig channels");
    assert_export_refused(&other, &csv, "/pose");
    let state_only = dir.join("state.mcap");
    let state = b"{\"t_s\":0,\"gap_m\":0.006,\"velocity_m_s\":0,\"current_a\":1,\"voltage_v\":0,\"amp_mean_v\":0,\"amp_safe\":0}";
    one_channel(&state_only, "maglev.suspension.state", "/state", state);
    assert_export_refused(
        &state_only,
        &csv,
        "no channel /measurement, /command, /drive",
    );
    let bad_message = dir.join("bad.mcap");
    one_channel(
        &bad_message,
        "maglev.suspension.state",
        "/state",
        b"{\"t_s\":0}",
    );
    assert_export_refused(&bad_message, &csv, "no field 'gap_m'");
    // Protobuf: a schema without one of the channel's fields, and an
    // encoding export does not read.
    let state = Presentation::for_kind(RigKind::Suspension).channels[0];
    let narrow = maglev::channels::Channel {
        topic: "state",
        columns: &state.columns[1..],
    };
    let schema = maglev_stack::proto::schema("maglev.suspension.state", &narrow);
    let no_field = dir.join("nofield.mcap");
    channel_of(
        &no_field,
        ("maglev.suspension.state", "protobuf", &schema),
        "/state",
        b"",
    );
    assert_export_refused(&no_field, &csv, &format!("no field '{}'", state.columns[0]));
    let cdr = dir.join("cdr.mcap");
    channel_of(
        &cdr,
        ("maglev.suspension.state", "ros2msg", b""),
        "/state",
        b"",
    );
    assert_export_refused(&cdr, &csv, "messages in 'ros2msg'");

    let missing = dir.join("nowhere.mcap");
    assert_export_refused(&missing, &csv, "cannot open the recording");

    let out = supervisor(&[
        "run",
        "--clock",
        "sim",
        "--duration",
        "0.01",
        "--record",
        s(&dir.join("r.bag")),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("FILE.csv or FILE.mcap"),
        "{err}"
    );
    assert!(!dir.join("r.bag").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording whose rig channels are JSON (`maglev::channels`' messages,
/// as recordings were written before protobuf) still exports to its CSV.
#[test]
fn a_json_recording_still_exports_to_its_csv() {
    let dir = scratch("mcap-json");
    let (mcap, csv) = (dir.join("old.mcap"), dir.join("old.csv"));
    let p = Presentation::for_kind(RigKind::Suspension);
    let rows: Vec<Vec<f64>> = (0..3u32)
        .map(|k| {
            (0..p.columns.len())
                .map(|i| match i {
                    0 => f64::from(k) * 2e-4,
                    _ => f64::from(k * 10 + i as u32) / 3.0,
                })
                .collect()
        })
        .collect();
    let file = std::fs::File::create(&mcap).expect("create");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).expect("writer");
    let ids: Vec<u16> = p
        .channels
        .iter()
        .map(|ch| {
            let name = maglev::channels::schema_name_of(RigKind::Suspension, ch.topic);
            let schema = maglev::channels::schema(ch).to_string();
            let sid = w
                .add_schema(&name, "jsonschema", schema.as_bytes())
                .expect("schema");
            w.add_channel(sid, &format!("/{}", ch.topic), "json", &BTreeMap::new())
                .expect("channel")
        })
        .collect();
    let mut want = format!("{}\n", p.columns.join(","));
    for (k, row) in rows.iter().enumerate() {
        for (ch, id) in p.channels.iter().zip(&ids) {
            let mut text = String::new();
            maglev::channels::write_message(p.columns, ch, row, &mut text);
            let header = mcap::records::MessageHeader {
                channel_id: *id,
                sequence: k as u32,
                log_time: k as u64,
                publish_time: k as u64,
            };
            w.write_to_known_channel(&header, text.as_bytes())
                .expect("message");
        }
        maglev::record::write_csv(row, &mut want);
    }
    w.finish().expect("finish");
    drop(w);
    let out = export(&mcap, &csv);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read_to_string(&csv).expect("exported"), want);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording its run did not finish (kill -9, a power cut) keeps every
/// complete chunk: `export` writes their rows, the first rows of the whole
/// recording's export byte for byte, and warns that the rest is lost.
#[test]
fn a_truncated_recording_exports_its_complete_chunks() {
    let dir = scratch("mcap-cut");
    let (mcap, full, part) = (
        dir.join("r.mcap"),
        dir.join("full.csv"),
        dir.join("part.csv"),
    );
    run_ok(
        &unique_name("mcapcut"),
        &["--clock", "sim", "--duration", "4", "--record", s(&mcap)],
    );
    assert!(export(&mcap, &full).status.success());
    let bytes = std::fs::read(&mcap).expect("recording");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let out = export(&cut, &part);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("ends in the middle of a record"), "{err}");
    let (full, part) = (
        std::fs::read(&full).expect("full"),
        std::fs::read(&part).expect("part"),
    );
    let rows = part.iter().filter(|b| **b == b'\n').count() - 1;
    assert!(
        rows > 1000 && rows < 20_000,
        "{rows} rows recovered of 20000"
    );
    assert!(
        full.starts_with(&part),
        "the recovered rows differ from the whole export's"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
