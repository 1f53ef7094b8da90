//! Tests of the real-world test bench: background loading, the ground map, beam estimation,
//! compositing, and real-background tracklets (on a constructed "real-like" scan, and on the
//! fetched KITTI / Ouster scans when `cargo xtask fetch-scans` has been run).

use super::*;
use crate::family::Vehicle;
use crate::log::{write_tracklet_file, Scan, Tracklet};
use sdftrack_core::geometry::Pose;
use sdftrack_core::rng::SplitMix64;
use std::path::{Path as FsPath, PathBuf};
use std::sync::Arc;

/// A fresh scratch directory under the target dir (removed first).
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../target/test-scratch/bench")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn load_err(path: &FsPath) -> String {
    let e = load_background(path).expect_err("the file should not load");
    let s = e.to_string();
    assert!(
        s.starts_with(&path.display().to_string()),
        "error names the file: {s}"
    );
    s
}

// ---- loading -------------------------------------------------------------------------

#[test]
fn kitti_bin_loads_and_filters() {
    let dir = scratch("kitti");
    let pts = [
        [10.0, 0.0, -1.7],
        [0.3, 0.2, 0.1], // on the ego vehicle
        [f32::NAN, 1.0, 1.0],
        [-20.0, 5.0, 0.5],
    ];
    let p = dir.join("scan.bin");
    write_kitti_bin(&p, &pts).unwrap();
    let bg = load_background(&p).unwrap();
    assert_eq!(bg.points, vec![[10.0, 0.0, -1.7], [-20.0, 5.0, 0.5]]);
    assert_eq!(bg.name, "scan.bin");
    assert_eq!(bg.origin, [0.0; 3]);

    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(dir.join("trunc.bin"), &bytes[..bytes.len() - 3]).unwrap();
    assert!(load_err(&dir.join("trunc.bin")).contains("not a multiple of 16"));
    std::fs::write(dir.join("empty.bin"), b"").unwrap();
    assert!(load_err(&dir.join("empty.bin")).contains("empty"));
    // Garbage that happens to be 16-byte aligned.
    std::fs::write(dir.join("junk.bin"), vec![0xFFu8; 64]).unwrap();
    assert!(load_err(&dir.join("junk.bin")).contains("not a KITTI scan"));
    // Only ego returns.
    write_kitti_bin(&dir.join("ego.bin"), &[[0.1, 0.1, 0.1]]).unwrap();
    assert!(load_err(&dir.join("ego.bin")).contains("none of the scan's 1 points"));
    assert!(load_err(&dir.join("missing.bin")).contains("cannot read"));
    assert!(load_err(&dir.join("scan.xyz")).contains("unknown scan format"));
}

fn pcd_header(fields: &str, size: &str, ty: &str, count: &str, n: usize, data: &str) -> String {
    format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {ty}\nCOUNT {count}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    )
}

