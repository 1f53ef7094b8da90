//! The decoder on the host's widest vector unit, chosen at run time: the same bits.
//!
//! x86-64's baseline target is SSE2 only, so the core's kernels, compiled for it, use 128-bit
//! vectors. [`Wide`] wraps a decoder and, where the CPU has AVX2, runs the same kernels
//! compiled inside a `#[target_feature(enable = "avx2")]` function (the core marks them
//! `#[inline(always)]` for this). Every output keeps its own accumulator added to in a fixed
//! order and no fused multiply-add is emitted (Rust never contracts `a * b + c`), so the
//! vector width changes the speed and never a bit: the tests here compare both paths bit for
//! bit, and `cargo xtask cross` checks the baseline path against wasm32 and the Cortex-M4F.
//!
//! `SDFTRACK_SIMD=baseline` in the environment forces the baseline kernels (for comparisons).

use sdftrack_core::model::quant::{QCodeBias, QScratch};
use sdftrack_core::model::{CodeBias, DefaultMlp, DefaultQMlp, Scratch, SdfDecoder, SdfGrad};

/// Which compilation of the kernels runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// The target's baseline (SSE2 on x86-64; the only one elsewhere).
    Baseline,
    /// 256-bit AVX2 (x86-64 only, when the CPU has it).
    Avx2,
}

impl Level {
    /// The widest level this CPU runs, unless `SDFTRACK_SIMD=baseline` asks for the baseline.
    pub fn detect() -> Level {
        if std::env::var("SDFTRACK_SIMD").is_ok_and(|v| v == "baseline") {
            return Level::Baseline;
        }
        Level::best()
    }

    /// The widest level this CPU runs.
    pub fn best() -> Level {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Level::Avx2;
        }
        Level::Baseline
    }

    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => {
                if cfg!(target_arch = "x86_64") {
                    "SSE2"
                } else {
                    "baseline"
                }
            }
            Level::Avx2 => "AVX2",
        }
    }
}

/// A decoder run at a chosen [`Level`].
#[derive(Debug, Clone, Copy)]
pub struct Wide<'a, M> {
    model: &'a M,
    level: Level,
}

impl<'a, M> Wide<'a, M> {
    /// `model` at [`Level::detect`].
    pub fn new(model: &'a M) -> Self {
        Self::at(model, Level::detect())
    }

    /// `model` at `level`; a level the CPU lacks falls back to the baseline.
    pub fn at(model: &'a M, level: Level) -> Self {
        let level = if level == Level::Avx2 && Level::best() != Level::Avx2 {
            Level::Baseline
        } else {
            level
        };
        Self { model, level }
    }

    /// The level that runs.
    pub fn level(&self) -> Level {
        self.level
    }
}

/// A decoder the host can run at its widest level (the f32 and int8 models).
pub trait HostDecoder: SdfDecoder<64> + Sync {
    /// This decoder wrapped for the host's widest level.
    type Wide<'a>: SdfDecoder<64, Prepared = Self::Prepared, Scratch = Self::Scratch> + Sync
    where
        Self: 'a;
    /// The wrapper at `level` (the baseline where the CPU lacks it).
    fn wide_at(&self, level: Level) -> Self::Wide<'_>;
    /// The wrapper at [`Level::detect`].
    fn wide(&self) -> Self::Wide<'_> {
        self.wide_at(Level::detect())
    }
}

impl HostDecoder for DefaultMlp {
    type Wide<'a> = Wide<'a, DefaultMlp>;
    fn wide_at(&self, level: Level) -> Wide<'_, DefaultMlp> {
        Wide::at(self, level)
    }
}

impl HostDecoder for DefaultQMlp {
    type Wide<'a> = Wide<'a, DefaultQMlp>;
    fn wide_at(&self, level: Level) -> Wide<'_, DefaultQMlp> {
        Wide::at(self, level)
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::*;
    use sdftrack_core::model::WIDE_TILE;

    #[target_feature(enable = "avx2")]
    pub(super) fn forward(m: &DefaultMlp, cb: &CodeBias<128>, p: &[[f32; 3]], out: &mut [f32]) {
        m.forward_inline::<WIDE_TILE>(cb, p, out);
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn backward(
        m: &DefaultMlp,
        cb: &CodeBias<128>,
        p: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut Scratch<128>,
    ) {
        m.backward_inline::<WIDE_TILE>(cb, p, out, dz, scratch);
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn q_forward(m: &DefaultQMlp, cb: &QCodeBias<128>, p: &[[f32; 3]], out: &mut [f32]) {
        m.forward_inline(cb, p, out);
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn q_backward(
        m: &DefaultQMlp,
        cb: &QCodeBias<128>,
        p: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut QScratch<128>,
    ) {
        m.backward_inline(cb, p, out, dz, scratch);
    }
}

impl SdfDecoder<64> for Wide<'_, DefaultMlp> {
    type Prepared = CodeBias<128>;
    type Scratch = Scratch<128>;

    fn new_scratch() -> Scratch<128> {
        Scratch::new()
    }
    fn prepare(&self, z: &[f32; 64]) -> CodeBias<128> {
        self.model.code_bias(z)
    }
    fn eval(&self, code: &CodeBias<128>, points: &[[f32; 3]], out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if self.level == Level::Avx2 {
            // SAFETY: `level` is `Avx2` only when the CPU reported AVX2 (`Wide::at`).
            #[allow(unsafe_code)]
            unsafe {
                avx2::forward(self.model, code, points, out)
            };
            return;
        }
        self.model.forward(code, points, out);
    }
    fn eval_grad(
        &self,
        code: &CodeBias<128>,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut Scratch<128>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if self.level == Level::Avx2 {
            // SAFETY: as in `eval`.
            #[allow(unsafe_code)]
            unsafe {
                avx2::backward(self.model, code, points, out, dz, scratch)
            };
            return;
        }
        self.model.backward(code, points, out, dz, scratch);
    }
    fn mean_code(&self) -> [f32; 64] {
        self.model.mean_code
    }
}

impl SdfDecoder<64> for Wide<'_, DefaultQMlp> {
    type Prepared = QCodeBias<128>;
    type Scratch = QScratch<128>;

    fn new_scratch() -> QScratch<128> {
        <DefaultQMlp as SdfDecoder<64>>::new_scratch()
    }
    fn prepare(&self, z: &[f32; 64]) -> QCodeBias<128> {
        self.model.prepare(z)
    }
    fn eval(&self, code: &QCodeBias<128>, points: &[[f32; 3]], out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if self.level == Level::Avx2 {
            // SAFETY: as for the f32 model.
            #[allow(unsafe_code)]
            unsafe {
                avx2::q_forward(self.model, code, points, out)
            };
            return;
        }
        self.model.eval(code, points, out);
    }
    fn eval_grad(
        &self,
        code: &QCodeBias<128>,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut QScratch<128>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if self.level == Level::Avx2 {
            // SAFETY: as for the f32 model.
            #[allow(unsafe_code)]
            unsafe {
                avx2::q_backward(self.model, code, points, out, dz, scratch)
            };
            return;
        }
        self.model.eval_grad(code, points, out, dz, scratch);
    }
    fn mean_code(&self) -> [f32; 64] {
        SdfDecoder::mean_code(self.model)
    }
}

#[cfg(test)]
mod tests;
