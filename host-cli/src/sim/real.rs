//! The real-world test bench: a simulated target composited into real recorded scans.
//!
//! - [`composite`] / [`BinnedScan::composite`]: the target's rays over the scan's beam
//!   pattern in the target's sector, occluded by nearer real returns; real returns behind or
//!   inside the target removed; the real objects stay as clutter.
//! - [`RealSpec`], [`simulate_real`]: one tracklet over a static real background, the target
//!   driving on the scan's own ground ([`GroundMap`]) clear of its obstacles.
//! - [`real_suite_specs`], [`run_simulate_real`]: a suite of them and its files.

use super::background::{
    elevation_of, estimate_elevations, estimate_h_res_deg, nearest_beam, Background,
    BackgroundError, GroundMap,
};
use super::lidar::{BeamPattern, LidarConfig};
use super::objects::{footprint, Placed, Shape};
use super::output::{remove_suite, tracklet_file_name, SuiteEntry, SuiteIndex};
use super::raycast::{target_sector, ScanReturns};
use super::spec::TargetSource;
use super::spec::{
    EgoMode, TrackletSpec, DIFFICULTY_FRAMES, SIM_METADATA, TARGET_ID, TRUE_SURFACE_POINTS,
};
use super::suite::{split_by_points, tracklet_metadata, SimTracklet};
use super::target::TargetVehicle;
use super::trajectory::{Maneuver, Path};
use crate::log::{write_tracklet_file_with, Compression, LogError, Scan, TrackBox, Tracklet};
use rayon::prelude::*;
use sdftrack_core::geometry::{wrap_angle, BoundingBox, Pose};
use sdftrack_core::rng::SplitMix64;
use std::collections::BTreeMap;
use std::f32::consts::{PI, TAU};
use std::fmt;
use std::path::{Path as FsPath, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// Target-centre distances (m) a placement must keep to the sensor in every frame.
pub const RANGE_LIMITS: (f32, f32) = (5.0, 45.0);
/// Clearance (m) the target's box keeps to every obstacle cell.
pub const OBSTACLE_MARGIN: f32 = 0.5;
/// Target points frame 0 must have.
pub const MIN_START_POINTS: usize = 20;
/// The most the ground may differ (m) between the four wheel contacts of a placement.
pub const WHEEL_SPREAD: f32 = 0.12;
/// Placements tried before giving up.
pub const PLACEMENT_TRIES: usize = 3000;

/// A real scan binned like a range image: each point's beam, azimuth bin and range.
#[derive(Debug, Clone)]
pub struct BinnedScan {
    points: Vec<[f32; 3]>,
    origin: [f32; 3],
    /// Beam elevations (rad, top to bottom).
    elevations: Vec<(f32, f32)>,
    /// Azimuth step (rad) and the number of bins around.
    res: f32,
    n_az: i64,
    /// Per point: beam (or `u16::MAX` when it is between beams), azimuth bin, range.
    beam: Vec<u16>,
    bin: Vec<u32>,
    range: Vec<f32>,
}

impl BinnedScan {
    /// Bins `points` (seen from `origin`) by the beams `elevations_rad` and the azimuth step
    /// `h_res_deg`.
    pub fn new(
        points: &[[f32; 3]],
        origin: [f32; 3],
        elevations_rad: &[f32],
        h_res_deg: f32,
    ) -> BinnedScan {
        let res = h_res_deg.to_radians();
        let n_az = (TAU / res).round() as i64;
        let mut beam = Vec::with_capacity(points.len());
        let mut bin = Vec::with_capacity(points.len());
        let mut range = Vec::with_capacity(points.len());
        for p in points {
            let d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
            range.push((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
            bin.push(az_bin(d[1].atan2(d[0]), res, n_az));
            beam.push(
                nearest_beam(elevations_rad, elevation_of(*p, origin))
                    .map_or(u16::MAX, |b| b as u16),
            );
        }
        BinnedScan {
            points: points.to_vec(),
            origin,
            elevations: elevations_rad.iter().map(|e| (e.cos(), e.sin())).collect(),
            res,
            n_az,
            beam,
            bin,
            range,
        }
    }

    /// Number of real points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no real points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The (beam, azimuth bin) of real point `i` (beam `None` when between beams).
    pub fn ray_of(&self, i: usize) -> (Option<usize>, u32) {
        let b = self.beam[i];
        ((b != u16::MAX).then_some(b as usize), self.bin[i])
    }

    /// The (beam, azimuth bin) of a point, as [`BinnedScan::ray_of`] bins the real points.
    pub fn ray_of_point(&self, p: [f32; 3], elevations_rad: &[f32]) -> (Option<usize>, u32) {
        let d = [p[0] - self.origin[0], p[1] - self.origin[1]];
        (
            nearest_beam(elevations_rad, elevation_of(p, self.origin)),
            az_bin(d[1].atan2(d[0]), self.res, self.n_az),
        )
    }

    /// Composites `target` into the scan (see [`composite`]).
    pub fn composite(
        &self,
        target: &Placed,
        lidar: &LidarConfig,
        rng: &mut SplitMix64,
    ) -> ScanReturns {
        let o = self.origin;
        let res = self.res;
        let nb = self.elevations.len();
        let h = target.shape.half_extents();
        let bbox = BoundingBox::new(target.pose, 2.0 * h[0], 2.0 * h[1], 2.0 * h[2]);
        // The sector of azimuth steps k0..=k1 (as `cast_scan` casts it, sensor yaw 0).
        let (k0, k1) = match target_sector(o, &bbox) {
            Some((lo, hi)) => {
                let lo_rel = wrap_angle(lo);
                (
                    (lo_rel / res).ceil() as i64,
                    ((lo_rel + hi - lo) / res).floor() as i64,
                )
            }
            None => (0, self.n_az - 1),
        };
        let width = (k1 - k0 + 1).clamp(0, self.n_az) as usize;
        let slot = |bin: u32| -> Option<usize> {
            let s = (i64::from(bin) - k0).rem_euclid(self.n_az) as usize;
            (s < width).then_some(s)
        };
        // Real points in the sector; those inside the target's box are gone (the target
        // stands there now) and block nothing.
        let mut removed = vec![false; self.points.len()];
        let mut blocker = vec![f32::INFINITY; width * nb];
        let mut in_sector: Vec<usize> = Vec::new();
        for i in 0..self.points.len() {
            let Some(s) = slot(self.bin[i]) else { continue };
            in_sector.push(i);
            let q = target.to_local(self.points[i]);
            if (0..3).all(|k| q[k].abs() <= target.half[k]) {
                removed[i] = true;
                continue;
            }
            if self.beam[i] != u16::MAX {
                let c = &mut blocker[s * nb + self.beam[i] as usize];
                *c = c.min(self.range[i]);
            }
        }
        // The target's rays: a ray whose real return is nearer is blocked.
        let mut out = ScanReturns::default();
        let mut target_range = vec![f32::INFINITY; width * nb];
        let mut target_pts: Vec<[f32; 3]> = Vec::new();
        for (s, k) in (k0..k0 + width as i64).enumerate() {
            let (sa, ca) = (k as f32 * res).sin_cos();
            for (b, &(ce, se)) in self.elevations.iter().enumerate() {
                let d = [ce * ca, ce * sa, se];
                out.rays += 1;
                let Some((t0, t1)) = target.ray_interval(o, d, lidar.max_range) else {
                    continue;
                };
                let Some(t) = target.trace(o, d, t0, t1) else {
                    continue;
                };
                if blocker[s * nb + b] < t {
                    continue;
                }
                // The ray reaches the target: whatever the recording saw further along it
                // is hidden, even when this return drops out.
                target_range[s * nb + b] = t;
                if lidar.dropout > 0.0 && rng.next_f32() < lidar.dropout {
                    continue;
                }
                let r = if lidar.range_noise > 0.0 {
                    t + lidar.range_noise * rng.normal()
                } else {
                    t
                };
                if r < lidar.min_range || r > lidar.max_range {
                    continue;
                }
                target_pts.push([o[0] + r * d[0], o[1] + r * d[1], o[2] + r * d[2]]);
            }
        }
        // Real returns behind the target: in a bin the target holds, or whose own ray meets
        // the target before the point.
        for &i in &in_sector {
            if removed[i] {
                continue;
            }
            let r = self.range[i];
            if self.beam[i] != u16::MAX {
                if let Some(s) = slot(self.bin[i]) {
                    if target_range[s * nb + self.beam[i] as usize] <= r {
                        removed[i] = true;
                        continue;
                    }
                }
            }
            let p = self.points[i];
            let d = [(p[0] - o[0]) / r, (p[1] - o[1]) / r, (p[2] - o[2]) / r];
            if let Some((t0, t1)) = target.ray_interval(o, d, r) {
                if target.trace(o, d, t0, t1).is_some_and(|t| t < r) {
                    removed[i] = true;
                }
            }
        }
        // The recording's own dropouts differ per frame too.
        for (i, p) in self.points.iter().enumerate() {
            if removed[i] || (lidar.dropout > 0.0 && rng.next_f32() < lidar.dropout) {
                continue;
            }
            out.points.push(*p);
        }
        out.target_points = target_pts.len();
        out.points.extend(target_pts);
        out
    }
}

fn az_bin(a: f32, res: f32, n_az: i64) -> u32 {
    ((a / res).round() as i64).rem_euclid(n_az) as u32
}

/// Composites `target` into the real scan `bg_points` (sensor at `origin`): the target's
/// rays over `elevations_rad` (rad) in its azimuth sector at `lidar.h_res_deg` steps, with
/// the range noise, dropouts and range limits of `lidar`. A target ray is blocked when the
/// real return of the same (beam, azimuth bin) is nearer; real returns inside the target's
/// box, in a bin the target's return holds, or whose own ray meets the target first are
/// removed; the others stay (with the same dropout rate, drawn per call). The returned
/// points are the kept real points in their order, then the `target_points` target returns.
/// Deterministic in `rng`.
pub fn composite(
    bg_points: &[[f32; 3]],
    origin: [f32; 3],
    target: &Placed,
    elevations_rad: &[f32],
    lidar: &LidarConfig,
    rng: &mut SplitMix64,
) -> ScanReturns {
    BinnedScan::new(bg_points, origin, elevations_rad, lidar.h_res_deg)
        .composite(target, lidar, rng)
}

/// Everything that determines one real-background tracklet.
#[derive(Debug, Clone)]
pub struct RealSpec {
    /// Position in its suite.
    pub index: usize,
    /// Seed of the placement, the motion and the noise.
    pub seed: u64,
    /// Number of scans.
    pub frames: usize,
    /// The real scan every frame is composited into (the sensor is static).
    pub background: Arc<Background>,
    /// Name of the beam pattern (`hdl64`, `os1-64`, `estimated`) for the metadata.
    pub sensor: String,
    /// Beam elevations (rad, top to bottom) the target's rays use and the scan is binned by.
    pub elevations: Vec<f32>,
    /// The target (its box is 2 x its half extents; it rests on the box bottom).
    pub target: Arc<Shape>,
    /// Held-out index of the target shape, for the record.
    pub shape_index: u32,
    /// Where the target's shape comes from (the family's held-out stream or outside it).
    pub target_source: TargetSource,
    /// Object-frame surface samples of the target (the log's true shape).
    pub true_surface: Vec<[f32; 3]>,
    /// What the target does.
    pub maneuver: Maneuver,
    /// Nominal sensor-to-target distance at the start (m).
    pub distance: f32,
    /// The LiDAR: `h_res_deg`, noise, dropouts, range limits and rate (`pattern` is unused:
    /// `elevations` rules).
    pub lidar: LidarConfig,
}

/// Why a real-background tracklet or suite could not be made.
#[derive(Debug)]
pub enum RealError {
    /// A background file could not be loaded.
    Background(BackgroundError),
    /// A bad option or spec (what is wrong).
    Options(String),
    /// No placement of the target fits the background.
    Placement {
        /// The background's name.
        background: String,
        /// The tracklet index.
        index: usize,
        /// Why, with the numbers.
        message: String,
    },
    /// A file-system error on `path`.
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        message: String,
    },
    /// The log writer failed.
    Log(LogError),
}

impl fmt::Display for RealError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RealError::Background(e) => write!(f, "{e}"),
            RealError::Options(m) => write!(f, "invalid real-background option: {m}"),
            RealError::Placement {
                background,
                index,
                message,
            } => write!(f, "{background}: tracklet {index}: {message}"),
            RealError::Io { path, message } => write!(f, "{}: {message}", path.display()),
            RealError::Log(e) => write!(f, "writing a tracklet: {e}"),
        }
    }
}

