//! [`LogReader`]: an MCAP log read one scan at a time, so memory stays flat in the log's length
//! (`docs/formats.md`, "Streaming").
//!
//! Opening a log lists its messages without decoding them:
//! - **Indexed** (the usual case): the footer names the summary section; the summary (CRC
//!   checked) gives the schemas, channels, chunk indexes, statistics and metadata indexes, and
//!   each chunk's message index records give the log time and place of every message of the
//!   point-cloud and SceneUpdate channels. The data section's CRC is checked by one sequential
//!   pass over the file (hashing only). The summary is used only when it is whole: its counts
//!   (chunks, channels, metadata, messages per channel) match what its indexes list, so no
//!   message outside a chunk and no channel is missed.
//! - **Linear**: any other file (no summary, no chunk index, no CRCs, or a summary or data
//!   section that fails those checks) is read once from start to end, one record (one chunk) at a time, by
//!   the same `mcap` linear reader as [`read_tracklet`](super::read_tracklet) with the same
//!   CRC checks, so a damaged file is reported as the in-memory reader reports it.
//!
//! The channels are then chosen by the code `read_tracklet` uses; the boxes and the true shape
//! (small) are read at once; the scans are decoded when asked for, each from its chunk, read
//! from the file and decompressed ([`decompress_chunk`](super::chunk::decompress_chunk)) on
//! demand, with the few most recent chunks kept. Chunk CRCs are checked on every decompression.

use super::chunk::{
    check_chunk_crc, chunk_records, chunk_records_unchecked, message_at, message_body,
    record_header, walk_records,
};
use super::error::{map_mcap, LogError};
use super::reader::{
    choose_scans, decode_scan, define_schema, is_candidate, read_shape_and_boxes, scan_entries,
    whole_file, Catalog, ChannelInfo, Definitions, Entry, Fetch, Loc, ReadOptions, ScanChoice,
    RECORD_LIMIT_FACTOR,
};
use super::records::{self, IndexRecord};
use super::types::{Scan, TrackBox, Tracklet};
use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Bytes of the footer record: opcode, length, summary start, summary offset start, CRC.
const FOOTER_RECORD: u64 = 1 + 8 + 20;
/// Bytes of the data-end record: opcode, length, data section CRC.
const DATA_END_RECORD: u64 = 1 + 8 + 4;
/// Length of the MCAP magic.
const MAGIC_LEN: u64 = 8;
/// Bytes read at a time by the sequential passes.
const BLOCK: usize = 1 << 20;
/// Decompressed chunks kept for the next messages (scans and boxes share chunks; chunks whose
/// time ranges overlap are read alternately).
const CACHE_CHUNKS: usize = 4;
/// ... and at most this many bytes of them (always at least one chunk).
const CACHE_BYTES: usize = 64 << 20;

/// Random access to the bytes of a log (`Send`: `track` reads scans on a thread of its own).
trait Source: Send {
    fn size(&self) -> u64;
    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> std::io::Result<()>;
}

struct FileSource {
    file: File,
    size: u64,
}

impl Source for FileSource {
    fn size(&self) -> u64 {
        self.size
    }
    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
        self.file.seek(SeekFrom::Start(offset))?;
        self.file.read_exact(buf)
    }
}

struct BytesSource<'a>(&'a [u8]);

impl Source for BytesSource<'_> {
    fn size(&self) -> u64 {
        self.0.len() as u64
    }
    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
        let bytes = usize::try_from(offset)
            .ok()
            .and_then(|start| self.0.get(start..start.checked_add(buf.len())?))
            .ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "read past the end")
            })?;
        buf.copy_from_slice(bytes);
        Ok(())
    }
}

/// `len` bytes at `offset`, which the caller has checked lie inside the file.
fn read_vec(src: &mut dyn Source, offset: u64, len: u64) -> Result<Vec<u8>, LogError> {
    let inside = offset.checked_add(len).is_some_and(|end| end <= src.size());
    let n = usize::try_from(len)
        .ok()
        .filter(|_| inside)
        .ok_or_else(|| {
            LogError::Corrupted(format!(
                "{len} bytes at offset {offset} run past the end of the file"
            ))
        })?;
    let mut v = vec![0u8; n];
    src.read_at(offset, &mut v)?;
    Ok(v)
}

