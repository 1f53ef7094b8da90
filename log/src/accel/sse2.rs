//! The int8 decoder's two products on the x86-64 baseline (SSE2), written with `pmaddwd` (two
//! int16 x int16 products summed into one int32 lane) as on AVX2 (`int8.rs`), half as wide.
//! SSE2 has neither per-lane shifts nor a signed 32 x 32 -> 64-bit multiply, so the
//! requantisation and the f32 df/dz product stay portable here.
//!
//! Integer sums are exact and bounded inside `i32` (the module docs of the core's quantised
//! decoder), so these give the portable kernels' bits whatever order they add in; `tests.rs`
//! compares them on every block length.

use core::arch::x86_64::*;
use sdftrack_core::model::quant::{IntKernels, Portable};
use sdftrack_core::model::BLOCK;

/// The SSE2 kernels. SSE2 is part of x86-64, so they run on every x86-64 CPU.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sse2Int;

/// `n` int8 from `p` (`n` = 4 or 8, the rest of the register zero), sign-extended to int16:
/// SSE2 has no `pmovsxbw`, so each byte goes into the high half of a lane and is shifted down
/// arithmetically.
///
/// # Safety
/// `p` must be valid for reading `n` bytes.
#[inline(always)]
#[allow(unsafe_code)]
unsafe fn widen(p: *const i8, n: usize) -> __m128i {
    let v = if n == 4 {
        _mm_cvtsi32_si128(p.cast::<i32>().read_unaligned())
    } else {
        _mm_loadl_epi64(p.cast())
    };
    _mm_srai_epi16(_mm_unpacklo_epi8(v, v), 8)
}

impl IntKernels for Sse2Int {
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
        // Four outputs at a time for all eight points (eight accumulators), over the inputs in
        // pairs: the weights of inputs k and k + 1 are widened and interleaved once per block,
        // and each point's input pair is one 32-bit broadcast. An odd last input pairs with
        // zero weights and a zero activation.
        // SAFETY (every load and store): `jc + 4 <= H` and `k + 1 < N` where row or input
        // `k + 1` is read, so each stays inside its array; all are the unaligned forms.
        #[allow(unsafe_code)]
        unsafe {
            for jc in (0..H).step_by(4) {
                let mut a = [_mm_loadu_si128(bias.as_ptr().add(jc).cast()); BLOCK];
                for k in (0..N).step_by(2) {
                    let odd = k + 1 == N;
                    let r0 = widen(w[k].as_ptr().add(jc), 4);
                    let r1 = if odd {
                        _mm_setzero_si128()
                    } else {
                        widen(w[k + 1].as_ptr().add(jc), 4)
                    };
                    let wv = _mm_unpacklo_epi16(r0, r1);
                    for (ap, xp) in a.iter_mut().zip(x.iter()) {
                        let pair = if odd {
                            i32::from(xp[k] as u16)
                        } else {
                            xp.as_ptr().add(k).cast::<i32>().read_unaligned()
                        };
                        *ap = _mm_add_epi32(*ap, _mm_madd_epi16(_mm_set1_epi32(pair), wv));
                    }
                }
                for (ap, out) in a.iter().zip(acc.iter_mut()).take(n) {
                    _mm_storeu_si128(out.as_mut_ptr().add(jc).cast(), *ap);
                }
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
        // One weight row at a time, widened eight entries at a time and multiplied into all
        // eight points' gradients (eight accumulators), then each point's four lanes summed.
        // SAFETY: `jc + 8 <= H`, so the loads stay inside the weight row and each point's
        // gradient row.
        #[allow(unsafe_code)]
        unsafe {
            for (i, row) in w.iter().enumerate() {
                let mut a = [_mm_setzero_si128(); BLOCK];
                for jc in (0..H).step_by(8) {
                    let wv = widen(row.as_ptr().add(jc), 8);
                    for (ap, gp) in a.iter_mut().zip(g.iter()) {
                        let gv = _mm_loadu_si128(gp.as_ptr().add(jc).cast());
                        *ap = _mm_add_epi32(*ap, _mm_madd_epi16(wv, gv));
                    }
                }
                for (o, ap) in out.iter_mut().zip(a.iter()).take(n) {
                    let s = _mm_add_epi32(*ap, _mm_shuffle_epi32(*ap, 0b01_00_11_10));
                    let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b10_11_00_01));
                    o[i] = _mm_cvtsi128_si32(s);
                }
            }
        }
    }
    // The requantisation and the f32 df/dz product: the portable defaults.
}