impl std::error::Error for RealError {}

impl From<BackgroundError> for RealError {
    fn from(e: BackgroundError) -> Self {
        RealError::Background(e)
    }
}

/// Wheel contact points in the object frame, as fractions of the half length and width.
const WHEELS: [(f32, f32); 4] = [(0.7, 0.8), (0.7, -0.8), (-0.7, 0.8), (-0.7, -0.8)];

/// The box bottom under a target at (x, y, yaw): the mean ground at its four wheel contacts
/// (`None` where any is unobserved, or they differ by more than [`WHEEL_SPREAD`]: a level
/// vehicle cannot stand there, e.g. astride a curb).
pub fn ground_under(map: &GroundMap, x: f32, y: f32, yaw: f32, half: [f32; 3]) -> Option<f32> {
    let (s, c) = yaw.sin_cos();
    let mut zs = [0.0f32; 4];
    for (z, (fx, fy)) in zs.iter_mut().zip(WHEELS) {
        let (a, b) = (fx * half[0], fy * half[1]);
        *z = map.height_at(x + c * a - s * b, y + s * a + c * b)?;
    }
    let (lo, hi) = zs
        .iter()
        .fold((f32::MAX, f32::MIN), |m, &z| (m.0.min(z), m.1.max(z)));
    (hi - lo <= WHEEL_SPREAD).then(|| zs.iter().sum::<f32>() / 4.0)
}

