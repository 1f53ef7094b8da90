//! Tracker tests on an analytic decoder: a rounded box whose half extents are the code, so
//! ground truth, gradients and the right code are known exactly.

use super::solve::CodePoints;
use super::*;
use crate::model::SdfGrad;
use crate::rng::SplitMix64;
use core::f32::consts::PI;
use std::vec::Vec;

/// `f(p, z)` = rounded box with half extents `BASE + z` (model frame), radius 0.03.
pub(super) struct BoxDecoder {
    pub(super) mean: [f32; 3],
}

const BASE: [f32; 3] = [0.44, 0.2, 0.16];
const RADIUS: f32 = 0.03;

fn box_sdf(p: &[f32; 3], z: &[f32; 3]) -> (f32, [f32; 3], [f32; 3]) {
    let q: [f32; 3] = core::array::from_fn(|i| p[i].abs() - (BASE[i] + z[i]) + RADIUS);
    let outside: [f32; 3] = q.map(|v| v.max(0.0));
    let len = libm::sqrtf(outside.iter().map(|v| v * v).sum());
    let (sdf, dq) = if len > 0.0 {
        (len - RADIUS, outside.map(|v| v / len))
    } else {
        let (k, m) =
            q.iter().enumerate().fold(
                (0, f32::MIN),
                |(bk, bm), (i, &v)| if v > bm { (i, v) } else { (bk, bm) },
            );
        let mut dq = [0.0; 3];
        dq[k] = 1.0;
        (m - RADIUS, dq)
    };
    let dp = core::array::from_fn(|i| if p[i] >= 0.0 { dq[i] } else { -dq[i] });
    (sdf, dp, dq.map(|v| -v))
}

impl SdfDecoder<3> for BoxDecoder {
    type Prepared = [f32; 3];
    type Scratch = ();
    fn new_scratch() {}
    fn prepare(&self, z: &[f32; 3]) -> [f32; 3] {
        *z
    }
    fn eval(&self, z: &[f32; 3], points: &[[f32; 3]], out: &mut [f32]) {
        for (o, p) in out.iter_mut().zip(points) {
            *o = box_sdf(p, z).0;
        }
    }
    fn eval_grad(
        &self,
        z: &[f32; 3],
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 3]]>,
        _: &mut (),
    ) {
        let mut dz = dz;
        for (i, (o, p)) in out.iter_mut().zip(points).enumerate() {
            let (sdf, dp, dzz) = box_sdf(p, z);
            *o = SdfGrad { sdf, dp };
            if let Some(d) = dz.as_deref_mut() {
                d[i] = dzz;
            }
        }
    }
    fn mean_code(&self) -> [f32; 3] {
        self.mean
    }
}

type T<'m> = Tracker<'m, BoxDecoder, 3, 512, 4096, 8192>;

/// The true object: 4.4 x 2.0 x 1.6 m at model scale 0.2, with a code offset `z`.
pub(super) fn surface_points(z: [f32; 3], n: usize, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
    // Project random points onto the rounded box; keep the top and sides (no bottom).
    let mut out = Vec::new();
    while out.len() < n {
        let mut p = [
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.25, 0.25),
            rng.uniform(-0.2, 0.2),
        ];
        for _ in 0..4 {
            let (f, g, _) = box_sdf(&p, &z);
            for i in 0..3 {
                p[i] -= f * g[i];
            }
        }
        if box_sdf(&p, &z).0.abs() < 1e-5 && p[2] > -0.1 {
            out.push(p.map(|v| v / 0.2));
        }
    }
    out
}

pub(super) fn scan(truth: Pose, obj: &[[f32; 3]]) -> Vec<[f32; 3]> {
    obj.iter().map(|p| truth.to_world(*p)).collect()
}

fn true_pose(t: usize) -> Pose {
    pose_at_speed(t, 1.0)
}

/// `speed` m per frame along a gentle left turn.
pub(super) fn pose_at_speed(t: usize, speed: f32) -> Pose {
    let yaw = 0.3 + 0.02 * t as f32;
    let mut x = 10.0f32;
    let mut y = 5.0f32;
    for k in 0..t {
        let a = 0.3 + 0.02 * k as f32;
        x += speed * libm::cosf(a);
        y += speed * libm::sinf(a);
    }
    Pose::new(x, y, -0.9, yaw)
}

pub(super) fn first_box() -> BoundingBox {
    BoundingBox::new(true_pose(0), 4.4, 2.0, 1.6)
}

