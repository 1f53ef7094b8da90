//! Post-training quantisation: an f32 decoder to the int8 [`QMlp`] of the core.
//!
//! The activation and gradient ranges come from calibration: the f32 model is run (forward
//! and backward) on the calibration points with each calibration code (the mean code and
//! some random ones, [`calibration_codes`]); per layer the largest value over all points,
//! or a high percentile of the per-point maxima, times a headroom factor, sets the scale.
//! The quantisation itself is the core's ([`QMlp::quantize_into_with`]), so the host and
//! the targets build the same model from the same ranges; the host chooses the rounding of
//! the int8 weights (round to nearest, or error-compensating [`gptq`]).

use rayon::prelude::*;
use sdftrack_core::model::quant::{ActBits, QMlp, Ranges, WeightScales};
use sdftrack_core::model::Mlp;
use sdftrack_core::rng::SplitMix64;
use std::fmt;

/// How the int8 weights are rounded at their scales.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightRounding {
    /// Each weight to its nearest step.
    Nearest,
    /// Error-compensating ([`gptq`]), on layer inputs from the calibration codes at the
    /// first [`GPTQ_CUBE_POINTS`] calibration points and [`GPTQ_SURFACE_POINTS`] points near
    /// each code's surface.
    Gptq,
}

/// Calibration points per code that enter the GPTQ Hessians.
pub const GPTQ_CUBE_POINTS: usize = 2048;
/// Points near each calibration code's zero level set that enter the GPTQ Hessians (the
/// tracker evaluates the decoder mostly there).
pub const GPTQ_SURFACE_POINTS: usize = 2048;
/// Jitter of those points around the level set (model units, per axis).
pub const GPTQ_SURFACE_NOISE: f32 = 0.01;

/// How to calibrate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuantizeOptions {
    /// How weights are rounded.
    pub rounding: WeightRounding,
    /// Activation width.
    pub bits: ActBits,
    /// Factor on the calibrated activation and gradient ranges (room for unseen inputs).
    pub headroom: f32,
    /// Which per-point maximum sets a range: 1.0 = the largest, 0.999 = the 99.9th
    /// percentile (outliers then saturate).
    pub percentile: f32,
}

impl Default for QuantizeOptions {
    /// GPTQ rounding, int16 activations, the largest value, 4x headroom (chosen by
    /// measurement: `cargo run --release -p sdftrack --example quantize_report`).
    fn default() -> Self {
        Self {
            rounding: WeightRounding::Gptq,
            bits: ActBits::Int16,
            headroom: 4.0,
            percentile: 1.0,
        }
    }
}

/// Why quantisation was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum QuantizeError {
    /// No calibration points or no codes.
    Empty {
        /// Which input was empty ("points" or "codes").
        what: &'static str,
    },
    /// A calibration point or code has a NaN or infinite coordinate.
    NonFinite {
        /// Which input ("point" or "code").
        what: &'static str,
        /// Its index.
        index: usize,
    },
    /// An option outside its range.
    BadOption {
        /// The option's name.
        name: &'static str,
        /// Its value.
        value: f32,
    },
}

impl fmt::Display for QuantizeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty { what } => write!(f, "quantisation needs calibration {what}, got none"),
            Self::NonFinite { what, index } => {
                write!(f, "calibration {what} {index} has a non-finite coordinate")
            }
            Self::BadOption { name, value } => {
                write!(f, "quantisation option {name} = {value} is out of range")
            }
        }
    }
}

impl std::error::Error for QuantizeError {}

/// The mean code and `random` codes around it (`mean + sigma * N(0, 1)` per entry, seeded).
pub fn calibration_codes<const L: usize, const H: usize>(
    mlp: &Mlp<L, H>,
    random: usize,
    sigma: f32,
    seed: u64,
) -> Vec<[f32; L]> {
    let mut rng = SplitMix64::new(seed);
    let mut out = vec![mlp.mean_code];
    for _ in 0..random {
        let mut z = mlp.mean_code;
        z.iter_mut().for_each(|v| *v += sigma * rng.normal());
        out.push(z);
    }
    out
}

/// `n` seeded points uniform in `[-half, half]^3`.
pub fn cube_points(n: usize, half: f32, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| [0; 3].map(|_| rng.uniform(-half, half)))
        .collect()
}

/// The value at `percentile` (in `(0, 1]`) of `v` (sorted in place), by rank.
fn percentile_of(v: &mut [f32], percentile: f32) -> f32 {
    v.sort_by(f32::total_cmp);
    let n = v.len();
    let rank = ((percentile * n as f32).ceil() as usize).clamp(1, n.max(1));
    v.get(rank - 1).copied().unwrap_or(0.0)
}

