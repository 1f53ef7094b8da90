//! `cargo xtask cross`: the golden cases natively, in wasm32 (Node) and on a Cortex-M4F
//! (QEMU), compared bit for bit; the panic-never link; the firmware footprint.

use crate::cases::CASES;
use crate::compare::diff;
use crate::footprint::{self, Footprint, FootprintRow};
use crate::golden_stream::{self, CaseValues};
use crate::process::{capture, capture_ok, describe, run_inherit, tail};
use crate::setup;
use crate::tracker_check::{self, TRACK_IMAGES, TRACK_RUNS};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The golden images (one per case, so each footprint is that case's alone) and what they
/// hold.
const GOLDEN_IMAGES: &[(&str, &str)] = &[
    ("golden_f32", "f32 decoder, seeded model in .bss"),
    (
        "golden_int8",
        "int8 decoder + the f32 model it is quantised from on the device",
    ),
];

/// QEMU's instruction counting for the tracker images: the virtual clock advances exactly
/// 1 ns per instruction (`tests/firmware/src/measure.rs`).
pub const ICOUNT_ARGS: &[&str] = &["-icount", "shift=0"];

/// Limit for one Node or QEMU run of all cases (a few seconds normally).
const RUN_LIMIT: Duration = Duration::from_secs(300);

/// The QEMU machine: an MPS2 board with the AN386 FPGA image (Cortex-M4 with FPU).
const QEMU_ARGS: &[&str] = &[
    "-machine",
    "mps2-an386",
    "-cpu",
    "cortex-m4",
    "-nographic",
    "-semihosting-config",
    "enable=on,target=native",
];

pub fn workspace_root() -> PathBuf {
    // tests/xtask -> the workspace root.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// A `cargo` command for another target: the flags of a host build (e.g. `RUSTFLAGS` with
/// `-C target-cpu=native`) must not leak into wasm32 or thumbv7em builds.
fn cargo(dir: &Path) -> Command {
    let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    cmd.current_dir(dir)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET");
    cmd
}

/// `cargo` in `tests/firmware`, building into `tests/firmware/target`, with the tracker
/// images' data folder (set for every firmware build, so switching images rebuilds nothing).
pub fn firmware_cargo(dir: &Path, data: &Path) -> Command {
    let mut cmd = cargo(dir);
    cmd.env_remove("CARGO_TARGET_DIR")
        .env("SDFTRACK_FIRMWARE_DATA", data);
    cmd
}

/// The golden cases through the host's run-time dispatched kernels (`Wide`, what `track`
/// runs) at every vector level this CPU has, against the core's own decoder above.
fn wide_levels(native: &CaseValues) -> Result<()> {
    use sdftrack::accel::{Level, Wide};
    use sdftrack::core::golden;
    use sdftrack::core::model::{DefaultMlp, DefaultQMlp, SdfDecoder};
    let mut mlp = Box::new(DefaultMlp::zeroed());
    golden::golden_model(&mut mlp);
    let mut q = Box::new(DefaultQMlp::zeroed());
    golden::golden_qmodel(&mlp, &mut q);
    fn values<D: SdfDecoder<64>>(d: &D) -> Vec<u32> {
        let mut scratch = D::new_scratch();
        let mut out = Vec::with_capacity(golden::TOTAL_VALUES);
        golden::run_case(d, &mut scratch, |v| out.push(v));
        out
    }
    let mut failures = String::new();
    for level in [Level::Baseline, Level::Avx2, Level::Avx512] {
        if level > Level::best() {
            println!("  {} kernels: not on this CPU, skipped", level.name());
            continue;
        }
        for (case, v) in [
            ("f32", values(&Wide::at(&*mlp, level))),
            ("int8", values(&Wide::at(&*q, level))),
        ] {
            let reference = native.get(case).map(Vec::as_slice).unwrap_or(&[]);
            let name = format!("{} kernels", level.name());
            match diff(case, ("native", reference), (&name, &v)) {
                None => println!("  {case} on the {name}: {} values, bit-identical", v.len()),
                Some(report) => failures += &report,
            }
        }
    }
    if !failures.is_empty() {
        bail!("the host's vector kernels differ from the core's decoder:\n{failures}");
    }
    Ok(())
}

/// Runs the whole check; `Err` on any failure.
pub fn run() -> Result<()> {
    let root = workspace_root();
    let t0 = Instant::now();

    println!("== setup");
    setup::rustup_targets()?;
    setup::debian_tool("qemu-system-arm", "qemu-system-arm")?;
    setup::debian_tool("node", "nodejs")?;

    // The host build's vector units (e.g. with RUSTFLAGS="-C target-cpu=native"): results
    // must not depend on them.
    let host_simd = if cfg!(target_feature = "avx512f") {
        "AVX-512"
    } else if cfg!(target_feature = "avx2") {
        "AVX2"
    } else {
        "baseline"
    };
    println!(
        "== native ({}, {host_simd} build, in process)",
        std::env::consts::ARCH
    );
    let mut native = CaseValues::new();
    for case in CASES {
        let v = (case.native)();
        println!("  {}: {} values", case.name, v.len());
        native.insert(case.name.to_string(), v);
    }
    wide_levels(&native)?;
    let firmware_dir = root.join("tests/firmware");
    let data_dir = firmware_dir.join("target/track-data");
    let prepared = tracker_check::prepare(&root, &data_dir)?;
    println!("  tracker data: {}", prepared.summary);
    let mut track_native = Vec::new();
    for run in TRACK_RUNS {
        track_native.push((run.name, prepared.native_run(run)?));
    }
    for (name, v) in &track_native {
        println!(
            "  track_{name}: {} frames tracked ({} values)",
            v.len() / tracker_check::VALUES_PER_FRAME,
            v.len()
        );
    }

    println!("== wasm32 (Node)");
    let wasm = wasm_values(&root)?;

    println!("== thumbv7em-none-eabihf (QEMU mps2-an386, Cortex-M4F)");
    // Its own target folder (also when CARGO_TARGET_DIR points the host build elsewhere).
    let elf_dir = firmware_dir.join("target/thumbv7em-none-eabihf/release");
    run_inherit(
        firmware_cargo(&firmware_dir, &data_dir)
            .args(["build", "--release"])
            .args(
                GOLDEN_IMAGES
                    .iter()
                    .chain(TRACK_IMAGES)
                    .flat_map(|(bin, _)| ["--bin", bin]),
            ),
        "building the golden and tracker firmware",
    )?;
    let mut firmware = CaseValues::new();
    for (bin, _) in GOLDEN_IMAGES {
        for (name, values) in firmware_values(&elf_dir.join(bin), &[])? {
            if firmware.insert(name.clone(), values).is_some() {
                bail!("case {name} emitted by two golden images");
            }
        }
    }

    let mut track_fw = CaseValues::new();
    for (bin, _) in TRACK_IMAGES {
        track_fw.extend(firmware_values(&elf_dir.join(bin), ICOUNT_ARGS)?);
    }

    println!("== compare");
    let mut failures = Vec::new();
    let mut compared = 0usize;
    for case in CASES {
        let reference = native.get(case.name).map(Vec::as_slice).unwrap_or(&[]);
        let mut agree = true;
        for (target, values) in [("wasm32", &wasm), ("thumbv7em", &firmware)] {
            match values.get(case.name) {
                None => {
                    failures.push(format!("case {}: {target} did not emit it", case.name));
                    agree = false;
                }
                Some(v) => {
                    if let Some(report) = diff(case.name, ("native", reference), (target, v)) {
                        failures.push(report);
                        agree = false;
                    }
                    compared += v.len().min(reference.len());
                }
            }
        }
        println!(
            "  {}: {} values, native = wasm32 = thumbv7em: {}",
            case.name,
            reference.len(),
            if agree { "bit-identical" } else { "MISMATCH" }
        );
    }
    for (target, values) in [("wasm32", &wasm), ("thumbv7em", &firmware)] {
        for name in values.keys() {
            if !CASES.iter().any(|c| c.name == name) {
                failures.push(format!(
                    "{target} emitted case {name}, which xtask's case list lacks"
                ));
            }
        }
    }
    println!(
        "  compared {compared} values against native ({} cases x 2 targets)",
        CASES.len()
    );

    let mut poses = 0usize;
    for (name, reference) in &track_native {
        let case = format!("track_{name}");
        let status = match track_fw.get(&case) {
            None => {
                failures.push(format!("{case}: the firmware did not emit it"));
                "MISSING"
            }
            Some(v) => match diff(&case, ("native", reference), ("thumbv7em", v)) {
                Some(report) => {
                    failures.push(report);
                    "MISMATCH"
                }
                None if v.is_empty() => {
                    failures.push(format!("{case}: no frames"));
                    "EMPTY"
                }
                None => "bit-identical",
            },
        };
        let n = reference.len() / tracker_check::VALUES_PER_FRAME;
        poses += n;
        println!(
            "  {case}: {n} poses (x, y, z, yaw bits + points used + iterations per frame), \
             native = thumbv7em: {status}"
        );
    }

    println!("== panic-never link of the decoder API and the tracker");
    match panic_check(&firmware_dir, &data_dir) {
        Ok(()) => println!(
            "  panic_check linked: no panic path in the decoder API nor in Tracker::init/step \
             (f32 Mlp, int8 QMlp, the DSP kernels at the default and the device width)"
        ),
        Err(e) => failures.push(format!("{e:#}")),
    }

    println!(
        "== Cortex-M4F image footprint ({})",
        elf_dir.strip_prefix(&root).unwrap_or(&elf_dir).display()
    );
    let mut rows = Vec::new();
    for (bin, what) in GOLDEN_IMAGES {
        rows.push(FootprintRow {
            image: bin.to_string(),
            what: what.to_string(),
            fp: Footprint::of_elf(&elf_dir.join(bin))?,
            stack: None,
        });
    }
    let mut measured = Vec::new();
    for &tracker_check::ImageRun {
        name, image: bin, ..
    } in TRACK_RUNS
    {
        let m = match tracker_check::measured(&track_fw, name) {
            Ok(m) => m,
            Err(e) => {
                failures.push(format!("{e:#}"));
                continue;
            }
        };
        // One footprint row per image, with the deepest stack of its runs.
        let Some((_, what)) = TRACK_IMAGES.iter().find(|(b, _)| *b == bin) else {
            continue;
        };
        if let Some(r) = rows.iter_mut().find(|r| r.image == bin) {
            r.stack = r.stack.max(Some(m.stack()));
            measured.push((name, m));
            continue;
        }
        rows.push(FootprintRow {
            image: bin.to_string(),
            what: format!("EmbeddedTracker + {what}"),
            fp: Footprint::of_elf(&elf_dir.join(bin))?,
            stack: Some(m.stack()),
        });
        println!(
            "  {bin}: stack high-water {} B at start-up (model load, tracker built by value), \
             {} B while tracking",
            m.setup_stack, m.track_stack
        );
        measured.push((name, m));
    }
    println!("{}", footprint::table(&rows));
    for r in rows
        .iter()
        .filter(|r| r.image == "track_int8" || r.image == "track_device")
    {
        let (flash, ram) = (r.fp.flash(), r.fp.ram() + r.stack.unwrap_or(0));
        println!(
            "  {} against the target of 512 KiB flash and 192 KiB RAM: flash {:.1} KiB \
             ({}), RAM + stack {:.1} KiB ({})",
            r.image,
            flash as f64 / 1024.0,
            if flash <= 512 * 1024 {
                "meets"
            } else {
                "MISSES"
            },
            ram as f64 / 1024.0,
            if ram <= 192 * 1024 { "meets" } else { "MISSES" },
        );
    }

    println!("== Cortex-M4F tracker speed (instructions per frame)");
    let speed: Vec<(&str, &tracker_check::Measured)> =
        measured.iter().map(|(n, m)| (*n, m)).collect();
    println!("{}", tracker_check::speed_table(&speed));

    if !failures.is_empty() {
        for f in &failures {
            eprintln!("{}", f.trim_end());
        }
        bail!("{} check(s) failed", failures.len());
    }
    println!(
        "cross: OK ({compared} golden values and {poses} tracker poses compared, {:.0} s)",
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn wasm_values(root: &Path) -> Result<CaseValues> {
    run_inherit(
        cargo(root).args([
            "build",
            "--release",
            "-p",
            "sdftrack-wasm",
            "--target",
            "wasm32-unknown-unknown",
        ]),
        "building the wasm module",
    )?;
    let target_dir =
        std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root.join("target"), PathBuf::from);
    let module = target_dir.join("wasm32-unknown-unknown/release/sdftrack_wasm.wasm");
    let mut cmd = Command::new("node");
    cmd.arg(root.join("tests/node/golden.mjs")).arg(&module);
    let out = capture_ok(&mut cmd, RUN_LIMIT, 20)?;
    golden_stream::parse(&out.stdout, "wasm32")
}

pub fn firmware_values(elf: &Path, extra: &[&str]) -> Result<CaseValues> {
    let mut cmd = Command::new("qemu-system-arm");
    cmd.args(QEMU_ARGS).args(extra).arg("-kernel").arg(elf);
    let out = capture(&mut cmd, RUN_LIMIT)?;
    // The firmware exits through semihosting: 0 when every case ran and every write succeeded.
    if out.code != Some(0) {
        bail!(
            "`{}` exited with {:?} (firmware failure or QEMU error):\n{}\n{}",
            describe(&cmd),
            out.code,
            tail(&out.stdout, 5),
            tail(&out.stderr, 20)
        );
    }
    golden_stream::parse(&out.stdout, "thumbv7em").context("reading the firmware's output")
}

fn panic_check(firmware_dir: &Path, data_dir: &Path) -> Result<()> {
    let mut cmd = firmware_cargo(firmware_dir, data_dir);
    cmd.args(["build", "--release", "--bin", "panic_check"]);
    let out = capture(&mut cmd, Duration::from_secs(1200))?;
    if out.code == Some(0) {
        return Ok(());
    }
    if out.stderr.contains("panic-never") {
        bail!(
            "panic_check failed to link: a panic path remains in the decoder API it calls \
             (tests/firmware/src/bin/panic_check.rs).\n{}",
            tail(&out.stderr, 15)
        );
    }
    bail!(
        "`{}` failed ({:?}):\n{}",
        describe(&cmd),
        out.code,
        tail(&out.stderr, 30)
    )
}
