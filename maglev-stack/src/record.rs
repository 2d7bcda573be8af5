//! A run's recording, CSV or MCAP by the file's extension, written by a
//! thread of its own outside every loop (the supervisor sees each joined
//! row after the children have moved on, and only queues it); and the MCAP
//! file's extra channels.
//!
//! CSV: a header and one row per sensor tick (the rig's
//! [`RigRecording::COLUMNS`]), the events beside it in `NAME.events.csv`.
//!
//! MCAP: one channel per topic of [`RigRecording::CHANNELS`] (`/state`,
//! `/measurement`, `/command`, `/drive`; protobuf messages of
//! [`crate::proto`], their descriptors as schemas), one message per row
//! and channel,
//! log and publish time the row's own `t_s`; `/events` (the watch's
//! faults and recoveries, a tuner's stages) and `/latency` (the real-time
//! run's loop and hop statistics at the telemetry rate), whose messages
//! are defined here, once; and a metadata record `maglev` naming the run.
//! The file is written by [`crate::mcap_file`]: chunks compressed with
//! lz4 (deterministic) and nothing of the wall clock, so a lock-step run
//! gives the same bytes every time (and `--clock sim` those of `--clock
//! lockstep`).

use crate::proto;
use crate::watch::Event;
use anyhow::{bail, Context};
use maglev::channels::schema_name_of;
use maglev::rigs::registry::Presentation;
use maglev::rigs::Rig;
use maglev_bus::join::{header, Row, MAX_COLUMNS};
use maglev_bus::samples::{LatencyBrief, TELEMETRY_LATENCY};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A recording's format, chosen by its file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Csv,
    Mcap,
}

impl Format {
    /// `.csv` or `.mcap` (any case); anything else is refused by name.
    pub fn of(path: &Path) -> anyhow::Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("csv") => Ok(Format::Csv),
            Some("mcap") => Ok(Format::Mcap),
            _ => bail!(
                "--record {}: a recording is FILE.csv or FILE.mcap (its extension says which)",
                path.display()
            ),
        }
    }
}

/// Where the faults and recoveries of a CSV recording go: `run.csv` →
/// `run.events.csv`.
pub fn events_path(record: &Path) -> PathBuf {
    record.with_extension("events.csv")
}

/// The topic of a channel: `/state`, `/events`, ...
pub fn topic(name: &str) -> String {
    format!("/{name}")
}

/// The topic of the faults, recoveries and stages.
pub const EVENTS: &str = "events";
/// The topic of the loop and hop statistics.
pub const LATENCY: &str = "latency";
/// The schema of [`LATENCY`], the same for every rig.
pub const LATENCY_SCHEMA: &str = "maglev.latency";
/// The name of the metadata record that names the run.
pub const METADATA_NAME: &str = "maglev";

/// One event as a recording carries it.
#[derive(Debug, Clone, PartialEq)]
pub struct EventRecord {
    /// Run time, s.
    pub t_s: f64,
    /// `exited`, `restarting`, `recovered`, `stalled`, `outside` (the
    /// watch's), `stage` (a tuner's).
    pub kind: String,
    /// The process it concerns (`plant-proc`, …; `tuner` for a stage).
    pub child: String,
    pub text: String,
}

impl From<&Event> for EventRecord {
    fn from(e: &Event) -> EventRecord {
        EventRecord {
            t_s: e.t_s,
            kind: e.kind.as_str().to_string(),
            child: e.process.to_string(),
            text: e.what.clone(),
        }
    }
}

impl EventRecord {
    /// Its `/events` message.
    pub fn message(&self) -> String {
        serde_json::json!({
            "t_s": self.t_s,
            "kind": self.kind,
            "child": self.child,
            "text": self.text,
        })
        .to_string()
    }

    /// An `/events` message read back.
    pub fn parse(message: &[u8]) -> Result<EventRecord, String> {
        let v: serde_json::Value = serde_json::from_slice(message)
            .map_err(|e| format!("an /events message is not JSON: {e}"))?;
        let text = |k: &str| {
            v[k].as_str()
                .map(str::to_string)
                .ok_or_else(|| format!("an /events message has no text field '{k}': {v}"))
        };
        Ok(EventRecord {
            t_s: v["t_s"]
                .as_f64()
                .ok_or_else(|| format!("an /events message has no number 't_s': {v}"))?,
            kind: text("kind")?,
            child: text("child")?,
            text: text("text")?,
        })
    }
}

/// The JSON schema of `/events`.
pub fn events_schema() -> serde_json::Value {
    serde_json::json!({
        "type": "object",
        "properties": {
            "t_s": { "type": "number" },
            "kind": { "type": "string" },
            "child": { "type": "string" },
            "text": { "type": "string" },
        },
        "required": ["t_s", "kind", "child", "text"],
    })
}

