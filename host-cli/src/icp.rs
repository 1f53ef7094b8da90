//! The standard ICP baseline: frame-to-model point-to-point ICP as Open3D's
//! `registration_icp` runs it, projected to the 4-DoF pose (x, y, z, yaw).
//!
//! The model is the aggregated object points in the object frame: the points in the first box,
//! then after every frame the points in the box at the estimated pose (above the ground
//! clearance), voxel-downsampled at 0.05 m. Each frame is predicted with constant velocity,
//! cropped in the box enlarged 1.5x (ground clearance applied too, so the ground does not pull
//! the registration down), then registered to the model in three stages of decreasing maximum
//! correspondence distance (0.6, 0.3, 0.15 m; up to 30 iterations each). Every iteration pairs
//! each current point with its nearest model point, drops pairs beyond the stage's distance,
//! solves the closed-form rigid update (Umeyama without scaling, as Open3D's
//! `TransformationEstimationPointToPoint`) and keeps only its yaw and translation.
//!
//! Everything runs in f64 in a fixed order, single-threaded: a tracklet's result does not depend
//! on the machine's thread count.

use crate::log::Tracklet;
use crate::pipeline::{first_box, TrackError, TrackOptions, TrackRun, TrackedFrame};
use crate::rigid::Rigid;
use crate::shape::KdTree;
use sdftrack_core::geometry::{wrap_angle, BoundingBox, Pose};
use sdftrack_core::track::{FrameResult, Health};
use std::collections::BTreeMap;

/// Settings of the ICP baseline (the defaults are the published baseline's).
#[derive(Debug, Clone, PartialEq)]
pub struct IcpConfig {
    /// Crop of frame 0, as a multiple of the given box (1.0).
    pub first_crop_scale: f64,
    /// Crop of the current frame around the predicted box (1.5).
    pub crop_scale: f64,
    /// Crop of the points added to the model around the estimated box (1.0).
    pub model_crop_scale: f64,
    /// Points lower than the box bottom plus this (m) are dropped from every crop (0.25).
    pub ground_clearance: f64,
    /// Voxel size of the model's downsampling (m, 0.05).
    pub voxel: f64,
    /// Fewer current points than this keep the prediction (10).
    pub min_points: usize,
    /// Maximum correspondence distance of each stage, run in order (m: 0.6, 0.3, 0.15).
    pub stages: Vec<f64>,
    /// Iterations per stage at most (30).
    pub max_iterations: usize,
    /// A stage stops when fitness changes by less than this (Open3D's `relative_fitness`,
    /// 1e-6).
    pub relative_fitness: f64,
    /// ... and the inlier RMSE by less than this (Open3D's `relative_rmse`, 1e-6).
    pub relative_rmse: f64,
    /// After projecting an update to its yaw, recompute the translation that aligns the
    /// correspondences' centroids under that yaw, instead of keeping the full 3-D solution's
    /// translation (false: the published baseline keeps it). The kept translation belongs to
    /// the unprojected rotation: when Kabsch tilts (wrong pairs, one car face seen) and the
    /// points sit metres from the object origin, it moves the box by metres (up, often).
    pub refit_translation: bool,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            first_crop_scale: 1.0,
            crop_scale: 1.5,
            model_crop_scale: 1.0,
            ground_clearance: 0.25,
            voxel: 0.05,
            min_points: 10,
            stages: vec![0.6, 0.3, 0.15],
            max_iterations: 30,
            relative_fitness: 1e-6,
            relative_rmse: 1e-6,
            refit_translation: false,
        }
    }
}

/// A 4-DoF transform `p -> R_z(yaw) p + t`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Planar {
    /// Rotation about +z (rad).
    pub yaw: f64,
    /// Translation.
    pub t: [f64; 3],
}

impl Planar {
    /// The 4-DoF part of a rigid transform: the yaw of its x axis, its translation as is.
    pub fn project(r: &Rigid) -> Self {
        Self {
            yaw: r.yaw(),
            t: r.t,
        }
    }

