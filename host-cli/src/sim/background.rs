//! Real recorded LiDAR scans as simulator backgrounds: loading (KITTI `.bin`, PCD, MCAP), the
//! ground and obstacles seen in them ([`GroundMap`]), and their beam pattern
//! ([`estimate_elevations`], [`estimate_h_res_deg`]).
//!
//! Scans are in the sensor frame. Non-finite points and points within [`EGO_RADIUS`] of the
//! sensor (returns off the ego vehicle itself) are dropped when loading.

use crate::log::{read_tracklet_file, ReadOptions};
use std::fmt;
use std::path::{Path, PathBuf};

/// Returns closer than this to the sensor (m) are the ego vehicle itself and are dropped.
pub const EGO_RADIUS: f32 = 1.0;

/// One real scan, in its sensor's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    /// File name (with the `@k` scan suffix for MCAP scans other than the first).
    pub name: String,
    /// Frame id of the scan (`velodyne` for KITTI and PCD files, the message's for MCAP).
    pub frame_id: String,
    /// Points (m, sensor frame), finite and at least [`EGO_RADIUS`] from `origin`.
    pub points: Vec<[f32; 3]>,
    /// The sensor's position (normally the frame origin).
    pub origin: [f32; 3],
}

/// Why a background file could not be loaded: "PATH: what".
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BackgroundError {
    /// The file (as given, with any `@k` suffix).
    pub path: PathBuf,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for BackgroundError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.message)
    }
}

impl std::error::Error for BackgroundError {}

/// Loads the scan at `path`, format by extension: `.bin` (KITTI velodyne: N x 4 little-endian
/// f32 x, y, z, reflectance), `.pcd` (`DATA ascii` or `binary`) or `.mcap` (the scans of
/// [`read_tracklet_file`]: foxglove.PointCloud or ROS 2 PointCloud2). `FILE.mcap@k` picks the
/// k-th scan (0-based) of an MCAP file; plain `FILE.mcap` is its first scan.
pub fn load_background(path: &Path) -> Result<Background, BackgroundError> {
    let err = |message: String| BackgroundError {
        path: path.to_path_buf(),
        message,
    };
    let text = path.to_string_lossy();
    // `FILE.mcap@k`: only when the part before `@` is an MCAP name and k is a number, so a
    // file that really has `@` in its name still loads.
    if let Some((file, k)) = text.rsplit_once('@') {
        if file.to_ascii_lowercase().ends_with(".mcap") && !k.is_empty() {
            let k: usize = k
                .parse()
                .map_err(|_| err(format!("scan index {k:?} after @ is not a number")))?;
            return load_mcap(Path::new(file), k).map_err(err);
        }
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let read = || std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")));
    let (points, frame_id) = match ext.as_str() {
        "bin" => (parse_kitti_bin(&read()?).map_err(err)?, "velodyne".into()),
        "pcd" => (parse_pcd(&read()?).map_err(err)?, "velodyne".into()),
        "mcap" => return load_mcap(path, 0).map_err(err),
        other => {
            return Err(err(format!(
                "unknown scan format {other:?}: expected .bin (KITTI), .pcd or .mcap"
            )))
        }
    };
    finish(file_name(path), frame_id, points).map_err(err)
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into(),
    )
}

fn load_mcap(file: &Path, k: usize) -> Result<Background, String> {
    let t = read_tracklet_file(file, &ReadOptions::default()).map_err(|e| {
        // The reader prefixes the path; ours does already.
        e.root().to_string()
    })?;
    let n = t.scans.len();
    let scan = t.scans.into_iter().nth(k).ok_or_else(|| {
        if n == 0 {
            "the MCAP file has no scans".to_string()
        } else {
            format!(
                "scan {k} requested but the file has {n} scans (0..{})",
                n - 1
            )
        }
    })?;
    let name = if k == 0 {
        file_name(file)
    } else {
        format!("{}@{k}", file_name(file))
    };
    finish(name, scan.frame_id, scan.points)
}

