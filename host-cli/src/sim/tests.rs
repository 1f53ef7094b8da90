//! Behaviour of the simulator: points on surfaces, density with distance, determinism,
//! suites, the difficulty split and the files.

use super::*;
use crate::family::{GeneratedVehicle, HELDOUT_SEED, TRAIN_SEED};
use sdftrack_core::rng::SplitMix64;

fn spec(distance: f32, ego: EgoMode, maneuver: Maneuver, frames: usize) -> TrackletSpec {
    TrackletSpec {
        index: 0,
        seed: 0xABCD_0000 + distance as u64,
        frames,
        target_shape: 7,
        target_source: TargetSource::Family,
        distance,
        ego,
        maneuver,
        clutter: 0.8,
        lidar: LidarConfig::default(),
    }
}

#[test]
fn noise_free_points_lie_on_scene_surfaces() {
    for (d, ego, m) in [
        (12.0, EgoMode::Static, Maneuver::Turn),
        (25.0, EgoMode::Follow, Maneuver::LaneChange),
    ] {
        let mut s = spec(d, ego, m, 30);
        s.lidar.range_noise = 0.0;
        s.lidar.dropout = 0.0;
        let sim = simulate_frames(&s, 30);
        let scene = Scene::build(&s);
        let mut total = 0usize;
        let mut close = 0usize;
        for (k, scan) in sim.tracklet.scans.iter().enumerate().step_by(10) {
            let t = k as f32 / s.lidar.rate_hz;
            assert!(!scan.points.is_empty());
            for p in &scan.points {
                total += 1;
                if scene.sdf(t, *p).abs() < 0.01 {
                    close += 1;
                }
            }
        }
        let frac = close as f32 / total as f32;
        assert!(frac >= 0.99, "only {frac} of {total} points on a surface");
        // With noise on (2 cm along the ray), the residuals grow but stay at the noise level.
        let noisy = simulate_frames(&spec(d, ego, m, 30), 1);
        let mean_res = |pts: &[[f32; 3]]| {
            pts.iter().map(|p| scene.sdf(0.0, *p).abs()).sum::<f32>() / pts.len() as f32
        };
        let clean = mean_res(&sim.tracklet.scans[0].points);
        let noisy = mean_res(&noisy.tracklet.scans[0].points);
        assert!(
            clean < 1e-3 && noisy > 3.0 * clean && noisy < 0.02,
            "{clean} {noisy}"
        );
    }
}

#[test]
fn target_points_dense_near_sparse_far() {
    let mean = |d: f32| {
        let mut s = spec(d, EgoMode::Follow, Maneuver::Cruise, 10);
        s.clutter = 0.0;
        simulate_frames(&s, 10).mean_points_first10()
    };
    let near = mean(10.0);
    let far = mean(40.0);
    assert!(near > 200.0, "10 m: {near} target points");
    assert!(far > 0.0, "40 m: no target points");
    assert!(far < 0.35 * near, "10 m: {near}, 40 m: {far}");
    // A 16-beam sensor sees far fewer points than the 64-beam default.
    let mut s = spec(10.0, EgoMode::Follow, Maneuver::Cruise, 10);
    s.clutter = 0.0;
    s.lidar.pattern = BeamPattern::Vlp16;
    let sparse = simulate_frames(&s, 10).mean_points_first10();
    assert!(sparse < 0.5 * near, "vlp16 {sparse} vs hdl64 {near}");
}

#[test]
fn deterministic_and_prefix_consistent() {
    let s = spec(18.0, EgoMode::Lead, Maneuver::StopAndGo, 12);
    let a = simulate(&s);
    let b = simulate(&s);
    assert_eq!(a, b);
    let p = simulate_frames(&s, 4);
    assert_eq!(p.tracklet.scans[..], a.scans[..4]);
    assert_eq!(p.tracklet.boxes[..], a.boxes[..4]);
    let mut other = s.clone();
    other.seed ^= 1;
    assert_ne!(
        simulate_frames(&other, 2).tracklet.scans,
        p.tracklet.scans[..2]
    );
}

