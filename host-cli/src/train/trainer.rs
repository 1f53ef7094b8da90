//! The auto-decoder training loop (DeepSDF): decoder weights and per-shape codes together.
//!
//! Loss per step over a batch `B` of samples `(p, s)` of shapes `i(p)`:
//! `mean_B |clamp(f(p, z_i), +-0.1) - clamp(s, +-0.1)| + code_reg * mean_B ||z_i||^2`,
//! Adam on both, rates halved at 1/2, 3/4 and 7/8 of the epochs. Everything random is drawn
//! from the run seed (the epoch's shuffle from the seed and the epoch number), so a run
//! resumed from a checkpoint ends with the same bits as one that never stopped.

use super::adam::Adam;
use super::batch_mlp::{mean_code, BatchMlp, Tape, IN, L};
use super::checkpoint::{Checkpoint, CheckpointError, RunSettings};
use super::dataset::{permutation, shape_seed, Dataset};
use super::options::{Progress, ShapeSource, TrainError, TrainOptions, TrainReport};
use super::sampler::{Analytic, ShapeSampler};
use crate::core::model::{Mlp, DEFAULT_HIDDEN};
use crate::core::rng::SplitMix64;
use crate::family::Vehicle;
use std::io::IsTerminal;
use std::time::Instant;

/// SDF truncation of the loss (model units).
pub const CLAMP: f32 = 0.1;

/// Samples of the fixed evaluation subset (spread evenly over the data).
const EVAL_SAMPLES: usize = 32768;

/// Learning-rate factor at `epoch` of `epochs`: halved at 1/2, 3/4 and 7/8 of the run.
pub fn lr_factor(epoch: usize, epochs: usize) -> f32 {
    let marks = [epochs / 2, epochs * 3 / 4, epochs * 7 / 8];
    let passed = marks.iter().filter(|&&m| m > 0 && epoch >= m).count();
    0.5f32.powi(passed as i32)
}

/// Trains the default decoder ([`DEFAULT_HIDDEN`] wide) on the shapes of `opts.source`.
pub fn train(opts: &TrainOptions, progress: Progress) -> Result<TrainReport, TrainError> {
    train_width::<DEFAULT_HIDDEN>(opts, progress)
}

/// Trains a decoder `H` wide on the shapes of `opts.source`.
pub fn train_width<const H: usize>(
    opts: &TrainOptions,
    progress: Progress,
) -> Result<TrainReport<H>, TrainError> {
    let o = opts.effective();
    match o.source {
        ShapeSource::Family => {
            let shapes: Vec<Vehicle> = (0..o.shapes as u32).map(Vehicle::training).collect();
            let refs: Vec<&Vehicle> = shapes.iter().collect();
            train_on(&refs, &o, o.source.tag(), progress)
        }
        ShapeSource::Analytic => {
            let shapes: Vec<Analytic> = (0..o.shapes).map(Analytic::family).collect();
            let refs: Vec<&Analytic> = shapes.iter().collect();
            train_on(&refs, &o, o.source.tag(), progress)
        }
    }
}

