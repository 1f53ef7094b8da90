//! `cargo xtask m4-cycles`: cycles per frame of the Cortex-M4F tracker images, from their
//! measured instruction mix.
//!
//! `cargo xtask cross` counts the instructions of each frame (QEMU `-icount`) and turns them
//! into time with one assumed CPI. Here the tracker images are built with the firmware's
//! `profile` feature: a SysTick exception samples the executed address about every 100,000
//! instructions during `init` and `step` (`tests/firmware/src/profile.rs`). The samples,
//! mapped onto the image's disassembly, give the instruction mix of the run (how many loads,
//! MACs, FP multiply-accumulates, taken branches...), and [`crate::m4_timing`] prices it
//! with the Cortex-M4 timing tables: cycles per instruction, hence cycles and frames per
//! second at 168 MHz, with bounds from the ranges of the tables.
//!
//! The profiled runs must track exactly as the host does (their poses are compared bit for
//! bit), so the mix is the one of the run `cross` checks.

use crate::compare::diff;
use crate::cross::{firmware_cargo, firmware_values, workspace_root, ICOUNT_ARGS};
use crate::golden_stream::CaseValues;
use crate::m4_timing::{self, Listing, Mix};
use crate::process::{capture_ok, describe, run_inherit};
use crate::setup;
use crate::tracker_check::{self, CLOCK_HZ, CPI, GOAL_FPS, TRACK_IMAGES, TRACK_RUNS};
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

/// Functions listed per run.
const TOP_FUNCTIONS: usize = 8;

const USAGE: &str = "usage: cargo xtask m4-cycles [--target-cpu CPU]";