/// CRC-32 of the bytes `[0, end)`, read a block at a time.
fn crc_of(src: &mut dyn Source, end: u64) -> Result<u32, LogError> {
    let mut h = crc32fast::Hasher::new();
    let mut buf = vec![0u8; BLOCK];
    let mut at = 0u64;
    while at < end {
        let n = (end - at).min(BLOCK as u64) as usize;
        let b = buf.get_mut(..n).unwrap_or(&mut []);
        src.read_at(at, b)?;
        h.update(b);
        at += n as u64;
    }
    Ok(h.finalize())
}

fn le_u64(b: &[u8], at: usize) -> u64 {
    b.get(at..at + 8)
        .and_then(|s| s.try_into().ok())
        .map_or(0, u64::from_le_bytes)
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    b.get(at..at + 4)
        .and_then(|s| s.try_into().ok())
        .map_or(0, u32::from_le_bytes)
}

/// A chunk record of the file: where it starts (its opcode) and its whole length.
#[derive(Debug, Clone, Copy)]
struct ChunkRef {
    offset: u64,
    len: u64,
}

/// The messages of a file, listed, and the chunks they are in.
struct Listing {
    catalog: Catalog,
    chunks: Vec<ChunkRef>,
    indexed: bool,
}

/// Sorts entries into log-time order, file order breaking ties (as the in-memory reader's
/// stable sort of the messages in file order), and keeps the candidate channels' only.
fn finish_listing(mut catalog: Catalog, chunks: Vec<ChunkRef>, indexed: bool) -> Listing {
    let wanted: BTreeSet<u16> = catalog
        .channels
        .iter()
        .filter(|(_, ch)| is_candidate(ch))
        .map(|(&id, _)| id)
        .collect();
    catalog.entries.retain(|e| wanted.contains(&e.channel));
    let place = |e: &Entry| match e.loc {
        Loc::Chunk { chunk, offset } => (chunks.get(chunk).map_or(0, |c| c.offset), offset),
        Loc::Record { offset, .. } => (offset, 0),
        Loc::Memory(i) => (0, i),
    };
    catalog.entries.sort_by_key(|e| (e.log_time, place(e)));
    Listing {
        catalog,
        chunks,
        indexed,
    }
}

