//! The command line.

use clap::{Args, Parser, Subcommand, ValueEnum};
use sdftrack::sim::BeamPattern;
use sdftrack_core::geometry::BoundingBox;
use sdftrack_core::track::TrackerConfig;
use std::path::PathBuf;

/// The exit codes, for `--help`.
const EXIT_CODES: &str = "Exit codes:
  0    success
  1    the input, an output path or the system refused (a missing or malformed file,
       an output that would overwrite an input, a full disk)
  2    the command line is wrong
  101  internal error (a bug in sdftrack)";

/// Track an object through LiDAR scans while reconstructing its 3D shape.
#[derive(Debug, Parser)]
#[command(name = "sdftrack", version, about, after_help = EXIT_CODES)]
pub struct Cli {
    /// Worker threads for parallel work (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a tracklet, track it with the shipped model, write demo.mcap and a picture.
    Demo(DemoArgs),
    /// Simulate LiDAR tracklets as MCAP logs (a benchmark suite).
    Simulate(SimulateArgs),
    /// Train the shape prior (DeepSDF auto-decoder) on the procedural vehicle family.
    Train(TrainArgs),
    /// Track an object through an MCAP log and write the results as MCAP (and JSON).
    Track(TrackArgs),
    /// Convert a dataset into an MCAP tracklet log (`import kitti`).
    #[command(subcommand)]
    Import(ImportCommand),
    /// Score every configuration of the paper's tables on a suite.
    Eval(EvalArgs),
    /// Export a shape of the model as a mesh (PLY/OBJ), or a contact sheet of shapes.
    Mesh(MeshArgs),
    /// Fit codes to held-out shapes from dense, partial and multi-view points; report ACD/Recall.
    ShapeEval(ShapeEvalArgs),
    /// Quantise a model to int8 weights.
    Quantize(QuantizeArgs),
    /// Measure the tracker's frames per second on one core, for every preset.
    Bench(BenchArgs),
    /// Track every tracklet of a manifest (or one shard of it) into a folder, resumably.
    Batch(BatchArgs),
}

/// Chunk compression of the logs a command writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompressionArg {
    /// zstd (the default; every MCAP reader takes it).
    Zstd,
    /// lz4 (faster to write and read, larger).
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl CompressionArg {
    /// The log module's setting.
    pub fn get(self) -> sdftrack::log::Compression {
        use sdftrack::log::Compression;
        match self {
            CompressionArg::Zstd => Compression::Zstd,
            CompressionArg::Lz4 => Compression::Lz4,
            CompressionArg::None => Compression::None,
        }
    }
}

/// Which ROS 2 distribution's message layouts `--ros2` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Ros2DistroArg {
    /// Jazzy, Iron, Kilted, Rolling.
    Jazzy,
    /// Humble (and older).
    Humble,
}

impl Ros2DistroArg {
    /// The log module's setting.
    pub fn get(self) -> sdftrack::log::Ros2Distro {
        match self {
            Ros2DistroArg::Jazzy => sdftrack::log::Ros2Distro::Jazzy,
            Ros2DistroArg::Humble => sdftrack::log::Ros2Distro::Humble,
        }
    }
}

/// Which solver preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// Levenberg-Marquardt with IRLS weights (default).
    Fast,
    /// SGD as the paper and its public code.
    Paper,
    /// `fast` with about a third of its decoder work, for a microcontroller.
    Embedded,
}

/// Tracker settings shared by the commands that track.
#[derive(Debug, Clone, Args)]
pub struct TrackerArgs {
    /// Solver preset.
    #[arg(long, value_enum, default_value_t = Preset::Fast)]
    pub preset: Preset,
    /// Ablation: no SDF term in the pose loss (Chamfer only).
    #[arg(long)]
    pub no_shape_loss: bool,
    /// Ablation: no Chamfer term in the pose loss.
    #[arg(long)]
    pub no_chamfer: bool,
    /// Ablation: no code regulariser in the shape adaptation.
    #[arg(long)]
    pub no_regulariser: bool,
    /// Adapt the shape in the first N frames only (0 = keep the initial shape).
    #[arg(long)]
    pub adapt_frames: Option<u32>,
    #[command(flatten)]
    pub model: ModelArg,
}

