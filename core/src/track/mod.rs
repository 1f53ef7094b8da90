//! The per-frame loop of Algorithm 1: predict, crop, remove ground, align the pose (Eq. 5),
//! adapt the shape (Eq. 6), update the history; the first frame fits the code (Eq. 3).
//!
//! # Static memory
//! A [`Tracker`] owns everything it touches; its size is fixed by its const generics:
//! - `P` points per frame (`12 P` bytes, plus `4 P` for their residuals); above `P` (or
//!   `max_points`) the cropped points are subsampled with an even stride, deterministically;
//! - the history of `N` voxels and `S = 2 N` hash slots (`20 N + 2 S` bytes);
//! - the decoder's backward scratch (16 KB for the default decoder).
//!
//! [`DefaultTracker`] (P = 512, N = 4096) is 138,064 bytes on a 64-bit host;
//! [`EmbeddedTracker`] (P = 256, N = 1024) 60,240 bytes (the `static_memory_budget` test
//! asserts both). Neither counts the model's weights, which are borrowed.
//!
//! # Robustness
//! Non-finite input points are dropped and counted; frames with fewer than `min_points`
//! points keep the predicted pose and skip the shape update; a target that yields no points
//! for several frames is flagged [`Health::Lost`] and coasts on the motion model. Nothing in
//! here panics or allocates, and the same inputs give the same bits on every target.

mod config;
mod engine;
pub mod ground;
mod nearest;
pub mod paper;
mod register;
mod solve;

pub use config::{Solver, TrackerConfig};
pub use engine::{DefaultEngine, Engine};
use ground::{GroundGrid, GroundPlane};
pub use paper::PaperTracker;

use crate::geometry::{BoundingBox, Pose};
use crate::model::{SdfDecoder, BLOCK};
use crate::neighbors::VoxelHistory;
use crate::optim::smooth_l1;

/// Frames without enough points after which the target counts as lost.
const LOST_AFTER: u16 = 5;
/// Points kept of the first and of the previous frame for the single-frame Chamfer terms
/// (and the frame-1 registration): an even-stride subsample.
pub const FRAME_SET: usize = 128;
/// A multi-start solve replaces the first one only below this fraction of its loss.
const MULTI_START_MARGIN: f32 = 0.8;
/// The kinematic gate's yaw tolerance grows with the frames since the last solve up to this many.
const GATE_MAX_AGE: u32 = 3;
/// Shortest travel (m) whose direction the kinematic gate reads (whether the way is along the
/// heading, which end is the front): ten times a pose's fit noise.
const MIN_TRAVEL: f32 = 0.5;
/// Frames of measured motion whose way may decide a heading flip.
const FLIP_EVIDENCE_FRAMES: u32 = 10;
/// Weight of the newest frame in the running mean SDF loss the adaptation guard compares to.
const GUARD_EMA: f32 = 0.3;
/// Vertical window (m) around the predicted box bottom in which ground returns are sought.
const GROUND_DEPTH: f32 = 1.5;
/// The first frame's box bottom may sit this far (m) off the scan's ground (label slack).
const MAX_GROUND_OFFSET: f32 = 0.3;

/// A fixed-capacity set of one frame's points in the object frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FrameSet {
    pub pts: [[f32; 3]; FRAME_SET],
    pub n: usize,
}

impl FrameSet {
    const fn new() -> Self {
        Self {
            pts: [[0.0; 3]; FRAME_SET],
            n: 0,
        }
    }

    /// The points of `src` (world) at `frame`, evenly subsampled to the capacity.
    fn fill(&mut self, src: &[[f32; 3]], tf: &ObjectTransform) {
        let total = src.len();
        self.n = 0;
        for (j, p) in src.iter().enumerate() {
            let take =
                total <= FRAME_SET || (j * FRAME_SET) / total != ((j + 1) * FRAME_SET) / total;
            if take {
                if let Some(slot) = self.pts.get_mut(self.n) {
                    *slot = tf.object(p);
                    self.n += 1;
                }
            }
        }
    }

    pub fn points(&self) -> &[[f32; 3]] {
        self.pts.get(..self.n).unwrap_or(&[])
    }
}

