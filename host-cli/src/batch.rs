//! Dataset-scale runs: a manifest of tracklets tracked in shards, resumably, and the finished
//! outputs scored without tracking again (`docs/batch.md`).
//!
//! - [`read_manifest`]: one tracklet per line, `LOG` or `LOG<TAB>TRACK_ID` or
//!   `LOG<TAB>init=x,y,z,yaw,l,w,h`; logs relative to the manifest's folder.
//! - [`Shard`]: entry `k` belongs to shard `I/N` when `k % N == I`, so shards are disjoint,
//!   cover the manifest and mix long and short tracklets alike.
//! - [`run_entry`]: one tracklet, the unit of work of `sdftrack batch` and of the Python Ray
//!   driver: tracks it and writes `NAME.json` (the frames, as `track --json` writes them, the
//!   first box, the final code) and, when asked, `NAME.ply` (the final shape, object frame,
//!   metres, meshed as `eval` meshes it for its shape scores) through
//!   the output rules of [`crate::output`], the JSON last, so a result file that exists is
//!   complete. An entry whose result file exists with the same settings is skipped.
//! - [`load_results`]: the finished result files of an output folder, back as [`TrackRun`]s
//!   that score exactly as the runs that wrote them (`sdftrack eval --results`).

use crate::eval::{score_run, TrackletScore};
use crate::log::{read_tracklet_file, ReadOptions, Tracklet};
use crate::model_io::{
    blob_crc, load_default, parse_any_model, read_model_file, AnyModel, DEFAULT_MODEL,
    DEFAULT_QMODEL,
};
use crate::output::{check_input, Staged};
use crate::pipeline::{track, TrackOptions, TrackRun, TrackedFrame};
use crate::results::frame_json;
use crate::shape::Mesh;
use crate::shape_eval::tracked_mesh;
use crate::shape_eval::ScoredShape;
use anyhow::{bail, Context};
use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_core::track::{FrameResult, Health, TrackerConfig};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The `format` of a tracklet's result file.
pub const RESULT_FORMAT: &str = "sdftrack.batch.tracklet/1";
/// The `format` of a shard's summary file.
pub const SUMMARY_FORMAT: &str = "sdftrack.batch.summary/1";

/// How a manifest entry's tracker starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// The log's box of "target", else the first box of the first scan (as `sdftrack track`).
    Default,
    /// The log's first box of this track id (`--track-id`).
    TrackId(String),
    /// A first box given in the manifest (`--init`).
    Init(BoundingBox),
}

/// One line of a manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Position among the manifest's entries (0-based; comments and blank lines not counted).
    pub index: usize,
    /// The manifest line it came from (1-based).
    pub line: usize,
    /// The log as the manifest names it.
    pub log: String,
    /// The log's path: `log` resolved against the manifest's folder.
    pub log_path: PathBuf,
    /// The second field as written ("" when there is none).
    pub spec: String,
    /// What the spec says.
    pub start: Start,
}

impl Entry {
    /// An entry from its parts (as a manifest line gives them); `base` is the manifest's
    /// folder. The error says what is wrong with the spec.
    pub fn new(
        index: usize,
        line: usize,
        log: &str,
        spec: &str,
        base: &Path,
    ) -> Result<Self, String> {
        if log.is_empty() {
            return Err("no log file named".into());
        }
        let start = if spec.is_empty() {
            Start::Default
        } else if let Some(b) = spec.strip_prefix("init=") {
            Start::Init(parse_box(b).map_err(|e| format!("init={b}: {e}"))?)
        } else {
            Start::TrackId(spec.to_string())
        };
        Ok(Self {
            index,
            line,
            log: log.to_string(),
            log_path: base.join(log),
            spec: spec.to_string(),
            start,
        })
    }

    /// The stem of this entry's output files: the entry index (5 digits at least) and the
    /// log's file stem, with anything but letters, digits, `.`, `_` and `-` replaced by `_`.
    pub fn output_name(&self) -> String {
        let stem = Path::new(&self.log)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let clean: String = stem
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        format!("{:05}-{clean}", self.index)
    }

    /// The track id and first box options this entry tracks with.
    fn track_options(&self, config: TrackerConfig) -> TrackOptions {
        let (track_id, init) = match &self.start {
            Start::Default => (None, None),
            Start::TrackId(id) => (Some(id.clone()), None),
            Start::Init(b) => (None, Some(*b)),
        };
        TrackOptions {
            config,
            track_id,
            init,
            keep_points: false,
            ..TrackOptions::default()
        }
    }

    /// The entry as its result file records it.
    fn json(&self) -> Value {
        json!({"index": self.index, "line": self.line, "log": self.log, "spec": self.spec})
    }
}

