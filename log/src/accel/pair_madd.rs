//! The int8 decoder's two products on a 128-bit vector unit with a pairwise multiply-add (two
//! int16 x int16 products summed into one int32 lane): `pmaddwd` on the x86-64 baseline
//! (`sse2.rs`), `i32x4.dot_i16x8_s` in the browser build (`simd128.rs`). The products are
//! written once here, on the two units' instructions under common names: the ones that map
//! one to one are imported under those names, and each unit's file writes the three that
//! do not (`widen_i8`, `interleave_low_i16`, `sum_i32x4`).
//!
//! Integer sums are exact and bounded inside `i32` (the module docs of the core's quantised
//! decoder), so these give the portable kernels' bits whatever order they add in; `tests.rs`
//! (SSE2) and the page's kernel check (`wasm/src/kernel_check.rs`) compare them with the
//! portable kernels on every block length.
#![allow(unsafe_code)]

#[cfg(target_arch = "wasm32")]
use sdftrack_core::model::quant::Requantise;
use sdftrack_core::model::quant::{Dot, IntKernels, Matvec, Portable};
use sdftrack_core::model::BLOCK;

use super::live::live_pairs;

#[cfg(target_arch = "x86_64")]
use super::sse2::{interleave_low_i16, sum_i32x4, widen_i8};
#[cfg(target_arch = "x86_64")]
use core::arch::x86_64::{
    _mm_add_epi32 as add_i32x4, _mm_loadu_si128 as load, _mm_madd_epi16 as madd_i16x8,
    _mm_set1_epi32 as splat_i32x4, _mm_setzero_si128 as zero, _mm_storeu_si128 as store,
};

#[cfg(target_arch = "wasm32")]
use super::simd128::{interleave_low_i16, sum_i32x4, widen_i8, zero};
#[cfg(target_arch = "wasm32")]
use core::arch::wasm32::{
    i32x4_add as add_i32x4, i32x4_dot_i16x8 as madd_i16x8, i32x4_splat as splat_i32x4,
    v128_load as load, v128_store as store,
};

/// The int8 model's integer kernels at the baseline level of the targets with a 128-bit unit
/// (SSE2 is part of x86-64; the browser build enables `simd128`): the two products of this
/// module and, in the browser build, the requantisation of `simd128.rs`. The rest are the
/// core's portable kernels: SSE2 has neither per-lane shifts nor a signed 32 x 32 -> 64-bit
/// multiply for the requantisation, and the f32 df/dz product is already vectorised across
/// the block's points.
#[derive(Debug, Clone, Copy, Default)]
pub struct BaselineInt;

impl IntKernels for BaselineInt {
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(&self, op: Matvec<'_, N, H>) {
        matvec(op);
    }

    #[inline(always)]
    fn dot_block<const N: usize, const H: usize>(&self, op: Dot<'_, N, H>) {
        dot(op);
    }

    #[cfg(target_arch = "wasm32")]
    #[inline(always)]
    fn requant_block<const H: usize>(&self, op: Requantise<'_, H>) {
        super::simd128::requant(op);
    }
}

/// The forward product, four outputs at a time for all the block's points (one accumulator
/// each), over the block's live inputs in pairs ([`live_pairs`]): the weight rows of a pair
/// are widened and interleaved once per four outputs, and each point's input pair is one
/// 32-bit broadcast. Widths `H` that are not a multiple of 4 take the portable kernel.
///
/// Points `n..BLOCK` are computed from whatever their rows hold and not stored.
#[inline(always)]
fn matvec<const N: usize, const H: usize>(op: Matvec<'_, N, H>) {
    if !H.is_multiple_of(4) {
        return Portable.matvec_block(op);
    }
    let Matvec { w, bias, x, n, acc } = op;
    let mut rows = [(0usize, 0usize); N];
    let mut values = [[0i32; N]; BLOCK];
    let pairs = live_pairs(x, n, &mut rows, &mut values);
    // SAFETY (every load and store): `jc + 4 <= H` (a multiple of 4), the rows of `rows` are
    // below `N` and `k < pairs <= N`, so each stays inside its array.
    unsafe {
        for jc in (0..H).step_by(4) {
            let mut a = [load(bias.as_ptr().add(jc).cast()); BLOCK];
            for (k, &(i0, i1)) in rows.iter().enumerate().take(pairs) {
                let r0 = widen_i8(w.as_ptr().add(i0).cast::<i8>().add(jc), 4);
                let r1 = widen_i8(w.as_ptr().add(i1).cast::<i8>().add(jc), 4);
                let wv = interleave_low_i16(r0, r1);
                for (ap, vp) in a.iter_mut().zip(values.iter()) {
                    let pair = *vp.as_ptr().add(k);
                    *ap = add_i32x4(*ap, madd_i16x8(splat_i32x4(pair), wv));
                }
            }
            for (ap, out) in a.iter().zip(acc.iter_mut()).take(n) {
                store(out.as_mut_ptr().add(jc).cast(), *ap);
            }
        }
    }
}

/// The backward pass's transposed product: one weight row at a time, widened eight entries
/// at a time and multiplied into all the block's gradients (one accumulator each), then each
/// point's four lanes summed. Rows `H` long that are not a multiple of 8 take the portable
/// kernel.
#[inline(always)]
fn dot<const N: usize, const H: usize>(op: Dot<'_, N, H>) {
    if !H.is_multiple_of(8) {
        return Portable.dot_block(op);
    }
    let Dot { w, g, n, out, .. } = op;
    for (i, row) in w.iter().enumerate() {
        // SAFETY: `jc + 8 <= H` (a multiple of 8), so the loads stay inside the weight row
        // and each point's gradient row.
        unsafe {
            let mut a = [zero(); BLOCK];
            for jc in (0..H).step_by(8) {
                let wv = widen_i8(row.as_ptr().add(jc), 8);
                for (ap, gp) in a.iter_mut().zip(g.iter()) {
                    *ap = add_i32x4(*ap, madd_i16x8(wv, load(gp.as_ptr().add(jc).cast())));
                }
            }
            for (o, ap) in out.iter_mut().zip(a.iter()).take(n) {
                o[i] = sum_i32x4(*ap);
            }
        }
    }
}
