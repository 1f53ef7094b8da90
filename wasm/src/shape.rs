//! The reconstructed shape as points on the decoder's zero level set, for drawing.
//!
//! A coarse grid over the box (model frame, 10 % margin) is evaluated; cells whose centre is
//! closer to the surface than their half-diagonal are split in eight, the children that still
//! straddle the surface are moved onto it by two Newton steps along the gradient
//! (`p - f g / |g|^2`) and kept where |f| is then below a tenth of a cell. The result is in the world frame under the tracker's pose. Cheap (a few
//! thousand decoder points) and deterministic; it never feeds back into tracking.

use sdftrack_core::model::{SdfDecoder, SdfGrad, BLOCK};
use sdftrack_core::track::ObjectState;

/// Margin around the box, as a factor of its half-extents.
const MARGIN: f32 = 1.1;
/// Half-diagonal of a unit cube, sqrt(3) / 2.
const HALF_DIAG: f32 = 0.866_025_4;
/// Largest grid size accepted along the longest side.
pub const MAX_RESOLUTION: u32 = 64;
/// At most this many coarse cells are refined, and at most this many points projected (an
/// even-stride subsample above it): a poor code whose zero set fills the box would otherwise
/// cost seconds per frame in the page.
pub const MAX_REFINED: usize = 1024;
/// At most this many surface points are returned.
pub const MAX_POINTS: usize = 4096;
/// Newton steps onto the surface.
const NEWTON_STEPS: usize = 2;
/// A point is on the surface when |f| is below this fraction of the coarse cell.
const SURFACE_TOL: f32 = 0.1;

/// Surface points with their outward unit normals, both in the world frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Surface {
    /// Points on the zero level set.
    pub points: Vec<[f32; 3]>,
    /// The SDF's normalised gradient at each point.
    pub normals: Vec<[f32; 3]>,
}

/// Surface points of the tracked object's shape under `model`: its code, in its box (size
/// l, w, h in metres, object-to-model scale) at its pose; `resolution` cells along the
/// longest side (clamped to 4..=[`MAX_RESOLUTION`]).
pub fn surface_points<D: SdfDecoder<L>, const L: usize>(
    model: &D,
    object: &ObjectState<L>,
    resolution: u32,
) -> Surface {
    let ObjectState {
        pose,
        code,
        size,
        scale,
    } = object;
    let (size, scale) = (*size, *scale);
    let res = resolution.clamp(4, MAX_RESOLUTION) as f32;
    let prepared = model.prepare(code);
    let half = size.map(|s| 0.5 * s * scale * MARGIN);
    let longest = half[0].max(half[1]).max(half[2]);
    if longest.is_nan() || longest <= 0.0 {
        return Surface::default();
    }
    let cell = 2.0 * longest / res;
    // Cells per axis, centred on the box.
    let counts = half.map(|h| ((2.0 * h / cell) as usize).max(1));
    let mut centres = Vec::with_capacity(counts[0] * counts[1] * counts[2]);
    for i in 0..counts[0] {
        for j in 0..counts[1] {
            for k in 0..counts[2] {
                let c = |n: usize, idx: usize| (idx as f32 + 0.5 - 0.5 * n as f32) * cell;
                centres.push([c(counts[0], i), c(counts[1], j), c(counts[2], k)]);
            }
        }
    }
    let near = even_subsample(
        near_surface(model, &prepared, &centres, HALF_DIAG * cell),
        MAX_REFINED,
    );
    let q = 0.25 * cell;
    let mut children = Vec::with_capacity(8 * near.len());
    for p in &near {
        for corner in 0..8u8 {
            let s = |bit: u8| if corner & bit != 0 { q } else { -q };
            children.push([p[0] + s(1), p[1] + s(2), p[2] + s(4)]);
        }
    }
    let straddling = even_subsample(
        near_surface(model, &prepared, &children, HALF_DIAG * 0.5 * cell),
        MAX_POINTS,
    );
    let mut scratch = D::new_scratch();
    let mut points = straddling;
    for _ in 0..NEWTON_STEPS {
        points = newton_step(model, &prepared, &points, &half, &mut scratch);
    }
    // Keep only points that really are on the surface: where the field is flat or its
    // gradient poor, the steps above scatter points through the volume.
    let tol = SURFACE_TOL * cell;
    let mut grads = [SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    }; BLOCK];
    let (sn, cs) = (libm::sinf(pose.yaw), libm::cosf(pose.yaw));
    let mut out = Surface::default();
    for chunk in points.chunks(BLOCK) {
        model.eval_grad(&prepared, chunk, &mut grads, None, &mut scratch);
        for (m, g) in chunk.iter().zip(grads.iter()) {
            let len = libm::sqrtf(g.dp[0] * g.dp[0] + g.dp[1] * g.dp[1] + g.dp[2] * g.dp[2]);
            if g.sdf.abs() <= tol && len > 1e-6 {
                out.points
                    .push(pose.to_world([m[0] / scale, m[1] / scale, m[2] / scale]));
                let n = [g.dp[0] / len, g.dp[1] / len, g.dp[2] / len];
                // The object-to-model scale is uniform: only the yaw turns the normal.
                out.normals
                    .push([cs * n[0] - sn * n[1], sn * n[0] + cs * n[1], n[2]]);
            }
        }
    }
    out
}

