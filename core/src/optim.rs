//! Fixed-iteration solvers with static memory: the normal equations of Gauss-Newton /
//! Levenberg-Marquardt (4 x 4 for the pose, L x L for the shape code) and the one
//! Levenberg-Marquardt driver both solves run.
//!
//! Normal equations are accumulated in f32 in a fixed order by the callers and solved by a
//! Cholesky factorisation of `A + mu * diag(A) + eps * I` on a fixed-size array (in
//! nalgebra's operation order), so no allocation happens and the result is the same on every
//! target.

/// Symmetric normal equations `A x = b` of size `N`, accumulated term by term.
#[derive(Debug, Clone)]
pub struct NormalEquations<const N: usize> {
    /// The (symmetric) system matrix, J^T W J.
    pub a: [[f32; N]; N],
    /// The right-hand side, -J^T W r.
    pub b: [f32; N],
}

impl<const N: usize> Default for NormalEquations<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> NormalEquations<N> {
    /// All zeros.
    pub const fn new() -> Self {
        Self {
            a: [[0.0; N]; N],
            b: [0.0; N],
        }
    }

    /// Adds a scalar residual `r` with Jacobian row `j` and weight `w`: `A += w j j^T`,
    /// `b -= w j r`. Only the upper triangle is accumulated (the solve mirrors it).
    pub fn add(&mut self, j: &[f32; N], r: f32, w: f32) {
        for (i, (row, bi)) in self.a.iter_mut().zip(self.b.iter_mut()).enumerate() {
            let wji = w * j.get(i).copied().unwrap_or(0.0);
            *bi -= wji * r;
            // Sub-slices rather than `skip(i)`: the compiler vectorises a loop over two
            // slices of one length, not a skipping iterator (each entry is its own sum, so
            // the width changes no bit).
            let (Some(tail), Some(jt)) = (row.get_mut(i..), j.get(i..)) else {
                continue;
            };
            for (a, &jk) in tail.iter_mut().zip(jt.iter()) {
                *a += wji * jk;
            }
        }
    }

    /// Adds the Gauss-Newton terms of a quadratic prior `(w / 2) ||x + dx||^2` on the
    /// unknowns `dx` at the current value `x`: `A += w I`, `b -= w x`.
    pub fn add_prior(&mut self, x: &[f32; N], w: f32) {
        for (i, (row, bi)) in self.a.iter_mut().zip(self.b.iter_mut()).enumerate() {
            if let Some(d) = row.get_mut(i) {
                *d += w;
            }
            *bi -= w * x.get(i).copied().unwrap_or(0.0);
        }
    }

    /// Scales the whole system by `s` (e.g. 1 / number of residuals, for a mean loss).
    pub fn scale(&mut self, s: f32) {
        self.a.iter_mut().flatten().for_each(|v| *v *= s);
        self.b.iter_mut().for_each(|v| *v *= s);
    }

    /// Adds another system term by term.
    pub fn add_system(&mut self, other: &Self) {
        for (ra, rb) in self.a.iter_mut().zip(other.a.iter()) {
            for (x, &y) in ra.iter_mut().zip(rb.iter()) {
                *x += y;
            }
        }
        for (x, &y) in self.b.iter_mut().zip(other.b.iter()) {
            *x += y;
        }
    }

