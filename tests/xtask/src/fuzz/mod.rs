//! `cargo xtask fuzz`: a fuzz harness on the stable toolchain (no libFuzzer, no nightly).
//!
//! ```text
//! cargo xtask fuzz [--seconds S | --iterations N] [--seed S] [--target NAME]...
//!                  [--timeout-ms MS] [--max-crashes K]
//! cargo xtask fuzz --target NAME --input FILE        # run one saved input
//! cargo xtask fuzz --target NAME --minimize FILE     # shrink a crashing input
//! cargo xtask fuzz --list
//! ```
//!
//! It runs in the checked build (the `test` profile: optimised, with overflow checks and debug
//! assertions, so an arithmetic wrap-around is a crash and not silently wrong output): started
//! from the release xtask, it rebuilds and re-runs itself there.
//!
//! Each target ([`targets::TARGETS`]) gets seeds from [`corpus`] and inputs made from them:
//! the `i`-th input of a target is a pure function of (seed, target, i), so a run with the same
//! `--seed` and `--iterations` tries exactly the same inputs. `--seconds` shares the time out
//! in rounds of 100 ms per target. An input fails when it
//! - panics (caught with `catch_unwind`),
//! - breaks a target's property (a non-finite point or box handed on, an error message that is
//!   not one line),
//! - makes the code allocate more than [`targets::Target::allowance`] (checked in the
//!   allocator, [`alloc`]),
//! - or runs longer than `--timeout-ms` (a watchdog thread).
//!
//! A failing input is saved as `target/fuzz/crashes/<target>-<hash>.bin` with the command that
//! replays it, and the run exits non-zero. The harness has no coverage feedback (the stable
//! toolchain has no sanitizer coverage), so the corpus does not grow; the format-aware
//! mutations and the `arbitrary` plans take the inputs past checksums and length checks.

pub mod alloc;
mod corpus;
mod mcap_bytes;
mod minimize;
mod mutate;
pub mod targets;

use anyhow::{bail, Context, Result};
use mutate::Rng;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use targets::{fnv, Target, TARGETS};

const USAGE: &str = "usage: cargo xtask fuzz [--seconds S | --iterations N] [--seed S] [--target NAME]... [--timeout-ms MS] [--max-crashes K]
       cargo xtask fuzz --target NAME (--input FILE | --minimize FILE)
       cargo xtask fuzz --list";

/// The parsed command line.
#[derive(Debug)]
struct Args {
    seconds: Option<f64>,
    iterations: Option<u64>,
    seed: u64,
    targets: Vec<&'static Target>,
    timeout: Duration,
    max_crashes: usize,
    input: Option<PathBuf>,
    minimize: Option<PathBuf>,
    list: bool,
}

fn parse(args: &[String]) -> Result<Args> {
    let mut a = Args {
        seconds: None,
        iterations: None,
        seed: 1,
        targets: Vec::new(),
        timeout: Duration::from_secs(10),
        max_crashes: 20,
        input: None,
        minimize: None,
        list: false,
    };
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .with_context(|| format!("{flag} needs a value"))
                .map(String::as_str)
        };
        match flag.as_str() {
            "--seconds" => {
                let v = value()?;
                let s: f64 = v
                    .parse()
                    .ok()
                    .filter(|s: &f64| *s > 0.0 && s.is_finite())
                    .with_context(|| format!("--seconds {v}: not a positive number"))?;
                a.seconds = Some(s);
            }
            "--iterations" => {
                let v = value()?;
                a.iterations = Some(
                    v.parse()
                        .with_context(|| format!("--iterations {v}: not a count"))?,
                );
            }
            "--seed" => {
                let v = value()?;
                a.seed = v
                    .parse()
                    .with_context(|| format!("--seed {v}: not an unsigned integer"))?;
            }
            "--target" => {
                for name in value()?.split(',') {
                    let t = TARGETS.iter().find(|t| t.name == name).with_context(|| {
                        format!(
                            "no target {name:?} (targets: {})",
                            TARGETS
                                .iter()
                                .map(|t| t.name)
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    })?;
                    if !a.targets.iter().any(|x| x.name == t.name) {
                        a.targets.push(t);
                    }
                }
            }
            "--timeout-ms" => {
                let v = value()?;
                let ms: u64 = v
                    .parse()
                    .ok()
                    .filter(|&ms| ms > 0)
                    .with_context(|| format!("--timeout-ms {v}: not a positive count"))?;
                a.timeout = Duration::from_millis(ms);
            }
            "--max-crashes" => {
                let v = value()?;
                a.max_crashes = v
                    .parse()
                    .with_context(|| format!("--max-crashes {v}: not a count"))?;
            }
            "--input" => a.input = Some(PathBuf::from(value()?)),
            "--minimize" => a.minimize = Some(PathBuf::from(value()?)),
            "--list" => a.list = true,
            other => bail!("unknown argument {other:?}\n{USAGE}"),
        }
    }
    if a.seconds.is_some() && a.iterations.is_some() {
        bail!("give --seconds or --iterations, not both");
    }
    if (a.input.is_some() || a.minimize.is_some()) && a.targets.len() != 1 {
        bail!("--input and --minimize need exactly one --target");
    }
    if a.targets.is_empty() {
        a.targets = TARGETS.iter().collect();
    }
    if a.seconds.is_none() && a.iterations.is_none() {
        a.seconds = Some(60.0);
    }
    Ok(a)
}