#[test]
fn fast_recovers_known_motion() {
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(1);
    let obj = surface_points([0.0; 3], 600, &mut rng);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    tr.init(&first_box(), &scan(true_pose(0), &obj));
    for t in 1..30 {
        let truth = true_pose(t);
        let r = tr.step(&scan(truth, &obj), None);
        let dpos = libm::sqrtf(
            (r.pose.x - truth.x).powi(2)
                + (r.pose.y - truth.y).powi(2)
                + (r.pose.z - truth.z).powi(2),
        );
        let dyaw = crate::geometry::wrap_angle(r.pose.yaw - truth.yaw)
            .abs()
            .to_degrees();
        assert_eq!(r.health, Health::Ok);
        assert!(
            dpos < 0.02 && dyaw < 0.5,
            "frame {t}: {dpos} m, {dyaw} deg ({:?} vs {truth:?})",
            r.pose
        );
    }
}

#[test]
fn pose_gradient_matches_finite_differences() {
    for frame_chamfer in [false, true] {
        pose_gradient_case(frame_chamfer);
    }
}

fn pose_gradient_case(frame_chamfer: bool) {
    let dec = BoxDecoder {
        mean: [0.01, -0.01, 0.0],
    };
    let mut rng = SplitMix64::new(3);
    let obj = surface_points([0.0; 3], 400, &mut rng);
    let mut cfg = TrackerConfig::fast();
    cfg.frame_chamfer = frame_chamfer;
    let mut tr = T::new(&dec, cfg);
    tr.init(&first_box(), &scan(true_pose(0), &obj));
    // Load frame 1's points and evaluate the loss around a perturbed pose.
    let truth = true_pose(1);
    tr.frame_index = 1;
    tr.crop(&scan(truth, &obj), truth, 1.5);
    let at = truth.offset([0.07, -0.05, 0.03, 0.02]);
    let det = BoundingBox::new(truth.offset([0.2, 0.1, 0.0, 0.05]), 4.4, 2.0, 1.6);
    let lin = tr.linearise_pose(at, Some(&det));
    assert!(lin.chamfer > 0.0);
    // The loss without the SDF term's system (the solver's last candidate) is the same bits.
    assert_eq!(
        lin.loss.to_bits(),
        tr.pose_loss_only(at, Some(&det)).to_bits()
    );
    for c in 0..4 {
        let h = if c == 3 { 2e-4 } else { 5e-4 };
        let mut d = [0.0; 4];
        d[c] = h;
        let lp = tr.linearise_pose(at.offset(d), Some(&det)).loss;
        d[c] = -h;
        let lm = tr.linearise_pose(at.offset(d), Some(&det)).loss;
        let fd = (lp - lm) / (2.0 * h);
        let g = lin.grad[c];
        assert!(
            (g - fd).abs() <= 0.03 * fd.abs().max(g.abs()) + 1e-4,
            "param {c} (frame Chamfer {frame_chamfer}): analytic {g} vs fd {fd}"
        );
    }
}

#[test]
fn shape_adaptation_lowers_history_residual() {
    // Wider and lower than the mean shape; the box (which fixes the model scale) fits it.
    let truth_code = [0.0, 0.03, -0.02];
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(4);
    let obj = surface_points(truth_code, 600, &mut rng);
    // The unguarded adaptation (mean z^2 regulariser): the guarded one holds the code near
    // the first frame's by design (`guarded_adaptation_holds_the_anchor`).
    let mut cfg = TrackerConfig::fast_v1();
    cfg.init_code = false;
    let mut tr = T::new(&dec, cfg);
    tr.init(
        &BoundingBox::new(true_pose(0), 4.4, 2.3, 1.4),
        &scan(true_pose(0), &obj),
    );
    let tf = ObjectTransform::new(tr.state().pose, tr.state().scale);
    let before = tr.code_loss(CodePoints::History, &tf, &[0.0; 3], &[0.0; 3]);
    tr.adapt_code();
    let after = tr.code_loss(CodePoints::History, &tf, &tr.state().code, &tr.state().code);
    assert!(after < 0.5 * before, "history loss {before} -> {after}");
    for (z, t) in tr.state().code.iter().zip(truth_code.iter()) {
        assert!(
            (z - t).abs() < 0.01,
            "code {:?} vs {truth_code:?}",
            &tr.state().code
        );
    }
}

