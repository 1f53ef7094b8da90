//! sdftrack in the browser: raw `extern "C"` exports over `sdftrack-core`.
//!
//! The crate uses `std` on every target (wasm32-unknown-unknown included) for its allocator
//! and a `Mutex` around the exported buffers; panics abort, which traps in wasm. On the host
//! it builds as a plain rlib so the workspace compiles and tests everywhere.
//!
//! ## Exports
//! - [`golden`]: the golden-vector cases of the cross-target check (`cargo xtask cross`),
//!   run by `tests/node/golden.mjs`.
//!
//! Every export takes and returns plain integers; results that are arrays stay in a buffer
//! inside the module, and the caller reads them through a pointer and a length into linear
//! memory (valid until the next call that writes that buffer).

pub mod golden;
