//! Success and Precision (one-pass evaluation, SC3D / Open3DSOT) from streaming counts.

/// Number of thresholds on each curve (`linspace(.., 21)`).
pub const N_THRESHOLDS: usize = 21;

/// The IoU thresholds `linspace(0, 1, 21)`, each computed as `i / 20` in `f32`.
pub const IOU_THRESHOLDS: [f32; N_THRESHOLDS] = thresholds(20.0);

/// The centre-distance thresholds `linspace(0, 2, 21)` in metres, each `i / 10` in `f32`.
pub const DIST_THRESHOLDS: [f32; N_THRESHOLDS] = thresholds(10.0);

/// `i / div` for i in 0..21, correctly rounded (so `0.05` and `IOU_THRESHOLDS[1]` are equal).
// Iterators are not available in const fns; `i < N_THRESHOLDS` by the loop bound.
#[allow(clippy::indexing_slicing)]
const fn thresholds(div: f32) -> [f32; N_THRESHOLDS] {
    let mut t = [0.0; N_THRESHOLDS];
    let mut i = 0;
    while i < N_THRESHOLDS {
        t[i] = i as f32 / div;
        i += 1;
    }
    t
}

/// Success and Precision accumulator: per-threshold counts of frames, no allocation.
///
/// `push` each frame's IoU and centre distance; [`success`](Self::success) and
/// [`precision`](Self::precision) are available at any time.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SuccessPrecision {
    frames: u32,
    /// Frames with IoU >= `IOU_THRESHOLDS[i]`.
    iou_hits: [u32; N_THRESHOLDS],
    /// Frames with centre distance <= `DIST_THRESHOLDS[i]`.
    dist_hits: [u32; N_THRESHOLDS],
}

impl SuccessPrecision {
    /// An empty accumulator.
    pub const fn new() -> Self {
        Self {
            frames: 0,
            iou_hits: [0; N_THRESHOLDS],
            dist_hits: [0; N_THRESHOLDS],
        }
    }

    /// Adds one frame: its 3D IoU and its centre distance (m). A NaN counts as a miss.
    pub fn push(&mut self, iou: f32, dist: f32) {
        self.frames = self.frames.saturating_add(1);
        for (hits, t) in self.iou_hits.iter_mut().zip(IOU_THRESHOLDS.iter()) {
            if iou >= *t {
                *hits = hits.saturating_add(1);
            }
        }
        for (hits, t) in self.dist_hits.iter_mut().zip(DIST_THRESHOLDS.iter()) {
            if dist <= *t {
                *hits = hits.saturating_add(1);
            }
        }
    }

    /// Adds every frame of `other` (pooling two suites or tracklets).
    pub fn merge(&mut self, other: &Self) {
        self.frames = self.frames.saturating_add(other.frames);
        for (a, b) in self.iou_hits.iter_mut().zip(other.iou_hits.iter()) {
            *a = a.saturating_add(*b);
        }
        for (a, b) in self.dist_hits.iter_mut().zip(other.dist_hits.iter()) {
            *a = a.saturating_add(*b);
        }
    }

    /// Number of frames pushed.
    pub const fn frames(&self) -> u32 {
        self.frames
    }

    /// The success curve: `(tau, fraction of frames with IoU >= tau)`; all zero when empty.
    pub fn success_curve(&self) -> [(f32, f64); N_THRESHOLDS] {
        curve(&IOU_THRESHOLDS, &self.iou_hits, self.frames)
    }

    /// The precision curve: `(d, fraction of frames with centre distance <= d)`.
    pub fn precision_curve(&self) -> [(f32, f64); N_THRESHOLDS] {
        curve(&DIST_THRESHOLDS, &self.dist_hits, self.frames)
    }

    /// Success: trapezoid area under the success curve over [0, 1], x100 (0 when empty).
    pub fn success(&self) -> f64 {
        100.0 * trapezoid(&self.success_curve(), 1.0)
    }

    /// Precision: trapezoid area under the precision curve over [0, 2] m, x100 / 2, so a
    /// perfect tracker scores 100 (0 when empty).
    pub fn precision(&self) -> f64 {
        100.0 * trapezoid(&self.precision_curve(), 2.0) / 2.0
    }
}

