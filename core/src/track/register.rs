//! Frame 1's motion proposal: the first frame's object points registered to frame 1's points
//! (point-to-point ICP in x, y and yaw), as the public code does before its first pose solve.
//!
//! At frame 1 the motion model has no velocity, so the prediction is frame 0's pose; a target
//! moving a metre or two per frame then sits mostly outside the 1.5x crop, and the solve is
//! pulled back by whatever else is in it. The registration searches a wider crop instead, from
//! coarse to fine correspondence gates, with the closed-form update of x, y and yaw (2D
//! Procrustes). Unlike the public code's 4-DoF registration, z stays the prediction's: nearest
//! neighbours between two views of a moving car pair points at different heights, whereas the
//! ground (or the SDF solve after this) fixes z well.

use super::nearest::nearest_within;
use super::Tracker;
use crate::geometry::{wrap_angle, Pose};
use crate::model::SdfDecoder;

/// Correspondence gates (m) of the coarse-to-fine stages.
const GATES: [f32; 4] = [2.0, 1.0, 0.5, 0.25];
/// Iterations per stage.
const ITERS: usize = 5;

/// One registration step (this module's and the paper preset's): the 4-DoF rigid motion that best maps `src` (world) onto their
/// nearest `dst` points within `gate`; `None` with fewer than `min_pairs` pairs.
pub(crate) fn procrustes_step(
    src: impl Iterator<Item = [f32; 3]> + Clone,
    dst: &[[f32; 3]],
    gate: f32,
    min_pairs: usize,
) -> Option<(f32, [f32; 3], [f32; 3])> {
    let g2 = gate * gate;
    // First pass: the pairs' centroids.
    let (mut cs, mut cd, mut n) = ([0.0f32; 3], [0.0f32; 3], 0usize);
    for p in src.clone() {
        if let Some(q) = nearest_within(dst, &p, g2) {
            for ((s, d), (&a, &b)) in cs.iter_mut().zip(cd.iter_mut()).zip(p.iter().zip(q.iter())) {
                *s += a;
                *d += b;
            }
            n += 1;
        }
    }
    if n < min_pairs.max(3) {
        return None;
    }
    let inv = 1.0 / n as f32;
    cs = cs.map(|v| v * inv);
    cd = cd.map(|v| v * inv);
    // Second pass: the xy cross-covariance of the centred pairs.
    let (mut sxx, mut sxy, mut syx, mut syy) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for p in src {
        if let Some(q) = nearest_within(dst, &p, g2) {
            let (ax, ay) = (p[0] - cs[0], p[1] - cs[1]);
            let (bx, by) = (q[0] - cd[0], q[1] - cd[1]);
            sxx += ax * bx;
            sxy += ax * by;
            syx += ay * bx;
            syy += ay * by;
        }
    }
    let dyaw = libm::atan2f(sxy - syx, sxx + syy);
    Some((dyaw, cs, cd))
}

impl<D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize>
    Tracker<'_, D, L, P, N, S>
{
    /// Registers the first frame's points to `input` inside the box enlarged
    /// `register_scale` times at `predicted`; returns the registered pose (or `predicted`
    /// when too few points take part).
    pub(super) fn register_first_motion(&mut self, input: &[[f32; 3]], predicted: Pose) -> Pose {
        let min = usize::from(self.cfg.min_points);
        if self.first_set.n < min {
            return predicted;
        }
        let _ = self.crop(input, predicted, self.cfg.register_scale);
        if self.n_points < min {
            return predicted;
        }
        let mut pose = predicted;
        let first = self.first_set;
        for gate in GATES {
            for _ in 0..ITERS {
                let src = first.points().iter().map(|&o| pose.to_world(o));
                let dst = self.points.get(..self.n_points).unwrap_or(&[]);
                let Some((dyaw, cs, cd)) = procrustes_step(src, dst, gate, min) else {
                    break;
                };
                // x' = R(dyaw) (x - cs) + cd, applied to the pose's origin and heading.
                let (s, c) = (libm::sinf(dyaw), libm::cosf(dyaw));
                let (dx, dy) = (pose.x - cs[0], pose.y - cs[1]);
                pose = Pose::new(
                    c * dx - s * dy + cd[0],
                    s * dx + c * dy + cd[1],
                    pose.z,
                    wrap_angle(pose.yaw + dyaw),
                );
            }
        }
        pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    #[test]
    fn procrustes_recovers_a_rigid_motion() {
        let mut rng = crate::rng::SplitMix64::new(3);
        let src: Vec<[f32; 3]> = (0..200)
            .map(|_| {
                [
                    rng.uniform(-2.0, 2.0),
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(0.0, 1.5),
                ]
            })
            .collect();
        let (yaw, t) = (0.05f32, [0.04f32, -0.03, 0.02]);
        let (s, c) = (libm::sinf(yaw), libm::cosf(yaw));
        let dst: Vec<[f32; 3]> = src
            .iter()
            .map(|p| {
                [
                    c * p[0] - s * p[1] + t[0],
                    s * p[0] + c * p[1] + t[1],
                    p[2] + t[2],
                ]
            })
            .collect();
        // Iterated (ICP): nearest neighbours are not all true pairs at first.
        let mut cur = src.clone();
        let (mut total_yaw, mut total_z) = (0.0f32, 0.0f32);
        for _ in 0..20 {
            let Some((dyaw, cs, cd)) = procrustes_step(cur.iter().copied(), &dst, 0.5, 10) else {
                break;
            };
            let (s, c) = (libm::sinf(dyaw), libm::cosf(dyaw));
            for p in cur.iter_mut() {
                let (dx, dy) = (p[0] - cs[0], p[1] - cs[1]);
                *p = [
                    c * dx - s * dy + cd[0],
                    s * dx + c * dy + cd[1],
                    p[2] + cd[2] - cs[2],
                ];
            }
            total_yaw += dyaw;
            total_z += cd[2] - cs[2];
        }
        assert!((total_yaw - yaw).abs() < 1e-3, "yaw {total_yaw}");
        assert!((total_z - t[2]).abs() < 1e-3, "z {total_z}");
        let worst = cur
            .iter()
            .zip(dst.iter())
            .map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()))
            .fold(0.0f32, f32::max);
        assert!(worst < 5e-3, "residual {worst}");
    }
}
