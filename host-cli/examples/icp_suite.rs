//! Tracks a simulated suite with the standard ICP baseline, and for comparison with the
//! tracker at `eval::baseline_config` (SDF term off), and prints each tracklet's mean IoU and
//! the tracking speed: `cargo run --release --example icp_suite -- [mini|standard] [SEED] [refit]`.

use sdftrack::core::model::DefaultMlp;
use sdftrack::icp::{track_icp_with, IcpConfig};
use sdftrack::log::Tracklet;
use sdftrack::pipeline::{scored_frames, track, TrackOptions, TrackRun};
use sdftrack::sim::{simulate, suite, SuiteKind};

/// Totals of one method over the suite.
#[derive(Debug, Default)]
struct Totals {
    frames: usize,
    seconds: f64,
    iou_sum: f64,
    scored: usize,
}

impl Totals {
    /// Adds a run; returns its mean IoU (frames after the first with a ground-truth box).
    fn add(&mut self, t: &Tracklet, run: &TrackRun) -> f64 {
        let ious: Vec<f64> = scored_frames(t, run)
            .map(|(g, f)| f64::from(sdftrack::core::metrics::iou_3d(&g, &f.result.bbox)))
            .collect();
        self.frames += run.frames.len();
        self.seconds += run.seconds;
        self.iou_sum += ious.iter().sum::<f64>();
        self.scored += ious.len();
        ious.iter().sum::<f64>() / ious.len().max(1) as f64
    }

    fn line(&self, name: &str) -> String {
        format!(
            "{name}: mean IoU {:.3} over {} frames, {:.1} frames/s ({} frames, {:.2} s)",
            self.iou_sum / self.scored.max(1) as f64,
            self.scored,
            self.frames as f64 / self.seconds.max(1e-12),
            self.frames,
            self.seconds
        )
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let kind = match args.first().map(String::as_str) {
        None | Some("mini") => SuiteKind::Mini,
        Some("standard") => SuiteKind::Standard,
        Some(other) => {
            eprintln!("unknown suite {other:?} (mini or standard)");
            std::process::exit(2);
        }
    };
    // `refit` as a third argument: the 4-DoF update recomputes its translation.
    let icp_cfg = IcpConfig {
        refit_translation: args.get(2).map(String::as_str) == Some("refit"),
        ..IcpConfig::default()
    };
    let seed = match args.get(1).map(|s| s.parse::<u64>()) {
        None => 1,
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            eprintln!("bad seed: {e}");
            std::process::exit(2);
        }
    };
    // The old baseline does not evaluate the decoder (SDF term and code off): any will do.
    let decoder = Box::new(DefaultMlp::zeroed());
    let old_opts = TrackOptions {
        config: sdftrack::eval::baseline_config(),
        ..TrackOptions::default()
    };
    let (mut icp, mut old) = (Totals::default(), Totals::default());
    for spec in suite(kind, seed) {
        let t = simulate(&spec);
        let (run, old_run) = match (
            track_icp_with(&t, &TrackOptions::default(), &icp_cfg),
            track(&*decoder, &t, &old_opts),
        ) {
            (Ok(a), Ok(b)) => (a, b),
            (Err(e), _) | (_, Err(e)) => {
                eprintln!("tracklet {}: {e}", spec.index);
                continue;
            }
        };
        let mean = icp.add(&t, &run);
        let old_mean = old.add(&t, &old_run);
        let per_frame = |v: f64| v / run.frames.len().max(1) as f64;
        let pts = per_frame(
            run.frames
                .iter()
                .map(|f| f64::from(f.result.points_used))
                .sum(),
        );
        let iters = per_frame(
            run.frames
                .iter()
                .map(|f| f64::from(f.result.iterations))
                .sum(),
        );
        println!(
            "tracklet {:2} ({:4.1} m): ICP mean IoU {mean:.3} (old baseline {old_mean:.3}), \
             {pts:.0} points/frame, {iters:.1} ICP iterations/frame, model {} points, \
             {:.1} frames/s",
            spec.index,
            spec.distance,
            run.history.len(),
            run.frames.len() as f64 / run.seconds
        );
    }
    println!("{}", icp.line("ICP (standard)"));
    println!("{}", old.line("old baseline (tracker, SDF off)"));
}
