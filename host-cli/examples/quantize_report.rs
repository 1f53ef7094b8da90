//! The numbers behind the quantisation choices: model sizes, the int8 model's errors against
//! the f32 one for several options (activation bits, clipping percentile, headroom, GPTQ), and
//! the kernels' speed. A report, not a test: it asserts nothing and its timings depend on the
//! machine. `cargo run --release -p sdftrack --example quantize_report [random|trained|both]`
//! (default both): `random` on the shipped model (or a random one) with random codes,
//! `trained` on the shipped model with codes fitted to vehicles.

use sdftrack::family::GeneratedVehicle;
use sdftrack::quantize::*;
use sdftrack_core::model::quant::{ActBits, DzPath, Portable, QMlp, QScratch};
use sdftrack_core::model::{DefaultMlp, DefaultQMlp, Mlp, Scratch, SdfDecoder, SdfGrad};
use sdftrack_core::rng::SplitMix64;
use std::time::Instant;

fn main() {
    let which = std::env::args().nth(1).unwrap_or_else(|| "both".into());
    match which.as_str() {
        "random" => report(),
        "trained" => report_trained(),
        "both" => {
            report();
            report_trained();
        }
        other => {
            eprintln!("unknown report {other:?} (random, trained or both)");
            std::process::exit(2);
        }
    }
}

/// Error statistics of a quantised model against the f32 one.
#[derive(Default, Debug)]
struct Stats {
    n: usize,
    f_max: f32,
    f_sum: f64,
    dp_max: f32,
    dp_sum: f64,
    dp_ref: f64,
    dz_sum: [f64; 2],
    dz_ref: f64,
}

fn measure<const L: usize, const H: usize>(
    m: &Mlp<L, H>,
    q: &QMlp<L, H>,
    codes: &[[f32; L]],
    pts: &[[f32; 3]],
) -> Stats {
    let mut s = Stats::default();
    let mut fs = Box::new(Scratch::<H>::new());
    let mut qs = Box::new(QScratch::<H>::new());
    let blank = SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    };
    for z in codes {
        let (cb, qcb) = (m.code_bias(z), q.code_bias(z));
        let mut r = vec![blank; pts.len()];
        let mut rz = vec![[0.0f32; L]; pts.len()];
        m.eval_grad(&cb, pts, &mut r, Some(&mut rz), &mut fs);
        for (k, path) in [DzPath::Integer, DzPath::Dequantised]
            .into_iter()
            .enumerate()
        {
            let mut o = vec![blank; pts.len()];
            let mut oz = vec![[0.0f32; L]; pts.len()];
            q.backward_with(&Portable, path, &mut qs, &qcb, pts, &mut o, Some(&mut oz));
            for i in 0..pts.len() {
                let dzd: f64 = (0..L).map(|j| f64::from((oz[i][j] - rz[i][j]).abs())).sum();
                s.dz_sum[k] += dzd / L as f64;
                if k > 0 {
                    continue;
                }
                let e = (o[i].sdf - r[i].sdf).abs();
                s.f_max = s.f_max.max(e);
                s.f_sum += f64::from(e);
                let d = (0..3)
                    .map(|j| (o[i].dp[j] - r[i].dp[j]).powi(2))
                    .sum::<f32>()
                    .sqrt();
                s.dp_max = s.dp_max.max(d);
                s.dp_sum += f64::from(d);
                s.dp_ref += f64::from((0..3).map(|j| r[i].dp[j].powi(2)).sum::<f32>().sqrt());
                s.dz_ref += (0..L).map(|j| f64::from(rz[i][j].abs())).sum::<f64>() / L as f64;
                s.n += 1;
            }
        }
    }
    s
}

fn print_stats(label: &str, s: &Stats) {
    let n = s.n as f64;
    println!(
        "  {label:<28} |df| max {:.5} mean {:.5} | |d dp| max {:.4} mean {:.4} (mean |dp| {:.3}) | |d dz| mean int {:.2e} f32 {:.2e} (mean |dz| {:.2e})",
        s.f_max,
        s.f_sum / n,
        s.dp_max,
        s.dp_sum / n,
        s.dp_ref / n,
        s.dz_sum[0] / n,
        s.dz_sum[1] / n,
        s.dz_ref / n
    );
}

/// Points with `|f| < band` under the f32 model and the mean code: near the surface.
fn near_surface(m: &DefaultMlp, n: usize, band: f32, seed: u64) -> Vec<[f32; 3]> {
    let cb = m.code_bias(&m.mean_code);
    let mut out = Vec::new();
    let mut s = seed;
    while out.len() < n && s < seed + 200 {
        for p in cube_points(4096, 0.5, s) {
            if m.sdf(&cb, p).abs() < band && out.len() < n {
                out.push(p);
            }
        }
        s += 1;
    }
    out
}

