//! ROS 2 `sensor_msgs/msg/PointCloud2` (CDR): FLOAT64, shuffled and extra fields, both byte
//! orders, through real files.

use sdftrack_log::{
    encode_pointcloud2, read_tracklet, read_tracklet_file, LogError, LogWriter, Numeric, Pc2Field,
    Pc2Layout, ReadOptions, Scan, Tracklet,
};

fn field(name: &str, offset: u32, ty: Numeric) -> Pc2Field {
    Pc2Field {
        name: name.into(),
        offset,
        ty,
    }
}

fn points(n: usize, k: f32) -> Vec<[f32; 3]> {
    (0..n)
        .map(|i| {
            [
                i as f32 * 0.37 - k,
                2.0 * k + i as f32 * 0.01,
                -1.5 + i as f32 * 0.125,
            ]
        })
        .collect()
}

/// FLOAT64 x/y/z listed out of order, intensity and ring fields in between, padding.
fn shuffled_f64(data_be: bool, cdr_be: bool) -> Pc2Layout {
    Pc2Layout {
        fields: vec![
            field("intensity", 0, Numeric::F32),
            field("z", 28, Numeric::F64),
            field("ring", 4, Numeric::U16),
            field("x", 8, Numeric::F64),
            field("t", 36, Numeric::U32),
            field("y", 16, Numeric::F64),
        ],
        point_step: 44,
        data_big_endian: data_be,
        cdr_big_endian: cdr_be,
    }
}

fn roundtrip(layout: &Pc2Layout) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ros.mcap");
    let mut w = LogWriter::create(&path).unwrap();
    let mut want = Vec::new();
    for k in 0..3u64 {
        let time = 1_600_000_000_000_000_000 + k * 100_000_000;
        let p = points(20 + k as usize, k as f32);
        w.pointcloud2(
            "/velodyne_points",
            time,
            &encode_pointcloud2(time, "velodyne", &p, layout).unwrap(),
        )
        .unwrap();
        want.push(Scan {
            time_ns: time,
            frame_id: "velodyne".into(),
            points: p,
        });
    }
    w.finish().unwrap();
    let t = read_tracklet_file(&path, &ReadOptions::default()).unwrap();
    assert_eq!(
        t,
        Tracklet {
            scans: want,
            boxes: vec![vec![]; 3],
            ..Default::default()
        }
    );
}

#[test]
fn float32_default_layout() {
    roundtrip(&Pc2Layout::xyz_f32());
}

#[test]
fn float64_shuffled_fields_little_endian() {
    roundtrip(&shuffled_f64(false, false));
}

#[test]
fn float64_shuffled_fields_big_endian_data_and_cdr() {
    roundtrip(&shuffled_f64(true, true));
    roundtrip(&shuffled_f64(true, false));
}

#[test]
fn encoded_message_matches_the_cdr_layout() {
    let m = encode_pointcloud2(
        3_000_000_007,
        "ab",
        &[[1.0, 2.0, 3.0]],
        &Pc2Layout::xyz_f32(),
    )
    .unwrap();
    assert_eq!(&m[..4], &[0, 1, 0, 0]);
    assert_eq!(&m[4..8], &3i32.to_le_bytes());
    assert_eq!(&m[8..12], &7u32.to_le_bytes());
    assert_eq!(&m[12..16], &3u32.to_le_bytes()); // "ab\0"
    assert_eq!(&m[16..19], b"ab\0");
    // height at the next 4-aligned position (relative to byte 4): 19 -> 20.
    assert_eq!(&m[20..24], &1u32.to_le_bytes());
    assert_eq!(&m[24..28], &1u32.to_le_bytes());
    assert_eq!(&m[28..32], &3u32.to_le_bytes());
    assert_eq!(&m[32..36], &2u32.to_le_bytes()); // "x\0"
    assert_eq!(&m[36..38], b"x\0");
    assert_eq!(&m[40..44], &0u32.to_le_bytes()); // offset
    assert_eq!(m[44], 7); // FLOAT32
    assert_eq!(&m[48..52], &1u32.to_le_bytes()); // count
                                                 // Tail: data (12 bytes) then is_dense.
    assert_eq!(m[m.len() - 1], 1);
    assert_eq!(
        &m[m.len() - 13..m.len() - 1],
        &[
            1.0f32.to_le_bytes(),
            2.0f32.to_le_bytes(),
            3.0f32.to_le_bytes()
        ]
        .concat()[..]
    );
}