#[test]
fn empty_tiny_nan_and_oversized_frames() {
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(5);
    let obj = surface_points([0.0; 3], 2000, &mut rng);
    // max_points caps below the capacity; without it the capacity P caps.
    let mut capped = T::new(&dec, TrackerConfig::fast());
    assert_eq!(
        capped
            .init(&first_box(), &scan(true_pose(0), &obj))
            .points_used,
        256
    );
    let mut cfg = TrackerConfig::fast();
    cfg.max_points = u16::MAX;
    let mut tr = T::new(&dec, cfg);
    let init = tr.init(&first_box(), &scan(true_pose(0), &obj));
    assert_eq!(init.points_used, 512, "over capacity: subsampled to P");
    assert!(init.points_in_crop > 1500);
    // Two good frames give a motion estimate.
    tr.step(&scan(true_pose(1), &obj), None);
    let p2 = tr.step(&scan(true_pose(2), &obj), None).pose;
    let code = tr.state().code;
    // Empty: the prediction is kept and the shape is not touched.
    let r = tr.step(&[], None);
    assert_eq!(r.health, Health::NoPoints);
    assert!(!r.shape_updated);
    assert_eq!(tr.state().code, code);
    assert!(
        (r.pose.x - p2.x - (p2.x - true_pose(1).x)).abs() < 0.1,
        "constant-velocity coast"
    );
    // Tiny and NaN-filled.
    let few: Vec<[f32; 3]> = scan(true_pose(4), &obj[..5]);
    let mut junk = few.clone();
    junk.extend([
        [f32::NAN, 0.0, 0.0],
        [f32::INFINITY, 1.0, 2.0],
        [0.0, f32::NEG_INFINITY, 0.0],
    ]);
    let r = tr.step(&junk, None);
    assert_eq!(r.health, Health::FewPoints);
    assert_eq!(r.invalid_points, 3);
    assert!(r.points_used <= 5);
    assert!(!r.shape_updated);
    let all_nan = [[f32::NAN; 3]; 100];
    for _ in 0..5 {
        tr.step(&all_nan, None);
    }
    assert_eq!(tr.step(&all_nan, None).health, Health::Lost);
    assert!(tr.state().pose.x.is_finite() && tr.state().pose.yaw.is_finite());
}

/// The poses of a short constructed tracklet, hashed: the same bits on every run and every
/// target (the CRC below was computed once and is checked in; a change to any pose bit of
/// the fast tracker shows here).
#[test]
fn poses_match_their_checked_in_hash() {
    let dec = BoxDecoder {
        mean: [0.01, 0.0, 0.0],
    };
    let mut rng = SplitMix64::new(6);
    let obj = surface_points([0.02, 0.01, 0.0], 700, &mut rng);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    tr.init(&first_box(), &scan(true_pose(0), &obj));
    let mut bytes = std::vec::Vec::new();
    for t in 1..10 {
        let pose = tr.step(&scan(true_pose(t), &obj), None).pose;
        for v in pose.to_array() {
            bytes.extend_from_slice(&v.to_bits().to_le_bytes());
        }
    }
    assert_eq!(
        crate::crc32::crc32(&bytes),
        POSES_CRC,
        "{:#010x}",
        crate::crc32::crc32(&bytes)
    );
}

/// CRC-32 of the poses of [`poses_match_their_checked_in_hash`].
const POSES_CRC: u32 = 0x434713fc;

/// The sizes the module docs give, exactly (a 64-bit host: the borrowed model is one
/// pointer; on a 32-bit target each tracker is a few bytes smaller).
#[test]
#[cfg(target_pointer_width = "64")]
fn static_memory_budget() {
    use crate::model::DefaultMlp;
    let default = core::mem::size_of::<DefaultTracker<'_, DefaultMlp>>();
    let embedded = core::mem::size_of::<EmbeddedTracker<'_, DefaultMlp>>();
    let paper = core::mem::size_of::<PaperTracker<'_, DefaultMlp, 64>>();
    let engine = core::mem::size_of::<DefaultEngine<'_, DefaultMlp>>();
    assert_eq!(default, 138_064, "DefaultTracker");
    assert_eq!(embedded, 60_240, "EmbeddedTracker");
    assert_eq!(paper, 488_088, "PaperTracker");
    // The engine is the larger of its two trackers, the discriminant in its padding.
    assert_eq!(engine, paper, "DefaultEngine");
}

// --- Real-scan mechanisms on constructed scenes -------------------------------------------

/// Ground height of the constructed road: a 4 % slope along x, 2 % camber along y, and a
/// 15 cm curb beyond `y = curb_y`.
fn road(x: f32, y: f32, curb_y: f32) -> f32 {
    let base = -1.7 + 0.04 * (x - 10.0) - 0.02 * (y - 5.0);
    if y > curb_y {
        base + 0.15
    } else {
        base
    }
}

/// Ground returns around `centre` (radius ~7 m), 2 cm noise, denser near the sensor side.
fn road_points(centre: Pose, curb_y: f32, n: usize, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
    (0..n)
        .map(|_| {
            let (x, y) = (
                centre.x + rng.uniform(-7.0, 7.0),
                centre.y + rng.uniform(-5.0, 5.0),
            );
            [x, y, road(x, y, curb_y) + 0.02 * rng.normal()]
        })
        .filter(|p| {
            // The car hides the road under it.
            let o = centre.to_object(*p);
            !(o[0].abs() < 2.2 && o[1].abs() < 1.0)
        })
        .collect()
}

