//! The two solves of each frame: the pose with the code fixed (Eq. 5, plus the optional
//! detection term of Eq. 7) and the code with the pose fixed (Eq. 6; Eq. 3 on the first frame).
//!
//! Losses are means, as in the public code: `mean smooth_l1(f(x, z))` over the frame's points
//! plus `gamma * mean ||x - nn(x)||^2` over the points with a history neighbour; the code adds
//! `lambda * mean(z^2)`. `Fast` runs Levenberg-Marquardt on those losses with IRLS weights
//! (smooth-L1's majoriser: `1 / delta` inside, `1 / |r|` outside) and accepts a step only if it
//! lowers the loss, so every returned pose or code was evaluated; `Paper` runs plain SGD.

use super::{Frame, Tracker};
use crate::geometry::{wrap_angle, BoundingBox, Pose};
use crate::model::{SdfDecoder, SdfGrad, BLOCK};
use crate::optim::{smooth_l1, NormalEquations};

/// Damping never falls below this, nor rises above its inverse.
const MIN_DAMPING: f32 = 1e-7;
/// Absolute diagonal regularisation of the normal equations.
const DIAG_EPS: f32 = 1e-9;

/// Loss, gradient and Gauss-Newton system of the pose loss at one pose.
pub(crate) struct PoseLinearisation {
    pub loss: f32,
    pub chamfer: f32,
    /// The gradient, from the same Jacobian rows as `ne`: the finite-difference test checks
    /// it, and so the system the solver uses.
    #[cfg_attr(not(test), allow(dead_code))]
    pub grad: [f32; 4],
    pub ne: NormalEquations<4>,
}

/// Where the code solve takes its points from.
#[derive(Clone, Copy)]
pub(crate) enum CodePoints {
    /// The current frame's points at the current pose (first-frame fit, Eq. 3).
    Frame,
    /// The history, evenly subsampled to the frame capacity (adaptation, Eq. 6).
    History,
}

