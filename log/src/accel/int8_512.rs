//! The int8 decoder's kernels on AVX-512 with VNNI: `vpdpwssd` multiplies sixteen int32 lanes'
//! two int16 x int16 pairs and adds both products into the lane in one instruction, where
//! AVX2 needs a `vpmaddwd` and a `vpaddd` for eight lanes (`int8.rs`).
//!
//! The hidden layers' products, forward and backward, run on the weights widened to int16
//! ahead of time ([`WideRows`] in [`Transposed`], of each matrix and of its transpose) over
//! the block's live inputs only, paired as they come ([`matvec_live`]): on a tracked object
//! about half of a hidden layer's units are off for all eight points of a block, while a
//! fixed pairing `(2k, 2k + 1)` finds only a quarter of its pairs off. Other products
//! (layer 1, or no [`Transposed`]) pair the block's live inputs as AVX2 does, at twice the
//! width ([`live_pairs`]). The requantisation runs thirty-two channels on mask registers,
//! their constants set up once per block, and the f32 df/dz product puts sixteen code
//! entries of one point in a register (the transposed f32 code weights of [`Transposed`]),
//! skipping the units off for the whole block.
//!
//! Integer sums are exact and bounded inside `i32` (the module docs of the core's quantised
//! decoder), so the integer kernels give the portable kernels' bits whatever order they add
//! in; the df/dz product adds each entry's terms in the portable order, and the units it
//! leaves out add `+-0` to sums that start at `+0` (the argument of the f32 decoder's
//! `live_rows`). `tests.rs` compares every kernel with the portable ones on every block
//! length.

use super::int8::{lanes_of, Avx2Int, Transposed, WideRows};
use super::live::live_pairs;
use super::Avx512;
use core::arch::x86_64::*;
use sdftrack_core::model::quant::{Dot, DzProduct, IntKernels, Matvec, Requantise};
use sdftrack_core::model::{BLOCK, DEFAULT_HIDDEN};

/// The AVX-512 kernels, usable only with the proof that the CPU has AVX-512 (F, BW, VL,
/// VNNI) and AVX2; with the model's weights in the other orders ([`Transposed`]) the hidden
/// layers' products take the int16 weights over the block's live inputs and the df/dz
/// product skips the units off for the whole block. Shapes these kernels do not cover take the AVX2 ones.
#[derive(Debug, Clone, Copy)]
pub(super) struct Avx512Int<'t>(pub(super) Avx512, pub(super) Option<&'t Transposed>);

impl Avx512Int<'_> {
    /// The AVX2 kernels, for the shapes these do not cover.
    fn avx2(&self) -> Avx2Int<'_> {
        Avx2Int(self.0.avx2(), self.1)
    }
}

