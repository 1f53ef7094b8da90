//! The `paper` preset: the tracking loop of the paper's public code (its `waymo`
//! configuration), step for step, as `docs/paper-preset.md` specifies it.
//!
//! Nothing of sdftrack's own tracker is used here: no ground handling, no history voxels, no
//! Levenberg-Marquardt. Each frame fits the code to the aggregated points (SGD), then solves
//! a relative pose `(t, r)` from zero by SGD with the public code's learning-rate schedule
//! and adaptive rule, on the smooth-L1 SDF term, three Chamfer terms and the motion
//! consistency term. Every gradient is written out by hand;
//! `tests/py/paper_reference.py` computes the same loop with PyTorch's autograd and CI
//! compares the poses.
//!
//! # Memory
//! A [`PaperTracker`] is 488,088 bytes (the sets below, fixed capacities): a host-sized
//! tracker, to be kept in a `Box`. Random draws come from one seeded stream, so a run is
//! reproducible bit for bit.

use super::register::procrustes_step;
use super::{FrameResult, Health, ObjectState, ObjectTransform, TrackerConfig};
use crate::geometry::{wrap_angle, BoundingBox, Pose};
use crate::model::{SdfDecoder, SdfGrad, BLOCK};
use crate::optim::smooth_l1;
use crate::rng::SplitMix64;

/// Seed of the tracklet's stream of draws.
pub const SEED: u64 = 0x5EED_7A9E_0000_0001;
/// Points of a set that enter a loss (the public code's 2000).
pub const DRAW: usize = 2000;
/// Points kept of the first frame (`init`) and of the previous frame (`prev`).
pub const FRAME_CAP: usize = 4096;
/// Points kept of the aggregated frames (`agg`).
pub const AGG_CAP: usize = 8192;
/// Points per side of the frame-1 registration.
pub const REG_CAP: usize = 1000;

/// Sets with fewer points take no part (the public code's 10).
const MIN_SET: usize = 10;
/// The crop of the current and the previous frame (times the box).
const CROP: f32 = 1.5;
/// The crop of the frame-1 registration.
const REG_CROP: f32 = 3.0;
/// Correspondence gates (m) and iterations per gate of the frame-1 registration.
const REG_GATES: [f32; 4] = [2.0, 1.0, 0.5, 0.25];
const REG_ITERS: usize = 5;
/// Pose SGD: iterations, first learning rate, the `MultiStepLR` milestones and factor.
const POSE_ITERS: u16 = 300;
const POSE_LR: f64 = 0.1;
const MILESTONES: [u16; 4] = [100, 200, 300, 400];
const MILESTONE_GAMMA: f64 = 0.5;
/// Code SGD: iterations, learning rate, and the weights of `mean|z|` and `mean|z - z_0|`.
const CODE_ITERS: u16 = 20;
const CODE_LR: f64 = 1e-3;
const CODE_ZERO_REG: f32 = 10.0;
const CODE_INIT_REG: f32 = 20.0;
/// Frames `t` with `t - 1 <= UPDATE_NUM` adapt the code.
const UPDATE_NUM: u32 = 500;
/// Smooth-L1 width of every loss term (model units for the SDF, metres for Chamfer).
const BETA: f32 = 0.05;
/// Weight of the sum of the Chamfer terms.
const CD_WEIGHT: f32 = 0.1;
/// Every this many frames (from frame 1) the frame's points join `agg`.
const AGG_EVERY: u32 = 5;
/// Frames in a row without a solve after which the target counts as lost.
const LOST_AFTER: u16 = 5;

/// A fixed-capacity point set.
#[derive(Clone)]
struct Cloud<const C: usize> {
    pts: [[f32; 3]; C],
    n: usize,
}

impl<const C: usize> Cloud<C> {
    const fn new() -> Self {
        Self {
            pts: [[0.0; 3]; C],
            n: 0,
        }
    }

    fn points(&self) -> &[[f32; 3]] {
        self.pts.get(..self.n).unwrap_or(&[])
    }

    fn push(&mut self, p: [f32; 3]) {
        if let Some(slot) = self.pts.get_mut(self.n) {
            *slot = p;
            self.n += 1;
        }
    }
}

/// Selection sampling: whether the next of `left` candidates is kept when `want` more are
/// wanted (every candidate is kept when there are no more than wanted, drawing nothing).
fn keep_next(rng: &mut SplitMix64, total: usize, left: usize, want: usize, cap: usize) -> bool {
    if total <= cap {
        return true;
    }
    let left = u32::try_from(left).unwrap_or(u32::MAX);
    (rng.below(left) as usize) < want
}

/// `dst` = a seeded draw of at most `cap` points of `src`, in their order.
fn draw_into<const C: usize>(
    rng: &mut SplitMix64,
    src: &[[f32; 3]],
    cap: usize,
    dst: &mut Cloud<C>,
) {
    let cap = cap.min(C);
    dst.n = 0;
    let total = src.len();
    for (i, p) in src.iter().enumerate() {
        if keep_next(rng, total, total - i, cap - dst.n, cap) {
            dst.push(*p);
        }
    }
}

/// Whether object-frame point `o` lies in the box of `size` enlarged `k` times (strict).
fn inside(o: &[f32; 3], size: &[f32; 3], k: f32) -> bool {
    libm::fabsf(o[0]) < size[0] * k / 2.0
        && libm::fabsf(o[1]) < size[1] * k / 2.0
        && libm::fabsf(o[2]) < size[2] * k / 2.0
}

