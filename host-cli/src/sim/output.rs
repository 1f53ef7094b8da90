//! Writing a suite to disk: one MCAP file per tracklet plus `suite.json`.

use super::lidar::LidarConfig;
use super::spec::{DIFFICULTY_FRAMES, SIM_METADATA};
use super::suite::{simulate_frames, simulate_full, split_by_points, suite};
use super::suite::{Difficulty, SimTracklet, SuiteKind};
use crate::log::{write_tracklet_file_with, Compression, LogError};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Options of [`run_simulate`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimOptions {
    /// The LiDAR every tracklet of the suite uses.
    pub lidar: LidarConfig,
    /// Chunk compression of the tracklet logs.
    pub compression: Compression,
}

/// Why a suite could not be written.
#[derive(Debug)]
pub enum SimError {
    /// A bad option (what is wrong).
    Options(String),
    /// A file-system error on `path`.
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        message: String,
    },
    /// The log writer failed.
    Log(LogError),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Options(m) => write!(f, "invalid simulator option: {m}"),
            SimError::Io { path, message } => write!(f, "{}: {message}", path.display()),
            SimError::Log(e) => write!(f, "writing a tracklet: {e}"),
        }
    }
}

impl std::error::Error for SimError {}

/// One line of `suite.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SuiteEntry {
    /// File name, relative to the suite directory (`t000.mcap`).
    pub file: String,
    /// `easy`, `medium` or `hard`.
    pub difficulty: String,
    /// Mean target points over the first 10 frames.
    pub mean_points_first10: f32,
    /// Mean target points over all frames.
    pub mean_points: f32,
    /// Mean sensor-to-target distance (m).
    pub mean_distance: f32,
    /// Number of scans.
    pub frames: usize,
    /// The target's class.
    pub class: String,
    /// The target's shape index in its source's stream.
    pub shape_index: u32,
    /// Where the target's shape comes from: `family` (held out) or `outside`.
    pub shape_source: String,
    /// The target's manoeuvre.
    pub maneuver: String,
    /// The sensor's motion.
    pub ego: String,
}

impl SuiteEntry {
    /// The entry of `sim`, written as `file`, once its difficulty is set (its class comes
    /// from the log's simulator metadata).
    pub fn new(file: String, sim: &SimTracklet) -> SuiteEntry {
        let spec = &sim.spec;
        let class = sim
            .tracklet
            .metadata
            .get(SIM_METADATA)
            .and_then(|m| m.get("class"))
            .cloned()
            .unwrap_or_default();
        SuiteEntry {
            file,
            difficulty: sim.difficulty.map_or("", Difficulty::name).to_string(),
            mean_points_first10: sim.mean_points_first10(),
            mean_points: sim.mean_points(),
            mean_distance: sim.mean_distance(),
            frames: sim.target_points.len(),
            class,
            shape_index: spec.target_shape,
            shape_source: spec.target_source.name().to_string(),
            maneuver: spec.maneuver.name().to_string(),
            ego: spec.ego.name().to_string(),
        }
    }
}

/// `suite.json`: what [`run_simulate`] wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SuiteIndex {
    /// `standard` or `mini`.
    pub suite: String,
    /// The suite seed.
    pub seed: u64,
    /// The beam pattern.
    pub sensor: String,
    /// Horizontal resolution (deg).
    pub h_res_deg: f32,
    /// One entry per tracklet, in suite order.
    pub tracklets: Vec<SuiteEntry>,
}

/// File name of tracklet `i`.
pub fn tracklet_file_name(i: usize) -> String {
    format!("t{i:03}.mcap")
}

/// Removes what a failed suite run wrote into `dir`: tracklets `0..count`, `suite.json`, and
/// the folder itself if the run `created` it (and it is empty now).
pub(crate) fn remove_suite(dir: &Path, count: usize, created: bool) {
    for i in 0..count {
        let _ = std::fs::remove_file(dir.join(tracklet_file_name(i)));
    }
    let _ = std::fs::remove_file(dir.join("suite.json"));
    if created {
        let _ = std::fs::remove_dir(dir);
    }
}

