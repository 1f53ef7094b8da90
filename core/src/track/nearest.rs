//! Exact nearest neighbours within a distance in small point sets (the single-frame Chamfer
//! terms and the frame-1 registration).
//!
//! [`nearest_within`] scans the whole set. [`ByX`] orders a set by `x` once and then visits
//! the points outward from the query's `x`, stopping on each side at the first point whose
//! `x` offset alone is farther than the best so far. Both return the same point, bit for bit:
//! the one with the smallest squared distance below the bound, the first in the set's order
//! among equals.
//!
//! Why stopping is exact: for a fixed query `p`, the rounded offset `q_x - p_x` is monotone in
//! `q_x`, so walking away from `p_x` never shrinks `dx^2`; and adding the non-negative `dy^2`
//! and `dz^2` never lowers a rounded sum, so no farther point can be nearer. The stop is
//! strict (`dx^2 > best`): a point exactly at `best` may still win a tie by its index.
//! Points with a non-finite coordinate never have a distance below any bound (the distance
//! is infinite or NaN), so `ByX` leaves them out.

/// The nearest of `pts` to `p` within squared distance `max2` (the first of equals).
pub(crate) fn nearest_within(pts: &[[f32; 3]], p: &[f32; 3], max2: f32) -> Option<[f32; 3]> {
    let mut best = max2;
    let mut hit = None;
    for q in pts {
        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        // Adding non-negative terms never lowers a rounded sum, so a first term already at
        // `best` rules the point out: the same answer as the full sum, cheaper.
        let dx2 = d[0] * d[0];
        if dx2 >= best {
            continue;
        }
        let d2 = dx2 + d[1] * d[1] + d[2] * d[2];
        if d2 < best {
            best = d2;
            hit = Some(*q);
        }
    }
    hit
}

/// A point set (up to `C` points) with its finite points' indices ordered by `x`, for
/// [`ByX::nearest_within`].
pub(crate) struct ByX<'a, const C: usize> {
    pts: &'a [[f32; 3]],
    /// Indices into `pts`, `x` ascending (ties in index order).
    order: [u16; C],
    len: usize,
}

impl<'a, const C: usize> ByX<'a, C> {
    /// Orders the finite points among the first `C` of `pts` (insertion sort: the sets are
    /// small, and it needs no scratch and has no failure path).
    pub(crate) fn new(pts: &'a [[f32; 3]]) -> Self {
        let pts = pts.get(..pts.len().min(C)).unwrap_or(&[]);
        let mut order = [0u16; C];
        let mut len = 0usize;
        for (i, p) in pts.iter().enumerate() {
            let Ok(i) = u16::try_from(i) else {
                break;
            };
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            let mut k = len;
            while let Some(&prev) = k.checked_sub(1).and_then(|j| order.get(j)) {
                if x_of(pts, prev) <= p[0] {
                    break;
                }
                if let Some(slot) = order.get_mut(k) {
                    *slot = prev;
                }
                k -= 1;
            }
            if let Some(slot) = order.get_mut(k) {
                *slot = i;
                len += 1;
            }
        }
        Self { pts, order, len }
    }

