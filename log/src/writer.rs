//! `LogWriter`: writes Foxglove JSON messages and metadata into a chunked, indexed MCAP file
//! (or an in-memory buffer), never leaving partial output behind.
//!
//! A file is written to a temporary sibling and renamed into place by [`LogWriter::finish`];
//! if the writer is dropped unfinished, or finishing fails, the temporary file is removed. The
//! temporary file is listed in [`TempFiles`] meanwhile, so an interrupted process removes it
//! too. [`LogWriter::to_file`] writes into a file the caller opened and commits itself (several
//! outputs renamed into place together).

use super::compression::Compression;
use super::error::LogError;
use super::pointcloud2::{POINT_CLOUD2_NAME, POINT_CLOUD2_SCHEMA};
use super::ros2::{
    encode_marker_array, encode_tf_message, marker_array_schema, tf_message_schema, Marker,
    Ros2Distro, Transform, MARKER_ARRAY_NAME, TF_MESSAGE_NAME,
};
use super::scene::yaw_quaternion;
use super::temp::TempFiles;
use super::types::{Scan, TrackBox, Tracklet};
use base64::Engine;
use sdftrack_core::geometry::Pose;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// `foxglove.PointCloud` JSON schema (byte-identical copy of the Foxglove file).
pub const POINT_CLOUD_SCHEMA: &str = include_str!("schemas/PointCloud.json");
/// `foxglove.SceneUpdate` JSON schema (byte-identical copy of the Foxglove file).
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("schemas/SceneUpdate.json");
/// `foxglove.FrameTransform` JSON schema (byte-identical copy of the Foxglove file).
pub const FRAME_TRANSFORM_SCHEMA: &str = include_str!("schemas/FrameTransform.json");
/// Schema name of Foxglove frame transforms.
pub const FRAME_TRANSFORM_NAME: &str = "foxglove.FrameTransform";
/// Schema name of Foxglove point clouds.
pub const POINT_CLOUD_NAME: &str = "foxglove.PointCloud";
/// Schema name of Foxglove scene updates.
pub const SCENE_UPDATE_NAME: &str = "foxglove.SceneUpdate";

/// The Foxglove JSON schemas the writer writes messages in.
#[derive(Debug, Clone, Copy)]
enum Foxglove {
    PointCloud,
    SceneUpdate,
    FrameTransform,
}

impl Foxglove {
    fn name(self) -> &'static str {
        match self {
            Foxglove::PointCloud => POINT_CLOUD_NAME,
            Foxglove::SceneUpdate => SCENE_UPDATE_NAME,
            Foxglove::FrameTransform => FRAME_TRANSFORM_NAME,
        }
    }

    fn text(self) -> &'static str {
        match self {
            Foxglove::PointCloud => POINT_CLOUD_SCHEMA,
            Foxglove::SceneUpdate => SCENE_UPDATE_SCHEMA,
            Foxglove::FrameTransform => FRAME_TRANSFORM_SCHEMA,
        }
    }
}

/// Topic of the input scans in a tracklet file.
pub const TOPIC_POINTS: &str = "/lidar/points";
/// Topic of the ground-truth boxes in a tracklet file.
pub const TOPIC_GT_BOXES: &str = "/gt/boxes";
/// Topic of the true shape (object-frame surface samples) in a tracklet file.
pub const TOPIC_GT_SHAPE: &str = "/gt/shape";
/// Frame of the true shape cloud: marks it as the object-frame surface, not a scan.
pub const OBJECT_FRAME: &str = "object";
/// Colour of ground-truth boxes in tracklet files (translucent green).
pub const GT_BOX_COLOR: [f32; 4] = [0.1, 0.9, 0.2, 0.5];

/// Where the MCAP bytes go.
#[derive(Debug)]
enum Sink {
    File(BufWriter<File>),
    Memory(Cursor<Vec<u8>>),
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Sink::File(f) => f.write(buf),
            Sink::Memory(m) => m.write(buf),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Sink::File(f) => f.flush(),
            Sink::Memory(m) => m.flush(),
        }
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        match self {
            Sink::File(f) => f.seek(pos),
            Sink::Memory(m) => m.seek(pos),
        }
    }
}

/// One channel already registered: its id, the schema name it was made with, its next sequence.
#[derive(Debug)]
struct ChannelSlot {
    id: u16,
    schema: String,
    sequence: u32,
}