/// The header of a CSV recording's events file.
pub const EVENTS_HEADER: &str = "t_s,process,event\n";

/// One line of the events file.
pub fn events_csv_line(e: &EventRecord) -> String {
    format!("{},{},\"{}\"\n", e.t_s, e.child, e.text.replace('"', "'"))
}

/// The events file of a CSV recording: `t_s,process,event`.
pub fn events_csv(events: &[EventRecord]) -> String {
    let mut text = String::from(EVENTS_HEADER);
    for e in events {
        text.push_str(&events_csv_line(e));
    }
    text
}

/// A path-safe key for a dotted or dashed name (`loops.plant.wakeup` →
/// `loops_plant_wakeup`), so that a viewer plots
/// `/latency.loops_plant_wakeup.p99_us` without configuration.
pub fn key(name: &str) -> String {
    name.replace(['.', '-'], "_")
}

/// The `/latency` message, in recordings and live views alike: the
/// telemetry's statistics ([`TELEMETRY_LATENCY`] names them) by
/// [`key`]; a statistic without samples has no quantiles (`null`).
pub fn latency_value(t_s: f64, briefs: &[LatencyBrief; 5]) -> serde_json::Value {
    use crate::output::f32_value;
    let mut v = serde_json::Map::new();
    v.insert("t_s".into(), crate::output::json_number(t_s));
    for (b, name) in briefs.iter().zip(TELEMETRY_LATENCY) {
        let q = |x: f32| {
            if b.count == 0 {
                serde_json::Value::Null
            } else {
                f32_value(x)
            }
        };
        v.insert(
            key(name),
            serde_json::json!({
                "count": b.count,
                "misses": b.misses,
                "p50_us": q(b.p50_us),
                "p99_us": q(b.p99_us),
                "max_us": q(b.max_us),
            }),
        );
    }
    serde_json::Value::Object(v)
}

/// [`latency_value`] as text.
pub fn latency_message(t_s: f64, briefs: &[LatencyBrief; 5]) -> String {
    latency_value(t_s, briefs).to_string()
}

/// The JSON schema of `/latency`.
pub fn latency_schema() -> serde_json::Value {
    let number = serde_json::json!({ "type": ["number", "null"] });
    let mut props = serde_json::Map::new();
    props.insert("t_s".into(), serde_json::json!({ "type": "number" }));
    for name in TELEMETRY_LATENCY {
        props.insert(
            key(name),
            serde_json::json!({
                "type": "object",
                "properties": {
                    "count": { "type": "integer" },
                    "misses": { "type": "integer" },
                    "p50_us": number,
                    "p99_us": number,
                    "max_us": number,
                },
            }),
        );
    }
    serde_json::json!({ "type": "object", "properties": props, "required": ["t_s"] })
}

/// What a recording says of its run (the MCAP metadata record
/// [`METADATA_NAME`]): what its samples depend on, so that equal runs give
/// equal files. The stack's name is there in real time only, and a sim
/// run says `clock: lockstep`: it records what lock-step records.
#[derive(Debug, Clone, Default)]
pub struct RunInfo {
    pub fields: BTreeMap<String, String>,
}

impl RunInfo {
    /// `recorded_by`: `supervisor run`, `supervisor tune`, ...
    pub fn new<R: Rig>(rig: &R, recorded_by: &str, clock: &str) -> RunInfo {
        let mut info = RunInfo::default();
        info.set("recorded_by", recorded_by)
            .set("rig", rig.name())
            .set("kind", R::KIND.as_str())
            .set("clock", clock)
            .set("version", env!("CARGO_PKG_VERSION"));
        info
    }

    pub fn set(&mut self, key: &str, value: impl ToString) -> &mut RunInfo {
        self.fields.insert(key.to_string(), value.to_string());
        self
    }
}

/// A recording's file, handed whole buffers: each MiB written is sent on
/// to the disk at once (`sync_file_range`, which starts the write-back and
/// does not wait for it), so that the device writes while the run goes on
/// and the `fsync` at the end waits only for the last of it; the kernel
/// would otherwise start only seconds later, or at that `fsync`.
struct RecordingFile {
    file: File,
    written: u64,
    sent: u64,
}

/// The buffer in front of a [`RecordingFile`]: one `write` per this many
/// bytes, not per 8 KiB.
const FILE_BUFFER: usize = 1 << 20;

impl RecordingFile {
    fn buffered(file: File) -> BufWriter<RecordingFile> {
        BufWriter::with_capacity(
            FILE_BUFFER,
            RecordingFile {
                file,
                written: 0,
                sent: 0,
            },
        )
    }

