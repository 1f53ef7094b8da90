//! The f32 decoder's two products on AVX-512: sixteen outputs of one point a register.
//!
//! The core's kernels put a block's eight points in the lanes (`[f32; 8]` a unit, one
//! 256-bit register), so compiled for AVX-512 they gain the extra registers and not the
//! width. Here a register holds sixteen outputs of one point instead: per live input, one
//! load of sixteen weights serves all eight points, and each point's input is broadcast into
//! one multiply and one add (never fused), thirty-two outputs of all eight points at a time
//! (sixteen accumulators). At the end the 8 x 16 sums are transposed in registers (three
//! rounds of `vpermt2ps`) into the unit-major rows the decoder keeps.
//!
//! Each output's sum runs as in the portable kernels: from the bias (forward) or from `+0`
//! (backward), inputs ascending, over the same live inputs or gradient rows (the core's
//! `live_inputs` and `live_rows`, which say why leaving the others out keeps the bits). The backward products read the weights
//! transposed ([`F32Transposed`], built once per [`super::Wide`]): `g_in[i][p] = sum_j
//! w[i][j] g[j][p]` is then the forward form over `wt[j][i]`.

use super::Avx512;
use core::arch::x86_64::*;
use sdftrack_core::model::{
    live_inputs, live_rows, DefaultMlp, F32Kernels, Lanes, Tiled, BLOCK, DEFAULT_HIDDEN,
    DEFAULT_LATENT, WIDE_TILE,
};

const H: usize = DEFAULT_HIDDEN;
const L: usize = DEFAULT_LATENT;

/// The f32 model's hidden and code weights transposed, `wt[layer][out][in] =
/// w[layer][in][out]` and `zt[unit][k] = w1z[k][unit]` (224 KiB), for the AVX-512 backward
/// products; `from` names the matrices they were built from, so a product on any other
/// weights takes the portable kernel.
#[derive(Debug)]
pub struct F32Transposed {
    wt: Box<[[[f32; H]; H]; 3]>,
    zt: Box<[[f32; L]; H]>,
    from: [usize; 4],
}

impl F32Transposed {
    /// The transposed weights of `m`.
    pub(super) fn of(m: &DefaultMlp) -> Self {
        let mut wt = Box::new([[[0.0f32; H]; H]; 3]);
        for (t, layer) in wt.iter_mut().zip(m.w.iter()) {
            for (i, row) in layer.iter().enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    t[j][i] = v;
                }
            }
        }
        let mut zt = Box::new([[0.0f32; L]; H]);
        for (k, row) in m.w1z.iter().enumerate() {
            for (t, &v) in zt.iter_mut().zip(row.iter()) {
                t[k] = v;
            }
        }
        let [a, b, c] = &m.w;
        let from = [a.as_ptr(), b.as_ptr(), c.as_ptr(), m.w1z.as_ptr()].map(|p| p as usize);
        Self { wt, zt, from }
    }

    /// The transposed copy of `w`, when `w` is one of the matrices this was built from.
    fn of_matrix<const N: usize, const M: usize>(
        &self,
        w: &[[f32; M]; N],
    ) -> Option<&[[f32; N]; M]> {
        let k = self.from.iter().position(|&a| a == w.as_ptr() as usize)?;
        let t: &[[f32; N]; M] = match k {
            // SAFETY (both casts): the sizes are checked equal to the copy's first, so the
            // two array types are the same type.
            0..=2 if N == H && M == H => {
                let t = self.wt.get(k)?;
                #[allow(unsafe_code)]
                unsafe {
                    &*(t as *const [[f32; H]; H]).cast::<[[f32; N]; M]>()
                }
            }
            3 if N == L && M == H => {
                #[allow(unsafe_code)]
                unsafe {
                    &*(&*self.zt as *const [[f32; L]; H]).cast::<[[f32; N]; M]>()
                }
            }
            _ => return None,
        };
        Some(t)
    }
}

/// The AVX-512 f32 products, usable only with the proof that the CPU has AVX-512; with the
/// transposed weights, the backward products too. Shapes these do not cover take the core's
/// kernels at [`WIDE_TILE`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Avx512F32<'t>(pub(super) Avx512, pub(super) Option<&'t F32Transposed>);

