//! `sdftrack track`: one log in, the tracked boxes, shapes and points out.

use super::args::TrackArgs;
use super::output::{check_input, Staged};
use super::progress::bar;
use super::shape_cmds::{blob_crc, load_model};
use anyhow::{bail, Context};
use sdftrack::log::{
    read_tracklet_file, Compression, LogWriter, Marker, MarkerKind, ReadOptions, Ros2Distro,
    TrackBox, Tracklet, Transform,
};
use sdftrack::model_io::{parse_model, parse_qmodel, read_model_file};
use sdftrack::pipeline::{
    all_track_ids, track_observed, track_span, TrackOptions, TrackRun, TrackedFrame,
};
use sdftrack::shape_log::{ShapeCadence, ShapeMesh};
use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_core::model::quant::FORMAT_INT8;
use sdftrack_core::model::{BlobHeader, DefaultMlp, DefaultQMlp, ModelError, SdfDecoder};
use sdftrack_core::track::TrackerConfig;
use serde_json::json;
use std::collections::BTreeMap;
use std::io::Write;
use std::time::Instant;

/// Upper bound of one shape message at the log's mesh resolution (an indexed mesh of a car is
/// ~6000 vertices and ~12000 triangles, about 400 KB of JSON).
const MESH_BYTES_BOUND: u64 = 450_000;

const TRACK_COLOR: [f32; 4] = [0.1, 0.9, 0.2, 0.8];
const SHAPE_COLOR: [f32; 4] = [0.3, 0.6, 1.0, 0.6];

pub fn run(a: TrackArgs) -> anyhow::Result<()> {
    let started = Instant::now();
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
    let log = read_tracklet_file(&a.input, &opts)?;
    let input = Provenance::of_input_file(&a.input)?;
    let read_seconds = started.elapsed().as_secs_f64();
    let timing = Timing {
        started,
        read_seconds,
    };
    // An int8 model file (from `sdftrack quantize`) tracks with the int8 decoder.
    match a.tracker.model.as_deref() {
        Some(path) => {
            let label = path.display().to_string();
            match read_model_file(path, parse_any)? {
                (AnyModel::Int8(q), bytes) => {
                    let prov = input.with_model(format!("{label} (int8)"), blob_crc(&bytes));
                    run_with(&a, staged, &log, &*q, prov, timing)
                }
                (AnyModel::F32(m), bytes) => {
                    let prov = input.with_model(format!("{label} (f32)"), blob_crc(&bytes));
                    run_with(&a, staged, &log, &*m, prov, timing)
                }
            }
        }
        None => {
            let (model, checksum) = load_model(None)?;
            let prov = input.with_model("shipped f32 model".into(), checksum);
            run_with(&a, staged, &log, &*model, prov, timing)
        }
    }
}

/// A model file of either number format.
enum AnyModel {
    F32(Box<DefaultMlp>),
    Int8(Box<DefaultQMlp>),
}

/// Parses a blob as the number format its header names.
fn parse_any(bytes: &[u8]) -> Result<AnyModel, ModelError> {
    if BlobHeader::parse(bytes)?.format == FORMAT_INT8 {
        parse_qmodel(bytes).map(AnyModel::Int8)
    } else {
        parse_model(bytes).map(AnyModel::F32)
    }
}

/// When the command started and how long reading its input took.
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
            h.update(&buf[..n]);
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