pub fn main(args: &[String]) -> ExitCode {
    if !cfg!(debug_assertions) {
        return rerun_checked(args);
    }
    let a = match parse(args) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("xtask fuzz: {e:#}");
            return ExitCode::from(2);
        }
    };
    let result = if a.list {
        for t in &TARGETS {
            println!("{:16} {}", t.name, t.about);
        }
        Ok(true)
    } else if let Some(p) = &a.input {
        replay(a.targets[0], p, a.timeout)
    } else if let Some(p) = &a.minimize {
        minimize(a.targets[0], p).map(|_| true)
    } else {
        fuzz(&a)
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("xtask fuzz: FAILED: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// From the release xtask: the same command in the checked build.
fn rerun_checked(args: &[String]) -> ExitCode {
    println!("== building the checked fuzz build (cargo build --profile test -p xtask: overflow checks, debug assertions)");
    let status = Command::new(env!("CARGO"))
        .current_dir(root())
        .args([
            "run",
            "--quiet",
            "--profile",
            "test",
            "-p",
            "xtask",
            "--",
            "fuzz",
        ])
        .args(args)
        .status();
    match status {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(s) => ExitCode::from(s.code().and_then(|c| u8::try_from(c).ok()).unwrap_or(1)),
        Err(e) => {
            eprintln!("xtask fuzz: cannot run cargo: {e}");
            ExitCode::FAILURE
        }
    }
}

fn root() -> PathBuf {
    let r = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    r.canonicalize().unwrap_or(r)
}

fn fuzz_dir() -> PathBuf {
    root().join("target/fuzz")
}

// ---------------------------------------------------------------------------------------------
// Running one input.

/// The input now running, for the watchdog and the allocator's hook.
#[derive(Debug)]
struct Current {
    target: &'static str,
    index: u64,
    input: Arc<Vec<u8>>,
    started: Instant,
}

static CURRENT: Mutex<Option<Current>> = Mutex::new(None);
/// The last panic's message and place, from the panic hook.
static PANIC: Mutex<Option<String>> = Mutex::new(None);

/// How an input failed.
#[derive(Debug, Clone)]
enum Failure {
    Panic(String),
    Property(String),
    Memory(usize),
}

impl Failure {
    fn describe(&self) -> String {
        match self {
            Failure::Panic(m) => format!("panic: {m}"),
            Failure::Property(m) => format!("broken property: {m}"),
            Failure::Memory(n) => format!("asked for {n} bytes, beyond the allowance"),
        }
    }
    /// What stays the same when a crash is minimized: the panic's place, the property's
    /// first words, or "memory".
    fn signature(&self) -> String {
        match self {
            Failure::Panic(m) => m.lines().next().unwrap_or("").to_string(),
            // The words without the numbers: "scan has the non-finite point".
            Failure::Property(m) => m
                .split_whitespace()
                .filter(|w| w.chars().all(|c| c.is_alphabetic() || c == '-'))
                .filter(|w| !w.contains("inf"))
                .collect::<Vec<_>>()
                .join(" "),
            Failure::Memory(_) => "memory".into(),
        }
    }
}

/// Saves `input` as a crash of `target`; returns the path.
fn save_crash(target: &str, input: &[u8]) -> std::io::Result<PathBuf> {
    let dir = fuzz_dir().join("crashes");
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("{target}-{:016x}.bin", fnv(input)));
    std::fs::write(&path, input)?;
    Ok(path)
}

fn reproduce_line(target: &str, path: &Path) -> String {
    let shown = path
        .strip_prefix(root())
        .map(Path::to_path_buf)
        .unwrap_or_else(|_| path.to_path_buf());
    format!(
        "cargo xtask fuzz --target {target} --input {}",
        shown.display()
    )
}

/// Called by the allocator with the size of a refused request: the process is about to
/// abort, so the input is saved now.
fn on_refused(size: usize) {
    let Ok(guard) = CURRENT.try_lock() else {
        return;
    };
    if let Some(c) = guard.as_ref() {
        let input = Arc::clone(&c.input);
        let target = c.target;
        let index = c.index;
        drop(guard);
        match save_crash(target, &input) {
            Ok(p) => eprintln!(
                "\nCRASH in {target} (input {index}, {} bytes): asked for {size} bytes, beyond the allowance\n  saved {}\n  reproduce: {}",
                input.len(),
                p.display(),
                reproduce_line(target, &p)
            ),
            Err(e) => eprintln!("\nCRASH in {target}: asked for {size} bytes; saving the input failed: {e}"),
        }
    }
}

/// Starts the watchdog: an input running past `limit` is saved and the process exits 1.
fn start_watchdog(limit: Duration) {
    std::thread::spawn(move || loop {
        std::thread::sleep(Duration::from_millis(50));
        let Ok(guard) = CURRENT.lock() else { continue };
        let Some(c) = guard.as_ref() else { continue };
        if c.started.elapsed() > limit {
            let elapsed = c.started.elapsed();
            match save_crash(c.target, &c.input) {
                    Ok(p) => eprintln!(
                        "\nHANG in {} (input {}, {} bytes): still running after {:.1} s\n  saved {}\n  reproduce: {}",
                        c.target,
                        c.index,
                        c.input.len(),
                        elapsed.as_secs_f64(),
                        p.display(),
                        reproduce_line(c.target, &p)
                    ),
                    Err(e) => eprintln!("\nHANG in {}: saving the input failed: {e}", c.target),
                }
            std::process::exit(1);
        }
    });
}

thread_local! {
    /// Set while an input runs on this thread: its panics are recorded, not printed.
    static CATCHING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether a caught panic is also printed with the default hook (`--input`: the backtrace
/// helps).
static VERBOSE: AtomicBool = AtomicBool::new(false);

/// Installs (once) the panic hook (an input's panic is recorded; others print as usual), the
/// allocator hook and the watchdog.
fn install(timeout: Duration) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !CATCHING.with(|c| c.get()) {
                return default(info);
            }
            let msg = match info.payload().downcast_ref::<&str>() {
                Some(s) => (*s).to_string(),
                None => info
                    .payload()
                    .downcast_ref::<String>()
                    .cloned()
                    .unwrap_or_else(|| "(no message)".into()),
            };
            let place = info
                .location()
                .map(|l| format!("{}:{}:{}", l.file(), l.line(), l.column()))
                .unwrap_or_default();
            if let Ok(mut p) = PANIC.lock() {
                *p = Some(format!("at {place}: {msg}"));
            }
            if VERBOSE.load(Ordering::Relaxed) {
                default(info);
            }
        }));
        alloc::set_hook(on_refused);
        start_watchdog(timeout);
    });
}

