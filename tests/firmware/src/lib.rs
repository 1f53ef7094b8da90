//! Cortex-M4F images for sdftrack's cross-target check (QEMU `mps2-an386`).
//!
//! - `golden` runs every golden case of [`cases::CASES`] and streams the output values over
//!   semihosting as 8-hex-digit lines between `case NAME` and `end NAME COUNT` markers, then
//!   exits through semihosting (status 0 on success). `cargo xtask cross` compares the values
//!   bit for bit with the native and wasm32 runs.
//! - `panic_check` links the public decoder API with `panic-never`: a panic path left
//!   anywhere in those functions makes the link fail.
//!
//! The 233 KB model lives in a `static` ([`model_cell::MODEL`]), zero-initialised so it
//! costs RAM (`.bss`) but no flash, and is reached without `static mut`.
#![no_std]

pub mod cases;
pub mod hex_stream;
pub mod model_cell;
