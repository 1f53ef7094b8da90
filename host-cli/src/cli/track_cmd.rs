//! `sdftrack track`: one log in, the tracked boxes, shapes and points out.
//!
//! The log is read one scan at a time ([`LogReader`]): every track (one, or each id of the
//! first scan with `--all-tracks`) is stepped on a scan, the scan's outputs are written, and
//! the scan is dropped, so memory stays flat in the log's length. The per-frame JSON lines are
//! spooled to temporary files (one per track) and assembled at the end. `--whole-log` reads
//! the whole log into memory first and tracks each id in turn, as before the streaming reader;
//! both give the same bits.

use super::args::TrackArgs;
use super::output::{check_input, Scratch, Staged};
use super::progress::bar;
use super::shape_cmds::{blob_crc, load_model};
use anyhow::{bail, Context};
use rayon::prelude::*;
use sdftrack::log::{
    read_tracklet_file, LogReader, LogWriter, ReadOptions, Scan, TrackBox, Tracklet,
};
use sdftrack::model_io::{parse_any_model, read_model_file, AnyModel};
use sdftrack::pipeline::{
    first_box_of, track, FrameTally, Stepper, TrackOptions, TrackRun, TrackedFrame,
};
use sdftrack::results::frame_record;
use sdftrack::shape_eval::decoder_mesh;
use sdftrack_core::geometry::BoundingBox;
use sdftrack_core::model::SdfDecoder;
use sdftrack_core::track::TrackerConfig;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};

/// Grid resolution of the per-frame shape mesh in the output log (a light mesh for viewing;
/// `sdftrack mesh` exports finer ones).
const LOG_MESH_RESOLUTION: usize = 20;

/// Upper bound of one shape message at [`LOG_MESH_RESOLUTION`] (an indexed mesh of a car is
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
    // Every check on the paths comes before any work: nothing is read or tracked for an
    // output that could not be written.
    check_input("", &a.input)?;
    let mut inputs = vec![("", a.input.as_path())];
    if let Some(m) = a.tracker.model.as_deref() {
        check_input("--model", m)?;
        inputs.push(("--model", m));
    }
    let mut outputs = vec![("-o", a.output.as_path())];
    let json_file = a.json.as_deref().filter(|p| p.as_os_str() != "-");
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
    // An int8 model file (from `sdftrack quantize`) tracks with the int8 decoder.
    match a.tracker.model.as_deref() {
        Some(path) => match read_model_file(path, parse_any_model)? {
            (AnyModel::Int8(q), bytes) => run_with(&a, staged, input, &*q, blob_crc(&bytes)),
            (AnyModel::F32(m), bytes) => run_with(&a, staged, input, &*m, blob_crc(&bytes)),
        },
        None => {
            let (model, checksum) = load_model(None)?;
            run_with(&a, staged, input, &*model, checksum)
        }
    }
}

/// The ids to track: `--track-id` (or the default), or every id of the first scan.
fn track_ids(a: &TrackArgs, first: Option<&[TrackBox]>) -> anyhow::Result<Vec<Option<String>>> {
    if !a.all_tracks {
        return Ok(vec![a.track_id.clone()]);
    }
    let first = first.unwrap_or(&[]);
    if first.is_empty() {
        bail!(
            "{}: no boxes for the first scan, nothing to track with --all-tracks",
            a.input.display()
        );
    }
    Ok(first.iter().map(|b| Some(b.track_id.clone())).collect())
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

fn run_with<D>(
    a: &TrackArgs,
    staged: Staged,
    input: Input,
    model: &D,
    checksum: u32,
) -> anyhow::Result<()>
where
    D: sdftrack::accel::HostDecoder,
    D::Prepared: Sync + Send,
    D::Scratch: Send,
{
    let input_name = a
        .input
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let meta = OutputMeta {
        input_name: &input_name,
        checksum,
        config: a.tracker.config(),
    };
    let done = match input {
        Input::Stream(reader) => run_streaming(a, &staged, reader, model, &meta)?,
        Input::Whole(log) => run_whole(a, &staged, &log, model, &meta)?,
    };
    staged.commit()?;
    if let (Some(spools), None) = (
        done.json,
        a.json.as_deref().filter(|p| p.as_os_str() != "-"),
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
            "tracked {:?}: {n} frames in {:.2} s ({:.1} frames/s), wrote {}",
            t.track_id,
            t.seconds,
            n as f64 / t.seconds.max(1e-9),
            a.output.display()
        );
    }
    Ok(())
}

/// What a finished run reports once its outputs are committed.
struct Done {
    tracks: Vec<TrackDone>,
    /// The JSON lines, one spool per track, still to go to stdout (`--json -`).
    json: Option<Vec<Scratch>>,
}

