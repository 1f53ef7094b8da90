//! The `sdftrack` command: simulate, train, track, eval, mesh and the demo.
//!
//! A failure ends with one line on stderr that names what and where, and nothing
//! half-written is left behind. Exit codes: 1 when the input, an output path or the system
//! refused (a missing or malformed file, an output that would overwrite an input); 2 when
//! the command line is wrong; 101 for an internal error (a bug).

mod cli;

use clap::Parser;

fn main() {
    let args = cli::Cli::parse();
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        eprintln!(
            "sdftrack: internal error (a bug in sdftrack; please report it with the command line):"
        );
        default_hook(info);
    }));
    if let Err(e) = cli::run(args) {
        eprintln!("sdftrack: error: {e:#}");
        std::process::exit(cli::exit_code(&e));
    }
}