    /// `R_z(yaw) p + t`.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.yaw.sin_cos();
        [
            c * p[0] - s * p[1] + self.t[0],
            s * p[0] + c * p[1] + self.t[1],
            p[2] + self.t[2],
        ]
    }

    /// `self` after `first`: `p -> self(first(p))`.
    pub fn after(&self, first: &Self) -> Self {
        let (s, c) = self.yaw.sin_cos();
        let ft = first.t;
        Self {
            yaw: self.yaw + first.yaw,
            t: [
                c * ft[0] - s * ft[1] + self.t[0],
                s * ft[0] + c * ft[1] + self.t[1],
                ft[2] + self.t[2],
            ],
        }
    }
}

/// Singular value decomposition `a = u diag(s) v^T` of a 3x3 matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Svd3 {
    /// Left singular vectors as columns (row-major storage), orthonormal.
    pub u: [[f64; 3]; 3],
    /// Singular values, descending, non-negative.
    pub s: [f64; 3],
    /// Right singular vectors as columns, orthonormal.
    pub v: [[f64; 3]; 3],
}

fn mat_vec(m: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2],
        m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2],
        m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2],
    ]
}

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn column(m: &[[f64; 3]; 3], j: usize) -> [f64; 3] {
    [m[0][j], m[1][j], m[2][j]]
}

