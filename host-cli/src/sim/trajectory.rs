//! Target trajectories (speed and heading profiles integrated as a unicycle, so the yaw always
//! follows the velocity) and arc-length lookup along them for followers and roadside clutter.

use sdftrack_core::rng::SplitMix64;
use std::f32::consts::{FRAC_PI_2, PI};

/// The target's manoeuvre.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Maneuver {
    /// Constant speed, straight.
    Cruise,
    /// Speeds up from slow to fast.
    Accelerate,
    /// Brakes to a stop and stays.
    Brake,
    /// A 90 degree turn at constant speed.
    Turn,
    /// One lane change (3.5 m) at speed.
    LaneChange,
    /// Repeated accelerate / brake / wait cycles.
    StopAndGo,
    /// A winding road: heading oscillates.
    Weave,
}

impl Maneuver {
    /// Every manoeuvre.
    pub const ALL: [Maneuver; 7] = [
        Maneuver::Cruise,
        Maneuver::Accelerate,
        Maneuver::Brake,
        Maneuver::Turn,
        Maneuver::LaneChange,
        Maneuver::StopAndGo,
        Maneuver::Weave,
    ];

    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            Maneuver::Cruise => "cruise",
            Maneuver::Accelerate => "accelerate",
            Maneuver::Brake => "brake",
            Maneuver::Turn => "turn",
            Maneuver::LaneChange => "lane_change",
            Maneuver::StopAndGo => "stop_and_go",
            Maneuver::Weave => "weave",
        }
    }
}

/// One state of the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathState {
    /// Time (s).
    pub t: f32,
    /// Position x (m).
    pub x: f32,
    /// Position y (m).
    pub y: f32,
    /// Heading (rad), the direction of motion.
    pub yaw: f32,
    /// Speed (m/s).
    pub speed: f32,
    /// Arc length travelled (m).
    pub s: f32,
}

/// A densely sampled path (every `DT` seconds) from the origin along +x rotated by `yaw0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// The manoeuvre it follows.
    pub maneuver: Maneuver,
    states: Vec<PathState>,
}

/// Integration step (s).
const DT: f32 = 0.01;

impl Path {
    /// A random path of manoeuvre `m` lasting `duration` s, starting at `start` = (x, y, yaw),
    /// with every speed capped at `vmax` (m/s, at most 20).
    pub fn generate(
        m: Maneuver,
        duration: f32,
        start: (f32, f32, f32),
        vmax: f32,
        rng: &mut SplitMix64,
    ) -> Path {
        let vmax = vmax.clamp(0.0, 20.0);
        let cap = |v: f32| v.clamp(0.0, vmax);
        // Profile parameters.
        let v0 = cap(rng.uniform(3.0, 20.0));
        let t_event = rng.uniform(0.1, 0.5) * duration;
        let accel = rng.uniform(1.0, 3.0);
        let v_low = rng.uniform(0.0, 4.0);
        let v_high = cap(rng.uniform(12.0, 20.0));
        let brake = rng.uniform(2.0, 4.0);
        let radius = rng.uniform(8.0, 25.0);
        let sign = if rng.next_f32() < 0.5 { -1.0 } else { 1.0 };
        let lc_time = rng.uniform(3.0, 5.0);
        let weave_amp = rng.uniform(0.08, 0.25);
        let weave_period = rng.uniform(6.0, 12.0);
        let sg_peak = cap(rng.uniform(4.0, 10.0));
        let sg_wait = rng.uniform(1.0, 2.5);
        let v_turn = cap(rng.uniform(4.0, 10.0));

        let n = (duration / DT).ceil() as usize + 1;
        let mut states = Vec::with_capacity(n);
        let (mut x, mut y, mut s) = (start.0, start.1, 0.0f32);
        let mut v = match m {
            Maneuver::Accelerate => v_low.min(vmax),
            Maneuver::Turn => v_turn,
            Maneuver::StopAndGo => 0.0,
            _ => v0,
        };
        let mut turned = 0.0f32;
        // Stop-and-go phase: 0 accelerate, 1 hold, 2 brake, 3 wait; with the phase's start.
        let (mut phase, mut phase_t) = (0u8, 0.0f32);
        // A lane change needs some speed to stay a plausible steering manoeuvre.
        let lc_speed = v0.max(6.0).min(vmax).max(1.0);
        if m == Maneuver::LaneChange {
            v = lc_speed;
        }
        for i in 0..n {
            let t = i as f32 * DT;
            // Heading offset from the start heading.
            let heading = match m {
                Maneuver::Turn => sign * turned,
                Maneuver::LaneChange => {
                    let tau = (t - t_event) / lc_time;
                    if (0.0..=1.0).contains(&tau) {
                        // psi = psi_peak sin(pi tau): net lateral shift v psi_peak 2T/pi = 3.5.
                        let peak = 3.5 * PI / (2.0 * lc_speed * lc_time);
                        sign * peak * (PI * tau).sin()
                    } else {
                        0.0
                    }
                }
                Maneuver::Weave => weave_amp * (std::f32::consts::TAU * t / weave_period).sin(),
                _ => 0.0,
            };
            let yaw = sdftrack_core::geometry::wrap_angle(start.2 + heading);
            states.push(PathState {
                t,
                x,
                y,
                yaw,
                speed: v,
                s,
            });
            // Integrate.
            x += v * yaw.cos() * DT;
            y += v * yaw.sin() * DT;
            s += v * DT;
            if m == Maneuver::Turn && t >= t_event && turned < FRAC_PI_2 {
                turned = (turned + v / radius * DT).min(FRAC_PI_2);
            }
            v = match m {
                Maneuver::Accelerate if t >= t_event => (v + accel * DT).min(v_high),
                Maneuver::Brake if t >= t_event => (v - brake * DT).max(0.0),
                Maneuver::StopAndGo => {
                    let dt_phase = t - phase_t;
                    match phase {
                        0 => {
                            let nv = v + 1.5 * DT;
                            if nv >= sg_peak {
                                phase = 1;
                                phase_t = t;
                            }
                            nv.min(sg_peak)
                        }
                        1 => {
                            if dt_phase > 2.0 {
                                phase = 2;
                                phase_t = t;
                            }
                            v
                        }
                        2 => {
                            let nv = v - 2.5 * DT;
                            if nv <= 0.0 {
                                phase = 3;
                                phase_t = t;
                            }
                            nv.max(0.0)
                        }
                        _ => {
                            if dt_phase > sg_wait {
                                phase = 0;
                                phase_t = t;
                            }
                            0.0
                        }
                    }
                }
                _ => v,
            };
        }
        Path {
            maneuver: m,
            states,
        }
    }

