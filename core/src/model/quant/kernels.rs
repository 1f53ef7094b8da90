//! The optimised integer kernels: blocks of points, each weight row loaded once per block,
//! `i32` accumulators, inner loops over contiguous arrays so they auto-vectorise.
//!
//! Integer addition is associative, so the order the compiler picks for a vectorised loop
//! cannot change a result: every kernel here equals the scalar `i64` reference
//! (`reference.rs`) bit for bit, which the tests check. Accumulation uses wrapping adds only
//! so there is no overflow-panic path; the module docs prove no wrap can happen for a
//! validated model.

use super::fixed::{requant_clamp, Requant};
use crate::model::BLOCK;

/// One row per point of a block.
pub type Rows<T, const W: usize> = [[T; W]; BLOCK];

/// The operands of a forward product ([`matvec_block`]):
/// `acc[p][j] = bias[j] + sum_i x[p][i] * w[i][j]` for the first `n` points.
pub struct Matvec<'a, const N: usize, const H: usize> {
    /// Input-major: `w[i][j]` weighs input `i` into output `j`.
    pub w: &'a [[i8; H]; N],
    /// The layer's bias, at the accumulators' scale.
    pub bias: &'a [i32; H],
    /// The quantised inputs, one row per point.
    pub x: &'a Rows<i16, N>,
    /// The points of the block in use (`<= BLOCK`).
    pub n: usize,
    /// The accumulators written.
    pub acc: &'a mut Rows<i32, H>,
}

impl<'a, const N: usize, const H: usize> Matvec<'a, N, H> {
    /// The operands in the order of the formula.
    #[inline(always)]
    pub fn new(
        w: &'a [[i8; H]; N],
        bias: &'a [i32; H],
        x: &'a Rows<i16, N>,
        n: usize,
        acc: &'a mut Rows<i32, H>,
    ) -> Self {
        Self { w, bias, x, n, acc }
    }
}

/// The operands of a transposed product ([`dot_block`], the backward pass):
/// `out[p][i] = sum_j w[i][j] * g[p][j]` for the first `n` points.
pub struct Dot<'a, const N: usize, const H: usize> {
    /// The layer's weights, input-major as in [`Matvec`].
    pub w: &'a [[i8; H]; N],
    /// The gradient at the layer's outputs, one row per point.
    pub g: &'a Rows<i16, H>,
    /// The points of the block in use.
    pub n: usize,
    /// The gradient at the layer's inputs, unscaled.
    pub out: &'a mut Rows<i32, N>,
    /// Where given, `out[p][i]` is read only where `needed[p][i] > 0`: the caller masks the
    /// rest (the ReLU of the layer's input), so a kernel may leave any value there, and skip
    /// a row `i` that no point needs.
    pub needed: Option<&'a Rows<i16, N>>,
}

impl<'a, const N: usize, const H: usize> Dot<'a, N, H> {
    /// The operands in the order of the formula (every output needed).
    #[inline(always)]
    pub fn new(
        w: &'a [[i8; H]; N],
        g: &'a Rows<i16, H>,
        n: usize,
        out: &'a mut Rows<i32, N>,
    ) -> Self {
        Self {
            w,
            g,
            n,
            out,
            needed: None,
        }
    }

    /// The same product, of which the caller reads `out[p][i]` only where `needed[p][i] > 0`.
    #[inline(always)]
    pub fn needed_where(self, needed: &'a Rows<i16, N>) -> Self {
        Self {
            needed: Some(needed),
            ..self
        }
    }
}

/// The operands of a requantisation ([`requant_block`]): each accumulator requantised by its
/// channel's `req` and clamped to `+-qmax`, for the first `n` points.
pub struct Requantise<'a, const H: usize> {
    /// The accumulators.
    pub acc: &'a Rows<i32, H>,
    /// Each output channel's multiplier and shift.
    pub req: &'a [Requant; H],
    /// The activations' bound (a negative one clamps every value to it).
    pub qmax: i16,
    /// The backward pass's ReLU derivative: with it, zero where `mask[p][j]` (the forward
    /// pre-activation) is not positive.
    pub mask: Option<&'a Rows<i16, H>>,
    /// The points of the block in use.
    pub n: usize,
    /// The requantised activations written.
    pub y: &'a mut Rows<i16, H>,
}

impl<'a, const H: usize> Requantise<'a, H> {
    /// The operands in the order of the formula, `mask` before the point count.
    #[inline(always)]
    pub fn new(
        acc: &'a Rows<i32, H>,
        req: &'a [Requant; H],
        qmax: i16,
        mask: Option<&'a Rows<i16, H>>,
        n: usize,
        y: &'a mut Rows<i16, H>,
    ) -> Self {
        Self {
            acc,
            req,
            qmax,
            mask,
            n,
            y,
        }
    }
}

