//! Writes a simulated suite and prints its statistics and the wall time:
//! `cargo run --release --example sim_suite -- OUT_DIR [standard|mini] [SEED]`.

use sdftrack::sim::{run_simulate, SimOptions, SuiteKind};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        eprintln!("usage: sim_suite OUT_DIR [standard|mini] [SEED]");
        std::process::exit(2);
    };
    let kind = match args.get(1).map(String::as_str) {
        None | Some("standard") => SuiteKind::Standard,
        Some("mini") => SuiteKind::Mini,
        Some(other) => {
            eprintln!("unknown suite {other:?} (standard or mini)");
            std::process::exit(2);
        }
    };
    let seed = match args.get(2).map(|s| s.parse::<u64>()) {
        None => 1,
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            eprintln!("bad seed: {e}");
            std::process::exit(2);
        }
    };
    let start = Instant::now();
    let index = match run_simulate(
        std::path::Path::new(out),
        kind,
        seed,
        &SimOptions::default(),
        |done, total| eprint!("\r{done}/{total}"),
    ) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("\nerror: {e}");
            std::process::exit(1);
        }
    };
    let secs = start.elapsed().as_secs_f64();
    eprintln!();
    println!(
        "suite {} seed {seed}: {} tracklets in {secs:.1} s",
        index.suite,
        index.tracklets.len()
    );
    for diff in ["easy", "medium", "hard"] {
        let t: Vec<_> = index
            .tracklets
            .iter()
            .filter(|e| e.difficulty == diff)
            .collect();
        if t.is_empty() {
            continue;
        }
        let n = t.len() as f32;
        let p10 = t.iter().map(|e| e.mean_points_first10).sum::<f32>() / n;
        let p = t.iter().map(|e| e.mean_points).sum::<f32>() / n;
        let (dlo, dhi) = t.iter().fold((f32::MAX, f32::MIN), |a, e| {
            (a.0.min(e.mean_distance), a.1.max(e.mean_distance))
        });
        println!(
            "{diff:>6}: {} tracklets, mean target points/frame {p:.0} (first 10: {p10:.0}), mean distance {dlo:.1}-{dhi:.1} m",
            t.len()
        );
    }
    let frames: usize = index.tracklets.iter().map(|e| e.frames).sum();
    println!("frames: {frames}");
}
