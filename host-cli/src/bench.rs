//! `sdftrack bench`: the tracker's frames per second per object on one core, every preset,
//! on simulated tracklets of the mini suite (tracking loop only; decoding excluded).

use crate::accel::{HostDecoder, Level};
use crate::log::Tracklet;
use crate::pipeline::{track, track_span, Stepper, TrackOptions};
use crate::sim::{simulate, suite, SuiteKind};
use sdftrack_core::model::{DefaultMlp, DefaultQMlp, SdfDecoder, SdfGrad};
use sdftrack_core::track::TrackerConfig;
use std::cell::Cell;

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
    /// The decoder's work per frame, counted over the same tracklets.
    pub work: DecoderWork,
}

/// Points through the decoder per frame, by kind of pass: a cost that no other load on the
/// machine changes, and the one a microcontroller pays in proportion.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DecoderWork {
    /// Forward passes (SDF values only).
    pub forward: f64,
    /// Backward passes for df/dp (the pose solve).
    pub backward: f64,
    /// Backward passes with df/dz too (the code solve).
    pub backward_dz: f64,
}

/// A decoder that counts the points of each kind of pass and hands them on.
struct Counting<'a, D> {
    inner: &'a D,
    forward: Cell<u64>,
    backward: Cell<u64>,
    backward_dz: Cell<u64>,
}

impl<D: SdfDecoder<64>> SdfDecoder<64> for Counting<'_, D> {
    type Prepared = D::Prepared;
    type Scratch = D::Scratch;

    fn new_scratch() -> Self::Scratch {
        D::new_scratch()
    }
    fn prepare(&self, z: &[f32; 64]) -> Self::Prepared {
        self.inner.prepare(z)
    }
    fn eval(&self, code: &Self::Prepared, points: &[[f32; 3]], out: &mut [f32]) {
        self.forward.set(self.forward.get() + points.len() as u64);
        self.inner.eval(code, points, out);
    }
    fn eval_grad(
        &self,
        code: &Self::Prepared,
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 64]]>,
        scratch: &mut Self::Scratch,
    ) {
        let count = if dz.is_some() {
            &self.backward_dz
        } else {
            &self.backward
        };
        count.set(count.get() + points.len() as u64);
        self.inner.eval_grad(code, points, out, dz, scratch);
    }
    fn mean_code(&self) -> [f32; 64] {
        self.inner.mean_code()
    }
}

/// [`DecoderWork`] of `config` on `model` over the frames a pass of [`measure`] tracks: whole
/// tracklets, round and round, until `budget` frames (the decoder's own kernels: the counts do
/// not depend on the vector unit).
pub fn decoder_work<D: SdfDecoder<64>>(
    model: &D,
    tracklets: &[Tracklet],
    config: TrackerConfig,
    budget: usize,
) -> DecoderWork {
    let counting = Counting {
        inner: model,
        forward: Cell::new(0),
        backward: Cell::new(0),
        backward_dz: Cell::new(0),
    };
    let opts = TrackOptions {
        config,
        ..TrackOptions::default()
    };
    let frames = round_and_round(tracklets, budget, |t| {
        let Ok(span) = track_span(t, &opts) else {
            return 0;
        };
        let mut stepper = Stepper::new(&counting, span.track_id, span.first_box, &opts);
        let scans = t.scans.get(span.scans).unwrap_or(&[]);
        for scan in scans {
            stepper.step(scan);
        }
        scans.len()
    });
    let per_frame = |c: &Cell<u64>| c.get() as f64 / frames.max(1) as f64;
    DecoderWork {
        forward: per_frame(&counting.forward),
        backward: per_frame(&counting.backward),
        backward_dz: per_frame(&counting.backward_dz),
    }
}

