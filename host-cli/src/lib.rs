//! sdftrack's host library: MCAP logs, the vehicle family, the simulator, the trainer and the
//! evaluation, around the no_std core in `sdftrack-core`.

pub use sdftrack_core as core;

#[cfg(feature = "cli")]
pub mod family;
#[cfg(feature = "cli")]
pub mod kitti;
pub mod log;
pub mod model_io;
#[cfg(feature = "cli")]
pub mod outside;
pub mod pipeline;

#[cfg(feature = "cli")]
pub mod bench;
#[cfg(feature = "cli")]
pub mod eval;
#[cfg(feature = "cli")]
pub mod icp;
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
