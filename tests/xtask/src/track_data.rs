//! The tracker firmware's inputs, made on the host: a short simulated tracklet cropped
//! around the target and stored compactly, and the int8 model quantised from the f32 one.
//!
//! # Tracklet file (`tracklet.sdtk`, little endian)
//! ```text
//! offset  size    field
//!      0     4    magic "SDTK"
//!      4     2    version (1)
//!      6     2    frames F
//!      8    12    origin (f32 x, y, z): the first box's centre
//!     20    28    first box (f32 x, y, z, yaw, l, w, h)
//!     48    2 F   points per frame (u16)
//!   48+2F   6 n   points, frame after frame: i16 x, y, z at 1/512 m from the origin
//! ```
//! A point decodes as `origin + f32::from(q) * (1.0 / 512.0)` in f32 (the product is exact,
//! the sum rounds once), on the host and on the device alike
//! (`tests/firmware/src/tracklet.rs` is the device's reader of the same format).
//!
//! # Crop and decimation
//! Frame `i` keeps the points inside the first box's size enlarged [`CROP_SCALE`] times,
//! placed at frame `i`'s ground-truth pose: the tracker crops 1.5x around its own prediction,
//! so everything it could use is kept as long as it tracks within a few metres.
//!
//! The mini suite's tracklet 0 is 8 m from the sensor: about 12,700 points per frame fall in
//! that crop (4,700 in the tracker's own 1.5x crop above the ground), 1.5 MB for 20 frames
//! even at 6 bytes a point. So each scan is first decimated (every `k`-th point in scan order,
//! as from a sparser LiDAR), with the smallest `k` that keeps every frame's crop within
//! [`MAX_FRAME_POINTS`]; the tracker then still crops and subsamples to its 256 points
//! itself. Host and device track exactly the same stored points.

use anyhow::{bail, ensure, Context, Result};
use sdftrack::core::geometry::{BoundingBox, Pose};
use sdftrack::core::model::{DefaultMlp, DefaultQMlp};
use sdftrack::log::{Scan, TrackBox, Tracklet};
use sdftrack::quantize::quantize_standard;
use sdftrack::sim::{simulate_frames, suite, SuiteKind, TARGET_ID};

/// Frames of the tracklet.
pub const FRAMES: usize = 20;
/// Enlargement of the first box's size for the host-side crop.
pub const CROP_SCALE: f32 = 3.0;
/// Fixed-point step of the stored coordinates (m): 1/512, so i16 reaches +-64 m.
pub const STEP: f32 = 1.0 / 512.0;
/// Largest number of points in one frame; the firmware's frame buffer holds this many
/// (`tests/firmware/src/tracklet.rs`, `MAX_FRAME_POINTS`).
pub const MAX_FRAME_POINTS: usize = 1536;

const MAGIC: &[u8; 4] = b"SDTK";
const VERSION: u16 = 1;
const HEADER_LEN: usize = 48;

/// A decoded tracklet file.
#[derive(Debug, Clone)]
pub struct CroppedTracklet {
    /// Frame 0's box (it starts the tracker).
    pub first_box: BoundingBox,
    /// The points of each frame, decoded as the device decodes them.
    pub frames: Vec<Vec<[f32; 3]>>,
}

impl CroppedTracklet {
    /// As a log tracklet (first box under the id "target"), for the host's tracking loop.
    pub fn to_tracklet(&self) -> Tracklet {
        let mut t = Tracklet::default();
        for (i, points) in self.frames.iter().enumerate() {
            t.scans.push(Scan {
                time_ns: i as u64 * 100_000_000,
                frame_id: "sensor".into(),
                points: points.clone(),
            });
            t.boxes.push(if i == 0 {
                vec![TrackBox {
                    track_id: TARGET_ID.into(),
                    bbox: self.first_box,
                }]
            } else {
                Vec::new()
            });
        }
        t
    }

    /// Points in all frames.
    pub fn total_points(&self) -> usize {
        self.frames.iter().map(Vec::len).sum()
    }
}

