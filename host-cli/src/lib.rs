//! sdftrack's host library: MCAP logs, the vehicle family, the simulator, the trainer, the
//! evaluation and the batch runs, around the no_std core in `sdftrack-core`. The `sdftrack`
//! command and the Python bindings (`python/`) are shells over it.

pub use sdftrack_core as core;

pub mod accel;
#[cfg(feature = "cli")]
pub mod family;
#[cfg(feature = "cli")]
pub mod kitti;
pub mod log;
pub mod model_io;
#[cfg(feature = "cli")]
pub mod outside;
pub mod pipeline;
pub mod results;

#[cfg(feature = "cli")]
pub mod batch;
#[cfg(feature = "cli")]
pub mod bench;
#[cfg(feature = "cli")]
pub mod eval;
#[cfg(feature = "cli")]
pub mod icp;
#[cfg(feature = "cli")]
pub mod output;
#[cfg(feature = "cli")]
pub mod plot;
#[cfg(feature = "cli")]
pub mod quantize;
#[cfg(feature = "cli")]
pub mod shape;
#[cfg(feature = "cli")]
pub mod shape_eval;
#[cfg(feature = "cli")]
pub mod shape_log;
#[cfg(feature = "cli")]
pub mod sim;
#[cfg(feature = "cli")]
pub mod train;
