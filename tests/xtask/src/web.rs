//! `cargo xtask web`: builds the wasm module (release, wasm32-unknown-unknown, no debug info)
//! and puts it and the demo tracklet into `wasm/www/`, ready for `cargo xtask serve`.
//!
//! The module builds in its own target folder (`target/web`), so its flags (no debug info,
//! simd128) do not invalidate the other wasm builds (`cargo xtask cross`).

use crate::demo;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

/// The built module's name in `wasm/www/`.
pub const WASM_NAME: &str = "sdftrack.wasm";
/// The module's size budget, the default model included (bytes).
pub const MAX_WASM_BYTES: u64 = 1 << 20;
/// The demo tracklet's name in `wasm/www/`.
pub const DEMO_NAME: &str = "demo.mcap";

/// The workspace root (tests/xtask -> ../..).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// The page's folder.
pub fn www_dir() -> PathBuf {
    workspace_root().join("wasm/www")
}

fn build_wasm(root: &Path) -> Result<PathBuf> {
    let target_dir = root.join("target/web");
    let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    cmd.current_dir(root)
        // Host flags (e.g. -C target-cpu=native) must not reach the wasm32 build.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        // The workspace release profile keeps line tables (debug = 1); the page does not
        // need them and they would double the download.
        .env("CARGO_PROFILE_RELEASE_DEBUG", "0")
        // 128-bit SIMD: the decoder's 8-point blocks run ~2.8x faster. Bits are unchanged
        // (plain IEEE multiply and add in lanes, no fused multiply-add; the Node test checks
        // the poses against the native ones).
        .env(
            "CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUSTFLAGS",
            "-Ctarget-feature=+simd128",
        )
        .args(["build", "--release", "-p", "sdftrack-wasm"])
        .args(["--target", "wasm32-unknown-unknown", "--target-dir"])
        .arg(&target_dir);
    let status = cmd.status().context("cannot run cargo")?;
    if !status.success() {
        bail!("building the wasm module failed ({status})");
    }
    let module = target_dir.join("wasm32-unknown-unknown/release/sdftrack_wasm.wasm");
    if !module.is_file() {
        bail!("the build left no {}", module.display());
    }
    Ok(module)
}

fn run() -> Result<()> {
    let root = workspace_root();
    let www = www_dir();
    println!("== building the wasm module");
    let module = build_wasm(&root)?;
    let wasm_out = www.join(WASM_NAME);
    std::fs::copy(&module, &wasm_out)
        .with_context(|| format!("copying {} to {}", module.display(), wasm_out.display()))?;
    let demo_out = www.join(DEMO_NAME);
    let tracklet = demo::tracklet().map_err(anyhow::Error::msg)?;
    sdftrack::log::write_tracklet_file(&demo_out, &tracklet)
        .with_context(|| format!("writing {}", demo_out.display()))?;
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    println!(
        "web: {} ({} bytes, the {}-byte default model included), {} ({} bytes, {} scans)",
        wasm_out.display(),
        size(&wasm_out),
        sdftrack_wasm::model::EMBEDDED.len(),
        demo_out.display(),
        size(&demo_out),
        demo::FRAMES
    );
    if size(&wasm_out) > MAX_WASM_BYTES {
        bail!(
            "{} is {} bytes, over the {MAX_WASM_BYTES}-byte budget",
            wasm_out.display(),
            size(&wasm_out)
        );
    }
    println!("serve it with: cargo xtask serve");
    Ok(())
}

/// Runs the task; the exit code for `main`.
pub fn main(args: &[String]) -> ExitCode {
    if !args.is_empty() {
        eprintln!("usage: cargo xtask web");
        return ExitCode::from(2);
    }
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask web: FAILED: {e:#}");
            ExitCode::FAILURE
        }
    }
}
