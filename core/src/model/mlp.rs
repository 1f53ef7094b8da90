//! The DeepSDF decoder in its f32 reference form.
//!
//! `f(p, z) = w5 . relu(W4 relu(W3 relu(W2 relu(W1p p + W1z z + b1) + b2) + b3) + b4) + b5`
//! with `p` a point in the model frame and `z` the latent code.
//!
//! # Layout and summation order (why results are bit-identical everywhere)
//! Every weight matrix is stored input-major (`w[i][j]`: input `i`, output `j`). The forward
//! pass is a sequence of axpy updates `acc[j] += x[i] * w[i][j]` with `i` ascending, so each
//! output keeps one accumulator added to in a fixed order. The backward pass needs
//! `g_in[i] = sum_j w[i][j] g_out[j]`; it runs `j` ascending with one accumulator per point,
//! vectorised across the points of a block. Neither order depends on the block size, the
//! vector width or the target, and no fused multiply-add is used, so the same inputs give the
//! same bits on x86_64, wasm32 and the Cortex-M4F.
//!
//! Units that the ReLU turns off for every point of a block add nothing, and the batched
//! kernels leave them out of the hidden layers' sums (forward and backward): with finite
//! weights that changes no bit of any result ([`live_rows`] has the argument), and a block's
//! points, close together on one object, share about a third of their off units. (Except
//! in wasm32, where it ran slower: [`SKIP_OFF_UNITS`].)
//!
//! While the code is fixed (the pose step) `W1z z + b1` is a constant: [`Mlp::code_bias`]
//! computes it once per solve and every per-point call takes it as input.

use crate::rng::SplitMix64;

/// Points processed together by the batched kernels (weights are loaded once per block).
pub const BLOCK: usize = 8;

/// Walks a batch the backward passes take in blocks of [`BLOCK`] points: the first `n`
/// points, `n` the shortest of `points`, `out` and (when given) `dz`. For each block,
/// `block(pts, outs, dzs)` gets the block's part of each (`dzs` is `None` where `dz` is).
/// Shared by [`Mlp::backward_inline`] and the int8 decoder's.
#[inline(always)]
pub(crate) fn for_each_grad_block<const L: usize>(
    points: &[[f32; 3]],
    out: &mut [SdfGrad],
    mut dz: Option<&mut [[f32; L]]>,
    mut block: impl FnMut(&[[f32; 3]], &mut [SdfGrad], Option<&mut [[f32; L]]>),
) {
    let n_all = points.len().min(out.len());
    let n_all = match dz.as_deref() {
        Some(d) => n_all.min(d.len()),
        None => n_all,
    };
    let mut start = 0;
    while start < n_all {
        let n = (n_all - start).min(BLOCK);
        let end = start + n;
        let (Some(pts), Some(outs)) = (points.get(start..end), out.get_mut(start..end)) else {
            return;
        };
        block(
            pts,
            outs,
            dz.as_deref_mut().and_then(|d| d.get_mut(start..end)),
        );
        start = end;
    }
}

/// Number of linear layers of the decoder.
pub const LAYERS: usize = 5;

/// Hidden layers with an `H x H` weight matrix (layers 2, 3 and 4).
const INNER: usize = 3;

/// The decoder's weights for latent size `L` and hidden width `H`.
///
/// About `4 * (3H + LH + 3H^2 + 5H + 1 + L)` bytes (233 KB at the default `L = 64`,
/// `H = 128`): keep it in a `static` or a `Box`, not on a small stack.
#[derive(Clone, Debug)]
pub struct Mlp<const L: usize, const H: usize> {
    /// Layer 1, point part: `w1p[axis][out]`.
    pub w1p: [[f32; H]; 3],
    /// Layer 1, code part: `w1z[k][out]`.
    pub w1z: [[f32; H]; L],
    /// Layer 1 bias.
    pub b1: [f32; H],
    /// Layers 2 to 4: `w[layer][in][out]`.
    pub w: [[[f32; H]; H]; INNER],
    /// Layers 2 to 4 biases.
    pub b: [[f32; H]; INNER],
    /// Output layer weights.
    pub w5: [f32; H],
    /// Output layer bias.
    pub b5: f32,
    /// The mean of the trained codes: the starting code when nothing better is known.
    pub mean_code: [f32; L],
}

