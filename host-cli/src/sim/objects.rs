//! The scene's solid objects: vehicles, poles, walls and bushes, each with its local SDF and
//! the box that bounds it (rays only test objects whose box they cross).

use crate::family::primitives::rounded_box;
use crate::family::{GeneratedVehicle, Vehicle};
use crate::outside::ExtrudedVehicle;
use sdftrack_core::geometry::Pose;
use sdftrack_core::rng::SplitMix64;
use std::sync::Arc;

/// The shape of one object, in its local frame (origin at its bounding-box centre, z up).
#[derive(Debug, Clone)]
pub enum Shape {
    /// A vehicle of the family (local frame = its object frame).
    Vehicle(Arc<Vehicle>),
    /// A vehicle from outside the family (local frame = its object frame).
    Extruded(Arc<ExtrudedVehicle>),
    /// A vertical pole: radius, height (m).
    Pole {
        /// Radius (m).
        radius: f32,
        /// Height (m).
        height: f32,
    },
    /// A wall or facade: a box with slightly rounded edges, half-sizes (m).
    Wall {
        /// Half-sizes (m).
        half: [f32; 3],
    },
    /// A bush: a sphere of `radius` whose surface is displaced by a few sine waves.
    Bush {
        /// Base radius (m).
        radius: f32,
        /// Displacement waves: (wave vector, amplitude, phase).
        waves: [([f32; 3], f32, f32); 3],
    },
}

impl Shape {
    /// A random bush of base radius `radius`.
    pub fn bush(rng: &mut SplitMix64, radius: f32) -> Shape {
        let mut waves = [([0.0f32; 3], 0.0f32, 0.0f32); 3];
        for w in waves.iter_mut() {
            let k = rng.uniform(3.0, 7.0) / radius.max(0.2);
            let (a, b) = (
                rng.uniform(0.0, std::f32::consts::TAU),
                rng.uniform(-1.0, 1.0),
            );
            let s = (1.0 - b * b).sqrt();
            *w = (
                [k * s * a.cos(), k * s * a.sin(), k * b],
                radius * rng.uniform(0.03, 0.07),
                rng.uniform(0.0, std::f32::consts::TAU),
            );
        }
        Shape::Bush { radius, waves }
    }

    /// Half-extents of the local bounding box (centred at the local origin).
    pub fn half_extents(&self) -> [f32; 3] {
        match self {
            Shape::Vehicle(v) => v.chassis.half_extents(),
            Shape::Extruded(v) => v.chassis.half_extents(),
            Shape::Pole { radius, height } => [*radius, *radius, 0.5 * height],
            Shape::Wall { half } => *half,
            Shape::Bush { radius, waves } => {
                let r = radius + waves.iter().map(|w| w.1).sum::<f32>();
                [r, r, r]
            }
        }
    }

    /// Signed distance (or a lower bound of it) at local point `q`.
    pub fn sdf(&self, q: [f32; 3]) -> f32 {
        match self {
            Shape::Vehicle(v) => v.sdf(q),
            Shape::Extruded(v) => v.sdf(q),
            Shape::Pole { radius, height } => {
                let d = [
                    (q[0] * q[0] + q[1] * q[1]).sqrt() - radius,
                    q[2].abs() - 0.5 * height,
                ];
                d[0].max(d[1]).min(0.0) + (d[0].max(0.0).powi(2) + d[1].max(0.0).powi(2)).sqrt()
            }
            Shape::Wall { half } => rounded_box(q, [0.0; 3], *half, 0.02),
            Shape::Bush { radius, waves } => {
                // Displacement sum a sin(k.q + phi) has gradient norm <= sum a |k|: dividing
                // by 1 + that keeps the field a distance bound.
                let mut disp = 0.0;
                let mut lip = 1.0;
                for (k, a, ph) in waves {
                    disp += a * (k[0] * q[0] + k[1] * q[1] + k[2] * q[2] + ph).sin();
                    lip += a * (k[0] * k[0] + k[1] * k[1] + k[2] * k[2]).sqrt();
                }
                ((q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt() - radius - disp) / lip
            }
        }
    }
}

/// An object placed in the world at one instant.
#[derive(Debug, Clone)]
pub struct Placed {
    /// Index of the object in its scene (0 = the target).
    pub id: usize,
    /// Its shape.
    pub shape: Arc<Shape>,
    /// Local frame in the world.
    pub pose: Pose,
    /// Local bounding-box half-extents (grown by a millimetre margin).
    pub half: [f32; 3],
    cos: f32,
    sin: f32,
}

impl Placed {
    /// `shape` at `pose`.
    pub fn new(id: usize, shape: Arc<Shape>, pose: Pose) -> Placed {
        let h = shape.half_extents();
        Placed {
            id,
            shape,
            pose,
            half: [h[0] + 1e-3, h[1] + 1e-3, h[2] + 1e-3],
            cos: pose.yaw.cos(),
            sin: pose.yaw.sin(),
        }
    }

