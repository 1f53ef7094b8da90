//! Every weight, count and switch of the tracker, and its presets: `fast`, `embedded`,
//! `fast_v1` and `paper`.

/// Which tracker a preset runs ([`Engine`](super::Engine) picks it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// sdftrack's [`Tracker`](super::Tracker): Levenberg-Marquardt with IRLS weights, a
    /// handful of iterations, and the real-scan mechanisms.
    Fast,
    /// The paper's loop as its public code runs it ([`PaperTracker`](super::PaperTracker),
    /// `docs/paper-preset.md`): SGD with the published schedule. It reads only the ablation
    /// switches of this config.
    Paper,
}

/// The tracker's settings. Build one with [`TrackerConfig::fast`] or [`TrackerConfig::paper`]
/// and change fields as needed; every ablation of the paper is a field here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Optimiser for pose and code.
    pub solver: Solver,
    /// The box is enlarged by this factor around the predicted pose to crop the object points.
    pub crop_scale: f32,
    /// Crop of the first frame around the given box (1.0 = the box itself).
    pub first_crop_scale: f32,
    /// Drop ground points from the crop (see [`Self::ground_from_scan`] for where the ground
    /// is taken from).
    pub remove_ground: bool,
    /// Height above the predicted box bottom below which points count as ground (m), when the
    /// scan's ground is not used or not found.
    pub ground_clearance: f32,
    /// Height above the scan's ground below which points count as ground (m): a curb's 15 cm
    /// plus 2.5 sigma of a LiDAR's 2 cm range noise.
    pub scan_ground_clearance: f32,
    /// Estimate the ground each frame from the scan itself (a robust plane under and around
    /// the predicted box, [`ground`](super::ground)): the crop drops points within
    /// [`Self::scan_ground_clearance`] of it, and the box bottom is held to it by
    /// [`Self::ground_weight`]. Off: the cut is tied to the predicted box bottom, which feeds
    /// back (a sinking box lowers its own cut and lets the ground in).
    pub ground_from_scan: bool,
    /// Weight of the ground prior (the box bottom rests on the ground, at the offset seen in
    /// the first frame), a smooth-L1 residual in model units like one SDF term that all
    /// points agree on.
    pub ground_weight: f32,
    /// The ground footprint reaches this far (m) beyond the crop on each side, so road around
    /// the car outnumbers the car's own cells.
    pub ground_margin: f32,
    /// Recovery: frames without a pose solve coast on translation only, along the box's
    /// heading (no sideways slide, no z velocity, no yaw rate), the motion model counts
    /// measured motions only, the crop widens with every
    /// starved frame (up to [`Self::recovery_max_scale`]) and z follows the scan's ground.
    /// Off: the motion model extrapolates all four components forever.
    pub recovery: bool,
    /// Widest crop (times the box) while coasting.
    pub recovery_max_scale: f32,
    /// Frame 1 has no velocity yet: register the first frame's object points to frame 1's
    /// points inside a box enlarged [`Self::register_scale`] times (point-to-point, 4-DoF, as
    /// the public code) and start the pose solve from there.
    pub register_first_motion: bool,
    /// Crop of the frame-1 registration (times the box).
    pub register_scale: f32,
    /// When a pose solve ends with a mean SDF loss above [`Self::multi_start_loss`], solve
    /// again from a fixed set of starts (yaw flipped by pi, the point centroid, the coasted
    /// pose) and keep the lowest loss.
    pub multi_start: bool,
    /// Mean smooth-L1 SDF loss (model units) above which a solve counts as failed: a mean
    /// residual of about 0.02 model units (10 cm on a car).
    pub multi_start_loss: f32,
    /// Vehicle kinematics: a solve is kept only if its yaw change since the last solved pose
    /// is one a car can make over the distance it moved (`d / min_turn_radius`, plus
    /// [`Self::yaw_tolerance`] of fit noise per frame since that pose, up to three), or is a
    /// heading flip that the direction of travel supports (the flipped heading points along
    /// the motion). Otherwise it counts as unexplained, like a weak frame that no start
    /// explains, and the frame coasts. Off: any yaw the loss prefers is taken.
    pub kinematic_gate: bool,
    /// Smallest turning radius of the tracked vehicles (m): a passenger car's turning circle
    /// is 10-12 m across, so 5 m at its centre.
    pub min_turn_radius: f32,
    /// Yaw change (rad) allowed beyond the kinematic bound: the fit noise of a sparse view
    /// (about 0.1 rad) twice over.
    pub yaw_tolerance: f32,
    /// The public code's two Chamfer terms against single frames, both directions: the
    /// previous frame's points and the first frame's points (object frame, fixed buffers),
    /// beside the one-sided term against the aggregated history.
    pub frame_chamfer: bool,
    /// Guarded shape adaptation: the public code's regulariser anchored to the first frame's
    /// code (`code_reg_abs mean|z| + code_reg_anchor mean|z - z_0|`, smooth at 0.01), and the
    /// code adapted only in trustworthy frames (at least [`Self::guard_min_points`] points and
    /// a final SDF loss within [`Self::guard_ratio`] of the running mean of the adapted frames).
    /// Off: `code_reg mean(z^2)` and adaptation in every frame with enough points.
    pub guarded_adaptation: bool,
    /// Weight of `mean|z|` in the guarded regulariser (the public code's 10, scaled by 0.1: our
    /// data term is smooth-L1, about a tenth of the public code's L1 mean at typical residuals).
    pub code_reg_abs: f32,
    /// Weight of `mean|z - z_0|` (the public code's 20, scaled the same way).
    pub code_reg_anchor: f32,
    /// Fewest points of a frame whose pose may teach the shape.
    pub guard_min_points: u16,
    /// A frame adapts the code only if its SDF loss is at most this times the running mean.
    pub guard_ratio: f32,
    /// Adapt the code before the pose solve (the public code's order) instead of after it.
    pub code_before_pose: bool,
    /// At most this many points per frame are used (deterministic subsampling above it; also
    /// capped by the tracker's capacity).
    pub max_points: u16,
    /// Frames with fewer points keep the predicted pose and skip the shape update.
    pub min_points: u16,
    /// The SDF term of the pose loss (off = "w/o shape loss": Chamfer only).
    pub use_shape_loss: bool,
    /// The Chamfer term of the pose loss (off = "w/o Chamfer loss").
    pub use_chamfer: bool,
    /// The code regulariser of the shape adaptation (off = "w/o regulariser").
    pub use_regulariser: bool,
    /// The code is adapted in the frames `1..=adapt_frames` only (0 = the initial code kept
    /// throughout; `u32::MAX` = every frame).
    pub adapt_frames: u32,
    /// The code is adapted in every this-many-th frame only (frame indices divisible by it;
    /// 0 or 1 = every frame): the code solve runs over the whole history, so this divides its cost.
    pub adapt_every: u16,
    /// Fit the first frame's code (Eq. 3); off = start from the mean code.
    pub init_code: bool,
    /// Smooth-L1 threshold of the SDF residual (model units), the paper's delta.
    pub sdf_delta: f32,
    /// Fast: in the full-loss iterations, points whose SDF residual exceeds this (m) count as
    /// outliers (a constant cost, no gradient): clutter inside the enlarged crop, such as a
    /// parked car beside the target, then cannot pull the pose. The SDF-only iterations before
    /// them keep the plain smooth-L1 so a poor prediction still converges. `f32::INFINITY`
    /// turns it off (the paper's form).
    pub sdf_outlier: f32,
    /// Weight of the Chamfer term, the paper's gamma.
    pub chamfer_weight: f32,
    /// Nearest history points farther than this (m) give no Chamfer residual.
    pub chamfer_max_dist: f32,
    /// Weight of the code regulariser (mean of z^2 over the code), the paper's lambda.
    pub code_reg: f32,
    /// Weight of the optional detection term (Eq. 7), L1 on the 4 pose parameters.
    pub detection_weight: f32,
    /// Detections farther than this (m) from the prediction are ignored.
    pub detection_gate: f32,
    /// History voxel size (m).
    pub history_voxel: f32,
    /// Points whose SDF after the pose solve exceeds this (m, outside the shape) are not
    /// added to the history: clutter in the crop lies outside the object, whereas points
    /// inside the current shape estimate are the object itself.
    pub history_gate: f32,
    /// Before the pose solve, move the prediction so the frame's point centroid matches the
    /// history's (x, y only): the model-free baseline's coarse alignment, since ICP's
    /// nearest-neighbour matches reach only about one history voxel.
    pub centroid_init: bool,
    /// Use the motion model (off = previous pose as prediction).
    pub motion_model: bool,
    /// Fast: Levenberg-Marquardt iterations on the SDF term alone (plain smooth-L1), before
    /// the full loss. The Chamfer term's nearest-neighbour matches and the outlier cut only
    /// mean something near the solution (far from it the matches hold the pose back like ICP
    /// on a sliding surface, and the cut drops true points), so the SDF term brings the pose
    /// into its basin first. Ignored when the shape loss is off.
    pub coarse_iters: u16,
    /// Fast: Levenberg-Marquardt iterations on the full pose loss.
    pub pose_iters: u16,
    /// Fast: Levenberg-Marquardt iterations on the code per frame.
    pub code_iters: u16,
    /// Fast: iterations of the first frame's code fit.
    pub init_code_iters: u16,
    /// Fast: initial damping.
    pub lm_damping: f32,
}