/// The per-frame poses of a placement.
struct Placement {
    poses: Vec<Pose>,
    tries: usize,
}

fn frame_rng(seed: u64, k: usize) -> SplitMix64 {
    SplitMix64::new(seed ^ (k as u64 + 1).wrapping_mul(0xA076_1D64_78BD_642F))
}

/// Seeded retries: a start at about the nominal distance (widening as tries fail), a random
/// azimuth and heading, the
/// path of the manoeuvre (speed capped like a static sensor's synthetic scene, tighter as
/// tries fail); kept when
/// every frame's box (plus [`OBSTACLE_MARGIN`]) is clear of obstacles, on observed ground,
/// within [`RANGE_LIMITS`], and frame 0 shows [`MIN_START_POINTS`] target points.
fn place(spec: &RealSpec, map: &GroundMap, scan: &BinnedScan) -> Result<Placement, String> {
    let mut rng = SplitMix64::new(spec.seed ^ 0x8EA1_0000_0000_0001);
    let duration = spec.frames as f32 / spec.lidar.rate_hz;
    let d_nom = spec.distance.clamp(RANGE_LIMITS.0, RANGE_LIMITS.1);
    let vmax = (1.5 * d_nom / duration.max(0.1)).clamp(0.5, 8.0);
    let half = spec.target.half_extents();
    let o = spec.background.origin;
    let (mut obstacle, mut ground, mut range, mut hidden) = (0usize, 0usize, 0usize, 0usize);
    'tries: for attempt in 0..PLACEMENT_TRIES {
        // The start distance widens as tries fail: a third at +-10 % of the nominal, a third
        // at +-25 %, the last third from half of it (far ground is sparse in real scans).
        // The speed cap tightens likewise: real streets are short and lined with parked cars.
        let (lo, hi, slow) = match 3 * attempt / PLACEMENT_TRIES {
            0 => (0.9, 1.1, 1.0),
            1 => (0.75, 1.25, 0.6),
            _ => (0.5, 1.1, 0.35),
        };
        let dist = (d_nom * rng.uniform(lo, hi)).clamp(RANGE_LIMITS.0, RANGE_LIMITS.1);
        let az = rng.uniform(-PI, PI);
        let yaw0 = rng.uniform(-PI, PI);
        let start = (o[0] + dist * az.cos(), o[1] + dist * az.sin(), yaw0);
        let path = Path::generate(spec.maneuver, duration + 0.5, start, slow * vmax, &mut rng);
        let mut poses = Vec::with_capacity(spec.frames);
        for k in 0..spec.frames {
            let st = path.at_time(k as f32 / spec.lidar.rate_hz);
            let r = ((st.x - o[0]).powi(2) + (st.y - o[1]).powi(2)).sqrt();
            if !(RANGE_LIMITS.0..=RANGE_LIMITS.1).contains(&r) {
                range += 1;
                continue 'tries;
            }
            let pose = Pose::new(st.x, st.y, 0.0, st.yaw);
            let grown = footprint(pose, half[0] + OBSTACLE_MARGIN, half[1] + OBSTACLE_MARGIN);
            if map.quad_hits_obstacle(&grown) {
                obstacle += 1;
                continue 'tries;
            }
            let Some(bottom) = ground_under(map, st.x, st.y, st.yaw, half) else {
                ground += 1;
                continue 'tries;
            };
            poses.push(Pose::new(st.x, st.y, bottom + half[2], st.yaw));
        }
        let Some(&first) = poses.first() else {
            return Err("a tracklet needs at least one frame".into());
        };
        let target = Placed::new(0, spec.target.clone(), first);
        let ret = scan.composite(&target, &spec.lidar, &mut frame_rng(spec.seed, 0));
        if ret.target_points < MIN_START_POINTS {
            hidden += 1;
            continue;
        }
        return Ok(Placement {
            poses,
            tries: attempt + 1,
        });
    }
    Err(format!(
        "no placement of the target at about {d_nom:.1} m found in {PLACEMENT_TRIES} tries \
         (rejected: {obstacle} hit an obstacle, {ground} left the observed ground, {range} left \
         the {}-{} m range, {hidden} had fewer than {MIN_START_POINTS} target points at the start)",
        RANGE_LIMITS.0, RANGE_LIMITS.1
    ))
}