    fn sync_all(&self) -> std::io::Result<()> {
        self.file.sync_all()
    }
}

impl Write for RecordingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        if self.written - self.sent >= FILE_BUFFER as u64 {
            use std::os::fd::AsRawFd;
            // SAFETY: a plain system call on this file's open descriptor,
            // over a range of it; it reads no memory of ours. Its result
            // is not needed: only the final fsync's is.
            unsafe {
                libc::sync_file_range(
                    self.file.as_raw_fd(),
                    self.sent as libc::off64_t,
                    (self.written - self.sent) as libc::off64_t,
                    libc::SYNC_FILE_RANGE_WRITE,
                );
            }
            self.sent = self.written;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// MCAP's writer goes back to fill in each chunk's header: the next
/// range sent starts at the lower of where it was and where it goes.
impl std::io::Seek for RecordingFile {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        let at = self.file.seek(to)?;
        self.written = at;
        self.sent = self.sent.min(at);
        Ok(at)
    }
}

/// The MCAP side of a [`Recorder`].
struct Mcap {
    file: crate::mcap_file::McapFile<BufWriter<RecordingFile>>,
    path: PathBuf,
    /// The rig's channels, in [`RigRecording::CHANNELS`] order: their ids
    /// and where their fields sit in a row.
    rig_ids: Vec<u16>,
    fields: Vec<proto::Fields>,
    events_id: u16,
    latency_id: u16,
}

/// A time in seconds as MCAP's nanoseconds (0 for what has none).
fn nanos(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e9).round() as u64
    } else {
        0
    }
}

impl Mcap {
    fn create(
        path: &Path,
        rig: &Presentation,
        info: &RunInfo,
        compress: crate::mcap_file::Compress,
    ) -> anyhow::Result<Mcap> {
        let out = File::create(path)
            .with_context(|| format!("cannot create the recording {}", path.display()))?;
        let ctx = || format!("cannot write the recording {}", path.display());
        let mut file = crate::mcap_file::McapFile::new(
            RecordingFile::buffered(out),
            &format!("maglev supervisor {}", env!("CARGO_PKG_VERSION")),
            compress,
        )
        .with_context(ctx)?;
        let mut rig_ids = Vec::with_capacity(rig.channels.len());
        let mut fields = Vec::with_capacity(rig.channels.len());
        for ch in rig.channels {
            let name = schema_name_of(rig.kind, ch.topic);
            let id = file
                .schema(&name, proto::ENCODING, &proto::schema(&name, ch))
                .and_then(|id| file.channel(id, &topic(ch.topic), proto::ENCODING))
                .with_context(ctx)?;
            rig_ids.push(id);
            fields.push(proto::Fields::new(rig.columns, ch).map_err(anyhow::Error::msg)?);
        }
        // The stack's own channels, a message now and then: JSON.
        let mut json_channel = |name: &str, topic_name: &str, schema: serde_json::Value| {
            let id = file.schema(name, "jsonschema", schema.to_string().as_bytes())?;
            file.channel(id, &topic(topic_name), "json")
        };
        let events_id = json_channel("maglev.event", EVENTS, events_schema()).with_context(ctx)?;
        let latency_id =
            json_channel(LATENCY_SCHEMA, LATENCY, latency_schema()).with_context(ctx)?;
        file.metadata(METADATA_NAME, &info.fields)
            .with_context(ctx)?;
        Ok(Mcap {
            file,
            path: path.to_path_buf(),
            rig_ids,
            fields,
            events_id,
            latency_id,
        })
    }

    fn write(&mut self, channel_id: u16, sequence: u32, t_s: f64, data: &[u8]) {
        self.file.message(channel_id, sequence, nanos(t_s), |b| {
            b.extend_from_slice(data)
        });
    }

    fn row(&mut self, sequence: u32, r: &Row) {
        let t = nanos(r.values().first().copied().unwrap_or(f64::NAN));
        for (id, fields) in self.rig_ids.iter().zip(&self.fields) {
            self.file
                .message(*id, sequence, t, |b| fields.encode(r.values(), b));
        }
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        let ctx = || format!("cannot write the recording {}", self.path.display());
        let out = self.file.finish().with_context(ctx)?;
        // On disk before the run reports it written, as the CSV is.
        let out = out
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(ctx)?;
        out.sync_all().with_context(ctx)
    }
}

enum Sink {
    Csv {
        out: BufWriter<RecordingFile>,
        path: PathBuf,
        /// The events file, written as each event comes: a run that ends
        /// uncleanly keeps every event before.
        events: File,
        events_path: PathBuf,
        /// The first write that failed, and how many rows the file holds.
        failed: Option<(std::io::Error, u64)>,
    },
    Mcap(Box<Mcap>),
}

