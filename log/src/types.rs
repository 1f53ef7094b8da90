//! In-memory form of a tracklet log: what the reader returns and the simulator writes.

use sdftrack_core::geometry::BoundingBox;
use std::collections::BTreeMap;

/// One LiDAR scan: the points in the log frame (any `pose` of the message already applied).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scan {
    /// Log time of the scan (ns).
    pub time_ns: u64,
    /// The frame the points are in.
    pub frame_id: String,
    /// Points (x, y, z) in metres.
    pub points: Vec<[f32; 3]>,
}

/// A box with its track id, as carried by a `foxglove.SceneUpdate` cube.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackBox {
    /// The `SceneEntity.id`.
    pub track_id: String,
    /// The box in the scan's frame.
    pub bbox: BoundingBox,
}

/// A whole tracklet log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tracklet {
    /// Scans in log-time order.
    pub scans: Vec<Scan>,
    /// Ground-truth boxes per scan (same index as `scans`; empty where the log has none).
    pub boxes: Vec<Vec<TrackBox>>,
    /// The true shape as surface samples in the object frame (simulated logs only).
    pub true_surface: Option<Vec<[f32; 3]>>,
    /// Metadata records: name -> key/value map (e.g. the simulator's seed and shape).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}
