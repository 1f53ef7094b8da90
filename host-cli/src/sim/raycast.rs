//! One LiDAR scan: rays over the azimuth sector around the target, each sphere-traced against
//! the objects whose boxes it crosses and against the ground.
//!
//! Only the sector that covers the target's box grown 1.5x plus 1 m on each side (plus 2
//! degrees each side) is cast: that holds everything the tracker looks at (it crops the box
//! grown 1.5x at its predicted pose) and the clutter that can occlude it, at a fraction of a
//! full sweep's cost (and file size). When the sensor is so close that
//! the sector would exceed 180 degrees, the full 360-degree sweep is cast. The scan is taken
//! as instantaneous (no rolling-shutter motion during the sweep).

use super::ground::Ground;
use super::lidar::LidarConfig;
use super::objects::Placed;
use super::scene::SensorPose;
use sdftrack_core::geometry::{wrap_angle, BoundingBox};
use sdftrack_core::rng::SplitMix64;

/// The returns of one scan.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScanReturns {
    /// Points (world frame, m).
    pub points: Vec<[f32; 3]>,
    /// How many of them lie on the target (object id 0).
    pub target_points: usize,
    /// Rays cast.
    pub rays: usize,
}

/// Azimuth interval `[lo, hi]` (rad, relative to world +x) that covers the target box grown
/// 1.5x plus 1 m each side, with a 2 degree margin; `None` when that exceeds 180 degrees or
/// the sensor is inside it (then the whole sweep is cast).
pub fn target_sector(sensor: [f32; 3], target: &BoundingBox) -> Option<(f32, f32)> {
    let (hl, hw) = (0.75 * target.l + 1.0, 0.75 * target.w + 1.0);
    let corners = super::objects::footprint(target.pose, hl, hw);
    let centre = (target.pose.y - sensor[1]).atan2(target.pose.x - sensor[0]);
    let (mut lo, mut hi) = (0.0f32, 0.0f32);
    for c in corners {
        let a = wrap_angle((c[1] - sensor[1]).atan2(c[0] - sensor[0]) - centre);
        lo = lo.min(a);
        hi = hi.max(a);
    }
    let margin = 2f32.to_radians();
    if hi - lo + 2.0 * margin > std::f32::consts::PI {
        return None;
    }
    // A corner behind the sensor would wrap: the span test above excludes that case only
    // when the sensor is outside the grown box; check it explicitly.
    let grown = BoundingBox::new(target.pose, 2.0 * hl, 2.0 * hw, 1e6);
    if grown.contains(sensor, 1.0) {
        return None;
    }
    Some((centre + lo - margin, centre + hi + margin))
}

/// Casts one scan from `sensor` at `objects` over `ground`; `rng` draws the dropouts and the
/// range noise.
pub fn cast_scan(
    objects: &[Placed],
    ground: &Ground,
    sensor: SensorPose,
    target: &BoundingBox,
    lidar: &LidarConfig,
    rng: &mut SplitMix64,
) -> ScanReturns {
    let res = lidar.h_res_deg.to_radians();
    // Azimuth steps k: a = sensor.yaw + k * res (the pattern turns with the sensor).
    let (k0, k1) = match target_sector(sensor.origin, target) {
        Some((lo, hi)) => {
            let lo_rel = wrap_angle(lo - sensor.yaw);
            let span = hi - lo;
            let k0 = (lo_rel / res).ceil() as i64;
            let k1 = ((lo_rel + span) / res).floor() as i64;
            (k0, k1)
        }
        None => {
            let n = (std::f32::consts::TAU / res).floor() as i64;
            (0, n - 1)
        }
    };
    let o = sensor.origin;
    // Objects that can matter: within range and (roughly) inside the cast azimuths.
    let a_lo = sensor.yaw + k0 as f32 * res;
    let a_span = (k1 - k0) as f32 * res;
    let full = a_span >= std::f32::consts::PI;
    let candidates: Vec<&Placed> = objects
        .iter()
        .filter(|p| {
            let h = p.half;
            let reach = (h[0] * h[0] + h[1] * h[1]).sqrt();
            let (dx, dy) = (p.pose.x - o[0], p.pose.y - o[1]);
            let dist = (dx * dx + dy * dy).sqrt();
            if dist - reach > lidar.max_range {
                return false;
            }
            if full || dist <= reach {
                return true;
            }
            let half_angle = (reach / dist).min(1.0).asin();
            let rel = wrap_angle(dy.atan2(dx) - a_lo - 0.5 * a_span);
            rel.abs() <= 0.5 * a_span + half_angle
        })
        .collect();

    let elevations: Vec<(f32, f32)> = lidar
        .pattern
        .elevations_deg()
        .iter()
        .map(|e| {
            let r = e.to_radians();
            (r.cos(), r.sin())
        })
        .collect();
    let mut out = ScanReturns::default();
    for k in k0..=k1 {
        let a = sensor.yaw + k as f32 * res;
        let (sa, ca) = a.sin_cos();
        for &(ce, se) in &elevations {
            let d = [ce * ca, ce * sa, se];
            out.rays += 1;
            let mut best = lidar.max_range;
            let mut hit: Option<usize> = None;
            if let Some(t) = ground.intersect(o, d, best) {
                best = t;
                hit = Some(usize::MAX);
            }
            for p in &candidates {
                if let Some((t0, t1)) = p.ray_interval(o, d, best) {
                    if let Some(t) = p.trace(o, d, t0, t1) {
                        if t < best {
                            best = t;
                            hit = Some(p.id);
                        }
                    }
                }
            }
            let Some(id) = hit else { continue };
            if lidar.dropout > 0.0 && rng.next_f32() < lidar.dropout {
                continue;
            }
            let r = if lidar.range_noise > 0.0 {
                best + lidar.range_noise * rng.normal()
            } else {
                best
            };
            if r < lidar.min_range || r > lidar.max_range {
                continue;
            }
            out.points
                .push([o[0] + r * d[0], o[1] + r * d[1], o[2] + r * d[2]]);
            if id == 0 {
                out.target_points += 1;
            }
        }
    }
    out
}
