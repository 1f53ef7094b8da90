//! Surface samples and DeepSDF training samples of a [`Vehicle`], and the surface sampler the
//! outside vehicles ([`crate::outside`]) use as well.
//!
//! ## Surface sampling
//! Points are drawn uniformly in the tight box grown by a margin; those whose |sdf| is below
//! a thin band (2 cm) are kept and projected onto the zero set with Newton steps
//! `p -= f grad / |grad|^2` until |f| < 1e-4 m (those that do not converge in a few steps, 8
//! for the family, are dropped). For an exact SDF the band has the same thickness everywhere, so the kept points
//! are uniform over the surface area; where the field is a bound (smooth-minimum joins, where
//! |grad| < 1) the band is slightly thicker and those joins are slightly over-sampled.
//!
//! ## Training samples (DeepSDF, `docs/algorithm.md`)
//! In the model frame, SDF in model units: 45% surface points plus a Gaussian offset of
//! variance 0.0025 (std 0.05), 45% with variance 0.00025 (std 0.0158), 10% uniform in
//! `[-0.5, 0.5]^3`.

use super::chassis::GeneratedVehicle;
use super::primitives::central_gradient;
use super::vehicle::Vehicle;
use sdftrack_core::rng::SplitMix64;

/// Half-thickness (m) of the band around the surface that candidates must fall in.
const BAND: f32 = 0.02;
/// Convergence tolerance of the projection (m).
const TOL: f32 = 1e-4;

/// `n` points on the zero set of `sdf`, a shape in its object frame whose tight box centred at
/// the origin is `size` (m), roughly uniform over its area (see the module notes); each
/// candidate gets at most `newton_steps` projection steps. Deterministic for a given `rng`
/// state; fewer than `n` only for a broken shape (the number of candidates is capped).
pub(crate) fn surface_points(
    sdf: impl Fn([f32; 3]) -> f32,
    size: (f32, f32, f32),
    newton_steps: usize,
    n: usize,
    rng: &mut SplitMix64,
) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(n);
    let margin = 2.0 * BAND;
    let half = [
        0.5 * size.0 + margin,
        0.5 * size.1 + margin,
        0.5 * size.2 + margin,
    ];
    // The band holds about 10% of the box; this cap is only reached by a broken shape.
    let max_tries = n.saturating_mul(2000).saturating_add(100_000);
    let mut tries = 0usize;
    while out.len() < n && tries < max_tries {
        tries += 1;
        let p = [
            rng.uniform(-half[0], half[0]),
            rng.uniform(-half[1], half[1]),
            rng.uniform(-half[2], half[2]),
        ];
        let f = sdf(p);
        if f.abs() >= BAND {
            continue;
        }
        if let Some(q) = project(&sdf, p, f, newton_steps) {
            out.push(q);
        }
    }
    out
}

/// Newton projection of `p` (with `f = sdf(p)`) onto the zero set in at most `steps` steps,
/// `None` if it fails.
fn project(
    sdf: &impl Fn([f32; 3]) -> f32,
    mut p: [f32; 3],
    mut f: f32,
    steps: usize,
) -> Option<[f32; 3]> {
    for _ in 0..steps {
        if f.abs() < TOL {
            return Some(p);
        }
        let g = central_gradient(sdf, p);
        let gg = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
        if gg < 1e-6 {
            return None;
        }
        let s = f / gg;
        p = [p[0] - s * g[0], p[1] - s * g[1], p[2] - s * g[2]];
        f = sdf(p);
    }
    (f.abs() < TOL).then_some(p)
}

impl Vehicle {
    /// `n` points on the surface (object frame, m), roughly uniform over its area (see the
    /// module notes). Deterministic for a given `rng` state.
    pub fn sample_surface(&self, n: usize, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
        surface_points(|p| self.sdf(p), self.size(), 8, n, rng)
    }

    /// `n` DeepSDF training samples `(p_M, sdf_M)` in the model frame (see the module notes):
    /// first the near-surface ones (std 0.05, then std 0.0158), then the uniform ones.
    pub fn training_samples(&self, n: usize, rng: &mut SplitMix64) -> Vec<([f32; 3], f32)> {
        let n_wide = (n * 45) / 100;
        let n_narrow = (n * 45) / 100;
        let n_uniform = n - n_wide - n_narrow;
        let s = self.model_scale();
        let surface = self.sample_surface(n_wide + n_narrow, rng);
        let mut out = Vec::with_capacity(n);
        let std_wide = 0.0025f32.sqrt();
        let std_narrow = 0.00025f32.sqrt();
        for (i, p) in surface.iter().enumerate() {
            let sd = if i < n_wide { std_wide } else { std_narrow };
            let q = [
                p[0] * s + sd * rng.normal(),
                p[1] * s + sd * rng.normal(),
                p[2] * s + sd * rng.normal(),
            ];
            out.push((q, self.sdf_model(q)));
        }
        for _ in 0..n_uniform {
            let q = [
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.5, 0.5),
            ];
            out.push((q, self.sdf_model(q)));
        }
        out
    }
}