/// `W1z z + b1` for one code: the constant part of layer 1 during a pose solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CodeBias<const H: usize>(pub [f32; H]);

/// Scratch for the batched backward pass: the pre-activations of one block.
///
/// About `4 * 4 * H * BLOCK` bytes (16 KB at `H = 128`); owned by the caller so the memory is
/// static and accounted for.
#[derive(Clone, Debug)]
pub struct Scratch<const H: usize> {
    /// Pre-activations of the hidden layers, unit-major: `act[layer][unit][point]`.
    act: [Lanes<H>; 4],
    /// Back-propagated gradient, unit-major (`g[unit][point]`) so blocks vectorise over points.
    g: [[f32; BLOCK]; H],
    /// Second gradient buffer (the layer below).
    g2: [[f32; BLOCK]; H],
}

impl<const H: usize> Scratch<H> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self {
            act: [[[0.0; BLOCK]; H]; 4],
            g: [[0.0; BLOCK]; H],
            g2: [[0.0; BLOCK]; H],
        }
    }
}

impl<const H: usize> Default for Scratch<H> {
    fn default() -> Self {
        Self::new()
    }
}

/// Value and gradients of the SDF at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SdfGrad {
    /// f(p, z).
    pub sdf: f32,
    /// df/dp.
    pub dp: [f32; 3],
}

/// `g` where the pre-activation `a > 0`, else `+0`: the ReLU's derivative applied to a
/// gradient. On vector targets as a bit mask, which the compiler keeps branch-free
/// (compiled for AVX-512, the select became a branch per lane: 1.5 against 0.9-1.05 us a
/// point for the backward pass); on the Cortex-M4F as the select, which is fewer
/// instructions there (621 M against 627 M a step of the f32 image, `cargo xtask
/// m4-cycles`). Both give the same value for every `g` and `a`.
#[inline(always)]
fn relu_grad(g: f32, a: f32) -> f32 {
    if cfg!(target_arch = "arm") {
        if a > 0.0 {
            g
        } else {
            0.0
        }
    } else {
        let keep = if a > 0.0 { u32::MAX } else { 0 };
        f32::from_bits(g.to_bits() & keep)
    }
}

#[inline(always)]
fn relu(x: f32) -> f32 {
    if x > 0.0 {
        x
    } else {
        0.0
    }
}

impl<const L: usize, const H: usize> Mlp<L, H> {
    /// All-zero weights (a valid, if useless, model: f = 0 everywhere).
    pub const fn zeroed() -> Self {
        Self {
            w1p: [[0.0; H]; 3],
            w1z: [[0.0; H]; L],
            b1: [0.0; H],
            w: [[[0.0; H]; H]; INNER],
            b: [[0.0; H]; INNER],
            w5: [0.0; H],
            b5: 0.0,
            mean_code: [0.0; L],
        }
    }

    /// Number of f32 parameters (weights, biases and the mean code), the blob's payload.
    pub const PARAMS: usize = 3 * H + L * H + H + INNER * (H * H + H) + H + 1 + L;

    /// Fills the weights in place with a seeded He-uniform initialisation (biases uniform in
    /// +-0.05, mean code 0). Used for golden vectors and as the trainer's starting point.
    pub fn fill_random(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        let he = |fan_in: usize| libm::sqrtf(6.0 / fan_in as f32);
        let a1 = he(3 + L);
        for row in self.w1p.iter_mut().chain(self.w1z.iter_mut()) {
            row.iter_mut().for_each(|v| *v = rng.uniform(-a1, a1));
        }
        self.b1
            .iter_mut()
            .for_each(|v| *v = rng.uniform(-0.05, 0.05));
        let a = he(H);
        for (layer, bias) in self.w.iter_mut().zip(self.b.iter_mut()) {
            for row in layer.iter_mut() {
                row.iter_mut().for_each(|v| *v = rng.uniform(-a, a));
            }
            bias.iter_mut().for_each(|v| *v = rng.uniform(-0.05, 0.05));
        }
        self.w5.iter_mut().for_each(|v| *v = rng.uniform(-a, a));
        self.b5 = rng.uniform(-0.05, 0.05);
        self.mean_code = [0.0; L];
    }

