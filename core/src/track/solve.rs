//! The two solves of each frame: the pose with the code fixed (Eq. 5, plus the optional
//! detection term of Eq. 7) and the code with the pose fixed (Eq. 6; Eq. 3 on the first frame).
//!
//! Losses are means, as in the public code: `mean smooth_l1(f(x, z))` over the frame's points
//! plus `gamma * mean ||x - nn(x)||^2` over the points with a history neighbour; the code adds
//! `lambda * mean(z^2)`. `Fast` runs Levenberg-Marquardt on those losses with IRLS weights
//! (smooth-L1's majoriser: `1 / delta` inside, `1 / |r|` outside) and accepts a step only if it
//! lowers the loss, so every returned pose or code was evaluated (the one driver,
//! [`levenberg_marquardt`], runs both). The paper preset's SGD loop is in `paper.rs`.
//!
//! The pose loss is a sum of terms, one function each, added in this order: the SDF term
//! ([`Tracker::add_sdf_term`], Eq. 5's first sum), the Chamfer term against the history
//! ([`Tracker::add_history_term`], Eq. 5's second), the detection term (Eq. 7,
//! [`add_detection_term`]), the public code's single-frame Chamfer terms
//! ([`Tracker::add_frame_chamfer_terms`]) and the ground term ([`Tracker::add_ground_term`]).
//!
//! Decoder passes are the cost, so none is repeated for values already computed: the
//! SDF-only phase builds the full-loss phase's SDF term at each pose it evaluates (the
//! handoff, [`PoseTerms::handoff`]), the solve keeps its SDF values as the frame's residuals
//! ([`PoseTerms::record`]), and the code solve takes its start's loss from the pass that
//! builds its system. Each of these gives the same bits as the pass it saves: a backward pass
//! gives the same SDF values as a forward one, summed in the same order.

use super::nearest::ByX;
use super::{residual_key, ObjectTransform, Tracker, FRAME_SET};
use crate::geometry::{wrap_angle, BoundingBox, Pose};
use crate::model::{SdfDecoder, SdfGrad, BLOCK};
use crate::optim::{levenberg_marquardt, smooth_l1, LmProblem, NormalEquations};
use crate::track::ground::GroundPlane;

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

impl PoseLinearisation {
    fn zero() -> Self {
        Self {
            loss: 0.0,
            chamfer: 0.0,
            grad: [0.0; 4],
            ne: NormalEquations::new(),
        }
    }

    /// Adds a weighted residual `r` with Jacobian row `j` to the system and `w_grad * j` to
    /// the gradient.
    fn add_row(&mut self, j: &[f32; 4], r: f32, w_system: f32, w_grad: f32) {
        self.ne.add(j, r, w_system);
        for (g, &jc) in self.grad.iter_mut().zip(j.iter()) {
            *g += w_grad * jc;
        }
    }
}

/// The terms of one pose phase besides those the configuration fixes.
#[derive(Clone, Copy)]
pub(crate) struct PoseTerms {
    /// With the Chamfer terms (the history's and the single-frame ones).
    chamfer: bool,
    /// SDF residuals beyond this (metres) count as a constant.
    outlier: f32,
    /// Whether the SDF term's Gauss-Newton rows are wanted. Without them the term takes
    /// forward passes of the decoder only (half the work of a backward pass) for the same
    /// loss, bit for bit: the solver's last candidate, whose system is never used.
    system: bool,
    /// Whether the SDF values are kept as the residuals (`Tracker::update_residuals` then
    /// reads them instead of passing the decoder again at the pose the solve ends on). The
    /// multi-start's other starts leave the first solve's residuals alone.
    record: bool,
    /// Also the next phase's SDF term, cut at this many metres, from the same decoder values
    /// (an SDF-only phase before a full-loss one), so the phase hands the next one its start
    /// and that start takes no decoder pass. The last candidate then takes a backward pass
    /// where a forward one would do: one forward pass fewer a solve.
    handoff: Option<f32>,
}

/// A pose the solver evaluated: its linearisation and, with [`PoseTerms::handoff`], the next
/// phase's SDF term there.
struct Evaluated {
    pose: Pose,
    lin: PoseLinearisation,
    handoff: Option<PoseLinearisation>,
}