/// The encoded tracklet file and how it was made.
#[derive(Debug, Clone)]
pub struct EncodedTracklet {
    /// The file's bytes.
    pub bytes: Vec<u8>,
    /// Every `decimation`-th point of each scan was considered.
    pub decimation: usize,
    /// Points of the raw scans in the crop, before decimation (all frames).
    pub cropped_points: usize,
}

/// Simulates mini-suite tracklet 0 (seed 1), decimates, crops and encodes its first
/// [`FRAMES`] frames.
pub fn encode_tracklet() -> Result<EncodedTracklet> {
    let specs = suite(SuiteKind::Mini, 1);
    let spec = specs.first().context("the mini suite is empty")?;
    let sim = simulate_frames(spec, FRAMES).tracklet;
    ensure!(
        sim.scans.len() == FRAMES,
        "the simulator gave {} scans, {FRAMES} wanted",
        sim.scans.len()
    );
    let target = |i: usize| -> Result<BoundingBox> {
        sim.boxes
            .get(i)
            .and_then(|bs| bs.iter().find(|b| b.track_id == TARGET_ID))
            .map(|b| b.bbox)
            .with_context(|| format!("scan {i} has no box of track {TARGET_ID:?}"))
    };
    let first = target(0)?;
    let origin = [first.pose.x, first.pose.y, first.pose.z];
    let half = [first.l, first.w, first.h].map(|s| 0.5 * s * CROP_SCALE);
    // Which points of each scan are in the crop (scan order).
    let mut cropped: Vec<Vec<(usize, [f32; 3])>> = Vec::with_capacity(FRAMES);
    for (i, scan) in sim.scans.iter().enumerate() {
        let pose: Pose = target(i)?.pose;
        let (s, c) = pose.yaw.sin_cos();
        let inside = |p: &[f32; 3]| {
            let (dx, dy, dz) = (p[0] - pose.x, p[1] - pose.y, p[2] - pose.z);
            let o = [c * dx + s * dy, -s * dx + c * dy, dz];
            o.iter().zip(half.iter()).all(|(v, h)| v.abs() <= *h)
        };
        cropped.push(
            scan.points
                .iter()
                .copied()
                .enumerate()
                .filter(|(_, p)| inside(p))
                .collect(),
        );
    }
    let cropped_points = cropped.iter().map(Vec::len).sum();
    let kept = |k: usize| -> Vec<Vec<[f32; 3]>> {
        cropped
            .iter()
            .map(|f| {
                f.iter()
                    .filter(|(j, _)| j % k == 0)
                    .map(|&(_, p)| p)
                    .collect()
            })
            .collect()
    };
    let decimation = (1..=64)
        .find(|&k| kept(k).iter().all(|f| f.len() <= MAX_FRAME_POINTS))
        .context("no decimation up to 64 brings every frame within the firmware's buffer")?;
    let mut counts = Vec::with_capacity(FRAMES);
    let mut body = Vec::new();
    for (i, frame) in kept(decimation).iter().enumerate() {
        let mut n = 0usize;
        for p in frame {
            for (v, o) in p.iter().zip(origin.iter()) {
                let q = ((v - o) / STEP).round();
                ensure!(
                    q.abs() <= f32::from(i16::MAX),
                    "frame {i}: point {p:?} is more than 64 m from the first box"
                );
                body.extend_from_slice(&(q as i16).to_le_bytes());
            }
            n += 1;
        }
        ensure!(
            n <= MAX_FRAME_POINTS,
            "frame {i} keeps {n} points, above the firmware's {MAX_FRAME_POINTS}"
        );
        counts.push(n as u16);
    }
    let mut out = Vec::with_capacity(HEADER_LEN + 2 * FRAMES + body.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(FRAMES as u16).to_le_bytes());
    let b = first;
    for v in origin
        .iter()
        .chain([b.pose.x, b.pose.y, b.pose.z, b.pose.yaw, b.l, b.w, b.h].iter())
    {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for n in counts {
        out.extend_from_slice(&n.to_le_bytes());
    }
    out.extend_from_slice(&body);
    Ok(EncodedTracklet {
        bytes: out,
        decimation,
        cropped_points,
    })
}

fn f32_at(bytes: &[u8], at: usize) -> f32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&bytes[at..at + 4]);
    f32::from_le_bytes(b)
}

