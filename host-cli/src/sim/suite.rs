//! Suites of tracklet specs, the simulation of one tracklet, and the difficulty split.

use super::lidar::LidarConfig;
use super::raycast::cast_scan;
use super::scene::Scene;
use super::spec::{
    EgoMode, TargetSource, TrackletSpec, DIFFICULTY_FRAMES, SIM_METADATA, TARGET_ID,
    TRUE_SURFACE_POINTS,
};
use super::target::source_seed;
use super::trajectory::Maneuver;
use crate::log::{Scan, TrackBox, Tracklet};
use sdftrack_core::rng::SplitMix64;
use std::collections::BTreeMap;

/// Which suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SuiteKind {
    /// 60 tracklets of 100-150 frames, target distances 5-50 m spread evenly.
    Standard,
    /// 3 tracklets of 20 frames (8, 20 and 35 m): a smoke test.
    Mini,
}

impl SuiteKind {
    /// A short name (`standard`, `mini`).
    pub fn name(self) -> &'static str {
        match self {
            SuiteKind::Standard => "standard",
            SuiteKind::Mini => "mini",
        }
    }
}

/// Difficulty class of a tracklet (LiDAR_SOT rule, see [`split_by_points`]); serialised as
/// its [`name`](Self::name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Difficulty {
    /// Top third by mean target points.
    Easy,
    /// Middle third.
    Medium,
    /// Lowest third.
    Hard,
}

impl Difficulty {
    /// `easy`, `medium` or `hard`.
    pub fn name(self) -> &'static str {
        match self {
            Difficulty::Easy => "easy",
            Difficulty::Medium => "medium",
            Difficulty::Hard => "hard",
        }
    }
}

/// A simulated tracklet and what the suite needs to know about it.
#[derive(Debug, Clone, PartialEq)]
pub struct SimTracklet {
    /// Its spec.
    pub spec: TrackletSpec,
    /// The log content.
    pub tracklet: Tracklet,
    /// Target points per scan.
    pub target_points: Vec<usize>,
    /// Sensor-to-target-centre distance per scan (m).
    pub distances: Vec<f32>,
    /// Set by [`assign_difficulty`].
    pub difficulty: Option<Difficulty>,
}

impl SimTracklet {
    /// Mean target points over the first [`DIFFICULTY_FRAMES`] scans (the difficulty input).
    pub fn mean_points_first10(&self) -> f32 {
        mean_first(&self.target_points, DIFFICULTY_FRAMES)
    }

    /// Mean target points over all scans.
    pub fn mean_points(&self) -> f32 {
        mean_first(&self.target_points, usize::MAX)
    }

    /// Mean sensor-to-target distance (m).
    pub fn mean_distance(&self) -> f32 {
        if self.distances.is_empty() {
            return 0.0;
        }
        self.distances.iter().sum::<f32>() / self.distances.len() as f32
    }

    /// Sets its difficulty to `d`, also as `difficulty` in the log's simulator metadata, and
    /// returns that metadata.
    pub fn set_difficulty(&mut self, d: Difficulty) -> &mut BTreeMap<String, String> {
        self.difficulty = Some(d);
        let meta = self
            .tracklet
            .metadata
            .entry(SIM_METADATA.to_string())
            .or_default();
        meta.insert("difficulty".to_string(), d.name().to_string());
        meta
    }
}

fn mean_first(v: &[usize], n: usize) -> f32 {
    let k = v.len().min(n);
    if k == 0 {
        return 0.0;
    }
    v.iter().take(k).sum::<usize>() as f32 / k as f32
}

/// Manoeuvres drawn when the sensor is static (lane changes and weaving need speed).
const STATIC_MANEUVERS: [Maneuver; 5] = [
    Maneuver::Cruise,
    Maneuver::Accelerate,
    Maneuver::Brake,
    Maneuver::Turn,
    Maneuver::StopAndGo,
];

