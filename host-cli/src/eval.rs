//! `sdftrack eval`: every configuration of the paper's tables over a suite of tracklets.
//!
//! Tracklets run in parallel (rayon), each one independently; results are gathered in suite
//! order and pooled sequentially, so nothing depends on the thread count. The difficulty split
//! is computed from the data (LiDAR_SOT: mean ground-truth object points over the first 10
//! frames, thirds), not taken from the simulator, so any directory of logs can be scored.

use crate::log::Tracklet;
use crate::pipeline::{ground_truth, scored_frames, track, track_embedded, TrackOptions, TrackRun};
use crate::shape_eval::ScoredShape;
use crate::sim::{split_by_points, Difficulty, DIFFICULTY_FRAMES, SIM_METADATA};
use rayon::prelude::*;
use sdftrack_core::metrics::TrackingMetrics;
use sdftrack_core::model::{DefaultMlp, DefaultQMlp, DeviceQMlp, SdfDecoder};
use sdftrack_core::track::TrackerConfig;
use serde::Serialize;

/// One row of the tables.
#[derive(Debug, Clone)]
pub struct EvalConfig {
    /// Row name.
    pub name: String,
    /// Tracker settings.
    pub config: TrackerConfig,
    /// Shape reconstruction.
    pub shape: ScoredShape,
    /// Run on every `subset`-th tracklet only (1 = all), for slow presets.
    pub subset: usize,
    /// Track with the microcontroller's capacities (256 points, 1024 voxels).
    pub embedded: bool,
    /// Track on the int8 model (the shape is then meshed from the f32 decoder at the final
    /// code).
    pub int8: bool,
    /// Track on the int8 device model ([`DeviceQMlp`], narrower than the default) instead; implies `int8`.
    pub device_model: bool,
    /// Mesh and score the shape (off: tracking scores only, much faster).
    pub score_shape: bool,
    /// Which tracker runs the row.
    pub method: Method,
}

/// The tracker behind a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// sdftrack's tracker with the row's `TrackerConfig`.
    Sdf,
    /// The standard point-to-point ICP baseline ([`crate::icp`]); the config is ignored.
    StandardIcp,
}

/// The baseline's tracker settings: point-to-point ICP against the aggregated history with the
/// same motion model and crop (the SDF term and the code are not used), after a centroid
/// alignment, with 15 Gauss-Newton iterations and 0.25 m history voxels for a wider reach.
pub fn baseline_config() -> TrackerConfig {
    let mut c = TrackerConfig::fast();
    c.use_shape_loss = false;
    c.init_code = false;
    c.adapt_frames = 0;
    c.coarse_iters = 0;
    c.pose_iters = 15;
    c.centroid_init = true;
    // Coarser voxels reach farther in the 27-voxel search (about 0.25-0.5 m).
    c.history_voxel = 0.25;
    c.chamfer_max_dist = 0.5;
    c
}

