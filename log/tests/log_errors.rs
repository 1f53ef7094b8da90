//! Every way a log can be wrong gives its own one-line error.

use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_log::pipeline::{first_box, TrackError, TrackOptions};
use sdftrack_log::{
    read_tracklet, read_tracklet_file, write_tracklet_to_vec, LogError, LogWriter, ReadOptions,
    Scan, TrackBox, Tracklet, POINT_CLOUD_NAME, POINT_CLOUD_SCHEMA,
};
use serde_json::json;

fn tracklet(n: usize) -> Tracklet {
    Tracklet {
        scans: (0..n as u64)
            .map(|k| Scan {
                time_ns: 10 + k,
                frame_id: "f".into(),
                points: (0..40).map(|i| [i as f32, k as f32, 0.5]).collect(),
            })
            .collect(),
        boxes: (0..n)
            .map(|_| {
                vec![TrackBox {
                    track_id: "a".into(),
                    bbox: BoundingBox {
                        pose: Pose::default(),
                        l: 1.0,
                        w: 1.0,
                        h: 1.0,
                    },
                }]
            })
            .collect(),
        ..Default::default()
    }
}

fn read(bytes: &[u8]) -> Result<Tracklet, LogError> {
    read_tracklet(bytes, &ReadOptions::default())
}

fn one_line(e: &LogError) {
    let s = e.to_string();
    assert!(!s.is_empty() && !s.contains('\n'), "{s:?}");
}

#[test]
fn flipped_byte_is_a_crc_mismatch() {
    // Uncompressed chunks, so the message bytes are there to flip.
    let good =
        sdftrack_log::write_tracklet_to_vec_with(&tracklet(3), sdftrack_log::Compression::None)
            .unwrap();
    assert!(read(&good).is_ok());
    // Flip one base64 character inside a point cloud's data to another valid one, so only the
    // CRC can tell.
    let at = good.windows(8).position(|w| w == b"\"data\":\"").unwrap() + 20;
    let mut bad = good.clone();
    bad[at] = if bad[at] == b'A' { b'B' } else { b'A' };
    let err = read(&bad).unwrap_err();
    assert!(matches!(err, LogError::CrcMismatch(_)), "{err}");
    one_line(&err);
}

#[test]
fn flipped_byte_in_the_summary_is_a_crc_mismatch() {
    let good = write_tracklet_to_vec(&tracklet(2)).unwrap();
    // The statistics record sits in the summary; its message count is a u64 we can bump.
    let mut bad = good.clone();
    let n = bad.len();
    // Footer: opcode, u64 len, summary_start u64, summary_offset_start u64, crc u32, magic.
    let summary_start =
        u64::from_le_bytes(bad[n - 8 - 20..n - 8 - 12].try_into().unwrap()) as usize;
    assert!(summary_start > 0 && summary_start < n);
    bad[summary_start + 20] ^= 0x01;
    let err = read(&bad).unwrap_err();
    assert!(matches!(err, LogError::CrcMismatch(_)), "{err}");
}

#[test]
fn truncated_files() {
    let good = write_tracklet_to_vec(&tracklet(3)).unwrap();
    for cut in [good.len() / 2, good.len() - 1, good.len() - 9, 9] {
        let err = read(&good[..cut]).unwrap_err();
        assert!(matches!(err, LogError::Truncated(_)), "cut at {cut}: {err}");
        one_line(&err);
    }
}

