//! ACD and Recall of a reconstructed shape against ground-truth points.

use super::error::{check_finite, ShapeError};
use super::KdTree;
use rayon::prelude::*;

/// The Recall radius of the paper (m).
pub const RECALL_RADIUS: f64 = 0.2;

/// Squared distance of every ground-truth point to its nearest reconstructed sample, in
/// ground-truth order (queries run in parallel; the order, hence every sum, is fixed).
fn nearest_sq(gt: &[[f32; 3]], recon: &[[f32; 3]]) -> Result<Vec<f64>, ShapeError> {
    if gt.is_empty() {
        return Err(ShapeError::Empty("ground truth"));
    }
    if recon.is_empty() {
        return Err(ShapeError::Empty("reconstruction"));
    }
    check_finite(gt, "ground truth")?;
    check_finite(recon, "reconstruction")?;
    let tree = KdTree::new(recon);
    Ok(gt
        .par_iter()
        .map(|p| tree.nearest(*p).map_or(f64::INFINITY, |(_, d)| d))
        .collect())
}

/// ACD: mean over ground-truth points of the squared distance (m^2) to the nearest
/// reconstructed sample (the paper prints it x100).
///
/// Errors on an empty set or a non-finite point.
pub fn acd(gt: &[[f32; 3]], recon: &[[f32; 3]]) -> Result<f64, ShapeError> {
    let d = nearest_sq(gt, recon)?;
    Ok(d.iter().sum::<f64>() / d.len() as f64)
}

/// Recall: percentage (x100) of ground-truth points within `radius` metres of a reconstructed
/// sample (the paper uses [`RECALL_RADIUS`]); a point exactly at `radius` counts.
///
/// Errors on an empty set, a non-finite point, or a negative / non-finite radius.
pub fn recall(gt: &[[f32; 3]], recon: &[[f32; 3]], radius: f64) -> Result<f64, ShapeError> {
    if !(radius.is_finite() && radius >= 0.0) {
        return Err(ShapeError::BadParameter("recall radius", radius));
    }
    let d = nearest_sq(gt, recon)?;
    let r2 = radius * radius;
    let hits = d.iter().filter(|d| **d <= r2).count();
    Ok(100.0 * hits as f64 / d.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed() {
        let recon = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        // Nearest squared distances: 0.01, 0.09, 0.25 (0.5 from x = 1), 1.0.
        let gt = [
            [0.1, 0.0, 0.0],
            [1.0, 0.3, 0.0],
            [1.5, 0.0, 0.0],
            [0.0, 0.0, -1.0],
        ];
        let a = acd(&gt, &recon).unwrap();
        assert!((a - (0.01 + 0.09 + 0.25 + 1.0) / 4.0).abs() < 1e-7, "{a}");
        let r = recall(&gt, &recon, RECALL_RADIUS).unwrap();
        assert_eq!(r, 25.0);
        assert_eq!(recall(&gt, &recon, 0.5).unwrap(), 75.0);
        assert_eq!(acd(&recon, &recon).unwrap(), 0.0);
        assert_eq!(recall(&recon, &recon, 0.0).unwrap(), 100.0);
    }

    #[test]
    fn bad_input() {
        let p = [[0.0f32; 3]];
        assert!(matches!(
            acd(&[], &p),
            Err(ShapeError::Empty("ground truth"))
        ));
        assert!(matches!(
            acd(&p, &[]),
            Err(ShapeError::Empty("reconstruction"))
        ));
        let bad = [[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0]];
        let e = acd(&bad, &p).unwrap_err();
        assert!(matches!(
            e,
            ShapeError::NonFinite {
                which: "ground truth",
                index: 1
            }
        ));
        assert_eq!(
            e.to_string(),
            "ground truth point 1 has a non-finite coordinate"
        );
        assert!(recall(&p, &p, -1.0).is_err());
    }
}