fn finite(p: &[f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// Points of `scan` in `k` x the box of `size` at `test` (finite ones only).
fn count_in(scan: &[[f32; 3]], test: &ObjectTransform, size: &[f32; 3], k: f32) -> usize {
    scan.iter()
        .filter(|p| finite(p) && inside(&test.object(p), size, k))
        .count()
}

/// `dst` = the points of `scan` in `k` x the box at `test`, expressed in `to`'s object frame,
/// a seeded draw of at most `cap` of them (`total` from [`count_in`]).
#[allow(clippy::too_many_arguments)]
fn crop_into<const C: usize>(
    rng: &mut SplitMix64,
    scan: &[[f32; 3]],
    test: &ObjectTransform,
    size: &[f32; 3],
    k: f32,
    to: &ObjectTransform,
    total: usize,
    cap: usize,
    dst: &mut Cloud<C>,
) {
    let cap = cap.min(C);
    dst.n = 0;
    let mut seen = 0usize;
    for p in scan {
        if !finite(p) || !inside(&test.object(p), size, k) {
            continue;
        }
        if keep_next(rng, total, total - seen, cap - dst.n, cap) {
            dst.push(to.object(p));
        }
        seen += 1;
    }
}

/// Index of the nearest of `pts` to `p` (the first of equals) and its squared distance.
fn nearest(pts: &[[f32; 3]], p: &[f32; 3]) -> Option<(usize, f32)> {
    let mut best: Option<(usize, f32)> = None;
    for (i, q) in pts.iter().enumerate() {
        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        if best.is_none_or(|(_, b)| d2 < b) {
            best = Some((i, d2));
        }
    }
    best
}

/// Grid cell (m) of the nearest-neighbour search. Large rather than small: while the solve
/// catches up with a moving target the pairs are metres apart, and cells beyond the best
/// pair so far are skipped, so a large cell costs little. Measured on the mini suite's first
/// two tracklets (whole runs, one thread): 0.3 m 1.1-1.4x slower than 0.5 m, 0.75 m within
/// 4% of it.
const NN_CELL: f32 = 0.5;
/// Hash slots of the grid (a power of two).
const NN_SLOTS: usize = 4096;
/// Rings searched before falling back to every point (a query far from the set).
const NN_RINGS: i32 = 6;

/// Exact nearest neighbours in a set of at most [`DRAW`] points: a hashed uniform grid,
/// searched ring by ring, that returns what [`nearest`] returns (the lowest index among the
/// nearest), only faster.
struct NnGrid {
    /// First entry of each slot in `order` (`start[s]..start[s + 1]`, the last one to `n`).
    start: [u32; NN_SLOTS],
    order: [u16; DRAW],
    slot_of: [u16; DRAW],
    n: usize,
}

fn cell_of(v: f32) -> i32 {
    // Saturating: far-off coordinates land in the outermost cells, which only costs time.
    libm::floorf(v / NN_CELL) as i32
}

fn slot(c: [i32; 3]) -> usize {
    let h = (c[0] as u32).wrapping_mul(73_856_093)
        ^ (c[1] as u32).wrapping_mul(19_349_663)
        ^ (c[2] as u32).wrapping_mul(83_492_791);
    h as usize & (NN_SLOTS - 1)
}

impl NnGrid {
    const fn new() -> Self {
        Self {
            start: [0; NN_SLOTS],
            order: [0; DRAW],
            slot_of: [0; DRAW],
            n: 0,
        }
    }

    /// Indexes `pts` (at most [`DRAW`] of them are used).
    fn build(&mut self, pts: &[[f32; 3]]) {
        self.n = pts.len().min(DRAW);
        for s in self.start.iter_mut() {
            *s = 0;
        }
        for (so, p) in self.slot_of.iter_mut().zip(pts.iter()) {
            let s = slot([cell_of(p[0]), cell_of(p[1]), cell_of(p[2])]);
            *so = s as u16;
            if let Some(c) = self.start.get_mut(s) {
                *c += 1;
            }
        }
        // Counts to starts (exclusive prefix sums), then fill each slot in index order.
        let mut acc = 0u32;
        for s in self.start.iter_mut() {
            let c = *s;
            *s = acc;
            acc += c;
        }
        let mut fill = [0u16; NN_SLOTS];
        for (i, &so) in self.slot_of.iter().enumerate().take(self.n) {
            let s = usize::from(so);
            let (Some(&st), Some(f)) = (self.start.get(s), fill.get_mut(s)) else {
                continue;
            };
            if let Some(o) = self.order.get_mut(st as usize + usize::from(*f)) {
                *o = i as u16;
            }
            *f += 1;
        }
    }

    fn bucket(&self, s: usize) -> &[u16] {
        let lo = self.start.get(s).copied().unwrap_or(0) as usize;
        let hi = self.start.get(s + 1).map_or(self.n, |&v| v as usize);
        self.order.get(lo..hi).unwrap_or(&[])
    }

    /// The nearest of `pts` (the set given to [`Self::build`]) to `p`.
    fn nearest(&self, pts: &[[f32; 3]], p: &[f32; 3]) -> Option<(usize, f32)> {
        let c = [cell_of(p[0]), cell_of(p[1]), cell_of(p[2])];
        // Distances from `p` to the low and high faces of its own cell, per axis.
        let mut lo = [0.0f32; 3];
        let mut hi = [0.0f32; 3];
        for (((l, h), &v), &ci) in lo.iter_mut().zip(hi.iter_mut()).zip(p.iter()).zip(c.iter()) {
            *l = v - ci as f32 * NN_CELL;
            *h = NN_CELL - *l;
        }
        let face = lo
            .iter()
            .chain(hi.iter())
            .fold(f32::INFINITY, |m, &v| m.min(v));
        // Distance along one axis from `p` to the cell `d` cells away.
        let gap = |k: usize, d: i32| -> f32 {
            let (l, h) = (
                lo.get(k).copied().unwrap_or(0.0),
                hi.get(k).copied().unwrap_or(0.0),
            );
            match d.signum() {
                -1 => l + (-d - 1) as f32 * NN_CELL,
                1 => h + (d - 1) as f32 * NN_CELL,
                _ => 0.0,
            }
        };
        let mut best: Option<(usize, f32)> = None;
        let visit = |s: usize, best: &mut Option<(usize, f32)>| {
            for &i in self.bucket(s) {
                let i = usize::from(i);
                let Some(q) = pts.get(i) else { continue };
                let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if best.is_none_or(|(bi, b)| d2 < b || (d2 == b && i < bi)) {
                    *best = Some((i, d2));
                }
            }
        };
        for r in 0..=NN_RINGS {
            for dx in -r..=r {
                let gx = gap(0, dx);
                for dy in -r..=r {
                    let gy = gap(1, dy);
                    for dz in -r..=r {
                        if dx.abs() != r && dy.abs() != r && dz.abs() != r {
                            continue;
                        }
                        // A cell whose nearest corner lies beyond the best so far holds no
                        // nearer point (0.1 mm of margin covers the rounding, as below).
                        let gz = gap(2, dz);
                        let reach = libm::sqrtf(gx * gx + gy * gy + gz * gz) - 1e-4;
                        if best.is_some_and(|(_, b)| reach > 0.0 && reach * reach > b) {
                            continue;
                        }
                        let cell = [
                            c[0].saturating_add(dx),
                            c[1].saturating_add(dy),
                            c[2].saturating_add(dz),
                        ];
                        visit(slot(cell), &mut best);
                    }
                }
            }
            // Every point outside the searched cube of cells lies beyond its nearest face.
            let reach = face + r as f32 * NN_CELL - 1e-4;
            if best.is_some_and(|(_, b)| reach > 0.0 && b < reach * reach) {
                return best;
            }
        }
        nearest(pts, p)
    }
}

/// `pose` moved by `m = (x, y, z, yaw)` given in its own frame.
fn moved(pose: Pose, m: [f32; 4]) -> Pose {
    let (s, c) = (libm::sinf(pose.yaw), libm::cosf(pose.yaw));
    Pose::new(
        pose.x + c * m[0] - s * m[1],
        pose.y + s * m[0] + c * m[1],
        pose.z + m[2],
        wrap_angle(pose.yaw + m[3]),
    )
}

/// The loss of one pose iterate and its gradient in `(t_x, t_y, t_z, r)`.
#[derive(Debug, Clone, Copy, Default)]
struct PoseEval {
    loss: f32,
    shape: f32,
    chamfer: f32,
    grad: [f32; 4],
}

/// The paper's tracker (`--preset paper`): decoder `D` with latent size `L`.
pub struct PaperTracker<'m, D: SdfDecoder<L>, const L: usize> {
    model: &'m D,
    cfg: TrackerConfig,
    state: ObjectState<L>,
    /// Frames stepped since `init` (0 at `init`).
    frame_index: u32,
    code0: [f32; L],
    prepared: D::Prepared,
    rng: SplitMix64,
    motion_sum: [f32; 4],
    motion_last: [f32; 4],
    motions: u32,
    unsolved: u16,
    /// Frame 0's points in 1.0 x its box.
    init: Cloud<FRAME_CAP>,
    /// The previous frame's points in 1.5 x its box (in its frame).
    prev: Cloud<FRAME_CAP>,
    /// Every 5th frame's points in 1.0 x its box (a uniform sample once full).
    agg: Cloud<AGG_CAP>,
    /// Points offered to `agg` so far.
    agg_seen: u64,
    /// Frame 0's points in 3 x its box, for the frame-1 registration.
    reg_src: Cloud<REG_CAP>,
    /// The draws of one frame.
    d_init: Cloud<DRAW>,
    d_agg: Cloud<DRAW>,
    d_prev: Cloud<DRAW>,
    d_cur: Cloud<DRAW>,
    /// The current points moved by the pose iterate.
    moved: Cloud<DRAW>,
    /// d(loss)/d(moved point).
    dq: [[f32; 3]; DRAW],
    /// Nearest-neighbour grids over the draws and the moved points.
    g_init: NnGrid,
    g_agg: NnGrid,
    g_prev: NnGrid,
    g_moved: NnGrid,
    reg_dst: Cloud<REG_CAP>,
    scratch: D::Scratch,
}

impl<D: SdfDecoder<L>, const L: usize> core::fmt::Debug for PaperTracker<'_, D, L> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("PaperTracker")
            .field("frame_index", &self.frame_index)
            .field("pose", &self.state.pose)
            .field("agg", &self.agg.n)
            .finish()
    }
}