impl IntKernels for Avx512Int<'_> {
    /// Sixteen outputs a `vpdpwssd` (a multiple of 16, else AVX2).
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(&self, op: Matvec<'_, N, H>) {
        if let Some(wp) = self.1.and_then(|t| t.wide_of(op.w, false)) {
            // SAFETY: as below; `wide_of` answers only for the default sizes.
            #[allow(unsafe_code)]
            unsafe {
                return matvec_live(wp, Some(op.bias), op.x, op.n, op.acc);
            }
        }
        if !H.is_multiple_of(16) {
            return self.avx2().matvec_block(op);
        }
        // SAFETY: an `Avx512` exists only where the CPU reported AVX-512 F, BW, VL and VNNI.
        #[allow(unsafe_code)]
        unsafe {
            matvec(op)
        }
    }

    /// For a hidden layer, the forward product on its transposed int16 weights over the
    /// live gradient rows (`out[p][i] = 0 + sum_j g[p][j] wt[j][i]`); otherwise thirty-two
    /// products a `vpdpwssd` along each weight row (a multiple of 32, else AVX2).
    #[inline(always)]
    fn dot_block<const N: usize, const H: usize>(&self, op: Dot<'_, N, H>) {
        if let Some(wp) = self.1.and_then(|t| t.wide_of(op.w, true)) {
            // SAFETY: as in `matvec_block`.
            #[allow(unsafe_code)]
            unsafe {
                return matvec_live(wp, None, op.g, op.n, op.out);
            }
        }
        if !H.is_multiple_of(32) {
            return self.avx2().dot_block(op);
        }
        // SAFETY: as in `matvec_block`.
        #[allow(unsafe_code)]
        unsafe {
            dot(op)
        }
    }

    /// Sixteen channels a register, narrowed to int16 (a multiple of 32, else AVX2).
    #[inline(always)]
    fn requant_block<const H: usize>(&self, op: Requantise<'_, H>) {
        if !H.is_multiple_of(32) {
            return self.avx2().requant_block(op);
        }
        // SAFETY: as in `matvec_block`.
        #[allow(unsafe_code)]
        unsafe {
            requant(op)
        }
    }

    /// With the transposed f32 code weights: sixteen code entries of a point a register,
    /// over the live units (a multiple of 32 entries, else AVX2).
    #[inline(always)]
    fn dz_product<const L: usize, const H: usize>(&self, op: DzProduct<'_, L, H>) {
        match self.1.and_then(|t| t.of_code(op.w1z)) {
            Some(zt) if L.is_multiple_of(32) => {
                // SAFETY: as in `matvec_block`.
                #[allow(unsafe_code)]
                unsafe {
                    dz_product(zt, op.h, op.dz)
                }
            }
            _ => self.avx2().dz_product(op),
        }
    }
}

/// The accumulators' lane order in [`matvec`]: the two 256-bit unpacks of a pair of weight
/// rows hold outputs 0-3 and 8-11, then 4-7 and 12-15. It swaps two groups of four, so it is
/// its own inverse: the same permutation puts the bias in this order and the sums back.
#[target_feature(enable = "avx512f")]
#[allow(unsafe_code)]
fn lane_order() -> __m512i {
    _mm512_setr_epi32(0, 1, 2, 3, 8, 9, 10, 11, 4, 5, 6, 7, 12, 13, 14, 15)
}

/// Sixteen outputs at a time for all eight points (eight accumulators), over the block's live
/// input pairs ([`live_pairs`]): a pair's two weight rows are widened to int16 and
/// interleaved once per sixteen outputs, then each point's pair of inputs (one 32-bit
/// broadcast) goes into one `vpdpwssd`. The inputs left out are zero for every stored point.
///
/// Points `n..BLOCK` are computed from whatever their rows hold and not stored.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn matvec<const N: usize, const H: usize>(op: Matvec<'_, N, H>) {
    let Matvec { w, bias, x, n, acc } = op;
    let mut rows = [(0usize, 0usize); N];
    let mut values = [[0i32; N]; BLOCK];
    let pairs = live_pairs(x, n, &mut rows, &mut values);
    let order = lane_order();
    // SAFETY (every load and store below): `jc + 16 <= H`, the rows of `rows` are below `N`
    // and `k < pairs <= N`, so each reads or writes inside its array; the loads and stores
    // are the unaligned forms.
    for jc in (0..H).step_by(16) {
        let b = _mm512_loadu_si512(bias.as_ptr().add(jc).cast());
        let mut a = [_mm512_permutexvar_epi32(order, b); BLOCK];
        for (k, &(i0, i1)) in rows.iter().enumerate().take(pairs) {
            let row = |i: usize| {
                _mm256_cvtepi8_epi16(_mm_loadu_si128(
                    w.as_ptr().add(i).cast::<i8>().add(jc).cast(),
                ))
            };
            let (r0, r1) = (row(i0), row(i1));
            let wv = _mm512_inserti64x4::<1>(
                _mm512_castsi256_si512(_mm256_unpacklo_epi16(r0, r1)),
                _mm256_unpackhi_epi16(r0, r1),
            );
            for (ap, vp) in a.iter_mut().zip(values.iter()) {
                let pair = *vp.as_ptr().add(k);
                *ap = _mm512_dpwssd_epi32(*ap, _mm512_set1_epi32(pair), wv);
            }
        }
        for (ap, out) in a.iter().zip(acc.iter_mut()).take(n) {
            let sums = _mm512_permutexvar_epi32(order, *ap);
            _mm512_storeu_si512(out.as_mut_ptr().add(jc).cast(), sums);
        }
    }
}

