//! Round trips of every message kind through real files: writer -> bytes on disk -> reader
//! (and, for meshes, the raw JSON read back with the `mcap` crate).

use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_log::{
    read_tracklet, read_tracklet_file, write_tracklet_file, LogWriter, ReadOptions, Scan, TrackBox,
    Tracklet, POINT_CLOUD_NAME, POINT_CLOUD_SCHEMA,
};
use serde_json::{json, Value};
use std::collections::BTreeMap;

fn bx(id: &str, x: f32, yaw: f32) -> TrackBox {
    TrackBox {
        track_id: id.into(),
        bbox: BoundingBox {
            pose: Pose {
                x,
                y: -2.5,
                z: 0.75,
                yaw,
            },
            l: 4.5,
            w: 1.9,
            h: 1.6,
        },
    }
}

fn sample() -> Tracklet {
    let scans: Vec<Scan> = (0..4u64)
        .map(|k| Scan {
            time_ns: 1_700_000_000_123_456_789 + k * 100_000_000,
            frame_id: "velodyne".into(),
            points: (0..50)
                .map(|i| {
                    [
                        i as f32 * 0.1 + k as f32,
                        -(i as f32) * 0.03,
                        1.0 / (i as f32 + 1.0),
                    ]
                })
                .collect(),
        })
        .collect();
    let boxes = vec![
        vec![bx("car", 10.0, 0.3), bx("van", -4.0, -2.9)],
        vec![bx("car", 10.5, 0.31)],
        vec![],
        vec![bx("car", 11.5, 3.1)],
    ];
    let mut m = BTreeMap::new();
    m.insert("seed".to_string(), "42".to_string());
    m.insert("shape".to_string(), "sedan".to_string());
    let mut metadata = BTreeMap::new();
    metadata.insert("simulator".to_string(), m);
    metadata.insert("empty".to_string(), BTreeMap::new());
    Tracklet {
        scans,
        boxes,
        true_surface: Some((0..30).map(|i| [i as f32 * 0.05, 0.5, -0.25]).collect()),
        metadata,
    }
}

fn assert_boxes_close(a: &[Vec<TrackBox>], b: &[Vec<TrackBox>]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.len(), y.len());
        for (p, q) in x.iter().zip(y) {
            assert_eq!(p.track_id, q.track_id);
            let (p, q) = (p.bbox, q.bbox);
            assert_eq!(
                (p.pose.x, p.pose.y, p.pose.z),
                (q.pose.x, q.pose.y, q.pose.z)
            );
            assert_eq!((p.l, p.w, p.h), (q.l, q.w, q.h));
            assert!(
                (p.pose.yaw - q.pose.yaw).abs() < 1e-6,
                "{} vs {}",
                p.pose.yaw,
                q.pose.yaw
            );
        }
    }
}

#[test]
fn tracklet_file_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tracklet.mcap");
    let t = sample();
    write_tracklet_file(&path, &t).unwrap();
    let back = read_tracklet_file(&path, &ReadOptions::default()).unwrap();
    assert_eq!(back.scans, t.scans);
    assert_eq!(back.true_surface, t.true_surface);
    assert_eq!(back.metadata, t.metadata);
    assert_boxes_close(&back.boxes, &t.boxes);
}

#[test]
fn track_id_keeps_only_that_track() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    write_tracklet_file(&path, &sample()).unwrap();
    let opts = ReadOptions {
        track_id: Some("car".into()),
        ..Default::default()
    };
    let back = read_tracklet_file(&path, &opts).unwrap();
    let counts: Vec<usize> = back.boxes.iter().map(Vec::len).collect();
    assert_eq!(counts, vec![1, 1, 0, 1]);
    assert!(back.boxes.iter().flatten().all(|b| b.track_id == "car"));
}

#[test]
fn explicit_topics_and_custom_messages_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("custom.mcap");
    let mut w = LogWriter::create(&path).unwrap();
    let pts = [[1.5f32, -2.25, 3.125], [0.0, 0.0, -1e-3]];
    w.point_cloud("/my/cloud", 7, "base_link", &pts).unwrap();
    w.point_cloud("/my/cloud", 9, "base_link", &pts[..1])
        .unwrap();
    w.boxes(
        "/my/boxes",
        7,
        "base_link",
        &[bx("1", 2.0, 1.0)],
        [1.0, 0.0, 0.0, 1.0],
    )
    .unwrap();
    w.boxes(
        "/my/boxes",
        9,
        "base_link",
        &[bx("1", 3.0, -1.0)],
        [1.0, 0.0, 0.0, 1.0],
    )
    .unwrap();
    // A box at a time with no scan is not paired with anything.
    w.boxes("/my/boxes", 8, "base_link", &[bx("1", 99.0, 0.0)], [1.0; 4])
        .unwrap();
    w.finish().unwrap();
    let opts = ReadOptions {
        points_topic: Some("/my/cloud".into()),
        boxes_topic: Some("/my/boxes".into()),
        track_id: None,
    };
    let t = read_tracklet_file(&path, &opts).unwrap();
    assert_eq!(t.scans.len(), 2);
    assert_eq!(t.scans[0].points, pts.to_vec());
    assert_eq!(t.scans[1].points, pts[..1].to_vec());
    assert_eq!(t.scans[0].frame_id, "base_link");
    assert_eq!((t.scans[0].time_ns, t.scans[1].time_ns), (7, 9));
    assert_boxes_close(
        &t.boxes,
        &[vec![bx("1", 2.0, 1.0)], vec![bx("1", 3.0, -1.0)]],
    );
    assert_eq!(t.true_surface, None);
    // Same result without naming the topics: they are the only candidates.
    assert_eq!(
        read_tracklet_file(&path, &ReadOptions::default()).unwrap(),
        t
    );
}

