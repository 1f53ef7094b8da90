//! KITTI tracking benchmark input: `sdftrack import kitti ROOT --seq SSSS` reads one sequence
//! of the KITTI tracking layout and writes it as an MCAP tracklet log (scans on
//! `/lidar/points`, every labelled object's box per frame on `/gt/boxes`, entity id = KITTI
//! track id, the class in the entity's metadata).
//!
//! Layout under ROOT (or ROOT/training): `velodyne/SSSS/FFFFFF.bin` (N x 4 little-endian f32:
//! x, y, z, reflectance, Velodyne frame), `label_02/SSSS.txt` (17 columns per object and
//! frame), `calib/SSSS.txt` (`R_rect`, `Tr_velo_cam`, `Tr_imu_velo`; the object benchmark's
//! `R0_rect:`, `Tr_velo_to_cam:`, `Tr_imu_to_velo:` are accepted too) and, when present,
//! `oxts/SSSS.txt` (GPS/IMU per frame).
//!
//! Boxes follow the KITTI devkit exactly: a label's location is the bottom centre of the box
//! in the rectified camera frame (y down), its extent runs from y to y - h, and rotation_y
//! turns the box about the camera's y axis, so the box's heading is (cos ry, 0, -sin ry).
//! The importer moves the box centre (x, y - h/2, z) and the heading into the Velodyne frame
//! through `x_velo = inv(Tr_velo_cam) * inv(R_rect) * x_rect`; yaw is the heading's angle
//! about the Velodyne z axis (-(ry + pi/2) up to the calibration's small rotations), size
//! (l, w, h). With oxts, scans and boxes go into a world frame: the Velodyne frame of the
//! first scan, moved by the devkit's OXTS poses (Mercator position with the first latitude's
//! scale, rotation Rz(yaw) Ry(pitch) Rx(roll)) through `Tr_imu_velo`. A box is a yaw-only
//! box, so the vehicle's roll and pitch (a degree or two) tilt its points slightly inside it.
//! Frame k is at k * 100 ms (10 Hz).

use crate::log::{BoxUpdate, LogError, LogWriter, TrackBox, TOPIC_GT_BOXES, TOPIC_POINTS};
use crate::rigid::Rigid;
use sdftrack_core::geometry::{BoundingBox, Pose};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};

/// The classes of the KITTI tracking labels (DontCare regions are never imported).
pub const CLASSES: [&str; 8] = [
    "Car",
    "Van",
    "Truck",
    "Pedestrian",
    "Person_sitting",
    "Cyclist",
    "Tram",
    "Misc",
];

/// Frame interval of KITTI sequences (10 Hz).
pub const FRAME_NS: u64 = 100_000_000;

/// Box colour of imported labels.
const LABEL_COLOR: [f32; 4] = [0.1, 0.9, 0.2, 0.5];

/// What went wrong importing: each renders as one line naming the file (and line).
#[derive(Debug)]
pub enum KittiError {
    /// A file or folder of the layout is missing or unreadable.
    Io {
        /// The path.
        path: PathBuf,
        /// What happened.
        why: String,
    },
    /// A line of a text file cannot be parsed.
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when about the whole file).
        line: usize,
        /// What is wrong.
        why: String,
    },
    /// A bad option.
    Options(String),
    /// Writing the log failed.
    Log(LogError),
}

impl fmt::Display for KittiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KittiError::Io { path, why } => write!(f, "{}: {why}", path.display()),
            KittiError::Parse { path, line: 0, why } => write!(f, "{}: {why}", path.display()),
            KittiError::Parse { path, line, why } => {
                write!(f, "{} line {line}: {why}", path.display())
            }
            KittiError::Options(why) => f.write_str(why),
            KittiError::Log(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for KittiError {}

impl From<LogError> for KittiError {
    fn from(e: LogError) -> Self {
        KittiError::Log(e)
    }
}

/// The calibration of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Calib {
    /// Rectifying rotation of camera 0 (as a rigid transform without translation).
    pub r_rect: Rigid,
    /// Velodyne to (unrectified) camera 0.
    pub tr_velo_cam: Rigid,
    /// IMU to Velodyne, when the file has it.
    pub tr_imu_velo: Option<Rigid>,
}

