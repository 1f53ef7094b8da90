//! What every generated vehicle, the family's and the outside ones ([`crate::outside`]), is
//! described by besides its body: the tight box, the heights of the body line and the wheels
//! (two axles, a tyre at each end, each in an arch carved from the body; each source builds
//! them from its own cylinder primitive).

use super::primitives::central_gradient;
use sdftrack_core::rng::SplitMix64;

/// The tight box, body heights and wheels of a generated vehicle, in metres. Its object frame
/// has the origin at the centre of the tight box, +x forward and z up; the tyres touch the
/// ground at `z = -height / 2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Chassis {
    /// Tight bounding-box length (m, along +x).
    pub length: f32,
    /// Tight bounding-box width (m, along +y).
    pub width: f32,
    /// Tight bounding-box height (m, along +z).
    pub height: f32,
    /// Ground clearance of the body (m).
    pub ground_clearance: f32,
    /// Height of the belt line above the ground (m): the top of the family's lower body, where
    /// an outside vehicle's greenhouse starts to narrow.
    pub belt_height: f32,
    /// The wheels and their arches.
    pub wheels: Wheels,
}

impl Chassis {
    /// The tight bounding box `(length, width, height)` (m).
    pub fn size(&self) -> (f32, f32, f32) {
        (self.length, self.width, self.height)
    }

    /// Half the tight box: `[length, width, height] / 2` (m).
    pub fn half_extents(&self) -> [f32; 3] {
        [0.5 * self.length, 0.5 * self.width, 0.5 * self.height]
    }

    /// Object-to-model scale `0.88 / max(l, w, h)` (`sdftrack_core::geometry::model_scale`).
    pub fn model_scale(&self) -> f32 {
        sdftrack_core::geometry::model_scale(self.length, self.width, self.height)
    }

    /// The object-frame point `p` in the ground frame (x forward, z up from the ground),
    /// mirrored to `|y|`: both sources build symmetric vehicles.
    pub(crate) fn ground_frame(&self, p: [f32; 3]) -> [f32; 3] {
        [p[0], p[1].abs(), p[2] + 0.5 * self.height]
    }
}

/// A generated vehicle, the family's or an outside one: its chassis and its field. The box,
/// the model scale, the gradient and the model-frame field follow from those two.
pub trait GeneratedVehicle {
    /// The tight box, body heights and wheels.
    fn chassis(&self) -> &Chassis;

    /// Signed distance (m) at `p` in the object frame (m): negative inside (a lower bound of
    /// the true distance where the source says so).
    fn sdf(&self, p: [f32; 3]) -> f32;

    /// The tight bounding box `(length, width, height)` (m).
    fn size(&self) -> (f32, f32, f32) {
        self.chassis().size()
    }

    /// Object-to-model scale `0.88 / max(l, w, h)` (`sdftrack_core::geometry::model_scale`).
    fn model_scale(&self) -> f32 {
        self.chassis().model_scale()
    }

    /// Gradient of [`sdf`](Self::sdf) at `p` by central differences (step 0.5 mm).
    fn gradient(&self, p: [f32; 3]) -> [f32; 3] {
        central_gradient(|q| self.sdf(q), p)
    }

    /// Signed distance in the model frame: `sdf(p_m / s) * s` with `s` the model scale.
    fn sdf_model(&self, p_m: [f32; 3]) -> f32 {
        let s = self.model_scale();
        self.sdf(p_m.map(|c| c / s)) * s
    }
}

/// Four wheels on two axles, mirrored about the x-z plane, in a vehicle's ground frame (x
/// forward, z up from the ground; `y` here is `|y|`). The tyres touch the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct Wheels {
    /// Tyre radius (m).
    pub radius: f32,
    /// Tyre width (m).
    pub width: f32,
    /// Axle positions along x in the object frame (front, rear).
    pub axles: [f32; 2],
    /// Centre of the tyre across `|y|` (m).
    pub(crate) tyre_y: f32,
    /// Rounding of the tyre's rims (m).
    pub(crate) tyre_edge: f32,
    /// The hub recess in the tyre's outer face: radius and depth (m).
    pub(crate) hub: (f32, f32),
    /// Radius of the arches (m).
    pub(crate) arch_radius: f32,
    /// The arches' span across `|y|`: centre and half-width (m).
    pub(crate) arch_y: (f32, f32),
}

