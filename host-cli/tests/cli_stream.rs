//! `sdftrack track` reads logs one scan at a time; `--whole-log` reads them into memory first
//! (the path before the streaming reader). Both must give the same bits: the same JSON lines
//! and the same output messages.

use sdftrack::log::{
    write_tracklet_file, LogWriter, Tracklet, GT_BOX_COLOR, POINT_CLOUD_NAME, POINT_CLOUD_SCHEMA,
    TOPIC_GT_BOXES, TOPIC_POINTS,
};
use sdftrack::sim::{simulate_frames, suite, SuiteKind};
use std::path::Path;
use std::process::{Command, Output};

fn sdftrack(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sdftrack"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run sdftrack")
}

fn ok(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

/// A simulated tracklet (the mini suite's first), cut to `frames` scans.
fn simulated(frames: usize) -> Tracklet {
    let spec = suite(SuiteKind::Mini, 1)
        .into_iter()
        .next()
        .expect("a mini tracklet");
    simulate_frames(&spec, frames).tracklet
}

/// Every message of an MCAP file as (topic, log time, bytes), sorted, and its metadata.
type Messages = Vec<(String, u64, Vec<u8>)>;
/// Metadata records as (name, sorted key/value pairs), sorted.
type Metadata = Vec<(String, Vec<(String, String)>)>;

fn messages(path: &Path) -> (Messages, Metadata) {
    let bytes = std::fs::read(path).unwrap();
    let mut m: Messages = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect();
    m.sort();
    let mut meta = Vec::new();
    for r in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(md) = r.unwrap() {
            meta.push((md.name, md.metadata.into_iter().collect()));
        }
    }
    meta.sort();
    (m, meta)
}

/// Tracks `input` both ways with `extra` flags; the JSON and the output logs must be equal.
fn same_both_ways(dir: &Path, input: &str, extra: &[&str]) -> String {
    let mut args = vec!["track", input, "-o", "s.mcap", "--json", "s.json"];
    args.extend_from_slice(extra);
    let log = ok(&sdftrack(&args, dir));
    let mut args = vec![
        "track",
        input,
        "-o",
        "w.mcap",
        "--json",
        "w.json",
        "--whole-log",
    ];
    args.extend_from_slice(extra);
    ok(&sdftrack(&args, dir));
    let s = std::fs::read_to_string(dir.join("s.json")).unwrap();
    let w = std::fs::read_to_string(dir.join("w.json")).unwrap();
    assert!(!s.is_empty());
    assert!(s == w, "the JSON lines differ ({extra:?})");
    let (sm, smeta) = messages(&dir.join("s.mcap"));
    let (wm, wmeta) = messages(&dir.join("w.mcap"));
    assert_eq!(sm.len(), wm.len(), "{extra:?}");
    assert!(sm == wm, "the output messages differ ({extra:?})");
    // The metadata agree but for the command line each records.
    let without_command = |meta: Metadata, flag: &str| -> Metadata {
        meta.into_iter()
            .map(|(name, kv)| {
                let kv = kv
                    .into_iter()
                    .filter(|(k, v)| {
                        let command = name == "sdftrack" && k == "command";
                        assert!(!command || v.contains(flag), "{v}");
                        !command
                    })
                    .collect();
                (name, kv)
            })
            .collect()
    };
    assert_eq!(
        without_command(smeta, "s.mcap"),
        without_command(wmeta, "--whole-log")
    );
    log
}

/// The same command on the same input writes the same bytes, whenever the mesher thread
/// finishes its meshes (each is written a fixed number of scans after its own).
#[test]
fn the_same_command_writes_the_same_bytes() {
    let dirs: Vec<_> = (0..3).map(|_| tempfile::tempdir().unwrap()).collect();
    let many = simulated(12);
    for extra in [&["--all-tracks"][..], &["--whole-log", "--ros2"][..]] {
        let mut outputs = Vec::new();
        for dir in &dirs {
            let d = dir.path();
            write_tracklet_file(d.join("in.mcap"), &many).unwrap();
            let mut args = vec!["track", "in.mcap", "-o", "out.mcap", "--json", "out.json"];
            args.extend_from_slice(extra);
            ok(&sdftrack(&args, d));
            outputs.push((
                std::fs::read(d.join("out.mcap")).unwrap(),
                std::fs::read(d.join("out.json")).unwrap(),
            ));
            std::fs::remove_file(d.join("out.mcap")).unwrap();
            std::fs::remove_file(d.join("out.json")).unwrap();
        }
        for o in &outputs[1..] {
            assert!(o.0 == outputs[0].0, "the output logs differ ({extra:?})");
            assert!(o.1 == outputs[0].1, "the JSON lines differ ({extra:?})");
        }
    }
}

#[test]
fn streaming_and_whole_log_tracking_give_the_same_bits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_tracklet_file(d.join("one.mcap"), &simulated(8)).unwrap();
    let log = same_both_ways(d, "one.mcap", &[]);
    assert!(log.contains("tracked \"target\": 8 frames"), "{log}");
    same_both_ways(d, "one.mcap", &["--copy-inputs", "--adapt-frames", "2"]);
    // The simulated scene boxes its parked and moving cars too: several tracks.
    let many = simulated(6);
    let ids: Vec<String> = many.boxes[0].iter().map(|b| b.track_id.clone()).collect();
    assert!(ids.len() >= 3, "{ids:?}");
    write_tracklet_file(d.join("many.mcap"), &many).unwrap();
    let log = same_both_ways(d, "many.mcap", &["--all-tracks", "--adapt-frames", "1"]);
    for id in &ids {
        assert!(
            log.contains(&format!("tracked \"{id}\": 6 frames")),
            "{log}"
        );
    }
    // The JSON lines of several tracks come track by track, frame by frame.
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(d.join("s.json"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let order: Vec<(String, u64)> = lines
        .iter()
        .map(|v| {
            (
                v["track_id"].as_str().unwrap().to_string(),
                v["frame"].as_u64().unwrap(),
            )
        })
        .collect();
    let mut expected = Vec::new();
    for id in &ids {
        for k in 0..6 {
            expected.push((id.clone(), k));
        }
    }
    assert_eq!(order, expected);
    // `--json -` prints the same lines, once the output is written.
    let o = sdftrack(&["track", "one.mcap", "-o", "x.mcap", "--json", "-"], d);
    ok(&o);
    same_both_ways(d, "one.mcap", &[]);
    assert_eq!(
        String::from_utf8(o.stdout).unwrap(),
        std::fs::read_to_string(d.join("s.json")).unwrap()
    );
}

#[test]
fn a_log_that_breaks_half_way_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let t = simulated(6);
    let mut w = LogWriter::create(d.join("broken.mcap")).unwrap();
    for (k, s) in t.scans.iter().enumerate() {
        if k == 4 {
            w.raw_message(
                TOPIC_POINTS,
                POINT_CLOUD_NAME,
                "jsonschema",
                POINT_CLOUD_SCHEMA.as_bytes(),
                "json",
                s.time_ns,
                b"{\"frame_id\": 3}",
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
    w.finish().unwrap();
    for extra in [&[][..], &["--whole-log"][..]] {
        let mut args = vec!["track", "broken.mcap", "-o", "out.mcap", "--json", "f.json"];
        args.extend_from_slice(extra);
        let o = sdftrack(&args, d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?}: {err}");
        let at = t.scans[4].time_ns.to_string();
        assert!(
            err.contains("broken.mcap") && err.contains(TOPIC_POINTS) && err.contains(&at),
            "{err}"
        );
        let mut left: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, vec!["broken.mcap".to_string()], "{extra:?}");
    }
}
