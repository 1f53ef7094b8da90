//! The two readers, [`read_tracklet`] (whole file in memory) and the streaming [`LogReader`]
//! (what `track`, `batch`, `eval` and the Python bindings open files with), say the same thing
//! about the same bytes: the same tracklet, or the same error, word for word.

use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_log::{
    read_tracklet, read_tracklet_file, write_tracklet_to_vec, LogError, LogReader, ReadOptions,
    Scan, TrackBox, Tracklet,
};
use std::path::Path;

fn tracklet(n: usize) -> Tracklet {
    Tracklet {
        scans: (0..n as u64)
            .map(|k| Scan {
                time_ns: 10 + k,
                frame_id: "f".into(),
                points: (0..300).map(|i| [i as f32, k as f32, 0.5]).collect(),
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

fn streamed(bytes: &[u8]) -> Result<Tracklet, LogError> {
    LogReader::from_bytes(bytes, &ReadOptions::default()).and_then(LogReader::into_tracklet)
}

/// Both readers refuse `bytes` with the same one-line message (returned).
fn same_refusal(bytes: &[u8], what: &str) -> String {
    let a = read_tracklet(bytes, &ReadOptions::default()).unwrap_err();
    let b = streamed(bytes).unwrap_err();
    assert_eq!(a.to_string(), b.to_string(), "{what}");
    let s = a.to_string();
    assert!(!s.is_empty() && !s.contains('\n'), "{what}: {s:?}");
    s
}

#[test]
fn a_log_cut_anywhere_is_refused_alike() {
    let good = write_tracklet_to_vec(&tracklet(6)).unwrap();
    assert_eq!(
        streamed(&good).unwrap(),
        read_tracklet(&good, &ReadOptions::default()).unwrap()
    );
    let mut seen = std::collections::BTreeSet::new();
    // Every cut inside the first record and the header, then a stride through the file.
    let cuts = (0..64)
        .chain((64..good.len()).step_by(97))
        .chain([good.len() - 1]);
    for cut in cuts {
        seen.insert(same_refusal(
            &good[..cut],
            &format!("cut at {cut} of {}", good.len()),
        ));
    }
    // A cut inside a record says the record runs past the end, in both.
    assert!(
        seen.iter()
            .any(|s| s.starts_with("truncated MCAP file: a record (opcode 0x06) claims")),
        "{seen:#?}"
    );
}

#[test]
fn a_cut_file_names_the_file_in_both_paths() {
    let dir = tempfile::tempdir().unwrap();
    let good = write_tracklet_to_vec(&tracklet(4)).unwrap();
    let path = dir.path().join("cut.mcap");
    std::fs::write(&path, &good[..good.len() / 2]).unwrap();
    let a = read_tracklet_file(&path, &ReadOptions::default()).unwrap_err();
    let b = LogReader::open(&path, &ReadOptions::default()).unwrap_err();
    assert_eq!(a.to_string(), b.to_string());
    let bytes_err = read_tracklet(&good[..good.len() / 2], &ReadOptions::default()).unwrap_err();
    assert_eq!(
        a.to_string(),
        format!("{}: {bytes_err}", path.display()),
        "the file's error is the bytes' error, prefixed with the path"
    );
}

#[test]
fn the_committed_fuzz_findings_are_refused_alike() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fuzz-corpus");
    let mut n = 0;
    for target in ["mcap", "mcap-stream"] {
        let mut files: Vec<_> = std::fs::read_dir(root.join(target))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        for f in files {
            let bytes = std::fs::read(&f).unwrap();
            same_refusal(&bytes, &f.display().to_string());
            n += 1;
        }
    }
    assert!(n >= 5, "{n} committed cases");
}

// ---------------------------------------------------------------------------------------------
// Hand-made logs (records outside chunks, no summary, no CRCs): the record order is ours.

fn string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn rec(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

enum R<'a> {
    Schema(u16, &'a str),
    Channel(u16, u16, &'a str),
    /// A one-point foxglove.PointCloud on the channel, at the log time.
    Cloud(u16, u64),
}

fn log(records: &[R]) -> Vec<u8> {
    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
    let mut out = MAGIC.to_vec();
    let mut header = Vec::new();
    string(&mut header, "");
    string(&mut header, "hand-made");
    rec(&mut out, 0x01, &header);
    for r in records {
        let mut b = Vec::new();
        match *r {
            R::Schema(id, name) => {
                b.extend_from_slice(&id.to_le_bytes());
                string(&mut b, name);
                string(&mut b, "jsonschema");
                string(&mut b, "{}");
                rec(&mut out, 0x03, &b);
            }
            R::Channel(id, schema, topic) => {
                b.extend_from_slice(&id.to_le_bytes());
                b.extend_from_slice(&schema.to_le_bytes());
                string(&mut b, topic);
                string(&mut b, "json");
                b.extend_from_slice(&0u32.to_le_bytes());
                rec(&mut out, 0x04, &b);
            }
            R::Cloud(channel, t) => {
                b.extend_from_slice(&channel.to_le_bytes());
                b.extend_from_slice(&0u32.to_le_bytes());
                b.extend_from_slice(&t.to_le_bytes());
                b.extend_from_slice(&t.to_le_bytes());
                // x, y, z = 1, 2, 3 as f32.
                b.extend_from_slice(
                    br#"{"data":"AACAPwAAAEAAAEBA","fields":[{"name":"x","offset":0,"type":7},{"name":"y","offset":4,"type":7},{"name":"z","offset":8,"type":7}],"frame_id":"lidar","point_stride":12,"pose":{"orientation":{"w":1,"x":0,"y":0,"z":0},"position":{"x":0,"y":0,"z":0}}}"#,
                );
                rec(&mut out, 0x05, &b);
            }
        }
    }
    rec(&mut out, 0x0F, &0u32.to_le_bytes());
    rec(&mut out, 0x02, &[0u8; 20]);
    out.extend_from_slice(MAGIC);
    out
}

#[test]
fn a_schema_or_channel_defined_twice_as_two_things_is_refused_alike() {
    use R::*;
    let cloud = "foxglove.PointCloud";
    let fine = log(&[
        Schema(1, cloud),
        Channel(1, 1, "/p"),
        Cloud(1, 5),
        Schema(1, cloud),
    ]);
    let t = read_tracklet(&fine, &ReadOptions::default()).unwrap();
    assert_eq!(t.scans.len(), 1);
    assert_eq!(streamed(&fine).unwrap(), t);

    let two_schemas = log(&[
        Schema(1, cloud),
        Channel(1, 1, "/p"),
        Cloud(1, 5),
        Schema(1, "x.Y"),
    ]);
    assert_eq!(
        same_refusal(&two_schemas, "schema 1 twice"),
        r#"corrupted MCAP file: schema 1 is defined twice, as "foxglove.PointCloud" and as "x.Y""#
    );
    let two_channels = log(&[Schema(1, cloud), Channel(1, 1, "/p"), Channel(1, 1, "/q")]);
    assert!(same_refusal(&two_channels, "channel 1 twice")
        .starts_with(r#"corrupted MCAP file: channel 1 is defined twice, as "/p" (schema 1"#));
}

#[test]
fn a_channel_defined_before_its_schema_is_read_alike() {
    // The channel's first record names schema 1 before schema 1 is defined; a later copy of
    // the channel record (as a summary repeats it) then names a point-cloud channel. The
    // streaming reader must not have dropped the messages in between as of no use.
    use R::*;
    let late = log(&[
        Channel(1, 1, "/p"),
        Cloud(1, 5),
        Cloud(1, 6),
        Schema(1, "foxglove.PointCloud"),
        Channel(1, 1, "/p"),
    ]);
    let t = read_tracklet(&late, &ReadOptions::default()).unwrap();
    assert_eq!(t.scans.len(), 2);
    assert_eq!(t.scans[1].points, vec![[1.0, 2.0, 3.0]]);
    assert_eq!(streamed(&late).unwrap(), t);
}