/// [`matvec`] on a hidden layer's int16 weights ([`WideRows`]): `acc[p][j] = bias[j] +
/// sum_i x[p][i] w[i][j]` (0 for a missing bias) over the block's live inputs (nonzero for
/// one of the first `n` points at least) in pairs, thirty-two outputs of all eight points at
/// a time (sixteen accumulators). The live inputs are found with one compare per 32 and
/// gathered into each point's pairs with `vpermt2w` ([`gather_live`]); a pair's two rows are
/// interleaved by one `vpunpcklwd` and one `vpunpckhwd`, which put the outputs in the order
/// of [`unpacked_order`], and the sums are put back once per block.
///
/// `N` and `H` must be the default hidden width (the caller's [`Transposed::wide_of`]
/// answers only then); points `n..BLOCK` are computed from whatever their rows hold and not
/// stored.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn matvec_live<const N: usize, const H: usize>(
    w: &WideRows,
    bias: Option<&[i32; H]>,
    x: &[[i16; N]; BLOCK],
    n: usize,
    acc: &mut [[i32; H]; BLOCK],
) {
    const HID: usize = DEFAULT_HIDDEN;
    if N != HID || H != HID {
        return;
    }
    // SAFETY: `N = HID`: the same array type.
    let x = &*(x as *const [[i16; N]; BLOCK]).cast::<[[i16; HID]; BLOCK]>();
    let mut live = [0u16; HID];
    let mut values = [[0i16; HID]; BLOCK];
    let pairs = gather_live(x, n, &mut live, &mut values);
    let [first, second] = unpacked_order();
    // SAFETY (every load and store below): `jc + 32 <= H = HID`, the entries of `live` are
    // below `HID` and `2k + 1 < 2 * pairs <= HID`, each inside its array; the loads and
    // stores are the unaligned forms.
    for jc in (0..HID).step_by(32) {
        let mut a = [[_mm512_setzero_si512(); 2]; BLOCK];
        for (k, two) in live.chunks_exact(2).enumerate().take(pairs) {
            let row = |i: u16| w.as_ptr().add(usize::from(i)).cast::<i16>().add(jc);
            let r0 = _mm512_loadu_si512(row(two[0]).cast());
            let r1 = _mm512_loadu_si512(row(two[1]).cast());
            let (lo, hi) = (_mm512_unpacklo_epi16(r0, r1), _mm512_unpackhi_epi16(r0, r1));
            for (ap, vp) in a.iter_mut().zip(values.iter()) {
                let pair = vp.as_ptr().add(2 * k).cast::<i32>().read_unaligned();
                let v = _mm512_set1_epi32(pair);
                ap[0] = _mm512_dpwssd_epi32(ap[0], v, lo);
                ap[1] = _mm512_dpwssd_epi32(ap[1], v, hi);
            }
        }
        let start = |c: usize| match bias {
            Some(b) => _mm512_loadu_si512(b.as_ptr().add(jc + 16 * c).cast()),
            None => _mm512_setzero_si512(),
        };
        let (b0, b1) = (start(0), start(1));
        for (ap, out) in a.iter().zip(acc.iter_mut()).take(n) {
            let s0 = _mm512_permutex2var_epi32(ap[0], first, ap[1]);
            let s1 = _mm512_permutex2var_epi32(ap[0], second, ap[1]);
            _mm512_storeu_si512(out.as_mut_ptr().add(jc).cast(), _mm512_add_epi32(s0, b0));
            _mm512_storeu_si512(
                out.as_mut_ptr().add(jc + 16).cast(),
                _mm512_add_epi32(s1, b1),
            );
        }
    }
}

