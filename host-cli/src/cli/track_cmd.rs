//! `sdftrack track`: one log in, the tracked boxes, shapes and points out.
//!
//! The log is read one scan at a time ([`LogReader`]): every track (one, or each id of the log
//! with `--all-tracks`, each over its own span from its first box to its last) is stepped on a
//! scan, the scan's outputs are written, and the scan is dropped, so memory stays flat in the
//! log's length. The per-frame JSON lines are spooled to temporary files (one per track) and
//! assembled at the end. `--whole-log` reads the whole log into memory first and tracks each
//! id in turn, as before the streaming reader; both give the same bits.
//!
//! Shapes are meshed on a thread of their own ([`OutputLog`]): the tracker hands each frame's
//! code over and goes on; a mesh is built only when the surface moved
//! ([`ShapeCadence`](sdftrack::shape_log::ShapeCadence)) and written, at the log time of its
//! scan, [`MESH_LAG`] scans later (waiting for it then if need be), so the output's bytes do
//! not depend on how fast the mesher ran.

use super::args::TrackArgs;
use super::model_arg::load_model;
use super::output::{check_input, Scratch, Staged};
use super::progress::bar;
use anyhow::{bail, Context};
use rayon::prelude::*;
use sdftrack::accel::HostDecoder;
use sdftrack::log::{
    read_tracklet_file, BoxUpdate, Compression, LogReader, LogWriter, Marker, MarkerKind,
    ReadOptions, Ros2Distro, Scan, TrackBox, Tracklet, Transform,
};
use sdftrack::model_io::blob_crc;
use sdftrack::model_io::{parse_any_model, read_model_file, AnyModel};
use sdftrack::pipeline::{
    all_track_ids_of, track, track_span_of, FrameTally, Stepper, TrackError, TrackOptions,
    TrackRun, TrackSpan, TrackedFrame,
};
use sdftrack::results::{frame_json, frame_record};
use sdftrack::shape_log::{ShapeCadence, ShapeMesh};
use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_core::track::TrackerConfig;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::sync::mpsc;
use std::thread::{Scope, ScopedJoinHandle};
use std::time::Instant;

/// Upper bound of one shape message at the log's mesh resolution (an indexed mesh of a car is
/// ~6000 vertices and ~12000 triangles, about 400 KB of JSON).
const MESH_BYTES_BOUND: u64 = 450_000;

/// Without a terminal (a log file, CI), logs of at least this many scans print a progress line
/// every tenth of the way instead of the bar.
const PROGRESS_LINES_FROM: usize = 500;

const TRACK_COLOR: [f32; 4] = [0.1, 0.9, 0.2, 0.8];
const SHAPE_COLOR: [f32; 4] = [0.3, 0.6, 1.0, 0.6];

