//! The streaming reader (`LogReader`) reads every log as the in-memory reader
//! (`read_tracklet`) does: the same tracklet from every layout (indexed, unindexed, chunks
//! without message indexes, messages outside chunks, zstd), the same order, and the same
//! refusal of damaged files.

use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_core::rng::SplitMix64;
use sdftrack_log::{
    boxes_json, point_cloud_json, read_tracklet, read_tracklet_file, write_tracklet_to_vec_with,
    Compression, LogError, LogReader, LogWriter, ReadOptions, Scan, TrackBox, Tracklet,
    GT_BOX_COLOR, OBJECT_FRAME, POINT_CLOUD_NAME, POINT_CLOUD_SCHEMA, SCENE_UPDATE_NAME,
    SCENE_UPDATE_SCHEMA, TOPIC_GT_BOXES, TOPIC_GT_SHAPE, TOPIC_POINTS,
};
use std::collections::BTreeMap;
use std::mem::discriminant;

mod common;
use common::{recompress, zstd};

/// An uncompressed log of `t`: the input of `recompress`, and bytes a test can damage.
fn write_tracklet_to_vec(t: &Tracklet) -> Result<Vec<u8>, LogError> {
    write_tracklet_to_vec_with(t, Compression::None)
}

/// `n` scans of `points` random points, two tracks boxed in every scan, a true shape and
/// metadata; times strictly increasing unless `times` is given.
fn tracklet(n: usize, points: usize, times: Option<&[u64]>) -> Tracklet {
    let mut rng = SplitMix64::new(11);
    let mut metadata = BTreeMap::new();
    metadata.insert(
        "sdftrack.sim".to_string(),
        BTreeMap::from([("seed".to_string(), "11".to_string())]),
    );
    Tracklet {
        scans: (0..n)
            .map(|k| Scan {
                time_ns: times.map_or(1_000 + 100 * k as u64, |t| t[k]),
                frame_id: "lidar".into(),
                points: (0..points)
                    .map(|_| {
                        [
                            rng.uniform(-30.0, 30.0),
                            rng.uniform(-30.0, 30.0),
                            rng.uniform(-2.0, 3.0),
                        ]
                    })
                    .collect(),
            })
            .collect(),
        boxes: (0..n)
            .map(|k| {
                ["target", "car1"]
                    .iter()
                    .enumerate()
                    .map(|(j, id)| TrackBox {
                        track_id: id.to_string(),
                        bbox: BoundingBox::new(
                            Pose::new(5.0 + k as f32, 3.0 * j as f32, 0.8, 0.1),
                            4.0,
                            1.8,
                            1.5,
                        ),
                    })
                    .collect()
            })
            .collect(),
        true_surface: Some(vec![[0.5, -0.25, 0.125]; 50]),
        metadata,
    }
}

/// Reads `bytes` with both readers: the in-memory reader's result, whether the streaming
/// reader used the index, and how they disagree (the same tracklet, or errors of the same
/// kind, is agreement).
fn compare(
    bytes: &[u8],
    opts: &ReadOptions,
) -> (Result<Tracklet, LogError>, Option<bool>, Option<String>) {
    let old = read_tracklet(bytes, opts);
    let mut indexed = None;
    let new = LogReader::from_bytes(bytes, opts).and_then(|r| {
        indexed = Some(r.is_indexed());
        r.into_tracklet()
    });
    let disagreement = match (&old, &new) {
        (Ok(a), Ok(b)) if a == b => None,
        (Ok(_), Ok(_)) => Some("the readers read different tracklets".to_string()),
        (Err(a), Err(b)) if discriminant(a) == discriminant(b) => None,
        _ => Some(format!(
            "in memory: {}; streaming: {}",
            old.as_ref().map_or_else(|e| e.to_string(), |_| "Ok".into()),
            new.as_ref().map_or_else(|e| e.to_string(), |_| "Ok".into())
        )),
    };
    (old, indexed, disagreement)
}

/// [`compare`], where the readers must agree.
fn both(bytes: &[u8], opts: &ReadOptions) -> (Result<Tracklet, LogError>, Option<bool>) {
    let (old, indexed, disagreement) = compare(bytes, opts);
    if let Some(d) = disagreement {
        panic!("{d}");
    }
    (old, indexed)
}