impl Calib {
    /// Parses a calib file: `KEY[:] v1 v2 ...` lines; other keys (P0..P3) are ignored.
    pub fn parse(text: &str, path: &Path) -> Result<Calib, KittiError> {
        let mut values: BTreeMap<String, (usize, Vec<f64>)> = BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            let mut parts = line.split_whitespace();
            let Some(key) = parts.next() else { continue };
            let key = key.trim_end_matches(':').to_string();
            let v: Result<Vec<f64>, _> = parts.map(str::parse::<f64>).collect();
            let v = v.map_err(|e| KittiError::Parse {
                path: path.to_path_buf(),
                line: n + 1,
                why: format!("{key}: {e}"),
            })?;
            values.insert(key, (n + 1, v));
        }
        let get = |names: &[&str], len: usize| -> Result<Option<Vec<f64>>, KittiError> {
            let Some((line, v)) = names.iter().find_map(|k| values.get(*k)) else {
                return Ok(None);
            };
            if v.len() != len || !v.iter().all(|x| x.is_finite()) {
                return Err(KittiError::Parse {
                    path: path.to_path_buf(),
                    line: *line,
                    why: format!(
                        "{} needs {len} finite numbers, has {}",
                        names.join(" / "),
                        v.len()
                    ),
                });
            }
            Ok(Some(v.clone()))
        };
        let missing = |what: &str| KittiError::Parse {
            path: path.to_path_buf(),
            line: 0,
            why: format!("no {what} line"),
        };
        let r = get(&["R_rect", "R0_rect"], 9)?.ok_or_else(|| missing("R_rect (or R0_rect:)"))?;
        let r_rect = Rigid {
            r: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
            t: [0.0; 3],
        };
        let tr = get(&["Tr_velo_cam", "Tr_velo_to_cam"], 12)?
            .ok_or_else(|| missing("Tr_velo_cam (or Tr_velo_to_cam:)"))?;
        let tr_velo_cam = Rigid::from_3x4(&tr).ok_or_else(|| missing("Tr_velo_cam"))?;
        let tr_imu_velo = get(&["Tr_imu_velo", "Tr_imu_to_velo"], 12)?
            .as_deref()
            .and_then(Rigid::from_3x4);
        let c = Calib {
            r_rect,
            tr_velo_cam,
            tr_imu_velo,
        };
        c.rect_to_velo().ok_or_else(|| KittiError::Parse {
            path: path.to_path_buf(),
            line: 0,
            why: "R_rect or Tr_velo_cam is singular".into(),
        })?;
        Ok(c)
    }

    /// Rectified camera 0 to Velodyne: `inv(Tr_velo_cam) * inv(R_rect)`.
    pub fn rect_to_velo(&self) -> Option<Rigid> {
        Some(
            self.tr_velo_cam
                .inverse()?
                .then_after(&self.r_rect.inverse()?),
        )
    }
}

/// One line of a `label_02` file.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// Frame index.
    pub frame: usize,
    /// Track id (-1 for DontCare).
    pub track_id: i64,
    /// Class name.
    pub class: String,
    /// Truncation (0, 1, 2 in the tracking labels).
    pub truncated: f64,
    /// Occlusion level (0 to 3).
    pub occluded: i64,
    /// Height, width, length (m).
    pub hwl: [f64; 3],
    /// Bottom centre in the rectified camera frame (m).
    pub location: [f64; 3],
    /// Rotation about the camera's y axis (rad).
    pub rotation_y: f64,
}