/// The car's pose at frame `t` on the road (bottom on the ground, 1 m per frame along x).
fn road_pose(t: usize, speed: f32) -> Pose {
    let (x, y) = (10.0 + speed * t as f32, 5.0);
    Pose::new(x, y, road(x, y, f32::INFINITY) + 0.8, 0.0)
}

fn pose_error(a: Pose, b: Pose) -> (f32, f32, f32) {
    let dxy = libm::sqrtf((a.x - b.x).powi(2) + (a.y - b.y).powi(2));
    (
        dxy,
        (a.z - b.z).abs(),
        crate::geometry::wrap_angle(a.yaw - b.yaw).abs(),
    )
}

#[test]
fn sloped_curbed_ground_keeps_the_box_on_the_road() {
    // A car on a sloped, cambered road with a curb 1.6 m beside it; its own points only above
    // 10 cm (a LiDAR sees few tyre points). The box must not sink or rise.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(11);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let curb_y = 5.0 + 1.6;
    let frame_points = |t: usize, rng: &mut SplitMix64| {
        let truth = road_pose(t, 1.0);
        let mut pts = scan(truth, &obj);
        pts.extend(road_points(truth, curb_y, 1500, rng));
        pts
    };
    let mut tr = T::new(&dec, TrackerConfig::fast());
    let first = BoundingBox::new(road_pose(0, 1.0), 4.4, 2.0, 1.6);
    tr.init(&first, &frame_points(0, &mut rng));
    let g = tr.ground().expect("the road is seen around the car");
    let bottom = road_pose(0, 1.0).z - 0.8;
    assert!((g.height(10.0, 5.0) - bottom).abs() < 0.05, "{g:?}");
    for t in 1..25 {
        let truth = road_pose(t, 1.0);
        let r = tr.step(&frame_points(t, &mut rng), None);
        let (dxy, dz, dyaw) = pose_error(r.pose, truth);
        assert_eq!(r.health, Health::Ok, "frame {t}");
        assert!(
            dxy < 0.1 && dz < 0.05 && dyaw < 0.02,
            "frame {t}: {dxy} m, dz {dz} m, {dyaw} rad"
        );
    }
}

#[test]
fn a_parked_car_beside_the_target_does_not_capture_it() {
    // A second, identical car parked 2.4 m to the side (its near face inside the 1.5x crop),
    // on the same road; the target passes it at 1 m per frame.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(12);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let parked_pose = {
        let p = road_pose(8, 1.0);
        Pose::new(
            p.x,
            p.y - 2.4,
            road(p.x, p.y - 2.4, f32::INFINITY) + 0.8,
            0.0,
        )
    };
    let parked = scan(parked_pose, &obj);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    let mut frame_points = |t: usize| {
        let truth = road_pose(t, 1.0);
        let mut pts = scan(truth, &obj);
        pts.extend(parked.iter().copied());
        pts.extend(road_points(truth, f32::INFINITY, 1500, &mut rng));
        pts
    };
    let first = BoundingBox::new(road_pose(0, 1.0), 4.4, 2.0, 1.6);
    let p0 = frame_points(0);
    tr.init(&first, &p0);
    for t in 1..18 {
        let truth = road_pose(t, 1.0);
        let r = tr.step(&frame_points(t), None);
        let (dxy, dz, dyaw) = pose_error(r.pose, truth);
        assert!(
            dxy < 0.15 && dz < 0.05 && dyaw < 0.06,
            "frame {t}: {dxy} m, dz {dz} m, {dyaw} rad"
        );
    }
}

/// Frames 6-15 of the occlusion tests hide the target.
const HIDDEN: core::ops::RangeInclusive<usize> = 6..=15;

/// Frame `t` of a target driving 1 m a frame down the road, hidden over [`HIDDEN`]: its points
/// (when visible), then `clutter`, then the road around it.
fn occluded_frame(
    t: usize,
    obj: &[[f32; 3]],
    clutter: &[[f32; 3]],
    rng: &mut SplitMix64,
) -> Vec<[f32; 3]> {
    let truth = road_pose(t, 1.0);
    let mut pts = if HIDDEN.contains(&t) {
        Vec::new()
    } else {
        scan(truth, obj)
    };
    pts.extend_from_slice(clutter);
    pts.extend(road_points(truth, f32::INFINITY, 1500, rng));
    pts
}

