//! The golden cases the firmware runs, in the order `cargo xtask cross` expects them.
//!
//! Each case hands its output values, as u32 bit patterns, to an emitter; adding a case means
//! adding an entry here, one in the wasm exports and one in the xtask's list.

use crate::model_cell::with_model;
use sdftrack_core::golden;

/// Why a case could not run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaseError {
    /// The static model or scratch was already in use.
    ModelBusy,
}

/// A named golden case: runs and emits every output value.
pub type CaseFn = fn(&mut dyn FnMut(u32)) -> Result<(), CaseError>;

/// Every golden case, by name.
pub const CASES: &[(&str, CaseFn)] = &[("f32", f32_case)];

/// The f32 decoder: values, df/dp and df/dz of the seeded golden model.
fn f32_case(emit: &mut dyn FnMut(u32)) -> Result<(), CaseError> {
    with_model(|mlp, scratch| {
        golden::golden_model(mlp);
        golden::run_f32(mlp, scratch, emit);
    })
    .ok_or(CaseError::ModelBusy)
}
