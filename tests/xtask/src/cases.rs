//! The golden cases, by name, with their native (in-process) implementations.

use sdftrack_core::golden;
use sdftrack_core::model::quant::QScratch;
use sdftrack_core::model::{DefaultMlp, DefaultQMlp, Scratch};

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
        native: f32_native,
    },
    GoldenCase {
        name: "int8",
        native: int8_native,
    },
];

fn f32_native() -> Vec<u32> {
    // 233 KB model: on the heap, not the main thread's stack.
    let mut mlp = Box::new(DefaultMlp::zeroed());
    golden::golden_model(&mut mlp);
    let mut scratch = Box::new(Scratch::new());
    let mut out = Vec::with_capacity(golden::TOTAL_VALUES);
    golden::run_f32(&mlp, &mut scratch, |v| out.push(v));
    out
}

fn int8_native() -> Vec<u32> {
    let mut mlp = Box::new(DefaultMlp::zeroed());
    golden::golden_model(&mut mlp);
    let mut q = Box::new(DefaultQMlp::zeroed());
    golden::golden_qmodel(&mlp, &mut q);
    let mut scratch = Box::new(QScratch::new());
    let mut out = Vec::with_capacity(golden::TOTAL_VALUES);
    golden::run_int8(&q, &mut scratch, |v| out.push(v));
    out
}
