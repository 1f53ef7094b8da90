//! One procedural vehicle: its parameters, drawn from (seed, index), and its signed distance.
//!
//! ## Construction (ground frame g: x forward, z up from the ground, y to the left)
//! - Lower body: a convex side profile (flat bottom at the ground clearance, vertical front and
//!   rear faces, sloped nose and tail, flat top at the belt line) extruded over the full width,
//!   all edges rounded by `r_body` (the profile is inset by the radius, extruded exactly, and
//!   the radius subtracted again, so the outer extent is exact).
//! - Cabin (greenhouse): a rounded trapezoid prism with a sloped windshield and rear window,
//!   narrower than the body (tumblehome), sunk into the body and joined by a smooth minimum.
//! - Bumpers (rounded boxes) at both ends; they set the length.
//! - Optional roof box (rounded box) on the roof, a pickup's open bed (a rounded box carved from
//!   the rear body), or a small truck's cargo box.
//! - Wheel arches: cylinders around each axle carved from everything above, then four tyres
//!   (cylinders with rounded rims and a dished hub face) touching the ground.
//! - Finally the union is intersected with the tight box, so no smooth-minimum bulge can leave it.
//!
//! ## Exactness
//! Every primitive is an exact SDF. Hard `min` (union) and `max` (carving, clipping) keep a
//! unit gradient and give the exact distance inside and a lower bound outside near concave
//! joins; the smooth minimum (blend widths 3 to 8 cm) is below the true union by at most
//! `k / 4` and has a gradient norm <= 1 only where two parts are within `k` of each other.
//! So the field is a close lower bound of the distance: safe for sphere tracing and exact on
//! the zero set, which is what the sampling and the LiDAR need.

use super::chassis::{Chassis, GeneratedVehicle, WheelRanges, Wheels};
use super::class::{ClassSpec, VehicleClass};
use super::draw::{draw, generate};
use super::primitives::{
    extrude, inset_convex, polygon, rounded_box, rounded_cylinder_y, smooth_min,
};
use sdftrack_core::rng::SplitMix64;

/// The seed of the training shapes' stream.
pub const TRAIN_SEED: u64 = 0x5D0F_7A11_0000_0001;
/// The seed of the held-out shapes' stream (the simulator's targets come from here only).
pub const HELDOUT_SEED: u64 = 0x5D0F_7A11_0000_0002;

/// The family's wheels (every class alike), with the cabin's blend into the body drawn among
/// them.
///
/// One row per part: the tyre, its arch, its hub and the body blend.
#[rustfmt::skip]
const WHEELS: WheelRanges = WheelRanges {
    width: (0.19, 0.28), width_reference: 1.9, inset: (0.0, 0.03), tyre_edge: (0.03, 0.06),
    arch_inner_gap: 0.05, arch_outer_reach: 0.3,
    hub_radius: (0.55, 0.7), hub_depth: (0.015, 0.04), body_blend: (0.04, 0.08),
};

/// A rounded prism: a convex x-z profile (already inset by `radius`) extruded over `|y| <= half_y`.
#[derive(Debug, Clone, PartialEq)]
struct Prism {
    core: Vec<[f32; 2]>,
    half_y: f32,
    radius: f32,
}

impl Prism {
    /// A prism whose outer profile is the convex counter-clockwise `outer` (x, z) and whose
    /// outer half-width is `half_y`, with every edge rounded by up to `radius` (smaller where
    /// the profile is too thin for it).
    fn new(outer: &[[f32; 2]], half_y: f32, radius: f32) -> Self {
        let mut r = radius;
        for _ in 0..6 {
            if let Some(core) = inset_convex(outer, r) {
                return Self {
                    core,
                    half_y: half_y - r,
                    radius: r,
                };
            }
            r *= 0.5;
        }
        Self {
            core: outer.to_vec(),
            half_y,
            radius: 0.0,
        }
    }

    fn sdf(&self, g: [f32; 3]) -> f32 {
        extrude(polygon(&self.core, [g[0], g[2]]), g[1], self.half_y) - self.radius
    }
}

/// A rounded axis-aligned box in the ground frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RBox {
    centre: [f32; 3],
    half: [f32; 3],
    radius: f32,
}

impl RBox {
    /// The box spanning `lo..hi` with edges rounded by `radius`.
    fn span(lo: [f32; 3], hi: [f32; 3], radius: f32) -> Self {
        let half = [
            0.5 * (hi[0] - lo[0]),
            0.5 * (hi[1] - lo[1]),
            0.5 * (hi[2] - lo[2]),
        ];
        let r = radius.min(half[0]).min(half[1]).min(half[2]).max(0.0);
        Self {
            centre: [
                0.5 * (hi[0] + lo[0]),
                0.5 * (hi[1] + lo[1]),
                0.5 * (hi[2] + lo[2]),
            ],
            half,
            radius: r,
        }
    }