/// Calls `track` on the tracklets in turn, round and round, until the frames it reports reach
/// `budget` (whole tracklets; a round that tracks nothing ends it); returns the frames.
fn round_and_round(
    tracklets: &[Tracklet],
    budget: usize,
    mut track: impl FnMut(&Tracklet) -> usize,
) -> usize {
    let mut frames = 0;
    loop {
        let before = frames;
        for t in tracklets {
            frames += track(t);
            if frames >= budget {
                return frames;
            }
        }
        if frames == before {
            return frames;
        }
    }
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
    // With AVX-512, fast on AVX2 too: each level against the one below, in the same run.
    let below: Vec<Level> = [Level::Avx2, Level::Baseline]
        .into_iter()
        .filter(|&l| l < best)
        .collect();
    let mut wanted = vec![("fast", TrackerConfig::fast(), best, frames)];
    for &l in &below {
        wanted.push(("fast", TrackerConfig::fast(), l, frames));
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
    for &l in &below {
        int8.push(("fast", TrackerConfig::fast(), l));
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
        let (mut secs, mut pts) = (0.0f64, 0.0f64);
        let n = round_and_round(tracklets, budget, |t| {
            let Ok(run) = track(model, t, &opts) else {
                return 0;
            };
            secs += run.seconds;
            pts += run
                .frames
                .iter()
                .map(|f| f64::from(f.result.points_used))
                .sum::<f64>();
            run.frames.len()
        });
        BenchRow {
            preset: preset.into(),
            frames: n,
            seconds: secs,
            mean_points: pts / n.max(1) as f64,
            work: DecoderWork::default(),
        }
    };
    let mut best = pass();
    for _ in 1..PASSES {
        let r = pass();
        if r.seconds < best.seconds {
            best = r;
        }
    }
    best.work = decoder_work(model, tracklets, config, budget);
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoder_work_counts_the_solvers_passes() {
        // Without the multi-start and the shape updates, a solved frame takes exactly
        // `coarse + pose` backward passes over its points (the SDF-only phase's start and
        // every candidate of it, the full-loss phase's candidates but its last, its start
        // being handed over), and one forward pass for the last candidate; a solve that
        // ends on an earlier estimate takes one more for its residuals.
        let model = crate::model_io::load_default();
        let tracklet = simulate(&suite(SuiteKind::Mini, 1)[0]);
        let mut config = TrackerConfig::fast();
        config.multi_start = false;
        config.adapt_frames = 0;
        config.init_code = false;
        let work = decoder_work(&*model, std::slice::from_ref(&tracklet), config, 1);
        let opts = TrackOptions {
            config,
            ..TrackOptions::default()
        };
        let run = track(&*model, &tracklet, &opts).expect("tracks");
        let frames = run.frames.len() as f64;
        let (mut passes, mut solved, mut other) = (0.0, 0.0, 0.0);
        for f in &run.frames {
            let n = f64::from(f.result.points_used);
            passes += f64::from(f.result.iterations) * n;
            if f.result.iterations > 0 {
                assert_eq!(f.result.iterations, config.coarse_iters + config.pose_iters);
                solved += n;
            } else {
                // Frame 0 (its residuals at the given box), or a frame with too few points.
                other += n;
            }
        }
        assert!(solved > 0.0);
        assert_eq!(work.backward, passes / frames);
        assert_eq!(work.backward_dz, 0.0);
        assert!(work.forward >= solved / frames, "{work:?}");
        assert!(work.forward <= (2.0 * solved + other) / frames, "{work:?}");
        // The shape updates add backward passes with df/dz, and the embedded preset does
        // less of everything than fast.
        let all = |c| decoder_work(&*model, std::slice::from_ref(&tracklet), c, 1);
        let (fast, embedded) = (all(TrackerConfig::fast()), all(TrackerConfig::embedded()));
        assert!(fast.backward_dz > 0.0 && embedded.backward_dz > 0.0);
        assert!(embedded.forward < fast.forward, "{embedded:?} {fast:?}");
        assert!(embedded.backward < fast.backward, "{embedded:?} {fast:?}");
        assert!(
            embedded.backward_dz < fast.backward_dz,
            "{embedded:?} {fast:?}"
        );
    }
}