/// The listing from the summary, or `None` when the file has no whole summary with a chunk
/// index (the caller then reads it linearly). Only I/O errors and damaged chunks that the
/// summary's checks cannot see are errors here.
fn indexed_listing(src: &mut dyn Source) -> Result<Option<Listing>, LogError> {
    let size = src.size();
    let Some(footer_at) = size.checked_sub(MAGIC_LEN + FOOTER_RECORD) else {
        return Ok(None);
    };
    if footer_at < MAGIC_LEN {
        return Ok(None);
    }
    let tail = read_vec(src, footer_at, FOOTER_RECORD + MAGIC_LEN)?;
    if tail.get(FOOTER_RECORD as usize..) != Some(mcap::MAGIC)
        || record_header(&tail) != Some((op::FOOTER, 20))
    {
        return Ok(None);
    }
    let summary_start = le_u64(&tail, 9);
    let summary_crc = le_u32(&tail, 25);
    if summary_start < MAGIC_LEN + DATA_END_RECORD || summary_start > footer_at {
        return Ok(None);
    }
    // An index is trusted only when CRCs vouch for it and for the data it points into: without
    // them a summary that contradicts the data could not be told until a scan is reached.
    if summary_crc == 0 {
        return Ok(None);
    }
    let summary = read_vec(src, summary_start, footer_at - summary_start)?;
    let mut h = crc32fast::Hasher::new();
    h.update(&summary);
    h.update(tail.get(..25).unwrap_or(&[]));
    if h.finalize() != summary_crc {
        return Ok(None);
    }

    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channel_records = Vec::new();
    let mut chunk_indexes = Vec::new();
    let mut statistics = None;
    let mut metadata_indexes = Vec::new();
    let walked = walk_records(
        &summary,
        |_, opcode, body| {
            // Every record is parsed by our checked parsers (each length prefix bounded by
            // the record), never sized by what it claims.
            match records::parse(opcode, body)? {
                records::Record::Schema { id, name } => define_schema(&mut schemas, id, name)?,
                records::Record::Channel {
                    id,
                    schema_id,
                    topic,
                    message_encoding,
                } => channel_records.push((id, schema_id, topic, message_encoding)),
                _ => {}
            }
            match records::parse_index(opcode, body)? {
                ci @ IndexRecord::ChunkIndex { .. } => chunk_indexes.push(ci),
                st @ IndexRecord::Statistics { .. } => statistics = Some(st),
                IndexRecord::MetadataIndex { offset, length } => {
                    metadata_indexes.push((offset, length))
                }
                _ => {}
            }
            Ok(())
        },
        map_mcap,
    );
    let Some(IndexRecord::Statistics {
        channel_count,
        metadata_count,
        chunk_count,
        channel_message_counts,
    }) = statistics.filter(|_| walked.is_ok())
    else {
        return Ok(None);
    };
    if chunk_indexes.is_empty()
        || chunk_count as usize != chunk_indexes.len()
        || channel_count as usize != channel_records.len()
        || metadata_count as usize != metadata_indexes.len()
        || channel_records
            .iter()
            .any(|&(_, schema_id, ..)| schema_id != 0 && !schemas.contains_key(&schema_id))
    {
        return Ok(None);
    }
    let channels: BTreeMap<u16, ChannelInfo> = channel_records
        .into_iter()
        .map(|(id, schema_id, topic, message_encoding)| {
            let info = ChannelInfo {
                topic,
                schema_name: schemas.get(&schema_id).cloned().unwrap_or_default(),
                message_encoding,
            };
            (id, info)
        })
        .collect();
    let chunk_indexes: Vec<(u64, u64, BTreeMap<u16, u64>)> = chunk_indexes
        .into_iter()
        .filter_map(|ci| match ci {
            IndexRecord::ChunkIndex {
                chunk_start_offset,
                chunk_length,
                message_index_offsets,
            } => Some((chunk_start_offset, chunk_length, message_index_offsets)),
            _ => None,
        })
        .collect();

    // The data section ends with the data-end record, just before the summary.
    let data_end = summary_start - DATA_END_RECORD;
    let de = read_vec(src, data_end, DATA_END_RECORD)?;
    if record_header(&de) != Some((op::DATA_END, 4)) {
        return Ok(None);
    }
    let data_crc = le_u32(&de, 9);
    if data_crc == 0 || crc_of(src, data_end)? != data_crc {
        return Ok(None);
    }
    let inside = |offset: u64, len: u64| {
        offset >= MAGIC_LEN && offset.checked_add(len).is_some_and(|end| end <= data_end)
    };

    let mut chunks = Vec::with_capacity(chunk_indexes.len());
    for &(offset, len, _) in &chunk_indexes {
        if len < 9 || !inside(offset, len) {
            return Ok(None);
        }
        chunks.push(ChunkRef { offset, len });
    }

    let candidates: BTreeSet<u16> = channels
        .iter()
        .filter(|(_, ch)| is_candidate(ch))
        .map(|(&id, _)| id)
        .collect();
    let mut entries = Vec::new();
    for (k, ((_, _, message_index_offsets), c)) in chunk_indexes.iter().zip(&chunks).enumerate() {
        if message_index_offsets.is_empty() {
            // A chunk without message index records: its messages are listed from its records.
            let rec = read_vec(src, c.offset, c.len)?;
            let body = match (record_header(&rec), rec.get(9..)) {
                (Some((op::CHUNK, len)), Some(body)) if len == c.len - 9 => body,
                _ => return Ok(None),
            };
            let records = chunk_records(body)?;
            walk_records(
                &records,
                |offset, opcode, body| {
                    if opcode == op::MESSAGE {
                        if let Some((channel, log_time, _)) = message_body(body) {
                            if candidates.contains(&channel) {
                                entries.push(Entry {
                                    channel,
                                    log_time,
                                    loc: Loc::Chunk { chunk: k, offset },
                                });
                            }
                        }
                    }
                    Ok(())
                },
                map_mcap,
            )?;
            continue;
        }
        for (&channel, &at) in message_index_offsets {
            if !candidates.contains(&channel) {
                continue;
            }
            if !inside(at, 9) {
                return Ok(None);
            }
            let head = read_vec(src, at, 9)?;
            let Some((op::MESSAGE_INDEX, len)) = record_header(&head) else {
                return Ok(None);
            };
            if !inside(at, len.saturating_add(9)) {
                return Ok(None);
            }
            let body = read_vec(src, at + 9, len)?;
            let Ok(IndexRecord::MessageIndex {
                channel_id,
                records,
            }) = records::parse_index(op::MESSAGE_INDEX, &body)
            else {
                return Ok(None);
            };
            if channel_id != channel {
                return Ok(None);
            }
            for (log_time, offset) in records {
                let Ok(offset) = usize::try_from(offset) else {
                    return Ok(None);
                };
                entries.push(Entry {
                    channel,
                    log_time,
                    loc: Loc::Chunk { chunk: k, offset },
                });
            }
        }
    }
    // Every message of the channels that matter is in a listed chunk.
    let mut listed: BTreeMap<u16, u64> = BTreeMap::new();
    for e in &entries {
        *listed.entry(e.channel).or_default() += 1;
    }
    for &channel in &candidates {
        let stated = channel_message_counts.get(&channel).copied().unwrap_or(0);
        if listed.get(&channel).copied().unwrap_or(0) != stated {
            return Ok(None);
        }
    }

    let mut metadata: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    metadata_indexes.sort_unstable();
    for &(offset, length) in &metadata_indexes {
        if length < 9 || !inside(offset, length) {
            return Ok(None);
        }
        let rec = read_vec(src, offset, length)?;
        let parsed = match (record_header(&rec), rec.get(9..)) {
            (Some((op::METADATA, len)), Some(body)) if len == length - 9 => {
                records::parse(op::METADATA, body).ok()
            }
            _ => None,
        };
        let Some(records::Record::Metadata { name, metadata: md }) = parsed else {
            return Ok(None);
        };
        metadata.entry(name).or_default().extend(md);
    }

    let catalog = Catalog {
        channels,
        entries,
        metadata,
    };
    Ok(Some(finish_listing(catalog, chunks, true)))
}

