//! sdftrack's host library: MCAP logs, the vehicle family, the simulator, the trainer and the
//! evaluation, around the no_std core in `sdftrack-core`.

pub use sdftrack_core as core;

#[cfg(feature = "cli")]
pub mod family;
pub mod log;
pub mod model_io;
#[cfg(feature = "cli")]
pub mod quantize;
#[cfg(feature = "cli")]
pub mod train;