/// A suite folder must be new or empty: writing into a used one would overwrite some files
/// and keep others (a stale tracklet that `eval` then counts).
fn refuse_non_empty(out_dir: &Path) -> Result<(), SimError> {
    let io = |message: String| SimError::Io {
        path: out_dir.to_path_buf(),
        message,
    };
    match std::fs::symlink_metadata(out_dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(e.to_string())),
        Ok(m) if !m.is_dir() => return Err(io("is not a folder".into())),
        Ok(_) => {}
    }
    let mut entries = std::fs::read_dir(out_dir).map_err(|e| io(e.to_string()))?;
    if let Some(first) = entries.next() {
        let name = first
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .unwrap_or_default();
        return Err(io(format!(
            "the folder is not empty (it holds {name:?}, ...): a suite goes into a new or empty folder"
        )));
    }
    Ok(())
}

/// Simulates suite `kind` of `seed` with `options` into `out_dir` (created if missing): one
/// MCAP per tracklet and `suite.json`. An existing `out_dir` must be empty. `progress(done,
/// total)` is called (from worker threads) as tracklets finish. On error everything written so
/// far is removed.
///
/// Two passes: the first 10 scans of every tracklet give the difficulty split; the full
/// simulation then writes each file (with its difficulty in the metadata) as soon as it is
/// done, so the whole suite never has to be held in memory.
pub fn run_simulate(
    out_dir: &Path,
    kind: SuiteKind,
    seed: u64,
    options: &SimOptions,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<SuiteIndex, SimError> {
    options.lidar.validate().map_err(SimError::Options)?;
    refuse_non_empty(out_dir)?;
    let created_dir = !out_dir.exists();
    std::fs::create_dir_all(out_dir).map_err(|e| SimError::Io {
        path: out_dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut specs = suite(kind, seed);
    for s in &mut specs {
        s.lidar = options.lidar;
    }
    let total = specs.len();
    let prefix: Vec<f32> = specs
        .par_iter()
        .map(|s| simulate_frames(s, DIFFICULTY_FRAMES).mean_points_first10())
        .collect();
    let difficulty = split_by_points(&prefix);

    let done = AtomicUsize::new(0);
    let written: Vec<Result<SuiteEntry, (PathBuf, SimError)>> = specs
        .par_iter()
        .zip(difficulty.par_iter())
        .map(|(spec, &d)| {
            let mut sim = simulate_full(spec);
            // The split of the whole suite, from the first pass.
            sim.set_difficulty(d);
            let file = tracklet_file_name(spec.index);
            let path = out_dir.join(&file);
            let res = write_tracklet_file_with(&path, &sim.tracklet, options.compression)
                .map_err(SimError::Log);
            let n = done.fetch_add(1, Ordering::SeqCst) + 1;
            progress(n, total);
            res.map_err(|e| (path, e))?;
            Ok(SuiteEntry::new(file, &sim))
        })
        .collect();

    let cleanup = |dir: &Path| remove_suite(dir, total, created_dir);
    let mut entries = Vec::with_capacity(total);
    for r in written {
        match r {
            Ok(e) => entries.push(e),
            Err((_, e)) => {
                cleanup(out_dir);
                return Err(e);
            }
        }
    }
    let index = SuiteIndex {
        suite: kind.name().to_string(),
        seed,
        sensor: options.lidar.pattern.name().to_string(),
        h_res_deg: options.lidar.h_res_deg,
        tracklets: entries,
    };
    let json_path = out_dir.join("suite.json");
    let json = serde_json::to_string_pretty(&index).map_err(|e| SimError::Io {
        path: json_path.clone(),
        message: e.to_string(),
    });
    let res = json.and_then(|j| {
        std::fs::write(&json_path, j).map_err(|e| SimError::Io {
            path: json_path.clone(),
            message: e.to_string(),
        })
    });
    if let Err(e) = res {
        cleanup(out_dir);
        return Err(e);
    }
    Ok(index)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_that_is_not_empty_is_refused_and_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let stale = dir.path().join("t007.mcap");
        std::fs::write(&stale, b"an old tracklet").unwrap();
        let err = run_simulate(
            dir.path(),
            SuiteKind::Mini,
            1,
            &SimOptions::default(),
            |_, _| {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("not empty"), "{err}");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "nothing written");
        assert_eq!(std::fs::read(&stale).unwrap(), b"an old tracklet");
        // A file where the folder should be.
        let err = run_simulate(
            &stale,
            SuiteKind::Mini,
            1,
            &SimOptions::default(),
            |_, _| {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("not a folder"), "{err}");
    }
}