/// Writes `t` as `LogWriter::tracklet` does, through the `mcap` writer with `options`.
fn write_with(t: &Tracklet, options: mcap::WriteOptions) -> Vec<u8> {
    let mut w = options
        .create(std::io::Cursor::new(Vec::new()))
        .expect("writer");
    let cloud = w
        .add_schema(
            POINT_CLOUD_NAME,
            "jsonschema",
            POINT_CLOUD_SCHEMA.as_bytes(),
        )
        .unwrap();
    let scene = w
        .add_schema(
            SCENE_UPDATE_NAME,
            "jsonschema",
            SCENE_UPDATE_SCHEMA.as_bytes(),
        )
        .unwrap();
    let none = BTreeMap::new();
    let shape = w.add_channel(cloud, TOPIC_GT_SHAPE, "json", &none).unwrap();
    let points = w.add_channel(cloud, TOPIC_POINTS, "json", &none).unwrap();
    let boxes = w.add_channel(scene, TOPIC_GT_BOXES, "json", &none).unwrap();
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<_>, channel_id, log_time, v: serde_json::Value| {
        seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: seq,
            log_time,
            publish_time: log_time,
        };
        w.write_to_known_channel(&header, &serde_json::to_vec(&v).unwrap())
            .unwrap();
    };
    let t0 = t.scans.first().map_or(0, |s| s.time_ns);
    if let Some(s) = &t.true_surface {
        put(&mut w, shape, t0, point_cloud_json(t0, OBJECT_FRAME, s));
    }
    for (s, b) in t.scans.iter().zip(&t.boxes) {
        put(
            &mut w,
            points,
            s.time_ns,
            point_cloud_json(s.time_ns, &s.frame_id, &s.points),
        );
        put(
            &mut w,
            boxes,
            s.time_ns,
            boxes_json(s.time_ns, &s.frame_id, b, GT_BOX_COLOR),
        );
    }
    for (name, map) in &t.metadata {
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: map.clone(),
        })
        .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

fn base() -> mcap::WriteOptions {
    mcap::WriteOptions::new().compression(None)
}

#[test]
fn our_logs_are_read_from_the_index_as_the_in_memory_reader_reads_them() {
    // ~3 MB of scans: several chunks.
    let t = tracklet(40, 6000, None);
    let bytes = write_tracklet_to_vec(&t).unwrap();
    let (back, indexed) = both(&bytes, &ReadOptions::default());
    assert_eq!(back.unwrap(), t);
    assert_eq!(indexed, Some(true));
    let car = ReadOptions {
        track_id: Some("car1".into()),
        points_topic: Some(TOPIC_POINTS.into()),
        boxes_topic: Some(TOPIC_GT_BOXES.into()),
    };
    let (back, _) = both(&bytes, &car);
    assert!(back.unwrap().boxes.iter().all(|b| b.len() == 1));
    // Taken one at a time, then the rest at once.
    let mut r = LogReader::from_bytes(&bytes, &ReadOptions::default()).unwrap();
    assert_eq!((r.len(), r.points_topic()), (40, TOPIC_POINTS));
    assert_eq!(
        r.scan_times().collect::<Vec<_>>(),
        t.scans.iter().map(|s| s.time_ns).collect::<Vec<_>>()
    );
    assert_eq!(r.boxes(), t.boxes.as_slice());
    assert_eq!(r.true_surface(), t.true_surface.as_deref());
    assert_eq!(r.metadata(), &t.metadata);
    for k in 0..3 {
        assert_eq!(r.next_scan().unwrap().unwrap(), t.scans[k]);
    }
    let rest = r.into_tracklet().unwrap();
    assert_eq!(rest.scans, t.scans[3..]);
    assert_eq!(rest.boxes, t.boxes[3..]);
    // Our zstd (the default) and lz4 chunks, from the index too.
    for c in [Compression::Zstd, Compression::Lz4] {
        let packed = write_tracklet_to_vec_with(&t, c).unwrap();
        // Random coordinates: base64 text compresses, the bits in it barely.
        assert!(packed.len() < bytes.len(), "{c}: {}", packed.len());
        let (back, indexed) = both(&packed, &ReadOptions::default());
        assert_eq!(back.unwrap(), t, "{c}");
        assert_eq!(indexed, Some(true), "{c}");
    }
}