/// The log, read one scan at a time or whole.
enum Input {
    Stream(LogReader<'static>),
    Whole(Tracklet),
}

pub fn run(a: TrackArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    // Every check on the paths comes before any work: nothing is read or tracked for an
    // output that could not be written.
    check_input("", &a.input)?;
    let mut inputs = vec![("", a.input.as_path())];
    if let Some(m) = a.tracker.model.path() {
        check_input("--model", m)?;
        inputs.push(("--model", m));
    }
    let mut outputs = vec![("-o", a.output.as_path())];
    let json_file = a.json.as_deref().filter(|p| !super::is_stdout(p));
    if let Some(j) = json_file {
        outputs.push(("--json", j));
    }
    let staged = Staged::prepare(&inputs, &outputs)?;
    let opts = ReadOptions {
        points_topic: a.points_topic.clone(),
        boxes_topic: a.boxes_topic.clone(),
        track_id: a.track_id.clone(),
    };
    let input = if a.whole_log {
        Input::Whole(read_tracklet_file(&a.input, &opts)?)
    } else {
        Input::Stream(LogReader::open(&a.input, &opts)?)
    };
    let prov = Provenance::of_input_file(&a.input)?;
    let timing = Timing {
        started,
        read_seconds: started.elapsed().as_secs_f64(),
    };
    // An int8 model file (from `sdftrack quantize`) tracks with the int8 decoder.
    match a.tracker.model.path() {
        Some(path) => {
            let label = path.display().to_string();
            let (model, bytes) = read_model_file(path, parse_any_model)?;
            let prov = prov.with_model(format!("{label} ({})", model.describe()), blob_crc(&bytes));
            match model {
                AnyModel::Int8(q) => run_with(&a, staged, input, &*q, prov, timing),
                AnyModel::F32(m) => run_with(&a, staged, input, &*m, prov, timing),
                AnyModel::DeviceInt8(q) => run_with(&a, staged, input, &*q, prov, timing),
                AnyModel::DeviceF32(m) => run_with(&a, staged, input, &*m, prov, timing),
            }
        }
        None => {
            let (model, checksum) = load_model(None)?;
            let prov = prov.with_model("shipped f32 model".into(), checksum);
            run_with(&a, staged, input, &*model, prov, timing)
        }
    }
}

/// When the command started and how long opening its input took.
#[derive(Debug, Clone, Copy)]
struct Timing {
    started: Instant,
    read_seconds: f64,
}

/// What an output log records about where it came from (its `sdftrack` metadata record):
/// the input, the model and every setting, so a result can be traced back.
#[derive(Debug, Clone, Default)]
pub struct Provenance {
    /// The input's file name (or what the input was, for the demo).
    pub input: String,
    /// The input file's size and CRC-32 (IEEE, of the whole file).
    pub input_file: Option<(u64, u32)>,
    /// Which model: "shipped f32 model" or the file given.
    pub model: String,
    /// The model blob's CRC-32 (the one it ends with).
    pub model_crc32: u32,
    /// Every setting of the command, by its flag name.
    pub settings: BTreeMap<String, String>,
}

impl Provenance {
    /// The input file's name, size and CRC-32 (read once more, in 1 MiB pieces).
    pub fn of_input_file(path: &std::path::Path) -> anyhow::Result<Provenance> {
        use std::io::Read;
        let mut f = std::fs::File::open(path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        let mut h = crc32fast::Hasher::new();
        let mut buf = vec![0u8; 1 << 20];
        let mut size = 0u64;
        loop {
            let n = f
                .read(&mut buf)
                .with_context(|| format!("{}: cannot read", path.display()))?;
            if n == 0 {
                break;
            }
            h.update(buf.get(..n).unwrap_or(&[]));
            size += n as u64;
        }
        Ok(Provenance {
            input: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            input_file: Some((size, h.finalize())),
            ..Provenance::default()
        })
    }

    fn with_model(mut self, model: String, crc: u32) -> Provenance {
        self.model = model;
        self.model_crc32 = crc;
        self
    }

    /// The metadata record's keys.
    pub fn record(&self, config: &TrackerConfig) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        m.insert("input".to_string(), self.input.clone());
        if let Some((size, crc)) = self.input_file {
            m.insert("input_bytes".to_string(), size.to_string());
            m.insert("input_crc32".to_string(), format!("{crc:08x}"));
        }
        m.insert("model".to_string(), self.model.clone());
        m.insert(
            "model_crc32".to_string(),
            format!("{:08x}", self.model_crc32),
        );
        m.insert("settings".to_string(), format!("{config:?}"));
        for (k, v) in &self.settings {
            m.insert(format!("setting.{k}"), v.clone());
        }
        m.insert(
            "command".to_string(),
            std::env::args().collect::<Vec<_>>().join(" "),
        );
        m
    }
}

/// How the output log is written.
#[derive(Debug, Clone, Copy)]
pub struct OutputOptions {
    /// Copy the input scans and boxes into the output.
    pub copy_inputs: bool,
    /// Chunk compression.
    pub compression: Compression,
    /// Also the ROS 2 markers and transforms, in this distribution's layout.
    pub ros2: Option<Ros2Distro>,
    /// A new shape mesh when the surface moved more than this (model units).
    pub mesh_threshold: f32,
}

/// The settings of a `track` command line, for the metadata record.
fn settings(a: &TrackArgs) -> BTreeMap<String, String> {
    let mut s = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        s.insert(k.to_string(), v);
    };
    put("preset", format!("{:?}", a.tracker.preset).to_lowercase());
    put("track_id", a.track_id.clone().unwrap_or_default());
    put("all_tracks", a.all_tracks.to_string());
    put(
        "init",
        a.init.map_or(String::new(), |b| {
            format!(
                "{},{},{},{},{},{},{}",
                b.pose.x, b.pose.y, b.pose.z, b.pose.yaw, b.l, b.w, b.h
            )
        }),
    );
    put("points_topic", a.points_topic.clone().unwrap_or_default());
    put("boxes_topic", a.boxes_topic.clone().unwrap_or_default());
    put("copy_inputs", a.copy_inputs.to_string());
    put("max_output_mb", a.max_output_mb.to_string());
    put("compression", a.compression.get().name().to_string());
    put("mesh_threshold", a.mesh_threshold.to_string());
    put(
        "ros2",
        if a.ros2 {
            a.ros2_distro.get().name().to_string()
        } else {
            "off".to_string()
        },
    );
    put("no_shape_loss", a.tracker.no_shape_loss.to_string());
    put("no_chamfer", a.tracker.no_chamfer.to_string());
    put("no_regulariser", a.tracker.no_regulariser.to_string());
    put(
        "adapt_frames",
        a.tracker
            .adapt_frames
            .map_or(String::new(), |n| n.to_string()),
    );
    s
}

