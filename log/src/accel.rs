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
//! The int8 model's AVX2 path also replaces the core's portable integer kernels with its own
//! (`int8.rs`: `vpmaddwd` products, vectorised requantisation); its baseline does the same
//! with SSE2's `pmaddwd` on x86-64 (`sse2.rs`, the products only) and with wasm's dot product
//! in the browser build (`simd128.rs`); integer sums are exact, so these give the same bits
//! too, and the core's portable kernels stay the reference the tests compare them with.
//!
//! Where the CPU also has AVX-512 (F, BW, VL and VNNI: Ice Lake, Zen 4 and later), a third
//! level runs: the f32 kernels compiled for it (32 vector registers, so twice the tile), and
//! for the int8 model `avx512.rs`, whose products are `vpdpwssd` (VNNI: two int16 x int16
//! products added into an int32 lane in one instruction, sixteen lanes).
//!
//! `SDFTRACK_SIMD=baseline` or `SDFTRACK_SIMD=avx2` in the environment caps the level (for
//! comparisons).

use sdftrack_core::model::quant::{QCodeBias, QScratch};
use sdftrack_core::model::{
    CodeBias, DefaultMlp, DefaultQMlp, DeviceMlp, DeviceQMlp, Scratch, SdfDecoder, SdfGrad,
    DEVICE_HIDDEN,
};

/// Which compilation of the kernels runs, narrowest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// The target's baseline (SSE2 on x86-64; the only one elsewhere).
    Baseline,
    /// 256-bit AVX2 (x86-64 only, when the CPU has it).
    Avx2,
    /// AVX-512 with BW, VL and VNNI (x86-64 only, when the CPU has all four, and AVX2).
    Avx512,
}

impl Level {
    /// The widest level this CPU runs, capped by `SDFTRACK_SIMD=baseline` or
    /// `SDFTRACK_SIMD=avx2` where the environment has one.
    pub fn detect() -> Level {
        let cap = match std::env::var("SDFTRACK_SIMD").as_deref() {
            Ok("baseline") => Level::Baseline,
            Ok("avx2") => Level::Avx2,
            _ => Level::Avx512,
        };
        Level::best().min(cap)
    }

    /// The widest level this CPU runs.
    pub fn best() -> Level {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            let avx2 = has!("avx2");
            if avx2 && has!("avx512f") && has!("avx512bw") && has!("avx512vl") && has!("avx512vnni")
            {
                return Level::Avx512;
            }
            if avx2 {
                return Level::Avx2;
            }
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
            Level::Avx512 => "AVX-512",
        }
    }
}

/// The level a [`Wide`] runs, with the proof that the CPU has it.
#[derive(Debug, Clone, Copy)]
enum Cpu {
    Baseline,
    Avx2(Avx2),
    Avx512(Avx512),
}

/// A decoder run at a chosen [`Level`].
#[derive(Debug, Clone)]
pub struct Wide<'a, M: HostDecoder> {
    model: &'a M,
    /// The compilation that runs.
    cpu: Cpu,
    /// The model's weights in the order its AVX2 and AVX-512 kernels also want, where it has
    /// such ([`HostDecoder::Extra`]), built once here.
    extra: Option<std::sync::Arc<M::Extra>>,
}

impl<'a, M: HostDecoder> Wide<'a, M> {
    /// `model` at [`Level::detect`].
    pub fn new(model: &'a M) -> Self {
        Self::at(model, Level::detect())
    }

    /// `model` at `level`, or at the widest level below it that the CPU has.
    pub fn at(model: &'a M, level: Level) -> Self {
        let cpu = match level.min(Level::best()) {
            Level::Baseline => Cpu::Baseline,
            Level::Avx2 => Cpu::Avx2(Avx2(())),
            Level::Avx512 => Cpu::Avx512(Avx512(())),
        };
        let extra = model
            .extra(level.min(Level::best()))
            .map(std::sync::Arc::new);
        Self { model, cpu, extra }
    }

