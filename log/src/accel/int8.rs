//! The int8 decoder's two products on AVX2, written with `vpmaddwd` (two int16 x int16
//! products summed into one int32 lane): sixteen multiply-adds an instruction, where the
//! compiler's own vectorisation of the forward product multiplies 32-bit lanes (`vpmulld`,
//! eight).
//!
//! Integer addition is exact and associative, and the module docs of the core's quantised
//! decoder bound every partial sum inside `i32`, so these kernels give the portable kernels'
//! bits whatever order they add in; `tests.rs` compares them on every block length.

use super::live::live_pairs;
use super::Avx2;
use core::arch::x86_64::*;
use sdftrack_core::model::quant::fixed::Requant;
use sdftrack_core::model::quant::{Dot, DzProduct, IntKernels, Matvec, Portable, Requantise};
use sdftrack_core::model::{DefaultQMlp, BLOCK, DEFAULT_HIDDEN, DEFAULT_LATENT};

/// The AVX2 kernels, usable only with the proof that the CPU has AVX2; with the model's
/// hidden weights in the other order ([`Transposed`]), the backward pass's transposed
/// products of those layers skip the units off for the whole block too.
#[derive(Debug, Clone, Copy)]
pub(super) struct Avx2Int<'t>(pub(super) Avx2, pub(super) Option<&'t Transposed>);

/// The int8 model's hidden weights transposed, `wt[layer][out][in] = w[layer][in][out]`:
/// a unit's outgoing weights contiguous, so the transposed product `out[p][i] = sum_j
/// w[i][j] g[p][j]` runs as a forward product over the live gradient rows `j`. Built once
/// per [`super::Wide`] on the host (48 KiB); `from` names the matrices it was built from, so
/// a product on any other weights takes the dense kernel.
///
/// The AVX-512 kernels take the hidden layers widened to int16 ([`WideRows`], 192 KiB for
/// the six), and,
/// for the df/dz product, the code weights as f32 and transposed,
/// `zt[unit][k] = f32(w1z[k][unit])` (32 KiB): a unit's 64 code weights contiguous, one
/// vector load per sixteen.
#[derive(Debug)]
pub struct Transposed {
    wt: Box<[[[i8; DEFAULT_HIDDEN]; DEFAULT_HIDDEN]; 3]>,
    /// The hidden layers' weights for the AVX-512 products, widened to int16: `w` (0-2) and
    /// `wt` (3-5).
    wide: Box<[WideRows; 6]>,
    from: [usize; 3],
    zt: Box<[[f32; DEFAULT_LATENT]; DEFAULT_HIDDEN]>,
    z_from: usize,
}

/// A hidden layer's weights widened to int16, `[in][out]`: two rows interleave into the
/// pairs of `vpdpwssd` with one unpack per sixteen outputs.
pub(super) type WideRows = [[i16; DEFAULT_HIDDEN]; DEFAULT_HIDDEN];

impl Transposed {
    /// The transposed hidden weights of `m`.
    pub(super) fn of(m: &DefaultQMlp) -> Self {
        Self::from_parts(m.hidden_weights(), m.code_weights())
    }