#[test]
fn not_mcap() {
    for bytes in [
        &b""[..],
        b"hello, this is text and not a log file",
        b"\x89MCA",
    ] {
        assert_eq!(read(bytes).unwrap_err(), LogError::NotMcap);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notes.txt");
    std::fs::write(&path, "x,y,z\n1,2,3\n").unwrap();
    let err = read_tracklet_file(&path, &ReadOptions::default()).unwrap_err();
    assert_eq!(err.root(), &LogError::NotMcap);
    assert!(
        err.to_string()
            .starts_with(&format!("{}: not an MCAP file", path.display())),
        "{err}"
    );
    let missing = dir.path().join("missing.mcap");
    let err = read_tracklet_file(&missing, &ReadOptions::default()).unwrap_err();
    assert!(matches!(err.root(), LogError::Io(_)), "{err}");
    assert!(err.to_string().starts_with(&missing.display().to_string()));
}

#[test]
fn no_point_cloud_channel() {
    let mut w = LogWriter::in_memory().unwrap();
    w.boxes("/b", 1, "f", &tracklet(1).boxes[0], [1.0; 4])
        .unwrap();
    assert_eq!(
        read(&w.finish_to_vec().unwrap()).unwrap_err(),
        LogError::NoPointCloud
    );
    // An object-frame shape alone is not a scan channel either.
    let mut w = LogWriter::in_memory().unwrap();
    w.point_cloud("/gt/shape", 1, "object", &[[0.0; 3]])
        .unwrap();
    assert_eq!(
        read(&w.finish_to_vec().unwrap()).unwrap_err(),
        LogError::NoPointCloud
    );
}

#[test]
fn two_point_cloud_candidates() {
    let mut w = LogWriter::in_memory().unwrap();
    w.point_cloud("/front", 1, "f", &[[1.0; 3]]).unwrap();
    w.point_cloud("/rear", 1, "f", &[[2.0; 3]]).unwrap();
    let bytes = w.finish_to_vec().unwrap();
    let err = read(&bytes).unwrap_err();
    assert_eq!(
        err,
        LogError::SeveralCandidates {
            what: "point-cloud",
            topics: vec!["/front".into(), "/rear".into()]
        }
    );
    let s = err.to_string();
    assert!(
        s.contains("/front") && s.contains("/rear") && s.contains("--points-topic"),
        "{s}"
    );
    let pick = ReadOptions {
        points_topic: Some("/rear".into()),
        ..Default::default()
    };
    assert_eq!(
        read_tracklet(&bytes, &pick).unwrap().scans[0].points,
        vec![[2.0; 3]]
    );
    let absent = ReadOptions {
        points_topic: Some("/top".into()),
        ..Default::default()
    };
    assert_eq!(
        read_tracklet(&bytes, &absent).unwrap_err(),
        LogError::TopicNotFound("/top".into())
    );
}

#[test]
fn two_box_candidates() {
    let t = tracklet(1);
    let mut w = LogWriter::in_memory().unwrap();
    w.point_cloud("/p", 10, "f", &t.scans[0].points).unwrap();
    w.boxes("/gt/boxes", 10, "f", &t.boxes[0], [1.0; 4])
        .unwrap();
    w.boxes("/sdftrack/boxes", 10, "f", &t.boxes[0], [1.0; 4])
        .unwrap();
    // A SceneUpdate channel without cubes (a mesh) is not a candidate.
    w.indexed_mesh(
        "/sdftrack/shape",
        10,
        "f",
        "s",
        Pose::default(),
        &[[0.0; 3]; 3],
        &[[0, 1, 2]],
        [1.0; 4],
        false,
    )
    .unwrap();
    let bytes = w.finish_to_vec().unwrap();
    let err = read(&bytes).unwrap_err();
    assert_eq!(
        err,
        LogError::SeveralCandidates {
            what: "box",
            topics: vec!["/gt/boxes".into(), "/sdftrack/boxes".into()]
        }
    );
    assert!(err.to_string().contains("--boxes-topic"));
    let pick = ReadOptions {
        boxes_topic: Some("/gt/boxes".into()),
        ..Default::default()
    };
    assert_eq!(read_tracklet(&bytes, &pick).unwrap().boxes[0].len(), 1);
}

fn cloud_with_field_type(ty: serde_json::Value) -> Vec<u8> {
    let msg = json!({
        "timestamp": {"sec": 0, "nsec": 0}, "frame_id": "f",
        "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
        "point_stride": 12,
        "fields": [{"name": "x", "offset": 0, "type": 7}, {"name": "y", "offset": 4, "type": ty}, {"name": "z", "offset": 8, "type": 7}],
        "data": "AAAAAAAAAAAAAAAA",
    });
    let mut w = LogWriter::in_memory().unwrap();
    w.raw_message(
        "/c",
        POINT_CLOUD_NAME,
        "jsonschema",
        POINT_CLOUD_SCHEMA.as_bytes(),
        "json",
        4,
        msg.to_string().as_bytes(),
    )
    .unwrap();
    w.finish_to_vec().unwrap()
}

#[test]
fn unsupported_field_type() {
    assert!(read(&cloud_with_field_type(json!(7))).is_ok());
    for ty in [json!(0), json!(9), json!("float")] {
        let err = read(&cloud_with_field_type(ty.clone())).unwrap_err();
        match &err {
            LogError::UnsupportedFieldType {
                topic,
                field,
                ty: t,
            } => {
                assert_eq!((topic.as_str(), field.as_str()), ("/c", "y"));
                assert!(t.contains(&ty.to_string()), "{t}");
            }
            e => panic!("{e}"),
        }
        one_line(&err);
    }
}

#[test]
fn missing_first_boxes() {
    // An object that enters after the first scan reads, and is tracked from its first box.
    let mut t = tracklet(3);
    t.boxes[0].clear();
    let bytes = write_tracklet_to_vec(&t).unwrap();
    let back = read(&bytes).unwrap();
    assert!(back.boxes[0].is_empty() && !back.boxes[1].is_empty());
    let span = sdftrack_log::pipeline::track_span(&back, &TrackOptions::default()).unwrap();
    assert_eq!(span.scans, 1..3);
    // A track id that no scan has.
    let bytes = write_tracklet_to_vec(&tracklet(2)).unwrap();
    let opts = ReadOptions {
        track_id: Some("zz".into()),
        ..Default::default()
    };
    let err = read_tracklet(&bytes, &opts).unwrap_err();
    assert!(
        matches!(&err, LogError::NoFirstBoxes { topic, log_time: 10 } if topic.contains("zz")),
        "{err}"
    );
    // No box channel at all: the scans read, and the first box's pick says what is missing.
    let mut t = tracklet(2);
    t.boxes = vec![vec![], vec![]];
    let back = read(&write_tracklet_to_vec(&t).unwrap()).unwrap();
    assert_eq!(back.scans.len(), 2);
    let err = first_box(&back, &TrackOptions::default()).unwrap_err();
    assert!(matches!(err, TrackError::NoFirstBox), "{err}");
    let ok = read(&write_tracklet_to_vec(&tracklet(2)).unwrap()).unwrap();
    let named = TrackOptions {
        track_id: Some("a".into()),
        ..TrackOptions::default()
    };
    assert_eq!(first_box(&ok, &named).unwrap().0, "a");
}

#[test]
fn bad_messages_name_topic_and_time() {
    let mut w = LogWriter::in_memory().unwrap();
    w.raw_message(
        "/c",
        POINT_CLOUD_NAME,
        "jsonschema",
        POINT_CLOUD_SCHEMA.as_bytes(),
        "json",
        77,
        b"{not json",
    )
    .unwrap();
    let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
    assert!(
        matches!(&err, LogError::BadMessage { topic, log_time: 77, .. } if topic == "/c"),
        "{err}"
    );
    assert!(err.to_string().contains("/c") && err.to_string().contains("77"));
    // Data shorter than the stride says.
    let msg = json!({
        "timestamp": {"sec": 0, "nsec": 0}, "frame_id": "f",
        "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
        "point_stride": 12,
        "fields": [{"name": "x", "offset": 0, "type": 7}, {"name": "y", "offset": 4, "type": 7}, {"name": "z", "offset": 8, "type": 8}],
        "data": "AAAAAAAAAAAAAAAA",
    });
    let mut w = LogWriter::in_memory().unwrap();
    w.raw_message(
        "/c",
        POINT_CLOUD_NAME,
        "jsonschema",
        POINT_CLOUD_SCHEMA.as_bytes(),
        "json",
        5,
        msg.to_string().as_bytes(),
    )
    .unwrap();
    let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
    assert!(
        matches!(&err, LogError::BadMessage { log_time: 5, why, .. } if why.contains("stride")),
        "{err}"
    );
    // A bad box message.
    let t = tracklet(1);
    let mut w = LogWriter::in_memory().unwrap();
    w.point_cloud("/p", 10, "f", &t.scans[0].points).unwrap();
    w.raw_message(
        "/b",
        "foxglove.SceneUpdate",
        "jsonschema",
        b"{}",
        "json",
        10,
        br#"{"deletions":[],"entities":[{"id":"a","cubes":[{"pose":{"position":{"x":1}}}]}]}"#,
    )
    .unwrap();
    let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
    assert!(
        matches!(&err, LogError::BadMessage { topic, log_time: 10, .. } if topic == "/b"),
        "{err}"
    );
}

#[test]
fn a_corrupted_record_length_in_a_complete_file_is_corruption_not_truncation() {
    let good = write_tracklet_to_vec(&tracklet(2)).unwrap();
    let n = good.len();
    let summary_start =
        u64::from_le_bytes(good[n - 8 - 20..n - 8 - 12].try_into().unwrap()) as usize;
    // The first summary record's u64 length (after its opcode) now runs past the end.
    let mut bad = good.clone();
    bad[summary_start + 1..summary_start + 9].copy_from_slice(&(u64::MAX / 4).to_le_bytes());
    let err = read(&bad).unwrap_err();
    assert!(matches!(err, LogError::Corrupted(_)), "{err}");
    one_line(&err);
    // A file cut short is still reported as truncated.
    let err = read(&bad[..n - 4]).unwrap_err();
    assert!(matches!(err, LogError::Truncated(_)), "{err}");
}

#[test]
fn a_foxglove_field_offset_near_u64_max_is_a_bad_message() {
    for offset in [u64::MAX, u64::MAX - 3] {
        let msg = json!({
            "timestamp": {"sec": 0, "nsec": 0}, "frame_id": "f",
            "point_stride": 12,
            "fields": [{"name": "x", "offset": offset, "type": 7}, {"name": "y", "offset": 4, "type": 7}],
            "data": "AAAAAAAAAAAAAAAA",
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
        let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
        assert!(
            matches!(&err, LogError::BadMessage { log_time: 3, why, .. } if why.contains("does not fit")),
            "{err}"
        );
    }
}

/// Boxes the tracker cannot start from are refused at the reader, naming scan and entity.
#[test]
fn boxes_from_the_log_are_checked_like_init() {
    for (l, yaw_quat, says) in [
        (0.0f64, [0.0, 0.0, 0.0, 1.0], "size x = 0"),
        (-1.0, [0.0, 0.0, 0.0, 1.0], "size x = -1"),
        (1e39, [0.0, 0.0, 0.0, 1.0], "not a finite f32"),
        (1.0, [0.0, 0.0, 0.0, 0.0], "not a rotation"),
    ] {
        let mut w = LogWriter::in_memory().unwrap();
        w.tracklet(&Tracklet {
            boxes: vec![],
            ..tracklet(2)
        })
        .unwrap();
        for (k, time) in [10u64, 11].into_iter().enumerate() {
            let size = if k == 1 { l } else { 1.0 };
            let q = if k == 1 {
                yaw_quat
            } else {
                [0.0, 0.0, 0.0, 1.0]
            };
            let update = json!({"deletions": [], "entities": [{"id": "a", "cubes": [{
                "pose": {"position": {"x": 0, "y": 0, "z": 0},
                         "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
                "size": {"x": size, "y": 1, "z": 1}}]}]});
            w.raw_message(
                "/gt/boxes",
                sdftrack_log::SCENE_UPDATE_NAME,
                "jsonschema",
                sdftrack_log::SCENE_UPDATE_SCHEMA.as_bytes(),
                "json",
                time,
                update.to_string().as_bytes(),
            )
            .unwrap();
        }
        let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
        let s = err.to_string();
        assert!(
            matches!(&err, LogError::BadMessage { log_time: 11, .. })
                && s.contains("scan 1")
                && s.contains("entity a")
                && s.contains(says),
            "{s}"
        );
    }
}

/// A full disk: the error names the output and carries the OS error.
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_names_the_file_and_the_os_error() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let mut w = LogWriter::to_file(full, "out.mcap").unwrap();
    let mut result = Ok(());
    for k in 0..200u64 {
        let pts: Vec<[f32; 3]> = (0..2000).map(|i| [i as f32, k as f32, 0.0]).collect();
        result = w.point_cloud("/p", k, "f", &pts);
        if result.is_err() {
            break;
        }
    }
    let err = result.and_then(|_| w.finish()).unwrap_err();
    let s = err.to_string();
    assert!(s.starts_with("out.mcap: "), "{s}");
    assert!(s.contains("No space left on device"), "{s}");
}

/// A record inside an uncompressed chunk whose length runs past the chunk: an error, never a
/// panic (the `mcap` crate's linear reader subtracted past zero here; chunks are now taken
/// apart by our own chunk code in both readers).
#[test]
fn a_record_running_past_its_chunk_is_an_error_not_a_panic() {
    let good = write_tracklet_to_vec(&tracklet(3)).unwrap();
    // The first record after the header is the first chunk: opcode, u64 length, then the
    // 40-byte header (no compression name) and its records.
    let header = 8 + 9 + u64::from_le_bytes(good[9..17].try_into().unwrap()) as usize;
    assert_eq!(good[header], 0x06);
    let records = header + 9 + 40;
    let records_len = u64::from_le_bytes(good[records - 8..records].try_into().unwrap());
    for extra in [1u64, 9, 1000] {
        let mut bad = good.clone();
        bad[records + 1..records + 9].copy_from_slice(&(records_len + extra).to_le_bytes());
        let err = read(&bad).unwrap_err();
        one_line(&err);
        let streamed = sdftrack_log::LogReader::from_bytes(&bad, &ReadOptions::default())
            .and_then(|r| r.into_tracklet())
            .unwrap_err();
        assert_eq!(
            std::mem::discriminant(&err),
            std::mem::discriminant(&streamed)
        );
    }
}
