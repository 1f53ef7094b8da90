//! A triangle mesh: area, topology checks, area-weighted sampling, PLY / OBJ files.

use super::ShapeError;
use sdftrack_core::rng::SplitMix64;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

/// An indexed triangle mesh (counter-clockwise seen from outside).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

impl Mesh {
    /// The three corners of triangle `t` in `f64` (an index out of range reads as the origin,
    /// so a malformed mesh cannot panic here).
    fn corners(&self, t: &[u32; 3]) -> [[f64; 3]; 3] {
        t.map(|i| {
            self.vertices
                .get(i as usize)
                .map_or([0.0; 3], |v| v.map(f64::from))
        })
    }

    /// Area of one triangle (m^2 if the vertices are in metres).
    pub fn triangle_area(&self, t: &[u32; 3]) -> f64 {
        let [a, b, c] = self.corners(t);
        let n = cross(sub(b, a), sub(c, a));
        0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
    }

    /// Total surface area, summed in triangle order.
    pub fn area(&self) -> f64 {
        self.triangles.iter().map(|t| self.triangle_area(t)).sum()
    }

    /// Whether every triangle index refers to a vertex.
    pub fn indices_valid(&self) -> bool {
        let n = self.vertices.len();
        self.triangles.iter().flatten().all(|i| (*i as usize) < n)
    }