    /// `W1z z + b1`, accumulated from `b1` with `k` ascending.
    pub fn code_bias(&self, z: &[f32; L]) -> CodeBias<H> {
        let mut acc = self.b1;
        for (&zk, row) in z.iter().zip(self.w1z.iter()) {
            axpy(&mut acc, zk, row);
        }
        CodeBias(acc)
    }

    /// Layer-1 pre-activations of a block, unit-major: the code bias, then the `p_x`, `p_y`,
    /// `p_z` terms (lanes past the block's points hold the origin's values, never read).
    #[inline(always)]
    fn layer1_block(&self, cb: &CodeBias<H>, pts: &[[f32; 3]], x: &mut Lanes<H>) {
        let mut coord = [[0.0f32; BLOCK]; 3];
        for (lane, p) in pts.iter().enumerate() {
            for (c, &v) in coord.iter_mut().zip(p.iter()) {
                if let Some(slot) = c.get_mut(lane) {
                    *slot = v;
                }
            }
        }
        let [px, py, pz] = &coord;
        let [wx, wy, wz] = &self.w1p;
        let weights = wx.iter().zip(wy.iter()).zip(wz.iter());
        for ((xj, &c), ((&a, &b), &d)) in x.iter_mut().zip(cb.0.iter()).zip(weights) {
            for ((((v, &qx), &qy), &qz), _) in xj
                .iter_mut()
                .zip(px.iter())
                .zip(py.iter())
                .zip(pz.iter())
                .zip(0..BLOCK)
            {
                *v = c;
                *v += qx * a;
                *v += qy * b;
                *v += qz * d;
            }
        }
    }

    /// Hidden layers 2-4 and the output for a block of points.
    ///
    /// `x` holds the block's layer-1 pre-activations on entry; with `keep = Some(act)` the
    /// pre-activations of all four hidden layers are stored for the backward pass.
    #[inline(always)]
    fn forward_block<K: F32Kernels>(
        &self,
        k: &K,
        x: &mut Lanes<H>,
        n: usize,
        mut keep: Option<&mut [Lanes<H>; 4]>,
        out: &mut [f32],
    ) {
        if let Some(act) = keep.as_deref_mut() {
            act[0] = *x;
        }
        let mut y = [[0.0f32; BLOCK]; H];
        for ((w, b), slot) in self.w.iter().zip(self.b.iter()).zip(1usize..) {
            k.dense_block(w, b, x, &mut y);
            if let Some(act) = keep.as_deref_mut() {
                if let Some(a) = act.get_mut(slot) {
                    *a = y;
                }
            }
            core::mem::swap(x, &mut y);
        }
        let mut s = [self.b5; BLOCK];
        for (xi, &wi) in x.iter().zip(self.w5.iter()) {
            for (sp, &v) in s.iter_mut().zip(xi.iter()) {
                *sp += relu(v) * wi;
            }
        }
        for (o, &v) in out.iter_mut().zip(s.iter()).take(n) {
            *o = v;
        }
    }

    /// SDF values for a batch of points sharing one code, `T` outputs a tile: `out[i] =
    /// f(points[i], z)` for `i < min(points.len(), out.len())`. The result for a point does
    /// not depend on the batch it came in.
    ///
    /// Always inlined: a shell compiles it inside a function with wider vector units enabled
    /// (`#[target_feature]`) to dispatch at run time, with [`WIDE_TILE`] (16 256-bit
    /// registers) for `T`; [`SdfDecoder::eval`] runs it with [`TILE`]. The same bits
    /// whatever `T`: each output's sum runs in the same order.
    #[inline(always)]
    pub fn forward_inline<const T: usize>(
        &self,
        cb: &CodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [f32],
    ) {
        self.forward_with(&Tiled::<T>, cb, points, out);
    }

