//! The int8 decoder's kernels in wasm's 128-bit SIMD (the browser build enables `simd128`):
//! the products of `pair_madd.rs` on `i32x4.dot_i16x8_s` (two int16 x int16 products summed
//! into one int32 lane), where the compiler's vectorisation of the portable forward product
//! multiplies 32-bit lanes.
//!
//! As on AVX2 (`int8.rs`): integer sums are exact and bounded inside `i32`, so the order
//! cannot change a bit. The requantisation is integer too, lane for lane the portable rule
//! (`Channels`: each channel's shift becomes a multiply, since wasm's SIMD shifts all lanes
//! alike). The f32 df/dz product stays portable (already vectorised across the block's
//! points). The kernels are checked against the portable ones on extreme operands by
//! `sdftrack_check_int_kernels` (`wasm/src/kernel_check.rs`, in a module built with the
//! `kernel-check` feature by `tests/web/node_track.test.mjs`), and the web tests compare the
//! page's int8 poses with the native ones bit for bit.

use core::arch::wasm32::*;
use sdftrack_core::model::quant::fixed::Requant;
use sdftrack_core::model::quant::{IntKernels, Portable, Requantise};
use sdftrack_core::model::BLOCK;

/// `n` int8 from `p` (`n` = 4 or 8), sign-extended to int16 lanes, the others zero.
///
/// # Safety
/// `p` must be valid for reading `n` bytes.
#[inline(always)]
#[allow(unsafe_code)]
pub(super) unsafe fn widen_i8(p: *const i8, n: usize) -> v128 {
    let v = if n == 4 {
        v128_load32_zero(p.cast())
    } else {
        v128_load64_zero(p.cast())
    };
    i16x8_extend_low_i8x16(v)
}

/// Every lane zero.
#[inline(always)]
pub(super) fn zero() -> v128 {
    i32x4_splat(0)
}

/// The low four int16 lanes of `a` and `b`, interleaved: `a0 b0 a1 b1 a2 b2 a3 b3`.
#[inline(always)]
pub(super) fn interleave_low_i16(a: v128, b: v128) -> v128 {
    i16x8_shuffle::<0, 8, 1, 9, 2, 10, 3, 11>(a, b)
}

/// The wrapping sum of the four int32 lanes.
#[inline(always)]
pub(super) fn sum_i32x4(v: v128) -> i32 {
    i32x4_extract_lane::<0>(v)
        .wrapping_add(i32x4_extract_lane::<1>(v))
        .wrapping_add(i32x4_extract_lane::<2>(v))
        .wrapping_add(i32x4_extract_lane::<3>(v))
}

/// The requantisation, eight channels at a time, each channel's shift a multiply (`H` a
/// multiple of 8, else the portable kernel).
#[inline(always)]
pub(super) fn requant<const H: usize>(op: Requantise<'_, H>) {
    if !H.is_multiple_of(8) {
        return Portable.requant_block(op);
    }
    let (acc, req, mask, y) = (op.acc, op.req, op.mask, op.y);
    // max/min as `requant_clamp` does: a negative qmax clamps every value to qmax.
    let (lo, hi) = (
        i32x4_splat(-i32::from(op.qmax)),
        i32x4_splat(i32::from(op.qmax)),
    );
    let clamped = |ch: &Channels, x: v128| i32x4_min(i32x4_max(ch.apply(x), lo), hi);
    for jc in (0..H).step_by(8) {
        let (c0, c1) = (
            Channels::new(&req[jc..jc + 4]),
            Channels::new(&req[jc + 4..jc + 8]),
        );
        for p in 0..op.n.min(BLOCK) {
            // SAFETY (the loads and stores): `jc + 8 <= H`, so each reads or writes inside
            // row `p` of its array; they are the unaligned forms.
            #[allow(unsafe_code)]
            unsafe {
                let a = acc[p].as_ptr().add(jc);
                let r0 = clamped(&c0, v128_load(a.cast()));
                let r1 = clamped(&c1, v128_load(a.add(4).cast()));
                // The clamped values fit in i16: the saturating narrow is exact.
                let mut r = i16x8_narrow_i32x4(r0, r1);
                if let Some(m) = mask {
                    let on = v128_load(m[p].as_ptr().add(jc).cast());
                    r = v128_and(r, i16x8_gt(on, i16x8_splat(0)));
                }
                v128_store(y[p].as_mut_ptr().add(jc).cast(), r);
            }
        }
    }
}