/// A row that switches one mechanism off: its name and the switch.
type Ablation = (&'static str, fn(&mut TrackerConfig));

/// The rows of the paper's tables (Tables 3-4, Fig. 3) plus the baseline.
pub fn standard_configs(paper_subset: usize) -> Vec<EvalConfig> {
    let row = |name: &str, config: TrackerConfig| EvalConfig {
        name: name.into(),
        config,
        shape: ScoredShape::Decoder,
        subset: 1,
        embedded: false,
        int8: false,
        device_model: false,
        score_shape: true,
        method: Method::Sdf,
    };
    let fast = TrackerConfig::fast();
    let mut rows = vec![row("full (fast)", fast)];
    rows.push(row("fast v1 (first release)", TrackerConfig::fast_v1()));
    rows.push(row("embedded preset", TrackerConfig::embedded()));
    // Each real-scan mechanism off in turn.
    let ablations: [Ablation; 8] = [
        ("w/o scan ground", |c| c.ground_from_scan = false),
        ("w/o recovery", |c| c.recovery = false),
        ("w/o frame-1 registration", |c| {
            c.register_first_motion = false
        }),
        ("w/o multi-start", |c| c.multi_start = false),
        ("w/o kinematic gate", |c| c.kinematic_gate = false),
        ("w/o frame Chamfer", |c| c.frame_chamfer = false),
        ("w/o guarded adaptation", |c| c.guarded_adaptation = false),
        ("code before pose", |c| c.code_before_pose = true),
    ];
    for (name, off) in ablations {
        let mut c = fast;
        off(&mut c);
        rows.push(row(name, c));
    }
    let mut paper = row("full (paper)", TrackerConfig::paper());
    paper.subset = paper_subset.max(1);
    rows.push(paper);
    rows.push(row(
        "w/o shape loss",
        TrackerConfig {
            use_shape_loss: false,
            ..fast
        },
    ));
    rows.push(row(
        "w/o Chamfer loss",
        TrackerConfig {
            use_chamfer: false,
            ..fast
        },
    ));
    rows.push(row(
        "w/o regulariser",
        TrackerConfig {
            use_regulariser: false,
            ..fast
        },
    ));
    rows.push(EvalConfig {
        name: "baseline (standard ICP)".into(),
        config: TrackerConfig::fast(),
        shape: ScoredShape::Aggregated,
        subset: 1,
        embedded: false,
        int8: false,
        device_model: false,
        score_shape: true,
        method: Method::StandardIcp,
    });
    rows.push(EvalConfig {
        name: "baseline (LM-ICP)".into(),
        config: baseline_config(),
        shape: ScoredShape::Aggregated,
        subset: 1,
        embedded: false,
        int8: false,
        device_model: false,
        score_shape: true,
        method: Method::Sdf,
    });
    let mut embedded = row("embedded capacities (fast)", fast);
    embedded.embedded = true;
    rows.push(embedded);
    let mut int8 = row("int8 model (fast)", fast);
    int8.int8 = true;
    rows.push(int8);
    // What the microcontroller runs: the embedded preset, its capacities, the int8 model.
    let mut device = row(
        "embedded preset (int8 model + device capacities)",
        TrackerConfig::embedded(),
    );
    device.embedded = true;
    device.int8 = true;
    rows.push(device);
    // The same with the device model, a seventh of the default model's multiply-adds.
    let mut narrow = row(
        "embedded preset (device model + device capacities)",
        TrackerConfig::embedded(),
    );
    narrow.embedded = true;
    narrow.int8 = true;
    narrow.device_model = true;
    rows.push(narrow);
    for n in [0u32, 1, 5, 10] {
        rows.push(row(
            &format!("adapt first {n}"),
            TrackerConfig {
                adapt_frames: n,
                ..fast
            },
        ));
    }
    rows
}

/// Per-tracklet facts the split and the bins need.
#[derive(Debug, Clone, Serialize)]
pub struct TrackletInfo {
    /// File name.
    pub name: String,
    /// Frames.
    pub frames: usize,
    /// Mean ground-truth object points over the first [`DIFFICULTY_FRAMES`] frames.
    pub mean_points_first10: f64,
    /// Mean distance of the target from the sensor (m).
    pub mean_distance: f64,
    /// The LiDAR_SOT class, set over the whole suite by [`assign_difficulty`] (`None` before).
    pub difficulty: Option<Difficulty>,
    /// "synthetic" (a simulated scene), "real" (a simulated target in a recorded scan) or
    /// "recorded" (a log the simulator did not make).
    pub background: &'static str,
    /// "family" (a held-out shape of the training family), "outside" (a vehicle built
    /// another way) or "recorded".
    pub shape_source: &'static str,
}

/// Mean distance of the target from the sensor: the simulator records it in its metadata
/// (`distance_mean`); without it the log frame's origin is taken as the sensor (sensor-frame
/// logs such as KITTI).
fn mean_distance(t: &Tracklet, gt: &[Option<sdftrack_core::geometry::BoundingBox>]) -> f64 {
    if let Some(d) = t
        .metadata
        .get(SIM_METADATA)
        .and_then(|m| m.get("distance_mean"))
        .and_then(|s| s.parse::<f64>().ok())
    {
        return d;
    }
    let d: Vec<f64> = gt
        .iter()
        .flatten()
        .map(|b| f64::from(b.pose.x).hypot(f64::from(b.pose.y)))
        .collect();
    if d.is_empty() {
        0.0
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    }
}

/// Facts of one tracklet for the target track.
pub fn tracklet_info(name: &str, t: &Tracklet, track_id: &str) -> TrackletInfo {
    let gt = ground_truth(t, track_id);
    let mut counts = Vec::new();
    for (scan, b) in t.scans.iter().zip(gt.iter()).take(DIFFICULTY_FRAMES) {
        if let Some(b) = b {
            counts.push(scan.points.iter().filter(|p| b.contains(**p, 1.0)).count() as f64);
        }
    }
    let mean_points_first10 = if counts.is_empty() {
        0.0
    } else {
        counts.iter().sum::<f64>() / counts.len() as f64
    };
    let sim = t.metadata.get(SIM_METADATA);
    let background = match sim {
        None => "recorded",
        Some(m) if m.contains_key("background") => "real",
        Some(_) => "synthetic",
    };
    let shape_source = match sim.map(|m| m.get("shape_source").map(String::as_str)) {
        None => "recorded",
        Some(Some("outside")) => "outside",
        Some(_) => "family",
    };
    TrackletInfo {
        name: name.into(),
        frames: t.scans.len(),
        mean_points_first10,
        mean_distance: mean_distance(t, &gt),
        difficulty: None,
        background,
        shape_source,
    }
}

/// The LiDAR_SOT split of the suite ([`split_by_points`] on the mean points over the first
/// frames, the simulator's rule).
pub fn assign_difficulty(infos: &mut [TrackletInfo]) {
    let keys: Vec<f64> = infos.iter().map(|i| i.mean_points_first10).collect();
    for (info, d) in infos.iter_mut().zip(split_by_points(&keys)) {
        info.difficulty = Some(d);
    }
}

/// Per-frame scores of one tracked tracklet (frame 0 left out).
#[derive(Debug, Clone, Serialize)]
pub struct TrackletScore {
    /// Index in the suite.
    pub index: usize,
    /// IoU per frame (frames 1..).
    pub ious: Vec<f32>,
    /// Centre distance per frame (m).
    pub dists: Vec<f32>,
    /// Shape scores (None when the log has no ground truth for them).
    pub shape: Option<crate::shape_eval::ShapeScores>,
    /// Frames tracked (frame 0 included).
    pub frames: usize,
    /// Tracking wall time (s).
    pub seconds: f64,
    /// Pose iterations summed over the scored frames.
    pub iterations: u64,
}

/// Tracks `t` with `model` (the embedded capacities when `cfg` says so) and scores the run;
/// the shape is meshed with the decoder that tracked it.
fn track_and_score<D>(
    index: usize,
    t: &Tracklet,
    model: &D,
    cfg: &EvalConfig,
    opts: &TrackOptions,
) -> Option<TrackletScore>
where
    D: crate::accel::HostDecoder,
    D::Prepared: Sync,
{
    let run = match (cfg.method, cfg.embedded) {
        (Method::StandardIcp, _) => crate::icp::track_icp(t, opts),
        (Method::Sdf, true) => track_embedded(model, t, opts),
        (Method::Sdf, false) => track(model, t, opts),
    }
    .ok()?;
    Some(score_run(
        index,
        t,
        &run,
        model,
        cfg.score_shape.then_some(cfg.shape),
    ))
}

/// Scores a run against the log's ground truth.
pub fn score_run<D>(
    index: usize,
    t: &Tracklet,
    run: &TrackRun,
    model: &D,
    shape: Option<ScoredShape>,
) -> TrackletScore
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    let mut ious = Vec::new();
    let mut dists = Vec::new();
    let mut iterations = 0u64;
    for (g, f) in scored_frames(t, run) {
        ious.push(sdftrack_core::metrics::iou_3d(&g, &f.result.bbox));
        dists.push(sdftrack_core::metrics::center_distance(&g, &f.result.bbox));
        iterations += u64::from(f.result.iterations);
    }
    let shape = match shape {
        Some(source) => crate::shape_eval::score_tracklet_shape(t, run, model, source),
        None => None,
    };
    TrackletScore {
        index,
        ious,
        dists,
        shape,
        frames: run.frames.len(),
        seconds: run.seconds,
        iterations,
    }
}