fn run_with<D>(
    a: &TrackArgs,
    staged: Staged,
    log: &Tracklet,
    model: &D,
    mut prov: Provenance,
    timing: Timing,
) -> anyhow::Result<()>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    let ids: Vec<Option<String>> = if a.all_tracks {
        let ids = all_track_ids(log);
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
    let config = a.tracker.config();
    let options: Vec<TrackOptions> = ids
        .into_iter()
        .map(|id| TrackOptions {
            config,
            track_id: id,
            init: a.init,
            keep_points: true,
        })
        .collect();
    let mut spans = Vec::with_capacity(options.len());
    for o in &options {
        let span = track_span(log, o).with_context(|| a.input.display().to_string())?;
        spans.push(span.scans.len() as u64);
    }
    check_output_budget(a, log, &spans, &config)?;
    let pb = bar(spans.iter().sum(), "tracking");
    let (runs, meshes) = track_and_mesh(model, log, &options, a.mesh_threshold, || pb.inc(1))
        .with_context(|| a.input.display().to_string())?;
    pb.finish_and_clear();
    let loop_seconds: f64 = runs.iter().map(|r| r.seconds).sum();
    let write_start = Instant::now();
    prov.settings = settings(a);
    let out = OutputOptions {
        copy_inputs: a.copy_inputs,
        compression: a.compression.get(),
        ros2: a.ros2.then(|| a.ros2_distro.get()),
    };
    // Both files are written to their temporaries, then renamed together (or neither).
    let writer = LogWriter::to_file_with(staged.file(0)?, staged.target(0), out.compression)?;
    write_output(writer, &out, log, &runs, &meshes, &prov, &config)?;
    let json = a.json.as_ref().map(|_| json_lines(&runs));
    if let (Some(text), true) = (&json, staged.len() > 1) {
        let mut f = staged.file(1)?;
        f.write_all(text.as_bytes())
            .and_then(|_| f.sync_all())
            .with_context(|| format!("--json {}: cannot write", staged.target(1).display()))?;
    }
    let written = std::fs::metadata(staged.temp_path(0)).map_or(0, |m| m.len());
    staged.commit()?;
    if let (Some(text), None) = (&json, a.json.as_deref().filter(|p| p.as_os_str() != "-")) {
        std::io::stdout()
            .write_all(text.as_bytes())
            .context("--json -: cannot write to stdout")?;
    }
    let write_seconds = write_start.elapsed().as_secs_f64();
    for (r, m) in runs.iter().zip(&meshes) {
        for w in r.warnings() {
            eprintln!(
                "sdftrack: warning: {}: track {:?}: {w}",
                a.input.display(),
                r.track_id
            );
        }
        let n = r.frames.len();
        eprintln!(
            "tracked {:?}: {n} frames (scans {}..={}) in {:.2} s ({:.1} frames/s), {} shape meshes",
            r.track_id,
            r.first_scan,
            (r.first_scan + n).saturating_sub(1),
            r.seconds,
            n as f64 / r.seconds.max(1e-9),
            m.len()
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
    eprintln!(
        "wall {wall:.2} s = {:.2}x the tracking loop's {loop_seconds:.2} s (read {:.2} s, write {write_seconds:.2} s)",
        wall / loop_seconds.max(1e-9),
        timing.read_seconds
    );
    Ok(())
}

/// One message to the mesher thread.
enum MeshJob {
    /// A track starts from this box.
    Start(BoundingBox),
    /// Its next frame: the code after it, whether it is sound, whether it is the last.
    Frame {
        code: Vec<f32>,
        sound: bool,
        last: bool,
    },
}

/// Tracks each of `options` in turn while another thread decides and builds the shape
/// meshes ([`ShapeCadence`], `threshold` in model units) as the frames come: the runs, and
/// per run its meshes. The mesher has one core of its own; the results are those of
/// [`track`](sdftrack::pipeline::track).
pub fn track_and_mesh<D>(
    model: &D,
    log: &Tracklet,
    options: &[TrackOptions],
    threshold: f32,
    mut progress: impl FnMut(),
) -> anyhow::Result<(Vec<TrackRun>, Vec<Vec<ShapeMesh>>)>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::channel::<MeshJob>();
        let mesher = scope.spawn(move || -> Result<Vec<Vec<ShapeMesh>>, String> {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .map_err(|e| format!("cannot start the mesher: {e}"))?;
            pool.install(|| {
                let mut out: Vec<Vec<ShapeMesh>> = Vec::new();
                let mut cadence = None;
                let mut index = 0usize;
                for job in rx {
                    match job {
                        MeshJob::Start(first) => {
                            out.push(Vec::new());
                            cadence = Some(ShapeCadence::new(model, &first, threshold));
                            index = 0;
                        }
                        MeshJob::Frame { code, sound, last } => {
                            if let (Some(c), Some(meshes)) = (cadence.as_mut(), out.last_mut()) {
                                if let Some(m) = c.offer(index, &code, sound, last)? {
                                    meshes.push(m);
                                }
                            }
                            index += 1;
                        }
                    }
                }
                Ok(out)
            })
        });
        let mut runs = Vec::with_capacity(options.len());
        for o in options {
            let span = track_span(log, o)?;
            // A send fails only when the mesher stopped on an error, which its join reports.
            let _ = tx.send(MeshJob::Start(span.first_box));
            let run = track_observed(model, log, o, |f, last| {
                let _ = tx.send(MeshJob::Frame {
                    code: f.code.clone(),
                    sound: f.non_finite().is_empty(),
                    last,
                });
                progress();
            })?;
            runs.push(run);
        }
        drop(tx);
        let meshes = mesher
            .join()
            .map_err(|_| anyhow::anyhow!("the mesher thread stopped unexpectedly"))?
            .map_err(anyhow::Error::msg)?;
        Ok((runs, meshes))
    })
}

