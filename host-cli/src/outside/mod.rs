//! Vehicles from outside the training family, for testing only: a second, independent source
//! of car shapes, built another way and never used in training.
//!
//! The family ([`crate::family`]) joins rounded primitives (body prism, cabin prism, bumper
//! boxes) with smooth minima. An [`ExtrudedVehicle`] is instead built the way a car is blocked
//! out from blueprints, from three views, each a 2D polygon with circular fillets at its corners
//! and an exact 2D signed distance:
//! - the side profile (x-z): bumpers, hood, windshield, roof, then per body type a notchback
//!   rear window and trunk deck, a hatch or tailgate, a vertical van rear, or a pickup's cab
//!   back and bed rails; stations and heights randomised within the body type's ranges;
//! - the front section (y-z): tucked-in rocker, vertical sides up to a rounded shoulder at the
//!   belt line, then the greenhouse leaning inwards (tumblehome) up past the roof;
//! - the plan (x-y): narrower, rounded front and rear ends.
//!
//! The solid is the intersection of the three extrusions: a polynomial smooth maximum (blend
//! 6-12 cm, the rounded edges) of the profile and the section, then a hard maximum with the
//! plan. A pickup's bed is carved as a box between the rails, wheel arches as cylinders, and
//! the four tyres (cylinders with rounded rims and a recessed rim face) touch the ground at
//! `z = -height / 2`. Body types: sedan, hatchback, wagon, SUV, pickup, van, coupe, minivan
//! (length 3.7-5.6 m, width 1.65-2.08 m, height 1.30-2.10 m).
//!
//! ## Distance bound
//! Every piece is an exact distance (2D polygons, boxes, cylinders), and min, max and the
//! polynomial smooth maximum are 1-Lipschitz, so the field is 1-Lipschitz and zero on the
//! surface: it never exceeds the distance to the surface (safe for sphere tracing). It is exact
//! inside the body and on its faces, and below the distance only outside near convex edges
//! and in the blends.
//!
//! Object frame as the family's: origin at the centre of the tight bounding box, +x forward,
//! z up, metres. One stream, [`OUTSIDE_SEED`].
//!
//! What it takes from the family is what is not shape: the [`Chassis`](crate::family::Chassis)
//! description (the tight box, the body heights, the wheel layout, built here from this
//! module's own cylinders), the parameter draws and the surface sampler.

mod body;
mod geom;
mod vehicle;

pub use body::BodyType;
pub use vehicle::{ExtrudedVehicle, OUTSIDE_SEED};

#[cfg(test)]
mod tests;
