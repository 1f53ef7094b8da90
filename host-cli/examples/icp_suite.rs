//! Tracks a simulated suite with the standard ICP baseline and prints each tracklet's mean IoU
//! and the tracking speed: `cargo run --release --example icp_suite -- [mini|standard] [SEED]`.

use sdftrack::icp::track_icp;
use sdftrack::pipeline::{ground_truth, TrackOptions};
use sdftrack::sim::{simulate, suite, SuiteKind};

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
    let seed = match args.get(1).map(|s| s.parse::<u64>()) {
        None => 1,
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            eprintln!("bad seed: {e}");
            std::process::exit(2);
        }
    };
    let (mut frames, mut seconds, mut iou_sum, mut scored) = (0usize, 0.0f64, 0.0f64, 0usize);
    for spec in suite(kind, seed) {
        let t = simulate(&spec);
        let run = match track_icp(&t, &TrackOptions::default()) {
            Ok(run) => run,
            Err(e) => {
                eprintln!("tracklet {}: {e}", spec.index);
                continue;
            }
        };
        let gt = ground_truth(&t, &run.track_id);
        let ious: Vec<f64> = run
            .frames
            .iter()
            .zip(gt.iter())
            .skip(1)
            .filter_map(|(f, g)| {
                g.as_ref()
                    .map(|g| f64::from(sdftrack::core::metrics::iou_3d(g, &f.result.bbox)))
            })
            .collect();
        let mean = ious.iter().sum::<f64>() / ious.len().max(1) as f64;
        let pts = run
            .frames
            .iter()
            .map(|f| f64::from(f.result.points_used))
            .sum::<f64>()
            / run.frames.len().max(1) as f64;
        let iters = run
            .frames
            .iter()
            .map(|f| f64::from(f.result.iterations))
            .sum::<f64>()
            / run.frames.len().max(1) as f64;
        println!(
            "tracklet {:2} ({:4.1} m): mean IoU {mean:.3}, {pts:6.0} points/frame, {iters:5.1} ICP iterations/frame, model {} points, {:.1} frames/s",
            spec.index,
            spec.distance,
            run.history.len(),
            run.frames.len() as f64 / run.seconds
        );
        frames += run.frames.len();
        seconds += run.seconds;
        iou_sum += ious.iter().sum::<f64>();
        scored += ious.len();
    }
    println!(
        "all: mean IoU {:.3} over {scored} frames, {:.1} frames/s ({frames} frames, {seconds:.2} s)",
        iou_sum / scored.max(1) as f64,
        frames as f64 / seconds.max(1e-12)
    );
}
