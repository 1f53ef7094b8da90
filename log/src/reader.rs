//! `read_tracklet`: a whole MCAP file (bytes, no file system, so the wasm build uses it) into
//! a [`Tracklet`]: CRCs checked, chunks decompressed (none, zstd, lz4), channels chosen.
//!
//! The channel choice (which channel holds the scans, the boxes, the true shape) works on a
//! [`Catalog`] of messages and a [`Fetch`] of their bytes, so the in-memory reader here and the
//! streaming [`LogReader`](super::LogReader) share it and cannot choose differently.

use super::chunk::{check_chunk_crc, chunk_records_unchecked, walk_records};
use super::cloud_json::{decode_point_cloud_json, CloudError, DecodedCloud};
use super::error::{map_mcap, LogError};
use super::pointcloud2::{decode_pointcloud2, POINT_CLOUD2_NAME};
use super::records::{self, Record};
use super::scene::{decode_scene_boxes, has_cubes};
use super::types::{Scan, TrackBox, Tracklet};
use super::writer::{OBJECT_FRAME, POINT_CLOUD_NAME, SCENE_UPDATE_NAME, TOPIC_GT_SHAPE};
use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::collections::BTreeMap;
use std::path::Path;

/// Which channels and track to read; `None` means "the only candidate".
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Topic of the scans (`--points-topic`).
    pub points_topic: Option<String>,
    /// Topic of the boxes (`--boxes-topic`).
    pub boxes_topic: Option<String>,
    /// Keep only the boxes of this track id (`--track-id`).
    pub track_id: Option<String>,
}

/// How a channel's messages decode as point clouds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CloudKind {
    FoxgloveJson,
    Ros2Cdr,
}

#[derive(Debug, Clone)]
pub(crate) struct ChannelInfo {
    pub topic: String,
    pub schema_name: String,
    pub message_encoding: String,
}

/// Records schema `id`. A file may repeat a schema record (the summary repeats the data
/// section's), but an id defined again as another schema is corruption: which of the two a
/// channel means could not be told.
pub(crate) fn define_schema(
    schemas: &mut BTreeMap<u16, String>,
    id: u16,
    name: String,
) -> Result<(), LogError> {
    match schemas.get(&id) {
        Some(old) if *old != name => Err(LogError::Corrupted(format!(
            "schema {id} is defined twice, as {old:?} and as {name:?}"
        ))),
        Some(_) => Ok(()),
        None => {
            schemas.insert(id, name);
            Ok(())
        }
    }
}

/// The schemas and channels a file's records define, as both readers collect them.
#[derive(Debug, Default)]
pub(crate) struct Definitions {
    schemas: BTreeMap<u16, String>,
    /// Channel id -> (schema id, channel).
    channels: BTreeMap<u16, (u16, ChannelInfo)>,
    /// The first schema or channel defined twice as two things (the first definition is
    /// kept). Reported by [`finish`](Self::finish) once the whole file is read, so that a CRC
    /// mismatch, the likelier cause, is what a damaged summary reports.
    conflict: Option<LogError>,
}

impl Definitions {
    /// A schema record.
    pub(crate) fn schema(&mut self, id: u16, name: String) {
        if let Err(e) = define_schema(&mut self.schemas, id, name) {
            self.conflict.get_or_insert(e);
        }
    }

    /// A channel record: its schema is named as far as the schemas so far tell; defined
    /// again, it must be the same channel.
    pub(crate) fn channel(
        &mut self,
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
    ) {
        if let Some((old_schema, old)) = self.channels.get(&id) {
            if (
                *old_schema,
                old.topic.as_str(),
                old.message_encoding.as_str(),
            ) != (schema_id, topic.as_str(), message_encoding.as_str())
            {
                self.conflict.get_or_insert(LogError::Corrupted(format!(
                    "channel {id} is defined twice, as {:?} (schema {old_schema}, {:?}) and as {topic:?} (schema {schema_id}, {message_encoding:?})",
                    old.topic, old.message_encoding
                )));
                return;
            }
        }
        let info = ChannelInfo {
            topic,
            schema_name: self.schemas.get(&schema_id).cloned().unwrap_or_default(),
            message_encoding,
        };
        self.channels.insert(id, (schema_id, info));
    }

    /// Whether channel `id` is known to be of no use for a tracklet: defined, its schema
    /// settled (none, or defined before the channel was), and not a candidate. A channel
    /// whose schema came later may still become one (a later copy of its record names it).
    pub(crate) fn is_useless(&self, id: u16) -> bool {
        self.channels.get(&id).is_some_and(|(sid, ch)| {
            let settled = *sid == 0 || self.schemas.get(sid) == Some(&ch.schema_name);
            settled && !is_candidate(ch)
        })
    }

