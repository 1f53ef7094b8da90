//! Exact signed-distance primitives the vehicle is built from (metres, any frame).
//!
//! Each function is the exact Euclidean SDF of its shape (Inigo Quilez's well-known forms);
//! [`smooth_min`] and the hard `min`/`max` combinators used by the vehicle turn them into a
//! close bound (see the vehicle module's notes).

/// Exact SDF of an axis-aligned box with centre `c`, half-sizes `half` and edges rounded by `r`
/// (`r <= min(half)`); the outer extent is exactly `c +- half`.
pub(crate) fn rounded_box(p: [f32; 3], c: [f32; 3], half: [f32; 3], r: f32) -> f32 {
    let q = [
        (p[0] - c[0]).abs() - (half[0] - r),
        (p[1] - c[1]).abs() - (half[1] - r),
        (p[2] - c[2]).abs() - (half[2] - r),
    ];
    let outside = (q[0].max(0.0).powi(2) + q[1].max(0.0).powi(2) + q[2].max(0.0).powi(2)).sqrt();
    outside + q[0].max(q[1]).max(q[2]).min(0.0) - r
}

/// Exact SDF of a cylinder whose axis is parallel to +y through (`cx`, `cz`), radius `radius`,
/// spanning `y` in `cy +- half_y`, with its two rim edges rounded by `r_edge`.
pub(crate) fn rounded_cylinder_y(
    p: [f32; 3],
    c: [f32; 3],
    radius: f32,
    half_y: f32,
    r_edge: f32,
) -> f32 {
    let radial = ((p[0] - c[0]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
    let d = [
        radial - (radius - r_edge),
        (p[1] - c[1]).abs() - (half_y - r_edge),
    ];
    d[0].max(d[1]).min(0.0) + (d[0].max(0.0).powi(2) + d[1].max(0.0).powi(2)).sqrt() - r_edge
}

/// Squared distance from `p` to the segment `a`-`b` (a point when `a == b`).
pub(crate) fn segment_dist2(a: [f32; 2], b: [f32; 2], p: [f32; 2]) -> f32 {
    let e = [b[0] - a[0], b[1] - a[1]];
    let w = [p[0] - a[0], p[1] - a[1]];
    let ee = e[0] * e[0] + e[1] * e[1];
    let t = if ee > 0.0 {
        ((w[0] * e[0] + w[1] * e[1]) / ee).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (w[0] - t * e[0], w[1] - t * e[1]);
    dx * dx + dy * dy
}

/// Exact signed distance from `p` to a simple polygon `v` (any orientation, convex or not):
/// nearest edge distance, sign from the even-odd crossing rule.
pub(crate) fn polygon(v: &[[f32; 2]], p: [f32; 2]) -> f32 {
    let Some(first) = v.first() else {
        return f32::INFINITY;
    };
    let mut d = (p[0] - first[0]).powi(2) + (p[1] - first[1]).powi(2);
    let mut inside = false;
    let n = v.len();
    for i in 0..n {
        let a = v[i];
        let b = v[(i + n - 1) % n];
        let (e, w) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
        d = d.min(segment_dist2(a, b, p));
        let c0 = p[1] >= a[1];
        let c1 = p[1] < b[1];
        let c2 = e[0] * w[1] > e[1] * w[0];
        if (c0 && c1 && c2) || (!c0 && !c1 && !c2) {
            inside = !inside;
        }
    }
    if inside {
        -d.sqrt()
    } else {
        d.sqrt()
    }
}

/// Exact SDF of a 2D shape (signed distance `d2` in the x-z plane) extruded along y over
/// `|y| <= half_y`.
pub(crate) fn extrude(d2: f32, y: f32, half_y: f32) -> f32 {
    let w = [d2, y.abs() - half_y];
    w[0].max(w[1]).min(0.0) + (w[0].max(0.0).powi(2) + w[1].max(0.0).powi(2)).sqrt()
}

/// Polynomial smooth minimum with blend width `k` (m): equals `min(a, b)` when `|a - b| >= k`
/// and lies at most `k / 4` below it. Its gradient is a convex combination of the two inputs'
/// gradients, so it never exceeds 1 in norm.
pub(crate) fn smooth_min(a: f32, b: f32, k: f32) -> f32 {
    if k <= 0.0 {
        return a.min(b);
    }
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

/// Insets a convex counter-clockwise polygon by `r` (each edge moved inward by `r`, new
/// vertices at the intersections of consecutive moved edges). `None` when an edge is
/// degenerate or the inset flips an edge (the polygon is too small for `r`).
pub(crate) fn inset_convex(v: &[[f32; 2]], r: f32) -> Option<Vec<[f32; 2]>> {
    let n = v.len();
    if n < 3 {
        return None;
    }
    // Inward unit normal and offset of each moved edge: n . p = c.
    let mut lines = Vec::with_capacity(n);
    for i in 0..n {
        let a = v[i];
        let b = v[(i + 1) % n];
        let e = [b[0] - a[0], b[1] - a[1]];
        let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
        if len <= 2.0 * r {
            return None;
        }
        let nrm = [-e[1] / len, e[0] / len];
        lines.push((nrm, nrm[0] * a[0] + nrm[1] * a[1] + r));
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let (n0, c0) = lines[(i + n - 1) % n];
        let (n1, c1) = lines[i];
        let det = n0[0] * n1[1] - n0[1] * n1[0];
        if det.abs() < 1e-6 {
            return None;
        }
        out.push([
            (c0 * n1[1] - c1 * n0[1]) / det,
            (n0[0] * c1 - n1[0] * c0) / det,
        ]);
    }
    // Every inset edge must keep its direction (otherwise the polygon collapsed).
    for i in 0..n {
        let a = v[i];
        let b = v[(i + 1) % n];
        let a2 = out[i];
        let b2 = out[(i + 1) % n];
        let dot = (b[0] - a[0]) * (b2[0] - a2[0]) + (b[1] - a[1]) * (b2[1] - a2[1]);
        if dot <= 0.0 {
            return None;
        }
    }
    Some(out)
}

/// Finite-difference step of [`central_gradient`] (m).
const H: f32 = 5e-4;

/// Gradient of `sdf` at `p` by central differences (step 0.5 mm).
pub(crate) fn central_gradient(sdf: impl Fn([f32; 3]) -> f32, p: [f32; 3]) -> [f32; 3] {
    let mut g = [0.0f32; 3];
    for (k, gk) in g.iter_mut().enumerate() {
        let (mut a, mut b) = (p, p);
        a[k] += H;
        b[k] -= H;
        *gk = (sdf(a) - sdf(b)) / (2.0 * H);
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_distances() {
        let c = [1.0, 0.0, 0.0];
        let h = [1.0, 0.5, 0.25];
        assert!((rounded_box([3.0, 0.0, 0.0], c, h, 0.1) - 1.0).abs() < 1e-6);
        assert!((rounded_box([1.0, 0.0, 0.0], c, h, 0.1) + 0.25).abs() < 1e-6);
        // Diagonal off a rounded corner: distance to the corner sphere.
        let corner = [2.0 - 0.1, 0.5 - 0.1, 0.25 - 0.1];
        let p = [corner[0] + 1.0, corner[1] + 1.0, corner[2] + 1.0];
        assert!((rounded_box(p, c, h, 0.1) - (3f32.sqrt() - 0.1)).abs() < 1e-5);
    }

    #[test]
    fn polygon_sign_and_distance() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!((polygon(&sq, [0.5, 0.5]) + 0.5).abs() < 1e-6);
        assert!((polygon(&sq, [2.0, 0.5]) - 1.0).abs() < 1e-6);
        assert!((polygon(&sq, [2.0, 2.0]) - 2f32.sqrt()).abs() < 1e-6);
        // Reversed orientation gives the same answer.
        let rev: Vec<_> = sq.iter().rev().copied().collect();
        assert!((polygon(&rev, [0.25, 0.5]) + 0.25).abs() < 1e-6);
    }

    #[test]
    fn inset_square() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let ins = inset_convex(&sq, 0.1).unwrap();
        assert!((ins[0][0] - 0.1).abs() < 1e-6 && (ins[0][1] - 0.1).abs() < 1e-6);
        assert!((ins[2][0] - 0.9).abs() < 1e-6 && (ins[2][1] - 0.9).abs() < 1e-6);
        assert!(inset_convex(&sq, 0.6).is_none());
    }

    #[test]
    fn cylinder_and_smooth_min() {
        let d = rounded_cylinder_y([0.0, 0.0, 2.0], [0.0, 0.0, 0.0], 0.5, 0.2, 0.05);
        assert!((d - 1.5).abs() < 1e-6);
        let d = rounded_cylinder_y([0.0, 1.2, 0.0], [0.0, 0.0, 0.0], 0.5, 0.2, 0.05);
        assert!((d - 1.0).abs() < 1e-6);
        assert_eq!(smooth_min(0.0, 1.0, 0.1), 0.0);
        assert!(smooth_min(0.3, 0.3, 0.1) < 0.3);
        assert!((smooth_min(0.3, 0.3, 0.1) - (0.3 - 0.025)).abs() < 1e-6);
        assert!((extrude(-0.2, 0.0, 1.0) + 0.2).abs() < 1e-6);
        assert!((extrude(0.0, 2.0, 1.0) - 1.0).abs() < 1e-6);
    }
}