    /// Solves `(A + mu diag(A) + eps I) x = b` (Levenberg-Marquardt damping); `None` when the
    /// damped matrix is not positive definite or the solution is not finite.
    ///
    /// A Cholesky factorisation `L L^T` on one `N x N` array, then forward and back
    /// substitution. The operations and their order are those of nalgebra's
    /// `Cholesky::new(..).solve(..)` (left-looking columns, k ascending; the back substitution's
    /// dot products with eight partial sums), so the results are the same bits (a test checks
    /// it); written out because nalgebra's by-value matrices cost several copies of the
    /// `N x N` matrix on the stack (about 33 KB at N = 64, against 16 KB here).
    pub fn solve_damped(&self, mu: f32, eps: f32) -> Option<[f32; N]> {
        // The damped matrix, then overwritten by L in its lower triangle (row i, column j <= i).
        let mut l = [[0.0f32; N]; N];
        for (i, row) in l.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate().take(i + 1) {
                // The accumulated upper triangle, mirrored: A[i][j] = a[j][i] for j <= i.
                let a = self.a.get(j).and_then(|r| r.get(i)).copied().unwrap_or(0.0);
                *v = if i == j { a + mu * a + eps } else { a };
            }
        }
        for j in 0..N {
            // Column j from the columns before it: L[i][j] -= L[j][k] L[i][k], k ascending.
            let row_j = l.get(j).copied().unwrap_or([0.0; N]);
            for i in j..N {
                if let Some(row_i) = l.get_mut(i) {
                    let mut s = row_i.get(j).copied().unwrap_or(0.0);
                    for (lik, ljk) in row_i.iter().zip(row_j.iter()).take(j) {
                        s += -ljk * lik;
                    }
                    if let Some(v) = row_i.get_mut(j) {
                        *v = s;
                    }
                }
            }
            let d = l.get(j).and_then(|r| r.get(j)).copied().unwrap_or(0.0);
            // Zero, negative or NaN: not positive definite.
            if d <= 0.0 || d.is_nan() {
                return None;
            }
            let denom = libm::sqrtf(d);
            for (i, row) in l.iter_mut().enumerate().skip(j) {
                if let Some(v) = row.get_mut(j) {
                    *v = if i == j { denom } else { *v / denom };
                }
            }
        }
        // L y = b, column by column: y_i = b_i / L_ii, then b_r -= y_i L_ri for r > i.
        let mut x = self.b;
        for i in 0..N {
            let coeff = x.get(i).copied().unwrap_or(0.0)
                / l.get(i).and_then(|r| r.get(i)).copied().unwrap_or(1.0);
            if let Some(v) = x.get_mut(i) {
                *v = coeff;
            }
            for (r, xr) in x.iter_mut().enumerate().skip(i + 1) {
                let lri = l.get(r).and_then(|row| row.get(i)).copied().unwrap_or(0.0);
                *xr += -coeff * lri;
            }
        }
        // L^T x = y, from the last row: x_i = (y_i - sum_{r > i} L_ri x_r) / L_ii.
        for i in (0..N).rev() {
            let dot = dot8(
                |k| {
                    let r = i + 1 + k;
                    let lri = l.get(r).and_then(|row| row.get(i)).copied().unwrap_or(0.0);
                    lri * x.get(r).copied().unwrap_or(0.0)
                },
                N - i - 1,
            );
            let diag = l.get(i).and_then(|r| r.get(i)).copied().unwrap_or(1.0);
            if let Some(v) = x.get_mut(i) {
                *v = (*v - dot) / diag;
            }
        }
        if x.iter().all(|v| v.is_finite()) {
            Some(x)
        } else {
            None
        }
    }
}

/// Damping never falls below this, nor rises above its inverse.
pub const MIN_DAMPING: f32 = 1e-7;
/// Absolute diagonal regularisation of the damped systems.
pub const DIAG_EPS: f32 = 1e-9;

/// A least-squares problem as [`levenberg_marquardt`] sees it. The problem keeps its current
/// estimate and the last candidate tried; the driver only decides which steps to take.
pub trait LmProblem<const N: usize> {
    /// Writes the Gauss-Newton system at the current estimate into `ne` (in place: at
    /// `N = 64` a system is 16 KB, and the driver keeps only one) and returns the loss there,
    /// the same bits as [`LmProblem::try_step`] gave or would give for that estimate (the
    /// values the system is built from give the loss without another pass).
    fn linearise(&mut self, ne: &mut NormalEquations<N>) -> f32;
    /// The loss of the current estimate moved by `step`, kept as the candidate. `last` says
    /// no system will be built at it (the driver's final iteration): a problem that builds
    /// its system together with the loss may then compute the loss alone.
    fn try_step(&mut self, step: &[f32; N], last: bool) -> f32;
    /// Makes the candidate the current estimate.
    fn accept(&mut self);
}

/// `iters` Levenberg-Marquardt iterations on `problem` from damping `damping`. A step is
/// taken only if it lowers the loss (so every estimate the problem ends on was evaluated);
/// then the damping falls by 0.3 and the system is rebuilt at the new estimate. A step that
/// does not, or a singular damped system, raises the damping tenfold. Returns the loss of the
/// final estimate, `None` for no iterations (nothing evaluated).
pub fn levenberg_marquardt<const N: usize>(
    problem: &mut impl LmProblem<N>,
    damping: f32,
    iters: u16,
) -> Option<f32> {
    if iters == 0 {
        return None;
    }
    let mut ne = NormalEquations::<N>::new();
    let mut loss = problem.linearise(&mut ne);
    let mut mu = damping;
    for it in 0..iters {
        let last = it + 1 == iters;
        let trial = ne
            .solve_damped(mu, DIAG_EPS)
            .map(|step| problem.try_step(&step, last));
        match trial {
            Some(cand) if cand < loss => {
                problem.accept();
                loss = cand;
                mu = (mu * 0.3).max(MIN_DAMPING);
                if !last {
                    // Its loss is `cand`, bit for bit.
                    problem.linearise(&mut ne);
                }
            }
            _ => mu = (mu * 10.0).min(1.0 / MIN_DAMPING),
        }
    }
    Some(loss)
}

/// `sum_k term(k)` for `k < n` in nalgebra's dot-product order: eight partial sums over whole
/// groups of eight, combined as `(s0 + s4) + (s1 + s5) + (s2 + s6) + (s3 + s7)`, then the
/// remaining terms one by one.
fn dot8(term: impl Fn(usize) -> f32, n: usize) -> f32 {
    let mut acc = [0.0f32; 8];
    let mut i = 0;
    while n - i >= 8 {
        for (k, a) in acc.iter_mut().enumerate() {
            *a += term(i + k);
        }
        i += 8;
    }
    let [a0, a1, a2, a3, a4, a5, a6, a7] = acc;
    let mut res = 0.0f32;
    res += a0 + a4;
    res += a1 + a5;
    res += a2 + a6;
    res += a3 + a7;
    for k in i..n {
        res += term(k);
    }
    res
}