/// Writes an MCAP log: chunked (zstd by default, see [`Compression`]), with message and chunk
/// indexes, statistics and CRCs, so validating readers (Foxglove, Python `mcap`) accept it.
pub struct LogWriter {
    writer: Option<mcap::Writer<Sink>>,
    /// (final path, temporary path) for file output that `finish` renames into place.
    target: Option<(PathBuf, PathBuf)>,
    /// The path errors name (the final path of file output).
    label: Option<PathBuf>,
    channels: BTreeMap<String, ChannelSlot>,
    compression: Compression,
}

impl std::fmt::Debug for LogWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogWriter")
            .field("target", &self.target)
            .field("label", &self.label)
            .field("channels", &self.channels)
            .field("compression", &self.compression)
            .finish()
    }
}

fn mcap_err(e: mcap::McapError) -> LogError {
    match e {
        // The OS error ("No space left on device") is what the user needs to see.
        mcap::McapError::Io(io) => LogError::Io(io.to_string()),
        other => LogError::Mcap(other.to_string()),
    }
}

/// Refuses to replace `path` where [`replace_problem`](crate::replace_problem) says it may not
/// be replaced by a new regular file.
pub(crate) fn check_replaceable(path: &Path) -> Result<(), LogError> {
    match crate::temp::replace_problem(path) {
        Some(why) => Err(LogError::Io(why)),
        None => Ok(()),
    }
}

fn options(compression: Compression) -> Result<mcap::WriteOptions, LogError> {
    let o = mcap::WriteOptions::new()
        .compression(compression.to_mcap()?)
        .library(concat!("sdftrack ", env!("CARGO_PKG_VERSION")));
    // One thread: the same bytes on every machine, and no core taken from the tracker.
    #[cfg(feature = "compress")]
    let o = o.compression_threads(0);
    Ok(o)
}

/// `{sec, nsec}` of a log time in nanoseconds.
pub fn timestamp_json(time_ns: u64) -> Value {
    json!({ "sec": time_ns / 1_000_000_000, "nsec": time_ns % 1_000_000_000 })
}

fn pose_json(p: &Pose) -> Value {
    let q = yaw_quaternion(p.yaw);
    json!({
        "position": { "x": p.x, "y": p.y, "z": p.z },
        "orientation": { "x": q[0], "y": q[1], "z": q[2], "w": q[3] },
    })
}

fn color_json(c: [f32; 4]) -> Value {
    json!({ "r": c[0], "g": c[1], "b": c[2], "a": c[3] })
}

/// A SceneEntity with every field the schema requires; the caller fills one primitive list.
fn entity_json(time_ns: u64, frame_id: &str, id: &str) -> serde_json::Map<String, Value> {
    let mut e = serde_json::Map::new();
    e.insert("timestamp".into(), timestamp_json(time_ns));
    e.insert("frame_id".into(), json!(frame_id));
    e.insert("id".into(), json!(id));
    e.insert("lifetime".into(), json!({ "sec": 0, "nsec": 0 }));
    e.insert("frame_locked".into(), json!(false));
    for key in [
        "metadata",
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        e.insert(key.into(), json!([]));
    }
    e
}

