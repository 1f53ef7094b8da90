//! `sdftrack demo`: the README's first command. Needs no files.

use super::args::DemoArgs;
use super::model_arg::load_model;
use super::output::Staged;
use super::track_cmd::{write_output, OutputOptions, Provenance};
use anyhow::Context;
use sdftrack::log::LogWriter;
use sdftrack::pipeline::{ground_truth, track, TrackOptions};
use sdftrack::plot::{bev_scan, colors};
use sdftrack::shape_log::DEFAULT_MESH_THRESHOLD;
use sdftrack::sim::{simulate, suite, SuiteKind};
use sdftrack_core::metrics::TrackingMetrics;
use sdftrack_core::track::TrackerConfig;

pub fn run(a: DemoArgs) -> anyhow::Result<()> {
    // A tracklet of the standard suite's kind at a moderate range, shortened for the demo.
    let specs = suite(SuiteKind::Standard, a.seed);
    let mut spec = specs
        .iter()
        .find(|s| (12.0..25.0).contains(&s.distance))
        .or_else(|| specs.first())
        .cloned()
        .context("the simulator produced no tracklet")?;
    spec.frames = a.frames.max(2);
    eprintln!(
        "simulating {} frames of a {:.0} m tracklet (seed {})...",
        spec.frames, spec.distance, a.seed
    );
    let log = simulate(&spec);
    let (model, crc) = load_model(None)?;
    let config = TrackerConfig::fast();
    let run = track(
        &*model,
        &log,
        &TrackOptions {
            config,
            keep_points: true,
            ..TrackOptions::default()
        },
    )?;

    let gt = ground_truth(&log, &run.track_id);
    let mut m = TrackingMetrics::new();
    for (f, g) in run.frames.iter().zip(gt.iter()).skip(1) {
        if let Some(g) = g {
            m.push_boxes(g, &f.result.bbox);
        }
    }
    m.end_tracklet();
    let shape = sdftrack::shape_eval::score_tracklet_shape(
        &log,
        &run,
        &*model,
        sdftrack::shape_eval::ScoredShape::Decoder,
    );

    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create", a.out.display()))?;
    let mcap = a.out.join("demo.mcap");
    let png = a.out.join("demo.png");
    // Both files or neither, never over a link or special file.
    let staged = Staged::prepare(&[], &[("--output", &mcap), ("--output", &png)])?;
    let out = OutputOptions {
        copy_inputs: true,
        compression: a.compression.get(),
        ros2: None,
        mesh_threshold: DEFAULT_MESH_THRESHOLD,
    };
    let prov = Provenance {
        input: format!(
            "simulated demo tracklet (seed {}, {} frames)",
            a.seed, spec.frames
        ),
        input_file: None,
        model: "shipped f32 model".into(),
        model_crc32: crc,
        settings: [
            ("seed", a.seed.to_string()),
            ("frames", spec.frames.to_string()),
            ("preset", "fast".to_string()),
            ("compression", out.compression.name().to_string()),
            ("mesh_threshold", DEFAULT_MESH_THRESHOLD.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
    };
    write_output(
        LogWriter::to_file_with(staged.file(0)?, &mcap, out.compression)?,
        &out,
        &log,
        std::slice::from_ref(&run),
        &*model,
        &prov,
        &config,
    )?;
    let last = log.scans.len() - 1;
    let mut boxes = vec![];
    if let Some(Some(g)) = gt.get(last) {
        boxes.push((*g, colors::GREEN));
    }
    if let Some(f) = run.frames.last() {
        boxes.push((f.result.bbox, colors::RED));
    }
    bev_scan(&log.scans[last].points, &boxes, staged.temp_path(1))
        .map_err(|e| anyhow::anyhow!("{}: {e}", png.display()))?;
    staged.commit()?;

    println!(
        "sdftrack demo: tracked a simulated {} over {} frames",
        log.metadata
            .get(sdftrack::sim::SIM_METADATA)
            .and_then(|s| s.get("class"))
            .map_or("vehicle", |c| c.as_str()),
        run.frames.len()
    );
    println!(
        "  Success {:.1}  Precision {:.1}  mean IoU {:.3}",
        m.success(),
        m.precision(),
        m.accuracy()
    );
    if let Some(s) = shape {
        println!(
            "  shape: ACD {:.2} (m^2 x100), Recall@0.2 m {:.1} % against the true surface",
            100.0 * s.acd_surface,
            s.recall_surface
        );
    }
    println!(
        "  {:.1} frames/s on one core (tracking loop)",
        run.frames.len() as f64 / run.seconds.max(1e-9)
    );
    println!(
        "wrote {} (scans, ground truth, tracked boxes, shape, points used)",
        mcap.display()
    );
    println!(
        "wrote {} (bird's-eye view of the last scan: green truth, red tracked)",
        png.display()
    );
    println!(
        "view the log in Foxglove: open {} (File > Open local file) and add a 3D panel",
        mcap.display()
    );
    Ok(())
}
