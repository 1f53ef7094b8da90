//! 3D IoU of two yaw-rotated boxes: exact BEV rectangle intersection times vertical overlap.

use crate::geometry::BoundingBox;

/// Largest vertex count of the intersection of two convex quadrilaterals is 8; clipping a
/// polygon by one half-plane adds at most one vertex, so 16 leaves room for rounding.
const MAX_VERTS: usize = 16;

/// A convex polygon in a fixed array (no allocation).
#[derive(Clone, Copy)]
struct Polygon {
    pts: [[f64; 2]; MAX_VERTS],
    n: usize,
}

impl Polygon {
    const fn empty() -> Self {
        Self {
            pts: [[0.0; 2]; MAX_VERTS],
            n: 0,
        }
    }

    fn push(&mut self, p: [f64; 2]) {
        // A full buffer cannot happen for convex inputs; dropping the vertex keeps it panic-free.
        if let Some(slot) = self.pts.get_mut(self.n) {
            *slot = p;
            self.n += 1;
        }
    }

    fn verts(&self) -> &[[f64; 2]] {
        self.pts.get(..self.n).unwrap_or(&[])
    }

    /// Shoelace area (positive for counter-clockwise order).
    fn area(&self) -> f64 {
        let v = self.verts();
        let mut s = 0.0;
        let mut prev = match v.last() {
            Some(p) => *p,
            None => return 0.0,
        };
        for p in v {
            s += prev[0] * p[1] - p[0] * prev[1];
            prev = *p;
        }
        0.5 * s
    }
}

/// The box's BEV rectangle, counter-clockwise, relative to `origin` (keeps the numbers small).
fn rectangle(b: &BoundingBox, origin: [f64; 2]) -> Polygon {
    let yaw = f64::from(b.pose.yaw);
    let (s, c) = (libm::sin(yaw), libm::cos(yaw));
    let (hl, hw) = (0.5 * f64::from(b.l), 0.5 * f64::from(b.w));
    let cx = f64::from(b.pose.x) - origin[0];
    let cy = f64::from(b.pose.y) - origin[1];
    let mut p = Polygon::empty();
    for (u, v) in [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)] {
        p.push([cx + c * u - s * v, cy + s * u + c * v]);
    }
    p
}