/// Smooth-L1 (Huber with the `1 / delta` scaling of PyTorch): `0.5 r^2 / delta` for
/// `|r| < delta`, else `|r| - 0.5 delta`. Returns (loss, d loss / d r, IRLS weight), where the
/// IRLS weight `w` makes `w r^2 / 2` match the loss's curvature-free majoriser
/// (`1 / delta` inside, `1 / |r|` outside).
pub fn smooth_l1(r: f32, delta: f32) -> (f32, f32, f32) {
    let a = libm::fabsf(r);
    if a < delta {
        (0.5 * r * r / delta, r / delta, 1.0 / delta)
    } else {
        (a - 0.5 * delta, if r > 0.0 { 1.0 } else { -1.0 }, 1.0 / a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_least_squares() {
        // Fit y = 2 x0 - x1 + 0.5 x2 + 3 x3 from exact samples.
        let truth = [2.0f32, -1.0, 0.5, 3.0];
        let mut ne = NormalEquations::<4>::new();
        let mut rng = crate::rng::SplitMix64::new(1);
        for _ in 0..50 {
            let j = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
            let y: f32 = j.iter().zip(truth.iter()).map(|(a, b)| a * b).sum();
            // residual at x = 0 is -y (model j.x - y).
            ne.add(&j, -y, 1.0);
        }
        let x = ne.solve_damped(0.0, 0.0).unwrap();
        for (a, b) in x.iter().zip(truth.iter()) {
            assert!((a - b).abs() < 1e-4, "{x:?}");
        }
        assert!(NormalEquations::<4>::new().solve_damped(0.0, 0.0).is_none());
    }

    /// The hand-written factorisation gives nalgebra's bits (the solver it replaced).
    #[test]
    fn matches_nalgebra_cholesky_bit_for_bit() {
        use nalgebra::{Const, SMatrix, SVector};
        fn reference<const N: usize>(
            ne: &NormalEquations<N>,
            mu: f32,
            eps: f32,
        ) -> Option<[f32; N]> {
            let m = SMatrix::<f32, N, N>::from_fn(|i, k| {
                let (r, c) = if i <= k { (i, k) } else { (k, i) };
                let v = ne.a[r][c];
                if i == k {
                    v + mu * v + eps
                } else {
                    v
                }
            });
            let rhs = SVector::<f32, N>::from_fn(|i, _| ne.b[i]);
            let x = nalgebra::Cholesky::<f32, Const<N>>::new(m)?.solve(&rhs);
            let mut out = [0.0f32; N];
            for (o, v) in out.iter_mut().zip(x.iter()) {
                if !v.is_finite() {
                    return None;
                }
                *o = *v;
            }
            Some(out)
        }
        fn check<const N: usize>(seed: u64, rows: usize) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let mut ne = NormalEquations::<N>::new();
            for _ in 0..rows {
                let mut j = [0.0f32; N];
                j.iter_mut().for_each(|v| *v = rng.normal());
                ne.add(&j, rng.normal(), rng.uniform(0.1, 2.0));
            }
            for &(mu, eps) in &[(0.0, 0.0), (1e-3, 1e-9), (0.3, 1e-6), (10.0, 0.0)] {
                let got = ne.solve_damped(mu, eps);
                let want = reference(&ne, mu, eps);
                assert_eq!(
                    got.map(|x| x.map(f32::to_bits)),
                    want.map(|x| x.map(f32::to_bits)),
                    "N = {N}, seed {seed}, rows {rows}, mu {mu}"
                );
            }
        }
        for seed in 0..20 {
            check::<4>(seed, 12);
            check::<4>(seed, 2); // rank-deficient: None without damping
            check::<64>(seed, 100);
            check::<64>(seed, 40);
            check::<13>(seed, 30);
        }
    }

    #[test]
    fn prior_shrinks() {
        let mut ne = NormalEquations::<2>::new();
        ne.add(&[1.0, 0.0], -1.0, 1.0);
        ne.add(&[0.0, 1.0], -1.0, 1.0);
        ne.add_prior(&[0.0, 0.0], 1.0);
        let x = ne.solve_damped(0.0, 0.0).unwrap();
        assert!((x[0] - 0.5).abs() < 1e-6 && (x[1] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn huber() {
        let (l, g, w) = smooth_l1(0.01, 0.05);
        assert!((l - 0.001).abs() < 1e-9 && (g - 0.2).abs() < 1e-6 && (w - 20.0).abs() < 1e-4);
        let (l, g, _) = smooth_l1(-0.2, 0.05);
        assert!((l - 0.175).abs() < 1e-7 && g == -1.0);
    }
}
