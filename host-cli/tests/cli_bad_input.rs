//! Bad input as a user would give it, through the real binary: the command refuses with one
//! line and exit code 2 (or flags what it cannot compute), and never loses a file.

use sdftrack::core::geometry::{BoundingBox, Pose};
use sdftrack::log::{write_tracklet_file, LogWriter, Scan, TrackBox, Tracklet};
use serde_json::json;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn sdftrack(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sdftrack"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run sdftrack")
}

/// Runs the binary under `ulimit -v` (KiB of address space), so a command that would
/// allocate without bound fails fast instead of taking the machine's memory.
fn sdftrack_limited(kib: u64, args: &[&str], dir: &Path) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_sdftrack"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run sdftrack under sh")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit code 1 (the input refused) and one line on stderr containing every one of `says`.
fn refused(o: &Output, says: &[&str]) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    for s in says {
        assert!(err.contains(s), "{s:?} not in {err}");
    }
    err
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", stderr(o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Points on the surface of a `l x w x h` box centred at `c` (a stand-in for a car).
fn box_points(c: [f32; 3], size: [f32; 3], n: usize, seed: u32) -> Vec<[f32; 3]> {
    (0..n as u32)
        .map(|i| {
            let k = i.wrapping_mul(2654435761).wrapping_add(seed);
            let u = (k % 1000) as f32 / 1000.0 - 0.5;
            let v = ((k / 1000) % 1000) as f32 / 1000.0 - 0.5;
            // Alternate between the two sides facing the sensor.
            if i % 2 == 0 {
                [c[0] - 0.5 * size[0], c[1] + u * size[1], c[2] + v * size[2]]
            } else {
                [c[0] + u * size[0], c[1] - 0.5 * size[1], c[2] + v * size[2]]
            }
        })
        .collect()
}

/// A log of `frames` scans with `tracks` objects side by side, each boxed in every scan.
fn synthetic(frames: usize, tracks: usize) -> Tracklet {
    let size = [4.2f32, 1.8, 1.5];
    let mut t = Tracklet::default();
    for f in 0..frames {
        let mut points = Vec::new();
        let mut boxes = Vec::new();
        for k in 0..tracks {
            let c = [10.0 + 0.3 * f as f32, 4.0 * k as f32, 0.75];
            points.extend(box_points(c, size, 300, (f * 31 + k) as u32));
            boxes.push(TrackBox {
                track_id: if k == 0 {
                    "target".into()
                } else {
                    format!("car{k}")
                },
                bbox: BoundingBox::new(Pose::new(c[0], c[1], c[2], 0.0), size[0], size[1], size[2]),
            });
        }
        t.scans.push(Scan {
            time_ns: 1_000 + f as u64 * 100_000_000,
            frame_id: "lidar".into(),
            points,
        });
        t.boxes.push(boxes);
    }
    t
}

fn write_log(dir: &Path, name: &str, frames: usize) -> std::path::PathBuf {
    let p = dir.join(name);
    write_tracklet_file(&p, &synthetic(frames, 1)).unwrap();
    p
}

/// Names in `dir` that start with a dot: temporaries or backups left behind.
fn hidden(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    v.sort();
    v
}

/// Item 1: an output onto the input, or two outputs onto one file.
#[test]
fn track_never_writes_over_its_input_or_another_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let a = write_log(d, "a.mcap", 3);
    let before = std::fs::read(&a).unwrap();
    refused(
        &sdftrack(&["track", "a.mcap", "-o", "a.mcap"], d),
        &["-o a.mcap", "same file as the input"],
    );
    refused(
        &sdftrack(
            &["track", "a.mcap", "-o", "out.mcap", "--json", "./a.mcap"],
            d,
        ),
        &["--json", "same file as the input"],
    );
    refused(
        &sdftrack(
            &["track", "a.mcap", "-o", "out.mcap", "--json", "out.mcap"],
            d,
        ),
        &["both name out.mcap"],
    );
    // The model file is an input too.
    std::fs::write(d.join("m.sdfm"), sdftrack::model_io::DEFAULT_MODEL).unwrap();
    refused(
        &sdftrack(&["track", "a.mcap", "-o", "m.sdfm", "--model", "m.sdfm"], d),
        &["same file as the input --model"],
    );
    assert_eq!(std::fs::read(&a).unwrap(), before, "input untouched");
    assert!(!d.join("out.mcap").exists());
    assert!(hidden(d).is_empty(), "{:?}", hidden(d));
    // quantize onto its own --model.
    refused(
        &sdftrack(&["quantize", "--model", "m.sdfm", "-o", "m.sdfm"], d),
        &["same file as the input --model"],
    );
    assert_eq!(
        std::fs::read(d.join("m.sdfm")).unwrap(),
        sdftrack::model_io::DEFAULT_MODEL
    );
}

