//! `sdftrack track`: one log in, the tracked boxes, shapes and points out.

use super::args::TrackArgs;
use super::output::{check_input, Staged};
use super::progress::bar;
use super::shape_cmds::{blob_crc, load_model};
use anyhow::{bail, Context};
use sdftrack::log::{read_tracklet_file, LogWriter, ReadOptions, TrackBox, Tracklet};
use sdftrack::model_io::{parse_any_model, read_model_file, AnyModel};
use sdftrack::pipeline::{track, TrackOptions, TrackRun, TrackedFrame};
use sdftrack::results::frame_json;
use sdftrack::shape_eval::decoder_mesh;
use sdftrack_core::model::SdfDecoder;
use std::collections::BTreeMap;
use std::io::Write;

/// Grid resolution of the per-frame shape mesh in the output log (a light mesh for viewing;
/// `sdftrack mesh` exports finer ones).
const LOG_MESH_RESOLUTION: usize = 20;

/// Upper bound of one shape message at [`LOG_MESH_RESOLUTION`] (an indexed mesh of a car is
/// ~6000 vertices and ~12000 triangles, about 400 KB of JSON).
const MESH_BYTES_BOUND: u64 = 450_000;

const TRACK_COLOR: [f32; 4] = [0.1, 0.9, 0.2, 0.8];
const SHAPE_COLOR: [f32; 4] = [0.3, 0.6, 1.0, 0.6];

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
    let log = read_tracklet_file(&a.input, &opts)?;
    // An int8 model file (from `sdftrack quantize`) tracks with the int8 decoder.
    match a.tracker.model.as_deref() {
        Some(path) => match read_model_file(path, parse_any_model)? {
            (AnyModel::Int8(q), bytes) => run_with(&a, staged, &log, &*q, blob_crc(&bytes)),
            (AnyModel::F32(m), bytes) => run_with(&a, staged, &log, &*m, blob_crc(&bytes)),
        },
        None => {
            let (model, checksum) = load_model(None)?;
            run_with(&a, staged, &log, &*model, checksum)
        }
    }
}

fn run_with<D>(
    a: &TrackArgs,
    staged: Staged,
    log: &Tracklet,
    model: &D,
    checksum: u32,
) -> anyhow::Result<()>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    let ids: Vec<Option<String>> = if a.all_tracks {
        let first = log.boxes.first().map(|b| b.as_slice()).unwrap_or(&[]);
        if first.is_empty() {
            bail!(
                "{}: no boxes for the first scan, nothing to track with --all-tracks",
                a.input.display()
            );
        }
        first.iter().map(|b| Some(b.track_id.clone())).collect()
    } else {
        vec![a.track_id.clone()]
    };
    let config = a.tracker.config();
    check_output_budget(a, log, ids.len(), &config)?;
    let pb = bar(ids.len() as u64, "tracking");
    let mut runs = Vec::new();
    for id in ids {
        let o = TrackOptions {
            config,
            track_id: id,
            init: a.init,
            keep_points: true,
        };
        let run = track(model, log, &o).with_context(|| a.input.display().to_string())?;
        runs.push(run);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let input_name = a
        .input
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Both files are written to their temporaries, then renamed together (or neither).
    let writer = LogWriter::to_file(staged.file(0)?, staged.target(0))?;
    write_output(
        writer,
        a.copy_inputs,
        &input_name,
        log,
        &runs,
        model,
        checksum,
        &config,
    )?;
    let json = a.json.as_ref().map(|_| json_lines(&runs));
    if let (Some(text), true) = (&json, staged.len() > 1) {
        let mut f = staged.file(1)?;
        f.write_all(text.as_bytes())
            .and_then(|_| f.sync_all())
            .with_context(|| format!("--json {}: cannot write", staged.target(1).display()))?;
    }
    staged.commit()?;
    if let (Some(text), None) = (&json, a.json.as_deref().filter(|p| p.as_os_str() != "-")) {
        std::io::stdout()
            .write_all(text.as_bytes())
            .context("--json -: cannot write to stdout")?;
    }
    for r in &runs {
        for w in r.warnings() {
            eprintln!(
                "sdftrack: warning: {}: track {:?}: {w}",
                a.input.display(),
                r.track_id
            );
        }
        let n = r.frames.len();
        eprintln!(
            "tracked {:?}: {n} frames in {:.2} s ({:.1} frames/s), wrote {}",
            r.track_id,
            r.seconds,
            n as f64 / r.seconds.max(1e-9),
            a.output.display()
        );
    }
    Ok(())
}

