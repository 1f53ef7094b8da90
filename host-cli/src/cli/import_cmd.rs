//! `sdftrack import kitti`: a KITTI tracking sequence into an MCAP tracklet log.

use super::args::KittiArgs;
use super::output::Staged;
use super::progress::bar;
use anyhow::Context;
use sdftrack::kitti::{import_kitti, sequence_files, sequence_name, ImportOptions};
use sdftrack::log::LogWriter;

pub fn kitti(a: KittiArgs) -> anyhow::Result<()> {
    let seq = sequence_name(&a.seq);
    // The layout is checked before anything is created; the output may not be an input.
    let files = sequence_files(&a.root, &seq)?;
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("", files.calib.as_path())];
    inputs.extend(files.labels.iter().map(|p| ("", p.as_path())));
    inputs.extend(files.oxts.iter().map(|p| ("", p.as_path())));
    inputs.extend(files.scans.iter().map(|(_, p)| ("", p.as_path())));
    let staged = Staged::prepare(&inputs, &[("-o", a.output.as_path())])?;
    let opts = ImportOptions {
        seq: seq.clone(),
        classes: (!a.classes.is_empty()).then(|| a.classes.clone()),
        sensor_frame: a.sensor_frame,
    };
    let mut w = LogWriter::to_file_with(staged.file(0)?, &a.output, a.compression.get())?;
    let pb = bar(files.scans.len() as u64, "importing");
    let summary = import_kitti(&a.root, &opts, &mut w, |done, _| {
        pb.set_position(done as u64)
    })
    .with_context(|| format!("import kitti {} --seq {seq}", a.root.display()))?;
    pb.finish_and_clear();
    w.finish()?;
    staged.commit()?;
    let classes: std::collections::BTreeSet<&str> =
        summary.tracks.values().map(String::as_str).collect();
    println!(
        "wrote {}: sequence {seq}, {} scans in the {} frame, {} boxes of {} tracks ({})",
        a.output.display(),
        summary.frames,
        summary.frame_id,
        summary.boxes,
        summary.tracks.len(),
        classes.into_iter().collect::<Vec<_>>().join(", ")
    );
    if summary.tracks.is_empty() {
        eprintln!(
            "sdftrack: warning: no labelled boxes were imported: track with --init x,y,z,yaw,l,w,h"
        );
    }
    Ok(())
}
