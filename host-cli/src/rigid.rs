//! Rigid 3D transforms in f64: the KITTI calibration and poses, and the ICP baseline's
//! registrations.

/// A rigid 3D transform `x -> r x + t` in f64 (`r` row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Row-major 3x3 linear part.
    pub r: [[f64; 3]; 3],
    /// Translation.
    pub t: [f64; 3],
}

impl Rigid {
    /// The identity.
    pub const IDENTITY: Rigid = Rigid {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// From 12 row-major values of a 3x4 matrix `[R | t]`.
    pub fn from_3x4(v: &[f64]) -> Option<Rigid> {
        let v: &[f64; 12] = v.try_into().ok()?;
        Some(Rigid {
            r: [[v[0], v[1], v[2]], [v[4], v[5], v[6]], [v[8], v[9], v[10]]],
            t: [v[3], v[7], v[11]],
        })
    }

    /// The point `p` transformed.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let d = self.rotate(p);
        [d[0] + self.t[0], d[1] + self.t[1], d[2] + self.t[2]]
    }

    /// The yaw of the rotated x axis in the xy plane (rad).
    pub fn yaw(&self) -> f64 {
        self.r[1][0].atan2(self.r[0][0])
    }

    /// The direction `d` transformed (linear part only).
    pub fn rotate(&self, d: [f64; 3]) -> [f64; 3] {
        let r = &self.r;
        [0, 1, 2].map(|i| r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2])
    }

    /// `self * other` (other first).
    pub fn then_after(&self, other: &Rigid) -> Rigid {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.r[i][k] * other.r[k][j]).sum();
            }
        }
        Rigid {
            r,
            t: self.apply(other.t),
        }
    }

    /// The inverse (a general 3x3 inverse, as the devkit's `inv`); None when singular.
    pub fn inverse(&self) -> Option<Rigid> {
        let m = &self.r;
        let c = |i: usize, j: usize| {
            let (a, b) = ((i + 1) % 3, (i + 2) % 3);
            let (x, y) = ((j + 1) % 3, (j + 2) % 3);
            m[a][x] * m[b][y] - m[a][y] * m[b][x]
        };
        let det: f64 = (0..3).map(|j| m[0][j] * c(0, j)).sum();
        if !(det.is_finite() && det.abs() > 1e-12) {
            return None;
        }
        // inv = adj / det, adj[i][j] = cofactor[j][i].
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = c(j, i) / det;
            }
        }
        let inv = Rigid { r, t: [0.0; 3] };
        let t = inv.rotate(self.t);
        Some(Rigid {
            r,
            t: [-t[0], -t[1], -t[2]],
        })
    }
}