/// The JSON of a `foxglove.PointCloud` (FLOAT32 x, y, z, stride 12, identity pose).
pub fn point_cloud_json(time_ns: u64, frame_id: &str, points: &[[f32; 3]]) -> Value {
    let mut data = Vec::with_capacity(points.len() * 12);
    for p in points {
        for c in p {
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    json!({
        "timestamp": timestamp_json(time_ns),
        "frame_id": frame_id,
        "pose": {
            "position": { "x": 0.0, "y": 0.0, "z": 0.0 },
            "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 },
        },
        "point_stride": 12,
        "fields": [
            { "name": "x", "offset": 0, "type": 7 },
            { "name": "y", "offset": 4, "type": 7 },
            { "name": "z", "offset": 8, "type": 7 },
        ],
        "data": base64::engine::general_purpose::STANDARD.encode(&data),
    })
}

/// A `foxglove.SceneUpdate` of boxes: one cube entity per box (id = track id), key/value
/// metadata per box (same index; missing = none) and the entities of ended tracks removed.
#[derive(Debug, Clone, Copy)]
pub struct BoxUpdate<'a> {
    /// The boxes, one entity each.
    pub boxes: &'a [TrackBox],
    /// Key/value pairs of the box with the same index.
    pub metadata: &'a [Vec<(String, String)>],
    /// Entity ids to delete (a track that ended).
    pub deleted: &'a [String],
    /// RGBA of every cube.
    pub color: [f32; 4],
}

impl<'a> BoxUpdate<'a> {
    /// `boxes` in `color`, without metadata or deletions.
    pub fn new(boxes: &'a [TrackBox], color: [f32; 4]) -> Self {
        Self {
            boxes,
            metadata: &[],
            deleted: &[],
            color,
        }
    }

    /// The same update with per-box metadata.
    pub fn with_metadata(self, metadata: &'a [Vec<(String, String)>]) -> Self {
        Self { metadata, ..self }
    }

    /// The same update, deleting the entities `deleted`.
    pub fn deleting(self, deleted: &'a [String]) -> Self {
        Self { deleted, ..self }
    }
}

/// The JSON of a `foxglove.SceneUpdate` with one cube entity per box.
pub fn boxes_json(time_ns: u64, frame_id: &str, boxes: &[TrackBox], color: [f32; 4]) -> Value {
    box_update_json(time_ns, frame_id, &BoxUpdate::new(boxes, color))
}

/// The JSON of a [`BoxUpdate`].
pub fn box_update_json(time_ns: u64, frame_id: &str, update: &BoxUpdate<'_>) -> Value {
    let BoxUpdate {
        boxes,
        metadata,
        deleted,
        color,
    } = *update;
    let entities: Vec<Value> = boxes
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let mut e = entity_json(time_ns, frame_id, &b.track_id);
            if let Some(kv) = metadata.get(i).filter(|kv| !kv.is_empty()) {
                let list: Vec<Value> = kv
                    .iter()
                    .map(|(k, v)| json!({ "key": k, "value": v }))
                    .collect();
                e.insert("metadata".into(), Value::Array(list));
            }
            e.insert(
                "cubes".into(),
                json!([{
                    "pose": pose_json(&b.bbox.pose),
                    "size": { "x": b.bbox.l, "y": b.bbox.w, "z": b.bbox.h },
                    "color": color_json(color),
                }]),
            );
            Value::Object(e)
        })
        .collect();
    // type 0: the entity with this id.
    let deletions: Vec<Value> = deleted
        .iter()
        .map(|id| json!({ "timestamp": timestamp_json(time_ns), "type": 0, "id": id }))
        .collect();
    json!({ "deletions": deletions, "entities": entities })
}

