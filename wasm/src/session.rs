//! One tracking session: an opened tracklet, the chosen model and preset, the tracker and the
//! live metrics, stepped one frame at a time by the page.
//!
//! The loop is the native one, not a copy of it: the track and its span are
//! `sdftrack_log::pipeline::track_span`'s (track "target", else the first box; from its first
//! box to its last), and each frame is one `pipeline::Stepper::step`, so the poses are the
//! CLI's bit for bit (checked by `tests/web/node_track.test.mjs`). Frame `i` of a session is
//! scan `first_scan + i` of the log.

use crate::model::{Models, Precision};
use crate::shape::{surface_points, Surface};
use sdftrack_core::geometry::BoundingBox;
use sdftrack_core::metrics::TrackingMetrics;
use sdftrack_core::model::{DefaultMlp, DefaultQMlp};
use sdftrack_core::track::{FrameResult, Health, TrackerConfig};
use sdftrack_log::accel::Wide;
use sdftrack_log::pipeline::{ground_truth, track_span, Stepper, TrackOptions, TrackSpan};
use sdftrack_log::{read_tracklet, ReadOptions, Scan, Tracklet};

/// The tracker's presets, by the export's code: 0 fast, 1 paper, 2 embedded.
pub fn preset(code: u32) -> Option<(TrackerConfig, &'static str)> {
    match code {
        0 => Some((TrackerConfig::fast(), "fast")),
        1 => Some((TrackerConfig::paper(), "paper")),
        2 => Some((TrackerConfig::embedded(), "embedded")),
        _ => None,
    }
}

/// The layout of a frame record ([`Session::frame`]): `FRAME_LEN` f32 values. Poses are the
/// tracker's f32 values unchanged, so their bits can be compared with the native ones.
pub mod field {
    /// Frame index.
    pub const INDEX: usize = 0;
    /// Tracked pose x, y, z, yaw (4 values).
    pub const POSE: usize = 1;
    /// Tracked box size l, w, h (3 values).
    pub const SIZE: usize = 5;
    /// 1 when the frame has a ground-truth box of the track, else 0.
    pub const HAS_GT: usize = 8;
    /// Ground-truth x, y, z, yaw, l, w, h (7 values; 0 without one).
    pub const GT: usize = 9;
    /// 3D IoU with the ground truth (NaN without one).
    pub const IOU: usize = 16;
    /// Centre distance to the ground truth (m; NaN without one).
    pub const DIST: usize = 17;
    /// Running Success (x100) over the evaluated frames (frame 0 left out).
    pub const SUCCESS: usize = 18;
    /// Running Precision (x100).
    pub const PRECISION: usize = 19;
    /// Running mean IoU (LiDAR_SOT's Accuracy), in [0, 1].
    pub const MEAN_IOU: usize = 20;
    /// Running Robustness, in [0, 1].
    pub const ROBUSTNESS: usize = 21;
    /// Frames evaluated so far.
    pub const EVALUATED: usize = 22;
    /// Points the tracker used.
    pub const POINTS_USED: usize = 23;
    /// Points in the crop before subsampling.
    pub const POINTS_IN_CROP: usize = 24;
    /// Non-finite points dropped.
    pub const INVALID: usize = 25;
    /// Health: 0 ok, 1 few points, 2 no points, 3 lost.
    pub const HEALTH: usize = 26;
    /// 1 when the shape code changed in this frame.
    pub const SHAPE_UPDATED: usize = 27;
    /// Pose iterations.
    pub const ITERATIONS: usize = 28;
    /// Mean smooth-L1 SDF loss.
    pub const SDF_LOSS: usize = 29;
    /// Mean Chamfer loss (m^2).
    pub const CHAMFER_LOSS: usize = 30;
    /// Points in the scan.
    pub const SCAN_POINTS: usize = 31;
    /// Values in a frame record.
    pub const FRAME_LEN: usize = 32;
}

/// The native stepper over the decoder chosen.
enum AnyStepper {
    F32(&'static DefaultMlp, Stepper<'static, DefaultMlp>),
    Int8(
        &'static DefaultQMlp,
        Stepper<'static, Wide<'static, DefaultQMlp>>,
    ),
}