    /// The transposed copies of three hidden matrices `w` and the code weights `z`.
    pub(super) fn from_parts(
        w: &[[[i8; DEFAULT_HIDDEN]; DEFAULT_HIDDEN]; 3],
        z: &[[i8; DEFAULT_HIDDEN]; DEFAULT_LATENT],
    ) -> Self {
        let mut wt = Box::new([[[0i8; DEFAULT_HIDDEN]; DEFAULT_HIDDEN]; 3]);
        for (t, layer) in wt.iter_mut().zip(w.iter()) {
            for (i, row) in layer.iter().enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    t[j][i] = v;
                }
            }
        }
        let from = [0, 1, 2].map(|k| w[k].as_ptr() as usize);
        let mut wide = Box::new([[[0i16; DEFAULT_HIDDEN]; DEFAULT_HIDDEN]; 6]);
        for (to, m) in wide.iter_mut().zip(w.iter().chain(wt.iter())) {
            for (t, row) in to.iter_mut().zip(m.iter()) {
                for (v, &a) in t.iter_mut().zip(row.iter()) {
                    *v = i16::from(a);
                }
            }
        }
        let mut zt = Box::new([[0.0f32; DEFAULT_LATENT]; DEFAULT_HIDDEN]);
        for (k, row) in z.iter().enumerate() {
            for (t, &v) in zt.iter_mut().zip(row.iter()) {
                t[k] = f32::from(v);
            }
        }
        let z_from = z.as_ptr() as usize;
        Self {
            wt,
            wide,
            from,
            zt,
            z_from,
        }
    }

    /// The int16 weights of `w` for the forward product (`backward = false`) or of its
    /// transpose for the backward one, when `w` is one of the hidden matrices.
    pub(super) fn wide_of<const N: usize, const H: usize>(
        &self,
        w: &[[i8; H]; N],
        backward: bool,
    ) -> Option<&WideRows> {
        if N != DEFAULT_HIDDEN || H != DEFAULT_HIDDEN {
            return None;
        }
        let k = self.from.iter().position(|&a| a == w.as_ptr() as usize)?;
        self.wide.get(k + if backward { 3 } else { 0 })
    }

    /// The f32 transposed copy of `w1z`, when `w1z` is the code weights this was built from.
    pub(super) fn of_code<const L: usize, const H: usize>(
        &self,
        w1z: &[[i8; H]; L],
    ) -> Option<&[[f32; L]; H]> {
        if L != DEFAULT_LATENT || H != DEFAULT_HIDDEN || w1z.as_ptr() as usize != self.z_from {
            return None;
        }
        // SAFETY: `L` and `H` are the default sizes (checked above): the same array type.
        #[allow(unsafe_code)]
        Some(unsafe {
            &*(&*self.zt as *const [[f32; DEFAULT_LATENT]; DEFAULT_HIDDEN]).cast::<[[f32; L]; H]>()
        })
    }

    /// The transposed copy of `w`, when `w` is one of the matrices this was built from.
    pub(super) fn of_matrix<const N: usize, const H: usize>(
        &self,
        w: &[[i8; H]; N],
    ) -> Option<&[[i8; N]; H]> {
        if N != DEFAULT_HIDDEN || H != DEFAULT_HIDDEN {
            return None;
        }
        let k = self.from.iter().position(|&a| a == w.as_ptr() as usize)?;
        let t = self.wt.get(k)?;
        // SAFETY: `N` and `H` are both `DEFAULT_HIDDEN` (checked above), so the two array
        // types are the same type.
        #[allow(unsafe_code)]
        Some(unsafe {
            &*(t as *const [[i8; DEFAULT_HIDDEN]; DEFAULT_HIDDEN]).cast::<[[i8; N]; H]>()
        })
    }
}

impl IntKernels for Avx2Int<'_> {
    /// Eight outputs a `vpmaddwd`; widths not a multiple of 8 take the portable kernel.
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(&self, op: Matvec<'_, N, H>) {
        if !H.is_multiple_of(8) {
            return Portable.matvec_block(op);
        }
        // SAFETY: an `Avx2` exists only where the CPU reported AVX2.
        #[allow(unsafe_code)]
        unsafe {
            matvec(op)
        }
    }

    /// With the transposed weights of this layer: the forward product over the live
    /// gradient rows (`out[p][i] = 0 + sum_j g[p][j] wt[j][i]`). Otherwise sixteen products
    /// a `vpmaddwd` (rows a multiple of 16 long, else portable).
    #[inline(always)]
    fn dot_block<const N: usize, const H: usize>(&self, op: Dot<'_, N, H>) {
        if let Some(wt) = self.1.and_then(|t| t.of_matrix(op.w)) {
            if N.is_multiple_of(8) {
                let zero = [0i32; N];
                let Dot { g, n, out, .. } = op;
                // SAFETY: as in `matvec_block`.
                #[allow(unsafe_code)]
                unsafe {
                    return matvec(Matvec::new(wt, &zero, g, n, out));
                }
            }
        }
        if !H.is_multiple_of(16) {
            return Portable.dot_block(op);
        }
        // SAFETY: as in `matvec_block`.
        #[allow(unsafe_code)]
        unsafe {
            dot(op)
        }
    }

    /// Sixteen channels at a time, packed to int16 (a multiple of 16, else portable).
    #[inline(always)]
    fn requant_block<const H: usize>(&self, op: Requantise<'_, H>) {
        if !H.is_multiple_of(16) {
            return Portable.requant_block(op);
        }
        // SAFETY: as in `matvec_block`.
        #[allow(unsafe_code)]
        unsafe {
            requant(op)
        }
    }

    /// Eight code rows and eight units at a time (both a multiple of 8, else portable).
    #[inline(always)]
    fn dz_product<const L: usize, const H: usize>(&self, op: DzProduct<'_, L, H>) {
        if !(H.is_multiple_of(8) && L.is_multiple_of(8)) {
            return Portable.dz_product(op);
        }
        // SAFETY: as in `matvec_block`.
        #[allow(unsafe_code)]
        unsafe {
            dz_product(op)
        }
    }
}