#[test]
fn mini_suite_tracklets() {
    let specs = suite(SuiteKind::Mini, 42);
    assert_eq!(specs.len(), 3);
    assert_eq!(specs, suite(SuiteKind::Mini, 42));
    for s in &specs {
        let sim = simulate_full(s);
        let t = &sim.tracklet;
        assert_eq!(t.scans.len(), 20);
        assert_eq!(t.boxes.len(), 20);
        for (k, (scan, boxes)) in t.scans.iter().zip(&t.boxes).enumerate() {
            assert_eq!(scan.time_ns, k as u64 * 100_000_000);
            assert_eq!(scan.frame_id, "world");
            assert_eq!(boxes[0].track_id, TARGET_ID);
            assert!(boxes[1..].iter().all(|b| b.track_id != TARGET_ID));
        }
        assert!(
            sim.target_points.iter().take(5).all(|&n| n > 0),
            "{:?}",
            sim.target_points
        );
        let surf = t.true_surface.as_ref().unwrap();
        assert_eq!(surf.len(), TRUE_SURFACE_POINTS);
        let m = &t.metadata[SIM_METADATA];
        for key in [
            "seed",
            "class",
            "length",
            "width",
            "height",
            "shape_index",
            "sensor",
            "distance_mean",
        ] {
            assert!(m.contains_key(key), "metadata lacks {key}");
        }
        // The target box's size is the held-out shape's tight box; distances near nominal.
        let v = crate::family::Vehicle::heldout(s.target_shape);
        assert_eq!(
            (t.boxes[0][0].bbox.l, t.boxes[0][0].bbox.w),
            (v.chassis.length, v.chassis.width)
        );
        assert!((sim.distances[0] - s.distance).abs() < 0.25 * s.distance + 1.0);
    }
}

#[test]
fn clutter_is_never_the_target() {
    for s in suite(SuiteKind::Standard, 3).iter().take(8) {
        let scene = Scene::build(s);
        let objs = scene.objects_at(0.0);
        match &*objs[0].shape {
            Shape::Vehicle(v) => {
                assert_eq!((v.seed, v.index), (HELDOUT_SEED, s.target_shape));
            }
            other => panic!("target is {other:?}"),
        }
        for o in &objs[1..] {
            if let Shape::Vehicle(v) = &*o.shape {
                assert_eq!(v.seed, TRAIN_SEED);
            }
        }
        // Nothing blocks the target in the first frame.
        assert!(
            simulate_frames(s, 1).target_points[0] > 0,
            "tracklet {} starts hidden",
            s.index
        );
    }
}

#[test]
fn standard_suite_specs() {
    let specs = suite(SuiteKind::Standard, 7);
    assert!(specs.len() >= 60);
    assert_eq!(specs, suite(SuiteKind::Standard, 7));
    assert_ne!(specs, suite(SuiteKind::Standard, 8));
    let mut bins = [0usize; 9];
    for s in &specs {
        assert!(s.frames >= 100);
        assert!((5.0..=50.0).contains(&s.distance));
        bins[(((s.distance - 5.0) / 5.0) as usize).min(8)] += 1;
    }
    // Evenly spread: every 5 m bin holds its share (60 / 9 ~ 6.7).
    assert!(bins.iter().all(|&b| (5..=8).contains(&b)), "{bins:?}");
    let mut shapes: Vec<u32> = specs.iter().map(|s| s.target_shape).collect();
    shapes.sort_unstable();
    shapes.dedup();
    assert_eq!(shapes.len(), specs.len());
    for m in Maneuver::ALL {
        assert!(specs.iter().any(|s| s.maneuver == m), "{m:?} missing");
    }
}

#[test]
fn difficulty_thirds() {
    let pts = [50.0, 3.0, 900.0, 12.0, 400.0, 7.0, 120.0, 60.0, 2000.0];
    let d = split_by_points(&pts);
    use Difficulty::*;
    assert_eq!(
        d,
        vec![Medium, Hard, Easy, Hard, Easy, Hard, Medium, Medium, Easy]
    );
    let n = split_by_points(&[1.0; 60]);
    assert_eq!(n.iter().filter(|d| **d == Hard).count(), 20);
    assert_eq!(n.iter().filter(|d| **d == Easy).count(), 20);
}

#[test]
fn ground_ray_hits_the_height_field() {
    let mut rng = SplitMix64::new(1);
    let g = Ground::random(&mut rng, 0.02, 0.03);
    let o = [0.0, 0.0, 1.8];
    for i in 0..200 {
        let a = i as f32 * 0.1;
        let e = -(3.0 + (i % 20) as f32).to_radians();
        let d = [e.cos() * a.cos(), e.cos() * a.sin(), e.sin()];
        let t = g.intersect(o, d, 200.0).expect("downward ray hits");
        let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        assert!((p[2] - g.height(p[0], p[1])).abs() < 1e-3);
        // Nothing was stepped over: the ray is above the ground before the hit.
        for k in 1..20 {
            let s = t * k as f32 / 20.0;
            let q = [o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2]];
            assert!(q[2] > g.height(q[0], q[1]));
        }
    }
    assert!(g.intersect(o, [1.0, 0.0, 0.05], 100.0).is_none());
}