/// Pooled numbers of one group of tracklets.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GroupScores {
    /// Tracklets in the group.
    pub tracklets: usize,
    /// Frames scored.
    pub frames: usize,
    /// Success (x100).
    pub success: f64,
    /// Precision (x100).
    pub precision: f64,
    /// Accuracy: mean IoU (x100).
    pub accuracy: f64,
    /// Robustness (x100).
    pub robustness: f64,
    /// ACD against the true surface (m^2 x100), mean over tracklets.
    pub acd: f64,
    /// Recall@0.2 m against the true surface (%).
    pub recall: f64,
    /// ACD against the aggregated ground-truth points (m^2 x100).
    pub acd_points: f64,
    /// Recall against the aggregated ground-truth points (%).
    pub recall_points: f64,
    /// Frames per second per object on one core (tracking loop only).
    pub fps: f64,
    /// Mean pose iterations per scored frame.
    pub iterations: f64,
}

/// Pools scores (in the given order).
pub fn pool<'a>(scores: impl IntoIterator<Item = &'a TrackletScore>) -> GroupScores {
    let mut m = TrackingMetrics::new();
    let (mut n, mut frames, mut tracked, mut secs) = (0usize, 0usize, 0usize, 0.0f64);
    let mut iterations = 0u64;
    let (mut acd, mut rec, mut acdp, mut recp, mut ns) = (0.0, 0.0, 0.0, 0.0, 0usize);
    for s in scores {
        for (&i, &d) in s.ious.iter().zip(s.dists.iter()) {
            m.push(i, d);
        }
        m.end_tracklet();
        n += 1;
        frames += s.ious.len();
        tracked += s.frames;
        secs += s.seconds;
        iterations += s.iterations;
        if let Some(sh) = &s.shape {
            acd += sh.acd_surface;
            rec += sh.recall_surface;
            acdp += sh.acd_points;
            recp += sh.recall_points;
            ns += 1;
        }
    }
    let div = |v: f64| if ns > 0 { v / ns as f64 } else { f64::NAN };
    GroupScores {
        tracklets: n,
        frames,
        success: m.success(),
        precision: m.precision(),
        accuracy: 100.0 * m.accuracy(),
        robustness: 100.0 * m.robustness(),
        acd: div(acd) * 100.0,
        recall: div(rec),
        acd_points: div(acdp) * 100.0,
        recall_points: div(recp),
        fps: if secs > 0.0 {
            tracked as f64 / secs
        } else {
            0.0
        },
        iterations: if frames > 0 {
            iterations as f64 / frames as f64
        } else {
            0.0
        },
    }
}

