//! The golden cases, by name, with their native (in-process) implementations: the browser
//! build's own case functions ([`sdftrack_wasm::golden`]), compiled for the host.

use sdftrack_wasm::golden::{f32_case, int8_case};

/// A golden case every target runs.
#[derive(Debug)]
pub struct GoldenCase {
    /// Name used by the wasm exports and the firmware's output markers.
    pub name: &'static str,
    /// Computes the case on the host: every output value as u32 bits, in order.
    pub native: fn() -> Vec<u32>,
}

/// Every golden case, in the order the targets emit them.
pub const CASES: &[GoldenCase] = &[
    GoldenCase {
        name: "f32",
        native: f32_case,
    },
    GoldenCase {
        name: "int8",
        native: int8_case,
    },
];