    /// The state at time `t` (clamped to the path's span; linear interpolation).
    pub fn at_time(&self, t: f32) -> PathState {
        let Some(last) = self.states.last() else {
            return PathState {
                t,
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
                speed: 0.0,
                s: 0.0,
            };
        };
        let f = (t / DT).max(0.0);
        let i = (f.floor() as usize).min(self.states.len() - 1);
        if i + 1 >= self.states.len() {
            return *last;
        }
        lerp_state(&self.states[i], &self.states[i + 1], f - i as f32)
    }

    /// The pose at arc length `s` with lateral offset `lateral` (left positive). Beyond the
    /// ends the path is extended straight along its first / last heading.
    pub fn at_arc(&self, s: f32, lateral: f32) -> (f32, f32, f32) {
        let (first, last) = match (self.states.first(), self.states.last()) {
            (Some(a), Some(b)) => (a, b),
            _ => return (0.0, lateral, 0.0),
        };
        let base = if s <= first.s {
            let e = s - first.s;
            (
                first.x + e * first.yaw.cos(),
                first.y + e * first.yaw.sin(),
                first.yaw,
            )
        } else if s >= last.s {
            let e = s - last.s;
            (
                last.x + e * last.yaw.cos(),
                last.y + e * last.yaw.sin(),
                last.yaw,
            )
        } else {
            // Binary search on the monotone arc length.
            let i = self
                .states
                .partition_point(|st| st.s <= s)
                .saturating_sub(1);
            let a = &self.states[i];
            let b = &self.states[(i + 1).min(self.states.len() - 1)];
            let u = if b.s > a.s {
                (s - a.s) / (b.s - a.s)
            } else {
                0.0
            };
            let st = lerp_state(a, b, u);
            (st.x, st.y, st.yaw)
        };
        let (sn, cs) = base.2.sin_cos();
        (base.0 - sn * lateral, base.1 + cs * lateral, base.2)
    }

    /// Total arc length (m).
    pub fn length(&self) -> f32 {
        self.states.last().map_or(0.0, |s| s.s)
    }
}

fn lerp_state(a: &PathState, b: &PathState, u: f32) -> PathState {
    let dyaw = sdftrack_core::geometry::wrap_angle(b.yaw - a.yaw);
    PathState {
        t: a.t + u * (b.t - a.t),
        x: a.x + u * (b.x - a.x),
        y: a.y + u * (b.y - a.y),
        yaw: sdftrack_core::geometry::wrap_angle(a.yaw + u * dyaw),
        speed: a.speed + u * (b.speed - a.speed),
        s: a.s + u * (b.s - a.s),
    }
}
