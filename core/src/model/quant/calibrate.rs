//! Quantisation of an f32 [`Mlp`]: weight scales, activation and gradient ranges observed on
//! calibration points, and the construction of a [`QMlp`] from them.
//!
//! Everything here is f32 / f64 IEEE arithmetic in a fixed order with `libm`, so the golden
//! int8 model is built identically on every target from the golden f32 model.

use super::fixed::Requant;
use super::qmlp::{quantize_bias, QMlp, BIAS_MAX};
use crate::model::{CodeBias, Mlp};
use crate::rng::SplitMix64;

/// Smallest scale ever used (keeps every scale positive, so divisions stay finite).
const TINY: f32 = 1e-30;
/// Inputs are quantised over at least `+-INPUT_RANGE_MIN` (model frame, `|p| < ~1`).
pub const INPUT_RANGE_MIN: f32 = 1.0;
/// Headroom of the layer-1 weight scales over the largest calibrated code bias: a code may
/// give a `|W1z z + b1|` up to this factor beyond calibration before its bias saturates.
const CODE_BIAS_HEADROOM: f32 = 16.0;

/// Activation width of a quantised model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActBits {
    /// int8 activations and gradients (clamp 127), stored in the same i16 kernels.
    Int8,
    /// int16 activations and gradients (clamp 32767).
    Int16,
}

impl ActBits {
    /// The clamp value.
    pub const fn qmax(self) -> i16 {
        match self {
            Self::Int8 => 127,
            Self::Int16 => i16::MAX,
        }
    }
}

/// A calibration set drawn from a seed: the model's mean code, then `codes - 1` codes with
/// `sigma * N(0, 1)` added to each entry; for each code, `points` points uniform in the cube
/// of half-width `extent` (model frame). The ranges observed get `headroom` and the model is
/// quantised with int16 activations. Deterministic: every target builds the same int8 model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeededCalibration {
    /// Seed of the codes and points.
    pub seed: u64,
    /// Codes, the mean code first.
    pub codes: usize,
    /// Points per code.
    pub points: usize,
    /// Spread of the perturbed codes around the mean code.
    pub code_sigma: f32,
    /// Half-width of the point cube (model units).
    pub extent: f32,
    /// Headroom of the ranges over what calibration saw.
    pub headroom: f32,
}

impl SeededCalibration {
    /// The ranges `mlp` reaches over the set, before headroom.
    pub fn ranges<const L: usize, const H: usize>(&self, mlp: &Mlp<L, H>) -> Ranges {
        let scales = WeightScales::of(mlp);
        let mut rng = SplitMix64::new(self.seed);
        let mut ranges = Ranges::default();
        for c in 0..self.codes {
            let mut z = mlp.mean_code;
            if c > 0 {
                z.iter_mut()
                    .for_each(|v| *v += self.code_sigma * rng.normal());
            }
            let cb = mlp.code_bias(&z);
            for _ in 0..self.points {
                let mut p = [0.0f32; 3];
                p.iter_mut()
                    .for_each(|v| *v = rng.uniform(-self.extent, self.extent));
                ranges = ranges.max(Ranges::of_point(mlp, &scales, &cb, &p));
            }
        }
        ranges
    }

    /// Quantises `mlp` into `q` over the set's ranges, weights rounded to nearest.
    pub fn quantize<const L: usize, const H: usize>(&self, mlp: &Mlp<L, H>, q: &mut QMlp<L, H>) {
        let ranges = self.ranges(mlp).with_headroom(self.headroom);
        q.quantize_into(mlp, &ranges, ActBits::Int16);
    }
}

/// Per-output-channel weight scales `max_i |w[i][j]| / 127` of an f32 model.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightScales<const H: usize> {
    /// Layer 1, point part.
    pub s1p: [f32; H],
    /// Layer 1, code part.
    pub s1z: [f32; H],
    /// Layers 2 to 4.
    pub sw: [[f32; H]; 3],
    /// Output layer (one channel).
    pub s5: f32,
}

fn col_scales<const H: usize>(rows: &[[f32; H]]) -> [f32; H] {
    let mut s = [0.0f32; H];
    for row in rows {
        for (sj, &w) in s.iter_mut().zip(row.iter()) {
            *sj = sj.max(libm::fabsf(w));
        }
    }
    s.map(|m| m / 127.0)
}

impl<const H: usize> WeightScales<H> {
    /// The scales of `mlp`'s weights.
    pub fn of<const L: usize>(mlp: &Mlp<L, H>) -> Self {
        let [w2, w3, w4] = &mlp.w;
        Self {
            s1p: col_scales(&mlp.w1p),
            s1z: col_scales(&mlp.w1z),
            sw: [col_scales(w2), col_scales(w3), col_scales(w4)],
            s5: mlp.w5.iter().fold(0.0f32, |m, &w| m.max(libm::fabsf(w))) / 127.0,
        }
    }
}

