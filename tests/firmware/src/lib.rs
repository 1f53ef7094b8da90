//! Cortex-M4F images for sdftrack's cross-target check (QEMU `mps2-an386`).
//!
//! - `golden_f32` and `golden_int8` each run one golden case of [`cases::CASES`] (so each
//!   image's footprint is that case's) and stream the output values over semihosting as
//!   8-hex-digit lines between `case NAME` and `end NAME COUNT` markers, then exit through
//!   semihosting (status 0 on success). `cargo xtask cross` compares the values bit for bit
//!   with the native and wasm32 runs.
//! - `track_f32` and `track_int8` run the tracker ([`track_run`]) on a short simulated
//!   tracklet embedded at build time ([`data`], [`tracklet`]) with the f32 model in flash or
//!   the int8 model loaded from its blob, print every frame's pose bits for the host to
//!   compare, and measure their stack (painted, [`measure`]) and instructions per frame
//!   (QEMU `-icount`).
//! - Built with the `profile` feature, the tracker images also sample the addresses the
//!   tracker executes ([`profile`]) for `cargo xtask m4-cycles`.
//! - `panic_check` links the public decoder API and `Tracker::new`/`init`/`step` (f32 and
//!   int8 decoders) with `panic-never`: a panic path left anywhere in those functions makes
//!   the link fail.
//!
//! The golden images' models live in `static`s ([`model_cell`]), zero-initialised so they
//! cost RAM (`.bss`) but no flash, and are reached without `static mut`.
#![no_std]

pub mod cases;
pub mod data;
pub mod dsp;
pub mod exit;
pub mod golden_run;
pub mod hex_stream;
pub mod measure;
pub mod model_cell;
#[cfg(feature = "profile")]
pub mod profile;
pub mod take_once;
pub mod track_run;
pub mod tracklet;