impl<'m, D: SdfDecoder<L>, const L: usize> PaperTracker<'m, D, L> {
    /// A tracker for `model`. Of `cfg` only the paper's ablation switches are read
    /// (`use_shape_loss`, `use_chamfer`, `use_regulariser`, `adapt_frames`, `init_code`,
    /// `motion_model`); every number is the public code's.
    pub fn new(model: &'m D, cfg: TrackerConfig) -> Self {
        let code0 = model.mean_code();
        Self {
            state: ObjectState::new(code0),
            code0,
            prepared: model.prepare(&code0),
            model,
            cfg,
            frame_index: 0,
            rng: SplitMix64::new(SEED),
            motion_sum: [0.0; 4],
            motion_last: [0.0; 4],
            motions: 0,
            unsolved: 0,
            init: Cloud::new(),
            prev: Cloud::new(),
            agg: Cloud::new(),
            agg_seen: 0,
            reg_src: Cloud::new(),
            d_init: Cloud::new(),
            d_agg: Cloud::new(),
            d_prev: Cloud::new(),
            d_cur: Cloud::new(),
            moved: Cloud::new(),
            dq: [[0.0; 3]; DRAW],
            g_init: NnGrid::new(),
            g_agg: NnGrid::new(),
            g_prev: NnGrid::new(),
            g_moved: NnGrid::new(),
            reg_dst: Cloud::new(),
            scratch: D::new_scratch(),
        }
    }

    fn transform_at(&self, pose: Pose) -> ObjectTransform {
        ObjectTransform::new(pose, self.state.scale)
    }

