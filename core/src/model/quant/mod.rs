//! The quantised decoder: int8 weights, int16 activations, integer forward and backward.
//!
//! # Number formats
//! - Weights: int8, symmetric, per output channel: `s_j = max_i |w_ij| / 127`,
//!   `q_ij = round(w_ij / s_j)`. A scale is floored where needed so the channel's bias fits
//!   its int32 range (see below); that only happens for near-zero columns.
//! - Activations: the hidden pre-activations `a_l` are held as int16 (`|q| <= 32767`,
//!   [`ActBits::Int16`], the default) or int8 values ([`ActBits::Int8`], `|q| <= 127`, run
//!   through the same kernels) at one scale per layer, `s_a = max(relu(a_l)) / qmax` over the
//!   calibration points: only the positive side matters after the ReLU, the negative side
//!   saturates but keeps its sign (the ReLU mask of the backward pass).
//! - Point: `q = round(p / s_p)`, `s_p = max(max |p|, 1) / qmax` ([`INPUT_RANGE_MIN`]);
//!   coordinates beyond `qmax * s_p` saturate, NaN quantises to 0.
//! - Biases: int32 at the accumulator scale `s_in * s_j`. Layer 1's bias is per code:
//!   `W1z z + b1` in f32 on the dequantised int8 code weights (`q * s1z_j`, `k` ascending),
//!   once per code in [`QMlp::code_bias`], then rounded to `s_p * s1p_j`. Keeping `W1z` as
//!   int8 makes the blob 24 KB smaller than keeping it f32, and the per-code cost is the same.
//!   The layer-1 point-weight scales leave room for code biases 16x the largest seen in
//!   calibration before the int32 bias saturates at `+-2^30`.
//! - Requantisation between layers (gemmlowp / TFLite Micro): per channel a real
//!   `m_j = s_in * s_j / s_out < 1` held as `(multiplier, shift)`;
//!   `y = clamp(RoundingDivideByPOT(SaturatingRoundingDoublingHighMul(acc, multiplier),
//!   shift), -qmax, qmax)` ([`fixed`]). Scales are chosen so every `m < 1`: an output
//!   scale is at least twice the largest scale feeding it.
//! - Output: `f = (b5 + sum_i relu(y4_i) w5_i) * s_a4 * s5`, dequantised to f32.
//!
//! # Accumulators cannot overflow
//! Every accumulator is `acc = bias + sum_{i < fan_in} x_i w_i` with `|x_i| <= 32767` (inputs
//! are clamped to `qmax <= 32767`), `|w_i| <= 127` (weights are clamped to `+-127`) and
//! `|bias| <= BIAS_MAX = 2^30` (biases are clamped at quantisation and checked when a blob is
//! loaded). Each partial sum is bounded by the same sum of absolute values, so for all of
//! them `|acc| <= fan_in * 127 * 32767 + 2^30`. The fan-ins are 3 (layer 1), `H` (layers 2
//! to 5 and the backward products into `H` units) and `H` (the backward products into the 3
//! point axes and the `L` code entries, which sum over `H` units). At `H = 128`:
//! `128 * 127 * 32767 + 2^30 = 532_660_352 + 1_073_741_824 = 1_606_402_176 < 2^31 - 1 =
//! 2_147_483_647`. The backward products have no bias, so `|acc| <= 532_660_352` there. In
//! general the bound holds for fan-in up to [`MAX_FAN_IN`] = 258 (`258 * 127 * 32767 + 2^30
//! = 2_147_359_306`), which a compile-time assertion checks for `H`. The kernels still use
//! wrapping adds, so a bound violated through some other path could not panic.
//!
//! # Backward pass
//! With `G_l = df/da_l` and the forward weights `W_l[i][j] = q_l[i][j] * s_l[j]`, the
//! backward product `sum_j W_l[i][j] G_l[j] = sum_j q_l[i][j] (s_l[j] G_l[j])`: the
//! per-channel weight scale is folded into the gradient the kernel holds,
//! `g_l[j] ~= G_l[j] s_l[j] / sigma_l`, so the int8 weights are used transposed as they are.
//! The accumulator `sum_j q_l[i][j] g_l[j]` is at scale `sigma_l`; masked by the forward
//! ReLU (`y_{l-1}[i] > 0`) and requantised with `m_i = sigma_l s_{l-1}[i] / sigma_{l-1}` it
//! is the next `g_{l-1}`. The top `g_4[j] = w5_j s_4[j] / sigma_4` is a stored constant
//! (masked per point). `df/dp_d = sigma_1 * sum_j q1p[d][j] g_1[j]`. The gradient scales
//! `sigma_l` come from calibration as the activation scales do ([`Ranges::grad`]).
//! df/dz is computed one of two ways ([`DzPath`]); see below for the choice.
//!
//! # Choices and the measurements behind them
//! Measured by `cargo run --release -p sdftrack --example quantize_report random` when it
//! still ran on the golden random He-init model (64 / 128; no trained model existed yet; it
//! now takes the shipped one), calibrated on 2048 points in `[-0.5, 0.5]^3` plus 1024 with `|f| < 0.05`, the mean
//! code and 7 random codes; held out: 2000 cube points and 1000 points with `|f| < 0.02`,
//! 5 other codes. Mean `|dp|` of the f32 model 0.218, mean `|dz|` entry 0.127.
//!
//! | config                       | max / mean abs df (cube) | mean abs d(dp) | mean abs d(dz) |
//! |------------------------------|--------------------------|----------------|----------------|
//! | int16 act, max, headroom 1   | 0.0405 / 0.00284         | 0.0208         | 0.0119         |
//! | int16 act, max, headroom 4   | 0.0060 / 0.00139         | 0.0207         | 0.0118         |
//! | int8 act, max, headroom 1    | 0.0463 / 0.00642         | 0.0593         | 0.0337         |
//! | int8 act, p99.9, headroom 1  | 0.0508 / 0.00679         | 0.0589         | 0.0333         |
//! | int8 act, max, headroom 2    | 0.0521 / 0.01082         | 0.0859         | 0.0487         |
//!
//! On the shipped trained model (`core/models/default.sdfm`, 256 training shapes;
//! `quantize_report trained`: calibrated on 4 training vehicles' DeepSDF samples with
//! their fitted codes and the mean code, or by the standard recipe of `sdftrack quantize`;
//! measured on 5 held-out vehicles with their own fitted codes; mean `|dp|` 0.81, mean `|dz|`
//! entry 0.044):
//!
//! | config                          | surface: max / mean abs df | samples: max / mean abs df | mean abs d(dp) | mean abs d(dz) |
//! |---------------------------------|----------------------------|----------------------------|----------------|----------------|
//! | int16 act, max, headroom 1      | 0.0065 / 0.00178           | 0.0104 / 0.00197           | 0.062          | 0.0084         |
//! | int16 act, max, headroom 4      | 0.0064 / 0.00178           | 0.0104 / 0.00197           | 0.062          | 0.0083         |
//! | int8 act, max, headroom 1       | 0.0161 / 0.00331           | 0.0174 / 0.00339           | 0.162          | 0.0225         |
//! | int8 act, p99.9, headroom 1     | 0.0130 / 0.00307           | 0.0226 / 0.00318           | 0.152          | 0.0208         |
//! | int16, headroom 4, GPTQ         | 0.0016 / 0.00036           | 0.0026 / 0.00039           | 0.033          | 0.0051         |
//! | standard recipe, nearest        | 0.0065 / 0.00178           | 0.0105 / 0.00197           | 0.062          | 0.0084         |
//! | standard recipe (GPTQ, shipped) | 0.0018 / 0.00042           | 0.0035 / 0.00045           | 0.036          | 0.0053         |
//!
//! Weight rounding: round to nearest, or GPTQ (the host's `sdftrack::quantize::gptq`, through
//! [`Rounding`]): each weight's rounding error is moved onto the weights not yet rounded, to
//! keep the layer's outputs on calibration inputs. At the same scales and ranges it cuts the
//! SDF error 4x and the gradient error 1.7x; the shipped int8 model uses it.
//!
//! For scale: the f32 model's own mean |f| at held-out surface points with a fitted code is
//! 0.0019 (core/models/README.md): round to nearest adds about 95% of that, GPTQ about 22%.
//!
//! - int16 activations, not int8: 2-5x lower SDF error and 3x lower gradient error; the
//!   kernels are the same (`i16` inputs, `i8` weights, `i32` sums), so the cost is only
//!   activation memory.
//! - 4x headroom over the calibrated ranges (int16): on the random model, at 1x, codes and
//!   points beyond the calibration set saturate (max error 0.040); at 4x that is gone (0.006)
//!   for 2 of 15 bits. On the trained model with realistic codes it changes nothing.
//!   With int8 activations headroom costs resolution faster than it saves saturation.
//! - The remaining error is the int8 weights' (the int16 rows barely move with headroom),
//!   which is what GPTQ rounding attacks;
//!   the gradient's mean error is dominated by the few points where a ReLU switches
//!   between the two models (its maximum is large there in any format).
//! - df/dz: both paths give the same error (0.0118 vs 0.0118 mean) and the same speed
//!   (f + dp + dz: 13.77 us/point f32 path vs 13.86 integer, SSE2 build; 5.95 vs 6.09
//!   native). The default is the f32 path on the dequantised `W1z`
//!   ([`DzPath::Dequantised`]) because it needs no calibrated `df/dz` range, so it cannot
//!   saturate for codes beyond calibration. The integer path stays (and is tested).
//! - Size: 68,172 bytes int8 blob vs 233,752 f32 (3.43x smaller).
//! - Speed: `cargo bench -p sdftrack-tests --bench decoder` measures both decoders on the
//!   baseline and the AVX2 kernels beside an SGEMM reference (figures and the machine in
//!   `docs/performance.md`). On SSE2 the forward's axpy form (input-major
//!   weights, `i32` products) stays scalar: SSE2 has no 32-bit vector multiply and LLVM
//!   does not vectorise it; the backward's dot form vectorises (`pmaddwd`) thanks to the 16
//!   lane accumulators. A second, output-major copy of the hidden weights would give the
//!   forward the dot form too (+48 KB of RAM); not done, memory being the point of int8 on
//!   the microcontroller. The Cortex-M4F speed is not measured here.

mod blob;
mod calibrate;
pub mod fixed;
mod kernels;
mod qmlp;

pub use blob::FORMAT_INT8;
pub use calibrate::{
    ActBits, Nearest, Ranges, Rounding, SeededCalibration, WeightLayer, WeightScales,
    INPUT_RANGE_MIN,
};
pub use kernels::{Dot, DzProduct, IntKernels, Matvec, Portable, Requantise, Rows};
pub use qmlp::{DzPath, QCodeBias, QMlp, QScratch, BIAS_MAX, DEFAULT_DZ_PATH, MAX_FAN_IN};

#[cfg(test)]
mod reference;
#[cfg(test)]
mod tests;
