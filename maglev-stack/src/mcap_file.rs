//! An MCAP file written chunk by chunk: each message is laid out in the
//! open chunk's buffer as it comes (its protobuf fields encoded in place),
//! and each full chunk is compressed in one lz4 frame, checked with its
//! CRC and written with its message indexes, on a thread of the file's own
//! where the caller asks for one. The summary (schemas, channels,
//! statistics, chunk and metadata indexes, their offsets) and the footer
//! end the file.
//!
//! Why not `mcap::Writer`: it passes each field of each message through
//! the lz4 stream as a call of its own, seven per message, and that took
//! most of what a `--clock sim` recording cost (docs/timing.md). The
//! records are `mcap::records`' own types, written in their own binrw
//! layout; the file is read back with the `mcap` crate (`export`) and the
//! Python `mcap` reader (tests/tests/mcap.rs).
//!
//! Schemas, channels and the metadata record come first, outside any
//! chunk, so that every complete chunk of a file cut short can be read.

use binrw::BinWriterExt;
use mcap::records::{self, op, MessageIndexEntry};
use std::collections::BTreeMap;
use std::io::{self, Cursor, Write};

/// A chunk is closed once its records reach this many bytes, before
/// compression: the `mcap` crate's default.
pub const CHUNK_SIZE: usize = 1 << 20;

/// Where a full chunk is compressed and written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compress {
    /// On the caller's thread, as the chunk closes.
    Here,
    /// On a thread of the file's own, while the caller goes on (up to
    /// [`CHUNKS_IN_FLIGHT`] chunks behind).
    Thread,
}

/// How many closed chunks may wait for the file's thread before the
/// caller waits for it.
pub const CHUNKS_IN_FLIGHT: usize = 4;

/// A chunk is handed to lz4 this many bytes at a time (the same pieces
/// wherever it is compressed, so the bytes do not depend on it); the
/// file's thread yields between pieces, about 20 µs apart, so that it
/// takes only the time the threads it shares the cores with leave.
const PIECE: usize = 16 << 10;

