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

/// The integer kernels the int8 decoder spends its time in, as a shell may replace them
/// (the host's AVX2 kernels and the browser's wasm SIMD ones, `sdftrack_log::accel`). Each
/// method's default is the portable kernel of this module ([`Portable`] takes them all).
/// Integer sums are exact, so any implementation that adds the same products gives the same
/// bits; each must equal the default for every block length `n <= BLOCK`, the tests of the
/// shell check that.
pub trait IntKernels {
    /// `acc[p][j] = bias[j] + sum_i x[p][i] * w[i][j]` for the first `n` points (the forward
    /// layers, [`matvec_block`]).
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(
        &self,
        w: &[[i8; H]; N],
        bias: &[i32; H],
        x: &[[i16; N]; BLOCK],
        n: usize,
        acc: &mut [[i32; H]; BLOCK],
    ) {
        matvec_block(w, bias, x, n, acc);
    }
    /// `out[p][i] = sum_j w[i][j] * g[p][j]` for the first `n` points (the backward pass's
    /// transposed products, [`dot_block`]).
    #[inline(always)]
    fn dot_block<const N: usize, const H: usize>(
        &self,
        w: &[[i8; H]; N],
        g: &[[i16; H]; BLOCK],
        n: usize,
        out: &mut [[i32; N]; BLOCK],
    ) {
        dot_block(w, g, n, out);
    }
    /// [`requant_block`]: each accumulator requantised and clamped to `+-qmax`; with a `mask`
    /// (the backward pass), [`requant_masked_block`]: zero where the forward pre-activation
    /// was not positive.
    #[inline(always)]
    fn requant_block<const H: usize>(
        &self,
        acc: &[[i32; H]; BLOCK],
        req: &[Requant; H],
        qmax: i16,
        mask: Option<&[[i16; H]; BLOCK]>,
        n: usize,
        y: &mut [[i16; H]; BLOCK],
    ) {
        match mask {
            None => requant_block(acc, req, qmax, n, y),
            Some(m) => requant_masked_block(acc, req, qmax, m, n, y),
        }
    }
    /// [`dz_product_block`]: the f32 product of the dequantised df/dz path. Not an integer
    /// kernel, but the int8 decoder's: the same bits need the same order, each sum from 0
    /// over `j` ascending, a multiply and then an add (no FMA).
    #[inline(always)]
    fn dz_product<const L: usize, const H: usize>(
        &self,
        w1z: &[[i8; H]; L],
        h: &[[f32; BLOCK]; H],
        dz: &mut [[f32; L]],
    ) {
        dz_product_block(w1z, h, dz);
    }
}

/// The kernels of this module, portable Rust that the compiler vectorises for its target.
#[derive(Debug, Clone, Copy, Default)]
pub struct Portable;

impl IntKernels for Portable {}

/// `acc[p][j] = bias[j] + sum_i x[p][i] * w[i][j]` for the first `n` points of a block.
///
/// `w` is input-major (`w[i][j]`: input `i`, output `j`), so row `i` is read once per block
/// and the inner loop is a widening multiply-add over `j`. Zero inputs (most of them after a
/// ReLU) are skipped, which changes nothing in exact integer arithmetic.
#[inline]
pub fn matvec_block<const N: usize, const H: usize>(
    w: &[[i8; H]; N],
    bias: &[i32; H],
    x: &[[i16; N]; BLOCK],
    n: usize,
    acc: &mut [[i32; H]; BLOCK],
) {
    for a in acc.iter_mut().take(n) {
        *a = *bias;
    }
    for (i, row) in w.iter().enumerate() {
        for (a, xp) in acc.iter_mut().zip(x.iter()).take(n) {
            let xv = i32::from(xp.get(i).copied().unwrap_or(0));
            if xv == 0 {
                continue;
            }
            for (aj, &wj) in a.iter_mut().zip(row.iter()) {
                *aj = aj.wrapping_add(xv * i32::from(wj));
            }
        }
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

/// `out[p][i] = sum_j w[i][j] * g[p][j]`: the transposed product of the backward pass, one
/// dot product per (input, point) over a contiguous weight row.
#[inline]
pub fn dot_block<const N: usize, const H: usize>(
    w: &[[i8; H]; N],
    g: &[[i16; H]; BLOCK],
    n: usize,
    out: &mut [[i32; N]; BLOCK],
) {
    for (i, row) in w.iter().enumerate() {
        for (o, gp) in out.iter_mut().zip(g.iter()).take(n) {
            if let Some(slot) = o.get_mut(i) {
                *slot = dot(row, gp);
            }
        }
    }
}

/// `y[p][j] = clamp(requant(acc[p][j], req[j]), -qmax, qmax)` for the first `n` points.
#[inline]
pub fn requant_block<const H: usize>(
    acc: &[[i32; H]; BLOCK],
    req: &[Requant; H],
    qmax: i16,
    n: usize,
    y: &mut [[i16; H]; BLOCK],
) {
    for (yp, ap) in y.iter_mut().zip(acc.iter()).take(n) {
        for ((yj, &aj), &r) in yp.iter_mut().zip(ap.iter()).zip(req.iter()) {
            *yj = requant_clamp(aj, r, qmax);
        }
    }
}

/// Like [`requant_block`], but zero where the forward pre-activation `mask[p][j]` was not
/// positive (the ReLU's derivative), for the backward pass.
#[inline]
pub fn requant_masked_block<const H: usize>(
    acc: &[[i32; H]; BLOCK],
    req: &[Requant; H],
    qmax: i16,
    mask: &[[i16; H]; BLOCK],
    n: usize,
    y: &mut [[i16; H]; BLOCK],
) {
    for ((yp, ap), mp) in y.iter_mut().zip(acc.iter()).zip(mask.iter()).take(n) {
        for (((yj, &aj), &r), &m) in yp.iter_mut().zip(ap.iter()).zip(req.iter()).zip(mp.iter()) {
            *yj = if m > 0 { requant_clamp(aj, r, qmax) } else { 0 };
        }
    }
}

/// `x[p][j] = max(y[p][j], 0)`: the ReLU on quantised pre-activations.
#[inline]
pub fn relu_block<const H: usize>(y: &[[i16; H]; BLOCK], n: usize, x: &mut [[i16; H]; BLOCK]) {
    for (xp, yp) in x.iter_mut().zip(y.iter()).take(n) {
        for (xj, &yj) in xp.iter_mut().zip(yp.iter()) {
            *xj = yj.max(0);
        }
    }
}

/// Code rows of the f32 df/dz product computed together (independent accumulator chains).
const DZ_ROWS: usize = 4;

/// `dz[p][k] = sum_j f32(w1z[k][j]) * h[j][p]` for the first `dz.len()` points: `h` is
/// unit-major (`h[unit][point]`) so the inner loop runs over the block's points; each sum
/// starts at 0 and adds `j` ascending.
#[inline]
pub fn dz_product_block<const L: usize, const H: usize>(
    w1z: &[[i8; H]; L],
    h: &[[f32; BLOCK]; H],
    dz: &mut [[f32; L]],
) {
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
