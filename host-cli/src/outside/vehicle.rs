//! One outside vehicle: its three views, drawn from (seed, index), and its signed distance.

use super::body::{BodySpec, BodyType, Rear};
use super::geom::{aabb, cylinder_y, smooth_max, Polygon};
use crate::family::draw::{draw, generate};
use crate::family::sampling::surface_points;
use crate::family::{Chassis, GeneratedVehicle, WheelRanges, Wheels};
use sdftrack_core::rng::SplitMix64;

/// The seed of the outside vehicles' stream (never used in training).
pub const OUTSIDE_SEED: u64 = 0x0075_1DE0_CA25_0001;

/// Straight pieces per fillet arc.
const FILLET_SEGMENTS: usize = 4;

/// The outside vehicles' wheels: a little narrower and further in than the family's, arches cut
/// wider, and the body's edge blend drawn among them.
///
/// One row per part, as the family's: the tyre, its arch, its hub and the body blend.
#[rustfmt::skip]
const WHEELS: WheelRanges = WheelRanges {
    width: (0.19, 0.27), width_reference: 1.85, inset: (0.0, 0.04), tyre_edge: (0.03, 0.05),
    arch_inner_gap: 0.04, arch_outer_reach: 0.5,
    hub_radius: (0.60, 0.72), hub_depth: (0.015, 0.035), body_blend: (0.06, 0.12),
};
/// Newton steps before a surface-sample candidate is given up.
const NEWTON_STEPS: usize = 10;

/// A vehicle built from a side profile, a front section and a plan (see the module notes), in
/// metres, in the object frame of its [`Chassis`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExtrudedVehicle {
    /// The body type.
    pub body: BodyType,
    /// The stream seed it was generated from.
    pub seed: u64,
    /// Its index in that stream.
    pub index: u32,
    /// Its tight box, body heights and wheels.
    pub chassis: Chassis,
    /// Side profile in (x, z_ground).
    profile: Polygon,
    /// Front section in (y, z_ground), symmetric.
    section: Polygon,
    /// Plan in (x, y), symmetric.
    plan: Polygon,
    /// Blend width of the rounded edges between profile and section (m).
    edge_blend: f32,
    /// A pickup's bed cavity (ground frame box lo, hi), in |y|.
    bed: Option<([f32; 3], [f32; 3])>,
}

/// Mixes a stream seed and an index into the seed of one shape's generator (a different mix
/// from the family's).
fn shape_seed(seed: u64, index: u32) -> u64 {
    let mut r = SplitMix64::new(
        seed.rotate_left(17) ^ (u64::from(index) + 1).wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
    );
    r.next_u64();
    r.next_u64()
}

/// Points along a curved face from `a` to `b` (each `[t, v]`: `t` along the face, `v` the
/// coordinate it bulges in), `v` following a parabola that peaks at exactly `peak` at the
/// fraction `peak_at` of the way (0 or 1 puts the peak at an end). The peak is a vertex, so the
/// face reaches its extent there (the tight box); the ends carry the fillet radii `radii`, the
/// inner vertices none (their angles are nearly straight).
fn bulge(
    a: [f32; 2],
    b: [f32; 2],
    peak_at: f32,
    peak: f32,
    radii: (f32, f32),
) -> Vec<([f32; 2], f32)> {
    const PIECES: usize = 3;
    let tp = a[0] + peak_at * (b[0] - a[0]);
    let span = (a[0] - tp).abs().max((b[0] - tp).abs()).max(1e-3);
    // Curvature from the end further from the peak, so both ends stay inside the extent.
    let k = ((peak - a[1]).abs().max((peak - b[1]).abs())) / (span * span);
    let sign = if a[1] <= peak { -1.0 } else { 1.0 };
    let v_at = |t: f32| peak + sign * k * (t - tp) * (t - tp);
    let mut ts = Vec::new();
    for i in 0..PIECES {
        ts.push(a[0] + (tp - a[0]) * i as f32 / PIECES as f32);
    }
    for i in 0..=PIECES {
        ts.push(tp + (b[0] - tp) * i as f32 / PIECES as f32);
    }
    ts.dedup();
    let n = ts.len();
    ts.iter()
        .enumerate()
        .map(|(i, &t)| {
            let r = if i == 0 {
                radii.0
            } else if i + 1 == n {
                radii.1
            } else {
                0.0
            };
            ([t, v_at(t)], r)
        })
        .collect()
}