/// The calibrated ranges (before headroom): every point with every code.
pub fn calibrate<const L: usize, const H: usize>(
    mlp: &Mlp<L, H>,
    points: &[[f32; 3]],
    codes: &[[f32; L]],
    percentile: f32,
) -> Result<Ranges, QuantizeError> {
    if points.is_empty() {
        return Err(QuantizeError::Empty { what: "points" });
    }
    if codes.is_empty() {
        return Err(QuantizeError::Empty { what: "codes" });
    }
    if !(percentile > 0.0 && percentile <= 1.0) {
        return Err(QuantizeError::BadOption {
            name: "percentile",
            value: percentile,
        });
    }
    if let Some(index) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(QuantizeError::NonFinite {
            what: "point",
            index,
        });
    }
    if let Some(index) = codes.iter().position(|z| !z.iter().all(|v| v.is_finite())) {
        return Err(QuantizeError::NonFinite {
            what: "code",
            index,
        });
    }
    let scales = WeightScales::of(mlp);
    let per_point: Vec<Ranges> = codes
        .iter()
        .flat_map(|z| {
            let cb = mlp.code_bias(z);
            points
                .par_iter()
                .map(|p| Ranges::of_point(mlp, &scales, &cb, p))
                .collect::<Vec<_>>()
        })
        .collect();
    if percentile >= 1.0 {
        return Ok(per_point.iter().fold(Ranges::default(), |a, &r| a.max(r)));
    }
    let col = |f: &dyn Fn(&Ranges) -> f32| {
        let mut v: Vec<f32> = per_point.iter().map(f).collect();
        percentile_of(&mut v, percentile)
    };
    // Inputs and code biases are not clipped: the largest one always sets their range.
    let all = per_point.iter().fold(Ranges::default(), |a, &r| a.max(r));
    Ok(Ranges {
        input: all.input,
        code_bias: all.code_bias,
        act: [0, 1, 2, 3].map(|l| col(&|r: &Ranges| r.act[l])),
        grad: [0, 1, 2, 3].map(|l| col(&|r: &Ranges| r.grad[l])),
        grad_z: col(&|r: &Ranges| r.grad_z),
    })
}

/// Quantises `mlp` with ranges calibrated on `points` x `codes`.
pub fn quantize<const L: usize, const H: usize>(
    mlp: &Mlp<L, H>,
    points: &[[f32; 3]],
    codes: &[[f32; L]],
    options: &QuantizeOptions,
) -> Result<Box<QMlp<L, H>>, QuantizeError> {
    if !(options.headroom >= 1.0 && options.headroom.is_finite()) {
        return Err(QuantizeError::BadOption {
            name: "headroom",
            value: options.headroom,
        });
    }
    let ranges = calibrate(mlp, points, codes, options.percentile)?.with_headroom(options.headroom);
    let mut q = Box::new(QMlp::zeroed());
    match options.rounding {
        WeightRounding::Nearest => q.quantize_into(mlp, &ranges, options.bits),
        WeightRounding::Gptq => {
            let cube = points.get(..GPTQ_CUBE_POINTS).unwrap_or(points);
            let samples: Vec<([f32; L], Vec<[f32; 3]>)> = codes
                .iter()
                .enumerate()
                .map(|(k, z)| {
                    let mut pts = cube.to_vec();
                    pts.extend(gptq::near_surface_points(
                        mlp,
                        z,
                        GPTQ_SURFACE_POINTS,
                        0.55,
                        GPTQ_SURFACE_NOISE,
                        0x6_7000 + k as u64,
                    ));
                    (*z, pts)
                })
                .collect();
            let hessians = gptq::LayerHessians::of(mlp, &samples);
            q.quantize_into_with(mlp, &ranges, options.bits, &mut gptq::Gptq::new(&hessians));
        }
    }
    Ok(q)
}

/// Calibration points of the standard recipe (seed 1)...
pub const STANDARD_POINTS: usize = 8192;
/// ...uniform in `[-STANDARD_POINT_HALF, STANDARD_POINT_HALF]^3` (the model cube and a margin).
pub const STANDARD_POINT_HALF: f32 = 0.55;
/// Random calibration codes besides the mean code (seed 2)...
pub const STANDARD_CODES: usize = 16;
/// ...at this spread around it.
pub const STANDARD_CODE_SIGMA: f32 = 0.1;

/// The int8 model of `mlp` by the standard recipe (what `sdftrack quantize` writes and the
/// shipped int8 model was made with): ranges over [`STANDARD_POINTS`] points with the mean
/// code and [`STANDARD_CODES`] codes around it, [`QuantizeOptions::default`].
pub fn quantize_standard<const L: usize, const H: usize>(
    mlp: &Mlp<L, H>,
) -> Result<Box<QMlp<L, H>>, QuantizeError> {
    quantize_standard_with(mlp, &QuantizeOptions::default())
}

/// The standard recipe's calibration inputs with other options (e.g. another rounding).
pub fn quantize_standard_with<const L: usize, const H: usize>(
    mlp: &Mlp<L, H>,
    options: &QuantizeOptions,
) -> Result<Box<QMlp<L, H>>, QuantizeError> {
    quantize(
        mlp,
        &cube_points(STANDARD_POINTS, STANDARD_POINT_HALF, 1),
        &calibration_codes(mlp, STANDARD_CODES, STANDARD_CODE_SIGMA, 2),
        options,
    )
}

pub mod gptq;

#[cfg(test)]
mod tests;