    /// [`Mlp::forward_inline`] on the products of `k` (a shell's own kernels; the same bits
    /// for any `k` that keeps [`F32Kernels`]' contract).
    #[inline(always)]
    pub fn forward_with<K: F32Kernels>(
        &self,
        k: &K,
        cb: &CodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [f32],
    ) {
        let mut x = [[0.0f32; BLOCK]; H];
        for (pts, outs) in points.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
            let n = pts.len().min(outs.len());
            self.layer1_block(cb, pts, &mut x);
            self.forward_block(k, &mut x, n, None, outs);
        }
    }

    /// Values and gradients for a batch of points sharing one code, `T` outputs a tile (see
    /// [`Mlp::forward_inline`]).
    ///
    /// For each `i < n` (the shortest of the slices given): `out[i]` gets `f` and `df/dp`;
    /// with `dz = Some(..)`, `dz[i]` gets `df/dz` (`L` values) from the same pass.
    #[inline(always)]
    pub fn backward_inline<const T: usize>(
        &self,
        cb: &CodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; L]]>,
        scratch: &mut Scratch<H>,
    ) {
        self.backward_with(&Tiled::<T>, cb, points, out, dz, scratch);
    }

    /// [`Mlp::backward_inline`] on the products of `k` (as [`Mlp::forward_with`]).
    #[inline(always)]
    pub fn backward_with<K: F32Kernels>(
        &self,
        k: &K,
        cb: &CodeBias<H>,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; L]]>,
        scratch: &mut Scratch<H>,
    ) {
        let mut x = [[0.0f32; BLOCK]; H];
        // Always inlined, like the function: called from two target-feature contexts (AVX2 and
        // AVX-512), an outlined closure would be compiled for the baseline.
        for_each_grad_block(
            points,
            out,
            dz,
            #[inline(always)]
            |pts, outs, dzs| {
                let n = pts.len();
                self.layer1_block(cb, pts, &mut x);
                let mut vals = [0.0f32; BLOCK];
                self.forward_block(k, &mut x, n, Some(&mut scratch.act), &mut vals);
                self.backward_block(k, scratch, n);
                // scratch.g now holds df/d(layer-1 pre-activation), unit-major; df/dp = W1p g,
                // `j` ascending, the three axes interleaved (independent chains).
                let mut dp = [[0.0f32; BLOCK]; 3];
                let [wx, wy, wz] = &self.w1p;
                let weights = wx.iter().zip(wy.iter()).zip(wz.iter());
                for (gj, ((&a, &b), &c)) in scratch.g.iter().zip(weights) {
                    let [dx, dy, dzp] = &mut dp;
                    for (((sx, sy), sz), &gv) in dx
                        .iter_mut()
                        .zip(dy.iter_mut())
                        .zip(dzp.iter_mut())
                        .zip(gj.iter())
                    {
                        *sx += a * gv;
                        *sy += b * gv;
                        *sz += c * gv;
                    }
                }
                let [dx, dy, dzp] = &dp;
                for ((((o, &v), &gx), &gy), &gz) in outs
                    .iter_mut()
                    .zip(vals.iter())
                    .zip(dx.iter())
                    .zip(dy.iter())
                    .zip(dzp.iter())
                {
                    *o = SdfGrad {
                        sdf: v,
                        dp: [gx, gy, gz],
                    };
                }
                if let Some(dzs) = dzs {
                    self.code_grad_block(k, scratch, dzs);
                }
            },
        );
    }

    /// df/dz = W1z g for the block's points: the transposed product over the code rows.
    #[inline(always)]
    fn code_grad_block<K: F32Kernels>(&self, k: &K, scratch: &Scratch<H>, dzs: &mut [[f32; L]]) {
        let mut dzt = [[0.0f32; BLOCK]; L];
        k.transposed_block(&self.w1z, &scratch.g, &mut dzt);
        for (k, row) in dzt.iter().enumerate() {
            for (d, &a) in dzs.iter_mut().zip(row.iter()) {
                if let Some(slot) = d.get_mut(k) {
                    *slot = a;
                }
            }
        }
    }

    /// Back-propagates from the output to layer 1's pre-activation, leaving it in `scratch.g`.
    #[inline(always)]
    fn backward_block<K: F32Kernels>(&self, k: &K, scratch: &mut Scratch<H>, n: usize) {
        let Scratch { act, g, g2 } = scratch;
        // df/d(pre-activation of layer 4) = w5 * relu'(a4); lanes past the block are zero.
        for ((gj, &w5j), aj) in g.iter_mut().zip(self.w5.iter()).zip(act[3].iter()) {
            for (p, (gp, &a)) in gj.iter_mut().zip(aj.iter()).enumerate() {
                *gp = if p < n && a > 0.0 { w5j } else { 0.0 };
            }
        }
        // Through layers 4, 3, 2: g_in[i] = relu'(a_in[i]) * sum_j w[i][j] g_out[j].
        for layer in [2usize, 1, 0] {
            let (Some(w), Some(a_in)) = (self.w.get(layer), act.get(layer)) else {
                return;
            };
            k.transposed_block(w, g, g2);
            for (gi, ai) in g2.iter_mut().zip(a_in.iter()) {
                for (gp, &a) in gi.iter_mut().zip(ai.iter()) {
                    *gp = relu_grad(*gp, a);
                }
            }
            core::mem::swap(g, g2);
        }
    }

    /// Value and df/dp at one point (df/dz into `dz` when given).
    pub fn sdf_grad(
        &self,
        cb: &CodeBias<H>,
        p: [f32; 3],
        dz: Option<&mut [f32; L]>,
        scratch: &mut Scratch<H>,
    ) -> SdfGrad {
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }];
        match dz {
            Some(d) => {
                let mut one = [[0.0f32; L]];
                self.backward_inline::<TILE>(cb, &[p], &mut out, Some(&mut one), scratch);
                *d = one[0];
            }
            None => self.backward_inline::<TILE>(cb, &[p], &mut out, None, scratch),
        }
        out[0]
    }
}

