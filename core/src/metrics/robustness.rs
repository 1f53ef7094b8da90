//! Robustness (LiDAR_SOT): how long into a tracklet the IoU stays above each threshold.

use super::success::{IOU_THRESHOLDS, N_THRESHOLDS};

/// Streaming robustness of one tracklet.
///
/// For each tau in `arange(0, 1.01, 0.05)` it remembers the first frame with IoU < tau; then
/// `r(tau) = k / N` with `k = 1 + that index` (or `N` if none) and
/// `Rob = 0.05 * ((r_0 + r_20) / 2 + sum_{i=1..19} r_i)`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Robustness {
    frames: u32,
    /// Index of the first frame with IoU below `IOU_THRESHOLDS[i]`.
    first_fail: [Option<u32>; N_THRESHOLDS],
}

impl Robustness {
    /// A new, empty tracklet.
    pub const fn new() -> Self {
        Self {
            frames: 0,
            first_fail: [None; N_THRESHOLDS],
        }
    }

    /// Adds the tracklet's next frame IoU. A NaN is below every threshold.
    pub fn push(&mut self, iou: f32) {
        for (slot, t) in self.first_fail.iter_mut().zip(IOU_THRESHOLDS.iter()) {
            // Written as "not >=" so that a NaN fails every threshold.
            let holds = iou >= *t;
            if slot.is_none() && !holds {
                *slot = Some(self.frames);
            }
        }
        self.frames = self.frames.saturating_add(1);
    }

    /// Number of frames pushed (the tracklet length N).
    pub const fn frames(&self) -> u32 {
        self.frames
    }

    /// The robustness of the frames so far, in [0, 1] (0 for an empty tracklet).
    pub fn finish(&self) -> f64 {
        if self.frames == 0 {
            return 0.0;
        }
        let n = f64::from(self.frames);
        let last = N_THRESHOLDS - 1;
        let mut sum = 0.0;
        for (i, slot) in self.first_fail.iter().enumerate() {
            let k = match slot {
                Some(idx) => f64::from(*idx) + 1.0,
                None => n,
            };
            let r = k / n;
            sum += if i == 0 || i == last { 0.5 * r } else { r };
        }
        0.05 * sum
    }
}

/// A suite's robustness: per-tracklet robustness averaged with tracklet-length weights.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RobustnessMean {
    weighted_sum: f64,
    frames: u64,
    tracklets: u32,
}

impl RobustnessMean {
    /// An empty suite.
    pub const fn new() -> Self {
        Self {
            weighted_sum: 0.0,
            frames: 0,
            tracklets: 0,
        }
    }

    /// Adds one finished tracklet (an empty one adds nothing).
    pub fn push(&mut self, tracklet: &Robustness) {
        self.push_value(tracklet.finish(), tracklet.frames());
    }

    /// Adds a tracklet by its robustness and length.
    pub fn push_value(&mut self, robustness: f64, frames: u32) {
        if frames == 0 {
            return;
        }
        self.weighted_sum += robustness * f64::from(frames);
        self.frames += u64::from(frames);
        self.tracklets = self.tracklets.saturating_add(1);
    }

    /// Number of (non-empty) tracklets added.
    pub const fn tracklets(&self) -> u32 {
        self.tracklets
    }

    /// Total frames over the added tracklets.
    pub const fn frames(&self) -> u64 {
        self.frames
    }

    /// Length-weighted mean robustness in [0, 1] (0 when empty).
    pub fn value(&self) -> f64 {
        if self.frames > 0 {
            self.weighted_sum / self.frames as f64
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rob(ious: &[f32]) -> Robustness {
        let mut r = Robustness::new();
        for i in ious {
            r.push(*i);
        }
        r
    }

    #[test]
    fn reference_single() {
        let r = rob(&[0.91, 0.77, 0.62, 0.43, 0.81, 0.0, 0.56]);
        assert!((r.finish() - 0.6).abs() < 1e-6, "{}", r.finish());
        assert_eq!(Robustness::new().finish(), 0.0);
        // A perfect track never drops below any threshold.
        assert!((rob(&[1.0, 1.0, 1.0]).finish() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn reference_suite() {
        let a = rob(&[0.93, 0.82, 0.71]);
        let b = rob(&[0.52, 0.22, 0.61, 0.66, 0.12]);
        assert!((a.finish() - 0.916667).abs() < 1e-6, "{}", a.finish());
        assert!((b.finish() - 0.44).abs() < 1e-6, "{}", b.finish());
        let mut m = RobustnessMean::new();
        m.push(&a);
        m.push(&b);
        m.push(&Robustness::new());
        assert_eq!(m.tracklets(), 2);
        assert_eq!(m.frames(), 8);
        assert!((m.value() - 0.618750).abs() < 1e-6, "{}", m.value());
    }

    #[test]
    fn equality_is_not_a_failure() {
        // IoU exactly 0.5 is not below tau = 0.5.
        let r = rob(&[0.5, 0.5]);
        assert_eq!(r.first_fail[10], None);
        assert_eq!(r.first_fail[11], Some(0));
        let n = rob(&[0.9, f32::NAN]);
        assert_eq!(n.first_fail[0], Some(1));
    }
}
