//! `supervisor export`: an MCAP recording back to the CSV (and events
//! file) that `--record FILE.csv` writes for the same run, byte for byte.
//! The file is read as a stream, record by record, so its size does not
//! matter; what it lacks or holds wrongly is refused by name.

use crate::proto;
use crate::record::{events_csv, topic, EventRecord, EVENTS};
use anyhow::{bail, Context};
use maglev::channels::read_message;
use maglev::rig::RigKind;
use maglev::rigs::registry::Presentation;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use std::collections::HashMap;
use std::io::{BufWriter, Read, Write};
use std::path::Path;

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    pub kind: RigKind,
    pub rows: u64,
    pub events: usize,
    /// The recording ended in the middle of a record (a run that did not
    /// end cleanly): the rows and events are those of its complete chunks.
    pub truncated: bool,
}

/// The rig a channel's schema names: `maglev.<kind>.<topic>`.
fn kind_of(schema_name: &str) -> Option<RigKind> {
    let mut parts = schema_name.split('.');
    match (parts.next(), parts.next()) {
        (Some("maglev"), Some(k)) => RigKind::ALL.into_iter().find(|x| x.as_str() == k),
        _ => None,
    }
}

/// How a rig channel's messages are encoded: protobuf ([`proto`]), or
/// JSON ([`maglev::channels`]) as recordings before protobuf have them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Protobuf,
    Json,
}

impl Encoding {
    fn of(topic: &str, message_encoding: &str) -> anyhow::Result<Encoding> {
        match message_encoding {
            proto::ENCODING => Ok(Encoding::Protobuf),
            "json" => Ok(Encoding::Json),
            other => bail!(
                "channel {topic} has messages in '{other}': a maglev recording's rig channels \
                 are protobuf (or JSON)"
            ),
        }
    }
}

/// The row being put together from its channels' messages.
struct Rows<W: Write> {
    out: W,
    p: Presentation,
    /// How each of `p.channels`' protobuf messages is read, from its
    /// schema in the recording.
    fields: Vec<Option<proto::Fields>>,
    /// The sequence number of the row in hand (`None`: no row yet).
    sequence: Option<u32>,
    /// Which of `p.channels` the row in hand has had a message of.
    seen: Vec<bool>,
    values: Vec<f64>,
    line: String,
    rows: u64,
}

impl<W: Write> Rows<W> {
    fn new(mut out: W, p: Presentation) -> anyhow::Result<Rows<W>> {
        let fields = vec![None; p.channels.len()];
        out.write_all(p.columns.join(",").as_bytes())?;
        out.write_all(b"\n")?;
        Ok(Rows {
            out,
            fields,
            seen: vec![false; p.channels.len()],
            values: vec![f64::NAN; p.columns.len()],
            p,
            sequence: None,
            line: String::new(),
            rows: 0,
        })
    }

    /// Writes the row in hand, which must have all its channels.
    fn flush(&mut self) -> anyhow::Result<()> {
        if self.sequence.is_none() {
            return Ok(());
        }
        if let Some(i) = self.seen.iter().position(|s| !s) {
            bail!(
                "row {} has no message on {}: the recording is incomplete",
                self.rows + 1,
                topic(self.p.channels[i].topic)
            );
        }
        self.line.clear();
        maglev::record::write_csv(&self.values, &mut self.line);
        self.out.write_all(self.line.as_bytes())?;
        self.rows += 1;
        self.seen.iter_mut().for_each(|s| *s = false);
        self.values.iter_mut().for_each(|v| *v = f64::NAN);
        self.sequence = None;
        Ok(())
    }

    /// The end of a truncated recording: the row in hand is written if
    /// it is whole, else left out.
    fn finish_truncated(&mut self) -> anyhow::Result<()> {
        if self.seen.iter().all(|s| *s) {
            return self.flush();
        }
        self.sequence = None;
        Ok(())
    }

    /// One message of channel `i` (of the rig's channels).
    fn message(
        &mut self,
        i: usize,
        encoding: Encoding,
        sequence: u32,
        data: &[u8],
    ) -> anyhow::Result<()> {
        if self.sequence != Some(sequence) {
            self.flush()?;
            self.sequence = Some(sequence);
        }
        let ch = &self.p.channels[i];
        if std::mem::replace(&mut self.seen[i], true) {
            bail!(
                "row {} has two messages on {}",
                self.rows + 1,
                topic(ch.topic)
            );
        }
        match encoding {
            Encoding::Protobuf => match &self.fields[i] {
                Some(f) => f.decode(data, &mut self.values),
                None => Err("its channel has no protobuf schema".to_string()),
            },
            Encoding::Json => read_message(self.p.columns, ch, data, &mut self.values),
        }
        .map_err(|e| anyhow::anyhow!("row {} on {}: {e}", self.rows + 1, topic(ch.topic)))
    }
}

