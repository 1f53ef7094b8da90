//! Installs what the cross-target check needs on a fresh machine, when it is missing.

use crate::process::{capture, exists, run_inherit};
use anyhow::{bail, Context, Result};
use std::process::Command;
use std::time::Duration;

/// The rustup targets the check builds for.
pub const TARGETS: &[&str] = &["wasm32-unknown-unknown", "thumbv7em-none-eabihf"];

/// Adds the missing rustup targets.
pub fn rustup_targets() -> Result<()> {
    let out = capture(
        Command::new("rustup").args(["target", "list", "--installed"]),
        Duration::from_secs(60),
    )
    .context("rustup is needed to add the wasm32 and thumbv7em targets")?;
    if out.code != Some(0) {
        bail!(
            "`rustup target list --installed` failed: {}",
            out.stderr.trim()
        );
    }
    let installed: Vec<&str> = out.stdout.lines().map(str::trim).collect();
    let missing: Vec<&str> = TARGETS
        .iter()
        .copied()
        .filter(|t| !installed.contains(t))
        .collect();
    if !missing.is_empty() {
        println!("installing rustup targets: {}", missing.join(" "));
        run_inherit(
            Command::new("rustup")
                .args(["target", "add"])
                .args(&missing),
            "adding rustup targets",
        )?;
    }
    Ok(())
}

fn is_root() -> bool {
    capture(Command::new("id").arg("-u"), Duration::from_secs(10))
        .is_ok_and(|o| o.stdout.trim() == "0")
}

/// Makes sure `program` runs, installing Debian package `package` with apt-get when it does
/// not (as root only; otherwise the error says what to install).
pub fn debian_tool(program: &str, package: &str) -> Result<()> {
    if exists(program) {
        return Ok(());
    }
    if !is_root() {
        bail!("`{program}` is not installed; install the Debian package `{package}` (apt-get install {package})");
    }
    println!("{program} not found: installing the Debian package {package}");
    run_inherit(
        Command::new("apt-get").args(["update", "-q"]),
        "apt-get update",
    )?;
    run_inherit(
        Command::new("apt-get")
            .args(["install", "-y", "-q", "--no-install-recommends", package])
            .env("DEBIAN_FRONTEND", "noninteractive"),
        &format!("installing {package}"),
    )?;
    if !exists(program) {
        bail!("installed {package} but `{program} --version` still does not run");
    }
    Ok(())
}
