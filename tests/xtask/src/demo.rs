//! The page's demo tracklet, from the host library's simulator (`sdftrack::sim`): the mini
//! suite's second setup (a held-out vehicle turning about 20 m from a parked sensor, with
//! clutter, the default 64-beam LiDAR), stretched to [`FRAMES`] scans so the page has something to play, each scan
//! cropped to [`KEEP_RADIUS`] around the target so the file stays small (the tracker's crop
//! is 1.5 times the box, far inside). Seeded: the same file on every run.

use sdftrack::log::Tracklet;
use sdftrack::sim::{simulate, suite, SuiteKind, TARGET_ID};

/// Seed of the suite the demo is taken from.
pub const SEED: u64 = 2026;
/// Which of the mini suite's setups.
pub const SETUP: usize = 1;
/// Scans in the demo.
pub const FRAMES: usize = 40;

/// Points farther than this (m, horizontally) from the target's centre are dropped.
pub const KEEP_RADIUS: f32 = 5.0;

/// The demo tracklet (track id "target").
pub fn tracklet() -> Result<Tracklet, String> {
    let mut spec = suite(SuiteKind::Mini, SEED)
        .into_iter()
        .nth(SETUP)
        .ok_or("the mini suite has no such setup")?;
    spec.frames = FRAMES;
    spec.lidar.validate()?;
    let mut t = simulate(&spec);
    for (scan, boxes) in t.scans.iter_mut().zip(&t.boxes) {
        let Some(target) = boxes.iter().find(|b| b.track_id == TARGET_ID) else {
            continue;
        };
        let (cx, cy) = (target.bbox.pose.x, target.bbox.pose.y);
        scan.points.retain(|p| {
            let (dx, dy) = (p[0] - cx, p[1] - cy);
            dx * dx + dy * dy <= KEEP_RADIUS * KEEP_RADIUS
        });
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_has_every_scan_with_its_box_and_is_seeded() {
        let t = tracklet().unwrap();
        assert_eq!(t.scans.len(), FRAMES);
        assert_eq!(t.boxes.len(), FRAMES);
        for (s, b) in t.scans.iter().zip(&t.boxes) {
            let target = b.iter().find(|b| b.track_id == TARGET_ID).unwrap();
            let on_target = s
                .points
                .iter()
                .filter(|p| target.bbox.contains(**p, 1.0))
                .count();
            assert!(on_target > 50, "{on_target} points on the target");
        }
        assert_eq!(tracklet().unwrap(), t);
    }
}
