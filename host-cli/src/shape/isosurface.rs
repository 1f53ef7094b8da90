//! The zero level set of an SDF on a regular grid, as a closed, consistently oriented mesh.
//!
//! Each grid cube is split into six tetrahedra around its main diagonal (the Kuhn /
//! Freudenthal split, the same in every cube, so neighbouring cubes share their face
//! diagonals) and the surface is extracted per tetrahedron: one triangle or one quad. This is
//! marching cubes in its tetrahedral form: it needs no 256-case table, has no ambiguous faces,
//! and so gives a watertight manifold wherever the level set is closed inside the grid.

use super::{Mesh, ShapeError};
use rayon::prelude::*;
use std::collections::HashMap;

/// Largest accepted resolution (cells per axis): 513^3 samples is already 540 MB.
pub const MAX_RESOLUTION: usize = 512;

/// Refuses a grid resolution of 0 or above [`MAX_RESOLUTION`]. Callers that allocate the
/// grid themselves call this first: `(resolution + 1)^3` samples of a huge resolution would
/// abort on allocation, or overflow to a zero-sized grid.
pub fn check_resolution(resolution: usize) -> Result<(), ShapeError> {
    if resolution == 0 || resolution > MAX_RESOLUTION {
        return Err(ShapeError::BadParameter(
            "marching-cubes resolution (1 to 512)",
            resolution as f64,
        ));
    }
    Ok(())
}

