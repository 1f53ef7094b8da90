//! Tracking a decoded tracklet: the one loop every shell runs (CLI, eval, wasm, firmware
//! checks), so they cannot drift apart.

use crate::accel::{HostDecoder, Level, Wide};
use crate::{Scan, TrackBox, Tracklet};
use sdftrack_core::geometry::BoundingBox;
use sdftrack_core::model::SdfDecoder;
use sdftrack_core::track::{Engine, FrameResult, Health, TrackerConfig};
use std::fmt;

/// What to track and how.
#[derive(Debug, Clone)]
pub struct TrackOptions {
    /// Tracker settings.
    pub config: TrackerConfig,
    /// The track id whose first box starts the tracker (default: "target" when present, else
    /// the first box of the first scan).
    pub track_id: Option<String>,
    /// A first box given by hand (`--init`), instead of the log's.
    pub init: Option<BoundingBox>,
    /// Keep each frame's object points (for the output log).
    pub keep_points: bool,
    /// Which compilation of the decoder's kernels runs (the same bits; only the speed).
    pub kernels: Level,
}

impl Default for TrackOptions {
    fn default() -> Self {
        Self {
            config: TrackerConfig::fast(),
            track_id: None,
            init: None,
            keep_points: false,
            kernels: Level::detect(),
        }
    }
}

/// Why a tracklet could not be tracked.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackError {
    /// The log has no scans.
    NoScans,
    /// No first box: none in the log for the first scan and none given (each shell says how
    /// its users give one).
    NoFirstBox,
    /// The requested track id has no box in the first scan.
    UnknownTrack(String),
    /// The requested track id has no box in any scan.
    NoBoxOfTrack(String),
    /// The first box cannot start a tracker: (track id, what is wrong).
    BadFirstBox(String, String),
}

impl fmt::Display for TrackError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoScans => write!(f, "the log has no point-cloud scans"),
            Self::NoFirstBox => write!(f, "no box for the first scan and no first box given"),
            Self::UnknownTrack(id) => write!(f, "track id {id:?} has no box in the first scan"),
            Self::NoBoxOfTrack(id) => write!(f, "track id {id:?} has no box in any scan"),
            Self::BadFirstBox(id, why) => {
                write!(f, "the first box of track {id:?} cannot be tracked: {why}")
            }
        }
    }
}

impl std::error::Error for TrackError {}

/// One tracked frame.
#[derive(Debug, Clone)]
pub struct TrackedFrame {
    /// Log time of the scan.
    pub time_ns: u64,
    /// The tracker's result.
    pub result: FrameResult,
    /// The points used (world frame), when `keep_points`.
    pub object_points: Vec<[f32; 3]>,
    /// The shape code after this frame.
    pub code: Vec<f32>,
}

impl TrackedFrame {
    /// The names of the result's values that are not finite (pose, size, losses, the shape
    /// code); empty for a sound frame. A frame with any is flagged, never written as numbers.
    pub fn non_finite(&self) -> Vec<&'static str> {
        let r = &self.result;
        let p = r.pose;
        let b = r.bbox;
        let mut bad = Vec::new();
        if ![p.x, p.y, p.z, p.yaw].iter().all(|v| v.is_finite()) {
            bad.push("pose");
        }
        if ![b.pose.x, b.pose.y, b.pose.z, b.pose.yaw, b.l, b.w, b.h]
            .iter()
            .all(|v| v.is_finite())
        {
            bad.push("size");
        }
        if !r.sdf_loss.is_finite() {
            bad.push("sdf_loss");
        }
        if !r.chamfer_loss.is_finite() {
            bad.push("chamfer_loss");
        }
        if !self.code.iter().all(|v| v.is_finite()) {
            bad.push("code");
        }
        if !self.object_points.iter().flatten().all(|v| v.is_finite()) {
            bad.push("object_points");
        }
        bad
    }
}