/// What the loop hands the writer, in the order it is to be written.
enum Item {
    Row(Row),
    Event(EventRecord),
    Latency {
        t_s: f64,
        briefs: [LatencyBrief; 5],
        sequence: u64,
    },
    /// A `/latency` message as a remote stack sent it.
    LatencyMessage(Vec<u8>),
}

/// How many items the loop may be ahead of the writer: 3.3 s of rows at
/// 5 kHz (under 3 MiB), so that a disk that stalls for seconds loses
/// nothing.
pub const QUEUE_ROWS: usize = 1 << 14;

/// The writer's nap when the queue is empty: lock-step, the fastest
/// queued clock at about 30 rows per ms, fills 0.1 % of [`QUEUE_ROWS`]
/// meanwhile.
const WRITER_NAP: Duration = Duration::from_micros(500);

/// The writer's side: formats and writes what the queue brings, on its
/// own thread.
struct Writer {
    sink: Sink,
    line: String,
    /// Rows written (or refused by a failed file).
    rows: u64,
    /// Events written.
    events: u32,
    /// `/latency` messages of [`Item::LatencyMessage`] written.
    latency_seen: u64,
}

impl Writer {
    fn write(&mut self, item: Item) {
        match item {
            Item::Row(r) => self.row(&r),
            Item::Event(e) => self.event(e),
            Item::Latency {
                t_s,
                briefs,
                sequence,
            } => {
                if let Sink::Mcap(m) = &mut self.sink {
                    m.write(
                        m.latency_id,
                        sequence as u32,
                        t_s,
                        latency_message(t_s, &briefs).as_bytes(),
                    );
                }
            }
            Item::LatencyMessage(message) => self.latency_message(&message),
        }
    }

    fn row(&mut self, r: &Row) {
        let sequence = self.rows as u32;
        self.rows += 1;
        match &mut self.sink {
            Sink::Csv { out, failed, .. } => {
                if failed.is_none() {
                    self.line.clear();
                    r.write_csv(&mut self.line);
                    // A write error (a full disk) stops the file here; the
                    // run ends with it reported (`finish`).
                    if let Err(e) = out.write_all(self.line.as_bytes()) {
                        *failed = Some((e, sequence as u64));
                    }
                }
            }
            Sink::Mcap(m) => m.row(sequence, r),
        }
    }

    fn event(&mut self, e: EventRecord) {
        match &mut self.sink {
            // Events are rare (faults, restarts): each reaches the file
            // at once, with the rows before it.
            Sink::Csv {
                out,
                events,
                failed,
                ..
            } => {
                if failed.is_none() {
                    let written = out
                        .flush()
                        .and_then(|()| events.write_all(events_csv_line(&e).as_bytes()));
                    if let Err(err) = written {
                        *failed = Some((err, self.rows));
                    }
                }
            }
            Sink::Mcap(m) => m.write(m.events_id, self.events, e.t_s, e.message().as_bytes()),
        }
        self.events += 1;
    }

    /// A message without a number `t_s` is left out.
    fn latency_message(&mut self, message: &[u8]) {
        let Sink::Mcap(m) = &mut self.sink else {
            return;
        };
        let t_s = serde_json::from_slice::<serde_json::Value>(message)
            .ok()
            .and_then(|v| v["t_s"].as_f64());
        if let Some(t_s) = t_s {
            let sequence = self.latency_seen as u32;
            self.latency_seen += 1;
            m.write(m.latency_id, sequence, t_s, message);
        }
    }

    /// Writes what comes until the loop's side is gone, then ends the file.
    fn run(mut self, mut queue: rtrb::Consumer<Item>) -> anyhow::Result<()> {
        loop {
            match queue.pop() {
                Ok(item) => self.write(item),
                Err(_) if queue.is_abandoned() => {
                    // The producer pushed its last item before it went.
                    while let Ok(item) = queue.pop() {
                        self.write(item);
                    }
                    return self.finish();
                }
                Err(_) => std::thread::sleep(WRITER_NAP),
            }
        }
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        match &mut self.sink {
            Sink::Csv {
                out,
                path,
                events,
                events_path,
                failed,
            } => {
                if failed.is_none() {
                    let done = out
                        .flush()
                        .and_then(|()| out.get_ref().sync_all())
                        .and_then(|()| events.sync_all());
                    if let Err(e) = done {
                        *failed = Some((e, self.rows));
                    }
                }
                match failed.take() {
                    None => Ok(()),
                    Some((e, kept)) => Err(crate::exit::Exit::Failed.error(format!(
                        "cannot write the recording {} ({e}): it holds at most the first \
                         {kept} of {} rows, and {} the events up to then; free space or \
                         choose another place with --record",
                        path.display(),
                        self.rows,
                        events_path.display()
                    ))),
                }
            }
            Sink::Mcap(m) => m.finish(),
        }
    }
}

