//! The target of a synthetic tracklet: a held-out vehicle of the family, or an outside vehicle
//! (a shape source the decoder never saw, see [`crate::outside`]).

use super::objects::Shape;
use super::spec::TargetSource;
use crate::family::{GeneratedVehicle, Vehicle, HELDOUT_SEED};
use crate::outside::{ExtrudedVehicle, OUTSIDE_SEED};
use sdftrack_core::rng::SplitMix64;
use std::sync::Arc;

/// A target vehicle from either source.
#[derive(Debug, Clone, PartialEq)]
pub enum TargetVehicle {
    /// A held-out shape of the training family.
    Family(Arc<Vehicle>),
    /// A shape from outside the family.
    Outside(Arc<ExtrudedVehicle>),
}

impl TargetVehicle {
    /// Shape `index` of `source`'s stream ([`HELDOUT_SEED`] or [`OUTSIDE_SEED`]).
    pub fn generate(source: TargetSource, index: u32) -> TargetVehicle {
        match source {
            TargetSource::Family => TargetVehicle::Family(Arc::new(Vehicle::heldout(index))),
            TargetSource::Outside => {
                TargetVehicle::Outside(Arc::new(ExtrudedVehicle::outside(index)))
            }
        }
    }

    /// Which source it comes from.
    pub fn source(&self) -> TargetSource {
        match self {
            TargetVehicle::Family(_) => TargetSource::Family,
            TargetVehicle::Outside(_) => TargetSource::Outside,
        }
    }

    /// `family` or `outside`.
    pub fn source_name(&self) -> &'static str {
        self.source().name()
    }

    /// The family class or the outside body type (`sedan`, `small_truck`, `minivan`, ...).
    pub fn kind_name(&self) -> &'static str {
        match self {
            TargetVehicle::Family(v) => v.class.name(),
            TargetVehicle::Outside(v) => v.body_type(),
        }
    }

    /// The seed of the stream it was drawn from.
    pub fn stream_seed(&self) -> u64 {
        match self {
            TargetVehicle::Family(v) => v.seed,
            TargetVehicle::Outside(v) => v.seed,
        }
    }

    /// Its index in that stream.
    pub fn index(&self) -> u32 {
        match self {
            TargetVehicle::Family(v) => v.index,
            TargetVehicle::Outside(v) => v.index,
        }
    }

    /// The tight bounding box `(length, width, height)` (m).
    pub fn size(&self) -> (f32, f32, f32) {
        match self {
            TargetVehicle::Family(v) => v.size(),
            TargetVehicle::Outside(v) => v.size(),
        }
    }

    /// Object-to-model scale `0.88 / max(l, w, h)`.
    pub fn model_scale(&self) -> f32 {
        let (l, w, h) = self.size();
        sdftrack_core::geometry::model_scale(l, w, h)
    }

    /// Signed distance (m) in the object frame (a lower bound of it, exact on the surface).
    pub fn sdf(&self, p: [f32; 3]) -> f32 {
        match self {
            TargetVehicle::Family(v) => v.sdf(p),
            TargetVehicle::Outside(v) => v.sdf(p),
        }
    }

    /// Signed distance in the model frame: `sdf(p_m / s) * s` with `s` the model scale.
    pub fn sdf_model(&self, p_m: [f32; 3]) -> f32 {
        match self {
            TargetVehicle::Family(v) => v.sdf_model(p_m),
            TargetVehicle::Outside(v) => v.sdf_model(p_m),
        }
    }

    /// `n` surface points (object frame, m), roughly uniform over the area.
    pub fn sample_surface(&self, n: usize, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
        match self {
            TargetVehicle::Family(v) => v.sample_surface(n, rng),
            TargetVehicle::Outside(v) => v.sample_surface(n, rng),
        }
    }

    /// The simulator shape of it.
    pub fn shape(&self) -> Shape {
        match self {
            TargetVehicle::Family(v) => Shape::Vehicle(v.clone()),
            TargetVehicle::Outside(v) => Shape::Extruded(v.clone()),
        }
    }
}

/// The seed of `source`'s stream.
pub fn source_seed(source: TargetSource) -> u64 {
    match source {
        TargetSource::Family => HELDOUT_SEED,
        TargetSource::Outside => OUTSIDE_SEED,
    }
}
