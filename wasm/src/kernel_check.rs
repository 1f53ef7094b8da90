//! A self-check of the browser build's integer kernels: the simd128 products and
//! requantisation of `sdftrack_log::accel` against the core's portable kernels, on random and
//! extreme operands the shipped model never produces (weights +-127, activations +-32767,
//! accumulators `i32::MIN` / `i32::MAX`, the saturating multiplier, every shift), at every block
//! length and on odd fan-ins.
//!
//! ```js
//! const differ = ex.sdftrack_check_int_kernels(); // -1: this build has no simd128 kernels
//! ```
//!
//! Built only with the `kernel-check` feature, so the page does not ship it: the Node tests
//! build such a module with the page's flags and call it (`tests/web/node_track.test.mjs`).
//! The host's AVX2 kernels have the same checks as unit tests (`log/src/accel/tests.rs`).

/// Values that differ between the simd128 and the portable kernels over every case (0 when
/// they agree bit for bit), or -1 when the module was built without `simd128`.
#[no_mangle]
pub extern "C" fn sdftrack_check_int_kernels() -> i32 {
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    {
        let mut differ = 0usize;
        for seed in 0..2 {
            differ += simd::products::<3, 128>(seed);
            differ += simd::products::<128, 128>(seed);
            differ += simd::products::<64, 128>(seed);
            differ += simd::products::<5, 16>(seed);
        }
        differ += simd::requantisation();
        i32::try_from(differ).unwrap_or(i32::MAX)
    }
    #[cfg(not(all(target_arch = "wasm32", target_feature = "simd128")))]
    {
        -1
    }
}

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
mod simd {
    use sdftrack_core::model::quant::fixed::Requant;
    use sdftrack_core::model::quant::{Dot, IntKernels, Matvec, Portable, Requantise};
    use sdftrack_core::model::BLOCK;
    use sdftrack_core::rng::SplitMix64;
    use sdftrack_log::accel::BaselineInt;

    fn count<T: PartialEq>(a: &[T], b: &[T]) -> usize {
        a.iter().zip(b).filter(|(x, y)| x != y).count()
    }

    /// The forward and transposed products on an `N x H` layer, for every block length.
    pub fn products<const N: usize, const H: usize>(seed: u64) -> usize {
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
        let x: Box<[[i16; N]; BLOCK]> =
            Box::new(core::array::from_fn(|_| core::array::from_fn(|_| act())));
        let g: Box<[[i16; H]; BLOCK]> =
            Box::new(core::array::from_fn(|_| core::array::from_fn(|_| act())));
        let bias: [i32; H] = core::array::from_fn(|_| i32::from(act()) * 1000);
        let mut differ = 0;
        for n in 1..=BLOCK {
            let (mut a, mut b) = (Box::new([[7i32; H]; BLOCK]), Box::new([[7i32; H]; BLOCK]));
            Portable.matvec_block(Matvec::new(&w, &bias, &x, n, &mut a));
            BaselineInt.matvec_block(Matvec::new(&w, &bias, &x, n, &mut b));
            differ += count(a.as_flattened(), b.as_flattened());
            let (mut a, mut b) = (Box::new([[7i32; N]; BLOCK]), Box::new([[7i32; N]; BLOCK]));
            Portable.dot_block(Dot::new(&w, &g, n, &mut a));
            BaselineInt.dot_block(Dot::new(&w, &g, n, &mut b));
            differ += count(a.as_flattened(), b.as_flattened());
        }
        differ
    }

    /// The requantisation with and without the ReLU mask, both activation widths.
    pub fn requantisation() -> usize {
        const H: usize = 128;
        let mut rng = SplitMix64::new(77);
        let mut differ = 0;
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
                        BaselineInt.requant_block(Requantise::new(&acc, &req, qmax, m, n, &mut b));
                        differ += count(a.as_flattened(), b.as_flattened());
                    }
                }
            }
        }
        differ
    }
}
