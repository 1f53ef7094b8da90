//! `sdftrack simulate`.

use super::args::{SimulateArgs, SuiteName};
use super::progress::bar;
use anyhow::bail;
use sdftrack::sim::{run_simulate, BeamPattern, LidarConfig, SimOptions, SuiteKind};

pub fn kind(s: SuiteName) -> SuiteKind {
    match s {
        SuiteName::Standard => SuiteKind::Standard,
        SuiteName::Mini => SuiteKind::Mini,
    }
}

pub fn run(a: SimulateArgs) -> anyhow::Result<()> {
    let pattern = match a.beams {
        64 => BeamPattern::Hdl64,
        32 => BeamPattern::Hdl32,
        16 => BeamPattern::Vlp16,
        b => bail!("--beams {b}: the LiDAR models have 64, 32 or 16 beams"),
    };
    let options = SimOptions {
        lidar: LidarConfig {
            pattern,
            ..LidarConfig::default()
        },
    };
    let start = std::time::Instant::now();
    let pb = bar(0, "simulating");
    let index = run_simulate(&a.out, kind(a.suite), a.seed, &options, |done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    })?;
    pb.finish_and_clear();
    let count = |d: &str| index.tracklets.iter().filter(|t| t.difficulty == d).count();
    println!(
        "wrote {} tracklets ({} easy, {} medium, {} hard) to {} in {:.1} s",
        index.tracklets.len(),
        count("easy"),
        count("medium"),
        count("hard"),
        a.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