/// The operands of the f32 product of the dequantised df/dz path ([`dz_product_block`]):
/// `dz[p][k] = sum_j f32(w1z[k][j]) * h[j][p]` for the first `dz.len()` points.
pub struct DzProduct<'a, const L: usize, const H: usize> {
    /// The first layer's code weights, code-major (`w1z[k][j]`).
    pub w1z: &'a [[i8; H]; L],
    /// Unit-major (`h[unit][point]`), so the inner loop runs over the block's points.
    pub h: &'a [[f32; BLOCK]; H],
    /// df/dz of each point, written.
    pub dz: &'a mut [[f32; L]],
}

impl<'a, const L: usize, const H: usize> DzProduct<'a, L, H> {
    /// The operands in the order of the formula.
    #[inline(always)]
    pub fn new(w1z: &'a [[i8; H]; L], h: &'a [[f32; BLOCK]; H], dz: &'a mut [[f32; L]]) -> Self {
        Self { w1z, h, dz }
    }
}

/// The integer kernels the int8 decoder spends its time in, as a shell may replace them
/// (the host's AVX2 and SSE2 kernels and the browser's wasm SIMD ones,
/// `sdftrack_log::accel`). Each method's default is the portable kernel of this module
/// ([`Portable`] takes them all). Integer sums are exact, so any implementation that adds
/// the same products gives the same bits; each must equal the default for every block
/// length `n <= BLOCK`, the tests of the shell check that.
pub trait IntKernels {
    /// The forward layers' product, [`matvec_block`].
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(&self, op: Matvec<'_, N, H>) {
        matvec_block(op);
    }
    /// The backward pass's transposed products, [`dot_block`].
    #[inline(always)]
    fn dot_block<const N: usize, const H: usize>(&self, op: Dot<'_, N, H>) {
        dot_block(op);
    }
    /// The requantisation of a layer's accumulators, [`requant_block`].
    #[inline(always)]
    fn requant_block<const H: usize>(&self, op: Requantise<'_, H>) {
        requant_block(op);
    }
    /// [`dz_product_block`]: not an integer kernel, but the int8 decoder's: the same bits
    /// need the same order, each sum from 0 over `j` ascending, a multiply and then an add
    /// (no FMA).
    #[inline(always)]
    fn dz_product<const L: usize, const H: usize>(&self, op: DzProduct<'_, L, H>) {
        dz_product_block(op);
    }
}

/// The kernels of this module, portable Rust that the compiler vectorises for its target.
#[derive(Debug, Clone, Copy, Default)]
pub struct Portable;

impl IntKernels for Portable {}

/// [`Matvec`]: `acc[p][j] = bias[j] + sum_i x[p][i] * w[i][j]` for the first `n` points.
///
/// `w` is input-major, so the inner loop is a widening multiply-add over a row's `j`. Zero
/// inputs (most of them after a ReLU) are skipped, which changes nothing in exact integer
/// arithmetic; each point's nonzero inputs are taken two at a time ([`add_rows`]), so each
/// accumulator is loaded and stored once per two products (the Cortex-M4F keeps the
/// accumulators in memory: `cargo xtask m4-cycles`).
#[inline]
pub fn matvec_block<const N: usize, const H: usize>(op: Matvec<'_, N, H>) {
    let Matvec { w, bias, x, n, acc } = op;
    for (a, xp) in acc.iter_mut().zip(x.iter()).take(n) {
        *a = *bias;
        // Up to two (row, input) pairs waiting; a short last group is padded with a zero
        // input, whose products add nothing.
        let mut group = [(0usize, 0i32); 2];
        let mut len = 0;
        for (i, &xv) in xp.iter().enumerate() {
            if xv == 0 {
                continue;
            }
            if let Some(slot) = group.get_mut(len) {
                *slot = (i, i32::from(xv));
            }
            len += 1;
            if len == group.len() {
                add_rows(a, w, &group);
                len = 0;
            }
        }
        if len > 0 {
            group.iter_mut().skip(len).for_each(|g| *g = (0, 0));
            add_rows(a, w, &group);
        }
    }
}

/// `a[j] += x_0 * w[i_0][j] + x_1 * w[i_1][j]` for the two `(i_k, x_k)` of `group`.
#[inline(always)]
fn add_rows<const N: usize, const H: usize>(
    a: &mut [i32; H],
    w: &[[i8; H]; N],
    group: &[(usize, i32); 2],
) {
    let [(i0, x0), (i1, x1)] = *group;
    let (Some(r0), Some(r1)) = (w.get(i0), w.get(i1)) else {
        return;
    };
    for ((aj, &w0), &w1) in a.iter_mut().zip(r0.iter()).zip(r1.iter()) {
        *aj = aj
            .wrapping_add(x0 * i32::from(w0))
            .wrapping_add(x1 * i32::from(w1));
    }
}