fn dot3(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The nearest of `pts` to `p` within squared distance `max2` (the first of equals).
pub(crate) fn nearest_within(pts: &[[f32; 3]], p: &[f32; 3], max2: f32) -> Option<[f32; 3]> {
    let mut best = max2;
    let mut hit = None;
    for q in pts {
        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        // Adding non-negative terms never lowers a rounded sum, so a first term already at
        // `best` rules the point out: the same answer as the full sum, cheaper.
        let dx2 = d[0] * d[0];
        if dx2 >= best {
            continue;
        }
        let d2 = dx2 + d[1] * d[1] + d[2] * d[2];
        if d2 < best {
            best = d2;
            hit = Some(*q);
        }
    }
    hit
}

/// Smoothing width of the guarded regulariser's absolute values (code units).
const CODE_L1_DELTA: f32 = 0.01;

/// One Chamfer term as its pairs are summed: the normal equations and gradient of the
/// squared offsets `|o - q|^2` of the matched pairs, their sum and count.
struct PairTerm {
    sys: NormalEquations<4>,
    grad: [f32; 4],
    sum: f32,
    matched: u32,
}

impl PairTerm {
    fn new() -> Self {
        Self {
            sys: NormalEquations::new(),
            grad: [0.0; 4],
            sum: 0.0,
            matched: 0,
        }
    }

    /// Adds the pair's residual `o - q`; `jac` holds the columns of d(o)/d(x, y, z, yaw).
    fn add(&mut self, o: &[f32; 3], q: &[f32; 3], jac: &[[f32; 3]; 4]) {
        self.matched += 1;
        for axis in 0..3 {
            let e = o.get(axis).copied().unwrap_or(0.0) - q.get(axis).copied().unwrap_or(0.0);
            let j = [0, 1, 2, 3].map(|c| {
                jac.get(c)
                    .and_then(|col| col.get(axis))
                    .copied()
                    .unwrap_or(0.0)
            });
            self.sys.add(&j, e, 2.0);
            for (gr, &jc) in self.grad.iter_mut().zip(j.iter()) {
                *gr += 2.0 * e * jc;
            }
            self.sum += e * e;
        }
    }

    /// Adds the mean over the pairs, times `weight`, to `ne` and `grad`; false (nothing
    /// added) when no pair matched.
    fn add_to(&mut self, weight: f32, ne: &mut NormalEquations<4>, grad: &mut [f32; 4]) -> bool {
        if self.matched == 0 {
            return false;
        }
        let w = weight / self.matched as f32;
        self.sys.scale(w);
        ne.add_system(&self.sys);
        for (g, &gc) in grad.iter_mut().zip(self.grad.iter()) {
            *g += w * gc;
        }
        true
    }
}

impl<D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize>
    Tracker<'_, D, L, P, N, S>
{
    #[cfg(test)]
    pub(crate) fn linearise_pose(
        &mut self,
        pose: Pose,
        detection: Option<&BoundingBox>,
    ) -> PoseLinearisation {
        let cfg = self.cfg;
        self.linearise_pose_with(pose, detection, cfg.use_chamfer, cfg.sdf_outlier)
    }

    /// The pose loss with or without the Chamfer term, SDF residuals beyond `outlier` metres
    /// counted as a constant.
    fn linearise_pose_with(
        &mut self,
        pose: Pose,
        detection: Option<&BoundingBox>,
        chamfer: bool,
        outlier: f32,
    ) -> PoseLinearisation {
        let frame = Frame::new(pose, self.state.scale);
        let cfg = self.cfg;
        let n = self.n_points;
        let mut ne = NormalEquations::<4>::new();
        let mut grad = [0.0f32; 4];
        let mut history_term = PairTerm::new();
        let mut sdf_loss = 0.0f32;
        let inv_n = if n > 0 { 1.0 / n as f32 } else { 0.0 };
        let use_chamfer = chamfer && !self.history.is_empty();
        let cut = outlier * self.state.scale;
        let cut_loss = smooth_l1(cut, cfg.sdf_delta).0;
        let mut obj = [[0.0f32; 3]; BLOCK];
        let mut mdl = [[0.0f32; 3]; BLOCK];
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }; BLOCK];
        let pts = self.points.get(..n).unwrap_or(&[]);
        for pc in pts.chunks(BLOCK) {
            let m = pc.len();
            for ((o, md), p) in obj.iter_mut().zip(mdl.iter_mut()).zip(pc.iter()) {
                *o = frame.object(p);
                *md = frame.model(o);
            }
            if cfg.use_shape_loss {
                let (Some(mp), Some(op)) = (mdl.get(..m), out.get_mut(..m)) else {
                    continue;
                };
                self.model
                    .eval_grad(&self.prepared, mp, op, None, &mut self.scratch);
            }
            for (o, g) in obj.iter().zip(out.iter()).take(m) {
                let a = frame.jacobian(o);
                if cfg.use_shape_loss && libm::fabsf(g.sdf) > cut {
                    sdf_loss += cut_loss * inv_n;
                } else if cfg.use_shape_loss {
                    let (l, dl, w) = smooth_l1(g.sdf, cfg.sdf_delta);
                    let j = [0, 1, 2, 3].map(|c| {
                        a.get(c)
                            .map_or(0.0, |col| self.state.scale * dot3(&g.dp, col))
                    });
                    ne.add(&j, g.sdf, w * inv_n);
                    for (gr, &jc) in grad.iter_mut().zip(j.iter()) {
                        *gr += dl * inv_n * jc;
                    }
                    sdf_loss += l * inv_n;
                }
                if use_chamfer {
                    if let Some(q) = self.history.nearest(*o, cfg.chamfer_max_dist) {
                        history_term.add(o, &q, &a);
                    }
                }
            }
        }
        let mut loss = sdf_loss;
        let mut chamfer_mean = 0.0;
        if history_term.add_to(cfg.chamfer_weight, &mut ne, &mut grad) {
            chamfer_mean = history_term.sum / history_term.matched as f32;
            loss += cfg.chamfer_weight * chamfer_mean;
        }
        if let Some(det) = detection {
            let target = det.pose.to_array();
            let cur = pose.to_array();
            for c in 0..4 {
                let mut r =
                    cur.get(c).copied().unwrap_or(0.0) - target.get(c).copied().unwrap_or(0.0);
                if c == 3 {
                    r = wrap_angle(r);
                }
                let mut j = [0.0f32; 4];
                if let Some(v) = j.get_mut(c) {
                    *v = 1.0;
                }
                let a = libm::fabsf(r);
                ne.add(&j, r, cfg.detection_weight / a.max(0.01));
                if let Some(g) = grad.get_mut(c) {
                    *g += cfg.detection_weight
                        * if r > 0.0 {
                            1.0
                        } else if r < 0.0 {
                            -1.0
                        } else {
                            0.0
                        };
                }
                loss += cfg.detection_weight * a;
            }
        }
        if chamfer && cfg.frame_chamfer {
            let (l, c) = self.frame_chamfer_terms(&frame, &mut ne, &mut grad);
            loss += l;
            chamfer_mean += c;
        }
        if let Some(g) = self
            .ground
            .filter(|_| cfg.ground_from_scan && cfg.ground_weight > 0.0)
        {
            // The box bottom rests on the ground at the first frame's offset.
            let bottom = pose.z - 0.5 * self.state.size[2] - self.ground_offset;
            let r = (bottom - g.height(pose.x, pose.y)) * self.state.scale;
            let (l, dl, w) = smooth_l1(r, cfg.sdf_delta);
            let j = [-g.gx, -g.gy, 1.0, 0.0].map(|v| v * self.state.scale);
            ne.add(&j, r, w * cfg.ground_weight);
            for (gr, &jc) in grad.iter_mut().zip(j.iter()) {
                *gr += cfg.ground_weight * dl * jc;
            }
            loss += cfg.ground_weight * l;
        }
        PoseLinearisation {
            loss,
            chamfer: chamfer_mean,
            grad,
            ne,
        }
    }

    /// The public code's single-frame Chamfer terms: the current points (object frame at
    /// `frame`) against the previous and the first frame's points, both directions, each a
    /// mean of squared offsets over the pairs within `chamfer_max_dist`, weighted by
    /// `chamfer_weight`. Adds to `ne` and `grad`; returns (loss, mean of the four means).
    fn frame_chamfer_terms(
        &self,
        frame: &Frame,
        ne: &mut NormalEquations<4>,
        grad: &mut [f32; 4],
    ) -> (f32, f32) {
        let cfg = self.cfg;
        let n = self.n_points;
        let mut cur = [[0.0f32; 3]; P];
        for (o, p) in cur.iter_mut().zip(self.points.iter()).take(n) {
            *o = frame.object(p);
        }
        let cur = cur.get(..n).unwrap_or(&[]);
        let max2 = cfg.chamfer_max_dist * cfg.chamfer_max_dist;
        let (mut loss, mut means) = (0.0f32, 0.0f32);
        for set in [&self.prev_set, &self.first_set] {
            let other = set.points();
            for forward in [true, false] {
                let mut term = PairTerm::new();
                let (from, to) = if forward { (cur, other) } else { (other, cur) };
                for a in from {
                    let Some(b) = nearest_within(to, a, max2) else {
                        continue;
                    };
                    // The residual is always (current point - other point); its Jacobian is
                    // the current point's.
                    let (o, q) = if forward { (*a, b) } else { (b, *a) };
                    term.add(&o, &q, &frame.jacobian(&o));
                }
                if term.add_to(cfg.chamfer_weight, ne, grad) {
                    let (sum, matched) = (term.sum, term.matched as f32);
                    loss += cfg.chamfer_weight * sum / matched;
                    means += 0.25 * sum / matched;
                }
            }
        }
        (loss, means)
    }

    /// Levenberg-Marquardt on the pose, SDF-only iterations first; returns (pose, iterations,
    /// Chamfer loss, final loss).
    pub(super) fn solve_pose_lm(
        &mut self,
        start: Pose,
        detection: Option<&BoundingBox>,
    ) -> (Pose, u16, f32, f32) {
        let (mut pose, mut iters) = (start, 0);
        if self.cfg.use_shape_loss && self.cfg.coarse_iters > 0 {
            let (p, i, _, _) = self.lm_phase(
                start,
                detection,
                false,
                f32::INFINITY,
                self.cfg.coarse_iters,
            );
            pose = p;
            iters += i;
        }
        let (p, i, chamfer, loss) = self.lm_phase(
            pose,
            detection,
            self.cfg.use_chamfer,
            self.cfg.sdf_outlier,
            self.cfg.pose_iters,
        );
        (p, iters + i, chamfer, loss)
    }

    fn lm_phase(
        &mut self,
        start: Pose,
        detection: Option<&BoundingBox>,
        chamfer: bool,
        outlier: f32,
        max_iters: u16,
    ) -> (Pose, u16, f32, f32) {
        let mut best = start;
        let mut lin = self.linearise_pose_with(best, detection, chamfer, outlier);
        let mut mu = self.cfg.lm_damping;
        let mut iters = 0;
        for _ in 0..max_iters {
            iters += 1;
            let Some(step) = lin.ne.solve_damped(mu, DIAG_EPS) else {
                mu = (mu * 10.0).min(1.0 / MIN_DAMPING);
                continue;
            };
            let trial = best.offset(step);
            let cand = self.linearise_pose_with(trial, detection, chamfer, outlier);
            if cand.loss < lin.loss {
                best = trial;
                lin = cand;
                mu = (mu * 0.3).max(MIN_DAMPING);
            } else {
                mu = (mu * 10.0).min(1.0 / MIN_DAMPING);
            }
        }
        (best, iters, lin.chamfer, lin.loss)
    }

    /// The `i`-th of `count` code-fit points, in the model frame.
    fn code_point(&self, src: CodePoints, frame: &Frame, i: usize, count: usize) -> [f32; 3] {
        match src {
            CodePoints::Frame => self
                .points
                .get(i)
                .map_or([0.0; 3], |p| frame.model(&frame.object(p))),
            CodePoints::History => {
                let len = self.history.len();
                let idx = (i * len).checked_div(count).unwrap_or(0);
                self.history
                    .point(idx)
                    .map_or([0.0; 3], |o| frame.model(&o))
            }
        }
    }

    fn code_point_count(&self, src: CodePoints) -> usize {
        match src {
            CodePoints::Frame => self.n_points,
            CodePoints::History => self
                .history
                .len()
                .min(P)
                .min(usize::from(self.cfg.max_points)),
        }
    }

    /// The code loss at `z` (prepared as `prep`), forward passes only.
    pub(crate) fn code_loss(
        &self,
        src: CodePoints,
        frame: &Frame,
        z: &[f32; L],
        prep: &D::Prepared,
    ) -> f32 {
        let count = self.code_point_count(src);
        let inv = if count > 0 { 1.0 / count as f32 } else { 0.0 };
        let mut block = [[0.0f32; 3]; BLOCK];
        let mut vals = [0.0f32; BLOCK];
        let mut loss = 0.0f32;
        let mut start = 0;
        while start < count {
            let m = (count - start).min(BLOCK);
            for (k, b) in block.iter_mut().enumerate().take(m) {
                *b = self.code_point(src, frame, start + k, count);
            }
            self.model
                .eval(prep, block.get(..m).unwrap_or(&[]), &mut vals);
            for &v in vals.iter().take(m) {
                loss += smooth_l1(v, self.cfg.sdf_delta).0 * inv;
            }
            start += m;
        }
        loss + self.code_prior(z)
    }

    fn code_prior(&self, z: &[f32; L]) -> f32 {
        if self.cfg.use_regulariser && self.cfg.guarded_adaptation && L > 0 {
            let anchor = self.anchor_weight();
            let mut sum = 0.0f32;
            for (&v, &v0) in z.iter().zip(self.first_code.iter()) {
                sum += self.cfg.code_reg_abs * smooth_l1(v, CODE_L1_DELTA).0;
                sum += anchor * smooth_l1(v - v0, CODE_L1_DELTA).0;
            }
            sum / L as f32
        } else if self.cfg.use_regulariser && L > 0 {
            let sq: f32 = z.iter().map(|v| v * v).sum();
            self.cfg.code_reg * sq / L as f32
        } else {
            0.0
        }
    }

    /// Gauss-Newton system (or, for SGD, the gradient in `ne.b`, negated) of the code loss.
    fn linearise_code(
        &mut self,
        src: CodePoints,
        frame: &Frame,
        ne: &mut NormalEquations<L>,
        want_system: bool,
    ) {
        *ne = NormalEquations::new();
        let count = self.code_point_count(src);
        let inv = if count > 0 { 1.0 / count as f32 } else { 0.0 };
        let mut block = [[0.0f32; 3]; BLOCK];
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }; BLOCK];
        let mut dz = [[0.0f32; L]; BLOCK];
        let mut start = 0;
        while start < count {
            let m = (count - start).min(BLOCK);
            for (k, b) in block.iter_mut().enumerate().take(m) {
                *b = self.code_point(src, frame, start + k, count);
            }
            if let (Some(bp), Some(op), Some(dp)) =
                (block.get(..m), out.get_mut(..m), dz.get_mut(..m))
            {
                self.model
                    .eval_grad(&self.prepared, bp, op, Some(dp), &mut self.scratch);
            }
            for (g, j) in out.iter().zip(dz.iter()).take(m) {
                let (_, dl, w) = smooth_l1(g.sdf, self.cfg.sdf_delta);
                if want_system {
                    ne.add(j, g.sdf, w * inv);
                } else {
                    for (b, &jk) in ne.b.iter_mut().zip(j.iter()) {
                        *b -= dl * inv * jk;
                    }
                }
            }
            start += m;
        }
        if self.cfg.use_regulariser && self.cfg.guarded_adaptation && L > 0 {
            // IRLS of the smooth absolute values: each component its own weighted residual.
            let anchor = self.anchor_weight();
            let inv_l = 1.0 / L as f32;
            for k in 0..L {
                let v = self.state.code.get(k).copied().unwrap_or(0.0);
                let v0 = self.first_code.get(k).copied().unwrap_or(0.0);
                let mut j = [0.0f32; L];
                if let Some(e) = j.get_mut(k) {
                    *e = 1.0;
                }
                let (_, d_abs, w_abs) = smooth_l1(v, CODE_L1_DELTA);
                let (_, d_anc, w_anc) = smooth_l1(v - v0, CODE_L1_DELTA);
                if want_system {
                    ne.add(&j, v, self.cfg.code_reg_abs * w_abs * inv_l);
                    ne.add(&j, v - v0, anchor * w_anc * inv_l);
                } else if let Some(b) = ne.b.get_mut(k) {
                    *b -= (self.cfg.code_reg_abs * d_abs + anchor * d_anc) * inv_l;
                }
            }
        } else if self.cfg.use_regulariser && L > 0 {
            let w = 2.0 * self.cfg.code_reg / L as f32;
            if want_system {
                ne.add_prior(&self.state.code, w);
            } else {
                for (b, &zk) in ne.b.iter_mut().zip(self.state.code.iter()) {
                    *b -= w * zk;
                }
            }
        }
    }

    fn solve_code(&mut self, src: CodePoints, lm_iters: u16) {
        let frame = Frame::new(self.state.pose, self.state.scale);
        let mut ne = NormalEquations::<L>::new();
        let mut loss = self.code_loss(src, &frame, &self.state.code, &self.prepared);
        let mut mu = self.cfg.lm_damping;
        let mut stale = true;
        for _ in 0..lm_iters {
            if stale {
                self.linearise_code(src, &frame, &mut ne, true);
                stale = false;
            }
            let Some(step) = ne.solve_damped(mu, DIAG_EPS) else {
                mu = (mu * 10.0).min(1.0 / MIN_DAMPING);
                continue;
            };
            let mut trial = self.state.code;
            for (t, &s) in trial.iter_mut().zip(step.iter()) {
                *t += s;
            }
            let prep = self.model.prepare(&trial);
            let cand = self.code_loss(src, &frame, &trial, &prep);
            if cand < loss {
                self.state.code = trial;
                self.prepared = prep;
                loss = cand;
                stale = true;
                mu = (mu * 0.3).max(MIN_DAMPING);
            } else {
                mu = (mu * 10.0).min(1.0 / MIN_DAMPING);
            }
        }
    }

    /// The anchor term's weight: none before the first frame's code exists.
    fn anchor_weight(&self) -> f32 {
        if self.frame == 0 {
            0.0
        } else {
            self.cfg.code_reg_anchor
        }
    }

    /// Eq. 3: the first frame's code from the points in the given box.
    pub(super) fn fit_code_to_frame(&mut self, _frame: &Frame) {
        self.solve_code(CodePoints::Frame, self.cfg.init_code_iters);
    }

    /// Eq. 6: the code adapted to the whole history at the current pose.
    pub(super) fn adapt_code(&mut self) {
        self.solve_code(CodePoints::History, self.cfg.code_iters);
    }
}