struct TrackDone {
    track_id: String,
    frames: usize,
    seconds: f64,
    tally: FrameTally,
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

/// The streaming path: one pass over the scans, every track stepped on each.
fn run_streaming<D>(
    a: &TrackArgs,
    staged: &Staged,
    mut reader: LogReader<'static>,
    model: &D,
    meta: &OutputMeta<'_>,
) -> anyhow::Result<Done>
where
    D: sdftrack::accel::HostDecoder,
    D::Prepared: Sync + Send,
    D::Scratch: Send,
{
    let ids = track_ids(a, reader.boxes().first().map(Vec::as_slice))?;
    check_output_budget(a, reader.len() as u64, ids.len(), &meta.config)?;
    // Every track's first box is checked before any work. The trackers run on the host's
    // widest kernels (the same bits as the baseline ones).
    let wide = model.wide();
    let mut steppers = Vec::with_capacity(ids.len());
    for id in ids {
        let o = track_options(a, meta.config, id);
        let (track_id, first) =
            first_box_of(reader.len(), reader.boxes().first().map(Vec::as_slice), &o)
                .with_context(|| a.input.display().to_string())?;
        steppers.push(Stepper::new(&wide, track_id, first, &o));
    }
    let mut spools = match a.json {
        Some(_) => Some(
            (0..steppers.len())
                .map(|_| staged.scratch(0))
                .collect::<anyhow::Result<Vec<_>>>()?,
        ),
        None => None,
    };
    let total = reader.len();
    let Some(first) = reader.next_scan() else {
        bail!("{}: the log has no point-cloud scans", a.input.display());
    };
    let mut scan = first?;
    let writer = LogWriter::to_file(staged.file(0)?, staged.target(0))?;
    let mut out = OutputLog::begin(writer, model, &scan, steppers.len(), a.copy_inputs)?;
    if a.copy_inputs {
        out.true_surface(scan.time_ns, reader.true_surface())?;
    }
    let mut tallies = vec![FrameTally::default(); steppers.len()];
    let pb = bar(total as u64, "tracking");
    let mut progress = Progress::new(total);
    let mut i = 0usize;
    loop {
        // Tracks are independent: stepping them on several threads gives the same bits.
        let frames: Vec<TrackedFrame> = if steppers.len() > 1 {
            steppers.par_iter_mut().map(|s| s.step(&scan)).collect()
        } else {
            steppers.iter_mut().map(|s| s.step(&scan)).collect()
        };
        let tracks: Vec<TrackInfo<'_>> = steppers.iter().map(TrackInfo::of_stepper).collect();
        let gt = reader.boxes().get(i).map_or(&[][..], Vec::as_slice);
        let refs: Vec<&TrackedFrame> = frames.iter().collect();
        out.scan(&scan, gt, &tracks, &refs)?;
        if let Some(spools) = &mut spools {
            for ((s, t), f) in spools.iter_mut().zip(&tracks).zip(&frames) {
                writeln!(s.writer(), "{}", frame_json_of(t.track_id, i, f))
                    .context("cannot write the JSON lines' temporary file")?;
            }
        }
        for (t, f) in tallies.iter_mut().zip(&frames) {
            t.add(f);
        }
        i += 1;
        pb.inc(1);
        progress.frame_done(i);
        match reader.next_scan() {
            Some(next) => scan = next?,
            None => break,
        }
    }
    pb.finish_and_clear();
    out.finish(a.copy_inputs.then(|| reader.metadata()), meta)?;
    let json = finish_json(staged, spools)?;
    Ok(Done {
        tracks: steppers
            .iter()
            .zip(tallies)
            .map(|(s, tally)| TrackDone {
                track_id: s.track_id().to_string(),
                frames: s.frames(),
                seconds: s.seconds(),
                tally,
            })
            .collect(),
        json,
    })
}

/// The in-memory path (`--whole-log`): the whole log read, each id tracked in turn over it.
fn run_whole<D>(
    a: &TrackArgs,
    staged: &Staged,
    log: &Tracklet,
    model: &D,
    meta: &OutputMeta<'_>,
) -> anyhow::Result<Done>
where
    D: sdftrack::accel::HostDecoder,
    D::Prepared: Sync,
{
    let ids = track_ids(a, log.boxes.first().map(Vec::as_slice))?;
    check_output_budget(a, log.scans.len() as u64, ids.len(), &meta.config)?;
    let pb = bar(ids.len() as u64, "tracking");
    let mut runs = Vec::new();
    for id in ids {
        let o = track_options(a, meta.config, id);
        let run = track(model, log, &o).with_context(|| a.input.display().to_string())?;
        runs.push(run);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let writer = LogWriter::to_file(staged.file(0)?, staged.target(0))?;
    write_output(
        writer,
        a.copy_inputs,
        meta.input_name,
        log,
        &runs,
        model,
        meta.checksum,
        &meta.config,
    )?;
    let spools = match a.json {
        Some(_) => {
            let mut spools = Vec::new();
            for r in &runs {
                let mut s = staged.scratch(0)?;
                for (i, f) in r.frames.iter().enumerate() {
                    writeln!(s.writer(), "{}", frame_json_of(&r.track_id, i, f))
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
            .map(|r| {
                let mut tally = FrameTally::default();
                for f in &r.frames {
                    tally.add(f);
                }
                TrackDone {
                    track_id: r.track_id.clone(),
                    frames: r.frames.len(),
                    seconds: r.seconds,
                    tally,
                }
            })
            .collect(),
        json,
    })
}

/// Refuses, before any tracking, an output log estimated above `--max-output-mb`: with many
/// tracks (`--all-tracks`) the shape meshes, one per track whenever its code changes, can be a
/// thousand times the input. `--copy-inputs` adds about the input's size (the scans and boxes,
/// re-encoded as the input carries them in our own logs).
fn check_output_budget(
    a: &TrackArgs,
    frames: u64,
    tracks: usize,
    config: &TrackerConfig,
) -> anyhow::Result<()> {
    // The code changes in frames 1..=adapt_frames at most, plus the first mesh.
    let meshes = frames.min(u64::from(config.adapt_frames).saturating_add(1));
    let copied = if a.copy_inputs {
        std::fs::metadata(&a.input).map_or(0, |m| m.len())
    } else {
        0
    };
    let estimate = (tracks as u64)
        .saturating_mul(meshes.saturating_mul(MESH_BYTES_BOUND) + frames * 4096)
        .saturating_add(copied);
    let limit = a.max_output_mb.saturating_mul(1 << 20);
    if estimate > limit {
        bail!(
            "{}: {tracks} track(s) x {meshes} shape meshes would write about {} MB, over --max-output-mb {}; pass --adapt-frames N (shapes change, and are written, in the first N frames only), track fewer ids, or raise --max-output-mb",
            a.output.display(),
            estimate >> 20,
            a.max_output_mb
        );
    }
    Ok(())
}

/// One JSON object per frame and track: frame `i` of track `track_id` (the objects `batch`
/// writes too; see `sdftrack::results`).
pub fn frame_json_of(track_id: &str, i: usize, f: &TrackedFrame) -> serde_json::Value {
    frame_record(track_id, i, f)
}

/// What the output's metadata record names.
pub struct OutputMeta<'a> {
    /// The input's file name.
    pub input_name: &'a str,
    /// CRC-32 of the model blob.
    pub checksum: u32,
    /// The tracker settings.
    pub config: TrackerConfig,
}

/// A track as the output needs it.
pub struct TrackInfo<'a> {
    track_id: &'a str,
    first_box: BoundingBox,
    model_scale: f32,
}

impl<'a> TrackInfo<'a> {
    fn of_stepper<D: SdfDecoder<64>>(s: &'a Stepper<'_, D>) -> TrackInfo<'a> {
        TrackInfo {
            track_id: s.track_id(),
            first_box: s.first_box(),
            model_scale: s.model_scale(),
        }
    }

    fn of_run(r: &'a TrackRun) -> TrackInfo<'a> {
        TrackInfo {
            track_id: &r.track_id,
            first_box: r.first_box,
            model_scale: r.model_scale,
        }
    }
}

/// The output log written one scan at a time (the channels of formats.md, and the inputs with
/// `copy_inputs`).
pub struct OutputLog<'m, D> {
    w: LogWriter,
    model: &'m D,
    frame_id: String,
    copy_inputs: bool,
    /// Each track's code after the previous scan (a shape is written when it changes).
    previous_codes: Vec<Option<Vec<f32>>>,
}

impl<'m, D> OutputLog<'m, D>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    /// Starts the output of `tracks` tracks; the outputs are in the first scan's frame.
    pub fn begin(
        w: LogWriter,
        model: &'m D,
        first_scan: &Scan,
        tracks: usize,
        copy_inputs: bool,
    ) -> anyhow::Result<Self> {
        Ok(OutputLog {
            w,
            model,
            frame_id: first_scan.frame_id.clone(),
            copy_inputs,
            previous_codes: vec![None; tracks],
        })
    }