impl TrackerArgs {
    /// The tracker configuration these flags describe.
    pub fn config(&self) -> TrackerConfig {
        self.flags().config()
    }

    /// The flags in the library's form (shared with the batch runs and the Python bindings).
    pub fn flags(&self) -> sdftrack::batch::TrackerFlags {
        sdftrack::batch::TrackerFlags {
            preset: match self.preset {
                Preset::Fast => sdftrack::batch::Preset::Fast,
                Preset::Paper => sdftrack::batch::Preset::Paper,
                Preset::Embedded => sdftrack::batch::Preset::Embedded,
            },
            no_shape_loss: self.no_shape_loss,
            no_chamfer: self.no_chamfer,
            no_regulariser: self.no_regulariser,
            adapt_frames: self.adapt_frames,
        }
    }
}

/// `--model FILE`, of every command that runs the decoder.
#[derive(Debug, Clone, Args)]
pub struct ModelArg {
    /// A model file instead of the shipped one: f32, or int8 (from `sdftrack quantize`) where
    /// the command runs the int8 decoder.
    #[arg(long = "model", value_name = "FILE")]
    pub file: Option<PathBuf>,
}

impl ModelArg {
    /// The file given, if any.
    pub fn path(&self) -> Option<&std::path::Path> {
        self.file.as_deref()
    }
}

/// `sdftrack demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Folder for demo.mcap and demo.png.
    #[arg(
        long = "output",
        short = 'o',
        alias = "out",
        default_value = "sdftrack-demo"
    )]
    pub out: PathBuf,
    /// Seed of the simulated tracklet.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Frames to simulate.
    #[arg(long, default_value_t = 60)]
    pub frames: usize,
    /// Chunk compression of demo.mcap.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub compression: CompressionArg,
}

/// The benchmark suites.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SuiteName {
    /// 60+ tracklets of 100+ frames, 5-50 m.
    Standard,
    /// A few short tracklets, for tests.
    Mini,
    /// Suite v2: the standard suite plus 20 synthetic tracklets with vehicles from outside the
    /// training family and 40 targets composited into real scans (needs `--scans`).
    V2,
}

/// `sdftrack simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Which suite.
    #[arg(long, value_enum, default_value_t = SuiteName::Standard)]
    pub suite: SuiteName,
    /// Output folder (one MCAP per tracklet and suite.json).
    #[arg(long = "output", short = 'o', alias = "out", default_value = "suite")]
    pub out: PathBuf,
    /// Seed of the suite.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder of real scans with their `scans.json` (`cargo xtask fetch-scans` fills
    /// `target/scans`), for `--suite v2`.
    #[arg(long, default_value = "target/scans")]
    pub scans: PathBuf,
    /// LiDAR beams (64, 32 or 16).
    #[arg(long, default_value = "64", value_parser = parse_beams)]
    pub beams: BeamPattern,
    /// Real recorded scans to composite the targets into instead of synthetic scenes
    /// (KITTI .bin, .pcd, .mcap or FILE.mcap@k for its k-th scan; see docs/bench.md).
    #[arg(long, num_args = 1.., value_name = "FILE")]
    pub background: Vec<PathBuf>,
    /// Real-background tracklets to write (dealt over the backgrounds).
    #[arg(long, default_value_t = 20, value_parser = parse_positive)]
    pub count: usize,
    /// Frames per real-background tracklet.
    #[arg(long, default_value_t = 100, value_parser = parse_positive)]
    pub frames: usize,
    /// Beam pattern of the background scans: estimated from each scan, or a named sensor.
    #[arg(long, value_enum, default_value_t = SensorName::Auto)]
    pub sensor: SensorName,
    /// Chunk compression of the tracklet logs.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub compression: CompressionArg,
}

/// The beam pattern of real background scans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SensorName {
    /// Estimated from the scan's point elevations.
    Auto,
    /// Velodyne HDL-64E (KITTI).
    Hdl64,
    /// Ouster OS1-64.
    #[value(name = "os1-64")]
    Os1_64,
}