#[test]
fn every_layout_of_a_log_reads_the_same() {
    let t = tracklet(12, 3000, None);
    for (what, options, indexed) in [
        ("default", base(), true),
        ("small chunks", base().chunk_size(Some(50_000)), true),
        (
            "no message indexes",
            base().chunk_size(Some(50_000)).emit_message_indexes(false),
            true,
        ),
        // Nothing shows that the summary agrees with the data: read linearly.
        (
            "no CRCs",
            base()
                .calculate_chunk_crcs(false)
                .calculate_data_section_crc(false)
                .calculate_summary_section_crc(false),
            false,
        ),
        (
            "no summary CRC",
            base().calculate_summary_section_crc(false),
            false,
        ),
        ("messages outside chunks", base().use_chunks(false), false),
        ("no statistics", base().emit_statistics(false), false),
        ("no chunk index", base().emit_chunk_indexes(false), false),
        ("no summary", base().emit_summary_records(false), false),
        (
            "no metadata index",
            base().emit_metadata_indexes(false),
            false,
        ),
    ] {
        let bytes = write_with(&t, options);
        let (back, used_index) = both(&bytes, &ReadOptions::default());
        assert_eq!(back.unwrap(), t, "{what}");
        assert_eq!(used_index, Some(indexed), "{what}");
    }
    // zstd chunks, no summary (as a compressing recorder writes them).
    let packed = recompress(&write_tracklet_to_vec(&t).unwrap(), "zstd", zstd);
    let (back, used_index) = both(&packed, &ReadOptions::default());
    assert_eq!((back.unwrap(), used_index), (t.clone(), Some(false)));
    // lz4 frames of linked blocks with checksums, as other writers make them.
    let packed = recompress(&write_tracklet_to_vec(&t).unwrap(), "lz4", |r| {
        use lz4_flex::frame::{BlockMode, FrameEncoder, FrameInfo};
        use std::io::Write;
        let mut info = FrameInfo::new();
        info.block_mode = BlockMode::Linked;
        info.block_checksums = true;
        info.content_checksum = true;
        let mut e = FrameEncoder::with_frame_info(info, Vec::new());
        e.write_all(r).unwrap();
        e.finish().unwrap()
    });
    let (back, used_index) = both(&packed, &ReadOptions::default());
    assert_eq!((back.unwrap(), used_index), (t, Some(false)));
}

#[test]
fn log_time_order_and_ties_are_the_in_memory_readers() {
    // Out of order across chunks, and two scans at one time (the first in the file wins the
    // box; both are scans, in file order).
    let times = [30_000, 10_000, 20_000, 10_000, 5_000, 40_000];
    let mut t = tracklet(times.len(), 4000, Some(&times));
    t.scans[3].points.truncate(10);
    let bytes = write_with(&t, base().chunk_size(Some(60_000)));
    let (back, indexed) = both(&bytes, &ReadOptions::default());
    let back = back.unwrap();
    assert_eq!(indexed, Some(true));
    let order: Vec<u64> = back.scans.iter().map(|s| s.time_ns).collect();
    assert_eq!(order, vec![5_000, 10_000, 10_000, 20_000, 30_000, 40_000]);
    assert_eq!(back.scans[1].points, t.scans[1].points);
    assert_eq!(back.scans[2].points.len(), 10);
}

#[test]
fn damaged_logs_are_refused_as_the_in_memory_reader_refuses_them() {
    let good = write_tracklet_to_vec(&tracklet(6, 400, None)).unwrap();
    let unindexed = recompress(&good, "", |r| r.to_vec());
    let packed = recompress(&good, "zstd", zstd);
    let mut disagreements = Vec::new();
    for (name, file) in [
        ("indexed", &good),
        ("unindexed", &unindexed),
        ("zstd", &packed),
    ] {
        let n = file.len();
        // Cut short anywhere.
        for cut in (0..n).step_by(31).chain([n - 1, n - 8, n - 9, n - 30]) {
            let (r, _, d) = compare(&file[..cut], &ReadOptions::default());
            assert!(r.is_err(), "{name} cut at {cut}");
            disagreements.extend(d.map(|d| format!("{name} cut at {cut}: {d}")));
        }
        // One byte changed anywhere: the CRCs or the structure tell, never a panic.
        let mut rng = SplitMix64::new(5);
        for at in (0..n).step_by(13) {
            let mut bad = file.to_vec();
            bad[at] ^= 1 + (rng.below(255) as u8);
            let (_, _, d) = compare(&bad, &ReadOptions::default());
            disagreements.extend(d.map(|d| format!("{name} byte {at} of {n}: {d}")));
        }
    }
    assert!(disagreements.is_empty(), "{}", disagreements.join("\n"));
}