/// Every record of an MCAP stream, in file order (chunks opened); true
/// if the stream ends in the middle of a record (truncated), after the
/// records of every complete chunk before.
fn each_record(
    mut input: impl Read,
    mut f: impl FnMut(Record<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<bool> {
    let mut reader = LinearReader::new();
    while let Some(event) = reader.next_event() {
        let event = match event {
            Err(mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc) => {
                return Ok(true)
            }
            other => other,
        };
        match event.map_err(describe)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = input.read(reader.insert(need))?;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { opcode, data } => {
                f(mcap::parse_record(opcode, data).map_err(describe)?)?;
            }
        }
    }
    Ok(false)
}

/// An MCAP reader's error as a user reads it.
fn describe(e: mcap::McapError) -> anyhow::Error {
    match e {
        mcap::McapError::BadMagic => anyhow::anyhow!("it is not an MCAP file (no MCAP magic)"),
        mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc => {
            anyhow::anyhow!("it ends in the middle of a record: the file is truncated")
        }
        e => anyhow::anyhow!("it is not a readable MCAP file: {e}"),
    }
}

/// Converts the MCAP recording at `input` into the CSV `csv` and the
/// events file `events` (`--record`'s pair). On failure neither is left.
pub fn export(input: &Path, csv: &Path, events: &Path) -> anyhow::Result<Exported> {
    if input == csv || input == events {
        bail!(
            "the output would overwrite the recording {}",
            input.display()
        );
    }
    let result = export_to(input, csv, events);
    if result.is_err() {
        let _ = std::fs::remove_file(csv);
    }
    result
}

fn export_to(input: &Path, csv: &Path, events: &Path) -> anyhow::Result<Exported> {
    let file = std::fs::File::open(input)
        .with_context(|| format!("cannot open the recording {}", input.display()))?;
    let out =
        std::fs::File::create(csv).with_context(|| format!("cannot create {}", csv.display()))?;
    // Schema id → its name and, for protobuf, its data.
    let mut schemas: HashMap<u16, (String, Option<Vec<u8>>)> = HashMap::new();
    // Channel id → index into the rig's channels and its encoding, or
    // None: `/events`.
    let mut channels: HashMap<u16, Option<(usize, Encoding)>> = HashMap::new();
    let mut rows: Option<Rows<BufWriter<std::fs::File>>> = None;
    let mut found: Vec<String> = Vec::new();
    let mut event_list: Vec<EventRecord> = Vec::new();
    let mut out = Some(BufWriter::new(out));
    let read = each_record(std::io::BufReader::new(file), |record| {
        match record {
            Record::Schema { header, data } => {
                let data = (header.encoding == proto::ENCODING).then(|| data.into_owned());
                schemas.insert(header.id, (header.name, data));
            }
            Record::Channel(c) => {
                found.push(c.topic.clone());
                if c.topic == topic(EVENTS) {
                    channels.insert(c.id, None);
                    return Ok(());
                }
                let Some((schema_name, schema)) = schemas.get(&c.schema_id) else {
                    return Ok(());
                };
                let Some(kind) = kind_of(schema_name) else {
                    return Ok(());
                };
                let p = Presentation::for_kind(kind);
                if let Some(r) = &rows {
                    if r.p.kind != kind {
                        bail!(
                            "channel {} is of the {} rig, the others of the {} rig",
                            c.topic,
                            kind.as_str(),
                            r.p.kind.as_str()
                        );
                    }
                }
                let Some(i) = p.channels.iter().position(|ch| topic(ch.topic) == c.topic) else {
                    return Ok(());
                };
                let encoding = Encoding::of(&c.topic, &c.message_encoding)?;
                channels.insert(c.id, Some((i, encoding)));
                if rows.is_none() {
                    if let Some(w) = out.take() {
                        rows = Some(Rows::new(w, p)?);
                    }
                }
                if let (Encoding::Protobuf, Some(r)) = (encoding, &mut rows) {
                    let Some(schema) = schema else {
                        bail!(
                            "channel {} has protobuf messages but no protobuf schema",
                            c.topic
                        );
                    };
                    let f = proto::Fields::from_schema(
                        r.p.columns,
                        &r.p.channels[i],
                        schema_name,
                        schema,
                    )
                    .map_err(|e| anyhow::anyhow!("channel {}: {e}", c.topic))?;
                    r.fields[i] = Some(f);
                }
            }
            Record::Message { header, data } => match (channels.get(&header.channel_id), &mut rows)
            {
                (Some(Some((i, encoding))), Some(r)) => {
                    r.message(*i, *encoding, header.sequence, &data)?
                }
                (Some(None), _) => {
                    event_list.push(EventRecord::parse(&data).map_err(anyhow::Error::msg)?)
                }
                _ => {}
            },
            _ => {}
        }
        Ok(())
    });
    let truncated = read.with_context(|| format!("cannot export {}", input.display()))?;
    let Some(mut rows) = rows else {
        bail!(
            "{} has no maglev rig channels (/state, /measurement, ... with schemas maglev.<rig>.<topic>); its channels: {}",
            input.display(),
            if found.is_empty() { "none".to_string() } else { found.join(", ") }
        );
    };
    let missing: Vec<String> = rows
        .p
        .channels
        .iter()
        .map(|ch| topic(ch.topic))
        .filter(|t| !found.contains(t))
        .collect();
    if !missing.is_empty() {
        bail!(
            "{} has no channel {}: a {} recording has {}",
            input.display(),
            missing.join(", "),
            rows.p.kind.as_str(),
            rows.p
                .channels
                .iter()
                .map(|ch| topic(ch.topic))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if truncated {
        rows.finish_truncated()
    } else {
        rows.flush()
    }
    .with_context(|| format!("cannot export {}", input.display()))?;
    if truncated && rows.rows == 0 {
        bail!(
            "{} ends in the middle of a record before its first complete chunk: no row can be \
             recovered",
            input.display()
        );
    }
    rows.out
        .flush()
        .with_context(|| format!("cannot write {}", csv.display()))?;
    std::fs::write(events, events_csv(&event_list))
        .with_context(|| format!("cannot write {}", events.display()))?;
    Ok(Exported {
        kind: rows.p.kind,
        rows: rows.rows,
        events: event_list.len(),
        truncated,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_schema_name_gives_its_rig() {
        assert_eq!(kind_of("maglev.bearing.state"), Some(RigKind::Bearing));
        assert_eq!(kind_of("maglev.event"), None);
        assert_eq!(kind_of("foo.suspension.state"), None);
    }
}