/// The spans to track: `--track-id` (or the default), or every id of the log with
/// `--all-tracks`, each from its first box to its last.
fn spans_of(
    a: &TrackArgs,
    scans: usize,
    boxes: &[Vec<TrackBox>],
    config: TrackerConfig,
) -> anyhow::Result<Vec<TrackSpan>> {
    let ids: Vec<Option<String>> = if a.all_tracks {
        let ids = all_track_ids_of(boxes);
        if ids.is_empty() {
            bail!(
                "{}: no boxes in the log, nothing to track with --all-tracks",
                a.input.display()
            );
        }
        ids.into_iter().map(Some).collect()
    } else {
        vec![a.track_id.clone()]
    };
    ids.into_iter()
        .map(|id| {
            track_span_of(scans, boxes, &track_options(a, config, id))
                .map_err(|e| match e {
                    TrackError::NoFirstBox => {
                        anyhow::anyhow!("{e}: give one with --init x,y,z,yaw,l,w,h")
                    }
                    e => e.into(),
                })
                .with_context(|| a.input.display().to_string())
        })
        .collect()
}

fn track_options(a: &TrackArgs, config: TrackerConfig, id: Option<String>) -> TrackOptions {
    TrackOptions {
        config,
        track_id: id,
        init: a.init,
        keep_points: true,
        ..TrackOptions::default()
    }
}

/// A decoder the command tracks with: the host's kernels, with a prepared code and scratch
/// the worker threads may hold.
trait TrackDecoder: HostDecoder<Prepared: Sync + Send, Scratch: Send> {}
impl<D: HostDecoder<Prepared: Sync + Send, Scratch: Send>> TrackDecoder for D {}

/// What both tracking paths are given: the arguments, the staged output file, the model, the
/// provenance and the output options.
struct Job<'a, D> {
    args: &'a TrackArgs,
    staged: &'a Staged,
    model: &'a D,
    prov: &'a Provenance,
    out: &'a OutputOptions,
}

fn run_with<D: TrackDecoder>(
    a: &TrackArgs,
    staged: Staged,
    input: Input,
    model: &D,
    mut prov: Provenance,
    timing: Timing,
) -> anyhow::Result<()> {
    prov.settings = settings(a);
    let out = OutputOptions {
        copy_inputs: a.copy_inputs,
        compression: a.compression.get(),
        ros2: a.ros2.then(|| a.ros2_distro.get()),
        mesh_threshold: a.mesh_threshold,
    };
    let job = Job {
        args: a,
        staged: &staged,
        model,
        prov: &prov,
        out: &out,
    };
    let done = match input {
        Input::Stream(reader) => job.streaming(reader)?,
        Input::Whole(log) => job.whole(&log)?,
    };
    let written = std::fs::metadata(staged.temp_path(0)).map_or(0, |m| m.len());
    staged.commit()?;
    if let (Some(spools), None) = (
        done.json,
        a.json.as_deref().filter(|p| !super::is_stdout(p)),
    ) {
        let mut out = std::io::stdout().lock();
        for mut s in spools {
            s.copy_to(&mut out)
                .context("--json -: cannot write to stdout")?;
        }
        out.flush().context("--json -: cannot write to stdout")?;
    }
    for t in &done.tracks {
        for w in t.tally.warnings() {
            eprintln!(
                "sdftrack: warning: {}: track {:?}: {w}",
                a.input.display(),
                t.track_id
            );
        }
        let n = t.frames;
        eprintln!(
            "tracked {:?}: {n} frames (scans {}..={}) in {:.2} s ({:.1} frames/s), {} shape meshes, wrote {}",
            t.track_id,
            t.first_scan,
            (t.first_scan + n).saturating_sub(1),
            t.seconds,
            n as f64 / t.seconds.max(1e-9),
            t.meshes,
            a.output.display()
        );
    }
    let wall = timing.started.elapsed().as_secs_f64();
    let input_bytes = prov.input_file.map_or(0, |(n, _)| n);
    eprintln!(
        "wrote {}: {:.2} MB ({}), {:.1}% of the input's {:.2} MB",
        a.output.display(),
        written as f64 / 1e6,
        out.compression,
        100.0 * written as f64 / (input_bytes.max(1)) as f64,
        input_bytes as f64 / 1e6
    );
    let loop_seconds = done.loop_seconds;
    eprintln!(
        "wall {wall:.2} s = {:.2}x the tracking loop's {loop_seconds:.2} s (reading {:.2} s, writing {:.2} s)",
        wall / loop_seconds.max(1e-9),
        timing.read_seconds + done.read_seconds,
        done.write_seconds
    );
    Ok(())
}

/// What a finished run reports once its outputs are committed.
struct Done {
    tracks: Vec<TrackDone>,
    /// The JSON lines, one spool per track, still to go to stdout (`--json -`).
    json: Option<Vec<Scratch>>,
    /// Wall time of the tracking loop alone (s): the trackers' steps.
    loop_seconds: f64,
    /// Reading and decoding scans after the log was opened (s).
    read_seconds: f64,
    /// Writing the output log and the JSON lines (s).
    write_seconds: f64,
}

struct TrackDone {
    track_id: String,
    first_scan: usize,
    frames: usize,
    seconds: f64,
    tally: FrameTally,
    meshes: usize,
}