/// Parses `x,y,z,yaw,l,w,h` as `--init` does: seven finite numbers, positive sizes.
pub fn parse_box(s: &str) -> Result<BoundingBox, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .map_err(|_| format!("{x:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    let [x, y, z, yaw, l, w, h] = v[..] else {
        return Err(format!(
            "expected 7 values x,y,z,yaw,l,w,h, got {}",
            v.len()
        ));
    };
    if !(l > 0.0 && w > 0.0 && h > 0.0) || v.iter().any(|a| !a.is_finite()) {
        return Err("sizes must be positive and all values finite".into());
    }
    let b = BoundingBox::new(Pose::new(x, y, z, yaw), l, w, h);
    // The same check as boxes from the log get (a huge size can overflow once scaled).
    crate::pipeline::check_box(&b)?;
    Ok(b)
}

/// A parsed manifest.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// The manifest file.
    pub path: PathBuf,
    /// Its entries in order.
    pub entries: Vec<Entry>,
}

/// Parses a manifest's text; `base` is the folder logs are relative to, `shown` names the
/// manifest in errors. Each non-blank line that does not start with `#` is an entry: the log,
/// then optionally a tab and a track id or `init=x,y,z,yaw,l,w,h`.
pub fn parse_manifest(text: &str, base: &Path, shown: &str) -> anyhow::Result<Vec<Entry>> {
    let mut entries = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim_end_matches('\r');
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        let mut fields = line.split('\t');
        let log = fields.next().unwrap_or("").trim();
        let spec = fields.next().unwrap_or("").trim();
        if let Some(extra) = fields.next() {
            bail!(
                "{shown} line {}: more than two tab-separated fields (the third is {extra:?}); a line is LOG, or LOG<TAB>TRACK_ID, or LOG<TAB>init=x,y,z,yaw,l,w,h",
                i + 1
            );
        }
        let e = Entry::new(entries.len(), i + 1, log, spec, base)
            .map_err(|why| anyhow::anyhow!("{shown} line {}: {why}", i + 1))?;
        entries.push(e);
    }
    if entries.is_empty() {
        bail!("{shown}: the manifest lists no tracklets (one log per line, # for comments)");
    }
    Ok(entries)
}

/// Reads a manifest file (see [`parse_manifest`]).
pub fn read_manifest(path: &Path) -> anyhow::Result<Manifest> {
    check_input("", path)?;
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the manifest", path.display()))?;
    let base = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let entries = parse_manifest(&text, &base, &path.display().to_string())?;
    Ok(Manifest {
        path: path.to_path_buf(),
        entries,
    })
}

/// One shard of a manifest: `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard (0-based).
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Self { index: 0, count: 1 }
    }
}

impl Shard {
    /// Parses `I/N` (0 <= I < N), as Slurm's `$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`
    /// or a Kubernetes indexed Job's `$JOB_COMPLETION_INDEX/N` give it.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected I/N, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: {i:?} is not a whole number"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: {n:?} is not a whole number"))?;
        if count == 0 || index >= count {
            return Err(format!(
                "{s:?}: the shard index must be from 0 to N-1 (N = {count})"
            ));
        }
        Ok(Self { index, count })
    }

    /// Whether entry `k` belongs to this shard.
    pub fn contains(&self, k: usize) -> bool {
        k % self.count.max(1) == self.index
    }

    /// The summary file of this shard.
    pub fn summary_name(&self) -> String {
        format!("summary-{}-of-{}.json", self.index, self.count)
    }
}

/// Which solver preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// Levenberg-Marquardt with IRLS weights.
    #[default]
    Fast,
    /// SGD as the paper.
    Paper,
    /// `fast` with about a third of its decoder work, for a microcontroller.
    Embedded,
}

impl Preset {
    /// Parses "fast", "paper" or "embedded".
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "fast" => Ok(Self::Fast),
            "paper" => Ok(Self::Paper),
            "embedded" => Ok(Self::Embedded),
            _ => Err(format!(
                "preset {s:?}: expected \"fast\", \"paper\" or \"embedded\""
            )),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fast => "fast",
            Self::Paper => "paper",
            Self::Embedded => "embedded",
        }
    }
}

/// The tracker flags of `sdftrack track`/`batch` (`--preset` and the ablation switches).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TrackerFlags {
    /// `--preset`.
    pub preset: Preset,
    /// `--no-shape-loss`.
    pub no_shape_loss: bool,
    /// `--no-chamfer`.
    pub no_chamfer: bool,
    /// `--no-regulariser`.
    pub no_regulariser: bool,
    /// `--adapt-frames N`.
    pub adapt_frames: Option<u32>,
}