/// `sdftrack train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Output model file.
    #[arg(
        long = "output",
        short = 'o',
        alias = "out",
        default_value = "model.sdfm"
    )]
    pub out: PathBuf,
    /// A tiny run that finishes in well under a minute (for tests).
    #[arg(long)]
    pub quick: bool,
    /// Training shapes (default: the recorded setting of the shipped model).
    #[arg(long)]
    pub shapes: Option<usize>,
    /// Epochs (default: the recorded setting).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Hidden width of the decoder: 128 (the default model), 64 or 48 (narrower models for
    /// the microcontroller, a quarter or a seventh of the multiply-adds a point; see
    /// `core/models/README.md`).
    #[arg(long, default_value_t = 128, value_parser = parse_hidden)]
    pub hidden: usize,
    /// Checkpoint file written periodically.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Resume from this checkpoint.
    #[arg(long)]
    pub resume: Option<PathBuf>,
}

/// `--hidden`: the decoder widths `sdftrack train` builds.
fn parse_hidden(s: &str) -> Result<usize, String> {
    match s {
        "48" => Ok(48),
        "64" => Ok(64),
        "128" => Ok(128),
        _ => Err(format!(
            "{s} is not a width this build trains (48, 64 or 128)"
        )),
    }
}

/// `sdftrack track`.
#[derive(Debug, Args)]
pub struct TrackArgs {
    /// Input MCAP log.
    pub input: PathBuf,
    /// Output MCAP log.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Per-frame results as JSON lines into this file ("-" for stdout).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Track this id, from its first box to its last (to the end of the log when all its boxes
    /// are on one scan: a start, not labels; default: "target", else the first box of the
    /// first scan with boxes).
    #[arg(long)]
    pub track_id: Option<String>,
    /// Track every id that has a box in the log, each over its own span (as --track-id).
    #[arg(long, conflicts_with_all = ["track_id", "init"])]
    pub all_tracks: bool,
    /// First box by hand: x,y,z,yaw,l,w,h (metres, radians).
    #[arg(long, value_parser = parse_box)]
    pub init: Option<BoundingBox>,
    /// Point-cloud topic (default: the only point-cloud channel).
    #[arg(long)]
    pub points_topic: Option<String>,
    /// Box topic (default: the only SceneUpdate channel with cubes).
    #[arg(long)]
    pub boxes_topic: Option<String>,
    /// Copy the input scans and ground-truth boxes into the output.
    #[arg(long)]
    pub copy_inputs: bool,
    /// Refuse to start when the output log would be larger than this (MB, uncompressed,
    /// estimated before tracking; each track's shape meshes dominate).
    #[arg(long, default_value_t = 8192)]
    pub max_output_mb: u64,
    /// Read the whole log into memory before tracking, each id tracked in turn (the reference
    /// path; memory grows with the log). By default scans are read one at a time from the
    /// chunk index; both give the same results.
    #[arg(long)]
    pub whole_log: bool,
    /// Chunk compression of the output log.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub compression: CompressionArg,
    /// Write a new shape mesh when the surface has moved more than this since the last one
    /// (model units: the box's longest side is 0.88; 0 = whenever the code changes). The
    /// first and last frames of a track always get one.
    #[arg(long, default_value_t = sdftrack::shape_log::DEFAULT_MESH_THRESHOLD, value_parser = parse_threshold)]
    pub mesh_threshold: f32,
    /// Also write ROS 2 messages for RViz2: `/sdftrack/markers`
    /// (visualization_msgs/msg/MarkerArray: boxes and shapes) and `/tf` (each object's frame).
    #[arg(long)]
    pub ros2: bool,
    /// The ROS 2 distribution whose Marker layout `--ros2` writes.
    #[arg(long, value_enum, default_value_t = Ros2DistroArg::Jazzy, requires = "ros2")]
    pub ros2_distro: Ros2DistroArg,
    #[command(flatten)]
    pub tracker: TrackerArgs,
}