/// Checks a box a tracker may start from: finite pose, positive finite size (as `--init`
/// is checked). The message says which value is wrong.
pub fn check_box(b: &BoundingBox) -> Result<(), String> {
    let p = b.pose;
    for (name, v) in [("x", p.x), ("y", p.y), ("z", p.z), ("yaw", p.yaw)] {
        if !v.is_finite() {
            return Err(format!("position/yaw {name} is {v} (must be finite)"));
        }
    }
    for (name, v) in [("length", b.l), ("width", b.w), ("height", b.h)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("{name} is {v} (must be positive and finite)"));
        }
    }
    Ok(())
}

/// A whole tracked tracklet.
#[derive(Debug, Clone)]
pub struct TrackRun {
    /// The tracked id.
    pub track_id: String,
    /// The first box.
    pub first_box: BoundingBox,
    /// The scan of `frames[0]`: the first with a box of the track (0 for `--init`).
    pub first_scan: usize,
    /// Per-frame results, frame 0 (the given box) included; `frames[j]` is scan
    /// `first_scan + j`.
    pub frames: Vec<TrackedFrame>,
    /// The history's points at the end (object frame, metres).
    pub history: Vec<[f32; 3]>,
    /// Object-to-model scale of the track.
    pub model_scale: f32,
    /// Wall time of the tracking loop alone (s).
    pub seconds: f64,
}

impl TrackRun {
    /// This run's frame of scan `scan`, if it tracked that scan.
    pub fn frame_of_scan(&self, scan: usize) -> Option<&TrackedFrame> {
        self.frames.get(scan.checked_sub(self.first_scan)?)
    }

    /// The final shape code.
    pub fn final_code(&self) -> &[f32] {
        self.frames.last().map_or(&[], |f| f.code.as_slice())
    }

    /// What the user should know about this run although it completed: a first box holding
    /// no point, every later frame lost, frames with non-finite results. One line each.
    pub fn warnings(&self) -> Vec<String> {
        let mut t = FrameTally::default();
        for f in &self.frames {
            t.add(f);
        }
        t.warnings()
    }
}

/// What [`TrackRun::warnings`] reports, gathered one frame at a time (for runs whose frames
/// are not kept).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FrameTally {
    frames: usize,
    first_points_in_crop: Option<u32>,
    later_lost: usize,
    non_finite: usize,
}

impl FrameTally {
    /// Counts the next frame of the run.
    pub fn add(&mut self, f: &TrackedFrame) {
        if self.frames == 0 {
            self.first_points_in_crop = Some(f.result.points_in_crop);
        } else if f.result.health == Health::Lost {
            self.later_lost += 1;
        }
        if !f.non_finite().is_empty() {
            self.non_finite += 1;
        }
        self.frames += 1;
    }

    /// The warnings of [`TrackRun::warnings`] for the frames counted.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.first_points_in_crop == Some(0) {
            w.push(
                "the first box holds no point of the first scan (is it in the scan's frame and place?)"
                    .to_string(),
            );
        }
        let later = self.frames.saturating_sub(1);
        if later > 0 && self.later_lost == later {
            w.push(format!("all {later} frames after the first were Lost"));
        }
        if self.non_finite > 0 {
            w.push(format!(
                "{} of {} frames gave non-finite results (flagged NonFinite, left out of the output log)",
                self.non_finite, self.frames
            ));
        }
        w
    }
}

/// The track id tracked when none is named and the log's first boxes include it (the
/// simulator's object; otherwise the first box of the first scan with boxes).
pub const DEFAULT_TRACK: &str = "target";

/// Picks the track id and first box.
pub fn first_box(t: &Tracklet, opts: &TrackOptions) -> Result<(String, BoundingBox), TrackError> {
    first_box_of(t.scans.len(), t.boxes.first().map(Vec::as_slice), opts)
}

