//! The shipped default model: its training run and its held-out evaluation.
//!
//! Both are `#[ignore]`d (minutes, not a unit test); `core/models/README.md` records the
//! invocation, the settings and the numbers of the committed model.

use sdftrack::core::model::SdfDecoder;
use sdftrack::core::rng::SplitMix64;
use sdftrack::family::{GeneratedVehicle, Vehicle};
use sdftrack::train::{fit_code, mean_abs_sdf, train, FitOptions, Progress, TrainOptions};
use std::path::PathBuf;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Trains with the default settings (the same as `sdftrack train --seed 1`) into
/// `target/train-default/default.sdfm` (checkpoints beside it); copy it over
/// `core/models/default.sdfm` to ship it. Nothing in the source tree is written.
#[test]
#[ignore]
fn train_shipped_model() {
    std::fs::create_dir_all(repo().join("target/train-default")).unwrap();
    let opts = TrainOptions {
        seed: 1,
        out: Some(repo().join("target/train-default/default.sdfm")),
        checkpoint: Some(repo().join("target/train-default/default.ckpt")),
        checkpoint_every: 2,
        ..TrainOptions::default()
    };
    let r = train(&opts, Progress::Bar).expect("training failed");
    println!(
        "settings: {} shapes x {} samples, {} epochs, batch {}, lr {} / {}, seed {}",
        opts.shapes,
        opts.samples_per_shape,
        opts.epochs,
        opts.batch,
        opts.lr,
        opts.lr_codes,
        opts.seed
    );
    println!(
        "eval loss {:.5} -> {:.5}; epoch losses first {:.5} last {:.5}",
        r.initial_loss,
        r.final_loss,
        r.epoch_losses[0],
        r.epoch_losses.last().unwrap()
    );
    println!(
        "data {:.1} s, training {:.1} s, {} steps, {:.0} samples/s",
        r.data_seconds, r.train_seconds, r.steps, r.samples_per_second
    );
    assert!(r.final_loss < 0.5 * r.initial_loss);
}

/// Mean |f| at held-out vehicles' surface points: the mean code vs a code fitted (Eq. 3) to
/// 2000 other surface points of the same vehicle. Reads `SDFTRACK_MODEL` or the shipped model.
#[test]
#[ignore]
fn heldout_fit_of_shipped_model() {
    let model = match std::env::var_os("SDFTRACK_MODEL") {
        Some(p) => sdftrack::model_io::load_model_file(&PathBuf::from(p)).unwrap(),
        None => sdftrack::model_io::load_default(),
    };
    let mut sum = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..5 {
        let v = Vehicle::heldout(i);
        let s = v.model_scale();
        let mut rng = SplitMix64::new(1000 + i as u64);
        let pts: Vec<[f32; 3]> = v
            .sample_surface(4000, &mut rng)
            .into_iter()
            .map(|p| [p[0] * s, p[1] * s, p[2] * s])
            .collect();
        let (fit_pts, held) = pts.split_at(2000);
        let t = std::time::Instant::now();
        let z = fit_code(&model, fit_pts, &FitOptions::default());
        let fit_s = t.elapsed().as_secs_f64();
        let before = mean_abs_sdf(&model, &model.mean_code, held);
        let after = mean_abs_sdf(&model, &z, held);
        sum.0 += before as f64;
        sum.1 += after as f64;
        // Off the surface too: the clamped L1 error at the vehicle's DeepSDF samples, so a fit
        // that only flattened the field near the points would show here.
        let samples = v.training_samples(4000, &mut rng);
        let l1 = |z: &[f32; 64]| {
            let cb = model.code_bias(z);
            let e: f32 = samples
                .iter()
                .map(|(p, d)| (model.sdf(&cb, *p).clamp(-0.1, 0.1) - d.clamp(-0.1, 0.1)).abs())
                .sum();
            e / samples.len() as f32
        };
        let (off_before, off_after) = (l1(&model.mean_code), l1(&z));
        sum.2 += off_before as f64;
        sum.3 += off_after as f64;
        println!(
            "heldout {i}: surface mean |f| mean code {before:.5}, fitted {after:.5}; \
             clamped L1 at SDF samples {off_before:.5} -> {off_after:.5} (fit {fit_s:.1} s)"
        );
        assert!(after < before, "fitting made shape {i} worse");
    }
    println!(
        "average: surface mean |f| mean code {:.5}, fitted {:.5}; SDF-sample L1 {:.5} -> {:.5}",
        sum.0 / 5.0,
        sum.1 / 5.0,
        sum.2 / 5.0,
        sum.3 / 5.0
    );
}