    /// The level that runs.
    pub fn level(&self) -> Level {
        match self.cpu {
            Cpu::Baseline => Level::Baseline,
            Cpu::Avx2(_) => Level::Avx2,
            Cpu::Avx512(_) => Level::Avx512,
        }
    }
}

/// Implements [`HostDecoder`] for a model by naming its two kernels in `mod avx2` and in
/// `mod avx512` (on other architectures no [`Avx2`] or [`Avx512`] is ever made, and the
/// baseline runs); the braces hold further methods of the impl.
macro_rules! wide_kernels {
    ($model:ty, $prepared:ty, $scratch:ty, $forward:ident, $backward:ident $(, { $($more:tt)* })?) => {
        impl HostDecoder for $model {
            $($($more)*)?
            wide_kernels!(@level eval_avx2, eval_grad_avx2, Avx2, avx2,
                $prepared, $scratch, $forward, $backward);
            wide_kernels!(@level eval_avx512, eval_grad_avx512, Avx512, avx512,
                $prepared, $scratch, $forward, $backward);
        }
    };
    // One level's two methods: the proof type `$cpu`, the kernels in `mod $module`.
    (@level $eval:ident, $eval_grad:ident, $cpu:ty, $module:ident,
        $prepared:ty, $scratch:ty, $forward:ident, $backward:ident) => {
        fn $eval(
            &self,
            _cpu: $cpu,
            _extra: Option<&Self::Extra>,
            code: &$prepared,
            p: &[[f32; 3]],
            out: &mut [f32],
        ) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the proof `_cpu` exists only where the CPU reported the level's
            // features (`Wide::at`).
            #[allow(unsafe_code)]
            unsafe {
                $module::$forward(self, _extra, code, p, out)
            }
            #[cfg(not(target_arch = "x86_64"))]
            self.eval(code, p, out)
        }
        #[allow(clippy::too_many_arguments)]
        fn $eval_grad(
            &self,
            _cpu: $cpu,
            _extra: Option<&Self::Extra>,
            code: &$prepared,
            p: &[[f32; 3]],
            out: &mut [SdfGrad],
            dz: Option<&mut [[f32; 64]]>,
            scratch: &mut $scratch,
        ) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in the level's `eval`.
            #[allow(unsafe_code)]
            unsafe {
                $module::$backward(self, _extra, code, p, out, dz, scratch)
            }
            #[cfg(not(target_arch = "x86_64"))]
            self.eval_grad(code, p, out, dz, scratch)
        }
    };
}

/// The baseline level's two methods for an int8 model `$h` wide: its products in SSE2 on
/// x86-64 (`sse2.rs`) and in wasm SIMD in the browser build (`simd128.rs`), where those are
/// built; elsewhere the trait's defaults (the portable kernels).
macro_rules! int8_baseline {
    ($h:expr) => {
        #[cfg(any(
            target_arch = "x86_64",
            all(target_arch = "wasm32", target_feature = "simd128")
        ))]
        fn eval_baseline(&self, code: &QCodeBias<{ $h }>, p: &[[f32; 3]], out: &mut [f32]) {
            self.forward_with(&BaselineInt, code, p, out);
        }
        #[cfg(any(
            target_arch = "x86_64",
            all(target_arch = "wasm32", target_feature = "simd128")
        ))]
        fn eval_grad_baseline(
            &self,
            code: &QCodeBias<{ $h }>,
            p: &[[f32; 3]],
            out: &mut [SdfGrad],
            dz: Option<&mut [[f32; 64]]>,
            scratch: &mut QScratch<{ $h }>,
        ) {
            let path = sdftrack_core::model::quant::DEFAULT_DZ_PATH;
            self.backward_with(&BaselineInt, path, scratch, code, p, out, dz);
        }
    };
}

