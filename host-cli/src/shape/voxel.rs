//! Voxel-grid downsampling (LiDAR_SOT's ground-truth shape filter).

use super::ShapeError;
use std::collections::BTreeMap;

/// One point per occupied voxel of edge `size` (m): the mean of the points in it.
///
/// Deterministic: voxels come out in (x, y, z) index order and each mean is summed in input
/// order, in `f64`. Points with non-finite coordinates are skipped. Errors when `size` is not a
/// positive finite number.
pub fn voxel_downsample(points: &[[f32; 3]], size: f32) -> Result<Vec<[f32; 3]>, ShapeError> {
    if !(size.is_finite() && size > 0.0) {
        return Err(ShapeError::BadParameter("voxel size", f64::from(size)));
    }
    let inv = 1.0 / f64::from(size);
    let mut voxels: BTreeMap<[i64; 3], ([f64; 3], u32)> = BTreeMap::new();
    for p in points.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
        let key = [0, 1, 2].map(|k| (f64::from(p[k]) * inv).floor() as i64);
        let e = voxels.entry(key).or_insert(([0.0; 3], 0));
        for (sum, c) in e.0.iter_mut().zip(p) {
            *sum += f64::from(*c);
        }
        e.1 += 1;
    }
    Ok(voxels
        .values()
        .map(|(s, n)| s.map(|c| (c / f64::from(*n)) as f32))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_mean_per_voxel() {
        let pts = [
            [0.01, 0.01, 0.01],
            [0.03, 0.04, 0.02],
            [0.06, 0.0, 0.0],
            [-0.01, 0.0, 0.0],
            [f32::NAN, 0.0, 0.0],
        ];
        let out = voxel_downsample(&pts, 0.05).unwrap();
        assert_eq!(out.len(), 3);
        // Index order: x = -1 first, then x = 0, then x = 1.
        assert_eq!(out[0], [-0.01, 0.0, 0.0]);
        assert!((out[1][0] - 0.02).abs() < 1e-7 && (out[1][1] - 0.025).abs() < 1e-7);
        assert_eq!(out[2], [0.06, 0.0, 0.0]);
        // Same input, same output; input order does not change the set of voxels.
        let mut rev = pts;
        rev.reverse();
        let again = voxel_downsample(&rev, 0.05).unwrap();
        assert_eq!(again.len(), 3);
        assert_eq!(again[0], out[0]);
        assert!(voxel_downsample(&pts, 0.0).is_err());
        assert!(voxel_downsample(&pts, f32::NAN).is_err());
    }
}