/// Item 2: symbolic links, hard links, FIFOs (and devices) are never replaced.
#[cfg(unix)]
#[test]
fn track_refuses_links_and_special_files_as_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_log(d, "a.mcap", 3);
    std::fs::write(d.join("keep.mcap"), b"keep").unwrap();
    std::os::unix::fs::symlink("keep.mcap", d.join("sym.mcap")).unwrap();
    refused(
        &sdftrack(&["track", "a.mcap", "-o", "sym.mcap"], d),
        &["sym.mcap", "symbolic link"],
    );
    std::fs::hard_link(d.join("keep.mcap"), d.join("hard.mcap")).unwrap();
    refused(
        &sdftrack(&["track", "a.mcap", "-o", "hard.mcap"], d),
        &["hard.mcap", "hard links"],
    );
    let fifo = Command::new("mkfifo").arg(d.join("pipe")).status().unwrap();
    assert!(fifo.success());
    refused(
        &sdftrack(&["track", "a.mcap", "-o", "pipe"], d),
        &["pipe", "not a regular file"],
    );
    refused(
        &sdftrack(&["track", "a.mcap", "-o", "out.mcap", "--json", "pipe"], d),
        &["--json pipe", "not a regular file"],
    );
    let meta = std::fs::symlink_metadata(d.join("pipe")).unwrap();
    assert!(!meta.is_file(), "the FIFO is still a FIFO");
    assert!(std::fs::symlink_metadata(d.join("sym.mcap"))
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(std::fs::read(d.join("keep.mcap")).unwrap(), b"keep");
    assert!(!d.join("out.mcap").exists());
    assert!(hidden(d).is_empty(), "{:?}", hidden(d));
}

/// Smaller items: `-o -`, a folder that is not there, and path problems found before the
/// work: with a bad output path and a bad model, the output path is what is reported.
#[test]
fn output_paths_are_checked_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_log(d, "a.mcap", 3);
    refused(
        &sdftrack(&["track", "a.mcap", "-o", "-"], d),
        &["-o -", "must be a file"],
    );
    assert!(!d.join("-").exists());
    std::fs::write(d.join("bad.sdfm"), b"not a model").unwrap();
    refused(
        &sdftrack(
            &[
                "track",
                "a.mcap",
                "-o",
                "nowhere/out.mcap",
                "--model",
                "bad.sdfm",
            ],
            d,
        ),
        &["nowhere/out.mcap", "is not there"],
    );
    refused(
        &sdftrack(&["mesh", "-o", "nowhere/m.ply", "--model", "bad.sdfm"], d),
        &["nowhere/m.ply", "is not there"],
    );
}

/// Smaller item: a device or FIFO as an input is refused, not read until memory runs out.
#[test]
fn non_regular_inputs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    refused(
        &sdftrack_limited(2_000_000, &["track", "/dev/zero", "-o", "out.mcap"], d),
        &["/dev/zero", "not a regular file"],
    );
    write_log(d, "a.mcap", 2);
    refused(
        &sdftrack_limited(
            2_000_000,
            &["track", "a.mcap", "-o", "out.mcap", "--model", "/dev/zero"],
            d,
        ),
        &["--model /dev/zero", "not a regular file"],
    );
    assert!(!d.join("out.mcap").exists());
}

/// Item 4: threads that cannot be started are an error, not a panic at the first parallel
/// loop. The address-space limit leaves room for the program but not 1000 thread stacks.
#[test]
fn threads_that_cannot_start_are_a_clean_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = sdftrack_limited(
        600_000,
        &[
            "--threads",
            "1000",
            "mesh",
            "--resolution",
            "8",
            "-o",
            "m.ply",
        ],
        d,
    );
    // Refused before any thread starts (a thread stopped by the limit after its stack was
    // mapped would abort inside the standard library).
    refused(
        &o,
        &[
            "--threads 1000",
            "cannot start the worker threads",
            "no room for 1000 thread stacks",
        ],
    );
    assert!(!d.join("m.ply").exists());
    // Within the limits the same command works.
    ok(&sdftrack(
        &["--threads", "2", "mesh", "--resolution", "8", "-o", "m.ply"],
        d,
    ));
    assert!(d.join("m.ply").exists());
}

