//! The int8 decoder's two products on AVX2, written with `vpmaddwd` (two int16 x int16
//! products summed into one int32 lane): sixteen multiply-adds an instruction, where the
//! compiler's own vectorisation of the forward product multiplies 32-bit lanes (`vpmulld`,
//! eight).
//!
//! Integer addition is exact and associative, and the module docs of the core's quantised
//! decoder bound every partial sum inside `i32`, so these kernels give the portable kernels'
//! bits whatever order they add in; `tests.rs` compares them on every block length.

use super::Avx2;
use core::arch::x86_64::*;
use sdftrack_core::model::quant::{IntKernels, Portable};
use sdftrack_core::model::BLOCK;

/// The AVX2 kernels, usable only with the proof that the CPU has AVX2.
#[derive(Debug, Clone, Copy)]
pub(super) struct Avx2Int(pub(super) Avx2);

impl IntKernels for Avx2Int {
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(
        &self,
        w: &[[i8; H]; N],
        bias: &[i32; H],
        x: &[[i16; N]; BLOCK],
        n: usize,
        acc: &mut [[i32; H]; BLOCK],
    ) {
        if !H.is_multiple_of(8) {
            return Portable.matvec_block(w, bias, x, n, acc);
        }
        // SAFETY: an `Avx2` exists only where the CPU reported AVX2.
        #[allow(unsafe_code)]
        unsafe {
            matvec(w, bias, x, n, acc)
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
        if !H.is_multiple_of(16) {
            return Portable.dot_block(w, g, n, out);
        }
        // SAFETY: as in `matvec_block`.
        #[allow(unsafe_code)]
        unsafe {
            dot(w, g, n, out)
        }
    }
}

/// Eight outputs at a time, for all eight points of the block (eight accumulators), over
/// the inputs in pairs: the weights of inputs `2k` and `2k + 1` are widened to int16 and
/// interleaved once per block, then each point's input pair (one 32-bit broadcast) is
/// multiplied into them with one `vpmaddwd`. An odd last input pairs with zero.
///
/// Points `n..BLOCK` are computed from whatever their rows hold and not stored.
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn matvec<const N: usize, const H: usize>(
    w: &[[i8; H]; N],
    bias: &[i32; H],
    x: &[[i16; N]; BLOCK],
    n: usize,
    acc: &mut [[i32; H]; BLOCK],
) {
    // SAFETY (every load and store below): `jc + 8 <= H` and `2 k + 1 < N`, so each reads
    // or writes inside its array; the loads and stores are the unaligned forms.
    for jc in (0..H).step_by(8) {
        let b = _mm256_loadu_si256(bias.as_ptr().add(jc).cast());
        let mut a = [b; BLOCK];
        for k in 0..N / 2 {
            let r0 = _mm_cvtepi8_epi16(_mm_loadl_epi64(w[2 * k].as_ptr().add(jc).cast()));
            let r1 = _mm_cvtepi8_epi16(_mm_loadl_epi64(w[2 * k + 1].as_ptr().add(jc).cast()));
            let wv = _mm256_set_m128i(_mm_unpackhi_epi16(r0, r1), _mm_unpacklo_epi16(r0, r1));
            for (ap, xp) in a.iter_mut().zip(x.iter()) {
                let pair = xp.as_ptr().add(2 * k).cast::<i32>().read_unaligned();
                *ap = _mm256_add_epi32(*ap, _mm256_madd_epi16(_mm256_set1_epi32(pair), wv));
            }
        }
        if !N.is_multiple_of(2) {
            let r0 = _mm_cvtepi8_epi16(_mm_loadl_epi64(w[N - 1].as_ptr().add(jc).cast()));
            let zero = _mm_setzero_si128();
            let wv = _mm256_set_m128i(_mm_unpackhi_epi16(r0, zero), _mm_unpacklo_epi16(r0, zero));
            for (ap, xp) in a.iter_mut().zip(x.iter()) {
                let single = i32::from(xp[N - 1] as u16);
                *ap = _mm256_add_epi32(*ap, _mm256_madd_epi16(_mm256_set1_epi32(single), wv));
            }
        }
        for (ap, out) in a.iter().zip(acc.iter_mut()).take(n) {
            _mm256_storeu_si256(out.as_mut_ptr().add(jc).cast(), *ap);
        }
    }
}

/// One weight row at a time, widened to int16 sixteen entries at a time and multiplied into
/// all eight points' gradients (eight accumulators); the eight sums are then reduced
/// together (two rounds of `vphaddd` and a cross-lane add).
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn dot<const N: usize, const H: usize>(
    w: &[[i8; H]; N],
    g: &[[i16; H]; BLOCK],
    n: usize,
    out: &mut [[i32; N]; BLOCK],
) {
    for (i, row) in w.iter().enumerate() {
        let mut a = [_mm256_setzero_si256(); BLOCK];
        // SAFETY: `jc + 16 <= H`, so both loads read inside their rows.
        for jc in (0..H).step_by(16) {
            let wv = _mm256_cvtepi8_epi16(_mm_loadu_si128(row.as_ptr().add(jc).cast()));
            for (ap, gp) in a.iter_mut().zip(g.iter()) {
                let gv = _mm256_loadu_si256(gp.as_ptr().add(jc).cast());
                *ap = _mm256_add_epi32(*ap, _mm256_madd_epi16(wv, gv));
            }
        }
        let [a0, a1, a2, a3, a4, a5, a6, a7] = a;
        let lo = _mm256_hadd_epi32(_mm256_hadd_epi32(a0, a1), _mm256_hadd_epi32(a2, a3));
        let hi = _mm256_hadd_epi32(_mm256_hadd_epi32(a4, a5), _mm256_hadd_epi32(a6, a7));
        let sums = _mm256_add_epi32(
            _mm256_permute2x128_si256(lo, hi, 0x20),
            _mm256_permute2x128_si256(lo, hi, 0x31),
        );
        let mut s = [0i32; BLOCK];
        _mm256_storeu_si256(s.as_mut_ptr().cast(), sums);
        for (o, &v) in out.iter_mut().zip(s.iter()).take(n) {
            o[i] = v;
        }
    }
}