/// The specs of a suite (deterministic in `seed`), with the default LiDAR.
pub fn suite(kind: SuiteKind, seed: u64) -> Vec<TrackletSpec> {
    let mut rng = SplitMix64::new(seed ^ 0x5017_E000_0000_0001);
    let base_shape = rng.below(1 << 20);
    match kind {
        SuiteKind::Standard => {
            let n = 60usize;
            // Distances stratified over 5-50 m, assigned in a shuffled order.
            let mut dist: Vec<f32> = (0..n)
                .map(|i| 5.0 + 45.0 * (i as f32 + rng.next_f32()) / n as f32)
                .collect();
            for i in (1..n).rev() {
                let j = rng.below(i as u32 + 1) as usize;
                dist.swap(i, j);
            }
            (0..n)
                .map(|i| {
                    let u = rng.next_f32();
                    let ego = if u < 0.4 {
                        EgoMode::Static
                    } else if u < 0.8 {
                        EgoMode::Follow
                    } else {
                        EgoMode::Lead
                    };
                    TrackletSpec {
                        index: i,
                        seed: rng.next_u64(),
                        frames: 100 + rng.below(51) as usize,
                        target_shape: base_shape + i as u32,
                        target_source: TargetSource::Family,
                        distance: dist[i],
                        ego,
                        maneuver: if ego == EgoMode::Static {
                            // In front of a parked sensor: slow manoeuvres only.
                            STATIC_MANEUVERS[rng.below(STATIC_MANEUVERS.len() as u32) as usize]
                        } else {
                            Maneuver::ALL[rng.below(Maneuver::ALL.len() as u32) as usize]
                        },
                        clutter: rng.uniform(0.3, 1.0),
                        lidar: LidarConfig::default(),
                    }
                })
                .collect()
        }
        SuiteKind::Mini => {
            let setups = [
                (8.0, EgoMode::Follow, Maneuver::Cruise),
                (20.0, EgoMode::Static, Maneuver::Turn),
                (35.0, EgoMode::Lead, Maneuver::LaneChange),
            ];
            setups
                .iter()
                .enumerate()
                .map(|(i, &(distance, ego, maneuver))| TrackletSpec {
                    index: i,
                    seed: rng.next_u64(),
                    frames: 20,
                    target_shape: base_shape + i as u32,
                    target_source: TargetSource::Family,
                    distance,
                    ego,
                    maneuver,
                    clutter: 0.7,
                    lidar: LidarConfig::default(),
                })
                .collect()
        }
    }
}

/// Simulates `spec` into a log tracklet (see [`simulate_full`] for the statistics too).
pub fn simulate(spec: &TrackletSpec) -> Tracklet {
    simulate_full(spec).tracklet
}

/// Simulates `spec`: every scan, the boxes, the true surface and the metadata.
pub fn simulate_full(spec: &TrackletSpec) -> SimTracklet {
    simulate_frames(spec, spec.frames)
}

/// Simulates the first `frames` scans of `spec` (the same scans [`simulate_full`] produces:
/// the scene depends on the spec only, and each scan draws its noise from its own stream).
pub fn simulate_frames(spec: &TrackletSpec, frames: usize) -> SimTracklet {
    let scene = Scene::build(spec);
    let frames = frames.min(spec.frames);
    let dt_ns = (1e9 / f64::from(spec.lidar.rate_hz)).round() as u64;
    let mut tracklet = Tracklet::default();
    let mut target_points = Vec::with_capacity(frames);
    let mut distances = Vec::with_capacity(frames);
    for k in 0..frames {
        let t = k as f32 / spec.lidar.rate_hz;
        let sensor = scene.sensor(t);
        let target = scene.target_box(t);
        let objects = scene.objects_at(t);
        let mut rng =
            SplitMix64::new(spec.seed ^ (k as u64 + 1).wrapping_mul(0xA076_1D64_78BD_642F));
        let ret = cast_scan(
            &objects,
            &scene.ground,
            sensor,
            &target,
            &spec.lidar,
            &mut rng,
        );
        let time_ns = k as u64 * dt_ns;
        tracklet.scans.push(Scan {
            time_ns,
            frame_id: "world".to_string(),
            points: ret.points,
        });
        let mut boxes = vec![TrackBox {
            track_id: TARGET_ID.to_string(),
            bbox: target,
        }];
        let o = sensor.origin;
        for (id, b) in scene.clutter_boxes(t) {
            let d = ((b.pose.x - o[0]).powi(2) + (b.pose.y - o[1]).powi(2)).sqrt();
            if d <= spec.lidar.max_range {
                boxes.push(TrackBox {
                    track_id: id,
                    bbox: b,
                });
            }
        }
        tracklet.boxes.push(boxes);
        target_points.push(ret.target_points);
        let c = target.pose;
        distances.push(((c.x - o[0]).powi(2) + (c.y - o[1]).powi(2) + (c.z - o[2]).powi(2)).sqrt());
    }
    let mut surf_rng = SplitMix64::new(spec.seed ^ 0x7E5F_ACE0_0000_0001);
    tracklet.true_surface = Some(
        scene
            .target
            .sample_surface(TRUE_SURFACE_POINTS, &mut surf_rng),
    );

    let mut sim = SimTracklet {
        spec: spec.clone(),
        tracklet,
        target_points,
        distances,
        difficulty: None,
    };
    let meta = metadata(&sim, &scene);
    sim.tracklet.metadata.insert(SIM_METADATA.to_string(), meta);
    sim
}