/// How the caller's rows reach the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Written by the caller's thread as they come: `--clock sim`, whose
    /// two threads already keep both cores busy (a writer thread there
    /// only takes turns with them: 2.6× the unrecorded run with a CSV,
    /// against 1.6× inline), and recordings made after the fact.
    Inline,
    /// Queued for the writer thread; the caller waits for room when it is
    /// [`QUEUE_ROWS`] behind: lock-step, which must record every row and
    /// leaves a core idle between hand-overs.
    Wait,
    /// Queued, and dropped when there is no room: a real-time loop never
    /// waits, and the recording's end reports how many rows it lacks.
    Drop,
}

/// Where a [`Recorder`]'s items go.
enum Route {
    None,
    Inline(Box<Writer>),
    Queue {
        producer: rtrb::Producer<Item>,
        thread: std::thread::JoinHandle<anyhow::Result<()>>,
    },
}

/// Something that sees every recorded row as it is recorded (outside the
/// real-time loops, as the recorder is): `supervisor soak`'s judge.
pub type RowObserver<'a> = &'a mut dyn FnMut(&Row);

/// Records a run's rows, events and latency, to CSV or MCAP or nowhere;
/// counts the rows and keeps each column's peak either way.
///
/// Queued ([`Delivery`]), the caller's loop only copies each row into a
/// bounded queue ([`QUEUE_ROWS`]); a thread of the recorder's own formats,
/// compresses and writes it, so that neither the encoding nor a slow disk
/// sits in the loop. The thread is started by `create`, before the caller
/// takes a real-time policy or a CPU, so it has neither.
pub struct Recorder<'o> {
    /// [`Route::None`] without a file, and once finished.
    route: Route,
    path: Option<PathBuf>,
    delivery: Delivery,
    /// Rows handed to the recorder.
    pub rows: u64,
    /// Rows the queue had no room for ([`Delivery::Drop`]).
    dropped: u64,
    /// Events the queue had no room for, queued again before the next
    /// row: an event is never dropped.
    overflow: std::collections::VecDeque<EventRecord>,
    peaks: [f64; MAX_COLUMNS],
    pub observe: Option<RowObserver<'o>>,
    /// How many of the watch's events have been taken.
    taken: usize,
}