    fn sdf(&self, g: [f32; 3]) -> f32 {
        rounded_box(g, self.centre, self.half, self.radius)
    }
}

/// One vehicle of the family, in metres, in the object frame of its [`Chassis`].
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    /// The class.
    pub class: VehicleClass,
    /// The stream seed it was generated from.
    pub seed: u64,
    /// Its index in that stream.
    pub index: u32,
    /// Its tight box, body heights and wheels.
    pub chassis: Chassis,
    /// Whether it carries a roof box.
    pub roof_box: bool,
    body: Prism,
    cabin: Prism,
    cabin_blend: f32,
    bumpers: [RBox; 2],
    extra: Option<RBox>,
    roof: Option<RBox>,
    bed: Option<RBox>,
}

/// Mixes a stream seed and an index into the seed of one shape's generator.
fn shape_seed(seed: u64, index: u32) -> u64 {
    let mut r = SplitMix64::new(seed);
    let base = r.next_u64();
    let mut s = SplitMix64::new(base ^ u64::from(index).wrapping_mul(0xD1B5_4A32_D192_ED03));
    s.next_u64()
}

impl Vehicle {
    /// Shape `index` of the stream `seed` (deterministic: same arguments, same vehicle).
    pub fn generate(seed: u64, index: u32) -> Vehicle {
        generate(
            seed,
            index,
            shape_seed,
            &VehicleClass::ALL,
            VehicleClass::weight,
            Self::build,
        )
    }

    /// Training shape `i` (stream [`TRAIN_SEED`]).
    pub fn training(i: u32) -> Vehicle {
        Self::generate(TRAIN_SEED, i)
    }

    /// Held-out shape `i` (stream [`HELDOUT_SEED`]).
    pub fn heldout(i: u32) -> Vehicle {
        Self::generate(HELDOUT_SEED, i)
    }