#[test]
fn an_occluded_target_coasts_and_is_reacquired() {
    // Frames 6-15 carry only the road (the target is hidden); it comes back at frame 16.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(13);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    let first = BoundingBox::new(road_pose(0, 1.0), 4.4, 2.0, 1.6);
    tr.init(&first, &occluded_frame(0, &obj, &[], &mut rng));
    for t in 1..=25 {
        let visible = !HIDDEN.contains(&t);
        let truth = road_pose(t, 1.0);
        let r = tr.step(&occluded_frame(t, &obj, &[], &mut rng), None);
        let (dxy, dz, dyaw) = pose_error(r.pose, truth);
        if visible {
            assert_eq!(r.health, Health::Ok, "frame {t}");
        } else {
            // Coasting on translation: heading and height stay put, no drift away.
            assert!(dz < 0.05 && dyaw < 0.02, "frame {t}: dz {dz}, {dyaw} rad");
            assert!(dxy < 1.0, "frame {t}: {dxy} m");
        }
        if t >= 17 {
            assert!(
                dxy < 0.1 && dz < 0.05 && dyaw < 0.02,
                "frame {t}: {dxy} m, dz {dz} m, {dyaw} rad"
            );
        }
    }
}

#[test]
fn a_wall_beside_a_hidden_target_does_not_capture_it() {
    // Frames 6-15 hide the target; a wall stands 2.2 m beside its lane from frame 4 on (8 m
    // long, 2.5 m high: a fence or a building front), inside the crop that widens while the
    // track coasts. No pose of a car explains a wall: the track keeps coasting beside it and
    // takes the target back when it reappears.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(16);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let wall_y = road_pose(0, 1.0).y + 2.2;
    let wall: Vec<[f32; 3]> = (0..600)
        .map(|_| {
            let x = road_pose(11, 1.0).x + rng.uniform(-4.0, 4.0);
            let g = road(x, wall_y, f32::INFINITY);
            [x, wall_y, g + rng.uniform(0.0, 2.5)]
        })
        .collect();
    let mut tr = T::new(&dec, TrackerConfig::fast());
    let first = BoundingBox::new(road_pose(0, 1.0), 4.4, 2.0, 1.6);
    let clutter = |t: usize| if t >= 4 { &wall[..] } else { &[] };
    tr.init(&first, &occluded_frame(0, &obj, clutter(0), &mut rng));
    let mut unexplained = 0;
    for t in 1..=25 {
        let visible = !HIDDEN.contains(&t);
        let truth = road_pose(t, 1.0);
        let r = tr.step(&occluded_frame(t, &obj, clutter(t), &mut rng), None);
        let (dxy, dz, dyaw) = pose_error(r.pose, truth);
        unexplained += usize::from(r.health == Health::Unexplained);
        if !visible {
            assert!(
                dxy < 0.5 && dz < 0.05 && dyaw < 0.02,
                "frame {t}: {dxy} m, dz {dz} m, {dyaw} rad (pulled onto the wall?)"
            );
        }
        if t >= 17 {
            assert!(
                dxy < 0.1 && dz < 0.05 && dyaw < 0.02,
                "frame {t}: {dxy} m, dz {dz} m, {dyaw} rad"
            );
        }
        if t >= 23 {
            // The wall is behind the crop again: the points are the target's alone.
            assert_eq!(r.health, Health::Ok, "frame {t}");
        }
    }
    // While the wall was in the widened crop the solves were pulled onto it and turned down,
    // and the frames say so.
    assert!(unexplained > 0, "no frame reported its points unexplained");
}

#[test]
fn a_coasting_track_moves_along_its_heading() {
    // The last measured motions slid sideways (the solve following what was left of a target
    // going out of view): coasting keeps the motion along the heading and drops the slide.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut tr = T::new(&dec, TrackerConfig::fast());
    tr.state.pose = Pose::new(10.0, 5.0, -0.9, 0.5);
    tr.frame_index = 20;
    tr.measured = 10;
    // Mean motion 1 m a frame along the heading; the last one has 0.3 m sideways in it.
    let (c, s) = (libm::cosf(0.5), libm::sinf(0.5));
    tr.motion_sum = [10.0 * c, 10.0 * s, 0.0, 0.0];
    tr.last_motion = [c - 0.3 * s, s + 0.3 * c, 0.05, 0.1];
    tr.starved = 0;
    let tracking = tr.predict();
    let lateral = |p: Pose| -(p.x - 10.0) * s + (p.y - 5.0) * c;
    assert!((lateral(tracking) - 0.15).abs() < 1e-5, "{tracking:?}");
    tr.starved = 1;
    let coasting = tr.predict();
    let along = (coasting.x - 10.0) * c + (coasting.y - 5.0) * s;
    assert!(lateral(coasting).abs() < 1e-5, "{coasting:?}");
    assert!((along - 1.0).abs() < 1e-5, "{coasting:?}");
    assert_eq!(
        (coasting.z, coasting.yaw),
        (-0.9, 0.5),
        "no z velocity, no yaw rate"
    );
}