    /// Frame 0 with its given box: the first code is fitted to the points in the box.
    pub fn init(&mut self, first_box: &BoundingBox, points: &[[f32; 3]]) -> FrameResult {
        self.state.place_on(first_box);
        self.frame_index = 0;
        self.rng = SplitMix64::new(SEED);
        self.motion_sum = [0.0; 4];
        self.motion_last = [0.0; 4];
        self.motions = 0;
        self.unsolved = 0;
        let f = self.transform_at(self.state.pose);
        let size = self.state.size;
        let invalid = points.iter().filter(|p| !finite(p)).count() as u32;
        let n_init = count_in(points, &f, &size, 1.0);
        crop_into(
            &mut self.rng,
            points,
            &f,
            &size,
            1.0,
            &f,
            n_init,
            FRAME_CAP,
            &mut self.init,
        );
        self.agg.n = 0;
        for &p in self.init.points() {
            self.agg.push(p);
        }
        self.agg_seen = self.agg.n as u64;
        let n_prev = count_in(points, &f, &size, CROP);
        crop_into(
            &mut self.rng,
            points,
            &f,
            &size,
            CROP,
            &f,
            n_prev,
            FRAME_CAP,
            &mut self.prev,
        );
        let n_reg = count_in(points, &f, &size, REG_CROP);
        crop_into(
            &mut self.rng,
            points,
            &f,
            &size,
            REG_CROP,
            &f,
            n_reg,
            REG_CAP,
            &mut self.reg_src,
        );
        // The public code reads only whether frame 0 had more than 10 points in 3 x the box.
        if n_reg <= MIN_SET {
            self.reg_src.n = 0;
        }
        let mut shape_updated = false;
        if self.init.n < MIN_SET {
            self.state.code = [0.0; L];
        } else {
            self.state.code = self.model.mean_code();
            if self.cfg.init_code {
                self.fit_code(true);
                shape_updated = true;
            }
        }
        self.code0 = self.state.code;
        self.prepared = self.model.prepare(&self.state.code);
        FrameResult {
            pose: self.state.pose,
            bbox: self.state.bbox(),
            points_used: self.init.n.min(usize::from(u16::MAX)) as u16,
            points_in_crop: n_init as u32,
            invalid_points: invalid,
            sdf_loss: 0.0,
            chamfer_loss: 0.0,
            iterations: 0,
            shape_updated,
            health: if self.init.n == 0 {
                Health::NoPoints
            } else if self.init.n < MIN_SET {
                Health::FewPoints
            } else {
                Health::Ok
            },
        }
    }

    /// The code fit: on all of `init` for the first frame (`mean|f| + 10 mean|z|`), else on
    /// a draw of `agg` with the anchor term `20 mean|z - z_0|`.
    fn fit_code(&mut self, first: bool) {
        if !first {
            let agg = &self.agg;
            draw_into(&mut self.rng, agg.points(), DRAW, &mut self.d_agg);
        }
        // Plain SGD: `z += (-lr) dL/dz`, the rate cast to f32 as PyTorch's `add_` does.
        let alpha = CODE_LR as f32;
        let mut prev_loss = 0.0f32;
        for i in 0..CODE_ITERS {
            let (loss, grad) = self.code_loss_grad(first);
            for (z, g) in self.state.code.iter_mut().zip(grad.iter()) {
                *z -= alpha * g;
            }
            self.prepared = self.model.prepare(&self.state.code);
            if i != 0 && libm::fabsf(loss - prev_loss) < prev_loss * 1e-3 {
                break;
            }
            prev_loss = loss;
        }
    }