    fn build(class: VehicleClass, seed: u64, index: u32, rng: &mut SplitMix64) -> Vehicle {
        let s: ClassSpec = class.spec();
        let [l, w, h] = [s.length, s.width, s.height].map(|r| draw(rng, r));
        let (hl, hw) = (0.5 * l, 0.5 * w);

        // Roof box first: it takes its height off the cabin.
        let roof_box = rng.next_f32() < s.roof_box;
        let roof_box_h = if roof_box {
            rng.uniform(0.28, 0.40)
        } else {
            0.0
        };
        let roof_z = h - roof_box_h + if roof_box { 0.02 } else { 0.0 };

        let mut wheel_r = draw(rng, s.wheel_radius);
        let clearance = draw(rng, s.clearance);
        let belt = (draw(rng, s.belt) * roof_z)
            .max(2.0 * wheel_r + 0.1)
            .min(roof_z - 0.35);
        wheel_r = wheel_r.min(0.5 * (belt - 0.1));

        // Body profile (x, z), counter-clockwise.
        let prot = rng.uniform(0.02, 0.05);
        let (xf, xr) = (hl - prot, -hl + prot);
        let nose_run = draw(rng, s.nose) * l;
        let tail_run = draw(rng, s.tail) * l;
        let span = belt - clearance;
        let nose_drop = rng.uniform(0.12, 0.25) * span;
        let tail_drop = rng.uniform(0.05, 0.20) * span;
        let mut body_outer = vec![[xr, clearance], [xf, clearance], [xf, belt - nose_drop]];
        if nose_run > 0.02 {
            body_outer.push([xf - nose_run, belt]);
        }
        if tail_run > 0.02 {
            body_outer.push([xr + tail_run, belt]);
            body_outer.push([xr, belt - tail_drop]);
        } else {
            body_outer.push([xr, belt]);
        }
        let body = Prism::new(&body_outer, hw, rng.uniform(0.05, 0.10));

        // Cabin stations from the front, jittered and kept in order.
        let shift = rng.uniform(-0.015, 0.015);
        let mut st = [0.0f32; 4];
        for (k, v) in st.iter_mut().enumerate() {
            *v = s.stations[k] + shift + rng.uniform(-0.01, 0.01);
        }
        st[0] = st[0].max(0.01);
        st[1] = st[1].max(st[0] + 0.04);
        st[2] = st[2].max(st[1] + 0.10);
        st[3] = st[3].max(st[2] + 0.005).min(0.995);
        let x_at = |f: f32| hl - f * l;
        let cab_top = if class == VehicleClass::SmallTruck {
            belt + rng.uniform(0.55, 0.70) * (h - belt)
        } else {
            roof_z
        };
        let cab_floor = belt - 0.15;
        let cabin_outer = [
            [x_at(st[3]), cab_floor],
            [x_at(st[0]), cab_floor],
            [x_at(st[1]), cab_top],
            [x_at(st[2]), cab_top],
        ];
        let tumble = match class {
            VehicleClass::Van | VehicleClass::SmallTruck => rng.uniform(0.02, 0.06),
            _ => rng.uniform(0.06, 0.14),
        };
        let cabin = Prism::new(&cabin_outer, hw - tumble, rng.uniform(0.05, 0.11));

        // Bumpers set the length exactly.
        let bd = rng.uniform(0.18, 0.28);
        let bh = rng.uniform(0.18, 0.30);
        let bz = clearance + rng.uniform(0.04, 0.12);
        let by = hw - rng.uniform(0.03, 0.06);
        let bumpers = [
            RBox::span([hl - bd, -by, bz], [hl, by, bz + bh], 0.04),
            RBox::span([-hl, -by, bz], [-hl + bd, by, bz + bh], 0.04),
        ];

        // Small truck cargo box up to the full height; pickup bed carved from the rear body.
        let cab_back = x_at(st[3]);
        let extra = (class == VehicleClass::SmallTruck).then(|| {
            RBox::span(
                [-hl + 0.02, -hw, belt - 0.1],
                [cab_back - rng.uniform(0.06, 0.15), hw, h],
                0.05,
            )
        });
        let arch_gap = rng.uniform(0.03, 0.07);
        let bed = (class == VehicleClass::Pickup).then(|| {
            let floor = (belt - rng.uniform(0.40, 0.50))
                .max(2.0 * wheel_r + arch_gap + 0.06)
                .min(belt - 0.15);
            RBox::span(
                [xr + 0.06, -(hw - 0.06), floor],
                [cab_back - 0.08, hw - 0.06, belt + 1.0],
                0.03,
            )
        });
        let roof = roof_box.then(|| {
            let (front, rear) = (x_at(st[1]), x_at(st[2]));
            let len = rng.uniform(0.45, 0.65) * (front - rear);
            let mid = 0.5 * (front + rear) + rng.uniform(-0.1, 0.1);
            let half_w = rng.uniform(0.55, 0.75) * (hw - tumble);
            RBox::span(
                [mid - 0.5 * len, -half_w, roof_z - 0.02],
                [mid + 0.5 * len, half_w, h],
                0.06,
            )
        });

        // Wheels: axles well inside the overhangs so the arches never reach the bumper ends.
        let oh_f = (draw(rng, s.overhang) * l).max(wheel_r + arch_gap + 0.15);
        let oh_r = (1.1 * draw(rng, s.overhang) * l).max(wheel_r + arch_gap + 0.15);
        let axles = [hl - oh_f, -hl + oh_r];
        let (wheels, cabin_blend) = Wheels::draw(rng, &WHEELS, wheel_r, arch_gap, axles, (w, hw));

        Vehicle {
            class,
            seed,
            index,
            chassis: Chassis {
                length: l,
                width: w,
                height: h,
                ground_clearance: clearance,
                belt_height: belt,
                wheels,
            },
            roof_box,
            body,
            cabin,
            cabin_blend,
            bumpers,
            extra,
            roof,
            bed,
        }
    }
}

impl GeneratedVehicle for Vehicle {
    fn chassis(&self) -> &Chassis {
        &self.chassis
    }

    fn sdf(&self, p: [f32; 3]) -> f32 {
        // Every part is symmetric about the x-z plane.
        let g = self.chassis.ground_frame(p);
        let mut d = smooth_min(self.body.sdf(g), self.cabin.sdf(g), self.cabin_blend);
        for b in &self.bumpers {
            d = smooth_min(d, b.sdf(g), 0.03);
        }
        if let Some(x) = &self.extra {
            d = smooth_min(d, x.sdf(g), 0.03);
        }
        if let Some(r) = &self.roof {
            d = smooth_min(d, r.sdf(g), 0.03);
        }
        if let Some(b) = &self.bed {
            d = d.max(-b.sdf(g));
        }
        let c = &self.chassis;
        let d = c.wheels.add_to(d, g, rounded_cylinder_y);
        let clip = rounded_box(p, [0.0, 0.0, 0.0], c.half_extents(), 0.0);
        d.max(clip)
    }
}
