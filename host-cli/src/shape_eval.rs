//! Shapes out of the decoder, and their scores: the mesh of a code's zero level set, ACD and
//! Recall against the aggregated ground-truth points and against the true surface.

use crate::log::Tracklet;
use crate::pipeline::{ground_truth, TrackRun};
use crate::shape::{
    acd, marching_cubes, marching_cubes_grid, recall, sample_grid, voxel_downsample, Mesh,
};
use crate::sim::{TargetSource, TargetVehicle};
use rayon::prelude::*;
use sdftrack_core::model::{DefaultMlp, SdfDecoder, DEFAULT_LATENT};
use sdftrack_core::rng::SplitMix64;
use serde::Serialize;

/// How a configuration's shape is reconstructed for ACD/Recall.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScoredShape {
    /// The zero level set of the decoder at the final code.
    Decoder,
    /// The aggregated (history) points themselves: the model-free baseline.
    Aggregated,
}

/// Grid cells along each axis of the reconstruction grid (over the object's box plus a
/// margin). The true surface of a held-out vehicle meshed this way scores ACD x100 0.030
/// against itself at 64 cells and 0.043 at 48 (`sdftrack shape-eval`'s floor row).
pub const MESH_RESOLUTION: usize = 64;
/// Points sampled on a reconstructed mesh for ACD/Recall, as the public code does. ACD is
/// the mean squared distance to the nearest sample, so sparse samples add to it on their own:
/// with 20,000 the true surface scores 0.066 against itself, with 50,000 0.030.
pub const MESH_SAMPLES: usize = 50_000;
/// Recall radius (m).
pub const RECALL_RADIUS: f64 = 0.2;
/// Ground-truth points are voxel-downsampled at this size (m), as LiDAR_SOT does.
pub const GT_VOXEL: f32 = 0.05;

/// Shape scores of one tracklet.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ShapeScores {
    /// ACD (m^2) against the true surface samples.
    pub acd_surface: f64,
    /// Recall@0.2 m (%) against the true surface samples.
    pub recall_surface: f64,
    /// ACD (m^2) against the aggregated ground-truth points.
    pub acd_points: f64,
    /// Recall@0.2 m (%) against the aggregated ground-truth points.
    pub recall_points: f64,
}

/// The meshing grid's box for an object of half extents `half` (model units): the box plus a
/// margin, clipped to the model cube.
fn mesh_box(half: [f32; 3]) -> ([f32; 3], [f32; 3]) {
    let margin = 0.06;
    (
        half.map(|h| -(h + margin).min(0.5)),
        half.map(|h| (h + margin).min(0.5)),
    )
}

/// The zero level set of `f(., code)` in the model frame, over the box with half extents
/// `half` (model units) plus a margin; vertices in model units.
pub fn decoder_mesh<D>(
    model: &D,
    code: &[f32; DEFAULT_LATENT],
    half: [f32; 3],
    resolution: usize,
) -> Result<Mesh, crate::shape::ShapeError>
where
    D: SdfDecoder<DEFAULT_LATENT> + Sync,
    D::Prepared: Sync,
{
    // Before the grid is allocated: a huge resolution would abort or overflow.
    crate::shape::check_resolution(resolution)?;
    let (lo, hi) = mesh_box(half);
    let cb = model.prepare(code);
    let values = sample_grid(lo, hi, resolution, |pts, out| model.eval(&cb, pts, out));
    marching_cubes_grid(&values, lo, hi, resolution)
}

/// The decoder mesh of a tracked object, in metres in the object frame.
pub fn tracked_mesh<D>(model: &D, code: &[f32], size: [f32; 3], scale: f32) -> Option<Mesh>
where
    D: SdfDecoder<DEFAULT_LATENT> + Sync,
    D::Prepared: Sync,
{
    let code: [f32; DEFAULT_LATENT] = code.try_into().ok()?;
    let half = size.map(|v| 0.5 * v * scale);
    decoder_mesh(model, &code, half, MESH_RESOLUTION)
        .ok()
        .map(|m| m.scaled(1.0 / scale))
}

/// All scan points inside the target's ground-truth boxes, in the object frame, voxel
/// downsampled: the paper's ground-truth shape.
pub fn aggregated_gt_points(t: &Tracklet, track_id: &str) -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    for (scan, b) in t.scans.iter().zip(ground_truth(t, track_id)) {
        if let Some(b) = b {
            pts.extend(
                scan.points
                    .iter()
                    .filter(|p| b.contains(**p, 1.0))
                    .map(|p| b.pose.to_object(*p)),
            );
        }
    }
    voxel_downsample(&pts, GT_VOXEL).unwrap_or(pts)
}