/// Fills the JSON output from the spools: into its staged file, or (for `--json -`) keeps
/// them for stdout after the commit.
fn finish_json(
    staged: &Staged,
    spools: Option<Vec<Scratch>>,
) -> anyhow::Result<Option<Vec<Scratch>>> {
    let Some(mut spools) = spools else {
        return Ok(None);
    };
    if staged.len() < 2 {
        return Ok(Some(spools));
    }
    let target = staged.target(1).display().to_string();
    let mut f = std::io::BufWriter::new(staged.file(1)?);
    for s in &mut spools {
        s.copy_to(&mut f)
            .with_context(|| format!("--json {target}: cannot write"))?;
    }
    let file = f
        .into_inner()
        .map_err(|e| anyhow::anyhow!("--json {target}: cannot write: {}", e.error()))?;
    file.sync_all()
        .with_context(|| format!("--json {target}: cannot write"))?;
    Ok(None)
}

/// Prints progress lines where the bar is hidden.
struct Progress {
    total: usize,
    lines: bool,
    next_tenth: usize,
}

impl Progress {
    fn new(total: usize) -> Progress {
        Progress {
            total,
            lines: total >= PROGRESS_LINES_FROM && !std::io::stderr().is_terminal(),
            next_tenth: 1,
        }
    }

    fn frame_done(&mut self, done: usize) {
        while self.lines && self.next_tenth <= 10 && done * 10 >= self.next_tenth * self.total {
            eprintln!(
                "tracking: {done}/{} scans ({}%)",
                self.total,
                self.next_tenth * 10
            );
            self.next_tenth += 1;
        }
    }
}