    /// The channels, or the first conflict.
    pub(crate) fn finish(self) -> Result<BTreeMap<u16, ChannelInfo>, LogError> {
        match self.conflict {
            Some(e) => Err(e),
            None => Ok(self
                .channels
                .into_iter()
                .map(|(id, (_, ch))| (id, ch))
                .collect()),
        }
    }
}

#[derive(Debug)]
struct RawMessage {
    channel_id: u16,
    log_time: u64,
    data: Vec<u8>,
}

/// Everything the container holds that a tracklet needs.
#[derive(Debug, Default)]
struct Contents {
    defs: Definitions,
    messages: Vec<RawMessage>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
}

impl Contents {
    /// One record, from a chunk or outside chunks.
    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<(), LogError> {
        match records::parse(opcode, data)? {
            Record::Schema { id, name } => self.defs.schema(id, name),
            Record::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
            } => self.defs.channel(id, schema_id, topic, message_encoding),
            Record::Message {
                channel_id,
                log_time,
                data,
            } => self.messages.push(RawMessage {
                channel_id,
                log_time,
                data: data.to_vec(),
            }),
            Record::Metadata { name, metadata } => {
                self.metadata.entry(name).or_default().extend(metadata);
            }
            Record::Other => {}
        }
        Ok(())
    }
}

/// No record may claim more than this many times the file's length: a zstd chunk may hold
/// records larger than the file, but not by more than this (a claimed length beyond it is
/// corruption, and would otherwise be allocated before anything checks it).
pub(crate) const RECORD_LIMIT_FACTOR: usize = 64;

/// Reads every record of an MCAP file, validating all CRCs the file carries. The `mcap` linear
/// reader takes the file record by record; each chunk is decompressed and its records walked
/// by [`chunk`](super::chunk) (the code the streaming reader uses), the CRC checked at the
/// chunk's end.
fn read_contents(bytes: &[u8]) -> Result<Contents, LogError> {
    if bytes.get(..mcap::MAGIC.len()) != Some(mcap::MAGIC) {
        return Err(LogError::NotMcap);
    }
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(bytes.len().saturating_mul(RECORD_LIMIT_FACTOR)),
    );
    let mut pos = 0usize;
    // File offset of the next top-level record (the reader has taken the magic).
    let mut record_at = mcap::MAGIC.len();
    let mut c = Contents::default();
    // A file that ends with the magic has its full length: running out of bytes inside it
    // means a record's length is wrong (corruption), not that the file was cut short.
    let complete = bytes.len() >= 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC);
    let map = move |e: McapError| whole_file(map_mcap(e), complete);
    while let Some(event) = reader.next_event() {
        match event.map_err(map)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(bytes.len() - pos);
                reader.insert(n).copy_from_slice(&bytes[pos..pos + n]);
                reader.notify_read(n);
                pos += n;
            }
            LinearReadEvent::Record { opcode, data } if opcode == op::CHUNK => {
                records::check_chunk(data, record_at)?;
                record_at += 9 + data.len();
                let (records, crc) =
                    chunk_records_unchecked(data).map_err(|e| whole_file(e, complete))?;
                walk_records(&records, |_, opcode, body| c.record(opcode, body), map)?;
                check_chunk_crc(&records, crc)?;
            }
            LinearReadEvent::Record { opcode, data } => {
                record_at += 9 + data.len();
                c.record(opcode, data)?
            }
        }
    }
    // Messages in log-time order (stable: file order breaks ties).
    c.messages.sort_by_key(|m| m.log_time);
    Ok(c)
}

/// A file that ends with the magic has its full length: running out of bytes inside it means
/// a record's length is wrong (corruption), not that the file was cut short.
pub(crate) fn whole_file(e: LogError, complete: bool) -> LogError {
    match e {
        LogError::Truncated(what) if complete => LogError::Corrupted(format!(
            "{what}, yet the file ends with the MCAP end magic (a record's length or offset is wrong)"
        )),
        other => other,
    }
}

pub(crate) fn cloud_kind(ch: &ChannelInfo) -> Option<CloudKind> {
    match (ch.schema_name.as_str(), ch.message_encoding.as_str()) {
        (POINT_CLOUD_NAME, "json") => Some(CloudKind::FoxgloveJson),
        (POINT_CLOUD2_NAME | "sensor_msgs/PointCloud2", "cdr") => Some(CloudKind::Ros2Cdr),
        _ => None,
    }
}