impl TrackerConfig {
    /// sdftrack's default: Levenberg-Marquardt with IRLS, iteration counts set by measurement.
    pub const fn fast() -> Self {
        Self {
            solver: Solver::Fast,
            crop_scale: 1.5,
            first_crop_scale: 1.0,
            remove_ground: true,
            ground_clearance: 0.15,
            scan_ground_clearance: 0.2,
            ground_from_scan: true,
            ground_weight: 1.0,
            ground_margin: 1.0,
            recovery: true,
            recovery_max_scale: 3.0,
            register_first_motion: true,
            register_scale: 3.0,
            multi_start: true,
            multi_start_loss: 0.004,
            kinematic_gate: true,
            min_turn_radius: 5.0,
            yaw_tolerance: 0.2,
            frame_chamfer: true,
            guarded_adaptation: true,
            code_reg_abs: 1.0,
            code_reg_anchor: 2.0,
            guard_min_points: 30,
            guard_ratio: 2.0,
            code_before_pose: false,
            max_points: 256,
            min_points: 10,
            use_shape_loss: true,
            use_chamfer: true,
            use_regulariser: true,
            adapt_frames: u32::MAX,
            adapt_every: 1,
            init_code: true,
            sdf_delta: 0.05,
            sdf_outlier: 0.5,
            chamfer_weight: 0.1,
            chamfer_max_dist: 0.3,
            code_reg: 1e-3,
            detection_weight: 1.0,
            detection_gate: 3.0,
            history_voxel: 0.1,
            history_gate: 0.4,
            centroid_init: false,
            motion_model: true,
            coarse_iters: 3,
            pose_iters: 3,
            code_iters: 1,
            init_code_iters: 6,
            lm_damping: 1e-3,
        }
    }

