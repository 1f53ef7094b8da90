//! The wide kernels against the baseline ones, bit for bit.

use super::*;
use crate::model_io::{load_default, load_default_qmodel};
use sdftrack_core::model::{DefaultMlp, BLOCK};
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

/// One product's operands: weights, bias, forward inputs, backward gradients.
#[cfg(target_arch = "x86_64")]
struct IntCase<const N: usize, const H: usize> {
    w: Box<[[i8; H]; N]>,
    bias: [i32; H],
    x: [[i16; N]; BLOCK],
    g: [[i16; H]; BLOCK],
}

/// Random int8 weights and int16 inputs, the extremes (+-127, +-32767) among them.
#[cfg(target_arch = "x86_64")]
fn int_case<const N: usize, const H: usize>(seed: u64) -> IntCase<N, H> {
    let mut rng = SplitMix64::new(seed);
    let mut w = Box::new([[0i8; H]; N]);
    for v in w.iter_mut().flatten() {
        *v = match rng.next_u64() % 8 {
            0 => 127,
            1 => -127,
            _ => (rng.next_u64() % 255) as i8,
        };
    }
    let mut act = || match rng.next_u64() % 8 {
        0 => 32767,
        1 => -32767,
        2 => 0,
        _ => (rng.next_u64() % 65535) as i16 / 2,
    };
    let x = core::array::from_fn(|_| core::array::from_fn(|_| act()));
    let g = core::array::from_fn(|_| core::array::from_fn(|_| act()));
    let bias = core::array::from_fn(|_| act() as i32 * 1000);
    IntCase { w, bias, x, g }
}

/// Both products of `fast` against the portable ones, for every block length, odd and even
/// fan-ins and the shapes the decoder uses (3 x 128 point weights, 128 x 128 hidden layers,
/// 64 x 128 code weights).
#[cfg(target_arch = "x86_64")]
fn int_kernels_agree<const N: usize, const H: usize>(
    fast: &impl sdftrack_core::model::quant::IntKernels,
    seed: u64,
) {
    use sdftrack_core::model::quant::{Dot, DzProduct, IntKernels, Matvec, Portable};
    let IntCase { w, bias, x, g } = int_case::<N, H>(seed);
    for n in 1..=BLOCK {
        let (mut a, mut b) = ([[7i32; H]; BLOCK], [[7i32; H]; BLOCK]);
        Portable.matvec_block(Matvec::new(&w, &bias, &x, n, &mut a));
        fast.matvec_block(Matvec::new(&w, &bias, &x, n, &mut b));
        assert_eq!(a, b, "matvec {N} x {H}, n = {n}");
        let (mut a, mut b) = ([[7i32; N]; BLOCK], [[7i32; N]; BLOCK]);
        Portable.dot_block(Dot::new(&w, &g, n, &mut a));
        fast.dot_block(Dot::new(&w, &g, n, &mut b));
        assert_eq!(a, b, "dot {N} x {H}, n = {n}");
        // The f32 df/dz product on the same weights (N code rows), bit for bit.
        let mut rng = SplitMix64::new(seed ^ 0xD2);
        let h: [[f32; BLOCK]; H] =
            core::array::from_fn(|_| core::array::from_fn(|_| rng.uniform(-3.0, 3.0)));
        let (mut a, mut b) = (vec![[1.5f32; N]; n], vec![[1.5f32; N]; n]);
        Portable.dz_product(DzProduct::new(&w, &h, &mut a));
        fast.dz_product(DzProduct::new(&w, &h, &mut b));
        let bits = |v: &[[f32; N]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "dz product {N} x {H}, n = {n}");
    }
}

/// Every shape of [`int_kernels_agree`], four seeds.
#[cfg(target_arch = "x86_64")]
fn int_kernels_agree_on_every_shape(fast: &impl sdftrack_core::model::quant::IntKernels) {
    for seed in 0..4 {
        int_kernels_agree::<3, 128>(fast, seed);
        int_kernels_agree::<128, 128>(fast, seed);
        int_kernels_agree::<64, 128>(fast, seed);
        int_kernels_agree::<5, 16>(fast, seed);
        int_kernels_agree::<16, 8>(fast, seed);
        int_kernels_agree::<4, 12>(fast, seed);
    }
}

#[test]
#[cfg(target_arch = "x86_64")]
fn int8_avx2_products_equal_the_portable_ones() {
    if !avx2_or_skip("int8_avx2_products_equal_the_portable_ones") {
        return;
    }
    int_kernels_agree_on_every_shape(&super::int8::Avx2Int(Avx2(())));
}

#[test]
#[cfg(target_arch = "x86_64")]
fn int8_sse2_products_equal_the_portable_ones() {
    int_kernels_agree_on_every_shape(&BaselineInt);
}

/// The AVX2 requantisation against the portable one: random and extreme accumulators
/// (`i32::MIN`, `i32::MAX`, 0), multipliers (the saturating `i32::MIN * i32::MIN` among them),
/// every shift, both activation widths, with and without the ReLU mask.
#[test]
#[cfg(target_arch = "x86_64")]
fn int8_avx2_requantisation_equals_the_portable_one() {
    use sdftrack_core::model::quant::fixed::Requant;
    use sdftrack_core::model::quant::{IntKernels, Portable, Requantise};
    if !avx2_or_skip("int8_avx2_requantisation_equals_the_portable_one") {
        return;
    }
    let fast = super::int8::Avx2Int(Avx2(()));
    const H: usize = 128;
    let mut rng = SplitMix64::new(77);
    for round in 0..8 {
        let mut pick = |extremes: [i32; 3]| match rng.next_u64() % 6 {
            k @ 0..=2 => extremes[k as usize],
            _ => rng.next_u64() as i32 >> (rng.next_u64() % 24),
        };
        let acc: [[i32; H]; BLOCK] =
            core::array::from_fn(|_| core::array::from_fn(|_| pick([i32::MIN, i32::MAX, 0])));
        let req: [Requant; H] = core::array::from_fn(|j| Requant {
            multiplier: match j % 5 {
                0 => i32::MIN,
                1 => i32::MAX,
                _ => (rng.next_u64() as i32).wrapping_abs(),
            },
            shift: (j % 32) as u8 + if round % 2 == 0 { 0 } else { 32 },
        });
        let mask: [[i16; H]; BLOCK] =
            core::array::from_fn(|_| core::array::from_fn(|_| (rng.next_u64() % 3) as i16 - 1));
        for qmax in [i16::MAX, 127] {
            for n in 1..=BLOCK {
                let (mut a, mut b) = ([[5i16; H]; BLOCK], [[5i16; H]; BLOCK]);
                Portable.requant_block(Requantise::new(&acc, &req, qmax, None, n, &mut a));
                fast.requant_block(Requantise::new(&acc, &req, qmax, None, n, &mut b));
                assert_eq!(a, b, "requant, qmax {qmax}, n = {n}, round {round}");
                Portable.requant_block(Requantise::new(&acc, &req, qmax, Some(&mask), n, &mut a));
                fast.requant_block(Requantise::new(&acc, &req, qmax, Some(&mask), n, &mut b));
                assert_eq!(a, b, "masked requant, qmax {qmax}, n = {n}, round {round}");
            }
        }
    }
}