wide_kernels!(
    DefaultMlp,
    CodeBias<128>,
    Scratch<128>,
    forward,
    backward,
    {
        // The weights transposed for the AVX-512 backward products (`f32_512.rs`).
        #[cfg(target_arch = "x86_64")]
        type Extra = f32_512::F32Transposed;
        #[cfg(not(target_arch = "x86_64"))]
        type Extra = ();
        #[cfg(target_arch = "x86_64")]
        fn extra(&self, level: Level) -> Option<f32_512::F32Transposed> {
            (level == Level::Avx512).then(|| f32_512::F32Transposed::of(self))
        }
    }
);
wide_kernels!(
    DefaultQMlp,
    QCodeBias<128>,
    QScratch<128>,
    q_forward,
    q_backward,
    {
        // The hidden weights transposed for the AVX2 and AVX-512 backward passes (`int8.rs`).
        #[cfg(target_arch = "x86_64")]
        type Extra = int8::Transposed;
        #[cfg(not(target_arch = "x86_64"))]
        type Extra = ();
        #[cfg(target_arch = "x86_64")]
        fn extra(&self, level: Level) -> Option<int8::Transposed> {
            (level >= Level::Avx2).then(|| int8::Transposed::of(self))
        }
        int8_baseline!(128);
    }
);

/// Implements [`HostDecoder`] for a model that has no wide kernels of its own: every level
/// runs its baseline (the AVX2 and AVX-512 kernels are built for the default width, and the
/// bits are the same on every level). The device model's, which the host runs to check the
/// microcontroller and to score what it tracks, not for speed.
macro_rules! baseline_kernels {
    ($model:ty, $prepared:ty, $scratch:ty $(, { $($more:tt)* })?) => {
        impl HostDecoder for $model {
            type Extra = ();
            $($($more)*)?
            baseline_kernels!(@level eval_avx2, eval_grad_avx2, Avx2, $prepared, $scratch);
            baseline_kernels!(@level eval_avx512, eval_grad_avx512, Avx512, $prepared, $scratch);
        }
    };
    // One level's two methods, both the baseline's.
    (@level $eval:ident, $eval_grad:ident, $cpu:ty, $prepared:ty, $scratch:ty) => {
        fn $eval(&self, _cpu: $cpu, _extra: Option<&()>, code: &$prepared, p: &[[f32; 3]], out: &mut [f32]) {
            self.eval_baseline(code, p, out);
        }
        fn $eval_grad(
            &self,
            _cpu: $cpu,
            _extra: Option<&()>,
            code: &$prepared,
            p: &[[f32; 3]],
            out: &mut [SdfGrad],
            dz: Option<&mut [[f32; 64]]>,
            scratch: &mut $scratch,
        ) {
            self.eval_grad_baseline(code, p, out, dz, scratch);
        }
    };
}

baseline_kernels!(DeviceMlp, CodeBias<DEVICE_HIDDEN>, Scratch<DEVICE_HIDDEN>);
baseline_kernels!(
    DeviceQMlp,
    QCodeBias<DEVICE_HIDDEN>,
    QScratch<DEVICE_HIDDEN>,
    {
        int8_baseline!(DEVICE_HIDDEN);
    }
);

#[cfg(target_arch = "x86_64")]
mod f32_512;
#[cfg(target_arch = "x86_64")]
mod int8;
#[cfg(target_arch = "x86_64")]
mod int8_512;
#[cfg(any(test, feature = "kernel-check"))]
pub mod int_check;
#[cfg(any(
    target_arch = "x86_64",
    all(target_arch = "wasm32", target_feature = "simd128")
))]
mod live;
#[cfg(any(
    target_arch = "x86_64",
    all(target_arch = "wasm32", target_feature = "simd128")
))]
mod pair_madd;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
mod simd128;
#[cfg(target_arch = "x86_64")]
mod sse2;

/// The int8 model's integer kernels on the baseline level, where the target has wider ones
/// than the core's portable kernels: SSE2's `pmaddwd` on x86-64, wasm's dot product in the
/// browser build (public there for the page's self-check, `sdftrack_check_int_kernels`).
#[cfg(any(
    target_arch = "x86_64",
    all(target_arch = "wasm32", target_feature = "simd128")
))]
pub use pair_madd::BaselineInt;