impl TrackerFlags {
    /// The tracker configuration these flags describe.
    pub fn config(&self) -> TrackerConfig {
        let mut c = match self.preset {
            Preset::Fast => TrackerConfig::fast(),
            Preset::Paper => TrackerConfig::paper(),
            Preset::Embedded => TrackerConfig::embedded(),
        };
        c.use_shape_loss = !self.no_shape_loss;
        c.use_chamfer = !self.no_chamfer;
        c.use_regulariser = !self.no_regulariser;
        if let Some(n) = self.adapt_frames {
            c.adapt_frames = n;
        }
        c
    }

    /// The flags as a command line would give them, e.g. "fast" or "paper --no-chamfer".
    pub fn label(&self) -> String {
        let mut s = self.preset.name().to_string();
        for (on, flag) in [
            (self.no_shape_loss, " --no-shape-loss"),
            (self.no_chamfer, " --no-chamfer"),
            (self.no_regulariser, " --no-regulariser"),
        ] {
            if on {
                s.push_str(flag);
            }
        }
        if let Some(n) = self.adapt_frames {
            s.push_str(&format!(" --adapt-frames {n}"));
        }
        s
    }
}

/// Everything that decides a batch's outputs besides the manifest.
#[derive(Debug, Clone, Default)]
pub struct Settings {
    /// Tracker flags.
    pub tracker: TrackerFlags,
    /// A model file instead of the shipped f32 one (f32 or int8).
    pub model: Option<PathBuf>,
    /// `--points-topic`.
    pub points_topic: Option<String>,
    /// `--boxes-topic`.
    pub boxes_topic: Option<String>,
    /// Write each tracklet's final shape as `NAME.ply`.
    pub mesh: bool,
}

/// A loaded model with the CRC-32 that names it in the outputs.
#[derive(Debug)]
pub struct BatchModel {
    /// The model.
    pub model: AnyModel,
    /// Its blob's CRC-32.
    pub crc: u32,
}

impl BatchModel {
    /// The model of `path` (either number format), or the shipped f32 model. Errors name the
    /// file.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        Ok(match path {
            Some(p) => {
                check_input("--model", p)?;
                let (model, bytes) = read_model_file(p, parse_any_model)?;
                Self {
                    model,
                    crc: blob_crc(&bytes),
                }
            }
            None => Self {
                model: AnyModel::F32(load_default()),
                crc: blob_crc(DEFAULT_MODEL),
            },
        })
    }

    /// The shipped model (f32 or int8) whose CRC-32 is `crc`, if any.
    pub fn shipped_with_crc(crc: u32) -> Option<Self> {
        if crc == blob_crc(DEFAULT_MODEL) {
            Some(Self {
                model: AnyModel::F32(load_default()),
                crc,
            })
        } else if crc == blob_crc(DEFAULT_QMODEL) {
            Some(Self {
                model: AnyModel::Int8(crate::model_io::load_default_qmodel()),
                crc,
            })
        } else {
            None
        }
    }
}

/// What one entry's run came to.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Its result file was there already (nothing done).
    pub skipped: bool,
    /// Frames tracked (0 when skipped).
    pub frames: usize,
    /// Tracking wall time (s; 0 when skipped).
    pub seconds: f64,
    /// Warnings of the run (as `sdftrack track` prints them).
    pub warnings: Vec<String>,
}

/// Whether an entry's outputs are finished.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Status {
    /// No result file yet.
    Pending,
    /// A result file for this entry and these settings.
    Complete,
    /// A result file that belongs to another entry or other settings: what differs.
    Conflict(String),
}

/// The paths of an entry's outputs in `outdir`: (result JSON, mesh PLY).
pub fn output_paths(entry: &Entry, outdir: &Path) -> (PathBuf, PathBuf) {
    let name = entry.output_name();
    (
        outdir.join(format!("{name}.json")),
        outdir.join(format!("{name}.ply")),
    )
}

/// The settings string a result file records (the tracker configuration in full).
fn settings_string(config: &TrackerConfig) -> String {
    format!("{config:?}")
}

