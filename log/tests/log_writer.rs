//! The writer: atomic file output, no partial files, in-memory output equal to file output.

use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_log::{
    write_tracklet_file, write_tracklet_to_vec, LogWriter, Scan, TrackBox, Tracklet,
};
use std::collections::BTreeMap;

fn sample() -> Tracklet {
    let scans = (0..3u64)
        .map(|k| Scan {
            time_ns: 1_000_000_000 + k * 100_000_000,
            frame_id: "velodyne".into(),
            points: (0..5).map(|i| [i as f32, k as f32 * 0.5, -0.25]).collect(),
        })
        .collect();
    let bbox = BoundingBox {
        pose: Pose {
            x: 5.0,
            y: 1.0,
            z: 0.8,
            yaw: 0.3,
        },
        l: 4.2,
        w: 1.8,
        h: 1.5,
    };
    let mut meta = BTreeMap::new();
    meta.insert("seed".to_string(), "7".to_string());
    let mut metadata = BTreeMap::new();
    metadata.insert("sim".to_string(), meta);
    Tracklet {
        scans,
        boxes: vec![
            vec![TrackBox {
                track_id: "car".into(),
                bbox,
            }],
            vec![],
            vec![],
        ],
        true_surface: Some(vec![[0.1, 0.2, 0.3], [-1.0, 0.0, 0.5]]),
        metadata,
    }
}

#[test]
fn file_output_equals_memory_output_and_leaves_no_temp() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    write_tracklet_file(&path, &sample()).unwrap();
    let file = std::fs::read(&path).unwrap();
    let mem = write_tracklet_to_vec(&sample()).unwrap();
    assert_eq!(file, mem);
    assert_eq!(&file[..8], b"\x89MCAP0\r\n");
    assert_eq!(&file[file.len() - 8..], b"\x89MCAP0\r\n");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("t.mcap")]);
}

#[test]
fn dropped_writer_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("unfinished.mcap");
    {
        let mut w = LogWriter::create(&path).unwrap();
        w.point_cloud("/p", 5, "f", &[[1.0, 2.0, 3.0]]).unwrap();
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "temp file while writing"
        );
        assert!(!path.exists());
    }
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn schema_conflict_on_a_topic_is_an_error() {
    let mut w = LogWriter::in_memory().unwrap();
    w.point_cloud("/a", 1, "f", &[]).unwrap();
    let err = w.boxes("/a", 2, "f", &[], [1.0; 4]).unwrap_err();
    assert!(err.to_string().contains("/a"), "{err}");
}

#[test]
fn missing_directory_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no_such_dir").join("x.mcap");
    let err = LogWriter::create(&path).unwrap_err();
    assert!(
        err.to_string().starts_with(&path.display().to_string()),
        "{err}"
    );
}

#[test]
fn finish_replaces_an_existing_file_and_an_unfinished_writer_leaves_it_alone() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.mcap");
    std::fs::write(&path, b"old contents").unwrap();
    {
        let mut w = LogWriter::create(&path).unwrap();
        w.point_cloud("/p", 1, "f", &[[0.0; 3]]).unwrap();
        // Dropped: the old file must be untouched.
    }
    assert_eq!(std::fs::read(&path).unwrap(), b"old contents");
    write_tracklet_file(&path, &sample()).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        write_tracklet_to_vec(&sample()).unwrap()
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn two_writers_to_one_path_use_separate_temp_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    let a = LogWriter::create(&path).unwrap();
    let b = LogWriter::create(&path).unwrap();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    a.finish().unwrap();
    b.finish().unwrap();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    assert!(path.exists());
}
