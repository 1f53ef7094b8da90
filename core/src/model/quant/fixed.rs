//! Fixed-point helpers of the gemmlowp / TFLite Micro requantisation rule.
//!
//! A real multiplier `0 <= m < 1` is held as `(multiplier, shift)` with
//! `m ~= multiplier * 2^-31 * 2^-shift`, `multiplier` in `[2^30, 2^31)` (less only when `m` is
//! below `2^-32`) and `shift` in `0..=31`. An `i32` accumulator `x` becomes
//! `RoundingDivideByPOT(SaturatingRoundingDoublingHighMul(x, multiplier), shift)`.
//!
//! Both helpers are integer-only, so every target computes the same bits.

/// Largest right shift of a [`Requant`].
pub const MAX_SHIFT: u8 = 31;

/// `(a * b * 2) / 2^32`, rounded half toward +infinity, saturating the one overflowing case.
///
/// gemmlowp's `SaturatingRoundingDoublingHighMul`: the only product whose doubled high half
/// does not fit is `i32::MIN * i32::MIN` (which gives `i32::MAX`). Written as
/// `(a * b + 2^30) >> 31` in `i64`: the arithmetic shift floors, so ties go up, which equals
/// gemmlowp's nudge-and-truncate form (the tests check both agree).
#[inline(always)]
pub fn srdhm(a: i32, b: i32) -> i32 {
    if a == i32::MIN && b == i32::MIN {
        return i32::MAX;
    }
    // |a * b| <= 2^62, so the sum cannot overflow i64 and the shifted value fits i32.
    ((i64::from(a) * i64::from(b) + (1i64 << 30)) >> 31) as i32
}

/// `x / 2^exponent`, rounded to nearest with ties away from zero (gemmlowp's
/// `RoundingDivideByPOT`, its mask / remainder / threshold form). `exponent` is taken mod 32
/// (callers keep it in `0..=31`).
#[inline(always)]
pub fn rdbpot(x: i32, exponent: u32) -> i32 {
    let e = exponent & 31;
    // (1 << e) - 1 without overflowing at e = 31.
    let mask = ((1u64 << e) - 1) as i32;
    let remainder = x & mask;
    let threshold = (mask >> 1) + i32::from(x < 0);
    // For e = 0 the mask is 0, so nothing is added; otherwise x >> e <= i32::MAX / 2.
    x.wrapping_shr(e)
        .wrapping_add(i32::from(remainder > threshold))
}

/// A per-channel requantisation step: multiply by a real `0 <= m < 1` in fixed point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Requant {
    /// Q0.31 multiplier, `>= 0`.
    pub multiplier: i32,
    /// Right shift after the high multiply, `0..=31`.
    pub shift: u8,
}

impl Requant {
    /// The fixed-point form of `m` (clamped into `[0, 1)`; NaN gives zero).
    ///
    /// Runs in f64 with IEEE operations only (`frexp` is exact), so it gives the same
    /// multiplier on every target.
    pub fn from_real(m: f64) -> Self {
        if m.is_nan() || m <= 0.0 {
            return Self::default();
        }
        // Largest f64 below 1: keeps the multiplier representable.
        let m = if m >= 1.0 {
            1.0 - f64::EPSILON / 2.0
        } else {
            m
        };
        let (mant, exp) = libm::frexp(m); // m = mant * 2^exp, mant in [0.5, 1), exp <= 0
        let mut q = libm::round(mant * 2_147_483_648.0) as i64; // in [2^30, 2^31]
        let mut shift = -i64::from(exp);
        if q == 1i64 << 31 {
            q /= 2;
            shift -= 1;
        }
        if shift < 0 {
            // Only for m rounding up to 1: the largest representable multiplier instead.
            return Self {
                multiplier: i32::MAX,
                shift: 0,
            };
        }
        if shift > i64::from(MAX_SHIFT) {
            // Below 2^-32: fold the extra shift into the multiplier (rounded, may reach 0).
            let extra = shift - i64::from(MAX_SHIFT);
            q = if extra >= 63 {
                0
            } else {
                (q + (1i64 << (extra - 1))) >> extra
            };
            shift = i64::from(MAX_SHIFT);
        }
        Self {
            multiplier: q as i32,
            shift: shift as u8,
        }
    }

    /// The real value this step multiplies by.
    pub fn to_real(self) -> f64 {
        f64::from(self.multiplier) / 2_147_483_648.0 / libm::ldexp(1.0, i32::from(self.shift))
    }

    /// `x * m`, rounded as gemmlowp does (not clamped).
    #[inline(always)]
    pub fn apply(self, x: i32) -> i32 {
        rdbpot(srdhm(x, self.multiplier), u32::from(self.shift))
    }
}

/// [`Requant::apply`], then clamped to `[-qmax, qmax]`.
#[inline(always)]
pub fn requant_clamp(x: i32, r: Requant, qmax: i16) -> i16 {
    let q = i32::from(qmax);
    // max/min rather than clamp: no panic path even for a nonsensical qmax.
    r.apply(x).max(-q).min(q) as i16
}
