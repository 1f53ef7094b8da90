//! Decoder throughput: forward and backward (with and without df/dz) of the default-dims
//! model on batches of points, against a single-threaded SGEMM of the same shapes.
//!
//! `cargo bench -p sdftrack-tests --bench decoder`. Each kernel is measured as the core
//! compiles it for the target's baseline (SSE2 on x86-64) and as the host runs it where the
//! CPU has AVX2 (`sdftrack::accel`: the same code compiled inside a `#[target_feature]`
//! function; no FMA, so the bits are the same), for the f32 and the int8 model.
//!
//! FLOPs count 2 per multiply-add of the real work per point (the per-code `W1z z + b1` is
//! done once per batch and left out):
//! - forward: `3H` (layer 1, point part) + `3H^2` (layers 2-4) + `H` (output);
//! - backward: forward + `3H^2` (back through layers 4-2) + `3H` (df/dp);
//! - backward with df/dz: + `LH`.
//!
//! Each runs twice: a random model and its int8 form (the standard quantisation recipe) on
//! uniformly random points, then the shipped models on blocks of 8 neighbouring points (the
//! tracker's case, where the kernels skip the units off for a whole block; the FLOPs still
//! count the dense work).
//!
//! The reference is `matrixmultiply::sgemm` of `[batch x H] * [H x H]` on one thread (it
//! picks AVX/FMA kernels at run time whatever the build flags), as the practical peak of
//! this machine for the decoder's dominant shape.
// A benchmark reports numbers; indexing and unwrap on its own fixed buffers are fine here.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use sdftrack::accel::{Level, Wide};
use sdftrack_core::model::{DefaultMlp, SdfDecoder, SdfGrad, DEFAULT_HIDDEN, DEFAULT_LATENT};
use sdftrack_core::rng::SplitMix64;
use std::hint::black_box;
use std::time::{Duration, Instant};

const BATCH: usize = 1024;
const H: usize = DEFAULT_HIDDEN;
const L: usize = DEFAULT_LATENT;
/// Samples per measurement (the fastest is reported: on a shared machine, other load only
/// ever adds time).
const SAMPLES: usize = 7;
/// Minimum time of one sample.
const SAMPLE_TIME: Duration = Duration::from_millis(150);

/// Seconds per call of `f`, best of [`SAMPLES`].
fn measure(mut f: impl FnMut()) -> f64 {
    // Warm-up, and the number of calls that fills one sample.
    let start = Instant::now();
    let mut calls = 0u32;
    while start.elapsed() < SAMPLE_TIME {
        f();
        calls += 1;
    }
    let mut times: Vec<f64> = (0..SAMPLES)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..calls {
                f();
            }
            t.elapsed().as_secs_f64() / f64::from(calls)
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[0]
}

fn main() {
    // One thread: the decoder is single-threaded, so the reference must be too.
    std::env::set_var("MATMUL_NUM_THREADS", "1");
    println!("decoder bench: L={L} H={H}, batch {BATCH} points, one thread");

    let mut mlp = Box::new(DefaultMlp::zeroed());
    mlp.fill_random(7);
    // The random model's own int8 form (the standard recipe), so that each row pair
    // compares one model's two forms.
    let qrandom = sdftrack::quantize::quantize_standard(&*mlp).expect("quantise the random model");
    let mut rng = SplitMix64::new(11);
    let mut z = [0.0f32; L];
    z.iter_mut().for_each(|v| *v = 0.3 * rng.normal());
    let points: Vec<[f32; 3]> = (0..BATCH)
        .map(|_| [0; 3].map(|_: i32| rng.uniform(-0.6, 0.6)))
        .collect();

    let fwd_macs = 3 * H + 3 * H * H + H;
    let bwd_macs = fwd_macs + 3 * H * H + 3 * H;
    let bwd_dz_macs = bwd_macs + L * H;

    // SGEMM reference: C[BATCH x H] = A[BATCH x H] * B[H x H], row-major.
    let a: Vec<f32> = (0..BATCH * H).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let b: Vec<f32> = (0..H * H).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let mut c = vec![0.0f32; BATCH * H];
    let t_gemm = measure(|| {
        sgemm(&a, &b, &mut c);
        black_box(&c);
    });
    let gemm_gflops = 2.0 * (BATCH * H * H) as f64 / t_gemm / 1e9;

    println!(
        "{:<34} {:>10} {:>12} {:>9} {:>10}",
        "kernel", "ns/point", "MAC/point", "GFLOP/s", "of SGEMM"
    );
    // Every level this CPU runs, so each can be read against the others.
    let levels: Vec<Level> = [Level::Baseline, Level::Avx2, Level::Avx512]
        .into_iter()
        .filter(|&l| l <= Level::best())
        .collect();
    let macs = [fwd_macs, bwd_macs, bwd_dz_macs];
    for &level in &levels {
        rows(
            &Wide::at(&*mlp, level),
            &Wide::at(&*qrandom, level),
            &z,
            &points,
            macs,
            gemm_gflops,
        );
    }
    println!(
        "{:<34} {:>10.1} {:>12} {gemm_gflops:>9.2} {:>9.1}%",
        "sgemm [Bx128]*[128x128]",
        t_gemm / BATCH as f64 * 1e9,
        H * H,
        100.0
    );
    println!("(int8 GFLOP/s counts its integer multiply-adds the same way)");

    // The tracker's case: the shipped models at their mean code, each block of 8 points
    // within 4 cm of one another (neighbours on an object), where the kernels leave out the
    // units off for the whole block. GFLOP/s counts the dense work, as above.
    let shipped = sdftrack::model_io::load_default();
    let qmlp = sdftrack::model_io::load_default_qmodel();
    let z = shipped.mean_code;
    let clustered: Vec<[f32; 3]> = (0..BATCH / 8)
        .flat_map(|_| {
            let c = [0; 3].map(|_: i32| rng.uniform(-0.5, 0.5));
            (0..8)
                .map(|_| c.map(|v| v + rng.uniform(-0.02, 0.02)))
                .collect::<Vec<_>>()
        })
        .collect();
    println!("shipped models, mean code, blocks of 8 neighbouring points:");
    for &level in &levels {
        let (f, q) = (Wide::at(&*shipped, level), Wide::at(&*qmlp, level));
        rows(&f, &q, &z, &clustered, macs, gemm_gflops);
    }
}

