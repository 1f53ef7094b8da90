//! Surface samples of an [`ExtrudedVehicle`].
//!
//! The same approach as the family's sampler, implemented separately: candidates uniform in the
//! tight box grown by a margin are kept when they fall in a thin band around the zero set and
//! pulled onto it by Newton steps `p -= f grad / |grad|^2`. Where the field is exact the band
//! has the same thickness everywhere, so the samples are uniform over the area; in the rounded
//! edges' blends (|grad| < 1) the band is slightly thicker and those edges slightly
//! over-sampled.

use super::vehicle::ExtrudedVehicle;
use sdftrack_core::rng::SplitMix64;

/// Half-thickness (m) of the band the candidates must fall in.
const BAND: f32 = 0.02;
/// Convergence tolerance of the projection (m).
const TOL: f32 = 1e-4;
/// Newton steps before a candidate is given up.
const STEPS: usize = 10;

impl ExtrudedVehicle {
    /// `n` points on the surface (object frame, m), roughly uniform over its area (see the
    /// module notes). Deterministic for a given `rng` state; fewer than `n` only for a broken
    /// shape (the number of candidates is capped).
    pub fn sample_surface(&self, n: usize, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
        let m = 2.0 * BAND;
        let half = [
            0.5 * self.length + m,
            0.5 * self.width + m,
            0.5 * self.height + m,
        ];
        let mut out = Vec::with_capacity(n);
        let cap = n.saturating_mul(2000).saturating_add(100_000);
        for _ in 0..cap {
            if out.len() >= n {
                break;
            }
            let p = [
                rng.uniform(-half[0], half[0]),
                rng.uniform(-half[1], half[1]),
                rng.uniform(-half[2], half[2]),
            ];
            let f = self.sdf(p);
            if f.abs() < BAND {
                if let Some(q) = self.newton(p, f) {
                    out.push(q);
                }
            }
        }
        out
    }

    /// Newton projection of `p` (where the field is `f`) onto the zero set.
    fn newton(&self, mut p: [f32; 3], mut f: f32) -> Option<[f32; 3]> {
        for _ in 0..STEPS {
            if f.abs() < TOL {
                return Some(p);
            }
            let g = self.gradient(p);
            let gg = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
            if gg < 1e-6 {
                return None;
            }
            let step = f / gg;
            for k in 0..3 {
                p[k] -= step * g[k];
            }
            f = self.sdf(p);
        }
        (f.abs() < TOL).then_some(p)
    }
}