/// An opened tracklet and the tracking state.
pub struct Session {
    tracklet: Tracklet,
    span: TrackSpan,
    truth: Vec<Option<BoundingBox>>,
    models: &'static Models,
    precision: Precision,
    preset: u32,
    tracker: AnyStepper,
    next: usize,
    metrics: TrackingMetrics,
    frame: [f32; field::FRAME_LEN],
}

impl core::fmt::Debug for Session {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Session")
            .field("track_id", &self.span.track_id)
            .field("frames", &self.frames())
            .field("next", &self.next)
            .finish()
    }
}

fn options(preset_code: u32) -> Result<TrackOptions, String> {
    let (config, _) = preset(preset_code).ok_or("unknown preset")?;
    Ok(TrackOptions {
        config,
        ..TrackOptions::default()
    })
}

fn new_stepper(
    models: &'static Models,
    precision: Precision,
    span: &TrackSpan,
    opts: &TrackOptions,
) -> Result<AnyStepper, String> {
    let (id, first) = (span.track_id.clone(), span.first_box);
    Ok(match precision {
        Precision::F32 => {
            let m = models
                .f32
                .as_deref()
                .ok_or("this model is an int8 blob: only the int8 decoder is available")?;
            AnyStepper::F32(m, Stepper::new(m, id, first, opts))
        }
        Precision::Int8 => {
            let m = models.int8;
            AnyStepper::Int8(m, Stepper::new(&models.int8_kernels, id, first, opts))
        }
    })
}

/// The scan of frame `i` of `span`.
fn frame_scan<'t>(tracklet: &'t Tracklet, span: &TrackSpan, i: usize) -> Option<&'t Scan> {
    let scan = span.scans.start.checked_add(i)?;
    span.scans
        .contains(&scan)
        .then(|| tracklet.scans.get(scan))
        .flatten()
}

impl Session {
    /// Reads the MCAP `bytes` and prepares to track them with `models`.
    pub fn open(
        bytes: &[u8],
        models: &'static Models,
        preset_code: u32,
        precision: Precision,
    ) -> Result<Self, String> {
        let tracklet = read_tracklet(bytes, &ReadOptions::default()).map_err(|e| e.to_string())?;
        let opts = options(preset_code)?;
        let span = track_span(&tracklet, &opts).map_err(|e| e.to_string())?;
        let truth = ground_truth(&tracklet, &span.track_id);
        let tracker = new_stepper(models, precision, &span, &opts)?;
        Ok(Self {
            tracklet,
            span,
            truth,
            models,
            precision,
            preset: preset_code,
            tracker,
            next: 0,
            metrics: TrackingMetrics::new(),
            frame: [0.0; field::FRAME_LEN],
        })
    }

    /// Starts over with another preset, precision or model (frame 0 is next).
    pub fn restart(
        &mut self,
        models: &'static Models,
        preset_code: u32,
        precision: Precision,
    ) -> Result<(), String> {
        let opts = options(preset_code)?;
        self.tracker = new_stepper(models, precision, &self.span, &opts)?;
        self.models = models;
        self.preset = preset_code;
        self.precision = precision;
        self.next = 0;
        self.metrics = TrackingMetrics::new();
        self.frame = [0.0; field::FRAME_LEN];
        Ok(())
    }

    /// Frames to track: the scans of the track's span.
    pub fn frames(&self) -> usize {
        self.span.scans.len()
    }

    /// The next frame [`Session::step`] tracks.
    pub fn next_frame(&self) -> usize {
        self.next
    }

    /// The tracked track id.
    pub fn track_id(&self) -> &str {
        &self.span.track_id
    }