/// Drops non-finite points and the ego returns; an empty result is an error.
fn finish(name: String, frame_id: String, raw: Vec<[f32; 3]>) -> Result<Background, String> {
    let total = raw.len();
    let points: Vec<[f32; 3]> = raw
        .into_iter()
        .filter(|p| {
            p.iter().all(|c| c.is_finite())
                && p[0] * p[0] + p[1] * p[1] + p[2] * p[2] >= EGO_RADIUS * EGO_RADIUS
        })
        .collect();
    if points.is_empty() {
        return Err(if total == 0 {
            "the scan has no points".to_string()
        } else {
            format!("none of the scan's {total} points is finite and at least {EGO_RADIUS} m from the sensor")
        });
    }
    Ok(Background {
        name,
        frame_id,
        points,
        origin: [0.0; 3],
    })
}

/// KITTI velodyne: N records of 4 little-endian f32.
fn parse_kitti_bin(bytes: &[u8]) -> Result<Vec<[f32; 3]>, String> {
    if bytes.is_empty() {
        return Err("empty KITTI .bin file".into());
    }
    if bytes.starts_with(b"\x89MCAP")
        || bytes.starts_with(b"# .PCD")
        || bytes.starts_with(b"VERSION")
    {
        return Err("not a KITTI .bin scan (the content is an MCAP or PCD file)".into());
    }
    if !bytes.len().is_multiple_of(16) {
        return Err(format!(
            "size {} bytes is not a multiple of 16 (KITTI records are 4 x f32): truncated or not a KITTI scan",
            bytes.len()
        ));
    }
    let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let points: Vec<[f32; 3]> = bytes
        .chunks_exact(16)
        .map(|r| [f(&r[0..4]), f(&r[4..8]), f(&r[8..12])])
        .collect();
    // A scan of another format that happens to be 16-byte aligned reads as garbage floats:
    // real coordinates are metres within a few hundred of the sensor.
    let sane = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite() && c.abs() < 1000.0))
        .count();
    if sane * 2 < points.len() {
        return Err(format!(
            "only {sane} of {} records have plausible coordinates (|x|, |y|, |z| < 1000 m): not a KITTI scan",
            points.len()
        ));
    }
    Ok(points)
}

/// The parsed header of a PCD file.
struct PcdHeader {
    /// (byte offset in a binary record, size, is f64) of x, y, z; or the token index in ascii.
    xyz: [(usize, usize, usize); 3],
    /// Bytes per binary record.
    record: usize,
    /// Tokens per ascii line.
    tokens: usize,
    points: usize,
    data: String,
    /// Offset of the data after the DATA line.
    body: usize,
}

