//! The `sdftrack` command: simulate, train, track, eval, mesh and the demo.
//!
//! User mistakes (a missing file, a bad option value, a malformed log) end with one line on
//! stderr that names what and where, and exit code 2; nothing half-written is left behind.

mod cli;

use clap::Parser;

fn main() {
    let args = cli::Cli::parse();
    if let Err(e) = cli::run(args) {
        eprintln!("sdftrack: error: {e:#}");
        std::process::exit(2);
    }
}
