//! End to end through the real binary: simulate the mini suite, track a tracklet, evaluate,
//! and the errors a user sees for bad input.

use std::path::Path;
use std::process::Command;

fn sdftrack(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sdftrack"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run sdftrack")
}

fn ok(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn simulate_track_and_eval_the_mini_suite() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&sdftrack(
        &["simulate", "--suite", "mini", "--output", "mini"],
        d,
    ));
    let mut logs: Vec<_> = std::fs::read_dir(d.join("mini"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    logs.sort();
    assert!(logs.len() >= 3, "{logs:?}");

    // track: the output log, the JSON lines, one per frame, with finite poses.
    let first = logs[0].to_string_lossy().into_owned();
    ok(&sdftrack(
        &["track", &first, "-o", "out.mcap", "--json", "frames.json"],
        d,
    ));
    assert!(d.join("out.mcap").exists());
    let text = std::fs::read_to_string(d.join("frames.json")).unwrap();
    let frames: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(frames.len() >= 10);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f["frame"], i);
        assert!(f["pose"]["x"].as_f64().unwrap().is_finite());
        assert_eq!(f["track_id"], "target");
    }
    let out = sdftrack::log::read_tracklet_file(
        d.join("out.mcap"),
        &sdftrack::log::ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(
        out.scans.len(),
        frames.len(),
        "one /sdftrack/object_points cloud per scan"
    );
    assert!(
        out.boxes
            .iter()
            .all(|b| b.len() == 1 && b[0].track_id == "target"),
        "one tracked box per scan"
    );
    // The metadata names the input (size, CRC-32 of the whole file), the model and settings.
    let meta = &out.metadata["sdftrack"];
    let input = std::fs::read(&logs[0]).unwrap();
    assert_eq!(meta["input"], "t000.mcap");
    assert_eq!(meta["input_bytes"], input.len().to_string());
    assert_eq!(
        meta["input_crc32"],
        format!("{:08x}", crc32fast::hash(&input))
    );
    assert_eq!(meta["model"], "shipped f32 model");
    assert_eq!(meta["setting.compression"], "zstd");
    assert!(meta["settings"].starts_with("TrackerConfig"));
    assert!(meta["command"].contains("frames.json"));
    // zstd chunks by default.
    let bytes = std::fs::read(d.join("out.mcap")).unwrap();
    assert!(bytes.windows(4).any(|w| w == b"zstd"));
    // The shape: in the object's own frame, following it, meshed at the first and last frames
    // and when it moved in between (not every frame); the object frame moves every frame.
    let mut shapes = Vec::new();
    let mut transforms = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/sdftrack/shape" => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let e = &v["entities"][0];
                assert_eq!(e["frame_id"], "sdftrack/target");
                assert_eq!(e["frame_locked"], true);
                assert!(!e["triangles"][0]["indices"].as_array().unwrap().is_empty());
                shapes.push(m.log_time);
            }
            "/sdftrack/transforms" => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(v["child_frame_id"], "sdftrack/target");
                transforms += 1;
            }
            _ => {}
        }
    }
    assert_eq!(transforms, frames.len());
    let times: Vec<u64> = frames
        .iter()
        .map(|f| f["time_ns"].as_u64().unwrap())
        .collect();
    assert!(
        shapes.len() >= 2 && shapes.len() < frames.len(),
        "{} shapes",
        shapes.len()
    );
    assert_eq!(shapes.first(), times.first());
    assert_eq!(shapes.last(), times.last());

    // eval: the JSON report has every group of every requested row.
    let report = ok(&sdftrack(
        &[
            "eval",
            "--suite",
            "mini",
            "--output",
            "eval",
            "--json",
            "-",
            "--only",
            "full (fast),baseline (standard ICP)",
        ],
        d,
    ));
    let v: serde_json::Value = serde_json::from_str(&report).unwrap();
    for row in ["full (fast)", "baseline (standard ICP)"] {
        for g in ["all", "easy", "medium", "hard"] {
            let s = &v["runs"][row][g];
            for k in [
                "success",
                "precision",
                "accuracy",
                "robustness",
                "fps",
                "iterations_per_frame",
            ] {
                let x = s[k].as_f64().unwrap_or(f64::NAN);
                assert!(x.is_finite() && x >= 0.0, "{row} {g} {k} = {x}");
            }
        }
    }
    assert!(v["runs"]["full (fast)"]["all"]["acd"].as_f64().is_some());
    for f in [
        "report.md",
        "report.json",
        "success.png",
        "precision.png",
        "distance.png",
    ] {
        assert!(d.join("eval").join(f).exists(), "{f}");
    }

    // quantize, then evaluate that int8 file: each tracklet has its own scores.
    let said = ok(&sdftrack(
        &["quantize", "--rounding", "nearest", "-o", "q.sdfm"],
        d,
    ));
    assert!(said.contains("68172 bytes"), "{said}");
    let report = ok(&sdftrack(
        &[
            "eval",
            "--suite",
            "mini",
            "--output",
            "eval_q",
            "--json",
            "-",
            "--only",
            "int8 model (fast)",
            "--int8-model",
            "q.sdfm",
        ],
        d,
    ));
    let v: serde_json::Value = serde_json::from_str(&report).unwrap();
    let per = v["runs"]["int8 model (fast)"]["per_tracklet"]
        .as_array()
        .expect("per-tracklet scores");
    assert_eq!(per.len(), logs.len());
    for (t, log) in per.iter().zip(logs.iter()) {
        let name = log.file_name().unwrap().to_str().unwrap();
        assert_eq!(t["name"].as_str(), Some(name));
        assert!(t["success"]
            .as_f64()
            .is_some_and(|x| (0.0..=100.0).contains(&x)));
    }
    // track takes the int8 file as its model and tracks with the int8 decoder.
    let log0 = logs[0].to_str().unwrap();
    ok(&sdftrack(
        &["track", log0, "-o", "q.mcap", "--model", "q.sdfm"],
        d,
    ));
    let q =
        sdftrack::log::read_tracklet_file(d.join("q.mcap"), &sdftrack::log::ReadOptions::default())
            .unwrap();
    assert_eq!(q.scans.len(), frames.len());
    // An f32 file where an int8 one is expected: the error names the file and the problem.
    std::fs::write(d.join("f32.sdfm"), sdftrack::model_io::DEFAULT_MODEL).unwrap();
    let out = sdftrack(
        &[
            "eval",
            "--suite",
            "mini",
            "--output",
            "eval_bad",
            "--int8-model",
            "f32.sdfm",
        ],
        d,
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("f32.sdfm"), "{err}");
    assert!(!d.join("eval_bad").exists(), "nothing written");
}

#[test]
fn bad_input_gives_one_line_errors_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("junk.mcap"), b"this is not an mcap file").unwrap();
    let out = sdftrack(&["track", "junk.mcap", "-o", "out.mcap"], d);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("junk.mcap"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!d.join("out.mcap").exists(), "no partial output");

    let out = sdftrack(&["track", "missing.mcap", "-o", "out.mcap"], d);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.mcap"));

    let out = sdftrack(
        &["track", "junk.mcap", "-o", "o.mcap", "--init", "1,2,3"],
        d,
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("7 values"));

    let out = sdftrack(&["eval", "--suite", "nowhere"], d);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nowhere"));
}