fn parse_pcd_header(bytes: &[u8]) -> Result<PcdHeader, String> {
    let mut pos = 0usize;
    let mut fields: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<String>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let (mut width, mut height, mut points): (Option<usize>, Option<usize>, Option<usize>) =
        (None, None, None);
    let mut first = true;
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err("PCD header ends before its DATA line".into());
        };
        let line = std::str::from_utf8(&bytes[pos..pos + nl])
            .map_err(|_| "PCD header is not text".to_string())?
            .trim();
        pos += nl + 1;
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        let key = it.next().unwrap_or("");
        let rest: Vec<&str> = it.collect();
        if first && !matches!(key, "VERSION" | "FIELDS") {
            return Err(format!(
                "not a PCD file: the header starts with {key:?}, not VERSION or FIELDS"
            ));
        }
        first = false;
        let nums = |what: &str| -> Result<Vec<usize>, String> {
            rest.iter()
                .map(|s| {
                    s.parse::<usize>()
                        .map_err(|_| format!("PCD {what} value {s:?} is not a number"))
                })
                .collect()
        };
        let one = |what: &str| -> Result<usize, String> {
            match nums(what)?.as_slice() {
                [n] => Ok(*n),
                _ => Err(format!("PCD {what} needs exactly one number")),
            }
        };
        match key {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" | "COLUMNS" => fields = Some(rest.iter().map(|s| s.to_string()).collect()),
            "SIZE" => sizes = Some(nums("SIZE")?),
            "TYPE" => types = Some(rest.iter().map(|s| s.to_string()).collect()),
            "COUNT" => counts = Some(nums("COUNT")?),
            "WIDTH" => width = Some(one("WIDTH")?),
            "HEIGHT" => height = Some(one("HEIGHT")?),
            "POINTS" => points = Some(one("POINTS")?),
            "DATA" => {
                let data = rest.first().copied().unwrap_or("").to_string();
                let fields = fields.ok_or("PCD header has no FIELDS line")?;
                let n = fields.len();
                let sizes = sizes.ok_or("PCD header has no SIZE line")?;
                let types = types.ok_or("PCD header has no TYPE line")?;
                let counts = counts.unwrap_or_else(|| vec![1; n]);
                if sizes.len() != n || types.len() != n || counts.len() != n {
                    return Err(format!(
                        "PCD header lists {n} FIELDS but {} SIZE, {} TYPE and {} COUNT entries",
                        sizes.len(),
                        types.len(),
                        counts.len()
                    ));
                }
                let points = match (points, width, height) {
                    (Some(p), Some(w), Some(h)) if p != w * h => {
                        return Err(format!(
                            "PCD header says POINTS {p} but WIDTH x HEIGHT = {}",
                            w * h
                        ))
                    }
                    (Some(p), _, _) => p,
                    (None, Some(w), Some(h)) => w * h,
                    _ => return Err("PCD header has neither POINTS nor WIDTH and HEIGHT".into()),
                };
                let mut xyz = [(usize::MAX, 0, 0); 3];
                let (mut offset, mut token) = (0usize, 0usize);
                for i in 0..n {
                    let slot = ["x", "y", "z"].iter().position(|a| *a == fields[i]);
                    if let Some(s) = slot {
                        if types[i] != "F" || !(sizes[i] == 4 || sizes[i] == 8) {
                            return Err(format!(
                                "PCD field {} has TYPE {} SIZE {}: x, y and z must be F 4 or F 8",
                                fields[i], types[i], sizes[i]
                            ));
                        }
                        xyz[s] = if data == "ascii" {
                            (token, 0, 0)
                        } else {
                            (offset, sizes[i], 0)
                        };
                    }
                    if !["F", "I", "U"].contains(&types[i].as_str())
                        || ![1, 2, 4, 8].contains(&sizes[i])
                    {
                        return Err(format!(
                            "PCD field {} has an invalid TYPE {} / SIZE {}",
                            fields[i], types[i], sizes[i]
                        ));
                    }
                    offset += sizes[i] * counts[i];
                    token += counts[i];
                }
                if let Some(s) = xyz.iter().position(|a| a.0 == usize::MAX) {
                    return Err(format!("PCD file has no field {}", ["x", "y", "z"][s]));
                }
                return Ok(PcdHeader {
                    xyz,
                    record: offset,
                    tokens: token,
                    points,
                    data,
                    body: pos,
                });
            }
            other => return Err(format!("unknown PCD header line {other:?}")),
        }
    }
}

