//! `sdftrack bench`: the tracker's frames per second on one core.

use super::args::BenchArgs;
use super::model_arg::load_model;

/// Tracks the mini suite with every preset on one thread and prints a table with the CPU.
pub fn bench(a: BenchArgs) -> anyhow::Result<()> {
    let (model, _) = load_model(a.model.path())?;
    // The int8 rows run the shipped int8 model, or the given model quantised as `eval` does.
    let qmodel = match a.model.path() {
        None => sdftrack::model_io::load_default_qmodel(),
        Some(_) => super::quantize_cmd::quantize_model(&model)?,
    };
    eprintln!("simulating the mini suite and tracking it on one thread...");
    let rows = sdftrack::bench::measure(&model, &qmodel, a.frames);
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    println!(
        "| preset | frames | mean points/frame | ms/frame | frames/s | decoder points/frame: forward, backward, backward with df/dz |\n|---|---|---|---|---|---|"
    );
    for r in &rows {
        println!(
            "| {} | {} | {:.0} | {:.2} | {:.1} | {:.0}, {:.0}, {:.0} |",
            r.preset,
            r.frames,
            r.mean_points,
            1e3 * r.seconds / r.frames.max(1) as f64,
            r.fps(),
            r.work.forward,
            r.work.backward,
            r.work.backward_dz
        );
    }
    println!(
        "\none core of: {cpu}; tracking loop only (decoding excluded); the fastest of {} passes",
        sdftrack::bench::PASSES
    );
    Ok(())
}