/// Whether `entry`'s result file in `outdir` is there and was made with these settings.
pub fn status(entry: &Entry, outdir: &Path, settings: &Settings, model_crc: u32) -> Status {
    let (json_path, _) = output_paths(entry, outdir);
    let text = match std::fs::read_to_string(&json_path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Status::Pending,
        Err(e) => return Status::Conflict(format!("cannot read it: {e}")),
    };
    let v: Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => return Status::Conflict(format!("not a result file ({e})")),
    };
    if v["format"] != RESULT_FORMAT {
        return Status::Conflict(format!("not a result file (format {})", v["format"]));
    }
    let mut differs = Vec::new();
    let e = &v["entry"];
    if e["log"] != entry.log.as_str() || e["spec"] != entry.spec.as_str() {
        differs.push(format!(
            "it is for {} {}, the manifest's entry {} is {} {}",
            e["log"],
            e["spec"],
            entry.index,
            json!(entry.log),
            json!(entry.spec)
        ));
    }
    if v["settings"] != settings_string(&settings.tracker.config()).as_str() {
        differs.push(format!(
            "tracked with other settings ({})",
            v["label"].as_str().unwrap_or("?")
        ));
    }
    if v["model_crc32"] != format!("{model_crc:08x}").as_str() {
        differs.push(format!(
            "tracked with model {}, this run's is {model_crc:08x}",
            v["model_crc32"]
        ));
    }
    if v["mesh"].is_string() != settings.mesh {
        differs.push(if settings.mesh {
            "written without a mesh (this run has --mesh)".to_string()
        } else {
            "written with a mesh (--mesh)".to_string()
        });
    }
    if differs.is_empty() {
        Status::Complete
    } else {
        Status::Conflict(differs.join("; "))
    }
}

/// Checks every entry of `entries` for a result file of another entry or other settings, and
/// returns the entries still to do. The error lists the first conflicts.
pub fn pending<'a>(
    entries: impl IntoIterator<Item = &'a Entry>,
    outdir: &Path,
    settings: &Settings,
    model_crc: u32,
) -> anyhow::Result<(Vec<&'a Entry>, usize)> {
    let mut todo = Vec::new();
    let mut done = 0usize;
    let mut conflicts = Vec::new();
    for e in entries {
        match status(e, outdir, settings, model_crc) {
            Status::Pending => todo.push(e),
            Status::Complete => done += 1,
            Status::Conflict(why) => {
                conflicts.push(format!("{}: {why}", output_paths(e, outdir).0.display()))
            }
        }
    }
    if !conflicts.is_empty() {
        let n = conflicts.len();
        conflicts.truncate(3);
        bail!(
            "{n} result file(s) in {} belong to another manifest or other settings, e.g. {}; give another output folder, or remove them to track those entries again",
            outdir.display(),
            conflicts.join(" | ")
        );
    }
    Ok((todo, done))
}

/// Creates the output folder (and its parents) if needed; refuses a path that is not a folder.
pub fn prepare_outdir(outdir: &Path) -> anyhow::Result<()> {
    if outdir.as_os_str().is_empty() || outdir.as_os_str() == "-" {
        bail!("-o {}: the output must be a folder", outdir.display());
    }
    match std::fs::metadata(outdir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => bail!(
            "-o {}: is not a folder (batch outputs go into a folder)",
            outdir.display()
        ),
        Err(_) => std::fs::create_dir_all(outdir)
            .with_context(|| format!("-o {}: cannot create the folder", outdir.display())),
    }
}

/// Removes the temporary files a killed run left beside `target` (`.NAME.tmpPID-N`,
/// `.NAME.bakPID-N`). Only called for entries of this run's own shard, which no other run
/// writes.
fn remove_stale_temporaries(target: &Path) {
    let (Some(dir), Some(name)) = (target.parent(), target.file_name()) else {
        return;
    };
    let name = name.to_string_lossy();
    let prefixes = [format!(".{name}.tmp"), format!(".{name}.bak")];
    let Ok(list) = std::fs::read_dir(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    }) else {
        return;
    };
    for f in list.flatten() {
        let n = f.file_name().to_string_lossy().into_owned();
        let ours = prefixes.iter().any(|p| {
            n.strip_prefix(p.as_str()).is_some_and(|rest| {
                !rest.is_empty() && rest.chars().all(|c| c.is_ascii_digit() || c == '-')
            })
        });
        if ours && f.file_type().is_ok_and(|t| t.is_file()) {
            let _ = std::fs::remove_file(f.path());
        }
    }
}

fn box_json(b: &BoundingBox) -> Value {
    json!({"x": b.pose.x, "y": b.pose.y, "z": b.pose.z, "yaw": b.pose.yaw, "l": b.l, "w": b.w, "h": b.h})
}

/// The result file's JSON of a run.
#[allow(clippy::too_many_arguments)]
fn result_json(
    entry: &Entry,
    entries: usize,
    log_path: &Path,
    run: &TrackRun,
    settings: &Settings,
    model_crc: u32,
    mesh_file: Option<&str>,
    warnings: &[String],
) -> Value {
    json!({
        "format": RESULT_FORMAT,
        "entry": entry.json(),
        "manifest_entries": entries,
        "log_path": log_path.display().to_string(),
        "points_topic": settings.points_topic,
        "boxes_topic": settings.boxes_topic,
        "track_id": run.track_id,
        "first_box": box_json(&run.first_box),
        "model_crc32": format!("{model_crc:08x}"),
        "label": settings.tracker.label(),
        "settings": settings_string(&settings.tracker.config()),
        "mesh": mesh_file,
        "model_scale": run.model_scale,
        "final_code": run.final_code(),
        "frames": (0..run.frames.len()).map(|i| frame_json(run, i)).collect::<Vec<_>>(),
        "warnings": warnings,
        "seconds": run.seconds,
    })
}

