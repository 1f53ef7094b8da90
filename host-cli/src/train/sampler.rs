//! Where training samples come from: the [`ShapeSampler`] trait and analytic test shapes.

use crate::core::rng::SplitMix64;

/// A shape that can produce SDF training samples in its model frame (the shape fits
/// `[-0.5, 0.5]^3`, SDF in model units, negative inside).
pub trait ShapeSampler: Sync {
    /// `n` samples `(point, sdf)`, drawn with `rng` (same rng state, same samples).
    fn samples(&self, n: usize, rng: &mut SplitMix64) -> Vec<([f32; 3], f32)>;
}

/// An analytic primitive, for tests and for training without the vehicle family.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Analytic {
    /// A sphere of this radius at the origin.
    Sphere {
        /// Radius in model units.
        r: f32,
    },
    /// An axis-aligned box centred at the origin.
    Cuboid {
        /// Half extents in model units.
        half: [f32; 3],
    },
}

impl Analytic {
    /// Shape `i` of a small deterministic family: even `i` spheres, odd `i` boxes, of sizes
    /// spread over the unit cube.
    pub fn family(i: usize) -> Self {
        let mut rng = SplitMix64::new(0xA11A_0000 ^ i as u64);
        if i & 1 == 0 {
            Self::Sphere {
                r: rng.uniform(0.2, 0.45),
            }
        } else {
            Self::Cuboid {
                half: [
                    rng.uniform(0.25, 0.45),
                    rng.uniform(0.1, 0.3),
                    rng.uniform(0.1, 0.3),
                ],
            }
        }
    }

    /// The exact signed distance at `p`.
    pub fn sdf(&self, p: [f32; 3]) -> f32 {
        match *self {
            Self::Sphere { r } => (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r,
            Self::Cuboid { half } => {
                let q: [f32; 3] = core::array::from_fn(|k| p[k].abs() - half[k]);
                let out = q
                    .iter()
                    .map(|v| v.max(0.0) * v.max(0.0))
                    .sum::<f32>()
                    .sqrt();
                let inside = q[0].max(q[1]).max(q[2]).min(0.0);
                out + inside
            }
        }
    }

    /// A uniformly random point on the surface (uniform in parameter space, not area, for
    /// boxes: a face is picked by area, then a point on it).
    pub fn surface_point(&self, rng: &mut SplitMix64) -> [f32; 3] {
        match *self {
            Self::Sphere { r } => {
                let v = [rng.normal(), rng.normal(), rng.normal()];
                let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
                [r * v[0] / n, r * v[1] / n, r * v[2] / n]
            }
            Self::Cuboid { half } => {
                let areas = [half[1] * half[2], half[0] * half[2], half[0] * half[1]];
                let total: f32 = areas.iter().sum();
                let mut pick = rng.uniform(0.0, total);
                let mut axis = 2;
                for (k, &a) in areas.iter().enumerate() {
                    if pick < a {
                        axis = k;
                        break;
                    }
                    pick -= a;
                }
                let mut p: [f32; 3] = core::array::from_fn(|k| rng.uniform(-half[k], half[k]));
                p[axis] = if rng.next_f32() < 0.5 {
                    -half[axis]
                } else {
                    half[axis]
                };
                p
            }
        }
    }
}

/// DeepSDF's sampling around a surface: surface points offset by Gaussians of variance
/// 0.0025 and 0.00025 (45% each), plus 10% uniform in the cube `[-0.5, 0.5]^3`.
pub fn near_surface_samples(
    n: usize,
    rng: &mut SplitMix64,
    mut surface: impl FnMut(&mut SplitMix64) -> [f32; 3],
    sdf: impl Fn([f32; 3]) -> f32,
) -> Vec<([f32; 3], f32)> {
    let sigmas = [0.05f32, 0.015_811_388];
    (0..n)
        .map(|i| {
            let p = match i % 10 {
                9 => core::array::from_fn(|_| rng.uniform(-0.5, 0.5)),
                k => {
                    let s = sigmas[k % 2];
                    let q = surface(rng);
                    core::array::from_fn(|a| q[a] + s * rng.normal())
                }
            };
            (p, sdf(p))
        })
        .collect()
}

impl ShapeSampler for Analytic {
    fn samples(&self, n: usize, rng: &mut SplitMix64) -> Vec<([f32; 3], f32)> {
        near_surface_samples(n, rng, |r| self.surface_point(r), |p| self.sdf(p))
    }
}

impl ShapeSampler for crate::family::Vehicle {
    fn samples(&self, n: usize, rng: &mut SplitMix64) -> Vec<([f32; 3], f32)> {
        self.training_samples(n, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_points_have_zero_sdf() {
        let mut rng = SplitMix64::new(1);
        for i in 0..6 {
            let s = Analytic::family(i);
            for _ in 0..100 {
                let p = s.surface_point(&mut rng);
                assert!(s.sdf(p).abs() < 1e-5, "{s:?} at {p:?}: {}", s.sdf(p));
            }
        }
    }

    #[test]
    fn samples_are_deterministic_and_near_the_surface() {
        let s = Analytic::family(1);
        let a = s.samples(1000, &mut SplitMix64::new(4));
        let b = s.samples(1000, &mut SplitMix64::new(4));
        assert_eq!(a, b);
        let near = a.iter().filter(|(_, d)| d.abs() < 0.1).count();
        assert!(
            near > 700,
            "only {near} of 1000 samples within 0.1 of the surface"
        );
        assert!(a.iter().any(|(_, d)| *d < 0.0) && a.iter().any(|(_, d)| *d > 0.0));
    }
}
