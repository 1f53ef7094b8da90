//! The MCAP log contract (`docs/formats.md`): one reader and one writer, used by every command
//! and by the wasm build. This module compiles without the `cli` feature and for
//! wasm32-unknown-unknown.
//!
//! - Writing: [`LogWriter`] (a file, renamed into place by `finish`, or memory) with
//!   `point_cloud`, `boxes`, `triangle_mesh`, `pointcloud2`, `metadata`, `raw_message`;
//!   [`write_tracklet_file`] / [`write_tracklet_to_vec`] for a whole [`Tracklet`]. Files are
//!   chunked (zstd by default, lz4 or none: [`Compression`]) with indexes, statistics and
//!   CRCs.
//! - Reading: [`read_tracklet`] over bytes (CRCs checked, zstd and lz4 chunks in pure Rust:
//!   `zstd.rs`, `lz4.rs`, through the one `chunk::decompress_chunk`), [`read_tracklet_file`]
//!   over a path, both with every message in memory; [`LogReader`] over a file (or bytes) one
//!   scan at a time, from the summary's chunk index, so memory stays flat in the log's length
//!   (the CLI's `track`). [`ReadOptions`] picks topics and the track.
//! - Temporary output files: [`TempFiles`], removed by the binary's signal handler.
//! - Errors: [`LogError`], one line each; file-level functions prefix the path.

mod chunk;
mod cloud_json;
mod compression;
mod error;
mod lz4;
mod packed;
mod pointcloud2;
mod reader;
mod records;
mod ros2;
mod scene;
mod stream;
mod temp;
mod types;
mod writer;
mod zstd;

pub use compression::Compression;
pub use error::LogError;
pub use packed::Numeric;
pub use pointcloud2::{
    encode_pointcloud2, Pc2Field, Pc2Layout, POINT_CLOUD2_NAME, POINT_CLOUD2_SCHEMA,
};
pub use reader::{first_box, read_tracklet, read_tracklet_file, ReadOptions};
pub use ros2::{
    encode_marker_array, encode_tf_message, marker_array_schema, tf_message_schema, Marker,
    MarkerKind, Ros2Distro, Transform, MARKER_ARRAY_NAME, TF_MESSAGE_NAME,
};
pub use scene::quaternion_yaw;
pub use stream::LogReader;
pub use temp::{TempFiles, TempFilesGuard};
pub use types::{Scan, TrackBox, Tracklet};
pub use writer::{
    boxes_json, frame_transform_json, indexed_mesh_json, labelled_boxes_json, point_cloud_json,
    timestamp_json, triangle_mesh_json, write_tracklet_file, write_tracklet_file_with,
    write_tracklet_to_vec, write_tracklet_to_vec_with, yaw_quaternion, LogWriter,
    FRAME_TRANSFORM_NAME, FRAME_TRANSFORM_SCHEMA, GT_BOX_COLOR, OBJECT_FRAME, POINT_CLOUD_NAME,
    POINT_CLOUD_SCHEMA, SCENE_UPDATE_NAME, SCENE_UPDATE_SCHEMA, TOPIC_GT_BOXES, TOPIC_GT_SHAPE,
    TOPIC_POINTS,
};
