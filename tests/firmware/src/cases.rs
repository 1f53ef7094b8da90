//! The golden cases the firmware runs, in the order `cargo xtask cross` expects them.
//!
//! Each case hands its output values, as u32 bit patterns, to an emitter; adding a case means
//! adding an entry here, one in the wasm exports and one in the xtask's list.

use crate::dsp::Dsp;
use crate::model_cell::{with_model, with_qmodel};
use sdftrack_core::golden;

/// Why a case could not run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaseError {
    /// The static model or scratch was already in use.
    ModelBusy,
}

/// A named golden case: runs and emits every output value.
pub type CaseFn = fn(&mut dyn FnMut(u32)) -> Result<(), CaseError>;

/// A case and its name.
pub type Case = (&'static str, CaseFn);

/// The f32 decoder case.
pub const F32: Case = ("f32", f32_case);
/// The int8 decoder case.
pub const INT8: Case = ("int8", int8_case);

/// Every golden case, by name. Each golden image runs one of them (`golden_f32`,
/// `golden_int8`), so its footprint is that case's alone.
pub const CASES: &[Case] = &[F32, INT8];

/// The f32 decoder: values, df/dp and df/dz of the seeded golden model.
fn f32_case(emit: &mut dyn FnMut(u32)) -> Result<(), CaseError> {
    with_model(|mlp, scratch| {
        golden::golden_model(mlp);
        golden::run_f32(mlp, scratch, emit);
    })
    .ok_or(CaseError::ModelBusy)
}

/// The int8 decoder: the golden f32 model quantised on the device by the core's routine
/// ([`golden::golden_qmodel`]), then the same outputs as the f32 case, through the DSP
/// kernels the tracker image runs ([`Dsp`]).
fn int8_case(emit: &mut dyn FnMut(u32)) -> Result<(), CaseError> {
    with_model(|mlp, _| {
        golden::golden_model(mlp);
        with_qmodel(|q, scratch| {
            golden::golden_qmodel(mlp, q);
            golden::run_case(&Dsp(q), scratch, emit);
        })
    })
    .flatten()
    .ok_or(CaseError::ModelBusy)
}
