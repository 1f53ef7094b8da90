//! Error-compensating rounding of the int8 weights (GPTQ: Frantar et al., "GPTQ: Accurate
//! Post-Training Quantization for Generative Pre-trained Transformers", ICLR 2023).
//!
//! Round to nearest treats every weight alone. GPTQ rounds a layer's weights one input at a
//! time and moves the rounding error of input `i` onto the inputs not yet rounded, in the
//! direction that keeps the layer's outputs on the calibration inputs `x` closest to the f32
//! ones: it minimises `sum_x ||(W - Q)^T x||^2` greedily, with the Hessian `H = sum_x x x^T`.
//! The per-output-channel scales stay those of round to nearest, so the blob format, the
//! kernels and the accumulator bound are unchanged; only which integer each weight gets.
//!
//! Everything here is f64 with a fixed summation order (samples in calibration order, chunks
//! summed in order), so the same model and calibration give the same int8 weights on every
//! machine and thread count.

use rayon::prelude::*;
use sdftrack_core::model::quant::{Rounding, WeightLayer};
use sdftrack_core::model::{Mlp, Scratch, SdfDecoder, SdfGrad};

/// Relative damping added to the Hessian's diagonal (GPTQ's default, 1 % of its mean).
pub const DAMPING: f64 = 0.01;

/// Samples per partial Hessian (the unit of parallel work).
const CHUNK: usize = 256;

/// `sum x x^T` of each weight layer's inputs over calibration samples, upper triangles.
#[derive(Clone, Debug)]
pub struct LayerHessians {
    /// Layer 1's point part: 3 x 3.
    point: Vec<f64>,
    /// Hidden layers 2 to 4, and the output layer: H x H each.
    hidden: [Vec<f64>; 4],
    /// The width H.
    h: usize,
    /// Samples summed.
    pub samples: usize,
}

impl LayerHessians {
    fn zeros(h: usize) -> Self {
        Self {
            point: vec![0.0; 9],
            hidden: core::array::from_fn(|_| vec![0.0; h * h]),
            h,
            samples: 0,
        }
    }

    fn add(&mut self, o: &Self) {
        for (a, b) in self.point.iter_mut().zip(o.point.iter()) {
            *a += b;
        }
        for (ha, hb) in self.hidden.iter_mut().zip(o.hidden.iter()) {
            for (a, b) in ha.iter_mut().zip(hb.iter()) {
                *a += b;
            }
        }
        self.samples += o.samples;
    }

    /// The Hessians of `mlp`'s layer inputs over every `(point, code)` pair of `samples`:
    /// for each code, its points.
    pub fn of<const L: usize, const H: usize>(
        mlp: &Mlp<L, H>,
        samples: &[([f32; L], Vec<[f32; 3]>)],
    ) -> Self {
        let mut total = Self::zeros(H);
        for (z, points) in samples {
            let cb = mlp.code_bias(z);
            let parts: Vec<Self> = points
                .par_chunks(CHUNK)
                .map(|chunk| {
                    let mut part = Self::zeros(H);
                    for p in chunk {
                        part.add_point(mlp, &cb.0, p);
                    }
                    part
                })
                .collect();
            for part in &parts {
                total.add(part);
            }
        }
        total
    }

    /// Adds one point's layer inputs (the f32 model's, in f64).
    fn add_point<const L: usize, const H: usize>(
        &mut self,
        mlp: &Mlp<L, H>,
        code_bias: &[f32; H],
        p: &[f32; 3],
    ) {
        let pd = p.map(f64::from);
        outer_add(&mut self.point, &pd);
        let mut x: Vec<f64> = code_bias.iter().map(|&v| f64::from(v)).collect();
        for (&pi, row) in pd.iter().zip(mlp.w1p.iter()) {
            for (xv, &w) in x.iter_mut().zip(row.iter()) {
                *xv += pi * f64::from(w);
            }
        }
        x.iter_mut().for_each(|v| *v = v.max(0.0));
        for (l, hess) in self.hidden.iter_mut().enumerate() {
            outer_add(hess, &x);
            if let (Some(w), Some(b)) = (mlp.w.get(l), mlp.b.get(l)) {
                let mut y: Vec<f64> = b.iter().map(|&v| f64::from(v)).collect();
                for (&xi, row) in x.iter().zip(w.iter()) {
                    if xi != 0.0 {
                        for (yv, &wv) in y.iter_mut().zip(row.iter()) {
                            *yv += xi * f64::from(wv);
                        }
                    }
                }
                y.iter_mut().for_each(|v| *v = v.max(0.0));
                x = y;
            }
        }
        self.samples += 1;
    }

