//! Golden vectors: one seeded case that every target computes for the cross-target check.
//!
//! A random model of the default dims (seed [`MODEL_SEED`]), [`CODES`] seeded codes and
//! [`POINTS_PER_CODE`] seeded points per code. For each point the output is the SDF value,
//! df/dp (3) and df/dz (L), emitted as f32 bit patterns through a callback so the caller
//! decides where they go (a buffer, a semihosting stream, a hash).

use crate::model::{CodeBias, DefaultMlp, Scratch, SdfGrad, DEFAULT_LATENT};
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

/// Runs the f32 golden case on `mlp` (which must hold [`golden_model`]) and hands every
/// output value's bits to `emit`, in order: per code, per point, `[f, dp.., dz..]`.
pub fn run_f32(mlp: &DefaultMlp, scratch: &mut Scratch<128>, mut emit: impl FnMut(u32)) {
    let mut rng = SplitMix64::new(INPUT_SEED);
    for _ in 0..CODES {
        let mut z = [0.0f32; DEFAULT_LATENT];
        z.iter_mut().for_each(|v| *v = 0.3 * rng.normal());
        let cb: CodeBias<128> = mlp.code_bias(&z);
        let mut points = [[0.0f32; 3]; POINTS_PER_CODE];
        for p in points.iter_mut() {
            p.iter_mut().for_each(|v| *v = rng.uniform(-0.6, 0.6));
        }
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }; POINTS_PER_CODE];
        let mut dz = [[0.0f32; DEFAULT_LATENT]; POINTS_PER_CODE];
        mlp.backward(&cb, &points, &mut out, Some(&mut dz), scratch);
        for (o, d) in out.iter().zip(dz.iter()) {
            emit(o.sdf.to_bits());
            o.dp.iter().for_each(|v| emit(v.to_bits()));
            d.iter().for_each(|v| emit(v.to_bits()));
        }
    }
}
