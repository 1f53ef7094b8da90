//! The evaluation metrics of `docs/metrics.md`, streaming and allocation-free.
//!
//! - [`iou_3d`], [`center_distance`]: per-frame scores of a predicted box against the truth.
//! - [`SuccessPrecision`]: Success and Precision (one-pass evaluation, SC3D / Open3DSOT) from
//!   per-threshold counts, so a live page can update them frame by frame.
//! - [`Accuracy`], [`Robustness`], [`RobustnessMean`]: LiDAR_SOT's mean IoU and robustness.
//! - [`TrackingMetrics`]: all of them pooled over the tracklets of a suite.
//!
//! Every accumulator holds a few fixed arrays and counts; pushing a frame is O(21). Callers
//! leave out each tracklet's first frame (it is given), as the reference evaluations do.
//!
//! Thresholds are computed as `i / 20` (IoU) and `i / 10` (metres) in `f32`, the correctly
//! rounded values of the decimal thresholds, so an IoU written as `0.75` or a distance written
//! as `0.1` lands exactly on its threshold and counts (`>=` for IoU, `<=` for distance).

mod accuracy;
mod iou;
mod robustness;
mod success;
mod tracking;

pub use accuracy::Accuracy;
pub use iou::{bev_intersection_area, center_distance, iou_3d};
pub use robustness::{Robustness, RobustnessMean};
pub use success::{SuccessPrecision, DIST_THRESHOLDS, IOU_THRESHOLDS, N_THRESHOLDS};
pub use tracking::TrackingMetrics;