#[test]
fn a_target_moving_two_metres_a_frame_from_frame_zero() {
    // No velocity is known at frame 1: the registration must find the 2 m jump.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(14);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let mut frame_points = |t: usize| {
        let truth = road_pose(t, 2.0);
        let mut pts = scan(truth, &obj);
        pts.extend(road_points(truth, f32::INFINITY, 1500, &mut rng));
        pts
    };
    let first = BoundingBox::new(road_pose(0, 2.0), 4.4, 2.0, 1.6);
    let p0 = frame_points(0);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    tr.init(&first, &p0);
    for t in 1..12 {
        let truth = road_pose(t, 2.0);
        let r = tr.step(&frame_points(t), None);
        let (dxy, dz, dyaw) = pose_error(r.pose, truth);
        assert!(
            dxy < 0.1 && dz < 0.05 && dyaw < 0.02,
            "frame {t}: {dxy} m, dz {dz} m, {dyaw} rad"
        );
    }
}

#[test]
fn multi_start_recovers_from_a_bad_prediction() {
    // The motion model's prediction is thrown 1.5 m sideways by a mistaken frame (a sudden
    // stop): the solve from it ends with a high loss, the centroid start does not.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(15);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let cfg = TrackerConfig::fast();
    let mut tr = T::new(&dec, cfg);
    let first = BoundingBox::new(road_pose(0, 1.0), 4.4, 2.0, 1.6);
    tr.init(&first, &scan(road_pose(0, 1.0), &obj));
    for t in 1..6 {
        tr.step(&scan(road_pose(t, 1.0), &obj), None);
    }
    // The car stops dead at frame 5's pose: the prediction overshoots by about 1 m.
    let stopped = road_pose(5, 1.0);
    let r = tr.step(&scan(stopped, &obj), None);
    let (dxy, _, dyaw) = pose_error(r.pose, stopped);
    assert!(dxy < 0.1 && dyaw < 0.02, "{dxy} m, {dyaw} rad");
}

/// The kinematic gate's cases, from a car at the origin heading along +x (frame 1, so one
/// frame since the last solved pose: the yaw tolerance once). `v` is the motion model's
/// velocity (m per frame, measured over five frames).
#[test]
fn the_kinematic_gate_passes_what_a_car_can_do() {
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(21);
    let obj = surface_points([0.0; 3], 300, &mut rng);
    let start = Pose::new(0.0, 0.0, -0.9, 0.0);
    let cases: [(&str, f32, [f32; 3], bool); 14] = [
        ("straight on", 0.0, [1.0, 0.0, 0.0], true),
        ("a turn the way allows", 0.0, [2.0, 0.2, 0.5], true),
        ("a turn too sharp for the way", 0.0, [2.0, 0.2, 0.8], false),
        (
            "a parked car within the fit noise",
            0.0,
            [0.02, 0.01, 0.15],
            true,
        ),
        ("a parked car turning", 0.0, [0.02, 0.01, 0.5], false),
        ("backing up", 0.0, [-1.0, 0.0, 0.0], true),
        ("sliding sideways", 0.0, [0.0, 1.0, 0.0], false),
        ("a diagonal jump", 0.0, [1.0, 1.0, 0.0], false),
        ("a flip without motion", 0.0, [-1.0, 0.0, PI], false),
        ("a flip against the motion", 0.5, [0.5, 0.0, PI], false),
        (
            "a flip whose solve runs against the motion",
            -0.5,
            [0.5, 0.0, PI],
            false,
        ),
        ("a flip the motion supports", -0.5, [-0.5, 0.0, PI], true),
        ("a flip too far from pi", -0.5, [-0.5, 0.0, PI - 0.3], false),
        (
            "a flip on too slow a motion",
            -0.05,
            [-0.05, 0.0, PI],
            false,
        ),
    ];
    for gate in [true, false] {
        let mut cfg = TrackerConfig::fast();
        cfg.kinematic_gate = gate;
        let mut tr = T::new(&dec, cfg);
        tr.init(&BoundingBox::new(start, 4.4, 2.0, 1.6), &scan(start, &obj));
        tr.frame_index = 1;
        for (name, v, [x, y, yaw], ok) in cases {
            tr.measured = 5;
            tr.motion_sum = [5.0 * v, 0.0, 0.0, 0.0];
            tr.last_motion = [v, 0.0, 0.0, 0.0];
            let p = Pose::new(x, y, -0.9, yaw);
            assert_eq!(
                tr.kinematically_plausible(p),
                ok || !gate,
                "{name} (gate {gate})"
            );
        }
    }
}

