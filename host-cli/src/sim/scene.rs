//! A scene: ground, the target on its path, the ego sensor, and the clutter around them.
//!
//! The target's path doubles as the road: lanes are lateral offsets from it (3.5 m apart),
//! parked cars, poles, bushes and walls line it, and moving cars drive along it in other
//! lanes (some timed to pass between a static sensor and the target). Any clutter whose
//! footprint would ever overlap the target or the ego (with a margin) is left out, as are
//! parked objects that a moving car would hit. The ego vehicle itself is not drawn (its
//! sensor sits on its roof and sees over it). Vehicles stand level on the ground plane at
//! their centre (4-DoF poses: the up-to-2 % slope tilts nothing).

use super::ground::Ground;
use super::objects::{footprint, footprints_overlap, Placed, Shape};
use super::spec::{EgoMode, TrackletSpec};
use super::target::TargetVehicle;
use super::trajectory::Path;
use crate::family::Vehicle;
use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_core::rng::SplitMix64;
use std::f32::consts::PI;
use std::sync::Arc;

/// Lane width (m).
const LANE: f32 = 3.5;

/// How a clutter object moves.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    /// Fixed pose (z is the height of its centre above the ground plane).
    Fixed(Pose),
    /// Along the road: arc length `s0 + speed * t` at `lateral`, facing backwards if `reverse`.
    Road {
        s0: f32,
        speed: f32,
        lateral: f32,
        reverse: bool,
    },
    /// Between a moving ego and the target at fraction `frac` of their gap: starts one lane
    /// to `side` of `lateral`, moves in over 2 s from `t_in`, moves out again from `t_out`.
    CutIn {
        frac: f32,
        t_in: f32,
        t_out: f32,
        lateral: f32,
        side: f32,
    },
}

/// One clutter object.
#[derive(Debug, Clone)]
struct Clutter {
    shape: Arc<Shape>,
    motion: Motion,
    /// Track id when it is a vehicle.
    track_id: Option<String>,
    /// Placed on purpose to occlude the target after the first frames (exempt from the
    /// clear-sight rule, which it respects by its timing).
    occluder: bool,
}

/// Where the ego sensor is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Ego {
    /// Fixed at (x, y).
    Static { x: f32, y: f32 },
    /// On the road, `gap` metres (oscillating by `wobble`) behind (`sign = -1`) or ahead of
    /// the target along the path, at `lateral`.
    OnRoad {
        gap: f32,
        sign: f32,
        lateral: f32,
        wobble: f32,
        period: f32,
        phase: f32,
    },
}

/// A built scene, fixed for the whole tracklet.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The ground.
    pub ground: Ground,
    /// The target's shape (a held-out family vehicle or an outside one).
    pub target: TargetVehicle,
    target_shape: Arc<Shape>,
    path: Path,
    ego: Ego,
    clutter: Vec<Clutter>,
    mount_height: f32,
}

/// The sensor at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorPose {
    /// Sensor origin (world, m).
    pub origin: [f32; 3],
    /// Heading of the sensor's zero azimuth (rad).
    pub yaw: f32,
}

impl Scene {
    /// Builds the scene of `spec` (deterministic in `spec.seed`).
    pub fn build(spec: &TrackletSpec) -> Scene {
        let mut rng = SplitMix64::new(spec.seed ^ 0x5CE4_E000_0000_0001);
        let roughness = rng.uniform(0.01, 0.04);
        let ground = Ground::random(&mut rng, 0.02, roughness);
        // Drawn from its own stream: the scene's random numbers are the same for either source.
        let target = TargetVehicle::generate(spec.target_source, spec.target_shape);
        let target_shape = Arc::new(target.shape());
        let duration = spec.frames as f32 / spec.lidar.rate_hz;
        let yaw0 = rng.uniform(-PI, PI);
        // A static sensor keeps the target near its nominal distance: the target travels at
        // most about 1.5x that distance over the tracklet.
        let vmax = if spec.ego == EgoMode::Static {
            (1.5 * spec.distance / duration.max(0.1)).clamp(0.5, 8.0)
        } else {
            20.0
        };
        let path = Path::generate(
            spec.maneuver,
            duration + 0.5,
            (0.0, 0.0, yaw0),
            vmax,
            &mut rng,
        );

        let mut scene = Scene {
            ground,
            target,
            target_shape,
            path,
            ego: Ego::Static { x: 0.0, y: 0.0 },
            clutter: Vec::new(),
            mount_height: spec.lidar.mount_height,
        };
        scene.ego = scene.place_ego(spec, &mut rng);
        scene.add_clutter(spec, &mut rng);
        scene
    }

