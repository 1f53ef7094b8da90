use super::*;
use crate::log::{Scan, TrackBox};
use sdftrack_core::rng::SplitMix64;

type M3 = [[f64; 3]; 3];

fn mat_mul(a: &M3, b: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn transpose(a: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[j][i];
        }
    }
    m
}

fn max_diff(a: &M3, b: &M3) -> f64 {
    let mut d = 0.0f64;
    for i in 0..3 {
        for j in 0..3 {
            d = d.max((a[i][j] - b[i][j]).abs());
        }
    }
    d
}

/// Rotation by `angle` about the unit axis `k` (Rodrigues).
fn axis_angle(k: [f64; 3], angle: f64) -> M3 {
    let n = norm(k);
    let k = [k[0] / n, k[1] / n, k[2] / n];
    let (s, c) = angle.sin_cos();
    let mut r = [[0.0; 3]; 3];
    let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    for i in 0..3 {
        for j in 0..3 {
            let id = if i == j { 1.0 } else { 0.0 };
            r[i][j] = id * c + s * kx[i][j] + (1.0 - c) * k[i] * k[j];
        }
    }
    r
}

fn rand_m3(r: &mut SplitMix64) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for row in m.iter_mut() {
        for v in row.iter_mut() {
            *v = f64::from(r.uniform(-1.0, 1.0));
        }
    }
    m
}

fn check_svd(a: &M3) {
    let svd = svd3(*a);
    let i3 = Rigid::IDENTITY.r;
    assert!(
        max_diff(&mat_mul(&transpose(&svd.u), &svd.u), &i3) < 1e-12,
        "U orthonormal"
    );
    assert!(
        max_diff(&mat_mul(&transpose(&svd.v), &svd.v), &i3) < 1e-12,
        "V orthonormal"
    );
    assert!(svd.s[0] >= svd.s[1] && svd.s[1] >= svd.s[2] && svd.s[2] >= 0.0);
    let mut us = svd.u;
    for row in us.iter_mut() {
        for (k, v) in row.iter_mut().enumerate() {
            *v *= svd.s[k];
        }
    }
    let back = mat_mul(&us, &transpose(&svd.v));
    assert!(
        max_diff(&back, a) < 1e-12,
        "reconstruction {back:?} vs {a:?}"
    );
}

#[test]
fn svd_reconstructs_full_and_deficient_ranks() {
    let mut r = SplitMix64::new(7);
    for _ in 0..200 {
        check_svd(&rand_m3(&mut r));
    }
    // Rank 2, rank 1 and zero: the completed left vectors stay orthonormal.
    let a = rand_m3(&mut r);
    let mut rank2 = a;
    for row in rank2.iter_mut() {
        row[2] = row[0] + 2.0 * row[1];
    }
    check_svd(&rank2);
    let rank1 = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [-1.0, -2.0, -3.0]];
    check_svd(&rank1);
    check_svd(&[[0.0; 3]; 3]);
    let known = svd3([[3.0, 0.0, 0.0], [0.0, -5.0, 0.0], [0.0, 0.0, 1.0]]);
    assert_eq!(known.s, [5.0, 3.0, 1.0]);
}

#[test]
fn kabsch_recovers_a_known_rigid_transform() {
    let mut r = SplitMix64::new(11);
    let src: Vec<[f64; 3]> = (0..60)
        .map(|_| {
            [
                f64::from(r.uniform(-2.0, 2.0)),
                f64::from(r.uniform(-1.0, 1.0)),
                f64::from(r.uniform(-0.7, 0.7)),
            ]
        })
        .collect();
    let truth = Rigid {
        r: axis_angle([0.3, -0.5, 0.8], 0.9),
        t: [1.5, -0.4, 0.25],
    };
    let dst: Vec<[f64; 3]> = src.iter().map(|p| truth.apply(*p)).collect();
    let est = kabsch(&src, &dst);
    assert!(max_diff(&est.r, &truth.r) < 1e-10, "{est:?}");
    for k in 0..3 {
        assert!((est.t[k] - truth.t[k]).abs() < 1e-10, "{est:?}");
    }

    // Planar points (rank-2 cross-covariance) still give the proper rotation, not a
    // reflection.
    let flat: Vec<[f64; 3]> = src.iter().map(|p| [p[0], p[1], 0.0]).collect();
    let dst: Vec<[f64; 3]> = flat.iter().map(|p| truth.apply(*p)).collect();
    let est = kabsch(&flat, &dst);
    assert!((det3(&est.r) - 1.0).abs() < 1e-12);
    assert!(max_diff(&est.r, &truth.r) < 1e-10, "{est:?}");

    // Mirrored targets: the best proper rotation, never det -1.
    let mirrored: Vec<[f64; 3]> = src.iter().map(|p| [p[0], p[1], -p[2]]).collect();
    assert!((det3(&kabsch(&src, &mirrored).r) - 1.0).abs() < 1e-12);

    // No pair, or pairs without spread: the identity rotation.
    assert_eq!(kabsch(&[], &[]), Rigid::IDENTITY);
    let one = kabsch(&[[1.0, 2.0, 3.0]], &[[1.5, 2.0, 2.0]]);
    assert!(max_diff(&one.r, &Rigid::IDENTITY.r) < 1e-15);
    assert_eq!(one.t, [0.5, 0.0, -1.0]);
}

