//! The int8 decoder's two products on the Cortex-M4's DSP instructions.
//!
//! The core's portable integer kernels compile to one 16 x 16-bit multiply-accumulate per
//! product (`SMLABB` or `MLA`), each with its own load of an int8 weight; the forward
//! product also loads and stores an accumulator in memory for every one or two products.
//! Here the weights are loaded four at a time, as one word, and unpacked by `SXTB16`, which
//! sign-extends bytes 0 and 2 of a word into its two halves (`SXTB16 w, ROR #8`: bytes 1
//! and 3):
//!
//! - The backward pass's transposed products (`dot_block`, half of the `embedded` run's
//!   cycles with the portable kernels): each point's gradient is regrouped once per block to
//!   match, `(g[j], g[j + 2])` and `(g[j + 1], g[j + 3])` in one word each, so `SMLAD` adds
//!   two products at once; four points share each unpacked weight word. A row whose unit
//!   is off for all four points is skipped: the caller masks those sums ([`Dot::needed`]),
//!   and on a tracked object that is about half the rows.
//! - The forward product (`matvec_block`): each point's nonzero inputs (about half, after
//!   the ReLU) are listed once with their weight rows; then for every four outputs the four
//!   accumulators stay in registers while the list passes, two entries a pass, each entry
//!   one weight word and four `SMLABB`/`SMLABT` (the input times the low or the high half).
//!   Written like the transposed product instead (`SMLAD` on pairs of inputs, the rows'
//!   words paired across rows), it ran more cycles than the core's kernel: its accumulators
//!   went through memory, and a pair of inputs is zero less often than one
//!   (`docs/performance.md`).
//!
//! Integer sums are exact and these instructions wrap like the core's `wrapping_add`, so the
//! sums equal the portable kernels' bit for bit whatever order they are added in (the core's
//! module docs bound every partial sum inside `i32`). The requantisation and the f32 df/dz
//! product stay the core's. `cargo xtask cross` checks the result: the golden int8 case and
//! the int8 tracker images run through [`Dsp`] and are compared bit for bit with the host's
//! portable kernels; `panic_check` links the tracker on [`Dsp`] with `panic-never`.
// Inline assembly for the DSP instructions Rust has no stable intrinsic for (`SMLABB` and
// `SMLABT` the compiler emits itself from the shifts and multiplies).
#![allow(unsafe_code)]

use sdftrack_core::model::quant::QMlp;
use sdftrack_core::model::quant::{
    Dot, IntKernels, Matvec, Portable, QCodeBias, QScratch, DEFAULT_DZ_PATH,
};
use sdftrack_core::model::{SdfDecoder, SdfGrad, BLOCK, DEFAULT_HIDDEN, DEFAULT_LATENT};

/// The longest row [`Dsp::dot_block`] takes (the default model's width); longer ones, or
/// lengths not a multiple of 4, take the portable kernel.
const MAX_ROW: usize = DEFAULT_HIDDEN;

/// The most inputs [`Dsp::matvec_block`] takes (the default model's width); more take the
/// portable kernel.
const MAX_INPUTS: usize = DEFAULT_HIDDEN;

/// Points sharing each unpacked weight word.
const GROUP: usize = 4;

/// The int8 model with the DSP kernels: the decoder the Cortex-M4F images run (the default
/// model, or the device model `DEVICE_HIDDEN` wide; widths up to the default's).
#[derive(Debug, Clone, Copy)]
pub struct Dsp<'m, const H: usize = DEFAULT_HIDDEN>(pub &'m QMlp<DEFAULT_LATENT, H>);

/// The kernels, for [`DefaultQMlp::forward_with`] and [`DefaultQMlp::backward_with`].
#[derive(Debug, Clone, Copy, Default)]
pub struct DspKernels;

impl IntKernels for DspKernels {
    #[inline(always)]
    fn matvec_block<const N: usize, const H: usize>(&self, op: Matvec<'_, N, H>) {
        if !H.is_multiple_of(4) || N > MAX_INPUTS {
            return Portable.matvec_block(op);
        }
        matvec_block(op);
    }

    #[inline(always)]
    fn dot_block<const N: usize, const H: usize>(&self, op: Dot<'_, N, H>) {
        if !H.is_multiple_of(4) || H > MAX_ROW {
            return Portable.dot_block(op);
        }
        dot_block(op);
    }
}