/// At most `cap` of `v`, evenly spread over it (all of it when it is short enough).
fn even_subsample(v: Vec<[f32; 3]>, cap: usize) -> Vec<[f32; 3]> {
    let n = v.len();
    if n <= cap {
        return v;
    }
    // Keep element j when floor(j * cap / n) steps, as the tracker's crop subsampling does.
    v.into_iter()
        .enumerate()
        .filter(|&(j, _)| (j * cap) / n != ((j + 1) * cap) / n)
        .map(|(_, p)| p)
        .collect()
}

/// One Newton step `p - f g / |g|^2` for each point (model frame); points with no usable
/// gradient, or that leave the grid, are dropped.
fn newton_step<D: SdfDecoder<L>, const L: usize>(
    model: &D,
    prepared: &D::Prepared,
    points: &[[f32; 3]],
    half: &[f32; 3],
    scratch: &mut D::Scratch,
) -> Vec<[f32; 3]> {
    let mut grads = [SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    }; BLOCK];
    let mut out = Vec::with_capacity(points.len());
    for chunk in points.chunks(BLOCK) {
        model.eval_grad(prepared, chunk, &mut grads, None, scratch);
        for (p, g) in chunk.iter().zip(grads.iter()) {
            let n2 = g.dp[0] * g.dp[0] + g.dp[1] * g.dp[1] + g.dp[2] * g.dp[2];
            if n2.is_nan() || n2 <= 1e-12 || !g.sdf.is_finite() {
                continue;
            }
            let t = g.sdf / n2;
            let m = [p[0] - t * g.dp[0], p[1] - t * g.dp[1], p[2] - t * g.dp[2]];
            // A step that leaves the grid is a bad gradient, not the surface.
            if m.iter().zip(half.iter()).all(|(v, h)| v.abs() <= *h) {
                out.push(m);
            }
        }
    }
    out
}

/// The points whose |SDF| is below `band`.
fn near_surface<D: SdfDecoder<L>, const L: usize>(
    model: &D,
    prepared: &D::Prepared,
    points: &[[f32; 3]],
    band: f32,
) -> Vec<[f32; 3]> {
    let mut values = [0.0f32; BLOCK];
    let mut out = Vec::new();
    for chunk in points.chunks(BLOCK) {
        model.eval(prepared, chunk, &mut values);
        out.extend(
            chunk
                .iter()
                .zip(values.iter())
                .filter(|(_, v)| v.abs() < band)
                .map(|(p, _)| *p),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::geometry::Pose;
    use sdftrack_core::model::{CodeBias, SdfGrad};

    #[test]
    fn subsample_is_even_and_capped() {
        let v: Vec<[f32; 3]> = (0..10).map(|i| [i as f32, 0.0, 0.0]).collect();
        let s = even_subsample(v.clone(), 5);
        assert_eq!(s.len(), 5);
        assert_eq!(
            s.iter().map(|p| p[0] as i32).collect::<Vec<_>>(),
            [1, 3, 5, 7, 9]
        );
        assert_eq!(even_subsample(v, 20).len(), 10);
    }

    /// A sphere of radius 0.3 (model units): f = |p| - 0.3.
    struct Sphere;

    impl SdfDecoder<1> for Sphere {
        type Prepared = ();
        type Scratch = ();
        fn new_scratch() {}
        fn prepare(&self, _z: &[f32; 1]) {}
        fn eval(&self, _c: &(), points: &[[f32; 3]], out: &mut [f32]) {
            for (p, o) in points.iter().zip(out.iter_mut()) {
                *o = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.3;
            }
        }
        fn eval_grad(
            &self,
            _c: &(),
            points: &[[f32; 3]],
            out: &mut [SdfGrad],
            _dz: Option<&mut [[f32; 1]]>,
            _s: &mut (),
        ) {
            for (p, o) in points.iter().zip(out.iter_mut()) {
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                o.sdf = r - 0.3;
                o.dp = [p[0] / r, p[1] / r, p[2] / r];
            }
        }
        fn mean_code(&self) -> [f32; 1] {
            [0.0]
        }
    }

    #[test]
    fn points_lie_on_the_sphere_in_the_world_frame() {
        let _ = CodeBias::<1>([0.0]);
        // A 1 m cube box: scale 0.88, so the sphere has radius 0.3 / 0.88 m.
        let pose = Pose::new(5.0, -2.0, 0.5, 0.7);
        let object = ObjectState {
            pose,
            code: [0.0],
            size: [1.0, 1.0, 1.0],
            scale: 0.88,
        };
        let s = surface_points(&Sphere, &object, 16);
        assert!(s.points.len() > 200, "{}", s.points.len());
        assert!(s.points.len() <= MAX_POINTS);
        assert_eq!(s.points.len(), s.normals.len());
        for (p, n) in s.points.iter().zip(&s.normals) {
            let o = pose.to_object(*p);
            let r = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
            assert!((r - 0.3 / 0.88).abs() < 1e-3, "{r}");
            // The normal points away from the centre.
            let d = [p[0] - pose.x, p[1] - pose.y, p[2] - pose.z];
            let cos = (d[0] * n[0] + d[1] * n[1] + d[2] * n[2]) / r;
            assert!(cos > 0.999, "{cos}");
        }
    }
}