/// Eight outputs at a time, for all eight points of the block (eight accumulators), over
/// the block's live inputs in pairs ([`live_pairs`]: the inputs nonzero for one of its points
/// at least; after a ReLU, units off for the whole block are about a third on a tracked
/// object): the weight rows of a pair are widened to int16 and interleaved once per eight
/// outputs, then each point's pair of inputs (one 32-bit broadcast) is multiplied into them
/// with one `vpmaddwd`. The inputs left out are zero for every stored point, so the sums are
/// the same.
///
/// Points `n..BLOCK` are computed from whatever their rows hold and not stored.
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn matvec<const N: usize, const H: usize>(op: Matvec<'_, N, H>) {
    let Matvec { w, bias, x, n, acc } = op;
    let mut rows = [(0usize, 0usize); N];
    let mut values = [[0i32; N]; BLOCK];
    let pairs = live_pairs(x, n, &mut rows, &mut values);
    // SAFETY (every load and store below): `jc + 8 <= H`, the rows of `rows` are below `N`
    // and `k < pairs <= N`, so each reads or writes inside its array; the loads and stores
    // are the unaligned forms.
    for jc in (0..H).step_by(8) {
        let b = _mm256_loadu_si256(bias.as_ptr().add(jc).cast());
        let mut a = [b; BLOCK];
        for (k, &(i0, i1)) in rows.iter().enumerate().take(pairs) {
            let r0 = _mm_cvtepi8_epi16(_mm_loadl_epi64(
                w.as_ptr().add(i0).cast::<i8>().add(jc).cast(),
            ));
            let r1 = _mm_cvtepi8_epi16(_mm_loadl_epi64(
                w.as_ptr().add(i1).cast::<i8>().add(jc).cast(),
            ));
            let wv = _mm256_set_m128i(_mm_unpackhi_epi16(r0, r1), _mm_unpacklo_epi16(r0, r1));
            for (ap, vp) in a.iter_mut().zip(values.iter()) {
                let pair = *vp.as_ptr().add(k);
                *ap = _mm256_add_epi32(*ap, _mm256_madd_epi16(_mm256_set1_epi32(pair), wv));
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
unsafe fn dot<const N: usize, const H: usize>(op: Dot<'_, N, H>) {
    let Dot { w, g, n, out, .. } = op;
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

/// [`Requant::apply`](sdftrack_core::model::quant::fixed::Requant::apply) on eight lanes
/// (`fixed.rs`'s two steps, lane for lane), clamped to `[-q, q]`.
///
/// The doubling high multiply `(x * m + 2^30) >> 31` runs in 64 bits on the even and the
/// odd lanes apart (`vpmuldq` multiplies lanes 0, 2, 4, 6); the low 32 bits of an arithmetic
/// and of a logical right shift by 31 are the same, and AVX2 has only the logical one.
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn requant8(x: __m256i, mult: __m256i, shift: __m256i, q: __m256i) -> __m256i {
    let round = _mm256_set1_epi64x(1 << 30);
    let even = _mm256_add_epi64(_mm256_mul_epi32(x, mult), round);
    let odd = _mm256_add_epi64(
        _mm256_mul_epi32(_mm256_srli_epi64(x, 32), _mm256_srli_epi64(mult, 32)),
        round,
    );
    // Even lanes: (even >> 31) in the low halves; odd lanes: (odd << 1) holds odd >> 31 in
    // its high halves.
    let high = _mm256_blend_epi32(_mm256_srli_epi64(even, 31), _mm256_slli_epi64(odd, 1), 0xAA);
    // The one product that does not fit: i32::MIN * i32::MIN gives i32::MAX.
    let min = _mm256_set1_epi32(i32::MIN);
    let both_min = _mm256_and_si256(_mm256_cmpeq_epi32(x, min), _mm256_cmpeq_epi32(mult, min));
    let high = _mm256_blendv_epi8(high, _mm256_set1_epi32(i32::MAX), both_min);
    // Rounding divide by 2^shift, ties away from zero.
    let zero = _mm256_setzero_si256();
    let mask = _mm256_sub_epi32(
        _mm256_sllv_epi32(_mm256_set1_epi32(1), shift),
        _mm256_set1_epi32(1),
    );
    let remainder = _mm256_and_si256(high, mask);
    let threshold = _mm256_sub_epi32(_mm256_srai_epi32(mask, 1), _mm256_cmpgt_epi32(zero, high));
    let r = _mm256_sub_epi32(
        _mm256_srav_epi32(high, shift),
        _mm256_cmpgt_epi32(remainder, threshold),
    );
    _mm256_min_epi32(_mm256_max_epi32(r, _mm256_sub_epi32(zero, q)), q)
}

/// Each channel's multiplier and shift (mod 32, as `rdbpot` takes it) as `i32` lanes, for
/// the vector requantisations here and in `int8_512.rs`.
pub(super) fn lanes_of<const H: usize>(req: &[Requant; H]) -> ([i32; H], [i32; H]) {
    let mut mult = [0i32; H];
    let mut shift = [0i32; H];
    for ((m, s), r) in mult.iter_mut().zip(shift.iter_mut()).zip(req.iter()) {
        *m = r.multiplier;
        *s = i32::from(r.shift & 31);
    }
    (mult, shift)
}

/// [`requant8`] over the first `n` points, sixteen units at a time (two lanes of eight packed
/// to int16), zeroed where `mask` (the forward pre-activation) is not positive.
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn requant<const H: usize>(op: Requantise<'_, H>) {
    let (acc, req, mask, y) = (op.acc, op.req, op.mask, op.y);
    let (mult, shift) = lanes_of(req);
    // max/min in `requant_clamp`: a negative qmax clamps every value to -qmax.
    let q = _mm256_set1_epi32(i32::from(op.qmax));
    let zero = _mm256_setzero_si256();
    for p in 0..op.n.min(BLOCK) {
        // SAFETY: `j + 16 <= H`, so every load and store is inside its row.
        for j in (0..H).step_by(16) {
            let (a, m, s) = (acc[p].as_ptr(), mult.as_ptr(), shift.as_ptr());
            let load = |ptr: *const i32, k: usize| _mm256_loadu_si256(ptr.add(j + k).cast());
            let lo = requant8(load(a, 0), load(m, 0), load(s, 0), q);
            let hi = requant8(load(a, 8), load(m, 8), load(s, 8), q);
            // packs interleaves the 128-bit halves; the permute puts units back in order.
            let packed = _mm256_permute4x64_epi64(_mm256_packs_epi32(lo, hi), 0xD8);
            let out = match mask {
                Some(m) => {
                    let on =
                        _mm256_cmpgt_epi16(_mm256_loadu_si256(m[p].as_ptr().add(j).cast()), zero);
                    _mm256_and_si256(packed, on)
                }
                None => packed,
            };
            _mm256_storeu_si256(y[p].as_mut_ptr().add(j).cast(), out);
        }
    }
}

/// The f32 df/dz product, eight code rows at a time (eight accumulator chains of the eight
/// points' lanes): for every eight units the rows' int8 weights are converted to f32 with two
/// vector instructions into a small table, and each is then broadcast from it into one
/// multiply and one add (never fused), `j` ascending, as the portable product adds.
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn dz_product<const L: usize, const H: usize>(op: DzProduct<'_, L, H>) {
    let DzProduct { w1z, h, dz } = op;
    const ROWS: usize = 8;
    for k0 in (0..L).step_by(ROWS) {
        let mut acc = [_mm256_setzero_ps(); ROWS];
        let mut table = [[0.0f32; 8]; ROWS];
        for j0 in (0..H).step_by(8) {
            // SAFETY: `k0 + r < L` and `j0 + 8 <= H`: the loads and stores stay in their rows.
            for (r, t) in table.iter_mut().enumerate() {
                let q = _mm_loadl_epi64(w1z[k0 + r].as_ptr().add(j0).cast());
                _mm256_storeu_ps(t.as_mut_ptr(), _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(q)));
            }
            for t in 0..8 {
                let hj = _mm256_loadu_ps(h[j0 + t].as_ptr());
                for (a, row) in acc.iter_mut().zip(table.iter()) {
                    *a = _mm256_add_ps(*a, _mm256_mul_ps(_mm256_set1_ps(row[t]), hj));
                }
            }
        }
        let mut out = [[0.0f32; BLOCK]; ROWS];
        for (o, a) in out.iter_mut().zip(acc.iter()) {
            _mm256_storeu_ps(o.as_mut_ptr(), *a);
        }
        for (p, d) in dz.iter_mut().enumerate().take(BLOCK) {
            for (r, o) in out.iter().enumerate() {
                d[k0 + r] = o[p];
            }
        }
    }
}