/// `cargo xtask m4-cycles [--target-cpu CPU]`: `--target-cpu` builds the images for another
/// LLVM CPU model (e.g. `generic`) than the one `tests/firmware/.cargo/config.toml` names.
pub fn main(args: &[String]) -> ExitCode {
    let cpu = match args {
        [] => None,
        [flag, cpu] if flag == "--target-cpu" && !cpu.starts_with('-') => Some(cpu.as_str()),
        _ => {
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(cpu) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask m4-cycles: FAILED: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cpu: Option<&str>) -> Result<()> {
    let t0 = Instant::now();
    let root = workspace_root();
    println!("== setup");
    setup::rustup_targets()?;
    setup::debian_tool("qemu-system-arm", "qemu-system-arm")?;
    setup::debian_tool("llvm-objdump", "llvm")?;

    let firmware_dir = root.join("tests/firmware");
    let data_dir = firmware_dir.join("target/track-data");
    let prepared = tracker_check::prepare(&root, &data_dir)?;
    println!("  tracker data: {}", prepared.summary);
    // Its own target folder (one per CPU model): the profiled images must not replace the
    // ones `cross` measures.
    let target_dir = firmware_dir.join(format!("target/profile-{}", cpu.unwrap_or("config")));
    let mut build = firmware_cargo(&firmware_dir, &data_dir);
    build
        .args([
            "build",
            "--release",
            "--features",
            "profile",
            "--target-dir",
        ])
        .arg(&target_dir)
        .args(TRACK_IMAGES.iter().flat_map(|(bin, _)| ["--bin", bin]));
    if let Some(cpu) = cpu {
        // RUSTFLAGS replaces the target's rustflags of tests/firmware/.cargo/config.toml, so
        // it repeats the linker script.
        build.env(
            "RUSTFLAGS",
            format!("-C link-arg=-Tlink.x -C target-cpu={cpu}"),
        );
    }
    run_inherit(&mut build, "building the profiled tracker firmware")?;
    println!(
        "  LLVM CPU model: {}",
        cpu.unwrap_or("as tests/firmware/.cargo/config.toml sets it")
    );
    let elf_dir = target_dir.join("thumbv7em-none-eabihf/release");

    let mut summary = Vec::new();
    for (image, what) in TRACK_IMAGES {
        let elf = elf_dir.join(image);
        println!("== {image} ({what}), profiled in QEMU");
        let values = firmware_values(&elf, ICOUNT_ARGS)?;
        let listing = disassemble(&elf)?;
        for run in TRACK_RUNS.iter().filter(|r| r.image == *image) {
            let name = run.name;
            let native = prepared.native_run(run)?;
            let case = format!("track_{name}");
            let got = values.get(&case).map(Vec::as_slice).unwrap_or(&[]);
            if let Some(report) = diff(&case, ("native", &native), ("profiled thumbv7em", got)) {
                bail!("the profiled run tracks differently from the host:\n{report}");
            }
            let measured = tracker_check::measured(&values, name)?;
            let samples = histogram(&values, name)?;
            let mix = m4_timing::mix(&listing, &samples);
            let steps = measured.instructions.get(1..).unwrap_or(&[]);
            let step = steps.iter().sum::<u64>() as f64 / steps.len().max(1) as f64;
            println!("{}", report(name, &mix, step));
            summary.push((name, step, mix));
        }
    }

    println!("== summary: the mean step at {:.0} MHz", CLOCK_HZ / 1e6);
    println!(
        "  {:<14} {:>12} {:>18} {:>10} {:>20} {:>14}",
        "run",
        "instr/step",
        "CPI (bounds)",
        "M cycles",
        "frames/s (bounds)",
        format!("at {CPI} CPI")
    );
    for (name, step, mix) in &summary {
        let fps = |cpi: f64| CLOCK_HZ / (step * cpi);
        println!(
            "  {:<14} {:>10.1} M {:>5.2} ({:.2}-{:.2}) {:>10.1} {:>7.2} ({:.2}-{:.2}) {:>14.2}",
            name,
            step / 1e6,
            mix.cpi.typ,
            mix.cpi.min,
            mix.cpi.max,
            step * mix.cpi.typ / 1e6,
            fps(mix.cpi.typ),
            fps(mix.cpi.max),
            fps(mix.cpi.min),
            fps(CPI),
        );
    }
    println!(
        "  the goal of {GOAL_FPS} frames/s is {:.1} M cycles a frame; instructions per step from \
         QEMU -icount (they include the sampler's ~40 instructions a sample, about 0.04 %)",
        CLOCK_HZ / GOAL_FPS / 1e6
    );
    println!("m4-cycles: OK ({:.0} s)", t0.elapsed().as_secs_f64());
    Ok(())
}

/// The image's code, from `llvm-objdump`.
fn disassemble(elf: &Path) -> Result<Listing> {
    let mut cmd = Command::new("llvm-objdump");
    cmd.args(["-d", "--no-show-raw-insn", "-C"]).arg(elf);
    let out = capture_ok(&mut cmd, Duration::from_secs(120), 10)?;
    let listing = m4_timing::parse_listing(&out.stdout);
    if listing.insns.is_empty() {
        bail!("`{}` listed no instructions", describe(&cmd));
    }
    Ok(listing)
}

/// The `track_NAME.pcs` histogram (address -> samples), checked against `track_NAME.samples`.
fn histogram(values: &CaseValues, name: &str) -> Result<BTreeMap<u32, u64>> {
    let pcs = values
        .get(&format!("track_{name}.pcs"))
        .with_context(|| format!("track_{name} emitted no samples (built without `profile`?)"))?;
    let [total, outside, _interval] = values
        .get(&format!("track_{name}.samples"))
        .map(Vec::as_slice)
        .unwrap_or(&[])
    else {
        bail!("track_{name}.samples: 3 values expected");
    };
    let Some((_text_start, pairs)) = pcs.split_first() else {
        bail!("track_{name}.pcs is empty");
    };
    if pairs.len() % 2 != 0 {
        bail!("track_{name}.pcs: an address without its count");
    }
    let mut h = BTreeMap::new();
    for pair in pairs.chunks_exact(2) {
        if let [addr, n] = pair {
            h.insert(*addr, u64::from(*n));
        }
    }
    let counted: u64 = h.values().sum::<u64>() + u64::from(*outside);
    if counted != u64::from(*total) {
        bail!("track_{name}: {counted} samples in the histogram, {total} taken");
    }
    if *total < 1000 {
        bail!("track_{name}: only {total} samples, too few for a mix");
    }
    Ok(h)
}

/// One run's mix: the groups, the CPI, frames/s and the hottest functions.
fn report(name: &str, m: &Mix, step: f64) -> String {
    let all = m.samples.max(1) as f64;
    let cycles = m.cpi.typ * all;
    let mut s = format!(
        "  track_{name}: {} samples ({} on no instruction), poses bit-identical to the host\n  \
         {:<36} {:>9} {:>13} {:>9}\n",
        m.samples + m.unmapped,
        m.unmapped,
        "class",
        "instr %",
        "cycles/instr",
        "cycles %"
    );
    let mut groups: Vec<_> = m.groups.iter().collect();
    groups.sort_by(|a, b| b.1.cycles.typ.total_cmp(&a.1.cycles.typ));
    for (group, share) in groups {
        s += &format!(
            "  {:<36} {:>9.1} {:>13.2} {:>9.1}\n",
            group,
            100.0 * share.samples as f64 / all,
            share.cycles.typ / share.samples.max(1) as f64,
            100.0 * share.cycles.typ / cycles
        );
    }
    if !m.unknown.is_empty() {
        let list: Vec<String> = m
            .unknown
            .iter()
            .map(|(k, n)| format!("{k} ({n})"))
            .collect();
        s += &format!(
            "  mnemonics without a timing (priced 1): {}\n",
            list.join(", ")
        );
    }
    let share = step * m.cpi.typ * GOAL_FPS / CLOCK_HZ;
    let verdict = if share <= 1.0 {
        format!("meets {GOAL_FPS} frames/s ({share:.2} of its cycle budget)")
    } else {
        format!("{GOAL_FPS} frames/s is {share:.1}x away")
    };
    s += &format!(
        "  conditional branches taken: {:.0} % (from the samples)\n  CPI {:.2} (bounds \
         {:.2}-{:.2}): the mean step's {:.1} M instructions are {:.1} M cycles, {:.2} frames/s \
         at {:.0} MHz ({:.2}-{:.2}); {verdict}\n  hottest functions (share of cycles):\n",
        100.0 * m.taken,
        m.cpi.typ,
        m.cpi.min,
        m.cpi.max,
        step / 1e6,
        step * m.cpi.typ / 1e6,
        CLOCK_HZ / (step * m.cpi.typ),
        CLOCK_HZ / 1e6,
        CLOCK_HZ / (step * m.cpi.max),
        CLOCK_HZ / (step * m.cpi.min),
    );
    let mut functions: Vec<_> = m.functions.iter().collect();
    functions.sort_by(|a, b| b.1.cycles.typ.total_cmp(&a.1.cycles.typ));
    for (f, share) in functions.into_iter().take(TOP_FUNCTIONS) {
        s += &format!(
            "  {:>7.1} %  CPI {:.2}  {}\n",
            100.0 * share.cycles.typ / cycles,
            share.cycles.typ / share.samples.max(1) as f64,
            readable(f, 100)
        );
    }
    s.trim_end().to_string()
}

/// A Rust symbol in the legacy mangling that `llvm-objdump -C` leaves half done
/// (`_$LT$a..B$u20$as$u20$c..D$GT$::f::h0123456789abcdef`), readable
/// (`<a::B as c::D>::f`), cut to its last `max` characters (the method name is at the end).
fn readable(symbol: &str, max: usize) -> String {
    const ESCAPES: &[(&str, &str)] = &[
        ("$LT$", "<"),
        ("$GT$", ">"),
        ("$u20$", " "),
        ("$C$", ","),
        ("$RF$", "&"),
        ("$BP$", "*"),
        ("$SP$", "@"),
        ("$LP$", "("),
        ("$RP$", ")"),
        ("$u27$", "'"),
        ("$u5b$", "["),
        ("$u5d$", "]"),
        ("$u7b$", "{"),
        ("$u7d$", "}"),
        ("$u3b$", ";"),
        ("$u7e$", "~"),
        ("$u21$", "!"),
        ("..", "::"),
    ];
    let mut s = symbol
        .strip_prefix('_')
        .filter(|r| r.starts_with('$'))
        .unwrap_or(symbol)
        .to_string();
    // The hash: `::h` and 16 hex digits at the end.
    if let Some((head, hash)) = s.rsplit_once("::h") {
        if hash.len() == 16 && hash.chars().all(|c| c.is_ascii_hexdigit()) {
            s = head.to_string();
        }
    }
    for (from, to) in ESCAPES {
        s = s.replace(from, to);
    }
    // A path segment that starts with an escape keeps a `_` before it: `solve::_<impl ...>`.
    s = s.replace("::_<", "::<");
    let n = s.chars().count();
    if n <= max {
        return s;
    }
    let tail: String = s.chars().skip(n + 3 - max).collect();
    format!("...{tail}")
}

#[cfg(test)]
mod tests {
    use super::readable;

    #[test]
    fn legacy_rust_symbols_are_made_readable() {
        let sym = "_$LT$sdftrack_core..model..mlp..Mlp$LT$_$C$_$GT$$u20$as$u20$sdftrack_core..\
                   model..decoder..SdfDecoder$LT$_$GT$$GT$::eval_grad::h0123456789abcdef";
        assert_eq!(
            readable(sym, 200),
            "<sdftrack_core::model::mlp::Mlp<_,_> as sdftrack_core::model::decoder::SdfDecoder<_>>::eval_grad"
        );
        assert_eq!(readable("__aeabi_memclr4", 200), "__aeabi_memclr4");
        assert_eq!(
            readable(
                "a..solve.._$LT$impl$u20$a..T$LT$D$GT$$GT$::pose_loss::h38113257edb7eacc",
                200
            ),
            "a::solve::<impl a::T<D>>::pose_loss"
        );
        assert_eq!(
            readable("sdftrack_firmware::track_run::step::h38113257edb7eacc", 200),
            "sdftrack_firmware::track_run::step"
        );
        assert_eq!(readable("abcdefghij", 8), "...fghij");
    }
}
