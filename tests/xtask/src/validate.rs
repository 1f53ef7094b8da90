//! `cargo xtask validate`: the log contract checked by independent readers. Simulates the mini
//! suite, tracks one tracklet with `sdftrack track --copy-inputs`, and runs
//! `tests/py/validate_mcap.py` (the Python `mcap` reader with CRC validation, and every JSON
//! message against its Foxglove schema with `jsonschema`) over all of them. Installs the two
//! PyPI packages when they are missing.

use anyhow::{bail, Context};
use std::path::Path;
use std::process::{Command, ExitCode};

pub fn main(_args: &[String]) -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask validate: FAILED: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn python_has(modules: &str) -> bool {
    Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()?;
    if !python_has("mcap, jsonschema") {
        println!("== pip install mcap jsonschema");
        let ok = Command::new("python3")
            .args([
                "-m",
                "pip",
                "install",
                "-q",
                "--disable-pip-version-check",
                "mcap",
                "jsonschema",
            ])
            .status()
            .context("python3 -m pip")?
            .success();
        if !ok {
            bail!("could not install the Python packages mcap and jsonschema");
        }
    }
    let dir = root.join("target/validate");
    let _ = std::fs::remove_dir_all(&dir);
    println!("== simulate the mini suite into {}", dir.display());
    let suite = dir.join("mini");
    sdftrack::sim::run_simulate(
        &suite,
        sdftrack::sim::SuiteKind::Mini,
        1,
        &sdftrack::sim::SimOptions::default(),
        |_, _| {},
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    println!("== sdftrack track --copy-inputs");
    let tracked = dir.join("tracked.mcap");
    let ok = Command::new(env!("CARGO"))
        .current_dir(&root)
        .args(["run", "--release", "-q", "-p", "sdftrack", "--", "track"])
        .arg(suite.join("t000.mcap"))
        .arg("-o")
        .arg(&tracked)
        .arg("--copy-inputs")
        .status()?
        .success();
    if !ok {
        bail!("sdftrack track failed");
    }
    let mut files: Vec<_> = std::fs::read_dir(&suite)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files.push(tracked);
    println!(
        "== python3 tests/py/validate_mcap.py ({} files)",
        files.len()
    );
    let mut cmd = Command::new("python3");
    cmd.arg(root.join("tests/py/validate_mcap.py"));
    let schemas = root.join("../shared/schemas/foxglove");
    if schemas.is_dir() {
        cmd.arg("--schemas").arg(&schemas);
    }
    if !cmd.args(&files).status()?.success() {
        bail!("the Python reader or the JSON schemas rejected a file");
    }
    println!("validate: OK");
    Ok(())
}
