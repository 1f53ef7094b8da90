//! The decoder as a batched f32 MLP for training: whole mini-batches through `sgemm`.
//!
//! Same function as core's [`Mlp`](crate::core::model::Mlp) at the default latent size and
//! any hidden width `H` (`[p (3) + z (L)] -> H -> H -> H -> H -> 1`, ReLU, no output activation), but every point
//! carries its own code (a training batch mixes shapes), the parameters live in one flat
//! vector (so Adam is a single loop) and the backward pass produces weight gradients.
//!
//! Flat layout, the order of core's blob payload without the mean code:
//! `W1 [(3 + L) x H]` (rows `0..3` = `w1p`, rows `3..` = `w1z`, input-major), `b1 [H]`,
//! then for layers 2 to 4 `W [H x H]`, `b [H]`, then `w5 [H]`, `b5`.
//!
//! Results differ from core's in the last bits (sgemm sums in its own order and may use FMA);
//! training does not need bit-exactness, the shipped blob is evaluated by core alone.

use super::gemm::{gemm, Shape};
use crate::core::model::{Mlp, DEFAULT_HIDDEN, DEFAULT_LATENT};

/// Latent code size.
pub const L: usize = DEFAULT_LATENT;
/// Input width of layer 1: the point and the code.
pub const IN: usize = 3 + L;

/// Number of trainable parameters of a decoder `H` wide (core's `PARAMS` less the mean code).
pub const fn n_params(h: usize) -> usize {
    IN * h + h + 3 * (h * h + h) + h + 1
}

/// The trainable weights of a decoder `H` wide in one flat vector (layout in the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct BatchMlp<const H: usize = DEFAULT_HIDDEN> {
    /// All parameters, [`BatchMlp::N_PARAMS`] long.
    pub params: Vec<f32>,
}

/// Activations of one forward pass, kept for the backward pass; reused between batches.
#[derive(Clone, Debug, Default)]
pub struct Tape<const H: usize = DEFAULT_HIDDEN> {
    /// Rows in the last forward pass.
    n: usize,
    /// Layer-1 input, `n x IN`.
    pub x0: Vec<f32>,
    /// Pre-activations of the 4 hidden layers, each `n x H`.
    pre: [Vec<f32>; 4],
    /// Their ReLUs.
    post: [Vec<f32>; 4],
    /// Outputs, `n`.
    pub out: Vec<f32>,
    /// Gradient buffers for the backward pass, `n x H`.
    g: Vec<f32>,
    g2: Vec<f32>,
}

impl<const H: usize> Tape<H> {
    /// Sizes the buffers for `n` rows (the input `x0` is resized but left to the caller).
    pub fn resize(&mut self, n: usize) {
        self.n = n;
        self.x0.resize(n * IN, 0.0);
        for v in self.pre.iter_mut().chain(self.post.iter_mut()) {
            v.resize(n * H, 0.0);
        }
        self.out.resize(n, 0.0);
        self.g.resize(n * H, 0.0);
        self.g2.resize(n * H, 0.0);
    }

    /// Rows in the last forward pass.
    pub fn rows(&self) -> usize {
        self.n
    }
}

