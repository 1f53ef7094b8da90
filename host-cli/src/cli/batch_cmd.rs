//! `sdftrack batch`: a manifest's tracklets (or one shard of them) into a folder, resumably
//! (`sdftrack::batch`, docs/batch.md).

use super::args::BatchArgs;
use super::progress::bar;
use anyhow::bail;
use sdftrack::batch::{read_manifest, run_shard, write_summary, BatchModel, Settings};
use std::sync::atomic::{AtomicUsize, Ordering};

pub fn run(a: BatchArgs) -> anyhow::Result<()> {
    let manifest = read_manifest(&a.manifest)?;
    let model = BatchModel::load(a.tracker.model.path())?;
    let settings = Settings {
        tracker: a.tracker.flags(),
        model: a.tracker.model.file.clone(),
        points_topic: a.points_topic.clone(),
        boxes_topic: a.boxes_topic.clone(),
        mesh: a.mesh,
    };
    let shard = a.shard;
    let in_shard = manifest
        .entries
        .iter()
        .filter(|e| shard.contains(e.index))
        .count();
    eprintln!(
        "batch: shard {}/{}: {in_shard} of {} tracklets, preset {}, into {}",
        shard.index,
        shard.count,
        manifest.entries.len(),
        settings.tracker.label(),
        a.output.display()
    );
    let pb = bar(in_shard as u64, "batch");
    // Without a terminal (a cluster job's log) the bar is hidden: one line per tracklet.
    let log_lines = !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let finished = AtomicUsize::new(0);
    let report = run_shard(&manifest, &a.output, shard, &settings, &model, &|e, r| {
        pb.inc(1);
        let k = finished.fetch_add(1, Ordering::Relaxed) + 1;
        let name = e.output_name();
        match r {
            Ok(o) => {
                for w in &o.warnings {
                    pb.suspend(|| eprintln!("sdftrack: warning: {}: {w}", e.log_path.display()));
                }
                if log_lines {
                    eprintln!(
                        "batch: {k} done: {name}: {} frames in {:.1} s",
                        o.frames, o.seconds
                    );
                }
            }
            Err(err) => pb.suspend(|| eprintln!("batch: {name} failed: {err:#}")),
        }
    })?;
    pb.finish_and_clear();
    let summary = write_summary(
        &a.output,
        &shard.summary_name(),
        &report.json(&a.manifest, &settings, model.crc, "sdftrack batch"),
    )?;
    eprintln!(
        "batch: shard {}/{}: {} tracked ({} frames, {:.1} frames/s on {} threads), {} already complete, {} failed; wrote {}",
        shard.index,
        shard.count,
        report.tracked,
        report.frames,
        if report.wall_seconds > 0.0 {
            report.frames as f64 / report.wall_seconds
        } else {
            0.0
        },
        report.threads,
        report.already_complete,
        report.failed.len(),
        summary.display()
    );
    if !report.failed.is_empty() {
        bail!(
            "{} of {} tracklets of shard {}/{} failed (listed in {}); run the same command again to retry them",
            report.failed.len(),
            report.entries,
            shard.index,
            shard.count,
            summary.display()
        );
    }
    Ok(())
}
