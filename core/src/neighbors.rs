//! The voxel-hashed history of past object points, for the one-sided Chamfer term and the
//! shape adaptation.
//!
//! Points live in the object frame. Space is cut into cubes of `voxel` metres; each occupied
//! voxel keeps one running-mean point (LiDAR_SOT voxel-downsamples its history the same way).
//! A fixed-capacity open-addressing table (`2 N` slots of `u16` indices, linear probing) maps
//! voxel coordinates to entries, so memory is `2 N * 2 + N * 20` bytes whatever the input.
//!
//! **Full table:** once `N` voxels are occupied, points falling in a new voxel are not
//! inserted (and counted in [`VoxelHistory::rejected`]); occupied voxels keep averaging. The
//! history of a rigid object grows only with new views of its surface, so a table sized for
//! the object's surface area (see the tracker's capacity notes) rarely fills; keeping the old
//! voxels rather than evicting them keeps results independent of arrival order within a
//! frame.
//!
//! **Queries:** [`VoxelHistory::nearest`] scans the 27 voxels around the query's voxel and
//! returns the nearest stored point within `max_dist`; points beyond it get no neighbour, so
//! outliers cannot dominate the Chamfer term.

const EMPTY: u16 = u16::MAX;

#[derive(Debug, Clone, Copy)]
struct Entry {
    key: [i16; 3],
    mean: [f32; 3],
    count: u16,
}

const BLANK: Entry = Entry {
    key: [0; 3],
    mean: [0.0; 3],
    count: 0,
};

/// Why an insertion did not happen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HistoryError {
    /// The table holds `N` voxels and the point is in a new one.
    Full,
    /// The point is non-finite or outside the +-voxel*32767 range of the key.
    OutOfRange,
}

impl core::fmt::Display for HistoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Full => write!(f, "history full"),
            Self::OutOfRange => write!(f, "point outside the history's range"),
        }
    }
}

impl core::error::Error for HistoryError {}

/// Fixed-capacity voxel hash of running-mean points; `N <= 32767` voxels, `S = 2 N` slots.
#[derive(Debug, Clone)]
pub struct VoxelHistory<const N: usize, const S: usize> {
    voxel: f32,
    slots: [u16; S],
    entries: [Entry; N],
    len: usize,
    rejected: u32,
}

impl<const N: usize, const S: usize> VoxelHistory<N, S> {
    /// An empty history with voxels of `voxel` metres (clamped to at least 1 mm).
    pub const fn new(voxel: f32) -> Self {
        Self {
            voxel: if voxel > 1e-3 { voxel } else { 1e-3 },
            slots: [EMPTY; S],
            entries: [BLANK; N],
            len: 0,
            rejected: 0,
        }
    }

    /// Removes every point.
    pub fn clear(&mut self) {
        self.slots = [EMPTY; S];
        self.len = 0;
        self.rejected = 0;
    }

    /// Occupied voxels.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no point was inserted.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Points not inserted because the table was full.
    pub fn rejected(&self) -> u32 {
        self.rejected
    }

    /// The voxel size (m).
    pub fn voxel(&self) -> f32 {
        self.voxel
    }

    fn key_of(&self, p: [f32; 3]) -> Option<[i16; 3]> {
        let mut k = [0i16; 3];
        for (ki, &pi) in k.iter_mut().zip(p.iter()) {
            let v = libm::floorf(pi / self.voxel);
            if !(-32767.0..=32767.0).contains(&v) {
                return None;
            }
            *ki = v as i16;
        }
        Some(k)
    }

    fn hash(key: [i16; 3]) -> usize {
        // Multiplicative hash of the three coordinates (primes from Teschner et al. 2003).
        let h = (key[0] as i32 as u32).wrapping_mul(73_856_093)
            ^ (key[1] as i32 as u32).wrapping_mul(19_349_663)
            ^ (key[2] as i32 as u32).wrapping_mul(83_492_791);
        if S == 0 {
            0
        } else {
            h as usize % S
        }
    }

    /// The slot holding `key`, or the empty slot where it would go.
    fn probe(&self, key: [i16; 3]) -> Option<(usize, Option<usize>)> {
        let mut i = Self::hash(key);
        for _ in 0..S {
            match self.slots.get(i).copied() {
                Some(EMPTY) => return Some((i, None)),
                Some(e) => {
                    if self
                        .entries
                        .get(usize::from(e))
                        .is_some_and(|en| en.key == key)
                    {
                        return Some((i, Some(usize::from(e))));
                    }
                }
                None => return None,
            }
            i = if i + 1 == S { 0 } else { i + 1 };
        }
        None
    }

