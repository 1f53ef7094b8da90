//! `sdftrack train`.
//!
//! The model (`-o`) goes through the output checks of [`Staged`] before any training: not an
//! input (`--resume`), not a link, device, FIFO or folder, its folder there; it is written to
//! a temporary file and renamed into place at the end. The checkpoint (`--checkpoint`) is
//! written as the run goes (a stopped run resumes from it), so it is only checked the same way
//! up front: it may be the `--resume` file (a run continuing its own checkpoint), never the
//! model's.

use super::args::TrainArgs;
use super::output::{check_input, check_outputs, Staged};
use anyhow::Context;
use sdftrack::train::{train_width, Progress, TrainOptions, TrainReport};
use sdftrack_core::model::ModelError;
use std::io::Write;

pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    let mut inputs = Vec::new();
    if let Some(r) = a.resume.as_deref() {
        check_input("--resume", r)?;
        inputs.push(("--resume", r));
    }
    if let Some(c) = a.checkpoint.as_deref() {
        check_outputs(&[], &[("-o", a.out.as_path()), ("--checkpoint", c)])?;
    }
    let staged = Staged::prepare(&inputs, &[("-o", a.out.as_path())])?;
    let mut o = TrainOptions {
        quick: a.quick,
        checkpoint: a.checkpoint,
        resume: a.resume,
        // Written here, through the staged file.
        out: None,
        ..TrainOptions::default()
    };
    if let Some(v) = a.shapes {
        o.shapes = v;
    }
    if let Some(v) = a.epochs {
        o.epochs = v;
    }
    if let Some(v) = a.seed {
        o.seed = v;
    }
    let eff = o.effective();
    eprintln!(
        "training a decoder {} wide on {} vehicle shapes x {} samples for {} epochs (seed {})",
        a.hidden, eff.shapes, eff.samples_per_shape, eff.epochs, eff.seed
    );
    // The width is a const generic of the decoder: one instance per width offered.
    let (blob, r) = match a.hidden {
        48 => train_blob::<48>(&o)?,
        64 => train_blob::<64>(&o)?,
        _ => train_blob::<128>(&o)?,
    };
    let blob = blob.map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
    let mut f = staged.file(0)?;
    f.write_all(&blob)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("{}: cannot write", a.out.display()))?;
    staged.commit()?;
    println!("{r}; wrote {}", a.out.display());
    Ok(())
}

/// Trains a decoder `H` wide: its blob, and the run's losses, epochs and speed for the last
/// line.
fn train_blob<const H: usize>(
    o: &TrainOptions,
) -> anyhow::Result<(Result<Vec<u8>, ModelError>, String)> {
    let r: TrainReport<H> = train_width(o, Progress::Bar)?;
    let line = format!(
        "loss {:.5} -> {:.5} over {} epochs ({:.0} samples/s, {:.1} s)",
        r.initial_loss,
        r.final_loss,
        r.epochs_run,
        r.samples_per_second,
        r.data_seconds + r.train_seconds,
    );
    Ok((sdftrack::model_io::encode_model(&r.model), line))
}
