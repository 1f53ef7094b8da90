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

/// Whether this CPU runs `level`; where it does not, says which test part is skipped.
fn level_or_skip(level: Level, name: &str) -> bool {
    if Level::best() >= level {
        return true;
    }
    let lacks = match level {
        Level::Avx512 => "one of AVX-512 F, BW, VL and VNNI",
        _ => "AVX2",
    };
    eprintln!("SKIPPED {name}: this CPU lacks {lacks}");
    false
}

fn avx2_or_skip(name: &str) -> bool {
    level_or_skip(Level::Avx2, name)
}

fn avx512_or_skip(name: &str) -> bool {
    level_or_skip(Level::Avx512, name)
}

/// The levels above the baseline this CPU runs, each skipped one reported.
fn wide_levels(name: &str) -> Vec<Level> {
    let mut levels = Vec::new();
    if avx2_or_skip(&format!("{name} (AVX2 level)")) {
        levels.push(Level::Avx2);
    }
    if avx512_or_skip(&format!("{name} (AVX-512 level)")) {
        levels.push(Level::Avx512);
    }
    levels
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
fn f32_wide_kernels_give_the_baseline_bits() {
    let levels = wide_levels("f32_wide_kernels_give_the_baseline_bits");
    let shipped = load_default();
    let mut random: Box<DefaultMlp> = Box::new(DefaultMlp::zeroed());
    random.fill_random(11);
    for (name, m) in [("shipped", &*shipped), ("random", &*random)] {
        let pts = points(301, 5);
        let cs = codes(9, &m.mean_code);
        let base = run_all(&Wide::at(m, Level::Baseline), &cs, &pts);
        // The baseline wrapper is the plain model.
        assert_eq!(
            base,
            run_all(m, &cs, &pts),
            "{name}: wrapper differs from the model"
        );
        for &level in &levels {
            let w = Wide::at(m, level);
            assert_eq!(w.level(), level);
            let wide = run_all(&w, &cs, &pts);
            assert_eq!(base.len(), wide.len());
            let differ = base.iter().zip(&wide).filter(|(a, b)| a != b).count();
            assert_eq!(
                differ,
                0,
                "{name}, {}: {differ} of {} values differ",
                level.name(),
                base.len()
            );
        }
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
    levels.extend(wide_levels("int8_wide_kernels_give_the_portable_bits"));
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

/// The AVX-512 kernels against the portable ones on the same cases.
#[test]
#[cfg(target_arch = "x86_64")]
fn int8_avx512_kernels_equal_the_portable_ones() {
    if !avx512_or_skip("int8_avx512_kernels_equal_the_portable_ones") {
        return;
    }
    let found = int_check::int_kernel_mismatches(&super::int8_512::Avx512Int(Avx512(()), None));
    assert!(found.is_empty(), "values differ: {found:?}");
}

/// The products that use the model's other weight orders (AVX2: the hidden layers' backward
/// products; AVX-512: the hidden layers' forward and backward products and the df/dz
/// product) against the portable kernels, on random extreme weights and gradients, with
/// units zero for the whole block in several patterns (the live inputs' pairing at its
/// edges) and on every block length.
#[test]
#[cfg(target_arch = "x86_64")]
fn transposed_products_equal_the_portable_ones() {
    use sdftrack_core::model::quant::{Dot, DzProduct, IntKernels, Matvec, Portable};
    use sdftrack_core::model::BLOCK;
    if !avx2_or_skip("transposed_products_equal_the_portable_ones") {
        return;
    }
    let mut rng = SplitMix64::new(41);
    let mut weight = || match rng.next_u64() % 8 {
        0 => 127,
        1 => -127,
        _ => (rng.next_u64() % 255) as i8,
    };
    let hidden: Box<[[[i8; 128]; 128]; 3]> = Box::new(core::array::from_fn(|_| {
        core::array::from_fn(|_| core::array::from_fn(|_| weight()))
    }));
    let code: Box<[[i8; 128]; 64]> =
        Box::new(core::array::from_fn(|_| core::array::from_fn(|_| weight())));
    let t = super::int8::Transposed::from_parts(&hidden, &code);
    // The same pattern as forward inputs, and biases near the int32 bound.
    let bias: [i32; 128] = core::array::from_fn(|j| (j as i32 - 64) * 16_000_000);
    let run =
        |name: &str, k: &dyn IntKernelsDyn, g: &[[i16; 128]; BLOCK], h: &[[f32; BLOCK]; 128]| {
            for n in 1..=BLOCK {
                for layer in hidden.iter() {
                    let (mut a, mut b) = ([[7i32; 128]; BLOCK], [[7i32; 128]; BLOCK]);
                    Portable.dot_block(Dot::new(layer, g, n, &mut a));
                    k.dot(layer, g, n, &mut b);
                    assert_eq!(a, b, "{name}: transposed product, n = {n}");
                    let (mut a, mut b) = ([[7i32; 128]; BLOCK], [[7i32; 128]; BLOCK]);
                    Portable.matvec_block(Matvec::new(layer, &bias, g, n, &mut a));
                    k.matvec(layer, &bias, g, n, &mut b);
                    assert_eq!(a, b, "{name}: forward product, n = {n}");
                }
                let (mut a, mut b) = (vec![[1.5f32; 64]; n], vec![[1.5f32; 64]; n]);
                Portable.dz_product(DzProduct::new(&code, h, &mut a));
                k.dz(&code, h, &mut b);
                let bits =
                    |v: &[[f32; 64]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "{name}: df/dz product, n = {n}");
            }
        };
    let avx512 = avx512_or_skip("transposed_products_equal_the_portable_ones (AVX-512)");
    let check = |what: &str, g: &[[i16; 128]; BLOCK], h: &[[f32; BLOCK]; 128]| {
        run(
            &format!("AVX2, {what}"),
            &super::int8::Avx2Int(Avx2(()), Some(&t)),
            g,
            h,
        );
        if avx512 {
            run(
                &format!("AVX-512, {what}"),
                &super::int8_512::Avx512Int(Avx512(()), Some(&t)),
                g,
                h,
            );
        }
    };
    // Which units are zero for every point: a random third, then the edges of the live
    // inputs' pairing (an odd count padded with a unit off, none off, all off, one live
    // unit, a count that ends a group of 32) and units live in only one point.
    let mut rng = SplitMix64::new(42);
    let third: Vec<bool> = (0..128).map(|_| rng.next_u64().is_multiple_of(3)).collect();
    let one_more: Vec<bool> = (0..128)
        .map(|j| third[j] || j == third.iter().position(|&o| !o).unwrap_or(0))
        .collect();
    let patterns: Vec<(&str, Vec<bool>, Option<usize>)> = vec![
        ("a third off", third.clone(), None),
        ("a third and one more off", one_more.clone(), None),
        ("none off", vec![false; 128], None),
        ("all off", vec![true; 128], None),
        ("one unit live", (0..128).map(|j| j != 77).collect(), None),
        ("33 live", (0..128).map(|j| j >= 33).collect(), None),
        ("each unit live in one point", third.clone(), Some(3)),
    ];
    for (what, off, only) in &patterns {
        let g: Box<[[i16; 128]; BLOCK]> = Box::new(core::array::from_fn(|p| {
            core::array::from_fn(|j| {
                match (
                    off[j],
                    only.is_some_and(|o| (j + p) % BLOCK != o),
                    rng.next_u64() % 6,
                ) {
                    (true, ..) | (_, true, _) => 0,
                    (.., 0) => 32767,
                    (.., 1) => -32767,
                    _ => (rng.next_u64() % 65535) as i16 / 2,
                }
            })
        }));
        // Unit-major f32 values, with -0 among the units off (a product that underflowed).
        let h: Box<[[f32; BLOCK]; 128]> = Box::new(core::array::from_fn(|j| {
            core::array::from_fn(|p| match (off[j], p % 2) {
                (true, 0) => 0.0,
                (true, _) => -0.0,
                _ => rng.uniform(-3.0, 3.0),
            })
        }));
        check(what, &g, &h);
    }
}

/// The two products of [`transposed_products_equal_the_portable_ones`] behind `dyn`.
#[cfg(target_arch = "x86_64")]
trait IntKernelsDyn {
    fn matvec(
        &self,
        w: &[[i8; 128]; 128],
        bias: &[i32; 128],
        x: &[[i16; 128]; 8],
        n: usize,
        acc: &mut [[i32; 128]; 8],
    );
    fn dot(&self, w: &[[i8; 128]; 128], g: &[[i16; 128]; 8], n: usize, out: &mut [[i32; 128]; 8]);
    fn dz(&self, w1z: &[[i8; 128]; 64], h: &[[f32; 8]; 128], dz: &mut [[f32; 64]]);
}

#[cfg(target_arch = "x86_64")]
impl<K: sdftrack_core::model::quant::IntKernels> IntKernelsDyn for K {
    fn matvec(
        &self,
        w: &[[i8; 128]; 128],
        bias: &[i32; 128],
        x: &[[i16; 128]; 8],
        n: usize,
        acc: &mut [[i32; 128]; 8],
    ) {
        self.matvec_block(sdftrack_core::model::quant::Matvec::new(w, bias, x, n, acc));
    }
    fn dot(&self, w: &[[i8; 128]; 128], g: &[[i16; 128]; 8], n: usize, out: &mut [[i32; 128]; 8]) {
        self.dot_block(sdftrack_core::model::quant::Dot::new(w, g, n, out));
    }
    fn dz(&self, w1z: &[[i8; 128]; 64], h: &[[f32; 8]; 128], dz: &mut [[f32; 64]]) {
        self.dz_product(sdftrack_core::model::quant::DzProduct::new(w1z, h, dz));
    }
}

/// A level the CPU lacks falls back to the widest below it that it has.
#[test]
fn a_missing_level_falls_back_to_the_widest_below() {
    let m = load_default();
    for level in [Level::Baseline, Level::Avx2, Level::Avx512] {
        assert_eq!(Wide::at(&*m, level).level(), level.min(Level::best()));
    }
}

/// The baseline's SSE2 products against the portable ones, on the same cases.
#[test]
#[cfg(target_arch = "x86_64")]
fn int8_sse2_kernels_equal_the_portable_ones() {
    let found = int_check::int_kernel_mismatches(&BaselineInt);
    assert!(found.is_empty(), "values differ: {found:?}");
}