    fn place_ego(&self, spec: &TrackletSpec, rng: &mut SplitMix64) -> Ego {
        let d = spec.distance;
        match spec.ego {
            EgoMode::Static => {
                let side = if rng.next_f32() < 0.5 { 1.0 } else { -1.0 };
                let ahead = if rng.next_f32() < 0.6 { 1.0 } else { -1.0 };
                // Off the road: beyond the near lane, so cars can pass between it and the target.
                let mut lat = (d * rng.uniform(0.3, 1.0)).clamp(7.0_f32.min(d), d);
                for attempt in 0..8 {
                    let a = ahead * (d * d - lat * lat).max(0.0).sqrt();
                    let (x, y, _) = self.path.at_arc(a, side * lat);
                    let ego = Ego::Static { x, y };
                    if self.ego_clear_of_target(&ego, spec) {
                        return ego;
                    }
                    // Too close to the target's path somewhere: move further out.
                    lat += 3.0 * (attempt + 1) as f32;
                }
                let (x, y, _) = self.path.at_arc(0.0, side * (lat + 30.0));
                Ego::Static { x, y }
            }
            EgoMode::Follow | EgoMode::Lead => {
                let sign = if spec.ego == EgoMode::Follow {
                    -1.0
                } else {
                    1.0
                };
                // Close range only side by side: an adjacent lane.
                let lateral = if d < 9.0 || rng.next_f32() < 0.4 {
                    if rng.next_f32() < 0.5 {
                        LANE
                    } else {
                        -LANE
                    }
                } else {
                    0.0
                };
                let gap = (d * d - lateral * lateral).max(1.0).sqrt();
                Ego::OnRoad {
                    gap,
                    sign,
                    lateral,
                    wobble: rng.uniform(0.0, 0.2),
                    period: rng.uniform(6.0, 15.0),
                    phase: rng.uniform(0.0, 2.0 * PI),
                }
            }
        }
    }

    fn ego_clear_of_target(&self, ego: &Ego, spec: &TrackletSpec) -> bool {
        (0..spec.frames).all(|k| {
            let t = k as f32 / spec.lidar.rate_hz;
            let s = self.ego_pose(ego, t);
            let tb = self.target_box(t);
            let fp = footprint(tb.pose, 0.5 * tb.l + 1.5, 0.5 * tb.w + 1.5);
            let me = footprint(Pose::new(s.origin[0], s.origin[1], 0.0, 0.0), 0.3, 0.3);
            !footprints_overlap(&fp, &me)
        })
    }

