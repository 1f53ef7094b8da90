//! `sdftrack batch` and `sdftrack eval --results` through the real binary: shards that cover
//! the manifest, the same frames as `sdftrack track`, the same scores as `sdftrack eval`, a
//! run killed (SIGKILL, SIGTERM) and resumed, and the refusals.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn sdftrack(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sdftrack"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run sdftrack")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn refused(o: &Output, says: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(says), "{says:?} not in {err}");
    err
}

/// The mini suite in `dir/mini` (3 tracklets of 20 frames).
fn mini(dir: &Path) -> Vec<String> {
    ok(&sdftrack(
        &["simulate", "--suite", "mini", "--output", "mini"],
        dir,
    ));
    let mut logs: Vec<String> = std::fs::read_dir(dir.join("mini"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".mcap"))
        .collect();
    logs.sort();
    assert_eq!(logs.len(), 3, "{logs:?}");
    logs
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A result file without what differs from run to run (the tracking time).
fn timeless(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("seconds");
    v
}

/// Every file name in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn results(dir: &Path) -> Vec<PathBuf> {
    names(dir)
        .into_iter()
        .filter(|n| n.ends_with(".json") && n.as_bytes()[0].is_ascii_digit())
        .map(|n| dir.join(n))
        .collect()
}

/// The scores of a JSON eval report's only row (the timing left out).
fn scores(report: &str) -> Vec<(String, Value)> {
    let v: Value = serde_json::from_str(report).unwrap();
    let runs = v["runs"].as_object().unwrap();
    assert_eq!(runs.len(), 1);
    let row = runs.values().next().unwrap().as_object().unwrap();
    let mut out = Vec::new();
    for (group, g) in row {
        let strip = |g: &Value| {
            let mut g = g.clone();
            if let Some(o) = g.as_object_mut() {
                o.remove("fps");
            }
            g
        };
        match g {
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    let mut x = strip(x);
                    if let Some(s) = x.get_mut("scores") {
                        *s = strip(s);
                    }
                    out.push((format!("{group}[{i}]"), x));
                }
            }
            g => out.push((group.clone(), strip(g))),
        }
    }
    out
}