/// The inputs of `x` nonzero for one of the first `n` points at least, ascending, into
/// `live`, padded to an even count with an input zero for all of them; `values[p]` gets point
/// `p`'s values of those inputs in the same order (so pair `k` is entries `2k` and `2k + 1`,
/// one `i32`). Returns the number of pairs.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn gather_live(
    x: &[[i16; DEFAULT_HIDDEN]; BLOCK],
    n: usize,
    live: &mut [u16; DEFAULT_HIDDEN],
    values: &mut [[i16; DEFAULT_HIDDEN]; BLOCK],
) -> usize {
    const HID: usize = DEFAULT_HIDDEN;
    const CHUNKS: usize = HID / 32;
    // SAFETY (every load and store below): `32 * c + 32 <= HID`, inside its row.
    let load = |xp: &[i16; HID], c: usize| _mm512_loadu_si512(xp.as_ptr().add(32 * c).cast());
    let mut any = [_mm512_setzero_si512(); CHUNKS];
    for xp in x.iter().take(n) {
        for (c, a) in any.iter_mut().enumerate() {
            *a = _mm512_or_si512(*a, load(xp, c));
        }
    }
    let mut count = 0;
    let mut dead = None;
    for (c, a) in any.iter().enumerate() {
        let mut m = _mm512_test_epi16_mask(*a, *a);
        if dead.is_none() && m != u32::MAX {
            dead = Some(32 * c + (!m).trailing_zeros() as usize);
        }
        while m != 0 {
            if let Some(slot) = live.get_mut(count) {
                *slot = (32 * c + m.trailing_zeros() as usize) as u16;
            }
            count += 1;
            m &= m - 1;
        }
    }
    if count % 2 == 1 {
        if let (Some(slot), Some(d)) = (live.get_mut(count), dead) {
            *slot = d as u16;
            count += 1;
        }
    }
    let high = _mm512_set1_epi16(64);
    for c in 0..count.div_ceil(32) {
        let idx = _mm512_loadu_si512(live.as_ptr().add(32 * c).cast());
        let upper = _mm512_test_epi16_mask(idx, high);
        for (vp, xp) in values.iter_mut().zip(x.iter()) {
            let lo = _mm512_permutex2var_epi16(load(xp, 0), idx, load(xp, 1));
            let hi = _mm512_permutex2var_epi16(load(xp, 2), idx, load(xp, 3));
            let v = _mm512_mask_blend_epi16(upper, lo, hi);
            _mm512_storeu_si512(vp.as_mut_ptr().add(32 * c).cast(), v);
        }
    }
    count / 2
}

/// Where [`matvec_live`]'s thirty-two outputs lie: per 128-bit lane, `vpunpcklwd` of two
/// rows holds outputs 0-3 of the lane's eight and `vpunpckhwd` outputs 4-7, so the low
/// accumulator has outputs 0-3, 8-11, 16-19, 24-27 and the high one 4-7, 12-15, 20-23,
/// 28-31. These `vpermt2d` indices (16 and up: the high one) pick outputs 0-15 and 16-31.
#[target_feature(enable = "avx512f")]
#[allow(unsafe_code)]
fn unpacked_order() -> [__m512i; 2] {
    [
        _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 4, 5, 6, 7, 20, 21, 22, 23),
        _mm512_setr_epi32(8, 9, 10, 11, 24, 25, 26, 27, 12, 13, 14, 15, 28, 29, 30, 31),
    ]
}

/// One weight row at a time, widened to int16 thirty-two entries at a time and multiplied
/// into all eight points' gradients with `vpdpwssd` (eight accumulators), each reduced at
/// the end of the row.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn dot<const N: usize, const H: usize>(op: Dot<'_, N, H>) {
    let Dot { w, g, n, out, .. } = op;
    for (i, row) in w.iter().enumerate() {
        let mut a = [_mm512_setzero_si512(); BLOCK];
        // SAFETY: `jc + 32 <= H`, so both loads read inside their rows.
        for jc in (0..H).step_by(32) {
            let wv = _mm512_cvtepi8_epi16(_mm256_loadu_si256(row.as_ptr().add(jc).cast()));
            for (ap, gp) in a.iter_mut().zip(g.iter()) {
                let gv = _mm512_loadu_si512(gp.as_ptr().add(jc).cast());
                *ap = _mm512_dpwssd_epi32(*ap, wv, gv);
            }
        }
        for (o, ap) in out.iter_mut().zip(a.iter()).take(n) {
            if let Some(slot) = o.get_mut(i) {
                *slot = _mm512_reduce_add_epi32(*ap);
            }
        }
    }
}