    /// The models in use.
    pub fn models(&self) -> &'static Models {
        self.models
    }

    /// Preset code and precision.
    pub fn settings(&self) -> (u32, Precision) {
        (self.preset, self.precision)
    }

    /// The points of frame `i` (empty when there is no such frame).
    pub fn scan_points(&self, i: usize) -> &[[f32; 3]] {
        frame_scan(&self.tracklet, &self.span, i).map_or(&[], |s| s.points.as_slice())
    }

    /// Tracks the next frame and fills the frame record; returns the frame's index.
    pub fn step(&mut self) -> Result<usize, String> {
        let i = self.next;
        let scan = frame_scan(&self.tracklet, &self.span, i)
            .ok_or_else(|| format!("all {} frames are tracked", self.frames()))?;
        let frame = match &mut self.tracker {
            AnyStepper::F32(_, t) => t.step(scan),
            AnyStepper::Int8(_, t) => t.step(scan),
        };
        let scan_points = scan.points.len();
        let truth = self.truth.get(self.span.scans.start + i).copied().flatten();
        self.next = i + 1;
        self.fill_frame(i, &frame.result, truth, scan_points);
        Ok(i)
    }

    fn fill_frame(
        &mut self,
        i: usize,
        r: &FrameResult,
        truth: Option<BoundingBox>,
        scan_points: usize,
    ) {
        use field::*;
        let f = &mut self.frame;
        *f = [0.0; FRAME_LEN];
        f[INDEX] = i as f32;
        f[POSE..POSE + 4].copy_from_slice(&r.pose.to_array());
        f[SIZE..SIZE + 3].copy_from_slice(&[r.bbox.l, r.bbox.w, r.bbox.h]);
        f[IOU] = f32::NAN;
        f[DIST] = f32::NAN;
        if let Some(g) = truth {
            f[HAS_GT] = 1.0;
            f[GT..GT + 4].copy_from_slice(&g.pose.to_array());
            f[GT + 4..GT + 7].copy_from_slice(&[g.l, g.w, g.h]);
            let (iou, dist) = if i == 0 {
                // The first frame is given, not tracked: shown, but left out of the scores.
                (
                    sdftrack_core::metrics::iou_3d(&g, &r.bbox),
                    sdftrack_core::metrics::center_distance(&g, &r.bbox),
                )
            } else {
                self.metrics.push_boxes(&g, &r.bbox)
            };
            f[IOU] = iou;
            f[DIST] = dist;
        }
        let m = &self.metrics;
        // NaN until a frame with a ground-truth box has been scored.
        let score = |v: f64| if m.frames() > 0 { v as f32 } else { f32::NAN };
        f[SUCCESS] = score(m.success());
        f[PRECISION] = score(m.precision());
        f[MEAN_IOU] = score(m.accuracy());
        f[ROBUSTNESS] = score(m.robustness());
        f[EVALUATED] = m.frames() as f32;
        f[POINTS_USED] = f32::from(r.points_used);
        f[POINTS_IN_CROP] = r.points_in_crop as f32;
        f[INVALID] = r.invalid_points as f32;
        f[HEALTH] = match r.health {
            Health::Ok => 0.0,
            Health::FewPoints => 1.0,
            Health::NoPoints => 2.0,
            Health::Lost => 3.0,
            Health::Unexplained => 4.0,
        };
        f[SHAPE_UPDATED] = if r.shape_updated { 1.0 } else { 0.0 };
        f[ITERATIONS] = f32::from(r.iterations);
        f[SDF_LOSS] = r.sdf_loss;
        f[CHAMFER_LOSS] = r.chamfer_loss;
        f[SCAN_POINTS] = scan_points as f32;
    }

    /// The record of the last frame tracked (zeros before the first step).
    pub fn frame(&self) -> &[f32; field::FRAME_LEN] {
        &self.frame
    }

    /// The points the tracker used in the last frame (world frame).
    pub fn object_points(&self) -> &[[f32; 3]] {
        match &self.tracker {
            AnyStepper::F32(_, t) => t.tracker().object_points(),
            AnyStepper::Int8(_, t) => t.tracker().object_points(),
        }
    }

    /// The current shape as surface points and normals in the world frame (empty before the
    /// first step).
    pub fn shape(&self, resolution: u32) -> Surface {
        if self.next == 0 {
            return Surface::default();
        }
        match &self.tracker {
            AnyStepper::F32(m, t) => surface_points(*m, t.tracker().state(), resolution),
            AnyStepper::Int8(m, t) => surface_points(*m, t.tracker().state(), resolution),
        }
    }
}