fn u16_at(bytes: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([bytes[at], bytes[at + 1]])
}

/// Reads a tracklet file back (the host's copy of the device's reader).
pub fn decode_tracklet(bytes: &[u8]) -> Result<CroppedTracklet> {
    if bytes.len() < HEADER_LEN || &bytes[..4] != MAGIC {
        bail!("not a tracklet file (no SDTK header)");
    }
    ensure!(
        u16_at(bytes, 4) == VERSION,
        "tracklet file version {}",
        u16_at(bytes, 4)
    );
    let frames = usize::from(u16_at(bytes, 6));
    let origin = [0, 1, 2].map(|k| f32_at(bytes, 8 + 4 * k));
    let b = [0, 1, 2, 3, 4, 5, 6].map(|k| f32_at(bytes, 20 + 4 * k));
    let first_box = BoundingBox::new(Pose::new(b[0], b[1], b[2], b[3]), b[4], b[5], b[6]);
    let counts_end = HEADER_LEN + 2 * frames;
    ensure!(bytes.len() >= counts_end, "tracklet file truncated");
    let counts: Vec<usize> = (0..frames)
        .map(|i| usize::from(u16_at(bytes, HEADER_LEN + 2 * i)))
        .collect();
    let total: usize = counts.iter().sum();
    ensure!(
        bytes.len() == counts_end + 6 * total,
        "tracklet file is {} bytes, its counts need {}",
        bytes.len(),
        counts_end + 6 * total
    );
    let mut at = counts_end;
    let mut out = Vec::with_capacity(frames);
    for n in counts {
        let mut pts = Vec::with_capacity(n);
        for _ in 0..n {
            let p = [0, 1, 2].map(|k| {
                let q = u16_at(bytes, at + 2 * k) as i16;
                origin[k] + f32::from(q) * STEP
            });
            at += 6;
            pts.push(p);
        }
        out.push(pts);
    }
    Ok(CroppedTracklet {
        first_box,
        frames: out,
    })
}

/// The int8 model of `mlp`, quantised as the host's `quantize` command does by default.
pub fn quantize_model(mlp: &DefaultMlp) -> Result<Box<DefaultQMlp>> {
    let q = quantize_standard(mlp).map_err(|e| anyhow::anyhow!("quantising the f32 model: {e}"))?;
    Ok(q)
}

/// The int8 model's blob.
pub fn int8_blob(q: &DefaultQMlp) -> Result<Vec<u8>> {
    let mut out = vec![0u8; DefaultQMlp::BLOB_LEN];
    let n = q
        .encode_blob(&mut out)
        .map_err(|e| anyhow::anyhow!("encoding the int8 model: {e}"))?;
    out.truncate(n);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracklet_file_round_trips() {
        let enc = encode_tracklet().unwrap();
        let bytes = enc.bytes;
        let t = decode_tracklet(&bytes).unwrap();
        assert_eq!(t.frames.len(), FRAMES);
        assert!(enc.decimation >= 1 && t.total_points() <= enc.cropped_points);
        assert!(t.frames.iter().all(|f| f.len() <= MAX_FRAME_POINTS));
        println!(
            "decimation {}, points per frame: {:?}, file {} B",
            enc.decimation,
            t.frames.iter().map(Vec::len).collect::<Vec<_>>(),
            bytes.len()
        );
        // The target is in the crop in every frame.
        assert!(
            t.frames.iter().all(|f| f.len() > 20),
            "{:?}",
            t.frames.iter().map(Vec::len).collect::<Vec<_>>()
        );
        // Every decoded point is within the crop's reach of the first box (+-64 m).
        let o = t.first_box.pose;
        for p in t.frames.iter().flatten() {
            assert!((p[0] - o.x).abs() < 64.0 && (p[1] - o.y).abs() < 64.0);
        }
        assert!(decode_tracklet(&bytes[..bytes.len() - 1]).is_err());
        let mut bad = bytes.clone();
        bad[0] = b'X';
        assert!(decode_tracklet(&bad).is_err());
    }
}