/// Broadcasts `bias` into every row of `c` (`rows x bias.len()`), the `beta = 1` start of a gemm.
fn fill_bias(c: &mut [f32], bias: &[f32]) {
    for row in c.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

/// Adds the column sums of `g` (`rows x out.len()`) to `out`, rows in order.
fn add_col_sums(out: &mut [f32], g: &[f32]) {
    for row in g.chunks_exact(out.len()) {
        for (o, &v) in out.iter_mut().zip(row.iter()) {
            *o += v;
        }
    }
}

impl<const H: usize> BatchMlp<H> {
    const OFF_W1: usize = 0;
    const OFF_B1: usize = Self::OFF_W1 + IN * H;
    const OFF_INNER: usize = Self::OFF_B1 + H;
    const INNER_LEN: usize = H * H + H;
    const OFF_W5: usize = Self::OFF_INNER + 3 * Self::INNER_LEN;
    const OFF_B5: usize = Self::OFF_W5 + H;
    /// Number of trainable parameters (core's `PARAMS` less the mean code).
    pub const N_PARAMS: usize = n_params(H);

    /// The weights of a core model (its mean code is not a parameter and is dropped).
    pub fn from_mlp(m: &Mlp<L, H>) -> Self {
        let mut params = Vec::with_capacity(Self::N_PARAMS);
        for row in m.w1p.iter().chain(m.w1z.iter()) {
            params.extend_from_slice(row);
        }
        params.extend_from_slice(&m.b1);
        for (w, b) in m.w.iter().zip(m.b.iter()) {
            for row in w.iter() {
                params.extend_from_slice(row);
            }
            params.extend_from_slice(b);
        }
        params.extend_from_slice(&m.w5);
        params.push(m.b5);
        debug_assert_eq!(params.len(), Self::N_PARAMS);
        Self { params }
    }

    /// Writes the weights into a core model, leaving its mean code as it is.
    pub fn write_into(&self, m: &mut Mlp<L, H>) {
        let mut it = self.params.iter().copied();
        let mut next = || it.next().unwrap_or(0.0);
        for row in m.w1p.iter_mut().chain(m.w1z.iter_mut()) {
            row.iter_mut().for_each(|v| *v = next());
        }
        m.b1.iter_mut().for_each(|v| *v = next());
        for (w, b) in m.w.iter_mut().zip(m.b.iter_mut()) {
            for row in w.iter_mut() {
                row.iter_mut().for_each(|v| *v = next());
            }
            b.iter_mut().for_each(|v| *v = next());
        }
        m.w5.iter_mut().for_each(|v| *v = next());
        m.b5 = next();
    }

    /// Weight matrix and bias of hidden layer `k` (0 = layer 1, 1..=3 = layers 2 to 4), with
    /// the matrix's input width.
    fn layer(&self, k: usize) -> (&[f32], &[f32], usize) {
        if k == 0 {
            (
                &self.params[Self::OFF_W1..Self::OFF_B1],
                &self.params[Self::OFF_B1..Self::OFF_INNER],
                IN,
            )
        } else {
            let o = Self::OFF_INNER + (k - 1) * Self::INNER_LEN;
            (
                &self.params[o..o + H * H],
                &self.params[o + H * H..o + Self::INNER_LEN],
                H,
            )
        }
    }

    /// Forward pass over the `tape.rows()` rows of `tape.x0` (`[p, z]` per row); outputs land
    /// in `tape.out`, activations stay on the tape.
    pub fn forward(&self, tape: &mut Tape<H>) {
        let n = tape.n;
        for k in 0..4 {
            let (w, b, fan_in) = self.layer(k);
            let Tape::<H> { x0, pre, post, .. } = tape;
            let (done, rest) = post.split_at_mut(k);
            let input: &[f32] = if k == 0 { x0 } else { &done[k - 1] };
            let a = &mut pre[k];
            fill_bias(a, b);
            gemm(
                1.0,
                input,
                Shape::rm(n, fan_in),
                w,
                Shape::rm(fan_in, H),
                1.0,
                a,
                Shape::rm(n, H),
            );
            for (r, &v) in rest[0].iter_mut().zip(a.iter()) {
                *r = if v > 0.0 { v } else { 0.0 };
            }
        }
        let w5 = &self.params[Self::OFF_W5..Self::OFF_B5];
        let b5 = self.params[Self::OFF_B5];
        for (o, row) in tape.out.iter_mut().zip(tape.post[3].chunks_exact(H)) {
            let mut s = b5;
            for (&x, &w) in row.iter().zip(w5.iter()) {
                s += x * w;
            }
            *o = s;
        }
    }

    /// Backward pass for the last forward pass on `tape`, given `df[i] = dLoss/df_i`.
    ///
    /// Adds the weight gradients to `grad` (`N_PARAMS` long). With `dz = Some(..)` (`n x L`)
    /// writes `dLoss/dz` for each row's code.
    pub fn backward(
        &self,
        tape: &mut Tape<H>,
        df: &[f32],
        grad: &mut [f32],
        dz: Option<&mut [f32]>,
    ) {
        let n = tape.n;
        assert!(df.len() >= n && grad.len() == Self::N_PARAMS);
        let w5 = &self.params[Self::OFF_W5..Self::OFF_B5];
        // Output layer: dw5 = post4^T df, db5 = sum df, g = df w5^T masked by relu'(pre4).
        {
            let gw5 = &mut grad[Self::OFF_W5..Self::OFF_B5];
            for (row, &d) in tape.post[3].chunks_exact(H).zip(df.iter()) {
                for (gw, &x) in gw5.iter_mut().zip(row.iter()) {
                    *gw += x * d;
                }
            }
            grad[Self::OFF_B5] += df.iter().take(n).sum::<f32>();
            for ((grow, arow), &d) in tape
                .g
                .chunks_exact_mut(H)
                .zip(tape.pre[3].chunks_exact(H))
                .zip(df.iter())
            {
                for ((g, &a), &w) in grow.iter_mut().zip(arow.iter()).zip(w5.iter()) {
                    *g = if a > 0.0 { d * w } else { 0.0 };
                }
            }
        }
        // Hidden layers 4, 3, 2, 1: tape.g holds dLoss/d(pre-activation of layer k+1).
        for k in (0..4).rev() {
            let (w, _, fan_in) = self.layer(k);
            let (w_off, b_off) = if k == 0 {
                (Self::OFF_W1, Self::OFF_B1)
            } else {
                let o = Self::OFF_INNER + (k - 1) * Self::INNER_LEN;
                (o, o + H * H)
            };
            let input: &[f32] = if k == 0 { &tape.x0 } else { &tape.post[k - 1] };
            {
                let (gw, gb) = grad.split_at_mut(b_off);
                gemm(
                    1.0,
                    input,
                    Shape::rm(n, fan_in).t(),
                    &tape.g,
                    Shape::rm(n, H),
                    1.0,
                    &mut gw[w_off..w_off + fan_in * H],
                    Shape::rm(fan_in, H),
                );
                add_col_sums(&mut gb[..H], &tape.g);
            }
            if k > 0 {
                gemm(
                    1.0,
                    &tape.g,
                    Shape::rm(n, H),
                    w,
                    Shape::rm(H, H).t(),
                    0.0,
                    &mut tape.g2,
                    Shape::rm(n, H),
                );
                for (g, &a) in tape.g2.iter_mut().zip(tape.pre[k - 1].iter()) {
                    if a <= 0.0 {
                        *g = 0.0;
                    }
                }
                std::mem::swap(&mut tape.g, &mut tape.g2);
            }
        }
        if let Some(dz) = dz {
            // dz = g1 W1z^T, W1z being rows 3.. of W1.
            let w1z = &self.params[Self::OFF_W1 + 3 * H..Self::OFF_B1];
            gemm(
                1.0,
                &tape.g,
                Shape::rm(n, H),
                w1z,
                Shape::rm(L, H).t(),
                0.0,
                dz,
                Shape::rm(n, L),
            );
        }
    }
}

/// The mean of the codes, summed in shape order in f64.
pub fn mean_code(codes: &[[f32; L]]) -> [f32; L] {
    let mut acc = [0.0f64; L];
    for c in codes {
        for (a, &v) in acc.iter_mut().zip(c.iter()) {
            *a += v as f64;
        }
    }
    let n = codes.len().max(1) as f64;
    core::array::from_fn(|k| (acc[k] / n) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::model::SdfDecoder;
    use crate::core::rng::SplitMix64;

    const H: usize = DEFAULT_HIDDEN;
    const N_PARAMS: usize = BatchMlp::<H>::N_PARAMS;
    const OFF_B1: usize = BatchMlp::<H>::OFF_B1;
    const OFF_INNER: usize = BatchMlp::<H>::OFF_INNER;
    const INNER_LEN: usize = BatchMlp::<H>::INNER_LEN;
    const OFF_W5: usize = BatchMlp::<H>::OFF_W5;
    const OFF_B5: usize = BatchMlp::<H>::OFF_B5;
    type DefaultMlp = crate::core::model::DefaultMlp;

    fn random_model(seed: u64) -> Box<DefaultMlp> {
        let mut m = Box::new(DefaultMlp::zeroed());
        m.fill_random(seed);
        m
    }

    fn random_batch(
        n: usize,
        codes: &[[f32; L]],
        rng: &mut SplitMix64,
    ) -> (Vec<[f32; 3]>, Vec<usize>, Tape) {
        let mut tape = Tape::default();
        tape.resize(n);
        let mut pts = Vec::new();
        let mut which = Vec::new();
        for row in tape.x0.chunks_exact_mut(IN) {
            let p = [
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.5, 0.5),
            ];
            let c = rng.below(codes.len() as u32) as usize;
            row[..3].copy_from_slice(&p);
            row[3..].copy_from_slice(&codes[c]);
            pts.push(p);
            which.push(c);
        }
        (pts, which, tape)
    }

    fn random_codes(k: usize, scale: f32, rng: &mut SplitMix64) -> Vec<[f32; L]> {
        (0..k)
            .map(|_| core::array::from_fn(|_| scale * rng.normal()))
            .collect()
    }

    #[test]
    fn round_trips_core_model() {
        let m = random_model(3);
        let b = BatchMlp::from_mlp(&m);
        assert_eq!(b.params.len(), N_PARAMS);
        assert_eq!(N_PARAMS + L, DefaultMlp::PARAMS);
        let mut back = Box::new(DefaultMlp::zeroed());
        b.write_into(&mut back);
        assert_eq!(BatchMlp::from_mlp(&back), b);
        assert_eq!(back.w[2][5][7], m.w[2][5][7]);
        assert_eq!(back.b5, m.b5);
    }

    #[test]
    fn forward_matches_core() {
        let m = random_model(11);
        let b = BatchMlp::from_mlp(&m);
        let mut rng = SplitMix64::new(5);
        let codes = random_codes(3, 0.3, &mut rng);
        let (pts, which, mut tape) = random_batch(100, &codes, &mut rng);
        b.forward(&mut tape);
        let mut worst = 0.0f32;
        for ((p, &c), &f) in pts.iter().zip(which.iter()).zip(tape.out.iter()) {
            let cb = m.code_bias(&codes[c]);
            let r = m.sdf(&cb, *p);
            worst = worst.max((r - f).abs());
        }
        assert!(worst < 1e-5, "max |batched - core| = {worst}");
    }

    /// A narrower decoder (the device model's kind) computes core's function too, and its
    /// flat layout round-trips.
    #[test]
    fn a_narrow_decoder_matches_core() {
        let mut m = Box::new(crate::core::model::Mlp::<L, 48>::zeroed());
        m.fill_random(12);
        let b = BatchMlp::<48>::from_mlp(&m);
        assert_eq!(b.params.len(), n_params(48));
        assert_eq!(n_params(48) + L, crate::core::model::Mlp::<L, 48>::PARAMS);
        let mut back = Box::new(crate::core::model::Mlp::<L, 48>::zeroed());
        b.write_into(&mut back);
        assert_eq!(BatchMlp::<48>::from_mlp(&back), b);
        let mut rng = SplitMix64::new(6);
        let codes = random_codes(2, 0.3, &mut rng);
        let mut tape = Tape::<48>::default();
        tape.resize(40);
        let mut pts = Vec::new();
        for row in tape.x0.chunks_exact_mut(IN) {
            let p = [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.1];
            let c = rng.below(2) as usize;
            row[..3].copy_from_slice(&p);
            row[3..].copy_from_slice(&codes[c]);
            pts.push((p, c));
        }
        b.forward(&mut tape);
        for (&(p, c), &f) in pts.iter().zip(tape.out.iter()) {
            let r = m.sdf(&m.code_bias(&codes[c]), p);
            assert!((r - f).abs() < 1e-5, "batched {f} vs core {r}");
        }
    }

    /// Loss = sum_i c_i f_i for fixed random c_i, so dLoss/df_i = c_i.
    fn loss(b: &BatchMlp, tape: &mut Tape, c: &[f32]) -> f64 {
        b.forward(tape);
        tape.out
            .iter()
            .zip(c.iter())
            .map(|(&f, &w)| f as f64 * w as f64)
            .sum()
    }

    #[test]
    fn gradients_match_finite_differences() {
        let m = random_model(21);
        let mut b = BatchMlp::from_mlp(&m);
        let mut rng = SplitMix64::new(9);
        let codes = random_codes(2, 0.5, &mut rng);
        let (_, _, mut tape) = random_batch(37, &codes, &mut rng);
        let c: Vec<f32> = (0..37).map(|_| rng.uniform(-1.0, 1.0)).collect();
        b.forward(&mut tape);
        let mut grad = vec![0.0; N_PARAMS];
        let mut dz = vec![0.0; 37 * L];
        b.backward(&mut tape, &c, &mut grad, Some(&mut dz));
        // Probe parameters in every block of the layout, including biases and b5.
        let probes = [
            0,
            5 * H + 17,
            OFF_B1 + 3,
            OFF_INNER + 100,
            OFF_INNER + H * H + 9,
            OFF_INNER + INNER_LEN + 4000,
            OFF_INNER + 2 * INNER_LEN + 77,
            OFF_W5 + 31,
            OFF_B5,
        ];
        // Central differences of a ReLU network are wrong when a pre-activation lies within
        // h of 0 (a kink inside the stencil), so each probe tries a few step sizes and must
        // agree at one of them; a wrong gradient disagrees at all of them.
        let steps = [4e-3f32, 1e-3, 2.5e-4];
        let agrees = |fd: f64, an: f64| (fd - an).abs() <= 2e-3 + 1e-2 * an.abs();
        for &i in probes.iter() {
            let an = grad[i] as f64;
            let fds: Vec<f64> = steps
                .iter()
                .map(|&h| {
                    let orig = b.params[i];
                    b.params[i] = orig + h;
                    let up = loss(&b, &mut tape, &c);
                    b.params[i] = orig - h;
                    let down = loss(&b, &mut tape, &c);
                    b.params[i] = orig;
                    (up - down) / (2.0 * h as f64)
                })
                .collect();
            assert!(
                fds.iter().any(|&fd| agrees(fd, an)),
                "param {i}: analytic {an} vs finite differences {fds:?}"
            );
        }
        for (row, k) in [(4usize, 10usize), (30, 63)] {
            let at = row * IN + 3 + k;
            let an = dz[row * L + k] as f64;
            let fds: Vec<f64> = steps
                .iter()
                .map(|&h| {
                    let orig = tape.x0[at];
                    tape.x0[at] = orig + h;
                    let up = loss(&b, &mut tape, &c);
                    tape.x0[at] = orig - h;
                    let down = loss(&b, &mut tape, &c);
                    tape.x0[at] = orig;
                    (up - down) / (2.0 * h as f64)
                })
                .collect();
            assert!(
                fds.iter().any(|&fd| agrees(fd, an)),
                "dz[{row}][{k}]: analytic {an} vs finite differences {fds:?}"
            );
        }
        // The code gradient also equals core's hand-written df/dz (weights c_i = 1 for row 0).
        let one = [1.0f32];
        let mut t1 = Tape::default();
        t1.resize(1);
        t1.x0.copy_from_slice(&tape.x0[..IN]);
        b.forward(&mut t1);
        let mut g1 = vec![0.0; N_PARAMS];
        let mut dz1 = vec![0.0; L];
        b.backward(&mut t1, &one, &mut g1, Some(&mut dz1));
        let z: [f32; L] = core::array::from_fn(|k| t1.x0[3 + k]);
        let p = [t1.x0[0], t1.x0[1], t1.x0[2]];
        let mut core_dz = [0.0f32; L];
        let mut scratch = crate::core::model::Scratch::new();
        m.sdf_grad(&m.code_bias(&z), p, Some(&mut core_dz), &mut scratch);
        for (a, b) in dz1.iter().zip(core_dz.iter()) {
            assert!((a - b).abs() < 1e-5, "dz {a} vs core {b}");
        }
    }
}
