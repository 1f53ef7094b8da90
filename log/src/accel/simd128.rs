//! The int8 decoder's products in wasm's 128-bit SIMD (the browser build enables `simd128`):
//! `i32x4.dot_i16x8_s` (two int16 x int16 products summed into one int32 lane) where the
//! compiler's vectorisation of the portable forward product multiplies 32-bit lanes.
//!
//! As on AVX2 (`int8.rs`): integer sums are exact and bounded inside `i32`, so the order
//! cannot change a bit. The requantisation stays portable (it shifts every channel by its own
//! amount, and wasm's SIMD shifts all lanes alike), and so does the f32 df/dz product (already
//! vectorised across the block's points). The web tests compare the page's int8 poses with the native ones bit
//! for bit.

use core::arch::wasm32::*;
use sdftrack_core::model::quant::{IntKernels, Portable};
use sdftrack_core::model::BLOCK;

/// The simd128 kernels (only compiled where `simd128` is enabled, so always valid to run).
#[derive(Debug, Clone, Copy)]
pub struct Simd128Int;

/// Four int8 weights at `row[j..j + 4]` and four of `next[j..j + 4]`, interleaved and widened
/// to eight int16: the pairs of four outputs.
#[inline(always)]
fn pairs(row: &[i8], next: &[i8], j: usize) -> v128 {
    let a: [i8; 4] = core::array::from_fn(|t| row.get(j + t).copied().unwrap_or(0));
    let b: [i8; 4] = core::array::from_fn(|t| next.get(j + t).copied().unwrap_or(0));
    i16x8(
        a[0].into(),
        b[0].into(),
        a[1].into(),
        b[1].into(),
        a[2].into(),
        b[2].into(),
        a[3].into(),
        b[3].into(),
    )
}

impl IntKernels for Simd128Int {
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(
        &self,
        w: &[[i8; H]; N],
        bias: &[i32; H],
        x: &[[i16; N]; BLOCK],
        n: usize,
        acc: &mut [[i32; H]; BLOCK],
    ) {
        if !H.is_multiple_of(4) {
            return Portable.matvec_block(w, bias, x, n, acc);
        }
        let zero = [0i8; H];
        for jc in (0..H).step_by(4) {
            let b = i32x4(bias[jc], bias[jc + 1], bias[jc + 2], bias[jc + 3]);
            let mut a = [b; BLOCK];
            for k in (0..N).step_by(2) {
                let next = w.get(k + 1).unwrap_or(&zero);
                let wv = pairs(&w[k], next, jc);
                for (ap, xp) in a.iter_mut().zip(x.iter()) {
                    let x0 = xp[k];
                    let x1 = xp.get(k + 1).copied().unwrap_or(0);
                    let pair = i16x8(x0, x1, x0, x1, x0, x1, x0, x1);
                    *ap = i32x4_add(*ap, i32x4_dot_i16x8(pair, wv));
                }
            }
            for (ap, out) in a.iter().zip(acc.iter_mut()).take(n) {
                out[jc] = i32x4_extract_lane::<0>(*ap);
                out[jc + 1] = i32x4_extract_lane::<1>(*ap);
                out[jc + 2] = i32x4_extract_lane::<2>(*ap);
                out[jc + 3] = i32x4_extract_lane::<3>(*ap);
            }
        }
    }

    #[inline(always)]
    fn dot_block<const N: usize, const H: usize>(
        &self,
        w: &[[i8; H]; N],
        g: &[[i16; H]; BLOCK],
        n: usize,
        out: &mut [[i32; N]; BLOCK],
    ) {
        if !H.is_multiple_of(8) {
            return Portable.dot_block(w, g, n, out);
        }
        for (i, row) in w.iter().enumerate() {
            let mut a = [i32x4_splat(0); BLOCK];
            for jc in (0..H).step_by(8) {
                let r: [i8; 8] = core::array::from_fn(|t| row[jc + t]);
                let wv = i16x8(
                    r[0].into(),
                    r[1].into(),
                    r[2].into(),
                    r[3].into(),
                    r[4].into(),
                    r[5].into(),
                    r[6].into(),
                    r[7].into(),
                );
                for (ap, gp) in a.iter_mut().zip(g.iter()) {
                    let gv = i16x8(
                        gp[jc],
                        gp[jc + 1],
                        gp[jc + 2],
                        gp[jc + 3],
                        gp[jc + 4],
                        gp[jc + 5],
                        gp[jc + 6],
                        gp[jc + 7],
                    );
                    *ap = i32x4_add(*ap, i32x4_dot_i16x8(wv, gv));
                }
            }
            for (o, ap) in out.iter_mut().zip(a.iter()).take(n) {
                o[i] = i32x4_extract_lane::<0>(*ap)
                    .wrapping_add(i32x4_extract_lane::<1>(*ap))
                    .wrapping_add(i32x4_extract_lane::<2>(*ap))
                    .wrapping_add(i32x4_extract_lane::<3>(*ap));
            }
        }
    }
    // The requantisation and the f32 df/dz product: the portable defaults.
}