fn curve(
    thresholds: &[f32; N_THRESHOLDS],
    hits: &[u32; N_THRESHOLDS],
    frames: u32,
) -> [(f32, f64); N_THRESHOLDS] {
    let mut out = [(0.0, 0.0); N_THRESHOLDS];
    for ((o, t), h) in out.iter_mut().zip(thresholds.iter()).zip(hits.iter()) {
        let frac = if frames > 0 {
            f64::from(*h) / f64::from(frames)
        } else {
            0.0
        };
        *o = (*t, frac);
    }
    out
}

/// Trapezoid rule on the uniform grid spanning `[0, range]` (spacing `range / 20`, exact
/// decimal spacing rather than differences of rounded `f32` thresholds).
fn trapezoid(curve: &[(f32, f64); N_THRESHOLDS], range: f64) -> f64 {
    let dx = range / (N_THRESHOLDS - 1) as f64;
    let mut sum = 0.0;
    let mut prev: Option<f64> = None;
    for (_, y) in curve {
        if let Some(p) = prev {
            sum += 0.5 * (p + y);
        }
        prev = Some(*y);
    }
    sum * dx
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(ious: &[f32], dists: &[f32]) -> SuccessPrecision {
        let mut sp = SuccessPrecision::new();
        for (i, d) in ious.iter().zip(dists.iter()) {
            sp.push(*i, *d);
        }
        sp
    }

    #[test]
    fn thresholds_are_decimal() {
        assert_eq!(IOU_THRESHOLDS[0], 0.0);
        assert_eq!(IOU_THRESHOLDS[1], 0.05);
        assert_eq!(IOU_THRESHOLDS[15], 0.75);
        assert_eq!(IOU_THRESHOLDS[18], 0.9);
        assert_eq!(IOU_THRESHOLDS[20], 1.0);
        assert_eq!(DIST_THRESHOLDS[1], 0.1);
        assert_eq!(DIST_THRESHOLDS[3], 0.3);
        assert_eq!(DIST_THRESHOLDS[20], 2.0);
    }

    #[test]
    fn success_reference() {
        let sp = with(&[1.0, 0.9, 0.75, 0.5, 0.2, 0.0], &[0.0; 6]);
        assert!((sp.success() - 57.916667).abs() < 1e-5, "{}", sp.success());
        let sp = with(&[0.91, 0.77, 0.62, 0.43, 0.81, 0.0, 0.56], &[0.0; 7]);
        assert!((sp.success() - 59.642857).abs() < 1e-5, "{}", sp.success());
    }

    #[test]
    fn precision_reference() {
        let sp = with(&[0.0; 6], &[0.0, 0.05, 0.15, 0.4, 1.1, 3.0]);
        assert!((sp.precision() - 70.0).abs() < 1e-5, "{}", sp.precision());
        let sp = with(&[0.0; 7], &[0.05, 0.12, 0.33, 0.87, 0.14, 2.50, 0.47]);
        assert!(
            (sp.precision() - 71.428571).abs() < 1e-5,
            "{}",
            sp.precision()
        );
    }

    #[test]
    fn curves_empty_and_merge() {
        let empty = SuccessPrecision::new();
        assert_eq!(empty.success(), 0.0);
        assert_eq!(empty.precision(), 0.0);
        let perfect = with(&[1.0, 1.0], &[0.0, 0.0]);
        assert!((perfect.success() - 100.0).abs() < 1e-9);
        assert!((perfect.precision() - 100.0).abs() < 1e-9);
        // Threshold equality counts: IoU 0.5 passes tau = 0.5, distance 0.3 passes d = 0.3.
        let eq = with(&[0.5], &[0.3]);
        assert_eq!(eq.success_curve()[10], (0.5, 1.0));
        assert_eq!(eq.success_curve()[11].1, 0.0);
        assert_eq!(eq.precision_curve()[3], (0.3, 1.0));
        assert_eq!(eq.precision_curve()[2].1, 0.0);
        // Merging two halves equals pushing everything into one.
        let mut a = with(&[1.0, 0.9, 0.75], &[0.0, 0.05, 0.15]);
        let b = with(&[0.5, 0.2, 0.0], &[0.4, 1.1, 3.0]);
        a.merge(&b);
        assert_eq!(
            a,
            with(
                &[1.0, 0.9, 0.75, 0.5, 0.2, 0.0],
                &[0.0, 0.05, 0.15, 0.4, 1.1, 3.0]
            )
        );
        // NaN is a miss everywhere.
        let nan = with(&[f32::NAN], &[f32::NAN]);
        assert_eq!(nan.success(), 0.0);
        assert_eq!(nan.precision(), 0.0);
    }
}