/// All JSON messages of a file, with their topic and log time.
fn json_messages(bytes: &[u8]) -> Vec<(String, u64, Value)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (
                m.channel.topic.clone(),
                m.log_time,
                serde_json::from_slice(&m.data).unwrap(),
            )
        })
        .collect()
}

/// The fields a `foxglove.SceneEntity` must have, read from the schema the writer embeds.
fn entity_required_fields() -> Vec<String> {
    let schema: Value =
        serde_json::from_str(include_str!("../src/schemas/SceneUpdate.json")).unwrap();
    let required = schema["properties"]["entities"]["items"]["required"]
        .as_array()
        .unwrap();
    assert!(
        required.len() >= 14,
        "the schema names {} fields",
        required.len()
    );
    required
        .iter()
        .map(|k| k.as_str().unwrap().to_owned())
        .collect()
}

#[test]
fn indexed_mesh_and_boxes_carry_every_required_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mesh.mcap");
    let mut w = LogWriter::create(&path).unwrap();
    let tris = [
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.5],
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.5],
        [-1.0, 0.0, 0.25],
    ];
    let pose = Pose {
        x: 3.0,
        y: 4.0,
        z: 0.5,
        yaw: std::f32::consts::FRAC_PI_2,
    };
    w.indexed_mesh(
        "/sdftrack/shape",
        2_500_000_001,
        "world",
        "shape",
        pose,
        &tris,
        &[[0, 1, 2], [3, 4, 5]],
        [0.2, 0.4, 0.6, 0.8],
        false,
    )
    .unwrap();
    w.boxes(
        "/sdftrack/boxes",
        2_500_000_001,
        "world",
        &[bx("car", 1.0, 0.5)],
        [0.0, 0.0, 1.0, 1.0],
    )
    .unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let msgs = json_messages(&bytes);
    assert_eq!(msgs.len(), 2);
    let required = entity_required_fields();
    for (_, t, v) in &msgs {
        assert_eq!(*t, 2_500_000_001);
        assert_eq!(v["deletions"], json!([]));
        let e = &v["entities"][0];
        for k in &required {
            assert!(e.get(k).is_some(), "entity lacks {k}: {e}");
        }
        assert_eq!(e["timestamp"], json!({"sec": 2, "nsec": 500_000_001}));
        assert_eq!(e["frame_id"], "world");
    }
    let mesh = &msgs[0].2["entities"][0]["triangles"][0];
    assert_eq!(msgs[0].2["entities"][0]["id"], "shape");
    let pts = mesh["points"].as_array().unwrap();
    assert_eq!(pts.len(), 6);
    for (p, q) in pts.iter().zip(tris) {
        assert_eq!(
            [
                p["x"].as_f64().unwrap() as f32,
                p["y"].as_f64().unwrap() as f32,
                p["z"].as_f64().unwrap() as f32
            ],
            q
        );
    }
    assert_eq!(
        mesh["pose"]["position"],
        json!({"x": 3.0, "y": 4.0, "z": 0.5})
    );
    let qz = mesh["pose"]["orientation"]["z"].as_f64().unwrap();
    let qw = mesh["pose"]["orientation"]["w"].as_f64().unwrap();
    assert!((qz - 0.5f64.sqrt()).abs() < 1e-7 && (qw - 0.5f64.sqrt()).abs() < 1e-7);
    assert_eq!(mesh["colors"], json!([]));
    assert_eq!(mesh["indices"], json!([0, 1, 2, 3, 4, 5]));
    assert!((mesh["color"]["a"].as_f64().unwrap() - 0.8).abs() < 1e-7);
    let cube = &msgs[1].2["entities"][0]["cubes"][0];
    assert_eq!(msgs[1].2["entities"][0]["id"], "car");
    assert!((cube["size"]["x"].as_f64().unwrap() - 4.5).abs() < 1e-6);
    assert_eq!(msgs[1].2["entities"][0]["triangles"], json!([]));
    // The mesh file has no point cloud: as a tracklet input that is the no-point-cloud error.
    let err = read_tracklet(&bytes, &ReadOptions::default()).unwrap_err();
    assert_eq!(err, sdftrack_log::LogError::NoPointCloud);
}