/// Runs one input under all the checks.
fn run_one(t: &'static Target, index: u64, input: Arc<Vec<u8>>) -> Outcome {
    run_checked(t.name, t.allowance(input.len()), index, input, |b| t.run(b))
}

/// What one input did.
#[derive(Debug)]
struct Outcome {
    failure: Option<Failure>,
    /// Most bytes held at once.
    peak: usize,
    /// Read or loaded, not refused with an error.
    accepted: bool,
}

/// Runs `run` on `input` under `catch_unwind` and the allocator's `allowance`, visible to the
/// watchdog as input `index` of `name`.
fn run_checked(
    name: &'static str,
    allowance: usize,
    index: u64,
    input: Arc<Vec<u8>>,
    run: impl Fn(&[u8]) -> Result<bool, String>,
) -> Outcome {
    if let Ok(mut c) = CURRENT.lock() {
        *c = Some(Current {
            target: name,
            index,
            input: Arc::clone(&input),
            started: Instant::now(),
        });
    }
    let base = alloc::live();
    alloc::arm(allowance);
    CATCHING.with(|c| c.set(true));
    let r = std::panic::catch_unwind(AssertUnwindSafe(|| run(&input)));
    CATCHING.with(|c| c.set(false));
    let usage = alloc::disarm(base);
    if let Ok(mut c) = CURRENT.lock() {
        *c = None;
    }
    let accepted = matches!(r, Ok(Ok(true)));
    let failure = if let Some(n) = usage.refused {
        Some(Failure::Memory(n))
    } else {
        match r {
            Ok(Ok(_)) => None,
            Ok(Err(m)) => Some(Failure::Property(m)),
            Err(_) => Some(Failure::Panic(
                PANIC
                    .lock()
                    .ok()
                    .and_then(|mut p| p.take())
                    .unwrap_or_else(|| "(no message)".into()),
            )),
        }
    };
    Outcome {
        failure,
        peak: usage.peak,
        accepted,
    }
}

