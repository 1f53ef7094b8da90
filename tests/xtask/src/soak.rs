//! `cargo xtask soak [--frames N] [--keep]`: a long log tracked with flat memory, and the
//! same results as tracking its frames in pieces (`docs/bench.md`, "Soak").
//!
//! 1. Writes an N-frame log (default 10,000) into `target/soak/`, scan by scan: a simulated
//!    tracklet of the standard suite played forwards and backwards over and over (the target
//!    drives to the end of its path and back, so the motion is continuous and the tracker
//!    keeps its target), at 10 Hz.
//! 2. Tracks it with the release `sdftrack track` (the streaming reader) and samples the
//!    child's resident memory from `/proc/<pid>/status` (VmRSS, and VmHWM, the peak) every
//!    50 ms; the table shows them at each tenth of the scans (the child prints a line there).
//!    Memory is flat when the resident size after the first fifth of the scans grows by less
//!    than 20 MB up to the end, and the peak stays under 150 MB.
//! 3. Pieces: the first half of the same frames, written as a log of its own and tracked on
//!    its own, must give exactly the first half of the full run's JSON lines (tracking is
//!    causal: a frame's result depends on the frames before it only, so this holds bit for
//!    bit when nothing in the reader or the output depends on the log's length or layout).
//!
//! Exits non-zero when a check fails. About 32 frames/s on one core: 10,000 frames take some
//! 8 minutes in all (not in CI); `--frames 1000` takes under a minute.

use anyhow::{bail, Context};
use sdftrack::log::{LogWriter, Tracklet};
use sdftrack::sim::{simulate_full, suite, SuiteKind};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The flat-memory limits: growth after the first fifth of the scans, and the peak.
const MAX_GROWTH_MB: f64 = 20.0;
const MAX_PEAK_MB: f64 = 150.0;
/// Scan period of the log (10 Hz).
const PERIOD_NS: u64 = 100_000_000;

pub fn main(args: &[String]) -> ExitCode {
    match parse(args).and_then(|(frames, keep)| run(frames, keep)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask soak: FAILED: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn parse(args: &[String]) -> anyhow::Result<(usize, bool)> {
    let mut frames = 10_000usize;
    let mut keep = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--frames" => {
                let v = it.next().context("--frames needs a number")?;
                frames = v
                    .parse()
                    .ok()
                    .filter(|&n| n >= 20)
                    .with_context(|| format!("--frames {v}: expected a whole number >= 20"))?;
            }
            "--keep" => keep = true,
            other => {
                bail!("unknown argument {other:?}; usage: cargo xtask soak [--frames N] [--keep]")
            }
        }
    }
    Ok((frames, keep))
}

/// The base tracklet: the standard suite's first tracklet 10-20 m away.
fn base() -> anyhow::Result<Tracklet> {
    let spec = suite(SuiteKind::Standard, 1)
        .into_iter()
        .find(|s| (10.0..20.0).contains(&s.distance))
        .context("the standard suite has no tracklet 10-20 m away")?;
    Ok(simulate_full(&spec).tracklet)
}

/// Frame `k` of the soak log: the base's frames forwards, then backwards, and so on.
fn base_index(k: usize, n: usize) -> usize {
    if n < 2 {
        return 0;
    }
    let period = 2 * (n - 1);
    let r = k % period;
    if r < n {
        r
    } else {
        period - r
    }
}

/// Writes the first `frames` frames of the soak log to `path`, one scan at a time.
fn write_log(base: &Tracklet, frames: usize, path: &Path) -> anyhow::Result<()> {
    let mut w = LogWriter::create(path)?;
    w.tracklet_shape(0, base.true_surface.as_deref())?;
    for k in 0..frames {
        let i = base_index(k, base.scans.len());
        let mut scan = base.scans[i].clone();
        scan.time_ns = k as u64 * PERIOD_NS;
        w.tracklet_scan(&scan, base.boxes.get(i).map_or(&[][..], Vec::as_slice))?;
    }
    for (name, map) in &base.metadata {
        w.metadata(name, map)?;
    }
    w.finish()?;
    Ok(())
}

/// (VmRSS, VmHWM) of a running process in MB.
fn memory_of(pid: u32) -> Option<(f64, f64)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<f64> {
        let line = s.lines().find(|l| l.starts_with(name))?;
        let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb / 1024.0)
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// One sample at a progress line of the child.
struct Sample {
    line: String,
    rss: f64,
    peak: f64,
}

/// What one tracking run measured.
struct Run {
    samples: Vec<Sample>,
    peak: f64,
    seconds: f64,
    json: String,
}