/// Item 5: a resolution that cannot be allocated (or overflows) is refused up front.
#[test]
fn mesh_resolution_is_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for r in ["100000", "18446744073709551615", "0"] {
        let o = sdftrack_limited(2_000_000, &["mesh", "--resolution", r, "-o", "m.ply"], d);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("1 to 512"), "{}", stderr(&o));
    }
    assert!(!d.join("m.ply").exists());
}

/// Items 6 and 7: boxes from the log that cannot be tracked are refused, naming scan and
/// entity; a first box with no point nearby gives a warning.
#[test]
fn untrackable_boxes_from_the_log_are_refused_or_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (name, size, q, says) in [
        ("huge.mcap", 1e39, [0.0, 0.0, 0.0, 1.0], "not a finite f32"),
        ("zero.mcap", 0.0, [0.0, 0.0, 0.0, 1.0], "size x = 0"),
        ("quat.mcap", 4.0, [0.0, 0.0, 0.0, 0.0], "not a rotation"),
    ] {
        let t = synthetic(2, 1);
        let mut w = LogWriter::create(d.join(name)).unwrap();
        for s in &t.scans {
            w.point_cloud("/lidar/points", s.time_ns, &s.frame_id, &s.points)
                .unwrap();
            let update = json!({"deletions": [], "entities": [{"id": "target", "cubes": [{
                "pose": {"position": {"x": 10.0, "y": 0.0, "z": 0.75},
                         "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
                "size": {"x": size, "y": 1.8, "z": 1.5}}]}]});
            w.raw_message(
                "/gt/boxes",
                sdftrack::log::SCENE_UPDATE_NAME,
                "jsonschema",
                sdftrack::log::SCENE_UPDATE_SCHEMA.as_bytes(),
                "json",
                s.time_ns,
                update.to_string().as_bytes(),
            )
            .unwrap();
        }
        w.finish().unwrap();
        refused(
            &sdftrack(&["track", name, "-o", "out.mcap", "--json", "f.json"], d),
            &[name, "scan 0", "entity target", says],
        );
        assert!(!d.join("out.mcap").exists() && !d.join("f.json").exists());
    }
    // A first box far from every point: tracked, but the user is told.
    let mut t = synthetic(3, 1);
    for b in &mut t.boxes {
        b[0].bbox.pose.x += 200.0;
    }
    write_tracklet_file(d.join("far.mcap"), &t).unwrap();
    let o = sdftrack(&["track", "far.mcap", "-o", "out.mcap"], d);
    ok(&o);
    let err = stderr(&o);
    assert!(
        err.contains("warning") && err.contains("holds no point of the first scan"),
        "{err}"
    );
    assert!(hidden(d).is_empty(), "{:?}", hidden(d));
}

/// Item 6: a model whose outputs overflow: frames are flagged NonFinite, never written as
/// null, and the output log stays readable.
#[test]
fn non_finite_results_are_flagged_not_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_log(d, "a.mcap", 3);
    let mut m = sdftrack::model_io::parse_model(sdftrack::model_io::DEFAULT_MODEL).unwrap();
    for w in m.w5.iter_mut() {
        *w = if *w >= 0.0 { 3e38 } else { -3e38 };
    }
    let blob = sdftrack::model_io::encode_model(&m).unwrap();
    std::fs::write(d.join("huge.sdfm"), blob).unwrap();
    let o = sdftrack(
        &[
            "track",
            "a.mcap",
            "-o",
            "out.mcap",
            "--json",
            "f.json",
            "--model",
            "huge.sdfm",
        ],
        d,
    );
    ok(&o);
    let text = std::fs::read_to_string(d.join("f.json")).unwrap();
    assert!(!text.contains("null"), "{text}");
    let mut flagged = 0;
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if v["health"] == "NonFinite" {
            flagged += 1;
            assert!(
                v["non_finite"].as_array().is_some_and(|a| !a.is_empty()),
                "{v}"
            );
        }
    }
    assert!(flagged > 0, "{text}");
    assert!(stderr(&o).contains("non-finite"), "{}", stderr(&o));
    // The output log reads back, and no message carries a null (a non-finite number).
    sdftrack::log::read_tracklet_file(d.join("out.mcap"), &Default::default()).unwrap();
    let bytes = std::fs::read(d.join("out.mcap")).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        assert!(!has_null(&v), "{}: {v}", m.channel.topic);
    }
}