#[test]
fn a_scan_that_does_not_decode_is_reported_when_it_is_reached() {
    let t = tracklet(5, 100, None);
    let mut w = LogWriter::in_memory().unwrap();
    for (k, s) in t.scans.iter().enumerate() {
        if k == 3 {
            w.raw_message(
                TOPIC_POINTS,
                POINT_CLOUD_NAME,
                "jsonschema",
                POINT_CLOUD_SCHEMA.as_bytes(),
                "json",
                s.time_ns,
                b"{not json",
            )
            .unwrap();
        } else {
            w.point_cloud(TOPIC_POINTS, s.time_ns, &s.frame_id, &s.points)
                .unwrap();
        }
        w.boxes(
            TOPIC_GT_BOXES,
            s.time_ns,
            &s.frame_id,
            &t.boxes[k],
            GT_BOX_COLOR,
        )
        .unwrap();
    }
    let bytes = w.finish_to_vec().unwrap();
    let old = read_tracklet(&bytes, &ReadOptions::default()).unwrap_err();
    let mut r = LogReader::from_bytes(&bytes, &ReadOptions::default()).unwrap();
    for k in 0..3 {
        assert_eq!(r.next_scan().unwrap().unwrap(), t.scans[k]);
    }
    assert_eq!(r.next_scan().unwrap().unwrap_err(), old);
    assert!(
        matches!(&old, LogError::BadMessage { topic, log_time, .. } if topic == TOPIC_POINTS && *log_time == t.scans[3].time_ns),
        "{old}"
    );
    assert_eq!(r.next_scan().unwrap().unwrap(), t.scans[4]);
    assert!(r.next_scan().is_none());
}

#[test]
fn files_are_read_one_scan_at_a_time_and_errors_name_them() {
    let dir = tempfile::tempdir().unwrap();
    let t = tracklet(8, 2000, None);
    let path = dir.path().join("t.mcap");
    std::fs::write(&path, write_tracklet_to_vec(&t).unwrap()).unwrap();
    let r = LogReader::open(&path, &ReadOptions::default()).unwrap();
    assert!(r.is_indexed());
    assert_eq!(r.into_tracklet().unwrap(), t);
    let scans: Vec<Scan> = LogReader::open(&path, &ReadOptions::default())
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(scans, t.scans);
    assert_eq!(
        read_tracklet_file(&path, &ReadOptions::default()).unwrap(),
        t
    );

    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "x,y,z\n").unwrap();
    let err = LogReader::open(&text, &ReadOptions::default()).unwrap_err();
    assert_eq!(err.root(), &LogError::NotMcap);
    assert!(
        err.to_string().starts_with(&text.display().to_string()),
        "{err}"
    );
    let err =
        LogReader::open(dir.path().join("missing.mcap"), &ReadOptions::default()).unwrap_err();
    assert!(matches!(err.root(), LogError::Io(_)), "{err}");
    #[cfg(unix)]
    {
        let err = LogReader::open("/dev/zero", &ReadOptions::default()).unwrap_err();
        assert!(err.to_string().contains("not a regular file"), "{err}");
    }
    // A damaged chunk found only when its scan is read still names the file.
    let mut bytes = std::fs::read(&path).unwrap();
    let at = bytes.windows(8).rposition(|w| w == b"\"data\":\"").unwrap() + 40;
    bytes[at] = if bytes[at] == b'A' { b'B' } else { b'A' };
    std::fs::write(&path, &bytes).unwrap();
    let err = LogReader::open(&path, &ReadOptions::default())
        .and_then(|r| r.into_tracklet())
        .unwrap_err();
    assert!(matches!(err.root(), LogError::CrcMismatch(_)), "{err}");
    assert!(
        err.to_string().starts_with(&path.display().to_string()),
        "{err}"
    );
}
