//! Argument parsing and the subcommands.

mod args;
mod demo;
mod eval_cmd;
mod progress;
mod shape_cmds;
mod simulate;
mod track_cmd;
mod train_cmd;

pub use args::Cli;
use args::Command;

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    if let Some(t) = cli.threads {
        // A second initialisation only fails if a pool exists already, which cannot be here.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global();
    }
    match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Train(a) => train_cmd::run(a),
        Command::Track(a) => track_cmd::run(a),
        Command::Eval(a) => eval_cmd::run(a),
        Command::Mesh(a) => shape_cmds::mesh(a),
        Command::ShapeEval(a) => shape_cmds::shape_eval(a),
        Command::Quantize(a) => shape_cmds::quantize(a),
        Command::Bench(a) => eval_cmd::bench(a),
    }
}