impl ExtrudedVehicle {
    /// Outside shape `i` (stream [`OUTSIDE_SEED`]).
    pub fn outside(i: u32) -> Self {
        Self::generate(OUTSIDE_SEED, i)
    }

    /// Shape `index` of the stream `seed` (deterministic: same arguments, same vehicle).
    pub fn generate(seed: u64, index: u32) -> Self {
        generate(
            seed,
            index,
            shape_seed,
            &BodyType::ALL,
            |b| b.weight,
            Self::build,
        )
    }

    fn build(body: BodyType, seed: u64, index: u32, rng: &mut SplitMix64) -> Self {
        let s: BodySpec = body.spec;
        let [l, w, h] = [s.length, s.width, s.height].map(|r| draw(rng, r));
        let (hl, hw) = (0.5 * l, 0.5 * w);
        let wheel_r = draw(rng, s.wheel_radius);
        let c = draw(rng, s.clearance);
        let gap = rng.uniform(0.03, 0.07);
        let arch_top = 2.0 * wheel_r + gap;
        let x_at = |f: f32| hl - f * l;

        // Axles: each arch stays clear of the bumper faces.
        let min_overhang = wheel_r + gap + 0.15;
        let x_front_axle = hl - (draw(rng, s.overhang_front) * l).max(min_overhang);
        let x_rear_axle = -hl + (draw(rng, s.overhang_rear) * l).max(min_overhang);

        // --- Side profile, counter-clockwise in (x, z): up the front, over the top to the
        // rear, down the tail and back along the floor. ---
        let z_cowl = draw(rng, s.cowl) * h;
        // The hood clears the front arch.
        let z_hood = (draw(rng, s.hood_front) * h)
            .max(arch_top + 0.06)
            .min(z_cowl - 0.02);
        let zb0 = c + rng.uniform(0.06, 0.12);
        let zb1 = (zb0 + rng.uniform(0.25, 0.40)).min(z_hood - 0.08);
        let nose = rng.uniform(0.10, 0.25);
        let x_ws = x_at(draw(rng, s.windshield));
        let x_rf = x_at(draw(rng, s.roof_front));
        let x_rr = x_at(draw(rng, s.roof_rear));
        let (crown_f, crown_r) = (rng.uniform(0.02, 0.05), rng.uniform(0.02, 0.06));
        let belt = (z_cowl + rng.uniform(0.0, 0.03)).min(h - 0.3);
        let mut pts: Vec<([f32; 2], f32)> = vec![
            ([hl - rng.uniform(0.08, 0.20), c], 0.05),
            ([hl, zb0], rng.uniform(0.05, 0.10)),
            ([hl, zb1], rng.uniform(0.08, 0.16)),
            ([hl - nose, z_hood], rng.uniform(0.10, 0.25)),
            ([x_ws, z_cowl], rng.uniform(0.03, 0.08)),
            ([x_rf, h - crown_f], rng.uniform(0.10, 0.25)),
            ([x_rf - 0.25 * (x_rf - x_rr), h], 0.6),
            ([x_rf - 0.75 * (x_rf - x_rr), h], 0.6),
            ([x_rr, h - crown_r], rng.uniform(0.10, 0.25)),
        ];
        let mut bed = None;
        let zr0 = c + rng.uniform(0.08, 0.15);
        match s.rear {
            Rear::Notch {
                deck_station,
                deck_rise,
            } => {
                let z_deck = (belt + draw(rng, deck_rise)).min(h - 0.2);
                let tail_run = rng.uniform(0.05, 0.12);
                let zr1 = (z_deck - rng.uniform(0.12, 0.25)).max(zr0 + 0.2);
                pts.push(([x_at(draw(rng, deck_station)), z_deck], 0.06));
                pts.push(([-hl + tail_run, z_deck - 0.02], rng.uniform(0.08, 0.15)));
                pts.push(([-hl, zr1], 0.08));
            }
            Rear::Hatch { tail_z, tail_x } => {
                let z_tail = draw(rng, tail_z) * h;
                let zr1 = (z_tail - rng.uniform(0.10, 0.20)).max(zr0 + 0.2);
                pts.push((
                    [-hl + draw(rng, tail_x) * l, z_tail],
                    rng.uniform(0.06, 0.12),
                ));
                pts.push(([-hl, zr1], 0.08));
            }
            Rear::Box => {
                let zr1 = rng.uniform(0.45, 0.6) * h;
                pts.push(([-hl, zr1], 0.05));
            }
            Rear::Bed { cab_back, rail_z } => {
                let x_cb = x_at(draw(rng, cab_back)).min(x_rr - 0.05);
                let z_rail = draw(rng, rail_z) * h;
                pts.push(([x_cb, h - crown_r - 0.10], 0.08));
                pts.push(([x_cb - 0.03, z_rail], 0.03));
                pts.push(([-hl + 0.02, z_rail], 0.03));
                pts.push(([-hl, z_rail - 0.04], 0.03));
                // The bed is carved from between the rails, its floor above the rear arch.
                let floor = (z_rail - rng.uniform(0.40, 0.50))
                    .max(arch_top + 0.05)
                    .min(z_rail - 0.2);
                bed = Some((x_cb - 0.03, floor, rng.uniform(0.05, 0.08)));
            }
        }
        pts.push(([-hl, zr0], rng.uniform(0.05, 0.10)));
        pts.push(([-hl + rng.uniform(0.08, 0.20), c], 0.05));
        let profile = Polygon::filleted(&pts, FILLET_SEGMENTS);

        // --- Front section in (y, z): tucked-in rocker, sides curved out to the full width
        // at one height, a rounded shoulder at the belt line, then the greenhouse leaning in
        // (tumblehome) up past the roof, so the roof's height comes from the profile alone. ---
        let tuck = rng.uniform(0.03, 0.07);
        let sill = rng.uniform(0.12, 0.25);
        let shoulder_drop = rng.uniform(0.05, 0.12);
        let (z0, z1) = (c + sill, belt - shoulder_drop);
        let side_inset = (rng.uniform(0.015, 0.04), rng.uniform(0.01, 0.03));
        let side = bulge(
            [z0, hw - side_inset.0],
            [z1, hw - side_inset.1],
            rng.uniform(0.35, 0.65),
            hw,
            (rng.uniform(0.10, 0.25), rng.uniform(0.05, 0.10)),
        );
        let shoulder_y = hw - side_inset.1 - rng.uniform(0.02, 0.05);
        // At least a little lean inwards, so nothing of the greenhouse reaches past the body.
        let tumble = draw(rng, s.tumblehome).max(hw - shoulder_y + 0.02);
        let z_top = h + 0.6;
        let slope = (tumble - (hw - shoulder_y)) / (h - belt).max(0.1);
        let y_top = shoulder_y - slope * (z_top - belt);
        let mut right: Vec<([f32; 2], f32)> =
            vec![([hw - tuck, -0.5], 0.0), ([hw - tuck, c + 0.03], 0.05)];
        right.extend(side.iter().map(|&([z, y], r)| ([y, z], r)));
        right.push(([shoulder_y, belt], rng.uniform(0.03, 0.08)));
        right.push(([y_top, z_top], 0.0));
        let mut sec = right.clone();
        sec.extend(right.iter().rev().map(|&([y, z], r)| ([-y, z], r)));
        let section = Polygon::filleted(&sec, FILLET_SEGMENTS);

        // --- Plan in (x, y): bumpers curved in plan out to the full length on the centre
        // line, narrower rounded ends, and sides curved out to the full width at one station.
        let front_in = rng.uniform(0.06, 0.18);
        let rear_in = rng.uniform(0.03, 0.12);
        let front_len = rng.uniform(0.5, 0.9);
        let rear_len = rng.uniform(0.4, 0.8);
        let (yf, yr) = (hw - front_in, hw - rear_in);
        let front_face = bulge(
            [0.0, hl - rng.uniform(0.03, 0.08)],
            [yf, hl - rng.uniform(0.06, 0.14)],
            0.0,
            hl,
            (0.0, rng.uniform(0.25, 0.45)),
        );
        let plan_side = bulge(
            [hl - front_len, hw - rng.uniform(0.02, 0.05)],
            [-hl + rear_len, hw - rng.uniform(0.02, 0.05)],
            rng.uniform(0.3, 0.7),
            hw,
            (1.5, 1.5),
        );
        let rear_face = bulge(
            [yr, -hl + rng.uniform(0.05, 0.12)],
            [0.0, -hl + rng.uniform(0.02, 0.06)],
            1.0,
            -hl,
            (rng.uniform(0.15, 0.35), 0.0),
        );
        // The right half from the front centre to the rear centre, then mirrored.
        let mut half_plan: Vec<([f32; 2], f32)> = Vec::new();
        half_plan.extend(front_face.iter().map(|&([y, x], r)| ([x, y], r)));
        half_plan.extend(plan_side.iter().copied());
        half_plan.extend(rear_face.iter().map(|&([y, x], r)| ([x, y], r)));
        let n_half = half_plan.len();
        let mut pl = half_plan.clone();
        pl.extend(
            half_plan[1..n_half - 1]
                .iter()
                .rev()
                .map(|&([x, y], r)| ([x, -y], r)),
        );
        let plan = Polygon::filleted(&pl, FILLET_SEGMENTS);
        // The bed's walls keep their thickness where the plan narrows towards the tail.
        let bed = bed.map(|(x_front, floor, wall)| {
            (
                [-hl + wall + 0.02, -1.0, floor],
                [x_front - wall, hw - rear_in - wall, h + 1.0],
            )
        });

        // --- Wheels and arches. ---
        let axles = [x_front_axle, x_rear_axle];
        let (wheels, edge_blend) = Wheels::draw(rng, &WHEELS, wheel_r, gap, axles, (w, hw));

        let chassis = Chassis {
            length: l,
            width: w,
            height: h,
            ground_clearance: c,
            belt_height: belt,
            wheels,
        };
        ExtrudedVehicle {
            body,
            seed,
            index,
            chassis,
            profile,
            section,
            plan,
            edge_blend,
            bed,
        }
    }