fn track_any(
    model: &AnyModel,
    log: &Tracklet,
    opts: &TrackOptions,
) -> Result<TrackRun, crate::pipeline::TrackError> {
    match model {
        AnyModel::F32(m) => track(&**m, log, opts),
        AnyModel::Int8(q) => track(&**q, log, opts),
        AnyModel::DeviceF32(m) => track(&**m, log, opts),
        AnyModel::DeviceInt8(q) => track(&**q, log, opts),
    }
}

fn mesh_any(model: &AnyModel, run: &TrackRun) -> Option<Mesh> {
    let size = [run.first_box.l, run.first_box.w, run.first_box.h];
    match model {
        AnyModel::F32(m) => tracked_mesh(&**m, run.final_code(), size, run.model_scale),
        AnyModel::Int8(q) => tracked_mesh(&**q, run.final_code(), size, run.model_scale),
        AnyModel::DeviceF32(m) => tracked_mesh(&**m, run.final_code(), size, run.model_scale),
        AnyModel::DeviceInt8(q) => tracked_mesh(&**q, run.final_code(), size, run.model_scale),
    }
}

/// Tracks one entry and writes its outputs into `outdir` (which must exist), unless its
/// result file is there already. `entries` is the manifest's entry count (recorded, so
/// `eval --results` can say how much is finished). Errors name the log.
pub fn run_entry(
    entry: &Entry,
    entries: usize,
    outdir: &Path,
    settings: &Settings,
    model: &BatchModel,
) -> anyhow::Result<Outcome> {
    match status(entry, outdir, settings, model.crc) {
        Status::Complete => {
            return Ok(Outcome {
                skipped: true,
                frames: 0,
                seconds: 0.0,
                warnings: Vec::new(),
            })
        }
        Status::Conflict(why) => bail!("{}: {why}", output_paths(entry, outdir).0.display()),
        Status::Pending => {}
    }
    let log_path = &entry.log_path;
    let shown = log_path.display().to_string();
    check_input("", log_path)?;
    let (json_path, ply_path) = output_paths(entry, outdir);
    remove_stale_temporaries(&json_path);
    remove_stale_temporaries(&ply_path);
    let mut inputs = vec![("", log_path.as_path())];
    if let Some(m) = settings.model.as_deref() {
        inputs.push(("--model", m));
    }
    // The result file comes last: it is renamed into place after the mesh, so its presence
    // means the entry is complete.
    let mut outputs = Vec::new();
    if settings.mesh {
        outputs.push(("-o", ply_path.as_path()));
    }
    outputs.push(("-o", json_path.as_path()));
    let staged = Staged::prepare(&inputs, &outputs)?;
    let opts = ReadOptions {
        points_topic: settings.points_topic.clone(),
        boxes_topic: settings.boxes_topic.clone(),
        track_id: match &entry.start {
            Start::TrackId(id) => Some(id.clone()),
            _ => None,
        },
    };
    let log = read_tracklet_file(log_path, &opts)?;
    let run = track_any(
        &model.model,
        &log,
        &entry.track_options(settings.tracker.config()),
    )
    .with_context(|| shown.clone())?;
    let mut warnings = run.warnings();
    let mesh_file = if settings.mesh {
        let mesh = mesh_any(&model.model, &run).unwrap_or_else(|| {
            warnings.push("the final shape code is not finite: the mesh file is empty".into());
            Mesh::default()
        });
        mesh.write_ply(staged.temp_path(0))
            .map_err(|e| anyhow::anyhow!("{}: {e}", ply_path.display()))?;
        ply_path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
    } else {
        None
    };
    // Absolute, so `eval --results` finds the log from anywhere (and every driver writes the
    // same file whatever its working folder).
    let canonical = std::fs::canonicalize(log_path).unwrap_or_else(|_| log_path.clone());
    let v = result_json(
        entry,
        entries,
        &canonical,
        &run,
        settings,
        model.crc,
        mesh_file.as_deref(),
        &warnings,
    );
    let mut text = serde_json::to_string_pretty(&v)?;
    text.push('\n');
    let json_temp = staged.temp_path(staged.len() - 1).to_path_buf();
    std::fs::write(&json_temp, text.as_bytes())
        .with_context(|| format!("{}: cannot write", json_path.display()))?;
    staged.commit()?;
    Ok(Outcome {
        skipped: false,
        frames: run.frames.len(),
        seconds: run.seconds,
        warnings,
    })
}