/// The value ranges quantisation needs, as maxima of absolute values.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Ranges {
    /// Largest point coordinate.
    pub input: f32,
    /// Largest `|W1z z + b1|` entry.
    pub code_bias: f32,
    /// Largest positive pre-activation of hidden layers 1 to 4 (negative ones only need
    /// their sign).
    pub act: [f32; 4],
    /// Largest `|df/da_l[j] * s_l[j]|` for layers 1 to 4 (the gradient as the backward
    /// pass holds it: times that layer's weight scale).
    pub grad: [f32; 4],
    /// Largest `|df/da_1[j] * s1z[j]|` (the integer df/dz path).
    pub grad_z: f32,
}

impl Ranges {
    /// Element-wise maximum.
    pub fn max(self, o: Self) -> Self {
        let m4 = |a: [f32; 4], b: [f32; 4]| {
            let mut r = a;
            r.iter_mut().zip(b.iter()).for_each(|(x, &y)| *x = x.max(y));
            r
        };
        Self {
            input: self.input.max(o.input),
            code_bias: self.code_bias.max(o.code_bias),
            act: m4(self.act, o.act),
            grad: m4(self.grad, o.grad),
            grad_z: self.grad_z.max(o.grad_z),
        }
    }

    /// The activation and gradient ranges times `k` (inputs and code biases unchanged):
    /// headroom for codes and points beyond the calibration set. With int16 activations a
    /// factor 4 costs 2 of 15 bits and removes the saturation seen at 1 (module docs).
    pub fn with_headroom(self, k: f32) -> Self {
        Self {
            act: self.act.map(|v| v * k),
            grad: self.grad.map(|v| v * k),
            grad_z: self.grad_z * k,
            ..self
        }
    }

    /// The ranges at one point: an f32 forward and backward pass of `mlp` (code bias `cb`).
    pub fn of_point<const L: usize, const H: usize>(
        mlp: &Mlp<L, H>,
        scales: &WeightScales<H>,
        cb: &CodeBias<H>,
        p: &[f32; 3],
    ) -> Self {
        let mut r = Self {
            input: p.iter().fold(0.0f32, |m, &v| m.max(libm::fabsf(v))),
            code_bias: cb.0.iter().fold(0.0f32, |m, &v| m.max(libm::fabsf(v))),
            ..Self::default()
        };
        // Forward, keeping the pre-activations.
        let mut a = [[0.0f32; H]; 4];
        let [a1, a2, a3, a4] = &mut a;
        *a1 = cb.0;
        for (&pi, row) in p.iter().zip(mlp.w1p.iter()) {
            a1.iter_mut()
                .zip(row.iter())
                .for_each(|(y, &w)| *y += pi * w);
        }
        let [w2, w3, w4] = &mlp.w;
        let [b2, b3, b4] = &mlp.b;
        layer(w2, b2, a1, a2);
        layer(w3, b3, a2, a3);
        layer(w4, b4, a3, a4);
        for (m, al) in r.act.iter_mut().zip(a.iter()) {
            *m = al.iter().fold(0.0f32, |m, &v| m.max(v));
        }
        // Backward: g = df/da for layers 4 down to 1.
        let [a1, a2, a3, a4] = &a;
        let mut g4 = [0.0f32; H];
        for ((g, &w), &av) in g4.iter_mut().zip(mlp.w5.iter()).zip(a4.iter()) {
            *g = if av > 0.0 { w } else { 0.0 };
        }
        let g3 = back(w4, &g4, a3);
        let g2 = back(w3, &g3, a2);
        let g1 = back(w2, &g2, a1);
        let [s2, s3, s4] = &scales.sw;
        let gmax = |g: &[f32; H], s: &[f32; H]| {
            g.iter()
                .zip(s.iter())
                .fold(0.0f32, |m, (&gv, &sv)| m.max(libm::fabsf(gv * sv)))
        };
        r.grad = [
            gmax(&g1, &scales.s1p),
            gmax(&g2, s2),
            gmax(&g3, s3),
            gmax(&g4, s4),
        ];
        r.grad_z = gmax(&g1, &scales.s1z);
        r
    }
}

/// `y = b + sum_i relu(x[i]) w[i]`.
fn layer<const H: usize>(w: &[[f32; H]; H], b: &[f32; H], x: &[f32; H], y: &mut [f32; H]) {
    *y = *b;
    for (&xi, row) in x.iter().zip(w.iter()) {
        if xi > 0.0 {
            y.iter_mut()
                .zip(row.iter())
                .for_each(|(v, &wv)| *v += xi * wv);
        }
    }
}

