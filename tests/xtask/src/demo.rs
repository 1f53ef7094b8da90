//! The page's demo tracklet: a box-shaped car (body and cabin) driving a gentle curve on a
//! ground plane, seen by a simulated spinning LiDAR (ray-cast, so occlusion and the range
//! fall-off of the point density are real), with its ground-truth box per scan.
//!
//! Written because the host library has no simulator yet (`sdftrack simulate --suite mini` is
//! being written elsewhere); seeded, so the file is the same on every run.

use sdftrack::log::{Scan, TrackBox, Tracklet};
use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_core::rng::SplitMix64;
use std::collections::BTreeMap;

/// Scans in the demo.
pub const FRAMES: usize = 40;
/// Scan period (ns): 10 Hz.
const PERIOD_NS: u64 = 100_000_000;
/// The car's box (l, w, h).
const SIZE: [f32; 3] = [4.2, 1.8, 1.5];
/// Sensor height above the ground (the sensor frame's origin; the ground is at z = -1.73).
const SENSOR_HEIGHT: f32 = 1.73;
/// LiDAR beams, evenly spaced in elevation.
const BEAMS: usize = 48;
const ELEV_MIN_DEG: f32 = -22.0;
const ELEV_MAX_DEG: f32 = 2.0;
/// Azimuth step (degrees).
const AZIMUTH_STEP_DEG: f32 = 0.25;
/// Only rays within this distance of the car (m) are kept: the tracklet is a crop around it.
const KEEP_RADIUS: f32 = 6.0;
/// Range noise (m, one sigma).
const RANGE_NOISE: f32 = 0.015;
const SEED: u64 = 0xD3_30_CA_12;

/// An axis-aligned box in the car's frame (min, max corners), part of the car's shape.
type Part = ([f32; 3], [f32; 3]);

/// The car's shape in its box frame: a body (with ground clearance) and a cabin.
fn parts() -> [Part; 2] {
    let [l, w, h] = SIZE;
    let bottom = -0.5 * h;
    [
        (
            [-0.5 * l, -0.5 * w, bottom + 0.25],
            [0.5 * l, 0.5 * w, bottom + 0.85],
        ),
        (
            [-0.5 * l + 0.9, -0.5 * w + 0.1, bottom + 0.85],
            [0.5 * l - 1.2, 0.5 * w - 0.1, 0.5 * h],
        ),
    ]
}

/// The car's ground-truth pose at frame `i`: 5 m/s on an arc that turns 0.6 rad in all.
fn pose_at(i: usize) -> Pose {
    let (mut x, mut y, mut yaw) = (9.0f32, -5.0f32, 0.35f32);
    for _ in 0..i {
        x += 0.5 * yaw.cos();
        y += 0.5 * yaw.sin();
        yaw += 0.6 / FRAMES as f32;
    }
    Pose::new(x, y, -SENSOR_HEIGHT + 0.5 * SIZE[2], yaw)
}

/// Distance along the ray `o + t d` (d in the box frame) to the first hit of the slab box.
fn ray_box(o: [f32; 3], d: [f32; 3], part: &Part) -> Option<f32> {
    let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-9 {
            if o[k] < part.0[k] || o[k] > part.1[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((part.0[k] - o[k]) / d[k], (part.1[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

/// One scan of the car at `pose` from the sensor at the origin.
fn scan(pose: &Pose, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
    let ground = -SENSOR_HEIGHT;
    let range = (pose.x * pose.x + pose.y * pose.y).sqrt();
    let centre_az = pose.y.atan2(pose.x);
    let half_span = (KEEP_RADIUS / range.max(KEEP_RADIUS)).asin();
    let steps = (2.0 * half_span.to_degrees() / AZIMUTH_STEP_DEG) as usize;
    let parts = parts();
    let mut out = Vec::new();
    for b in 0..BEAMS {
        let el = (ELEV_MIN_DEG + (ELEV_MAX_DEG - ELEV_MIN_DEG) * b as f32 / (BEAMS - 1) as f32)
            .to_radians();
        for s in 0..=steps {
            let az = centre_az - half_span + (s as f32 * AZIMUTH_STEP_DEG).to_radians();
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            // The ray in the car's frame.
            let o = pose.to_object([0.0, 0.0, 0.0]);
            let (sn, cs) = pose.yaw.sin_cos();
            let db = [cs * d[0] + sn * d[1], -sn * d[0] + cs * d[1], d[2]];
            let mut t = f32::INFINITY;
            for p in &parts {
                if let Some(h) = ray_box(o, db, p) {
                    t = t.min(h);
                }
            }
            if d[2] < 0.0 {
                t = t.min(ground / d[2]);
            }
            if !t.is_finite() {
                continue;
            }
            let t = t + RANGE_NOISE * rng.normal();
            let p = [t * d[0], t * d[1], t * d[2]];
            let (dx, dy) = (p[0] - pose.x, p[1] - pose.y);
            if dx * dx + dy * dy <= KEEP_RADIUS * KEEP_RADIUS {
                out.push(p);
            }
        }
    }
    out
}

/// The demo tracklet (track id "target").
pub fn tracklet() -> Tracklet {
    let mut rng = SplitMix64::new(SEED);
    let mut t = Tracklet::default();
    for i in 0..FRAMES {
        let pose = pose_at(i);
        t.scans.push(Scan {
            time_ns: 1_000_000_000 + i as u64 * PERIOD_NS,
            frame_id: "lidar".into(),
            points: scan(&pose, &mut rng),
        });
        t.boxes.push(vec![TrackBox {
            track_id: "target".into(),
            bbox: BoundingBox::new(pose, SIZE[0], SIZE[1], SIZE[2]),
        }]);
    }
    let mut meta = BTreeMap::new();
    meta.insert(
        "generator".into(),
        "cargo xtask web (synthetic box car)".into(),
    );
    meta.insert("seed".into(), format!("{SEED:#x}"));
    meta.insert("frames".into(), FRAMES.to_string());
    t.metadata.insert("demo".into(), meta);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn car_and_ground_are_seen_and_the_box_holds_the_car() {
        let t = tracklet();
        assert_eq!(t.scans.len(), FRAMES);
        for (s, b) in t.scans.iter().zip(&t.boxes) {
            let bx = b[0].bbox;
            let on_car = s
                .points
                .iter()
                .filter(|p| bx.contains(**p, 1.0) && p[2] > -SENSOR_HEIGHT + 0.1)
                .count();
            assert!(on_car > 100, "{on_car} points on the car");
            let ground = s
                .points
                .iter()
                .filter(|p| (p[2] + SENSOR_HEIGHT).abs() < 0.1)
                .count();
            assert!(ground > 100, "{ground} ground points");
        }
        // Seeded: the same file every time.
        assert_eq!(tracklet(), t);
    }
}