/// A finished result file read back.
#[derive(Debug, Clone)]
pub struct LoadedResult {
    /// The result file.
    pub path: PathBuf,
    /// The manifest entry's index.
    pub index: usize,
    /// The log's file name (the tracklet's name in reports).
    pub name: String,
    /// The log the run tracked.
    pub log_path: PathBuf,
    /// The topics it was read with.
    pub read: ReadOptions,
    /// The manifest's entry count.
    pub manifest_entries: usize,
    /// The flags label ("fast", ...).
    pub label: String,
    /// The settings string.
    pub settings: String,
    /// The model's CRC-32.
    pub model_crc: u32,
    /// The run, as far as scoring needs it: every frame's result, the final code (on the
    /// last frame), the first box, the model scale and the tracking time. No history or
    /// object points.
    pub run: TrackRun,
}

fn f32_of(v: &Value, what: &str) -> Result<f32, String> {
    // f32 values were written widened to f64, so the narrowing is exact.
    v.as_f64()
        .map(|x| x as f32)
        .ok_or_else(|| format!("{what} is not a number"))
}

/// One frame of a result file. A frame with a non-finite pose has neither pose nor size in
/// the JSON: its pose reads back as NaN and its size as the first box's (the tracker keeps the
/// first frame's size throughout).
fn frame_of(
    v: &Value,
    code: Option<Vec<f32>>,
    first: &BoundingBox,
) -> Result<TrackedFrame, String> {
    let num = |k: &str, sub: &str| -> Result<f32, String> {
        match v.get(k) {
            None if k == "size" => Ok(match sub {
                "l" => first.l,
                "w" => first.w,
                _ => first.h,
            }),
            None => Ok(f32::NAN),
            Some(o) => f32_of(&o[sub], &format!("{k}.{sub}")),
        }
    };
    let pose = Pose::new(
        num("pose", "x")?,
        num("pose", "y")?,
        num("pose", "z")?,
        num("pose", "yaw")?,
    );
    let bbox = BoundingBox::new(
        pose,
        num("size", "l")?,
        num("size", "w")?,
        num("size", "h")?,
    );
    let int = |k: &str| {
        v[k].as_u64()
            .ok_or_else(|| format!("{k} is not a whole number"))
    };
    let loss = |k: &str| v.get(k).map_or(Ok(f32::NAN), |x| f32_of(x, k));
    let health = match v["health"].as_str() {
        Some("Ok") => Health::Ok,
        Some("FewPoints") => Health::FewPoints,
        Some("NoPoints") => Health::NoPoints,
        Some("Lost") | Some("NonFinite") => Health::Lost,
        Some("Unexplained") => Health::Unexplained,
        other => return Err(format!("health {other:?} is not one the tracker reports")),
    };
    Ok(TrackedFrame {
        time_ns: int("time_ns")?,
        result: FrameResult {
            pose,
            bbox,
            points_used: int("points_used")?.min(u64::from(u16::MAX)) as u16,
            points_in_crop: int("points_in_crop")?.min(u64::from(u32::MAX)) as u32,
            invalid_points: int("invalid_points")?.min(u64::from(u32::MAX)) as u32,
            sdf_loss: loss("sdf_loss")?,
            chamfer_loss: loss("chamfer_loss")?,
            iterations: int("iterations")?.min(u64::from(u16::MAX)) as u16,
            shape_updated: v["shape_updated"].as_bool().unwrap_or(false),
            health,
        },
        object_points: Vec::new(),
        code: code.unwrap_or_default(),
    })
}

