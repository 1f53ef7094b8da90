//! Sphere-traced, Lambert-shaded pictures of an SDF.

use super::image::{colors, Image, Rgb};
use super::PlotError;
use rayon::prelude::*;

/// Camera, bounds and colours of an SDF picture.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Point looked at.
    pub target: [f32; 3],
    /// Camera azimuth about +z from +x (rad): 0 looks at the object's front.
    pub azimuth: f32,
    /// Camera elevation above the xy plane (rad).
    pub elevation: f32,
    /// Camera distance from `target`.
    pub distance: f32,
    /// Vertical field of view (rad).
    pub fov_y: f32,
    /// Axis-aligned box the surface lies in: rays march only inside it.
    pub bounds: ([f32; 3], [f32; 3]),
    /// Surface colour (lit).
    pub color: Rgb,
    /// Background colour.
    pub background: Rgb,
}

impl View {
    /// The 3/4 view of a shape in `[-half, half]^3` about the origin: from the front-left,
    /// 30 degrees up, framing the whole box.
    pub fn three_quarter(half: f32) -> Self {
        Self {
            target: [0.0; 3],
            azimuth: 40f32.to_radians(),
            elevation: 30f32.to_radians(),
            distance: 4.2 * half,
            fov_y: 35f32.to_radians(),
            bounds: ([-half; 3], [half; 3]),
            color: [90, 140, 200],
            background: colors::WHITE,
        }
    }
}

type V3 = [f32; 3];

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, s: f32) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        scale(a, 1.0 / l)
    } else {
        a
    }
}

/// Entry and exit distances of the ray through the box (slab method), if it hits.
fn ray_box(o: V3, d: V3, lo: V3, hi: V3) -> Option<(f32, f32)> {
    let (mut t0, mut t1) = (0.0f32, f32::MAX);
    for k in 0..3 {
        let inv = 1.0 / d[k];
        let (a, b) = ((lo[k] - o[k]) * inv, (hi[k] - o[k]) * inv);
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        // NaN (ray parallel and on the slab plane) leaves the bounds as they are.
        if a > t0 {
            t0 = a;
        }
        if b < t1 {
            t1 = b;
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Renders `f` (negative inside) as a `width x height` picture: each pixel's ray is sphere
/// traced inside `view.bounds` (steps of 0.9 f, so mildly non-metric SDFs such as a decoder's
/// still converge), and a hit is shaded by its normal (central differences) under a key light
/// from above the camera's left plus ambient. Rows render in parallel; the picture is the same
/// on every run.
///
/// Errors on a bad size, a non-positive distance or field of view, or empty bounds.
pub fn render_sdf<F>(f: F, view: &View, width: u32, height: u32) -> Result<Image, PlotError>
where
    F: Fn([f32; 3]) -> f32 + Sync,
{
    let mut img = Image::new(width, height, view.background)?;
    if !(view.distance > 0.0 && view.distance.is_finite()) {
        return Err(PlotError::BadParameter(
            "view distance",
            f64::from(view.distance),
        ));
    }
    if !(view.fov_y > 0.0 && view.fov_y < 3.1) {
        return Err(PlotError::BadParameter(
            "field of view",
            f64::from(view.fov_y),
        ));
    }
    let (lo, hi) = view.bounds;
    if !(0..3).all(|k| hi[k] > lo[k]) {
        return Err(PlotError::BadParameter(
            "render bounds extent",
            f64::from(hi[0] - lo[0]),
        ));
    }
    let (ce, se) = (view.elevation.cos(), view.elevation.sin());
    let (ca, sa) = (view.azimuth.cos(), view.azimuth.sin());
    let eye = add(view.target, scale([ca * ce, sa * ce, se], view.distance));
    let fwd = norm(sub(view.target, eye));
    let right = norm(cross(fwd, [0.0, 0.0, 1.0]));
    let up = cross(right, fwd);
    let light = norm(add(
        add(scale(fwd, -1.0), scale(up, 0.8)),
        scale(right, -0.5),
    ));
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let eps = 1e-3 * size;
    let h = 1e-3 * size;
    let tan = (0.5 * view.fov_y).tan();
    let aspect = width as f32 / height as f32;
    let base = view.color.map(f32::from);

    img.rows_mut()
        .enumerate()
        .par_bridge()
        .for_each(|(py, row)| {
            for (px, out) in row.iter_mut().enumerate() {
                let sx = (2.0 * (px as f32 + 0.5) / width as f32 - 1.0) * tan * aspect;
                let sy = (1.0 - 2.0 * (py as f32 + 0.5) / height as f32) * tan;
                let dir = norm(add(add(fwd, scale(right, sx)), scale(up, sy)));
                let Some((t0, t1)) = ray_box(eye, dir, lo, hi) else {
                    continue;
                };
                let mut t = t0;
                let mut hit = None;
                for _ in 0..256 {
                    let p = add(eye, scale(dir, t));
                    let d = f(p);
                    if !d.is_finite() {
                        break;
                    }
                    if d < eps {
                        hit = Some(p);
                        break;
                    }
                    t += (0.9 * d).max(0.2 * eps);
                    if t > t1 {
                        break;
                    }
                }
                if let Some(p) = hit {
                    let g = [0, 1, 2].map(|k| {
                        let mut a = p;
                        let mut b = p;
                        a[k] += h;
                        b[k] -= h;
                        f(a) - f(b)
                    });
                    let n = norm(g);
                    let lambert = dot(n, light).max(0.0);
                    let s = 0.25 + 0.75 * lambert;
                    *out = base.map(|c| (c * s).round().clamp(0.0, 255.0) as u8);
                }
            }
        });
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_fills_the_middle() {
        let sphere = |p: [f32; 3]| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.3;
        let view = View::three_quarter(0.5);
        let img = render_sdf(sphere, &view, 96, 80).unwrap();
        assert_eq!((img.width(), img.height()), (96, 80));
        // The centre pixel is on the sphere and lit; the corners are background.
        let c = img.get(48, 40).unwrap();
        assert_ne!(c, colors::WHITE);
        assert_eq!(img.get(0, 0), Some(colors::WHITE));
        assert_eq!(img.get(95, 79), Some(colors::WHITE));
        // Projected disc: radius r / (d tan(fov/2)) of the half-height, area about pi r^2.
        let covered = img.count_not(colors::WHITE) as f32;
        let rpx = 0.3 / (view.distance * (0.5 * view.fov_y).tan()) * 40.0;
        let expect = std::f32::consts::PI * rpx * rpx;
        assert!(
            (covered / expect - 1.0).abs() < 0.1,
            "{covered} vs {expect}"
        );
        // Shading varies across the sphere (Lambert), and the run is deterministic.
        let distinct: std::collections::BTreeSet<Rgb> = img.pixels().iter().copied().collect();
        assert!(distinct.len() > 20);
        assert_eq!(img, render_sdf(sphere, &view, 96, 80).unwrap());
        let mut bad = view.clone();
        bad.distance = 0.0;
        assert!(render_sdf(sphere, &bad, 10, 10).is_err());
    }
}