/// What the linear pass has found so far.
#[derive(Default)]
struct Lister {
    defs: Definitions,
    catalog: Catalog,
}

impl Lister {
    /// One record (outside chunks or inside one), as the in-memory reader takes it.
    fn record(&mut self, opcode: u8, body: &[u8], loc: Loc) -> Result<(), LogError> {
        // The in-memory reader's record parser (every length checked), so both readers
        // refuse a damaged record alike.
        match records::parse(opcode, body)? {
            records::Record::Schema { id, name } => self.defs.schema(id, name),
            records::Record::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
            } => self.defs.channel(id, schema_id, topic, message_encoding),
            records::Record::Message {
                channel_id,
                log_time,
                ..
            } => {
                // Messages of channels known to be of no use are not listed at all.
                if !self.defs.is_useless(channel_id) {
                    self.catalog.entries.push(Entry {
                        channel: channel_id,
                        log_time,
                        loc,
                    });
                }
            }
            records::Record::Metadata { name, metadata } => {
                self.catalog
                    .metadata
                    .entry(name)
                    .or_default()
                    .extend(metadata);
            }
            records::Record::Other => {}
        }
        Ok(())
    }
}

/// The listing from one pass over the whole file, a record at a time (chunks decompressed one
/// at a time and dropped), with the in-memory reader's CRC checks and error messages.
fn linear_listing(src: &mut dyn Source, complete: bool) -> Result<Listing, LogError> {
    let map = move |e: McapError| whole_file(map_mcap(e), complete);
    let size = src.size();
    // The in-memory reader's limit: a record claiming more is refused before it is sized.
    let limit = usize::try_from(size)
        .unwrap_or(usize::MAX)
        .saturating_mul(RECORD_LIMIT_FACTOR);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(limit),
    );
    let mut read_pos = 0u64;
    // File offset of the next top-level record (the reader has taken the magic).
    let mut pos = MAGIC_LEN;
    let mut lister = Lister::default();
    let mut chunks = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(map)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = (need.max(BLOCK) as u64).min(size - read_pos) as usize;
                src.read_at(read_pos, reader.insert(n))?;
                reader.notify_read(n);
                read_pos += n as u64;
            }
            LinearReadEvent::Record { opcode, data } => {
                let at = pos;
                pos += 9 + data.len() as u64;
                if opcode == op::CHUNK {
                    let chunk = chunks.len();
                    chunks.push(ChunkRef {
                        offset: at,
                        len: 9 + data.len() as u64,
                    });
                    // As the in-memory reader: the chunk's framing is checked first, the
                    // records are taken as they come and the CRC is checked at the end.
                    records::check_chunk(data, usize::try_from(at).unwrap_or(usize::MAX))?;
                    let (records, crc) =
                        chunk_records_unchecked(data).map_err(|e| whole_file(e, complete))?;
                    walk_records(
                        &records,
                        |offset, opcode, body| {
                            lister.record(opcode, body, Loc::Chunk { chunk, offset })
                        },
                        map,
                    )?;
                    check_chunk_crc(&records, crc)?;
                } else {
                    let loc = Loc::Record {
                        offset: at,
                        len: data.len() as u64,
                    };
                    lister.record(opcode, data, loc)?;
                }
            }
        }
    }
    let mut catalog = lister.catalog;
    catalog.channels = lister.defs.finish()?;
    Ok(finish_listing(catalog, chunks, false))
}