/// Signed side of `p` against the directed edge `a -> b` (positive: left, inside for CCW).
fn side(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Sutherland-Hodgman: `subject` clipped by every edge of the convex CCW polygon `clip`.
fn clip_polygon(subject: &Polygon, clip: &Polygon) -> Polygon {
    let mut out = *subject;
    let cv = clip.verts();
    let mut a = match cv.last() {
        Some(p) => *p,
        None => return Polygon::empty(),
    };
    for &b in cv {
        let input = out;
        out = Polygon::empty();
        let iv = input.verts();
        let mut prev = match iv.last() {
            Some(p) => *p,
            None => return out,
        };
        let mut sp = side(a, b, prev);
        for &cur in iv {
            let sc = side(a, b, cur);
            if sc >= 0.0 {
                if sp < 0.0 {
                    out.push(intersect(prev, cur, sp, sc));
                }
                out.push(cur);
            } else if sp >= 0.0 {
                out.push(intersect(prev, cur, sp, sc));
            }
            prev = cur;
            sp = sc;
        }
        a = b;
    }
    out
}

/// Point where the segment `p -> q` crosses the clip line, from the two signed sides.
fn intersect(p: [f64; 2], q: [f64; 2], sp: f64, sq: f64) -> [f64; 2] {
    let t = sp / (sp - sq);
    [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]
}

/// Area (m^2) of the intersection of the two boxes' bird's-eye-view rectangles.
pub fn bev_intersection_area(a: &BoundingBox, b: &BoundingBox) -> f64 {
    let origin = [f64::from(a.pose.x), f64::from(a.pose.y)];
    let ra = rectangle(a, origin);
    let rb = rectangle(b, origin);
    let area = clip_polygon(&ra, &rb).area();
    if area > 0.0 {
        area
    } else {
        0.0
    }
}

/// 3D IoU of two yaw-rotated boxes (`docs/metrics.md`): BEV polygon intersection times the
/// vertical overlap of `[c_z - h/2, c_z + h/2]`, over `V_a + V_b - V_inter`.
///
/// Computed in `f64` internally. Returns 0 for disjoint boxes, degenerate (zero-volume) pairs,
/// and non-finite input.
pub fn iou_3d(a: &BoundingBox, b: &BoundingBox) -> f32 {
    let (ha, hb) = (f64::from(a.h), f64::from(b.h));
    let (za, zb) = (f64::from(a.pose.z), f64::from(b.pose.z));
    let top = (za + 0.5 * ha).min(zb + 0.5 * hb);
    let bottom = (za - 0.5 * ha).max(zb - 0.5 * hb);
    let dz = top - bottom;
    // NaN input gives a NaN overlap: treated as disjoint.
    if dz.is_nan() || dz <= 0.0 {
        return 0.0;
    }
    let inter = bev_intersection_area(a, b) * dz;
    let va = f64::from(a.l) * f64::from(a.w) * ha;
    let vb = f64::from(b.l) * f64::from(b.w) * hb;
    let union = va + vb - inter;
    let iou = inter / union;
    if union > 0.0 && iou.is_finite() {
        iou.clamp(0.0, 1.0) as f32
    } else {
        0.0
    }
}

/// Euclidean distance (m) between the two box centres in 3D.
pub fn center_distance(a: &BoundingBox, b: &BoundingBox) -> f32 {
    let dx = f64::from(a.pose.x) - f64::from(b.pose.x);
    let dy = f64::from(a.pose.y) - f64::from(b.pose.y);
    let dz = f64::from(a.pose.z) - f64::from(b.pose.z);
    libm::sqrt(dx * dx + dy * dy + dz * dz) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;

    fn gt() -> BoundingBox {
        BoundingBox::new(Pose::new(10.0, 2.0, -0.8, 0.3), 4.2, 1.8, 1.5)
    }

    fn close(a: f32, b: f64) {
        assert!((f64::from(a) - b).abs() < 1e-5, "{a} vs {b}");
    }

    #[test]
    fn reference_values() {
        let g = gt();
        let mut p = g;
        p.pose.x += 0.5;
        close(iou_3d(&g, &p), 0.685654);
        let mut p = g;
        p.pose.yaw += 10.0f32.to_radians();
        close(iou_3d(&g, &p), 0.806269);
        let mut p = g;
        p.pose.z += 0.3;
        close(iou_3d(&g, &p), 0.666667);
        let mut p = g;
        p.h = 1.2;
        p.pose.z += 0.3;
        close(iou_3d(&g, &p), 0.636364);
        let mut p = g;
        p.pose.x = 20.0;
        assert_eq!(iou_3d(&g, &p), 0.0);
    }

    #[test]
    fn identity_symmetry_and_containment() {
        let g = gt();
        close(iou_3d(&g, &g), 1.0);
        let mut p = g;
        p.pose.x += 0.7;
        p.pose.yaw -= 0.4;
        p.l = 3.9;
        assert_eq!(iou_3d(&g, &p), iou_3d(&p, &g));
        // A box rotated by pi is the same box.
        let mut r = g;
        r.pose.yaw += core::f32::consts::PI;
        close(iou_3d(&g, &r), 1.0);
        // A box inside another: IoU is the volume ratio.
        let mut small = g;
        small.l = 2.1;
        small.w = 0.9;
        small.h = 0.75;
        close(iou_3d(&g, &small), 0.125);
        // BEV intersection of a rectangle with its 90-degree rotation about the centre: w^2.
        let mut q = g;
        q.pose.yaw += core::f32::consts::FRAC_PI_2;
        assert!((bev_intersection_area(&g, &q) - 1.8f64 * 1.8).abs() < 1e-4);
    }

    #[test]
    fn degenerate_input_is_zero() {
        let g = gt();
        let mut z = g;
        z.h = 0.0;
        assert_eq!(iou_3d(&g, &z), 0.0);
        let mut n = g;
        n.pose.x = f32::NAN;
        assert_eq!(iou_3d(&g, &n), 0.0);
        let mut above = g;
        above.pose.z += 1.5;
        assert_eq!(iou_3d(&g, &above), 0.0);
    }

    #[test]
    fn distance() {
        let g = gt();
        let mut p = g;
        p.pose.x += 3.0;
        p.pose.y -= 4.0;
        assert!((center_distance(&g, &p) - 5.0).abs() < 1e-5);
    }
}