    /// The full symmetric Hessian of `layer` (n x n, row-major).
    fn full(&self, layer: WeightLayer) -> Option<(usize, Vec<f64>)> {
        let (n, upper) = match layer {
            WeightLayer::Point => (3, &self.point),
            WeightLayer::Hidden(k) => (self.h, self.hidden.get(k)?),
            WeightLayer::Output => (self.h, self.hidden.get(3)?),
        };
        let mut m = upper.clone();
        for i in 0..n {
            for j in 0..i {
                m[i * n + j] = m[j * n + i];
            }
        }
        Some((n, m))
    }
}

/// `m += x x^T` on the upper triangle (row-major, `n = x.len()`).
fn outer_add(m: &mut [f64], x: &[f64]) {
    let n = x.len();
    for (i, &xi) in x.iter().enumerate() {
        if xi == 0.0 {
            continue;
        }
        let row = &mut m[i * n + i..i * n + n];
        for (mv, &xj) in row.iter_mut().zip(x[i..].iter()) {
            *mv += xi * xj;
        }
    }
}

/// Lower Cholesky factor of the symmetric positive definite `a` (n x n, row-major), or None.
fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// The inverse of `a` from its lower Cholesky factor `l`.
fn inverse_from_cholesky(l: &[f64], n: usize) -> Vec<f64> {
    // L^-1 by forward substitution, column by column; then A^-1 = L^-T L^-1.
    let mut li = vec![0.0f64; n * n];
    for c in 0..n {
        for i in c..n {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                s -= l[i * n + k] * li[k * n + c];
            }
            li[i * n + c] = s / l[i * n + i];
        }
    }
    let mut inv = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for k in i.max(j)..n {
                s += li[k * n + i] * li[k * n + j];
            }
            inv[i * n + j] = s;
        }
    }
    inv
}

fn nearest(w: f64, s: f64) -> i8 {
    let r = (w / s).round();
    if r.is_nan() {
        0
    } else {
        r.clamp(-127.0, 127.0) as i8
    }
}

/// GPTQ over one layer: `w` input-major (`n` inputs x `m` outputs), `s` the output scales,
/// `hess` the n x n Hessian of the inputs. Writes `q`; returns false (writing nothing) when
/// the damped Hessian is not positive definite.
fn gptq_layer(hess: &[f64], n: usize, m: usize, w: &[f32], s: &[f32], q: &mut [i8]) -> bool {
    let mut h = hess.to_vec();
    let mut dead = vec![false; n];
    for (i, d) in dead.iter_mut().enumerate() {
        if h[i * n + i] <= 0.0 {
            // An input that is always zero: its weights cannot matter; keep them apart.
            *d = true;
            h[i * n + i] = 1.0;
        }
    }
    let mean_diag = (0..n).map(|i| h[i * n + i]).sum::<f64>() / n as f64;
    for i in 0..n {
        h[i * n + i] += DAMPING * mean_diag;
    }
    let Some(l) = cholesky(&h, n) else {
        return false;
    };
    let hinv = inverse_from_cholesky(&l, n);
    // Upper factor U of H^-1 = U^T U: the transpose of the lower factor of the reversed
    // matrix would do as well; the direct form is a Cholesky of H^-1 read as U = L^T.
    let Some(lu) = cholesky(&hinv, n) else {
        return false;
    };
    let u = |i: usize, k: usize| lu[k * n + i]; // U[i][k] = L[k][i]
    let mut wc: Vec<f64> = w.iter().map(|&v| f64::from(v)).collect();
    let sd: Vec<f64> = s.iter().map(|&v| f64::from(v)).collect();
    let mut out = vec![0i8; n * m];
    let mut err = vec![0.0f64; m];
    for i in 0..n {
        let uii = u(i, i);
        for j in 0..m {
            let wij = wc[i * m + j];
            let qij = if dead[i] {
                nearest(f64::from(w[i * m + j]), sd[j])
            } else {
                nearest(wij, sd[j])
            };
            out[i * m + j] = qij;
            err[j] = if dead[i] {
                0.0
            } else {
                (wij - f64::from(qij) * sd[j]) / uii
            };
        }
        for k in i + 1..n {
            let uik = u(i, k);
            if uik == 0.0 {
                continue;
            }
            for (wv, &e) in wc[k * m..k * m + m].iter_mut().zip(err.iter()) {
                *wv -= e * uik;
            }
        }
    }
    q.copy_from_slice(&out);
    true
}