#[test]
fn projection_keeps_yaw_and_translation_and_planar_composes() {
    let tilt = mat_mul(
        &axis_angle([0.0, 0.0, 1.0], 0.4),
        &axis_angle([1.0, 0.0, 0.0], 0.05),
    );
    let p = Planar::project(&Rigid {
        r: tilt,
        t: [0.1, 0.2, 0.3],
    });
    assert!((p.yaw - 0.4).abs() < 1e-12);
    assert_eq!(p.t, [0.1, 0.2, 0.3]);

    let a = Planar {
        yaw: 0.7,
        t: [1.0, -2.0, 0.5],
    };
    let b = Planar {
        yaw: -1.9,
        t: [0.3, 0.4, -0.1],
    };
    let q = [0.8, -0.6, 1.2];
    let (x, y) = (a.after(&b).apply(q), a.apply(b.apply(q)));
    for k in 0..3 {
        assert!((x[k] - y[k]).abs() < 1e-12);
    }
}

#[test]
fn compose_moves_the_object_frame_by_the_registration() {
    let pose = Pose::new(12.0, -3.0, 0.9, 2.8);
    let x = Planar {
        yaw: 0.2,
        t: [0.4, -0.3, 0.05],
    };
    let new = compose(pose, &x);
    for q in [[1.0f32, 0.5, 0.2], [-2.0, 0.7, -0.6]] {
        let world = pose.to_world(q);
        let expect = x.apply(q.map(f64::from));
        let got = new.to_object(world);
        for k in 0..3 {
            assert!(
                (f64::from(got[k]) - expect[k]).abs() < 1e-5,
                "{got:?} {expect:?}"
            );
        }
    }
}

#[test]
fn voxel_downsampling_keeps_one_mean_point_per_voxel() {
    // The grid starts half a voxel below the minimum (0, 0, 0): voxel i spans
    // [0.05 i - 0.025, 0.05 i + 0.025). Clusters within 0.02 of voxel centres.
    let pts: Vec<[f32; 3]> = vec![
        [0.0, 0.0, 0.0],
        [0.01, 0.02, 0.0],
        [0.1, 0.0, 0.0],
        [0.11, 0.01, 0.02],
        [0.09, -0.0, 0.01],
        [0.0, 0.05, 0.05],
        [f32::NAN, 0.0, 0.0],
        [0.005, 0.015, 0.005],
    ];
    let out = voxel_down_sample(&pts, 0.05);
    assert_eq!(out.len(), 3, "{out:?}");
    // Key order: (0,0,0), (0,1,1), (2,0,0).
    let expect = [
        [0.005, 0.035 / 3.0, 0.005 / 3.0],
        [0.0, 0.05, 0.05],
        [0.1, 0.01 / 3.0, 0.01],
    ];
    for (o, e) in out.iter().zip(expect.iter()) {
        for k in 0..3 {
            assert!((f64::from(o[k]) - e[k]).abs() < 1e-6, "{out:?}");
        }
    }
    // A cloud already at one point per voxel is a fixed point.
    assert_eq!(voxel_down_sample(&out, 0.05), out);
    assert!(voxel_down_sample(&[], 0.05).is_empty());
    assert_eq!(voxel_down_sample(&pts[..2], 0.0), pts[..2].to_vec());
}

/// Box size of the synthetic car (l, w, h).
const CAR: [f32; 3] = [4.6, 1.9, 1.6];

/// A box-like car in its object frame: a body and a cabin set back (so it is not symmetric
/// front to back), as (min, max) corners; the body floats 0.3 m above the box bottom.
const CAR_PARTS: [([f32; 3], [f32; 3]); 2] = [
    ([-2.2, -0.9, -0.5], [2.2, 0.9, 0.1]),
    ([-1.4, -0.8, 0.1], [0.6, 0.8, 0.75]),
];