/// Trains on the given shapes (`opts.shapes` is ignored: one code per sampler; `quick` is
/// not applied). `source_tag` identifies the shapes in checkpoints.
pub fn train_on<S: ShapeSampler + ?Sized, const H: usize>(
    samplers: &[&S],
    opts: &TrainOptions,
    source_tag: u8,
    progress: Progress,
) -> Result<TrainReport<H>, TrainError> {
    let n_shapes = samplers.len();
    if n_shapes == 0 || opts.samples_per_shape == 0 || opts.batch == 0 || opts.epochs == 0 {
        return Err(TrainError::BadOption(format!(
            "shapes ({n_shapes}), samples per shape ({}), batch ({}) and epochs ({}) must be > 0",
            opts.samples_per_shape, opts.batch, opts.epochs
        )));
    }
    if !(opts.lr > 0.0 && opts.lr_codes > 0.0 && opts.code_reg >= 0.0) {
        return Err(TrainError::BadOption(format!(
            "rates must be > 0 and the code regulariser >= 0 (lr {}, lr_codes {}, code_reg {})",
            opts.lr, opts.lr_codes, opts.code_reg
        )));
    }
    if opts.threads > 0 && std::env::var_os("MATMUL_NUM_THREADS").is_none() {
        std::env::set_var("MATMUL_NUM_THREADS", opts.threads.to_string());
    }
    let settings = RunSettings {
        shapes: n_shapes as u32,
        samples_per_shape: opts.samples_per_shape as u32,
        epochs: opts.epochs as u32,
        batch: opts.batch as u32,
        seed: opts.seed,
        lr_weights: opts.lr,
        lr_codes: opts.lr_codes,
        code_reg: opts.code_reg,
        source: source_tag,
    };
    let mut state = match &opts.resume {
        Some(path) => {
            let c = Checkpoint::load(path)?;
            if c.hidden as usize != H {
                return Err(CheckpointError::DimsMismatch {
                    found: (L as u16, c.hidden),
                    expected: (L as u16, H as u16),
                }
                .into());
            }
            c.check_resumable(&settings)?;
            Checkpoint { settings, ..c }
        }
        None => fresh_state::<H>(settings),
    };

    let t_data = Instant::now();
    let data = with_threads(opts.threads, || {
        Dataset::build(samplers, opts.samples_per_shape, opts.seed)
    });
    let data_seconds = t_data.elapsed().as_secs_f64();

    let eval_idx: Vec<u32> = {
        let stride = (data.len() / EVAL_SAMPLES).max(1);
        (0..data.len()).step_by(stride).map(|k| k as u32).collect()
    };
    let mut mlp = BatchMlp::<H> {
        params: std::mem::take(&mut state.params),
    };
    let mut tape = Tape::<H>::default();
    let initial_loss = eval_loss(&mlp, &state.codes, &data, &eval_idx, &mut tape);

    let steps_per_epoch = data.len().div_ceil(opts.batch);
    let first_epoch = state.epochs_done as usize;
    let end_epoch = opts.stop_after.map_or(opts.epochs, |s| s.min(opts.epochs));
    let end_epoch = end_epoch.max(first_epoch);
    let bar = make_bar(
        progress,
        ((end_epoch - first_epoch) * steps_per_epoch) as u64,
    );
    let mut grad = vec![0.0f32; BatchMlp::<H>::N_PARAMS];
    let mut code_grad = vec![0.0f32; state.codes.len()];
    let mut dz = Vec::new();
    let mut df = Vec::new();
    let mut samples_trained = 0u64;
    let t_train = Instant::now();
    for epoch in first_epoch..end_epoch {
        let f = lr_factor(epoch, opts.epochs);
        let mut rng = SplitMix64::new(shape_seed(opts.seed ^ 0xE90C_5EED, epoch));
        let perm = permutation(data.len(), &mut rng);
        let mut loss_sum = 0.0f64;
        for (k, idx) in perm.chunks(opts.batch).enumerate() {
            let n = idx.len();
            fill_inputs(&mut tape, &data, &state.codes, idx);
            mlp.forward(&mut tape);
            df.resize(n, 0.0);
            let mut l1 = 0.0f64;
            for ((d, &f), &i) in df.iter_mut().zip(tape.out.iter()).zip(idx.iter()) {
                let r = f.clamp(-CLAMP, CLAMP) - data.sdf[i as usize].clamp(-CLAMP, CLAMP);
                l1 += r.abs() as f64;
                let inside = f.abs() < CLAMP;
                *d = if !inside || r == 0.0 {
                    0.0
                } else {
                    r.signum() / n as f32
                };
            }
            loss_sum += l1;
            grad.iter_mut().for_each(|g| *g = 0.0);
            dz.resize(n * L, 0.0);
            mlp.backward(&mut tape, &df, &mut grad, Some(&mut dz));
            code_grad.iter_mut().for_each(|g| *g = 0.0);
            let reg = 2.0 * opts.code_reg / n as f32;
            for (&i, dzr) in idx.iter().zip(dz.chunks_exact(L)) {
                let s = data.shape[i as usize] as usize * L;
                let (cg, z) = (&mut code_grad[s..s + L], &state.codes[s..s + L]);
                for ((g, &d), &zv) in cg.iter_mut().zip(dzr.iter()).zip(z.iter()) {
                    *g += d + reg * zv;
                }
            }
            state.step += 1;
            state
                .adam_w
                .step(&mut mlp.params, &grad, opts.lr * f, state.step);
            state
                .adam_z
                .step(&mut state.codes, &code_grad, opts.lr_codes * f, state.step);
            samples_trained += n as u64;
            if k % 8 == 0 {
                bar.set_message(format!(
                    "epoch {}/{} loss {:.5}",
                    epoch + 1,
                    opts.epochs,
                    l1 / n as f64
                ));
            }
            bar.inc(1);
        }
        state.epochs_done = epoch as u32 + 1;
        let epoch_loss = (loss_sum / data.len() as f64) as f32;
        state.epoch_losses.push(epoch_loss);
        if progress == Progress::Bar && !std::io::stderr().is_terminal() {
            let secs = t_train.elapsed().as_secs_f64();
            eprintln!(
                "epoch {}/{}: loss {epoch_loss:.5}, {secs:.0} s, {:.0} samples/s",
                epoch + 1,
                end_epoch,
                samples_trained as f64 / secs.max(1e-9)
            );
        }
        let last = epoch + 1 == end_epoch;
        if let Some(path) = &opts.checkpoint {
            if last || (opts.checkpoint_every > 0 && (epoch + 1) % opts.checkpoint_every == 0) {
                state.params = mlp.params.clone();
                state.save(path)?;
                state.params.clear();
            }
        }
    }
    let train_seconds = t_train.elapsed().as_secs_f64();
    bar.finish_and_clear();

    let final_loss = eval_loss(&mlp, &state.codes, &data, &eval_idx, &mut tape);
    let codes: Vec<[f32; L]> = state
        .codes
        .chunks_exact(L)
        .map(|c| core::array::from_fn(|k| c[k]))
        .collect();
    let mut model = Box::new(Mlp::<L, H>::zeroed());
    mlp.write_into(&mut model);
    model.mean_code = mean_code(&codes);
    if let Some(path) = &opts.out {
        crate::model_io::save_model_file(path, &model)?;
    }
    Ok(TrainReport {
        model,
        codes,
        initial_loss,
        final_loss,
        epoch_losses: state.epoch_losses,
        epochs_run: end_epoch - first_epoch,
        steps: state.step,
        samples_trained,
        data_seconds,
        train_seconds,
        samples_per_second: samples_trained as f64 / train_seconds.max(1e-9),
    })
}