fn decode_cloud(
    kind: CloudKind,
    topic: &str,
    log_time: u64,
    data: &[u8],
) -> Result<DecodedCloud, LogError> {
    let r = match kind {
        CloudKind::FoxgloveJson => decode_point_cloud_json(data),
        CloudKind::Ros2Cdr => decode_pointcloud2(data),
    };
    r.map_err(|e| match e {
        CloudError::FieldType(field, ty) => LogError::UnsupportedFieldType {
            topic: topic.to_string(),
            field,
            ty,
        },
        CloudError::Bad(why) => LogError::BadMessage {
            topic: topic.to_string(),
            log_time,
            why,
        },
    })
}

/// Where a message's bytes are, for the container reader that listed it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Loc {
    /// Index into the in-memory reader's messages.
    Memory(usize),
    /// The message record at `offset` of the decompressed records of chunk `chunk` (the
    /// streaming reader's chunk table).
    Chunk { chunk: usize, offset: usize },
    /// A message record outside chunks, at file offset `offset`, with a body of `len` bytes.
    Record { offset: u64, len: u64 },
}

/// One message the selection may need: of a point-cloud or SceneUpdate channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Entry {
    pub channel: u16,
    pub log_time: u64,
    pub loc: Loc,
}

/// What a container reader hands the channel selection: channels, the messages in log-time
/// order (file order breaking ties) and the metadata.
#[derive(Debug, Default)]
pub(crate) struct Catalog {
    pub channels: BTreeMap<u16, ChannelInfo>,
    pub entries: Vec<Entry>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

impl Catalog {
    fn first_message(&self, id: u16) -> Option<&Entry> {
        self.entries.iter().find(|m| m.channel == id)
    }

    fn messages_of(&self, id: u16) -> impl Iterator<Item = &Entry> {
        self.entries.iter().filter(move |m| m.channel == id)
    }

    fn topic_of(&self, id: u16) -> &str {
        self.channels.get(&id).map_or("", |ch| ch.topic.as_str())
    }

    /// The error for a topic asked for by name that none of the usable channels carries:
    /// `why` it is unusable when the file has the topic, else that the topic is not there.
    fn unusable_topic(&self, topic: &str, why: &str) -> LogError {
        if self.channels.values().any(|ch| ch.topic == topic) {
            LogError::BadMessage {
                topic: topic.to_string(),
                log_time: 0,
                why: why.into(),
            }
        } else {
            LogError::TopicNotFound(topic.to_string())
        }
    }
}

/// Whether the selection can use a channel's messages at all (a point cloud or a
/// SceneUpdate); the streaming reader lists only these.
pub(crate) fn is_candidate(ch: &ChannelInfo) -> bool {
    cloud_kind(ch).is_some()
        || (ch.schema_name == SCENE_UPDATE_NAME && ch.message_encoding == "json")
}

/// The bytes of a listed message.
pub(crate) trait Fetch {
    fn fetch(&mut self, e: &Entry) -> Result<&[u8], LogError>;
}

/// The messages of the in-memory reader.
struct MemoryFetch<'a>(&'a [RawMessage]);

impl Fetch for MemoryFetch<'_> {
    fn fetch(&mut self, e: &Entry) -> Result<&[u8], LogError> {
        match e.loc {
            Loc::Memory(i) => self
                .0
                .get(i)
                .map(|m| m.data.as_slice())
                .ok_or_else(|| LogError::Mcap(format!("no message {i}"))),
            other => Err(LogError::Mcap(format!(
                "message location {other:?} is not in memory"
            ))),
        }
    }
}

/// The scan channel, chosen, and the point-cloud channels the true shape may come from.
#[derive(Debug, Clone)]
pub(crate) struct ScanChoice {
    pub channel: u16,
    pub kind: CloudKind,
    pub topic: String,
    /// Every point-cloud channel: (id, kind, whether its first message is in frame "object").
    clouds: Vec<(u16, CloudKind, bool)>,
}

