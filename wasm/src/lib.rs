//! sdftrack in the browser: raw `extern "C"` exports over `sdftrack-core`.
//!
//! The crate uses `std` on every target (wasm32-unknown-unknown included) for its allocator
//! and a `Mutex` around the exported state; panics abort, which traps in wasm. On the host
//! it builds as a plain rlib so the workspace compiles and tests everywhere.
//!
//! ## Layers
//! - [`buffers`]: byte buffers JS fills (`sdftrack_alloc` / `sdftrack_free`), found again by
//!   address, so no `unsafe` is needed to read them.
//! - [`model`]: the embedded default model (`core/models/default.sdfm`), its int8 form
//!   quantised in the module ([`model::quantize`]), or a blob the user loads.
//! - [`session`]: an MCAP tracklet read by the host library's one log reader
//!   (`sdftrack_log::read_tracklet`, zstd and lz4 chunks in pure Rust), tracked frame by
//!   frame exactly as the native pipeline does, with the core's live metrics.
//! - [`shape`]: surface points of the current shape code, for drawing.
//! - [`exports`]: the tracking exports the page (`wasm/www/`) and `tests/web/` call.
//! - [`golden`]: the golden-vector cases of the cross-target check (`cargo xtask cross`),
//!   run by `tests/node/golden.mjs`.
//!
//! Every export takes and returns plain integers; results that are arrays stay in a buffer
//! inside the module, and the caller reads them through a pointer and a length into linear
//! memory (valid until the next call that writes that buffer). Failing calls return a
//! negative number and leave a message at `sdftrack_error_ptr` / `sdftrack_error_len`.

pub mod buffers;
pub mod exports;
pub mod golden;
/// The integer kernels' self-check, in test builds only (`--features kernel-check`).
#[cfg(feature = "kernel-check")]
pub mod kernel_check;
pub mod model;
pub mod session;
pub mod shape;