impl<D: TrackDecoder> Job<'_, D> {
    /// The preset and every track's span, each first box checked and the output's size
    /// bounded before any work.
    fn spans(
        &self,
        scans: usize,
        boxes: &[Vec<TrackBox>],
    ) -> anyhow::Result<(TrackerConfig, Vec<TrackSpan>)> {
        let config = self.args.tracker.config();
        let spans = spans_of(self.args, scans, boxes, config)?;
        check_output_budget(self.args, &spans, &config)?;
        Ok((config, spans))
    }

    /// The streaming path: one pass over the scans, every track stepped on the scans of its span.
    fn streaming(&self, reader: LogReader<'static>) -> anyhow::Result<Done> {
        let (a, staged, model, prov, oo) =
            (self.args, self.staged, self.model, self.prov, self.out);
        let total = reader.len();
        let (config, spans) = self.spans(total, reader.boxes())?;
        // The trackers run on the host's widest kernels (the same bits as the baseline ones).
        let wide = model.wide();
        let mut steppers: Vec<_> = spans
            .iter()
            .map(|s| {
                let o = track_options(a, config, Some(s.track_id.clone()));
                Stepper::new(&wide, s.track_id.clone(), s.first_box, &o).from_scan(s.scans.start)
            })
            .collect();
        let mut spools = match a.json {
            Some(_) => Some(
                (0..steppers.len())
                    .map(|_| staged.scratch(0))
                    .collect::<anyhow::Result<Vec<_>>>()?,
            ),
            None => None,
        };
        let mut read_seconds = 0.0;
        let mut write_seconds = 0.0;
        let mut loop_seconds = 0.0;
        // What the outputs need of the reader besides the scans (small: read at its opening).
        let boxes = reader.boxes().to_vec();
        let surface = reader.true_surface().map(<[_]>::to_vec);
        let metadata = reader.metadata().clone();
        let writer = LogWriter::to_file_with(staged.file(0)?, staged.target(0), oo.compression)?;
        let mut tallies = vec![FrameTally::default(); steppers.len()];
        let counts = std::thread::scope(|scope| -> anyhow::Result<Vec<usize>> {
            // The next scans are read and decoded on a thread of their own while the trackers
            // run, two at most ahead (memory stays flat); it stops at the first error, which
            // comes in its place in the order, or when this side stops taking them.
            let (scan_tx, scans) = mpsc::sync_channel::<Result<Scan, sdftrack::log::LogError>>(2);
            scope.spawn(move || {
                let mut reader = reader;
                while let Some(s) = reader.next_scan() {
                    let failed = s.is_err();
                    if scan_tx.send(s).is_err() || failed {
                        break;
                    }
                }
            });
            let mut next_scan = || {
                let clock = Instant::now();
                let s = scans.recv().ok();
                read_seconds += clock.elapsed().as_secs_f64();
                s
            };
            let Some(first) = next_scan() else {
                bail!("{}: the log has no point-cloud scans", a.input.display());
            };
            let mut scan = first?;
            let mut out = OutputLog::begin(scope, writer, model, &scan.frame_id, &spans, *oo);
            if oo.copy_inputs {
                out.true_surface(scan.time_ns, surface.as_deref())?;
            }
            let pb = bar(total as u64, "tracking");
            let mut progress = Progress::new(total);
            let mut i = 0usize;
            loop {
                let clock = Instant::now();
                // Tracks are independent: stepping them on several threads gives the same bits.
                let step = |(s, span): (&mut Stepper<'_, _>, &TrackSpan)| {
                    span.scans.contains(&i).then(|| s.step(&scan))
                };
                let frames: Vec<Option<TrackedFrame>> = if steppers.len() > 1 {
                    steppers.par_iter_mut().zip(&spans).map(step).collect()
                } else {
                    steppers.iter_mut().zip(&spans).map(step).collect()
                };
                loop_seconds += clock.elapsed().as_secs_f64();
                let clock = Instant::now();
                let gt = boxes.get(i).map_or(&[][..], Vec::as_slice);
                let refs: Vec<Option<&TrackedFrame>> = frames.iter().map(Option::as_ref).collect();
                out.scan(i, &scan, gt, &refs)?;
                if let Some(spools) = &mut spools {
                    for ((s, span), f) in spools.iter_mut().zip(&spans).zip(&frames) {
                        if let Some(f) = f {
                            writeln!(s.writer(), "{}", frame_record(&span.track_id, i, f))
                                .context("cannot write the JSON lines' temporary file")?;
                        }
                    }
                }
                for (t, f) in tallies.iter_mut().zip(&frames) {
                    if let Some(f) = f {
                        t.add(f);
                    }
                }
                write_seconds += clock.elapsed().as_secs_f64();
                i += 1;
                pb.inc(1);
                progress.frame_done(i);
                match next_scan() {
                    Some(next) => scan = next?,
                    None => break,
                }
            }
            pb.finish_and_clear();
            if i < total {
                bail!(
                    "{}: the reader stopped after {i} of {total} scans",
                    a.input.display()
                );
            }
            let clock = Instant::now();
            let counts = out.finish(oo.copy_inputs.then_some(&metadata), prov, &config)?;
            write_seconds += clock.elapsed().as_secs_f64();
            Ok(counts)
        })?;
        let clock = Instant::now();
        let json = finish_json(staged, spools)?;
        write_seconds += clock.elapsed().as_secs_f64();
        Ok(Done {
            tracks: steppers
                .iter()
                .zip(tallies)
                .zip(counts)
                .map(|((s, tally), meshes)| TrackDone {
                    track_id: s.track_id().to_string(),
                    first_scan: s.first_scan(),
                    frames: s.frames(),
                    seconds: s.seconds(),
                    tally,
                    meshes,
                })
                .collect(),
            json,
            loop_seconds,
            read_seconds,
            write_seconds,
        })
    }

    /// The in-memory path (`--whole-log`): the whole log read, each id tracked in turn over it.
    fn whole(&self, log: &Tracklet) -> anyhow::Result<Done> {
        let (a, staged, model, prov, oo) =
            (self.args, self.staged, self.model, self.prov, self.out);
        let (config, spans) = self.spans(log.scans.len(), &log.boxes)?;
        let pb = bar(spans.len() as u64, "tracking");
        let mut runs = Vec::new();
        for s in &spans {
            let o = track_options(a, config, Some(s.track_id.clone()));
            let run = track(model, log, &o).with_context(|| a.input.display().to_string())?;
            runs.push(run);
            pb.inc(1);
        }
        pb.finish_and_clear();
        let loop_seconds = runs.iter().map(|r| r.seconds).sum();
        let clock = Instant::now();
        let writer = LogWriter::to_file_with(staged.file(0)?, staged.target(0), oo.compression)?;
        let counts = write_output(writer, oo, log, &runs, model, prov, &config)?;
        let spools = match a.json {
            Some(_) => {
                let mut spools = Vec::new();
                for r in &runs {
                    let mut s = staged.scratch(0)?;
                    for j in 0..r.frames.len() {
                        writeln!(s.writer(), "{}", frame_json(r, j))
                            .context("cannot write the JSON lines' temporary file")?;
                    }
                    spools.push(s);
                }
                Some(spools)
            }
            None => None,
        };
        let json = finish_json(staged, spools)?;
        Ok(Done {
            tracks: runs
                .iter()
                .zip(counts)
                .map(|(r, meshes)| {
                    let mut tally = FrameTally::default();
                    for f in &r.frames {
                        tally.add(f);
                    }
                    TrackDone {
                        track_id: r.track_id.clone(),
                        first_scan: r.first_scan,
                        frames: r.frames.len(),
                        seconds: r.seconds,
                        tally,
                        meshes,
                    }
                })
                .collect(),
            json,
            loop_seconds,
            read_seconds: 0.0,
            write_seconds: clock.elapsed().as_secs_f64(),
        })
    }
}