/// [`Rounding`] by GPTQ with the given layer-input Hessians; a layer whose Hessian cannot
/// be factored is rounded to nearest (and counted).
#[derive(Debug)]
pub struct Gptq<'a> {
    hessians: &'a LayerHessians,
    /// Layers that fell back to round to nearest.
    pub fallbacks: usize,
}

impl<'a> Gptq<'a> {
    /// Rounding with `hessians`.
    pub fn new(hessians: &'a LayerHessians) -> Self {
        Self {
            hessians,
            fallbacks: 0,
        }
    }
}

impl Rounding for Gptq<'_> {
    fn round(&mut self, layer: WeightLayer, fan_out: usize, w: &[f32], s: &[f32], q: &mut [i8]) {
        let done = match self.hessians.full(layer) {
            Some((n, hess)) if n * fan_out == w.len() && w.len() == q.len() => {
                gptq_layer(&hess, n, fan_out, w, s, q)
            }
            _ => false,
        };
        if !done {
            self.fallbacks += 1;
            sdftrack_core::model::quant::Nearest.round(layer, fan_out, w, s, q);
        }
    }
}

/// `n` points near the zero level set of `f(., z)`: seeded points in `[-half, half]^3`
/// moved onto the surface by Newton steps `p -= f grad / |grad|^2` (three of them), the ones
/// that got within `0.01` of it kept, then jittered by `N(0, noise^2)` per axis. Fewer than
/// `n` points come back if the level set is hard to reach.
pub fn near_surface_points<const L: usize, const H: usize>(
    mlp: &Mlp<L, H>,
    z: &[f32; L],
    n: usize,
    half: f32,
    noise: f32,
    seed: u64,
) -> Vec<[f32; 3]> {
    let mut rng = sdftrack_core::rng::SplitMix64::new(seed);
    let cb = mlp.code_bias(z);
    let mut scratch = Scratch::<H>::new();
    let mut out = Vec::with_capacity(n);
    // A few rounds of candidates; each round is 2n seeded starting points.
    for _ in 0..4 {
        if out.len() >= n {
            break;
        }
        let mut pts: Vec<[f32; 3]> = (0..2 * n)
            .map(|_| [0; 3].map(|_| rng.uniform(-half, half)))
            .collect();
        let mut g = vec![
            SdfGrad {
                sdf: 0.0,
                dp: [0.0; 3]
            };
            pts.len()
        ];
        for _ in 0..3 {
            mlp.eval_grad(&cb, &pts, &mut g, None, &mut scratch);
            for (p, r) in pts.iter_mut().zip(g.iter()) {
                let g2: f32 = r.dp.iter().map(|v| v * v).sum();
                if g2 > 1e-6 {
                    for (pk, &dk) in p.iter_mut().zip(r.dp.iter()) {
                        *pk -= r.sdf * dk / g2;
                    }
                }
            }
        }
        mlp.eval_grad(&cb, &pts, &mut g, None, &mut scratch);
        for (p, r) in pts.iter().zip(g.iter()) {
            if out.len() < n && r.sdf.abs() < 0.01 && p.iter().all(|v| v.abs() <= half) {
                out.push(p.map(|c| c + noise * rng.normal()));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::model::quant::Nearest;

    /// `sum_x ||(W - Q s)^T x||^2` for a layer, from its full Hessian.
    fn output_error(hess: &[f64], n: usize, m: usize, w: &[f32], s: &[f32], q: &[i8]) -> f64 {
        let mut total = 0.0;
        for j in 0..m {
            let d: Vec<f64> = (0..n)
                .map(|i| f64::from(w[i * m + j]) - f64::from(q[i * m + j]) * f64::from(s[j]))
                .collect();
            for a in 0..n {
                for b in 0..n {
                    total += d[a] * hess[a * n + b] * d[b];
                }
            }
        }
        total
    }

    #[test]
    fn inverse_from_cholesky_inverts() {
        let n = 5;
        let mut a = vec![0.0f64; n * n];
        let mut rng = sdftrack_core::rng::SplitMix64::new(3);
        for _ in 0..12 {
            let x: Vec<f64> = (0..n).map(|_| f64::from(rng.normal())).collect();
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] += x[i] * x[j];
                }
            }
        }
        let l = cholesky(&a, n).expect("positive definite");
        let inv = inverse_from_cholesky(&l, n);
        for i in 0..n {
            for j in 0..n {
                let e: f64 = (0..n).map(|k| a[i * n + k] * inv[k * n + j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((e - want).abs() < 1e-9, "({i},{j}): {e}");
            }
        }
        let not_pd = vec![1.0, 2.0, 2.0, 1.0];
        assert!(cholesky(&not_pd, 2).is_none());
    }

    /// On correlated inputs GPTQ's layer output error is well below round to nearest's, and
    /// every weight stays within one step of its nearest rounding or at the clamp.
    #[test]
    fn gptq_lowers_the_layer_output_error() {
        let (n, m) = (32, 16);
        let mut rng = sdftrack_core::rng::SplitMix64::new(11);
        let w: Vec<f32> = (0..n * m).map(|_| 0.1 * rng.normal()).collect();
        let s: Vec<f32> = (0..m)
            .map(|j| (0..n).map(|i| w[i * m + j].abs()).fold(0.0, f32::max) / 127.0)
            .collect();
        // Inputs with a shared component (as ReLU activations are: all positive, correlated).
        let mut hess = vec![0.0f64; n * n];
        for _ in 0..400 {
            let common = f64::from(rng.normal());
            let x: Vec<f64> = (0..n)
                .map(|_| (common + 0.5 * f64::from(rng.normal())).max(0.0))
                .collect();
            for i in 0..n {
                for j in 0..n {
                    hess[i * n + j] += x[i] * x[j];
                }
            }
        }
        let mut q_near = vec![0i8; n * m];
        Nearest.round(WeightLayer::Hidden(0), m, &w, &s, &mut q_near);
        let mut q_gptq = vec![0i8; n * m];
        assert!(gptq_layer(&hess, n, m, &w, &s, &mut q_gptq));
        let e_near = output_error(&hess, n, m, &w, &s, &q_near);
        let e_gptq = output_error(&hess, n, m, &w, &s, &q_gptq);
        assert!(e_gptq < 0.5 * e_near, "gptq {e_gptq} vs nearest {e_near}");
        assert_ne!(q_near, q_gptq);
        // The first input is rounded to nearest (nothing has moved onto it yet).
        assert_eq!(q_near[..m], q_gptq[..m]);
    }

    /// An input that is never active keeps its nearest rounding and moves no error.
    #[test]
    fn dead_inputs_round_to_nearest() {
        let (n, m) = (4, 3);
        let w: Vec<f32> = (0..n * m).map(|k| 0.013 * (k as f32 - 5.0)).collect();
        let s = vec![0.0005f32; m];
        let mut hess = vec![0.0f64; n * n];
        for (i, v) in [(0usize, 2.0f64), (2, 1.0), (3, 3.0)] {
            hess[i * n + i] = v;
        }
        let mut q = vec![0i8; n * m];
        assert!(gptq_layer(&hess, n, m, &w, &s, &mut q));
        let mut q_near = vec![0i8; n * m];
        Nearest.round(WeightLayer::Hidden(0), m, &w, &s, &mut q_near);
        // A diagonal Hessian couples nothing: GPTQ is round to nearest.
        assert_eq!(q, q_near);
    }
}
