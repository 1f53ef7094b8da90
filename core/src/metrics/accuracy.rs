//! Accuracy (LiDAR_SOT): the mean IoU over all frames.

/// Streaming mean of per-frame IoU, summed in push order (deterministic).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Accuracy {
    sum: f64,
    frames: u32,
}

impl Accuracy {
    /// An empty accumulator.
    pub const fn new() -> Self {
        Self {
            sum: 0.0,
            frames: 0,
        }
    }

    /// Adds one frame's IoU; a non-finite IoU counts as 0 (a lost frame).
    pub fn push(&mut self, iou: f32) {
        if iou.is_finite() {
            self.sum += f64::from(iou);
        }
        self.frames = self.frames.saturating_add(1);
    }

    /// Number of frames pushed.
    pub const fn frames(&self) -> u32 {
        self.frames
    }

    /// Mean IoU in [0, 1] (0 when empty). Pooled over frames, which equals the
    /// length-weighted mean of per-tracklet accuracies.
    pub fn value(&self) -> f64 {
        if self.frames > 0 {
            self.sum / f64::from(self.frames)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference() {
        let mut a = Accuracy::new();
        assert_eq!(a.value(), 0.0);
        for iou in [0.91, 0.77, 0.62, 0.43, 0.81, 0.0, 0.56] {
            a.push(iou);
        }
        assert_eq!(a.frames(), 7);
        assert!((a.value() - 0.585714).abs() < 1e-6, "{}", a.value());
        a.push(f32::NAN);
        assert!((a.value() - 4.1 / 8.0).abs() < 1e-6);
    }
}