/// A level's four entry points, the model's batched calls compiled with `$features` on,
/// over the f32 kernels `$f32` and the int8 kernels `$int` (each made from the model's
/// extra, `Option<&Extra>`; paths in them are relative to the new module). Only called
/// with a proof that the CPU has the features.
macro_rules! level_module {
    ($module:ident, $features:literal, $f32:expr, $int:expr) => {
        #[cfg(target_arch = "x86_64")]
        mod $module {
            use super::f32_512::F32Transposed;
            use super::int8::Transposed;
            use super::*;
            use sdftrack_core::model::quant::DEFAULT_DZ_PATH;

            #[target_feature(enable = $features)]
            pub(super) fn forward(
                m: &DefaultMlp,
                t: Option<&F32Transposed>,
                cb: &CodeBias<128>,
                p: &[[f32; 3]],
                out: &mut [f32],
            ) {
                m.forward_with(&($f32)(t), cb, p, out);
            }

            #[target_feature(enable = $features)]
            pub(super) fn backward(
                m: &DefaultMlp,
                t: Option<&F32Transposed>,
                cb: &CodeBias<128>,
                p: &[[f32; 3]],
                out: &mut [SdfGrad],
                dz: Option<&mut [[f32; 64]]>,
                scratch: &mut Scratch<128>,
            ) {
                m.backward_with(&($f32)(t), cb, p, out, dz, scratch);
            }

            #[target_feature(enable = $features)]
            pub(super) fn q_forward(
                m: &DefaultQMlp,
                t: Option<&Transposed>,
                cb: &QCodeBias<128>,
                p: &[[f32; 3]],
                out: &mut [f32],
            ) {
                m.forward_with(&($int)(t), cb, p, out);
            }

            #[target_feature(enable = $features)]
            pub(super) fn q_backward(
                m: &DefaultQMlp,
                t: Option<&Transposed>,
                cb: &QCodeBias<128>,
                p: &[[f32; 3]],
                out: &mut [SdfGrad],
                dz: Option<&mut [[f32; 64]]>,
                scratch: &mut QScratch<128>,
            ) {
                let k = ($int)(t);
                m.backward_with(&k, DEFAULT_DZ_PATH, scratch, cb, p, out, dz);
            }
        }
    };
}

// AVX2: the core's f32 kernels at the wide tile (the f32 model has no AVX2 extra) and the
// int8 kernels of `int8.rs`. Running there means the CPU has AVX2.
level_module!(
    avx2,
    "avx2",
    |_: Option<&F32Transposed>| sdftrack_core::model::Tiled::<{ sdftrack_core::model::WIDE_TILE }>,
    |t| super::int8::Avx2Int(Avx2(()), t)
);
// AVX-512: the kernels of `f32_512.rs` and `int8_512.rs`. Running there means the CPU has
// AVX-512 F, BW, VL and VNNI, and AVX2.
level_module!(
    avx512,
    "avx2,avx512f,avx512bw,avx512vl,avx512vnni",
    |t| super::f32_512::Avx512F32(Avx512(()), t),
    |t| super::int8_512::Avx512Int(Avx512(()), t)
);

/// Proof that the CPU has AVX2: made only where the CPU reported it ([`Wide::at`]).
#[derive(Debug, Clone, Copy)]
pub struct Avx2(());

/// Proof that the CPU has AVX-512 F, BW, VL and VNNI, and AVX2: made only where the CPU
/// reported all of them ([`Wide::at`]).
#[derive(Debug, Clone, Copy)]
pub struct Avx512(());

impl Avx512 {
    /// AVX-512 implies AVX2 here ([`Level::best`] checks both).
    pub fn avx2(self) -> Avx2 {
        Avx2(())
    }
}

