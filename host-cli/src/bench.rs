//! `sdftrack bench`: the tracker's frames per second per object on one core, every preset,
//! on simulated tracklets of the mini suite (tracking loop only; decoding excluded).

use crate::accel::{HostDecoder, Level};
use crate::log::Tracklet;
use crate::pipeline::{track, TrackOptions};
use crate::sim::{simulate, suite, SuiteKind};
use sdftrack_core::model::{DefaultMlp, DefaultQMlp};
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

/// Tracks the mini suite's tracklets on the calling thread until `frames` frames per preset:
/// every preset on the f32 `model`, then `fast` and `embedded` on the int8 `qmodel`.
pub fn measure(model: &DefaultMlp, qmodel: &DefaultQMlp, frames: usize) -> Vec<BenchRow> {
    let tracklets: Vec<_> = suite(SuiteKind::Mini, 1)
        .into_iter()
        .map(|s| simulate(&s))
        .collect();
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
    let mut rows: Vec<BenchRow> = wanted
        .into_iter()
        .map(|(p, c, l, b)| run(model, &tracklets, &format!("{p} [{}]", l.name()), c, l, b))
        .collect();
    let mut int8 = vec![("fast", TrackerConfig::fast(), best)];
    if best != Level::Baseline {
        int8.push(("fast", TrackerConfig::fast(), Level::Baseline));
    }
    int8.push(("embedded", TrackerConfig::embedded(), best));
    for (p, c, l) in int8 {
        let name = format!("{p}, int8 model [{}]", l.name());
        rows.push(run(qmodel, &tracklets, &name, c, l, frames));
    }
    rows
}

/// Passes per row; the fastest is kept (other load on a shared machine only ever adds time).
pub const PASSES: usize = 3;

/// One row: `config` on `model` at `kernels` over the tracklets, round and round, until
/// `budget` frames; the fastest of [`PASSES`] passes over the same frames.
fn run<D: HostDecoder>(
    model: &D,
    tracklets: &[Tracklet],
    preset: &str,
    config: TrackerConfig,
    kernels: Level,
    budget: usize,
) -> BenchRow {
    let opts = TrackOptions {
        config,
        kernels,
        ..TrackOptions::default()
    };
    let pass = || {
        let (mut n, mut secs, mut pts) = (0usize, 0.0f64, 0.0f64);
        'outer: loop {
            for t in tracklets {
                let Ok(run) = track(model, t, &opts) else {
                    continue;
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
        BenchRow {
            preset: preset.into(),
            frames: n,
            seconds: secs,
            mean_points: pts / n.max(1) as f64,
        }
    };
    let mut best = pass();
    for _ in 1..PASSES {
        let r = pass();
        if r.seconds < best.seconds {
            best = r;
        }
    }
    best
}