/// Horizontal extent (m) of the ground map around the sensor: the range limit plus the
/// largest vehicles and the pooling radius.
const MAP_EXTENT: f32 = 60.0;

/// Simulates `spec`: one composited scan per frame, the target's box (`TARGET_ID`), the true
/// surface and the metadata ([`SIM_METADATA`]). The returned [`SimTracklet`]'s spec is a
/// [`TrackletSpec`] with a static ego and no synthetic clutter.
pub fn simulate_real(spec: &RealSpec) -> Result<SimTracklet, RealError> {
    simulate_real_frames(spec, spec.frames)
}

/// The first `frames` scans of [`simulate_real`] (the same scans: the placement depends on
/// the spec only, and each frame draws its noise from its own stream).
pub fn simulate_real_frames(spec: &RealSpec, frames: usize) -> Result<SimTracklet, RealError> {
    spec.lidar.validate().map_err(RealError::Options)?;
    if spec.elevations.is_empty() {
        return Err(RealError::Options(
            "the beam pattern has no elevations".into(),
        ));
    }
    if spec.frames == 0 {
        return Err(RealError::Options(
            "a tracklet needs at least one frame".into(),
        ));
    }
    let bg = &spec.background;
    let map = GroundMap::build(&bg.points, MAP_EXTENT);
    let scan = BinnedScan::new(
        &bg.points,
        bg.origin,
        &spec.elevations,
        spec.lidar.h_res_deg,
    );
    let placement = place(spec, &map, &scan).map_err(|message| RealError::Placement {
        background: bg.name.clone(),
        index: spec.index,
        message,
    })?;
    let frames = frames.min(spec.frames);
    let dt_ns = (1e9 / f64::from(spec.lidar.rate_hz)).round() as u64;
    let h = spec.target.half_extents();
    let o = bg.origin;
    let mut tracklet = Tracklet::default();
    let mut target_points = Vec::with_capacity(frames);
    let mut distances = Vec::with_capacity(frames);
    for (k, &pose) in placement.poses.iter().take(frames).enumerate() {
        let target = Placed::new(0, spec.target.clone(), pose);
        let ret = scan.composite(&target, &spec.lidar, &mut frame_rng(spec.seed, k));
        tracklet.scans.push(Scan {
            time_ns: k as u64 * dt_ns,
            frame_id: bg.frame_id.clone(),
            points: ret.points,
        });
        tracklet.boxes.push(vec![TrackBox {
            track_id: TARGET_ID.to_string(),
            bbox: BoundingBox::new(pose, 2.0 * h[0], 2.0 * h[1], 2.0 * h[2]),
        }]);
        target_points.push(ret.target_points);
        distances.push(
            ((pose.x - o[0]).powi(2) + (pose.y - o[1]).powi(2) + (pose.z - o[2]).powi(2)).sqrt(),
        );
    }
    tracklet.true_surface = Some(spec.true_surface.clone());
    let mut sim = SimTracklet {
        spec: TrackletSpec {
            index: spec.index,
            seed: spec.seed,
            frames: spec.frames,
            target_shape: spec.shape_index,
            distance: spec.distance,
            ego: EgoMode::Static,
            maneuver: spec.maneuver,
            clutter: 0.0,
            lidar: spec.lidar,
            target_source: spec.target_source,
        },
        tracklet,
        target_points,
        distances,
        difficulty: None,
    };
    let meta = metadata(&sim, spec, &map, placement.tries);
    sim.tracklet.metadata.insert(SIM_METADATA.to_string(), meta);
    Ok(sim)
}