/// The SVD of `a` by one-sided Jacobi rotations (Hestenes): the columns of `a v` are made
/// orthogonal, their norms are the singular values. Accurate for small singular values too,
/// which a planar or linear point set (rank 2 or 1) produces; the left vectors of zero singular
/// values are completed to an orthonormal basis.
pub fn svd3(a: [[f64; 3]; 3]) -> Svd3 {
    let mut w = a;
    let mut v = Rigid::IDENTITY.r;
    for _sweep in 0..64 {
        let mut rotated = false;
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
            for row in &w {
                alpha += row[p] * row[p];
                beta += row[q] * row[q];
                gamma += row[p] * row[q];
            }
            // Columns already orthogonal to working precision: no rotation (this also skips a
            // zero column, where gamma is 0).
            if gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                continue;
            }
            rotated = true;
            let zeta = (beta - alpha) / (2.0 * gamma);
            let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
            let c = 1.0 / (1.0 + t * t).sqrt();
            let s = c * t;
            for m in [&mut w, &mut v] {
                for row in m.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let sig = [
        norm(column(&w, 0)),
        norm(column(&w, 1)),
        norm(column(&w, 2)),
    ];
    // Descending order (ties by index), as Eigen's JacobiSVD, so the reflection fix of the
    // Kabsch step flips the smallest singular direction.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| sig[j].total_cmp(&sig[i]).then(i.cmp(&j)));
    let tol = sig[order[0]] * 1e-12;
    let mut u_cols = [[0.0f64; 3]; 3];
    let mut v_cols = [[0.0f64; 3]; 3];
    let mut s = [0.0f64; 3];
    for (k, &j) in order.iter().enumerate() {
        s[k] = sig[j];
        v_cols[k] = column(&v, j);
        u_cols[k] = if sig[j] > tol && sig[j] > 0.0 {
            let c = column(&w, j);
            [c[0] / sig[j], c[1] / sig[j], c[2] / sig[j]]
        } else if k == 2 {
            cross(u_cols[0], u_cols[1])
        } else {
            // A null direction: any unit vector orthogonal to the previous ones is exact.
            // Taking the matching right vector (made orthogonal) makes `u v^T` the identity
            // there, so the Kabsch rotation of degenerate data is the least arbitrary one
            // (the identity for no spread at all, as Eigen's SVD of a zero matrix).
            complete(&u_cols[..k], v_cols[k])
        };
    }
    let to_rows = |cols: [[f64; 3]; 3]| {
        let mut m = [[0.0; 3]; 3];
        for (j, c) in cols.iter().enumerate() {
            for (i, row) in m.iter_mut().enumerate() {
                row[j] = c[i];
            }
        }
        m
    };
    Svd3 {
        u: to_rows(u_cols),
        s,
        v: to_rows(v_cols),
    }
}

/// `hint` made orthogonal to the orthonormal `basis` and normalised; another unit vector
/// orthogonal to `basis` when `hint` lies (nearly) in its span.
fn complete(basis: &[[f64; 3]], hint: [f64; 3]) -> [f64; 3] {
    let mut c = hint;
    for b in basis {
        let d = c[0] * b[0] + c[1] * b[1] + c[2] * b[2];
        for k in 0..3 {
            c[k] -= d * b[k];
        }
    }
    let n = norm(c);
    if n > 1e-6 {
        return [c[0] / n, c[1] / n, c[2] / n];
    }
    match basis {
        [] => [1.0, 0.0, 0.0],
        [a, ..] => any_orthogonal(*a),
    }
}

/// A unit vector orthogonal to unit `a`.
fn any_orthogonal(a: [f64; 3]) -> [f64; 3] {
    // Cross with the axis least aligned with `a`: never near-parallel.
    let ax = if a[0].abs() <= a[1].abs() && a[0].abs() <= a[2].abs() {
        [1.0, 0.0, 0.0]
    } else if a[1].abs() <= a[2].abs() {
        [0.0, 1.0, 0.0]
    } else {
        [0.0, 0.0, 1.0]
    };
    let c = cross(a, ax);
    let n = norm(c);
    [c[0] / n, c[1] / n, c[2] / n]
}

/// The rigid transform minimising `sum |r src_i + t - dst_i|^2` (Umeyama 1991 without scaling,
/// as Open3D's `TransformationEstimationPointToPoint(false)` via `Eigen::umeyama`): SVD of the
/// cross-covariance `sum (dst_i - mean_dst)(src_i - mean_src)^T / n`, the reflection removed by
/// flipping the smallest singular direction. Pairs are `src[i] <-> dst[i]` (the shorter length
/// counts); no pair gives the identity.
pub fn kabsch(src: &[[f64; 3]], dst: &[[f64; 3]]) -> Rigid {
    let n = src.len().min(dst.len());
    if n == 0 {
        return Rigid::IDENTITY;
    }
    let (mut ms, mut md) = ([0.0f64; 3], [0.0f64; 3]);
    for (s, d) in src.iter().zip(dst.iter()) {
        for k in 0..3 {
            ms[k] += s[k];
            md[k] += d[k];
        }
    }
    for k in 0..3 {
        ms[k] /= n as f64;
        md[k] /= n as f64;
    }
    let mut sigma = [[0.0f64; 3]; 3];
    for (s, d) in src.iter().zip(dst.iter()) {
        let (sc, dc) = (
            [s[0] - ms[0], s[1] - ms[1], s[2] - ms[2]],
            [d[0] - md[0], d[1] - md[1], d[2] - md[2]],
        );
        for (i, row) in sigma.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += dc[i] * sc[j];
            }
        }
    }
    for row in sigma.iter_mut() {
        for v in row.iter_mut() {
            *v /= n as f64;
        }
    }
    let svd = svd3(sigma);
    let flip = det3(&svd.u) * det3(&svd.v) < 0.0;
    let d = [1.0, 1.0, if flip { -1.0 } else { 1.0 }];
    let mut r = [[0.0f64; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| svd.u[i][k] * d[k] * svd.v[j][k]).sum();
        }
    }
    let rm = mat_vec(&r, ms);
    Rigid {
        r,
        t: [md[0] - rm[0], md[1] - rm[1], md[2] - rm[2]],
    }
}

