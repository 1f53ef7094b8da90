//! `sdftrack track`: one log in, the tracked boxes, shapes and points out.

use super::args::TrackArgs;
use super::progress::bar;
use super::shape_cmds::{blob_crc, load_model};
use anyhow::{bail, Context};
use sdftrack::log::{read_tracklet_file, LogWriter, ReadOptions, TrackBox, Tracklet};
use sdftrack::model_io::{parse_model, parse_qmodel, read_model_file};
use sdftrack::pipeline::{track, TrackOptions, TrackRun};
use sdftrack::shape_eval::decoder_mesh;
use sdftrack_core::model::quant::FORMAT_INT8;
use sdftrack_core::model::{BlobHeader, DefaultMlp, DefaultQMlp, ModelError, SdfDecoder};
use serde_json::json;
use std::collections::BTreeMap;
use std::io::Write;

/// Grid resolution of the per-frame shape mesh in the output log (a light mesh for viewing;
/// `sdftrack mesh` exports finer ones).
const LOG_MESH_RESOLUTION: usize = 20;

const TRACK_COLOR: [f32; 4] = [0.1, 0.9, 0.2, 0.8];
const SHAPE_COLOR: [f32; 4] = [0.3, 0.6, 1.0, 0.6];

pub fn run(a: TrackArgs) -> anyhow::Result<()> {
    let opts = ReadOptions {
        points_topic: a.points_topic.clone(),
        boxes_topic: a.boxes_topic.clone(),
        track_id: a.track_id.clone(),
    };
    let log = read_tracklet_file(&a.input, &opts)?;
    // An int8 model file (from `sdftrack quantize`) tracks with the int8 decoder.
    match a.tracker.model.as_deref() {
        Some(path) => match read_model_file(path, parse_any)? {
            (AnyModel::Int8(q), bytes) => run_with(&a, &log, &*q, blob_crc(&bytes)),
            (AnyModel::F32(m), bytes) => run_with(&a, &log, &*m, blob_crc(&bytes)),
        },
        None => {
            let (model, checksum) = load_model(None)?;
            run_with(&a, &log, &*model, checksum)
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

fn run_with<D>(a: &TrackArgs, log: &Tracklet, model: &D, checksum: u32) -> anyhow::Result<()>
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
    write_output(
        &a.output,
        a.copy_inputs,
        &input_name,
        log,
        &runs,
        model,
        checksum,
        &config,
    )?;
    if let Some(path) = &a.json {
        write_json(path, &runs)?;
    }
    for r in &runs {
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

/// One JSON object per frame and track.
pub fn frame_json(r: &TrackRun, i: usize) -> serde_json::Value {
    let f = &r.frames[i];
    let p = f.result.pose;
    json!({
        "track_id": r.track_id,
        "frame": i,
        "time_ns": f.time_ns,
        "pose": {"x": p.x, "y": p.y, "z": p.z, "yaw": p.yaw},
        "size": {"l": f.result.bbox.l, "w": f.result.bbox.w, "h": f.result.bbox.h},
        "points_used": f.result.points_used,
        "points_in_crop": f.result.points_in_crop,
        "invalid_points": f.result.invalid_points,
        "sdf_loss": f.result.sdf_loss,
        "chamfer_loss": f.result.chamfer_loss,
        "iterations": f.result.iterations,
        "shape_updated": f.result.shape_updated,
        "health": format!("{:?}", f.result.health),
    })
}

fn write_json(path: &std::path::Path, runs: &[TrackRun]) -> anyhow::Result<()> {
    let mut text = String::new();
    for r in runs {
        for i in 0..r.frames.len() {
            text.push_str(&frame_json(r, i).to_string());
            text.push('\n');
        }
    }
    if path.as_os_str() == "-" {
        std::io::stdout().write_all(text.as_bytes())?;
        return Ok(());
    }
    let tmp = path.with_extension("json.partial");
    std::fs::write(&tmp, text).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}

/// Writes the output channels of formats.md (and the inputs with `copy_inputs`).
#[allow(clippy::too_many_arguments)]
pub fn write_output<D>(
    output: &std::path::Path,
    copy_inputs: bool,
    input_name: &str,
    log: &Tracklet,
    runs: &[TrackRun],
    model: &D,
    checksum: u32,
    config: &sdftrack_core::track::TrackerConfig,
) -> anyhow::Result<()>
where
    D: SdfDecoder<64> + Sync,
    D::Prepared: Sync,
{
    let mut w = LogWriter::create(output)?;
    let frame_id = log
        .scans
        .first()
        .map(|s| s.frame_id.clone())
        .unwrap_or_else(|| "world".into());
    if copy_inputs {
        w.tracklet(log)?;
    }
    for (i, scan) in log.scans.iter().enumerate() {
        let boxes: Vec<TrackBox> = runs
            .iter()
            .filter_map(|r| {
                r.frames.get(i).map(|f| TrackBox {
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
            if let Some(f) = r.frames.get(i) {
                used.extend_from_slice(&f.object_points);
            }
        }
        w.point_cloud("/sdftrack/object_points", scan.time_ns, &frame_id, &used)?;
        for r in runs {
            let Some(f) = r.frames.get(i) else { continue };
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
            let tris: Vec<[f32; 3]> = mesh
                .triangles
                .iter()
                .flat_map(|t| t.map(|v| mesh.vertices[v as usize].map(|c| c * s)))
                .collect();
            w.triangle_mesh(
                "/sdftrack/shape",
                scan.time_ns,
                &frame_id,
                &r.track_id,
                f.result.pose,
                &tris,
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