impl<const H: usize> SdfDecoder<DEFAULT_LATENT> for Dsp<'_, H> {
    type Prepared = QCodeBias<H>;
    type Scratch = QScratch<H>;

    fn new_scratch() -> Self::Scratch {
        QScratch::new()
    }
    fn prepare(&self, z: &[f32; DEFAULT_LATENT]) -> Self::Prepared {
        self.0.prepare(z)
    }
    fn eval(&self, code: &Self::Prepared, points: &[[f32; 3]], out: &mut [f32]) {
        self.0.forward_with(&DspKernels, code, points, out);
    }
    fn eval_grad(
        &self,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; DEFAULT_LATENT]]>,
        scratch: &mut Self::Scratch,
    ) {
        let path = DEFAULT_DZ_PATH;
        self.0
            .backward_with(&DspKernels, path, scratch, code, points, out, dz);
    }
    fn mean_code(&self) -> [f32; DEFAULT_LATENT] {
        self.0.mean_code()
    }
}

/// Parses `blob` into `model` (a tracker image's static) and puts the model with the DSP
/// kernels into `slot`: the decoder the image tracks with. `None` if either static was already
/// taken or the blob is rejected.
pub fn load<const H: usize>(
    model: Option<&'static mut QMlp<DEFAULT_LATENT, H>>,
    slot: Option<&'static mut Option<Dsp<'static, H>>>,
    blob: &[u8],
) -> Option<&'static Dsp<'static, H>> {
    let q = model?;
    q.load_blob(blob).ok()?;
    Some(slot?.insert(Dsp(q)))
}

/// `acc[p][j] = bias[j] + sum_i x[p][i] * w[i][j]` for the first `n` points (`H` a multiple
/// of 4, `N` at most [`MAX_INPUTS`]): per point, its nonzero inputs are listed once; then
/// for every four outputs the four accumulators stay in registers while the list passes,
/// each entry one weight word unpacked by `SXTB16` into four 16 x 16-bit multiply-adds
/// (`SMLABB`/`SMLABT`).
#[inline(always)]
fn matvec_block<const N: usize, const H: usize>(op: Matvec<'_, N, H>) {
    let Matvec { w, bias, x, n, acc } = op;
    let Some(first) = w.first() else {
        return Portable.matvec_block(Matvec { w, bias, x, n, acc });
    };
    for (ap, xp) in acc.iter_mut().zip(x.iter()).take(n) {
        // The nonzero inputs' weight rows and values (entries past `len` unused).
        let mut list = [(first, 0u32); MAX_INPUTS];
        let mut len = 0;
        for (row, &xv) in w.iter().zip(xp.iter()) {
            if xv == 0 {
                continue;
            }
            if let Some(slot) = list.get_mut(len) {
                *slot = (row, u32::from(xv as u16));
                len += 1;
            }
        }
        // An even length (a zero input added if need be), for two entries a pass.
        len += len % 2;
        let list = list.get(..len).unwrap_or(&[]);
        let groups = ap.chunks_exact_mut(4).zip(bias.chunks_exact(4));
        for ((out, b), j) in groups.zip((0..H).step_by(4)) {
            let mut s = [0i32; 4];
            s.copy_from_slice(b);
            for two in list.chunks_exact(2) {
                for &(row, xv) in two {
                    let w4 = word(row.get(j..j + 4).unwrap_or(&[]));
                    let (even, odd) = (sxtb16::<0>(w4), sxtb16::<8>(w4));
                    s[0] = smlabb(xv, even, s[0]);
                    s[1] = smlabb(xv, odd, s[1]);
                    s[2] = smlabt(xv, even, s[2]);
                    s[3] = smlabt(xv, odd, s[3]);
                }
            }
            out.copy_from_slice(&s);
        }
    }
}