fn parse_pcd(bytes: &[u8]) -> Result<Vec<[f32; 3]>, String> {
    if bytes.is_empty() {
        return Err("empty PCD file".into());
    }
    let h = parse_pcd_header(bytes)?;
    let body = &bytes[h.body..];
    match h.data.as_str() {
        "ascii" => {
            let text = std::str::from_utf8(body).map_err(|_| "PCD ascii data is not text")?;
            let mut out = Vec::with_capacity(h.points);
            for (i, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate() {
                if out.len() == h.points {
                    return Err(format!("PCD ascii data has more than POINTS {} lines", h.points));
                }
                let tok: Vec<&str> = line.split_whitespace().collect();
                if tok.len() != h.tokens {
                    return Err(format!(
                        "PCD ascii point {i} has {} values, the header says {}",
                        tok.len(),
                        h.tokens
                    ));
                }
                let mut p = [0.0f32; 3];
                for (c, &(t, _, _)) in h.xyz.iter().enumerate() {
                    // "nan" parses as f32 NaN: dropped later with the other non-finite points.
                    p[c] = tok[t].parse::<f32>().map_err(|_| {
                        format!("PCD ascii point {i}: {:?} is not a number", tok[t])
                    })?;
                }
                out.push(p);
            }
            if out.len() < h.points {
                return Err(format!(
                    "truncated PCD file: {} of POINTS {} ascii points",
                    out.len(),
                    h.points
                ));
            }
            Ok(out)
        }
        "binary" => {
            let need = h.points.saturating_mul(h.record);
            if body.len() < need {
                return Err(format!(
                    "truncated PCD file: binary data has {} bytes, POINTS {} x {} bytes need {need}",
                    body.len(),
                    h.points,
                    h.record
                ));
            }
            Ok(body[..need]
                .chunks_exact(h.record.max(1))
                .map(|r| {
                    let mut p = [0.0f32; 3];
                    for (c, &(off, size, _)) in h.xyz.iter().enumerate() {
                        let b = &r[off..off + size];
                        p[c] = if size == 4 {
                            f32::from_le_bytes([b[0], b[1], b[2], b[3]])
                        } else {
                            f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
                                as f32
                        };
                    }
                    p
                })
                .collect())
        }
        "binary_compressed" => Err(
            "PCD DATA binary_compressed is not supported: convert it to binary or ascii (pcl_convert_pcd_ascii_binary)"
                .into(),
        ),
        other => Err(format!(
            "unknown PCD DATA kind {other:?} (expected ascii or binary)"
        )),
    }
}

/// Writes `points` as a KITTI velodyne `.bin` (reflectance 0), e.g. to turn a constructed or
/// converted scan into a background file.
pub fn write_kitti_bin(path: &Path, points: &[[f32; 3]]) -> std::io::Result<()> {
    let mut bytes = Vec::with_capacity(points.len() * 16);
    for p in points {
        for c in [p[0], p[1], p[2], 0.0] {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    std::fs::write(path, bytes)
}

/// Side of a [`GroundMap`] cell (m).
pub const GROUND_CELL: f32 = 0.5;
/// Radius of the neighbourhood [`GroundMap::height_at`] pools (m), near the sensor.
pub const GROUND_RADIUS: f32 = 2.0;
/// Lows that agree within this (m) form one ground candidate.
const GROUND_AGREE: f32 = 0.1;
/// The highest step (m) above the local base that still counts as ground (curbs, sidewalks).
const CURB_STEP: f32 = 0.2;
/// Points between these heights above the ground make a cell an obstacle (m).
pub const OBSTACLE_BAND: (f32, f32) = (0.3, 3.0);

/// The ground and the obstacles seen in one scan, on a grid of [`GROUND_CELL`] cells.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundMap {
    x0: f32,
    y0: f32,
    nx: usize,
    ny: usize,
    /// Per cell: a low height (the 10th percentile of its points' z), NaN when empty.
    low: Vec<f32>,
    /// Per cell: the robust ground estimate at its centre, NaN when unknown.
    ground: Vec<f32>,
    /// Per cell: at least two points in the obstacle band above the local ground.
    occupied: Vec<bool>,
}

impl GroundMap {
    /// Builds the map from a scan's points (only those within `max_range` m horizontally of
    /// the origin are used).
    pub fn build(points: &[[f32; 3]], max_range: f32) -> GroundMap {
        let inside: Vec<&[f32; 3]> = points
            .iter()
            .filter(|p| p[0].abs() <= max_range && p[1].abs() <= max_range)
            .collect();
        let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
        for p in &inside {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if inside.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let x0 = (lo[0] / GROUND_CELL).floor() * GROUND_CELL;
        let y0 = (lo[1] / GROUND_CELL).floor() * GROUND_CELL;
        let nx = ((hi[0] - x0) / GROUND_CELL).floor() as usize + 1;
        let ny = ((hi[1] - y0) / GROUND_CELL).floor() as usize + 1;
        let mut map = GroundMap {
            x0,
            y0,
            nx,
            ny,
            low: vec![f32::NAN; nx * ny],
            ground: vec![f32::NAN; nx * ny],
            occupied: vec![false; nx * ny],
        };
        // Points bucketed by cell (stable sort of indices: deterministic).
        let mut cells: Vec<(usize, f32)> = inside
            .iter()
            .filter_map(|p| map.cell_of(p[0], p[1]).map(|c| (c, p[2])))
            .collect();
        cells.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut start = 0;
        while start < cells.len() {
            let c = cells[start].0;
            let end = start + cells[start..].partition_point(|e| e.0 == c);
            // The 10th percentile, not the minimum: one multipath return below the road
            // does not pull the cell down.
            let n = end - start;
            map.low[c] = cells[start + n / 10].1;
            start = end;
        }
        for c in 0..nx * ny {
            let (i, j) = (c % nx, c / nx);
            map.ground[c] = map.pool(i, j).unwrap_or(f32::NAN);
        }
        let mut band = vec![0u32; nx * ny];
        for &(c, z) in &cells {
            let g = map.ground[c];
            if g.is_finite() && z >= g + OBSTACLE_BAND.0 && z <= g + OBSTACLE_BAND.1 {
                band[c] += 1;
            }
        }
        for (o, b) in map.occupied.iter_mut().zip(band) {
            *o = b >= 2;
        }
        map
    }

    fn cell_of(&self, x: f32, y: f32) -> Option<usize> {
        let i = ((x - self.x0) / GROUND_CELL).floor();
        let j = ((y - self.y0) / GROUND_CELL).floor();
        if i < 0.0 || j < 0.0 || i >= self.nx as f32 || j >= self.ny as f32 {
            return None;
        }
        Some(j as usize * self.nx + i as usize)
    }

    /// The robust ground at cell (i, j). Of the cell lows within [`GROUND_RADIUS`] (or 8 % of
    /// the cell's distance from the sensor at the frame origin, when that is more), the base
    /// is the lowest group of at least 3 that agree within [`GROUND_AGREE`] and hold at least
    /// a fifth of them (its median): sparse returns below the road, car bodies and walls do
    /// not make a group that low. The cell's own level (its low, or the median of its
    /// neighbours' when it is empty) wins when it is a step of at most [`CURB_STEP`] above the
    /// base (a curb or a sidewalk is ground; a car body, 0.3 m or more up, is not); then the
    /// ground is the median of the nearby lows within 5 cm of that level.
    fn pool(&self, i: usize, j: usize) -> Option<f32> {
        // Far from the sensor the rings spread apart (an HDL-64E's are metres apart at
        // 40 m): the pool grows with the range, 8 % of it, so far ground is still seen.
        let (cx, cy) = (
            self.x0 + (i as f32 + 0.5) * GROUND_CELL,
            self.y0 + (j as f32 + 0.5) * GROUND_CELL,
        );
        let radius = GROUND_RADIUS.max(0.08 * (cx * cx + cy * cy).sqrt());
        let lows = self.lows_near(i, j, (radius / GROUND_CELL).round() as i64);
        let need = 3.max(lows.len().div_ceil(5));
        let mut base = None;
        for a in 0..lows.len() {
            let b = a + lows[a..].partition_point(|&l| l <= lows[a] + GROUND_AGREE);
            if b - a >= need {
                base = Some(lows[a + (b - a) / 2]);
                break;
            }
        }
        let base = base?;
        let own = self.low[j * self.nx + i];
        let own = if own.is_finite() {
            Some(own)
        } else {
            let ring = self.lows_near(i, j, 1);
            ring.get(ring.len() / 2).copied()
        };
        match own {
            Some(l) if l >= base - GROUND_AGREE && l <= base + CURB_STEP => {
                let near: Vec<f32> = lows
                    .iter()
                    .copied()
                    .filter(|&x| (x - l).abs() <= 0.05)
                    .collect();
                Some(near.get(near.len() / 2).copied().unwrap_or(l))
            }
            _ => Some(base),
        }
    }

    /// The finite cell lows within `r` cells (a disc) of (i, j), sorted.
    fn lows_near(&self, i: usize, j: usize, r: i64) -> Vec<f32> {
        let mut lows: Vec<f32> = Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
        for dj in -r..=r {
            for di in -r..=r {
                if di * di + dj * dj > r * r + r {
                    continue;
                }
                let (ii, jj) = (i as i64 + di, j as i64 + dj);
                if ii < 0 || jj < 0 || ii >= self.nx as i64 || jj >= self.ny as i64 {
                    continue;
                }
                let l = self.low[jj as usize * self.nx + ii as usize];
                if l.is_finite() {
                    lows.push(l);
                }
            }
        }
        lows.sort_by(f32::total_cmp);
        lows
    }

    /// Robust ground height at (x, y) (see the module docs), `None` where no ground was
    /// observed nearby.
    pub fn height_at(&self, x: f32, y: f32) -> Option<f32> {
        let c = self.cell_of(x, y)?;
        let g = self.ground[c];
        g.is_finite().then_some(g)
    }

    /// Whether the cell holding (x, y) has returns between 0.3 and 3 m above the ground
    /// (parked cars, walls, vegetation, poles).
    pub fn occupied_at(&self, x: f32, y: f32) -> bool {
        self.cell_of(x, y).is_some_and(|c| self.occupied[c])
    }

    /// Whether any obstacle cell overlaps the convex quadrilateral `quad` (x, y corners).
    pub fn quad_hits_obstacle(&self, quad: &[[f32; 2]; 4]) -> bool {
        let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
        for c in quad {
            for k in 0..2 {
                lo[k] = lo[k].min(c[k]);
                hi[k] = hi[k].max(c[k]);
            }
        }
        let i0 = ((lo[0] - self.x0) / GROUND_CELL).floor().max(0.0) as usize;
        let j0 = ((lo[1] - self.y0) / GROUND_CELL).floor().max(0.0) as usize;
        let i1 = ((hi[0] - self.x0) / GROUND_CELL).floor();
        let j1 = ((hi[1] - self.y0) / GROUND_CELL).floor();
        if i1 < 0.0 || j1 < 0.0 {
            return false;
        }
        let (i1, j1) = (
            (i1 as usize).min(self.nx.saturating_sub(1)),
            (j1 as usize).min(self.ny.saturating_sub(1)),
        );
        for j in j0..=j1 {
            for i in i0..=i1 {
                if !self.occupied[j * self.nx + i] {
                    continue;
                }
                let (cx, cy) = (
                    self.x0 + i as f32 * GROUND_CELL,
                    self.y0 + j as f32 * GROUND_CELL,
                );
                let cell = [
                    [cx, cy],
                    [cx + GROUND_CELL, cy],
                    [cx + GROUND_CELL, cy + GROUND_CELL],
                    [cx, cy + GROUND_CELL],
                ];
                if super::objects::footprints_overlap(quad, &cell) {
                    return true;
                }
            }
        }
        false
    }

    /// Number of obstacle cells.
    pub fn obstacle_cells(&self) -> usize {
        self.occupied.iter().filter(|&&o| o).count()
    }
}

/// Elevation (rad) of `p` seen from `origin`.
pub fn elevation_of(p: [f32; 3], origin: [f32; 3]) -> f32 {
    let (dx, dy, dz) = (p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]);
    dz.atan2((dx * dx + dy * dy).sqrt())
}

/// Histogram bin of [`estimate_elevations`] (deg).
const ELEV_BIN_DEG: f32 = 0.02;

/// The beam elevations (rad, top to bottom) of a spinning LiDAR, estimated from one scan:
/// the peaks of the histogram of point elevations (points beyond 3 m, where the beams'
/// mounting offsets no longer blur them). A peak must be a maximum within +-0.12 deg and hold
/// at least a tenth of the median peak's count, so the clusters of one beam (a beam's points
/// spread over a few hundredths of a degree) give one elevation.
pub fn estimate_elevations(points: &[[f32; 3]], origin: [f32; 3]) -> Vec<f32> {
    let (lo_deg, hi_deg) = (-40.0f32, 40.0f32);
    let nb = ((hi_deg - lo_deg) / ELEV_BIN_DEG) as usize;
    let mut hist = vec![0u32; nb];
    for p in points {
        let d2 = (p[0] - origin[0]).powi(2) + (p[1] - origin[1]).powi(2);
        if d2 < 9.0 {
            continue;
        }
        let e = elevation_of(*p, origin).to_degrees();
        let b = ((e - lo_deg) / ELEV_BIN_DEG).floor();
        if b >= 0.0 && (b as usize) < nb {
            hist[b as usize] += 1;
        }
    }
    // Smooth over 3 bins, then local maxima over +-6 bins (0.12 deg; beams are >= 0.3 deg
    // apart in every sensor we model).
    let smooth: Vec<u32> = (0..nb)
        .map(|i| {
            let a = i.saturating_sub(1);
            let b = (i + 1).min(nb - 1);
            hist[a..=b].iter().sum()
        })
        .collect();
    let w = 6usize;
    let mut peaks: Vec<(usize, u32)> = Vec::new();
    for i in 0..nb {
        let v = smooth[i];
        if v == 0 {
            continue;
        }
        let a = i.saturating_sub(w);
        let b = (i + w).min(nb - 1);
        // Ties (flat tops) go to the first bin of the plateau.
        let is_max = (a..=b).all(|j| smooth[j] < v || (smooth[j] == v && j >= i));
        if is_max {
            peaks.push((i, v));
        }
    }
    let mut counts: Vec<u32> = peaks.iter().map(|p| p.1).collect();
    counts.sort_unstable();
    let median = counts.get(counts.len() / 2).copied().unwrap_or(0);
    let mut out: Vec<f32> = peaks
        .iter()
        .filter(|p| p.1 * 10 >= median && p.1 >= 5)
        .map(|&(i, _)| {
            // Centroid of the raw histogram around the peak: sub-bin accuracy.
            let a = i.saturating_sub(3);
            let b = (i + 3).min(nb - 1);
            let (mut s, mut m) = (0.0f64, 0.0f64);
            for (j, &h) in hist.iter().enumerate().take(b + 1).skip(a) {
                s += f64::from(h);
                m += f64::from(h) * (j as f64 + 0.5);
            }
            let bin = if s > 0.0 { m / s } else { i as f64 + 0.5 };
            (lo_deg + bin as f32 * ELEV_BIN_DEG).to_radians()
        })
        .collect();
    out.reverse();
    out
}

/// Horizontal resolution (deg) of a scan of beam elevations `elevations` (rad): 360 over
/// the returns of its fullest beams (the 90th percentile of the per-beam counts).
pub fn estimate_h_res_deg(
    points: &[[f32; 3]],
    origin: [f32; 3],
    elevations: &[f32],
) -> Option<f32> {
    if elevations.is_empty() {
        return None;
    }
    let mut counts = vec![0usize; elevations.len()];
    for p in points {
        if let Some(b) = nearest_beam(elevations, elevation_of(*p, origin)) {
            counts[b] += 1;
        }
    }
    counts.sort_unstable();
    let n = counts[(counts.len() * 9 / 10).min(counts.len() - 1)];
    (n >= 90).then(|| 360.0 / n as f32)
}

/// Index of the beam (elevations in rad, top to bottom or any order) nearest `e`, if within
/// half the gap to its neighbours (or 0.5 deg at the ends).
pub fn nearest_beam(elevations: &[f32], e: f32) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for (i, &b) in elevations.iter().enumerate() {
        let d = (e - b).abs();
        if best.is_none_or(|(_, bd)| d < bd) {
            best = Some((i, d));
        }
    }
    let (i, d) = best?;
    let gap = |j: Option<usize>| {
        j.and_then(|j| elevations.get(j))
            .map_or(0.5f32.to_radians(), |&n| 0.5 * (n - elevations[i]).abs())
    };
    let limit = gap(i.checked_sub(1)).max(gap(Some(i + 1)));
    (d <= limit).then_some(i)
}