/// Four channels' requantisation steps as lane constants: wasm's SIMD shifts every lane by
/// the same amount, so the per-channel right shift of `rdbpot` is a multiply by
/// `2^(31 - shift)` in 64-bit lanes of which bits 31..62 are kept (exact: the product is
/// below `2^62` in magnitude, and taking those bits floors, as `>>` does).
struct Channels {
    multiplier: v128,
    /// Lanes whose multiplier is `i32::MIN` (the one product `srdhm` saturates).
    multiplier_min: v128,
    /// `2^(31 - shift)`, and 1 where the shift is 0 (those lanes take `x` unshifted).
    pow: v128,
    shift_zero: v128,
    /// `rdbpot`'s `(1 << shift) - 1` and its half.
    mask: v128,
    half: v128,
}

impl Channels {
    #[inline(always)]
    fn new(req: &[Requant]) -> Self {
        let lane = |f: fn(Requant) -> i32| {
            let v: [i32; 4] = core::array::from_fn(|t| req.get(t).map_or(0, |&r| f(r)));
            i32x4(v[0], v[1], v[2], v[3])
        };
        // `rdbpot` takes the shift mod 32.
        fn e(r: Requant) -> u32 {
            u32::from(r.shift & 31)
        }
        let multiplier = lane(|r| r.multiplier);
        let mask = lane(|r| ((1u64 << e(r)) - 1) as i32);
        Self {
            multiplier,
            multiplier_min: i32x4_eq(multiplier, i32x4_splat(i32::MIN)),
            pow: lane(|r| if e(r) == 0 { 1 } else { 1i32 << (31 - e(r)) }),
            shift_zero: i32x4_eq(mask, i32x4_splat(0)),
            half: i32x4_shr(mask, 1),
            mask,
        }
    }

    /// [`Requant::apply`] on four lanes: `rdbpot(srdhm(x, multiplier), shift)`.
    #[inline(always)]
    fn apply(&self, x: v128) -> v128 {
        // srdhm: (x * m + 2^30) >> 31 in 64 bits, i32::MIN * i32::MIN saturated.
        let round = i64x2_splat(1 << 30);
        let l = i64x2_add(i64x2_extmul_low_i32x4(x, self.multiplier), round);
        let h = i64x2_add(i64x2_extmul_high_i32x4(x, self.multiplier), round);
        let high = bits_31_to_62(l, h);
        let both_min = v128_and(i32x4_eq(x, i32x4_splat(i32::MIN)), self.multiplier_min);
        let high = v128_bitselect(i32x4_splat(i32::MAX), high, both_min);
        // rdbpot: floor(high / 2^shift), plus one where the remainder passes the threshold.
        let l = i64x2_extmul_low_i32x4(high, self.pow);
        let h = i64x2_extmul_high_i32x4(high, self.pow);
        let floor = v128_bitselect(high, bits_31_to_62(l, h), self.shift_zero);
        let remainder = v128_and(high, self.mask);
        let threshold = i32x4_sub(self.half, i32x4_lt(high, i32x4_splat(0)));
        i32x4_sub(floor, i32x4_gt(remainder, threshold))
    }
}

/// The low 32 bits of `v >> 31` (arithmetic) for the four 64-bit lanes of `l` then `h`: the
/// high halves of `v << 1`, since x86 has no 64-bit arithmetic shift below AVX-512 and the
/// browser would emulate one.
#[inline(always)]
fn bits_31_to_62(l: v128, h: v128) -> v128 {
    i32x4_shuffle::<1, 3, 5, 7>(i64x2_shl(l, 1), i64x2_shl(h, 1))
}