/// [`tracklet_metadata`] with the background's own and the placement's.
fn metadata(
    sim: &SimTracklet,
    spec: &RealSpec,
    map: &GroundMap,
    tries: usize,
) -> BTreeMap<String, String> {
    let h = spec.target.half_extents();
    let mut m = tracklet_metadata(sim);
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put("background", spec.background.name.clone());
    put(
        "background_points",
        spec.background.points.len().to_string(),
    );
    put("obstacle_cells", map.obstacle_cells().to_string());
    put("placement_tries", tries.to_string());
    put("sensor", spec.sensor.clone());
    put("beams", spec.elevations.len().to_string());
    match spec.target.as_ref() {
        Shape::Vehicle(v) => put("class", v.class.name().to_string()),
        Shape::Extruded(v) => put("class", v.body_type().to_string()),
        _ => {}
    }
    put("length", format!("{:.4}", 2.0 * h[0]));
    put("width", format!("{:.4}", 2.0 * h[1]));
    put("height", format!("{:.4}", 2.0 * h[2]));
    m
}

/// A background with the beam pattern it is composited with.
#[derive(Debug, Clone)]
pub struct RealBackground {
    /// The scan.
    pub background: Arc<Background>,
    /// `hdl64`, `os1-64` or `estimated`.
    pub sensor: String,
    /// Beam elevations (rad, top to bottom).
    pub elevations: Vec<f32>,
    /// Horizontal resolution (deg).
    pub h_res_deg: f32,
}