// ---------------------------------------------------------------------------------------------
// The fuzzing loop.

/// Per-target counters.
#[derive(Debug, Default, Clone)]
struct Stats {
    inputs: u64,
    accepted: u64,
    busy: Duration,
    crashes: usize,
    signatures: Vec<String>,
    peak: usize,
    largest: usize,
}

fn input_seed(seed: u64, target: usize, i: u64) -> u64 {
    let mut r = Rng::new(seed ^ (target as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    r.u64() ^ i.wrapping_mul(0xD1B5_4A32_D192_ED03)
}

fn fuzz(a: &Args) -> Result<bool> {
    let dir = fuzz_dir();
    let started = Instant::now();
    let corpus = corpus::generate(&dir.join("corpus"), &root().join("tests/fuzz-corpus"))?;
    let pool = corpus.pool();
    println!(
        "== seed corpus in target/fuzz/corpus ({:.1} s): {}",
        started.elapsed().as_secs_f64(),
        a.targets
            .iter()
            .map(|t| format!("{} {}", t.name, corpus.of(t.kind).len()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    match (a.seconds, a.iterations) {
        (Some(s), _) => println!(
            "== fuzzing {} target(s) for {s} s, seed {}",
            a.targets.len(),
            a.seed
        ),
        (_, Some(n)) => println!(
            "== fuzzing {} target(s), {n} inputs each, seed {}",
            a.targets.len(),
            a.seed
        ),
        _ => {}
    }
    install(a.timeout);
    let seeds: Vec<Vec<Vec<u8>>> = a
        .targets
        .iter()
        .map(|t| corpus.of(t.kind).values().cloned().collect())
        .collect();
    let index_of = |t: &Target| TARGETS.iter().position(|x| x.name == t.name).unwrap_or(0);
    let mut stats = vec![Stats::default(); a.targets.len()];
    let deadline = a
        .seconds
        .map(|s| Instant::now() + Duration::from_secs_f64(s));
    let slice = Duration::from_millis(100);
    let mut last_report = Instant::now();
    'rounds: loop {
        let mut any = false;
        for (k, t) in a.targets.iter().enumerate() {
            let st = &mut stats[k];
            if a.iterations.is_some_and(|n| st.inputs >= n) || st.crashes >= a.max_crashes {
                continue;
            }
            any = true;
            let slice_start = Instant::now();
            while slice_start.elapsed() < slice {
                if a.iterations.is_some_and(|n| st.inputs >= n) {
                    break;
                }
                let i = st.inputs;
                // The seeds themselves first, then mutants.
                let input = match seeds[k].get(i as usize) {
                    Some(s) => s.clone(),
                    None => {
                        let mut r = Rng::new(input_seed(a.seed, index_of(t), i));
                        t.generate(&mut r, &seeds[k], &pool)
                    }
                };
                let input = Arc::new(input);
                let t0 = Instant::now();
                let Outcome {
                    failure,
                    peak,
                    accepted,
                } = run_one(t, i, Arc::clone(&input));
                st.busy += t0.elapsed();
                st.inputs += 1;
                st.accepted += u64::from(accepted);
                st.peak = st.peak.max(peak);
                st.largest = st.largest.max(input.len());
                if let Some(f) = failure {
                    let sig = f.signature();
                    let path = save_crash(t.name, &input)
                        .with_context(|| format!("saving a crash of {}", t.name))?;
                    if !st.signatures.contains(&sig) {
                        println!(
                            "\nCRASH in {} (input {i}, {} bytes): {}\n  saved {}\n  reproduce: {}",
                            t.name,
                            input.len(),
                            f.describe(),
                            path.display(),
                            reproduce_line(t.name, &path)
                        );
                        st.signatures.push(sig);
                    }
                    st.crashes += 1;
                    if st.crashes >= a.max_crashes {
                        println!("  {}: {} crashes, stopping this target", t.name, st.crashes);
                        break;
                    }
                }
                if deadline.is_some_and(|d| Instant::now() >= d) {
                    break 'rounds;
                }
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                break 'rounds;
            }
        }
        if !any {
            break;
        }
        if last_report.elapsed() > Duration::from_secs(30) {
            last_report = Instant::now();
            let total: u64 = stats.iter().map(|s| s.inputs).sum();
            let crashes: usize = stats.iter().map(|s| s.crashes).sum();
            println!(
                "  ... {:.0} s: {total} inputs, {crashes} crashes",
                started.elapsed().as_secs_f64()
            );
        }
    }
    println!(
        "\n{:16} {:>10} {:>9} {:>9} {:>8} {:>10} {:>9}",
        "target", "inputs", "accepted", "execs/s", "crashes", "largest B", "peak MiB"
    );
    for (t, st) in a.targets.iter().zip(&stats) {
        let rate = st.inputs as f64 / st.busy.as_secs_f64().max(1e-9);
        println!(
            "{:16} {:>10} {:>8.1}% {:>9.0} {:>8} {:>10} {:>9.1}",
            t.name,
            st.inputs,
            100.0 * st.accepted as f64 / st.inputs.max(1) as f64,
            rate,
            st.crashes,
            st.largest,
            st.peak as f64 / (1 << 20) as f64
        );
    }
    let total: u64 = stats.iter().map(|s| s.inputs).sum();
    let crashes: usize = stats.iter().map(|s| s.crashes).sum();
    println!(
        "total: {total} inputs in {:.1} s, {crashes} crashes (seed {})",
        started.elapsed().as_secs_f64(),
        a.seed
    );
    if crashes > 0 {
        println!("crashing inputs are in {}", dir.join("crashes").display());
    }
    Ok(crashes == 0)
}

// ---------------------------------------------------------------------------------------------
// One saved input, and shrinking.

fn read_input(p: &Path) -> Result<Vec<u8>> {
    std::fs::read(p).with_context(|| format!("reading {}", p.display()))
}

fn replay(t: &'static Target, p: &Path, timeout: Duration) -> Result<bool> {
    let input = read_input(p)?;
    VERBOSE.store(true, Ordering::Relaxed);
    install(timeout);
    let Outcome { failure, peak, .. } = run_one(t, 0, Arc::new(input.clone()));
    match failure {
        None => {
            println!(
                "{}: {} ({} bytes) runs clean (peak {:.1} MiB)",
                t.name,
                p.display(),
                input.len(),
                peak as f64 / (1 << 20) as f64
            );
            Ok(true)
        }
        Some(f) => {
            println!(
                "{}: {} ({} bytes): {}",
                t.name,
                p.display(),
                input.len(),
                f.describe()
            );
            Ok(false)
        }
    }
}

/// Shrinks a failing input while it still fails the same way: JSON inputs lose members,
/// array elements and pieces of their base64 `data` first, then any input loses ever smaller
/// byte ranges (delta debugging). Writes `FILE.min`.
fn minimize(t: &'static Target, p: &Path) -> Result<()> {
    let mut best = read_input(p)?;
    install(Duration::from_secs(60));
    let Some(f) = run_one(t, 0, Arc::new(best.clone())).failure else {
        bail!("{} does not fail on {}", p.display(), t.name);
    };
    let sig = f.signature();
    println!(
        "{}: {} bytes fail with {}",
        t.name,
        best.len(),
        f.describe()
    );
    let fails = |b: &[u8]| {
        run_one(t, 0, Arc::new(b.to_vec()))
            .failure
            .is_some_and(|f| f.signature() == sig)
    };
    if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&best) {
        let v = minimize::json(v, &|v: &serde_json::Value| {
            serde_json::to_vec(v).is_ok_and(|b| fails(&b))
        });
        if let Ok(b) = serde_json::to_vec(&v) {
            if fails(&b) {
                best = b;
            }
        }
    }
    best = minimize::bytes(best, &|b: &[u8]| fails(b));
    let out = PathBuf::from(format!("{}.min", p.display()));
    std::fs::write(&out, &best).with_context(|| format!("writing {}", out.display()))?;
    println!("minimized to {} bytes: {}", best.len(), out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_a_broken_property_and_an_oversized_request_are_each_caught() {
        install(Duration::from_secs(60));
        let input = Arc::new(vec![1, 2, 3]);
        let f = run_checked("test", 1 << 20, 0, Arc::clone(&input), |b| {
            let at = usize::from(b[0]) + 10;
            Ok(std::hint::black_box(b[at]) > 0)
        })
        .failure;
        assert!(
            matches!(&f, Some(Failure::Panic(m)) if m.contains("index out of bounds") && m.contains("fuzz/mod.rs")),
            "{f:?}"
        );
        let f = run_checked("test", 1 << 20, 0, Arc::clone(&input), |_| {
            Err("scan 3 has the non-finite point [inf, 0.0, 1.0]".into())
        })
        .failure;
        let f = f.unwrap();
        assert_eq!(f.signature(), "scan has the non-finite point");
        // A request beyond the allowance is refused (try_reserve sees the refusal instead of
        // aborting) and reported.
        let f = run_checked("test", 1 << 20, 0, Arc::clone(&input), |_| {
            let mut v: Vec<u8> = Vec::new();
            Ok(v.try_reserve(64 << 20).is_err())
        })
        .failure;
        assert!(
            matches!(f, Some(Failure::Memory(n)) if n == 64 << 20),
            "{f:?}"
        );
        // Within the allowance it is not, and the peak is measured.
        let o = run_checked("test", 64 << 20, 0, input, |_| {
            let v = vec![7u8; 8 << 20];
            Ok(!std::hint::black_box(&v).is_empty())
        });
        assert!(o.failure.is_none() && o.accepted, "{o:?}");
        assert!(o.peak >= 8 << 20, "{}", o.peak);
    }

    #[test]
    fn the_inputs_are_a_function_of_seed_target_and_index() {
        let seeds = vec![
            sdftrack::model_io::DEFAULT_QMODEL.to_vec(),
            b"SDFM".to_vec(),
        ];
        for (k, t) in TARGETS.iter().enumerate() {
            let make = |seed, i| t.generate(&mut Rng::new(input_seed(seed, k, i)), &seeds, &seeds);
            let a: Vec<Vec<u8>> = (0..50).map(|i| make(1, i)).collect();
            let b: Vec<Vec<u8>> = (0..50).map(|i| make(1, i)).collect();
            let c: Vec<Vec<u8>> = (0..50).map(|i| make(2, i)).collect();
            assert_eq!(a, b, "{}", t.name);
            assert_ne!(a, c, "{}", t.name);
        }
    }

    #[test]
    fn minimizing_keeps_what_the_failure_needs() {
        let fails = |b: &[u8]| b.windows(2).any(|w| w == b"xy") && b.contains(&b'z');
        let input = b"aaaaxybbbbbbbbbzcccc".to_vec();
        assert_eq!(minimize::bytes(input, &fails), b"xyz");
        let v: serde_json::Value = serde_json::json!({"a": [1, 2, {"b": 3}], "c": {"d": "e"}});
        let needs_b = |v: &serde_json::Value| v.to_string().contains("\"b\":3");
        assert_eq!(
            minimize::json(v, &needs_b),
            serde_json::json!({"a": [{"b": 3}]})
        );
    }
}