/// Refuses, before any tracking, an output log estimated above `--max-output-mb`: with many
/// tracks (`--all-tracks`) the shape meshes can be a thousand times the input. The estimate is
/// before compression and counts a mesh for every frame whose code can change;
/// `--copy-inputs` adds about the input's size.
fn check_output_budget(
    a: &TrackArgs,
    spans: &[TrackSpan],
    config: &TrackerConfig,
) -> anyhow::Result<()> {
    let tracks = spans.len();
    // The code changes in frames 1..=adapt_frames at most, plus the first mesh; a mesh as
    // ROS 2 markers repeats every triangle's corners as f64 (about twice the JSON).
    let per_mesh = MESH_BYTES_BOUND * if a.ros2 { 3 } else { 1 };
    let mut meshes = 0u64;
    let mut estimate = 0u64;
    for s in spans {
        let frames = s.scans.len() as u64;
        let m = frames.min(u64::from(config.adapt_frames).saturating_add(1));
        meshes = meshes.saturating_add(m);
        estimate = estimate
            .saturating_add(m.saturating_mul(per_mesh))
            .saturating_add(frames * 4096);
    }
    let copied = if a.copy_inputs {
        std::fs::metadata(&a.input).map_or(0, |m| m.len())
    } else {
        0
    };
    let estimate = estimate.saturating_add(copied);
    let limit = a.max_output_mb.saturating_mul(1 << 20);
    if estimate > limit {
        bail!(
            "{}: {tracks} track(s) x {meshes} shape meshes would write about {} MB (before compression), over --max-output-mb {}; pass --adapt-frames N (shapes change, and are written, in the first N frames only), track fewer ids, or raise --max-output-mb",
            a.output.display(),
            estimate >> 20,
            a.max_output_mb
        );
    }
    Ok(())
}

/// The frame an object's shape mesh is in (its transform on `/sdftrack/transforms` and, with
/// `--ros2`, `/tf` places it at the tracked pose).
pub fn object_frame(track_id: &str) -> String {
    format!("sdftrack/{track_id}")
}

/// One frame of a track, to the mesher.
struct MeshJob {
    track: usize,
    time_ns: u64,
    code: Vec<f32>,
    sound: bool,
    last: bool,
}

/// The mesher's answer to one job: the mesh to write at its scan's time, if the cadence
/// asked for one.
struct MeshDone {
    track: usize,
    time_ns: u64,
    mesh: Option<ShapeMesh>,
}

/// Scans after its own that a mesh is written: the mesher runs this far behind the tracker
/// before the tracker waits for it.
pub const MESH_LAG: usize = 4;

/// The output log written one scan at a time (the channels of formats.md, and the inputs with
/// `copy_inputs`), with the shape meshes built on a thread of its own and written
/// [`MESH_LAG`] scans after their own.
pub struct OutputLog<'scope> {
    w: LogWriter,
    frame_id: String,
    opts: OutputOptions,
    ids: Vec<String>,
    /// Each track's object frame.
    frames: Vec<String>,
    /// Each track's scans.
    spans: Vec<std::ops::Range<usize>>,
    jobs: Option<mpsc::Sender<MeshJob>>,
    meshes: mpsc::Receiver<MeshDone>,
    /// Jobs sent per scan whose answers are not read yet, oldest first.
    in_flight: std::collections::VecDeque<usize>,
    mesher: Option<ScopedJoinHandle<'scope, Result<(), String>>>,
    /// Meshes written per track.
    counts: Vec<usize>,
}