#[test]
fn pcd_ascii_and_binary_load() {
    let dir = scratch("pcd");
    // ascii, x y z after a 3-count field.
    let mut s = pcd_header("rgb x y z", "4 4 4 4", "F F F F", "3 1 1 1", 3, "ascii");
    s += "0 0 0 5 1 -1.5\n1 1 1 nan 2 3\n0 0 0 -7.25 0.5 2\n";
    std::fs::write(dir.join("a.pcd"), &s).unwrap();
    let bg = load_background(&dir.join("a.pcd")).unwrap();
    assert_eq!(bg.points, vec![[5.0, 1.0, -1.5], [-7.25, 0.5, 2.0]]);

    // binary: an u8 field, z as f64, y, x, and a 2-count u16 field.
    let mut b = pcd_header(
        "ring z y x pad",
        "1 8 4 4 2",
        "U F F F U",
        "1 1 1 1 2",
        2,
        "binary",
    )
    .into_bytes();
    for (x, y, z) in [(3.0f32, 4.0f32, -1.0f64), (-10.0, 0.5, 0.25)] {
        b.push(7);
        b.extend_from_slice(&z.to_le_bytes());
        b.extend_from_slice(&y.to_le_bytes());
        b.extend_from_slice(&x.to_le_bytes());
        b.extend_from_slice(&[0u8; 4]);
    }
    std::fs::write(dir.join("b.pcd"), &b).unwrap();
    let bg = load_background(&dir.join("b.pcd")).unwrap();
    assert_eq!(bg.points, vec![[3.0, 4.0, -1.0], [-10.0, 0.5, 0.25]]);

    // Truncated binary data.
    std::fs::write(dir.join("t.pcd"), &b[..b.len() - 5]).unwrap();
    assert!(load_err(&dir.join("t.pcd")).contains("truncated PCD file"));
    // Truncated ascii data.
    let mut t = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 3, "ascii");
    t += "1 2 3\n4 5 6\n";
    std::fs::write(dir.join("ta.pcd"), &t).unwrap();
    assert!(load_err(&dir.join("ta.pcd")).contains("truncated PCD file: 2 of POINTS 3"));
    // binary_compressed.
    let c = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 1, "binary_compressed");
    std::fs::write(dir.join("c.pcd"), c).unwrap();
    assert!(load_err(&dir.join("c.pcd")).contains("binary_compressed is not supported"));
    // Bad headers.
    let bad = pcd_header("x y z", "4 4", "F F F", "1 1 1", 1, "ascii") + "1 2 3\n";
    std::fs::write(dir.join("h1.pcd"), bad).unwrap();
    assert!(load_err(&dir.join("h1.pcd")).contains("3 FIELDS but 2 SIZE"));
    let bad = pcd_header("x y", "4 4", "F F", "1 1", 1, "ascii") + "1 2\n";
    std::fs::write(dir.join("h2.pcd"), bad).unwrap();
    assert!(load_err(&dir.join("h2.pcd")).contains("no field z"));
    let bad = pcd_header("x y z", "2 4 4", "F F F", "1 1 1", 1, "ascii") + "1 2 3\n";
    std::fs::write(dir.join("h3.pcd"), bad).unwrap();
    assert!(load_err(&dir.join("h3.pcd")).contains("must be F 4 or F 8"));
    std::fs::write(dir.join("h4.pcd"), "hello\nDATA ascii\n").unwrap();
    assert!(load_err(&dir.join("h4.pcd")).contains("not a PCD file"));
    std::fs::write(dir.join("h5.pcd"), "VERSION 0.7\nFIELDS x y z\n").unwrap();
    assert!(load_err(&dir.join("h5.pcd")).contains("ends before its DATA line"));
    // Empty file and a file with no points.
    std::fs::write(dir.join("e.pcd"), "").unwrap();
    assert!(load_err(&dir.join("e.pcd")).contains("empty PCD file"));
    let none = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 0, "ascii");
    std::fs::write(dir.join("n.pcd"), none).unwrap();
    assert!(load_err(&dir.join("n.pcd")).contains("the scan has no points"));
}