    /// Adds a point (object frame): averaged into its voxel, or a new voxel.
    pub fn insert(&mut self, p: [f32; 3]) -> Result<(), HistoryError> {
        let key = self.key_of(p).ok_or(HistoryError::OutOfRange)?;
        match self.probe(key) {
            Some((_, Some(e))) => {
                if let Some(en) = self.entries.get_mut(e) {
                    en.count = en.count.saturating_add(1);
                    let inv = 1.0 / f32::from(en.count);
                    for (m, &v) in en.mean.iter_mut().zip(p.iter()) {
                        *m += (v - *m) * inv;
                    }
                }
                Ok(())
            }
            Some((slot, None)) if self.len < N && self.len < usize::from(EMPTY) => {
                let idx = self.len;
                if let (Some(s), Some(en)) = (self.slots.get_mut(slot), self.entries.get_mut(idx)) {
                    *s = idx as u16;
                    *en = Entry {
                        key,
                        mean: p,
                        count: 1,
                    };
                    self.len += 1;
                }
                Ok(())
            }
            _ => {
                self.rejected = self.rejected.saturating_add(1);
                Err(HistoryError::Full)
            }
        }
    }

    /// The stored points (voxel means) in insertion order of their voxels.
    pub fn points(&self) -> impl Iterator<Item = [f32; 3]> + '_ {
        self.entries.iter().take(self.len).map(|e| e.mean)
    }

    /// The `i`-th stored point.
    pub fn point(&self, i: usize) -> Option<[f32; 3]> {
        if i < self.len {
            self.entries.get(i).map(|e| e.mean)
        } else {
            None
        }
    }

    /// Nearest stored point to `q` among the 27 voxels around it, if within `max_dist`.
    /// Ties go to the earlier-inserted voxel, so the answer is deterministic.
    pub fn nearest(&self, q: [f32; 3], max_dist: f32) -> Option<[f32; 3]> {
        let key = self.key_of(q)?;
        let mut best: Option<(f32, usize)> = None;
        for dx in -1i16..=1 {
            for dy in -1i16..=1 {
                for dz in -1i16..=1 {
                    let k = [
                        key[0].saturating_add(dx),
                        key[1].saturating_add(dy),
                        key[2].saturating_add(dz),
                    ];
                    let Some((_, Some(e))) = self.probe(k) else {
                        continue;
                    };
                    let Some(en) = self.entries.get(e) else {
                        continue;
                    };
                    let d2 = dist2(en.mean, q);
                    let better = match best {
                        None => true,
                        Some((bd, be)) => d2 < bd || (d2 == bd && e < be),
                    };
                    if better {
                        best = Some((d2, e));
                    }
                }
            }
        }
        let (d2, e) = best?;
        if d2 <= max_dist * max_dist {
            self.entries.get(e).map(|en| en.mean)
        } else {
            None
        }
    }
}

fn dist2(a: [f32; 3], b: [f32; 3]) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use std::vec::Vec;

    #[test]
    fn running_mean_per_voxel() {
        let mut h: VoxelHistory<16, 32> = VoxelHistory::new(0.1);
        h.insert([0.01, 0.01, 0.01]).unwrap();
        h.insert([0.03, 0.05, 0.07]).unwrap();
        h.insert([0.25, 0.0, 0.0]).unwrap();
        assert_eq!(h.len(), 2);
        let p = h.point(0).unwrap();
        assert!(
            (p[0] - 0.02).abs() < 1e-7 && (p[1] - 0.03).abs() < 1e-7 && (p[2] - 0.04).abs() < 1e-7
        );
    }

    #[test]
    fn nearest_matches_brute_force_within_reach() {
        let mut h: VoxelHistory<2048, 4096> = VoxelHistory::new(0.1);
        let mut rng = SplitMix64::new(3);
        for _ in 0..3000 {
            let p = [
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-0.2, 0.2),
            ];
            let _ = h.insert(p);
        }
        let stored: Vec<[f32; 3]> = h.points().collect();
        for _ in 0..500 {
            let q = [
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-0.2, 0.2),
            ];
            let brute = stored
                .iter()
                .copied()
                .min_by(|a, b| dist2(*a, q).partial_cmp(&dist2(*b, q)).unwrap())
                .unwrap();
            // Within one voxel the 27-voxel scan is exact.
            if dist2(brute, q) <= 0.1 * 0.1 {
                assert_eq!(h.nearest(q, 0.1), Some(brute));
            }
        }
        assert_eq!(h.nearest([5.0, 5.0, 5.0], 0.2), None);
    }

    #[test]
    fn full_table_keeps_old_voxels() {
        let mut h: VoxelHistory<4, 8> = VoxelHistory::new(1.0);
        for i in 0..4 {
            h.insert([i as f32 + 0.5, 0.5, 0.5]).unwrap();
        }
        assert_eq!(h.insert([10.5, 0.5, 0.5]), Err(HistoryError::Full));
        assert_eq!(h.rejected(), 1);
        assert!(h.insert([0.6, 0.5, 0.5]).is_ok());
        assert_eq!(h.len(), 4);
        assert_eq!(
            h.insert([f32::NAN, 0.0, 0.0]),
            Err(HistoryError::OutOfRange)
        );
        h.clear();
        assert!(h.is_empty());
    }
}