fn has_null(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Null => true,
        serde_json::Value::Array(a) => a.iter().any(has_null),
        serde_json::Value::Object(o) => o.values().any(has_null),
        _ => false,
    }
}

/// Item 9: many tracks: the output stays proportionate (indexed meshes, each vertex once).
#[test]
fn all_tracks_output_stays_proportionate() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (frames, tracks) = (3, 12);
    write_tracklet_file(d.join("many.mcap"), &synthetic(frames, tracks)).unwrap();
    ok(&sdftrack(
        &["track", "many.mcap", "-o", "out.mcap", "--all-tracks"],
        d,
    ));
    let size = std::fs::metadata(d.join("out.mcap")).unwrap().len();
    let per = size / (frames * tracks) as u64;
    // The log's mesh of a car (resolution 20) has ~6000 vertices and ~12000 triangles: 2.2 MB
    // a frame and track with every triangle's corners repeated, under 450 KB indexed.
    assert!(per < 450_000, "{per} bytes a frame and track");
    let back = sdftrack::log::read_tracklet_file(d.join("out.mcap"), &Default::default()).unwrap();
    assert!(back.boxes.iter().all(|b| b.len() == tracks));
    // Past the output budget the command refuses before it tracks, saying how to shrink it.
    let err = refused(
        &sdftrack(
            &[
                "track",
                "many.mcap",
                "-o",
                "big.mcap",
                "--all-tracks",
                "--max-output-mb",
                "5",
            ],
            d,
        ),
        &["would write about", "--adapt-frames"],
    );
    assert!(!err.contains("tracked"), "{err}");
    assert!(!d.join("big.mcap").exists());
    assert!(hidden(d).is_empty(), "{:?}", hidden(d));
    // With the shape adapted in the first frame only, one mesh per track: it fits.
    ok(&sdftrack(
        &[
            "track",
            "many.mcap",
            "-o",
            "small.mcap",
            "--all-tracks",
            "--max-output-mb",
            "8",
            "--adapt-frames",
            "0",
        ],
        d,
    ));
}

/// Item 10: `simulate` into a folder that is not empty is refused; nothing there changes.
#[test]
fn simulate_refuses_a_used_folder() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("suite")).unwrap();
    std::fs::write(d.join("suite/t009.mcap"), b"stale").unwrap();
    refused(
        // `--out`, the former name of `--output`, still works.
        &sdftrack(&["simulate", "--suite", "mini", "--out", "suite"], d),
        &["suite", "not empty"],
    );
    assert_eq!(std::fs::read_dir(d.join("suite")).unwrap().count(), 1);
}

/// Item 11: SIGTERM and SIGINT in the middle of `track` leave no temporary file and no
/// output, and the exit status says which signal.
#[cfg(unix)]
#[test]
fn an_interrupted_track_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Long enough to be interrupted while it tracks.
    write_log(d, "a.mcap", 400);
    for (sig, code) in [("TERM", 143), ("INT", 130)] {
        let child = Command::new(env!("CARGO_BIN_EXE_sdftrack"))
            .args(["track", "a.mcap", "-o", "out.mcap", "--json", "f.json"])
            .current_dir(d)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The temporaries exist from the start (the paths are checked before the work).
        let start = Instant::now();
        while hidden(d).len() < 2 {
            assert!(start.elapsed() < Duration::from_secs(60), "no temporaries");
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(300));
        let killed = Command::new("kill")
            .args([format!("-{sig}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(code), "{}", stderr(&out));
        assert!(stderr(&out).contains("interrupted"), "{}", stderr(&out));
        assert!(hidden(d).is_empty(), "{sig}: {:?}", hidden(d));
        assert!(!d.join("out.mcap").exists() && !d.join("f.json").exists());
    }
}

/// Item 3 for `train`: `-o` is checked like `track`'s outputs before any training: not the
/// `--resume` input, not the `--checkpoint` (the model would overwrite the checkpoint), not a
/// link or special file, its folder there; and the checkpoint is checked the same way.
#[cfg(unix)]
#[test]
fn train_outputs_are_checked_before_any_training() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("ck.bin"), b"a checkpoint").unwrap();
    let started = Instant::now();
    refused(
        &sdftrack(
            &["train", "--quick", "-o", "ck.bin", "--resume", "ck.bin"],
            d,
        ),
        &["-o ck.bin", "same file as the input --resume"],
    );
    refused(
        &sdftrack(
            &["train", "--quick", "-o", "x.sdfm", "--checkpoint", "x.sdfm"],
            d,
        ),
        &["both name x.sdfm"],
    );
    assert!(!d.join("x.sdfm").exists());
    let fifo = Command::new("mkfifo").arg(d.join("pipe")).status().unwrap();
    assert!(fifo.success());
    refused(
        &sdftrack(&["train", "--quick", "-o", "pipe"], d),
        &["-o pipe", "not a regular file"],
    );
    refused(
        &sdftrack(
            &["train", "--quick", "-o", "m.sdfm", "--checkpoint", "pipe"],
            d,
        ),
        &["--checkpoint pipe", "not a regular file"],
    );
    std::os::unix::fs::symlink("ck.bin", d.join("sym.sdfm")).unwrap();
    refused(
        &sdftrack(&["train", "--quick", "-o", "sym.sdfm"], d),
        &["sym.sdfm", "symbolic link"],
    );
    refused(
        &sdftrack(&["train", "--quick", "-o", "nowhere/m.sdfm"], d),
        &["nowhere/m.sdfm", "is not there"],
    );
    // All refused before any training started (a quick run takes seconds).
    assert!(started.elapsed() < Duration::from_secs(20));
    assert!(std::fs::symlink_metadata(d.join("pipe"))
        .unwrap()
        .file_type()
        .is_fifo());
    assert_eq!(std::fs::read(d.join("ck.bin")).unwrap(), b"a checkpoint");
    assert!(hidden(d).is_empty(), "{:?}", hidden(d));
}