/// Picks the track id and first box from a log of `scans` scans whose first scan has
/// `first_boxes` (the streaming reader's view of [`first_box`]).
pub fn first_box_of(
    scans: usize,
    first_boxes: Option<&[TrackBox]>,
    opts: &TrackOptions,
) -> Result<(String, BoundingBox), TrackError> {
    if scans == 0 {
        return Err(TrackError::NoScans);
    }
    if let Some(b) = opts.init {
        let id = opts.track_id.clone().unwrap_or_else(|| "init".into());
        check_box(&b).map_err(|why| TrackError::BadFirstBox(id.clone(), why))?;
        return Ok((id, b));
    }
    let boxes = first_boxes.ok_or(TrackError::NoFirstBox)?;
    let pick = match &opts.track_id {
        Some(id) => boxes
            .iter()
            .find(|b| &b.track_id == id)
            .ok_or_else(|| TrackError::UnknownTrack(id.clone()))?,
        None => boxes
            .iter()
            .find(|b| b.track_id == DEFAULT_TRACK)
            .or_else(|| boxes.first())
            .ok_or(TrackError::NoFirstBox)?,
    };
    check_box(&pick.bbox).map_err(|why| TrackError::BadFirstBox(pick.track_id.clone(), why))?;
    Ok((pick.track_id.clone(), pick.bbox))
}

/// Where a track starts and ends in a log.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSpan {
    /// The tracked id.
    pub track_id: String,
    /// Its first box.
    pub first_box: BoundingBox,
    /// The scans tracked: from its first box to its last, or to the end of the log when all the
    /// log's boxes are on one scan (all scans from 0 for `--init`).
    pub scans: std::ops::Range<usize>,
}

/// Picks the track id, its first box and the scans to track: the object's span in the log,
/// from the first scan with its box to the last (a KITTI object enters and leaves the
/// sequence). A log whose boxes are all on one scan is a start, not labels (the usual
/// single-object case: boxes on the first frame, the rest to be tracked): its objects are
/// tracked to the end of the log. Without a track id: "target" when the first scan with boxes has it, else that
/// scan's first box. With `init`, every scan from the first.
pub fn track_span(t: &Tracklet, opts: &TrackOptions) -> Result<TrackSpan, TrackError> {
    track_span_of(t.scans.len(), &t.boxes, opts)
}

/// [`track_span`] for a log of `scans` scans whose boxes per scan are `boxes` (the streaming
/// reader's view: its boxes are read at once, the scans one at a time).
pub fn track_span_of(
    scans: usize,
    boxes: &[Vec<TrackBox>],
    opts: &TrackOptions,
) -> Result<TrackSpan, TrackError> {
    if scans == 0 {
        return Err(TrackError::NoScans);
    }
    if let Some(b) = opts.init {
        let id = opts.track_id.clone().unwrap_or_else(|| "init".into());
        check_box(&b).map_err(|why| TrackError::BadFirstBox(id.clone(), why))?;
        return Ok(TrackSpan {
            track_id: id,
            first_box: b,
            scans: 0..scans,
        });
    }
    let per_scan = boxes.iter().take(scans);
    let id = match &opts.track_id {
        Some(id) => id.clone(),
        None => {
            let first = per_scan
                .clone()
                .find(|b| !b.is_empty())
                .ok_or(TrackError::NoFirstBox)?;
            first
                .iter()
                .find(|b| b.track_id == DEFAULT_TRACK)
                .or_else(|| first.first())
                .ok_or(TrackError::NoFirstBox)?
                .track_id
                .clone()
        }
    };
    let of_id = |bs: &Vec<TrackBox>| bs.iter().find(|b| b.track_id == id).map(|b| b.bbox);
    let (start, first) = per_scan
        .clone()
        .enumerate()
        .find_map(|(i, bs)| of_id(bs).map(|b| (i, b)))
        .ok_or_else(|| TrackError::NoBoxOfTrack(id.clone()))?;
    let last = per_scan
        .enumerate()
        .rev()
        .find(|(_, bs)| of_id(bs).is_some())
        .map_or(start, |(i, _)| i);
    check_box(&first).map_err(|why| TrackError::BadFirstBox(id.clone(), why))?;
    let labelled = boxes.iter().take(scans).filter(|b| !b.is_empty()).count() > 1;
    let end = if labelled { last + 1 } else { scans };
    Ok(TrackSpan {
        track_id: id,
        first_box: first,
        scans: start..end,
    })
}

/// Every track id with a box in the log, in order of first appearance (`--all-tracks`).
pub fn all_track_ids(t: &Tracklet) -> Vec<String> {
    all_track_ids_of(&t.boxes)
}

