//! Argument parsing and the subcommands.

mod args;
mod batch_cmd;
mod demo;
mod eval_cmd;
mod import_cmd;
mod progress;
mod shape_cmds;
mod simulate;
mod track_cmd;
mod train_cmd;

pub use args::Cli;
// The output rules live in the library (the Python bindings write through them too).
use args::Command;
use sdftrack::output;

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    output::install_signal_cleanup()?;
    if let Some(t) = cli.threads {
        // No pool exists yet, so this fails only when the threads cannot be started (too many
        // for the system's limits); rayon would otherwise panic at its first parallel loop.
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .map_err(|e| anyhow::anyhow!("--threads {t}: cannot start the worker threads: {e}"))?;
    }
    match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Train(a) => train_cmd::run(a),
        Command::Track(a) => track_cmd::run(a),
        Command::Import(args::ImportCommand::Kitti(a)) => import_cmd::kitti(a),
        Command::Eval(a) => eval_cmd::run(a),
        Command::Mesh(a) => shape_cmds::mesh(a),
        Command::ShapeEval(a) => shape_cmds::shape_eval(a),
        Command::Quantize(a) => shape_cmds::quantize(a),
        Command::Bench(a) => eval_cmd::bench(a),
        Command::Batch(a) => batch_cmd::run(a),
    }
}
