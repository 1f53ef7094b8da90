//! Inputs found by `cargo xtask fuzz` (minimized), each once a panic or a wrong result of the
//! reader; now each is a one-line error.

use sdftrack_log::{
    read_tracklet, LogError, LogWriter, ReadOptions, POINT_CLOUD_NAME, POINT_CLOUD_SCHEMA,
    TOPIC_POINTS,
};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn read(bytes: &[u8]) -> Result<sdftrack_log::Tracklet, LogError> {
    read_tracklet(bytes, &ReadOptions::default())
}

fn one_line(e: &LogError) -> String {
    let s = e.to_string();
    assert!(!s.is_empty() && !s.contains('\n'), "{s:?}");
    s
}

/// A log whose only scan is `message` on a `foxglove.PointCloud` channel.
fn log_with_json_cloud(message: &[u8]) -> Vec<u8> {
    let mut w = LogWriter::in_memory().unwrap();
    w.raw_message(
        TOPIC_POINTS,
        POINT_CLOUD_NAME,
        "jsonschema",
        POINT_CLOUD_SCHEMA.as_bytes(),
        "json",
        1000,
        message,
    )
    .unwrap();
    w.finish_to_vec().unwrap()
}

#[test]
fn a_pose_that_moves_points_beyond_f32_is_an_error_not_an_infinite_point() {
    // pointcloud-json: the pose's x of 1e39 is a finite JSON number, but every point it moves
    // is infinite as the f32 the tracker gets.
    let message = br#"{"data":"OpkAwAKnsz9nQWE/","fields":[{"name":"y","offset":4,"type":7},{"name":"z","offset":8,"type":7}],"frame_id":"","point_stride":12,"pose":{"orientation":{"w":1,"x":0.0,"y":0.0,"z":0.0},"position":{"x":1e39,"y":0.0,"z":0.0}}}"#;
    let err = read(&log_with_json_cloud(message)).unwrap_err();
    let s = one_line(&err);
    assert!(
        s.contains("bad message on /lidar/points at log time 1000")
            && s.contains("point 0: x = 1e39 is beyond the range of f32"),
        "{s}"
    );
}

#[test]
fn a_pointcloud2_f64_coordinate_beyond_f32_is_an_error_not_an_infinite_point() {
    // pointcloud2: one point, FLOAT64 x, y, z, little endian; x = 1e39.
    let cdr: [u8; 133] = [
        0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x03, 0x00,
        0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x78, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x08,
        0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x79, 0x00, 0x00, 0x00,
        0x08, 0x00, 0x00, 0x00, 0x08, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00,
        0x00, 0x7a, 0x00, 0x00, 0x00, 0x10, 0x00, 0x00, 0x00, 0x08, 0x00, 0x00, 0x00, 0x01, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x18, 0x00, 0x00, 0x00, 0x18, 0x00, 0x00, 0x00, 0x18,
        0x00, 0x00, 0x00, 0x1d, 0x4a, 0x9c, 0xf4, 0x87, 0x82, 0x07, 0x48, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01,
    ];
    let mut w = LogWriter::in_memory().unwrap();
    w.pointcloud2(TOPIC_POINTS, 1000, &cdr).unwrap();
    let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
    let s = one_line(&err);
    assert!(
        s.contains("point 0: x = 1e39 is beyond the range of f32"),
        "{s}"
    );
    // The same point at 1e38 fits: the check is the f32 range, not a size limit.
    let mut fits = cdr;
    fits[108..116].copy_from_slice(&1e38f64.to_le_bytes());
    let mut w = LogWriter::in_memory().unwrap();
    w.pointcloud2(TOPIC_POINTS, 1000, &fits).unwrap();
    let t = read(&w.finish_to_vec().unwrap()).unwrap();
    assert_eq!(t.scans[0].points, vec![[1e38f32, 0.0, 0.0]]);
}

