//! The MCAP log contract (`docs/formats.md`): one reader and one writer, used by every command
//! and by the wasm build. This module compiles without the `cli` feature and for
//! wasm32-unknown-unknown.

mod types;

pub use types::{Scan, TrackBox, Tracklet};
