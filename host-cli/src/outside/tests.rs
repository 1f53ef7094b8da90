//! Behaviour of the outside vehicles: signs, the tight box, gradient norms, the distance
//! bound, determinism, body types and sizes.

use super::*;
use crate::family::GeneratedVehicle;
use sdftrack_core::rng::SplitMix64;
use std::collections::BTreeSet;

fn shapes(n: u32) -> Vec<ExtrudedVehicle> {
    (0..n).map(ExtrudedVehicle::outside).collect()
}

fn norm(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

#[test]
fn deterministic() {
    assert_eq!(ExtrudedVehicle::outside(17), ExtrudedVehicle::outside(17));
    assert_eq!(
        ExtrudedVehicle::outside(3),
        ExtrudedVehicle::generate(OUTSIDE_SEED, 3)
    );
    assert_ne!(ExtrudedVehicle::outside(3), ExtrudedVehicle::outside(4));
    assert_ne!(
        ExtrudedVehicle::generate(OUTSIDE_SEED ^ 1, 3),
        ExtrudedVehicle::outside(3)
    );
    let v = ExtrudedVehicle::outside(5);
    let mut a = SplitMix64::new(9);
    let mut b = SplitMix64::new(9);
    assert_eq!(v.sample_surface(200, &mut a), v.sample_surface(200, &mut b));
}

#[test]
fn sizes_in_range_and_all_body_types() {
    let mut seen = BTreeSet::new();
    for v in shapes(300) {
        let (l, w, h) = v.size();
        let t = v.body_type();
        assert!((3.6..=5.6).contains(&l), "{t} length {l}");
        assert!((1.6..=2.1).contains(&w), "{t} width {w}");
        assert!((1.3..=2.1).contains(&h), "{t} height {h}");
        assert!((v.model_scale() - 0.88 / l.max(w).max(h)).abs() < 1e-6);
        assert!(
            v.chassis.wheels.axles[0] > v.chassis.wheels.axles[1]
                && v.chassis.ground_clearance < v.chassis.belt_height
        );
        seen.insert(v.body.name);
    }
    assert_eq!(seen.len(), BodyType::ALL.len(), "body types {seen:?}");
    let names: BTreeSet<&str> = BodyType::ALL.iter().map(|b| b.name).collect();
    assert_eq!(names.len(), BodyType::ALL.len());
}

#[test]
fn signs_inside_and_outside() {
    for v in shapes(60) {
        let (l, w, h) = v.size();
        let t = v.body_type();
        let floor = -0.5 * h;
        // Deep in the lower body: mid-length, halfway between the floor and the belt.
        let z_mid = floor + 0.5 * (v.chassis.ground_clearance + v.chassis.belt_height);
        for p in [
            [0.0, 0.0, z_mid],
            [0.0, 0.3 * w, z_mid],
            [0.2 * l, 0.0, z_mid],
        ] {
            assert!(
                v.sdf(p) < -0.05,
                "{t} {}: sdf {} at {p:?}",
                v.index,
                v.sdf(p)
            );
        }
        // Tyres are solid: the tread just above the ground, between the faces (the outer face
        // is 0 to 4 cm in from the side).
        for &ax in &v.chassis.wheels.axles {
            let p = [
                ax,
                0.5 * w - 0.04 - 0.3 * v.chassis.wheels.width,
                floor + 0.05,
            ];
            assert!(v.sdf(p) < 0.0, "{t} tyre at {p:?}");
        }
        // Free space under the body between the axles, and far away.
        assert!(
            v.sdf([0.0, 0.0, floor + 0.5 * v.chassis.ground_clearance]) > 0.0,
            "{t}"
        );
        for p in [
            [3.0 * l, 0.0, 0.0],
            [0.0, 3.0 * w, 0.0],
            [0.0, 0.0, 3.0 * h],
            [-2.0 * l, 2.0 * w, 1.5 * h],
        ] {
            let bx = norm([
                (p[0].abs() - 0.5 * l).max(0.0),
                (p[1].abs() - 0.5 * w).max(0.0),
                (p[2].abs() - 0.5 * h).max(0.0),
            ]);
            let d = v.sdf(p);
            assert!(d > 0.5 * bx, "{t}: sdf {d} at {p:?}, box {bx}");
        }
        // Tumblehome: beside the roof, just inside the body's width, is outside; at the
        // same y lower down, in the body, is inside.
        let roof = [0.0, 0.5 * w - 0.03, 0.5 * h - 0.04];
        let x_roof = match v.body.name {
            "pickup" => 0.5 * l - 0.46 * l,
            "van" | "minivan" => 0.0,
            _ => 0.5 * l - 0.55 * l,
        };
        assert!(
            v.sdf([x_roof, roof[1], roof[2]]) > 0.0,
            "{t}: no tumblehome"
        );
        assert!(v.sdf([x_roof, roof[1], z_mid]) < 0.0, "{t}: no body side");
        // A pickup's bed is open between the rails; a van's rear is full height.
        match v.body.name {
            "pickup" => {
                let p = [-0.3 * l, 0.0, 0.5 * h - 0.45];
                assert!(v.sdf(p) > 0.0, "pickup bed closed at {p:?}");
            }
            "van" => {
                let p = [-0.5 * l + 0.25, 0.0, 0.5 * h - 0.25];
                assert!(v.sdf(p) < 0.0, "van rear not full height");
            }
            _ => {}
        }
    }
}

#[test]
fn surface_samples_on_zero_set_in_the_tight_box() {
    let mut rng = SplitMix64::new(5);
    for v in shapes(24) {
        let t = v.body_type();
        let pts = v.sample_surface(4000, &mut rng);
        assert_eq!(pts.len(), 4000, "{t}");
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for p in &pts {
            assert!(v.sdf(*p).abs() < 1e-3, "{t}: sdf {} at {p:?}", v.sdf(*p));
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let half = v.chassis.half_extents();
        for k in 0..3 {
            assert!(
                hi[k] <= half[k] + 1e-3 && lo[k] >= -half[k] - 1e-3,
                "{t} {}: axis {k} samples {} .. {} outside +-{}",
                v.index,
                lo[k],
                hi[k],
                half[k]
            );
            assert!(
                hi[k] > half[k] - 0.03 && lo[k] < -half[k] + 0.03,
                "{t} {}: axis {k} samples {} .. {} do not reach +-{}",
                v.index,
                lo[k],
                hi[k],
                half[k]
            );
        }
        let left = pts.iter().filter(|p| p[1] > 0.0).count() as f32 / pts.len() as f32;
        assert!((left - 0.5).abs() < 0.05, "{t}: left fraction {left}");
    }
}

#[test]
fn gradient_norm_close_to_one() {
    let mut rng = SplitMix64::new(11);
    for v in shapes(16) {
        let (l, w, h) = v.size();
        let (mut good, mut total) = (0usize, 0usize);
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
            if (norm(v.gradient(p)) - 1.0).abs() < 0.02 {
                good += 1;
            }
        }
        let frac = good as f32 / total as f32;
        assert!(
            frac >= 0.9,
            "{} {}: |grad| ~ 1 at {frac}",
            v.body_type(),
            v.index
        );
    }
}

#[test]
fn never_overestimates_the_distance() {
    let mut rng = SplitMix64::new(21);
    for v in shapes(12) {
        let (l, w, h) = v.size();
        let t = v.body_type();
        // 1-Lipschitz on pairs at every scale, from a millimetre to a metre.
        for _ in 0..4000 {
            let p = [
                rng.uniform(-0.5 * l - 0.5, 0.5 * l + 0.5),
                rng.uniform(-0.5 * w - 0.5, 0.5 * w + 0.5),
                rng.uniform(-0.5 * h - 0.5, 0.5 * h + 0.5),
            ];
            let r = 10f32.powf(rng.uniform(-3.0, 0.0));
            let dir = [rng.normal(), rng.normal(), rng.normal()];
            let n = norm(dir).max(1e-6);
            let q = [0, 1, 2].map(|k| p[k] + r * dir[k] / n);
            let (a, b) = (v.sdf(p), v.sdf(q));
            assert!(
                (a - b).abs() <= dist(p, q) * 1.0001 + 2e-6,
                "{t}: |{a} - {b}| > |p - q| = {} at {p:?}",
                dist(p, q)
            );
        }
        // Against the surface itself: |sdf| never exceeds the distance to the nearest of many
        // surface samples (which is at least the true distance), and it stays close to it.
        let surface = v.sample_surface(20_000, &mut rng);
        let mut ratios = Vec::new();
        while ratios.len() < 300 {
            let p = [
                rng.uniform(-0.5 * l - 0.5, 0.5 * l + 0.5),
                rng.uniform(-0.5 * w - 0.5, 0.5 * w + 0.5),
                rng.uniform(-0.5 * h - 0.5, 0.5 * h + 0.5),
            ];
            let d = v.sdf(p);
            if d.abs() < 0.1 {
                continue;
            }
            let nearest = surface
                .iter()
                .map(|s| dist(p, *s))
                .fold(f32::INFINITY, f32::min);
            assert!(
                d.abs() <= nearest + 1e-4,
                "{t}: sdf {d} beyond the nearest surface point {nearest} at {p:?}"
            );
            ratios.push(d.abs() / nearest);
        }
        ratios.sort_by(f32::total_cmp);
        let median = ratios[ratios.len() / 2];
        assert!(median > 0.9, "{t}: median sdf / distance {median}");
    }
}
