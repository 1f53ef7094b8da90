//! `sdftrack simulate`.

use super::args::{SensorName, SimulateArgs, SuiteName};
use super::progress::bar;
use anyhow::Context;
use sdftrack::sim::{
    load_background, real_suite_specs, run_simulate, run_simulate_real, BeamPattern, LidarConfig,
    RealBackground, SimOptions, SuiteKind,
};

pub fn kind(s: SuiteName) -> SuiteKind {
    match s {
        SuiteName::Standard | SuiteName::V2 => SuiteKind::Standard,
        SuiteName::Mini => SuiteKind::Mini,
    }
}

pub fn run(a: SimulateArgs) -> anyhow::Result<()> {
    if !a.background.is_empty() {
        return run_real(a);
    }
    if a.suite == SuiteName::V2 {
        return run_v2(a);
    }
    let pattern = a.beams;
    let options = SimOptions {
        lidar: LidarConfig {
            pattern,
            ..LidarConfig::default()
        },
        compression: a.compression.get(),
    };
    let start = std::time::Instant::now();
    let pb = bar(0, "simulating");
    let index = run_simulate(&a.out, kind(a.suite), a.seed, &options, |done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    })?;
    pb.finish_and_clear();
    print_written(&index, "tracklets", &a.out, start);
    Ok(())
}

/// `simulate --background FILE...`: targets composited into real scans.
fn run_real(a: SimulateArgs) -> anyhow::Result<()> {
    let pattern = match a.sensor {
        SensorName::Auto => None,
        SensorName::Hdl64 => Some(BeamPattern::Hdl64),
        SensorName::Os1_64 => Some(BeamPattern::Os1_64),
    };
    let mut backgrounds = Vec::with_capacity(a.background.len());
    for path in &a.background {
        let bg = load_background(path)?;
        let n = bg.points.len();
        let rb = RealBackground::new(bg, pattern)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("{}: beam pattern", path.display()))?;
        println!(
            "{}: {n} points, {} {} beams, {:.3} deg azimuth steps",
            path.display(),
            rb.elevations.len(),
            rb.sensor,
            rb.h_res_deg
        );
        backgrounds.push(rb);
    }
    let specs = real_suite_specs(
        &backgrounds,
        a.count,
        a.frames,
        a.seed,
        &LidarConfig::default(),
    );
    let start = std::time::Instant::now();
    let pb = bar(specs.len() as u64, "simulating");
    let index = run_simulate_real(&a.out, &specs, a.seed, a.compression.get(), |done, _| {
        pb.set_position(done as u64);
    })?;
    pb.finish_and_clear();
    print_written(&index, "real-background tracklets", &a.out, start);
    Ok(())
}

/// `simulate --suite v2`: synthetic, outside-shape and real-background tracklets.
fn run_v2(a: SimulateArgs) -> anyhow::Result<()> {
    let start = std::time::Instant::now();
    let pb = bar(0, "simulating suite v2");
    let (index, notes) = sdftrack::sim::run_simulate_v2(
        &a.out,
        a.seed,
        &a.scans,
        a.compression.get(),
        |done, total| {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        },
    )
    .map_err(anyhow::Error::msg)?;
    pb.finish_and_clear();
    for n in notes {
        eprintln!("note: {n}");
    }
    print_written(&index, "tracklets", &a.out, start);
    Ok(())
}

/// The one-line summary of a written suite: "wrote N `what` (by difficulty) to DIR in T s".
fn print_written(
    index: &sdftrack::sim::SuiteIndex,
    what: &str,
    out: &std::path::Path,
    start: std::time::Instant,
) {
    let count = |d: &str| index.tracklets.iter().filter(|t| t.difficulty == d).count();
    println!(
        "wrote {} {what} ({} easy, {} medium, {} hard) to {} in {:.1} s",
        index.tracklets.len(),
        count("easy"),
        count("medium"),
        count("hard"),
        out.display(),
        start.elapsed().as_secs_f64()
    );
}