/// Sixteen channels' requantisation constants (see [`requant16`]), set up once for the
/// eight points of a block.
#[derive(Clone, Copy)]
struct Channels {
    /// The multipliers, and the odd lanes' moved into the even lanes (`vpmuldq` reads those).
    mult: __m512i,
    mult_odd: __m512i,
    /// The shifts, `(1 << shift) - 1` and half of that: `rdbpot`'s mask and threshold.
    shift: __m512i,
    mask: __m512i,
    half: __m512i,
    /// The lanes whose multiplier is `i32::MIN` (none in a model the quantiser made).
    min: __mmask16,
}

impl Channels {
    /// The constants of the sixteen channels from `mult` and `shift` (mod 32).
    #[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
    #[allow(unsafe_code)]
    unsafe fn load(mult: *const i32, shift: *const i32) -> Self {
        let mult = _mm512_loadu_si512(mult.cast());
        let shift = _mm512_loadu_si512(shift.cast());
        let one = _mm512_set1_epi32(1);
        let mask = _mm512_sub_epi32(_mm512_sllv_epi32(one, shift), one);
        Self {
            mult,
            mult_odd: _mm512_srli_epi64::<32>(mult),
            shift,
            mask,
            half: _mm512_srai_epi32::<1>(mask),
            min: _mm512_cmpeq_epi32_mask(mult, _mm512_set1_epi32(i32::MIN)),
        }
    }
}

/// [`Requant::apply`](sdftrack_core::model::quant::fixed::Requant::apply) on sixteen lanes,
/// clamped to `[-q, q]`: `int8.rs`'s `requant8` with mask registers for its compares.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn requant16(x: __m512i, c: &Channels, q: __m512i) -> __m512i {
    let round = _mm512_set1_epi64(1 << 30);
    let even = _mm512_add_epi64(_mm512_mul_epi32(x, c.mult), round);
    let odd = _mm512_add_epi64(
        _mm512_mul_epi32(_mm512_srli_epi64::<32>(x), c.mult_odd),
        round,
    );
    // Even lanes: (even >> 31) in the low halves; odd lanes: (odd << 1) holds odd >> 31 in
    // its high halves.
    let mut high = _mm512_mask_blend_epi32(
        0xAAAA,
        _mm512_srli_epi64::<31>(even),
        _mm512_slli_epi64::<1>(odd),
    );
    // The one product that does not fit: i32::MIN * i32::MIN gives i32::MAX.
    if c.min != 0 {
        let both_min = _mm512_mask_cmpeq_epi32_mask(c.min, x, _mm512_set1_epi32(i32::MIN));
        high = _mm512_mask_blend_epi32(both_min, high, _mm512_set1_epi32(i32::MAX));
    }
    // Rounding divide by 2^shift, ties away from zero.
    let zero = _mm512_setzero_si512();
    let one = _mm512_set1_epi32(1);
    let remainder = _mm512_and_si512(high, c.mask);
    let threshold = _mm512_mask_add_epi32(c.half, _mm512_cmplt_epi32_mask(high, zero), c.half, one);
    let shifted = _mm512_srav_epi32(high, c.shift);
    let up = _mm512_cmpgt_epi32_mask(remainder, threshold);
    let r = _mm512_mask_add_epi32(shifted, up, shifted, one);
    _mm512_min_epi32(_mm512_max_epi32(r, _mm512_sub_epi32(zero, q)), q)
}