/// Prints the three kernels' rows of the f32 and then the int8 decoder (both at one level).
fn rows<F, Q>(
    f32_model: &Wide<'_, F>,
    int8_model: &Wide<'_, Q>,
    z: &[f32; L],
    points: &[[f32; 3]],
    macs: [usize; 3],
    gemm_gflops: f64,
) where
    F: sdftrack::accel::HostDecoder + SdfDecoder<L>,
    Q: sdftrack::accel::HostDecoder + SdfDecoder<L>,
{
    let level = f32_model.level();
    let f32_rows = kernels(f32_model, z, points);
    let int8_rows = kernels(int8_model, z, points);
    for (model, rows) in [("f32", f32_rows), ("int8", int8_rows)] {
        for ((name, t), macs) in rows.into_iter().zip(macs) {
            let gflops = 2.0 * (macs * BATCH) as f64 / t / 1e9;
            println!(
                "{:<34} {:>10.1} {macs:>12} {gflops:>9.2} {:>9.1}%",
                format!("{model} {name} [{}]", level.name()),
                t / BATCH as f64 * 1e9,
                100.0 * gflops / gemm_gflops
            );
        }
    }
}

/// Seconds per batch of forward, backward and backward with df/dz through a decoder.
fn kernels<D: SdfDecoder<L>>(d: &D, z: &[f32; L], points: &[[f32; 3]]) -> [(&'static str, f64); 3] {
    let cb = d.prepare(z);
    let mut sdf = vec![0.0f32; points.len()];
    let mut grads = vec![
        SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3]
        };
        points.len()
    ];
    let mut dz = vec![[0.0f32; L]; points.len()];
    let mut scratch = Box::new(D::new_scratch());
    let t_fwd = measure(|| {
        d.eval(&cb, black_box(points), &mut sdf);
        black_box(&sdf);
    });
    let t_bwd = measure(|| {
        d.eval_grad(&cb, black_box(points), &mut grads, None, &mut scratch);
        black_box(&grads);
    });
    let t_bwd_dz = measure(|| {
        d.eval_grad(
            &cb,
            black_box(points),
            &mut grads,
            Some(&mut dz),
            &mut scratch,
        );
        black_box(&dz);
    });
    [
        ("forward", t_fwd),
        ("backward (no dz)", t_bwd),
        ("backward + dz", t_bwd_dz),
    ]
}

/// `c = a * b` for row-major `a: [BATCH x H]`, `b: [H x H]`, `c: [BATCH x H]`.
#[allow(unsafe_code)]
fn sgemm(a: &[f32], b: &[f32], c: &mut [f32]) {
    assert!(a.len() == BATCH * H && b.len() == H * H && c.len() == BATCH * H);
    // SAFETY: the asserts above make every access within the three buffers for these dims
    // and row-major strides (row stride H, column stride 1); `c` does not alias `a` or `b`.
    unsafe {
        matrixmultiply::sgemm(
            BATCH,
            H,
            H,
            1.0,
            a.as_ptr(),
            H as isize,
            1,
            b.as_ptr(),
            H as isize,
            1,
            0.0,
            c.as_mut_ptr(),
            H as isize,
            1,
        );
    }
}