impl<'o> Recorder<'o> {
    /// A recorder of rig `R` to `path` (by its extension), or to nowhere.
    pub fn create<R: Rig>(
        path: Option<&Path>,
        info: &RunInfo,
        delivery: Delivery,
    ) -> anyhow::Result<Recorder<'o>> {
        Recorder::create_for(path, &Presentation::of::<R>(), info, delivery)
    }

    /// [`Recorder::create`] for a rig known by its columns and channels
    /// (a remote stack's telemetry names only its kind).
    pub fn create_for(
        path: Option<&Path>,
        rig: &Presentation,
        info: &RunInfo,
        delivery: Delivery,
    ) -> anyhow::Result<Recorder<'o>> {
        let sink = match path {
            None => None,
            Some(p) => Some(match Format::of(p)? {
                Format::Csv => {
                    let mut out =
                        RecordingFile::buffered(File::create(p).with_context(|| {
                            format!("cannot create the recording {}", p.display())
                        })?);
                    out.write_all(header(rig.columns).as_bytes())?;
                    let events_path = events_path(p);
                    let mut events = File::create(&events_path).with_context(|| {
                        format!("cannot create the events file {}", events_path.display())
                    })?;
                    events.write_all(EVENTS_HEADER.as_bytes())?;
                    Sink::Csv {
                        out,
                        path: p.to_path_buf(),
                        events,
                        events_path,
                        failed: None,
                    }
                }
                Format::Mcap => {
                    // Inline (the sim clock's own thread, or after the
                    // fact): its chunks are compressed beside it, on the
                    // core its partner leaves idle while it waits. A queue's
                    // writer thread is off the loop already.
                    let compress = match delivery {
                        Delivery::Inline => crate::mcap_file::Compress::Thread,
                        Delivery::Wait | Delivery::Drop => crate::mcap_file::Compress::Here,
                    };
                    Sink::Mcap(Box::new(Mcap::create(p, rig, info, compress)?))
                }
            }),
        };
        let writer = sink.map(|sink| Writer {
            sink,
            line: String::new(),
            rows: 0,
            events: 0,
            latency_seen: 0,
        });
        let route = match (writer, delivery) {
            (None, _) => Route::None,
            (Some(w), Delivery::Inline) => Route::Inline(Box::new(w)),
            (Some(w), Delivery::Wait | Delivery::Drop) => {
                let (producer, consumer) = rtrb::RingBuffer::new(QUEUE_ROWS);
                let thread = std::thread::Builder::new()
                    .name("recorder".into())
                    .spawn(move || w.run(consumer))
                    .context("cannot start the recording's writer thread")?;
                Route::Queue { producer, thread }
            }
        };
        Ok(Recorder {
            route,
            path: path.map(Path::to_path_buf),
            delivery,
            rows: 0,
            dropped: 0,
            overflow: std::collections::VecDeque::new(),
            peaks: [0.0; MAX_COLUMNS],
            observe: None,
            taken: 0,
        })
    }

    /// The writer thread, when rows are queued for one.
    pub fn writer_thread(&self) -> Option<libc::pthread_t> {
        use std::os::unix::thread::JoinHandleExt;
        match &self.route {
            Route::Queue { thread, .. } => Some(thread.as_pthread_t()),
            Route::None | Route::Inline(_) => None,
        }
    }

    /// Hands `item` to the writer; what did not fit, when the queue is
    /// full under [`Delivery::Drop`], comes back. A writer that is gone (it
    /// panicked) takes everything: `finish` reports it.
    #[must_use]
    fn push(&mut self, mut item: Item) -> Option<Item> {
        let producer = match &mut self.route {
            Route::None => return None,
            Route::Inline(w) => {
                w.write(item);
                return None;
            }
            Route::Queue { producer, .. } => producer,
        };
        loop {
            match producer.push(item) {
                Ok(()) => return None,
                Err(_) if producer.is_abandoned() => return None,
                Err(rtrb::PushError::Full(back)) => match self.delivery {
                    Delivery::Drop => return Some(back),
                    Delivery::Inline | Delivery::Wait => {
                        item = back;
                        std::thread::sleep(WRITER_NAP);
                    }
                },
            }
        }
    }

    pub fn row(&mut self, r: &Row) {
        self.rows += 1;
        if let Some(f) = &mut self.observe {
            f(r);
        }
        for (p, v) in self.peaks.iter_mut().zip(r.values()) {
            if v.is_finite() {
                *p = p.max(v.abs());
            }
        }
        if !self.overflow.is_empty() {
            self.push_overflow();
        }
        if self.push(Item::Row(*r)).is_some() {
            self.dropped += 1;
        }
    }

    /// Queues the events that found no room, oldest first, as far as
    /// there is room now.
    fn push_overflow(&mut self) {
        while let Some(e) = self.overflow.pop_front() {
            if let Some(Item::Event(e)) = self.push(Item::Event(e)) {
                self.overflow.push_front(e);
                return;
            }
        }
    }

    /// Records one event. A real-time loop that finds the queue full keeps
    /// it until there is room, after those already waiting: events are few
    /// and each one counts.
    pub fn event(&mut self, e: EventRecord) {
        self.push_overflow();
        if !self.overflow.is_empty() {
            self.overflow.push_back(e);
        } else if let Some(Item::Event(e)) = self.push(Item::Event(e)) {
            self.overflow.push_back(e);
        }
    }

    /// Records the watch's events not recorded yet (`events` only grows).
    pub fn events(&mut self, events: &[Event]) {
        for e in events.get(self.taken..).unwrap_or(&[]) {
            self.event(e.into());
        }
        self.taken = self.taken.max(events.len());
    }

    /// Records the telemetry's latency statistics at run time `t_s` (MCAP
    /// only: the CSV has no place for them).
    /// A real-time loop that finds the queue full leaves one out: each
    /// holds the statistics since the start, and the next follows in 10 ms.
    pub fn latency(&mut self, t_s: f64, briefs: &[LatencyBrief; 5], sequence: u64) {
        let _ = self.push(Item::Latency {
            t_s,
            briefs: *briefs,
            sequence,
        });
    }

    /// Records a `/latency` message as it came (MCAP only), at its own
    /// `t_s`: a remote stack's, which `record --connect` receives encoded.
    /// A message without a number `t_s` is left out.
    pub fn latency_message(&mut self, message: &[u8]) {
        let _ = self.push(Item::LatencyMessage(message.to_vec()));
    }

    /// Each column's peak |value| with its name (`t_s` left out).
    pub fn named_peaks<R: Rig>(&self) -> Vec<(&'static str, f64)> {
        R::COLUMNS.iter().copied().zip(self.peaks).skip(1).collect()
    }

    /// Ends the recording once the writer has written everything queued:
    /// the CSV and its events file flushed and synced to disk, the MCAP
    /// file's summary written. A write that failed on the way, or rows the
    /// queue had no room for, are the error, saying what the file holds.
    pub fn finish(&mut self) -> anyhow::Result<()> {
        // Off the loop now: the events still waiting may wait for room.
        self.delivery = Delivery::Wait;
        self.push_overflow();
        let written = match std::mem::replace(&mut self.route, Route::None) {
            Route::None => return Ok(()),
            Route::Inline(mut w) => Ok(w.finish()),
            // Dropping the producer tells the writer that nothing follows.
            Route::Queue { producer, thread } => {
                drop(producer);
                thread.join()
            }
        };
        let path = self.path.as_deref().unwrap_or(Path::new("")).display();
        match written {
            Ok(Ok(())) if self.dropped == 0 => Ok(()),
            Ok(Ok(())) => Err(crate::exit::Exit::Failed.error(format!(
                "the recording {path} lacks {} of {} rows: its writer fell more than \
                 {QUEUE_ROWS} rows behind the loop (a disk that stalled for seconds, or a \
                 host without a spare core); record to a faster disk or give the run \
                 fewer neighbours",
                self.dropped, self.rows
            ))),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(crate::exit::Exit::Failed.error(format!(
                "the recording {path} is incomplete: its writer thread panicked (a bug; \
                 please report it with the run's command)"
            ))),
        }
    }
}