impl Label {
    /// Parses the 17 (or 18, with a score) columns of one label line.
    pub fn parse(line: &str) -> Result<Label, String> {
        let c: Vec<&str> = line.split_whitespace().collect();
        if c.len() != 17 && c.len() != 18 {
            return Err(format!("{} columns, expected 17", c.len()));
        }
        let f = |i: usize, what: &str| -> Result<f64, String> {
            c[i].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{what} {:?} is not a number", c[i]))
        };
        let int = |i: usize, what: &str| -> Result<i64, String> {
            c[i].parse::<i64>()
                .map_err(|_| format!("{what} {:?} is not a whole number", c[i]))
        };
        let frame = int(0, "frame")?;
        let frame = usize::try_from(frame).map_err(|_| format!("frame {frame} is negative"))?;
        Ok(Label {
            frame,
            track_id: int(1, "track id")?,
            class: c[2].to_string(),
            truncated: f(3, "truncated")?,
            occluded: int(4, "occluded")?,
            hwl: [f(10, "h")?, f(11, "w")?, f(12, "l")?],
            location: [f(13, "x")?, f(14, "y")?, f(15, "z")?],
            rotation_y: f(16, "rotation_y")?,
        })
    }

    /// The box in the Velodyne frame (see the module docs), given `rect_to_velo`.
    pub fn velo_box(&self, rect_to_velo: &Rigid) -> BoundingBox {
        let [h, w, l] = self.hwl;
        let [x, y, z] = self.location;
        let c = rect_to_velo.apply([x, y - 0.5 * h, z]);
        let ry = self.rotation_y;
        let d = rect_to_velo.rotate([ry.cos(), 0.0, -ry.sin()]);
        BoundingBox::new(
            Pose::new(
                c[0] as f32,
                c[1] as f32,
                c[2] as f32,
                d[1].atan2(d[0]) as f32,
            ),
            l as f32,
            w as f32,
            h as f32,
        )
    }
}

/// The devkit's OXTS poses (IMU to world, `convertOxtsToPose`), one per line of `text`: the
/// first six columns are latitude, longitude (degrees), altitude (m), roll, pitch, yaw (rad).
pub fn oxts_poses(text: &str, path: &Path) -> Result<Vec<Rigid>, KittiError> {
    const EARTH_RADIUS: f64 = 6_378_137.0;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse::<f64>).collect();
        let v = v
            .ok()
            .filter(|v| v.len() >= 6 && v[..6].iter().all(|x| x.is_finite()));
        let v = v.ok_or_else(|| KittiError::Parse {
            path: path.to_path_buf(),
            line: n + 1,
            why: "expected at least 6 numbers (lat lon alt roll pitch yaw ...)".into(),
        })?;
        rows.push([v[0], v[1], v[2], v[3], v[4], v[5]]);
    }
    let Some(first) = rows.first() else {
        return Ok(Vec::new());
    };
    let scale = (first[0] * std::f64::consts::PI / 180.0).cos();
    Ok(rows
        .iter()
        .map(|&[lat, lon, alt, rx, ry, rz]| {
            let tx = scale * lon * std::f64::consts::PI * EARTH_RADIUS / 180.0;
            let ty =
                scale * EARTH_RADIUS * ((90.0 + lat) * std::f64::consts::PI / 360.0).tan().ln();
            let rot = |r: [[f64; 3]; 3]| Rigid { r, t: [0.0; 3] };
            let (s, c) = rx.sin_cos();
            let rx = rot([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]);
            let (s, c) = ry.sin_cos();
            let ry = rot([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]);
            let (s, c) = rz.sin_cos();
            let rz = rot([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]);
            let r = rz.then_after(&ry).then_after(&rx);
            Rigid {
                r: r.r,
                t: [tx, ty, alt],
            }
        })
        .collect())
}

/// What to import.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// The sequence ("0019"; a number is zero-padded to four digits).
    pub seq: String,
    /// Only these classes (None: all but DontCare).
    pub classes: Option<Vec<String>>,
    /// Ignore `oxts/SEQ.txt` and keep every scan in its own Velodyne frame.
    pub sensor_frame: bool,
}