/// Parses one result file's JSON.
pub fn parse_result(v: &Value, path: &Path) -> Result<LoadedResult, String> {
    if v["format"] != RESULT_FORMAT {
        return Err(format!("not a result file (format {})", v["format"]));
    }
    let s = |k: &str| {
        v[k].as_str()
            .map(str::to_string)
            .ok_or_else(|| format!("{k} missing"))
    };
    let code: Vec<f32> = v["final_code"]
        .as_array()
        .ok_or("final_code missing")?
        .iter()
        .map(|x| f32_of(x, "final_code"))
        .collect::<Result<_, _>>()?;
    let b = &v["first_box"];
    let g = |k: &str| f32_of(&b[k], &format!("first_box.{k}"));
    let first_box = BoundingBox::new(
        Pose::new(g("x")?, g("y")?, g("z")?, g("yaw")?),
        g("l")?,
        g("w")?,
        g("h")?,
    );
    let frames_v = v["frames"].as_array().ok_or("frames missing")?;
    let mut frames = Vec::with_capacity(frames_v.len());
    for (i, f) in frames_v.iter().enumerate() {
        let last = i + 1 == frames_v.len();
        frames.push(
            frame_of(f, last.then(|| code.clone()), &first_box)
                .map_err(|e| format!("frame {i}: {e}"))?,
        );
    }
    let log_path = PathBuf::from(s("log_path")?);
    let model_crc =
        u32::from_str_radix(&s("model_crc32")?, 16).map_err(|_| "model_crc32 is not hex")?;
    Ok(LoadedResult {
        path: path.to_path_buf(),
        index: v["entry"]["index"].as_u64().ok_or("entry.index missing")? as usize,
        name: log_path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        log_path,
        read: ReadOptions {
            points_topic: v["points_topic"].as_str().map(str::to_string),
            boxes_topic: v["boxes_topic"].as_str().map(str::to_string),
            track_id: None,
        },
        manifest_entries: v["manifest_entries"].as_u64().unwrap_or(0) as usize,
        label: s("label")?,
        settings: s("settings")?,
        model_crc,
        run: TrackRun {
            track_id: s("track_id")?,
            first_box,
            // The scan of the first frame (0 unless the track entered the log later).
            first_scan: v["frames"][0]["frame"].as_u64().unwrap_or(0) as usize,
            frames,
            history: Vec::new(),
            model_scale: f32_of(&v["model_scale"], "model_scale")?,
            seconds: v["seconds"].as_f64().unwrap_or(0.0),
        },
    })
}

/// Every finished result file of `outdir`, in manifest order. All must share the settings and
/// the model (the error names two that differ); result files of no entry are an error too.
pub fn load_results(outdir: &Path) -> anyhow::Result<Vec<LoadedResult>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(outdir)
        .with_context(|| format!("--results {}: cannot read the folder", outdir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| is_result_name(&n.to_string_lossy()))
        })
        .collect();
    files.sort();
    let mut out: Vec<LoadedResult> = Vec::new();
    for p in files {
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("{}: cannot read", p.display()))?;
        let v: Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a result file", p.display()))?;
        let r = parse_result(&v, &p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        if let Some(first) = out.first() {
            if first.settings != r.settings || first.model_crc != r.model_crc {
                bail!(
                    "--results {}: {} ({}, model {:08x}) and {} ({}, model {:08x}) were tracked differently; score one setting at a time",
                    outdir.display(),
                    first.path.display(),
                    first.label,
                    first.model_crc,
                    r.path.display(),
                    r.label,
                    r.model_crc
                );
            }
        }
        out.push(r);
    }
    if out.is_empty() {
        bail!(
            "--results {}: no finished result files (NNNNN-NAME.json from sdftrack batch)",
            outdir.display()
        );
    }
    out.sort_by_key(|r| r.index);
    if let Some(w) = out.windows(2).find(|w| w[0].index == w[1].index) {
        bail!(
            "--results {}: {} and {} are both entry {}",
            outdir.display(),
            w[0].path.display(),
            w[1].path.display(),
            w[0].index
        );
    }
    Ok(out)
}

/// Scores a loaded result against its log's ground truth, as `sdftrack eval` scores the run
/// that wrote it (`index` is its place among the scored results). With `shape` the final
/// code is meshed with `model` (the model that tracked it) and scored too.
pub fn score_result(
    index: usize,
    r: &LoadedResult,
    log: &Tracklet,
    model: &AnyModel,
    shape: bool,
) -> TrackletScore {
    let shape = shape.then_some(ScoredShape::Decoder);
    match model {
        AnyModel::F32(m) => score_run(index, log, &r.run, &**m, shape),
        AnyModel::Int8(q) => score_run(index, log, &r.run, &**q, shape),
        AnyModel::DeviceF32(m) => score_run(index, log, &r.run, &**m, shape),
        AnyModel::DeviceInt8(q) => score_run(index, log, &r.run, &**q, shape),
    }
}

/// Reads a result's log with the topics the batch read it with (all boxes kept: scoring
/// needs the truth of the tracked id).
pub fn read_result_log(r: &LoadedResult) -> anyhow::Result<Tracklet> {
    Ok(read_tracklet_file(&r.log_path, &r.read)?)
}

/// Whether a file name is a result file's: `NNNNN-NAME.json` (five digits or more).
fn is_result_name(name: &str) -> bool {
    let digits = name.bytes().take_while(u8::is_ascii_digit).count();
    digits >= 5 && name.as_bytes().get(digits) == Some(&b'-') && name.ends_with(".json")
}

/// A failed entry of a shard.
#[derive(Debug, Clone)]
pub struct Failure {
    /// The entry.
    pub index: usize,
    /// Its log as the manifest names it.
    pub log: String,
    /// The error, as the CLI prints it.
    pub error: String,
}