    /// The code loss at the current code and its gradient.
    fn code_loss_grad(&mut self, first: bool) -> (f32, [f32; L]) {
        let pts: &[[f32; 3]] = if first {
            self.init.points()
        } else {
            self.d_agg.points()
        };
        let n = pts.len();
        let mut grad = [0.0f32; L];
        let mut sdf_sum = 0.0f64;
        let mut grad64 = [0.0f64; L];
        let mut mdl = [[0.0f32; 3]; BLOCK];
        let mut out = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }; BLOCK];
        let mut dz = [[0.0f32; L]; BLOCK];
        for chunk in pts.chunks(BLOCK) {
            let m = chunk.len();
            for (md, p) in mdl.iter_mut().zip(chunk.iter()) {
                *md = [
                    p[0] * self.state.scale,
                    p[1] * self.state.scale,
                    p[2] * self.state.scale,
                ];
            }
            if let (Some(mp), Some(op), Some(dp)) =
                (mdl.get(..m), out.get_mut(..m), dz.get_mut(..m))
            {
                self.model
                    .eval_grad(&self.prepared, mp, op, Some(dp), &mut self.scratch);
            }
            for (g, j) in out.iter().zip(dz.iter()).take(m) {
                sdf_sum += f64::from(libm::fabsf(g.sdf));
                let sign = f64::from(sign(g.sdf));
                for (gk, &jk) in grad64.iter_mut().zip(j.iter()) {
                    *gk += sign * f64::from(jk);
                }
            }
        }
        let mean = |sum: f64, n: usize| if n > 0 { (sum / n as f64) as f32 } else { 0.0 };
        let mut loss = mean(sdf_sum, n);
        for (gk, &g) in grad.iter_mut().zip(grad64.iter()) {
            *gk = mean(g, n);
        }
        if self.cfg.use_regulariser && L > 0 {
            let inv_l = 1.0 / L as f32;
            let (mut abs_sum, mut anc_sum) = (0.0f64, 0.0f64);
            for ((gk, &z), &z0) in grad
                .iter_mut()
                .zip(self.state.code.iter())
                .zip(self.code0.iter())
            {
                abs_sum += f64::from(libm::fabsf(z));
                *gk += CODE_ZERO_REG * inv_l * sign(z);
                if !first {
                    anc_sum += f64::from(libm::fabsf(z - z0));
                    *gk += CODE_INIT_REG * inv_l * sign(z - z0);
                }
            }
            loss += mean(abs_sum, L) * CODE_ZERO_REG;
            if !first {
                loss += mean(anc_sum, L) * CODE_INIT_REG;
            }
        }
        (loss, grad)
    }

    /// Tracks one more frame.
    pub fn step(&mut self, points: &[[f32; 3]]) -> FrameResult {
        self.frame_index = self.frame_index.saturating_add(1);
        let t = self.frame_index;
        let b = self.state.pose;
        let fb = self.transform_at(b);
        let size = self.state.size;
        let invalid = points.iter().filter(|p| !finite(p)).count() as u32;
        // 1. The proposal.
        let q = if t == 1 {
            self.register(points, &fb)
        } else if self.motions > 0 && self.cfg.motion_model {
            let inv = 1.0 / self.motions as f32;
            let mut m = [0.0f32; 4];
            for ((mk, &s), &l) in m
                .iter_mut()
                .zip(self.motion_sum.iter())
                .zip(self.motion_last.iter())
            {
                *mk = 0.5 * (s * inv) + 0.5 * l;
            }
            moved(b, m)
        } else {
            b
        };
        // 2. The current points: in 1.5 x the proposal, in B's frame.
        let fq = self.transform_at(q);
        let n_cur = count_in(points, &fq, &size, CROP);
        let mut result = FrameResult {
            pose: q,
            bbox: BoundingBox::new(q, size[0], size[1], size[2]),
            points_used: 0,
            points_in_crop: n_cur as u32,
            invalid_points: invalid,
            sdf_loss: 0.0,
            chamfer_loss: 0.0,
            iterations: 0,
            shape_updated: false,
            health: Health::NoPoints,
        };
        let solved = n_cur > 0 && self.prev.n > 0;
        if solved {
            // 3. The code, on the aggregated points.
            if t - 1 <= UPDATE_NUM && t <= self.cfg.adapt_frames && self.agg.n > MIN_SET {
                self.fit_code(false);
                result.shape_updated = true;
            }
            // 4. The pose.
            draw_into(&mut self.rng, self.init.points(), DRAW, &mut self.d_init);
            draw_into(&mut self.rng, self.agg.points(), DRAW, &mut self.d_agg);
            draw_into(&mut self.rng, self.prev.points(), DRAW, &mut self.d_prev);
            crop_into(
                &mut self.rng,
                points,
                &fq,
                &size,
                CROP,
                &fb,
                n_cur,
                DRAW,
                &mut self.d_cur,
            );
            self.g_init.build(self.d_init.points());
            self.g_agg.build(self.d_agg.points());
            self.g_prev.build(self.d_prev.points());
            let (tr, r, last, iters) = self.solve_pose();
            // 5. The box moves by the inverse of the points' motion.
            let (s, c) = (libm::sinf(-r), libm::cosf(-r));
            let motion = [
                -(c * tr[0] - s * tr[1]),
                -(s * tr[0] + c * tr[1]),
                -tr[2],
                wrap_angle(-r),
            ];
            for (acc, &m) in self.motion_sum.iter_mut().zip(motion.iter()) {
                *acc += m;
            }
            self.motion_last = motion;
            self.motions = self.motions.saturating_add(1);
            self.state.pose = moved(b, motion);
            result.points_used = self.d_cur.n as u16;
            result.sdf_loss = last.shape;
            result.chamfer_loss = last.chamfer;
            result.iterations = iters;
            let enough = self.d_cur.n >= MIN_SET && self.prev.n >= MIN_SET;
            result.health = if enough {
                Health::Ok
            } else {
                Health::FewPoints
            };
            self.unsolved = if enough {
                0
            } else {
                self.unsolved.saturating_add(1)
            };
        } else {
            self.state.pose = q;
            self.unsolved = self.unsolved.saturating_add(1);
        }
        if self.unsolved >= LOST_AFTER {
            result.health = Health::Lost;
        }
        result.pose = self.state.pose;
        result.bbox = self.state.bbox();
        // 6. The sets of later frames.
        let fnew = self.transform_at(self.state.pose);
        if solved && (t - 1).is_multiple_of(AGG_EVERY) {
            // A reservoir over every aggregated point: once full, the k-th point (0-based)
            // replaces a random slot with probability AGG_CAP / (k + 1), so `agg` stays a
            // uniform sample of all of them, as a draw from the public code's unbounded set.
            for p in points {
                if !finite(p) || !inside(&fnew.object(p), &size, 1.0) {
                    continue;
                }
                let o = fnew.object(p);
                if self.agg.n < AGG_CAP {
                    self.agg.push(o);
                } else {
                    let k = u32::try_from(self.agg_seen.saturating_add(1)).unwrap_or(u32::MAX);
                    if let Some(slot) = self.agg.pts.get_mut(self.rng.below(k) as usize) {
                        *slot = o;
                    }
                }
                self.agg_seen = self.agg_seen.saturating_add(1);
            }
        }
        let n_prev = count_in(points, &fnew, &size, CROP);
        crop_into(
            &mut self.rng,
            points,
            &fnew,
            &size,
            CROP,
            &fnew,
            n_prev,
            FRAME_CAP,
            &mut self.prev,
        );
        result
    }

    /// Frame 1's proposal: frame 0's points registered to frame 1's in 3 x B.
    fn register(&mut self, points: &[[f32; 3]], fb: &ObjectTransform) -> Pose {
        let size = self.state.size;
        let n_dst = count_in(points, fb, &size, REG_CROP);
        if self.reg_src.n == 0 || n_dst <= MIN_SET {
            return fb.pose;
        }
        crop_into(
            &mut self.rng,
            points,
            fb,
            &size,
            REG_CROP,
            fb,
            n_dst,
            REG_CAP,
            &mut self.reg_dst,
        );
        let (mut theta, mut tau) = (0.0f32, [0.0f32; 3]);
        for gate in REG_GATES {
            for _ in 0..REG_ITERS {
                let (s, c) = (libm::sinf(theta), libm::cosf(theta));
                let at = |p: &[f32; 3]| {
                    [
                        c * p[0] - s * p[1] + tau[0],
                        s * p[0] + c * p[1] + tau[1],
                        p[2] + tau[2],
                    ]
                };
                let src = self.reg_src.points().iter().map(at);
                let Some((d, cs, cd)) = procrustes_step(src, self.reg_dst.points(), gate, MIN_SET)
                else {
                    break;
                };
                let (sd, cdd) = (libm::sinf(d), libm::cosf(d));
                let (dx, dy) = (tau[0] - cs[0], tau[1] - cs[1]);
                theta += d;
                tau = [
                    cdd * dx - sd * dy + cd[0],
                    sd * dx + cdd * dy + cd[1],
                    tau[2] + cd[2] - cs[2],
                ];
            }
        }
        moved(fb.pose, [tau[0], tau[1], tau[2], theta])
    }

    /// The pose SGD from zero; returns `(t, r)`, the last evaluation and the iterations run.
    fn solve_pose(&mut self) -> ([f32; 3], f32, PoseEval, u16) {
        let (mut t, mut r) = ([0.0f32; 3], 0.0f32);
        let mut lr = POSE_LR;
        let mut prev_loss = 0.0f32;
        let mut last = PoseEval::default();
        let mut iters = 0u16;
        for i in 0..POSE_ITERS {
            iters = i + 1;
            last = self.pose_loss(&t, r);
            let alpha = lr as f32;
            for (tk, &g) in t.iter_mut().zip(last.grad.iter()) {
                *tk -= alpha * g;
            }
            r -= alpha * last.grad[3];
            if MILESTONES.contains(&(i + 1)) {
                lr *= MILESTONE_GAMMA;
            }
            let loss = last.loss;
            if i != 0
                && (libm::fabsf(loss - prev_loss) < prev_loss * 1e-3 || loss > prev_loss * 1.2)
            {
                lr = if lr > 0.001 { 0.1 * lr } else { 0.9 * lr };
                if lr < 1e-4 || libm::fabsf(loss) < 1e-4 {
                    break;
                }
            }
            prev_loss = loss;
        }
        self.move_points(&t, r);
        (t, r, last, iters)
    }

    /// `moved` = the current draw moved by `(t, r)`.
    fn move_points(&mut self, t: &[f32; 3], r: f32) {
        let (s, c) = (libm::sinf(r), libm::cosf(r));
        self.moved.n = 0;
        for p in self.d_cur.points() {
            self.moved.push([
                c * p[0] - s * p[1] + t[0],
                s * p[0] + c * p[1] + t[1],
                p[2] + t[2],
            ]);
        }
    }

    /// The pose loss at `(t, r)` and its gradient.
    fn pose_loss(&mut self, t: &[f32; 3], r: f32) -> PoseEval {
        self.move_points(t, r);
        let n = self.moved.n;
        for g in self.dq.iter_mut() {
            *g = [0.0; 3];
        }
        let mut e = PoseEval::default();
        let exist = n >= MIN_SET && self.prev.n >= MIN_SET;
        // Chamfer, as the public code: only with a non-empty `agg`.
        if exist && self.cfg.use_chamfer && self.d_agg.n > 0 {
            self.g_moved.build(self.moved.points());
            let q = self.moved.points();
            let gq = &self.g_moved;
            let mut cd = 0.0f32;
            for (set, grid) in [(&self.d_prev, &self.g_prev), (&self.d_init, &self.g_init)] {
                if set.n > 0 {
                    cd += chamfer(set.points(), grid, q, gq, &mut self.dq, true);
                }
            }
            cd += chamfer(self.d_agg.points(), &self.g_agg, q, gq, &mut self.dq, false);
            e.chamfer = cd;
            e.loss += cd * CD_WEIGHT;
            for g in self.dq.iter_mut() {
                *g = g.map(|v| v * CD_WEIGHT);
            }
        }
        if exist && self.cfg.use_shape_loss && n > 0 {
            let inv_n = 1.0 / n as f32;
            let mut sum = 0.0f64;
            let mut mdl = [[0.0f32; 3]; BLOCK];
            let mut out = [SdfGrad {
                sdf: 0.0,
                dp: [0.0; 3],
            }; BLOCK];
            let scale = self.state.scale;
            for (chunk, dq) in self
                .moved
                .points()
                .chunks(BLOCK)
                .zip(self.dq.chunks_mut(BLOCK))
            {
                let m = chunk.len();
                for (md, p) in mdl.iter_mut().zip(chunk.iter()) {
                    *md = [p[0] * scale, p[1] * scale, p[2] * scale];
                }
                if let (Some(mp), Some(op)) = (mdl.get(..m), out.get_mut(..m)) {
                    self.model
                        .eval_grad(&self.prepared, mp, op, None, &mut self.scratch);
                }
                for (g, d) in out.iter().zip(dq.iter_mut()).take(m) {
                    let (l, dl, _) = smooth_l1(g.sdf, BETA);
                    sum += f64::from(l);
                    let w = dl * inv_n * scale;
                    for (dk, &gk) in d.iter_mut().zip(g.dp.iter()) {
                        *dk += w * gk;
                    }
                }
            }
            e.shape = (sum / n as f64) as f32;
            e.loss += e.shape;
        }
        // The points' gradients to (t, r): dq/dt = I, dq/dr = R'(r) p.
        let (s, c) = (libm::sinf(r), libm::cosf(r));
        let mut g = [0.0f64; 4];
        for (p, d) in self.d_cur.points().iter().zip(self.dq.iter()) {
            g[0] += f64::from(d[0]);
            g[1] += f64::from(d[1]);
            g[2] += f64::from(d[2]);
            g[3] += f64::from(d[0] * (-s * p[0] - c * p[1]) + d[1] * (c * p[0] - s * p[1]));
        }
        e.grad = g.map(|v| v as f32);
        // Motion consistency: (|t_xy| cos(r / 2) + t_x)^2.
        let v = libm::sqrtf(t[0] * t[0] + t[1] * t[1]);
        let (sh, ch) = (libm::sinf(r / 2.0), libm::cosf(r / 2.0));
        let mc = v * ch + t[0];
        e.loss += mc * mc;
        let (ux, uy) = if v > 0.0 {
            (t[0] / v, t[1] / v)
        } else {
            (0.0, 0.0)
        };
        e.grad[0] += 2.0 * mc * (ux * ch + 1.0);
        e.grad[1] += 2.0 * mc * (uy * ch);
        e.grad[3] += 2.0 * mc * (-0.5 * v * sh);
        e
    }

    /// The object's pose, code, box size and model scale.
    pub fn state(&self) -> &ObjectState<L> {
        &self.state
    }

    /// The last frame's points at the solved pose (object frame).
    pub fn object_points(&self) -> &[[f32; 3]] {
        self.moved.points()
    }

    /// The aggregated points (object frame).
    pub fn aggregated(&self) -> &[[f32; 3]] {
        self.agg.points()
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Frames tracked since `init` (0 after `init`).
    pub fn frame_index(&self) -> u32 {
        self.frame_index
    }
}