/// `out[p][i] = sum_j w[i][j] * g[p][j]` for the first `n` points (`H` a multiple of 4, at
/// most [`MAX_ROW`]); where the caller needs only some outputs ([`Dot::needed`]), the rows
/// none of a group's four points needs are skipped (and left at 0).
#[inline(always)]
fn dot_block<const N: usize, const H: usize>(op: Dot<'_, N, H>) {
    let Dot {
        w,
        g,
        n,
        out,
        needed,
    } = op;
    // Each point's gradient as SMLAD operands: per four entries, the word (g[j], g[j + 2])
    // then the word (g[j + 1], g[j + 3]). Points past `n` stay zero (computed, not stored).
    let mut pairs = [[0u32; MAX_ROW / 2]; BLOCK];
    for (dst, src) in pairs.iter_mut().zip(g.iter()).take(n) {
        for (d, s) in dst.chunks_exact_mut(2).zip(src.chunks_exact(4)) {
            if let ([d0, d1], [g0, g1, g2, g3]) = (d, s) {
                *d0 = halves(*g0, *g2);
                *d1 = halves(*g1, *g3);
            }
        }
    }
    for (i, row) in w.iter().enumerate() {
        for (group, base) in pairs.chunks_exact(GROUP).zip((0..BLOCK).step_by(GROUP)) {
            if base >= n {
                break;
            }
            let mut acc = [0i32; GROUP];
            // A row none of the group's points needs (its unit off for all of them) is
            // left at 0: the caller masks it.
            let wanted = needed.is_none_or(|m| {
                m.iter()
                    .skip(base)
                    .take(GROUP.min(n.saturating_sub(base)))
                    .any(|mp| mp.get(i).is_some_and(|&v| v > 0))
            });
            for (c, quad) in row.chunks_exact(4).enumerate().filter(|_| wanted) {
                let w4 = word(quad);
                let (even, odd) = (sxtb16::<0>(w4), sxtb16::<8>(w4));
                for (s, gp) in acc.iter_mut().zip(group.iter()) {
                    let (Some(&ge), Some(&go)) = (gp.get(2 * c), gp.get(2 * c + 1)) else {
                        continue;
                    };
                    *s = smlad(even, ge, *s);
                    *s = smlad(odd, go, *s);
                }
            }
            for (k, &s) in acc.iter().enumerate() {
                if base + k < n {
                    if let Some(slot) = out.get_mut(base + k).and_then(|o| o.get_mut(i)) {
                        *slot = s;
                    }
                }
            }
        }
    }
}

/// Four int8 weights as one word, `q[0]` in bits 0-7.
#[inline(always)]
fn word(q: &[i8]) -> u32 {
    match q {
        &[a, b, c, d] => u32::from_le_bytes([a, b, c, d].map(|v| v as u8)),
        _ => 0,
    }
}

/// Two int16 values as one word, `lo` in bits 0-15.
#[inline(always)]
fn halves(lo: i16, hi: i16) -> u32 {
    u32::from(lo as u16) | (u32::from(hi as u16) << 16)
}

/// `acc + x.lo * y.lo + x.hi * y.hi` (signed halves), wrapping: `SMLAD`.
#[inline(always)]
fn smlad(x: u32, y: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: a register-only instruction (it may set the sticky Q flag, which nothing
    // reads).
    unsafe {
        core::arch::asm!(
            "smlad {r}, {x}, {y}, {a}",
            r = lateout(reg) r,
            x = in(reg) x,
            y = in(reg) y,
            a = in(reg) acc,
            options(pure, nomem, nostack),
        );
    }
    r
}

/// `acc + x.lo * y.lo` (signed halves), wrapping: `SMLABB`.
#[inline(always)]
fn smlabb(x: u32, y: u32, acc: i32) -> i32 {
    acc.wrapping_add(i32::from(x as u16 as i16) * i32::from(y as u16 as i16))
}

/// `acc + x.lo * y.hi` (signed halves), wrapping: `SMLABT`.
#[inline(always)]
fn smlabt(x: u32, y: u32, acc: i32) -> i32 {
    acc.wrapping_add(i32::from(x as u16 as i16) * i32::from((y >> 16) as u16 as i16))
}

/// Bytes 0 and 2 of `x` rotated right by `ROR` bits (0, 8, 16 or 24), sign-extended into
/// the two halves: `SXTB16`. `sxtb16::<8>` takes bytes 1 and 3.
#[inline(always)]
fn sxtb16<const ROR: u32>(x: u32) -> u32 {
    let r: u32;
    // SAFETY: a register-only instruction that leaves the flags alone.
    unsafe {
        core::arch::asm!(
            "sxtb16 {r}, {x}, ror #{ror}",
            r = lateout(reg) r,
            x = in(reg) x,
            ror = const ROR,
            options(pure, nomem, nostack, preserves_flags),
        );
    }
    r
}