/// [`all_track_ids`] of a log whose boxes per scan are `boxes`.
pub fn all_track_ids_of(boxes: &[Vec<TrackBox>]) -> Vec<String> {
    let mut ids: Vec<String> = Vec::new();
    for b in boxes.iter().flatten() {
        if !ids.contains(&b.track_id) {
            ids.push(b.track_id.clone());
        }
    }
    ids
}

/// Tracks one object through the tracklet with `model` and the default capacities, over its
/// [`track_span`] (every scan when the object has a box in each, as in the suites).
pub fn track<D: HostDecoder>(
    model: &D,
    t: &Tracklet,
    opts: &TrackOptions,
) -> Result<TrackRun, TrackError> {
    track_with::<D, 512, 4096, 8192>(model, t, opts)
}

/// Tracks with the microcontroller's capacities (`EmbeddedTracker`: 256 points, 1024 voxels).
pub fn track_embedded<D: HostDecoder>(
    model: &D,
    t: &Tracklet,
    opts: &TrackOptions,
) -> Result<TrackRun, TrackError> {
    track_with::<D, 256, 1024, 2048>(model, t, opts)
}

/// Tracks with `P` points per frame and `N` history voxels (`S = 2 N` slots).
pub fn track_with<D: HostDecoder, const P: usize, const N: usize, const S: usize>(
    model: &D,
    t: &Tracklet,
    opts: &TrackOptions,
) -> Result<TrackRun, TrackError> {
    let span = track_span(t, opts)?;
    // The host's widest vector unit (the same bits as the baseline kernels).
    let wide = model.wide_at(opts.kernels);
    let mut stepper =
        TrackStepper::<Wide<'_, D>, P, N, S>::new(&wide, span.track_id, span.first_box, opts)
            .from_scan(span.scans.start);
    let frames = t
        .scans
        .get(span.scans.clone())
        .unwrap_or(&[])
        .iter()
        .map(|scan| stepper.step(scan))
        .collect();
    Ok(stepper.into_run(frames))
}

/// `f()` and its wall time (s). The browser build (wasm32-unknown-unknown) has no clock in
/// `std`, so its time is zero there.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    #[cfg(not(all(target_arch = "wasm32", target_os = "unknown")))]
    {
        let start = std::time::Instant::now();
        let v = f();
        (v, start.elapsed().as_secs_f64())
    }
    #[cfg(all(target_arch = "wasm32", target_os = "unknown"))]
    {
        (f(), 0.0)
    }
}

/// The tracking loop of [`track_with`], fed one scan at a time: for logs read one scan at a
/// time ([`LogReader`](crate::LogReader)), and for several tracks stepped together over
/// one pass of the scans. Frame 0 starts the tracker from the first box, each later scan
/// steps it; the frames are the same bits as [`track_with`]'s.
pub struct TrackStepper<'m, D: SdfDecoder<64>, const P: usize, const N: usize, const S: usize> {
    tracker: Box<Engine<'m, D, 64, P, N, S>>,
    track_id: String,
    first: BoundingBox,
    keep_points: bool,
    first_scan: usize,
    frames: usize,
    seconds: f64,
}

/// A [`TrackStepper`] with the default capacities (those of [`track`]).
pub type Stepper<'m, D> = TrackStepper<'m, D, 512, 4096, 8192>;

impl<D: SdfDecoder<64>, const P: usize, const N: usize, const S: usize> fmt::Debug
    for TrackStepper<'_, D, P, N, S>
{
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TrackStepper")
            .field("track_id", &self.track_id)
            .field("frames", &self.frames)
            .finish()
    }
}