/// A point on the surface of the car, area-weighted over the faces.
fn car_surface_point(r: &mut SplitMix64) -> [f32; 3] {
    let mut faces = Vec::new();
    for (lo, hi) in CAR_PARTS {
        let d = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for side in [lo[axis], hi[axis]] {
                faces.push((lo, hi, axis, side, d[u] * d[v]));
            }
        }
    }
    let total: f32 = faces.iter().map(|f| f.4).sum();
    let mut pick = r.uniform(0.0, total);
    let mut chosen = faces[faces.len() - 1];
    for f in &faces {
        if pick < f.4 {
            chosen = *f;
            break;
        }
        pick -= f.4;
    }
    let (lo, hi, axis, side, _) = chosen;
    let mut p = [0.0f32; 3];
    for k in 0..3 {
        p[k] = if k == axis {
            side
        } else {
            r.uniform(lo[k], hi[k])
        };
    }
    p
}

/// A car driving 1 m per frame, straight for 8 frames then turning at 0.06 rad per frame, on
/// a ground plane at z = 0 (the box centre is 0.8 m up). Fresh surface samples and noise in
/// every scan, as a LiDAR gives.
fn synthetic_tracklet(frames: usize, car_points: usize, seed: u64) -> (Tracklet, Vec<Pose>) {
    let mut r = SplitMix64::new(seed);
    let mut t = Tracklet::default();
    let mut poses = Vec::new();
    let (mut x, mut y, mut yaw) = (10.0f32, 5.0f32, 0.3f32);
    for k in 0..frames {
        let pose = Pose::new(x, y, 0.5 * CAR[2], yaw);
        let mut points = Vec::new();
        for _ in 0..car_points {
            let q = car_surface_point(&mut r);
            let n = [r.normal(), r.normal(), r.normal()].map(|v| 0.01 * v);
            points.push(pose.to_world([q[0] + n[0], q[1] + n[1], q[2] + n[2]]));
        }
        for _ in 0..2000 {
            points.push([
                x + r.uniform(-8.0, 8.0),
                y + r.uniform(-8.0, 8.0),
                0.01 * r.normal(),
            ]);
        }
        t.scans.push(Scan {
            time_ns: k as u64 * 100_000_000,
            frame_id: "map".into(),
            points,
        });
        t.boxes.push(vec![TrackBox {
            track_id: "target".into(),
            bbox: BoundingBox::new(pose, CAR[0], CAR[1], CAR[2]),
        }]);
        poses.push(pose);
        if k >= 7 {
            yaw += 0.06;
        }
        x += yaw.cos();
        y += yaw.sin();
    }
    (t, poses)
}

#[test]
fn register_recovers_a_known_planar_offset() {
    let mut r = SplitMix64::new(21);
    let model: Vec<[f32; 3]> = (0..1500).map(|_| car_surface_point(&mut r)).collect();
    let truth = Planar {
        yaw: 0.12,
        t: [0.25, -0.15, 0.05],
    };
    // Source points are the model seen from a pose off by `truth`'s inverse: `truth` maps them
    // back onto the model.
    let (s, c) = (-truth.yaw).sin_cos();
    let source: Vec<[f64; 3]> = model
        .iter()
        .map(|p| {
            let d = [
                f64::from(p[0]) - truth.t[0],
                f64::from(p[1]) - truth.t[1],
                f64::from(p[2]) - truth.t[2],
            ];
            [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]]
        })
        .collect();
    let target = Target::new(model);
    for refit_translation in [false, true] {
        let cfg = IcpConfig {
            refit_translation,
            ..IcpConfig::default()
        };
        let reg = register(&source, &target, Planar::default(), &cfg);
        assert!((reg.transform.yaw - truth.yaw).abs() < 1e-6, "{reg:?}");
        for k in 0..3 {
            assert!((reg.transform.t[k] - truth.t[k]).abs() < 1e-5, "{reg:?}");
        }
        assert_eq!(reg.fitness, 1.0);
        assert!(reg.inlier_rmse < 1e-5);
        assert!(reg.iterations >= 3 && reg.iterations <= 90);
    }
    // An empty target matches nothing: the start is kept.
    let none = register(
        &source,
        &Target::new(Vec::new()),
        truth,
        &IcpConfig::default(),
    );
    assert_eq!(none.transform, truth);
    assert_eq!((none.fitness, none.inlier_rmse), (0.0, 0.0));
}