#[test]
fn guarded_adaptation_holds_the_anchor() {
    // A frame whose points fit the shape badly (a box of the wrong size at the right pose)
    // must not teach the code; good frames still may.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(16);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let wrong = surface_points([0.06, -0.05, 0.04], 500, &mut rng);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    let first = BoundingBox::new(road_pose(0, 0.0), 4.4, 2.0, 1.6);
    tr.init(&first, &scan(road_pose(0, 0.0), &obj));
    for _ in 1..5 {
        let r = tr.step(&scan(road_pose(0, 0.0), &obj), None);
        assert!(r.shape_updated, "good frames adapt");
    }
    let code = tr.state().code;
    let r = tr.step(&scan(road_pose(0, 0.0), &wrong), None);
    assert!(!r.shape_updated, "loss {}", r.sdf_loss);
    assert_eq!(tr.state().code, code);
}

#[test]
fn the_embedded_preset_adapts_every_eighth_frame_and_tracks() {
    // The embedded preset: half the points, fewer iterations, the code adapted in frames
    // 8, 16, ... only, and the code unchanged in between; the known motion is still followed.
    let cfg = TrackerConfig::embedded();
    assert_eq!(cfg.adapt_every, 8);
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(1);
    let obj = surface_points([0.0; 3], 600, &mut rng);
    let mut tr = T::new(&dec, cfg);
    tr.init(&first_box(), &scan(true_pose(0), &obj));
    for t in 1..30 {
        let code = tr.state().code;
        let truth = true_pose(t);
        let r = tr.step(&scan(truth, &obj), None);
        assert_eq!(r.shape_updated, t % 8 == 0, "frame {t}");
        if !r.shape_updated {
            assert_eq!(tr.state().code, code, "frame {t}: the code moved");
        }
        assert!(usize::from(r.points_used) <= 128);
        let (dxy, dz, dyaw) = pose_error(r.pose, truth);
        assert!(
            dxy < 0.05 && dz < 0.05 && dyaw < 0.01,
            "frame {t}: {dxy} m, {dz} m, {dyaw} rad"
        );
    }
}

#[test]
fn the_first_code_fits_the_first_frame_without_the_anchored_prior() {
    // Frame 0's fit (Eq. 3) takes the plain `code_reg mean(z^2)` prior even with the guarded
    // adaptation on: the guarded prior's `mean|z|` would hold the code near zero (the mean
    // shape) and leave a box the size of the mean shape on a larger car.
    let truth = [0.04, -0.03, 0.03];
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(21);
    let obj = surface_points(truth, 600, &mut rng);
    let cfg = TrackerConfig::fast();
    assert!(cfg.guarded_adaptation);
    let mut tr = T::new(&dec, cfg);
    tr.init(&first_box(), &scan(true_pose(0), &obj));
    // Six LM steps from zero go most of the way (the guarded prior held it near zero).
    let code = tr.state().code;
    let norm = |v: [f32; 3]| libm::sqrtf(v.iter().map(|x| x * x).sum());
    let err = norm(core::array::from_fn(|i| code[i] - truth[i]));
    assert!(err < 0.5 * norm(truth), "code {code:?}, shape {truth:?}");
}

/// [`BoxDecoder`] counting the points of its forward passes.
struct CountingBox {
    inner: BoxDecoder,
    forward_points: core::cell::Cell<usize>,
}

impl SdfDecoder<3> for CountingBox {
    type Prepared = [f32; 3];
    type Scratch = ();
    fn new_scratch() {}
    fn prepare(&self, z: &[f32; 3]) -> [f32; 3] {
        *z
    }
    fn eval(&self, z: &[f32; 3], points: &[[f32; 3]], out: &mut [f32]) {
        self.forward_points
            .set(self.forward_points.get() + points.len());
        self.inner.eval(z, points, out);
    }
    fn eval_grad(
        &self,
        z: &[f32; 3],
        points: &[[f32; 3]],
        out: &mut [SdfGrad],
        dz: Option<&mut [[f32; 3]]>,
        scratch: &mut (),
    ) {
        self.inner.eval_grad(z, points, out, dz, scratch);
    }
    fn mean_code(&self) -> [f32; 3] {
        self.inner.mean
    }
}

