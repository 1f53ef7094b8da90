//! What a training run is asked to do, and what it reports.

use super::batch_mlp::L;
use super::checkpoint::CheckpointError;
use crate::core::model::{Mlp, DEFAULT_HIDDEN};
use crate::model_io::ModelFileError;
use std::fmt;
use std::path::PathBuf;

/// Where the training shapes come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeSource {
    /// The procedural vehicle family's training shapes `Vehicle::training(0..shapes)`.
    Family,
    /// Analytic spheres and boxes ([`Analytic::family`](super::Analytic::family)).
    Analytic,
}

impl ShapeSource {
    /// The tag stored in checkpoints.
    pub fn tag(self) -> u8 {
        match self {
            Self::Family => 0,
            Self::Analytic => 1,
        }
    }
}

/// Settings of a training run. `Default` gives the settings of the shipped model.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOptions {
    /// Number of training shapes (one code each).
    pub shapes: usize,
    /// Samples precomputed per shape.
    pub samples_per_shape: usize,
    /// Passes over all samples.
    pub epochs: usize,
    /// Samples per Adam step (mixed across shapes).
    pub batch: usize,
    /// Adam rate of the decoder weights (before the step schedule).
    pub lr: f32,
    /// Adam rate of the codes (before the step schedule).
    pub lr_codes: f32,
    /// Weight of the code regulariser `||z_i||^2`.
    pub code_reg: f32,
    /// Seed of the samples, the initialisation and the shuffles.
    pub seed: u64,
    /// Worker threads (0: all cores). Sets `MATMUL_NUM_THREADS` when that is unset, so it
    /// takes effect only before the first matrix product of the process.
    pub threads: usize,
    /// A small run (a few shapes, few samples) that finishes in seconds: overrides `shapes`,
    /// `samples_per_shape` and `epochs` (see [`TrainOptions::effective`]).
    pub quick: bool,
    /// The shapes.
    pub source: ShapeSource,
    /// Write a checkpoint here every `checkpoint_every` epochs and at the end.
    pub checkpoint: Option<PathBuf>,
    /// Epochs between checkpoints.
    pub checkpoint_every: usize,
    /// Continue from this checkpoint (settings must match).
    pub resume: Option<PathBuf>,
    /// Stop (after checkpointing) once this many epochs of the run are done, keeping the
    /// schedule of `epochs`; a later `resume` continues exactly where it stopped.
    pub stop_after: Option<usize>,
    /// Write the trained model blob here.
    pub out: Option<PathBuf>,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            shapes: 256,
            samples_per_shape: 8192,
            epochs: 30,
            batch: 4096,
            lr: 5e-4,
            lr_codes: 1e-3,
            code_reg: 1e-4,
            seed: 1,
            threads: 0,
            quick: false,
            source: ShapeSource::Family,
            checkpoint: None,
            checkpoint_every: 5,
            resume: None,
            stop_after: None,
            out: None,
        }
    }
}

impl TrainOptions {
    /// The settings actually run: with `quick`, 6 shapes of 2048 samples for 20 epochs and a
    /// batch of at most 1024 (about 250k samples: seconds).
    pub fn effective(&self) -> Self {
        let mut o = self.clone();
        if o.quick {
            o.shapes = 6;
            o.samples_per_shape = 2048;
            o.epochs = 20;
            o.batch = o.batch.min(1024);
        }
        o
    }
}

/// The outcome of a training run.
#[derive(Debug)]
pub struct TrainReport<const H: usize = DEFAULT_HIDDEN> {
    /// The trained decoder with `mean_code` set to the mean of the codes.
    pub model: Box<Mlp<L, H>>,
    /// The trained per-shape codes.
    pub codes: Vec<[f32; L]>,
    /// Clamped L1 loss on a fixed evaluation subset before training (or at the resume point).
    pub initial_loss: f32,
    /// The same loss after training.
    pub final_loss: f32,
    /// Mean training loss (clamped L1 part) of every epoch, including resumed ones.
    pub epoch_losses: Vec<f32>,
    /// Epochs run by this call.
    pub epochs_run: usize,
    /// Adam steps of the whole run.
    pub steps: u64,
    /// Samples pushed through forward + backward by this call.
    pub samples_trained: u64,
    /// Seconds spent drawing the samples.
    pub data_seconds: f64,
    /// Seconds of the training loop.
    pub train_seconds: f64,
    /// Training throughput of this call, samples per second.
    pub samples_per_second: f64,
}

/// Why a training run failed.
#[derive(Debug)]
pub enum TrainError {
    /// An option is out of range.
    BadOption(String),
    /// The checkpoint could not be read, written or used.
    Checkpoint(CheckpointError),
    /// The model could not be written.
    Model(ModelFileError),
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadOption(s) => write!(f, "bad training option: {s}"),
            Self::Checkpoint(e) => write!(f, "{e}"),
            Self::Model(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for TrainError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::BadOption(_) => None,
            Self::Checkpoint(e) => Some(e),
            Self::Model(e) => Some(e),
        }
    }
}

impl From<CheckpointError> for TrainError {
    fn from(e: CheckpointError) -> Self {
        Self::Checkpoint(e)
    }
}

impl From<ModelFileError> for TrainError {
    fn from(e: ModelFileError) -> Self {
        Self::Model(e)
    }
}

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// Nothing is drawn.
    Hidden,
    /// An indicatif bar on stderr with the loss and the ETA (when stderr is not a terminal,
    /// one line per epoch instead).
    Bar,
}