/// A block's values for each of `H` units, unit-major (`x[unit][lane]`): every inner loop runs
/// over the `BLOCK` lanes of one unit, contiguous, so it fills a vector register of any width.
pub type Lanes<const H: usize> = [[f32; BLOCK]; H];

/// Outputs (or rows of the transposed product) computed together by [`dense_block`] and
/// [`transposed_block`] on the baseline: `TILE` rows of `BLOCK` lanes stay in registers while
/// the weights stream past once, in independent accumulator chains so the adds pipeline.
/// Four: with 128-bit vectors (two a row of lanes) the tile fills eight registers.
pub const TILE: usize = 4;

/// The tile for 256-bit vectors (one a row of lanes): eight chains, enough to hide the add
/// latency, in half of the sixteen registers (`cargo bench -p sdftrack-tests --bench
/// decoder`: 1.3x the AVX2 backward of [`TILE`]; on SSE2 it spills and is slower).
pub const WIDE_TILE: usize = 8;

/// The two f32 products the decoder spends its time in, as a shell may replace them (the
/// host's AVX-512 kernels, `sdftrack_log::accel`); [`Tiled`] runs this module's portable
/// ones. An implementation must give the portable bits for every input: each sum in the
/// same order (from the bias or from `+0`, inputs ascending, a multiply then an add, never
/// fused), leaving out only terms that are `+-0` ([`live_rows`] has why those keep the bits).
pub trait F32Kernels {
    /// [`dense_block`]: `y[j][p] = b[j] + sum_i relu(x[i][p]) w[i][j]`.
    fn dense_block<const H: usize>(
        &self,
        w: &[[f32; H]; H],
        b: &[f32; H],
        x: &Lanes<H>,
        y: &mut Lanes<H>,
    );
    /// [`transposed_block`]: `g_in[i][p] = sum_j w[i][j] g[j][p]`.
    fn transposed_block<const N: usize, const H: usize>(
        &self,
        w: &[[f32; H]; N],
        g: &Lanes<H>,
        g_in: &mut [[f32; BLOCK]; N],
    );
}