#[test]
fn kept_residuals_are_the_decoders_values_at_the_pose_taken() {
    // Frames 1-5 on the road, then a stop the prediction overshoots (the multi-start runs,
    // and its other starts must leave the first solve's residuals alone). No adaptation, so
    // the code stays and the residuals stay valid after the step.
    let dec = CountingBox {
        inner: BoxDecoder { mean: [0.0; 3] },
        forward_points: core::cell::Cell::new(0),
    };
    let mut rng = SplitMix64::new(15);
    let obj = surface_points([0.0; 3], 500, &mut rng);
    let mut cfg = TrackerConfig::fast();
    cfg.adapt_frames = 0;
    let mut tr = Tracker::<CountingBox, 3, 512, 4096, 8192>::new(&dec, cfg);
    tr.init(
        &BoundingBox::new(road_pose(0, 1.0), 4.4, 2.0, 1.6),
        &scan(road_pose(0, 1.0), &obj),
    );
    let mut multi_start = 0;
    for t in 1..8 {
        let truth = road_pose(t.min(5), 1.0);
        let r = tr.step(&scan(truth, &obj), None);
        let tf = ObjectTransform::new(tr.state().pose, tr.state().scale);
        let n = tr.n_points;
        let kept: Vec<u32> = tr.residuals[..n].iter().map(|v| v.to_bits()).collect();
        // Kept: asking again passes the decoder over nothing and gives the step's loss.
        let before = dec.forward_points.get();
        let again = tr.update_residuals(&tf);
        assert_eq!(dec.forward_points.get(), before, "frame {t}");
        assert_eq!(again.to_bits(), r.sdf_loss.to_bits(), "frame {t}");
        // Forgotten: a fresh forward pass gives the same bits.
        tr.residuals_at = None;
        let fresh = tr.update_residuals(&tf);
        assert_eq!(dec.forward_points.get(), before + n, "frame {t}");
        assert_eq!(fresh.to_bits(), r.sdf_loss.to_bits(), "frame {t}");
        let values: Vec<u32> = tr.residuals[..n].iter().map(|v| v.to_bits()).collect();
        assert_eq!(kept, values, "frame {t}");
        multi_start += usize::from(r.iterations > 6);
    }
    // The overshoot took the multi-start (its iterations are every start's).
    assert!(multi_start >= 1);
}

#[test]
fn the_code_systems_loss_is_the_code_loss() {
    // The code solve takes its start's loss from the pass that builds its system; it must be
    // the forward passes' loss, bit for bit, for the scan and for the history.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(4);
    let obj = surface_points([0.0, 0.03, -0.02], 600, &mut rng);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    tr.init(&first_box(), &scan(true_pose(0), &obj));
    tr.step(&scan(true_pose(1), &obj), None);
    let tf = ObjectTransform::new(tr.state().pose, tr.state().scale);
    let code = tr.state().code;
    for src in [CodePoints::Scan, CodePoints::History] {
        let mut ne = crate::optim::NormalEquations::<3>::new();
        let from_system = tr.linearise_code(src, &tf, &mut ne);
        let forward = tr.code_loss(src, &tf, &code, &code);
        assert!(forward > 0.0);
        assert_eq!(from_system.to_bits(), forward.to_bits());
    }
}

#[test]
fn the_sdf_only_phase_hands_the_final_one_its_start_bit_for_bit() {
    // Two frames in (a history for the Chamfer term), a detection, and a pose 0.3 m and
    // 0.1 rad off with clutter 1 m out, so the final phase's outlier cut drops points the
    // SDF-only phase keeps: the start built from the SDF-only phase's decoder values must be
    // the final phase's own evaluation, to the bit.
    let dec = BoxDecoder { mean: [0.0; 3] };
    let mut rng = SplitMix64::new(9);
    let obj = surface_points([0.0; 3], 400, &mut rng);
    let mut tr = T::new(&dec, TrackerConfig::fast());
    tr.init(&first_box(), &scan(true_pose(0), &obj));
    tr.step(&scan(true_pose(1), &obj), None);
    let truth = true_pose(2);
    let mut points = scan(truth, &obj);
    for k in 0..20 {
        let a = k as f32 * 0.3;
        points.push(truth.to_world([2.2 * libm::cosf(a) + 1.0, 1.0 + 0.2 * libm::sinf(a), 0.0]));
    }
    tr.step(&points, None);
    let off = Pose::new(truth.x + 0.3, truth.y - 0.2, truth.z, truth.yaw + 0.1);
    let detection = BoundingBox::new(truth, 4.4, 2.0, 1.6);
    let (handed, own) = tr.handoff_and_own_start(off, Some(&detection));
    assert!(own.chamfer > 0.0 && own.loss > 0.0);
    assert_eq!(handed.loss.to_bits(), own.loss.to_bits());
    assert_eq!(handed.chamfer.to_bits(), own.chamfer.to_bits());
    assert_eq!(handed.grad.map(f32::to_bits), own.grad.map(f32::to_bits));
    assert_eq!(handed.ne.b.map(f32::to_bits), own.ne.b.map(f32::to_bits));
    for (h, o) in handed.ne.a.iter().zip(own.ne.a.iter()) {
        assert_eq!(h.map(f32::to_bits), o.map(f32::to_bits));
    }
    // The cut mattered: some points at that pose lie beyond it.
    let tf = ObjectTransform::new(off, tr.state().scale);
    tr.update_residuals(&tf);
    let cut = tr.cfg.sdf_outlier * tr.state().scale;
    let beyond = tr.residuals[..tr.n_points]
        .iter()
        .filter(|r| r.abs() > cut)
        .count();
    assert!(
        beyond > 0 && beyond < tr.n_points,
        "{beyond} of {}",
        tr.n_points
    );
}