/// Seconds of the fastest of 200 runs: short runs on a shared machine, where most long
/// runs are preempted and the shortest short one is not.
fn best_of(mut f: impl FnMut()) -> f64 {
    (0..200)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Prints model sizes, errors against the f32 model for several quantisation choices, and
/// kernel speed. Not a timed assertion: run it in release mode and read the numbers.
fn report() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../core/models/default.sdfm");
    let mut m = Box::new(DefaultMlp::zeroed());
    let (trained, sigma) = match std::fs::read(path) {
        Ok(bytes) => {
            m.load_blob(&bytes)
                .expect("core/models/default.sdfm is not a valid model");
            (true, 0.1)
        }
        Err(_) => {
            m.fill_random(0x5D_F7_2A_C0);
            (false, 0.3)
        }
    };
    println!(
        "model: {} (codes: mean + N(0, {sigma}^2) per entry)",
        if trained {
            "trained core/models/default.sdfm"
        } else {
            "random He init (golden seed); no trained model yet"
        }
    );
    println!(
        "blob bytes: f32 {} int8 {} (ratio {:.2})",
        DefaultMlp::BLOB_LEN,
        DefaultQMlp::BLOB_LEN,
        DefaultMlp::BLOB_LEN as f64 / DefaultQMlp::BLOB_LEN as f64
    );

    let calib_pts = {
        let mut p = cube_points(2048, 0.5, 100);
        p.extend(near_surface(&m, 1024, 0.05, 200));
        p
    };
    let calib_codes = calibration_codes(&*m, 7, sigma, 300);
    let held_codes = calibration_codes(&*m, 4, sigma, 400);
    let held_cube = cube_points(2000, 0.5, 500);
    let held_surf = near_surface(&m, 1000, 0.02, 600);
    println!(
        "held-out: {} cube points, {} near-surface points (|f| < 0.02), {} codes",
        held_cube.len(),
        held_surf.len(),
        held_codes.len()
    );
    let configs = [
        ("int16 act, max, headroom 1", ActBits::Int16, 1.0, 1.0),
        ("int16 act, max, headroom 4", ActBits::Int16, 1.0, 4.0),
        ("int8 act, max, headroom 1", ActBits::Int8, 1.0, 1.0),
        ("int8 act, p99.9, headroom 1", ActBits::Int8, 0.999, 1.0),
        ("int8 act, max, headroom 2", ActBits::Int8, 1.0, 2.0),
    ];
    let mut default_q = None;
    for (label, bits, percentile, headroom) in configs {
        let o = QuantizeOptions {
            rounding: WeightRounding::Nearest,
            bits,
            headroom,
            percentile,
        };
        let q = quantize(&*m, &calib_pts, &calib_codes, &o).unwrap();
        println!("{label}:");
        print_stats(
            "cube [-0.5, 0.5]^3",
            &measure(&*m, &q, &held_codes, &held_cube),
        );
        if !held_surf.is_empty() {
            print_stats("near surface", &measure(&*m, &q, &held_codes, &held_surf));
        }
        if o == QuantizeOptions::default() {
            default_q = Some(q);
        }
    }

    // Speed: one code, a batch of points, best of 7.
    let q = default_q.expect("the default options are among the configs");
    let pts = cube_points(256, 0.5, 700);
    let z = m.mean_code;
    let (cb, qcb) = (m.code_bias(&z), q.code_bias(&z));
    let mut out = vec![0.0f32; pts.len()];
    let blank = SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    };
    let mut g = vec![blank; pts.len()];
    let mut dz = vec![[0.0f32; 64]; pts.len()];
    let mut fs = Box::new(Scratch::new());
    let mut qs = Box::new(QScratch::new());
    let tf = best_of(|| m.eval(&cb, &pts, &mut out));
    let tq = best_of(|| q.eval(&qcb, &pts, &mut out));
    let tfb = best_of(|| m.eval_grad(&cb, &pts, &mut g, None, &mut fs));
    let tqb = best_of(|| q.eval_grad(&qcb, &pts, &mut g, None, &mut qs));
    let tfz = best_of(|| m.eval_grad(&cb, &pts, &mut g, Some(&mut dz), &mut fs));
    let tqz = best_of(|| {
        q.backward_with(
            &Portable,
            DzPath::Integer,
            &mut qs,
            &qcb,
            &pts,
            &mut g,
            Some(&mut dz),
        )
    });
    let tqzf = best_of(|| {
        q.backward_with(
            &Portable,
            DzPath::Dequantised,
            &mut qs,
            &qcb,
            &pts,
            &mut g,
            Some(&mut dz),
        )
    });
    let us = |t: f64| t * 1e6 / pts.len() as f64;
    println!(
        "speed ({}-point batches, best of 200, us/point, f32 / int, ratio f32/int; >1 means int is faster):",
        pts.len()
    );
    println!(
        "  forward            {:.3} / {:.3}  {:.2}",
        us(tf),
        us(tq),
        tf / tq
    );
    println!(
        "  forward+dp         {:.3} / {:.3}  {:.2}",
        us(tfb),
        us(tqb),
        tfb / tqb
    );
    println!(
        "  forward+dp+dz      {:.3} / {:.3}  {:.2} (int dz)  {:.3} {:.2} (f32 dz)",
        us(tfz),
        us(tqz),
        tfz / tqz,
        us(tqzf),
        tfz / tqzf
    );
}

