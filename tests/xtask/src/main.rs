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
//! - `m4-cycles`: the Cortex-M4F tracker images profiled (a sampled instruction mix) and
//!   priced with the Cortex-M4 instruction timings: cycles per instruction and frames/s at
//!   168 MHz with bounds; `--target-cpu generic` builds for another LLVM CPU model than
//!   the firmware's `cortex-m4` (see `m4_cycles`, `m4_timing`).
//!
//! - `validate`: simulated and tracked MCAP logs through the independent Python reader and the
//!   Foxglove JSON schemas.
//!
//! - `web`, `serve`, `track-json`: build the web page (`wasm/www/`), serve it on 127.0.0.1,
//!   and write the native tracker's poses for `tests/web/` (see those modules).
//!
//! - `soak [--frames N] [--keep]`: a long log (10,000 frames by default) tracked by the release
//!   binary with its memory sampled, flat, and the same results as its first half tracked on
//!   its own (see `soak`).
//!
//! - `fuzz`: the fuzz harness over the MCAP reader, the point-cloud and box decoders and the
//!   model blob parsers (see `fuzz`; `cargo xtask fuzz --list` names the targets).
//!
//! - `fetch-scans`: real KITTI HDL-64E and Ouster OS1-64 scans for the real-world test bench,
//!   cached under `target/scans/` (see `fetch_scans`).
//!
//! Adding a golden case: its function and an entry in `wasm/src/golden.rs` (the host runs
//! that same function), an entry in [`cases::CASES`] here and in
//! `tests/firmware/src/cases.rs`, under the same name, and a `golden_NAME` image in
//! `tests/firmware/src/bin` listed in `cross::GOLDEN_IMAGES`.

mod cases;
mod compare;
mod cross;
mod demo;
mod fetch_scans;
mod footprint;
mod fuzz;
mod golden_stream;
mod m4_cycles;
mod m4_timing;
mod process;
mod serve;
mod setup;
mod soak;
mod track_data;
mod track_json;
mod tracker_check;
mod validate;
mod web;

use std::process::ExitCode;

/// The system allocator with the fuzz harness's memory guard (inactive outside `fuzz`).
#[global_allocator]
static ALLOC: fuzz::alloc::Guarded = fuzz::alloc::Guarded;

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
        Some("web") => web::main(&args[1..]),
        Some("serve") => serve::main(&args[1..]),
        Some("track-json") => track_json::main(&args[1..]),
        Some("validate") => validate::main(&args[1..]),
        Some("fetch-scans") => fetch_scans::main(&args[1..]),
        Some("soak") => soak::main(&args[1..]),
        Some("fuzz") => fuzz::main(&args[1..]),
        Some("m4-cycles") => m4_cycles::main(&args[1..]),
        Some("-h" | "--help") => {
            println!(
                "usage: cargo xtask cross | m4-cycles [--target-cpu CPU] | validate | soak [--frames N] [--keep] | fetch-scans | fuzz [--seconds S | --iterations N] [--seed S] [--target NAME] | web | serve [--port N] | track-json IN OUT"
            );
            ExitCode::SUCCESS
        }
        _ => {
            eprintln!(
                "usage: cargo xtask cross | m4-cycles [--target-cpu CPU] | validate | soak [--frames N] [--keep] | fetch-scans | fuzz [--seconds S | --iterations N] [--seed S] [--target NAME] | web | serve [--port N] | track-json IN OUT"
            );
            ExitCode::from(2)
        }
    }
}