impl Drop for Recorder<'_> {
    /// A recorder dropped unfinished (an error ended the run) still ends
    /// its file, so that what was recorded stays readable.
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::suspension::SuspensionRig;
    use maglev::rigs::RigRecording;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("maglev-record-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("run.csv")
    }

    fn row(k: u64) -> Row {
        let mut values = [f64::NAN; MAX_COLUMNS];
        values[0] = k as f64 * 2e-4;
        values[1] = k as f64;
        Row {
            seq: k,
            values,
            len: SuspensionRig::COLUMNS.len(),
        }
    }

    /// The `t_s` and second column of each data line of a CSV.
    fn lines(path: &Path) -> Vec<(f64, f64)> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let mut v = l.split(',').map(|x| x.parse::<f64>().unwrap());
                (v.next().unwrap(), v.next().unwrap())
            })
            .collect()
    }

    /// A queued recorder whose writer starts only when told: the queue
    /// fills as it would behind a stalled disk.
    fn stalled(
        path: &Path,
        delivery: Delivery,
    ) -> (Recorder<'static>, std::sync::mpsc::Sender<()>) {
        let info = RunInfo::default();
        let mut r = Recorder::create::<SuspensionRig>(Some(path), &info, Delivery::Inline).unwrap();
        let Route::Inline(w) = std::mem::replace(&mut r.route, Route::None) else {
            panic!("an inline recorder has its writer");
        };
        let (producer, consumer) = rtrb::RingBuffer::new(QUEUE_ROWS);
        let (go, wait) = std::sync::mpsc::channel::<()>();
        let thread = std::thread::spawn(move || {
            let _ = wait.recv();
            w.run(consumer)
        });
        r.route = Route::Queue { producer, thread };
        r.delivery = delivery;
        (r, go)
    }

    #[test]
    fn a_recording_file_holds_what_was_written_and_patched_back() {
        use std::io::{Seek, SeekFrom};
        let path = scratch("file").with_extension("bin");
        let mut out = RecordingFile::buffered(File::create(&path).unwrap());
        // Three and a half buffers, in odd pieces, so that write-back is
        // started several times on the way.
        let piece: Vec<u8> = (0..=250u8).collect();
        let mut want = Vec::new();
        while want.len() < 3 * FILE_BUFFER + FILE_BUFFER / 2 {
            out.write_all(&piece).unwrap();
            want.extend_from_slice(&piece);
        }
        // A header filled in afterwards, as MCAP's writer does.
        out.seek(SeekFrom::Start(10)).unwrap();
        out.write_all(b"header").unwrap();
        want[10..16].copy_from_slice(b"header");
        out.seek(SeekFrom::End(0)).unwrap();
        out.write_all(b"tail").unwrap();
        want.extend_from_slice(b"tail");
        out.flush().unwrap();
        out.get_ref().sync_all().unwrap();
        assert!(std::fs::read(&path).unwrap() == want);
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn the_queue_holds_its_rows_in_under_3_mib() {
        assert!(std::mem::size_of::<Item>() * QUEUE_ROWS <= 3 << 20);
        assert!(QUEUE_ROWS as f64 * 2e-4 >= 3.2, "3.3 s at 5 kHz");
    }

    #[test]
    fn a_queued_recording_keeps_every_row_and_event_in_order() {
        let path = scratch("wait");
        let info = RunInfo::default();
        let mut r = Recorder::create::<SuspensionRig>(Some(&path), &info, Delivery::Wait).unwrap();
        let n = 3 * QUEUE_ROWS as u64;
        for k in 0..n {
            r.row(&row(k));
            if k == n / 2 {
                r.event(EventRecord {
                    t_s: k as f64 * 2e-4,
                    kind: "exited".into(),
                    child: "plant-proc".into(),
                    text: "half way".into(),
                });
            }
        }
        r.finish().unwrap();
        let got = lines(&path);
        assert_eq!(got.len() as u64, n);
        assert!(got.iter().enumerate().all(|(k, (_, v))| *v == k as f64));
        let events = std::fs::read_to_string(events_path(&path)).unwrap();
        assert!(events.ends_with("plant-proc,\"half way\"\n"), "{events}");
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn a_stalled_writer_holds_up_a_waiting_loop_and_loses_nothing() {
        let path = scratch("stall-wait");
        let (mut r, go) = stalled(&path, Delivery::Wait);
        for k in 0..QUEUE_ROWS as u64 {
            r.row(&row(k));
        }
        // The queue is full: the next row waits until the writer starts.
        let release = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            let _ = go.send(());
        });
        r.row(&row(QUEUE_ROWS as u64));
        r.finish().unwrap();
        release.join().unwrap();
        assert_eq!(lines(&path).len(), QUEUE_ROWS + 1);
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn a_real_time_loop_drops_what_the_queue_cannot_hold_and_the_end_says_so() {
        let path = scratch("stall-drop");
        let (mut r, go) = stalled(&path, Delivery::Drop);
        for k in 0..QUEUE_ROWS as u64 + 25 {
            r.row(&row(k));
        }
        // The queue is full, yet an event is kept for later.
        r.event(EventRecord {
            t_s: 3.0,
            kind: "stalled".into(),
            child: "sensor-proc".into(),
            text: "kept".into(),
        });
        go.send(()).unwrap();
        let e = r.finish().unwrap_err().to_string();
        assert!(e.contains("lacks 25 of 16409 rows"), "{e}");
        assert_eq!(r.rows, QUEUE_ROWS as u64 + 25);
        // What fitted is there, in order.
        let got = lines(&path);
        assert_eq!(got.len(), QUEUE_ROWS);
        assert!(got.iter().enumerate().all(|(k, (_, v))| *v == k as f64));
        let events = std::fs::read_to_string(events_path(&path)).unwrap();
        assert!(events.ends_with("sensor-proc,\"kept\"\n"), "{events}");
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn the_extension_chooses_the_format() {
        assert_eq!(Format::of(Path::new("a/run.csv")).unwrap(), Format::Csv);
        assert_eq!(Format::of(Path::new("run.MCAP")).unwrap(), Format::Mcap);
        for bad in ["run.bag", "run", "run.csv.gz"] {
            let e = Format::of(Path::new(bad)).unwrap_err().to_string();
            assert!(e.contains("FILE.csv or FILE.mcap"), "{bad}: {e}");
        }
    }

    #[test]
    fn an_event_reads_back_as_it_was() {
        let e = EventRecord {
            t_s: 1.0 / 3.0,
            kind: "exited".into(),
            child: "plant-proc".into(),
            text: "exited (signal: 9 \"KILL\")".into(),
        };
        assert_eq!(EventRecord::parse(e.message().as_bytes()).unwrap(), e);
        assert!(EventRecord::parse(b"{\"t_s\":1}")
            .unwrap_err()
            .contains("'kind'"));
        assert_eq!(
            events_csv(&[e]),
            "t_s,process,event\n0.3333333333333333,plant-proc,\"exited (signal: 9 'KILL')\"\n"
        );
    }

    #[test]
    fn latency_nests_the_telemetry_names_and_keeps_their_decimals() {
        let b = LatencyBrief {
            count: 7,
            misses: 1,
            p50_us: 12.3,
            p99_us: f32::NAN,
            max_us: 40.0,
            _pad: 0,
        };
        let m: serde_json::Value = serde_json::from_str(&latency_message(0.5, &[b; 5])).unwrap();
        assert_eq!(m["t_s"], 0.5);
        assert_eq!(m["loops_plant_wakeup"]["p50_us"], 12.3);
        assert!(m["hops_sensor_to_actuator"]["p99_us"].is_null());
        assert_eq!(m["hops_sensor_to_controller"]["count"], 7);
        let none = LatencyBrief { count: 0, ..b };
        let m: serde_json::Value = serde_json::from_str(&latency_message(0.5, &[none; 5])).unwrap();
        assert!(m["loops_plant_wakeup"]["p50_us"].is_null());
        let s = latency_schema();
        let leaf = &s["properties"]["loops_control_wakeup"];
        assert_eq!(leaf["properties"]["max_us"]["type"][0], "number");
    }
}