    /// World point to local frame.
    pub fn to_local(&self, p: [f32; 3]) -> [f32; 3] {
        let (dx, dy) = (p[0] - self.pose.x, p[1] - self.pose.y);
        [
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
            p[2] - self.pose.z,
        ]
    }

    /// Rotates a world direction into the local frame.
    fn dir_local(&self, d: [f32; 3]) -> [f32; 3] {
        [
            self.cos * d[0] + self.sin * d[1],
            -self.sin * d[0] + self.cos * d[1],
            d[2],
        ]
    }

    /// Signed distance at world point `p`.
    pub fn sdf_world(&self, p: [f32; 3]) -> f32 {
        self.shape.sdf(self.to_local(p))
    }

    /// The parameter interval `[t_in, t_out]` (clipped to `[0, t_max]`) where the ray
    /// `o + t d` is inside the bounding box, if any (slab test in the local frame).
    pub fn ray_interval(&self, o: [f32; 3], d: [f32; 3], t_max: f32) -> Option<(f32, f32)> {
        let ol = self.to_local(o);
        let dl = self.dir_local(d);
        let (mut t0, mut t1) = (0.0f32, t_max);
        for k in 0..3 {
            if dl[k].abs() < 1e-12 {
                if ol[k].abs() > self.half[k] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / dl[k];
            let ta = (-self.half[k] - ol[k]) * inv;
            let tb = (self.half[k] - ol[k]) * inv;
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }

    /// First hit of the ray in `[t0, t1]` by sphere tracing the local SDF (a lower bound, so
    /// each step is safe); a hit is where the field drops below 0.5 mm.
    pub fn trace(&self, o: [f32; 3], d: [f32; 3], t0: f32, t1: f32) -> Option<f32> {
        let ol = self.to_local(o);
        let dl = self.dir_local(d);
        let mut t = t0;
        let mut s = f32::INFINITY;
        for _ in 0..256 {
            let q = [ol[0] + t * dl[0], ol[1] + t * dl[1], ol[2] + t * dl[2]];
            s = self.shape.sdf(q);
            if s < 5e-4 {
                return Some(t);
            }
            t += s;
            if t > t1 {
                return None;
            }
        }
        // Out of steps on a grazing ray that still creeps along the surface: call it a hit
        // (within a centimetre) rather than let the ray pass through the object.
        (s < 0.01).then_some(t)
    }

    /// The footprint corners (x, y) of the bounding box in the world, counter-clockwise.
    pub fn footprint(&self) -> [[f32; 2]; 4] {
        footprint(self.pose, self.half[0], self.half[1])
    }
}

/// Corners of a yawed rectangle of half-sizes (`hx`, `hy`) at `pose`, counter-clockwise.
pub fn footprint(pose: Pose, hx: f32, hy: f32) -> [[f32; 2]; 4] {
    let (s, c) = pose.yaw.sin_cos();
    let corner = |a: f32, b: f32| [pose.x + c * a - s * b, pose.y + s * a + c * b];
    [
        corner(hx, hy),
        corner(-hx, hy),
        corner(-hx, -hy),
        corner(hx, -hy),
    ]
}

/// Whether two convex quadrilaterals overlap (separating-axis test).
pub fn footprints_overlap(a: &[[f32; 2]; 4], b: &[[f32; 2]; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..4 {
            let p = poly[i];
            let q = poly[(i + 1) % 4];
            let n = [q[1] - p[1], p[0] - q[0]];
            let proj = |v: &[f32; 2]| n[0] * v[0] + n[1] * v[1];
            let (amin, amax) = a
                .iter()
                .map(proj)
                .fold((f32::MAX, f32::MIN), |m, x| (m.0.min(x), m.1.max(x)));
            let (bmin, bmax) = b
                .iter()
                .map(proj)
                .fold((f32::MAX, f32::MIN), |m, x| (m.0.min(x), m.1.max(x)));
            if amax < bmin || bmax < amin {
                return false;
            }
        }
    }
    true
}