/// Tracks `log` with the release binary, sampling its memory.
fn track(bin: &Path, log: &Path, dir: &Path, name: &str) -> anyhow::Result<Run> {
    let out = dir.join(format!("{name}.tracked.mcap"));
    let json = dir.join(format!("{name}.json"));
    let start = Instant::now();
    let mut child = Command::new(bin)
        .arg("track")
        .arg(log)
        .arg("-o")
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .arg("--threads")
        .arg("1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {}", bin.display()))?;
    let pid = child.id();
    let (tx, rx) = mpsc::channel::<String>();
    let stderr = child.stderr.take().context("no stderr")?;
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut samples = Vec::new();
    let mut log_lines = Vec::new();
    let mut last = (0.0, 0.0);
    let status = loop {
        if let Some(m) = memory_of(pid) {
            last = m;
        }
        while let Ok(line) = rx.try_recv() {
            if line.starts_with("tracking: ") {
                samples.push(Sample {
                    line: line.trim_start_matches("tracking: ").to_string(),
                    rss: last.0,
                    peak: last.1,
                });
            } else {
                log_lines.push(line);
            }
        }
        if let Some(status) = child.try_wait()? {
            break status;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let _ = reader.join();
    log_lines.extend(rx.try_iter());
    if !status.success() {
        bail!(
            "sdftrack track {} failed ({status}):\n{}",
            log.display(),
            log_lines.join("\n")
        );
    }
    let text = std::fs::read_to_string(&json).with_context(|| json.display().to_string())?;
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&json);
    Ok(Run {
        samples,
        peak: last.1,
        seconds: start.elapsed().as_secs_f64(),
        json: text,
    })
}

fn run(frames: usize, keep: bool) -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()?;
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .map(|t| if t.is_absolute() { t } else { root.join(t) })
        .unwrap_or_else(|| root.join("target"));
    println!("== cargo build --release -p sdftrack");
    let ok = Command::new(env!("CARGO"))
        .current_dir(&root)
        .args(["build", "--release", "-q", "-p", "sdftrack"])
        .status()?
        .success();
    if !ok {
        bail!("building sdftrack failed");
    }
    let bin = target.join("release/sdftrack");
    let dir = target.join("soak");
    std::fs::create_dir_all(&dir)?;
    let half = frames / 2;
    let full_log = dir.join(format!("soak-{frames}.mcap"));
    let half_log = dir.join(format!("soak-{frames}-first-{half}.mcap"));
    let base = base()?;
    println!(
        "== writing {} ({frames} scans: a {}-scan simulated tracklet played forwards and backwards) and {} (its first {half})",
        full_log.display(),
        base.scans.len(),
        half_log.display()
    );
    write_log(&base, frames, &full_log)?;
    write_log(&base, half, &half_log)?;
    let size_mb = std::fs::metadata(&full_log)?.len() as f64 / 1e6;
    drop(base);

    println!("== tracking all {frames} scans (streaming reader), sampling memory");
    let full = track(&bin, &full_log, &dir, "full")?;
    println!("== tracking the first {half} scans on their own");
    let piece = track(&bin, &half_log, &dir, "half")?;
    if !keep {
        let _ = std::fs::remove_file(&full_log);
        let _ = std::fs::remove_file(&half_log);
    }

    println!("\n| progress | resident (MB) | peak so far (MB) |\n|---|---|---|");
    for s in &full.samples {
        println!("| {} | {:.1} | {:.1} |", s.line, s.rss, s.peak);
    }
    let mut failures = Vec::new();
    // Memory after the first fifth of the scans (the index, the model and the first chunks are
    // in by then) against every later sample.
    let settled = full.samples.get(1).map(|s| s.rss);
    let growth = match settled {
        Some(base_rss) => full
            .samples
            .iter()
            .skip(1)
            .map(|s| s.rss - base_rss)
            .fold(0.0f64, f64::max),
        None => {
            failures.push(format!(
                "only {} progress samples (expected 10)",
                full.samples.len()
            ));
            f64::NAN
        }
    };
    // NaN (no samples) fails too.
    if growth.is_nan() || growth >= MAX_GROWTH_MB {
        failures.push(format!(
            "resident memory grew by {growth:.1} MB after the first fifth (limit {MAX_GROWTH_MB} MB)"
        ));
    }
    if full.peak.is_nan() || full.peak >= MAX_PEAK_MB {
        failures.push(format!(
            "peak resident memory {:.1} MB (limit {MAX_PEAK_MB} MB)",
            full.peak
        ));
    }
    let full_lines: Vec<&str> = full.json.lines().collect();
    let piece_lines: Vec<&str> = piece.json.lines().collect();
    if full_lines.len() != frames || piece_lines.len() != half {
        failures.push(format!(
            "{} and {} JSON lines (expected {frames} and {half})",
            full_lines.len(),
            piece_lines.len()
        ));
    }
    let same = full_lines.get(..half) == Some(&piece_lines[..]);
    let first_diff = full_lines
        .iter()
        .zip(&piece_lines)
        .position(|(a, b)| a != b);
    if !same {
        failures.push(format!(
            "the first half tracked on its own differs from the full run (first at frame {first_diff:?})"
        ));
    }
    println!(
        "\n{frames} scans ({size_mb:.0} MB log) tracked in {:.0} s ({:.1} frames/s); peak resident {:.1} MB; growth after the first fifth {growth:.1} MB",
        full.seconds,
        frames as f64 / full.seconds.max(1e-9),
        full.peak
    );
    println!(
        "pieces: the first {half} scans as a log of their own: {} ({} lines compared; peak resident {:.1} MB)",
        if same { "the same results, bit for bit" } else { "DIFFERENT" },
        piece_lines.len(),
        piece.peak
    );
    if failures.is_empty() {
        println!("soak: OK");
        Ok(())
    } else {
        bail!("{}", failures.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::base_index;

    #[test]
    fn frames_go_forwards_and_back() {
        let seq: Vec<usize> = (0..9).map(|k| base_index(k, 4)).collect();
        assert_eq!(seq, vec![0, 1, 2, 3, 2, 1, 0, 1, 2]);
    }
}