impl F32Kernels for Avx512F32<'_> {
    #[inline(always)]
    fn dense_block<const N: usize>(
        &self,
        w: &[[f32; N]; N],
        b: &[f32; N],
        x: &Lanes<N>,
        y: &mut Lanes<N>,
    ) {
        if !N.is_multiple_of(32) {
            return Tiled::<WIDE_TILE>.dense_block(w, b, x, y);
        }
        let mut h = [[0.0f32; BLOCK]; N];
        let mut rows = [0usize; N];
        let live = live_inputs(x, &mut h, &mut rows);
        let inputs = rows.iter().copied().zip(h.iter()).take(live);
        // SAFETY: an `Avx512` exists only where the CPU reported AVX-512.
        #[allow(unsafe_code)]
        unsafe {
            lanes_product(w, Some(b), inputs, y)
        }
    }

    #[inline(always)]
    fn transposed_block<const N: usize, const M: usize>(
        &self,
        w: &[[f32; M]; N],
        g: &Lanes<M>,
        g_in: &mut [[f32; BLOCK]; N],
    ) {
        match self.1.and_then(|t| t.of_matrix(w)) {
            Some(wt) if N.is_multiple_of(32) => {
                let mut rows = [0usize; M];
                let live = live_rows(g, &mut rows);
                let inputs = rows.iter().take(live).filter_map(|&j| Some((j, g.get(j)?)));
                // SAFETY: as in `dense_block`.
                #[allow(unsafe_code)]
                unsafe {
                    lanes_product(wt, None, inputs, g_in)
                }
            }
            _ => Tiled::<WIDE_TILE>.transposed_block(w, g, g_in),
        }
    }
}

/// `y[o][p] = bias[o] + sum_i h_i[p] w[i][o]` (`+0` for a missing bias) over `inputs`, the
/// pairs `(i, h_i)` in ascending `i` (the core's live inputs or live gradient rows). `NO`
/// must be a multiple of 32.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512vnni")]
#[allow(unsafe_code)]
unsafe fn lanes_product<'a, const NI: usize, const NO: usize>(
    w: &[[f32; NO]; NI],
    bias: Option<&[f32; NO]>,
    inputs: impl Iterator<Item = (usize, &'a [f32; BLOCK])> + Clone,
    y: &mut [[f32; BLOCK]; NO],
) {
    for j0 in (0..NO).step_by(32) {
        // SAFETY (every load and store): `j0 + 32 <= NO` and the rows are below `NI`.
        let start = |c: usize| match bias {
            Some(b) => _mm512_loadu_ps(b.as_ptr().add(j0 + 16 * c)),
            None => _mm512_setzero_ps(),
        };
        let mut acc = [[start(0), start(1)]; BLOCK];
        for (i, hi) in inputs.clone() {
            let Some(wi) = w.get(i) else { continue };
            let w0 = _mm512_loadu_ps(wi.as_ptr().add(j0));
            let w1 = _mm512_loadu_ps(wi.as_ptr().add(j0 + 16));
            for (a, &hv) in acc.iter_mut().zip(hi.iter()) {
                let hb = _mm512_set1_ps(hv);
                a[0] = _mm512_add_ps(a[0], _mm512_mul_ps(hb, w0));
                a[1] = _mm512_add_ps(a[1], _mm512_mul_ps(hb, w1));
            }
        }
        for c in 0..2 {
            let half = acc.map(|a| a[c]);
            transpose_store(half, y.as_mut_ptr().add(j0 + 16 * c).cast());
        }
    }
}

/// Stores `a[p][o]` (eight registers: sixteen outputs of each of eight points) as sixteen
/// unit-major rows `dst[o * 8 + p]`: three rounds of two-register permutes, each exchanging
/// one bit of the point index (the register) with one bit of the output index (the lane);
/// register `m` then holds rows `2m` and `2m + 1`.
///
/// # Safety
/// `dst` must be valid for writing 128 floats.
#[target_feature(enable = "avx512f")]
#[allow(unsafe_code)]
unsafe fn transpose_store(mut a: [__m512; 8], dst: *mut f32) {
    let idx = |v: [i32; 16]| _mm512_loadu_si512(v.as_ptr().cast());
    let rounds = [
        (
            1,
            idx([0, 16, 4, 20, 8, 24, 12, 28, 1, 17, 5, 21, 9, 25, 13, 29]),
            idx([2, 18, 6, 22, 10, 26, 14, 30, 3, 19, 7, 23, 11, 27, 15, 31]),
        ),
        (
            2,
            idx([0, 1, 16, 17, 4, 5, 20, 21, 8, 9, 24, 25, 12, 13, 28, 29]),
            idx([2, 3, 18, 19, 6, 7, 22, 23, 10, 11, 26, 27, 14, 15, 30, 31]),
        ),
        (
            4,
            idx([0, 1, 2, 3, 16, 17, 18, 19, 8, 9, 10, 11, 24, 25, 26, 27]),
            idx([4, 5, 6, 7, 20, 21, 22, 23, 12, 13, 14, 15, 28, 29, 30, 31]),
        ),
    ];
    for (bit, lo, hi) in rounds {
        for r in (0..8).filter(|r| r & bit == 0) {
            let (x, y) = (a[r], a[r | bit]);
            a[r] = _mm512_permutex2var_ps(x, lo, y);
            a[r | bit] = _mm512_permutex2var_ps(x, hi, y);
        }
    }
    for (m, v) in a.iter().enumerate() {
        // SAFETY: `16 * m + 16 <= 128`.
        _mm512_storeu_ps(dst.add(16 * m), *v);
    }
}
