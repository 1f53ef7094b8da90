//! Per-frame results as JSON: the lines of `sdftrack track --json`, the frames of a batch
//! run's result files (`sdftrack batch`) and the Python bindings' `FrameResult.json()` are all
//! made here, so they cannot drift apart.
//!
//! Numbers are the tracker's `f32` values widened to `f64` (exact), printed as the shortest
//! decimal that reads back as that `f64`: a reader gets the very bits the tracker computed.

use crate::pipeline::{TrackRun, TrackedFrame};
use serde_json::{json, Value};

/// One JSON object per frame and track: frame `i` of the run, "frame" its scan index
/// (`first_scan + i`). A frame with non-finite results is flagged: health "NonFinite",
/// `non_finite` lists what, and those values are left out (JSON has no NaN).
pub fn frame_json(r: &TrackRun, i: usize) -> Value {
    frame_record(&r.track_id, r.first_scan + i, &r.frames[i])
}

/// The JSON object of frame `frame` of track `track_id` (see [`frame_json`]).
pub fn frame_record(track_id: &str, frame: usize, f: &TrackedFrame) -> Value {
    let p = f.result.pose;
    let bad = f.non_finite();
    let mut v = json!({
        "track_id": track_id,
        "frame": frame,
        "time_ns": f.time_ns,
        "points_used": f.result.points_used,
        "points_in_crop": f.result.points_in_crop,
        "invalid_points": f.result.invalid_points,
        "iterations": f.result.iterations,
        "shape_updated": f.result.shape_updated,
        "health": if bad.is_empty() {
            format!("{:?}", f.result.health)
        } else {
            "NonFinite".to_string()
        },
    });
    let fields = [
        ("pose", json!({"x": p.x, "y": p.y, "z": p.z, "yaw": p.yaw})),
        (
            "size",
            json!({"l": f.result.bbox.l, "w": f.result.bbox.w, "h": f.result.bbox.h}),
        ),
        ("sdf_loss", json!(f.result.sdf_loss)),
        ("chamfer_loss", json!(f.result.chamfer_loss)),
    ];
    if let Some(o) = v.as_object_mut() {
        for (k, x) in fields {
            if !bad.contains(&k) {
                o.insert(k.to_string(), x);
            }
        }
        if !bad.is_empty() {
            o.insert("non_finite".to_string(), json!(bad));
        }
    }
    v
}
