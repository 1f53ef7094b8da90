//! The quantised decoder: int8 weights, int16 (or int8) activations, integer forward and
//! backward passes.

use super::fixed::Requant;
use super::kernels::{relu_block, Dot, DzProduct, IntKernels, Matvec, Portable, Requantise};
use crate::model::mlp::for_each_grad_block;
use crate::model::{SdfDecoder, SdfGrad, BLOCK};

/// Largest |bias| (in accumulator units) a valid model holds: `2^30`. With
/// [`MAX_FAN_IN`] this keeps every accumulator inside `i32` (see the module docs).
pub const BIAS_MAX: i32 = 1 << 30;

/// Largest fan-in for which `fan_in * 127 * 32767 + 2^30 < 2^31`: 258.
pub const MAX_FAN_IN: usize = 258;

/// How df/dz is computed from the integer gradient at layer 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DzPath {
    /// Requantise df/d(layer-1 pre-activation) to the activation width and take the int8
    /// product with `W1z` in `i32` (the same kernel as the other layers).
    Integer,
    /// Dequantise df/d(layer-1 pre-activation) to f32 and multiply by the dequantised `W1z`
    /// in f32 (fixed order, no FMA).
    Dequantised,
}

/// The df/dz path [`SdfDecoder::eval_grad`] uses (chosen by measurement, see the module docs).
pub const DEFAULT_DZ_PATH: DzPath = DzPath::Dequantised;

/// The quantised decoder for latent size `L` and hidden width `H`.
///
/// Built from an f32 [`crate::model::Mlp`] by [`QMlp::quantize_into`] or loaded from an int8
/// blob by [`QMlp::load_blob`]; its fields are private so every instance satisfies the bounds
/// the overflow proof needs. About `L*H + 3*H*H + 4*H` int8 weights plus per-channel
/// parameters (68 KB at `L = 64`, `H = 128`).
#[derive(Clone, Debug)]
pub struct QMlp<const L: usize, const H: usize> {
    /// Activation (and gradient) clamp: 32767 for int16, 127 for int8 activations.
    pub(crate) qmax: i16,
    /// Scale of the quantised point coordinates.
    pub(crate) in_scale: f32,
    /// Layer 1 point weights `w1p[axis][out]` and their per-channel scales.
    pub(crate) w1p: [[i8; H]; 3],
    pub(crate) s1p: [f32; H],
    /// Layer 1 code weights `w1z[k][out]` and their per-channel scales (used in f32 per code).
    pub(crate) w1z: [[i8; H]; L],
    pub(crate) s1z: [f32; H],
    /// Layer 1 bias, f32: it is folded into the per-code bias.
    pub(crate) b1: [f32; H],
    /// Layer 1 requantisation, per channel: `in_scale * s1p[j] / act_scale[0]`.
    pub(crate) req1: [Requant; H],
    /// Layers 2 to 4: `w[layer][in][out]`, per-channel scales, int32 biases and requants.
    pub(crate) w: [[[i8; H]; H]; 3],
    pub(crate) sw: [[f32; H]; 3],
    pub(crate) b: [[i32; H]; 3],
    pub(crate) req: [[Requant; H]; 3],
    /// Output layer weights, their (one) scale and the int32 bias.
    pub(crate) w5: [i8; H],
    pub(crate) s5: f32,
    pub(crate) b5: i32,
    /// Scales of the four hidden pre-activations.
    pub(crate) act_scale: [f32; 4],
    /// Scale of the output accumulator: `act_scale[3] * s5`.
    pub(crate) out_scale: f32,
    /// Gradient scales `sigma_1..sigma_4` (see the module docs).
    pub(crate) grad_scale: [f32; 4],
    /// Quantised df/d(a4) times layer 4's weight scales, where the unit is on.
    pub(crate) g_top: [i16; H],
    /// Backward requantisations producing the layer-3, layer-2 and layer-1 gradients.
    pub(crate) bwd_req: [[Requant; H]; 3],
    /// Scale and requantisation of the integer df/dz path.
    pub(crate) dz_scale: f32,
    pub(crate) dz_req: [Requant; H],
    /// The mean of the trained codes.
    pub(crate) mean_code: [f32; L],
}

/// The per-code int32 bias of layer 1 (`W1z z + b1` at the layer-1 accumulator scale).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QCodeBias<const H: usize>(pub(crate) [i32; H]);

