//! The LiDAR simulator: scenes with a held-out target vehicle, clutter and a spinning LiDAR,
//! rendered into [`Tracklet`](crate::log::Tracklet) logs with ground truth.
//!
//! - [`Ground`]: sloped (up to 2 %), rough (a few cm) height field.
//! - [`Scene`]: the target (a [`TargetVehicle`]: a held-out [`Vehicle`](crate::family::Vehicle)
//!   or, per [`TrackletSpec::target_source`], an outside
//!   [`ExtrudedVehicle`](crate::outside::ExtrudedVehicle)) on a [`Path`]
//!   ([`Maneuver`]: cruise, accelerate, brake, turn, lane change, stop and go, weave; yaw
//!   follows the velocity), a static or moving ego sensor, parked and moving cars (training
//!   shapes, never the target; some pass between sensor and target), poles, walls, bushes.
//! - [`LidarConfig`]: HDL-64E-like by default (64 beams, +2 to -24.9 deg), 32 and 16 beam
//!   variants, 0.17 deg azimuth steps, 10 Hz, 2 cm range noise, 3 % dropouts, 100 m range.
//! - [`cast_scan`]: rays over the azimuth sector around the target, sphere-traced against the
//!   exact SDFs of the objects whose boxes they cross and the ground.
//! - [`load_background`], [`GroundMap`], [`composite`], [`simulate_real`],
//!   [`run_simulate_real`]: the real-world test bench, targets composited into real recorded
//!   scans (`docs/bench.md`).
//! - [`suite`], [`simulate`], [`assign_difficulty`], [`run_simulate`]: suites of tracklets,
//!   their difficulty split (LiDAR_SOT rule) and files (one MCAP each plus `suite.json`).
//!
//! Everything is deterministic in the seeds.

mod background;
mod ground;
mod lidar;
mod objects;
mod output;
mod raycast;
mod real;
mod scene;
mod spec;
mod suite;
mod suite_v2;
mod target;
mod trajectory;

pub use background::{
    elevation_of, estimate_elevations, estimate_h_res_deg, load_background, nearest_beam,
    write_kitti_bin, Background, BackgroundError, GroundMap, EGO_RADIUS, GROUND_CELL,
    GROUND_RADIUS, OBSTACLE_BAND,
};
pub use ground::Ground;
pub use lidar::{BeamPattern, LidarConfig};
pub use objects::{Placed, Shape};
pub use output::{run_simulate, tracklet_file_name, SimError, SimOptions, SuiteEntry, SuiteIndex};
pub use raycast::{cast_scan, target_sector, ScanReturns};
pub use real::{
    composite, ground_under, real_suite_specs, real_suite_specs_from, run_simulate_real,
    simulate_real, simulate_real_frames, BinnedScan, RealBackground, RealError, RealSpec,
    MIN_START_POINTS, OBSTACLE_MARGIN, PLACEMENT_TRIES, RANGE_LIMITS, WHEEL_SPREAD,
};
pub use scene::{Scene, SensorPose};
pub use spec::{
    EgoMode, TargetSource, TrackletSpec, DIFFICULTY_FRAMES, SIM_METADATA, TARGET_ID,
    TRUE_SURFACE_POINTS,
};
pub use suite::{
    assign_difficulty, simulate, simulate_frames, simulate_full, split_by_points, suite,
    Difficulty, SimTracklet, SuiteKind,
};
pub use suite_v2::{
    load_scan_list, run_simulate_v2, suite_v2, V2Item, V2_REAL, V2_REAL_FRAMES,
    V2_SYNTHETIC_FAMILY, V2_SYNTHETIC_OUTSIDE,
};
pub use target::{source_seed, TargetVehicle};
pub use trajectory::{Maneuver, Path, PathState};

#[cfg(test)]
mod real_tests;
#[cfg(test)]
mod tests;
