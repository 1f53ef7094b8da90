//! The geometry the outside vehicles are built from, written independently of the family's
//! primitives (so that a bug or bias there does not carry over; only the point-to-segment
//! distance, [`segment_dist2`], is shared): filleted 2D polygons and their exact signed
//! distance, and exact 3D cylinders and boxes.
//!
//! Every function here is 1-Lipschitz (an exact distance, or a min / max / polynomial smooth
//! max of such), which is what makes the vehicle's field a lower bound of the true distance.

use crate::family::primitives::segment_dist2;

/// A closed simple polygon in a plane (any orientation, convex or not), with its exact
/// signed distance: negative inside.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Polygon {
    /// The vertices, in order (the last connects back to the first).
    pub pts: Vec<[f32; 2]>,
    /// Axis-aligned bounds of the vertices: (min, max).
    pub lo: [f32; 2],
    pub hi: [f32; 2],
}

impl Polygon {
    /// The polygon through `corners` (each a vertex and the radius of the circular fillet that
    /// replaces it; 0 keeps the corner sharp). A fillet's tangent points are kept within 45 % of
    /// each adjacent edge, so neighbouring fillets never overlap (its radius shrinks to fit).
    /// Each fillet becomes `segments` straight pieces along the arc.
    pub fn filleted(corners: &[([f32; 2], f32)], segments: usize) -> Polygon {
        let n = corners.len();
        let mut pts = Vec::with_capacity(n * (segments + 1));
        for i in 0..n {
            let (v, r) = corners[i];
            let a = corners[(i + n - 1) % n].0;
            let b = corners[(i + 1) % n].0;
            match fillet(a, v, b, r, segments) {
                Some(arc) => pts.extend(arc),
                None => pts.push(v),
            }
        }
        let mut lo = [f32::INFINITY; 2];
        let mut hi = [f32::NEG_INFINITY; 2];
        for p in &pts {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Polygon { pts, lo, hi }
    }

    /// Exact signed distance from `p`: distance to the nearest edge, negative when `p` is
    /// inside by the crossing-number rule.
    pub fn sdf(&self, p: [f32; 2]) -> f32 {
        let n = self.pts.len();
        let mut best = f32::INFINITY;
        let mut inside = false;
        let mut a = self.pts[n - 1];
        for &b in &self.pts {
            let e = [b[0] - a[0], b[1] - a[1]];
            best = best.min(segment_dist2(a, b, p));
            // Crossing of the horizontal ray from p towards +x with the edge a-b.
            if (a[1] > p[1]) != (b[1] > p[1]) {
                let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * e[0];
                if p[0] < x {
                    inside = !inside;
                }
            }
            a = b;
        }
        let d = best.sqrt();
        if inside {
            -d
        } else {
            d
        }
    }
}

/// The arc that rounds the corner `v` between the edges to `a` and to `b`, radius up to `r`,
/// as `segments + 1` points from the `a` side to the `b` side; `None` for no rounding.
fn fillet(a: [f32; 2], v: [f32; 2], b: [f32; 2], r: f32, segments: usize) -> Option<Vec<[f32; 2]>> {
    if r <= 0.0 || segments == 0 {
        return None;
    }
    let unit = |p: [f32; 2]| {
        let d = [p[0] - v[0], p[1] - v[1]];
        let l = (d[0] * d[0] + d[1] * d[1]).sqrt();
        (l > 1e-6).then(|| ([d[0] / l, d[1] / l], l))
    };
    let (u1, l1) = unit(a)?;
    let (u2, l2) = unit(b)?;
    let cos = (u1[0] * u2[0] + u1[1] * u2[1]).clamp(-1.0, 1.0);
    let theta = cos.acos();
    // Nearly straight (nothing to round) or folded back (degenerate).
    if !(1e-3..=std::f32::consts::PI - 1e-3).contains(&theta) {
        return None;
    }
    let half_tan = (0.5 * theta).tan();
    let t = (r / half_tan).min(0.45 * l1.min(l2));
    let r = t * half_tan;
    let bis = [u1[0] + u2[0], u1[1] + u2[1]];
    let bl = (bis[0] * bis[0] + bis[1] * bis[1]).sqrt();
    let dc = r / (0.5 * theta).sin();
    let c = [v[0] + bis[0] / bl * dc, v[1] + bis[1] / bl * dc];
    let t1 = [v[0] + u1[0] * t, v[1] + u1[1] * t];
    let t2 = [v[0] + u2[0] * t, v[1] + u2[1] * t];
    let ang = |p: [f32; 2]| (p[1] - c[1]).atan2(p[0] - c[0]);
    let a1 = ang(t1);
    let mut sweep = ang(t2) - a1;
    // The arc bulges towards the vertex: the short way round (its sweep is pi - theta).
    if sweep > std::f32::consts::PI {
        sweep -= std::f32::consts::TAU;
    } else if sweep < -std::f32::consts::PI {
        sweep += std::f32::consts::TAU;
    }
    let mut out = Vec::with_capacity(segments + 1);
    out.push(t1);
    for k in 1..segments {
        let phi = a1 + sweep * k as f32 / segments as f32;
        out.push([c[0] + r * phi.cos(), c[1] + r * phi.sin()]);
    }
    out.push(t2);
    Some(out)
}

/// Polynomial smooth maximum with blend width `k`: `max(a, b)` when `|a - b| >= k`, at most
/// `k / 4` above it otherwise. Its gradient is a convex combination of the inputs' (norm <= 1).
pub(crate) fn smooth_max(a: f32, b: f32, k: f32) -> f32 {
    if k <= 0.0 {
        return a.max(b);
    }
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.max(b) + 0.25 * k * h * h
}

/// Exact SDF of a cylinder with its axis along y through (`cx`, `cz`), radius `radius`,
/// spanning `cy +- half_y`, its two rims rounded by `edge` (<= both).
pub(crate) fn cylinder_y(p: [f32; 3], c: [f32; 3], radius: f32, half_y: f32, edge: f32) -> f32 {
    let rad = (p[0] - c[0]).hypot(p[2] - c[2]) - (radius - edge);
    let ax = (p[1] - c[1]).abs() - (half_y - edge);
    rad.max(ax).min(0.0) + rad.max(0.0).hypot(ax.max(0.0)) - edge
}

/// Exact SDF of the axis-aligned box `lo..hi` (sharp edges).
pub(crate) fn aabb(p: [f32; 3], lo: [f32; 3], hi: [f32; 3]) -> f32 {
    let mut outside = 0.0f32;
    let mut inside = f32::NEG_INFINITY;
    for k in 0..3 {
        let c = 0.5 * (lo[k] + hi[k]);
        let d = (p[k] - c).abs() - 0.5 * (hi[k] - lo[k]);
        outside += d.max(0.0) * d.max(0.0);
        inside = inside.max(d);
    }
    outside.sqrt() + inside.min(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<([f32; 2], f32)> {
        vec![
            ([0.0, 0.0], 0.0),
            ([2.0, 0.0], 0.0),
            ([2.0, 2.0], 0.0),
            ([0.0, 2.0], 0.0),
        ]
    }

    /// An L shape, 2 m by 2 m with the 1 m square notch at (1..2, 1..2), its concave corner
    /// rounded by `notch_radius`.
    fn l_shape(notch_radius: f32) -> Vec<([f32; 2], f32)> {
        vec![
            ([0.0, 0.0], 0.0),
            ([2.0, 0.0], 0.0),
            ([2.0, 1.0], 0.0),
            ([1.0, 1.0], notch_radius),
            ([1.0, 2.0], 0.0),
            ([0.0, 2.0], 0.0),
        ]
    }

    #[test]
    fn polygon_distances_and_signs() {
        let sq = Polygon::filleted(&square(), 4);
        assert_eq!(sq.pts.len(), 4);
        assert!((sq.sdf([1.0, 1.0]) + 1.0).abs() < 1e-6);
        assert!((sq.sdf([3.0, 1.0]) - 1.0).abs() < 1e-6);
        assert!((sq.sdf([3.0, 3.0]) - 2f32.sqrt()).abs() < 1e-6);
        // An L shape (non-convex): the notch is outside.
        let l = Polygon::filleted(&l_shape(0.0), 3);
        assert!((l.sdf([1.5, 1.5]) - 0.5).abs() < 1e-6);
        assert!((l.sdf([0.5, 1.5]) + 0.5).abs() < 1e-6);
    }

    #[test]
    fn fillets_round_corners_inside_the_corner() {
        let mut c = square();
        c[2].1 = 0.5; // round the (2, 2) corner
        let sq = Polygon::filleted(&c, 8);
        assert_eq!(sq.pts.len(), 3 + 9);
        // The arc is centred at (1.5, 1.5) with radius 0.5: every arc point lies on it.
        for p in &sq.pts[2..11] {
            assert!(((p[0] - 1.5).hypot(p[1] - 1.5) - 0.5).abs() < 1e-5, "{p:?}");
        }
        // The corner is cut: (2, 2) is now outside by sqrt(2) * 0.5 - 0.5.
        let d = sq.sdf([2.0, 2.0]);
        assert!((d - (0.5 * 2f32.sqrt() - 0.5)).abs() < 2e-3, "{d}");
        // The straight faces still reach x = 2 and y = 2.
        assert_eq!(sq.hi, [2.0, 2.0]);
        // A radius too large for the edges shrinks to 45 % of them.
        c[2].1 = 10.0;
        let big = Polygon::filleted(&c, 8);
        assert!((big.pts[2][1] - 1.1).abs() < 1e-5, "{:?}", big.pts[2]);
        // A concave corner is filleted too (the arc lies in the notch).
        let l = Polygon::filleted(&l_shape(0.3), 6);
        assert!(l.sdf([1.05, 1.05]) < 0.0);
    }

    #[test]
    fn solids() {
        let d = cylinder_y([0.0, 0.0, 2.0], [0.0, 0.0, 0.0], 0.5, 0.2, 0.05);
        assert!((d - 1.5).abs() < 1e-6);
        let d = cylinder_y([0.0, 1.2, 0.0], [0.0, 0.0, 0.0], 0.5, 0.2, 0.05);
        assert!((d - 1.0).abs() < 1e-6);
        assert!((aabb([0.0; 3], [-1.0; 3], [1.0, 2.0, 3.0]) + 1.0).abs() < 1e-6);
        assert!((aabb([2.0, 3.0, 0.0], [-1.0; 3], [1.0; 3]) - 5f32.sqrt()).abs() < 1e-6);
        assert_eq!(smooth_max(0.0, -1.0, 0.1), 0.0);
        assert!((smooth_max(0.2, 0.2, 0.1) - 0.225).abs() < 1e-6);
    }
}