/// What an import wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSummary {
    /// Scans written.
    pub frames: usize,
    /// Boxes written.
    pub boxes: usize,
    /// Track ids with their class, in id order.
    pub tracks: BTreeMap<i64, String>,
    /// The frame the log is in ("world" with oxts, else "velodyne").
    pub frame_id: String,
    /// The files read (for the caller's checks).
    pub files: Vec<PathBuf>,
}

/// The files of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceFiles {
    /// The velodyne scans by frame index.
    pub scans: Vec<(usize, PathBuf)>,
    /// `label_02/SEQ.txt`, when present.
    pub labels: Option<PathBuf>,
    /// `calib/SEQ.txt`.
    pub calib: PathBuf,
    /// `oxts/SEQ.txt`, when present.
    pub oxts: Option<PathBuf>,
}

fn io(path: &Path, e: impl fmt::Display) -> KittiError {
    KittiError::Io {
        path: path.to_path_buf(),
        why: e.to_string(),
    }
}

/// Finds sequence `seq`'s files under `root` (or `root/training`).
pub fn sequence_files(root: &Path, seq: &str) -> Result<SequenceFiles, KittiError> {
    let base = if root.join("velodyne").is_dir() || !root.join("training/velodyne").is_dir() {
        root.to_path_buf()
    } else {
        root.join("training")
    };
    let velo = base.join("velodyne").join(seq);
    if !velo.is_dir() {
        return Err(io(
            &velo,
            "is not a folder (expected the KITTI tracking layout: velodyne/SEQ/*.bin, label_02/SEQ.txt, calib/SEQ.txt)",
        ));
    }
    let mut scans = Vec::new();
    for e in std::fs::read_dir(&velo).map_err(|e| io(&velo, e))? {
        let p = e.map_err(|e| io(&velo, e))?.path();
        if p.extension().is_some_and(|x| x == "bin") {
            let frame = p
                .file_stem()
                .and_then(|s| s.to_str())
                .and_then(|s| s.parse::<usize>().ok())
                .ok_or_else(|| io(&p, "a scan's name must be its frame number (000000.bin)"))?;
            scans.push((frame, p));
        }
    }
    scans.sort();
    if scans.is_empty() {
        return Err(io(&velo, "holds no .bin scan"));
    }
    let file = |dir: &str| {
        let p = base.join(dir).join(format!("{seq}.txt"));
        p.is_file().then_some(p)
    };
    let calib = file("calib")
        .ok_or_else(|| io(&base.join("calib").join(format!("{seq}.txt")), "is missing"))?;
    Ok(SequenceFiles {
        scans,
        labels: file("label_02"),
        calib,
        oxts: file("oxts"),
    })
}

fn read_text(path: &Path) -> Result<String, KittiError> {
    std::fs::read_to_string(path).map_err(|e| io(path, e))
}

/// Reads a Velodyne `.bin` scan: N x 4 little-endian f32, x, y, z kept.
pub fn read_velodyne(path: &Path) -> Result<Vec<[f32; 3]>, KittiError> {
    let bytes = std::fs::read(path).map_err(|e| io(path, e))?;
    if bytes.len() % 16 != 0 {
        return Err(io(
            path,
            format!(
                "{} bytes is not a whole number of 16-byte points (x, y, z, reflectance as f32)",
                bytes.len()
            ),
        ));
    }
    Ok(bytes
        .chunks_exact(16)
        .map(|p| {
            let f = |i: usize| f32::from_le_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]]);
            [f(0), f(4), f(8)]
        })
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .collect())
}

/// The sequence name as the files spell it: a number is zero-padded to four digits.
pub fn sequence_name(seq: &str) -> String {
    match seq.parse::<u32>() {
        Ok(n) if seq.len() <= 4 => format!("{n:04}"),
        _ => seq.to_string(),
    }
}