/// The file and its decompressed chunks, fetched on demand.
struct Store<'a> {
    src: Box<dyn Source + 'a>,
    chunks: Vec<ChunkRef>,
    /// Most recently used first: (chunk, its records).
    cache: VecDeque<(usize, Vec<u8>)>,
    /// The last message record read from outside a chunk.
    record: Vec<u8>,
}

impl Store<'_> {
    /// The decompressed records of chunk `k`.
    fn chunk(&mut self, k: usize) -> Result<&[u8], LogError> {
        match self.cache.iter().position(|(c, _)| *c == k) {
            Some(0) => {}
            Some(i) => {
                if let Some(hit) = self.cache.remove(i) {
                    self.cache.push_front(hit);
                }
            }
            None => {
                let c = *self
                    .chunks
                    .get(k)
                    .ok_or_else(|| LogError::Mcap(format!("no chunk {k} in the listing")))?;
                let rec = read_vec(&mut *self.src, c.offset, c.len)?;
                let body = match (record_header(&rec), rec.get(9..)) {
                    (Some((op::CHUNK, len)), Some(body)) if len == c.len - 9 => body,
                    _ => {
                        return Err(LogError::Corrupted(format!(
                        "no chunk record of {} bytes at offset {}, where the chunk index points",
                        c.len, c.offset
                    )))
                    }
                };
                let records = chunk_records(body)?;
                self.cache.push_front((k, records));
                while self.cache.len() > CACHE_CHUNKS
                    || (self.cache.len() > 1
                        && self.cache.iter().map(|(_, r)| r.len()).sum::<usize>() > CACHE_BYTES)
                {
                    self.cache.pop_back();
                }
            }
        }
        self.cache
            .front()
            .map(|(_, r)| r.as_slice())
            .ok_or_else(|| LogError::Mcap("the chunk cache is empty".into()))
    }
}