/// The starting state: core's seeded He initialisation and codes drawn from N(0, 0.01^2).
fn fresh_state<const H: usize>(settings: RunSettings) -> Checkpoint {
    let mut init = Box::new(Mlp::<L, H>::zeroed());
    init.fill_random(settings.seed);
    let mut rng = SplitMix64::new(shape_seed(settings.seed ^ 0xC0DE_5EED, 0));
    let n_codes = settings.shapes as usize * L;
    let codes: Vec<f32> = (0..n_codes).map(|_| 0.01 * rng.normal()).collect();
    Checkpoint {
        settings,
        hidden: H as u16,
        epochs_done: 0,
        step: 0,
        params: BatchMlp::from_mlp(&init).params,
        adam_w: Adam::new(BatchMlp::<H>::N_PARAMS),
        codes,
        adam_z: Adam::new(n_codes),
        epoch_losses: Vec::new(),
    }
}

/// Writes the rows `[p, z_shape]` of the samples `idx` into the tape's input.
fn fill_inputs<const H: usize>(tape: &mut Tape<H>, data: &Dataset, codes: &[f32], idx: &[u32]) {
    tape.resize(idx.len());
    for (row, &i) in tape.x0.chunks_exact_mut(IN).zip(idx.iter()) {
        let i = i as usize;
        let s = data.shape[i] as usize * L;
        row[..3].copy_from_slice(&data.points[i]);
        row[3..].copy_from_slice(&codes[s..s + L]);
    }
}

/// Mean clamped L1 error over the samples `idx`.
fn eval_loss<const H: usize>(
    mlp: &BatchMlp<H>,
    codes: &[f32],
    data: &Dataset,
    idx: &[u32],
    tape: &mut Tape<H>,
) -> f32 {
    let mut sum = 0.0f64;
    for chunk in idx.chunks(8192) {
        fill_inputs(tape, data, codes, chunk);
        mlp.forward(tape);
        for (&f, &i) in tape.out.iter().zip(chunk.iter()) {
            let s = data.sdf[i as usize];
            sum += (f.clamp(-CLAMP, CLAMP) - s.clamp(-CLAMP, CLAMP)).abs() as f64;
        }
    }
    (sum / idx.len().max(1) as f64) as f32
}