/// Where the code solve takes its points from.
#[derive(Clone, Copy)]
pub(crate) enum CodePoints {
    /// The current scan's points at the current pose (first-frame fit, Eq. 3).
    Scan,
    /// The history, evenly subsampled to the frame capacity (adaptation, Eq. 6).
    History,
}

fn dot3(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The SDF term's constants at one pose phase: the points, `1 / n`, smooth-L1's width, the
/// cut (model units) and the constant loss beyond it.
struct SdfCut {
    n: usize,
    inv_n: f32,
    delta: f32,
    cut: f32,
    cut_loss: f32,
}

impl SdfCut {
    /// Adds one point's row (Jacobian `j()`, smooth-L1 value, slope and weight) to `lin`
    /// and its share of the loss to `loss`; beyond the cut, only the constant loss.
    fn add_point(
        &self,
        sdf: f32,
        j: &mut impl FnMut() -> [f32; 4],
        (l, dl, w): (f32, f32, f32),
        lin: &mut PoseLinearisation,
        loss: &mut f32,
    ) {
        if libm::fabsf(sdf) > self.cut {
            *loss += self.cut_loss * self.inv_n;
        } else {
            lin.add_row(&j(), sdf, w * self.inv_n, dl * self.inv_n);
            *loss += l * self.inv_n;
        }
    }

    /// One residual's share of the term's loss.
    fn loss(&self, v: f32) -> f32 {
        if libm::fabsf(v) > self.cut {
            self.cut_loss * self.inv_n
        } else {
            smooth_l1(v, self.delta).0 * self.inv_n
        }
    }
}

/// One single-frame Chamfer term's pairs: each point of `from` with its nearest in `to`
/// within `sqrt(max2)`. The residual is always (current point - other point), its Jacobian
/// the current point's: `forward` says `from` is the current frame's set.
fn chamfer_pairs<const C: usize>(
    from: &[[f32; 3]],
    to: &ByX<'_, C>,
    forward: bool,
    tf: &ObjectTransform,
    max2: f32,
) -> PairTerm {
    let mut term = PairTerm::new();
    for a in from {
        let Some(b) = to.nearest_within(a, max2) else {
            continue;
        };
        let (o, q) = if forward { (*a, b) } else { (b, *a) };
        term.add(&o, &q, &tf.jacobian(&o));
    }
    term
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

/// Eq. 7's detection term: `weight * |pose - detection|` over x, y, z and yaw (wrapped), its
/// system from IRLS weights `weight / |r|` (floored at 1 cm / 0.01 rad).
fn add_detection_term(pose: Pose, det: &BoundingBox, weight: f32, lin: &mut PoseLinearisation) {
    let target = det.pose.to_array();
    let cur = pose.to_array();
    for c in 0..4 {
        let mut r = cur.get(c).copied().unwrap_or(0.0) - target.get(c).copied().unwrap_or(0.0);
        if c == 3 {
            r = wrap_angle(r);
        }
        let mut j = [0.0f32; 4];
        if let Some(v) = j.get_mut(c) {
            *v = 1.0;
        }
        let a = libm::fabsf(r);
        let sign = if r > 0.0 {
            1.0
        } else if r < 0.0 {
            -1.0
        } else {
            0.0
        };
        lin.add_row(&j, r, weight / a.max(0.01), weight * sign);
        lin.loss += weight * a;
    }
}

impl<D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize>
    Tracker<'_, D, L, P, N, S>
{
    /// The terms of the final pose phase.
    fn fine_terms(&self, record: bool) -> PoseTerms {
        PoseTerms {
            chamfer: self.cfg.use_chamfer,
            outlier: self.cfg.sdf_outlier,
            system: true,
            record,
            handoff: None,
        }
    }

    #[cfg(test)]
    pub(crate) fn linearise_pose(
        &mut self,
        pose: Pose,
        detection: Option<&BoundingBox>,
    ) -> PoseLinearisation {
        let terms = self.fine_terms(false);
        self.pose_loss(pose, detection, terms).lin
    }

    /// The final phase's loss at `pose` as the solver's last candidate takes it (the SDF
    /// term from forward passes only).
    #[cfg(test)]
    pub(crate) fn pose_loss_only(&mut self, pose: Pose, detection: Option<&BoundingBox>) -> f32 {
        let terms = PoseTerms {
            system: false,
            ..self.fine_terms(false)
        };
        self.pose_loss(pose, detection, terms).lin.loss
    }

    /// The final phase's start at `pose` two ways: handed off by an SDF-only phase's
    /// evaluation there, and evaluated by the final phase itself.
    #[cfg(test)]
    pub(crate) fn handoff_and_own_start(
        &mut self,
        pose: Pose,
        detection: Option<&BoundingBox>,
    ) -> (PoseLinearisation, PoseLinearisation) {
        let fine = self.fine_terms(false);
        let coarse = PoseTerms {
            chamfer: false,
            outlier: f32::INFINITY,
            handoff: Some(fine.outlier),
            ..fine
        };
        let handed = self.pose_loss(pose, detection, coarse).handoff;
        let handed = self.pose_phase(pose, handed, detection, fine, 0).lin;
        (handed, self.pose_loss(pose, detection, fine).lin)
    }

    /// The pose loss at `pose`, term by term (see the module docs for the order).
    fn pose_loss(
        &mut self,
        pose: Pose,
        detection: Option<&BoundingBox>,
        terms: PoseTerms,
    ) -> Evaluated {
        let tf = ObjectTransform::new(pose, self.state.scale);
        let mut lin = PoseLinearisation::zero();
        let mut handoff = None;
        if self.cfg.use_shape_loss {
            if let Some(cut) = terms.handoff {
                let next = handoff.insert(PoseLinearisation::zero());
                self.add_sdf_term(
                    &tf,
                    terms.outlier,
                    terms.record,
                    &mut lin,
                    Some((cut, next)),
                );
            } else if terms.system {
                self.add_sdf_term(&tf, terms.outlier, terms.record, &mut lin, None);
            } else {
                lin.loss += self.sdf_loss(&tf, terms.outlier, terms.record);
            }
        }
        self.add_other_terms(&tf, detection, terms.chamfer, &mut lin);
        Evaluated { pose, lin, handoff }
    }

    /// The pose loss's terms after the SDF term, added to `lin` in their order.
    fn add_other_terms(
        &self,
        tf: &ObjectTransform,
        detection: Option<&BoundingBox>,
        chamfer: bool,
        lin: &mut PoseLinearisation,
    ) {
        let cfg = self.cfg;
        if chamfer && !self.history.is_empty() {
            self.add_history_term(tf, lin);
        }
        if let Some(det) = detection {
            add_detection_term(tf.pose, det, cfg.detection_weight, lin);
        }
        if chamfer && cfg.frame_chamfer {
            self.add_frame_chamfer_terms(tf, lin);
        }
        if let Some(g) = self
            .ground
            .filter(|_| cfg.ground_from_scan && cfg.ground_weight > 0.0)
        {
            self.add_ground_term(tf.pose, &g, lin);
        }
    }

    /// The SDF term's constants for residuals cut at `outlier` metres.
    fn sdf_cut(&self, outlier: f32) -> SdfCut {
        let n = self.n_points;
        let delta = self.cfg.sdf_delta;
        let cut = outlier * self.state.scale;
        SdfCut {
            n,
            inv_n: if n > 0 { 1.0 / n as f32 } else { 0.0 },
            delta,
            cut,
            cut_loss: smooth_l1(cut, delta).0,
        }
    }

    /// Eq. 5's SDF term: `mean smooth_l1(f(s T^-1 x, z))` over the scan's points, residuals
    /// beyond `outlier` metres counted as the constant loss at the cut. With `record`, the
    /// values are kept as the residuals at `tf`. With `also`, the same term cut at its
    /// distance is built into its linearisation from the same values (a handoff).
    fn add_sdf_term(
        &mut self,
        tf: &ObjectTransform,
        outlier: f32,
        record: bool,
        lin: &mut PoseLinearisation,
        also: Option<(f32, &mut PoseLinearisation)>,
    ) {
        let c = self.sdf_cut(outlier);
        let mut also = also.map(|(cut, next)| (self.sdf_cut(cut), next, 0.0f32));
        let mut obj = [[0.0f32; 3]; BLOCK];
        let mut mdl = [[0.0f32; 3]; BLOCK];
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }; BLOCK];
        let mut loss = 0.0f32;
        let pts = self.points.get(..c.n).unwrap_or(&[]);
        for (b, pc) in pts.chunks(BLOCK).enumerate() {
            let m = pc.len();
            for ((o, md), p) in obj.iter_mut().zip(mdl.iter_mut()).zip(pc.iter()) {
                *o = tf.object(p);
                *md = tf.model(o);
            }
            let (Some(mp), Some(op)) = (mdl.get(..m), out.get_mut(..m)) else {
                continue;
            };
            self.model
                .eval_grad(&self.prepared, mp, op, None, &mut self.scratch);
            if record {
                let kept = self.residuals.iter_mut().skip(b * BLOCK).take(m);
                for (r, g) in kept.zip(out.iter()) {
                    *r = g.sdf;
                }
            }
            let scale = self.state.scale;
            for (o, g) in obj.iter().zip(out.iter()).take(m) {
                // The Jacobian row, computed once and only for a point some cut keeps.
                let mut row = None;
                let mut j = || {
                    *row.get_or_insert_with(|| {
                        let a = tf.jacobian(o);
                        [0, 1, 2, 3].map(|k| a.get(k).map_or(0.0, |col| scale * dot3(&g.dp, col)))
                    })
                };
                let parts = smooth_l1(g.sdf, c.delta);
                c.add_point(g.sdf, &mut j, parts, lin, &mut loss);
                if let Some((ac, next, next_loss)) = also.as_mut() {
                    ac.add_point(g.sdf, &mut j, parts, next, next_loss);
                }
            }
        }
        lin.loss += loss;
        if let Some((_, next, next_loss)) = also {
            next.loss += next_loss;
        }
        if record {
            self.residuals_at = Some(residual_key(tf));
        }
    }

    /// [`Tracker::add_sdf_term`]'s loss alone, from forward passes: the same values summed in
    /// the same order, so the same bits.
    fn sdf_loss(&mut self, tf: &ObjectTransform, outlier: f32, record: bool) -> f32 {
        let c = self.sdf_cut(outlier);
        let mut mdl = [[0.0f32; 3]; BLOCK];
        let mut sdf = [0.0f32; BLOCK];
        let mut loss = 0.0f32;
        let pts = self.points.get(..c.n).unwrap_or(&[]);
        for (b, pc) in pts.chunks(BLOCK).enumerate() {
            let m = pc.len();
            for (md, p) in mdl.iter_mut().zip(pc.iter()) {
                *md = tf.model(&tf.object(p));
            }
            let (Some(mp), Some(sp)) = (mdl.get(..m), sdf.get_mut(..m)) else {
                continue;
            };
            self.model.eval(&self.prepared, mp, sp);
            if record {
                let kept = self.residuals.iter_mut().skip(b * BLOCK).take(m);
                for (r, &v) in kept.zip(sdf.iter()) {
                    *r = v;
                }
            }
            for &v in sdf.iter().take(m) {
                loss += c.loss(v);
            }
        }
        if record {
            self.residuals_at = Some(residual_key(tf));
        }
        loss
    }

    /// Eq. 5's Chamfer term: `gamma * mean |x - nn(x)|^2` over the scan's points with a
    /// history neighbour within `chamfer_max_dist`.
    fn add_history_term(&self, tf: &ObjectTransform, lin: &mut PoseLinearisation) {
        let cfg = self.cfg;
        let mut term = PairTerm::new();
        for p in self.points.iter().take(self.n_points) {
            let o = tf.object(p);
            if let Some(q) = self.history.nearest(o, cfg.chamfer_max_dist) {
                term.add(&o, &q, &tf.jacobian(&o));
            }
        }
        if term.add_to(cfg.chamfer_weight, &mut lin.ne, &mut lin.grad) {
            let mean = term.sum / term.matched as f32;
            lin.chamfer += mean;
            lin.loss += cfg.chamfer_weight * mean;
        }
    }

    /// The public code's single-frame Chamfer terms: the current points (object frame at
    /// `tf`) against the previous and the first frame's points, both directions, each a mean
    /// of squared offsets over the pairs within `chamfer_max_dist`, weighted by
    /// `chamfer_weight`. `lin.chamfer` gains the mean of the four means.
    fn add_frame_chamfer_terms(&self, tf: &ObjectTransform, lin: &mut PoseLinearisation) {
        let cfg = self.cfg;
        let n = self.n_points;
        let mut cur = [[0.0f32; 3]; P];
        for (o, p) in cur.iter_mut().zip(self.points.iter()).take(n) {
            *o = tf.object(p);
        }
        let cur = cur.get(..n).unwrap_or(&[]);
        let max2 = cfg.chamfer_max_dist * cfg.chamfer_max_dist;
        let (mut loss, mut means) = (0.0f32, 0.0f32);
        let cur_by_x = ByX::<P>::new(cur);
        for set in [&self.prev_set, &self.first_set] {
            let other = set.points();
            let other_by_x = ByX::<FRAME_SET>::new(other);
            for forward in [true, false] {
                let term = if forward {
                    chamfer_pairs(cur, &other_by_x, true, tf, max2)
                } else {
                    chamfer_pairs(other, &cur_by_x, false, tf, max2)
                };
                let mut term = term;
                if term.add_to(cfg.chamfer_weight, &mut lin.ne, &mut lin.grad) {
                    let (sum, matched) = (term.sum, term.matched as f32);
                    loss += cfg.chamfer_weight * sum / matched;
                    means += 0.25 * sum / matched;
                }
            }
        }
        lin.loss += loss;
        lin.chamfer += means;
    }

    /// The box bottom rests on the scan's ground `g` at the first frame's offset: a
    /// smooth-L1 of the height gap, weighted by `ground_weight`.
    fn add_ground_term(&self, pose: Pose, g: &GroundPlane, lin: &mut PoseLinearisation) {
        let cfg = self.cfg;
        let scale = self.state.scale;
        let bottom = pose.z - 0.5 * self.state.size[2] - self.ground_offset;
        let r = (bottom - g.height(pose.x, pose.y)) * scale;
        let (l, dl, w) = smooth_l1(r, cfg.sdf_delta);
        let j = [-g.gx, -g.gy, 1.0, 0.0].map(|v| v * scale);
        lin.add_row(&j, r, w * cfg.ground_weight, cfg.ground_weight * dl);
        lin.loss += cfg.ground_weight * l;
    }

    /// Levenberg-Marquardt on the pose, SDF-only iterations first; returns (pose, iterations,
    /// Chamfer loss, final loss). With `record`, the SDF values of each pose tried are kept as
    /// the residuals (see [`PoseTerms`]).
    pub(super) fn solve_pose_lm(
        &mut self,
        start: Pose,
        detection: Option<&BoundingBox>,
        record: bool,
    ) -> (Pose, u16, f32, f32) {
        let fine = self.fine_terms(record);
        let (mut pose, mut handoff, mut iters) = (start, None, 0);
        if self.cfg.use_shape_loss && self.cfg.coarse_iters > 0 {
            let coarse = PoseTerms {
                chamfer: false,
                outlier: f32::INFINITY,
                system: true,
                record,
                handoff: Some(fine.outlier),
            };
            let end = self.pose_phase(pose, None, detection, coarse, self.cfg.coarse_iters);
            (pose, handoff) = (end.pose, end.handoff);
            iters += self.cfg.coarse_iters;
        }
        let end = self.pose_phase(pose, handoff, detection, fine, self.cfg.pose_iters);
        (
            end.pose,
            iters + self.cfg.pose_iters,
            end.lin.chamfer,
            end.lin.loss,
        )
    }

    /// One pose phase: `iters` LM iterations on the loss with `terms`, from `start`, whose
    /// SDF term `handoff` already holds when the phase before built it.
    fn pose_phase(
        &mut self,
        start: Pose,
        handoff: Option<PoseLinearisation>,
        detection: Option<&BoundingBox>,
        terms: PoseTerms,
        iters: u16,
    ) -> Evaluated {
        let current = match handoff {
            Some(mut lin) => {
                let tf = ObjectTransform::new(start, self.state.scale);
                self.add_other_terms(&tf, detection, terms.chamfer, &mut lin);
                Evaluated {
                    pose: start,
                    lin,
                    handoff: None,
                }
            }
            None => self.pose_loss(start, detection, terms),
        };
        let damping = self.cfg.lm_damping;
        let mut fit = PoseFit {
            current,
            candidate: None,
            tracker: self,
            detection,
            terms,
        };
        levenberg_marquardt(&mut fit, damping, iters);
        fit.current
    }

    /// The `i`-th of `count` code-fit points, in the model frame.
    fn code_point(
        &self,
        src: CodePoints,
        tf: &ObjectTransform,
        i: usize,
        count: usize,
    ) -> [f32; 3] {
        match src {
            CodePoints::Scan => self
                .points
                .get(i)
                .map_or([0.0; 3], |p| tf.model(&tf.object(p))),
            CodePoints::History => {
                let len = self.history.len();
                let idx = (i * len).checked_div(count).unwrap_or(0);
                self.history.point(idx).map_or([0.0; 3], |o| tf.model(&o))
            }
        }
    }

    fn code_point_count(&self, src: CodePoints) -> usize {
        match src {
            CodePoints::Scan => self.n_points,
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
        tf: &ObjectTransform,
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
                *b = self.code_point(src, tf, start + k, count);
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
        if self.anchored_prior() {
            let anchor = self.cfg.code_reg_anchor;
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

    /// The Gauss-Newton system of the code loss at the current code, and that loss: the
    /// values [`Tracker::code_loss`] sums, in its order, so the same bits.
    pub(crate) fn linearise_code(
        &mut self,
        src: CodePoints,
        tf: &ObjectTransform,
        ne: &mut NormalEquations<L>,
    ) -> f32 {
        *ne = NormalEquations::new();
        let count = self.code_point_count(src);
        let inv = if count > 0 { 1.0 / count as f32 } else { 0.0 };
        let mut block = [[0.0f32; 3]; BLOCK];
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }; BLOCK];
        let mut dz = [[0.0f32; L]; BLOCK];
        let mut loss = 0.0f32;
        let mut start = 0;
        while start < count {
            let m = (count - start).min(BLOCK);
            for (k, b) in block.iter_mut().enumerate().take(m) {
                *b = self.code_point(src, tf, start + k, count);
            }
            if let (Some(bp), Some(op), Some(dp)) =
                (block.get(..m), out.get_mut(..m), dz.get_mut(..m))
            {
                self.model
                    .eval_grad(&self.prepared, bp, op, Some(dp), &mut self.scratch);
            }
            for (g, j) in out.iter().zip(dz.iter()).take(m) {
                let (l, _, w) = smooth_l1(g.sdf, self.cfg.sdf_delta);
                ne.add(j, g.sdf, w * inv);
                loss += l * inv;
            }
            start += m;
        }
        if self.anchored_prior() {
            // IRLS of the smooth absolute values: each component its own weighted residual.
            let anchor = self.cfg.code_reg_anchor;
            let inv_l = 1.0 / L as f32;
            for k in 0..L {
                let v = self.state.code.get(k).copied().unwrap_or(0.0);
                let v0 = self.first_code.get(k).copied().unwrap_or(0.0);
                let mut j = [0.0f32; L];
                if let Some(e) = j.get_mut(k) {
                    *e = 1.0;
                }
                let (_, _, w_abs) = smooth_l1(v, CODE_L1_DELTA);
                let (_, _, w_anc) = smooth_l1(v - v0, CODE_L1_DELTA);
                ne.add(&j, v, self.cfg.code_reg_abs * w_abs * inv_l);
                ne.add(&j, v - v0, anchor * w_anc * inv_l);
            }
        } else if self.cfg.use_regulariser && L > 0 {
            ne.add_prior(&self.state.code, 2.0 * self.cfg.code_reg / L as f32);
        }
        loss + self.code_prior(&self.state.code)
    }

    /// `lm_iters` LM iterations on the code at the current pose.
    fn solve_code(&mut self, src: CodePoints, lm_iters: u16) {
        let tf = ObjectTransform::new(self.state.pose, self.state.scale);
        let damping = self.cfg.lm_damping;
        let mut fit = CodeFit {
            candidate: None,
            tracker: self,
            src,
            tf,
        };
        levenberg_marquardt(&mut fit, damping, lm_iters);
    }

    /// Whether the code prior is the guarded adaptation's (anchored to the first frame's
    /// code) rather than `code_reg mean(z^2)`. The first frame's fit (Eq. 3) always takes the
    /// latter: there is no anchor yet, and the guarded prior's `mean|z|` alone would hold the
    /// first code near zero, the mean shape, however many points say otherwise.
    fn anchored_prior(&self) -> bool {
        self.cfg.use_regulariser && self.cfg.guarded_adaptation && self.frame_index > 0 && L > 0
    }

    /// Eq. 3: the first frame's code from the scan's points in the given box.
    pub(super) fn fit_code_to_scan(&mut self) {
        self.solve_code(CodePoints::Scan, self.cfg.init_code_iters);
    }

    /// Eq. 6: the code adapted to the whole history at the current pose.
    pub(super) fn adapt_code(&mut self) {
        self.solve_code(CodePoints::History, self.cfg.code_iters);
    }
}

/// The pose solve as an [`LmProblem`]: the current pose and candidate with their
/// linearisations (a pose's loss and system come from one pass over the points).
struct PoseFit<'t, 'd, T> {
    tracker: &'t mut T,
    detection: Option<&'d BoundingBox>,
    terms: PoseTerms,
    current: Evaluated,
    candidate: Option<Evaluated>,
}

impl<D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize> LmProblem<4>
    for PoseFit<'_, '_, Tracker<'_, D, L, P, N, S>>
{
    fn linearise(&mut self, ne: &mut NormalEquations<4>) -> f32 {
        ne.clone_from(&self.current.lin.ne);
        self.current.lin.loss
    }

    fn try_step(&mut self, step: &[f32; 4], last: bool) -> f32 {
        let pose = self.current.pose.offset(*step);
        let terms = PoseTerms {
            system: !last,
            ..self.terms
        };
        let candidate = self.tracker.pose_loss(pose, self.detection, terms);
        let loss = candidate.lin.loss;
        self.candidate = Some(candidate);
        loss
    }

    fn accept(&mut self) {
        if let Some(c) = self.candidate.take() {
            self.current = c;
        }
    }
}

/// The code solve as an [`LmProblem`]: the tracker's code is the current estimate; the
/// candidate `C` (the code and its prepared decoder input) is kept so an accepted step is not
/// prepared twice.
struct CodeFit<'t, T, C> {
    tracker: &'t mut T,
    src: CodePoints,
    tf: ObjectTransform,
    candidate: Option<C>,
}

impl<D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize> LmProblem<L>
    for CodeFit<'_, Tracker<'_, D, L, P, N, S>, ([f32; L], D::Prepared)>
{
    fn linearise(&mut self, ne: &mut NormalEquations<L>) -> f32 {
        self.tracker.linearise_code(self.src, &self.tf, ne)
    }

    fn try_step(&mut self, step: &[f32; L], _last: bool) -> f32 {
        let mut z = self.tracker.state.code;
        for (t, &s) in z.iter_mut().zip(step.iter()) {
            *t += s;
        }
        let prep = self.tracker.model.prepare(&z);
        let loss = self.tracker.code_loss(self.src, &self.tf, &z, &prep);
        self.candidate = Some((z, prep));
        loss
    }

    fn accept(&mut self) {
        if let Some((z, prep)) = self.candidate.take() {
            self.tracker.state.code = z;
            self.tracker.prepared = prep;
            self.tracker.residuals_at = None;
        }
    }
}