/// How trustworthy a frame's result is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    /// Pose solved from enough points.
    Ok,
    /// Fewer than `min_points` points: the predicted pose was kept.
    FewPoints,
    /// No point in the crop: the predicted pose was kept.
    NoPoints,
    /// No usable points for several frames: the target has probably left the view.
    Lost,
    /// Points in the crop, but on a frame that could not confirm the track (the first after
    /// coasting, or fewer than `guard_min_points`) no pose explained them (SDF loss above
    /// `multi_start_loss`): the predicted pose was kept.
    Unexplained,
}

/// What [`Tracker::step`] reports for a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameResult {
    /// The estimated pose.
    pub pose: Pose,
    /// The estimated box (pose with the first frame's size).
    pub bbox: BoundingBox,
    /// Points used (after crop, ground removal and subsampling).
    pub points_used: u16,
    /// Points in the crop before subsampling.
    pub points_in_crop: u32,
    /// Non-finite input points dropped.
    pub invalid_points: u32,
    /// Mean smooth-L1 SDF loss at the final pose.
    pub sdf_loss: f32,
    /// Mean Chamfer loss (m^2) at the final pose (0 without history).
    pub chamfer_loss: f32,
    /// Pose iterations run.
    pub iterations: u16,
    /// Whether the shape code was updated in this frame.
    pub shape_updated: bool,
    /// The frame's health.
    pub health: Health,
}

/// What a tracker carries of its object from frame to frame: the pose, the shape code,
/// and the box size and object-to-model scale fixed at the first frame.
#[derive(Debug, Clone, Copy)]
pub struct ObjectState<const L: usize> {
    /// The current pose.
    pub pose: Pose,
    /// The current shape code.
    pub code: [f32; L],
    /// The box size fixed at the first frame (l, w, h).
    pub size: [f32; 3],
    /// Object-to-model scale.
    pub scale: f32,
}

impl<const L: usize> ObjectState<L> {
    /// Before the first frame: a unit box at the origin with `code`.
    pub const fn new(code: [f32; L]) -> Self {
        Self {
            pose: Pose::new(0.0, 0.0, 0.0, 0.0),
            code,
            size: [1.0; 3],
            scale: 1.0,
        }
    }

    /// The box at the current pose.
    pub fn bbox(&self) -> BoundingBox {
        BoundingBox::new(self.pose, self.size[0], self.size[1], self.size[2])
    }

    /// Moves the state onto a tracklet's first box: its pose, its size (fixed from then on)
    /// and the model scale of that size. The code is left as it is.
    pub(crate) fn place_on(&mut self, first_box: &BoundingBox) {
        self.size = [first_box.l, first_box.w, first_box.h];
        self.scale = first_box.model_scale();
        self.pose = first_box.pose;
    }
}

/// One frame's pose solve.
struct PoseSolve {
    pose: Pose,
    iters: u16,
    chamfer: f32,
    /// Whether a car reaches the pose ([`TrackerConfig::kinematic_gate`]).
    plausible: bool,
}

/// The tracker of one object: decoder `D` with latent `L`, `P` points per frame, a history of
/// `N` voxels in `S = 2 N` slots.
pub struct Tracker<'m, D, const L: usize, const P: usize, const N: usize, const S: usize>
where
    D: SdfDecoder<L>,
{
    model: &'m D,
    cfg: TrackerConfig,
    state: ObjectState<L>,
    last_motion: [f32; 4],
    motion_sum: [f32; 4],
    /// Motions measured by a pose solve (the recovery's motion model averages these only).
    measured: u32,
    /// Frame and pose of the last pose solve.
    last_solved: u32,
    pose_solved: Pose,
    /// Frames stepped since `init` (0 at `init`).
    frame_index: u32,
    starved: u16,
    /// The first frame's code, the anchor of the guarded regulariser.
    first_code: [f32; L],
    /// Running mean of the solved frames' SDF losses (the adaptation guard's reference).
    loss_mean: f32,
    ground_grid: GroundGrid,
    ground: Option<GroundPlane>,
    /// Box bottom minus the scan's ground in the first frame.
    ground_offset: f32,
    first_set: FrameSet,
    prev_set: FrameSet,
    prepared: D::Prepared,
    history: VoxelHistory<N, S>,
    points: [[f32; 3]; P],
    residuals: [f32; P],
    /// The transform (pose and scale bits) `residuals` hold the SDF values at, for the
    /// current points and code; `None` once either changes.
    residuals_at: Option<[u32; 5]>,
    n_points: usize,
    scratch: D::Scratch,
}

