//! Shape evaluation (`docs/metrics.md`, "Shape: ACD and Recall") and the mesh it needs.
//!
//! - [`KdTree`]: exact nearest-neighbour search over a point set.
//! - [`acd`], [`recall`]: the paper's shape scores of a reconstruction against ground truth.
//! - [`voxel_downsample`]: LiDAR_SOT's 0.05 m voxel filter of ground-truth points.
//! - [`marching_cubes`]: the zero level set of an SDF as a closed triangle [`Mesh`], which
//!   samples itself by area and writes PLY / OBJ.
//!
//! The reconstructed shape of `docs/metrics.md` is
//! `marching_cubes(sdf, [-0.5; 3], [0.5; 3], res)?.scaled(1.0 / bbox.model_scale())`
//! (model frame to metres), then `.sample(50_000, seed)`, scored with [`acd`] and [`recall`].

mod error;
mod isosurface;
mod kdtree;
mod mesh;
mod score;
mod voxel;

pub use error::ShapeError;
pub use isosurface::{
    check_resolution, marching_cubes, marching_cubes_grid, sample_grid, MAX_RESOLUTION,
};
pub use kdtree::KdTree;
pub use mesh::Mesh;
pub use score::{acd, recall, RECALL_RADIUS};
pub use voxel::voxel_downsample;
