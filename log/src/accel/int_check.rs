//! A shell's integer kernels against the core's portable ones, on random and extreme operands
//! the shipped model never produces: weights +-127, activations +-32767, accumulators
//! `i32::MIN` / `i32::MAX` / 0, the saturating multiplier, every shift (and shifts of 32 and
//! more), both activation widths, with and without the ReLU mask, every block length, odd
//! and even fan-ins and the decoder's own shapes (3 x 128 point weights, 128 x 128 hidden
//! layers, 64 x 128 code weights).
//!
//! The host's unit tests run it on the AVX2 and SSE2 kernels (`tests.rs`); the browser build
//! exports it for its wasm SIMD kernels (`sdftrack_check_int_kernels`, built with the
//! `kernel-check` feature). One definition of the cases, so both targets face the same ones.

use sdftrack_core::model::quant::fixed::Requant;
use sdftrack_core::model::quant::{Dot, DzProduct, IntKernels, Matvec, Portable, Requantise};
use sdftrack_core::model::BLOCK;
use sdftrack_core::rng::SplitMix64;

/// Every case where `fast` and the portable kernels differ, with how many values differ
/// (empty when they agree bit for bit).
pub fn int_kernel_mismatches(fast: &impl IntKernels) -> Vec<(String, usize)> {
    let mut found = Vec::new();
    for seed in 0..4 {
        products::<3, 128>(fast, seed, &mut found);
        products::<128, 128>(fast, seed, &mut found);
        products::<64, 128>(fast, seed, &mut found);
        products::<5, 16>(fast, seed, &mut found);
        products::<16, 8>(fast, seed, &mut found);
        products::<4, 12>(fast, seed, &mut found);
    }
    requantisation(fast, &mut found);
    found
}

fn differing<T: PartialEq>(a: &[T], b: &[T]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x != y).count()
}

fn note(found: &mut Vec<(String, usize)>, what: impl FnOnce() -> String, differ: usize) {
    if differ > 0 {
        found.push((what(), differ));
    }
}

/// The forward, transposed and df/dz products on an `N x H` layer, for every block length.
fn products<const N: usize, const H: usize>(
    fast: &impl IntKernels,
    seed: u64,
    found: &mut Vec<(String, usize)>,
) {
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
    let mut x: Box<[[i16; N]; BLOCK]> =
        Box::new(core::array::from_fn(|_| core::array::from_fn(|_| act())));
    // Inputs zero for every point of the block, as units off after a ReLU: the kernels that
    // leave them out must still give the same sums (about three in eight of them).
    let mut pick = SplitMix64::new(seed ^ 0x0FF);
    let off: Vec<bool> = (0..N).map(|_| pick.next_u64() % 8 < 3).collect();
    for xp in x.iter_mut() {
        for (v, &o) in xp.iter_mut().zip(off.iter()) {
            if o {
                *v = 0;
            }
        }
    }
    let g: Box<[[i16; H]; BLOCK]> =
        Box::new(core::array::from_fn(|_| core::array::from_fn(|_| act())));
    let bias: [i32; H] = core::array::from_fn(|_| i32::from(act()) * 1000);
    let mut rng = SplitMix64::new(seed ^ 0xD2);
    let h: Box<[[f32; BLOCK]; H]> = Box::new(core::array::from_fn(|_| {
        core::array::from_fn(|_| rng.uniform(-3.0, 3.0))
    }));
    for n in 1..=BLOCK {
        let (mut a, mut b) = (Box::new([[7i32; H]; BLOCK]), Box::new([[7i32; H]; BLOCK]));
        Portable.matvec_block(Matvec::new(&w, &bias, &x, n, &mut a));
        fast.matvec_block(Matvec::new(&w, &bias, &x, n, &mut b));
        let d = differing(a.as_flattened(), b.as_flattened());
        note(
            found,
            || format!("matvec {N} x {H}, n = {n}, seed {seed}"),
            d,
        );
        let (mut a, mut b) = (Box::new([[7i32; N]; BLOCK]), Box::new([[7i32; N]; BLOCK]));
        Portable.dot_block(Dot::new(&w, &g, n, &mut a));
        fast.dot_block(Dot::new(&w, &g, n, &mut b));
        let d = differing(a.as_flattened(), b.as_flattened());
        note(found, || format!("dot {N} x {H}, n = {n}, seed {seed}"), d);
        // The f32 df/dz product on the same weights (N code rows), bit for bit.
        let (mut a, mut b) = (vec![[1.5f32; N]; n], vec![[1.5f32; N]; n]);
        Portable.dz_product(DzProduct::new(&w, &h, &mut a));
        fast.dz_product(DzProduct::new(&w, &h, &mut b));
        let bits = |v: &[[f32; N]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        let d = differing(&bits(&a), &bits(&b));
        note(
            found,
            || format!("dz product {N} x {H}, n = {n}, seed {seed}"),
            d,
        );
    }
}

/// The requantisation: random and extreme accumulators, multipliers (the saturating
/// `i32::MIN * i32::MIN` among them) and every shift, both activation widths, with and
/// without the ReLU mask.
fn requantisation(fast: &impl IntKernels, found: &mut Vec<(String, usize)>) {
    const H: usize = 128;
    let mut rng = SplitMix64::new(77);
    for round in 0..8 {
        let mut pick = |extremes: [i32; 3]| match rng.next_u64() % 6 {
            k @ 0..=2 => extremes[k as usize],
            _ => rng.next_u64() as i32 >> (rng.next_u64() % 24),
        };
        let acc: Box<[[i32; H]; BLOCK]> = Box::new(core::array::from_fn(|_| {
            core::array::from_fn(|_| pick([i32::MIN, i32::MAX, 0]))
        }));
        // Every shift, and (odd rounds) shifts of 32 and more, which the rule takes mod 32.
        let req: [Requant; H] = core::array::from_fn(|j| Requant {
            multiplier: match j % 5 {
                0 => i32::MIN,
                1 => i32::MAX,
                _ => (rng.next_u64() as i32).wrapping_abs(),
            },
            shift: (j % 32) as u8 + if round % 2 == 0 { 0 } else { 32 },
        });
        let mask: Box<[[i16; H]; BLOCK]> = Box::new(core::array::from_fn(|_| {
            core::array::from_fn(|_| (rng.next_u64() % 3) as i16 - 1)
        }));
        for qmax in [i16::MAX, 127] {
            for n in 1..=BLOCK {
                for m in [None, Some(&*mask)] {
                    let (mut a, mut b) = ([[5i16; H]; BLOCK], [[5i16; H]; BLOCK]);
                    Portable.requant_block(Requantise::new(&acc, &req, qmax, m, n, &mut a));
                    fast.requant_block(Requantise::new(&acc, &req, qmax, m, n, &mut b));
                    let d = differing(a.as_flattened(), b.as_flattened());
                    let masked = if m.is_some() { "masked " } else { "" };
                    let what = || format!("{masked}requant, qmax {qmax}, n = {n}, round {round}");
                    note(found, what, d);
                }
            }
        }
    }
}