impl<D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize>
    core::fmt::Debug for Tracker<'_, D, L, P, N, S>
{
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Tracker")
            .field("frame_index", &self.frame_index)
            .field("pose", &self.state.pose)
            .field("history", &self.history.len())
            .finish()
    }
}

/// The default tracker: 512 points per frame, 4096 history voxels.
pub type DefaultTracker<'m, D> = Tracker<'m, D, 64, 512, 4096, 8192>;
/// The microcontroller tracker: 256 points per frame, 1024 history voxels.
pub type EmbeddedTracker<'m, D> = Tracker<'m, D, 64, 256, 1024, 2048>;

/// The object's transform at one pose: world -> object -> model coordinates, with sin/cos
/// computed once.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ObjectTransform {
    pub pose: Pose,
    pub sin: f32,
    pub cos: f32,
    pub scale: f32,
}

/// What [`Tracker::update_residuals`] compares to reuse the residuals: the bits of the pose and
/// the scale (the sine and cosine follow from the yaw).
pub(crate) fn residual_key(tf: &ObjectTransform) -> [u32; 5] {
    let p = tf.pose;
    [p.x, p.y, p.z, p.yaw, tf.scale].map(f32::to_bits)
}

impl ObjectTransform {
    pub fn new(pose: Pose, scale: f32) -> Self {
        Self {
            pose,
            sin: libm::sinf(pose.yaw),
            cos: libm::cosf(pose.yaw),
            scale,
        }
    }

    /// World point to object frame.
    #[inline]
    pub fn object(&self, p: &[f32; 3]) -> [f32; 3] {
        let (dx, dy) = (p[0] - self.pose.x, p[1] - self.pose.y);
        [
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
            p[2] - self.pose.z,
        ]
    }

    /// Object point to model frame.
    #[inline]
    pub fn model(&self, o: &[f32; 3]) -> [f32; 3] {
        [o[0] * self.scale, o[1] * self.scale, o[2] * self.scale]
    }

    /// d(object point)/d(x, y, z, yaw) as four columns.
    #[inline]
    pub fn jacobian(&self, o: &[f32; 3]) -> [[f32; 3]; 4] {
        [
            [-self.cos, self.sin, 0.0],
            [-self.sin, -self.cos, 0.0],
            [0.0, 0.0, -1.0],
            [o[1], -o[0], 0.0],
        ]
    }
}