/// The simulator metadata of every tracklet, synthetic or composited into a real scan: its
/// spec, the target's stream, the LiDAR's settings and the target's distances and points.
pub(crate) fn tracklet_metadata(sim: &SimTracklet) -> BTreeMap<String, String> {
    let spec = &sim.spec;
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put("seed", spec.seed.to_string());
    put("index", spec.index.to_string());
    put("shape_index", spec.target_shape.to_string());
    put("shape_seed", source_seed(spec.target_source).to_string());
    put("shape_source", spec.target_source.name().to_string());
    put("frames", sim.target_points.len().to_string());
    put("ego", spec.ego.name().to_string());
    put("maneuver", spec.maneuver.name().to_string());
    put("h_res_deg", spec.lidar.h_res_deg.to_string());
    put("rate_hz", spec.lidar.rate_hz.to_string());
    put("range_noise", spec.lidar.range_noise.to_string());
    put("dropout", spec.lidar.dropout.to_string());
    put("distance_nominal", format!("{:.3}", spec.distance));
    put("distance_mean", format!("{:.3}", sim.mean_distance()));
    put(
        "mean_points_first10",
        format!("{:.2}", sim.mean_points_first10()),
    );
    put(
        "target_points",
        sim.target_points
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(","),
    );
    m
}

/// [`tracklet_metadata`] with the synthetic scene's own: the target's class and size, the
/// other objects, the beam pattern and the range limits.
fn metadata(sim: &SimTracklet, scene: &Scene) -> BTreeMap<String, String> {
    let spec = &sim.spec;
    let v = &scene.target;
    let mut m = tracklet_metadata(sim);
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    let (length, width, height) = v.size();
    put("class", v.kind_name().to_string());
    put("length", format!("{length:.4}"));
    put("width", format!("{width:.4}"));
    put("height", format!("{height:.4}"));
    put("clutter_objects", scene.clutter_count().to_string());
    put("occluders", scene.occluder_count().to_string());
    put("sensor", spec.lidar.pattern.name().to_string());
    put("max_range", spec.lidar.max_range.to_string());
    put("mount_height", spec.lidar.mount_height.to_string());
    let (lo, hi) = sim
        .distances
        .iter()
        .fold((f32::MAX, f32::MIN), |a, &d| (a.0.min(d), a.1.max(d)));
    put("distance_min", format!("{lo:.3}"));
    put("distance_max", format!("{hi:.3}"));
    m
}

/// The LiDAR_SOT split over a suite: sorted by [`SimTracklet::mean_points_first10`]
/// (ties by index), the lowest third is hard, the middle third medium, the top third easy.
/// Also writes `difficulty` into each tracklet's metadata.
pub fn assign_difficulty(tracklets: &mut [SimTracklet]) {
    let keys: Vec<f32> = tracklets.iter().map(|t| t.mean_points_first10()).collect();
    let classes = split_by_points(&keys);
    for (t, d) in tracklets.iter_mut().zip(classes) {
        t.set_difficulty(d);
    }
}

/// The difficulty of each entry of `mean_points` (mean target points over the first
/// [`DIFFICULTY_FRAMES`] frames) under the LiDAR_SOT rule: sorted ascending, ties by index,
/// the lowest third is hard, the middle third medium, the top third easy. The one definition
/// of the split: the simulator's (`f32` keys) and `sdftrack eval`'s (`f64`, any log) both call
/// it; widening to `f64` keeps the order.
pub fn split_by_points<K: Copy + Into<f64>>(mean_points: &[K]) -> Vec<Difficulty> {
    let n = mean_points.len();
    let key = |i: usize| -> f64 { mean_points[i].into() };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
    let mut out = vec![Difficulty::Medium; n];
    for (rank, &i) in order.iter().enumerate() {
        out[i] = if rank * 3 < n {
            Difficulty::Hard
        } else if rank * 3 < 2 * n {
            Difficulty::Medium
        } else {
            Difficulty::Easy
        };
    }
    out
}