    fn add_clutter(&mut self, spec: &TrackletSpec, rng: &mut SplitMix64) {
        let density = spec.clutter.clamp(0.0, 1.0);
        let len = self.path.length();
        let mut candidates: Vec<Clutter> = Vec::new();
        let train_index = |rng: &mut SplitMix64| rng.below(1_000_000);
        let mut car_no = 0usize;
        let next_id = |n: &mut usize| {
            *n += 1;
            Some(format!("car_{:02}", *n))
        };
        // Moving cars first: they have priority over parked objects.
        let movers = (density * 4.0).round() as usize;
        for _ in 0..movers {
            let v = Vehicle::training(train_index(rng));
            let lane = [LANE, -LANE, 2.0 * LANE][rng.below(3) as usize];
            let reverse = lane < 0.0 && rng.next_f32() < 0.6;
            candidates.push(Clutter {
                shape: Arc::new(Shape::Vehicle(Arc::new(v))),
                motion: Motion::Road {
                    s0: rng.uniform(-40.0, len + 40.0),
                    speed: rng.uniform(3.0, 15.0),
                    lateral: lane,
                    reverse,
                },
                track_id: next_id(&mut car_no),
                occluder: false,
            });
        }
        // An occluder passing between a static sensor and the target.
        let dur = spec.frames.max(10) as f32 / spec.lidar.rate_hz;
        let first_frames = super::spec::DIFFICULTY_FRAMES as f32 / spec.lidar.rate_hz;
        match self.ego {
            Ego::Static { x, y } if rng.next_f32() < 0.8 => {
                // A car in the lane on the sensor's side, timed to cross the line of sight.
                let t0 = self.path.at_time(0.0);
                let side = (-(t0.yaw.sin()) * (x - t0.x) + t0.yaw.cos() * (y - t0.y)).signum();
                let v = Vehicle::training(train_index(rng));
                let speed = rng.uniform(4.0, 12.0);
                // Late enough that it is clear of the sight line during the first frames.
                let earliest =
                    first_frames + (v.chassis.length + self.target.size().0 + 2.0) / speed;
                let latest = 0.85 * dur;
                if earliest < latest {
                    let t_occ = rng.uniform(earliest, latest);
                    let s_target = self.path.at_time(t_occ).s;
                    let reverse = rng.next_f32() < 0.5;
                    let s0 = if reverse {
                        s_target + speed * t_occ
                    } else {
                        s_target - speed * t_occ
                    };
                    candidates.push(Clutter {
                        shape: Arc::new(Shape::Vehicle(Arc::new(v))),
                        motion: Motion::Road {
                            s0,
                            speed,
                            lateral: side * LANE,
                            reverse,
                        },
                        track_id: next_id(&mut car_no),
                        occluder: true,
                    });
                }
            }
            Ego::OnRoad { gap, lateral, .. } if gap >= 20.0 && rng.next_f32() < 0.7 => {
                // A car that cuts in between the ego and the target, stays, and leaves.
                let t_in = rng.uniform(first_frames + 0.5, (0.6 * dur).max(first_frames + 0.6));
                let side = if rng.next_f32() < 0.5 { 1.0 } else { -1.0 };
                let frac = rng.uniform(0.45, 0.55);
                candidates.push(Clutter {
                    shape: Arc::new(Shape::Vehicle(Arc::new(Vehicle::training(train_index(
                        rng,
                    ))))),
                    motion: Motion::CutIn {
                        frac,
                        t_in,
                        t_out: t_in + rng.uniform(3.0, 6.0),
                        lateral: lateral * frac,
                        side,
                    },
                    track_id: next_id(&mut car_no),
                    occluder: true,
                });
            }
            _ => {}
        }
        let n_movers = candidates.len();
        // Parked cars along both kerbs.
        let mut s = -30.0;
        while s < len + 30.0 {
            if rng.next_f32() < 0.8 * density {
                let v = Arc::new(Vehicle::training(train_index(rng)));
                let side = if rng.next_f32() < 0.5 { 1.0 } else { -1.0 };
                let lat = side * rng.uniform(5.5, 6.5);
                let (x, y, yaw) = self.path.at_arc(s, lat);
                let flip = if rng.next_f32() < 0.3 { PI } else { 0.0 };
                let z = 0.5 * v.chassis.height;
                candidates.push(Clutter {
                    shape: Arc::new(Shape::Vehicle(v)),
                    motion: Motion::Fixed(Pose::new(x, y, z, yaw + flip)),
                    track_id: next_id(&mut car_no),
                    occluder: false,
                });
            }
            s += rng.uniform(6.0, 12.0);
        }
        // Poles, bushes and walls further out.
        let mut s = -30.0;
        while s < len + 30.0 {
            let side = if rng.next_f32() < 0.5 { 1.0 } else { -1.0 };
            match rng.below(3) {
                0 => {
                    let (radius, height) = (rng.uniform(0.08, 0.2), rng.uniform(4.0, 8.0));
                    let (x, y, _) = self.path.at_arc(s, side * rng.uniform(7.0, 8.0));
                    candidates.push(Clutter {
                        shape: Arc::new(Shape::Pole { radius, height }),
                        motion: Motion::Fixed(Pose::new(x, y, 0.5 * height, 0.0)),
                        track_id: None,
                        occluder: false,
                    });
                }
                1 => {
                    let radius = rng.uniform(0.4, 1.2);
                    let (x, y, _) = self.path.at_arc(s, side * rng.uniform(6.5, 9.0));
                    candidates.push(Clutter {
                        shape: Arc::new(Shape::bush(rng, radius)),
                        motion: Motion::Fixed(Pose::new(x, y, 0.6 * radius, 0.0)),
                        track_id: None,
                        occluder: false,
                    });
                }
                _ => {
                    let half = [rng.uniform(3.0, 10.0), 0.15, rng.uniform(1.2, 3.0)];
                    let (x, y, yaw) = self.path.at_arc(s, side * rng.uniform(10.0, 13.0));
                    candidates.push(Clutter {
                        shape: Arc::new(Shape::Wall { half }),
                        motion: Motion::Fixed(Pose::new(x, y, half[2] - 0.1, yaw)),
                        track_id: None,
                        occluder: false,
                    });
                }
            }
            s += rng.uniform(8.0, 25.0) / density.max(0.2);
        }

        // Keep what never collides with the target, the ego, or a kept mover.
        let times: Vec<f32> = (0..spec.frames)
            .map(|k| k as f32 / spec.lidar.rate_hz)
            .collect();
        // Lines of sight from the sensor to the target over the first frames: nothing may stand
        // in them, so every tracklet starts with the target visible (the deliberate occluder
        // passes later).
        let sight: Vec<(f32, [[f32; 2]; 4])> = times
            .iter()
            .take(super::spec::DIFFICULTY_FRAMES)
            .map(|&t| (t, self.sight_quad(t)))
            .collect();
        let mut kept: Vec<Clutter> = Vec::new();
        let mut mover_count = 0usize;
        for (ci, c) in candidates.into_iter().enumerate() {
            let is_mover = ci < n_movers;
            let ok = times.iter().all(|&t| {
                // Movers get a wider margin: they move up to 2 m between frames.
                let fp = self.footprint_of(&c, t, if is_mover { 0.7 } else { 0.2 });
                let tb = self.target_box(t);
                let target_fp = footprint(tb.pose, 0.5 * tb.l + 0.3, 0.5 * tb.w + 0.3);
                let sp = self.sensor(t);
                let ego_fp =
                    footprint(Pose::new(sp.origin[0], sp.origin[1], 0.0, sp.yaw), 2.7, 1.2);
                if footprints_overlap(&fp, &target_fp) || footprints_overlap(&fp, &ego_fp) {
                    return false;
                }
                kept[..mover_count]
                    .iter()
                    .all(|m| !footprints_overlap(&fp, &self.footprint_of(m, t, 0.3)))
            });
            let ok = ok
                && (c.occluder
                    || sight
                        .iter()
                        .all(|(t, q)| !footprints_overlap(&self.footprint_of(&c, *t, 0.2), q)));
            // Static objects must also not overlap each other (checked once).
            let ok = ok
                && (is_mover
                    || kept[mover_count..].iter().all(|k| {
                        !footprints_overlap(
                            &self.footprint_of(&c, 0.0, 0.2),
                            &self.footprint_of(k, 0.0, 0.2),
                        )
                    }));
            if ok {
                if is_mover {
                    kept.insert(mover_count, c);
                    mover_count += 1;
                } else {
                    kept.push(c);
                }
            }
        }
        self.clutter = kept;
    }