impl RealBackground {
    /// `background` with the named `pattern`'s elevations, or (`None`) the beams estimated
    /// from the scan ([`estimate_elevations`]). The azimuth step is 0.17 deg for the HDL-64E
    /// (KITTI's 10 Hz); for the others it is estimated from the scan (for the OS1-64 snapped
    /// to its 2048- or 1024-column modes).
    pub fn new(background: Background, pattern: Option<BeamPattern>) -> Result<Self, String> {
        let o = background.origin;
        let (sensor, elevations) = match pattern {
            Some(p) => (
                p.name().to_string(),
                p.elevations_deg().iter().map(|e| e.to_radians()).collect(),
            ),
            None => {
                let e = estimate_elevations(&background.points, o);
                if e.len() < 8 {
                    return Err(format!(
                        "{}: found only {} beams in the scan's elevations; name the sensor (--sensor hdl64 or os1-64)",
                        background.name,
                        e.len()
                    ));
                }
                ("estimated".to_string(), e)
            }
        };
        let measured = estimate_h_res_deg(&background.points, o, &elevations);
        let h_res_deg = match pattern {
            Some(BeamPattern::Hdl64) => 0.17,
            Some(BeamPattern::Os1_64) => match measured {
                Some(m) if m < 0.26 => 360.0 / 2048.0,
                _ => 360.0 / 1024.0,
            },
            _ => measured.unwrap_or(0.17).clamp(0.05, 1.0),
        };
        Ok(RealBackground {
            background: Arc::new(background),
            sensor,
            elevations,
            h_res_deg,
        })
    }
}