/// A decoder the host can run at its widest level (the f32 and int8 models): its batched
/// calls compiled for AVX2, and the [`Wide`] wrapper that dispatches to them.
pub trait HostDecoder: SdfDecoder<64> + Sync {
    /// [`SdfDecoder::eval`] on the baseline level: the model's own, unless the model has
    /// wider baseline kernels (the int8 model's products in SSE2 on x86-64 and in wasm SIMD
    /// in the browser build; the same bits).
    fn eval_baseline(&self, code: &Self::Prepared, points: &[[f32; 3]], out: &mut [f32]) {
        self.eval(code, points, out);
    }
    /// [`SdfDecoder::eval_grad`] on the same.
    fn eval_grad_baseline(
        &self,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut Self::Scratch,
    ) {
        self.eval_grad(code, points, out, dz, scratch);
    }
    /// [`SdfDecoder::eval`] with AVX2 enabled.
    fn eval_avx2(
        &self,
        cpu: Avx2,
        extra: Option<&Self::Extra>,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [f32],
    );
    /// [`SdfDecoder::eval`] with AVX-512 enabled.
    fn eval_avx512(
        &self,
        cpu: Avx512,
        extra: Option<&Self::Extra>,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [f32],
    );
    /// What the wide kernels derive from the model once per [`Wide`] (the transposed
    /// weights of the int8 model's AVX2 and AVX-512 kernels and of the f32 model's AVX-512
    /// ones).
    type Extra: Send + Sync + core::fmt::Debug;
    /// The [`HostDecoder::Extra`] of this model for the kernels of `level`, where it has one.
    fn extra(&self, _level: Level) -> Option<Self::Extra> {
        None
    }
    /// [`SdfDecoder::eval_grad`] with AVX2 enabled (and the model's extra, when built).
    #[allow(clippy::too_many_arguments)]
    fn eval_grad_avx2(
        &self,
        cpu: Avx2,
        extra: Option<&Self::Extra>,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut Self::Scratch,
    );
    /// [`SdfDecoder::eval_grad`] with AVX-512 enabled (and the model's extra, when built).
    #[allow(clippy::too_many_arguments)]
    fn eval_grad_avx512(
        &self,
        cpu: Avx512,
        extra: Option<&Self::Extra>,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut Self::Scratch,
    );
    /// The wrapper at `level` (the widest below it where the CPU lacks it).
    fn wide_at(&self, level: Level) -> Wide<'_, Self>
    where
        Self: Sized,
    {
        Wide::at(self, level)
    }
    /// The wrapper at [`Level::detect`].
    fn wide(&self) -> Wide<'_, Self>
    where
        Self: Sized,
    {
        self.wide_at(Level::detect())
    }
}

impl<M: HostDecoder> SdfDecoder<64> for Wide<'_, M> {
    type Prepared = M::Prepared;
    type Scratch = M::Scratch;

    fn new_scratch() -> M::Scratch {
        M::new_scratch()
    }
    fn prepare(&self, z: &[f32; 64]) -> M::Prepared {
        self.model.prepare(z)
    }
    fn eval(&self, code: &M::Prepared, points: &[[f32; 3]], out: &mut [f32]) {
        let extra = self.extra.as_deref();
        match self.cpu {
            Cpu::Avx512(cpu) => self.model.eval_avx512(cpu, extra, code, points, out),
            Cpu::Avx2(cpu) => self.model.eval_avx2(cpu, extra, code, points, out),
            Cpu::Baseline => self.model.eval_baseline(code, points, out),
        }
    }
    fn eval_grad(
        &self,
        code: &M::Prepared,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut M::Scratch,
    ) {
        let extra = self.extra.as_deref();
        match self.cpu {
            Cpu::Avx512(cpu) => self
                .model
                .eval_grad_avx512(cpu, extra, code, points, out, dz, scratch),
            Cpu::Avx2(cpu) => self
                .model
                .eval_grad_avx2(cpu, extra, code, points, out, dz, scratch),
            Cpu::Baseline => self
                .model
                .eval_grad_baseline(code, points, out, dz, scratch),
        }
    }
    fn mean_code(&self) -> [f32; 64] {
        self.model.mean_code()
    }
}

#[cfg(test)]
mod tests;