fn sign(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// One Chamfer term between a fixed set `a` and the moved points `q`, smooth-L1 per
/// coordinate, means over all coordinates: both directions (`double`) or only from `q` to
/// `a`. Adds `d(term)/d(q)` to `dq`; returns the term.
fn chamfer(
    a: &[[f32; 3]],
    grid_a: &NnGrid,
    q: &[[f32; 3]],
    grid_q: &NnGrid,
    dq: &mut [[f32; 3]],
    double: bool,
) -> f32 {
    let mut total = 0.0f32;
    if double && !a.is_empty() && !q.is_empty() {
        let inv = 1.0 / (3 * a.len()) as f32;
        let mut sum = 0.0f64;
        for p in a {
            let Some((j, _)) = grid_q.nearest(q, p) else {
                continue;
            };
            let (Some(y), Some(d)) = (q.get(j), dq.get_mut(j)) else {
                continue;
            };
            for ((dk, &yk), &pk) in d.iter_mut().zip(y.iter()).zip(p.iter()) {
                let (l, dl, _) = smooth_l1(yk - pk, BETA);
                sum += f64::from(l);
                *dk += dl * inv;
            }
        }
        total += (sum / (3 * a.len()) as f64) as f32;
    }
    if !a.is_empty() && !q.is_empty() {
        let inv = 1.0 / (3 * q.len()) as f32;
        let mut sum = 0.0f64;
        for (y, d) in q.iter().zip(dq.iter_mut()) {
            let Some((i, _)) = grid_a.nearest(a, y) else {
                continue;
            };
            let Some(p) = a.get(i) else { continue };
            for ((dk, &yk), &pk) in d.iter_mut().zip(y.iter()).zip(p.iter()) {
                let (l, dl, _) = smooth_l1(pk - yk, BETA);
                sum += f64::from(l);
                *dk -= dl * inv;
            }
        }
        total += (sum / (3 * q.len()) as f64) as f32;
    }
    total
}

#[cfg(test)]
mod tests {
    use super::super::tests::{first_box, pose_at_speed, scan, surface_points, BoxDecoder};
    use super::*;
    use std::vec::Vec;

    type Pt<'m> = PaperTracker<'m, BoxDecoder, 3>;

    fn tracker(dec: &BoxDecoder) -> std::boxed::Box<Pt<'_>> {
        std::boxed::Box::new(PaperTracker::new(dec, TrackerConfig::paper()))
    }

    #[test]
    fn selection_sampling_keeps_the_count_and_the_order() {
        let src: Vec<[f32; 3]> = (0..5000).map(|i| [i as f32, 0.0, 0.0]).collect();
        let mut rng = SplitMix64::new(SEED);
        let mut out = std::boxed::Box::new(Cloud::<DRAW>::new());
        draw_into(&mut rng, &src, DRAW, &mut out);
        assert_eq!(out.n, DRAW);
        assert!(out.points().windows(2).all(|w| w[0][0] < w[1][0]));
        // Spread over the whole set, not its head: about 40 % of each half.
        let low = out.points().iter().filter(|p| p[0] < 2500.0).count();
        assert!((900..1100).contains(&low), "{low} of the first half");
        // Small sets are used whole and draw nothing.
        let mut fresh = SplitMix64::new(SEED);
        draw_into(&mut fresh, &src[..100], DRAW, &mut out);
        assert_eq!(out.n, 100);
        assert_eq!(fresh.next_u64(), SplitMix64::new(SEED).next_u64());
    }

    /// The hand-written gradient of the pose loss (SDF and motion consistency, through the
    /// points' rotation and translation) against central differences of the loss itself.
    #[test]
    fn pose_gradient_matches_finite_differences() {
        let dec = BoxDecoder {
            mean: [0.01, -0.01, 0.0],
        };
        let mut rng = SplitMix64::new(7);
        let obj = surface_points([0.0; 3], 400, &mut rng);
        let mut tr = tracker(&dec);
        tr.init(&first_box(), &scan(pose_at_speed(0, 0.3), &obj));
        let frame1 = scan(pose_at_speed(1, 0.3), &obj);
        let fb = tr.transform_at(tr.state.pose);
        let n = count_in(&frame1, &fb, &tr.state.size, CROP);
        let init = tr.init.clone();
        let agg = tr.agg.clone();
        let prev = tr.prev.clone();
        draw_into(&mut tr.rng, init.points(), DRAW, &mut tr.d_init);
        draw_into(&mut tr.rng, agg.points(), DRAW, &mut tr.d_agg);
        draw_into(&mut tr.rng, prev.points(), DRAW, &mut tr.d_prev);
        let size = tr.state.size;
        crop_into(
            &mut tr.rng,
            &frame1,
            &fb,
            &size,
            CROP,
            &fb,
            n,
            DRAW,
            &mut tr.d_cur,
        );
        assert!(tr.d_cur.n > 100);
        // The Chamfer terms have their own test below: here pairs would switch inside a
        // difference step of these dense sets (the loss jumps there).
        tr.cfg.use_chamfer = false;
        for (t, r) in [
            ([-0.21f32, 0.08, 0.03], 0.02f32),
            ([-0.1, -0.05, -0.02], -0.03),
            ([0.05, 0.12, 0.0], 0.05),
        ] {
            let e = tr.pose_loss(&t, r);
            for k in 0..4 {
                // Small: a nearest-neighbour pair that switches inside the step makes the
                // Chamfer terms jump.
                let h = 1e-4f32;
                let (mut tp, mut tm, mut rp, mut rm) = (t, t, r, r);
                if k < 3 {
                    tp[k] += h;
                    tm[k] -= h;
                } else {
                    rp += h;
                    rm -= h;
                }
                let fd = (tr.pose_loss(&tp, rp).loss - tr.pose_loss(&tm, rm).loss) / (2.0 * h);
                let g = e.grad[k];
                assert!(
                    (fd - g).abs() <= 0.01 * g.abs().max(fd.abs()) + 1e-4,
                    "component {k} at {t:?}, {r}: analytic {g}, numeric {fd}"
                );
            }
        }
    }

    /// The Chamfer terms' gradient to the moved points against central differences, on sets
    /// sparse enough that no nearest pair switches inside a step.
    #[test]
    fn chamfer_gradient_matches_finite_differences() {
        let mut rng = SplitMix64::new(11);
        let mut pts = |n: usize| -> Vec<[f32; 3]> {
            (0..n)
                .map(|_| {
                    [
                        rng.uniform(-2.0, 2.0),
                        rng.uniform(-1.0, 1.0),
                        rng.uniform(-0.8, 0.8),
                    ]
                })
                .collect()
        };
        let a = pts(25);
        let q = pts(20);
        // Near pairs too, inside smooth-L1's quadratic zone.
        let mut q_near = q.clone();
        for (p, b) in q_near.iter_mut().zip(a.iter()).take(8) {
            *p = [b[0] + 0.02, b[1] - 0.01, b[2] + 0.03];
        }
        for double in [true, false] {
            for q in [&q, &q_near] {
                let mut dq = std::vec![[0.0f32; 3]; q.len()];
                let mut ga = std::boxed::Box::new(NnGrid::new());
                let mut gq = std::boxed::Box::new(NnGrid::new());
                ga.build(&a);
                gq.build(q);
                chamfer(&a, &ga, q, &gq, &mut dq, double);
                for j in 0..q.len() {
                    for k in 0..3 {
                        let h = 1e-3f32;
                        let mut qp = q.clone();
                        let mut qm = q.clone();
                        qp[j][k] += h;
                        qm[j][k] -= h;
                        let mut scratch = std::vec![[0.0f32; 3]; q.len()];
                        gq.build(&qp);
                        let lp = chamfer(&a, &ga, &qp, &gq, &mut scratch, double);
                        gq.build(&qm);
                        let lm = chamfer(&a, &ga, &qm, &gq, &mut scratch, double);
                        let fd = (lp - lm) / (2.0 * h);
                        assert!(
                            (fd - dq[j][k]).abs() < 1e-4,
                            "point {j} axis {k} double {double}: analytic {}, numeric {fd}",
                            dq[j][k]
                        );
                    }
                }
            }
        }
    }

    /// The grid's nearest neighbour is brute force's, index of ties included, near the set
    /// and far from it.
    #[test]
    fn grid_search_equals_brute_force() {
        let mut rng = SplitMix64::new(5);
        let mut pts: Vec<[f32; 3]> = (0..1500)
            .map(|_| {
                [
                    rng.uniform(-3.0, 3.0),
                    rng.uniform(-1.5, 1.5),
                    rng.uniform(-1.0, 1.0),
                ]
            })
            .collect();
        // Duplicates (ties) and a dense clump.
        for i in 0..50 {
            let p = pts[i];
            pts.push(p);
            pts.push([0.5 + 0.001 * i as f32, 0.2, 0.1]);
        }
        // Exact ties across cell faces (dyadic offsets, so both distances round alike).
        let faces: Vec<[f32; 3]> = (0..20)
            .map(|i| [1.0, -1.0 + 0.125 * i as f32, 0.25 * (i % 4) as f32])
            .collect();
        for f in &faces {
            pts.push([f[0] + 0.0078125, f[1], f[2]]);
            pts.push([f[0] - 0.0078125, f[1], f[2]]);
            pts.push([f[0], f[1] + 0.0078125, f[2] + 0.5]);
        }
        let mut grid = std::boxed::Box::new(NnGrid::new());
        grid.build(&pts);
        for k in 0..3000 {
            let spread = if k % 10 == 0 { 40.0 } else { 3.5 };
            let q = if k % 7 == 0 {
                pts[k % pts.len()]
            } else {
                [
                    rng.uniform(-spread, spread),
                    rng.uniform(-spread, spread),
                    rng.uniform(-2.0, 2.0),
                ]
            };
            assert_eq!(grid.nearest(&pts, &q), nearest(&pts, &q), "query {q:?}");
        }
        for q in &faces {
            assert_eq!(grid.nearest(&pts, q), nearest(&pts, q), "query {q:?}");
        }
    }

    /// The code gradient (L1 data term, both regularisers) against central differences.
    #[test]
    fn code_gradient_matches_finite_differences() {
        let dec = BoxDecoder { mean: [0.0; 3] };
        let mut rng = SplitMix64::new(9);
        let obj = surface_points([0.03, -0.02, 0.01], 300, &mut rng);
        let mut tr = tracker(&dec);
        tr.init(&first_box(), &scan(pose_at_speed(0, 0.3), &obj));
        let agg = tr.agg.clone();
        draw_into(&mut tr.rng, agg.points(), DRAW, &mut tr.d_agg);
        tr.code0 = [0.004, 0.002, -0.001];
        tr.state.code = [0.011, -0.013, 0.006];
        tr.prepared = dec.prepare(&tr.state.code);
        let (_, g) = tr.code_loss_grad(false);
        for k in 0..3 {
            let h = 1e-4f32;
            let base = tr.state.code;
            let mut at = |d: f32| {
                let mut z = base;
                z[k] += d;
                tr.state.code = z;
                tr.prepared = dec.prepare(&z);
                tr.code_loss_grad(false).0
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            tr.state.code = base;
            assert!(
                (fd - g[k]).abs() <= 0.01 * g[k].abs() + 1e-3,
                "code component {k}: analytic {}, numeric {fd}",
                g[k]
            );
        }
    }

    /// A target at 0.3 m a frame: the SGD from the previous pose catches up within a few
    /// frames (the proposal only places the crop), then holds it; and a second run gives
    /// the same bits.
    #[test]
    fn follows_a_moving_target_reproducibly() {
        let dec = BoxDecoder { mean: [0.0; 3] };
        let mut rng = SplitMix64::new(2);
        let obj = surface_points([0.0; 3], 300, &mut rng);
        let run = || {
            let mut tr = tracker(&dec);
            tr.init(&first_box(), &scan(pose_at_speed(0, 0.3), &obj));
            let mut poses = Vec::new();
            for t in 1..12 {
                let truth = pose_at_speed(t, 0.3);
                let r = tr.step(&scan(truth, &obj));
                assert!(r.iterations > 0, "frame {t} solved nothing");
                let d = libm::sqrtf((r.pose.x - truth.x).powi(2) + (r.pose.y - truth.y).powi(2));
                if t >= 4 {
                    assert!(d < 0.1, "frame {t}: {d} m off");
                }
                poses.push(r.pose);
            }
            poses
        };
        let a = run();
        let b = run();
        assert!(a
            .iter()
            .zip(b.iter())
            .all(|(p, q)| p.x.to_bits() == q.x.to_bits() && p.yaw.to_bits() == q.yaw.to_bits()));
    }

    /// With nothing in the crop the box takes the proposal and no motion is recorded.
    #[test]
    fn an_empty_frame_keeps_the_proposal() {
        let dec = BoxDecoder { mean: [0.0; 3] };
        let mut rng = SplitMix64::new(4);
        let obj = surface_points([0.0; 3], 300, &mut rng);
        let mut tr = tracker(&dec);
        tr.init(&first_box(), &scan(pose_at_speed(0, 0.3), &obj));
        tr.step(&scan(pose_at_speed(1, 0.3), &obj));
        let motions = tr.motions;
        let r = tr.step(&[]);
        assert_eq!(r.health, Health::NoPoints);
        assert_eq!(r.iterations, 0);
        assert_eq!(tr.motions, motions);
    }
}