impl<'m, D: SdfDecoder<64>, const P: usize, const N: usize, const S: usize>
    TrackStepper<'m, D, P, N, S>
{
    /// A tracker for `track_id` that starts from `first` at the first scan it is given
    /// (`first` as [`first_box`] or [`first_box_of`] picked it).
    pub fn new(model: &'m D, track_id: String, first: BoundingBox, opts: &TrackOptions) -> Self {
        TrackStepper {
            tracker: Box::new(Engine::new(model, opts.config)),
            track_id,
            first,
            keep_points: opts.keep_points,
            first_scan: 0,
            frames: 0,
            seconds: 0.0,
        }
    }

    /// The same stepper, for a track whose first frame is scan `first_scan` of the log (its
    /// [`TrackSpan`]'s start; the run records it).
    pub fn from_scan(mut self, first_scan: usize) -> Self {
        self.first_scan = first_scan;
        self
    }

    /// The scan of the track's first frame.
    pub fn first_scan(&self) -> usize {
        self.first_scan
    }

    /// Tracks the next scan (the first one starts the tracker).
    pub fn step(&mut self, scan: &Scan) -> TrackedFrame {
        let (result, seconds) = timed(|| {
            if self.frames == 0 {
                self.tracker.init(&self.first, &scan.points)
            } else {
                self.tracker.step(&scan.points, None)
            }
        });
        let frame = TrackedFrame {
            time_ns: scan.time_ns,
            result,
            object_points: if self.keep_points {
                self.tracker.object_points().to_vec()
            } else {
                Vec::new()
            },
            code: self.tracker.code().to_vec(),
        };
        self.frames += 1;
        self.seconds += seconds;
        frame
    }

    /// The tracker (its state, the points it used, its shape code).
    pub fn tracker(&self) -> &Engine<'m, D, 64, P, N, S> {
        &self.tracker
    }

    /// The tracked id.
    pub fn track_id(&self) -> &str {
        &self.track_id
    }

    /// The first box.
    pub fn first_box(&self) -> BoundingBox {
        self.first
    }

    /// Object-to-model scale of the track.
    pub fn model_scale(&self) -> f32 {
        self.tracker.model_scale()
    }

    /// Scans tracked so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Wall time spent tracking so far (s).
    pub fn seconds(&self) -> f64 {
        self.seconds
    }

    /// The run, with `frames` the frames [`step`](Self::step) returned (all of them, or fewer
    /// where the caller kept only what it needs).
    pub fn into_run(self, frames: Vec<TrackedFrame>) -> TrackRun {
        TrackRun {
            track_id: self.track_id,
            first_box: self.first,
            first_scan: self.first_scan,
            frames,
            history: {
                let mut h = Vec::new();
                self.tracker.for_each_history_point(|p| h.push(p));
                h
            },
            model_scale: self.tracker.model_scale(),
            seconds: self.seconds,
        }
    }
}

/// The ground-truth box of `track_id` in each scan (None where the log has none).
pub fn ground_truth(t: &Tracklet, track_id: &str) -> Vec<Option<BoundingBox>> {
    t.boxes
        .iter()
        .map(|bs| bs.iter().find(|b| b.track_id == track_id).map(|b| b.bbox))
        .collect()
}

