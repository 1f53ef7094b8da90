//! The wide kernels against the baseline ones, bit for bit.

use super::*;
use crate::model_io::{load_default, load_default_qmodel};
use sdftrack_core::model::DefaultMlp;
use sdftrack_core::rng::SplitMix64;

/// Points inside, on and far outside the model's unit box, plus exact zeros and huge values.
fn points(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = SplitMix64::new(seed);
    let mut pts: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let r = if i % 7 == 0 { 4.0 } else { 0.6 };
            [rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r)]
        })
        .collect();
    pts.extend([[0.0; 3], [1e6, -1e6, 3.0], [-0.0, 1e-30, 0.5]]);
    pts
}

fn avx2_or_skip(name: &str) -> bool {
    if Level::best() == Level::Avx2 {
        return true;
    }
    eprintln!("SKIPPED {name}: this CPU has no AVX2, only the baseline kernels run here");
    false
}

fn grads_bits(g: &[SdfGrad]) -> Vec<u32> {
    g.iter()
        .flat_map(|v| [v.sdf, v.dp[0], v.dp[1], v.dp[2]])
        .map(f32::to_bits)
        .collect()
}

fn dz_bits(d: &[[f32; 64]]) -> Vec<u32> {
    d.iter().flatten().map(|v| v.to_bits()).collect()
}

/// Runs `eval` and `eval_grad` (with and without df/dz) through a decoder, at every batch
/// length from 1 to 19 (whole and partial blocks), and returns all the bits.
fn run_all<D: SdfDecoder<64>>(d: &D, codes: &[[f32; 64]], pts: &[[f32; 3]]) -> Vec<u32> {
    let mut scratch = D::new_scratch();
    let mut bits = Vec::new();
    for z in codes {
        let c = d.prepare(z);
        let mut out = vec![0.0f32; pts.len()];
        d.eval(&c, pts, &mut out);
        bits.extend(out.iter().map(|v| v.to_bits()));
        let mut g = vec![
            SdfGrad {
                sdf: 0.0,
                dp: [0.0; 3]
            };
            pts.len()
        ];
        d.eval_grad(&c, pts, &mut g, None, &mut scratch);
        bits.extend(grads_bits(&g));
        let mut dz = vec![[0.0f32; 64]; pts.len()];
        d.eval_grad(&c, pts, &mut g, Some(&mut dz), &mut scratch);
        bits.extend(grads_bits(&g));
        bits.extend(dz_bits(&dz));
        for len in 1..20.min(pts.len()) {
            let mut g = vec![
                SdfGrad {
                    sdf: 0.0,
                    dp: [0.0; 3]
                };
                len
            ];
            let mut dz = vec![[0.0f32; 64]; len];
            d.eval_grad(&c, &pts[..len], &mut g, Some(&mut dz), &mut scratch);
            bits.extend(grads_bits(&g));
            bits.extend(dz_bits(&dz));
        }
    }
    bits
}

fn codes(seed: u64, mean: &[f32; 64]) -> Vec<[f32; 64]> {
    let mut rng = SplitMix64::new(seed);
    let mut random = [0.0f32; 64];
    random.iter_mut().for_each(|v| *v = rng.uniform(-0.3, 0.3));
    vec![*mean, random]
}

#[test]
fn f32_avx2_kernels_give_the_baseline_bits() {
    if !avx2_or_skip("f32_avx2_kernels_give_the_baseline_bits") {
        return;
    }
    let shipped = load_default();
    let mut random: Box<DefaultMlp> = Box::new(DefaultMlp::zeroed());
    random.fill_random(11);
    for (name, m) in [("shipped", &*shipped), ("random", &*random)] {
        let pts = points(301, 5);
        let cs = codes(9, &m.mean_code);
        let base = run_all(&Wide::at(m, Level::Baseline), &cs, &pts);
        let wide = run_all(&Wide::at(m, Level::Avx2), &cs, &pts);
        // The baseline wrapper is the plain model.
        assert_eq!(
            base,
            run_all(m, &cs, &pts),
            "{name}: wrapper differs from the model"
        );
        assert_eq!(base.len(), wide.len());
        let differ = base.iter().zip(&wide).filter(|(a, b)| a != b).count();
        assert_eq!(
            differ,
            0,
            "{name}: {differ} of {} values differ",
            base.len()
        );
    }
}

/// The shipped int8 model through `Wide` against the core's own decoder (the portable
/// kernels): the baseline level (on x86-64 the SSE2 products) and, where the CPU has it, AVX2.
#[test]
fn int8_wide_kernels_give_the_portable_bits() {
    let q = load_default_qmodel();
    let pts = points(301, 6);
    let cs = codes(10, &SdfDecoder::mean_code(&*q));
    let portable = run_all(&*q, &cs, &pts);
    let mut levels = vec![Level::Baseline];
    if avx2_or_skip("int8_wide_kernels_give_the_portable_bits (AVX2 level)") {
        levels.push(Level::Avx2);
    }
    for level in levels {
        let wide = run_all(&Wide::at(&*q, level), &cs, &pts);
        let differ = portable.iter().zip(&wide).filter(|(a, b)| a != b).count();
        assert_eq!(
            differ,
            0,
            "{}: {differ} of {} values differ",
            level.name(),
            portable.len()
        );
    }
}

/// The AVX2 kernels (products, requantisation, df/dz product) against the portable ones on
/// the cases of `int_check.rs`.
#[test]
#[cfg(target_arch = "x86_64")]
fn int8_avx2_kernels_equal_the_portable_ones() {
    if !avx2_or_skip("int8_avx2_kernels_equal_the_portable_ones") {
        return;
    }
    let found = int_check::int_kernel_mismatches(&super::int8::Avx2Int(Avx2(()), None));
    assert!(found.is_empty(), "values differ: {found:?}");
}

/// The baseline's SSE2 products against the portable ones, on the same cases.
#[test]
#[cfg(target_arch = "x86_64")]
fn int8_sse2_kernels_equal_the_portable_ones() {
    let found = int_check::int_kernel_mismatches(&BaselineInt);
    assert!(found.is_empty(), "values differ: {found:?}");
}
