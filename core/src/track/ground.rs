//! The ground under the target, estimated from the scan itself each frame.
//!
//! Real scans are not ground-removed, and a ground cut tied to the *estimated* box feeds back
//! on itself: once the box sinks a little, the cut sinks with it, ground points enter the crop
//! and pull the box further down. Here the ground comes from the points instead: over a
//! footprint larger than the box (the box's own cells are mostly the car, the cells around it
//! mostly road), each cell keeps its lowest returns, and a plane is fitted to the cell lows
//! with a robust (Tukey biweight) IRLS started from a low quantile, so the lowest dense layer
//! wins over car bottoms, curbs and clutter above it.
//!
//! Everything is in fixed arrays (`CELLS` x `CELLS` cells) and fixed iteration counts.

use crate::geometry::Pose;

/// Cells along each side of the footprint grid.
pub const CELLS: usize = 16;
/// Tukey biweight cut-off of the plane fit (m): a cell this far from the plane has no say.
/// Above the 10-15 cm of a curb, below a car's 20-40 cm body clearance.
const TUKEY_C: f32 = 0.2;
/// IRLS iterations of the plane fit.
const FIT_ITERS: usize = 5;
/// Quantile of the cell lows the fit starts from (the lowest dense layer, not the median).
const START_QUANTILE: f32 = 0.3;
/// Fewest cells with a real say (weight above one half) for the plane to be trusted.
const MIN_SUPPORT: f32 = 6.0;
/// Steepest plane accepted (rise over run): roads stay well below 15 %.
const MAX_SLOPE: f32 = 0.15;

/// A ground plane near a pose: `z = z0 + gx (x - cx) + gy (y - cy)` in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPlane {
    /// Reference point (world x, y) of the plane: the footprint's centre.
    pub centre: [f32; 2],
    /// Height at the centre (m).
    pub z0: f32,
    /// Slope along world x.
    pub gx: f32,
    /// Slope along world y.
    pub gy: f32,
    /// Cells around the box that agree with the plane (weight above one half).
    pub support: f32,
}

impl GroundPlane {
    /// Ground height at world (x, y).
    pub fn height(&self, x: f32, y: f32) -> f32 {
        self.z0 + self.gx * (x - self.centre[0]) + self.gy * (y - self.centre[1])
    }
}

/// Per-cell lowest returns over a footprint, reused frame after frame.
#[derive(Debug, Clone)]
pub struct GroundGrid {
    low: [[f32; 2]; CELLS * CELLS],
    count: [u16; CELLS * CELLS],
}

impl Default for GroundGrid {
    fn default() -> Self {
        Self::new()
    }
}

impl GroundGrid {
    /// An empty grid.
    pub const fn new() -> Self {
        Self {
            low: [[f32::INFINITY; 2]; CELLS * CELLS],
            count: [0; CELLS * CELLS],
        }
    }

    /// Fits the ground plane under a box at `pose` from `points` (world frame). `half` is the
    /// footprint's half size along the box's x and y (m), `inner` the box's own half size:
    /// the plane must be supported by cells around the box, not only under it (a scan with
    /// its ground already removed, or a floating object, has no ground to find). Points
    /// outside `[z_ref - depth, z_ref + depth]` are not considered (far-off noise, overhangs).
    /// `None` when too few cells see the ground or the plane is implausibly steep.
    pub fn fit(
        &mut self,
        points: &[[f32; 3]],
        pose: Pose,
        half: [f32; 2],
        inner: [f32; 2],
        z_ref: f32,
        depth: f32,
    ) -> Option<GroundPlane> {
        self.low = [[f32::INFINITY; 2]; CELLS * CELLS];
        self.count = [0; CELLS * CELLS];
        if !(half[0] > 0.0 && half[1] > 0.0) {
            return None;
        }
        let (s, c) = (libm::sinf(pose.yaw), libm::cosf(pose.yaw));
        let cell = [2.0 * half[0] / CELLS as f32, 2.0 * half[1] / CELLS as f32];
        for p in points {
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                continue;
            }
            if libm::fabsf(p[2] - z_ref) > depth {
                continue;
            }
            let (dx, dy) = (p[0] - pose.x, p[1] - pose.y);
            let u = c * dx + s * dy + half[0];
            let v = -s * dx + c * dy + half[1];
            if !(u >= 0.0 && v >= 0.0) {
                continue;
            }
            let (iu, iv) = ((u / cell[0]) as usize, (v / cell[1]) as usize);
            if iu >= CELLS || iv >= CELLS {
                continue;
            }
            let k = iv * CELLS + iu;
            if let (Some(low), Some(n)) = (self.low.get_mut(k), self.count.get_mut(k)) {
                // Keep the two lowest: the second guards against a single low stray return.
                if p[2] < low[0] {
                    low[1] = low[0];
                    low[0] = p[2];
                } else if p[2] < low[1] {
                    low[1] = p[2];
                }
                *n = n.saturating_add(1);
            }
        }
        // Cell samples: (object-frame u, v of the cell centre, height).
        let mut samples = [[0.0f32; 3]; CELLS * CELLS];
        let mut m = 0usize;
        for (k, (low, &n)) in self.low.iter().zip(self.count.iter()).enumerate() {
            if n == 0 {
                continue;
            }
            let z = if n >= 2 { low[1] } else { low[0] };
            let (iu, iv) = (k % CELLS, k / CELLS);
            if let Some(s) = samples.get_mut(m) {
                *s = [
                    (iu as f32 + 0.5) * cell[0] - half[0],
                    (iv as f32 + 0.5) * cell[1] - half[1],
                    z,
                ];
                m += 1;
            }
        }
        let samples = samples.get(..m)?;
        if (m as f32) < MIN_SUPPORT {
            return None;
        }
        let start = low_quantile(samples, START_QUANTILE)?;
        // Plane in the box frame: z = a + b u + c v.
        let (mut a, mut b, mut cc) = (start, 0.0f32, 0.0f32);
        let mut support = 0.0f32;
        for _ in 0..FIT_ITERS {
            let mut ne = crate::optim::NormalEquations::<3>::new();
            support = 0.0;
            for q in samples {
                let r = q[2] - (a + b * q[0] + cc * q[1]);
                let t = r / TUKEY_C;
                if libm::fabsf(t) >= 1.0 {
                    continue;
                }
                let w = (1.0 - t * t) * (1.0 - t * t);
                let around = libm::fabsf(q[0]) > inner[0] || libm::fabsf(q[1]) > inner[1];
                if w > 0.5 && around {
                    support += 1.0;
                }
                ne.add(&[1.0, q[0], q[1]], -q[2], w);
            }
            // Solve for (a, b, c) directly: residual a + b u + c v - z with unknowns as the
            // step from zero; a tiny damping keeps a one-row footprint solvable.
            let x = ne.solve_damped(1e-6, 1e-9)?;
            a = x[0];
            b = x[1];
            cc = x[2];
        }
        if support < MIN_SUPPORT || libm::fabsf(b) > MAX_SLOPE || libm::fabsf(cc) > MAX_SLOPE {
            return None;
        }
        // Box-frame slopes (b along the heading, c across) to world slopes.
        Some(GroundPlane {
            centre: [pose.x, pose.y],
            z0: a,
            gx: c * b - s * cc,
            gy: s * b + c * cc,
            support,
        })
    }
}

