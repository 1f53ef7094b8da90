//! Fitting a code to a new shape's surface points (the paper's Eq. 3).
//!
//! `z* = argmin_z mean_x L(f(x, z)) + lambda ||z||^2` over points `x` on the surface (target
//! SDF 0; LiDAR gives no free-space samples), `L` smooth-L1 (or L1), from the model's mean
//! code, by Adam for a fixed number of iterations. Gradients come from core's `backward`
//! with `df/dz`, so this is the decoder the tracker runs.

use super::adam::Adam;
use super::batch_mlp::L;
use crate::core::model::{DefaultMlp, Scratch, SdfDecoder, SdfGrad, DEFAULT_HIDDEN};
use rayon::prelude::*;

/// Points per parallel work item (each with its own scratch). Fixed, so the sum order and
/// the result do not depend on the thread count.
const CHUNK: usize = 128;

/// Settings of [`fit_code`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Adam iterations.
    pub iterations: usize,
    /// Adam rate.
    pub lr: f32,
    /// Weight of `||z||^2`.
    pub lambda: f32,
    /// Smooth-L1 threshold in model units (0: plain L1).
    pub delta: f32,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            iterations: 100,
            lr: 5e-3,
            lambda: 1e-4,
            delta: 0.01,
        }
    }
}

/// Smooth-L1 (Huber with slope 1 past `delta`) and its derivative.
fn smooth_l1(f: f32, delta: f32) -> (f32, f32) {
    let a = f.abs();
    if a < delta {
        (0.5 * f * f / delta, f / delta)
    } else {
        (a - 0.5 * delta, f.signum())
    }
}

/// Loss and gradient w.r.t. the code at `z`.
fn loss_grad(mlp: &DefaultMlp, pts: &[[f32; 3]], z: &[f32; L], o: &FitOptions) -> (f64, [f32; L]) {
    let cb = mlp.code_bias(z);
    let parts: Vec<(f64, [f64; L])> = pts
        .par_chunks(CHUNK)
        .map(|chunk| {
            let mut scratch = Scratch::<DEFAULT_HIDDEN>::new();
            let mut out = vec![
                SdfGrad {
                    sdf: 0.0,
                    dp: [0.0; 3]
                };
                chunk.len()
            ];
            let mut dz = vec![[0.0f32; L]; chunk.len()];
            mlp.eval_grad(&cb, chunk, &mut out, Some(&mut dz), &mut scratch);
            let mut loss = 0.0f64;
            let mut g = [0.0f64; L];
            for (r, d) in out.iter().zip(dz.iter()) {
                let (l, dl) = if o.delta > 0.0 {
                    smooth_l1(r.sdf, o.delta)
                } else {
                    (r.sdf.abs(), r.sdf.signum())
                };
                loss += l as f64;
                for (gk, &dk) in g.iter_mut().zip(d.iter()) {
                    *gk += (dl * dk) as f64;
                }
            }
            (loss, g)
        })
        .collect();
    let n = pts.len().max(1) as f64;
    let mut loss = 0.0f64;
    let mut g = [0.0f64; L];
    for (l, pg) in parts {
        loss += l;
        g.iter_mut().zip(pg.iter()).for_each(|(a, b)| *a += b);
    }
    let reg: f64 = z.iter().map(|&v| (v * v) as f64).sum();
    let grad = core::array::from_fn(|k| (g[k] / n) as f32 + 2.0 * o.lambda * z[k]);
    (loss / n + o.lambda as f64 * reg, grad)
}

/// The code that best explains `points` (model frame, on the surface), from `mlp.mean_code`.
///
/// With no points the mean code is returned.
pub fn fit_code(mlp: &DefaultMlp, points: &[[f32; 3]], opts: &FitOptions) -> [f32; L] {
    let mut z = mlp.mean_code;
    if points.is_empty() {
        return z;
    }
    let mut adam = Adam::new(L);
    for t in 1..=opts.iterations {
        let (_, g) = loss_grad(mlp, points, &z, opts);
        adam.step(&mut z, &g, opts.lr, t as u64);
    }
    z
}

/// Mean `|f(x, z)|` over `points`: how far the surface of code `z` is from them.
pub fn mean_abs_sdf(mlp: &DefaultMlp, z: &[f32; L], points: &[[f32; 3]]) -> f32 {
    let cb = mlp.code_bias(z);
    let sums: Vec<f64> = points
        .par_chunks(CHUNK)
        .map(|chunk| {
            let mut out = vec![0.0f32; chunk.len()];
            mlp.eval(&cb, chunk, &mut out);
            out.iter().map(|v| v.abs() as f64).sum()
        })
        .collect();
    (sums.iter().sum::<f64>() / points.len().max(1) as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::rng::SplitMix64;
    use crate::train::{train, Analytic, Progress, ShapeSource, TrainOptions};

    #[test]
    fn code_gradient_matches_finite_differences() {
        let mut m = Box::new(DefaultMlp::zeroed());
        m.fill_random(8);
        let mut rng = SplitMix64::new(2);
        let pts: Vec<[f32; 3]> = (0..40)
            .map(|_| core::array::from_fn(|_| rng.uniform(-0.5, 0.5)))
            .collect();
        let z: [f32; L] = core::array::from_fn(|_| 0.2 * rng.normal());
        let o = FitOptions {
            delta: 0.0,
            lambda: 0.1,
            ..FitOptions::default()
        };
        let (_, g) = loss_grad(&m, &pts, &z, &o);
        for k in [0usize, 17, 63] {
            let h = 1e-3;
            let mut up = z;
            up[k] += h;
            let mut dn = z;
            dn[k] -= h;
            let fd = (loss_grad(&m, &pts, &up, &o).0 - loss_grad(&m, &pts, &dn, &o).0)
                / (2.0 * h as f64);
            assert!(
                (fd - g[k] as f64).abs() < 2e-3 * (1.0 + fd.abs()),
                "dz[{k}]: {} vs {fd}",
                g[k]
            );
        }
    }

    #[test]
    fn fitted_code_beats_the_mean_code_on_a_training_shape() {
        let r = train(
            &TrainOptions {
                quick: true,
                source: ShapeSource::Analytic,
                ..TrainOptions::default()
            },
            Progress::Hidden,
        )
        .unwrap();
        let mut rng = SplitMix64::new(77);
        // Shape 1 is a box: far from the mean of spheres and boxes.
        let shape = Analytic::family(1);
        let pts: Vec<[f32; 3]> = (0..600).map(|_| shape.surface_point(&mut rng)).collect();
        let (fit_pts, held) = pts.split_at(300);
        let z = fit_code(
            &r.model,
            fit_pts,
            &FitOptions {
                iterations: 60,
                ..FitOptions::default()
            },
        );
        let before = mean_abs_sdf(&r.model, &r.model.mean_code, held);
        let after = mean_abs_sdf(&r.model, &z, held);
        assert!(
            after < 0.7 * before,
            "held-out mean |f|: mean code {before}, fitted {after}"
        );
    }
}