/// Imports sequence `opts.seq` of the KITTI tracking layout under `root` into `w` (which the
/// caller finishes), calling `progress(done, total)` per scan.
pub fn import_kitti(
    root: &Path,
    opts: &ImportOptions,
    w: &mut LogWriter,
    mut progress: impl FnMut(usize, usize),
) -> Result<ImportSummary, KittiError> {
    if let Some(classes) = &opts.classes {
        for c in classes {
            if !CLASSES.contains(&c.as_str()) {
                return Err(KittiError::Options(format!(
                    "--classes {c}: not a KITTI class (one of {})",
                    CLASSES.join(", ")
                )));
            }
        }
    }
    let seq = sequence_name(&opts.seq);
    let files = sequence_files(root, &seq)?;
    let calib = Calib::parse(&read_text(&files.calib)?, &files.calib)?;
    // Checked in `Calib::parse`.
    let rect_to_velo = calib.rect_to_velo().unwrap_or(Rigid::IDENTITY);
    let mut labels: BTreeMap<usize, Vec<Label>> = BTreeMap::new();
    if let Some(path) = &files.labels {
        for (n, line) in read_text(path)?.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let l = Label::parse(line).map_err(|why| KittiError::Parse {
                path: path.clone(),
                line: n + 1,
                why,
            })?;
            let wanted = match &opts.classes {
                Some(c) => c.contains(&l.class),
                None => l.class != "DontCare",
            };
            if l.track_id >= 0 && wanted {
                let [h, w, len] = l.hwl;
                if !(h > 0.0 && w > 0.0 && len > 0.0) {
                    return Err(KittiError::Parse {
                        path: path.clone(),
                        line: n + 1,
                        why: format!("box size h {h}, w {w}, l {len} is not positive"),
                    });
                }
                labels.entry(l.frame).or_default().push(l);
            }
        }
    }
    // Velodyne (frame k) to world: the first scan's Velodyne frame, moved by the OXTS poses.
    let world: Option<Vec<Rigid>> = match (&files.oxts, opts.sensor_frame) {
        (Some(path), false) => {
            let poses = oxts_poses(&read_text(path)?, path)?;
            let tr = calib.tr_imu_velo.ok_or_else(|| KittiError::Parse {
                path: files.calib.clone(),
                line: 0,
                why: "no Tr_imu_velo line, needed with oxts (or pass --sensor-frame)".into(),
            })?;
            let velo_imu = tr.inverse().ok_or_else(|| KittiError::Parse {
                path: files.calib.clone(),
                line: 0,
                why: "Tr_imu_velo is singular".into(),
            })?;
            let last = files.scans.last().map_or(0, |s| s.0);
            if poses.len() <= last {
                return Err(KittiError::Parse {
                    path: path.clone(),
                    line: 0,
                    why: format!("{} poses for scans up to frame {last}", poses.len()),
                });
            }
            let velo_world: Vec<Rigid> = poses.iter().map(|p| p.then_after(&velo_imu)).collect();
            let origin =
                velo_world
                    .first()
                    .and_then(Rigid::inverse)
                    .ok_or_else(|| KittiError::Parse {
                        path: path.clone(),
                        line: 1,
                        why: "the first pose is singular".into(),
                    })?;
            Some(velo_world.iter().map(|p| origin.then_after(p)).collect())
        }
        _ => None,
    };
    let frame_id = if world.is_some() { "world" } else { "velodyne" };
    let mut summary = ImportSummary {
        frames: 0,
        boxes: 0,
        tracks: BTreeMap::new(),
        frame_id: frame_id.to_string(),
        files: [
            Some(files.calib.clone()),
            files.labels.clone(),
            files.oxts.clone(),
        ]
        .into_iter()
        .flatten()
        .collect(),
    };
    let total = files.scans.len();
    let mut last_seen: BTreeSet<i64> = BTreeSet::new();
    for (done, (frame, path)) in files.scans.iter().enumerate() {
        let time_ns = *frame as u64 * FRAME_NS;
        let pose = world.as_ref().and_then(|w| w.get(*frame)).copied();
        let mut points = read_velodyne(path)?;
        if let Some(p) = pose {
            for q in &mut points {
                let v = p.apply(q.map(f64::from));
                *q = v.map(|c| c as f32);
            }
        }
        w.point_cloud(TOPIC_POINTS, time_ns, frame_id, &points)?;
        let mut boxes = Vec::new();
        let mut meta = Vec::new();
        let mut here = BTreeSet::new();
        for l in labels.get(frame).map_or(&[][..], |v| v.as_slice()) {
            let mut b = l.velo_box(&rect_to_velo);
            if let Some(p) = pose {
                let c = p.apply([b.pose.x, b.pose.y, b.pose.z].map(f64::from));
                let (s, co) = f64::from(b.pose.yaw).sin_cos();
                let d = p.rotate([co, s, 0.0]);
                b.pose = Pose::new(
                    c[0] as f32,
                    c[1] as f32,
                    c[2] as f32,
                    d[1].atan2(d[0]) as f32,
                );
            }
            boxes.push(TrackBox {
                track_id: l.track_id.to_string(),
                bbox: b,
            });
            meta.push(vec![
                ("class".to_string(), l.class.clone()),
                ("truncated".to_string(), l.truncated.to_string()),
                ("occluded".to_string(), l.occluded.to_string()),
            ]);
            summary.tracks.insert(l.track_id, l.class.clone());
            here.insert(l.track_id);
        }
        // Objects that left: their boxes go (Foxglove keeps an entity until it is deleted).
        let gone: Vec<String> = last_seen
            .difference(&here)
            .map(|id| id.to_string())
            .collect();
        if !boxes.is_empty() || !gone.is_empty() {
            let update = BoxUpdate::new(&boxes, LABEL_COLOR)
                .with_metadata(&meta)
                .deleting(&gone);
            w.box_update(TOPIC_GT_BOXES, time_ns, frame_id, &update)?;
        }
        summary.boxes += boxes.len();
        last_seen = here;
        summary.frames += 1;
        progress(done + 1, total);
    }
    let mut m = BTreeMap::new();
    m.insert("sequence".to_string(), seq.clone());
    m.insert("frames".to_string(), summary.frames.to_string());
    m.insert("frame_id".to_string(), frame_id.to_string());
    m.insert(
        "classes".to_string(),
        opts.classes
            .as_ref()
            .map_or("all but DontCare".to_string(), |c| c.join(",")),
    );
    m.insert(
        "tracks".to_string(),
        summary
            .tracks
            .iter()
            .map(|(id, c)| format!("{id}:{c}"))
            .collect::<Vec<_>>()
            .join(" "),
    );
    m.insert("oxts".to_string(), world.is_some().to_string());
    m.insert("version".to_string(), env!("CARGO_PKG_VERSION").to_string());
    w.metadata("sdftrack.kitti", &m)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn rigid_inverse_undoes_it() {
        let t = Rigid::from_3x4(&[
            7.533745e-03,
            -9.999714e-01,
            -6.166020e-04,
            -4.069766e-03,
            1.480249e-02,
            7.280733e-04,
            -9.998902e-01,
            -7.631618e-02,
            9.998621e-01,
            7.523790e-03,
            1.480755e-02,
            -2.717806e-01,
        ])
        .unwrap();
        let p = [3.0, -1.5, 0.25];
        assert!(close(t.inverse().unwrap().apply(t.apply(p)), p));
        assert!(close(t.then_after(&t.inverse().unwrap()).apply(p), p));
        let singular = Rigid {
            r: [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            t: [0.0; 3],
        };
        assert!(singular.inverse().is_none());
    }

    #[test]
    fn with_an_axis_swap_calibration_yaw_is_minus_ry_minus_half_pi() {
        // The nominal camera-from-Velodyne rotation: cam x = -velo y, cam y = -velo z,
        // cam z = velo x.
        let tr = Rigid::from_3x4(&[0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            .unwrap();
        let calib = Calib {
            r_rect: Rigid::IDENTITY,
            tr_velo_cam: tr,
            tr_imu_velo: None,
        };
        let to_velo = calib.rect_to_velo().unwrap();
        for ry in [-2.0f64, -0.3, 0.0, 0.7, 3.0] {
            let l = Label::parse(&format!(
                "0 1 Car 0 0 0 0 0 0 0 1.5 1.8 4.2 2.0 1.7 15.0 {ry}"
            ))
            .unwrap();
            let b = l.velo_box(&to_velo);
            // Bottom at camera y = 1.7 (1.7 m below the camera): centre 0.95 m below.
            assert!((b.pose.x - 15.0).abs() < 1e-5 && (b.pose.y + 2.0).abs() < 1e-5);
            assert!((b.pose.z + 0.95).abs() < 1e-5, "{}", b.pose.z);
            let want = -(ry + std::f64::consts::FRAC_PI_2);
            let d = (f64::from(b.pose.yaw) - want).rem_euclid(2.0 * std::f64::consts::PI);
            let tau = 2.0 * std::f64::consts::PI;
            assert!(!(1e-5..=tau - 1e-5).contains(&d), "ry {ry}");
            assert_eq!((b.l, b.w, b.h), (4.2, 1.8, 1.5));
        }
    }

    #[test]
    fn calib_files_of_both_benchmarks_parse_and_bad_ones_name_the_line() {
        let p = Path::new("calib/0000.txt");
        let tracking = "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nR_rect 1 0 0 0 1 0 0 0 1\nTr_velo_cam 0 -1 0 0 0 0 -1 0 1 0 0 0\nTr_imu_velo 1 0 0 0 0 1 0 0 0 0 1 0\n";
        let object = "R0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\nTr_imu_to_velo: 1 0 0 0 0 1 0 0 0 0 1 0\n";
        assert_eq!(
            Calib::parse(tracking, p).unwrap(),
            Calib::parse(object, p).unwrap()
        );
        let e = Calib::parse("R_rect 1 0 0 0 1 0 0 0\n", p).unwrap_err();
        assert!(
            e.to_string().contains("line 1") && e.to_string().contains("9"),
            "{e}"
        );
        let e = Calib::parse("R_rect 1 0 0 0 1 0 0 0 1\n", p).unwrap_err();
        assert!(e.to_string().contains("Tr_velo_cam"), "{e}");
        let e = Calib::parse("R_rect 1 0 0 0 1 0 0 0 x\n", p).unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
    }

    #[test]
    fn label_lines_parse_and_bad_ones_say_why() {
        let l = Label::parse("3 7 Van 0 1 -1.5 10 20 30 40 2.0 1.9 5.0 1.0 1.5 20.0 0.5").unwrap();
        assert_eq!((l.frame, l.track_id, l.class.as_str()), (3, 7, "Van"));
        assert_eq!(l.hwl, [2.0, 1.9, 5.0]);
        assert!(Label::parse("3 7 Van 0 1").unwrap_err().contains("columns"));
        assert!(
            Label::parse("x 7 Van 0 1 -1.5 10 20 30 40 2.0 1.9 5.0 1.0 1.5 20.0 0.5")
                .unwrap_err()
                .contains("frame")
        );
    }

    #[test]
    fn oxts_poses_start_at_the_mercator_origin_and_follow_the_heading() {
        // Two rows 10 m apart eastwards at 49 degrees north, heading east, level.
        let lat = 49.0f64;
        let scale = (lat.to_radians()).cos();
        let dlon = 10.0 / (scale * std::f64::consts::PI * 6_378_137.0 / 180.0);
        let text = format!("{lat} 8.4 100 0 0 0\n{lat} {} 100 0 0 0.5\n", 8.4 + dlon);
        let p = oxts_poses(&text, Path::new("oxts/0000.txt")).unwrap();
        assert_eq!(p.len(), 2);
        assert!((p[1].t[0] - p[0].t[0] - 10.0).abs() < 1e-6);
        assert!((p[1].t[1] - p[0].t[1]).abs() < 1e-6);
        assert!((p[1].r[1][0] - 0.5f64.sin()).abs() < 1e-12);
        assert!(oxts_poses("1 2 3\n", Path::new("o")).is_err());
    }
}