impl<'m, D: SdfDecoder<L>, const L: usize, const P: usize, const N: usize, const S: usize>
    Tracker<'m, D, L, P, N, S>
{
    /// A tracker for `model`, to be started with [`Tracker::init`].
    pub fn new(model: &'m D, cfg: TrackerConfig) -> Self {
        let code = model.mean_code();
        Self {
            model,
            cfg,
            state: ObjectState::new(code),
            last_motion: [0.0; 4],
            motion_sum: [0.0; 4],
            measured: 0,
            last_solved: 0,
            pose_solved: Pose::default(),
            frame_index: 0,
            starved: 0,
            first_code: code,
            loss_mean: 0.0,
            ground_grid: GroundGrid::new(),
            ground: None,
            ground_offset: 0.0,
            first_set: FrameSet::new(),
            prev_set: FrameSet::new(),
            prepared: model.prepare(&code),
            history: VoxelHistory::new(cfg.history_voxel),
            points: [[0.0; 3]; P],
            residuals: [0.0; P],
            residuals_at: None,
            n_points: 0,
            scratch: D::new_scratch(),
        }
    }

    /// Starts the tracklet: frame 0 with its given box. Fits the initial code to the points in
    /// the box (Eq. 3) and seeds the history.
    pub fn init(&mut self, first_box: &BoundingBox, points: &[[f32; 3]]) -> FrameResult {
        self.state.place_on(first_box);
        self.last_motion = [0.0; 4];
        self.motion_sum = [0.0; 4];
        self.measured = 0;
        self.last_solved = 0;
        self.pose_solved = first_box.pose;
        self.frame_index = 0;
        self.starved = 0;
        self.loss_mean = 0.0;
        self.ground_offset = 0.0;
        // Emptied in place (same voxel size: the config is fixed at `new`): assigning a new
        // 24 KB history would build it on the stack first, which a microcontroller pays for.
        self.history.clear();
        self.state.code = self.model.mean_code();
        self.prepared = self.model.prepare(&self.state.code);
        self.residuals_at = None;
        self.estimate_ground(points, first_box.pose, self.cfg.crop_scale);
        if let Some(g) = self.ground {
            let bottom = first_box.pose.z - 0.5 * first_box.h;
            self.ground_offset = (bottom - g.height(first_box.pose.x, first_box.pose.y))
                .clamp(-MAX_GROUND_OFFSET, MAX_GROUND_OFFSET);
        }
        let (in_crop, invalid) = self.crop(points, first_box.pose, self.cfg.first_crop_scale);
        let tf = ObjectTransform::new(self.state.pose, self.state.scale);
        let mut shape_updated = false;
        if self.n_points >= usize::from(self.cfg.min_points) && self.cfg.init_code {
            self.fit_code_to_scan();
            shape_updated = true;
        }
        self.first_code = self.state.code;
        let sdf_loss = self.update_residuals(&tf);
        self.loss_mean = sdf_loss;
        self.add_to_history(&tf);
        let used = self.points.get(..self.n_points).unwrap_or(&[]);
        self.first_set.fill(used, &tf);
        self.prev_set = self.first_set;
        FrameResult {
            pose: self.state.pose,
            bbox: self.state.bbox(),
            points_used: self.n_points as u16,
            points_in_crop: in_crop,
            invalid_points: invalid,
            sdf_loss,
            chamfer_loss: 0.0,
            iterations: 0,
            shape_updated,
            health: self.health_for(self.n_points),
        }
    }

    /// Tracks one more frame. `detection` is an optional detector box (Eq. 7).
    pub fn step(&mut self, points: &[[f32; 3]], detection: Option<&BoundingBox>) -> FrameResult {
        self.frame_index = self.frame_index.saturating_add(1);
        let cfg = self.cfg;
        let coasting = cfg.recovery && self.starved > 0;
        let mut predicted = self.predict();
        // A coasting track searches wider with every starved frame.
        let scale = if coasting {
            (cfg.crop_scale * (1.0 + 0.5 * f32::from(self.starved))).min(cfg.recovery_max_scale)
        } else {
            cfg.crop_scale
        };
        self.estimate_ground(points, predicted, scale);
        if coasting {
            predicted = self.on_ground(predicted);
        }
        if self.frame_index == 1 && cfg.register_first_motion {
            predicted = self.register_first_motion(points, predicted);
            self.estimate_ground(points, predicted, scale);
        }
        let (in_crop, invalid) = self.crop(points, predicted, scale);
        let n = self.n_points;
        let detection = detection.filter(|d| {
            let (dx, dy, dz) = (
                d.pose.x - predicted.x,
                d.pose.y - predicted.y,
                d.pose.z - predicted.z,
            );
            libm::sqrtf(dx * dx + dy * dy + dz * dz) <= cfg.detection_gate
        });
        let mut result = FrameResult {
            pose: predicted,
            bbox: self.state.bbox(),
            points_used: n as u16,
            points_in_crop: in_crop,
            invalid_points: invalid,
            sdf_loss: 0.0,
            chamfer_loss: 0.0,
            iterations: 0,
            shape_updated: false,
            health: self.health_for(n),
        };
        let attempted = n >= usize::from(cfg.min_points);
        let adapt_allowed = self.frame_index <= cfg.adapt_frames
            && cfg.adapt_frames > 0
            && self
                .frame_index
                .checked_rem(u32::from(cfg.adapt_every))
                .is_none_or(|r| r == 0);
        if attempted && adapt_allowed && cfg.code_before_pose && self.adaptation_trusted(n, None) {
            self.adapt_code();
            result.shape_updated = true;
        }
        let mut unexplained = false;
        // The solve the frame takes: its pose and mean SDF loss (`self.residuals` hold that
        // pose's residuals).
        let taken = if attempted {
            let start = if cfg.centroid_init {
                self.centroid_aligned(predicted)
            } else {
                predicted
            };
            let solve = self.solve_pose(start, predicted, detection);
            let pose = solve.pose;
            result.iterations = solve.iters;
            result.chamfer_loss = solve.chamfer;
            // Kept from the solve when it ended on the pose it evaluated last.
            let sdf = self.update_residuals(&ObjectTransform::new(pose, self.state.scale));
            let weak = coasting || n < usize::from(cfg.guard_min_points);
            // Few points, or the first points after the target was lost, and no start explains
            // them: another object, or a sliver of the target the solve slid along. Or a pose
            // no car reaches. The frame coasts rather than teach the motion model a wrong pose.
            unexplained = (cfg.recovery && weak && sdf > cfg.multi_start_loss) || !solve.plausible;
            (!unexplained).then_some((pose, sdf))
        } else {
            None
        };
        let solved = taken.is_some();
        let new_pose = match taken {
            Some((pose, _)) => {
                self.starved = 0;
                pose
            }
            None => {
                self.starved = self.starved.saturating_add(1);
                predicted
            }
        };
        self.advance_motion(new_pose, solved);
        self.state.pose = new_pose;
        result.pose = new_pose;
        result.bbox = self.state.bbox();
        result.health = match self.health_for(n) {
            Health::Ok if unexplained => Health::Unexplained,
            h => h,
        };
        if let Some((_, sdf)) = taken {
            let tf = ObjectTransform::new(self.state.pose, self.state.scale);
            result.sdf_loss = sdf;
            let trusted = self.adaptation_trusted(n, Some(result.sdf_loss));
            if trusted || !cfg.guarded_adaptation {
                self.add_to_history(&tf);
            }
            if adapt_allowed && !cfg.code_before_pose && trusted {
                self.adapt_code();
                result.shape_updated = true;
            }
            self.loss_mean = if self.measured <= 1 {
                result.sdf_loss
            } else {
                (1.0 - GUARD_EMA) * self.loss_mean + GUARD_EMA * result.sdf_loss
            };
            let used = self.points.get(..self.n_points).unwrap_or(&[]);
            self.prev_set.fill(used, &tf);
        }
        result
    }

    /// Whether this frame may teach the shape: always without the guard; with it, enough
    /// points and (once solved) an SDF loss in line with the running mean.
    fn adaptation_trusted(&self, n: usize, sdf_loss: Option<f32>) -> bool {
        if !self.cfg.guarded_adaptation {
            return true;
        }
        if n < usize::from(self.cfg.guard_min_points) {
            return false;
        }
        match sdf_loss {
            Some(l) => l <= self.cfg.guard_ratio * self.loss_mean.max(1e-4),
            None => true,
        }
    }

    /// The pose solve of one frame: the chosen solver from `start`, then, when it ends with a
    /// high SDF loss or a pose no car reaches, the multi-start set.
    fn solve_pose(
        &mut self,
        start: Pose,
        predicted: Pose,
        detection: Option<&BoundingBox>,
    ) -> PoseSolve {
        let (pose, iters, chamfer, mut best_loss) = self.solve_pose_lm(start, detection, true);
        let first = PoseSolve {
            pose,
            iters,
            chamfer,
            plausible: self.kinematically_plausible(pose),
        };
        if !self.cfg.multi_start {
            return first;
        }
        let sdf = self.update_residuals(&ObjectTransform::new(pose, self.state.scale));
        if sdf <= self.cfg.multi_start_loss && first.plausible {
            return first;
        }
        let mut best = first;
        let flipped = Pose::new(
            predicted.x,
            predicted.y,
            predicted.z,
            crate::geometry::wrap_angle(predicted.yaw + core::f32::consts::PI),
        );
        let starts = [self.centroid_aligned(predicted), self.coasted(), flipped];
        for s in starts {
            let (p, i, c, l) = self.solve_pose_lm(s, detection, false);
            best.iters = best.iters.saturating_add(i);
            if !self.kinematically_plausible(p) {
                continue;
            }
            // Another basin must be clearly better: a car is nearly symmetric front to back,
            // and a tie must keep the motion model's answer. A pose no car reaches loses to
            // any that one does.
            if !best.plausible || l < MULTI_START_MARGIN * best_loss {
                best = PoseSolve {
                    pose: p,
                    chamfer: c,
                    plausible: true,
                    ..best
                };
                best_loss = l;
            }
        }
        // The other starts leave the first solve's residuals kept.
        best
    }

    /// Whether a car could have moved from the last solved pose to `pose` (see
    /// [`TrackerConfig::kinematic_gate`]; always true with the gate off). Over a distance `d`
    /// a vehicle turns by at most `d / min_turn_radius`, plus the fit tolerance per frame since
    /// that pose (up to [`GATE_MAX_AGE`] frames), and travels along its heading halfway
    /// through the turn (the chord of its arc; forwards or backwards). A heading flip by pi
    /// passes only when the new heading points along the motion model's velocity (cars drive
    /// forwards), which corrects a track whose heading was backwards and keeps a right one from
    /// flipping.
    fn kinematically_plausible(&self, pose: Pose) -> bool {
        use crate::geometry::wrap_angle;
        use core::f32::consts::PI;
        if !self.cfg.kinematic_gate {
            return true;
        }
        let from = self.pose_solved;
        let (dx, dy) = (pose.x - from.x, pose.y - from.y);
        let d = libm::sqrtf(dx * dx + dy * dy);
        // The tolerance grows with the frames since that pose, up to a few: a wrong
        // re-acquisition must not lock the track out of the right pose, and a long occlusion
        // must not open the gate to any yaw.
        let age = self
            .frame_index
            .saturating_sub(self.last_solved)
            .clamp(1, GATE_MAX_AGE);
        let tolerance = self.cfg.yaw_tolerance * age as f32;
        let turn = wrap_angle(pose.yaw - from.yaw);
        let flip = wrap_angle(turn - PI);
        if libm::fabsf(turn) <= libm::fabsf(flip) {
            if libm::fabsf(turn) > d / self.cfg.min_turn_radius + tolerance {
                return false;
            }
            // Too short a way for its direction to mean anything beyond the fit's noise.
            if d < MIN_TRAVEL {
                return true;
            }
            let chord = libm::atan2f(dy, dx);
            let off = libm::fabsf(wrap_angle(chord - (from.yaw + 0.5 * turn)));
            off.min(PI - off) <= tolerance
        } else {
            // A flip is a correction of the heading, not a turn: within the fit tolerance of
            // pi, and only when the way the track travelled says which end is the front. That
            // way is the motion model's (measured over several frames), not this solve's
            // displacement, which is the jump being judged; the solve must not run against it.
            let v = self.motion();
            let (c, s) = (libm::cosf(pose.yaw), libm::sinf(pose.yaw));
            let speed = libm::sqrtf(v[0] * v[0] + v[1] * v[1]);
            let seen = self.measured.min(FLIP_EVIDENCE_FRAMES) as f32;
            libm::fabsf(flip) <= self.cfg.yaw_tolerance
                && speed * seen >= MIN_TRAVEL
                && v[0] * c + v[1] * s >= 0.5 * speed
                && dx * c + dy * s >= 0.0
        }
    }

    /// The previous pose moved by the motion model's translation only (z from the ground when
    /// the scan shows it): where a target without usable points is assumed to be.
    fn coasted(&self) -> Pose {
        self.on_ground(self.state.pose.offset(self.coast_step()))
    }

    /// One coasted frame's step: the motion model's translation along the box's heading axis
    /// only. A vehicle does not slide sideways; the sideways part of a motion measured while
    /// the target was going out of view (fewer points each frame, the solve sliding along what
    /// is left) would otherwise be extrapolated for as long as it stays hidden.
    fn coast_step(&self) -> [f32; 4] {
        let d = self.motion();
        let (s, c) = (
            libm::sinf(self.state.pose.yaw),
            libm::cosf(self.state.pose.yaw),
        );
        let along = d[0] * c + d[1] * s;
        [along * c, along * s, 0.0, 0.0]
    }

    /// `pose` with z set so the box bottom rests on the scan's ground (unchanged without one).
    fn on_ground(&self, pose: Pose) -> Pose {
        match self.ground {
            Some(g) if self.cfg.ground_from_scan => Pose {
                z: g.height(pose.x, pose.y) + self.ground_offset + 0.5 * self.state.size[2],
                ..pose
            },
            _ => pose,
        }
    }

    /// Fits the scan's ground under a box at `pose` (crop `scale`), or forgets it.
    fn estimate_ground(&mut self, input: &[[f32; 3]], pose: Pose, scale: f32) {
        self.ground = None;
        if !(self.cfg.ground_from_scan && self.cfg.remove_ground) {
            return;
        }
        let m = self.cfg.ground_margin;
        let half = [
            0.5 * self.state.size[0] * scale + m,
            0.5 * self.state.size[1] * scale + m,
        ];
        // The box's own cells, grown by a cell's width or two: they may hold the car.
        let inner = [
            0.5 * self.state.size[0] + 0.5,
            0.5 * self.state.size[1] + 0.5,
        ];
        let z_ref = pose.z - 0.5 * self.state.size[2] - self.ground_offset;
        self.ground = self
            .ground_grid
            .fit(input, pose, half, inner, z_ref, GROUND_DEPTH);
    }

    /// The scan's ground plane found in the current frame, if any.
    pub fn ground(&self) -> Option<GroundPlane> {
        self.ground
    }

    /// The prediction moved in x, y so the frame's point centroid matches the history's
    /// (the model-free baseline's coarse step before ICP).
    fn centroid_aligned(&self, predicted: Pose) -> Pose {
        let n = self.n_points;
        let h = self.history.len();
        if n == 0 || h == 0 {
            return predicted;
        }
        let mut c = [0.0f32; 2];
        for p in self.points.iter().take(n) {
            c[0] += p[0];
            c[1] += p[1];
        }
        let mut hc = [0.0f32; 3];
        for q in self.history.points() {
            hc[0] += q[0];
            hc[1] += q[1];
            hc[2] += q[2];
        }
        let hw = predicted.to_world([hc[0] / h as f32, hc[1] / h as f32, hc[2] / h as f32]);
        predicted.offset([c[0] / n as f32 - hw[0], c[1] / n as f32 - hw[1], 0.0, 0.0])
    }

    fn health_for(&self, n: usize) -> Health {
        if self.starved >= LOST_AFTER {
            Health::Lost
        } else if n == 0 {
            Health::NoPoints
        } else if n < usize::from(self.cfg.min_points) {
            Health::FewPoints
        } else {
            Health::Ok
        }
    }

    /// The public code's motion model: previous pose plus the mean of 0.5 * average motion
    /// and 0.5 * last motion. While coasting (recovery on) only the translation along the
    /// heading is applied.
    fn predict(&self) -> Pose {
        if !self.cfg.motion_model || self.frame_index <= 1 {
            return self.state.pose;
        }
        if self.cfg.recovery && self.starved > 0 {
            return self.state.pose.offset(self.coast_step());
        }
        self.state.pose.offset(self.motion())
    }

    /// The motion model's step: 0.5 * mean motion + 0.5 * last motion, over the measured
    /// motions (recovery on) or over every frame (off).
    fn motion(&self) -> [f32; 4] {
        let k = if self.cfg.recovery {
            self.measured
        } else {
            self.frame_index.saturating_sub(1)
        };
        if k == 0 || !self.cfg.motion_model {
            return [0.0; 4];
        }
        let k = k as f32;
        let mut d = [0.0f32; 4];
        for (di, (&s, &l)) in d
            .iter_mut()
            .zip(self.motion_sum.iter().zip(self.last_motion.iter()))
        {
            *di = 0.5 * (s / k) + 0.5 * l;
        }
        d
    }

    fn advance_motion(&mut self, new_pose: Pose, solved: bool) {
        if self.cfg.recovery && !solved {
            return;
        }
        // A solve after starved frames spans several frames: its motion per frame.
        let frames = if self.cfg.recovery {
            self.frame_index.saturating_sub(self.last_solved).max(1) as f32
        } else {
            1.0
        };
        // Recovery measures from the last solved pose; without it, from the previous pose
        // (solved or predicted), as the first release did.
        let m = if self.cfg.recovery {
            let from = self.pose_solved;
            [
                (new_pose.x - from.x) / frames,
                (new_pose.y - from.y) / frames,
                (new_pose.z - from.z) / frames,
                crate::geometry::wrap_angle(new_pose.yaw - from.yaw) / frames,
            ]
        } else {
            [
                new_pose.x - self.state.pose.x,
                new_pose.y - self.state.pose.y,
                new_pose.z - self.state.pose.z,
                crate::geometry::wrap_angle(new_pose.yaw - self.state.pose.yaw),
            ]
        };
        self.last_motion = m;
        for (s, &v) in self.motion_sum.iter_mut().zip(m.iter()) {
            *s += v;
        }
        self.measured = self.measured.saturating_add(1);
        self.last_solved = self.frame_index;
        self.pose_solved = new_pose;
    }

    /// Crops the input into `self.points`: inside the box enlarged by `scale` at `pose`, above
    /// the ground threshold, finite; an even-stride subsample when more than the capacity.
    /// Returns (points in the crop, invalid points).
    fn crop(&mut self, input: &[[f32; 3]], pose: Pose, scale: f32) -> (u32, u32) {
        let tf = ObjectTransform::new(pose, 1.0);
        let half = [
            0.5 * self.state.size[0] * scale,
            0.5 * self.state.size[1] * scale,
            0.5 * self.state.size[2] * scale,
        ];
        let floor = -0.5 * self.state.size[2] + self.cfg.ground_clearance;
        let remove_ground = self.cfg.remove_ground;
        let clearance = self.cfg.scan_ground_clearance;
        let plane = if self.cfg.ground_from_scan {
            self.ground
        } else {
            None
        };
        let keep = |p: &[f32; 3]| {
            let o = tf.object(p);
            let ground = match plane {
                Some(g) => p[2] < g.height(p[0], p[1]) + clearance,
                None => o[2] < floor,
            };
            libm::fabsf(o[0]) <= half[0]
                && libm::fabsf(o[1]) <= half[1]
                && libm::fabsf(o[2]) <= half[2]
                && !(remove_ground && ground)
        };
        let finite = |p: &[f32; 3]| p.iter().all(|v| v.is_finite());
        let mut invalid = 0u32;
        let mut count = 0u32;
        for p in input {
            if !finite(p) {
                invalid = invalid.saturating_add(1);
            } else if keep(p) {
                count = count.saturating_add(1);
            }
        }
        let cap = P.min(usize::from(self.cfg.max_points)) as u64;
        let total = u64::from(count);
        let mut taken = 0usize;
        for (j, p) in input.iter().filter(|p| finite(p) && keep(p)).enumerate() {
            // Keep the j-th cropped point when floor(j * cap / total) steps: an even stride.
            let j = j as u64;
            let take = total <= cap || (j * cap) / total != ((j + 1) * cap) / total;
            if take {
                if let Some(slot) = self.points.get_mut(taken) {
                    *slot = *p;
                    taken += 1;
                }
            }
        }
        self.n_points = taken;
        self.residuals_at = None;
        (count, invalid)
    }

    /// Stores each current point's SDF residual (model units) at `frame`; returns the mean
    /// smooth-L1 loss.
    fn update_residuals(&mut self, tf: &ObjectTransform) -> f32 {
        let n = self.n_points;
        let (Some(pts), Some(res)) = (self.points.get(..n), self.residuals.get_mut(..n)) else {
            return 0.0;
        };
        // The pose solve usually ends on the pose it evaluated last: its values are these.
        if self.residuals_at != Some(residual_key(tf)) {
            let mut block = [[0.0f32; 3]; BLOCK];
            for (pc, rc) in pts.chunks(BLOCK).zip(res.chunks_mut(BLOCK)) {
                for (b, p) in block.iter_mut().zip(pc.iter()) {
                    *b = tf.model(&tf.object(p));
                }
                self.model
                    .eval(&self.prepared, block.get(..pc.len()).unwrap_or(&[]), rc);
            }
            self.residuals_at = Some(residual_key(tf));
        }
        let loss: f32 = res
            .iter()
            .map(|&r| smooth_l1(r, self.cfg.sdf_delta).0)
            .sum();
        if n > 0 {
            loss / n as f32
        } else {
            0.0
        }
    }

    /// Adds the current frame's inlier points (object frame) to the history.
    fn add_to_history(&mut self, tf: &ObjectTransform) {
        let gate = self.cfg.history_gate * self.state.scale;
        for (p, &r) in self
            .points
            .iter()
            .zip(self.residuals.iter())
            .take(self.n_points)
        {
            if r <= gate {
                let _ = self.history.insert(tf.object(p));
            }
        }
    }

    /// The object's pose, code, box size and model scale.
    pub fn state(&self) -> &ObjectState<L> {
        &self.state
    }

    /// The points used in the last frame (world frame).
    pub fn object_points(&self) -> &[[f32; 3]] {
        self.points.get(..self.n_points).unwrap_or(&[])
    }

    /// The history (object frame).
    pub fn history(&self) -> &VoxelHistory<N, S> {
        &self.history
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Frames processed since [`Tracker::init`].
    pub fn frame_index(&self) -> u32 {
        self.frame_index
    }
}

#[cfg(test)]
mod tests;