/// One record with its opcode and length, its body written by `body`.
fn record(
    out: &mut Vec<u8>,
    opcode: u8,
    body: impl FnOnce(&mut Cursor<&mut Vec<u8>>) -> binrw::BinResult<()>,
) -> io::Result<()> {
    let start = out.len();
    out.push(opcode);
    out.extend_from_slice(&0u64.to_le_bytes());
    let mut c = Cursor::new(&mut *out);
    c.set_position((start + 9) as u64);
    body(&mut c).map_err(io::Error::other)?;
    let len = (out.len() - start - 9) as u64;
    out[start + 1..start + 9].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

/// A closed chunk on its way to the file.
struct Chunk {
    records: Vec<u8>,
    /// Each channel's messages in it, by channel id (ids from 1).
    indexes: Vec<(u16, Vec<MessageIndexEntry>)>,
    bounds: (u64, u64),
}

/// What the file's side is handed, in file order.
enum Piece {
    /// Records of the data section outside chunks, as they are; a
    /// metadata record's name for the summary's metadata index.
    Records(Vec<u8>, Option<String>),
    Chunk(Chunk),
    /// The data section is complete: its summary's parts known to the
    /// caller (schema and channel records, the statistics without the
    /// chunk count).
    End {
        schemas: Vec<u8>,
        channels: Vec<u8>,
        statistics: records::Statistics,
    },
}

/// The side that owns the output: it knows where everything lands, so it
/// keeps the data section's CRC and the chunk and metadata indexes.
struct FileSide<W: Write> {
    out: W,
    position: u64,
    crc: crc32fast::Hasher,
    chunk_indexes: Vec<u8>,
    chunks: u32,
    metadata_indexes: Vec<u8>,
    /// The first failed write or encoding: nothing is written after it.
    failed: Option<io::Error>,
    /// Scratch for a chunk's compressed data and its message indexes.
    compressed: Vec<u8>,
    tail: Vec<u8>,
    /// Whether to yield between a chunk's pieces (on a thread of its own).
    yields: bool,
    /// Where written chunks' buffers go back to be filled again.
    spent: std::sync::mpsc::Sender<Vec<u8>>,
}

impl<W: Write> FileSide<W> {
    fn new(out: W, yields: bool, spent: std::sync::mpsc::Sender<Vec<u8>>) -> FileSide<W> {
        FileSide {
            yields,
            spent,
            out,
            position: 0,
            crc: crc32fast::Hasher::new(),
            chunk_indexes: Vec::new(),
            chunks: 0,
            metadata_indexes: Vec::new(),
            failed: None,
            compressed: Vec::new(),
            tail: Vec::new(),
        }
    }

    /// Bytes of the data section.
    fn data(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    fn take(&mut self, piece: Piece) {
        if self.failed.is_some() {
            return;
        }
        let done = match piece {
            Piece::Records(bytes, metadata) => self.records(&bytes, metadata),
            Piece::Chunk(c) => self.chunk(c),
            Piece::End {
                schemas,
                channels,
                statistics,
            } => self.end(&schemas, &channels, statistics),
        };
        if let Err(e) = done {
            self.failed = Some(e);
        }
    }

    fn records(&mut self, bytes: &[u8], metadata: Option<String>) -> io::Result<()> {
        let offset = self.position;
        self.data(bytes)?;
        if let Some(name) = metadata {
            let index = records::MetadataIndex {
                offset,
                length: bytes.len() as u64,
                name,
            };
            record(&mut self.metadata_indexes, op::METADATA_INDEX, |c| {
                c.write_le(&index)
            })?;
        }
        Ok(())
    }

    fn chunk(&mut self, c: Chunk) -> io::Result<()> {
        self.compressed.clear();
        let mut enc = lz4::EncoderBuilder::new()
            // The chunk record has its own CRC of the records, so neither
            // lz4's block checksums (which MCAP tools do not expect) nor
            // its content checksum (an XXH32 of the same bytes).
            .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
            .checksum(lz4::ContentChecksum::NoChecksum)
            .build(std::mem::take(&mut self.compressed))?;
        for piece in c.records.chunks(PIECE) {
            enc.write_all(piece)?;
            if self.yields {
                std::thread::yield_now();
            }
        }
        let (compressed, done) = enc.finish();
        self.compressed = compressed;
        done?;
        let header = records::ChunkHeader {
            message_start_time: c.bounds.0,
            message_end_time: c.bounds.1,
            uncompressed_size: c.records.len() as u64,
            uncompressed_crc: crc32fast::hash(&c.records),
            compression: "lz4".into(),
            compressed_size: self.compressed.len() as u64,
        };
        let start = self.position;
        let mut head = std::mem::take(&mut self.tail);
        head.clear();
        record(&mut head, op::CHUNK, |w| {
            w.write_le(&header)?;
            w.write_all(&self.compressed)?;
            Ok(())
        })?;
        self.data(&head)?;
        let chunk_length = self.position - start;
        // The message indexes, one record per channel with messages.
        head.clear();
        let mut offsets = BTreeMap::new();
        for (channel_id, entries) in c.indexes {
            if entries.is_empty() {
                continue;
            }
            offsets.insert(channel_id, self.position + head.len() as u64);
            let index = records::MessageIndex {
                channel_id,
                records: entries,
            };
            record(&mut head, op::MESSAGE_INDEX, |w| w.write_le(&index))?;
        }
        self.data(&head)?;
        let index = records::ChunkIndex {
            message_start_time: c.bounds.0,
            message_end_time: c.bounds.1,
            chunk_start_offset: start,
            chunk_length,
            message_index_offsets: offsets,
            message_index_length: head.len() as u64,
            compression: "lz4".into(),
            compressed_size: self.compressed.len() as u64,
            uncompressed_size: c.records.len() as u64,
        };
        record(&mut self.chunk_indexes, op::CHUNK_INDEX, |w| {
            w.write_le(&index)
        })?;
        self.chunks += 1;
        self.tail = head;
        let _ = self.spent.send(c.records);
        Ok(())
    }

    fn end(
        &mut self,
        schemas: &[u8],
        channels: &[u8],
        mut statistics: records::Statistics,
    ) -> io::Result<()> {
        let mut end = Vec::new();
        let data_section_crc = self.crc.clone().finalize();
        record(&mut end, op::DATA_END, |w| {
            w.write_le(&records::DataEnd { data_section_crc })
        })?;
        self.out.write_all(&end)?;
        self.position += end.len() as u64;

        statistics.chunk_count = self.chunks;
        let mut stats = Vec::new();
        record(&mut stats, op::STATISTICS, |w| w.write_le(&statistics))?;
        let summary_start = self.position;
        let mut summary = Vec::new();
        let mut offsets = Vec::new();
        let groups: [(u8, &[u8]); 5] = [
            (op::SCHEMA, schemas),
            (op::CHANNEL, channels),
            (op::STATISTICS, &stats),
            (op::CHUNK_INDEX, &self.chunk_indexes),
            (op::METADATA_INDEX, &self.metadata_indexes),
        ];
        for (group_opcode, group) in groups {
            if group.is_empty() {
                continue;
            }
            offsets.push(records::SummaryOffset {
                group_opcode,
                group_start: summary_start + summary.len() as u64,
                group_length: group.len() as u64,
            });
            summary.extend_from_slice(group);
        }
        let summary_offset_start = summary_start + summary.len() as u64;
        for offset in offsets {
            record(&mut summary, op::SUMMARY_OFFSET, |w| w.write_le(&offset))?;
        }
        // The footer's CRC covers the summary and the footer up to itself.
        summary.push(op::FOOTER);
        summary.extend_from_slice(&20u64.to_le_bytes());
        summary.extend_from_slice(&summary_start.to_le_bytes());
        summary.extend_from_slice(&summary_offset_start.to_le_bytes());
        let summary_crc = crc32fast::hash(&summary);
        summary.extend_from_slice(&summary_crc.to_le_bytes());
        summary.extend_from_slice(mcap::MAGIC);
        self.out.write_all(&summary)?;
        self.position += summary.len() as u64;
        self.out.flush()
    }
}

/// Where the file's side runs.
enum Side<W: Write + Send + 'static> {
    Here(Box<FileSide<W>>),
    Thread {
        pieces: std::sync::mpsc::SyncSender<Piece>,
        thread: std::thread::JoinHandle<FileSide<W>>,
    },
    /// After `finish`.
    Done,
}

/// A chunk's buffer, with room for the message that closes it.
fn chunk_buffer() -> Vec<u8> {
    Vec::with_capacity(CHUNK_SIZE + (64 << 10))
}

/// An MCAP file being written: schemas and channels added first, then
/// messages, then [`McapFile::finish`].
pub struct McapFile<W: Write + Send + 'static> {
    side: Side<W>,
    /// Buffers of chunks the file's side has written.
    spent: std::sync::mpsc::Receiver<Vec<u8>>,
    /// The open chunk's records and message indexes.
    records: Vec<u8>,
    indexes: Vec<(u16, Vec<MessageIndexEntry>)>,
    chunk_bounds: Option<(u64, u64)>,
    /// The data section's records outside chunks, until the first message.
    head: Vec<u8>,
    schemas: Vec<u8>,
    channels: Vec<u8>,
    statistics: records::Statistics,
    bounds: Option<(u64, u64)>,
}