#[test]
fn mcap_scans_load_by_index() {
    let dir = scratch("mcap");
    let mut t = Tracklet::default();
    for k in 0..2 {
        t.scans.push(Scan {
            time_ns: k * 100,
            frame_id: "lidar_top".into(),
            points: vec![[5.0 + k as f32, 0.0, -1.0], [0.0, 0.0, 0.5]],
        });
        t.boxes.push(Vec::new());
    }
    let p = dir.join("log.mcap");
    write_tracklet_file(&p, &t).unwrap();
    let b0 = load_background(&p).unwrap();
    assert_eq!(b0.points, vec![[5.0, 0.0, -1.0]]);
    assert_eq!(b0.frame_id, "lidar_top");
    let with_k = PathBuf::from(format!("{}@1", p.display()));
    let b1 = load_background(&with_k).unwrap();
    assert_eq!(b1.points, vec![[6.0, 0.0, -1.0]]);
    assert_eq!(b1.name, "log.mcap@1");
    assert_eq!(
        load_background(&PathBuf::from(format!("{}@0", p.display()))).unwrap(),
        b0
    );
    let far = PathBuf::from(format!("{}@2", p.display()));
    assert!(load_err(&far).contains("scan 2 requested but the file has 2 scans"));
    let bad = PathBuf::from(format!("{}@x", p.display()));
    assert!(load_err(&bad).contains("is not a number"));
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(dir.join("trunc.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    assert!(load_err(&dir.join("trunc.mcap")).contains("MCAP"));
    std::fs::write(dir.join("empty.mcap"), b"").unwrap();
    load_err(&dir.join("empty.mcap"));
}

// ---- a constructed real-like scan ----------------------------------------------------

/// Sensor height above the road (KITTI's HDL-64E).
const SENSOR_H: f32 = 1.73;
/// The curb: y >= CURB_Y is a sidewalk CURB_H higher.
const CURB_Y: f32 = 6.0;
const CURB_H: f32 = 0.15;
/// A parked box (x, y, z ranges, z above the road).
const PARKED: [[f32; 2]; 3] = [[8.0, 12.5], [-5.0, -3.2], [0.3, 1.5]];
/// A wall along y = WALL_Y, 3 m high.
const WALL_Y: f32 = 14.0;

/// The road height at (x, y) in the sensor frame.
fn true_ground(_x: f32, y: f32) -> f32 {
    if y >= CURB_Y {
        -SENSOR_H + CURB_H
    } else {
        -SENSOR_H
    }
}

/// Slab intersection of a ray from the origin with an axis-aligned box.
fn ray_box(d: [f32; 3], b: [[f32; 2]; 3]) -> Option<f32> {
    let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-9 {
            if b[k][0] > 0.0 || b[k][1] < 0.0 {
                return None;
            }
            continue;
        }
        let (a, c) = (b[k][0] / d[k], b[k][1] / d[k]);
        t0 = t0.max(a.min(c));
        t1 = t1.min(a.max(c));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

/// A full HDL-64E sweep (0.17 deg steps) over a road with a curb, a parked box, a wall and a
/// few stray returns below the road, with 1 cm range noise.
fn real_like_scan() -> Vec<[f32; 3]> {
    let mut rng = SplitMix64::new(99);
    let elev: Vec<f32> = BeamPattern::Hdl64
        .elevations_deg()
        .iter()
        .map(|e| e.to_radians())
        .collect();
    let res = 0.17f32.to_radians();
    let n = (std::f32::consts::TAU / res).round() as usize;
    let z = |h: f32| h - SENSOR_H;
    let parked = [PARKED[0], PARKED[1], [z(PARKED[2][0]), z(PARKED[2][1])]];
    let wall = [[-60.0, 60.0], [WALL_Y, WALL_Y + 0.3], [z(0.0), z(3.0)]];
    let mut out = Vec::new();
    for k in 0..n {
        let (sa, ca) = (k as f32 * res).sin_cos();
        for &e in &elev {
            let d = [e.cos() * ca, e.cos() * sa, e.sin()];
            let mut best = 80.0f32;
            // Road and sidewalk planes.
            if d[2] < 0.0 {
                let t = -SENSOR_H / d[2];
                if t * d[1] < CURB_Y && t < best {
                    best = t;
                }
                let t = (-SENSOR_H + CURB_H) / d[2];
                if t * d[1] >= CURB_Y && t < best {
                    best = t;
                }
            }
            // The curb's face.
            if d[1] > 0.0 {
                let t = CURB_Y / d[1];
                let zz = t * d[2];
                if (-SENSOR_H..-SENSOR_H + CURB_H).contains(&zz) && t < best {
                    best = t;
                }
            }
            for b in [parked, wall] {
                if let Some(t) = ray_box(d, b) {
                    best = best.min(t);
                }
            }
            if best >= 80.0 {
                continue;
            }
            let r = best + 0.01 * rng.normal();
            out.push([r * d[0], r * d[1], r * d[2]]);
        }
    }
    // Multipath returns well below the road.
    for i in 0..40 {
        let a = i as f32 * 0.7;
        out.push([15.0 * a.cos(), 15.0 * a.sin(), -SENSOR_H - 0.8]);
    }
    out
}

fn real_like_background() -> Background {
    let dir = scratch("real_like");
    let p = dir.join("real_like.bin");
    write_kitti_bin(&p, &real_like_scan()).unwrap();
    load_background(&p).unwrap()
}

#[test]
fn ground_map_is_robust() {
    let bg = real_like_background();
    let map = GroundMap::build(&bg.points, 60.0);
    // Road, sidewalk (a curb is ground), next to the parked box and the stray returns.
    for (x, y) in [
        (10.0, 0.0),
        (-15.0, 3.0),
        (-20.0, -8.0),
        (10.0, -2.5),
        (14.9, 0.2),
    ] {
        let g = map.height_at(x, y).expect("observed road");
        assert!(
            (g - true_ground(x, y)).abs() < 0.03,
            "road at ({x}, {y}): {g}"
        );
    }
    for (x, y) in [(10.0, 8.0), (-5.0, 10.0), (20.0, 6.6)] {
        let g = map.height_at(x, y).expect("observed sidewalk");
        assert!(
            (g - true_ground(x, y)).abs() < 0.03,
            "sidewalk at ({x}, {y}): {g}"
        );
    }
    // The parked box and the wall are obstacles, the curb and the road are not.
    assert!(map.occupied_at(8.1, -3.3));
    assert!(map.occupied_at(-10.0, WALL_Y + 0.1));
    for (x, y) in [
        (10.0, 0.0),
        (10.0, CURB_Y + 0.1),
        (10.0, CURB_Y - 0.1),
        (15.0, 0.0),
    ] {
        assert!(!map.occupied_at(x, y), "({x}, {y}) is free");
    }
    let q = sdftrack_core::geometry::Pose::new(10.0, -4.0, 0.0, 0.3);
    assert!(map.quad_hits_obstacle(&super::objects::footprint(q, 2.0, 1.0)));
    let q = sdftrack_core::geometry::Pose::new(10.0, 1.5, 0.0, 0.0);
    assert!(!map.quad_hits_obstacle(&super::objects::footprint(q, 2.0, 1.0)));
    // Never observed: behind the wall, in the parked box's shadow, and beyond the scan.
    assert_eq!(map.height_at(20.0, -8.0), None);
    assert_eq!(map.height_at(0.0, WALL_Y + 5.0), None);
    assert_eq!(map.height_at(500.0, 0.0), None);
}

#[test]
fn beam_pattern_is_recovered() {
    for pattern in [BeamPattern::Os1_64, BeamPattern::Hdl64] {
        let truth: Vec<f32> = pattern.elevations_deg();
        let mut rng = SplitMix64::new(5);
        let mut pts = Vec::new();
        for k in 0..1024 {
            let a = k as f32 * std::f32::consts::TAU / 1024.0;
            for &e in &truth {
                // A few hundredths of a degree of calibration spread, ranges 4-60 m.
                let e = (e + 0.01 * rng.normal()).to_radians();
                let r = rng.uniform(4.0, 60.0);
                pts.push([r * e.cos() * a.cos(), r * e.cos() * a.sin(), r * e.sin()]);
            }
        }
        let est = estimate_elevations(&pts, [0.0; 3]);
        assert_eq!(est.len(), truth.len(), "{}: beams found", pattern.name());
        for (e, t) in est.iter().zip(&truth) {
            assert!(
                (e.to_degrees() - t).abs() < 0.03,
                "{}: {} vs {t}",
                pattern.name(),
                e.to_degrees()
            );
        }
        let elev: Vec<f32> = truth.iter().map(|e| e.to_radians()).collect();
        let h = estimate_h_res_deg(&pts, [0.0; 3], &elev).unwrap();
        assert!((h - 360.0 / 1024.0).abs() < 0.01, "h_res {h}");
    }
    let os1 = BeamPattern::Os1_64.elevations_deg();
    assert_eq!(os1.len(), 64);
    assert!((os1[0] - 16.6).abs() < 1e-5 && (os1[63] + 16.6).abs() < 1e-5);
    assert_eq!(BeamPattern::from_name("os1-64"), Some(BeamPattern::Os1_64));
}

fn noiseless() -> LidarConfig {
    LidarConfig {
        range_noise: 0.0,
        dropout: 0.0,
        ..LidarConfig::default()
    }
}

fn real_spec(bg: RealBackground, distance: f32, seed: u64, lidar: LidarConfig) -> RealSpec {
    let v = Vehicle::heldout(7);
    let true_surface = v.sample_surface(200, &mut SplitMix64::new(1));
    RealSpec {
        index: 0,
        seed,
        frames: 30,
        background: bg.background,
        sensor: bg.sensor,
        elevations: bg.elevations,
        target: Arc::new(Shape::Vehicle(Arc::new(v))),
        shape_index: 7,
        target_source: crate::sim::TargetSource::Family,
        true_surface,
        maneuver: Maneuver::Cruise,
        distance,
        lidar: LidarConfig {
            h_res_deg: bg.h_res_deg,
            ..lidar
        },
    }
}

/// The bench's checks on a simulated tracklet `sim` of `spec`: no real return inside any
/// box, target returns on the target's surface (noise off), one return per (beam, azimuth
/// bin) that the target holds, and the box bottom on the ground under the wheels (`ground`
/// gives the reference height at a point).
fn check_tracklet(
    spec: &RealSpec,
    sim: &SimTracklet,
    ground: impl Fn(f32, f32) -> Option<f32>,
    ground_tol: f32,
) {
    let bg = &spec.background;
    let scan = BinnedScan::new(
        &bg.points,
        bg.origin,
        &spec.elevations,
        spec.lidar.h_res_deg,
    );
    let h = spec.target.half_extents();
    assert!(sim.target_points[0] >= MIN_START_POINTS);
    for (k, (s, boxes)) in sim
        .tracklet
        .scans
        .iter()
        .zip(&sim.tracklet.boxes)
        .enumerate()
    {
        let pose = boxes[0].bbox.pose;
        let placed = Placed::new(0, spec.target.clone(), pose);
        let n_t = sim.target_points[k];
        let (real, target) = s.points.split_at(s.points.len() - n_t);
        for p in real {
            let q = placed.to_local(*p);
            assert!(
                (0..3).any(|i| q[i].abs() > h[i] + 1e-3),
                "frame {k}: real point {p:?} inside the box"
            );
        }
        let mut held = std::collections::BTreeMap::new();
        for p in target {
            let d = placed.sdf_world(*p);
            assert!(
                d.abs() < 0.01,
                "frame {k}: target point {p:?} off the surface ({d})"
            );
            let (b, az) = scan.ray_of_point(*p, &spec.elevations);
            let b = b.expect("a target return lies on a beam");
            assert!(
                held.insert((b, az), ()).is_none(),
                "two target returns on one ray"
            );
        }
        for p in real {
            if let (Some(b), az) = scan.ray_of_point(*p, &spec.elevations) {
                assert!(
                    !held.contains_key(&(b, az)),
                    "frame {k}: a real return {p:?} shares ray ({b}, {az}) with a target return"
                );
            }
        }
        // Wheels on the ground: the box bottom vs the reference under each wheel contact.
        let (sn, cs) = pose.yaw.sin_cos();
        let mut sum = 0.0;
        for (fx, fy) in [(0.7, 0.8), (0.7, -0.8), (-0.7, 0.8), (-0.7, -0.8)] {
            let (a, b) = (fx * h[0], fy * h[1]);
            let (x, y) = (pose.x + cs * a - sn * b, pose.y + sn * a + cs * b);
            sum += ground(x, y).expect("reference ground under a wheel");
        }
        let bottom = pose.z - h[2];
        assert!(
            (bottom - sum / 4.0).abs() < ground_tol,
            "frame {k}: box bottom {bottom} vs ground {}",
            sum / 4.0
        );
    }
}

#[test]
fn composite_on_real_like_scan() {
    let bg = real_like_background();
    let rb = RealBackground::new(bg, Some(BeamPattern::Hdl64)).unwrap();
    for (i, distance) in [10.0f32, 25.0].into_iter().enumerate() {
        let spec = real_spec(rb.clone(), distance, 40 + i as u64, noiseless());
        let sim = simulate_real(&spec).unwrap();
        check_tracklet(&spec, &sim, |x, y| Some(true_ground(x, y)), 0.03);
        // Every box keeps the margin to the parked box and the wall and stays in range.
        for b in &sim.tracklet.boxes {
            let p = b[0].bbox.pose;
            let fp = super::objects::footprint(p, 0.5 * b[0].bbox.l, 0.5 * b[0].bbox.w);
            for c in fp {
                assert!(c[1] < WALL_Y - OBSTACLE_MARGIN + 0.01, "clear of the wall");
            }
            let r = (p.x * p.x + p.y * p.y).sqrt();
            assert!((RANGE_LIMITS.0..=RANGE_LIMITS.1).contains(&r));
        }
    }
    // With noise and dropouts: the same bits on every run, and frames differ.
    let spec = real_spec(rb.clone(), 15.0, 3, LidarConfig::default());
    let a = simulate_real(&spec).unwrap();
    let b = simulate_real(&spec).unwrap();
    assert_eq!(a.tracklet, b.tracklet);
    let bits = |t: &SimTracklet| -> Vec<u32> {
        t.tracklet
            .scans
            .iter()
            .flat_map(|s| s.points.iter().flat_map(|p| p.map(f32::to_bits)))
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    let s = &a.tracklet.scans;
    assert_ne!(
        s[0].points.len() - a.target_points[0],
        s[1].points.len() - a.target_points[1]
    );
    let m = &a.tracklet.metadata[SIM_METADATA];
    for key in [
        "background",
        "sensor",
        "seed",
        "frames",
        "maneuver",
        "distance_mean",
        "target_points",
        "mean_points_first10",
    ] {
        assert!(m.contains_key(key), "metadata {key}");
    }
    assert_eq!(m["background"], "real_like.bin");
    assert_eq!(m["frames"], "30");
    // The first frames agree with the full run.
    let pre = simulate_real_frames(&spec, 10).unwrap();
    assert_eq!(pre.tracklet.scans[..], a.tracklet.scans[..10]);
}

#[test]
fn composite_occludes_both_ways() {
    // A flat road and a wall 2 m tall across the line of sight at x = 12.
    let mut pts = Vec::new();
    let elev: Vec<f32> = BeamPattern::Hdl64
        .elevations_deg()
        .iter()
        .map(|e| e.to_radians())
        .collect();
    let res = 0.17f32.to_radians();
    for k in -200..=200 {
        let (sa, ca) = (k as f32 * res).sin_cos();
        for &e in &elev {
            let d = [e.cos() * ca, e.cos() * sa, e.sin()];
            let mut best = 80.0f32;
            if d[2] < 0.0 {
                best = best.min(-SENSOR_H / d[2]);
            }
            let t = 12.0 / d[0];
            let zz = t * d[2];
            if zz < -SENSOR_H + 1.2 && t.abs() * d[1].abs() < 1.0 {
                best = best.min(t);
            }
            if best < 80.0 {
                pts.push([best * d[0], best * d[1], best * d[2]]);
            }
        }
    }
    let v = Arc::new(Shape::Vehicle(Arc::new(Vehicle::heldout(3))));
    let h = v.half_extents();
    // Target at 20 m behind a wall 1.2 m tall and 2 m wide: its lower part is hidden, its
    // top not.
    let pose = Pose::new(20.0, 0.0, -SENSOR_H + h[2], 0.0);
    let placed = Placed::new(0, v.clone(), pose);
    let lidar = noiseless();
    let ret = composite(
        &pts,
        [0.0; 3],
        &placed,
        &elev,
        &lidar,
        &mut SplitMix64::new(1),
    );
    let target = &ret.points[ret.points.len() - ret.target_points..];
    assert!(ret.target_points > 0);
    for p in target {
        // Every visible target point is above the wall's top as seen from the sensor, or
        // beside the wall.
        let t = 12.0 / p[0];
        let over = p[2] * t > -SENSOR_H + 1.2 - 0.01;
        let beside = (p[1] * t).abs() >= 1.0 - 0.05;
        assert!(over || beside, "{p:?} should be hidden by the wall");
    }
    // The real ground behind the target is gone, the wall stays.
    let real = &ret.points[..ret.points.len() - ret.target_points];
    let wall = real.iter().filter(|p| (p[0] - 12.0).abs() < 0.05).count();
    assert_eq!(
        wall,
        pts.iter().filter(|p| (p[0] - 12.0).abs() < 0.05).count()
    );
    for p in real {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        let d = [p[0] / r, p[1] / r, p[2] / r];
        if let Some((t0, t1)) = placed.ray_interval([0.0; 3], d, r) {
            assert!(placed.trace([0.0; 3], d, t0, t1).is_none_or(|t| t >= r));
        }
    }
    // Without the wall, more of the target shows.
    let road: Vec<[f32; 3]> = pts
        .iter()
        .copied()
        .filter(|p| (p[0] - 12.0).abs() > 0.05)
        .collect();
    let open = composite(
        &road,
        [0.0; 3],
        &placed,
        &elev,
        &lidar,
        &mut SplitMix64::new(1),
    );
    assert!(open.target_points > 2 * ret.target_points);
}

#[test]
fn placement_failure_is_clear() {
    // A scan that is all wall: nowhere to drive.
    let mut pts = Vec::new();
    for i in 0..20000 {
        let a = i as f32 * 0.001;
        for z in [0.0f32, 0.5, 1.0] {
            pts.push([6.0 * a.cos(), 6.0 * a.sin(), z]);
        }
    }
    let bg = Background {
        name: "walls.bin".into(),
        frame_id: "velodyne".into(),
        points: pts,
        origin: [0.0; 3],
    };
    let rb = RealBackground::new(bg, Some(BeamPattern::Hdl64)).unwrap();
    let mut spec = real_spec(rb, 20.0, 1, noiseless());
    spec.frames = 5;
    let e = simulate_real(&spec).unwrap_err().to_string();
    assert!(e.starts_with("walls.bin: tracklet 0: no placement"), "{e}");
}

// ---- the fetched real scans ------------------------------------------------------------

/// The fetched scans (`target/scans/scans.json`), or `None` with a printed skip message.
fn fetched_scans() -> Option<Vec<(PathBuf, String)>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/scans");
    let index = dir.join("scans.json");
    let Ok(text) = std::fs::read_to_string(&index) else {
        println!(
            "SKIPPED: {} is missing; run `cargo xtask fetch-scans` to test on real KITTI / Ouster scans",
            index.display()
        );
        return None;
    };
    let v: serde_json::Value = serde_json::from_str(&text).expect("scans.json parses");
    let list = v["scans"].as_array().expect("scans.json has a scans list");
    Some(
        list.iter()
            .map(|e| {
                (
                    dir.join(e["background"].as_str().unwrap()),
                    e["sensor"].as_str().unwrap().to_string(),
                )
            })
            .collect(),
    )
}

#[test]
fn composite_on_fetched_scans() {
    let Some(scans) = fetched_scans() else { return };
    assert!(!scans.is_empty());
    for (path, sensor) in &scans {
        let bg = load_background(path).unwrap();
        let points = bg.points.clone();
        let pattern = BeamPattern::from_name(sensor).expect("known sensor");
        // The estimated beams span the sensor's nominal ones. (They do not sit exactly on
        // them: KITTI's HDL-64E is calibrated per laser, and its lasers' vertical offsets
        // split a few beams at short range.)
        let nominal = pattern.elevations_deg();
        let est: Vec<f32> = estimate_elevations(&points, bg.origin)
            .iter()
            .map(|e| e.to_degrees())
            .collect();
        let on = est
            .iter()
            .filter(|e| nominal.iter().any(|n| (n - *e).abs() < 0.15))
            .count();
        println!(
            "{}: {} beams estimated ({:.2} to {:.2} deg), {on} within 0.15 deg of the {sensor} pattern",
            path.display(),
            est.len(),
            est[0],
            est[est.len() - 1],
        );
        // The Ouster recording is indoors: its lowest beams hit the floor within the 3 m the
        // estimate ignores.
        let bottom_tol = if pattern == BeamPattern::Os1_64 {
            3.0
        } else {
            1.5
        };
        assert!(
            (48..=72).contains(&est.len()),
            "{}: beams {est:?}",
            path.display()
        );
        assert!((est[0] - nominal[0]).abs() < 1.5, "top beam {}", est[0]);
        assert!(
            (est[est.len() - 1] - nominal[63]).abs() < bottom_tol,
            "bottom beam {}",
            est[est.len() - 1]
        );
        if pattern == BeamPattern::Os1_64 {
            // The Ouster recording is indoors (ranges under about 11 m): no room to drive a
            // car 5-45 m away, so it is only checked for loading and its beams.
            continue;
        }
        let rb = RealBackground::new(bg, Some(pattern)).unwrap();
        let spec = real_spec(rb, 15.0, 11, noiseless());
        let sim = simulate_real(&spec).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        // Reference ground: the median height of the 8 scan points nearest a wheel
        // (horizontally, within 3 m; the raw points, not the ground map), leaving out what
        // stands 0.3 m or more above the lowest of them.
        let reference = |x: f32, y: f32| {
            let mut near: Vec<(f32, f32)> = points
                .iter()
                .map(|p| ((p[0] - x).powi(2) + (p[1] - y).powi(2), p[2]))
                .filter(|&(d2, _)| d2 < 9.0)
                .collect();
            let lo = near.iter().map(|e| e.1).fold(f32::INFINITY, f32::min);
            near.retain(|e| e.1 < lo + 0.3);
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            near.truncate(8);
            let mut z: Vec<f32> = near.iter().map(|e| e.1).collect();
            z.sort_by(f32::total_cmp);
            z.get(z.len() / 2).copied()
        };
        check_tracklet(&spec, &sim, reference, 0.05);
        println!(
            "{}: {} points, target points {:?}",
            path.display(),
            points.len(),
            &sim.target_points[..5]
        );
    }
}