impl Fetch for Store<'_> {
    fn fetch(&mut self, e: &Entry) -> Result<&[u8], LogError> {
        let (records, offset, place) = match e.loc {
            Loc::Chunk { chunk, offset } => {
                let at = self.chunks.get(chunk).map_or(0, |c| c.offset);
                (
                    self.chunk(chunk)?,
                    offset,
                    format!("offset {offset} of the chunk at {at}"),
                )
            }
            Loc::Record { offset, len } => {
                self.record = read_vec(&mut *self.src, offset, len.saturating_add(9))?;
                (self.record.as_slice(), 0, format!("file offset {offset}"))
            }
            Loc::Memory(i) => {
                return Err(LogError::Mcap(format!(
                    "message {i} is not in this file's listing"
                )))
            }
        };
        match message_at(records, offset) {
            Some((channel, log_time, data)) if channel == e.channel && log_time == e.log_time => {
                Ok(data)
            }
            _ => Err(LogError::Corrupted(format!(
                "the index lists a message of channel {} at log time {} at {place}, which holds none",
                e.channel, e.log_time
            ))),
        }
    }
}

/// An MCAP log opened for reading one scan at a time (see the module docs): the boxes, the
/// true shape and the metadata are read on opening, the scans by [`next_scan`](Self::next_scan)
/// (or as an iterator), each decoded from its chunk when asked for. Channels, topics and
/// errors are those of [`read_tracklet`](super::read_tracklet), which reads the same tracklet.
pub struct LogReader<'a> {
    store: Store<'a>,
    choice: ScanChoice,
    scans: Vec<Entry>,
    next: usize,
    boxes: Vec<Vec<TrackBox>>,
    true_surface: Option<Vec<[f32; 3]>>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    indexed: bool,
    /// The path errors name (file input).
    path: Option<PathBuf>,
}

impl std::fmt::Debug for LogReader<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogReader")
            .field("path", &self.path)
            .field("points_topic", &self.choice.topic)
            .field("scans", &self.scans.len())
            .field("next", &self.next)
            .field("indexed", &self.indexed)
            .field("chunks", &self.store.chunks.len())
            .finish()
    }
}

impl LogReader<'static> {
    /// Opens the MCAP file at `path`; errors are prefixed with the path. A directory, device,
    /// FIFO or socket is refused before it is read.
    pub fn open(
        path: impl AsRef<Path>,
        opts: &ReadOptions,
    ) -> Result<LogReader<'static>, LogError> {
        let path = path.as_ref();
        let located = |e: LogError| e.in_file(path);
        let meta = std::fs::metadata(path).map_err(|e| located(e.into()))?;
        if !meta.is_file() {
            return Err(located(LogError::Io(
                "is not a regular file (a directory, device, FIFO or socket)".into(),
            )));
        }
        let file = File::open(path).map_err(|e| located(e.into()))?;
        let size = file.metadata().map_err(|e| located(e.into()))?.len();
        let mut r =
            Self::from_source(Box::new(FileSource { file, size }), opts).map_err(located)?;
        r.path = Some(path.to_path_buf());
        Ok(r)
    }
}

impl<'a> LogReader<'a> {
    /// Opens an MCAP file held in memory (the same reader as [`open`](LogReader::open)).
    pub fn from_bytes(bytes: &'a [u8], opts: &ReadOptions) -> Result<LogReader<'a>, LogError> {
        Self::from_source(Box::new(BytesSource(bytes)), opts)
    }

    fn from_source(
        mut src: Box<dyn Source + 'a>,
        opts: &ReadOptions,
    ) -> Result<LogReader<'a>, LogError> {
        let size = src.size();
        let mut head = [0u8; MAGIC_LEN as usize];
        if size < MAGIC_LEN {
            return Err(LogError::NotMcap);
        }
        src.read_at(0, &mut head)?;
        if head != mcap::MAGIC {
            return Err(LogError::NotMcap);
        }
        let mut end = [0u8; MAGIC_LEN as usize];
        let complete = size >= 2 * MAGIC_LEN && {
            src.read_at(size - MAGIC_LEN, &mut end)?;
            end == mcap::MAGIC
        };
        let listing = match indexed_listing(&mut *src)? {
            Some(l) => l,
            None => linear_listing(&mut *src, complete)?,
        };
        let mut store = Store {
            src,
            chunks: listing.chunks,
            cache: VecDeque::new(),
            record: Vec::new(),
        };
        let catalog = listing.catalog;
        let choice = choose_scans(&catalog, &mut store, opts)?;
        let scans = scan_entries(&catalog, &choice);
        let times: Vec<u64> = scans.iter().map(|e| e.log_time).collect();
        let (true_surface, boxes) =
            read_shape_and_boxes(&catalog, &mut store, &choice, &times, opts)?;
        Ok(LogReader {
            store,
            choice,
            scans,
            next: 0,
            boxes,
            true_surface,
            metadata: catalog.metadata,
            indexed: listing.indexed,
            path: None,
        })
    }