/// The portable kernels of this module, `T` outputs a tile ([`TILE`], [`WIDE_TILE`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Tiled<const T: usize>;

impl<const T: usize> F32Kernels for Tiled<T> {
    #[inline(always)]
    fn dense_block<const H: usize>(
        &self,
        w: &[[f32; H]; H],
        b: &[f32; H],
        x: &Lanes<H>,
        y: &mut Lanes<H>,
    ) {
        dense_block::<H, T>(w, b, x, y);
    }
    #[inline(always)]
    fn transposed_block<const N: usize, const H: usize>(
        &self,
        w: &[[f32; H]; N],
        g: &Lanes<H>,
        g_in: &mut [[f32; BLOCK]; N],
    ) {
        transposed_block::<N, H, T>(w, g, g_in);
    }
}

/// `y[j][p] = b[j] + sum_i relu(x[i][p]) w[i][j]` for every lane `p` of the block, `i`
/// ascending: the same order as [`axpy`], register-tiled over `T` outputs. Inputs that are
/// zero in every lane (units off for the whole block, about a third of them on a tracked
/// object's points) are left out of the sums: see [`live_rows`] for why no bit changes.
#[inline(always)]
pub fn dense_block<const H: usize, const T: usize>(
    w: &[[f32; H]; H],
    b: &[f32; H],
    x: &Lanes<H>,
    y: &mut Lanes<H>,
) {
    let mut h = [[0.0f32; BLOCK]; H];
    let mut rows = [0usize; H];
    let live = live_inputs(x, &mut h, &mut rows);
    let inputs = || rows.iter().zip(h.iter()).take(live);
    let mut outs = y.chunks_exact_mut(T);
    let mut biases = b.chunks_exact(T);
    for (j0, (yt, bt)) in (&mut outs).zip(&mut biases).enumerate() {
        let mut acc = [[0.0f32; BLOCK]; T];
        for (a, &bv) in acc.iter_mut().zip(bt.iter()) {
            *a = [bv; BLOCK];
        }
        for (&i, hi) in inputs() {
            let Some(row) = w.get(i) else { continue };
            let wt = tile::<H, T>(row, j0 * T);
            for (a, &wv) in acc.iter_mut().zip(wt.iter()) {
                for (av, &hv) in a.iter_mut().zip(hi.iter()) {
                    *av += hv * wv;
                }
            }
        }
        for (dst, a) in yt.iter_mut().zip(acc.iter()) {
            *dst = *a;
        }
    }
    // Outputs past the last whole tile (H not a multiple of T), same order.
    let rest = outs.into_remainder();
    let first = H.wrapping_sub(rest.len());
    for ((j, yj), &bj) in (first..).zip(rest.iter_mut()).zip(biases.remainder()) {
        let mut acc = [bj; BLOCK];
        for (&i, hi) in inputs() {
            let wv = w.get(i).and_then(|row| row.get(j)).copied().unwrap_or(0.0);
            for (av, &hv) in acc.iter_mut().zip(hi.iter()) {
                *av += hv * wv;
            }
        }
        *yj = acc;
    }
}

/// The inputs of a forward product after the ReLU, packed: `h[k]` is `relu(x[rows[k]])` for
/// `k <` the count returned, the inputs with a positive lane in ascending order (every
/// input where [`SKIP_OFF_UNITS`] is off). [`live_rows`] has why leaving the others out
/// keeps the bits.
#[inline(always)]
pub fn live_inputs<const H: usize>(x: &Lanes<H>, h: &mut Lanes<H>, rows: &mut [usize; H]) -> usize {
    let mut live = 0;
    for (i, xi) in x.iter().enumerate() {
        let (Some(hk), Some(rk)) = (h.get_mut(live), rows.get_mut(live)) else {
            break;
        };
        let mut on = false;
        for (hv, &xv) in hk.iter_mut().zip(xi.iter()) {
            *hv = relu(xv);
            on |= xv > 0.0;
        }
        *rk = i;
        live += usize::from(on || !SKIP_OFF_UNITS);
    }
    live
}