/// Refuses, before any tracking, an output log estimated above `--max-output-mb`: with many
/// tracks (`--all-tracks`) the shape meshes, one per track whenever its code changes, can be a
/// thousand times the input.
fn check_output_budget(
    a: &TrackArgs,
    log: &Tracklet,
    spans: &[u64],
    config: &TrackerConfig,
) -> anyhow::Result<()> {
    let tracks = spans.len();
    // The code changes in frames 1..=adapt_frames at most, plus the first mesh; a mesh as
    // ROS 2 markers repeats every triangle's corners as f64 (about twice the JSON).
    let per_mesh = MESH_BYTES_BOUND * if a.ros2 { 3 } else { 1 };
    let mut meshes = 0u64;
    let mut estimate = 0u64;
    for &frames in spans {
        let m = frames.min(u64::from(config.adapt_frames).saturating_add(1));
        meshes = meshes.saturating_add(m);
        estimate = estimate
            .saturating_add(m.saturating_mul(per_mesh))
            .saturating_add(frames * 4096);
    }
    let points: u64 = log.scans.iter().map(|s| s.points.len() as u64).sum();
    let copied = if a.copy_inputs { points * 17 } else { 0 };
    let estimate = estimate.saturating_add(copied);
    let limit = a.max_output_mb.saturating_mul(1 << 20);
    if estimate > limit {
        bail!(
            "{}: {tracks} track(s) with up to {meshes} shape meshes would write about {} MB (before compression), over --max-output-mb {}; pass --adapt-frames N (shapes change, and are written, in the first N frames only), track fewer ids, or raise --max-output-mb",
            a.output.display(),
            estimate >> 20,
            a.max_output_mb
        );
    }
    Ok(())
}

/// One JSON object per frame and track ("frame" is the scan index). A frame with non-finite
/// results is flagged: health "NonFinite", `non_finite` lists what, and those values are left
/// out (JSON has no NaN).
pub fn frame_json(r: &TrackRun, i: usize) -> serde_json::Value {
    let f = &r.frames[i];
    let p = f.result.pose;
    let bad = f.non_finite();
    let mut v = json!({
        "track_id": r.track_id,
        "frame": r.first_scan + i,
        "time_ns": f.time_ns,
        "points_used": f.result.points_used,
        "points_in_crop": f.result.points_in_crop,
        "invalid_points": f.result.invalid_points,
        "iterations": f.result.iterations,
        "shape_updated": f.result.shape_updated,
        "health": if bad.is_empty() {
            format!("{:?}", f.result.health)
        } else {
            "NonFinite".to_string()
        },
    });
    let fields = [
        ("pose", json!({"x": p.x, "y": p.y, "z": p.z, "yaw": p.yaw})),
        (
            "size",
            json!({"l": f.result.bbox.l, "w": f.result.bbox.w, "h": f.result.bbox.h}),
        ),
        ("sdf_loss", json!(f.result.sdf_loss)),
        ("chamfer_loss", json!(f.result.chamfer_loss)),
    ];
    if let Some(o) = v.as_object_mut() {
        for (k, x) in fields {
            if !bad.contains(&k) {
                o.insert(k.to_string(), x);
            }
        }
        if !bad.is_empty() {
            o.insert("non_finite".to_string(), json!(bad));
        }
    }
    v
}

/// The JSON lines of every frame of every run.
fn json_lines(runs: &[TrackRun]) -> String {
    let mut text = String::new();
    for r in runs {
        for i in 0..r.frames.len() {
            text.push_str(&frame_json(r, i).to_string());
            text.push('\n');
        }
    }
    text
}

/// The frame an object's shape mesh is in (its transform on `/sdftrack/transforms` and, with
/// `--ros2`, `/tf` places it at the tracked pose).
pub fn object_frame(track_id: &str) -> String {
    format!("sdftrack/{track_id}")
}