#[test]
fn unsupported_ros_datatype_for_x_is_reported() {
    let mut m = encode_pointcloud2(0, "f", &[[1.0, 2.0, 3.0]], &Pc2Layout::xyz_f32()).unwrap();
    // The x field's datatype byte (see the layout test above) becomes 9, not a ROS type.
    assert_eq!(m[44], 7);
    m[44] = 9;
    let mut w = LogWriter::in_memory().unwrap();
    w.pointcloud2("/pc2", 0, &m).unwrap();
    let err = read_tracklet(&w.finish_to_vec().unwrap(), &ReadOptions::default()).unwrap_err();
    match &err {
        LogError::UnsupportedFieldType { topic, field, ty } => {
            assert_eq!((topic.as_str(), field.as_str()), ("/pc2", "x"));
            assert!(ty.starts_with('9'), "{ty}");
        }
        e => panic!("wrong error {e}"),
    }
    assert!(err.to_string().contains("field x"), "{err}");
}

#[test]
fn truncated_cdr_is_a_bad_message() {
    let m = encode_pointcloud2(0, "f", &[[1.0, 2.0, 3.0]; 4], &Pc2Layout::xyz_f32()).unwrap();
    let mut w = LogWriter::in_memory().unwrap();
    w.pointcloud2("/pc2", 123, &m[..m.len() - 10]).unwrap();
    let err = read_tracklet(&w.finish_to_vec().unwrap(), &ReadOptions::default()).unwrap_err();
    assert!(
        matches!(&err, LogError::BadMessage { topic, log_time: 123, .. } if topic == "/pc2"),
        "{err}"
    );
}

#[test]
fn nan_points_are_dropped() {
    let p = [[1.0, 2.0, 3.0], [f32::NAN, 0.0, 0.0], [4.0, 5.0, 6.0]];
    let mut w = LogWriter::in_memory().unwrap();
    w.pointcloud2(
        "/pc2",
        5,
        &encode_pointcloud2(5, "f", &p, &shuffled_f64(false, false)).unwrap(),
    )
    .unwrap();
    let t = read_tracklet(&w.finish_to_vec().unwrap(), &ReadOptions::default()).unwrap();
    assert_eq!(t.scans[0].points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
}

#[test]
fn field_outside_point_step_is_refused_by_the_encoder() {
    let mut l = Pc2Layout::xyz_f32();
    l.point_step = 10;
    let err = encode_pointcloud2(0, "f", &[[0.0; 3]], &l).unwrap_err();
    assert!(
        matches!(&err, LogError::BadLayout(why) if why.contains("field z")),
        "{err}"
    );
}

/// Reads one CDR message as the only scan channel.
fn read_one(m: &[u8]) -> Result<Tracklet, LogError> {
    let mut w = LogWriter::in_memory().unwrap();
    w.pointcloud2("/pc2", 9, m).unwrap();
    read_tracklet(&w.finish_to_vec().unwrap(), &ReadOptions::default())
}

#[test]
fn data_beyond_width_times_height_is_an_error_not_dropped_points() {
    let p = points(5, 1.0);
    let mut m = encode_pointcloud2(0, "f", &p, &Pc2Layout::xyz_f32()).unwrap();
    assert_eq!(read_one(&m).unwrap().scans[0].points.len(), 5);
    // width (bytes 24..28 after the 4-byte header, the stamp and frame id "f") and row_step
    // (100..104, after the three fields, is_bigendian and point_step) say 4 points.
    assert_eq!(u32::from_le_bytes(m[24..28].try_into().unwrap()), 5);
    assert_eq!(u32::from_le_bytes(m[100..104].try_into().unwrap()), 60);
    m[24..28].copy_from_slice(&4u32.to_le_bytes());
    // A row longer than its points is padding, which ROS allows: still 4 points.
    assert_eq!(read_one(&m).unwrap().scans[0].points.len(), 4);
    m[100..104].copy_from_slice(&48u32.to_le_bytes());
    let err = read_one(&m).unwrap_err();
    assert!(
        matches!(&err, LogError::BadMessage { why, .. } if why.contains("data has 60 bytes")),
        "{err}"
    );
}

#[test]
fn a_coordinate_field_of_count_zero_is_named_as_such() {
    let mut m = encode_pointcloud2(0, "f", &[[1.0, 2.0, 3.0]], &Pc2Layout::xyz_f32()).unwrap();
    // The x field's count (after its name, offset and datatype) becomes 0.
    assert_eq!(u32::from_le_bytes(m[48..52].try_into().unwrap()), 1);
    m[48..52].copy_from_slice(&0u32.to_le_bytes());
    let err = read_one(&m).unwrap_err();
    assert!(
        matches!(&err, LogError::BadMessage { why, .. } if why.contains("field x has count 0")),
        "{err}"
    );
    assert!(!err.to_string().contains("unsupported type"), "{err}");
}

#[test]
fn a_field_offset_near_u32_max_is_an_error() {
    let mut m = encode_pointcloud2(0, "f", &[[1.0, 2.0, 3.0]], &Pc2Layout::xyz_f32()).unwrap();
    m[40..44].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = read_one(&m).unwrap_err();
    assert!(err.to_string().contains("does not fit"), "{err}");
}