    /// [`nearest_within`] over the set, visiting only the points whose `x` is close enough.
    pub(crate) fn nearest_within(&self, p: &[f32; 3], max2: f32) -> Option<[f32; 3]> {
        let order = self.order.get(..self.len).unwrap_or(&[]);
        // The first point with x >= p_x: to its right x - p_x only grows, to its left
        // p_x - x.
        let (mut lo, mut hi) = (0, order.len());
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            let below = order.get(mid).is_some_and(|&i| x_of(self.pts, i) < p[0]);
            if below {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let (left, right) = order.split_at(lo.min(order.len()));
        let mut best = Best {
            d2: max2,
            hit: None,
        };
        for &i in right {
            if !best.visit(self.pts, i, p) {
                break;
            }
        }
        for &i in left.iter().rev() {
            if !best.visit(self.pts, i, p) {
                break;
            }
        }
        best.hit.map(|(_, q)| q)
    }
}

fn x_of(pts: &[[f32; 3]], i: u16) -> f32 {
    pts.get(usize::from(i)).map_or(f32::INFINITY, |q| q[0])
}

/// The best candidate so far: its squared distance (the bound before the first) and index.
struct Best {
    d2: f32,
    hit: Option<(u16, [f32; 3])>,
}

impl Best {
    /// Offers point `i`; false once its `x` offset alone is farther than the best (every
    /// point beyond it on this side is too).
    fn visit(&mut self, pts: &[[f32; 3]], i: u16, p: &[f32; 3]) -> bool {
        let Some(q) = pts.get(usize::from(i)) else {
            return false;
        };
        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        let dx2 = d[0] * d[0];
        if dx2 > self.d2 {
            return false;
        }
        let d2 = dx2 + d[1] * d[1] + d[2] * d[2];
        let better = match self.hit {
            None => d2 < self.d2,
            Some((j, _)) => d2 < self.d2 || (d2 == self.d2 && i < j),
        };
        if better {
            self.d2 = d2;
            self.hit = Some((i, *q));
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// Random sets with duplicates, exact ties, points on a coarse grid (many equal `x`) and
    /// non-finite coordinates: `ByX` gives the full scan's point every time.
    #[test]
    fn by_x_equals_the_full_scan() {
        let mut rng = SplitMix64::new(5);
        let mut checked = 0;
        let mut found = 0;
        for round in 0..300 {
            let n = (round * 7) % 140;
            let mut pts = [[0.0f32; 3]; 140];
            for p in pts.iter_mut().take(n) {
                *p = [0; 3].map(|_: i32| {
                    if round % 3 == 0 {
                        // A grid of 0.1 m: equal coordinates and equal distances.
                        libm::roundf(rng.uniform(-5.0, 5.0)) * 0.1
                    } else {
                        rng.uniform(-1.0, 1.0)
                    }
                });
            }
            if n > 4 {
                pts[1] = pts[3]; // a duplicate: the first of the two must win
                pts[2][0] = f32::NAN;
                pts[4][1] = f32::INFINITY;
            }
            let set = &pts[..n];
            let by_x = ByX::<140>::new(set);
            for q in 0..40 {
                let p = if q < 5 && n > 4 {
                    set[3 + q % 2]
                } else {
                    [0; 3].map(|_: i32| rng.uniform(-1.2, 1.2))
                };
                for max2 in [0.0, 0.01, 0.09, 1.0, f32::INFINITY] {
                    let want = nearest_within(set, &p, max2);
                    let got = by_x.nearest_within(&p, max2);
                    assert_eq!(
                        want.map(|v| v.map(f32::to_bits)),
                        got.map(|v| v.map(f32::to_bits)),
                        "round {round}, query {q}, max2 {max2}"
                    );
                    checked += 1;
                    found += usize::from(want.is_some());
                }
            }
            // A non-finite query has no neighbour in either.
            for bad in [f32::NAN, f32::INFINITY] {
                assert_eq!(by_x.nearest_within(&[bad, 0.0, 0.0], 1.0), None);
                assert_eq!(nearest_within(set, &[bad, 0.0, 0.0], 1.0), None);
            }
        }
        // The cases are not vacuous: over a third of the queries find a point (the zero and
        // the 0.1 m bounds rarely do).
        assert!(found > checked / 3, "{found} of {checked}");
    }

    /// Which of two equally near points wins is decided by the set's order, not by `x`.
    #[test]
    fn ties_go_to_the_first_point_of_the_set() {
        let pts = [[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.5, 0.0]];
        let by_x = ByX::<3>::new(&pts);
        assert_eq!(by_x.nearest_within(&[0.0; 3], 1.0), Some([0.5, 0.0, 0.0]));
        let flipped = [pts[1], pts[0], pts[2]];
        let by_x = ByX::<3>::new(&flipped);
        assert_eq!(by_x.nearest_within(&[0.0; 3], 1.0), Some([-0.5, 0.0, 0.0]));
        // Only points strictly inside the bound count.
        assert_eq!(by_x.nearest_within(&[0.0; 3], 0.25), None);
    }
}
