//! What determines one simulated tracklet, and the names every part of the simulator shares.

use super::lidar::LidarConfig;
use super::trajectory::Maneuver;

/// Name of the metadata record the simulator writes into each tracklet.
pub const SIM_METADATA: &str = "sdftrack.sim";
/// Track id of the target's ground-truth boxes: the one `sdftrack track` picks by default.
pub const TARGET_ID: &str = sdftrack_log::pipeline::DEFAULT_TRACK;
/// Number of surface samples stored as the true shape.
pub const TRUE_SURFACE_POINTS: usize = 5000;
/// Frames the difficulty split averages over.
pub const DIFFICULTY_FRAMES: usize = 10;

/// How the ego sensor moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EgoMode {
    /// Parked at the roadside.
    Static,
    /// Driving behind the target.
    Follow,
    /// Driving ahead of the target.
    Lead,
}

impl EgoMode {
    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            EgoMode::Static => "static",
            EgoMode::Follow => "follow",
            EgoMode::Lead => "lead",
        }
    }
}

/// Where a tracklet's target shape comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub enum TargetSource {
    /// A held-out vehicle of the training family ([`crate::family::HELDOUT_SEED`]).
    #[default]
    Family,
    /// A vehicle from outside the family, never used in training
    /// ([`crate::outside::OUTSIDE_SEED`]).
    Outside,
}

impl TargetSource {
    /// Both sources, family first.
    pub const ALL: [TargetSource; 2] = [TargetSource::Family, TargetSource::Outside];

    /// `family` or `outside` (the `shape_source` of the metadata and `suite.json`).
    pub fn name(self) -> &'static str {
        match self {
            TargetSource::Family => "family",
            TargetSource::Outside => "outside",
        }
    }

    /// The source with the given [`name`](Self::name), if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// Everything that determines one simulated tracklet.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackletSpec {
    /// Position in its suite.
    pub index: usize,
    /// Seed of the scene, the motion and the sensor noise.
    pub seed: u64,
    /// Number of scans.
    pub frames: usize,
    /// Index of the target in its source's stream (see [`target_source`](Self::target_source)).
    pub target_shape: u32,
    /// Where the target comes from: the family's held-out stream or the outside vehicles.
    pub target_source: TargetSource,
    /// Nominal sensor-to-target distance at the start (m).
    pub distance: f32,
    /// How the sensor moves.
    pub ego: EgoMode,
    /// What the target does.
    pub maneuver: Maneuver,
    /// Clutter density in [0, 1].
    pub clutter: f32,
    /// The LiDAR.
    pub lidar: LidarConfig,
}
