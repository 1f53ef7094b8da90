//! # sdftrack-core
//!
//! Track one object through LiDAR scans while reconstructing its 3D shape, as in "Online
//! Adaptation for Implicit Object Tracking and Shape Reconstruction in the Wild" (RA-L 2022):
//! a DeepSDF decoder `f(point, code)` gives a signed distance; each frame's pose pushes the
//! object's points onto the zero level set, and the shape code is then adapted to every point
//! tracked so far.
//!
//! This crate is the whole algorithm, and nothing else: no files, clocks, threads or
//! allocator. It is `#![no_std]`, allocates nothing, and has no panic path reachable from its
//! public API (clippy denies `unwrap`, `expect`, `panic!` and indexing here, and a
//! thumbv7em binary linked with `panic-never` proves it). Shells (the CLI, the wasm page, the
//! firmware) decode logs and hand points in.
//!
//! ## Layers
//! - [`rng`], [`crc32`]: platform-independent building blocks.
//! - [`geometry`]: poses, boxes, the world / object / model frames.
//! - [`model`]: the decoder (f32 reference form) with hand-written gradients, and the blob.
//! - [`metrics`]: 3D IoU, Success / Precision, Accuracy / Robustness, streaming and
//!   allocation-free (usable live in the browser).
//! - [`golden`]: the seeded golden-vector cases every target runs in the cross-target check.
//!
//! ## Determinism
//! The same inputs give the same bits on x86_64, wasm32 and a Cortex-M4F: maths through
//! `libm`, no fused multiply-add, every sum in a fixed order (see [`model`]'s layout notes).
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]
// Tests may index and unwrap: a failing assertion is the point there.
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing,
        clippy::panic
    )
)]

pub mod crc32;
pub mod geometry;
pub mod golden;
pub mod metrics;
pub mod model;
pub mod rng;

#[cfg(test)]
extern crate std;
pub mod neighbors;
pub mod optim;
pub mod track;
