//! Behaviour of the family: signs, gradient norms, zero set, sizes, classes, streams.

use super::*;
use sdftrack_core::rng::SplitMix64;
use std::collections::BTreeSet;

fn shapes(seed: u64, n: u32) -> Vec<Vehicle> {
    (0..n).map(|i| Vehicle::generate(seed, i)).collect()
}

#[test]
fn deterministic() {
    assert_eq!(Vehicle::training(17), Vehicle::training(17));
    assert_eq!(Vehicle::heldout(3), Vehicle::generate(HELDOUT_SEED, 3));
    let v = Vehicle::heldout(5);
    let mut a = SplitMix64::new(9);
    let mut b = SplitMix64::new(9);
    assert_eq!(v.sample_surface(200, &mut a), v.sample_surface(200, &mut b));
}

#[test]
fn sizes_in_range_and_all_classes() {
    for seed in [TRAIN_SEED, HELDOUT_SEED] {
        let mut classes = BTreeSet::new();
        for v in shapes(seed, 200) {
            let (l, w, h) = v.size();
            assert!((3.4..=6.5).contains(&l), "{} length {l}", v.class);
            assert!((1.5..=2.2).contains(&w), "{} width {w}", v.class);
            assert!((1.2..=2.6).contains(&h), "{} height {h}", v.class);
            assert!((v.model_scale() - 0.88 / l.max(w).max(h)).abs() < 1e-6);
            classes.insert(v.class);
        }
        assert_eq!(
            classes.len(),
            VehicleClass::ALL.len(),
            "classes {classes:?}"
        );
    }
}

#[test]
fn training_and_heldout_differ() {
    let train = shapes(TRAIN_SEED, 200);
    for v in shapes(HELDOUT_SEED, 200) {
        for t in &train {
            assert!(
                v.size() != t.size(),
                "held-out {} equals training {}",
                v.index,
                t.index
            );
        }
    }
}

#[test]
fn signs_inside_and_outside() {
    for v in shapes(TRAIN_SEED, 40)
        .iter()
        .chain(shapes(HELDOUT_SEED, 40).iter())
    {
        let (l, w, h) = v.size();
        // Deep inside the lower body: mid-length, centre line, halfway up the body.
        let z_mid = -0.5 * h + 0.5 * (v.chassis.ground_clearance + v.chassis.belt_height);
        let inside = [
            [0.0, 0.0, z_mid],
            [0.25 * l, 0.0, z_mid],
            [0.0, 0.3 * w, z_mid],
        ];
        for p in inside {
            let d = v.sdf(p);
            assert!(d < -0.05, "{} {}: sdf {d} at {p:?}", v.class, v.index);
        }
        // Tyre centres are solid.
        for &ax in &v.chassis.wheels.axles {
            let p = [
                ax,
                0.5 * w - 0.5 * v.chassis.wheels.width - 0.01,
                -0.5 * h + v.chassis.wheels.radius,
            ];
            assert!(v.sdf(p) < 0.0, "{} tyre at {p:?}", v.class);
        }
        // Far points are outside, at least as far as the box (the field is a lower bound
        // close to it: never more than a few cm below the box distance there).
        for p in [
            [3.0 * l, 0.0, 0.0],
            [0.0, 3.0 * w, 0.0],
            [0.0, 0.0, 3.0 * h],
            [-3.0 * l, 2.0, 1.0],
        ] {
            let d = v.sdf(p);
            let bx = (p[0].abs() - 0.5 * l)
                .max(0.0)
                .hypot((p[1].abs() - 0.5 * w).max(0.0));
            let bx = bx.hypot((p[2].abs() - 0.5 * h).max(0.0));
            assert!(
                d > 0.0 && d >= bx - 1e-4,
                "{}: sdf {d} at {p:?}, box {bx}",
                v.class
            );
        }
        // Under the body, between the axles, is free space (the ground clearance).
        let under = [0.0, 0.0, -0.5 * h + 0.5 * v.chassis.ground_clearance];
        assert!(v.sdf(under) > 0.0, "{} under the body", v.class);
    }
}