/// `g_in[i] = relu'(a_in[i]) * sum_j w[i][j] g[j]`.
fn back<const H: usize>(w: &[[f32; H]; H], g: &[f32; H], a_in: &[f32; H]) -> [f32; H] {
    let mut out = [0.0f32; H];
    for ((o, row), &a) in out.iter_mut().zip(w.iter()).zip(a_in.iter()) {
        if a > 0.0 {
            *o = row
                .iter()
                .zip(g.iter())
                .fold(0.0f32, |s, (&wv, &gv)| s + wv * gv);
        }
    }
    out
}

/// `clamp(round(w / s), -127, 127)`.
fn quantize_weight(w: f32, s: f32) -> i8 {
    let r = libm::roundf(w / s);
    if r.is_nan() {
        0
    } else {
        r.clamp(-127.0, 127.0) as i8
    }
}

fn quantize_rows<const H: usize>(src: &[[f32; H]], s: &[f32; H], dst: &mut [[i8; H]]) {
    for (d, r) in dst.iter_mut().zip(src.iter()) {
        for ((q, &w), &sj) in d.iter_mut().zip(r.iter()).zip(s.iter()) {
            *q = quantize_weight(w, sj);
        }
    }
}

/// The weight layers a [`Rounding`] is asked to round, in the order it is asked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightLayer {
    /// Layer 1's point part: fan-in 3 (the point's axes).
    Point,
    /// Hidden layer `2 + k` (`k` in `0..3`): fan-in `H`.
    Hidden(usize),
    /// The output layer: fan-in `H`, fan-out 1.
    Output,
}

/// How int8 weights are chosen once their per-output-channel scales are fixed.
///
/// `w` is the layer's f32 weights input-major (`w[i * fan_out + j]` from input `i` to output
/// `j`), `s[j]` the scale of output `j`; the rounding writes `q` in the same layout. Anything
/// in `-127..=127` is valid; the scales, biases and requantisation do not depend on the
/// choice. Layer 1's code part is always rounded to nearest (its inputs are codes, which
/// calibration cannot cover).
pub trait Rounding {
    /// Rounds one layer.
    fn round(&mut self, layer: WeightLayer, fan_out: usize, w: &[f32], s: &[f32], q: &mut [i8]);
}

/// Round to nearest: `clamp(round(w / s), -127, 127)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Nearest;

impl Rounding for Nearest {
    fn round(&mut self, _: WeightLayer, fan_out: usize, w: &[f32], s: &[f32], q: &mut [i8]) {
        if fan_out == 0 {
            return;
        }
        for (qr, wr) in q.chunks_mut(fan_out).zip(w.chunks(fan_out)) {
            for ((qv, &wv), &sv) in qr.iter_mut().zip(wr.iter()).zip(s.iter()) {
                *qv = quantize_weight(wv, sv);
            }
        }
    }
}

fn max_of(s: &[f32]) -> f32 {
    s.iter().fold(0.0f32, |m, &v| m.max(v))
}

/// Floors a weight scale so the bias at `s_in * s` is at most `BIAS_MAX / headroom`, and
/// at least [`TINY`].
fn floor_scale(s: f32, bias: f32, s_in: f32, headroom: f32) -> f32 {
    s.max(libm::fabsf(bias) * headroom / (BIAS_MAX as f32 * s_in))
        .max(TINY)
}

fn requant(m: f64) -> Requant {
    Requant::from_real(m)
}

impl<const L: usize, const H: usize> QMlp<L, H> {
    /// Quantises `mlp` in place with the given ranges (from [`Ranges::of_point`] over
    /// calibration points, or a percentile of them) and activation width.
    ///
    /// Scales: weights per output channel `max |w| / 127` (floored so each bias fits);
    /// the point over `max(ranges.input, INPUT_RANGE_MIN)`; activation `l` over
    /// `ranges.act[l]`; gradient `l` over `ranges.grad[l]`; each activation / gradient scale
    /// at least twice the largest scale feeding it, so every requantisation multiplier is
    /// below 1 (the gemmlowp "smaller than one" form).
    pub fn quantize_into(&mut self, mlp: &Mlp<L, H>, ranges: &Ranges, bits: ActBits) {
        self.quantize_into_with(mlp, ranges, bits, &mut Nearest);
    }