    /// A thin quadrilateral from the sensor to the target's sides at time `t` (BEV).
    fn sight_quad(&self, t: f32) -> [[f32; 2]; 4] {
        let o = self.sensor(t).origin;
        let b = self.target_box(t);
        let (dx, dy) = (b.pose.x - o[0], b.pose.y - o[1]);
        let n = (dx * dx + dy * dy).sqrt().max(1e-3);
        let (px, py) = (-dy / n, dx / n);
        let r = 0.5 * b.w.min(b.l);
        [
            [o[0] + 0.05 * px, o[1] + 0.05 * py],
            [o[0] - 0.05 * px, o[1] - 0.05 * py],
            [b.pose.x - r * px, b.pose.y - r * py],
            [b.pose.x + r * px, b.pose.y + r * py],
        ]
    }

    /// The pose of clutter `c` at time `t` (z = ground plane + centre height).
    fn clutter_pose(&self, c: &Clutter, t: f32) -> Pose {
        let p = match c.motion {
            Motion::Fixed(p) => p,
            Motion::Road {
                s0,
                speed,
                lateral,
                reverse,
            } => {
                let s = if reverse {
                    s0 - speed * t
                } else {
                    s0 + speed * t
                };
                let (x, y, yaw) = self.path.at_arc(s, lateral);
                let h = c.shape.half_extents()[2];
                Pose::new(x, y, h, if reverse { yaw + PI } else { yaw })
            }
            Motion::CutIn {
                frac,
                t_in,
                t_out,
                lateral,
                side,
            } => {
                let ramp = |x: f32| {
                    let u = (x / 2.0).clamp(0.0, 1.0);
                    u * u * (3.0 - 2.0 * u)
                };
                let lat = lateral + side * LANE * (1.0 - ramp(t - t_in) + ramp(t - t_out));
                let (gap, sign) = match self.ego {
                    Ego::OnRoad { sign, .. } => (self.ego_gap(t), sign),
                    Ego::Static { .. } => (0.0, 0.0),
                };
                let s = self.path.at_time(t).s + sign * frac * gap;
                let (x, y, yaw) = self.path.at_arc(s, lat);
                Pose::new(x, y, c.shape.half_extents()[2], yaw)
            }
        };
        Pose::new(
            p.x,
            p.y,
            p.z + self.ground.plane(p.x, p.y),
            sdftrack_core::geometry::wrap_angle(p.yaw),
        )
    }