/// Open3D's `voxel_down_sample`: the grid starts half a voxel below the points' minimum, each
/// occupied voxel gives the mean of its points. Output in voxel key order (x, then y, then z
/// index), so it does not depend on a hash map's order. Non-finite points are dropped; a
/// non-positive or non-finite `voxel` returns the finite points unchanged.
pub fn voxel_down_sample(points: &[[f32; 3]], voxel: f64) -> Vec<[f32; 3]> {
    let finite: Vec<[f32; 3]> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    if finite.is_empty() || voxel.is_nan() || voxel <= 0.0 || voxel.is_infinite() {
        return finite;
    }
    let mut lo = [f64::INFINITY; 3];
    for p in &finite {
        for k in 0..3 {
            lo[k] = lo[k].min(f64::from(p[k]));
        }
    }
    let origin = [
        lo[0] - 0.5 * voxel,
        lo[1] - 0.5 * voxel,
        lo[2] - 0.5 * voxel,
    ];
    let mut cells: BTreeMap<[i64; 3], ([f64; 3], u32)> = BTreeMap::new();
    for p in &finite {
        let key = [0, 1, 2].map(|k| ((f64::from(p[k]) - origin[k]) / voxel).floor() as i64);
        let cell = cells.entry(key).or_insert(([0.0; 3], 0));
        for (sum, &c) in cell.0.iter_mut().zip(p.iter()) {
            *sum += f64::from(c);
        }
        cell.1 += 1;
    }
    cells
        .values()
        .map(|(sum, n)| {
            let n = f64::from(*n);
            [
                (sum[0] / n) as f32,
                (sum[1] / n) as f32,
                (sum[2] / n) as f32,
            ]
        })
        .collect()
}

/// The result of [`register`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registration {
    /// Source to target, 4-DoF.
    pub transform: Planar,
    /// Fraction of source points with a correspondence in the last stage.
    pub fitness: f64,
    /// RMS distance of those correspondences (m; 0 without any).
    pub inlier_rmse: f64,
    /// Closed-form updates computed over all stages.
    pub iterations: usize,
}

/// A registration target: its points and their kd-tree.
#[derive(Debug, Clone)]
pub struct Target {
    points: Vec<[f32; 3]>,
    tree: KdTree,
}

impl Target {
    /// Indexes `points` (non-finite ones are never matched).
    pub fn new(points: Vec<[f32; 3]>) -> Self {
        let tree = KdTree::new(&points);
        Self { points, tree }
    }

    /// The points.
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }
}

/// Correspondences of `source` moved by `x`: nearest target point within `max_dist`.
/// Returns (fitness, inlier RMSE) and fills the moved source points and their matches.
fn correspond(
    source: &[[f64; 3]],
    target: &Target,
    x: &Planar,
    max_dist: f64,
    src_out: &mut Vec<[f64; 3]>,
    dst_out: &mut Vec<[f64; 3]>,
) -> (f64, f64) {
    src_out.clear();
    dst_out.clear();
    let max2 = max_dist * max_dist;
    let mut err2 = 0.0f64;
    for p in source {
        let q = x.apply(*p);
        let near = target.tree.nearest([q[0] as f32, q[1] as f32, q[2] as f32]);
        let Some((t, d2)) = near.and_then(|(j, d2)| Some((target.points.get(j)?, d2))) else {
            continue;
        };
        if d2 <= max2 {
            err2 += d2;
            src_out.push(q);
            dst_out.push([f64::from(t[0]), f64::from(t[1]), f64::from(t[2])]);
        }
    }
    if dst_out.is_empty() || source.is_empty() {
        return (0.0, 0.0);
    }
    let n = dst_out.len() as f64;
    (n / source.len() as f64, (err2 / n).sqrt())
}

/// The 4-DoF update of one iteration: the yaw of the Kabsch rotation, with its translation or
/// (`refit`) the one aligning the centroids under that yaw.
fn project_update(src: &[[f64; 3]], dst: &[[f64; 3]], refit: bool) -> Planar {
    let mut update = Planar::project(&kabsch(src, dst));
    let n = src.len().min(dst.len());
    if refit && n > 0 {
        let (mut ms, mut md) = ([0.0f64; 3], [0.0f64; 3]);
        for (s, d) in src.iter().zip(dst.iter()) {
            for k in 0..3 {
                ms[k] += s[k] / n as f64;
                md[k] += d[k] / n as f64;
            }
        }
        let rotated = Planar {
            yaw: update.yaw,
            t: [0.0; 3],
        }
        .apply(ms);
        update.t = [md[0] - rotated[0], md[1] - rotated[1], md[2] - rotated[2]];
    }
    update
}

