//! The standard suite, version 2: the synthetic standard suite plus targets that the training
//! family never produced and real recorded backgrounds.
//!
//! - 60 synthetic tracklets with family targets: exactly the standard suite of the same seed
//!   (`t000`-`t059`, the same bits as `--suite standard`);
//! - 20 synthetic tracklets with outside targets (`t060`-`t079`): the scenes of another
//!   standard-suite seed, each target swapped for a vehicle built outside the family;
//! - 40 tracklets composited into real scans with outside targets (`t080`-`t119`), spread over
//!   the scans listed in `scans.json` (see `cargo xtask fetch-scans`).
//!
//! Half the targets come from outside the family. The difficulty split (LiDAR_SOT rule) is
//! taken over the whole suite, from a first pass over each tracklet's first 10 frames.

use super::background::load_background;
use super::lidar::{BeamPattern, LidarConfig};
use super::output::{remove_suite, tracklet_file_name, SuiteEntry, SuiteIndex};
use super::real::{real_suite_specs_from, simulate_real_frames, RealBackground, RealSpec};
use super::spec::{TargetSource, TrackletSpec, DIFFICULTY_FRAMES};
use super::suite::{simulate_frames, split_by_points, suite, SimTracklet, SuiteKind};
use crate::log::{write_tracklet_file_with, Compression};
use rayon::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Synthetic tracklets with family targets (the standard suite).
pub const V2_SYNTHETIC_FAMILY: usize = 60;
/// Synthetic tracklets with outside targets.
pub const V2_SYNTHETIC_OUTSIDE: usize = 20;
/// Real-background tracklets (outside targets).
pub const V2_REAL: usize = 40;
/// Frames of each real-background tracklet.
pub const V2_REAL_FRAMES: usize = 100;
/// Offset of the seed whose scenes the outside synthetic tracklets reuse.
const OUTSIDE_SCENE_SEED: u64 = 0x0075_1DE5_CE4E_0000;

/// One tracklet of the suite, before it is simulated.
#[derive(Debug, Clone)]
pub enum V2Item {
    /// A simulated scene.
    Synthetic(TrackletSpec),
    /// A target composited into a recorded scan.
    Real(RealSpec),
}

impl V2Item {
    fn simulate(&self, frames: usize) -> Result<SimTracklet, String> {
        match self {
            V2Item::Synthetic(s) => Ok(simulate_frames(s, frames)),
            V2Item::Real(r) => simulate_real_frames(r, frames).map_err(|e| e.to_string()),
        }
    }

    fn frames(&self) -> usize {
        match self {
            V2Item::Synthetic(s) => s.frames,
            V2Item::Real(r) => r.frames,
        }
    }
}

#[derive(Debug, Deserialize)]
struct ScanList {
    scans: Vec<ScanListEntry>,
}

#[derive(Debug, Deserialize)]
struct ScanListEntry {
    /// File name (relative to the list), with an optional `@k` scan suffix for MCAP.
    background: String,
    /// `hdl64`, `os1-64` or anything else (beams estimated from the scan).
    sensor: String,
}

/// The real backgrounds of `scans_dir/scans.json` that can host a target at the suite's
/// distances (outdoor scans: an indoor one is skipped with a note in the returned list).
pub fn load_scan_list(scans_dir: &Path) -> Result<(Vec<RealBackground>, Vec<String>), String> {
    let list_path = scans_dir.join("scans.json");
    let text = std::fs::read_to_string(&list_path).map_err(|e| {
        format!(
            "{}: {e} (run `cargo xtask fetch-scans` to fetch the real scans)",
            list_path.display()
        )
    })?;
    let list: ScanList =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", list_path.display()))?;
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for e in list.scans {
        let path: PathBuf = scans_dir.join(&e.background);
        let bg = load_background(&path).map_err(|err| err.to_string())?;
        // A street scan reaches tens of metres; a room does not.
        let far = bg
            .points
            .iter()
            .filter(|p| (p[0] * p[0] + p[1] * p[1]).sqrt() > 25.0)
            .count();
        if far < bg.points.len() / 20 {
            skipped.push(format!(
                "{}: skipped (only {far} of {} returns beyond 25 m: not a street scan)",
                e.background,
                bg.points.len()
            ));
            continue;
        }
        let pattern = match e.sensor.as_str() {
            "hdl64" => Some(BeamPattern::Hdl64),
            "os1-64" => Some(BeamPattern::Os1_64),
            _ => None,
        };
        out.push(RealBackground::new(bg, pattern).map_err(|m| format!("{}: {m}", e.background))?);
    }
    if out.is_empty() {
        return Err(format!(
            "{}: no street scan to composite into",
            list_path.display()
        ));
    }
    Ok((out, skipped))
}