/// The ranges a vehicle family draws its wheels from (each `(low, high)` uniform), beside the
/// geometry its body fixes.
pub(crate) struct WheelRanges {
    /// Tyre width for a body `width_reference` wide (m); scaled by the body's width.
    pub width: (f32, f32),
    /// The body width (m) at which `width` holds.
    pub width_reference: f32,
    /// How far the tyre's outer face sits inside the body side (m).
    pub inset: (f32, f32),
    /// Clearance between the tyre's inner face and the arch's inner end (m).
    pub arch_inner_gap: f32,
    /// How far the arch cut reaches past the body side (m).
    pub arch_outer_reach: f32,
    /// Hub recess radius as a fraction of the tyre radius.
    pub hub_radius: (f32, f32),
    /// Hub recess depth (m).
    pub hub_depth: (f32, f32),
    /// The body's own blend radius (m): drawn here, between the hub and the tyre's rim, since
    /// the order of the draws is part of every generated shape (and every suite's bits).
    pub body_blend: (f32, f32),
    /// Rounding of the tyre's rims (m).
    pub tyre_edge: (f32, f32),
}

impl Wheels {
    /// The arches' span across `|y|` (centre, half-width) from its inner and outer ends.
    pub(crate) fn arch_span(inner: f32, outer: f32) -> (f32, f32) {
        (0.5 * (inner + outer), 0.5 * (outer - inner))
    }

    /// Draws the wheels of a body `width` wide (half-width `hw`) with tyres of `radius` on
    /// `axles`, arches `arch_gap` larger than the tyre; returns them with the body blend drawn
    /// among them (see [`WheelRanges::body_blend`]).
    pub(crate) fn draw(
        rng: &mut SplitMix64,
        ranges: &WheelRanges,
        radius: f32,
        arch_gap: f32,
        axles: [f32; 2],
        (width, hw): (f32, f32),
    ) -> (Self, f32) {
        let uniform = |rng: &mut SplitMix64, (lo, hi): (f32, f32)| rng.uniform(lo, hi);
        let tyre_width = uniform(rng, ranges.width) * (width / ranges.width_reference);
        let inset = uniform(rng, ranges.inset);
        let tyre_y = hw - inset - 0.5 * tyre_width;
        let arch_inner = tyre_y - 0.5 * tyre_width - ranges.arch_inner_gap;
        let arch_outer = hw + ranges.arch_outer_reach;
        let hub = (
            radius * uniform(rng, ranges.hub_radius),
            uniform(rng, ranges.hub_depth),
        );
        let body_blend = uniform(rng, ranges.body_blend);
        let wheels = Wheels {
            radius,
            width: tyre_width,
            axles,
            tyre_y,
            tyre_edge: uniform(rng, ranges.tyre_edge),
            hub,
            arch_radius: radius + arch_gap,
            arch_y: Wheels::arch_span(arch_inner, arch_outer),
        };
        (wheels, body_blend)
    }

    /// The field `d` (at the ground-frame point `g`, mirrored to `|y|`) with the arches carved
    /// out of it and the tyres joined to it; `cylinder(p, centre, radius, half_y, rim_edge)` is
    /// the exact signed distance of a cylinder along y.
    pub(crate) fn add_to(
        &self,
        mut d: f32,
        g: [f32; 3],
        cylinder: impl Fn([f32; 3], [f32; 3], f32, f32, f32) -> f32,
    ) -> f32 {
        let r = self.radius;
        for &ax in &self.axles {
            let arch = cylinder(
                g,
                [ax, self.arch_y.0, r],
                self.arch_radius,
                self.arch_y.1,
                0.0,
            );
            d = d.max(-arch);
        }
        let half = 0.5 * self.width;
        for &ax in &self.axles {
            let tyre = cylinder(g, [ax, self.tyre_y, r], r, half, self.tyre_edge);
            let hub = cylinder(g, [ax, self.tyre_y + half, r], self.hub.0, self.hub.1, 0.0);
            d = d.min(tyre.max(-hub));
        }
        d
    }
}