/// Registers `source` to `target` from `init`, stage by stage, each
/// stage as Open3D's `registration_icp` with `TransformationEstimationPointToPoint`, the update
/// projected to 4-DoF.
///
/// Open3D's stopping test compares the absolute changes of fitness and RMSE with its
/// "relative" thresholds; so does this.
pub fn register(
    source: &[[f64; 3]],
    target: &Target,
    init: Planar,
    cfg: &IcpConfig,
) -> Registration {
    let mut x = init;
    let (mut src, mut dst) = (Vec::new(), Vec::new());
    let (mut fitness, mut rmse) = (0.0, 0.0);
    let mut iterations = 0usize;
    for &max_dist in &cfg.stages {
        (fitness, rmse) = correspond(source, target, &x, max_dist, &mut src, &mut dst);
        for _ in 0..cfg.max_iterations {
            let update = project_update(&src, &dst, cfg.refit_translation);
            x = update.after(&x);
            iterations += 1;
            let (f, r) = correspond(source, target, &x, max_dist, &mut src, &mut dst);
            let converged =
                (f - fitness).abs() < cfg.relative_fitness && (r - rmse).abs() < cfg.relative_rmse;
            (fitness, rmse) = (f, r);
            if converged {
                break;
            }
        }
    }
    Registration {
        transform: x,
        fitness,
        inlier_rmse: rmse,
        iterations,
    }
}

/// Points of one crop.
#[derive(Debug, Default)]
struct Crop {
    /// In the object frame of the crop's pose.
    object: Vec<[f64; 3]>,
    /// As given (world frame).
    world: Vec<[f32; 3]>,
    /// Non-finite input points skipped.
    invalid: u32,
}

/// The finite points inside the box of `size` at `pose` enlarged by `scale`, dropping those
/// lower than the (unscaled) box bottom plus `clearance`.
fn crop(points: &[[f32; 3]], pose: Pose, size: [f64; 3], scale: f64, clearance: f64) -> Crop {
    let (s, c) = f64::from(pose.yaw).sin_cos();
    let (px, py, pz) = (f64::from(pose.x), f64::from(pose.y), f64::from(pose.z));
    let half = size.map(|v| 0.5 * v * scale);
    let floor = -0.5 * size[2] + clearance;
    let mut out = Crop::default();
    for p in points {
        if !p.iter().all(|v| v.is_finite()) {
            out.invalid = out.invalid.saturating_add(1);
            continue;
        }
        let (dx, dy) = (f64::from(p[0]) - px, f64::from(p[1]) - py);
        let o = [c * dx + s * dy, -s * dx + c * dy, f64::from(p[2]) - pz];
        if o[0].abs() <= half[0] && o[1].abs() <= half[1] && o[2].abs() <= half[2] && o[2] >= floor
        {
            out.object.push(o);
            out.world.push(*p);
        }
    }
    out
}

/// The pose whose object frame is `x`'s target: a point with object coordinates `q` at `pose`
/// has `x(q)` at the result.
fn compose(pose: Pose, x: &Planar) -> Pose {
    // p = R(yaw) q + t and q' = R(a) q + ta give p = R(yaw - a) (q' - ta) + t.
    let yaw = f64::from(pose.yaw) - x.yaw;
    let (s, c) = yaw.sin_cos();
    let ta = x.t;
    Pose::new(
        (f64::from(pose.x) - (c * ta[0] - s * ta[1])) as f32,
        (f64::from(pose.y) - (s * ta[0] + c * ta[1])) as f32,
        (f64::from(pose.z) - ta[2]) as f32,
        wrap_angle(yaw as f32),
    )
}

/// Constant velocity: `pose[t-1] + (pose[t-1] - pose[t-2])` (yaw difference wrapped); the last
/// pose alone at frame 1.
fn predict(poses: &[Pose]) -> Pose {
    match poses {
        [] => Pose::default(),
        [p] => *p,
        [.., a, b] => b.offset([b.x - a.x, b.y - a.y, b.z - a.z, wrap_angle(b.yaw - a.yaw)]),
    }
}