/// Refuses, before any tracking, an output log estimated above `--max-output-mb`: with many
/// tracks (`--all-tracks`) the shape meshes, one per track whenever its code changes, can be a
/// thousand times the input.
fn check_output_budget(
    a: &TrackArgs,
    log: &Tracklet,
    tracks: usize,
    config: &sdftrack_core::track::TrackerConfig,
) -> anyhow::Result<()> {
    let frames = log.scans.len() as u64;
    // The code changes in frames 1..=adapt_frames at most, plus the first mesh.
    let meshes = frames.min(u64::from(config.adapt_frames).saturating_add(1));
    let points: u64 = log.scans.iter().map(|s| s.points.len() as u64).sum();
    let copied = if a.copy_inputs { points * 17 } else { 0 };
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

/// Writes the output channels of formats.md (and the inputs with `copy_inputs`).
#[allow(clippy::too_many_arguments)]
pub fn write_output<'r, D>(
    mut w: LogWriter,
    copy_inputs: bool,
    input_name: &str,
    log: &Tracklet,
    runs: &'r [TrackRun],
    model: &D,
    checksum: u32,
    config: &sdftrack_core::track::TrackerConfig,
) -> anyhow::Result<()>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    let frame_id = log
        .scans
        .first()
        .map(|s| s.frame_id.clone())
        .unwrap_or_else(|| "world".into());
    if copy_inputs {
        w.tracklet(log)?;
    }
    for (i, scan) in log.scans.iter().enumerate() {
        // A frame with non-finite results is left out (flagged in the JSON instead): its
        // numbers would be written as null, which no reader takes back.
        let sound = |r: &'r TrackRun| -> Option<&'r TrackedFrame> {
            r.frames.get(i).filter(|f| f.non_finite().is_empty())
        };
        let boxes: Vec<TrackBox> = runs
            .iter()
            .filter_map(|r| {
                sound(r).map(|f| TrackBox {
                    track_id: r.track_id.clone(),
                    bbox: f.result.bbox,
                })
            })
            .collect();
        w.boxes(
            "/sdftrack/boxes",
            scan.time_ns,
            &frame_id,
            &boxes,
            TRACK_COLOR,
        )?;
        let mut used = Vec::new();
        for r in runs {
            if let Some(f) = sound(r) {
                used.extend_from_slice(&f.object_points);
            }
        }
        w.point_cloud("/sdftrack/object_points", scan.time_ns, &frame_id, &used)?;
        for r in runs {
            let Some(f) = sound(r) else { continue };
            let changed = i == 0 || r.frames.get(i - 1).is_some_and(|p| p.code != f.code);
            if !changed {
                continue;
            }
            let code: [f32; 64] = f.code.as_slice().try_into().context("code size")?;
            let half =
                [r.first_box.l, r.first_box.w, r.first_box.h].map(|v| 0.5 * v * r.model_scale);
            let mesh = decoder_mesh(model, &code, half, LOG_MESH_RESOLUTION)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let s = 1.0 / r.model_scale;
            let vertices: Vec<[f32; 3]> = mesh.vertices.iter().map(|v| v.map(|c| c * s)).collect();
            if !vertices.iter().flatten().all(|c| c.is_finite()) {
                continue;
            }
            // Indexed: each vertex once. With many tracks (--all-tracks) the shapes are most
            // of the log, and repeating every triangle's corners made it several times larger.
            w.indexed_mesh(
                "/sdftrack/shape",
                scan.time_ns,
                &frame_id,
                &r.track_id,
                f.result.pose,
                &vertices,
                &mesh.triangles,
                SHAPE_COLOR,
            )?;
        }
    }
    let mut meta = BTreeMap::new();
    meta.insert("version".to_string(), env!("CARGO_PKG_VERSION").to_string());
    meta.insert("model_crc32".to_string(), format!("{checksum:08x}"));
    meta.insert("settings".to_string(), format!("{config:?}"));
    meta.insert("input".to_string(), input_name.to_string());
    w.metadata("sdftrack", &meta)?;
    w.finish()?;
    Ok(())
}