    fn footprint_of(&self, c: &Clutter, t: f32, margin: f32) -> [[f32; 2]; 4] {
        let h = c.shape.half_extents();
        footprint(self.clutter_pose(c, t), h[0] + margin, h[1] + margin)
    }

    fn ego_pose(&self, ego: &Ego, t: f32) -> SensorPose {
        let (x, y, yaw) = match *ego {
            Ego::Static { x, y } => {
                let tp = self.path.at_time(0.0);
                (x, y, (tp.y - y).atan2(tp.x - x))
            }
            Ego::OnRoad {
                gap,
                sign,
                lateral,
                wobble,
                period,
                phase,
            } => {
                let g = gap * (1.0 + wobble * (2.0 * PI * t / period + phase).sin());
                let s = self.path.at_time(t).s + sign * g;
                self.path.at_arc(s, lateral)
            }
        };
        SensorPose {
            origin: [x, y, self.ground.plane(x, y) + self.mount_height],
            yaw,
        }
    }

    /// The moving ego's along-path gap to the target at time `t` (0 for a static one).
    fn ego_gap(&self, t: f32) -> f32 {
        match self.ego {
            Ego::OnRoad {
                gap,
                wobble,
                period,
                phase,
                ..
            } => gap * (1.0 + wobble * (2.0 * PI * t / period + phase).sin()),
            Ego::Static { .. } => 0.0,
        }
    }

    /// The sensor at time `t`.
    pub fn sensor(&self, t: f32) -> SensorPose {
        self.ego_pose(&self.ego, t)
    }

    /// The target's ground-truth box at time `t` (world frame).
    pub fn target_box(&self, t: f32) -> BoundingBox {
        let st = self.path.at_time(t);
        let (l, w, h) = self.target.size();
        let z = self.ground.plane(st.x, st.y) + 0.5 * h;
        BoundingBox::new(Pose::new(st.x, st.y, z, st.yaw), l, w, h)
    }

    /// Every object at time `t`, the target first (id 0), then the clutter (ids 1..).
    pub fn objects_at(&self, t: f32) -> Vec<Placed> {
        let mut out = Vec::with_capacity(self.clutter.len() + 1);
        out.push(Placed::new(
            0,
            self.target_shape.clone(),
            self.target_box(t).pose,
        ));
        for (i, c) in self.clutter.iter().enumerate() {
            out.push(Placed::new(i + 1, c.shape.clone(), self.clutter_pose(c, t)));
        }
        out
    }

    /// Boxes of the clutter vehicles at time `t` (track id, box).
    pub fn clutter_boxes(&self, t: f32) -> Vec<(String, BoundingBox)> {
        self.clutter
            .iter()
            .filter_map(|c| {
                let id = c.track_id.clone()?;
                let h = c.shape.half_extents();
                Some((
                    id,
                    BoundingBox::new(self.clutter_pose(c, t), 2.0 * h[0], 2.0 * h[1], 2.0 * h[2]),
                ))
            })
            .collect()
    }

    /// Number of kept cars placed to pass between the sensor and the target.
    pub fn occluder_count(&self) -> usize {
        self.clutter.iter().filter(|c| c.occluder).count()
    }

    /// Number of clutter objects kept.
    pub fn clutter_count(&self) -> usize {
        self.clutter.len()
    }

    /// The exact scene SDF at time `t` (min of the ground and every object).
    pub fn sdf(&self, t: f32, p: [f32; 3]) -> f32 {
        self.objects_at(t)
            .iter()
            .map(|o| o.sdf_world(p))
            .fold(self.ground.sdf(p), f32::min)
    }
}