/// Runs `f` in a rayon pool of `threads` workers (0: rayon's default pool).
pub(crate) fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    if threads == 0 {
        return f();
    }
    match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(f),
        Err(_) => f(),
    }
}

fn make_bar(progress: Progress, steps: u64) -> indicatif::ProgressBar {
    match progress {
        Progress::Hidden => indicatif::ProgressBar::hidden(),
        Progress::Bar => {
            let bar = indicatif::ProgressBar::new(steps);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}, {per_sec}]",
            ) {
                bar.set_style(style);
            }
            bar
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> TrainOptions {
        TrainOptions {
            shapes: 4,
            samples_per_shape: 1024,
            epochs: 6,
            batch: 512,
            seed: 3,
            source: ShapeSource::Analytic,
            ..TrainOptions::default()
        }
    }

    #[test]
    fn lr_schedule_halves() {
        assert_eq!(lr_factor(0, 8), 1.0);
        assert_eq!(lr_factor(4, 8), 0.5);
        assert_eq!(lr_factor(6, 8), 0.25);
        assert_eq!(lr_factor(7, 8), 0.125);
    }

    #[test]
    fn quick_training_learns() {
        let opts = TrainOptions {
            quick: true,
            source: ShapeSource::Analytic,
            ..TrainOptions::default()
        };
        let r = train(&opts, Progress::Hidden).unwrap();
        assert!(
            r.final_loss < 0.3 * r.initial_loss,
            "loss {} -> {}",
            r.initial_loss,
            r.final_loss
        );
        let first = r.epoch_losses[0];
        let last = *r.epoch_losses.last().unwrap();
        assert!(last < 0.5 * first, "epoch loss {first} -> {last}");
        // The mean code is the mean of the codes.
        let m = mean_code(&r.codes);
        assert_eq!(r.model.mean_code, m);
        assert!(r.codes.len() == 6 && r.samples_trained == 20 * 6 * 2048);
    }

    #[test]
    fn a_narrower_decoder_trains_and_its_checkpoint_keeps_its_width() {
        let dir = tempfile::tempdir().unwrap();
        let ck = dir.path().join("narrow.ckpt");
        let opts = TrainOptions {
            checkpoint: Some(ck.clone()),
            ..tiny()
        };
        let r = train_width::<48>(&opts, Progress::Hidden).unwrap();
        assert!(
            r.final_loss < 0.5 * r.initial_loss,
            "loss {} -> {}",
            r.initial_loss,
            r.final_loss
        );
        let c = Checkpoint::load(&ck).unwrap();
        assert_eq!(c.hidden, 48);
        assert_eq!(c.params.len(), BatchMlp::<48>::N_PARAMS);
        assert_eq!(c.to_model::<48>().unwrap().b5, r.model.b5);
        assert!(c.to_model::<128>().is_none());
        // Resuming it at another width is refused with both widths named.
        let e = train_width::<128>(
            &TrainOptions {
                resume: Some(ck),
                ..tiny()
            },
            Progress::Hidden,
        )
        .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("hidden 48") && msg.contains("hidden 128"),
            "{msg}"
        );
    }

    #[test]
    fn resume_continues_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let ck = dir.path().join("run.ckpt");
        let straight = train(&tiny(), Progress::Hidden).unwrap();
        let half = TrainOptions {
            stop_after: Some(3),
            checkpoint: Some(ck.clone()),
            ..tiny()
        };
        let first = train(&half, Progress::Hidden).unwrap();
        assert_eq!(first.epoch_losses.len(), 3);
        let resumed = train(
            &TrainOptions {
                resume: Some(ck.clone()),
                ..tiny()
            },
            Progress::Hidden,
        )
        .unwrap();
        assert_eq!(resumed.epochs_run, 3);
        assert_eq!(resumed.epoch_losses.len(), 6);
        assert_eq!(resumed.epoch_losses, straight.epoch_losses);
        assert_eq!(resumed.codes, straight.codes);
        assert_eq!(
            BatchMlp::from_mlp(&resumed.model),
            BatchMlp::from_mlp(&straight.model)
        );
        // A mismatching resume is refused with the field named.
        let e = train(
            &TrainOptions {
                resume: Some(ck),
                seed: 4,
                ..tiny()
            },
            Progress::Hidden,
        )
        .unwrap_err();
        assert!(e.to_string().contains("seed"), "{e}");
    }
}
