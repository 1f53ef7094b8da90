//! Argument parsing and the subcommands.

mod args;
mod batch_cmd;
mod bench_cmd;
mod demo;
mod eval_cmd;
mod import_cmd;
mod model_arg;
mod progress;
mod quantize_cmd;
mod shape_cmds;
mod simulate;
mod track_cmd;
mod train_cmd;

pub use args::Cli;
// The output rules live in the library (the Python bindings write through them too).
use args::Command;
use sdftrack::output;

/// A command line that parses but asks for something the command cannot do (exit code 2,
/// as clap's own usage errors); every other failure is one of the input or the system.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// Exit codes, as `--help` lists them (101, a panic's, marks an internal error: a bug).
pub mod exit {
    /// The input, an output path or the system refused (a missing or malformed file, an
    /// output that would overwrite an input, a full disk).
    pub const INPUT: i32 = 1;
    /// The command line is wrong (clap's code).
    pub const USAGE: i32 = 2;
}

/// The exit code of a failed command.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    if e.downcast_ref::<UsageError>().is_some() {
        exit::USAGE
    } else {
        exit::INPUT
    }
}

/// Whether a `--json PATH` names stdout ("-").
pub(crate) fn is_stdout(path: &std::path::Path) -> bool {
    path.as_os_str() == "-"
}

/// Writes `text` whole to the `--json` file `path` (staged: the file appears complete or not
/// at all), or prints it when `path` is "-".
pub(crate) fn write_json(path: &std::path::Path, text: &str) -> anyhow::Result<()> {
    if is_stdout(path) {
        println!("{text}");
        return Ok(());
    }
    let staged = output::Staged::prepare(&[], &[("--json", path)])?;
    let mut f = staged.file(0)?;
    std::io::Write::write_all(&mut f, text.as_bytes())
        .and_then(|()| f.sync_all())
        .map_err(|e| anyhow::anyhow!("--json {}: cannot write: {e}", path.display()))?;
    staged.commit()
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    output::install_signal_cleanup()?;
    if let Some(t) = cli.threads {
        start_workers(t.max(1))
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
        Command::Quantize(a) => quantize_cmd::quantize(a),
        Command::Bench(a) => bench_cmd::bench(a),
        Command::Batch(a) => batch_cmd::run(a),
    }
}

/// Stack of each worker thread (std's default, named so that the check below matches it).
const WORKER_STACK: usize = 2 << 20;
/// Address space a started thread takes besides its stack (its signal stack, guard pages,
/// thread-local data), with room to spare.
const WORKER_OVERHEAD: usize = 256 << 10;

/// Starts the global pool of `n` worker threads. No pool exists yet, so this fails only when
/// the threads cannot be started; rayon would otherwise panic at its first parallel loop.
///
/// The address space the threads' stacks need is reserved (and given back untouched) first:
/// when a memory limit stops a thread after its stack was mapped (its signal stack cannot
/// be), the standard library aborts the process, so a count far beyond the limit is refused
/// before any thread starts. A limit that leaves room for the stacks but hardly more (what
/// the threads then allocate, e.g. the allocator's per-thread arenas) can still end in that
/// abort; no check short of starting the threads can tell.
fn start_workers(n: usize) -> anyhow::Result<()> {
    let need = n
        .checked_mul(WORKER_STACK + WORKER_OVERHEAD)
        .ok_or_else(|| anyhow::anyhow!("{n} thread stacks do not fit in memory"))?;
    Vec::<u8>::new().try_reserve_exact(need).map_err(|_| {
        anyhow::anyhow!(
            "the memory limit leaves no room for {n} thread stacks ({} MiB)",
            need >> 20
        )
    })?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .stack_size(WORKER_STACK)
        .build_global()?;
    Ok(())
}