/// The JSON of a `foxglove.FrameTransform`: `child`'s origin and yaw (`pose`) in `parent`.
pub fn frame_transform_json(time_ns: u64, parent: &str, child: &str, pose: &Pose) -> Value {
    let q = yaw_quaternion(pose.yaw);
    json!({
        "timestamp": timestamp_json(time_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": { "x": pose.x, "y": pose.y, "z": pose.z },
        "rotation": { "x": q[0], "y": q[1], "z": q[2], "w": q[3] },
    })
}

/// A `foxglove.SceneUpdate` of the one entity `e`, given one `TriangleListPrimitive`:
/// `points` placed by `pose`, in triangles by `indices` (none: every three points one).
fn triangle_list_update(
    mut e: serde_json::Map<String, Value>,
    pose: &Pose,
    points: Vec<Value>,
    color: [f32; 4],
    indices: &[u32],
) -> Value {
    e.insert(
        "triangles".into(),
        json!([{
            "pose": pose_json(pose),
            "points": points,
            "color": color_json(color),
            "colors": [],
            "indices": indices,
        }]),
    );
    json!({ "deletions": [], "entities": [Value::Object(e)] })
}

/// A coordinate as the JSON of mesh vertices carries it: rounded to 0.1 mm, which is far
/// below any mesh's cell and keeps each number a few characters long.
fn mesh_coordinate(v: f32) -> f64 {
    (f64::from(v) * 1e4).round() / 1e4
}

/// The JSON of a `foxglove.SceneUpdate` with one entity holding one indexed triangle list:
/// each vertex once in `points`, three `indices` per triangle (several times smaller than a
/// list in which every triangle repeats its corners).
///
/// `frame_locked`: the entity follows `frame_id` as that frame moves (a mesh in an object's
/// own frame, written once and carried along by the frame's transforms).
#[allow(clippy::too_many_arguments)]
pub fn indexed_mesh_json(
    time_ns: u64,
    frame_id: &str,
    entity_id: &str,
    pose: &Pose,
    vertices: &[[f32; 3]],
    triangles: &[[u32; 3]],
    color: [f32; 4],
    frame_locked: bool,
) -> Value {
    let points: Vec<Value> = vertices
        .iter()
        .map(|p| {
            json!({
                "x": mesh_coordinate(p[0]),
                "y": mesh_coordinate(p[1]),
                "z": mesh_coordinate(p[2]),
            })
        })
        .collect();
    let indices: Vec<u32> = triangles.iter().flatten().copied().collect();
    let mut e = entity_json(time_ns, frame_id, entity_id);
    e.insert("frame_locked".into(), json!(frame_locked));
    triangle_list_update(e, pose, points, color, &indices)
}

impl LogWriter {
    /// Starts a log that [`finish`](Self::finish) renames to `path`; until then the bytes go
    /// to a temporary sibling file. Chunks get the default [`Compression`].
    pub fn create(path: impl AsRef<Path>) -> Result<LogWriter, LogError> {
        Self::create_with(path, Compression::default())
    }

    /// [`create`](Self::create) with chunks compressed as `compression`.
    pub fn create_with(
        path: impl AsRef<Path>,
        compression: Compression,
    ) -> Result<LogWriter, LogError> {
        let path = path.as_ref();
        Self::create_inner(path, compression).map_err(|e| e.in_file(path))
    }

    fn create_inner(path: &Path, compression: Compression) -> Result<LogWriter, LogError> {
        let opts = options(compression)?;
        if path.file_name().is_none() {
            return Err(LogError::Io("the output path has no file name".into()));
        }
        check_replaceable(path)?;
        let (temp, file) = crate::temp::create_sibling(path, "tmp")?;
        let mut w = LogWriter {
            writer: None,
            target: Some((path.to_path_buf(), temp)),
            label: Some(path.to_path_buf()),
            channels: BTreeMap::new(),
            compression,
        };
        // On error `w` drops here and removes the temporary file.
        w.writer = Some(
            opts.create(Sink::File(BufWriter::new(file)))
                .map_err(mcap_err)?,
        );
        Ok(w)
    }

    /// Starts a log written straight into `file`, an empty file the caller opened (e.g. its
    /// own temporary file, committed together with other outputs). [`finish`](Self::finish)
    /// completes and syncs it but renames nothing; errors name `path`, the file's final name.
    /// Chunks get the default [`Compression`].
    pub fn to_file(file: File, path: impl AsRef<Path>) -> Result<LogWriter, LogError> {
        Self::to_file_with(file, path, Compression::default())
    }

    /// [`to_file`](Self::to_file) with chunks compressed as `compression`.
    pub fn to_file_with(
        file: File,
        path: impl AsRef<Path>,
        compression: Compression,
    ) -> Result<LogWriter, LogError> {
        let path = path.as_ref();
        let opts = options(compression).map_err(|e| e.in_file(path))?;
        Ok(LogWriter {
            writer: Some(
                opts.create(Sink::File(BufWriter::new(file)))
                    .map_err(|e| mcap_err(e).in_file(path))?,
            ),
            target: None,
            label: Some(path.to_path_buf()),
            channels: BTreeMap::new(),
            compression,
        })
    }

    /// Starts a log in memory; [`finish_to_vec`](Self::finish_to_vec) returns its bytes.
    /// Chunks get the default [`Compression`].
    pub fn in_memory() -> Result<LogWriter, LogError> {
        Self::in_memory_with(Compression::default())
    }

    /// [`in_memory`](Self::in_memory) with chunks compressed as `compression`.
    pub fn in_memory_with(compression: Compression) -> Result<LogWriter, LogError> {
        Ok(LogWriter {
            writer: Some(
                options(compression)?
                    .create(Sink::Memory(Cursor::new(Vec::new())))
                    .map_err(mcap_err)?,
            ),
            target: None,
            label: None,
            channels: BTreeMap::new(),
            compression,
        })
    }

    /// How this log's chunks are compressed.
    pub fn compression(&self) -> Compression {
        self.compression
    }

    /// `e` prefixed with the output's path (file output).
    fn located(&self, e: LogError) -> LogError {
        match &self.label {
            Some(p) if !matches!(e, LogError::File { .. }) => e.in_file(p),
            _ => e,
        }
    }

    fn inner(&mut self) -> Result<&mut mcap::Writer<Sink>, LogError> {
        self.writer
            .as_mut()
            .ok_or_else(|| LogError::Mcap("the writer is already finished".into()))
    }

    /// Writes one message on `topic`, registering the schema and channel on first use.
    /// A topic keeps the schema it was first used with; another one is an error.
    #[allow(clippy::too_many_arguments)]
    pub fn raw_message(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema_data: &[u8],
        message_encoding: &str,
        time_ns: u64,
        data: &[u8],
    ) -> Result<(), LogError> {
        let written = (|| -> Result<(), LogError> {
            let (id, sequence) = match self.channels.get_mut(topic) {
                Some(slot) => {
                    if slot.schema != schema_name {
                        return Err(LogError::Mcap(format!(
                            "topic {topic} already carries {}, cannot write {schema_name} on it",
                            slot.schema
                        )));
                    }
                    slot.sequence = slot.sequence.wrapping_add(1);
                    (slot.id, slot.sequence)
                }
                None => {
                    let w = self.inner()?;
                    let schema_id = w
                        .add_schema(schema_name, schema_encoding, schema_data)
                        .map_err(mcap_err)?;
                    let id = w
                        .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
                        .map_err(mcap_err)?;
                    self.channels.insert(
                        topic.to_string(),
                        ChannelSlot {
                            id,
                            schema: schema_name.to_string(),
                            sequence: 0,
                        },
                    );
                    (id, 0)
                }
            };
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence,
                log_time: time_ns,
                publish_time: time_ns,
            };
            self.inner()?
                .write_to_known_channel(&header, data)
                .map_err(mcap_err)
        })();
        written.map_err(|e| self.located(e))
    }

    fn json_message(
        &mut self,
        topic: &str,
        time_ns: u64,
        schema: Foxglove,
        value: &Value,
    ) -> Result<(), LogError> {
        let data = serde_json::to_vec(value).map_err(|e| {
            self.located(LogError::BadMessage {
                topic: topic.to_string(),
                log_time: time_ns,
                why: e.to_string(),
            })
        })?;
        self.raw_message(
            topic,
            schema.name(),
            "jsonschema",
            schema.text().as_bytes(),
            "json",
            time_ns,
            &data,
        )
    }

    /// Writes a `foxglove.PointCloud` (FLOAT32 x, y, z; identity pose).
    pub fn point_cloud(
        &mut self,
        topic: &str,
        time_ns: u64,
        frame_id: &str,
        points: &[[f32; 3]],
    ) -> Result<(), LogError> {
        let v = point_cloud_json(time_ns, frame_id, points);
        self.json_message(topic, time_ns, Foxglove::PointCloud, &v)
    }

    /// Writes a CDR `sensor_msgs/msg/PointCloud2` (e.g. from [`encode_pointcloud2`]) on a
    /// channel with the `ros2msg` schema, as ROS 2 recordings carry them.
    ///
    /// [`encode_pointcloud2`]: super::encode_pointcloud2
    pub fn pointcloud2(&mut self, topic: &str, time_ns: u64, cdr: &[u8]) -> Result<(), LogError> {
        self.cdr_message(topic, POINT_CLOUD2_NAME, POINT_CLOUD2_SCHEMA, time_ns, cdr)
    }

    /// Writes a [`BoxUpdate`] as a `foxglove.SceneUpdate`.
    pub fn box_update(
        &mut self,
        topic: &str,
        time_ns: u64,
        frame_id: &str,
        update: &BoxUpdate<'_>,
    ) -> Result<(), LogError> {
        let v = box_update_json(time_ns, frame_id, update);
        self.json_message(topic, time_ns, Foxglove::SceneUpdate, &v)
    }

    /// Writes a `foxglove.SceneUpdate` with one cube entity per box (id = track id), all in
    /// `color`: the [`BoxUpdate`] of `boxes` with no metadata and no deletions.
    pub fn boxes(
        &mut self,
        topic: &str,
        time_ns: u64,
        frame_id: &str,
        boxes: &[TrackBox],
        color: [f32; 4],
    ) -> Result<(), LogError> {
        self.box_update(topic, time_ns, frame_id, &BoxUpdate::new(boxes, color))
    }

    /// Writes a `foxglove.SceneUpdate` with one indexed `TriangleListPrimitive` (see
    /// [`indexed_mesh_json`]): object-frame `vertices`, `triangles` indexing them, placed by
    /// `pose`, following `frame_id` when `frame_locked`. Fails on an index outside `vertices`.
    #[allow(clippy::too_many_arguments)]
    pub fn indexed_mesh(
        &mut self,
        topic: &str,
        time_ns: u64,
        frame_id: &str,
        entity_id: &str,
        pose: Pose,
        vertices: &[[f32; 3]],
        triangles: &[[u32; 3]],
        color: [f32; 4],
        frame_locked: bool,
    ) -> Result<(), LogError> {
        if let Some(t) = triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= vertices.len()))
        {
            let e = LogError::BadMessage {
                topic: topic.to_string(),
                log_time: time_ns,
                why: format!(
                    "triangle {t:?} indexes past the {} vertices",
                    vertices.len()
                ),
            };
            return Err(self.located(e));
        }
        let v = indexed_mesh_json(
            time_ns,
            frame_id,
            entity_id,
            &pose,
            vertices,
            triangles,
            color,
            frame_locked,
        );
        self.json_message(topic, time_ns, Foxglove::SceneUpdate, &v)
    }

    /// Writes a `foxglove.FrameTransform`: `child`'s origin and yaw in `parent`.
    pub fn frame_transform(
        &mut self,
        topic: &str,
        time_ns: u64,
        parent: &str,
        child: &str,
        pose: &Pose,
    ) -> Result<(), LogError> {
        let v = frame_transform_json(time_ns, parent, child, pose);
        self.json_message(topic, time_ns, Foxglove::FrameTransform, &v)
    }

    /// Writes a CDR `visualization_msgs/msg/MarkerArray` in `distro`'s layout, under the schema
    /// text of the same distro (Humble's marker has no texture, UV or mesh-file fields).
    pub fn marker_array(
        &mut self,
        topic: &str,
        time_ns: u64,
        markers: &[Marker<'_>],
        distro: Ros2Distro,
    ) -> Result<(), LogError> {
        let data = encode_marker_array(time_ns, markers, distro);
        let schema = marker_array_schema(distro);
        self.cdr_message(topic, MARKER_ARRAY_NAME, &schema, time_ns, &data)
    }

    /// Writes a CDR `tf2_msgs/msg/TFMessage`: one `geometry_msgs/TransformStamped` per
    /// transform, each stamped `time_ns` with its parent as the header's frame and yaw only in
    /// its rotation.
    pub fn tf_message(
        &mut self,
        topic: &str,
        time_ns: u64,
        transforms: &[Transform<'_>],
    ) -> Result<(), LogError> {
        let data = encode_tf_message(time_ns, transforms);
        self.cdr_message(topic, TF_MESSAGE_NAME, &tf_message_schema(), time_ns, &data)
    }

    /// Writes a CDR message on a channel whose schema is the `ros2msg` text `schema`.
    fn cdr_message(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        time_ns: u64,
        data: &[u8],
    ) -> Result<(), LogError> {
        self.raw_message(
            topic,
            schema_name,
            "ros2msg",
            schema.as_bytes(),
            "cdr",
            time_ns,
            data,
        )
    }

    /// Writes an MCAP metadata record.
    pub fn metadata(&mut self, name: &str, map: &BTreeMap<String, String>) -> Result<(), LogError> {
        let record = mcap::records::Metadata {
            name: name.to_string(),
            metadata: map.clone(),
        };
        let r = self
            .inner()
            .and_then(|w| w.write_metadata(&record).map_err(mcap_err));
        r.map_err(|e| self.located(e))
    }

    /// Writes a whole tracklet: `/lidar/points`, `/gt/boxes` (where a scan has boxes),
    /// `/gt/shape` (the true surface, frame "object", at the first scan's time) and metadata.
    pub fn tracklet(&mut self, t: &Tracklet) -> Result<(), LogError> {
        let t0 = t.scans.first().map_or(0, |s| s.time_ns);
        self.tracklet_shape(t0, t.true_surface.as_deref())?;
        for (i, scan) in t.scans.iter().enumerate() {
            self.tracklet_scan(scan, t.boxes.get(i).map_or(&[][..], Vec::as_slice))?;
        }
        for (name, map) in &t.metadata {
            self.metadata(name, map)?;
        }
        Ok(())
    }

    /// The true shape of a tracklet (`/gt/shape`, frame "object", at `t0`), when it has one:
    /// the first part of [`tracklet`](Self::tracklet), for writers that go scan by scan.
    pub fn tracklet_shape(
        &mut self,
        t0: u64,
        surface: Option<&[[f32; 3]]>,
    ) -> Result<(), LogError> {
        match surface {
            Some(s) => self.point_cloud(TOPIC_GT_SHAPE, t0, OBJECT_FRAME, s),
            None => Ok(()),
        }
    }

    /// One scan of a tracklet (`/lidar/points`) and its boxes (`/gt/boxes`, when it has any),
    /// as [`tracklet`](Self::tracklet) writes them.
    pub fn tracklet_scan(&mut self, scan: &Scan, boxes: &[TrackBox]) -> Result<(), LogError> {
        self.point_cloud(TOPIC_POINTS, scan.time_ns, &scan.frame_id, &scan.points)?;
        if !boxes.is_empty() {
            self.boxes(
                TOPIC_GT_BOXES,
                scan.time_ns,
                &scan.frame_id,
                boxes,
                GT_BOX_COLOR,
            )?;
        }
        Ok(())
    }

    /// Writes the summary and renames the temporary file into place (file output), or just
    /// completes the log (memory output; the bytes are then dropped: use `finish_to_vec`).
    pub fn finish(mut self) -> Result<(), LogError> {
        let target = self.target.clone();
        let result = self.finish_sink().and_then(|sink| match (sink, &target) {
            (Sink::File(bw), target) => {
                // Synced, and closed at the end of this statement (the file is a temporary),
                // before the rename.
                bw.into_inner()
                    .map_err(|e| LogError::Io(e.error().to_string()))?
                    .sync_all()?;
                if let Some((path, temp)) = target {
                    // Checked again here: the path may have changed since `create`. The
                    // registry stays locked over the rename so an interrupt cannot remove the
                    // temporary file half-way.
                    check_replaceable(path)?;
                    let mut temps = TempFiles::lock();
                    std::fs::rename(temp, path)?;
                    temps.forget(temp);
                }
                Ok(())
            }
            (Sink::Memory(_), _) => Ok(()),
        });
        match result {
            Ok(()) => {
                // Renamed: nothing left for Drop to remove.
                self.target = None;
                Ok(())
            }
            Err(e) => Err(self.located(e)),
        }
    }

    /// Completes an in-memory log and returns its bytes (same code path as file output).
    pub fn finish_to_vec(mut self) -> Result<Vec<u8>, LogError> {
        match self.finish_sink()? {
            Sink::Memory(c) => Ok(c.into_inner()),
            Sink::File(_) => Err(LogError::Io(
                "finish_to_vec on a file writer: use finish".into(),
            )),
        }
    }

    fn finish_sink(&mut self) -> Result<Sink, LogError> {
        let mut w = self
            .writer
            .take()
            .ok_or_else(|| LogError::Mcap("the writer is already finished".into()))?;
        w.finish().map_err(mcap_err)?;
        Ok(w.into_inner())
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        // `into_inner` marks the mcap writer finished without writing a summary, so an
        // unfinished log is simply discarded.
        if let Some(w) = self.writer.take() {
            drop(w.into_inner());
        }
        if let Some((_, temp)) = self.target.take() {
            let _ = std::fs::remove_file(&temp);
            TempFiles::forget(&temp);
        }
    }
}

/// Writes `t` to `path` as a complete tracklet log (atomically; see [`LogWriter`]), with the
/// default [`Compression`].
pub fn write_tracklet_file(path: impl AsRef<Path>, t: &Tracklet) -> Result<(), LogError> {
    write_tracklet_file_with(path, t, Compression::default())
}

/// [`write_tracklet_file`] with chunks compressed as `compression`.
pub fn write_tracklet_file_with(
    path: impl AsRef<Path>,
    t: &Tracklet,
    compression: Compression,
) -> Result<(), LogError> {
    let mut w = LogWriter::create_with(path, compression)?;
    w.tracklet(t)?;
    w.finish()
}

/// Encodes `t` as a complete tracklet log in memory, with the default [`Compression`].
pub fn write_tracklet_to_vec(t: &Tracklet) -> Result<Vec<u8>, LogError> {
    write_tracklet_to_vec_with(t, Compression::default())
}

/// [`write_tracklet_to_vec`] with chunks compressed as `compression`.
pub fn write_tracklet_to_vec_with(
    t: &Tracklet,
    compression: Compression,
) -> Result<Vec<u8>, LogError> {
    let mut w = LogWriter::in_memory_with(compression)?;
    w.tracklet(t)?;
    w.finish_to_vec()
}