    /// `fast` for a microcontroller: under a third of its decoder work per frame. Half the
    /// points (128: a car at 40 m returns about that many); two SDF-only iterations, which
    /// carry the pose from the motion model's prediction onto the surface, and one full-loss
    /// iteration after them instead of three and three; and the code adapted every eighth
    /// frame (0.8 s at 10 Hz: a car's shape code settles within the first few frames, and a
    /// code solve passes over the whole history, up to 1024 voxels on the device, where a
    /// pose iteration passes over the frame's points). `docs/performance.md` has its cost and
    /// accuracy beside `fast`.
    pub const fn embedded() -> Self {
        let mut c = Self::fast();
        c.max_points = 128;
        c.coarse_iters = 2;
        c.pose_iters = 1;
        c.adapt_every = 8;
        c
    }

    /// The first release's `fast`: none of the real-scan mechanisms (ground tied to the
    /// predicted box, no recovery, no frame-1 registration, no multi-start, no single-frame
    /// Chamfer terms, adaptation every frame with `code_reg mean(z^2)`). Kept to measure
    /// against.
    pub const fn fast_v1() -> Self {
        let mut c = Self::fast();
        c.ground_from_scan = false;
        c.recovery = false;
        c.register_first_motion = false;
        c.multi_start = false;
        c.kinematic_gate = false;
        c.frame_chamfer = false;
        c.guarded_adaptation = false;
        c
    }

    /// The paper's loop ([`PaperTracker`](super::PaperTracker)): every number of it is the
    /// public code's; of the fields here it reads only the ablation switches
    /// (`use_shape_loss`, `use_chamfer`, `use_regulariser`, `adapt_frames`, `init_code`,
    /// `motion_model`).
    pub const fn paper() -> Self {
        let mut c = Self::fast_v1();
        c.solver = Solver::Paper;
        c
    }
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self::fast()
    }
}