/// Runs one configuration over the suite (in parallel, deterministic).
pub fn run_config(
    cfg: &EvalConfig,
    model: &DefaultMlp,
    qmodel: &DefaultQMlp,
    device: &DeviceQMlp,
    suite: &[(String, Tracklet)],
    progress: &(dyn Fn() + Sync),
) -> Vec<TrackletScore> {
    let picked: Vec<usize> = (0..suite.len())
        .filter(|i| i % cfg.subset.max(1) == 0)
        .collect();
    let mut scores: Vec<TrackletScore> = picked
        .par_iter()
        .filter_map(|&i| {
            let (_, t) = &suite[i];
            let opts = TrackOptions {
                config: cfg.config,
                ..TrackOptions::default()
            };
            let s = if cfg.device_model {
                track_and_score(i, t, device, cfg, &opts)
            } else if cfg.int8 {
                track_and_score(i, t, qmodel, cfg, &opts)
            } else {
                track_and_score(i, t, model, cfg, &opts)
            }?;
            progress();
            Some(s)
        })
        .collect();
    scores.sort_by_key(|s| s.index);
    scores
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `eval --only` splits its list at commas and matches whole names: a row whose name holds
    /// a comma could never be chosen, and two rows of one name would be chosen together.
    #[test]
    fn every_row_can_be_named_in_only() {
        let rows = standard_configs(1);
        let mut names: Vec<&str> = rows.iter().map(|c| c.name.as_str()).collect();
        for n in &names {
            assert!(!n.contains(','), "row {n:?} holds a comma");
            assert_eq!(n.trim(), *n, "row {n:?} has outer spaces");
        }
        let count = names.len();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), count, "two rows share a name");
        // What the device runs: the embedded preset, the int8 model, the device's capacities.
        let device = rows
            .iter()
            .find(|c| c.name == "embedded preset (int8 model + device capacities)")
            .expect("the device row");
        assert!(device.int8 && device.embedded && !device.device_model);
        assert_eq!(device.config, TrackerConfig::embedded());
        let narrow = rows
            .iter()
            .find(|c| c.name == "embedded preset (device model + device capacities)")
            .expect("the device model's row");
        assert!(narrow.int8 && narrow.embedded && narrow.device_model);
        assert_eq!(narrow.config, TrackerConfig::embedded());
    }
}