#[test]
fn a_record_claiming_u64_max_bytes_is_an_error_not_a_panic() {
    // mcap: 17 bytes, a header record whose length is u64::MAX (the length plus its 9-byte
    // prefix overflowed inside the mcap crate).
    let mut bytes = MAGIC.to_vec();
    bytes.push(0x01);
    bytes.extend_from_slice(&[0xFF; 8]);
    let err = read(&bytes).unwrap_err();
    let s = one_line(&err);
    assert!(
        matches!(err, LogError::Truncated(_))
            && s.contains("a record (opcode 0x01) claims 18446744073709551615 bytes, more than the file can hold"),
        "{s}"
    );
    // The same record in a file that ends with the end magic: corrupted, not cut short.
    bytes.extend_from_slice(MAGIC);
    let err = read(&bytes).unwrap_err();
    assert!(matches!(err, LogError::Corrupted(_)), "{err}");
    one_line(&err);
}

/// A file with one uncompressed chunk: its claimed records length, then `records`.
fn chunk_file(claimed: u64, records: &[u8]) -> Vec<u8> {
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes()); // message start time
    body.extend_from_slice(&0u64.to_le_bytes()); // message end time
    body.extend_from_slice(&claimed.to_le_bytes()); // uncompressed size
    body.extend_from_slice(&0u32.to_le_bytes()); // CRC (not computed)
    body.extend_from_slice(&0u32.to_le_bytes()); // compression ""
    body.extend_from_slice(&claimed.to_le_bytes()); // records length
    body.extend_from_slice(records);
    let mut f = MAGIC.to_vec();
    f.push(0x06);
    f.extend_from_slice(&(body.len() as u64).to_le_bytes());
    f.extend_from_slice(&body);
    f
}

#[test]
fn a_record_running_past_its_chunk_is_corruption_not_a_wrap_around() {
    // mcap: the chunk says its records take 8 bytes, the record inside takes 9 (the mcap
    // crate's count of what is left in the chunk went below zero).
    let inner = [0x05, 0, 0, 0, 0, 0, 0, 0, 0];
    let err = read(&chunk_file(8, &inner)).unwrap_err();
    let s = one_line(&err);
    assert!(
        s.contains("the chunk at byte 8: the record at byte 0 of its 8 record bytes runs past the chunk's end"),
        "{s}"
    );
    // A record inside a chunk that claims u64::MAX bytes (the length plus its prefix
    // overflowed).
    let mut huge = vec![0x05];
    huge.extend_from_slice(&[0xFF; 8]);
    let err = read(&chunk_file(64, &huge)).unwrap_err();
    assert!(
        one_line(&err).contains("runs past the chunk's end"),
        "{err}"
    );
    // The same chunk cut short by the end of the file: still the chunk's error, not a panic.
    let cut = chunk_file(1 << 20, &inner);
    let err = read(&cut[..cut.len() - 2]).unwrap_err();
    one_line(&err);
}

#[test]
fn a_newline_in_an_id_or_a_topic_is_escaped_so_the_error_stays_one_line() {
    // scene-update: an entity id that is a newline, and a cube without a pose.
    let message = br#"{"entities":[{"cubes":[{}],"id":"\n"}]}"#;
    let mut w = LogWriter::in_memory().unwrap();
    w.point_cloud(TOPIC_POINTS, 1000, "lidar", &[[1.0, 2.0, 0.5]])
        .unwrap();
    w.raw_message(
        "/gt/boxes",
        sdftrack_log::SCENE_UPDATE_NAME,
        "jsonschema",
        sdftrack_log::SCENE_UPDATE_SCHEMA.as_bytes(),
        "json",
        1000,
        message,
    )
    .unwrap();
    let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
    let s = one_line(&err);
    assert!(
        s.contains(r"box of scan 0: entity \n: cube missing field pose"),
        "{s}"
    );
    // Topics come from the file too.
    let mut w = LogWriter::in_memory().unwrap();
    for topic in ["/a\nb", "/c"] {
        w.point_cloud(topic, 1000, "lidar", &[[1.0, 2.0, 0.5]])
            .unwrap();
    }
    let err = read(&w.finish_to_vec().unwrap()).unwrap_err();
    assert!(one_line(&err).contains(r"(/a\nb, /c)"), "{err}");
}
