//! sdftrack's host library: MCAP logs, the vehicle family, the simulator, the trainer, the
//! evaluation and the batch runs, around the no_std core in `sdftrack-core`. The `sdftrack`
//! command and the Python bindings (`python/`) are shells over it.

pub use sdftrack_core as core;
/// The log crate: the MCAP contract ([`log`]), the tracking loop ([`pipeline`]), the wide
/// kernels ([`accel`]) and the model files ([`model_io`]).
pub use sdftrack_log as log;
pub use sdftrack_log::{accel, model_io, pipeline};

pub mod family;
pub mod kitti;
pub mod outside;
pub mod results;
pub mod rigid;

pub mod batch;
pub mod bench;
pub mod eval;
pub mod icp;
pub mod output;
pub mod plot;
pub mod quantize;
pub mod shape;
pub mod shape_eval;
pub mod shape_log;
pub mod sim;
pub mod train;