    /// [`Self::quantize_into`] with the int8 weights of layer 1's point part, the hidden
    /// layers and the output layer chosen by `rounding` (in that order) at the same scales.
    pub fn quantize_into_with<R: Rounding>(
        &mut self,
        mlp: &Mlp<L, H>,
        ranges: &Ranges,
        bits: ActBits,
        rounding: &mut R,
    ) {
        let ws = WeightScales::of(mlp);
        let qmax = bits.qmax();
        let qf = f32::from(qmax);
        self.qmax = qmax;
        self.mean_code = mlp.mean_code;
        self.in_scale = ranges.input.max(INPUT_RANGE_MIN) / qf;

        // Layer 1. The point weights' scale leaves room for code biases up to
        // CODE_BIAS_HEADROOM times the calibrated largest in the int32 bias.
        let cb_max = ranges.code_bias.max(max_of(&mlp.b1.map(libm::fabsf)));
        for (s, &w) in self.s1p.iter_mut().zip(ws.s1p.iter()) {
            *s = floor_scale(w, cb_max, self.in_scale, CODE_BIAS_HEADROOM);
        }
        self.s1z = ws.s1z.map(|s| s.max(TINY));
        rounding.round(
            WeightLayer::Point,
            H,
            mlp.w1p.as_flattened(),
            &self.s1p,
            self.w1p.as_flattened_mut(),
        );
        quantize_rows(&mlp.w1z, &self.s1z, &mut self.w1z);
        self.b1 = mlp.b1;

        // Activation scales, layer by layer.
        let mut s_in = self.in_scale;
        let mut act = [0.0f32; 4];
        let a1 = (ranges.act[0].max(TINY) / qf).max(2.0 * s_in * max_of(&self.s1p));
        act[0] = a1;
        for (rq, &sw) in self.req1.iter_mut().zip(self.s1p.iter()) {
            *rq = requant(f64::from(s_in) * f64::from(sw) / f64::from(a1));
        }
        s_in = act[0];
        for (l, (((wq, sq), (bq, rq)), (wf, bf))) in self
            .w
            .iter_mut()
            .zip(self.sw.iter_mut())
            .zip(self.b.iter_mut().zip(self.req.iter_mut()))
            .zip(mlp.w.iter().zip(mlp.b.iter()))
            .enumerate()
        {
            let src = ws.sw.get(l).copied().unwrap_or([TINY; H]);
            for ((s, &w), &b) in sq.iter_mut().zip(src.iter()).zip(bf.iter()) {
                *s = floor_scale(w, b, s_in, 2.0);
            }
            rounding.round(
                WeightLayer::Hidden(l),
                H,
                wf.as_flattened(),
                sq,
                wq.as_flattened_mut(),
            );
            let r = ranges.act.get(l + 1).copied().unwrap_or(0.0);
            let s_out = (r.max(TINY) / qf).max(2.0 * s_in * max_of(sq));
            if let Some(a) = act.get_mut(l + 1) {
                *a = s_out;
            }
            for (((b, rr), &s), &bias) in bq
                .iter_mut()
                .zip(rq.iter_mut())
                .zip(sq.iter())
                .zip(bf.iter())
            {
                *b = quantize_bias(bias, s_in * s);
                *rr = requant(f64::from(s_in) * f64::from(s) / f64::from(s_out));
            }
            s_in = s_out;
        }
        self.act_scale = act;

        // Output layer.
        self.s5 = floor_scale(ws.s5, mlp.b5, s_in, 2.0);
        rounding.round(
            WeightLayer::Output,
            1,
            &mlp.w5,
            core::slice::from_ref(&self.s5),
            &mut self.w5,
        );
        self.b5 = quantize_bias(mlp.b5, s_in * self.s5);
        self.out_scale = s_in * self.s5;

        // Gradients. sigma_4 from calibration; g_top = w5 (dequantised) * s4 / sigma_4.
        let [s2, s3, s4] = self.sw;
        let [r1, r2, r3, r4] = ranges.grad;
        let sig4 = r4.max(TINY) / qf;
        for ((t, &w), &s) in self.g_top.iter_mut().zip(self.w5.iter()).zip(s4.iter()) {
            let v = libm::roundf(f32::from(w) * self.s5 * s / sig4);
            *t = if v.is_nan() {
                0
            } else {
                v.max(-qf).min(qf) as i16
            };
        }
        let sig3 = (r3.max(TINY) / qf).max(2.0 * sig4 * max_of(&s3));
        let sig2 = (r2.max(TINY) / qf).max(2.0 * sig3 * max_of(&s2));
        let sig1 = (r1.max(TINY) / qf).max(2.0 * sig2 * max_of(&self.s1p));
        let sigz = (ranges.grad_z.max(TINY) / qf).max(2.0 * sig2 * max_of(&self.s1z));
        self.grad_scale = [sig1, sig2, sig3, sig4];
        self.dz_scale = sigz;
        let [b3, b2, b1] = &mut self.bwd_req;
        for (dst, s, from, to) in [
            (b3, &s3, sig4, sig3),
            (b2, &s2, sig3, sig2),
            (b1, &self.s1p, sig2, sig1),
        ] {
            for (r, &sj) in dst.iter_mut().zip(s.iter()) {
                *r = requant(f64::from(from) * f64::from(sj) / f64::from(to));
            }
        }
        for (r, &sj) in self.dz_req.iter_mut().zip(self.s1z.iter()) {
            *r = requant(f64::from(sig2) * f64::from(sj) / f64::from(sigz));
        }
    }
}