/// The six tetrahedra of a cube as corner codes (bit 0: +x, bit 1: +y, bit 2: +z), each a
/// monotone path from corner 0 to corner 7.
const TETS: [[u8; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

fn offset(code: u8) -> [i64; 3] {
    [
        i64::from(code & 1),
        i64::from((code >> 1) & 1),
        i64::from((code >> 2) & 1),
    ]
}

/// `det(b - a, c - a, d - a)` on integer corner offsets (exact).
fn det(a: [i64; 3], b: [i64; 3], c: [i64; 3], d: [i64; 3]) -> i64 {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
    u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
        + u[2] * (v[0] * w[1] - v[1] * w[0])
}

/// Marching cubes (tetrahedral form) of `f` over the box `[lo, hi]` with `resolution` cells
/// per axis. Inside is `f < 0`; triangles wind counter-clockwise seen from outside (normals
/// point towards increasing `f`). A NaN sample counts as outside.
///
/// The grid is evaluated in parallel (one z-slice per task); the extraction is serial, so the
/// mesh is the same on every run. Errors on a resolution of 0 or above [`MAX_RESOLUTION`], or a
/// box that is empty or not finite.
pub fn marching_cubes<F>(
    f: F,
    lo: [f32; 3],
    hi: [f32; 3],
    resolution: usize,
) -> Result<Mesh, ShapeError>
where
    F: Fn([f32; 3]) -> f32 + Sync,
{
    check_resolution(resolution)?;
    for k in 0..3 {
        if !(lo[k].is_finite() && hi[k].is_finite() && hi[k] > lo[k]) {
            return Err(ShapeError::BadParameter(
                "marching-cubes box extent",
                f64::from(hi[k] - lo[k]),
            ));
        }
    }
    let values = sample_grid(lo, hi, resolution, |pts, out| {
        out.iter_mut().zip(pts).for_each(|(v, &p)| *v = f(p));
    });
    marching_cubes_grid(&values, lo, hi, resolution)
}

/// A field sampled on the grid [`marching_cubes_grid`] reads: `resolution + 1` points a side
/// from `lo` to `hi`. `fill(points, values)` gets one z-slice's points in the grid's order
/// (x fastest) and writes their values; the slices run in parallel, each value depending on
/// its point only, so the grid is the same on every run. The caller checks `resolution`.
pub fn sample_grid<F>(lo: [f32; 3], hi: [f32; 3], resolution: usize, fill: F) -> Vec<f32>
where
    F: Fn(&[[f32; 3]], &mut [f32]) + Sync,
{
    let n = resolution;
    let s = n + 1;
    let coord = |k: usize, i: usize| lo[k] + (hi[k] - lo[k]) * (i as f32 / n as f32);
    let mut values = vec![0.0f32; s * s * s];
    values
        .par_chunks_mut(s * s)
        .enumerate()
        .for_each(|(kz, slice)| {
            let z = coord(2, kz);
            let pts: Vec<[f32; 3]> = (0..s * s)
                .map(|g| [coord(0, g % s), coord(1, g / s), z])
                .collect();
            fill(&pts, slice);
        });
    values
}

/// [`marching_cubes`] over values already sampled on the grid: `values[(k * s + j) * s + i]`
/// is the field at `lo + (hi - lo) * (i, j, k) / resolution`, `s = resolution + 1`. Lets a
/// caller evaluate the field in batches (the decoder is far faster on blocks of points).
pub fn marching_cubes_grid(
    values: &[f32],
    lo: [f32; 3],
    hi: [f32; 3],
    resolution: usize,
) -> Result<Mesh, ShapeError> {
    check_resolution(resolution)?;
    let n = resolution;
    let s = n + 1;
    if values.len() != s * s * s {
        return Err(ShapeError::BadParameter(
            "marching-cubes grid size",
            values.len() as f64,
        ));
    }
    let coord = |k: usize, i: usize| lo[k] + (hi[k] - lo[k]) * (i as f32 / n as f32);
    let index = |i: usize, j: usize, k: usize| (k * s + j) * s + i;
    let inside = |v: f32| v < 0.0;
    let mut mesh = Mesh::default();
    let mut cache: HashMap<(usize, usize), u32> = HashMap::new();
    // The surface vertex on the grid edge (a, b), interpolated from the lower index so that it
    // is the same point whichever tetrahedron meets the edge first.
    let mut edge_vertex = |a: usize, b: usize, mesh: &mut Mesh| -> u32 {
        let (a, b) = if a < b { (a, b) } else { (b, a) };
        *cache.entry((a, b)).or_insert_with(|| {
            let pos = |g: usize| {
                let (i, j, k) = (g % s, (g / s) % s, g / (s * s));
                [coord(0, i), coord(1, j), coord(2, k)]
            };
            let (pa, pb) = (pos(a), pos(b));
            let (va, vb) = (values[a], values[b]);
            let t = va / (va - vb);
            let t = if t.is_finite() {
                t.clamp(0.0, 1.0)
            } else {
                0.5
            };
            mesh.vertices.push([
                pa[0] + t * (pb[0] - pa[0]),
                pa[1] + t * (pb[1] - pa[1]),
                pa[2] + t * (pb[2] - pa[2]),
            ]);
            (mesh.vertices.len() - 1) as u32
        })
    };

    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let mut g = [0usize; 8];
                let mut any_in = false;
                let mut any_out = false;
                for (code, slot) in g.iter_mut().enumerate() {
                    let o = offset(code as u8);
                    *slot = index(i + o[0] as usize, j + o[1] as usize, k + o[2] as usize);
                    if inside(values[*slot]) {
                        any_in = true;
                    } else {
                        any_out = true;
                    }
                }
                if !(any_in && any_out) {
                    continue;
                }
                for tet in &TETS {
                    let ins: Vec<u8> = tet
                        .iter()
                        .copied()
                        .filter(|c| inside(values[g[*c as usize]]))
                        .collect();
                    let outs: Vec<u8> = tet
                        .iter()
                        .copied()
                        .filter(|c| !inside(values[g[*c as usize]]))
                        .collect();
                    let gi = |c: u8| g[c as usize];
                    match (ins.as_slice(), outs.as_slice()) {
                        ([l], [a, b, c]) | ([a, b, c], [l]) => {
                            let l_inside = ins.len() == 1;
                            let d = det(offset(*l), offset(*a), offset(*b), offset(*c));
                            // Normal . (vertex - lone corner) has the sign of `d`: it must
                            // point away from an inside corner and towards an outside one.
                            let (b, c) = if (d > 0) == l_inside {
                                (*b, *c)
                            } else {
                                (*c, *b)
                            };
                            let t = [
                                edge_vertex(gi(*l), gi(*a), &mut mesh),
                                edge_vertex(gi(*l), gi(b), &mut mesh),
                                edge_vertex(gi(*l), gi(c), &mut mesh),
                            ];
                            mesh.triangles.push(t);
                        }
                        ([a, b], [c, d]) => {
                            let ac = edge_vertex(gi(*a), gi(*c), &mut mesh);
                            let ad = edge_vertex(gi(*a), gi(*d), &mut mesh);
                            let bd = edge_vertex(gi(*b), gi(*d), &mut mesh);
                            let bc = edge_vertex(gi(*b), gi(*c), &mut mesh);
                            // The quad ac-ad-bd-bc faces away from `a` iff this is positive.
                            if det(offset(*a), offset(*c), offset(*d), offset(*b)) > 0 {
                                mesh.triangles.push([ac, ad, bd]);
                                mesh.triangles.push([ac, bd, bc]);
                            } else {
                                mesh.triangles.push([ac, bd, ad]);
                                mesh.triangles.push([ac, bc, bd]);
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(r: f32) -> impl Fn([f32; 3]) -> f32 + Sync {
        move |p: [f32; 3]| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r
    }

    fn centroid_dot_normal(m: &Mesh) -> f64 {
        // Sum of (centroid . normal) over faces = 3 x enclosed volume for outward winding.
        let mut s = 0.0;
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.vertices[i as usize].map(f64::from));
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            s += (a[0] * n[0] + a[1] * n[1] + a[2] * n[2]) / 6.0;
        }
        s
    }

    #[test]
    fn sphere_is_closed_with_the_right_area() {
        let r = 0.3;
        let m = marching_cubes(sphere(r), [-0.5; 3], [0.5; 3], 40).unwrap();
        assert!(m.triangles.len() > 1000);
        assert_eq!(m.euler_characteristic(), 2);
        assert!(m.is_watertight());
        let area = m.area();
        let expect = 4.0 * std::f64::consts::PI * f64::from(r * r);
        assert!(
            (area / expect - 1.0).abs() < 0.02,
            "area {area} vs {expect}"
        );
        // Outward winding: the signed volume is positive and close to the ball's.
        let vol = centroid_dot_normal(&m);
        let expect_v = 4.0 / 3.0 * std::f64::consts::PI * f64::from(r * r * r);
        assert!(
            (vol / expect_v - 1.0).abs() < 0.03,
            "volume {vol} vs {expect_v}"
        );
        // Every vertex lies close to the sphere.
        for v in &m.vertices {
            assert!(sphere(r)(*v).abs() < 0.005);
        }
    }

    #[test]
    fn torus_has_genus_one() {
        let torus = |p: [f32; 3]| {
            let q = (p[0] * p[0] + p[1] * p[1]).sqrt() - 0.3;
            (q * q + p[2] * p[2]).sqrt() - 0.1
        };
        let m = marching_cubes(torus, [-0.5; 3], [0.5; 3], 48).unwrap();
        assert_eq!(m.euler_characteristic(), 0);
        assert!(m.is_watertight());
    }

    #[test]
    fn deterministic_and_grid_aligned_zeros() {
        // A box whose faces lie exactly on grid planes: samples that are exactly 0.
        let cube = |p: [f32; 3]| p[0].abs().max(p[1].abs()).max(p[2].abs()) - 0.25;
        let a = marching_cubes(cube, [-0.5; 3], [0.5; 3], 8).unwrap();
        let b = marching_cubes(cube, [-0.5; 3], [0.5; 3], 8).unwrap();
        assert_eq!(a.vertices, b.vertices);
        assert_eq!(a.triangles, b.triangles);
        assert_eq!(a.euler_characteristic(), 2);
        assert!(a.is_watertight());
        // Nothing to extract when the level set misses the grid.
        let none = marching_cubes(sphere(2.0), [-0.5; 3], [0.5; 3], 4).unwrap();
        assert!(none.triangles.is_empty());
    }

    #[test]
    fn bad_parameters() {
        assert!(marching_cubes(sphere(0.3), [-0.5; 3], [0.5; 3], 0).is_err());
        assert!(marching_cubes(sphere(0.3), [0.5; 3], [0.5; 3], 8).is_err());
        assert!(marching_cubes(sphere(0.3), [-0.5; 3], [f32::NAN; 3], 8).is_err());
    }
}