/// What a shard's run came to (its summary file).
#[derive(Debug, Clone)]
pub struct ShardReport {
    /// The shard.
    pub shard: Shard,
    /// Entries of the shard.
    pub entries: usize,
    /// Entries whose results were there before the run.
    pub already_complete: usize,
    /// Entries tracked by this run.
    pub tracked: usize,
    /// Entries that failed (tracked again by the next run).
    pub failed: Vec<Failure>,
    /// Frames tracked by this run.
    pub frames: usize,
    /// Sum of the tracklets' tracking times (s).
    pub tracking_seconds: f64,
    /// Wall time of the run (s).
    pub wall_seconds: f64,
    /// Worker threads.
    pub threads: usize,
}

impl ShardReport {
    /// The summary file's JSON (`driver` names what ran it).
    pub fn json(
        &self,
        manifest: &Path,
        settings: &Settings,
        model_crc: u32,
        driver: &str,
    ) -> Value {
        json!({
            "format": SUMMARY_FORMAT,
            "driver": driver,
            "version": env!("CARGO_PKG_VERSION"),
            "manifest": manifest.display().to_string(),
            "shard": {"index": self.shard.index, "count": self.shard.count},
            "entries": self.entries,
            "already_complete": self.already_complete,
            "tracked": self.tracked,
            "failed": self.failed.iter().map(|f| json!({"index": f.index, "log": f.log, "error": f.error})).collect::<Vec<_>>(),
            "frames": self.frames,
            "tracking_seconds": self.tracking_seconds,
            "wall_seconds": self.wall_seconds,
            "frames_per_second": if self.wall_seconds > 0.0 { self.frames as f64 / self.wall_seconds } else { 0.0 },
            "threads": self.threads,
            "label": settings.tracker.label(),
            "settings": settings_string(&settings.tracker.config()),
            "model_crc32": format!("{model_crc:08x}"),
            "mesh": settings.mesh,
        })
    }
}

/// Runs the entries of `shard` that are not finished, in parallel on rayon's pool, calling
/// `done` as each one ends. Refuses, before any work, an output folder holding result files of
/// another manifest or other settings. A failed entry does not stop the others.
pub fn run_shard(
    manifest: &Manifest,
    outdir: &Path,
    shard: Shard,
    settings: &Settings,
    model: &BatchModel,
    done: &(dyn Fn(&Entry, &anyhow::Result<Outcome>) + Sync),
) -> anyhow::Result<ShardReport> {
    use rayon::prelude::*;
    use std::sync::Mutex;
    let started = std::time::Instant::now();
    prepare_outdir(outdir)?;
    let mine: Vec<&Entry> = manifest
        .entries
        .iter()
        .filter(|e| shard.contains(e.index))
        .collect();
    let (todo, already) = pending(mine.iter().copied(), outdir, settings, model.crc)?;
    let n = manifest.entries.len();
    let results: Mutex<Vec<(usize, anyhow::Result<Outcome>)>> = Mutex::new(Vec::new());
    todo.par_iter().for_each(|e| {
        let r = run_entry(e, n, outdir, settings, model);
        done(e, &r);
        if let Ok(mut v) = results.lock() {
            v.push((e.index, r));
        }
    });
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|(i, _)| *i);
    let mut report = ShardReport {
        shard,
        entries: mine.len(),
        already_complete: already,
        tracked: 0,
        failed: Vec::new(),
        frames: 0,
        tracking_seconds: 0.0,
        wall_seconds: 0.0,
        threads: rayon::current_num_threads(),
    };
    for (i, r) in results {
        match r {
            Ok(o) if o.skipped => report.already_complete += 1,
            Ok(o) => {
                report.tracked += 1;
                report.frames += o.frames;
                report.tracking_seconds += o.seconds;
            }
            Err(e) => report.failed.push(Failure {
                index: i,
                log: manifest
                    .entries
                    .get(i)
                    .map(|e| e.log.clone())
                    .unwrap_or_default(),
                error: format!("{e:#}"),
            }),
        }
    }
    report.wall_seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

/// Writes a summary file into `outdir` through the output rules (atomically).
pub fn write_summary(outdir: &Path, name: &str, v: &Value) -> anyhow::Result<PathBuf> {
    let path = outdir.join(name);
    let staged = Staged::prepare(&[], &[("-o", path.as_path())])?;
    let mut text = serde_json::to_string_pretty(v)?;
    text.push('\n');
    std::fs::write(staged.temp_path(0), text.as_bytes())
        .with_context(|| format!("{}: cannot write", path.display()))?;
    staged.commit()?;
    Ok(path)
}

#[cfg(test)]
mod tests;
