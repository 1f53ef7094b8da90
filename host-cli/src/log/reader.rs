//! `read_tracklet`: a whole MCAP file (bytes, no file system, so the wasm build uses it) into
//! a [`Tracklet`]: CRCs checked, chunks decompressed (none, zstd, lz4), channels chosen.

use super::cloud_json::{decode_point_cloud_json, CloudError, DecodedCloud};
use super::compression::add_decompressors;
use super::error::LogError;
use super::pointcloud2::{decode_pointcloud2, POINT_CLOUD2_NAME};
use super::scene::{decode_scene_boxes, has_cubes};
use super::types::{Scan, TrackBox, Tracklet};
use super::writer::{OBJECT_FRAME, POINT_CLOUD_NAME, SCENE_UPDATE_NAME, TOPIC_GT_SHAPE};
use mcap::records::Record;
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
enum CloudKind {
    FoxgloveJson,
    Ros2Cdr,
}

#[derive(Debug)]
struct ChannelInfo {
    topic: String,
    schema_name: String,
    message_encoding: String,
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
    schemas: BTreeMap<u16, String>,
    channels: BTreeMap<u16, ChannelInfo>,
    messages: Vec<RawMessage>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
}

fn map_mcap(e: McapError) -> LogError {
    match e {
        McapError::BadMagic => LogError::Truncated("no MCAP magic at the end".into()),
        McapError::UnexpectedEof => LogError::Truncated("ends in the middle of a record".into()),
        McapError::UnexpectedEoc => {
            LogError::Truncated("a chunk ends in the middle of a record".into())
        }
        McapError::BadFooter => LogError::Truncated("no footer before the end magic".into()),
        McapError::BadChunkCrc { .. }
        | McapError::BadDataCrc { .. }
        | McapError::BadSummaryCrc { .. }
        | McapError::BadAttachmentCrc { .. } => LogError::CrcMismatch(e.to_string()),
        McapError::UnsupportedCompression(c) => LogError::UnsupportedCompression(c),
        other => LogError::Mcap(other.to_string()),
    }
}

/// Reads every record of an MCAP file, validating all CRCs the file carries.
fn read_contents(bytes: &[u8]) -> Result<Contents, LogError> {
    if bytes.get(..mcap::MAGIC.len()) != Some(mcap::MAGIC) {
        return Err(LogError::NotMcap);
    }
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true),
    );
    add_decompressors(&mut reader).map_err(map_mcap)?;
    let mut pos = 0usize;
    let mut c = Contents::default();
    // A file that ends with the magic has its full length: running out of bytes inside it
    // means a record's length is wrong (corruption), not that the file was cut short.
    let complete = bytes.len() >= 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC);
    let map = |e: McapError| {
        match map_mcap(e) {
        LogError::Truncated(what) if complete => LogError::Corrupted(format!(
            "{what}, yet the file ends with the MCAP end magic (a record's length or offset is wrong)"
        )),
        other => other,
    }
    };
    while let Some(event) = reader.next_event() {
        match event.map_err(map)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(bytes.len() - pos);
                reader.insert(n).copy_from_slice(&bytes[pos..pos + n]);
                reader.notify_read(n);
                pos += n;
            }
            LinearReadEvent::Record { opcode, data } => {
                match mcap::parse_record(opcode, data).map_err(map)? {
                    Record::Schema { header, .. } => {
                        c.schemas.insert(header.id, header.name);
                    }
                    Record::Channel(ch) => {
                        c.channels.insert(
                            ch.id,
                            ChannelInfo {
                                topic: ch.topic,
                                schema_name: c
                                    .schemas
                                    .get(&ch.schema_id)
                                    .cloned()
                                    .unwrap_or_default(),
                                message_encoding: ch.message_encoding,
                            },
                        );
                    }
                    Record::Message { header, data } => c.messages.push(RawMessage {
                        channel_id: header.channel_id,
                        log_time: header.log_time,
                        data: data.into_owned(),
                    }),
                    Record::Metadata(m) => {
                        c.metadata.entry(m.name).or_default().extend(m.metadata);
                    }
                    _ => {}
                }
            }
        }
    }
    // Messages in log-time order (stable: file order breaks ties).
    c.messages.sort_by_key(|m| m.log_time);
    Ok(c)
}

