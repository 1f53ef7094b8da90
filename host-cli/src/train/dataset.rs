//! The precomputed training samples of every shape, in one flat array.

use super::sampler::ShapeSampler;
use crate::core::rng::SplitMix64;
use rayon::prelude::*;

/// All samples of a run: sample `k` is `points[k]` with SDF `sdf[k]` of shape `shape[k]`.
#[derive(Clone, Debug, Default)]
pub struct Dataset {
    /// Model-frame points.
    pub points: Vec<[f32; 3]>,
    /// SDF values in model units.
    pub sdf: Vec<f32>,
    /// Index of the shape (and code) of each sample.
    pub shape: Vec<u32>,
}

/// The seed of shape `i`'s samples: a SplitMix64 step of the run seed and the index, so
/// shapes draw independent streams and adding shapes does not change the earlier ones.
pub fn shape_seed(seed: u64, i: usize) -> u64 {
    let mut r = SplitMix64::new(seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    r.next_u64()
}

impl Dataset {
    /// Draws `n` samples from each sampler (in parallel; the result does not depend on the
    /// thread count).
    pub fn build<S: ShapeSampler + ?Sized>(samplers: &[&S], n: usize, seed: u64) -> Self {
        let per: Vec<Vec<([f32; 3], f32)>> = samplers
            .par_iter()
            .enumerate()
            .map(|(i, s)| s.samples(n, &mut SplitMix64::new(shape_seed(seed, i))))
            .collect();
        let total: usize = per.iter().map(Vec::len).sum();
        let mut d = Self {
            points: Vec::with_capacity(total),
            sdf: Vec::with_capacity(total),
            shape: Vec::with_capacity(total),
        };
        for (i, v) in per.into_iter().enumerate() {
            for (p, s) in v {
                d.points.push(p);
                d.sdf.push(s);
                d.shape.push(i as u32);
            }
        }
        d
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.sdf.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.sdf.is_empty()
    }
}

/// A seeded Fisher-Yates permutation of `0..n`.
pub fn permutation(n: usize, rng: &mut SplitMix64) -> Vec<u32> {
    let mut v: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
    v
}
