//! A static 3D kd-tree with exact nearest-neighbour queries.

/// Ranges this small are scanned linearly instead of split.
const LEAF: usize = 8;

/// A kd-tree over a fixed point set, built once by median splits (in place, no node
/// allocation: the tree is implicit in the point order).
///
/// Queries are exact: the returned squared distance is the minimum over all points.
#[derive(Debug, Clone)]
pub struct KdTree {
    /// The points, reordered so that each range's median sits at its middle index.
    points: Vec<[f32; 3]>,
    /// Original index of each reordered point.
    index: Vec<usize>,
    /// Split axis of the range whose middle is this index (unused for leaf ranges).
    axis: Vec<u8>,
}

fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f64 {
    let dx = f64::from(a[0]) - f64::from(b[0]);
    let dy = f64::from(a[1]) - f64::from(b[1]);
    let dz = f64::from(a[2]) - f64::from(b[2]);
    dx * dx + dy * dy + dz * dz
}

impl KdTree {
    /// Builds the tree. Points with non-finite coordinates are left out (they would poison
    /// the median splits); [`len`](Self::len) counts the points kept.
    pub fn new(points: &[[f32; 3]]) -> Self {
        let mut pairs: Vec<([f32; 3], usize)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
            .map(|(i, p)| (*p, i))
            .collect();
        let mut axis = vec![0u8; pairs.len()];
        build(&mut pairs, &mut axis);
        Self {
            points: pairs.iter().map(|(p, _)| *p).collect(),
            index: pairs.iter().map(|(_, i)| *i).collect(),
            axis,
        }
    }

    /// Number of points in the tree.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the tree holds no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The nearest point to `q`: `(index in the input slice, squared distance)`, or `None`
    /// for an empty tree.
    pub fn nearest(&self, q: [f32; 3]) -> Option<(usize, f64)> {
        let mut best = (usize::MAX, f64::INFINITY);
        self.search(0, self.points.len(), &q, &mut best);
        if best.0 == usize::MAX {
            return None;
        }
        self.index.get(best.0).map(|i| (*i, best.1))
    }

    fn search(&self, lo: usize, hi: usize, q: &[f32; 3], best: &mut (usize, f64)) {
        if hi - lo <= LEAF {
            for (i, p) in self.points[lo..hi].iter().enumerate() {
                let d = dist2(p, q);
                if d < best.1 {
                    *best = (lo + i, d);
                }
            }
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let p = &self.points[mid];
        let d = dist2(p, q);
        if d < best.1 {
            *best = (mid, d);
        }
        let ax = usize::from(self.axis[mid]);
        let diff = f64::from(q[ax]) - f64::from(p[ax]);
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(near.0, near.1, q, best);
        // The far side can only hold a closer point if the splitting plane is closer.
        if diff * diff < best.1 {
            self.search(far.0, far.1, q, best);
        }
    }
}

/// Median split on the axis of largest extent, recursively; records each split axis at the
/// range's middle index.
fn build(pairs: &mut [([f32; 3], usize)], axis: &mut [u8]) {
    let n = pairs.len();
    if n <= LEAF {
        return;
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for (p, _) in pairs.iter() {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let mut ax = 0;
    for k in 1..3 {
        if hi[k] - lo[k] > hi[ax] - lo[ax] {
            ax = k;
        }
    }
    let mid = n / 2;
    // Ties broken by original index so the build is deterministic.
    pairs.select_nth_unstable_by(mid, |a, b| a.0[ax].total_cmp(&b.0[ax]).then(a.1.cmp(&b.1)));
    axis[mid] = ax as u8;
    let (left, right) = pairs.split_at_mut(mid);
    let (al, ar) = axis.split_at_mut(mid);
    build(left, al);
    build(&mut right[1..], &mut ar[1..]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::rng::SplitMix64;

    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut r = SplitMix64::new(seed);
        (0..n)
            .map(|_| {
                [
                    r.uniform(-2.0, 2.0),
                    r.uniform(-1.0, 1.0),
                    r.uniform(0.0, 0.5),
                ]
            })
            .collect()
    }

    #[test]
    fn matches_brute_force() {
        let pts = cloud(2000, 1);
        let tree = KdTree::new(&pts);
        assert_eq!(tree.len(), 2000);
        for q in cloud(300, 2).iter().chain([[5.0, 5.0, 5.0]].iter()) {
            let brute = pts
                .iter()
                .map(|p| dist2(p, q))
                .fold(f64::INFINITY, f64::min);
            let (i, d) = tree.nearest(*q).unwrap();
            assert_eq!(d, brute);
            assert_eq!(dist2(&pts[i], q), d);
        }
    }

    #[test]
    fn small_empty_duplicates_and_nan() {
        assert!(KdTree::new(&[]).nearest([0.0; 3]).is_none());
        assert!(KdTree::new(&[]).is_empty());
        let pts = vec![[1.0, 1.0, 1.0]; 50];
        let t = KdTree::new(&pts);
        assert_eq!(t.nearest([1.0, 1.0, 2.0]).unwrap().1, 1.0);
        let t = KdTree::new(&[[f32::NAN, 0.0, 0.0], [0.0, 0.0, 3.0]]);
        assert_eq!(t.len(), 1);
        assert_eq!(t.nearest([0.0; 3]), Some((1, 9.0)));
    }
}