    /// How many scans the log holds.
    pub fn len(&self) -> usize {
        self.scans.len()
    }

    /// Whether the log holds no scan.
    pub fn is_empty(&self) -> bool {
        self.scans.is_empty()
    }

    /// The scans' log times, in order.
    pub fn scan_times(&self) -> impl Iterator<Item = u64> + '_ {
        self.scans.iter().map(|e| e.log_time)
    }

    /// Each scan's boxes (same index as the scans; empty where the log has none).
    pub fn boxes(&self) -> &[Vec<TrackBox>] {
        &self.boxes
    }

    /// The true shape (object-frame surface samples), when the log has one.
    pub fn true_surface(&self) -> Option<&[[f32; 3]]> {
        self.true_surface.as_deref()
    }

    /// The metadata records: name -> key/value map.
    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    /// The topic the scans are read from.
    pub fn points_topic(&self) -> &str {
        &self.choice.topic
    }

    /// Whether the messages were listed from the summary's indexes (else by a linear pass).
    pub fn is_indexed(&self) -> bool {
        self.indexed
    }

    /// The next scan, decoded from its chunk; `None` after the last. Errors name the file.
    pub fn next_scan(&mut self) -> Option<Result<Scan, LogError>> {
        let e = *self.scans.get(self.next)?;
        self.next += 1;
        let choice = &self.choice;
        let r = self
            .store
            .fetch(&e)
            .and_then(|data| decode_scan(choice, &e, data));
        Some(r.map_err(|err| match &self.path {
            Some(p) => err.in_file(p),
            None => err,
        }))
    }

    /// The scans not yet taken, with the boxes, true shape and metadata, as one tracklet (the
    /// whole log when no scan was taken: what [`read_tracklet`](super::read_tracklet) reads).
    pub fn into_tracklet(mut self) -> Result<Tracklet, LogError> {
        let first = self.next;
        let mut scans = Vec::with_capacity(self.scans.len().saturating_sub(first));
        while let Some(s) = self.next_scan() {
            scans.push(s?);
        }
        let mut boxes = std::mem::take(&mut self.boxes);
        boxes.drain(..first.min(boxes.len()));
        Ok(Tracklet {
            scans,
            boxes,
            true_surface: self.true_surface.take(),
            metadata: std::mem::take(&mut self.metadata),
        })
    }
}

impl Iterator for LogReader<'_> {
    type Item = Result<Scan, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_scan()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{write_tracklet_to_vec, Scan};

    #[test]
    fn scans_are_read_with_a_few_chunks_in_memory_at_most() {
        // ~100 KB a scan, ~1 MB a chunk: a dozen chunks.
        let t = Tracklet {
            scans: (0..120u64)
                .map(|k| Scan {
                    time_ns: 10 * k,
                    frame_id: "lidar".into(),
                    points: (0..6000).map(|i| [i as f32, k as f32, 0.5]).collect(),
                })
                .collect(),
            boxes: vec![Vec::new(); 120],
            ..Tracklet::default()
        };
        let bytes = write_tracklet_to_vec(&t).unwrap();
        let mut r = LogReader::from_bytes(&bytes, &ReadOptions::default()).unwrap();
        assert!(r.is_indexed());
        let chunks = r.store.chunks.len();
        assert!(chunks > 2 * CACHE_CHUNKS, "{chunks} chunks");
        let mut k = 0;
        while let Some(scan) = r.next_scan() {
            assert_eq!(scan.unwrap(), t.scans[k]);
            k += 1;
            assert!(r.store.cache.len() <= CACHE_CHUNKS);
        }
        assert_eq!(k, 120);
    }
}