#[test]
fn recovers_a_turning_car_on_the_ground() {
    let (t, truth) = synthetic_tracklet(25, 2500, 3);
    let run = track_icp(&t, &TrackOptions::default()).unwrap();
    assert_eq!(run.track_id, "target");
    assert_eq!(run.frames.len(), truth.len());
    let (mut worst_d, mut worst_yaw) = (0.0f32, 0.0f32);
    for (f, g) in run.frames.iter().zip(truth.iter()) {
        let p = f.result.pose;
        let d = ((p.x - g.x).powi(2) + (p.y - g.y).powi(2) + (p.z - g.z).powi(2)).sqrt();
        worst_d = worst_d.max(d);
        worst_yaw = worst_yaw.max(wrap_angle(p.yaw - g.yaw).abs());
        assert_eq!(f.result.health, Health::Ok);
        assert_eq!(f.result.bbox.l, CAR[0]);
        assert!(f.code.is_empty());
    }
    eprintln!(
        "synthetic car: worst error {worst_d:.4} m, {:.3} deg",
        worst_yaw.to_degrees()
    );
    assert!(
        worst_d < 0.05 && worst_yaw < 0.5f32.to_radians(),
        "worst error {worst_d} m, {} deg",
        worst_yaw.to_degrees()
    );
    // Every frame after the first ran ICP; the model holds no ground (all above the
    // clearance) and is one point per 5 cm voxel.
    assert!(run.frames[1..].iter().all(|f| f.result.iterations > 0));
    assert!(run
        .history
        .iter()
        .all(|p| p[2] >= -0.5 * CAR[2] + 0.25 - 1e-6));
    assert_eq!(
        voxel_down_sample(&run.history, 0.05).len(),
        run.history.len()
    );
}

#[test]
fn fewer_than_ten_points_keep_the_prediction() {
    let (mut t, _) = synthetic_tracklet(6, 1500, 5);
    // Frame 3 keeps only 5 car points (the ground is dropped by the clearance); frame 4 none.
    t.scans[3].points.truncate(5);
    t.scans[4].points.clear();
    let run = track_icp(&t, &TrackOptions::default()).unwrap();
    let pose = |i: usize| run.frames[i].result.pose;
    let f3 = &run.frames[3].result;
    assert_eq!(f3.health, Health::FewPoints);
    assert_eq!(f3.points_used, 5);
    assert_eq!(f3.iterations, 0);
    assert_eq!(f3.pose, predict(&[pose(1), pose(2)]));
    let f4 = &run.frames[4].result;
    assert_eq!(f4.health, Health::NoPoints);
    assert_eq!(f4.pose, predict(&[pose(2), pose(3)]));
    // Frame 5 is found again.
    assert_eq!(run.frames[5].result.health, Health::Ok);
    assert!(run.frames[5].result.iterations > 0);
}

#[test]
fn errors_and_keep_points() {
    assert_eq!(
        track_icp(&Tracklet::default(), &TrackOptions::default()).unwrap_err(),
        TrackError::NoScans
    );
    let (t, _) = synthetic_tracklet(3, 500, 9);
    let opts = TrackOptions {
        track_id: Some("other".into()),
        ..TrackOptions::default()
    };
    assert_eq!(
        track_icp(&t, &opts).unwrap_err(),
        TrackError::UnknownTrack("other".into())
    );
    let opts = TrackOptions {
        keep_points: true,
        ..TrackOptions::default()
    };
    let run = track_icp(&t, &opts).unwrap();
    let poses: Vec<Pose> = run.frames.iter().map(|f| f.result.pose).collect();
    for (i, f) in run.frames.iter().enumerate() {
        assert_eq!(f.object_points.len(), usize::from(f.result.points_used));
        assert!(f.result.points_used > 100);
        // Frame 0 crops the given box, later frames the 1.5x box at the prediction.
        let (pose, scale) = if i == 0 {
            (poses[0], 1.0)
        } else {
            (predict(&poses[..i]), 1.5)
        };
        let b = BoundingBox::new(pose, CAR[0], CAR[1], CAR[2]);
        assert!(f.object_points.iter().all(|p| b.contains(*p, scale + 1e-4)));
        assert!(f
            .object_points
            .iter()
            .all(|p| pose.to_object(*p)[2] >= -0.5 * CAR[2] + 0.25 - 1e-4));
    }
}

#[test]
fn simulated_mini_tracklet_mean_iou_and_determinism() {
    let spec = &crate::sim::suite(crate::sim::SuiteKind::Mini, 1)[0];
    let t = crate::sim::simulate(spec);
    let run = track_icp(&t, &TrackOptions::default()).unwrap();
    let ious: Vec<f32> = crate::pipeline::scored_frames(&t, &run)
        .map(|(g, f)| sdftrack_core::metrics::iou_3d(&g, &f.result.bbox))
        .collect();
    let mean = ious.iter().map(|&v| f64::from(v)).sum::<f64>() / ious.len() as f64;
    eprintln!(
        "ICP on mini[0]: mean IoU {mean:.3} over {} frames, {:.1} frames/s",
        ious.len(),
        run.frames.len() as f64 / run.seconds
    );
    assert!(ious.len() >= 15);
    // Measured 0.962 (the car at 8 m, followed); the SDF-free tracker baseline is the bar
    // this must clear in `sdftrack eval`, this only guards against a regression.
    assert!(mean > 0.9, "mean IoU {mean}");
    let again = track_icp(&t, &TrackOptions::default()).unwrap();
    for (a, b) in run.frames.iter().zip(again.frames.iter()) {
        assert_eq!(a.result, b.result);
    }
    assert_eq!(run.history, again.history);
}
