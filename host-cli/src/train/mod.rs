//! The trainer: DeepSDF auto-decoder training of the shape model on the host, and fitting a
//! code to a new shape's surface points (the paper's Eq. 3).
//!
//! - [`BatchMlp`]: the decoder as batched f32 matrix products (sgemm) with weight gradients.
//! - [`train`] / [`train_on`]: weights and per-shape codes by Adam, with checkpoints and resume.
//! - [`fit_code`]: a code for surface points, from the mean code, through core's backward.

mod adam;
mod batch_mlp;
mod checkpoint;
mod dataset;
mod fit;
mod gemm;
mod options;
mod sampler;
mod trainer;

pub use adam::Adam;
pub use batch_mlp::{mean_code, n_params, BatchMlp, Tape, IN, L};
pub use checkpoint::{
    Checkpoint, CheckpointError, RunSettings, CHECKPOINT_MAGIC, CHECKPOINT_VERSION,
};
pub use dataset::{permutation, shape_seed, Dataset};
pub use fit::{fit_code, mean_abs_sdf, FitOptions};
pub use options::{Progress, ShapeSource, TrainError, TrainOptions, TrainReport};
pub use sampler::{near_surface_samples, Analytic, ShapeSampler};
pub use trainer::{lr_factor, train, train_on, train_width, CLAMP};