    /// With `copy_inputs`: the input's true shape, at the first scan's time.
    pub fn true_surface(&mut self, t0: u64, surface: Option<&[[f32; 3]]>) -> anyhow::Result<()> {
        self.w.tracklet_shape(t0, surface)?;
        Ok(())
    }

    /// The outputs of one scan: `frames[k]` is track `tracks[k]`'s result on it; `gt` the
    /// scan's boxes in the input (copied with `copy_inputs`).
    pub fn scan(
        &mut self,
        scan: &Scan,
        gt: &[TrackBox],
        tracks: &[TrackInfo<'_>],
        frames: &[&TrackedFrame],
    ) -> anyhow::Result<()> {
        if self.copy_inputs {
            self.w.tracklet_scan(scan, gt)?;
        }
        let frame_id = self.frame_id.as_str();
        // A frame with non-finite results is left out (flagged in the JSON instead): its
        // numbers would be written as null, which no reader takes back.
        let sound: Vec<Option<&TrackedFrame>> = frames
            .iter()
            .map(|f| Some(*f).filter(|f| f.non_finite().is_empty()))
            .collect();
        let boxes: Vec<TrackBox> = tracks
            .iter()
            .zip(&sound)
            .filter_map(|(t, f)| {
                f.map(|f| TrackBox {
                    track_id: t.track_id.to_string(),
                    bbox: f.result.bbox,
                })
            })
            .collect();
        self.w.boxes(
            "/sdftrack/boxes",
            scan.time_ns,
            frame_id,
            &boxes,
            TRACK_COLOR,
        )?;
        let mut used = Vec::new();
        for f in sound.iter().flatten() {
            used.extend_from_slice(&f.object_points);
        }
        self.w
            .point_cloud("/sdftrack/object_points", scan.time_ns, frame_id, &used)?;
        for ((t, f), previous) in tracks
            .iter()
            .zip(frames)
            .zip(self.previous_codes.iter_mut())
        {
            let changed = !matches!(previous, Some(p) if *p == f.code);
            *previous = Some(f.code.clone());
            if !changed || !f.non_finite().is_empty() {
                continue;
            }
            let code: [f32; 64] = f.code.as_slice().try_into().context("code size")?;
            let half =
                [t.first_box.l, t.first_box.w, t.first_box.h].map(|v| 0.5 * v * t.model_scale);
            let mesh = decoder_mesh(self.model, &code, half, LOG_MESH_RESOLUTION)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let s = 1.0 / t.model_scale;
            let vertices: Vec<[f32; 3]> = mesh.vertices.iter().map(|v| v.map(|c| c * s)).collect();
            if !vertices.iter().flatten().all(|c| c.is_finite()) {
                continue;
            }
            // Indexed: each vertex once. With many tracks (--all-tracks) the shapes are most
            // of the log, and repeating every triangle's corners made it several times larger.
            self.w.indexed_mesh(
                "/sdftrack/shape",
                scan.time_ns,
                frame_id,
                t.track_id,
                f.result.pose,
                &vertices,
                &mesh.triangles,
                SHAPE_COLOR,
            )?;
        }
        Ok(())
    }

    /// The metadata (the input's, when copied; then ours) and the summary.
    pub fn finish(
        mut self,
        input_metadata: Option<&BTreeMap<String, BTreeMap<String, String>>>,
        meta: &OutputMeta<'_>,
    ) -> anyhow::Result<()> {
        if let Some(m) = input_metadata {
            for (name, map) in m {
                self.w.metadata(name, map)?;
            }
        }
        let mut ours = BTreeMap::new();
        ours.insert("version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        ours.insert("model_crc32".to_string(), format!("{:08x}", meta.checksum));
        ours.insert("settings".to_string(), format!("{:?}", meta.config));
        ours.insert("input".to_string(), meta.input_name.to_string());
        self.w.metadata("sdftrack", &ours)?;
        self.w.finish()?;
        Ok(())
    }
}

/// Writes the output channels of formats.md (and the inputs with `copy_inputs`) for runs over
/// a whole tracklet in memory.
#[allow(clippy::too_many_arguments)]
pub fn write_output<D>(
    w: LogWriter,
    copy_inputs: bool,
    input_name: &str,
    log: &Tracklet,
    runs: &[TrackRun],
    model: &D,
    checksum: u32,
    config: &TrackerConfig,
) -> anyhow::Result<()>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    let meta = OutputMeta {
        input_name,
        checksum,
        config: *config,
    };
    let placeholder = Scan {
        frame_id: "world".into(),
        ..Scan::default()
    };
    let first = log.scans.first().unwrap_or(&placeholder);
    let mut out = OutputLog::begin(w, model, first, runs.len(), copy_inputs)?;
    if copy_inputs {
        out.true_surface(first.time_ns, log.true_surface.as_deref())?;
    }
    let tracks: Vec<TrackInfo<'_>> = runs.iter().map(TrackInfo::of_run).collect();
    for (i, scan) in log.scans.iter().enumerate() {
        let frames = runs
            .iter()
            .map(|r| r.frames.get(i))
            .collect::<Option<Vec<&TrackedFrame>>>()
            .with_context(|| format!("a run has no frame {i} of the {} scans", log.scans.len()))?;
        let gt = log.boxes.get(i).map_or(&[][..], Vec::as_slice);
        out.scan(scan, gt, &tracks, &frames)?;
    }
    out.finish(copy_inputs.then_some(&log.metadata), &meta)
}