/// Scratch for the integer backward pass (about `16 * H * BLOCK` bytes, 16 KB at
/// `H = 128`); owned by the caller so the memory is static.
#[derive(Clone, Debug)]
pub struct QScratch<const H: usize> {
    /// Quantised pre-activations of the hidden layers (the ReLU masks): `y[layer][point][unit]`.
    y: [[[i16; H]; BLOCK]; 4],
    /// Back-propagated, requantised gradient of the current layer: `g[point][unit]`.
    g: [[i16; H]; BLOCK],
    /// The layer below.
    g2: [[i16; H]; BLOCK],
    /// Backward accumulators.
    acc: [[i32; H]; BLOCK],
}

impl<const H: usize> QScratch<H> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self {
            y: [[[0; H]; BLOCK]; 4],
            g: [[0; H]; BLOCK],
            g2: [[0; H]; BLOCK],
            acc: [[0; H]; BLOCK],
        }
    }
}

impl<const H: usize> Default for QScratch<H> {
    fn default() -> Self {
        Self::new()
    }
}

/// `round(v / scale)` clamped to `+-BIAS_MAX` (NaN gives 0).
pub(crate) fn quantize_bias(v: f32, scale: f32) -> i32 {
    let r = libm::roundf(v / scale);
    if r.is_nan() {
        return 0;
    }
    let m = BIAS_MAX as f32;
    r.max(-m).min(m) as i32
}

impl<const L: usize, const H: usize> QMlp<L, H> {
    /// Compile-time check of the overflow proof's fan-in bound for these dims.
    const FAN_IN_OK: () = assert!(
        H <= MAX_FAN_IN && L <= u16::MAX as usize && H <= u16::MAX as usize,
        "QMlp: hidden width above MAX_FAN_IN breaks the i32 accumulator bound"
    );