/// Lanes of the dot-product kernel: separate partial sums let LLVM keep them in vector
/// registers (`pmaddwd` even on baseline SSE2); without them it keeps the loop scalar.
#[cfg(not(target_arch = "arm"))]
const LANES: usize = 16;
/// On 32-bit Arm (the Cortex-M4F) there are no vector registers and 13 general ones: 16
/// partial sums spill to the stack on every other multiply-add (seen in the profile of
/// `cargo xtask m4-cycles`), 4 stay in registers: 1.11x fewer cycles for the `embedded`
/// run. Integer sums are exact, so the lane count changes no bit.
#[cfg(target_arch = "arm")]
const LANES: usize = 4;

/// `sum_j a[j] * b[j]` in `i32`, as [`LANES`] interleaved partial sums added at the end.
#[inline(always)]
fn dot<const H: usize>(a: &[i8; H], b: &[i16; H]) -> i32 {
    let mut acc = [0i32; LANES];
    let mut ac = a.chunks_exact(LANES);
    let mut bc = b.chunks_exact(LANES);
    for (wa, gb) in (&mut ac).zip(&mut bc) {
        for ((s, &wv), &gv) in acc.iter_mut().zip(wa.iter()).zip(gb.iter()) {
            *s = s.wrapping_add(i32::from(i16::from(wv)) * i32::from(gv));
        }
    }
    // H not a multiple of LANES: the rest, one by one.
    let tail = ac
        .remainder()
        .iter()
        .zip(bc.remainder().iter())
        .fold(0i32, |s, (&wv, &gv)| {
            s.wrapping_add(i32::from(wv) * i32::from(gv))
        });
    acc.iter().fold(tail, |s, &v| s.wrapping_add(v))
}

/// [`Dot`]: `out[p][i] = sum_j w[i][j] * g[p][j]`, the transposed product of the backward
/// pass, one dot product per (input, point) over a contiguous weight row.
#[inline]
pub fn dot_block<const N: usize, const H: usize>(op: Dot<'_, N, H>) {
    let Dot { w, g, n, out, .. } = op;
    for (i, row) in w.iter().enumerate() {
        for (o, gp) in out.iter_mut().zip(g.iter()).take(n) {
            if let Some(slot) = o.get_mut(i) {
                *slot = dot(row, gp);
            }
        }
    }
}

/// [`Requantise`]: `y[p][j] = clamp(requant(acc[p][j], req[j]), -qmax, qmax)` for the
/// first `n` points; with a mask, 0 where `mask[p][j] <= 0`.
#[inline]
pub fn requant_block<const H: usize>(op: Requantise<'_, H>) {
    let (req, qmax) = (op.req, op.qmax);
    let rows = op.y.iter_mut().zip(op.acc.iter()).take(op.n);
    match op.mask {
        None => {
            for (yp, ap) in rows {
                for ((yj, &aj), &r) in yp.iter_mut().zip(ap.iter()).zip(req.iter()) {
                    *yj = requant_clamp(aj, r, qmax);
                }
            }
        }
        Some(mask) => {
            for ((yp, ap), mp) in rows.zip(mask.iter()) {
                let units = yp.iter_mut().zip(ap.iter()).zip(req.iter()).zip(mp.iter());
                for (((yj, &aj), &r), &m) in units {
                    *yj = if m > 0 { requant_clamp(aj, r, qmax) } else { 0 };
                }
            }
        }
    }
}

/// `x[p][j] = max(y[p][j], 0)`: the ReLU on quantised pre-activations.
#[inline]
pub fn relu_block<const H: usize>(y: &Rows<i16, H>, n: usize, x: &mut Rows<i16, H>) {
    for (xp, yp) in x.iter_mut().zip(y.iter()).take(n) {
        for (xj, &yj) in xp.iter_mut().zip(yp.iter()) {
            *xj = yj.max(0);
        }
    }
}

/// Code rows of the f32 df/dz product computed together (independent accumulator chains).
const DZ_ROWS: usize = 4;

/// [`DzProduct`]: `dz[p][k] = sum_j f32(w1z[k][j]) * h[j][p]` for the first `dz.len()`
/// points, each sum from 0 and `j` ascending.
#[inline]
pub fn dz_product_block<const L: usize, const H: usize>(op: DzProduct<'_, L, H>) {
    let DzProduct { w1z, h, dz } = op;
    // Four code rows at a time: independent accumulator chains, so the adds pipeline.
    for (c, rows) in w1z.chunks(DZ_ROWS).enumerate() {
        let k0 = c * DZ_ROWS;
        let mut acc = [[0.0f32; BLOCK]; DZ_ROWS];
        for (j, hj) in h.iter().enumerate() {
            for (a, row) in acc.iter_mut().zip(rows.iter()) {
                let wf = f32::from(row.get(j).copied().unwrap_or(0));
                for (av, &hv) in a.iter_mut().zip(hj.iter()) {
                    *av += wf * hv;
                }
            }
        }
        for (k, a) in (k0..).zip(acc.iter().take(rows.len())) {
            for (d, &v) in dz.iter_mut().zip(a.iter()) {
                if let Some(slot) = d.get_mut(k) {
                    *slot = v;
                }
            }
        }
    }
}