/// `sdftrack batch`.
#[derive(Debug, Args)]
pub struct BatchArgs {
    /// The manifest: one tracklet per line, `LOG`, `LOG<TAB>TRACK_ID` or
    /// `LOG<TAB>init=x,y,z,yaw,l,w,h` (logs relative to the manifest's folder; # comments).
    pub manifest: PathBuf,
    /// Output folder (created if missing): NNNNN-NAME.json per tracklet (.ply too with
    /// --mesh) and a summary-I-of-N.json per shard.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Run shard I of N only (entries k with k % N == I), e.g.
    /// $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT.
    #[arg(long, default_value = "0/1", value_parser = parse_shard)]
    pub shard: sdftrack::batch::Shard,
    /// Also write each tracklet's final shape as NAME.ply (object frame, metres; a few MB
    /// each). The result file holds the final code either way.
    #[arg(long)]
    pub mesh: bool,
    /// Point-cloud topic of every log (default: the only point-cloud channel).
    #[arg(long)]
    pub points_topic: Option<String>,
    /// Box topic of every log (default: the only SceneUpdate channel with cubes).
    #[arg(long)]
    pub boxes_topic: Option<String>,
    #[command(flatten)]
    pub tracker: TrackerArgs,
}

/// `sdftrack import`.
#[derive(Debug, Subcommand)]
pub enum ImportCommand {
    /// One sequence of the KITTI tracking benchmark: scans and every labelled box.
    Kitti(KittiArgs),
}

/// `sdftrack import kitti`.
#[derive(Debug, Args)]
pub struct KittiArgs {
    /// The KITTI tracking folder: holds velodyne/, label_02/, calib/ (and oxts/), or a
    /// training/ folder that does.
    pub root: PathBuf,
    /// The sequence, e.g. 0019 (or 19).
    #[arg(long)]
    pub seq: String,
    /// Output MCAP log.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Only these classes (comma separated, e.g. Car,Van; default all but DontCare).
    #[arg(long, value_delimiter = ',')]
    pub classes: Vec<String>,
    /// Keep every scan in its own Velodyne frame even when oxts/SEQ.txt gives ego poses.
    #[arg(long)]
    pub sensor_frame: bool,
    /// Chunk compression of the log.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub compression: CompressionArg,
}

/// `sdftrack eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Folder of MCAP tracklets (e.g. from `sdftrack simulate`).
    #[arg(long, required_unless_present = "results")]
    pub suite: Option<PathBuf>,
    /// Score the finished outputs of `sdftrack batch` in this folder instead of tracking a
    /// suite: one row, the shape from each result's final code (--model must be the model that
    /// tracked; --every and --paper-subset do not apply).
    #[arg(long, conflicts_with_all = ["suite", "only", "int8_model", "device_model"])]
    pub results: Option<PathBuf>,
    /// Folder for the Markdown report and PNG plots.
    #[arg(long = "output", short = 'o', alias = "out", default_value = "eval")]
    pub out: PathBuf,
    /// Also write the JSON report here ("-": to stdout, instead of the tables).
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Run the slow `paper` preset on every K-th tracklet only.
    #[arg(long, default_value_t = 6)]
    pub paper_subset: usize,
    /// Every row on every K-th tracklet only (a quick look; the paper preset's own subset
    /// applies on top).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Only these rows (comma separated names, e.g. "full (fast),baseline (standard ICP)").
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Skip the shape scores (meshing): tracking tables only, several times faster.
    #[arg(long)]
    pub no_shape: bool,
    #[command(flatten)]
    pub model: ModelArg,
    /// The int8 model of the "int8 model" row (default: the shipped int8 model, or with
    /// --model that model quantised as `sdftrack quantize` does).
    #[arg(long)]
    pub int8_model: Option<PathBuf>,
    /// The int8 device model (`core/models/README.md`) of the "device model" row (default: the shipped one,
    /// `core/models/device_int8.sdfm`).
    #[arg(long)]
    pub device_model: Option<PathBuf>,
}