    /// The body type's name (`sedan`, `minivan`, ...).
    pub fn body_type(&self) -> &'static str {
        self.body.name
    }

    /// `n` points on the surface (object frame, m), roughly uniform over its area: the family's
    /// sampler ([`crate::family`]), with up to 10 Newton steps a candidate. Where the field is
    /// exact the samples are uniform over the area; in the rounded edges' blends (|grad| < 1)
    /// the band around the zero set is slightly thicker and those edges slightly over-sampled.
    /// Deterministic for a given `rng` state; fewer than `n` only for a broken shape.
    pub fn sample_surface(&self, n: usize, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
        surface_points(|p| self.sdf(p), self.size(), NEWTON_STEPS, n, rng)
    }
}

impl GeneratedVehicle for ExtrudedVehicle {
    fn chassis(&self) -> &Chassis {
        &self.chassis
    }

    /// Signed distance (m) at `p` in the object frame (m), negative inside: a lower bound of
    /// the true distance, exact inside the body and on its faces (see the module notes).
    fn sdf(&self, p: [f32; 3]) -> f32 {
        // The vehicle is symmetric about the x-z plane.
        let g = self.chassis.ground_frame(p);
        let side = self.profile.sdf([g[0], g[2]]);
        let front = self.section.sdf([g[1], g[2]]);
        let top = self.plan.sdf([g[0], g[1]]);
        let mut d = smooth_max(side, front, self.edge_blend).max(top);
        if let Some((lo, hi)) = self.bed {
            d = d.max(-aabb(g, lo, hi));
        }
        self.chassis.wheels.add_to(d, g, cylinder_y)
    }
}