    /// V - E + F over the vertices used by triangles (2 for a closed genus-0 surface).
    pub fn euler_characteristic(&self) -> i64 {
        let mut used = vec![false; self.vertices.len()];
        let mut edges = std::collections::HashSet::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if let Some(u) = used.get_mut(a as usize) {
                    *u = true;
                }
                edges.insert((a.min(b), a.max(b)));
            }
        }
        let v = used.iter().filter(|u| **u).count() as i64;
        v - edges.len() as i64 + self.triangles.len() as i64
    }

    /// Whether the mesh is closed and consistently oriented: every directed edge occurs once
    /// and its reverse occurs once too (so each edge has exactly two faces).
    pub fn is_watertight(&self) -> bool {
        if self.triangles.is_empty() || !self.indices_valid() {
            return false;
        }
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        directed
            .iter()
            .all(|(&(a, b), &n)| n == 1 && directed.get(&(b, a)) == Some(&1))
    }

    /// The mesh with every vertex multiplied by `s` (e.g. model frame to metres).
    pub fn scaled(&self, s: f32) -> Self {
        Self {
            vertices: self.vertices.iter().map(|v| v.map(|c| c * s)).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// `n` points uniformly distributed over the surface (triangles picked by area, then a
    /// uniform point in the triangle), from a SplitMix64 stream seeded with `seed`. Empty for a
    /// mesh without area.
    pub fn sample(&self, n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut cum = Vec::with_capacity(self.triangles.len());
        let mut total = 0.0;
        for t in &self.triangles {
            total += self.triangle_area(t);
            cum.push(total);
        }
        if !(total > 0.0 && total.is_finite()) {
            return Vec::new();
        }
        let mut rng = SplitMix64::new(seed);
        // 53-bit uniforms: triangle choice must resolve millions of small triangles.
        let mut unit = move || (rng.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0);
        (0..n)
            .map(|_| {
                let u = unit() * total;
                let k = cum.partition_point(|c| *c <= u).min(cum.len() - 1);
                let [a, b, c] = self.corners(&self.triangles[k]);
                let r1 = unit().sqrt();
                let r2 = unit();
                let (wa, wb, wc) = (1.0 - r1, r1 * (1.0 - r2), r1 * r2);
                [0, 1, 2].map(|i| (wa * a[i] + wb * b[i] + wc * c[i]) as f32)
            })
            .collect()
    }

    /// Writes an ASCII PLY file (vertex x y z as float, faces as uchar-counted int lists).
    pub fn write_ply(&self, path: impl AsRef<Path>) -> Result<(), ShapeError> {
        let mut s = String::new();
        s.push_str("ply\nformat ascii 1.0\ncomment sdftrack mesh\n");
        let _ = writeln!(s, "element vertex {}", self.vertices.len());
        s.push_str("property float x\nproperty float y\nproperty float z\n");
        let _ = writeln!(s, "element face {}", self.triangles.len());
        s.push_str("property list uchar int vertex_indices\nend_header\n");
        for v in &self.vertices {
            let _ = writeln!(s, "{} {} {}", v[0], v[1], v[2]);
        }
        for t in &self.triangles {
            let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
        }
        std::fs::write(path, s)?;
        Ok(())
    }

    /// Writes an ASCII Wavefront OBJ file (`v` and 1-based `f` lines).
    pub fn write_obj(&self, path: impl AsRef<Path>) -> Result<(), ShapeError> {
        let mut s = String::from("# sdftrack mesh\n");
        for v in &self.vertices {
            let _ = writeln!(s, "v {} {} {}", v[0], v[1], v[2]);
        }
        for t in &self.triangles {
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        std::fs::write(path, s)?;
        Ok(())
    }

    /// Reads an ASCII PLY file with float x y z vertices (first three properties) and
    /// triangle faces, such as [`write_ply`](Self::write_ply) writes.
    pub fn read_ply(path: impl AsRef<Path>) -> Result<Self, ShapeError> {
        let text = std::fs::read_to_string(path)?;
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
        let bad = |line: usize, what: &str| ShapeError::Parse {
            line,
            what: what.to_string(),
        };
        let (mut nv, mut nf) = (None, None);
        match lines.next() {
            Some((_, "ply")) => {}
            _ => return Err(bad(1, "expected `ply`")),
        }
        let mut header_end = 0;
        for (ln, l) in lines.by_ref() {
            let w: Vec<&str> = l.split_whitespace().collect();
            match w.as_slice() {
                ["format", fmt, ..] if *fmt != "ascii" => {
                    return Err(bad(ln, "only ASCII PLY is supported"))
                }
                ["element", "vertex", n] => nv = n.parse::<usize>().ok(),
                ["element", "face", n] => nf = n.parse::<usize>().ok(),
                ["end_header"] => {
                    header_end = ln;
                    break;
                }
                _ => {}
            }
        }
        let (nv, nf) = match (nv, nf) {
            (Some(v), Some(f)) => (v, f),
            _ => return Err(bad(header_end, "missing vertex or face count")),
        };
        let mut mesh = Self::default();
        for _ in 0..nv {
            let (ln, l) = lines
                .next()
                .ok_or_else(|| bad(0, "truncated vertex list"))?;
            mesh.vertices.push(parse_xyz(l.split_whitespace(), ln)?);
        }
        for _ in 0..nf {
            let (ln, l) = lines.next().ok_or_else(|| bad(0, "truncated face list"))?;
            let w: Vec<&str> = l.split_whitespace().collect();
            match w.as_slice() {
                ["3", a, b, c] => mesh.triangles.push(parse_tri([a, b, c], 0, nv, ln)?),
                _ => return Err(bad(ln, "expected a triangle `3 a b c`")),
            }
        }
        Ok(mesh)
    }

    /// Reads an ASCII OBJ file's `v` and triangle `f` lines (`f a b c`, `a/t/n` forms
    /// accepted); other lines are ignored.
    pub fn read_obj(path: impl AsRef<Path>) -> Result<Self, ShapeError> {
        let text = std::fs::read_to_string(path)?;
        let mut mesh = Self::default();
        let mut faces = Vec::new();
        for (i, l) in text.lines().enumerate() {
            let ln = i + 1;
            let mut w = l.split_whitespace();
            match w.next() {
                Some("v") => mesh.vertices.push(parse_xyz(w, ln)?),
                Some("f") => {
                    let idx: Vec<&str> = w.map(|s| s.split('/').next().unwrap_or("")).collect();
                    match idx.as_slice() {
                        [a, b, c] => faces.push((ln, [*a, *b, *c])),
                        _ => {
                            return Err(ShapeError::Parse {
                                line: ln,
                                what: "only triangle faces are supported".into(),
                            })
                        }
                    }
                }
                _ => {}
            }
        }
        let nv = mesh.vertices.len();
        for (ln, f) in faces {
            let [a, b, c] = f;
            mesh.triangles.push(parse_tri([&a, &b, &c], 1, nv, ln)?);
        }
        Ok(mesh)
    }
}

fn parse_xyz<'a>(
    mut w: impl Iterator<Item = &'a str>,
    line: usize,
) -> Result<[f32; 3], ShapeError> {
    let mut p = [0.0f32; 3];
    for c in &mut p {
        *c = w
            .next()
            .and_then(|s| s.parse::<f32>().ok())
            .ok_or_else(|| ShapeError::Parse {
                line,
                what: "expected three numbers x y z".into(),
            })?;
    }
    Ok(p)
}

/// Three vertex indices, `base`-based, checked against the vertex count.
fn parse_tri(w: [&&str; 3], base: usize, nv: usize, line: usize) -> Result<[u32; 3], ShapeError> {
    let mut t = [0u32; 3];
    for (slot, s) in t.iter_mut().zip(w) {
        let i = s
            .parse::<usize>()
            .ok()
            .filter(|i| *i >= base && *i - base < nv)
            .ok_or_else(|| ShapeError::Parse {
                line,
                what: format!("bad vertex index `{s}` ({nv} vertices)"),
            })?;
        *slot = (i - base) as u32;
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit square in z = 0 as two triangles, and a regular tetrahedron-like closed mesh.
    fn square() -> Mesh {
        Mesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    fn tetra() -> Mesh {
        Mesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn topology_and_area() {
        let s = square();
        assert!((s.area() - 1.0).abs() < 1e-12);
        assert_eq!(s.euler_characteristic(), 1);
        assert!(!s.is_watertight());
        let t = tetra();
        assert_eq!(t.euler_characteristic(), 2);
        assert!(t.is_watertight());
        let mut flipped = t.clone();
        flipped.triangles[3] = [1, 3, 2];
        assert!(!flipped.is_watertight());
        assert!((s.scaled(2.0).area() - 4.0).abs() < 1e-12);
    }

    #[test]
    fn sampling_is_seeded_and_area_weighted() {
        // Two triangles of areas 1 and 3 (a 1x2 rectangle split unevenly... built directly).
        let m = Mesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 2.0, 0.0],
                [10.0, 0.0, 0.0],
                [13.0, 0.0, 0.0],
                [10.0, 2.0, 0.0],
            ],
            triangles: vec![[0, 1, 2], [3, 4, 5]],
        };
        let a = m.sample(20_000, 7);
        assert_eq!(a, m.sample(20_000, 7));
        assert_ne!(a, m.sample(20_000, 8));
        let right = a.iter().filter(|p| p[0] >= 10.0).count() as f64 / a.len() as f64;
        assert!((right - 0.75).abs() < 0.015, "{right}");
        // Every sample lies inside its triangle.
        for p in &a {
            let (x, y) = if p[0] >= 10.0 {
                ((p[0] - 10.0) / 3.0, p[1] / 2.0)
            } else {
                (p[0], p[1] / 2.0)
            };
            assert!(x >= -1e-6 && y >= -1e-6 && x + y <= 1.0 + 1e-6 && p[2] == 0.0);
        }
        assert!(Mesh::default().sample(10, 1).is_empty());
    }

    #[test]
    fn files_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let t = tetra().scaled(0.37);
        let ply = dir.path().join("t.ply");
        let obj = dir.path().join("t.obj");
        t.write_ply(&ply).unwrap();
        t.write_obj(&obj).unwrap();
        assert_eq!(Mesh::read_ply(&ply).unwrap(), t);
        assert_eq!(Mesh::read_obj(&obj).unwrap(), t);
        let text = std::fs::read_to_string(&obj).unwrap();
        assert!(text.contains("f 1 3 2"));
        std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nf 1 2 3\n").unwrap();
        let e = Mesh::read_obj(&obj).unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
        std::fs::write(&ply, "ply\nformat binary_little_endian 1.0\nend_header\n").unwrap();
        assert!(Mesh::read_ply(&ply).is_err());
        assert!(Mesh::read_ply(dir.path().join("missing.ply")).is_err());
    }
}