impl<W: Write + Send + 'static> McapFile<W> {
    /// A file on `out` that begins with MCAP's magic and a header naming
    /// `library`.
    pub fn new(out: W, library: &str, compress: Compress) -> io::Result<McapFile<W>> {
        let (back, spent) = std::sync::mpsc::channel();
        let mut file = FileSide::new(out, compress == Compress::Thread, back);
        let side = match compress {
            Compress::Here => Side::Here(Box::new(file)),
            Compress::Thread => {
                let (pieces, rx) = std::sync::mpsc::sync_channel(CHUNKS_IN_FLIGHT);
                let thread = std::thread::Builder::new()
                    .name("mcap-chunks".into())
                    .spawn(move || {
                        for piece in rx {
                            file.take(piece);
                        }
                        file
                    })?;
                Side::Thread { pieces, thread }
            }
        };
        let mut head = mcap::MAGIC.to_vec();
        let header = records::Header {
            profile: String::new(),
            library: library.into(),
        };
        record(&mut head, op::HEADER, |w| w.write_le(&header))?;
        Ok(McapFile {
            side,
            spent,
            records: chunk_buffer(),
            indexes: Vec::new(),
            chunk_bounds: None,
            head,
            schemas: Vec::new(),
            channels: Vec::new(),
            statistics: records::Statistics::default(),
            bounds: None,
        })
    }

    /// Adds a schema; its id (from 1).
    pub fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = self.statistics.schema_count + 1;
        let header = records::SchemaHeader {
            id,
            name: name.into(),
            encoding: encoding.into(),
        };
        let start = self.schemas.len();
        record(&mut self.schemas, op::SCHEMA, |w| {
            w.write_le(&header)?;
            w.write_le(&(data.len() as u32))?;
            w.write_all(data)?;
            Ok(())
        })?;
        self.head.extend_from_slice(&self.schemas[start..]);
        self.statistics.schema_count = id;
        Ok(id)
    }

    /// Adds a channel of schema `schema_id`; its id (from 1).
    pub fn channel(&mut self, schema_id: u16, topic: &str, encoding: &str) -> io::Result<u16> {
        let id = self.indexes.len() as u16 + 1;
        let channel = records::Channel {
            id,
            schema_id,
            topic: topic.into(),
            message_encoding: encoding.into(),
            metadata: BTreeMap::new(),
        };
        let start = self.channels.len();
        record(&mut self.channels, op::CHANNEL, |w| w.write_le(&channel))?;
        self.head.extend_from_slice(&self.channels[start..]);
        self.indexes.push((id, Vec::new()));
        self.statistics.channel_count = id as u32;
        Ok(id)
    }

    /// A metadata record, in the data section and the summary's index.
    pub fn metadata(&mut self, name: &str, fields: &BTreeMap<String, String>) -> io::Result<()> {
        self.send_head();
        let mut bytes = Vec::new();
        let m = records::Metadata {
            name: name.into(),
            metadata: fields.clone(),
        };
        record(&mut bytes, op::METADATA, |w| w.write_le(&m))?;
        self.statistics.metadata_count += 1;
        self.send(Piece::Records(bytes, Some(name.into())));
        Ok(())
    }

    /// One message on `channel_id` (an id [`McapFile::channel`] gave), its
    /// data appended to the buffer by `data`.
    pub fn message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        data: impl FnOnce(&mut Vec<u8>),
    ) {
        self.send_head();
        let Some((_, entries)) = self.indexes.get_mut(channel_id.wrapping_sub(1) as usize) else {
            return;
        };
        let start = self.records.len();
        entries.push(MessageIndexEntry {
            log_time,
            offset: start as u64,
        });
        self.records.push(op::MESSAGE);
        self.records.extend_from_slice(&0u64.to_le_bytes());
        self.records.extend_from_slice(&channel_id.to_le_bytes());
        self.records.extend_from_slice(&sequence.to_le_bytes());
        self.records.extend_from_slice(&log_time.to_le_bytes());
        self.records.extend_from_slice(&log_time.to_le_bytes());
        data(&mut self.records);
        let len = (self.records.len() - start - 9) as u64;
        self.records[start + 1..start + 9].copy_from_slice(&len.to_le_bytes());
        let widen = |b: Option<(u64, u64)>| {
            Some(b.map_or((log_time, log_time), |(a, z)| {
                (a.min(log_time), z.max(log_time))
            }))
        };
        self.chunk_bounds = widen(self.chunk_bounds);
        self.bounds = widen(self.bounds);
        self.statistics.message_count += 1;
        *self
            .statistics
            .channel_message_counts
            .entry(channel_id)
            .or_insert(0) += 1;
        if self.records.len() >= CHUNK_SIZE {
            self.close_chunk();
        }
    }

    /// Hands the records before the first chunk to the file's side.
    fn send_head(&mut self) {
        if !self.head.is_empty() {
            let head = std::mem::take(&mut self.head);
            self.send(Piece::Records(head, None));
        }
    }

    fn close_chunk(&mut self) {
        let Some(bounds) = self.chunk_bounds.take() else {
            return;
        };
        let mut next = self.spent.try_recv().unwrap_or_else(|_| chunk_buffer());
        next.clear();
        let records = std::mem::replace(&mut self.records, next);
        let indexes = self
            .indexes
            .iter_mut()
            .map(|(id, e)| (*id, std::mem::take(e)))
            .collect();
        self.send(Piece::Chunk(Chunk {
            records,
            indexes,
            bounds,
        }));
    }

    fn send(&mut self, piece: Piece) {
        match &mut self.side {
            Side::Here(file) => file.take(piece),
            // A thread that is gone panicked: `finish` reports it.
            Side::Thread { pieces, .. } => {
                let _ = pieces.send(piece);
            }
            Side::Done => {}
        }
    }

    /// Closes the last chunk, writes the summary and the footer, and
    /// hands back the output (flushed), or the first error on the way.
    pub fn finish(&mut self) -> io::Result<W> {
        self.send_head();
        self.close_chunk();
        self.statistics.message_start_time = self.bounds.map_or(0, |b| b.0);
        self.statistics.message_end_time = self.bounds.map_or(0, |b| b.1);
        let end = Piece::End {
            schemas: std::mem::take(&mut self.schemas),
            channels: std::mem::take(&mut self.channels),
            statistics: std::mem::take(&mut self.statistics),
        };
        self.send(end);
        let file = match std::mem::replace(&mut self.side, Side::Done) {
            Side::Here(file) => *file,
            Side::Thread { pieces, thread } => {
                drop(pieces);
                thread.join().map_err(|_| {
                    io::Error::other(
                        "the MCAP file's chunk thread panicked (a bug; please report it)",
                    )
                })?
            }
            Side::Done => return Err(io::Error::other("the MCAP file was finished already")),
        };
        match file.failed {
            Some(e) => Err(e),
            None => Ok(file.out),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// An output the test reads after the file's thread has written it.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.0
                .lock()
                .map_err(|_| io::Error::other("poisoned"))?
                .extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    /// A file of `n` messages on two channels, its bytes.
    fn file(n: u32, compress: Compress) -> Vec<u8> {
        let out = Shared::default();
        let mut f = McapFile::new(out.clone(), "test", compress).expect("new");
        let s = f.schema("t.A", "jsonschema", b"{}").expect("schema");
        let a = f.channel(s, "/a", "json").expect("channel");
        let b = f.channel(s, "/b", "json").expect("channel");
        let mut meta = BTreeMap::new();
        meta.insert("k".to_string(), "v".to_string());
        f.metadata("m", &meta).expect("metadata");
        for i in 0..n {
            let t = 1_000 + u64::from(i) * 200_000;
            f.message(a, i, t, |b| {
                b.extend_from_slice(format!("{{\"i\":{i}}}").as_bytes())
            });
            f.message(b, i, t, |b| {
                b.extend_from_slice(format!("{{\"j\":{}}}", i * 3).as_bytes())
            });
        }
        f.finish().expect("finish");
        let bytes = out.0.lock().expect("lock").clone();
        bytes
    }

    #[test]
    fn the_mcap_crate_reads_every_message_through_the_summary_and_the_crcs_hold() {
        // 120,000 messages: several chunks.
        let n = 60_000;
        let bytes = file(n, Compress::Thread);
        let summary = mcap::Summary::read(&bytes)
            .expect("a summary")
            .expect("the summary is there");
        let stats = summary.stats.as_ref().expect("statistics");
        assert_eq!(stats.message_count, 2 * u64::from(n));
        assert_eq!(stats.channel_count, 2);
        assert_eq!(stats.schema_count, 1);
        assert_eq!(stats.metadata_count, 1);
        assert!(stats.chunk_count >= 2, "{} chunks", stats.chunk_count);
        assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
        assert_eq!(stats.message_start_time, 1_000);
        assert_eq!(stats.message_end_time, 1_000 + u64::from(n - 1) * 200_000);
        // The data section's and the summary's CRCs.
        let tail = &bytes[bytes.len() - 8 - 20..bytes.len() - 8];
        let word = |at: usize| u64::from_le_bytes(tail[at..at + 8].try_into().expect("8 bytes"));
        let summary_start = word(0) as usize;
        let footer_crc = u32::from_le_bytes(tail[16..20].try_into().expect("4 bytes"));
        assert_eq!(
            footer_crc,
            crc32fast::hash(&bytes[summary_start..bytes.len() - 12])
        );
        let data_end = &bytes[summary_start - 13..summary_start];
        assert_eq!(data_end[0], op::DATA_END);
        let data_crc = u32::from_le_bytes(data_end[9..13].try_into().expect("4 bytes"));
        assert_eq!(data_crc, crc32fast::hash(&bytes[..summary_start - 13]));
        // Read linearly, every message in order, each chunk's CRC checked.
        let mut seen = 0u32;
        let stream = mcap::MessageStream::new_with_options(
            &bytes,
            mcap::read::Options::ValidateChunkCrcs.into(),
        );
        for m in stream.expect("a stream") {
            let m = m.expect("a message");
            let i = seen / 2;
            let want = if seen.is_multiple_of(2) {
                format!("{{\"i\":{i}}}")
            } else {
                format!("{{\"j\":{}}}", i * 3)
            };
            assert_eq!(m.sequence, i);
            assert_eq!(m.data.as_ref(), want.as_bytes());
            seen += 1;
        }
        assert_eq!(seen, 2 * n);
        // Through the indexes: a chunk's messages of one channel.
        let first = &summary.chunk_indexes[0];
        let indexes = summary
            .read_message_indexes(&bytes, first)
            .expect("message indexes");
        assert_eq!(indexes.len(), 2);
        let (channel, entries) = indexes.iter().next().expect("a channel");
        let m = summary
            .seek_message(&bytes, first, &entries[1])
            .expect("the indexed message");
        assert_eq!(m.channel.topic, channel.topic);
        assert_eq!(m.sequence, 1);
        let meta = summary.metadata_indexes.first().expect("a metadata index");
        assert_eq!(meta.name, "m");
        let read = mcap::read::metadata(&bytes, meta).expect("metadata");
        assert_eq!(read.metadata.get("k").map(String::as_str), Some("v"));
    }

    #[test]
    fn the_chunks_thread_writes_the_bytes_the_caller_would() {
        assert_eq!(file(9_000, Compress::Thread), file(9_000, Compress::Here));
    }

    #[test]
    fn a_file_without_messages_is_a_valid_file() {
        let bytes = file(0, Compress::Here);
        let summary = mcap::Summary::read(&bytes).expect("read").expect("summary");
        assert_eq!(summary.stats.expect("stats").message_count, 0);
        assert_eq!(mcap::MessageStream::new(&bytes).expect("stream").count(), 0);
    }

    /// An output that takes `room` bytes and then fails as a full disk.
    struct Full {
        room: usize,
    }

    impl Write for Full {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if buf.len() > self.room {
                return Err(io::Error::from_raw_os_error(libc::ENOSPC));
            }
            self.room -= buf.len();
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_failed_write_is_the_finish_error() {
        for compress in [Compress::Here, Compress::Thread] {
            let mut f = McapFile::new(Full { room: 4096 }, "test", compress).expect("new");
            let s = f.schema("t.A", "jsonschema", b"{}").expect("schema");
            let a = f.channel(s, "/a", "json").expect("channel");
            for i in 0..200_000u32 {
                f.message(a, i, u64::from(i), |b| b.extend_from_slice(&[7; 16]));
            }
            let e = f.finish().err().expect("a full disk is an error");
            assert_eq!(e.raw_os_error(), Some(libc::ENOSPC), "{compress:?}: {e}");
        }
    }
}
