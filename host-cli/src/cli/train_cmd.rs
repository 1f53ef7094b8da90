//! `sdftrack train`.

use super::args::TrainArgs;
use sdftrack::train::{train, Progress, TrainOptions};

pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    let mut o = TrainOptions {
        quick: a.quick,
        checkpoint: a.checkpoint,
        resume: a.resume,
        out: Some(a.out.clone()),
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
        "training on {} vehicle shapes x {} samples for {} epochs (seed {})",
        eff.shapes, eff.samples_per_shape, eff.epochs, eff.seed
    );
    let r = train(&o, Progress::Bar)?;
    println!(
        "loss {:.5} -> {:.5} over {} epochs ({:.0} samples/s, {:.1} s); wrote {}",
        r.initial_loss,
        r.final_loss,
        r.epochs_run,
        r.samples_per_second,
        r.data_seconds + r.train_seconds,
        a.out.display()
    );
    Ok(())
}