/// The items of suite v2 for `seed` over `backgrounds`, in file order.
pub fn suite_v2(seed: u64, backgrounds: &[RealBackground]) -> Vec<V2Item> {
    let mut items: Vec<V2Item> = suite(SuiteKind::Standard, seed)
        .into_iter()
        .take(V2_SYNTHETIC_FAMILY)
        .map(V2Item::Synthetic)
        .collect();
    for (k, mut s) in suite(SuiteKind::Standard, seed ^ OUTSIDE_SCENE_SEED)
        .into_iter()
        .take(V2_SYNTHETIC_OUTSIDE)
        .enumerate()
    {
        s.index = V2_SYNTHETIC_FAMILY + k;
        s.target_source = TargetSource::Outside;
        items.push(V2Item::Synthetic(s));
    }
    let base = V2_SYNTHETIC_FAMILY + V2_SYNTHETIC_OUTSIDE;
    let lidar = LidarConfig::default();
    for mut r in real_suite_specs_from(
        backgrounds,
        V2_REAL,
        V2_REAL_FRAMES,
        seed,
        &lidar,
        TargetSource::Outside,
    ) {
        r.index += base;
        items.push(V2Item::Real(r));
    }
    items
}

/// Simulates suite v2 of `seed` into `out_dir` (which must not exist or be empty), with the
/// real scans of `scans_dir`. `progress(done, total)` is called from worker threads.
pub fn run_simulate_v2(
    out_dir: &Path,
    seed: u64,
    scans_dir: &Path,
    compression: Compression,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<(SuiteIndex, Vec<String>), String> {
    let (backgrounds, notes) = load_scan_list(scans_dir)?;
    let items = suite_v2(seed, &backgrounds);
    if out_dir.exists()
        && std::fs::read_dir(out_dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(format!(
            "{}: the folder is not empty (suite files would be mixed with others)",
            out_dir.display()
        ));
    }
    let created = !out_dir.exists();
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let cleanup = || remove_suite(out_dir, items.len(), created);
    let total = items.len();
    let done = AtomicUsize::new(0);
    let run = || -> Result<SuiteIndex, String> {
        let prefix: Vec<f32> = items
            .par_iter()
            .map(|it| {
                it.simulate(DIFFICULTY_FRAMES.min(it.frames()))
                    .map(|t| t.mean_points_first10())
            })
            .collect::<Result<_, _>>()?;
        let difficulty = split_by_points(&prefix);
        let entries: Vec<SuiteEntry> = items
            .par_iter()
            .zip(difficulty.par_iter())
            .enumerate()
            .map(|(i, (it, &d))| {
                let mut sim = it.simulate(it.frames())?;
                sim.set_difficulty(d)
                    .insert("suite".to_string(), "v2".to_string());
                let file = tracklet_file_name(i);
                write_tracklet_file_with(out_dir.join(&file), &sim.tracklet, compression)
                    .map_err(|e| format!("{}: {e}", out_dir.join(&file).display()))?;
                progress(done.fetch_add(1, Ordering::SeqCst) + 1, total);
                Ok(SuiteEntry::new(file, &sim))
            })
            .collect::<Result<_, String>>()?;
        let index = SuiteIndex {
            suite: "v2".to_string(),
            seed,
            sensor: "hdl64 (synthetic) + the real scans' sensors".to_string(),
            h_res_deg: LidarConfig::default().h_res_deg,
            tracklets: entries,
        };
        let json = serde_json::to_string_pretty(&index).map_err(|e| e.to_string())?;
        let path = out_dir.join("suite.json");
        std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(index)
    };
    match run() {
        Ok(index) => Ok((index, notes)),
        Err(e) => {
            cleanup();
            Err(e)
        }
    }
}
