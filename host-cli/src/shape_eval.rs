//! Shapes out of the decoder, and their scores: the mesh of a code's zero level set, ACD and
//! Recall against the aggregated ground-truth points and against the true surface.

use crate::eval::ShapeSource;
use crate::log::Tracklet;
use crate::pipeline::{ground_truth, TrackRun};
use crate::shape::{acd, marching_cubes_grid, recall, voxel_downsample, Mesh};
use rayon::prelude::*;
use sdftrack_core::model::{DefaultMlp, DEFAULT_LATENT};
use serde::Serialize;

/// Grid cells along each axis of the reconstruction grid.
pub const MESH_RESOLUTION: usize = 48;
/// Points sampled on a reconstructed mesh for ACD/Recall (the public code uses 50,000; 20,000
/// keeps the suite fast and moves ACD by well under 1 %).
pub const MESH_SAMPLES: usize = 20_000;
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

/// The zero level set of `f(., code)` in the model frame, over the box with half extents
/// `half` (model units) plus a margin; vertices in model units.
pub fn decoder_mesh(model: &DefaultMlp, code: &[f32; DEFAULT_LATENT], half: [f32; 3], resolution: usize) -> Result<Mesh, crate::shape::ShapeError> {
    let margin = 0.06;
    let lo = half.map(|h| -(h + margin).min(0.5));
    let hi = half.map(|h| (h + margin).min(0.5));
    let n = resolution;
    let s = n + 1;
    let coord = |k: usize, i: usize| lo[k] + (hi[k] - lo[k]) * (i as f32 / n as f32);
    let cb = model.code_bias(code);
    let mut values = vec![0.0f32; s * s * s];
    values.par_chunks_mut(s * s).enumerate().for_each(|(kz, slice)| {
        let z = coord(2, kz);
        let pts: Vec<[f32; 3]> = (0..s * s).map(|g| [coord(0, g % s), coord(1, g / s), z]).collect();
        model.forward(&cb, &pts, slice);
    });
    marching_cubes_grid(&values, lo, hi, n)
}

/// The decoder mesh of a tracked object, in metres in the object frame.
pub fn tracked_mesh(model: &DefaultMlp, code: &[f32], size: [f32; 3], scale: f32) -> Option<Mesh> {
    let code: [f32; DEFAULT_LATENT] = code.try_into().ok()?;
    let half = size.map(|v| 0.5 * v * scale);
    decoder_mesh(model, &code, half, MESH_RESOLUTION).ok().map(|m| m.scaled(1.0 / scale))
}

/// All scan points inside the target's ground-truth boxes, in the object frame, voxel
/// downsampled: the paper's ground-truth shape.
pub fn aggregated_gt_points(t: &Tracklet, track_id: &str) -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    for (scan, b) in t.scans.iter().zip(ground_truth(t, track_id)) {
        if let Some(b) = b {
            pts.extend(scan.points.iter().filter(|p| b.contains(**p, 1.0)).map(|p| b.pose.to_object(*p)));
        }
    }
    voxel_downsample(&pts, GT_VOXEL).unwrap_or(pts)
}

/// Shape scores of a run (None without any ground truth).
pub fn score_tracklet_shape(t: &Tracklet, run: &TrackRun, model: &DefaultMlp, source: ShapeSource) -> Option<ShapeScores> {
    let recon: Vec<[f32; 3]> = match source {
        ShapeSource::Aggregated => run.history.clone(),
        ShapeSource::Decoder => {
            let size = [run.first_box.l, run.first_box.w, run.first_box.h];
            tracked_mesh(model, run.final_code(), size, run.model_scale)?.sample(MESH_SAMPLES, 0x5eed)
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
        (acd(gt, &recon).unwrap_or(f64::NAN), recall(gt, &recon, RECALL_RADIUS).unwrap_or(f64::NAN))
    };
    let (acd_points, recall_points) = score(&gt_points);
    let (acd_surface, recall_surface) = score(surface);
    Some(ShapeScores { acd_surface, recall_surface, acd_points, recall_points })
}