/// Shape scores of a run (None without any ground truth).
pub fn score_tracklet_shape<D>(
    t: &Tracklet,
    run: &TrackRun,
    model: &D,
    source: ScoredShape,
) -> Option<ShapeScores>
where
    D: SdfDecoder<DEFAULT_LATENT> + Sync,
    D::Prepared: Sync,
{
    let recon: Vec<[f32; 3]> = match source {
        ScoredShape::Aggregated => run.history.clone(),
        ScoredShape::Decoder => {
            let size = [run.first_box.l, run.first_box.w, run.first_box.h];
            tracked_mesh(model, run.final_code(), size, run.model_scale)?
                .sample(MESH_SAMPLES, 0x5eed)
        }
    };
    if recon.is_empty() {
        return None;
    }
    let gt_points = aggregated_gt_points(t, &run.track_id);
    let surface = t.true_surface.as_deref().unwrap_or(&[]);
    let score = |gt: &[[f32; 3]]| -> (f64, f64) {
        if gt.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        (
            acd(gt, &recon).unwrap_or(f64::NAN),
            recall(gt, &recon, RECALL_RADIUS).unwrap_or(f64::NAN),
        )
    };
    let (acd_points, recall_points) = score(&gt_points);
    let (acd_surface, recall_surface) = score(surface);
    Some(ShapeScores {
        acd_surface,
        recall_surface,
        acd_points,
        recall_points,
    })
}

/// A decoder's field sampled once on a grid (in batches) and interpolated trilinearly: fast
/// enough to sphere-trace for pictures, where one decoder call per ray step would not be.
#[derive(Debug)]
pub struct GridField {
    lo: [f32; 3],
    hi: [f32; 3],
    n: usize,
    values: Vec<f32>,
}

impl GridField {
    /// Samples `f(., code)` on an `n`-cell grid over [-0.5, 0.5]^3 (model frame).
    pub fn of_decoder(model: &DefaultMlp, code: &[f32; DEFAULT_LATENT], n: usize) -> Self {
        let (lo, hi) = ([-0.5f32; 3], [0.5f32; 3]);
        let cb = model.code_bias(code);
        let values = sample_grid(lo, hi, n, |pts, out| model.eval(&cb, pts, out));
        Self { lo, hi, n, values }
    }

    /// The interpolated value at `p` (outside the grid: the distance to it plus the border
    /// value, so rays from outside are drawn in).
    pub fn value(&self, p: [f32; 3]) -> f32 {
        let s = self.n + 1;
        let mut outside = 0.0f32;
        let mut idx = [0usize; 3];
        let mut t = [0.0f32; 3];
        for k in 0..3 {
            let c = p[k].clamp(self.lo[k], self.hi[k]);
            outside += (p[k] - c) * (p[k] - c);
            let u = (c - self.lo[k]) / (self.hi[k] - self.lo[k]) * self.n as f32;
            let i = (u.floor() as usize).min(self.n - 1);
            idx[k] = i;
            t[k] = u - i as f32;
        }
        let at = |i: usize, j: usize, k: usize| self.values[(k * s + j) * s + i];
        let mut v = 0.0;
        for (dk, wk) in [(0, 1.0 - t[2]), (1, t[2])] {
            for (dj, wj) in [(0, 1.0 - t[1]), (1, t[1])] {
                for (di, wi) in [(0, 1.0 - t[0]), (1, t[0])] {
                    v += wi * wj * wk * at(idx[0] + di, idx[1] + dj, idx[2] + dk);
                }
            }
        }
        v + outside.sqrt()
    }
}

/// A spinning-LiDAR view of one object alone: 64 beams from +2 to -24.9 degrees (HDL-64E-like),
/// 0.16 degree azimuth steps over the sector the object covers, range noise sigma 2 cm, rays
/// sphere-traced against `sdf` (object frame, metres). Returns the hit points.
pub fn lidar_view(
    sdf: &(dyn Fn([f32; 3]) -> f32 + Sync),
    sensor: [f32; 3],
    half_extent: f32,
    seed: u64,
) -> Vec<[f32; 3]> {
    let (dx, dy) = (-sensor[0], -sensor[1]);
    let dist = dx.hypot(dy);
    let centre = dy.atan2(dx);
    let half_angle = (half_extent * 1.2 / dist.max(1e-3)).atan();
    let az_step = 0.16f32.to_radians();
    let steps = (2.0 * half_angle / az_step).ceil() as usize;
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::new();
    for b in 0..64 {
        let el = (2.0 - 26.9 * b as f32 / 63.0).to_radians();
        for a in 0..=steps {
            let az = centre - half_angle + a as f32 * az_step;
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            let mut t = (dist - 2.0 * half_extent).max(0.0);
            let max = dist + 2.0 * half_extent;
            while t < max {
                let p = [
                    sensor[0] + t * d[0],
                    sensor[1] + t * d[1],
                    sensor[2] + t * d[2],
                ];
                let f = sdf(p);
                if f < 1e-3 {
                    let r = t + 0.02 * rng.normal();
                    out.push([
                        sensor[0] + r * d[0],
                        sensor[1] + r * d[1],
                        sensor[2] + r * d[2],
                    ]);
                    break;
                }
                t += f.max(1e-3);
            }
        }
    }
    out
}