/// Chooses the scan channel. Scans: `points_topic`, else the only point-cloud channel with
/// messages (a cloud in frame "object", the true shape, is not a candidate).
pub(crate) fn choose_scans(
    c: &Catalog,
    f: &mut dyn Fetch,
    opts: &ReadOptions,
) -> Result<ScanChoice, LogError> {
    // Point-cloud channels, and which of them are object-frame shapes.
    let mut clouds: Vec<(u16, CloudKind, bool)> = Vec::new();
    for (&id, ch) in &c.channels {
        let Some(kind) = cloud_kind(ch) else { continue };
        let object_frame = match c.first_message(id) {
            Some(m) => match f.fetch(m) {
                Ok(data) => decode_cloud(kind, &ch.topic, m.log_time, data)
                    .map(|d| d.frame_id == OBJECT_FRAME)
                    .unwrap_or(false),
                Err(e) => return Err(e),
            },
            None => false,
        };
        clouds.push((id, kind, object_frame));
    }

    let (scan_id, scan_kind) = match &opts.points_topic {
        Some(t) => {
            let found = clouds.iter().find(|(id, _, _)| c.topic_of(*id) == t);
            match found {
                Some(&(id, kind, _)) => (id, kind),
                None => {
                    return Err(c.unusable_topic(
                        t,
                        "the channel is not a point cloud (foxglove.PointCloud json or sensor_msgs/msg/PointCloud2 cdr)",
                    ))
                }
            }
        }
        None => {
            let candidates: Vec<&(u16, CloudKind, bool)> = clouds
                .iter()
                .filter(|(id, _, object)| !object && c.first_message(*id).is_some())
                .collect();
            match candidates.as_slice() {
                [] => return Err(LogError::NoPointCloud),
                [only] => (only.0, only.1),
                many => {
                    return Err(LogError::SeveralCandidates {
                        what: "point-cloud",
                        topics: many
                            .iter()
                            .map(|(id, _, _)| c.topic_of(*id).to_string())
                            .collect(),
                    })
                }
            }
        }
    };
    Ok(ScanChoice {
        channel: scan_id,
        kind: scan_kind,
        topic: c.topic_of(scan_id).to_string(),
        clouds,
    })
}

/// The scans' messages, in order.
pub(crate) fn scan_entries(c: &Catalog, choice: &ScanChoice) -> Vec<Entry> {
    c.messages_of(choice.channel).copied().collect()
}

/// Decodes one scan message.
pub(crate) fn decode_scan(choice: &ScanChoice, e: &Entry, data: &[u8]) -> Result<Scan, LogError> {
    let d = decode_cloud(choice.kind, &choice.topic, e.log_time, data)?;
    Ok(Scan {
        time_ns: e.log_time,
        frame_id: d.frame_id,
        points: d.points,
    })
}

/// The true shape (when the log has one) and each scan's boxes.
pub(crate) type ShapeAndBoxes = (Option<Vec<[f32; 3]>>, Vec<Vec<TrackBox>>);