/// The frames a run is scored on, each with its ground truth: every frame after the first
/// (whose box is given) where the log has a box for the run's track.
pub fn scored_frames<'a>(
    t: &Tracklet,
    run: &'a TrackRun,
) -> impl Iterator<Item = (BoundingBox, &'a TrackedFrame)> + 'a {
    let gt = ground_truth(t, &run.track_id);
    run.frames
        .iter()
        .zip(gt)
        .skip(1)
        .filter_map(|(f, g)| g.map(|g| (g, f)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::geometry::Pose;

    fn car(x: f32, l: f32) -> BoundingBox {
        BoundingBox::new(Pose::new(x, 0.0, 0.8, 0.0), l, 1.8, 1.5)
    }

    fn log_with(b: BoundingBox) -> Tracklet {
        Tracklet {
            scans: vec![Scan::default()],
            boxes: vec![vec![TrackBox {
                track_id: "target".into(),
                bbox: b,
            }]],
            ..Default::default()
        }
    }

    #[test]
    fn a_track_spans_its_labels_or_runs_to_the_end_from_a_start() {
        let b = |id: &str, x: f32| TrackBox {
            track_id: id.into(),
            bbox: car(x, 4.0),
        };
        // Scan k's boxes: "a" on scans 2..=5, "b" on scan 1 only.
        let boxes: Vec<Vec<TrackBox>> = (0..9)
            .map(|k| {
                let mut v = Vec::new();
                if (2..=5).contains(&k) {
                    v.push(b("a", k as f32));
                }
                if k == 1 {
                    v.push(b("b", 3.0));
                }
                v
            })
            .collect();
        let span = |id: &str| {
            let opts = TrackOptions {
                track_id: Some(id.into()),
                ..TrackOptions::default()
            };
            track_span_of(9, &boxes, &opts).unwrap().scans
        };
        // Labels on several scans: each object from its first box to its last, also one seen
        // on a single scan only.
        assert_eq!(span("a"), 2..6);
        assert_eq!(span("b"), 1..2);
        // Without an id: the first scan with boxes names the object ("b" here).
        let first = track_span_of(9, &boxes, &TrackOptions::default()).unwrap();
        assert_eq!((first.track_id.as_str(), first.scans), ("b", 1..2));
        // Boxes on one scan only (a start, not labels): tracked to the end of the log.
        let start: Vec<Vec<TrackBox>> = (0..9)
            .map(|k| {
                if k == 1 {
                    vec![b("a", 1.0), b("b", 3.0)]
                } else {
                    Vec::new()
                }
            })
            .collect();
        for id in ["a", "b"] {
            let opts = TrackOptions {
                track_id: Some(id.into()),
                ..TrackOptions::default()
            };
            assert_eq!(track_span_of(9, &start, &opts).unwrap().scans, 1..9, "{id}");
        }
    }

    #[test]
    fn a_first_box_is_checked_like_init() {
        assert!(first_box(&log_with(car(10.0, 4.0)), &TrackOptions::default()).is_ok());
        for (b, says) in [
            (car(10.0, 0.0), "length is 0"),
            (car(10.0, -4.0), "length is -4"),
            (car(f32::NAN, 4.0), "x is NaN"),
            (car(10.0, f32::INFINITY), "length is inf"),
        ] {
            let err = first_box(&log_with(b), &TrackOptions::default()).unwrap_err();
            assert!(
                matches!(&err, TrackError::BadFirstBox(id, why) if id == "target" && why.contains(says)),
                "{err}"
            );
        }
        let opts = TrackOptions {
            init: Some(car(1.0, -1.0)),
            ..TrackOptions::default()
        };
        let err = first_box(&log_with(car(10.0, 4.0)), &opts).unwrap_err();
        assert!(matches!(err, TrackError::BadFirstBox(..)), "{err}");
    }

    fn frame(health: Health, in_crop: u32, sdf_loss: f32) -> TrackedFrame {
        TrackedFrame {
            time_ns: 0,
            result: FrameResult {
                pose: Pose::default(),
                bbox: car(0.0, 4.0),
                points_used: 0,
                points_in_crop: in_crop,
                invalid_points: 0,
                sdf_loss,
                chamfer_loss: 0.0,
                iterations: 0,
                shape_updated: false,
                health,
            },
            object_points: Vec::new(),
            code: vec![0.0; 4],
        }
    }

    fn run(frames: Vec<TrackedFrame>) -> TrackRun {
        TrackRun {
            track_id: "target".into(),
            first_box: car(0.0, 4.0),
            first_scan: 0,
            frames,
            history: Vec::new(),
            model_scale: 1.0,
            seconds: 0.0,
        }
    }

    #[test]
    fn warnings_tell_of_an_empty_first_box_lost_frames_and_non_finite_results() {
        let good = run(vec![frame(Health::Ok, 50, 0.1), frame(Health::Ok, 40, 0.1)]);
        assert!(good.warnings().is_empty());
        let empty = run(vec![
            frame(Health::NoPoints, 0, 0.0),
            frame(Health::Lost, 0, 0.0),
            frame(Health::Lost, 0, 0.0),
        ]);
        let w = empty.warnings();
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].contains("holds no point") && w[1].contains("all 2 frames"));
        let bad = run(vec![
            frame(Health::Ok, 50, 0.1),
            frame(Health::Ok, 40, f32::INFINITY),
        ]);
        assert_eq!(bad.frames[1].non_finite(), vec!["sdf_loss"]);
        assert!(bad.warnings()[0].contains("1 of 2 frames gave non-finite"));
    }
}