/// One row of the shape-eval table.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeEvalRow {
    /// Which input the code was fitted to.
    pub input: String,
    /// Mean input points per shape.
    pub points: f64,
    /// ACD (m^2 x100) against the true surface, mean over shapes.
    pub acd_x100: f64,
    /// Recall@0.2 m (%), mean over shapes.
    pub recall: f64,
}

/// The shape-eval report of one shape source.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeEvalReport {
    /// Where the shapes came from: `family` (held out) or `outside` (never trained on).
    pub source: String,
    /// Shapes evaluated.
    pub shapes: usize,
    /// The rows.
    pub rows: Vec<ShapeEvalRow>,
}

impl ShapeEvalReport {
    /// A Markdown table, headed by its source.
    pub fn table(&self) -> String {
        let what = if self.source == TargetSource::Outside.name() {
            "outside the training family"
        } else {
            "held out from the training family"
        };
        let mut s = format!(
            "Shapes ({}): {} {what}\n\n| input | points | ACD (m^2 x100) | Recall@0.2 m (%) |\n|---|---|---|---|\n",
            self.source, self.shapes
        );
        for r in &self.rows {
            s.push_str(&format!(
                "| {} | {:.0} | {:.3} | {:.1} |\n",
                r.input, r.points, r.acd_x100, r.recall
            ));
        }
        s
    }
}

/// ACD x100 and Recall of a mesh (metres) against the true surface samples.
fn mesh_scores_vs_surface(mesh: Option<Mesh>, surface: &[[f32; 3]]) -> (f64, f64) {
    let Some(mesh) = mesh else {
        return (f64::NAN, f64::NAN);
    };
    let recon = mesh.sample(MESH_SAMPLES, 0x5eed);
    if recon.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    (
        acd(surface, &recon).unwrap_or(f64::NAN) * 100.0,
        recall(surface, &recon, RECALL_RADIUS).unwrap_or(f64::NAN),
    )
}

/// [`shape_eval_source`] on held-out shapes of the family.
pub fn shape_eval(model: &DefaultMlp, shapes: usize) -> ShapeEvalReport {
    shape_eval_source(model, shapes, TargetSource::Family)
}

/// Fits codes (Eq. 3) to the first `shapes` shapes of `source` (held-out family shapes, or
/// outside shapes the decoder never saw) from dense points, one LiDAR view at 10 m and at
/// 30 m, and 10 views along a drive-by, and scores each against the true surface, with the
/// mean shape as the reference row.
pub fn shape_eval_source(
    model: &DefaultMlp,
    shapes: usize,
    source: TargetSource,
) -> ShapeEvalReport {
    use crate::train::{fit_code, FitOptions};
    let inputs = [
        "true surface, meshed the same way (floor)",
        "mean shape (no fit)",
        "dense surface (4000 points)",
        "one view at 10 m",
        "one view at 30 m",
        "10 views along a drive-by",
    ];
    let per_shape: Vec<Vec<(f64, f64, f64)>> = (0..shapes as u32)
        .into_par_iter()
        .map(|i| {
            let v = TargetVehicle::generate(source, i);
            let s = v.model_scale();
            let (l, w, h) = v.size();
            let half = 0.5 * l.max(w).max(h);
            let mut rng = sdftrack_core::rng::SplitMix64::new(1000 + u64::from(i));
            let surface = v.sample_surface(MESH_SAMPLES, &mut rng);
            let sdf = |p: [f32; 3]| v.sdf(p);
            let sensor_z = -0.5 * h + 1.8;
            let at = |d: f32, deg: f32| {
                [
                    d * deg.to_radians().cos(),
                    d * deg.to_radians().sin(),
                    sensor_z,
                ]
            };
            let views: Vec<Vec<[f32; 3]>> = vec![
                v.sample_surface(4000, &mut rng),
                lidar_view(&sdf, at(10.0, 40.0), half, 1),
                lidar_view(&sdf, at(30.0, 40.0), half, 2),
                (0..10)
                    .flat_map(|k| {
                        lidar_view(
                            &sdf,
                            [-20.0 + 40.0 * k as f32 / 9.0, 8.0, sensor_z],
                            half,
                            10 + k,
                        )
                    })
                    .collect(),
            ];
            let (lo, hi) = mesh_box([l, w, h].map(|x| 0.5 * x * s));
            let truth = marching_cubes(|p| v.sdf_model(p), lo, hi, MESH_RESOLUTION)
                .ok()
                .map(|m| m.scaled(1.0 / s));
            let decoded = |code: &[f32; DEFAULT_LATENT]| tracked_mesh(model, code, [l, w, h], s);
            let (a, r) = mesh_scores_vs_surface(truth, &surface);
            let mut row = vec![(0.0, a, r), {
                let (a, r) = mesh_scores_vs_surface(decoded(&model.mean_code), &surface);
                (0.0, a, r)
            }];
            for pts in views {
                let model_pts: Vec<[f32; 3]> = pts.iter().map(|p| p.map(|c| c * s)).collect();
                let code = if model_pts.is_empty() {
                    model.mean_code
                } else {
                    fit_code(model, &model_pts, &FitOptions::default())
                };
                let (a, r) = mesh_scores_vs_surface(decoded(&code), &surface);
                row.push((pts.len() as f64, a, r));
            }
            row
        })
        .collect();
    let rows = inputs
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let n = per_shape.len().max(1) as f64;
            let col = |f: fn(&(f64, f64, f64)) -> f64| {
                per_shape.iter().map(|r| f(&r[k])).sum::<f64>() / n
            };
            ShapeEvalRow {
                input: (*name).to_string(),
                points: col(|x| x.0),
                acd_x100: col(|x| x.1),
                recall: col(|x| x.2),
            }
        })
        .collect();
    ShapeEvalReport {
        source: source.name().to_string(),
        shapes,
        rows,
    }
}