/// Writes the output channels of formats.md (and the inputs with `copy_inputs`), then the
/// metadata record of `prov`.
pub fn write_output(
    mut w: LogWriter,
    out: &OutputOptions,
    log: &Tracklet,
    runs: &[TrackRun],
    meshes: &[Vec<ShapeMesh>],
    prov: &Provenance,
    config: &TrackerConfig,
) -> anyhow::Result<()> {
    let frame_id = log
        .scans
        .first()
        .map(|s| s.frame_id.clone())
        .unwrap_or_else(|| "world".into());
    if out.copy_inputs {
        w.tracklet(log)?;
    }
    let frames: Vec<String> = runs.iter().map(|r| object_frame(&r.track_id)).collect();
    // Per run, its meshes by scan index.
    let by_scan: Vec<BTreeMap<usize, &ShapeMesh>> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            meshes
                .get(k)
                .map_or(&[][..], |ms| ms.as_slice())
                .iter()
                .map(|m| (r.first_scan + m.frame, m))
                .collect()
        })
        .collect();
    let mut corners: Vec<Vec<[f32; 3]>> = vec![Vec::new(); runs.len()];
    for (i, scan) in log.scans.iter().enumerate() {
        let t = scan.time_ns;
        // A frame with non-finite results is left out (flagged in the JSON instead): its
        // numbers would be written as null, which no reader takes back.
        let sound: Vec<Option<&TrackedFrame>> = runs
            .iter()
            .map(|r| r.frame_of_scan(i).filter(|f| f.non_finite().is_empty()))
            .collect();
        // Tracks whose last frame was the scan before: their box (and shape) go.
        let ended: Vec<usize> = (0..runs.len())
            .filter(|&k| i > 0 && runs[k].first_scan + runs[k].frames.len() == i)
            .collect();
        let mut boxes = Vec::new();
        for (r, f) in runs.iter().zip(&sound) {
            if let Some(f) = f {
                boxes.push(TrackBox {
                    track_id: r.track_id.clone(),
                    bbox: f.result.bbox,
                });
            }
        }
        let deleted: Vec<String> = ended.iter().map(|&k| runs[k].track_id.clone()).collect();
        w.labelled_boxes(
            "/sdftrack/boxes",
            t,
            &frame_id,
            &boxes,
            &[],
            &deleted,
            TRACK_COLOR,
        )?;
        for (k, f) in sound.iter().enumerate() {
            if let Some(f) = f {
                w.frame_transform(
                    "/sdftrack/transforms",
                    t,
                    &frame_id,
                    &frames[k],
                    &f.result.pose,
                )?;
            }
        }
        let mut used = Vec::new();
        for f in sound.iter().flatten() {
            used.extend_from_slice(&f.object_points);
        }
        w.point_cloud("/sdftrack/object_points", t, &frame_id, &used)?;
        for (k, r) in runs.iter().enumerate() {
            if let Some(m) = by_scan[k].get(&i) {
                // In the object's own frame, following it (frame_locked): written only when
                // the surface moved, carried along by the transforms in between.
                w.indexed_mesh(
                    "/sdftrack/shape",
                    t,
                    &frames[k],
                    &r.track_id,
                    Pose::default(),
                    &m.vertices,
                    &m.triangles,
                    SHAPE_COLOR,
                    true,
                )?;
            }
        }
        if let Some(distro) = out.ros2 {
            let mut markers = Vec::new();
            for (k, f) in sound.iter().enumerate() {
                if let Some(f) = f {
                    let b = f.result.bbox;
                    markers.push(Marker {
                        frame_id: &frame_id,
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
            for k in 0..runs.len() {
                if let Some(m) = by_scan[k].get(&i) {
                    corners[k] = m
                        .triangles
                        .iter()
                        .flatten()
                        .filter_map(|&v| m.vertices.get(v as usize).copied())
                        .collect();
                }
            }
            for k in 0..runs.len() {
                if by_scan[k].contains_key(&i) {
                    markers.push(Marker {
                        frame_id: &frames[k],
                        ns: "sdftrack/shape",
                        id: k as i32,
                        kind: MarkerKind::TriangleList,
                        pose: Pose::default(),
                        scale: [1.0; 3],
                        color: SHAPE_COLOR,
                        frame_locked: true,
                        points: &corners[k],
                    });
                }
            }
            for &k in &ended {
                for ns in ["sdftrack/boxes", "sdftrack/shape"] {
                    markers.push(Marker {
                        frame_id: &frame_id,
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
                w.marker_array("/sdftrack/markers", t, &markers, distro)?;
            }
            let tf: Vec<Transform<'_>> = sound
                .iter()
                .enumerate()
                .filter_map(|(k, f)| {
                    f.map(|f| Transform {
                        parent: &frame_id,
                        child: &frames[k],
                        pose: f.result.pose,
                    })
                })
                .collect();
            if !tf.is_empty() {
                w.tf_message("/tf", t, &tf)?;
            }
        }
    }
    w.metadata("sdftrack", &prov.record(config))?;
    w.finish()?;
    Ok(())
}
