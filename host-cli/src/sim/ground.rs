//! The ground: a gently sloped plane with a few centimetres of roughness, as a height field.

use sdftrack_core::rng::SplitMix64;

/// One sinusoidal roughness component `amp * sin(kx x + ky y + phase)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Wave {
    kx: f32,
    ky: f32,
    amp: f32,
    phase: f32,
}

/// Ground height field `z = z0 + sx x + sy y + sum of waves` (world frame, metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Ground {
    /// Height of the plane at the world origin (m).
    pub z0: f32,
    /// Slope along x (dz/dx).
    pub sx: f32,
    /// Slope along y (dz/dy).
    pub sy: f32,
    waves: [Wave; 4],
    /// Sum of the wave amplitudes: the roughness never leaves `plane +- amp_sum`.
    amp_sum: f32,
    /// Bound on the roughness gradient norm (sum of `amp * |k|`).
    rough_grad: f32,
}

impl Ground {
    /// A random ground: slope up to `max_slope` (e.g. 0.02) in a random direction, roughness
    /// of about `roughness` metres in total amplitude, wavelengths 1.5-6 m.
    pub fn random(rng: &mut SplitMix64, max_slope: f32, roughness: f32) -> Ground {
        let slope = rng.uniform(0.0, max_slope);
        let dir = rng.uniform(0.0, std::f32::consts::TAU);
        let mut waves = [Wave {
            kx: 0.0,
            ky: 0.0,
            amp: 0.0,
            phase: 0.0,
        }; 4];
        let mut weights = [0.0f32; 4];
        for w in weights.iter_mut() {
            *w = rng.uniform(0.5, 1.0);
        }
        let total: f32 = weights.iter().sum();
        let (mut amp_sum, mut rough_grad) = (0.0f32, 0.0f32);
        for (wave, wt) in waves.iter_mut().zip(weights) {
            let lambda = rng.uniform(1.5, 6.0);
            let k = std::f32::consts::TAU / lambda;
            let a = rng.uniform(0.0, std::f32::consts::TAU);
            *wave = Wave {
                kx: k * a.cos(),
                ky: k * a.sin(),
                amp: roughness * wt / total,
                phase: rng.uniform(0.0, std::f32::consts::TAU),
            };
            amp_sum += wave.amp;
            rough_grad += wave.amp * k;
        }
        Ground {
            z0: 0.0,
            sx: slope * dir.cos(),
            sy: slope * dir.sin(),
            waves,
            amp_sum,
            rough_grad,
        }
    }

    /// A flat, smooth ground at `z = 0` (for tests).
    pub fn flat() -> Ground {
        Ground {
            z0: 0.0,
            sx: 0.0,
            sy: 0.0,
            waves: [Wave {
                kx: 0.0,
                ky: 0.0,
                amp: 0.0,
                phase: 0.0,
            }; 4],
            amp_sum: 0.0,
            rough_grad: 0.0,
        }
    }

    /// Height of the mean plane (no roughness) at (x, y).
    pub fn plane(&self, x: f32, y: f32) -> f32 {
        self.z0 + self.sx * x + self.sy * y
    }

    /// Ground height at (x, y).
    pub fn height(&self, x: f32, y: f32) -> f32 {
        let mut z = self.plane(x, y);
        for w in &self.waves {
            z += w.amp * (w.kx * x + w.ky * y + w.phase).sin();
        }
        z
    }

    /// Signed-distance bound of the ground (positive above): the vertical gap divided by the
    /// height field's Lipschitz factor `sqrt(1 + G^2)`, exact on the zero set.
    pub fn sdf(&self, p: [f32; 3]) -> f32 {
        let g = (self.sx * self.sx + self.sy * self.sy).sqrt() + self.rough_grad;
        (p[2] - self.height(p[0], p[1])) / (1.0 + g * g).sqrt()
    }

    /// First hit of the ray `o + t d` (unit `d`) with the ground for `t` in `[0, t_max]`.
    ///
    /// Only the part of the ray inside the slab `plane +- amp_sum` can hit. There the vertical
    /// gap `g(t) = z(t) - height` changes at most at `|b| + G` per metre (`b` the ray's exact
    /// rate against the plane, `G` the roughness gradient bound), so `t += g / (|b| + G)`
    /// never steps through the surface: sphere tracing with a directional bound, much faster
    /// than the isotropic one for the near-grazing rays of distant ground.
    pub fn intersect(&self, o: [f32; 3], d: [f32; 3], t_max: f32) -> Option<f32> {
        let g0 = o[2] - self.plane(o[0], o[1]);
        let b = d[2] - self.sx * d[0] - self.sy * d[1];
        let a = self.amp_sum + 1e-4;
        let (mut t0, t1) = if b.abs() < 1e-9 {
            if g0.abs() > a {
                return None;
            }
            (0.0, t_max)
        } else {
            let ta = (a - g0) / b;
            let tb = (-a - g0) / b;
            (ta.min(tb).max(0.0), ta.max(tb).min(t_max))
        };
        if t0 > t1 {
            return None;
        }
        let rate = b.abs() + self.rough_grad;
        for _ in 0..200 {
            let p = [o[0] + t0 * d[0], o[1] + t0 * d[1], o[2] + t0 * d[2]];
            let gap = p[2] - self.height(p[0], p[1]);
            if gap < 5e-4 {
                return Some(t0);
            }
            t0 += gap / rate;
            if t0 > t1 {
                return None;
            }
        }
        None
    }
}
