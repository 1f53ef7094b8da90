//! The tracker with the shipped model on an object whose shape is the model's own mean shape,
//! moved with known motion: `fast` must recover every pose within 2 cm and 0.5 degrees.

use sdftrack::model_io::load_default;
use sdftrack::shape_eval::decoder_mesh;
use sdftrack_core::geometry::{wrap_angle, BoundingBox, Pose};
use sdftrack_core::track::{DefaultTracker, Health, TrackerConfig};

fn pose(t: usize) -> Pose {
    let (mut x, mut y) = (12.0f32, -3.0f32);
    for k in 0..t {
        let a = 0.2 + 0.015 * k as f32;
        x += a.cos();
        y += a.sin();
    }
    Pose::new(x, y, -0.8, 0.2 + 0.015 * t as f32)
}

#[test]
fn fast_recovers_known_motion_on_the_mean_shape() {
    let model = load_default();
    let mesh = decoder_mesh(&*model, &model.mean_code, [0.5; 3], 64).unwrap();
    // The mean shape's tight box fixes the model scale: the longest half-extent is 0.44.
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for v in &mesh.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let ext: Vec<f32> = (0..3).map(|k| hi[k] - lo[k]).collect();
    let length = 4.5f32;
    let s = ext.iter().cloned().fold(0.0, f32::max) / length;
    let (l, w, h) = (ext[0] / s, ext[1] / s, ext[2] / s);
    let centre: Vec<f32> = (0..3).map(|k| 0.5 * (hi[k] + lo[k])).collect();
    let obj: Vec<[f32; 3]> = mesh
        .sample(800, 3)
        .iter()
        .map(|p| {
            [
                (p[0] - centre[0]) / s,
                (p[1] - centre[1]) / s,
                (p[2] - centre[2]) / s,
            ]
        })
        .filter(|p| p[2] > -0.5 * h + 0.2)
        .collect();
    let scan = |t: usize| -> Vec<[f32; 3]> { obj.iter().map(|p| pose(t).to_world(*p)).collect() };
    let mut tracker = Box::new(DefaultTracker::new(&*model, TrackerConfig::fast()));
    tracker.init(&BoundingBox::new(pose(0), l, w, h), &scan(0));
    for t in 1..30 {
        let r = tracker.step(&scan(t), None);
        let truth = pose(t);
        let d = ((r.pose.x - truth.x).powi(2)
            + (r.pose.y - truth.y).powi(2)
            + (r.pose.z - truth.z).powi(2))
        .sqrt();
        let yaw = wrap_angle(r.pose.yaw - truth.yaw).abs().to_degrees();
        assert_eq!(r.health, Health::Ok);
        assert!(d < 0.02 && yaw < 0.5, "frame {t}: {d:.4} m, {yaw:.3} deg");
    }
}

/// The pipeline runs the decoder on the widest kernels (AVX2 here); the plain core tracker
/// on the baseline kernels must give the same bits, pose and code, frame by frame.
#[test]
fn a_tracklet_tracked_on_avx2_gives_the_baseline_poses() {
    use sdftrack::accel::{HostDecoder, Level};
    use sdftrack::pipeline::{track, TrackOptions};
    use sdftrack::sim::{simulate, suite, SuiteKind};
    use sdftrack_core::model::DefaultMlp;
    use sdftrack_core::track::Tracker;
    if Level::best() != Level::Avx2 {
        eprintln!("SKIPPED: this CPU has no AVX2, only the baseline kernels run here");
        return;
    }
    let model = load_default();
    let spec = suite(SuiteKind::Mini, 1)
        .into_iter()
        .next()
        .expect("mini suite");
    let t = simulate(&spec);
    // Through the pipeline: the wide kernels (AVX2 here).
    assert_eq!(model.wide().level(), Level::detect());
    let run = track(&*model, &t, &TrackOptions::default()).expect("tracks");
    // The plain core tracker on the baseline kernels.
    let first = t.boxes[0]
        .iter()
        .find(|b| b.track_id == run.track_id)
        .expect("box");
    let mut tracker: Box<Tracker<'_, DefaultMlp, 64, 512, 4096, 8192>> =
        Box::new(Tracker::new(&*model, TrackerConfig::fast()));
    for (i, (scan, f)) in t.scans.iter().zip(&run.frames).enumerate() {
        let r = if i == 0 {
            tracker.init(&first.bbox, &scan.points)
        } else {
            tracker.step(&scan.points, None)
        };
        let bits = |b: &sdftrack_core::geometry::BoundingBox| {
            [b.pose.x, b.pose.y, b.pose.z, b.pose.yaw, b.l, b.w, b.h].map(f32::to_bits)
        };
        assert_eq!(bits(&r.bbox), bits(&f.result.bbox), "frame {i}");
        let code: Vec<u32> = tracker.state().code.iter().map(|v| v.to_bits()).collect();
        let want: Vec<u32> = f.code.iter().map(|v| v.to_bits()).collect();
        assert_eq!(code, want, "frame {i}: code");
    }
}
