//! `sdftrack bench`: the tracker's frames per second per object on one core, every preset,
//! on simulated tracklets of the mini suite (tracking loop only; decoding excluded).

use crate::accel::Level;
use crate::pipeline::{track, TrackOptions};
use crate::sim::{simulate, suite, SuiteKind};
use sdftrack_core::model::DefaultMlp;
use sdftrack_core::track::TrackerConfig;

/// One preset's measurement.
#[derive(Debug, Clone)]
pub struct BenchRow {
    /// Preset name and the kernels' level.
    pub preset: String,
    /// Frames tracked.
    pub frames: usize,
    /// Seconds spent in the tracking loop.
    pub seconds: f64,
    /// Mean points used per frame.
    pub mean_points: f64,
}

impl BenchRow {
    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-12)
    }
}

/// Tracks the mini suite's tracklets on the calling thread until `frames` frames per preset.
pub fn measure(model: &DefaultMlp, frames: usize) -> Vec<BenchRow> {
    let tracklets: Vec<_> = suite(SuiteKind::Mini, 1)
        .into_iter()
        .map(|s| simulate(&s))
        .collect();
    let mut rows = Vec::new();
    let best = Level::detect();
    // fast on the widest kernels and on the baseline ones (the same bits), the first
    // release as it ran (baseline kernels), and the paper preset.
    let mut wanted = vec![("fast", TrackerConfig::fast(), best, frames)];
    if best != Level::Baseline {
        wanted.push(("fast", TrackerConfig::fast(), Level::Baseline, frames));
    }
    wanted.push(("embedded", TrackerConfig::embedded(), best, frames));
    wanted.push((
        "fast v1 (first release)",
        TrackerConfig::fast_v1(),
        Level::Baseline,
        frames,
    ));
    wanted.push(("paper", TrackerConfig::paper(), best, (frames / 10).max(5)));
    let rows_wanted = wanted
        .into_iter()
        .map(|(p, c, l, b)| (format!("{p} [{}]", l.name()), c, l, b));
    for (preset, config, kernels, budget) in rows_wanted {
        let (mut n, mut secs, mut pts) = (0usize, 0.0f64, 0.0f64);
        'outer: loop {
            for t in &tracklets {
                let run = match track(
                    model,
                    t,
                    &TrackOptions {
                        config,
                        kernels,
                        ..TrackOptions::default()
                    },
                ) {
                    Ok(r) => r,
                    Err(_) => continue,
                };
                n += run.frames.len();
                secs += run.seconds;
                pts += run
                    .frames
                    .iter()
                    .map(|f| f64::from(f.result.points_used))
                    .sum::<f64>();
                if n >= budget {
                    break 'outer;
                }
            }
            if tracklets.is_empty() {
                break;
            }
        }
        rows.push(BenchRow {
            preset,
            frames: n,
            seconds: secs,
            mean_points: pts / n.max(1) as f64,
        });
    }
    rows
}