#[test]
fn run_simulate_writes_and_validates() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mini");
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let index = run_simulate(
        &out,
        SuiteKind::Mini,
        5,
        &SimOptions::default(),
        |_, total| {
            assert_eq!(total, 3);
            calls.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        },
    )
    .unwrap();
    assert_eq!(calls.into_inner(), 3);
    assert_eq!(index.tracklets.len(), 3);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("suite.json")).unwrap()).unwrap();
    assert_eq!(json["tracklets"].as_array().unwrap().len(), 3);
    let mut diffs: Vec<&str> = index
        .tracklets
        .iter()
        .map(|e| e.difficulty.as_str())
        .collect();
    diffs.sort_unstable();
    assert_eq!(diffs, ["easy", "hard", "medium"]);
    for e in &index.tracklets {
        let t = crate::log::read_tracklet_file(out.join(&e.file), &Default::default()).unwrap();
        assert_eq!(t.scans.len(), e.frames);
        assert_eq!(t.metadata[SIM_METADATA]["difficulty"], e.difficulty);
        assert_eq!(e.shape_source, "family");
        assert_eq!(t.metadata[SIM_METADATA]["shape_source"], e.shape_source);
        assert_eq!(
            t.true_surface.as_ref().map(Vec::len),
            Some(TRUE_SURFACE_POINTS)
        );
    }
    // Bad options: an error that names the setting, and nothing left behind.
    let bad_dir = dir.path().join("bad");
    let mut opt = SimOptions::default();
    opt.lidar.h_res_deg = 0.0;
    let err = run_simulate(&bad_dir, SuiteKind::Mini, 5, &opt, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("horizontal resolution"), "{err}");
    assert!(!bad_dir.exists());
}

#[test]
fn occluders_pass_between_sensor_and_target() {
    let mut occluded = 0;
    for seed in 0..6u64 {
        let mut s = spec(12.0, EgoMode::Static, Maneuver::Cruise, 40);
        s.seed = 0x0CC1_0000 + seed;
        s.clutter = 0.0;
        let scene = Scene::build(&s);
        if scene.occluder_count() == 0 {
            continue;
        }
        let sim = simulate_full(&s);
        let first = sim.mean_points_first10();
        let pts = &sim.target_points;
        // The first frames are clear; later the passing car hides most of the target.
        assert!(pts[..10].iter().all(|&p| p as f32 > 0.5 * first), "{pts:?}");
        if pts[10..].iter().any(|&p| (p as f32) < 0.3 * first) {
            occluded += 1;
        }
    }
    assert!(occluded >= 2, "only {occluded} of 6 tracklets occluded");
}

#[test]
fn outside_target_simulates_on_the_extruded_surface() {
    let mut s = spec(12.0, EgoMode::Follow, Maneuver::Turn, 12);
    s.target_source = TargetSource::Outside;
    s.target_shape = 3;
    s.lidar.range_noise = 0.0;
    s.lidar.dropout = 0.0;
    let v = crate::outside::ExtrudedVehicle::outside(3);
    let scene = Scene::build(&s);
    assert_eq!(scene.target, TargetVehicle::Outside(v.clone().into()));
    match &*scene.objects_at(0.0)[0].shape {
        Shape::Extruded(e) => assert_eq!(**e, v),
        other => panic!("target is {other:?}"),
    }
    let sim = simulate_full(&s);
    let t = &sim.tracklet;
    let (mut on, mut total) = (0usize, 0usize);
    for (scan, boxes) in t.scans.iter().zip(&t.boxes) {
        let b = boxes[0].bbox;
        assert_eq!((b.l, b.w, b.h), v.size());
        for p in scan.points.iter().filter(|p| b.contains(**p, 1.0)) {
            total += 1;
            // Ground returns inside the box sit under the body; the rest are on the car.
            let q = b.pose.to_object(*p);
            if v.sdf(q).abs() < 0.01 {
                on += 1;
            }
        }
    }
    let sum: usize = sim.target_points.iter().sum();
    assert!(sum > 1000, "only {sum} target points");
    assert!(
        on as f32 >= 0.9 * total as f32,
        "{on} of {total} on the car"
    );
    assert!(on >= sum * 9 / 10, "{on} on the car of {sum} target points");
    let surf = t.true_surface.as_ref().unwrap();
    assert_eq!(surf.len(), TRUE_SURFACE_POINTS);
    assert!(surf.iter().all(|p| v.sdf(*p).abs() < 1e-3));
    let m = &t.metadata[SIM_METADATA];
    assert_eq!(m["shape_source"], "outside");
    assert_eq!(m["class"], v.body_type());
    assert_eq!(m["shape_seed"], crate::outside::OUTSIDE_SEED.to_string());
    assert_eq!(m["length"], format!("{:.4}", v.chassis.length));
    // The family default is unchanged and says so.
    let fam = simulate_frames(&spec(12.0, EgoMode::Follow, Maneuver::Turn, 12), 1);
    let fm = &fam.tracklet.metadata[SIM_METADATA];
    assert_eq!(fm["shape_source"], "family");
    assert_eq!(fm["shape_seed"], HELDOUT_SEED.to_string());
    assert_eq!(
        TargetSource::from_name("outside"),
        Some(TargetSource::Outside)
    );
    assert_eq!(TargetSource::default(), TargetSource::Family);
    assert!(suite(SuiteKind::Standard, 1)
        .iter()
        .chain(&suite(SuiteKind::Mini, 1))
        .all(|s| s.target_source == TargetSource::Family));
}