/// Where the evaluated or drawn shapes come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ShapeSourceArg {
    /// Held-out shapes of the training family.
    Family,
    /// Shapes from outside the family (`sdftrack::outside`), never used in training.
    Outside,
    /// Both, family first.
    Both,
}

impl ShapeSourceArg {
    /// The sources it names, family first.
    pub fn sources(self) -> Vec<sdftrack::sim::TargetSource> {
        use sdftrack::sim::TargetSource;
        match self {
            ShapeSourceArg::Family => vec![TargetSource::Family],
            ShapeSourceArg::Outside => vec![TargetSource::Outside],
            ShapeSourceArg::Both => TargetSource::ALL.to_vec(),
        }
    }
}

/// `sdftrack mesh`.
#[derive(Debug, Args)]
pub struct MeshArgs {
    /// Output mesh (.ply or .obj), or the contact sheet (.png) with --contact-sheet.
    #[arg(long = "output", short = 'o', alias = "out")]
    pub out: PathBuf,
    /// Which shape: "mean" or a shape index (of --source) to fit (dense points).
    #[arg(long, default_value = "mean")]
    pub shape: String,
    /// Write a PNG contact sheet of held-out shapes next to their reconstructions.
    #[arg(long)]
    pub contact_sheet: bool,
    /// Which shapes: the family's held-out ones, outside ones (never trained on), or both
    /// (contact sheet only).
    #[arg(long, value_enum, default_value_t = ShapeSourceArg::Family)]
    pub source: ShapeSourceArg,
    /// Marching-cubes resolution (cells per axis, 1 to 512).
    #[arg(long, default_value_t = 64, value_parser = parse_resolution)]
    pub resolution: usize,
    #[command(flatten)]
    pub model: ModelArg,
}

/// `sdftrack shape-eval`.
#[derive(Debug, Args)]
pub struct ShapeEvalArgs {
    /// Shapes to evaluate (per source).
    #[arg(long, default_value_t = 8)]
    pub shapes: usize,
    /// Which shapes: the family's held-out ones, outside ones (never trained on), or both
    /// (one table each).
    #[arg(long, value_enum, default_value_t = ShapeSourceArg::Both)]
    pub source: ShapeSourceArg,
    /// Also write the report as JSON here ("-": to stdout, instead of the table).
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub model: ModelArg,
}

/// `sdftrack quantize`.
#[derive(Debug, Args)]
pub struct QuantizeArgs {
    /// Output int8 model file.
    #[arg(long = "output", short = 'o', alias = "out")]
    pub out: PathBuf,
    #[command(flatten)]
    pub model: ModelArg,
    /// How int8 weights are rounded: error-compensating (GPTQ) or to nearest.
    #[arg(long, value_enum, default_value_t = RoundingArg::Gptq)]
    pub rounding: RoundingArg,
}

/// `--rounding`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RoundingArg {
    /// GPTQ: each weight's rounding error is compensated on the weights after it.
    Gptq,
    /// Each weight to its nearest int8 step.
    Nearest,
}

/// `sdftrack bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Frames per preset.
    #[arg(long, default_value_t = 100)]
    pub frames: usize,
    #[command(flatten)]
    pub model: ModelArg,
}

fn parse_threshold(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err("expected a number >= 0 (model units)".into()),
    }
}

fn parse_resolution(s: &str) -> Result<usize, String> {
    let max = sdftrack::shape::MAX_RESOLUTION;
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("expected a whole number from 1 to {max}")),
    }
}

fn parse_beams(s: &str) -> Result<BeamPattern, String> {
    match s.trim() {
        "64" => Ok(BeamPattern::Hdl64),
        "32" => Ok(BeamPattern::Hdl32),
        "16" => Ok(BeamPattern::Vlp16),
        _ => Err("the LiDAR models have 64, 32 or 16 beams".into()),
    }
}

fn parse_positive(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err("expected a whole number of at least 1".into()),
    }
}

fn parse_box(s: &str) -> Result<BoundingBox, String> {
    sdftrack::batch::parse_box(s)
}

fn parse_shard(s: &str) -> Result<sdftrack::batch::Shard, String> {
    sdftrack::batch::Shard::parse(s)
}
