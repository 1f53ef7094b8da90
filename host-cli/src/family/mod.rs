//! The procedural vehicle family: the shapes the decoder is trained on (and held out from).
//!
//! Each [`Vehicle`] comes from `(seed, index)` alone: a class ([`VehicleClass`]) with
//! real-world proportions (length 3.4-6.5 m, width 1.5-2.2 m, height 1.2-2.6 m), a rounded
//! body, a cabin with sloped windshield and rear window, bumpers, four tyres in carved wheel
//! arches, and optionally a roof box, a pickup bed or a cargo box. Its signed distance is built
//! from exact primitive SDFs (see [`vehicle`](self) notes in the source) in the object frame:
//! origin at the centre of the tight bounding box, +x forward, ground at `z = -height / 2`.
//!
//! Two disjoint streams: [`TRAIN_SEED`] for training, [`HELDOUT_SEED`] for the simulator's
//! targets and the evaluation.

mod chassis;
mod class;
pub(crate) mod draw;
pub(crate) mod primitives;
pub(crate) mod sampling;
mod vehicle;

pub(crate) use chassis::WheelRanges;
pub use chassis::{Chassis, GeneratedVehicle, Wheels};
pub use class::VehicleClass;
pub use vehicle::{Vehicle, HELDOUT_SEED, TRAIN_SEED};

#[cfg(test)]
mod tests;