#[test]
fn gradient_norm_close_to_one() {
    let mut rng = SplitMix64::new(11);
    for v in shapes(HELDOUT_SEED, 12) {
        let (l, w, h) = v.size();
        let mut good = 0usize;
        let mut total = 0usize;
        while total < 2000 {
            let p = [
                rng.uniform(-0.5 * l - 1.0, 0.5 * l + 1.0),
                rng.uniform(-0.5 * w - 1.0, 0.5 * w + 1.0),
                rng.uniform(-0.5 * h - 1.0, 0.5 * h + 1.0),
            ];
            if v.sdf(p).abs() <= 0.05 {
                continue;
            }
            total += 1;
            let g = v.gradient(p);
            let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
            if (n - 1.0).abs() < 0.02 {
                good += 1;
            }
        }
        let frac = good as f32 / total as f32;
        assert!(
            frac >= 0.9,
            "{} {}: only {frac} with |grad| ~ 1",
            v.class,
            v.index
        );
    }
}

#[test]
fn surface_samples_on_zero_set_and_fill_the_box() {
    let mut rng = SplitMix64::new(5);
    for v in shapes(HELDOUT_SEED, 16)
        .iter()
        .chain(shapes(TRAIN_SEED, 8).iter())
    {
        let pts = v.sample_surface(4000, &mut rng);
        assert_eq!(pts.len(), 4000);
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for p in &pts {
            assert!(
                v.sdf(*p).abs() < 1e-3,
                "{}: sdf {} at {p:?}",
                v.class,
                v.sdf(*p)
            );
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        // The box is tight and centred: the samples reach every face (within a few cm).
        let half = v.chassis.half_extents();
        for k in 0..3 {
            assert!(
                hi[k] <= half[k] + 1e-3 && lo[k] >= -half[k] - 1e-3,
                "{} axis {k}",
                v.class
            );
            assert!(
                hi[k] > half[k] - 0.05,
                "{} axis {k}: max {} of {}",
                v.class,
                hi[k],
                half[k]
            );
            assert!(
                lo[k] < -half[k] + 0.05,
                "{} axis {k}: min {} of {}",
                v.class,
                lo[k],
                half[k]
            );
        }
        // Roughly uniform: the two halves along x hold similar numbers of points for the
        // symmetric y split, and the left/right split is even.
        let left = pts.iter().filter(|p| p[1] > 0.0).count() as f32 / pts.len() as f32;
        assert!(
            (left - 0.5).abs() < 0.05,
            "{}: left fraction {left}",
            v.class
        );
    }
}

#[test]
fn training_samples_follow_deepsdf() {
    let v = Vehicle::heldout(2);
    let mut rng = SplitMix64::new(3);
    let n = 4000;
    let s = v.training_samples(n, &mut rng);
    assert_eq!(s.len(), n);
    let scale = v.model_scale();
    for (p, d) in &s {
        assert!((v.sdf_model(*p) - d).abs() < 1e-6);
        // Model units: the metric SDF scaled.
        let m = v.sdf([p[0] / scale, p[1] / scale, p[2] / scale]) * scale;
        assert!((m - d).abs() < 1e-6);
    }
    // The narrow set lies much closer to the surface than the wide set.
    let mean_abs = |r: std::ops::Range<usize>| {
        let k = r.len() as f32;
        s[r].iter().map(|(_, d)| d.abs()).sum::<f32>() / k
    };
    let wide = mean_abs(0..1800);
    let narrow = mean_abs(1800..3600);
    assert!(narrow < 0.6 * wide, "narrow {narrow} wide {wide}");
    assert!(narrow > 0.003 && narrow < 0.02, "narrow {narrow}");
    // The uniform tail covers the cube and is mostly outside the shape.
    let uni = &s[3600..];
    assert!(uni
        .iter()
        .all(|(p, _)| p.iter().all(|c| (-0.5..0.5).contains(c))));
    let outside = uni.iter().filter(|(_, d)| *d > 0.0).count();
    assert!(outside > uni.len() / 3);
    // The shape fits [-0.44, 0.44] along its longest side.
    let surf = v.sample_surface(500, &mut rng);
    let max_x = surf
        .iter()
        .map(|p| (p[0] * scale).abs())
        .fold(0.0f32, f32::max);
    assert!(max_x <= 0.4401 && max_x > 0.40, "max |x| {max_x}");
}