/// Manoeuvres for a static sensor (as the synthetic suite draws them).
const REAL_MANEUVERS: [Maneuver; 5] = [
    Maneuver::Cruise,
    Maneuver::Accelerate,
    Maneuver::Brake,
    Maneuver::Turn,
    Maneuver::StopAndGo,
];

/// `count` specs of `frames` scans dealt over `backgrounds` (shuffled, round robin), nominal
/// distances stratified over [`RANGE_LIMITS`], held-out family vehicles as targets,
/// deterministic in `seed`. `lidar` gives the noise, dropouts and rate; each background its
/// beams and azimuth step.
pub fn real_suite_specs(
    backgrounds: &[RealBackground],
    count: usize,
    frames: usize,
    seed: u64,
    lidar: &LidarConfig,
) -> Vec<RealSpec> {
    real_suite_specs_from(
        backgrounds,
        count,
        frames,
        seed,
        lidar,
        TargetSource::Family,
    )
}

/// [`real_suite_specs`] with targets from `source` (the same placements and motions: the
/// target only changes shape).
pub fn real_suite_specs_from(
    backgrounds: &[RealBackground],
    count: usize,
    frames: usize,
    seed: u64,
    lidar: &LidarConfig,
    source: TargetSource,
) -> Vec<RealSpec> {
    if backgrounds.is_empty() {
        return Vec::new();
    }
    let mut rng = SplitMix64::new(seed ^ 0x8EA1_5017_0000_0001);
    let base_shape = rng.below(1 << 20);
    let shuffle = |v: &mut Vec<usize>, rng: &mut SplitMix64| {
        for i in (1..v.len()).rev() {
            let j = rng.below(i as u32 + 1) as usize;
            v.swap(i, j);
        }
    };
    let mut dist: Vec<usize> = (0..count).collect();
    shuffle(&mut dist, &mut rng);
    let mut order: Vec<usize> = (0..backgrounds.len()).collect();
    shuffle(&mut order, &mut rng);
    let (lo, hi) = RANGE_LIMITS;
    (0..count)
        .map(|i| {
            let bg = &backgrounds[order[i % order.len()]];
            let shape_index = base_shape + i as u32;
            let v = TargetVehicle::generate(source, shape_index);
            let tseed = rng.next_u64();
            let mut surf_rng = SplitMix64::new(tseed ^ 0x7E5F_ACE0_0000_0001);
            let true_surface = v.sample_surface(TRUE_SURFACE_POINTS, &mut surf_rng);
            let distance = lo + (hi - lo) * (dist[i] as f32 + rng.next_f32()) / count.max(1) as f32;
            RealSpec {
                index: i,
                seed: tseed,
                frames,
                background: bg.background.clone(),
                sensor: bg.sensor.clone(),
                elevations: bg.elevations.clone(),
                target: Arc::new(v.shape()),
                shape_index,
                target_source: source,
                true_surface,
                maneuver: REAL_MANEUVERS[rng.below(REAL_MANEUVERS.len() as u32) as usize],
                distance,
                lidar: LidarConfig {
                    h_res_deg: bg.h_res_deg,
                    ..*lidar
                },
            }
        })
        .collect()
}