/// The `q`-quantile of the samples' heights (insertion sort over a fixed copy).
fn low_quantile(samples: &[[f32; 3]], q: f32) -> Option<f32> {
    let mut z = [0.0f32; CELLS * CELLS];
    let n = samples.len().min(z.len());
    for (d, s) in z.iter_mut().zip(samples.iter()) {
        *d = s[2];
    }
    let z = z.get_mut(..n)?;
    for i in 1..z.len() {
        let mut j = i;
        while j > 0 {
            let (Some(&prev), Some(&cur)) = (z.get(j - 1), z.get(j)) else {
                break;
            };
            if prev <= cur {
                break;
            }
            z.swap(j - 1, j);
            j -= 1;
        }
    }
    let k = ((n as f32 - 1.0) * q) as usize;
    z.get(k).copied()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use std::vec::Vec;

    /// Ground `z = -1.8 + 0.04 x - 0.02 y` with 2 cm noise, a 15 cm curb beyond y = 2.5, and a
    /// car-like block of points 0.3-1.5 m up over the middle.
    fn scene(rng: &mut SplitMix64) -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        let g = |x: f32, y: f32| -1.8 + 0.04 * x - 0.02 * y;
        for _ in 0..3000 {
            let (x, y) = (rng.uniform(-5.0, 25.0), rng.uniform(-6.0, 6.0));
            let curb = if y > 2.5 { 0.15 } else { 0.0 };
            pts.push([x, y, g(x, y) + curb + 0.02 * rng.normal()]);
        }
        for _ in 0..1500 {
            let (x, y) = (rng.uniform(8.0, 12.5), rng.uniform(-0.9, 0.9));
            pts.push([x, y, g(x, y) + rng.uniform(0.3, 1.5)]);
        }
        pts
    }

    #[test]
    fn lowest_layer_beats_curb_and_car() {
        let mut rng = SplitMix64::new(7);
        let pts = scene(&mut rng);
        let mut grid = GroundGrid::new();
        let pose = Pose::new(10.2, 0.0, -1.0, 0.1);
        let plane = grid
            .fit(&pts, pose, [4.4, 2.4], [2.3, 1.0], -1.8, 1.5)
            .expect("ground seen");
        for (x, y) in [(10.2, 0.0), (7.0, -1.5), (13.0, 1.0)] {
            let truth = -1.8 + 0.04 * x - 0.02 * y;
            let err = plane.height(x, y) - truth;
            assert!(err.abs() < 0.04, "at ({x}, {y}): off by {err}");
        }
        assert!((plane.gx - 0.04).abs() < 0.01, "slope x {}", plane.gx);
    }

    #[test]
    fn a_floating_object_is_not_ground() {
        // Points of a box only (no ground around it, as in a ground-removed scan).
        let mut rng = SplitMix64::new(9);
        let pts: Vec<[f32; 3]> = (0..2000)
            .map(|_| {
                [
                    rng.uniform(-2.2, 2.2),
                    rng.uniform(-0.9, 0.9),
                    rng.uniform(-0.7, 0.7),
                ]
            })
            .collect();
        let mut grid = GroundGrid::new();
        let pose = Pose::new(0.0, 0.0, 0.0, 0.0);
        assert!(grid
            .fit(&pts, pose, [4.3, 2.4], [2.2, 0.9], -0.75, 1.5)
            .is_none());
    }

    #[test]
    fn no_ground_no_plane() {
        let mut grid = GroundGrid::new();
        // Only a wall of points high above the reference: nothing inside the depth window.
        let pts: Vec<[f32; 3]> = (0..100).map(|i| [i as f32 * 0.05, 0.0, 3.0]).collect();
        assert!(grid
            .fit(
                &pts,
                Pose::new(2.0, 0.0, 0.0, 0.0),
                [3.0, 2.0],
                [1.0, 1.0],
                -1.0,
                1.5
            )
            .is_none());
        assert!(grid
            .fit(
                &[],
                Pose::new(0.0, 0.0, 0.0, 0.0),
                [3.0, 2.0],
                [1.0, 1.0],
                0.0,
                1.5
            )
            .is_none());
    }
}