impl<'scope> OutputLog<'scope> {
    /// Starts the output of the tracks of `spans`, in the frame `frame_id` (the first scan's),
    /// and the mesher thread (one core; it meshes with `model`).
    pub fn begin<'env, D>(
        scope: &'scope Scope<'scope, 'env>,
        w: LogWriter,
        model: &'env D,
        frame_id: &str,
        spans: &[TrackSpan],
        opts: OutputOptions,
    ) -> Self
    where
        D: HostDecoder,
        D::Prepared: Sync,
    {
        let (jobs, job_rx) = mpsc::channel::<MeshJob>();
        let (mesh_tx, meshes) = mpsc::channel::<MeshDone>();
        let firsts: Vec<BoundingBox> = spans.iter().map(|s| s.first_box).collect();
        let threshold = opts.mesh_threshold;
        let mesher = scope.spawn(move || -> Result<(), String> {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .map_err(|e| format!("cannot start the mesher: {e}"))?;
            pool.install(|| {
                let wide = model.wide();
                let mut cadences: Vec<_> = firsts
                    .iter()
                    .map(|b| ShapeCadence::new(&wide, b, threshold))
                    .collect();
                let mut index = vec![0usize; cadences.len()];
                for job in job_rx {
                    let mesh = match (cadences.get_mut(job.track), index.get_mut(job.track)) {
                        (Some(c), Some(k)) => {
                            let mesh = c.offer(*k, &job.code, job.sound, job.last)?;
                            *k += 1;
                            mesh
                        }
                        _ => None,
                    };
                    let done = MeshDone {
                        track: job.track,
                        time_ns: job.time_ns,
                        mesh,
                    };
                    if mesh_tx.send(done).is_err() {
                        break;
                    }
                }
                Ok(())
            })
        });
        OutputLog {
            w,
            frame_id: frame_id.to_string(),
            opts,
            ids: spans.iter().map(|s| s.track_id.clone()).collect(),
            frames: spans.iter().map(|s| object_frame(&s.track_id)).collect(),
            spans: spans.iter().map(|s| s.scans.clone()).collect(),
            jobs: Some(jobs),
            meshes,
            in_flight: std::collections::VecDeque::new(),
            mesher: Some(mesher),
            counts: vec![0; spans.len()],
        }
    }

    /// With `copy_inputs`: the input's true shape, at the first scan's time.
    pub fn true_surface(&mut self, t0: u64, surface: Option<&[[f32; 3]]>) -> anyhow::Result<()> {
        self.w.tracklet_shape(t0, surface)?;
        Ok(())
    }

    /// The outputs of scan `i`: `frames[k]` is track `k`'s result on it (None outside its
    /// span); `gt` the scan's boxes in the input (copied with `copy_inputs`).
    pub fn scan(
        &mut self,
        i: usize,
        scan: &Scan,
        gt: &[TrackBox],
        frames: &[Option<&TrackedFrame>],
    ) -> anyhow::Result<()> {
        if self.opts.copy_inputs {
            self.w.tracklet_scan(scan, gt)?;
        }
        let t = scan.time_ns;
        let frame_id = self.frame_id.as_str();
        // A frame with non-finite results is left out (flagged in the JSON instead): its
        // numbers would be written as null, which no reader takes back.
        let sound: Vec<Option<&TrackedFrame>> = frames
            .iter()
            .map(|f| f.filter(|f| f.non_finite().is_empty()))
            .collect();
        // Tracks whose last frame was the scan before: their box and shape go.
        let ended: Vec<usize> = (0..self.spans.len())
            .filter(|&k| i > 0 && self.spans.get(k).is_some_and(|s| s.end == i))
            .collect();
        let deleted: Vec<String> = ended
            .iter()
            .filter_map(|&k| self.ids.get(k).cloned())
            .collect();
        let boxes: Vec<TrackBox> = self
            .ids
            .iter()
            .zip(&sound)
            .filter_map(|(id, f)| {
                f.map(|f| TrackBox {
                    track_id: id.clone(),
                    bbox: f.result.bbox,
                })
            })
            .collect();
        let update = BoxUpdate::new(&boxes, TRACK_COLOR).deleting(&deleted);
        self.w.box_update("/sdftrack/boxes", t, frame_id, &update)?;
        if !deleted.is_empty() {
            let update = BoxUpdate::new(&[], SHAPE_COLOR).deleting(&deleted);
            self.w.box_update("/sdftrack/shape", t, frame_id, &update)?;
        }
        for (child, f) in self.frames.iter().zip(&sound) {
            if let Some(f) = f {
                self.w.frame_transform(
                    "/sdftrack/transforms",
                    t,
                    frame_id,
                    child,
                    &f.result.pose,
                )?;
            }
        }
        let mut used = Vec::new();
        for f in sound.iter().flatten() {
            used.extend_from_slice(&f.object_points);
        }
        self.w
            .point_cloud("/sdftrack/object_points", t, frame_id, &used)?;
        if let Some(distro) = self.opts.ros2 {
            let mut markers = Vec::new();
            for (k, f) in sound.iter().enumerate() {
                if let Some(f) = f {
                    let b = f.result.bbox;
                    markers.push(Marker {
                        frame_id,
                        ns: "sdftrack/boxes",
                        id: k as i32,
                        kind: MarkerKind::Cube,
                        pose: b.pose,
                        scale: [b.l, b.w, b.h].map(f64::from),
                        color: TRACK_COLOR,
                        frame_locked: false,
                        points: &[],
                    });
                }
            }
            for &k in &ended {
                for ns in ["sdftrack/boxes", "sdftrack/shape"] {
                    markers.push(Marker {
                        frame_id,
                        ns,
                        id: k as i32,
                        kind: MarkerKind::Delete,
                        pose: Pose::default(),
                        scale: [1.0; 3],
                        color: [0.0; 4],
                        frame_locked: false,
                        points: &[],
                    });
                }
            }
            if !markers.is_empty() {
                self.w
                    .marker_array("/sdftrack/markers", t, &markers, distro)?;
            }
            let tf: Vec<Transform<'_>> = self
                .frames
                .iter()
                .zip(&sound)
                .filter_map(|(child, f)| {
                    f.map(|f| Transform {
                        parent: frame_id,
                        child,
                        pose: f.result.pose,
                    })
                })
                .collect();
            if !tf.is_empty() {
                self.w.tf_message("/tf", t, &tf)?;
            }
        }
        if let Some(jobs) = &self.jobs {
            let mut sent = 0;
            for (k, f) in frames.iter().enumerate() {
                if let Some(f) = f {
                    sent += 1;
                    // A send fails only when the mesher stopped on an error, which `finish`
                    // reports.
                    let _ = jobs.send(MeshJob {
                        track: k,
                        time_ns: t,
                        code: f.code.clone(),
                        sound: f.non_finite().is_empty(),
                        last: self.spans.get(k).is_some_and(|s| s.end == i + 1),
                    });
                }
            }
            self.in_flight.push_back(sent);
        }
        // The meshes of the scan MESH_LAG back; the later ones come in later scans or at the
        // finish.
        while self.in_flight.len() > MESH_LAG {
            let n = self.in_flight.pop_front().unwrap_or(0);
            for _ in 0..n {
                // Fails only when the mesher stopped on an error, which `finish` reports.
                let Ok(m) = self.meshes.recv() else {
                    return Ok(());
                };
                self.write_mesh(m)?;
            }
        }
        Ok(())
    }

    /// Writes one mesh: in the object's own frame, following it (frame_locked), carried
    /// along by the transforms until the next.
    fn write_mesh(&mut self, done: MeshDone) -> anyhow::Result<()> {
        let Some(mesh) = done.mesh else {
            return Ok(());
        };
        let (track, time_ns) = (done.track, done.time_ns);
        let (Some(id), Some(frame)) = (self.ids.get(track), self.frames.get(track)) else {
            bail!("a mesh of track {} of {}", track, self.ids.len());
        };
        self.w.indexed_mesh(
            "/sdftrack/shape",
            time_ns,
            frame,
            id,
            Pose::default(),
            &mesh.vertices,
            &mesh.triangles,
            SHAPE_COLOR,
            true,
        )?;
        if let Some(distro) = self.opts.ros2 {
            let corners: Vec<[f32; 3]> = mesh
                .triangles
                .iter()
                .flatten()
                .filter_map(|&v| mesh.vertices.get(v as usize).copied())
                .collect();
            let marker = Marker {
                frame_id: frame,
                ns: "sdftrack/shape",
                id: track as i32,
                kind: MarkerKind::TriangleList,
                pose: Pose::default(),
                scale: [1.0; 3],
                color: SHAPE_COLOR,
                frame_locked: true,
                points: &corners,
            };
            self.w
                .marker_array("/sdftrack/markers", time_ns, &[marker], distro)?;
        }
        if let Some(c) = self.counts.get_mut(track) {
            *c += 1;
        }
        Ok(())
    }

    /// The meshes still to come, the metadata (the input's, when copied; then ours: `prov`
    /// and `config`) and the summary. Returns the meshes written per track.
    pub fn finish(
        mut self,
        input_metadata: Option<&BTreeMap<String, BTreeMap<String, String>>>,
        prov: &Provenance,
        config: &TrackerConfig,
    ) -> anyhow::Result<Vec<usize>> {
        drop(self.jobs.take());
        while let Ok(m) = self.meshes.recv() {
            self.write_mesh(m)?;
        }
        if let Some(h) = self.mesher.take() {
            h.join()
                .map_err(|_| anyhow::anyhow!("the mesher thread stopped unexpectedly"))?
                .map_err(anyhow::Error::msg)?;
        }
        if let Some(m) = input_metadata {
            for (name, map) in m {
                self.w.metadata(name, map)?;
            }
        }
        self.w.metadata("sdftrack", &prov.record(config))?;
        self.w.finish()?;
        Ok(self.counts)
    }
}