fn cloud_kind(ch: &ChannelInfo) -> Option<CloudKind> {
    match (ch.schema_name.as_str(), ch.message_encoding.as_str()) {
        (POINT_CLOUD_NAME, "json") => Some(CloudKind::FoxgloveJson),
        (POINT_CLOUD2_NAME | "sensor_msgs/PointCloud2", "cdr") => Some(CloudKind::Ros2Cdr),
        _ => None,
    }
}

fn decode_cloud(kind: CloudKind, topic: &str, m: &RawMessage) -> Result<DecodedCloud, LogError> {
    let r = match kind {
        CloudKind::FoxgloveJson => decode_point_cloud_json(&m.data),
        CloudKind::Ros2Cdr => decode_pointcloud2(&m.data),
    };
    r.map_err(|e| match e {
        CloudError::FieldType(field, ty) => LogError::UnsupportedFieldType {
            topic: topic.to_string(),
            field,
            ty,
        },
        CloudError::Bad(why) => LogError::BadMessage {
            topic: topic.to_string(),
            log_time: m.log_time,
            why,
        },
    })
}

/// Reads a tracklet from the bytes of an MCAP file.
///
/// Scans: `points_topic`, else the only point-cloud channel (a cloud in frame "object", the
/// true shape, is not a candidate). Boxes: `boxes_topic`, else the only SceneUpdate channel
/// with cubes; a box message belongs to the scan with the same log time. When the file has box
/// channels (or `boxes_topic` is given), some scan must have a box (of `track_id`, when
/// given); a file with no box channel at all reads with empty boxes (the caller then needs
/// `--init`).
pub fn read_tracklet(bytes: &[u8], opts: &ReadOptions) -> Result<Tracklet, LogError> {
    let c = read_contents(bytes)?;
    let first_message = |id: u16| c.messages.iter().find(|m| m.channel_id == id);

    // Point-cloud channels, and which of them are object-frame shapes.
    let mut clouds: Vec<(u16, CloudKind, bool)> = Vec::new();
    for (&id, ch) in &c.channels {
        let Some(kind) = cloud_kind(ch) else { continue };
        let object_frame = match first_message(id) {
            Some(m) => decode_cloud(kind, &ch.topic, m)
                .map(|d| d.frame_id == OBJECT_FRAME)
                .unwrap_or(false),
            None => false,
        };
        clouds.push((id, kind, object_frame));
    }
    let topic_of = |id: u16| c.channels.get(&id).map_or("", |ch| ch.topic.as_str());

    let (scan_id, scan_kind) = match &opts.points_topic {
        Some(t) => {
            let found = clouds.iter().find(|(id, _, _)| topic_of(*id) == t);
            match found {
                Some(&(id, kind, _)) => (id, kind),
                None => {
                    return Err(if c.channels.values().any(|ch| &ch.topic == t) {
                        LogError::BadMessage {
                            topic: t.clone(),
                            log_time: 0,
                            why: "the channel is not a point cloud (foxglove.PointCloud json or sensor_msgs/msg/PointCloud2 cdr)".into(),
                        }
                    } else {
                        LogError::TopicNotFound(t.clone())
                    })
                }
            }
        }
        None => {
            let candidates: Vec<&(u16, CloudKind, bool)> = clouds
                .iter()
                .filter(|(id, _, object)| !object && first_message(*id).is_some())
                .collect();
            match candidates.as_slice() {
                [] => return Err(LogError::NoPointCloud),
                [only] => (only.0, only.1),
                many => {
                    return Err(LogError::SeveralCandidates {
                        what: "point-cloud",
                        topics: many
                            .iter()
                            .map(|(id, _, _)| topic_of(*id).to_string())
                            .collect(),
                    })
                }
            }
        }
    };
    let scan_topic = topic_of(scan_id).to_string();

    let mut scans = Vec::new();
    for m in c.messages.iter().filter(|m| m.channel_id == scan_id) {
        let d = decode_cloud(scan_kind, &scan_topic, m)?;
        scans.push(Scan {
            time_ns: m.log_time,
            frame_id: d.frame_id,
            points: d.points,
        });
    }

    // The true shape: an object-frame cloud other than the scans, /gt/shape preferred.
    let shapes: Vec<&(u16, CloudKind, bool)> = clouds
        .iter()
        .filter(|(id, _, object)| *object && *id != scan_id)
        .collect();
    let shape = shapes
        .iter()
        .find(|(id, _, _)| topic_of(*id) == TOPIC_GT_SHAPE)
        .or(if shapes.len() == 1 {
            shapes.first()
        } else {
            None
        });
    let true_surface = match shape {
        Some(&&(id, kind, _)) => match first_message(id) {
            Some(m) => Some(decode_cloud(kind, topic_of(id), m)?.points),
            None => None,
        },
        None => None,
    };

    // Boxes.
    let scene_ids: Vec<u16> = c
        .channels
        .iter()
        .filter(|(_, ch)| ch.schema_name == SCENE_UPDATE_NAME && ch.message_encoding == "json")
        .map(|(&id, _)| id)
        .collect();
    let box_id = match &opts.boxes_topic {
        Some(t) => match scene_ids.iter().find(|&&id| topic_of(id) == t) {
            Some(&id) => Some(id),
            None => {
                return Err(if c.channels.values().any(|ch| &ch.topic == t) {
                    LogError::BadMessage {
                        topic: t.clone(),
                        log_time: 0,
                        why: "the channel is not a foxglove.SceneUpdate json channel".into(),
                    }
                } else {
                    LogError::TopicNotFound(t.clone())
                })
            }
        },
        None => {
            let with_cubes: Vec<u16> = scene_ids
                .iter()
                .copied()
                .filter(|&id| {
                    c.messages
                        .iter()
                        .any(|m| m.channel_id == id && has_cubes(&m.data))
                })
                .collect();
            match with_cubes.as_slice() {
                [] => None,
                [only] => Some(*only),
                many => {
                    return Err(LogError::SeveralCandidates {
                        what: "box",
                        topics: many.iter().map(|&id| topic_of(id).to_string()).collect(),
                    })
                }
            }
        }
    };

    let mut boxes: Vec<Vec<TrackBox>> = vec![Vec::new(); scans.len()];
    if let Some(bid) = box_id {
        let box_topic = topic_of(bid).to_string();
        // Scan index by log time (the first scan wins if two share a time).
        let mut by_time: BTreeMap<u64, usize> = BTreeMap::new();
        for (i, s) in scans.iter().enumerate() {
            by_time.entry(s.time_ns).or_insert(i);
        }
        for m in c.messages.iter().filter(|m| m.channel_id == bid) {
            let Some(&i) = by_time.get(&m.log_time) else {
                continue;
            };
            let decoded = decode_scene_boxes(&m.data).map_err(|why| LogError::BadMessage {
                topic: box_topic.clone(),
                log_time: m.log_time,
                why: format!("box of scan {i}: {why}"),
            })?;
            boxes[i].extend(decoded.into_iter().filter(|b| match &opts.track_id {
                Some(t) => &b.track_id == t,
                None => true,
            }));
        }
        // An object may enter the log after its first scan (KITTI): tracking starts at its
        // first box. A box channel without a single box (of the track) is an error.
        if let Some(first) = scans.first() {
            if boxes.iter().all(|b| b.is_empty()) {
                return Err(LogError::NoFirstBoxes {
                    topic: match &opts.track_id {
                        Some(t) => format!("{box_topic} (track id {t})"),
                        None => box_topic,
                    },
                    log_time: first.time_ns,
                });
            }
        }
    }

    Ok(Tracklet {
        scans,
        boxes,
        true_surface,
        metadata: c.metadata,
    })
}

