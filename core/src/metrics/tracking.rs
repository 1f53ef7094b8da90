//! All tracking metrics of a suite, pooled over its tracklets.

use super::{center_distance, iou_3d, Accuracy, Robustness, RobustnessMean, SuccessPrecision};
use crate::geometry::BoundingBox;

/// Success, Precision, Accuracy and Robustness of a suite, updated frame by frame.
///
/// Frames pool over tracklets: call [`push`](Self::push) for every evaluated frame (leave out
/// each tracklet's first frame: it is given) and [`end_tracklet`](Self::end_tracklet) after
/// each tracklet. Reading a value while a tracklet is open includes its frames so far.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackingMetrics {
    sp: SuccessPrecision,
    accuracy: Accuracy,
    current: Robustness,
    suite: RobustnessMean,
}

impl TrackingMetrics {
    /// An empty suite.
    pub const fn new() -> Self {
        Self {
            sp: SuccessPrecision::new(),
            accuracy: Accuracy::new(),
            current: Robustness::new(),
            suite: RobustnessMean::new(),
        }
    }

    /// Adds one frame of the open tracklet by its IoU and centre distance (m).
    pub fn push(&mut self, iou: f32, dist: f32) {
        self.sp.push(iou, dist);
        self.accuracy.push(iou);
        self.current.push(iou);
    }

    /// Adds one frame from the ground-truth and the predicted box; returns `(iou, distance)`.
    pub fn push_boxes(&mut self, gt: &BoundingBox, pred: &BoundingBox) -> (f32, f32) {
        let iou = iou_3d(gt, pred);
        let dist = center_distance(gt, pred);
        self.push(iou, dist);
        (iou, dist)
    }

    /// Closes the open tracklet (its robustness joins the suite mean); a no-op when it is empty.
    pub fn end_tracklet(&mut self) {
        self.suite.push(&self.current);
        self.current = Robustness::new();
    }

    /// Frames pushed over all tracklets.
    pub const fn frames(&self) -> u32 {
        self.sp.frames()
    }

    /// Closed tracklets (non-empty ones).
    pub const fn tracklets(&self) -> u32 {
        self.suite.tracklets()
    }

    /// The Success / Precision counts (and their curves).
    pub const fn success_precision(&self) -> &SuccessPrecision {
        &self.sp
    }

    /// Success, x100.
    pub fn success(&self) -> f64 {
        self.sp.success()
    }

    /// Precision, x100.
    pub fn precision(&self) -> f64 {
        self.sp.precision()
    }

    /// Accuracy (pooled mean IoU), in [0, 1].
    pub fn accuracy(&self) -> f64 {
        self.accuracy.value()
    }

    /// Robustness, length-weighted over tracklets (including the open one), in [0, 1].
    pub fn robustness(&self) -> f64 {
        let mut m = self.suite.clone();
        m.push(&self.current);
        m.value()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;

    #[test]
    fn pools_tracklets() {
        let mut m = TrackingMetrics::new();
        for iou in [0.93, 0.82, 0.71] {
            m.push(iou, 0.1);
        }
        // Open tracklet counts already.
        assert!((m.robustness() - 0.916667).abs() < 1e-6);
        m.end_tracklet();
        for iou in [0.52, 0.22, 0.61, 0.66, 0.12] {
            m.push(iou, 0.5);
        }
        m.end_tracklet();
        m.end_tracklet();
        assert_eq!(m.tracklets(), 2);
        assert_eq!(m.frames(), 8);
        assert!(
            (m.robustness() - 0.618750).abs() < 1e-6,
            "{}",
            m.robustness()
        );
        let mean = (0.93 + 0.82 + 0.71 + 0.52 + 0.22 + 0.61 + 0.66 + 0.12) / 8.0;
        assert!((m.accuracy() - mean).abs() < 1e-6);
        let mut sp = SuccessPrecision::new();
        for iou in [0.93, 0.82, 0.71, 0.52, 0.22, 0.61, 0.66, 0.12] {
            sp.push(iou, 0.3);
        }
        assert_eq!(m.success(), sp.success());
        // Distances 0.1 (3 frames) and 0.5 (5 frames): the curve is 0 at d = 0, 3/8 for
        // d = 0.1..0.4 and 1 from 0.5 on; trapezoid with spacing 0.1.
        let expect = 100.0 * 0.1 * (0.5 * 0.0 + 4.0 * 3.0 / 8.0 + 15.0 + 0.5 * 1.0) / 2.0;
        assert!(
            (m.precision() - expect).abs() < 1e-9,
            "{} {expect}",
            m.precision()
        );
    }

    #[test]
    fn boxes() {
        let g = BoundingBox::new(Pose::new(10.0, 2.0, -0.8, 0.3), 4.2, 1.8, 1.5);
        let mut p = g;
        p.pose.x += 0.5;
        let mut m = TrackingMetrics::new();
        let (iou, d) = m.push_boxes(&g, &p);
        assert!((iou - 0.685654).abs() < 1e-5);
        assert!((d - 0.5).abs() < 1e-6);
        assert_eq!(m.frames(), 1);
    }
}
