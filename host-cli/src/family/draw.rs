//! The random draws the shape generators (the family's and the outside vehicles') make their
//! parameters from.

use sdftrack_core::rng::SplitMix64;

/// Uniform in the range `r.0..r.1`.
pub(crate) fn draw(rng: &mut SplitMix64, r: (f32, f32)) -> f32 {
    rng.uniform(r.0, r.1)
}

/// One of `all`, each with probability `weight(item)` (the weights sum to 1); `all[0]` when
/// rounding leaves the draw past the last weight.
pub(crate) fn pick_weighted<T: Copy>(
    rng: &mut SplitMix64,
    all: &[T],
    weight: impl Fn(T) -> f32,
) -> T {
    let u = rng.next_f32();
    let mut acc = 0.0;
    for &c in all {
        acc += weight(c);
        if u < acc {
            return c;
        }
    }
    all[0]
}

/// Shape `index` of the stream `seed`: its generator seeded with `mix(seed, index)`, its kind
/// (a class, a body type) picked from `kinds` by `weight`, then `build` from the kind and the
/// same generator.
pub(crate) fn generate<K: Copy, V>(
    seed: u64,
    index: u32,
    mix: fn(u64, u32) -> u64,
    kinds: &[K],
    weight: fn(K) -> f32,
    build: fn(K, u64, u32, &mut SplitMix64) -> V,
) -> V {
    let mut rng = SplitMix64::new(mix(seed, index));
    let kind = pick_weighted(&mut rng, kinds, weight);
    build(kind, seed, index, &mut rng)
}
