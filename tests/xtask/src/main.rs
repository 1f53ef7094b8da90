//! `cargo xtask <task>`: developer tasks that drive other toolchains.
//!
//! - `cross`: the cross-target check. Runs every golden case natively (in this process), in
//!   wasm32 (the `sdftrack-wasm` module under Node) and on a Cortex-M4F (the `tests/firmware`
//!   image in QEMU `mps2-an386`), requires all three to agree bit for bit, links the
//!   `panic-never` image of the decoder API and the tracker, tracks a short simulated
//!   tracklet natively and on the Cortex-M4F with the f32 and the int8 model (bit for bit),
//!   and prints the images' footprint (flash, static RAM, painted stack) and the tracker's
//!   instructions per frame. Installs the rustup targets and QEMU it needs when they are
//!   missing.
//!
//! Adding a golden case: an entry in [`cases::CASES`] here, in `wasm/src/golden.rs` and in
//! `tests/firmware/src/cases.rs`, under the same name, and a `golden_NAME` image in
//! `tests/firmware/src/bin` listed in `cross::GOLDEN_IMAGES`.

mod cases;
mod compare;
mod cross;
mod footprint;
mod golden_stream;
mod process;
mod setup;
mod track_data;
mod tracker_check;

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("cross") if args.len() == 1 => match cross::run() {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("xtask cross: FAILED: {e:#}");
                ExitCode::FAILURE
            }
        },
        Some("-h" | "--help") => {
            println!("usage: cargo xtask cross");
            ExitCode::SUCCESS
        }
        _ => {
            eprintln!("usage: cargo xtask cross");
            ExitCode::from(2)
        }
    }
}