/// Item 3 for `eval`: the report files in `--output` are checked before any tracking and
/// written all or none; a failing run leaves no folder it created.
#[cfg(unix)]
#[test]
fn eval_outputs_are_checked_before_any_work_and_written_all_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("suite")).unwrap();
    write_log(&d.join("suite"), "t000.mcap", 4);
    let input = std::fs::read(d.join("suite/t000.mcap")).unwrap();
    let eval = |out: &str| {
        sdftrack(
            &[
                "eval",
                "--suite",
                "suite",
                "--output",
                out,
                "--only",
                "full (fast)",
                "--no-shape",
            ],
            d,
        )
    };
    // A report file that is a link to an input, a FIFO, a folder: refused before any row ran.
    std::fs::create_dir(d.join("out")).unwrap();
    std::os::unix::fs::symlink("../suite/t000.mcap", d.join("out/report.json")).unwrap();
    let err = refused(&eval("out"), &["out/report.json", "symbolic link"]);
    assert!(!err.contains("row"), "{err}");
    std::fs::remove_file(d.join("out/report.json")).unwrap();
    let fifo = Command::new("mkfifo")
        .arg(d.join("out/success.png"))
        .status()
        .unwrap();
    assert!(fifo.success());
    refused(&eval("out"), &["out/success.png", "not a regular file"]);
    std::fs::remove_file(d.join("out/success.png")).unwrap();
    std::fs::create_dir(d.join("out/report.md")).unwrap();
    refused(&eval("out"), &["out/report.md", "is a directory"]);
    assert_eq!(std::fs::read(d.join("suite/t000.mcap")).unwrap(), input);
    assert!(!d.join("out/report.json").exists());
    // `--output` naming a file, or inside a file.
    std::fs::write(d.join("notes.txt"), b"notes").unwrap();
    refused(&eval("notes.txt"), &["notes.txt", "is not a folder"]);
    assert_eq!(std::fs::read(d.join("notes.txt")).unwrap(), b"notes");
    // A run that fails after the checks (a bad --int8-model) leaves no folder behind.
    std::fs::write(d.join("bad.sdfm"), b"not a model").unwrap();
    let o = sdftrack(
        &[
            "eval",
            "--suite",
            "suite",
            "--output",
            "fresh",
            "--int8-model",
            "bad.sdfm",
        ],
        d,
    );
    assert!(!o.status.success());
    assert!(!d.join("fresh").exists(), "{}", stderr(&o));
    // A good run writes the reports and the plots it has rows for, and nothing else.
    ok(&eval("fresh"));
    let mut files: Vec<String> = std::fs::read_dir(d.join("fresh"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "distance.png",
            "precision.png",
            "report.json",
            "report.md",
            "success.png"
        ]
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("fresh/report.json")).unwrap()).unwrap();
    assert!(report["runs"]["full (fast)"]["all"]["success"].is_number());
}