/// Writes the output channels of formats.md (and the inputs with `copy_inputs`) for runs over
/// a whole tracklet in memory, then the metadata record of `prov`. Returns the meshes written
/// per run.
pub fn write_output<D>(
    w: LogWriter,
    out: &OutputOptions,
    log: &Tracklet,
    runs: &[TrackRun],
    model: &D,
    prov: &Provenance,
    config: &TrackerConfig,
) -> anyhow::Result<Vec<usize>>
where
    D: HostDecoder,
    D::Prepared: Sync,
{
    let spans: Vec<TrackSpan> = runs
        .iter()
        .map(|r| TrackSpan {
            track_id: r.track_id.clone(),
            first_box: r.first_box,
            scans: r.first_scan..r.first_scan + r.frames.len(),
        })
        .collect();
    let frame_id = log
        .scans
        .first()
        .map_or_else(|| "world".to_string(), |s| s.frame_id.clone());
    std::thread::scope(|scope| {
        let mut o = OutputLog::begin(scope, w, model, &frame_id, &spans, *out);
        if out.copy_inputs {
            o.true_surface(
                log.scans.first().map_or(0, |s| s.time_ns),
                log.true_surface.as_deref(),
            )?;
        }
        for (i, scan) in log.scans.iter().enumerate() {
            let frames: Vec<Option<&TrackedFrame>> =
                runs.iter().map(|r| r.frame_of_scan(i)).collect();
            let gt = log.boxes.get(i).map_or(&[][..], Vec::as_slice);
            o.scan(i, scan, gt, &frames)?;
        }
        o.finish(out.copy_inputs.then_some(&log.metadata), prov, config)
    })
}