#[test]
fn shards_cover_the_manifest_track_like_track_and_score_like_eval() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let logs = mini(d);
    std::fs::write(
        d.join("mini/manifest.tsv"),
        format!(
            "# the mini suite\n{}\n{}\ttarget\n\n{}\n",
            logs[0], logs[1], logs[2]
        ),
    )
    .unwrap();
    // Two shards into one folder, and the whole manifest into another.
    for s in ["0/2", "1/2"] {
        ok(&sdftrack(
            &["batch", "mini/manifest.tsv", "-o", "sharded", "--shard", s],
            d,
        ));
    }
    ok(&sdftrack(
        &[
            "batch",
            "mini/manifest.tsv",
            "-o",
            "whole",
            "--threads",
            "1",
        ],
        d,
    ));
    let sharded = results(&d.join("sharded"));
    let whole = results(&d.join("whole"));
    assert_eq!(sharded.len(), 3);
    assert_eq!(
        whole
            .iter()
            .map(|p| p.file_name().unwrap().to_owned())
            .collect::<Vec<_>>(),
        ["00000-t000.json", "00001-t001.json", "00002-t002.json"]
    );
    for (a, b) in sharded.iter().zip(&whole) {
        assert_eq!(a.file_name(), b.file_name());
        assert_eq!(timeless(json(a)), timeless(json(b)), "{}", a.display());
    }
    let s0 = json(&d.join("sharded/summary-0-of-2.json"));
    let s1 = json(&d.join("sharded/summary-1-of-2.json"));
    assert_eq!(
        (s0["entries"].as_u64(), s1["entries"].as_u64()),
        (Some(2), Some(1))
    );
    assert_eq!(s0["tracked"], 2);
    assert_eq!(s0["frames"], 40);
    assert!(s0["failed"].as_array().unwrap().is_empty());
    let w = json(&d.join("whole/summary-0-of-1.json"));
    assert_eq!(
        (w["tracked"].as_u64(), w["threads"].as_u64()),
        (Some(3), Some(1))
    );

    // The frames are the lines `sdftrack track --json` writes.
    ok(&sdftrack(
        &[
            "track",
            &format!("mini/{}", logs[1]),
            "-o",
            "t.mcap",
            "--json",
            "t.json",
        ],
        d,
    ));
    let lines: Vec<Value> = std::fs::read_to_string(d.join("t.json"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let r = json(&whole[1]);
    assert_eq!(r["frames"].as_array().unwrap(), &lines);
    assert_eq!(r["entry"]["spec"], "target");
    assert_eq!(r["final_code"].as_array().unwrap().len(), 64);

    // A second run finds everything done.
    let again = sdftrack(&["batch", "mini/manifest.tsv", "-o", "whole"], d);
    ok(&again);
    let w = json(&d.join("whole/summary-0-of-1.json"));
    assert_eq!(
        (w["tracked"].as_u64(), w["already_complete"].as_u64()),
        (Some(0), Some(3))
    );
    assert_eq!(timeless(json(&whole[0])), timeless(json(&sharded[0])));

    // eval --results scores the outputs exactly as eval scores its own runs.
    let from_results = ok(&sdftrack(
        &[
            "eval",
            "--results",
            "whole",
            "--json",
            "-",
            "-o",
            "ev_results",
        ],
        d,
    ));
    let from_suite = ok(&sdftrack(
        &[
            "eval",
            "--suite",
            "mini",
            "--only",
            "full (fast)",
            "--json",
            "-",
            "-o",
            "ev_suite",
        ],
        d,
    ));
    let (a, b) = (scores(&from_results), scores(&from_suite));
    assert_eq!(a.len(), b.len());
    for ((ka, va), (kb, vb)) in a.iter().zip(&b) {
        assert_eq!(ka, kb);
        assert_eq!(va, vb, "{ka}");
    }
    let v: Value = serde_json::from_str(&from_results).unwrap();
    assert!(
        v["runs"]["batch results (fast)"]["all"]["acd"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert!(d.join("ev_results/report.md").exists());
}

/// Waits until `dir` holds at least one result file.
fn wait_for_a_result(dir: &Path, child: &mut std::process::Child) {
    let start = Instant::now();
    while !dir.exists() || results(dir).is_empty() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the batch ended before it was killed"
        );
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no result file came"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_batch_resumes_where_it_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let logs = mini(d);
    // Each log twice: entries k and k + 3 must come out the same.
    let lines: Vec<&str> = logs.iter().chain(logs.iter()).map(String::as_str).collect();
    std::fs::write(d.join("mini/m.tsv"), lines.join("\n")).unwrap();
    let batch = |out: &str| {
        Command::new(env!("CARGO_BIN_EXE_sdftrack"))
            .args(["--threads", "1", "batch", "mini/m.tsv", "-o", out])
            .current_dir(d)
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };

    // SIGKILL: no handler runs; what is there must be whole, and the next run finishes it.
    let mut child = batch("out");
    wait_for_a_result(&d.join("out"), &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    let before = results(&d.join("out"));
    assert!(!before.is_empty() && before.len() < 6, "{before:?}");
    for p in &before {
        assert_eq!(json(p)["format"], "sdftrack.batch.tracklet/1");
    }
    assert!(!d.join("out/summary-0-of-1.json").exists());
    let o = sdftrack(&["batch", "mini/m.tsv", "-o", "out"], d);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    let s = json(&d.join("out/summary-0-of-1.json"));
    assert_eq!(
        s["already_complete"].as_u64(),
        Some(before.len() as u64),
        "{err}"
    );
    assert_eq!(
        s["tracked"].as_u64(),
        Some(6 - before.len() as u64),
        "{err}"
    );
    let after = results(&d.join("out"));
    assert_eq!(after.len(), 6);
    for k in 0..3 {
        let (mut a, mut b) = (timeless(json(&after[k])), timeless(json(&after[k + 3])));
        for v in [&mut a, &mut b] {
            v.as_object_mut().unwrap().remove("entry");
        }
        assert_eq!(a, b, "entries {k} and {}", k + 3);
    }
    // The temporaries the kill left were removed when their entries were done again.
    let hidden: Vec<String> = names(&d.join("out"))
        .into_iter()
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "{hidden:?}");

    // SIGTERM: the handler removes the temporaries and exits with 143.
    let mut child = batch("term");
    wait_for_a_result(&d.join("term"), &mut child);
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let code = child.wait().unwrap();
    assert_eq!(code.code(), Some(143));
    let left = names(&d.join("term"));
    assert!(left.iter().all(|n| !n.starts_with('.')), "{left:?}");
    for p in results(&d.join("term")) {
        assert_eq!(json(&p)["format"], "sdftrack.batch.tracklet/1");
    }
}

#[test]
fn bad_manifests_shards_folders_and_logs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let logs = mini(d);
    std::fs::write(d.join("bad.tsv"), "mini/t000.mcap\tinit=1,2\n").unwrap();
    refused(
        &sdftrack(&["batch", "bad.tsv", "-o", "out"], d),
        "bad.tsv line 1: init=1,2",
    );
    assert!(
        !d.join("out").exists(),
        "nothing written for a bad manifest"
    );
    refused(
        &sdftrack(&["batch", "missing.tsv", "-o", "out"], d),
        "missing.tsv",
    );
    std::fs::write(
        d.join("m.tsv"),
        format!("mini/{}\nmini/gone.mcap\n", logs[2]),
    )
    .unwrap();
    let o = sdftrack(&["batch", "m.tsv", "-o", "out", "--shard", "2/2"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("from 0 to N-1"));
    std::fs::write(d.join("file"), b"x").unwrap();
    refused(
        &sdftrack(&["batch", "m.tsv", "-o", "file"], d),
        "is not a folder",
    );

    // A missing log fails its entry only; the summary lists it and the exit code says so.
    let err = refused(
        &sdftrack(&["batch", "m.tsv", "-o", "out"], d),
        "1 of 2 tracklets",
    );
    assert!(err.contains("gone.mcap"), "{err}");
    assert_eq!(results(&d.join("out")).len(), 1);
    let s = json(&d.join("out/summary-0-of-1.json"));
    assert_eq!(s["failed"][0]["index"], 1);
    assert!(s["failed"][0]["error"]
        .as_str()
        .unwrap()
        .contains("gone.mcap"));

    // Other settings into the same folder: refused before any work.
    let err = refused(
        &sdftrack(&["batch", "m.tsv", "-o", "out", "--no-chamfer"], d),
        "belong to another manifest or other settings",
    );
    assert!(err.contains("00000-t002.json"), "{err}");
    // eval --results with another model than the one that tracked.
    ok(&sdftrack(
        &["quantize", "--rounding", "nearest", "-o", "q.sdfm"],
        d,
    ));
    refused(
        &sdftrack(
            &["eval", "--results", "out", "--model", "q.sdfm", "-o", "ev"],
            d,
        ),
        "was tracked with model",
    );
    refused(
        &sdftrack(&["eval", "--results", "mini", "-o", "ev"], d),
        "no finished result files",
    );
}