/// The first scan's box (of `track_id`, or the first box when `None`): the tracker's start.
pub fn first_box<'a>(t: &'a Tracklet, track_id: Option<&str>) -> Result<&'a TrackBox, LogError> {
    let first = t.boxes.first().and_then(|b| {
        b.iter().find(|b| match track_id {
            Some(id) => b.track_id == id,
            None => true,
        })
    });
    first.ok_or_else(|| LogError::NoFirstBoxes {
        topic: String::new(),
        log_time: t.scans.first().map_or(0, |s| s.time_ns),
    })
}

/// Reads a tracklet from an MCAP file; errors are prefixed with the path.
pub fn read_tracklet_file(
    path: impl AsRef<Path>,
    opts: &ReadOptions,
) -> Result<Tracklet, LogError> {
    let path = path.as_ref();
    // A device (/dev/zero), FIFO or folder would be read without end or not at all.
    let meta = std::fs::metadata(path).map_err(|e| LogError::from(e).in_file(path))?;
    if !meta.is_file() {
        return Err(LogError::Io(
            "is not a regular file (a directory, device, FIFO or socket)".into(),
        )
        .in_file(path));
    }
    let bytes = std::fs::read(path).map_err(|e| LogError::from(e).in_file(path))?;
    read_tracklet(&bytes, opts).map_err(|e| e.in_file(path))
}
