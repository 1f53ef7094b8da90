//! sdftrack's log crate: what every shell over the no_std core shares (the `sdftrack` command,
//! the Python bindings and the browser build). It needs `std` and nothing of a command line
//! (no clap, no threads), and builds for wasm32-unknown-unknown.
//!
//! - The MCAP log contract (`docs/formats.md`): one reader and one writer, below.
//! - [`pipeline`]: the one tracking loop over decoded scans (pick the first box, start the
//!   tracker on it, step it scan by scan), whole-log ([`pipeline::track`]) or a scan at a time
//!   ([`pipeline::Stepper`]).
//! - [`accel`]: the decoder on the host's widest vector unit (AVX2 where the CPU has it), the
//!   same bits as the core's baseline kernels.
//! - [`model_io`]: the shipped models, embedded once, and `.sdfm` files.
//!
//! The `compress` feature (default) writes zstd and lz4 chunks with the C libraries; without it
//! (the wasm build) logs are read in pure Rust and written uncompressed.
//!
//! - Writing: [`LogWriter`] (a file, renamed into place by `finish`, or memory) with
//!   `point_cloud`, `boxes`, `indexed_mesh`, `pointcloud2`, `metadata`, `raw_message`;
//!   [`write_tracklet_file`] / [`write_tracklet_to_vec`] for a whole [`Tracklet`]. Files are
//!   chunked (zstd by default, lz4 or none: [`Compression`]) with indexes, statistics and
//!   CRCs.
//! - Reading: [`read_tracklet`] over bytes (CRCs checked, zstd and lz4 chunks in pure Rust:
//!   `zstd.rs`, `lz4.rs`, through the one `chunk::decompress_chunk`), [`read_tracklet_file`]
//!   over a path, both with every message in memory; [`LogReader`] over a file (or bytes) one
//!   scan at a time, from the summary's chunk index, so memory stays flat in the log's length
//!   (the CLI's `track`). [`ReadOptions`] picks topics and the track.
//! - Temporary output files: [`TempFiles`], removed by the binary's signal handler; the one
//!   naming of temporary siblings, the one rule of what may be replaced ([`replace_problem`])
//!   and the one atomic write ([`write_atomic`]).
//! - Errors: [`LogError`], one line each; file-level functions prefix the path.

pub mod accel;
pub mod model_io;
pub mod pipeline;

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
pub use reader::{read_tracklet, read_tracklet_file, ReadOptions};
pub use ros2::{
    encode_marker_array, encode_tf_message, marker_array_schema, tf_message_schema, Marker,
    MarkerKind, Ros2Distro, Transform, MARKER_ARRAY_NAME, TF_MESSAGE_NAME,
};
pub use scene::{quaternion_yaw, yaw_quaternion};
pub use stream::LogReader;
pub use temp::{
    create_sibling, replace_problem, sibling_name, write_atomic, TempFiles, TempFilesGuard,
};
pub use types::{Scan, TrackBox, Tracklet};
pub use writer::{
    box_update_json, boxes_json, frame_transform_json, indexed_mesh_json, point_cloud_json,
    timestamp_json, write_tracklet_file, write_tracklet_file_with, write_tracklet_to_vec,
    write_tracklet_to_vec_with, BoxUpdate, LogWriter, FRAME_TRANSFORM_NAME, FRAME_TRANSFORM_SCHEMA,
    GT_BOX_COLOR, OBJECT_FRAME, POINT_CLOUD_NAME, POINT_CLOUD_SCHEMA, SCENE_UPDATE_NAME,
    SCENE_UPDATE_SCHEMA, TOPIC_GT_BOXES, TOPIC_GT_SHAPE, TOPIC_POINTS,
};
