//! Golden vectors: one seeded case that every target computes for the cross-target check.
//!
//! A random model of the default dims (seed [`MODEL_SEED`]), [`CODES`] seeded codes and
//! [`POINTS_PER_CODE`] seeded points per code. For each point the output is the SDF value,
//! df/dp (3) and df/dz (L), emitted as f32 bit patterns through a callback so the caller
//! decides where they go (a buffer, a semihosting stream, a hash).
//!
//! The int8 case ([`run_int8`]) runs the quantised decoder on the same codes and points. Its
//! model is quantised from the golden f32 model by the core's own routine
//! ([`crate::model::quant::QMlp::quantize_into`], int16 activations) with ranges calibrated
//! on seeded inputs ([`CALIBRATION`]), so every target builds the same int8 model from the seeds alone ([`golden_qmodel`]) and any difference
//! in the outputs is a difference in the quantisation or the integer kernels.

use crate::model::quant::{QScratch, SeededCalibration};
use crate::model::{DefaultMlp, DefaultQMlp, Scratch, SdfDecoder, SdfGrad, DEFAULT_LATENT};
use crate::rng::SplitMix64;

/// Seed of the golden model's weights.
pub const MODEL_SEED: u64 = 0x5D_F7_2A_C0;
/// Seed of the golden points and codes.
pub const INPUT_SEED: u64 = 0x1234_5678;
/// Codes in the case.
pub const CODES: usize = 20;
/// Points per code.
pub const POINTS_PER_CODE: usize = 50;
/// Values emitted per point: f, df/dp, df/dz.
pub const VALUES_PER_POINT: usize = 1 + 3 + DEFAULT_LATENT;
/// Values emitted in all.
pub const TOTAL_VALUES: usize = CODES * POINTS_PER_CODE * VALUES_PER_POINT;

/// Fills `mlp` with the golden model.
pub fn golden_model(mlp: &mut DefaultMlp) {
    mlp.fill_random(MODEL_SEED);
}

/// Runs the golden inputs through any decoder: [`CODES`] seeded codes, [`POINTS_PER_CODE`]
/// seeded points each, and hands every output value's bits to `emit`, in order: per code, per
/// point, `[f, dp.., dz..]`. (A device runs its own kernels through this: the Cortex-M4F
/// image's int8 decoder on its DSP instructions.)
pub fn run_case<D: SdfDecoder<DEFAULT_LATENT>>(
    model: &D,
    scratch: &mut D::Scratch,
    mut emit: impl FnMut(u32),
) {
    let mut rng = SplitMix64::new(INPUT_SEED);
    for _ in 0..CODES {
        let mut z = [0.0f32; DEFAULT_LATENT];
        z.iter_mut().for_each(|v| *v = 0.3 * rng.normal());
        let code = model.prepare(&z);
        let mut points = [[0.0f32; 3]; POINTS_PER_CODE];
        for p in points.iter_mut() {
            p.iter_mut().for_each(|v| *v = rng.uniform(-0.6, 0.6));
        }
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }; POINTS_PER_CODE];
        let mut dz = [[0.0f32; DEFAULT_LATENT]; POINTS_PER_CODE];
        model.eval_grad(&code, &points, &mut out, Some(&mut dz), scratch);
        for (o, d) in out.iter().zip(dz.iter()) {
            emit(o.sdf.to_bits());
            o.dp.iter().for_each(|v| emit(v.to_bits()));
            d.iter().for_each(|v| emit(v.to_bits()));
        }
    }
}

/// Runs the f32 golden case on `mlp` (which must hold [`golden_model`]): [`TOTAL_VALUES`]
/// values, `[f, dp.., dz..]` per point.
pub fn run_f32(mlp: &DefaultMlp, scratch: &mut Scratch<128>, emit: impl FnMut(u32)) {
    run_case(mlp, scratch, emit);
}

/// The int8 golden model's calibration set.
pub const CALIBRATION: SeededCalibration = SeededCalibration {
    seed: 0x0C41_1B8A,
    codes: 8,
    points: 64,
    code_sigma: 0.3,
    extent: 0.6,
    headroom: 4.0,
};

/// Quantises the golden f32 model `mlp` (which must hold [`golden_model`]) into `q`.
pub fn golden_qmodel(mlp: &DefaultMlp, q: &mut DefaultQMlp) {
    CALIBRATION.quantize(mlp, q);
}

/// Runs the int8 golden case on `q` (which must hold [`golden_qmodel`]): the same codes and
/// points as [`run_f32`], the same output layout (`[f, dp.., dz..]` per point, df/dz by
/// the default path), [`TOTAL_VALUES`] values in all.
pub fn run_int8(q: &DefaultQMlp, scratch: &mut QScratch<128>, emit: impl FnMut(u32)) {
    run_case(q, scratch, emit);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::boxed::Box;
    use std::vec::Vec;

    #[test]
    fn int8_case_follows_the_f32_case_and_is_reproducible() {
        let mut m = Box::new(DefaultMlp::zeroed());
        golden_model(&mut m);
        let mut q = Box::new(DefaultQMlp::zeroed());
        golden_qmodel(&m, &mut q);
        let mut q2 = Box::new(DefaultQMlp::zeroed());
        golden_qmodel(&m, &mut q2);
        let mut fs = Box::new(Scratch::new());
        let mut qs = Box::new(QScratch::new());
        let mut f = Vec::new();
        run_f32(&m, &mut fs, |b| f.push(f32::from_bits(b)));
        let mut a = Vec::new();
        run_int8(&q, &mut qs, |b| a.push(b));
        let mut b = Vec::new();
        run_int8(&q2, &mut qs, |v| b.push(v));
        assert_eq!(a.len(), TOTAL_VALUES);
        assert_eq!(a, b);
        // Same inputs: the SDF values agree to quantisation error.
        let (mut max_err, mut max_f) = (0.0f32, 0.0f32);
        for (x, y) in f.chunks(VALUES_PER_POINT).zip(a.chunks(VALUES_PER_POINT)) {
            max_err = max_err.max((x[0] - f32::from_bits(y[0])).abs());
            max_f = max_f.max(x[0].abs());
        }
        assert!(
            max_f > 0.1 && max_err < 0.03 * max_f,
            "{max_err} of {max_f}"
        );
    }
}