/// A PNG contact sheet: held-out family shapes (truth) next to their reconstructions from
/// dense points, rendered from the same 3/4 view.
pub fn contact_sheet(
    model: &DefaultMlp,
    shapes: usize,
    path: &std::path::Path,
) -> Result<(), crate::plot::PlotError> {
    contact_sheet_sources(model, shapes, &[TargetSource::Family], path)
}

/// [`contact_sheet`] over the first `shapes` shapes of each of `sources` in turn (outside
/// shapes are labelled `outside`).
pub fn contact_sheet_sources(
    model: &DefaultMlp,
    shapes: usize,
    sources: &[TargetSource],
    path: &std::path::Path,
) -> Result<(), crate::plot::PlotError> {
    use crate::plot::{render_sdf, View};
    use crate::train::{fit_code, FitOptions};
    let mut images = Vec::new();
    let mut labels = Vec::new();
    let all = sources
        .iter()
        .flat_map(|&src| (0..shapes as u32).map(move |i| (src, i)));
    for (source, i) in all {
        let v = TargetVehicle::generate(source, i);
        let s = v.model_scale();
        let mut rng = sdftrack_core::rng::SplitMix64::new(77 + u64::from(i));
        let pts: Vec<[f32; 3]> = v
            .sample_surface(4000, &mut rng)
            .iter()
            .map(|p| p.map(|c| c * s))
            .collect();
        let code = fit_code(model, &pts, &FitOptions::default());
        let grid = GridField::of_decoder(model, &code, 64);
        let view = View::three_quarter(0.5);
        images.push(render_sdf(|p| v.sdf_model(p), &view, 200, 150)?);
        images.push(render_sdf(|p| grid.value(p), &view, 200, 150)?);
        let prefix = match source {
            TargetSource::Family => String::new(),
            TargetSource::Outside => "out ".to_string(),
        };
        labels.push(format!("{prefix}{i} {}", v.kind_name().replace('_', " ")));
        labels.push(format!("{prefix}{i} fitted"));
    }
    let pairs: Vec<(&str, crate::plot::Image)> =
        labels.iter().map(|l| l.as_str()).zip(images).collect();
    crate::plot::contact_sheet(&pairs, 4, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoder_mesh_refuses_a_resolution_before_allocating_its_grid() {
        let model = crate::model_io::load_default();
        // 100001^3 samples would abort on allocation; usize::MAX + 1 wraps to a zero grid.
        for r in [0, 100_000, usize::MAX] {
            let err = decoder_mesh(&*model, &model.mean_code, [0.5; 3], r).unwrap_err();
            assert!(err.to_string().contains("resolution"), "{err}");
        }
        let m = decoder_mesh(&*model, &model.mean_code, [0.5; 3], 8).unwrap();
        assert!(!m.triangles.is_empty());
    }
}