/// Model-frame surface points of a vehicle.
fn vehicle_surface(v: &sdftrack::family::Vehicle, n: usize, seed: u64) -> Vec<[f32; 3]> {
    let s = v.model_scale();
    let mut rng = SplitMix64::new(seed);
    v.sample_surface(n, &mut rng)
        .into_iter()
        .map(|p| [p[0] * s, p[1] * s, p[2] * s])
        .collect()
}

/// The quantisation errors on the shipped trained model with realistic codes and points:
/// calibrated on 4 training vehicles (codes fitted by Eq. 3 to their surface points; their
/// DeepSDF samples as calibration points, plus the mean code), measured on 5 held-out
/// vehicles with codes fitted the same way, at held-back surface points and at DeepSDF
/// samples (near-surface and uniform).
fn report_trained() {
    use sdftrack::family::Vehicle;
    use sdftrack::train::{fit_code, FitOptions};
    let m = sdftrack::model_io::load_default();
    let fit = FitOptions::default();
    let mut calib_pts = Vec::new();
    let mut calib_codes = vec![m.mean_code];
    for i in 0..4 {
        let v = Vehicle::training(i);
        let surf = vehicle_surface(&v, 1000, 10 + u64::from(i));
        calib_codes.push(fit_code(&m, &surf, &fit));
        let mut rng = SplitMix64::new(20 + u64::from(i));
        calib_pts.extend(
            v.training_samples(1000, &mut rng)
                .into_iter()
                .map(|(p, _)| p),
        );
    }
    let mut held_codes = Vec::new();
    let mut held_surf = Vec::new();
    let mut held_samples = Vec::new();
    for i in 0..5 {
        let v = Vehicle::heldout(i);
        let pts = vehicle_surface(&v, 2000, 1000 + u64::from(i));
        let (fit_pts, held) = pts.split_at(1000);
        held_codes.push(fit_code(&m, fit_pts, &fit));
        held_surf.push(held.to_vec());
        let mut rng = SplitMix64::new(2000 + u64::from(i));
        held_samples.push(
            v.training_samples(2000, &mut rng)
                .into_iter()
                .map(|(p, _)| p)
                .collect::<Vec<_>>(),
        );
    }
    println!(
        "trained model: calibration {} points x {} codes; held out: 5 vehicles, {} surface points and {} DeepSDF samples each, own fitted code",
        calib_pts.len(),
        calib_codes.len(),
        held_surf[0].len(),
        held_samples[0].len()
    );
    let near = WeightRounding::Nearest;
    let gptq = WeightRounding::Gptq;
    let configs = [
        (
            "int16 act, max, headroom 1",
            ActBits::Int16,
            1.0,
            1.0,
            near,
            false,
        ),
        (
            "int16 act, max, headroom 4",
            ActBits::Int16,
            1.0,
            4.0,
            near,
            false,
        ),
        (
            "int8 act, max, headroom 1",
            ActBits::Int8,
            1.0,
            1.0,
            near,
            false,
        ),
        (
            "int8 act, p99.9, headroom 1",
            ActBits::Int8,
            0.999,
            1.0,
            near,
            false,
        ),
        (
            "int16 act, max, headroom 4, GPTQ",
            ActBits::Int16,
            1.0,
            4.0,
            gptq,
            false,
        ),
        (
            "standard recipe, nearest",
            ActBits::Int16,
            1.0,
            4.0,
            near,
            true,
        ),
        (
            "standard recipe (GPTQ)",
            ActBits::Int16,
            1.0,
            4.0,
            gptq,
            true,
        ),
    ];
    for (label, bits, percentile, headroom, rounding, standard) in configs {
        let o = QuantizeOptions {
            rounding,
            bits,
            headroom,
            percentile,
        };
        let q = if standard {
            quantize_standard_with(&*m, &o).unwrap()
        } else {
            quantize(&*m, &calib_pts, &calib_codes, &o).unwrap()
        };
        println!("{label}:");
        let mut surf = Stats::default();
        let mut samp = Stats::default();
        for i in 0..5 {
            let z = std::slice::from_ref(&held_codes[i]);
            let a = measure(&*m, &q, z, &held_surf[i]);
            let b = measure(&*m, &q, z, &held_samples[i]);
            for (acc, s) in [(&mut surf, a), (&mut samp, b)] {
                acc.n += s.n;
                acc.f_max = acc.f_max.max(s.f_max);
                acc.f_sum += s.f_sum;
                acc.dp_max = acc.dp_max.max(s.dp_max);
                acc.dp_sum += s.dp_sum;
                acc.dp_ref += s.dp_ref;
                acc.dz_sum[0] += s.dz_sum[0];
                acc.dz_sum[1] += s.dz_sum[1];
                acc.dz_ref += s.dz_ref;
            }
        }
        print_stats("held-out surface points", &surf);
        print_stats("held-out DeepSDF samples", &samp);
    }
}