/// Whether the kernels leave out the units off for a whole block ([`live_rows`]). Not in
/// wasm32: there the page's `fast` tracker ran at 46 frames/s with it and 79 without (Node,
/// the same machine), where x86-64 (SSE2 and AVX2) and the Cortex-M4F run faster with it.
/// With every row live the loops are the dense ones, in the same order: the same bits.
pub const SKIP_OFF_UNITS: bool = !cfg!(target_arch = "wasm32");

/// The rows of `g` with a nonzero lane, ascending, into `rows`; returns how many.
///
/// The sparse kernels add only these rows' products. A row that is zero in every lane
/// contributes `w * 0 = +-0` to each sum, and `s + (+-0)` is `s` for any `s` that is not
/// `-0`. A sum of the transposed product starts from `+0`, and a round-to-nearest sum of
/// finite floats is `-0` only when both terms are, so it is never `-0`. A forward sum starts
/// from its bias and can only be `-0` when the bias is, which flips at most the sign of a
/// zero pre-activation: the ReLU and the `a > 0` masks, its only readers, see both zeros
/// alike. So with finite weights (a loaded model's are checked) the results keep every bit
/// of the dense sums, on every target.
#[inline(always)]
pub fn live_rows<const H: usize>(g: &Lanes<H>, rows: &mut [usize; H]) -> usize {
    let mut live = 0;
    for (j, gj) in g.iter().enumerate() {
        let Some(slot) = rows.get_mut(live) else {
            break;
        };
        *slot = j;
        let on = gj.iter().fold(false, |on, &v| on | (v != 0.0));
        live += usize::from(on || !SKIP_OFF_UNITS);
    }
    live
}

/// `g_in[i][p] = sum_j w[i][j] g[j][p]`, `j` ascending, `T` rows at a time; the rows of
/// `g` that are zero in every lane (units off for the whole block) are skipped
/// ([`live_rows`]: the same bits).
#[inline(always)]
pub fn transposed_block<const N: usize, const H: usize, const T: usize>(
    w: &[[f32; H]; N],
    g: &Lanes<H>,
    g_in: &mut [[f32; BLOCK]; N],
) {
    let mut rows = [0usize; H];
    let live = live_rows(g, &mut rows);
    let live_g = || rows.iter().take(live).filter_map(|&j| Some((j, g.get(j)?)));
    let mut tiles = w.chunks_exact(T);
    let mut outs = g_in.chunks_exact_mut(T);
    for (wr, out) in (&mut tiles).zip(&mut outs) {
        let mut acc = [[0.0f32; BLOCK]; T];
        for (j, gj) in live_g() {
            for (a, row) in acc.iter_mut().zip(wr.iter()) {
                let wij = row.get(j).copied().unwrap_or(0.0);
                for (av, &gv) in a.iter_mut().zip(gj.iter()) {
                    *av += wij * gv;
                }
            }
        }
        for (o, a) in out.iter_mut().zip(acc.iter()) {
            *o = *a;
        }
    }
    for (row, o) in tiles
        .remainder()
        .iter()
        .zip(outs.into_remainder().iter_mut())
    {
        let mut acc = [0.0f32; BLOCK];
        for (j, gj) in live_g() {
            let wij = row.get(j).copied().unwrap_or(0.0);
            for (av, &gv) in acc.iter_mut().zip(gj.iter()) {
                *av += wij * gv;
            }
        }
        *o = acc;
    }
}

#[inline(always)]
fn tile<const H: usize, const T: usize>(row: &[f32; H], j0: usize) -> [f32; T] {
    let mut t = [0.0f32; T];
    if let Some(s) = row.get(j0..j0 + T) {
        t.copy_from_slice(s);
    }
    t
}

/// `acc[j] += a * x[j]`, one accumulator per output.
#[inline(always)]
fn axpy<const H: usize>(acc: &mut [f32; H], a: f32, x: &[f32; H]) {
    for (y, &xv) in acc.iter_mut().zip(x.iter()) {
        *y += a * xv;
    }
}
