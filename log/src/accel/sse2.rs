//! The int8 decoder's two products on the x86-64 baseline (SSE2): the 128-bit products of
//! `pair_madd.rs` on `pmaddwd` (two int16 x int16 products summed into one int32 lane), as
//! AVX2 does at twice the width (`int8.rs`). SSE2 has neither per-lane shifts nor a signed
//! 32 x 32 -> 64-bit multiply, so the requantisation and the f32 df/dz product stay portable
//! here. `tests.rs` compares the kernels with the portable ones on every block length.

use core::arch::x86_64::*;

/// `n` int8 from `p` (`n` = 4 or 8), sign-extended to int16 lanes, the others zero. SSE2 has
/// no `pmovsxbw`: each byte goes into the high half of a lane and is shifted down
/// arithmetically.
///
/// # Safety
/// `p` must be valid for reading `n` bytes.
#[inline(always)]
#[allow(unsafe_code)]
pub(super) unsafe fn widen_i8(p: *const i8, n: usize) -> __m128i {
    let v = if n == 4 {
        _mm_cvtsi32_si128(p.cast::<i32>().read_unaligned())
    } else {
        _mm_loadl_epi64(p.cast())
    };
    _mm_srai_epi16(_mm_unpacklo_epi8(v, v), 8)
}

/// The low four int16 lanes of `a` and `b`, interleaved: `a0 b0 a1 b1 a2 b2 a3 b3`.
///
/// # Safety
/// None beyond SSE2, which every x86-64 CPU has (its intrinsics are `unsafe` to call
/// outside a `#[target_feature]` function all the same).
#[inline(always)]
#[allow(unsafe_code)]
pub(super) unsafe fn interleave_low_i16(a: __m128i, b: __m128i) -> __m128i {
    _mm_unpacklo_epi16(a, b)
}

/// The wrapping sum of the four int32 lanes.
///
/// # Safety
/// As for [`interleave_low_i16`].
#[inline(always)]
#[allow(unsafe_code)]
pub(super) unsafe fn sum_i32x4(v: __m128i) -> i32 {
    let s = _mm_add_epi32(v, _mm_shuffle_epi32(v, 0b01_00_11_10));
    let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b10_11_00_01));
    _mm_cvtsi128_si32(s)
}