/// The true shape and each scan's boxes (`scan_times`: the scans' log times, in order).
///
/// The true shape: an object-frame cloud other than the scans, /gt/shape preferred. Boxes:
/// `boxes_topic`, else the only SceneUpdate channel with cubes; a box message belongs to the
/// scan with the same log time (the first scan wins if two share a time). When the file has
/// box channels (or `boxes_topic` is given), some scan must have a box (of `track_id`,
/// when given); a file with no box channel at all reads with empty boxes.
pub(crate) fn read_shape_and_boxes(
    c: &Catalog,
    f: &mut dyn Fetch,
    choice: &ScanChoice,
    scan_times: &[u64],
    opts: &ReadOptions,
) -> Result<ShapeAndBoxes, LogError> {
    let scan_id = choice.channel;
    let shapes: Vec<&(u16, CloudKind, bool)> = choice
        .clouds
        .iter()
        .filter(|(id, _, object)| *object && *id != scan_id)
        .collect();
    let shape = shapes
        .iter()
        .find(|(id, _, _)| c.topic_of(*id) == TOPIC_GT_SHAPE)
        .or(if shapes.len() == 1 {
            shapes.first()
        } else {
            None
        });
    let true_surface = match shape {
        Some(&&(id, kind, _)) => match c.first_message(id) {
            Some(m) => {
                let data = f.fetch(m)?;
                Some(decode_cloud(kind, c.topic_of(id), m.log_time, data)?.points)
            }
            None => None,
        },
        None => None,
    };

    let scene_ids: Vec<u16> = c
        .channels
        .iter()
        .filter(|(_, ch)| ch.schema_name == SCENE_UPDATE_NAME && ch.message_encoding == "json")
        .map(|(&id, _)| id)
        .collect();
    let box_id = match &opts.boxes_topic {
        Some(t) => match scene_ids.iter().find(|&&id| c.topic_of(id) == t) {
            Some(&id) => Some(id),
            None => {
                return Err(
                    c.unusable_topic(t, "the channel is not a foxglove.SceneUpdate json channel")
                )
            }
        },
        None => {
            let mut with_cubes: Vec<u16> = Vec::new();
            for &id in &scene_ids {
                for m in c.messages_of(id) {
                    if has_cubes(f.fetch(m)?) {
                        with_cubes.push(id);
                        break;
                    }
                }
            }
            match with_cubes.as_slice() {
                [] => None,
                [only] => Some(*only),
                many => {
                    return Err(LogError::SeveralCandidates {
                        what: "box",
                        topics: many.iter().map(|&id| c.topic_of(id).to_string()).collect(),
                    })
                }
            }
        }
    };

    let mut boxes: Vec<Vec<TrackBox>> = vec![Vec::new(); scan_times.len()];
    if let Some(bid) = box_id {
        let box_topic = c.topic_of(bid).to_string();
        // Scan index by log time (the first scan wins if two share a time).
        let mut by_time: BTreeMap<u64, usize> = BTreeMap::new();
        for (i, &t) in scan_times.iter().enumerate() {
            by_time.entry(t).or_insert(i);
        }
        for m in c.messages_of(bid) {
            let Some(&i) = by_time.get(&m.log_time) else {
                continue;
            };
            let decoded = decode_scene_boxes(f.fetch(m)?).map_err(|why| LogError::BadMessage {
                topic: box_topic.clone(),
                log_time: m.log_time,
                why: format!("box of scan {i}: {why}"),
            })?;
            if let Some(slot) = boxes.get_mut(i) {
                slot.extend(decoded.into_iter().filter(|b| match &opts.track_id {
                    Some(t) => &b.track_id == t,
                    None => true,
                }));
            }
        }
        // An object may enter the log after its first scan (KITTI): tracking starts at its
        // first box. A box channel without a single box (of the track) is an error.
        if let Some(&first) = scan_times.first() {
            if boxes.iter().all(|b| b.is_empty()) {
                return Err(LogError::NoFirstBoxes {
                    topic: match &opts.track_id {
                        Some(t) => format!("{box_topic} (track id {t})"),
                        None => box_topic,
                    },
                    log_time: first,
                });
            }
        }
    }
    Ok((true_surface, boxes))
}

/// Reads a tracklet from the bytes of an MCAP file, every message in memory (the browser
/// build's reader, and the reference the streaming [`LogReader`](super::LogReader) is checked
/// against).
///
/// Scans: `points_topic`, else the only point-cloud channel (a cloud in frame "object", the
/// true shape, is not a candidate). Boxes: `boxes_topic`, else the only SceneUpdate channel
/// with cubes; a box message belongs to the scan with the same log time. When the file has box
/// channels (or `boxes_topic` is given), some scan must have a box (of `track_id`, when
/// given); a file with no box channel at all reads with empty boxes (the caller then needs
/// `--init`).
pub fn read_tracklet(bytes: &[u8], opts: &ReadOptions) -> Result<Tracklet, LogError> {
    let Contents {
        defs,
        messages,
        metadata,
    } = read_contents(bytes)?;
    let catalog = Catalog {
        entries: messages
            .iter()
            .enumerate()
            .map(|(i, m)| Entry {
                channel: m.channel_id,
                log_time: m.log_time,
                loc: Loc::Memory(i),
            })
            .collect(),
        channels: defs.finish()?,
        metadata,
    };
    let mut fetch = MemoryFetch(&messages);
    let choice = choose_scans(&catalog, &mut fetch, opts)?;
    let mut scans = Vec::new();
    for e in scan_entries(&catalog, &choice) {
        scans.push(decode_scan(&choice, &e, fetch.fetch(&e)?)?);
    }
    let times: Vec<u64> = scans.iter().map(|s| s.time_ns).collect();
    let (true_surface, boxes) = read_shape_and_boxes(&catalog, &mut fetch, &choice, &times, opts)?;
    Ok(Tracklet {
        scans,
        boxes,
        true_surface,
        metadata: catalog.metadata,
    })
}

/// Reads a tracklet from an MCAP file; errors are prefixed with the path.
pub fn read_tracklet_file(
    path: impl AsRef<Path>,
    opts: &ReadOptions,
) -> Result<Tracklet, LogError> {
    // The streaming reader, so that a file says the same thing (and refuses the same damage)
    // whichever shell opens it: `track`, `batch`, `eval` or the Python bindings.
    super::LogReader::open(path, opts)?.into_tracklet()
}