/// Simulates `specs` into `out_dir` (created if missing): one MCAP per tracklet
/// (`t000.mcap`, ...) and `suite.json` (suite `real`), like [`run_simulate`](super::run_simulate):
/// a first pass over the first 10 frames gives the difficulty split, the second writes each
/// file as it is done. `progress(done, total)` is called from worker threads. On error what
/// was written is removed.
pub fn run_simulate_real(
    out_dir: &FsPath,
    specs: &[RealSpec],
    seed: u64,
    compression: Compression,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<SuiteIndex, RealError> {
    let created_dir = !out_dir.exists();
    std::fs::create_dir_all(out_dir).map_err(|e| RealError::Io {
        path: out_dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let total = specs.len();
    let cleanup = |dir: &FsPath| remove_suite(dir, total, created_dir);
    let prefix: Result<Vec<f32>, RealError> = specs
        .par_iter()
        .map(|s| simulate_real_frames(s, DIFFICULTY_FRAMES).map(|t| t.mean_points_first10()))
        .collect();
    let prefix = match prefix {
        Ok(p) => p,
        Err(e) => {
            cleanup(out_dir);
            return Err(e);
        }
    };
    let difficulty = split_by_points(&prefix);
    let done = AtomicUsize::new(0);
    let written: Vec<Result<SuiteEntry, RealError>> = specs
        .par_iter()
        .zip(difficulty.par_iter())
        .map(|(spec, &d)| {
            let mut sim = simulate_real(spec)?;
            sim.set_difficulty(d);
            let file = tracklet_file_name(spec.index);
            let res = write_tracklet_file_with(out_dir.join(&file), &sim.tracklet, compression)
                .map_err(RealError::Log);
            progress(done.fetch_add(1, Ordering::SeqCst) + 1, total);
            res?;
            Ok(SuiteEntry::new(file, &sim))
        })
        .collect();
    let mut entries = Vec::with_capacity(total);
    for r in written {
        match r {
            Ok(e) => entries.push(e),
            Err(e) => {
                cleanup(out_dir);
                return Err(e);
            }
        }
    }
    let mut sensors: Vec<String> = specs.iter().map(|s| s.sensor.clone()).collect();
    sensors.sort();
    sensors.dedup();
    let index = SuiteIndex {
        suite: "real".to_string(),
        seed,
        sensor: sensors.join(","),
        h_res_deg: specs.first().map_or(0.0, |s| s.lidar.h_res_deg),
        tracklets: entries,
    };
    let json_path = out_dir.join("suite.json");
    let res = serde_json::to_string_pretty(&index)
        .map_err(|e| e.to_string())
        .and_then(|j| std::fs::write(&json_path, j).map_err(|e| e.to_string()));
    if let Err(message) = res {
        cleanup(out_dir);
        return Err(RealError::Io {
            path: json_path,
            message,
        });
    }
    Ok(index)
}
