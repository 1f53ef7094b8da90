//! `cargo xtask track-json IN OUT [--preset fast|paper|embedded] [--model f32|int8] [--frames N]`:
//! the native
//! reference of the wasm tracker. Tracks the MCAP tracklet `IN` with
//! `sdftrack::pipeline::track` and the embedded default model (int8: quantised by the same
//! `sdftrack_wasm::model::quantize` the module runs), and writes one JSON line per frame:
//! `{"frame":0,"pose_bits":["41100000",...],"pose":{"x":9,"y":-5,"z":-0.98,"yaw":0.35}}`,
//! the pose's x, y, z, yaw as f32 bit patterns (hex u32), which the Node test compares.

use anyhow::{bail, Context, Result};
use sdftrack::log::{read_tracklet_file, ReadOptions};
use sdftrack::pipeline::{track, TrackOptions};
use sdftrack_core::track::TrackerConfig;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Usage line.
pub const USAGE: &str =
    "cargo xtask track-json IN.mcap OUT.jsonl [--preset fast|paper|embedded] [--model f32|int8]";

struct Args {
    input: PathBuf,
    output: PathBuf,
    config: TrackerConfig,
    int8: bool,
    /// Track only the first N scans.
    frames: Option<usize>,
}

fn parse(args: &[String]) -> Result<Args> {
    let mut files = Vec::new();
    let mut config = TrackerConfig::fast();
    let mut int8 = false;
    let mut frames = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--preset" => match it.next().map(String::as_str) {
                Some("fast") => config = TrackerConfig::fast(),
                Some("paper") => config = TrackerConfig::paper(),
                Some("embedded") => config = TrackerConfig::embedded(),
                other => bail!("--preset takes fast, paper or embedded, not {other:?}"),
            },
            "--model" => match it.next().map(String::as_str) {
                Some("f32") => int8 = false,
                Some("int8") => int8 = true,
                other => bail!("--model takes f32 or int8, not {other:?}"),
            },
            "--frames" => {
                let n = it.next().context("--frames needs a number")?;
                frames = Some(
                    n.parse()
                        .with_context(|| format!("--frames {n:?}: not a number"))?,
                );
            }
            s if s.starts_with('-') => bail!("unknown option {s}"),
            s => files.push(PathBuf::from(s)),
        }
    }
    let [input, output]: [PathBuf; 2] = files
        .try_into()
        .map_err(|_| anyhow::anyhow!("expected IN and OUT"))?;
    Ok(Args {
        input,
        output,
        config,
        int8,
        frames,
    })
}

fn run(args: &[String]) -> Result<usize> {
    let a = parse(args)?;
    let mut t = read_tracklet_file(&a.input, &ReadOptions::default())?;
    if let Some(n) = a.frames {
        t.scans.truncate(n);
        t.boxes.truncate(n);
    }
    let models = sdftrack_wasm::model::embedded().map_err(anyhow::Error::msg)?;
    let opts = TrackOptions {
        config: a.config,
        ..TrackOptions::default()
    };
    let run = if a.int8 {
        track(models.int8, &t, &opts)?
    } else {
        let m = models
            .f32
            .as_deref()
            .context("the embedded model has no f32 form")?;
        track(m, &t, &opts)?
    };
    let mut out = String::new();
    for (i, f) in run.frames.iter().enumerate() {
        let p = f.result.pose;
        let bits = p.to_array().map(|v| format!("\"{:08x}\"", v.to_bits()));
        // `{}` on f32 prints the shortest decimal that reads back to the same bits.
        let _ = writeln!(
            out,
            "{{\"frame\":{i},\"pose_bits\":[{}],\"pose\":{{\"x\":{},\"y\":{},\"z\":{},\"yaw\":{}}}}}",
            bits.join(","),
            p.x,
            p.y,
            p.z,
            p.yaw
        );
    }
    std::fs::write(&a.output, out).with_context(|| format!("writing {}", a.output.display()))?;
    Ok(run.frames.len())
}

/// Runs the task; the exit code for `main`.
pub fn main(args: &[String]) -> ExitCode {
    match run(args) {
        Ok(n) => {
            eprintln!("track-json: {n} frames");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("xtask track-json: {e:#}\nusage: {USAGE}");
            ExitCode::FAILURE
        }
    }
}