/// [`requant16`] over the first `n` points, thirty-two units at a time (their constants set
/// up once for all the points): two registers narrowed to int16 with saturation
/// (`vpackssdw`, as AVX2) and put back in order, zeroed where `mask` (the forward
/// pre-activation) is not positive.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn requant<const H: usize>(op: Requantise<'_, H>) {
    let (acc, req, mask, y) = (op.acc, op.req, op.mask, op.y);
    let (mult, shift) = lanes_of(req);
    // max/min in `requant_clamp`: a negative qmax clamps every value to -qmax.
    let q = _mm512_set1_epi32(i32::from(op.qmax));
    let zero = _mm512_setzero_si512();
    // `vpackssdw` interleaves the two registers' 64-bit quarters per 128-bit lane.
    let order = _mm512_setr_epi64(0, 2, 4, 6, 1, 3, 5, 7);
    // SAFETY: `j + 32 <= H`, so every load and store is inside its row.
    for j in (0..H).step_by(32) {
        let (m, s) = (mult.as_ptr().add(j), shift.as_ptr().add(j));
        let (c0, c1) = (Channels::load(m, s), Channels::load(m.add(16), s.add(16)));
        for p in 0..op.n.min(BLOCK) {
            let a = acc[p].as_ptr().add(j);
            let lo = requant16(_mm512_loadu_si512(a.cast()), &c0, q);
            let hi = requant16(_mm512_loadu_si512(a.add(16).cast()), &c1, q);
            let packed = _mm512_permutexvar_epi64(order, _mm512_packs_epi32(lo, hi));
            let out = match mask {
                Some(m) => {
                    let pre = _mm512_loadu_si512(m[p].as_ptr().add(j).cast());
                    _mm512_maskz_mov_epi16(_mm512_cmpgt_epi16_mask(pre, zero), packed)
                }
                None => packed,
            };
            _mm512_storeu_si512(y[p].as_mut_ptr().add(j).cast(), out);
        }
    }
}

/// `dz[p][k] = sum_j zt[j][k] * h[j][p]`, each sum from 0 with `j` ascending, a multiply and
/// then an add: sixteen entries `k` of one point a register, thirty-two entries of all eight
/// points at a time (sixteen accumulators), each live unit's weights loaded once for the
/// eight points and its value broadcast per point. Units zero for every point of the block
/// are left out (they add `+-0` to sums that start at `+0`: the same bits).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn dz_product<const L: usize, const H: usize>(
    zt: &[[f32; L]; H],
    h: &[[f32; BLOCK]; H],
    dz: &mut [[f32; L]],
) {
    let mut rows = [0usize; H];
    let mut live = 0;
    for (j, hj) in h.iter().enumerate() {
        let Some(slot) = rows.get_mut(live) else {
            break;
        };
        *slot = j;
        live += usize::from(hj.iter().any(|&v| v != 0.0));
    }
    let live_units = rows.get(..live).unwrap_or(&[]);
    for k0 in (0..L).step_by(32) {
        let mut acc = [[_mm512_setzero_ps(); 2]; BLOCK];
        for &j in live_units {
            let (Some(wj), Some(hj)) = (zt.get(j), h.get(j)) else {
                continue;
            };
            // SAFETY: `k0 + 32 <= L`: both loads read inside the row.
            let w0 = _mm512_loadu_ps(wj.as_ptr().add(k0));
            let w1 = _mm512_loadu_ps(wj.as_ptr().add(k0 + 16));
            for (a, &hv) in acc.iter_mut().zip(hj.iter()) {
                let hb = _mm512_set1_ps(hv);
                a[0] = _mm512_add_ps(a[0], _mm512_mul_ps(w0, hb));
                a[1] = _mm512_add_ps(a[1], _mm512_mul_ps(w1, hb));
            }
        }
        for (d, a) in dz.iter_mut().zip(acc.iter()).take(BLOCK) {
            // SAFETY: `k0 + 32 <= L`: both stores write inside the row.
            _mm512_storeu_ps(d.as_mut_ptr().add(k0), a[0]);
            _mm512_storeu_ps(d.as_mut_ptr().add(k0 + 16), a[1]);
        }
    }
}