#[test]
fn metadata_records_round_trip() {
    let mut w = LogWriter::in_memory().unwrap();
    let mut m = BTreeMap::new();
    m.insert("version".to_string(), "0.1.0".to_string());
    m.insert("model_crc".to_string(), "deadbeef".to_string());
    w.metadata("sdftrack", &m).unwrap();
    w.point_cloud("/p", 1, "f", &[[1.0, 2.0, 3.0]]).unwrap();
    let bytes = w.finish_to_vec().unwrap();
    let t = read_tracklet(&bytes, &ReadOptions::default()).unwrap();
    assert_eq!(t.metadata.len(), 1);
    assert_eq!(t.metadata["sdftrack"], m);
    assert_eq!(t.boxes, vec![Vec::<TrackBox>::new()]);
}

/// A foxglove.PointCloud written by another tool: shuffled keys and fields, FLOAT64 and
/// integer types, padding in the stride, a non-identity pose.
#[test]
fn foreign_point_cloud_json_with_pose_and_types() {
    let pts = [[1.0f64, 2.0, 3.0], [-0.5, 0.25, 10.0]];
    let stride = 26usize;
    let mut data = vec![0u8; stride * pts.len()];
    for (i, p) in pts.iter().enumerate() {
        let r = &mut data[i * stride..(i + 1) * stride];
        r[2..10].copy_from_slice(&p[2].to_le_bytes()); // z FLOAT64 at 2
        r[10..14].copy_from_slice(&(p[0] as f32).to_le_bytes()); // x FLOAT32 at 10
        r[14..22].copy_from_slice(&p[1].to_le_bytes()); // y FLOAT64 at 14
        r[22] = 200; // intensity UINT8 at 22 (ignored)
    }
    let half = std::f64::consts::FRAC_PI_4; // 90 degrees about +z
    let msg = json!({
        "data": base64::Engine::encode(&base64::engine::general_purpose::STANDARD, &data),
        "fields": [
            {"type": 1, "name": "intensity", "offset": 22},
            {"offset": 2, "name": "z", "type": 8},
            {"name": "y", "type": 8, "offset": 14},
            {"name": "x", "offset": 10, "type": 7}
        ],
        "point_stride": stride,
        "pose": {"orientation": {"w": half.cos(), "z": half.sin(), "y": 0.0, "x": 0.0},
                 "position": {"z": 1.0, "y": 20.0, "x": 10.0}},
        "frame_id": "map",
        "timestamp": {"nsec": 5, "sec": 1}
    });
    let mut w = LogWriter::in_memory().unwrap();
    w.raw_message(
        "/cloud",
        POINT_CLOUD_NAME,
        "jsonschema",
        POINT_CLOUD_SCHEMA.as_bytes(),
        "json",
        1_000_000_005,
        msg.to_string().as_bytes(),
    )
    .unwrap();
    let bytes = w.finish_to_vec().unwrap();
    let t = read_tracklet(&bytes, &ReadOptions::default()).unwrap();
    assert_eq!(t.scans.len(), 1);
    assert_eq!(t.scans[0].frame_id, "map");
    assert_eq!(t.scans[0].time_ns, 1_000_000_005);
    // Rotation by +90 degrees: (x, y) -> (-y, x), then + (10, 20, 1).
    let want = [
        [10.0 - 2.0, 20.0 + 1.0, 4.0],
        [10.0 - 0.25, 20.0 - 0.5, 11.0],
    ];
    for (g, w) in t.scans[0].points.iter().zip(want) {
        for k in 0..3 {
            assert!((g[k] - w[k]).abs() < 1e-5, "{g:?} vs {w:?}");
        }
    }
    assert_eq!(t.scans[0].points.len(), 2);
}

#[test]
fn integer_point_types_read_as_values() {
    // UINT8 x, INT16 y, INT32 z; stride 7.
    let mut data = Vec::new();
    for (x, y, z) in [(3u8, -7i16, 100_000i32), (255, 32767, -5)] {
        data.push(x);
        data.extend_from_slice(&y.to_le_bytes());
        data.extend_from_slice(&z.to_le_bytes());
    }
    let msg = json!({
        "timestamp": {"sec": 0, "nsec": 0}, "frame_id": "f",
        "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
        "point_stride": 7,
        "fields": [{"name": "x", "offset": 0, "type": 1}, {"name": "y", "offset": 1, "type": 4}, {"name": "z", "offset": 3, "type": 6}],
        "data": base64::Engine::encode(&base64::engine::general_purpose::STANDARD, &data),
    });
    let mut w = LogWriter::in_memory().unwrap();
    w.raw_message(
        "/c",
        POINT_CLOUD_NAME,
        "jsonschema",
        POINT_CLOUD_SCHEMA.as_bytes(),
        "json",
        3,
        msg.to_string().as_bytes(),
    )
    .unwrap();
    let t = read_tracklet(&w.finish_to_vec().unwrap(), &ReadOptions::default()).unwrap();
    assert_eq!(
        t.scans[0].points,
        vec![[3.0, -7.0, 100_000.0], [255.0, 32767.0, -5.0]]
    );
}