fn health(n: usize, min_points: usize) -> Health {
    if n == 0 {
        Health::NoPoints
    } else if n < min_points {
        Health::FewPoints
    } else {
        Health::Ok
    }
}

/// Tracks with the standard ICP baseline at the default settings (see [`track_icp_with`]).
pub fn track_icp(t: &Tracklet, opts: &TrackOptions) -> Result<TrackRun, TrackError> {
    track_icp_with(t, opts, &IcpConfig::default())
}

/// Tracks the object of `opts` (track id, `--init`, `keep_points`; the tracker settings are not
/// used) through `t` with frame-to-model ICP. The box keeps the first frame's size. Frame
/// results: `points_used` and `points_in_crop` count the current crop, `iterations` the ICP
/// updates of all stages, `chamfer_loss` the final inlier mean squared distance (m^2), the
/// health is Ok, FewPoints (prediction kept) or NoPoints; codes are empty and `history` is the
/// final model (object frame).
pub fn track_icp_with(
    t: &Tracklet,
    opts: &TrackOptions,
    cfg: &IcpConfig,
) -> Result<TrackRun, TrackError> {
    let (track_id, first) = first_box(t, opts)?;
    let size = [f64::from(first.l), f64::from(first.w), f64::from(first.h)];
    let bbox = |pose: Pose| BoundingBox::new(pose, first.l, first.w, first.h);
    let start = std::time::Instant::now();
    let mut model: Vec<[f32; 3]> = Vec::new();
    let mut poses: Vec<Pose> = Vec::with_capacity(t.scans.len());
    let mut frames = Vec::with_capacity(t.scans.len());
    let to_f32 = |o: &[f64; 3]| [o[0] as f32, o[1] as f32, o[2] as f32];
    for (i, scan) in t.scans.iter().enumerate() {
        let (pose, current, iterations, chamfer) = if i == 0 {
            let c = crop(
                &scan.points,
                first.pose,
                size,
                cfg.first_crop_scale,
                cfg.ground_clearance,
            );
            (first.pose, c, 0usize, 0.0f64)
        } else {
            let predicted = predict(&poses);
            let c = crop(
                &scan.points,
                predicted,
                size,
                cfg.crop_scale,
                cfg.ground_clearance,
            );
            if c.object.len() >= cfg.min_points {
                let target = Target::new(std::mem::take(&mut model));
                let reg = register(&c.object, &target, Planar::default(), cfg);
                model = target.points;
                let pose = compose(predicted, &reg.transform);
                (pose, c, reg.iterations, reg.inlier_rmse * reg.inlier_rmse)
            } else {
                (predicted, c, 0, 0.0)
            }
        };
        let n = current.object.len();
        // The model grows by the points in the box at the estimated pose; at frame 0 that is
        // the first crop itself.
        if i == 0 {
            model.extend(current.object.iter().map(to_f32));
        } else {
            let added = crop(
                &scan.points,
                pose,
                size,
                cfg.model_crop_scale,
                cfg.ground_clearance,
            );
            model.extend(added.object.iter().map(to_f32));
        }
        model = voxel_down_sample(&model, cfg.voxel);
        poses.push(pose);
        frames.push(TrackedFrame {
            time_ns: scan.time_ns,
            result: FrameResult {
                pose,
                bbox: bbox(pose),
                points_used: u16::try_from(n).unwrap_or(u16::MAX),
                points_in_crop: u32::try_from(n).unwrap_or(u32::MAX),
                invalid_points: current.invalid,
                sdf_loss: 0.0,
                chamfer_loss: chamfer as f32,
                iterations: u16::try_from(iterations).unwrap_or(u16::MAX),
                shape_updated: false,
                health: health(n, cfg.min_points),
            },
            object_points: if opts.keep_points {
                current.world
            } else {
                Vec::new()
            },
            code: Vec::new(),
        });
    }
    let seconds = start.elapsed().as_secs_f64();
    Ok(TrackRun {
        track_id,
        first_box: first,
        first_scan: 0,
        frames,
        history: model,
        model_scale: first.model_scale(),
        seconds,
    })
}

#[cfg(test)]
mod tests;