    /// A valid model that outputs 0 everywhere (int16 activations, unit scales).
    pub const fn zeroed() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::FAN_IN_OK;
        Self {
            qmax: i16::MAX,
            in_scale: 1.0,
            w1p: [[0; H]; 3],
            s1p: [1.0; H],
            w1z: [[0; H]; L],
            s1z: [1.0; H],
            b1: [0.0; H],
            req1: [Requant {
                multiplier: 0,
                shift: 0,
            }; H],
            w: [[[0; H]; H]; 3],
            sw: [[1.0; H]; 3],
            b: [[0; H]; 3],
            req: [[Requant {
                multiplier: 0,
                shift: 0,
            }; H]; 3],
            w5: [0; H],
            s5: 1.0,
            b5: 0,
            act_scale: [1.0; 4],
            out_scale: 1.0,
            grad_scale: [1.0; 4],
            g_top: [0; H],
            bwd_req: [[Requant {
                multiplier: 0,
                shift: 0,
            }; H]; 3],
            dz_scale: 1.0,
            dz_req: [Requant {
                multiplier: 0,
                shift: 0,
            }; H],
            mean_code: [0.0; L],
        }
    }

    /// The weights of hidden layers 2 to 4, `w[layer][in][out]` (read-only: a shell may keep
    /// them in another order for its kernels).
    pub fn hidden_weights(&self) -> &[[[i8; H]; H]; 3] {
        &self.w
    }

    /// Layer 1's code weights, `w1z[k][out]` (read-only, as [`QMlp::hidden_weights`]).
    pub fn code_weights(&self) -> &[[i8; H]; L] {
        &self.w1z
    }

    /// The activation clamp: 32767 (int16 activations) or 127 (int8).
    pub fn qmax(&self) -> i16 {
        self.qmax
    }

    /// The mean of the trained codes.
    pub fn mean_code(&self) -> [f32; L] {
        self.mean_code
    }

    /// The per-code layer-1 bias: `b1 + W1z z` in f32 on the dequantised code weights
    /// (`k` ascending, no FMA), then rounded to the layer-1 accumulator scale
    /// `in_scale * s1p[j]` and clamped to `+-BIAS_MAX`.
    pub fn code_bias(&self, z: &[f32; L]) -> QCodeBias<H> {
        let mut cb = self.b1;
        for (&zk, row) in z.iter().zip(self.w1z.iter()) {
            for ((c, &w), &s) in cb.iter_mut().zip(row.iter()).zip(self.s1z.iter()) {
                *c += zk * (f32::from(w) * s);
            }
        }
        let mut out = [0i32; H];
        for ((o, &c), &s) in out.iter_mut().zip(cb.iter()).zip(self.s1p.iter()) {
            *o = quantize_bias(c, self.in_scale * s);
        }
        QCodeBias(out)
    }

    /// A point's coordinates at `in_scale`, rounded and clamped to `+-qmax`.
    #[inline(always)]
    fn quantize_point(&self, p: &[f32; 3]) -> [i16; 3] {
        let q = f32::from(self.qmax);
        p.map(|v| {
            let r = libm::roundf(v / self.in_scale);
            if r.is_nan() {
                0
            } else {
                r.max(-q).min(q) as i16
            }
        })
    }

    /// The integer forward pass for the first `n <= BLOCK` points of `pts`; with `keep`, the
    /// quantised pre-activations of the four hidden layers are stored for the backward pass.
    #[inline(always)]
    fn forward_block<K: IntKernels>(
        &self,
        k: &K,
        cb: &QCodeBias<H>,
        pts: &[[f32; 3]],
        n: usize,
        mut keep: Option<&mut [[[i16; H]; BLOCK]; 4]>,
        vals: &mut [f32; BLOCK],
    ) {
        let mut xq = [[0i16; 3]; BLOCK];
        for (x, p) in xq.iter_mut().zip(pts.iter()).take(n) {
            *x = self.quantize_point(p);
        }
        let mut acc = [[0i32; H]; BLOCK];
        let mut y = [[0i16; H]; BLOCK];
        let mut x = [[0i16; H]; BLOCK];
        k.matvec_block(Matvec::new(&self.w1p, &cb.0, &xq, n, &mut acc));
        k.requant_block(Requantise::new(
            &acc, &self.req1, self.qmax, None, n, &mut y,
        ));
        if let Some(slot) = keep.as_deref_mut().and_then(|k| k.get_mut(0)) {
            *slot = y;
        }
        for (((w, b), r), layer) in self
            .w
            .iter()
            .zip(self.b.iter())
            .zip(self.req.iter())
            .zip(1..)
        {
            relu_block(&y, n, &mut x);
            k.matvec_block(Matvec::new(w, b, &x, n, &mut acc));
            k.requant_block(Requantise::new(&acc, r, self.qmax, None, n, &mut y));
            if let Some(slot) = keep.as_deref_mut().and_then(|k| k.get_mut(layer)) {
                *slot = y;
            }
        }
        relu_block(&y, n, &mut x);
        for (v, xp) in vals.iter_mut().zip(x.iter()).take(n) {
            let s = xp.iter().zip(self.w5.iter()).fold(self.b5, |s, (&a, &w)| {
                s.wrapping_add(i32::from(a) * i32::from(w))
            });
            *v = s as f32 * self.out_scale;
        }
    }

    /// SDF values for a batch of points sharing one code, on the integer kernels `k` (the
    /// same bits for any `k`; [`SdfDecoder::eval`] takes [`Portable`]):
    /// `out[i] = f(points[i])` for `i < min(points.len(), out.len())`.
    ///
    /// Always inlined: a shell compiles it inside a function with wider vector units enabled
    /// (`#[target_feature]`) to dispatch at run time.
    #[inline(always)]
    pub fn forward_with<K: IntKernels>(
        &self,
        k: &K,
        cb: &QCodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [f32],
    ) {
        let mut vals = [0.0f32; BLOCK];
        for (pts, outs) in points.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
            let n = pts.len().min(outs.len());
            self.forward_block(k, cb, pts, n, None, &mut vals);
            outs.iter_mut().zip(vals.iter()).for_each(|(o, &v)| *o = v);
        }
    }

    /// Values and gradients for a batch of points sharing one code, on the integer kernels
    /// `k`, df/dz (when asked for) by the given path ([`SdfDecoder::eval_grad`] takes
    /// [`Portable`] and [`DEFAULT_DZ_PATH`]). For each `i < n` (the shortest slice): `out[i]`
    /// gets `f` and `df/dp`, `dz[i]` gets `df/dz`. Always inlined, like
    /// [`QMlp::forward_with`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn backward_with<K: IntKernels>(
        &self,
        k: &K,
        path: DzPath,
        scratch: &mut QScratch<H>,
        cb: &QCodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; L]]>,
    ) {
        // Always inlined, like the function: called from two target-feature contexts (AVX2 and
        // AVX-512), an outlined closure would be compiled for the baseline.
        for_each_grad_block(
            points,
            out,
            dz,
            #[inline(always)]
            |pts, outs, dzs| {
                let n = pts.len();
                let mut vals = [0.0f32; BLOCK];
                self.forward_block(k, cb, pts, n, Some(&mut scratch.y), &mut vals);
                self.backward_block(k, scratch, n);
                // scratch.g: layer-1 gradient at sigma_1 / s1p; scratch.acc: at sigma_2.
                let mut dpa = [[0i32; 3]; BLOCK];
                k.dot_block(Dot::new(&self.w1p, &scratch.g, n, &mut dpa));
                let s1 = self.grad_scale[0];
                for ((o, &v), d) in outs.iter_mut().zip(vals.iter()).zip(dpa.iter()) {
                    *o = SdfGrad {
                        sdf: v,
                        dp: d.map(|a| a as f32 * s1),
                    };
                }
                if let Some(dzs) = dzs {
                    match path {
                        DzPath::Integer => self.code_grad_int(k, scratch, n, dzs),
                        DzPath::Dequantised => self.code_grad_f32(k, scratch, dzs),
                    }
                }
            },
        );
    }

    /// Integer df/dz: the layer-1 gradient requantised for `s1z`, then `W1z` in `i32`.
    #[inline(always)]
    fn code_grad_int<K: IntKernels>(
        &self,
        k: &K,
        scratch: &mut QScratch<H>,
        n: usize,
        dzs: &mut [[f32; L]],
    ) {
        let QScratch { y, g2, acc, .. } = scratch;
        let [y1, ..] = &*y;
        k.requant_block(Requantise::new(
            acc,
            &self.dz_req,
            self.qmax,
            Some(y1),
            n,
            g2,
        ));
        let mut dza = [[0i32; L]; BLOCK];
        k.dot_block(Dot::new(&self.w1z, g2, n, &mut dza));
        for (d, a) in dzs.iter_mut().zip(dza.iter()) {
            for (dk, &ak) in d.iter_mut().zip(a.iter()) {
                *dk = ak as f32 * self.dz_scale;
            }
        }
    }

    /// f32 df/dz: `h[p][j] = (acc[p][j] * sigma_2) * s1z[j]` where the unit is on, then
    /// `dz[p][k] = sum_j w1z[k][j] * h[p][j]`, `j` ascending, vectorised across the points.
    #[inline(always)]
    fn code_grad_f32<K: IntKernels>(&self, k: &K, scratch: &QScratch<H>, dzs: &mut [[f32; L]]) {
        let s2 = self.grad_scale[1];
        let [y1, ..] = &scratch.y;
        // Unit-major so the inner loop runs over the block's points.
        let mut h = [[0.0f32; BLOCK]; H];
        for (j, (hj, &sj)) in h.iter_mut().zip(self.s1z.iter()).enumerate() {
            for (slot, (a, m)) in hj.iter_mut().zip(scratch.acc.iter().zip(y1.iter())) {
                let (aj, mj) = (
                    a.get(j).copied().unwrap_or(0),
                    m.get(j).copied().unwrap_or(0),
                );
                *slot = if mj > 0 { (aj as f32 * s2) * sj } else { 0.0 };
            }
        }
        k.dz_product(DzProduct::new(&self.w1z, &h, dzs));
    }

    /// Back-propagates from the output to layer 1: leaves the requantised layer-1 gradient in
    /// `scratch.g` (scale `sigma_1 / s1p`) and layer 2's transposed accumulators in
    /// `scratch.acc` (scale `sigma_2`).
    #[inline(always)]
    fn backward_block<K: IntKernels>(&self, k: &K, scratch: &mut QScratch<H>, n: usize) {
        let QScratch { y, g, g2, acc } = scratch;
        let [y1, y2, y3, y4] = &*y;
        for (gp, yp) in g.iter_mut().zip(y4.iter()).take(n) {
            for ((gj, &yj), &t) in gp.iter_mut().zip(yp.iter()).zip(self.g_top.iter()) {
                *gj = if yj > 0 { t } else { 0 };
            }
        }
        let [w2, w3, w4] = &self.w;
        let [r3, r2, r1] = &self.bwd_req;
        for (w, mask, r) in [(w4, y3, r3), (w3, y2, r2), (w2, y1, r1)] {
            // The requantisation zeroes the units off at the layer's input, so their
            // sums are not needed (nor, after the last layer, read by the df/dz terms,
            // which take the same mask).
            k.dot_block(Dot::new(w, g, n, acc).needed_where(mask));
            k.requant_block(Requantise::new(acc, r, self.qmax, Some(mask), n, g2));
            core::mem::swap(g, g2);
        }
    }
}

impl<const L: usize, const H: usize> SdfDecoder<L> for QMlp<L, H> {
    type Prepared = QCodeBias<H>;
    type Scratch = QScratch<H>;

    fn new_scratch() -> QScratch<H> {
        QScratch::new()
    }
    fn prepare(&self, z: &[f32; L]) -> QCodeBias<H> {
        self.code_bias(z)
    }
    fn eval(&self, code: &QCodeBias<H>, points: &[[f32; 3]], out: &mut [f32]) {
        self.forward_with(&Portable, code, points, out);
    }
    fn eval_grad(
        &self,
        code: &QCodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; L]]>,
        scratch: &mut QScratch<H>,
    ) {
        self.backward_with(&Portable, DEFAULT_DZ_PATH, scratch, code, points, out, dz);
    }
    fn mean_code(&self) -> [f32; L] {
        self.mean_code
    }
}
