//! `cargo xtask validate`: the log contract checked by independent readers and writers.
//!
//! - Every kind of log sdftrack writes: the mini suite (zstd), `track` outputs with each
//!   compression (zstd with `--copy-inputs`, lz4 with `--ros2`, none with `--ros2
//!   --ros2-distro humble`), the demo, and a KITTI import. `tests/py/validate_mcap.py` reads
//!   each with the Python `mcap` reader (CRCs on), checks every JSON message against its
//!   Foxglove schema (`jsonschema`), decodes every CDR message against its `ros2msg` schema
//!   (`mcap-ros2-support`) and requires the chunk compression asked for.
//! - Inputs compressed by another writer: a tracklet rewritten by the Python `mcap` writer with
//!   lz4 and zstd chunks (`tests/py/rewrite_mcap.py`) must track to the same JSON lines, byte
//!   for byte, as the original.
//! - KITTI: the mini suite's first tracklet written as a KITTI tracking sequence (labels in
//!   the camera frame with the devkit's conventions), imported back: the boxes must be the
//!   simulator's, and `track --track-id 0` must follow the target.
//! - kitti2mcap: the same scans as a KITTI raw drive, converted by the PyPI tool `kitti2mcap`
//!   to a ROS 2 MCAP (`sensor_msgs/msg/PointCloud2`), tracked with `track --init`.
//!
//! Installs the PyPI packages it needs when they are missing.

use anyhow::{bail, Context};
use sdftrack::core::geometry::BoundingBox;
use sdftrack::log::{read_tracklet_file, ReadOptions, Tracklet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

pub fn main(_args: &[String]) -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask validate: FAILED: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn python_has(modules: &str) -> bool {
    Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The PyPI packages (by import name and package name) the checks use.
const PACKAGES: [(&str, &str); 6] = [
    ("mcap", "mcap"),
    ("jsonschema", "jsonschema"),
    ("mcap_ros2", "mcap-ros2-support"),
    ("lz4", "lz4"),
    ("zstandard", "zstandard"),
    ("kitti2mcap", "kitti2mcap"),
];

fn ensure_python_packages() -> anyhow::Result<()> {
    let missing: Vec<&str> = PACKAGES
        .iter()
        .filter(|(module, _)| !python_has(module))
        .map(|(_, package)| *package)
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    println!("== pip install {}", missing.join(" "));
    let ok = Command::new("python3")
        .args(["-m", "pip", "install", "-q", "--disable-pip-version-check"])
        .args(&missing)
        .status()
        .context("python3 -m pip")?
        .success();
    if !ok {
        bail!(
            "could not install the Python packages {}",
            missing.join(", ")
        );
    }
    Ok(())
}

/// Runs the release `sdftrack` with `args` in `root`; its stderr on failure.
fn sdftrack(root: &Path, args: &[&str]) -> anyhow::Result<String> {
    let out = Command::new(env!("CARGO"))
        .current_dir(root)
        .args(["run", "--release", "-q", "-p", "sdftrack", "--"])
        .args(args)
        .output()
        .context("cargo run sdftrack")?;
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        bail!("sdftrack {} failed:\n{stderr}", args.join(" "));
    }
    Ok(stderr + &String::from_utf8_lossy(&out.stdout))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

fn run() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()?;
    ensure_python_packages()?;
    let dir = root.join("target/validate");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    println!("== simulate the mini suite into {}", dir.display());
    let suite = dir.join("mini");
    sdftrack::sim::run_simulate(
        &suite,
        sdftrack::sim::SuiteKind::Mini,
        1,
        &sdftrack::sim::SimOptions::default(),
        |_, _| {},
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let t000 = suite.join("t000.mcap");
    let mut by_compression: Vec<(&str, Vec<PathBuf>)> = Vec::new();
    let mut suite_files: Vec<PathBuf> = std::fs::read_dir(&suite)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    suite_files.sort();

    println!("== sdftrack track, every compression, with and without --ros2");
    let tracked = dir.join("tracked-zstd.mcap");
    let said = sdftrack(
        &root,
        &["track", s(&t000), "-o", s(&tracked), "--copy-inputs"],
    )?;
    print!("{said}");
    suite_files.push(tracked);
    let lz4 = dir.join("tracked-lz4-ros2.mcap");
    sdftrack(
        &root,
        &[
            "track",
            s(&t000),
            "-o",
            s(&lz4),
            "--compression",
            "lz4",
            "--ros2",
        ],
    )?;
    let none = dir.join("tracked-none-ros2-humble.mcap");
    sdftrack(
        &root,
        &[
            "track",
            s(&t000),
            "-o",
            s(&none),
            "--compression",
            "none",
            "--ros2",
            "--ros2-distro",
            "humble",
        ],
    )?;
    println!("== sdftrack demo (12 frames)");
    let demo = dir.join("demo");
    sdftrack(&root, &["demo", "--output", s(&demo), "--frames", "12"])?;
    suite_files.push(demo.join("demo.mcap"));

    println!("== inputs written by the Python mcap writer (lz4, zstd) track like the original");
    let reference = track_json(&root, &t000, &dir.join("t000.json"), &[])?;
    for c in ["lz4", "zstd"] {
        let p = dir.join(format!("python-{c}.mcap"));
        python(
            &root,
            "tests/py/rewrite_mcap.py",
            &[s(&t000), s(&p), "--compression", c],
        )?;
        let got = track_json(&root, &p, &dir.join(format!("python-{c}.json")), &[])?;
        if got != reference {
            bail!(
                "{}: tracked differently from {}",
                p.display(),
                t000.display()
            );
        }
        println!(
            "  {}: the same {} JSON lines",
            p.display(),
            got.lines().count()
        );
        by_compression.push((c, vec![p]));
    }

    println!("== KITTI tracking layout: import, boxes, track --track-id 0");
    let truth = read_tracklet_file(&t000, &ReadOptions::default())?;
    let kitti_root = dir.join("kitti");
    write_kitti_tracking(&kitti_root, &truth)?;
    let kitti = dir.join("kitti-0000.mcap");
    print!(
        "{}",
        sdftrack(
            &root,
            &[
                "import",
                "kitti",
                s(&kitti_root),
                "--seq",
                "0000",
                "-o",
                s(&kitti),
            ],
        )?
    );
    let imported = read_tracklet_file(&kitti, &ReadOptions::default())?;
    check_boxes_match(&imported, &truth)?;
    let json = track_json(&root, &kitti, &dir.join("kitti.json"), &["--track-id", "0"])?;
    check_follows(&json, &truth, "target", 1.0)
        .context("track --track-id 0 on the KITTI import")?;
    suite_files.push(kitti);

    println!("== kitti2mcap (PyPI): a raw drive to ROS 2 MCAP, tracked with --init");
    let raw = dir.join("kitti-raw");
    write_kitti_raw(&raw, &truth)?;
    let k2m = dir.join("kitti2mcap.mcap");
    python_module(
        &root,
        "kitti2mcap",
        &[
            "--date",
            "2011_09_26",
            "--drive",
            "0001",
            "--kitti-dir",
            s(&raw),
            "--output",
            s(&k2m),
            "--cameras",
            "",
        ],
    )?;
    let first = truth
        .boxes
        .first()
        .and_then(|b| b.iter().find(|b| b.track_id == "target"))
        .context("no first box of the target")?
        .bbox;
    let init = format!(
        "{},{},{},{},{},{},{}",
        first.pose.x, first.pose.y, first.pose.z, first.pose.yaw, first.l, first.w, first.h
    );
    let json = track_json(
        &root,
        &k2m,
        &dir.join("kitti2mcap.json"),
        &["--init", &init, "--points-topic", "/kitti/velodyne_points"],
    )?;
    check_follows(&json, &truth, "target", 1.0).context("track --init on kitti2mcap's output")?;

    by_compression.push(("zstd", suite_files));
    by_compression.push(("lz4", vec![lz4]));
    by_compression.push(("none", vec![none]));
    let mut checked = 0;
    for (c, files) in &by_compression {
        let files: Vec<&PathBuf> = files.iter().collect();
        validate(&root, Some(c), &files)?;
        checked += files.len();
    }
    // kitti2mcap's own compression is its writer's choice.
    validate(&root, None, &[&k2m])?;
    checked += 1;
    println!("validate: OK ({checked} files)");
    Ok(())
}

fn python(root: &Path, script: &str, args: &[&str]) -> anyhow::Result<()> {
    let ok = Command::new("python3")
        .current_dir(root)
        .arg(root.join(script))
        .args(args)
        .status()
        .with_context(|| format!("python3 {script}"))?
        .success();
    if !ok {
        bail!("python3 {script} {} failed", args.join(" "));
    }
    Ok(())
}

fn python_module(root: &Path, module: &str, args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("python3")
        .current_dir(root)
        .args(["-m", module])
        .args(args)
        .output()
        .with_context(|| format!("python3 -m {module}"))?;
    if !out.status.success() {
        bail!(
            "python3 -m {module} {} failed:\n{}{}",
            args.join(" "),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}

/// `python3 tests/py/validate_mcap.py [--compression C] FILES`.
fn validate(root: &Path, compression: Option<&str>, files: &[&PathBuf]) -> anyhow::Result<()> {
    println!(
        "== python3 tests/py/validate_mcap.py{} ({} files)",
        compression.map_or(String::new(), |c| format!(" --compression {c}")),
        files.len()
    );
    let mut cmd = Command::new("python3");
    cmd.arg(root.join("tests/py/validate_mcap.py"));
    let schemas = root.join("../shared/schemas/foxglove");
    if schemas.is_dir() {
        cmd.arg("--schemas").arg(&schemas);
    }
    if let Some(c) = compression {
        cmd.args(["--compression", c]);
    }
    if !cmd.args(files).status()?.success() {
        bail!("the Python reader, the JSON schemas or the CDR decoder rejected a file");
    }
    Ok(())
}

/// Tracks `input` (with `extra` flags) and returns the JSON lines.
fn track_json(root: &Path, input: &Path, json: &Path, extra: &[&str]) -> anyhow::Result<String> {
    let stem = json.file_stem().and_then(|s| s.to_str()).unwrap_or("out");
    let out = json.with_file_name(format!("{stem}-tracked.mcap"));
    let mut args = vec!["track", s(input), "-o", s(&out), "--json", s(json)];
    args.extend_from_slice(extra);
    sdftrack(root, &args)?;
    Ok(std::fs::read_to_string(json)?)
}

/// The tracked centres of the JSON lines stay within `tolerance` metres of the truth's
/// `track_id` box on average, frame by frame.
fn check_follows(
    json: &str,
    truth: &Tracklet,
    track_id: &str,
    tolerance: f64,
) -> anyhow::Result<()> {
    let mut sum = 0.0;
    let mut n = 0usize;
    for line in json.lines() {
        let v: serde_json::Value = serde_json::from_str(line)?;
        let frame = v["frame"].as_u64().context("frame")? as usize;
        let Some(gt) = truth
            .boxes
            .get(frame)
            .and_then(|b| b.iter().find(|b| b.track_id == track_id))
        else {
            continue;
        };
        let (x, y) = (v["pose"]["x"].as_f64(), v["pose"]["y"].as_f64());
        let (Some(x), Some(y)) = (x, y) else {
            bail!("frame {frame}: no pose");
        };
        sum += ((x - f64::from(gt.bbox.pose.x)).powi(2) + (y - f64::from(gt.bbox.pose.y)).powi(2))
            .sqrt();
        n += 1;
    }
    if n < 10 {
        bail!("only {n} frames to compare");
    }
    let mean = sum / n as f64;
    println!("  {n} frames, mean centre error {mean:.3} m");
    if mean > tolerance {
        bail!("mean centre error {mean:.3} m over {n} frames, more than {tolerance} m");
    }
    Ok(())
}

/// The nominal KITTI calibration: camera x = -velodyne y, camera y = -velodyne z, camera z =
/// velodyne x; no rectification, IMU at the Velodyne.
const TR_VELO_CAM: [f64; 12] = [0., -1., 0., 0., 0., 0., -1., 0., 1., 0., 0., 0.];

fn join(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn write_bin(path: &Path, points: &[[f32; 3]]) -> anyhow::Result<()> {
    let mut b = Vec::with_capacity(points.len() * 16);
    for p in points {
        for c in p {
            b.extend_from_slice(&c.to_le_bytes());
        }
        b.extend_from_slice(&0.5f32.to_le_bytes());
    }
    std::fs::write(path, b).with_context(|| path.display().to_string())
}

/// Track ids as KITTI numbers: the target 0, the others 1, 2, ... by first appearance.
fn kitti_ids(t: &Tracklet) -> Vec<String> {
    let mut ids = vec!["target".to_string()];
    for b in t.boxes.iter().flatten() {
        if !ids.contains(&b.track_id) {
            ids.push(b.track_id.clone());
        }
    }
    ids
}

/// Writes `t` as KITTI tracking sequence 0000 under `root`: scans as velodyne .bin, every box
/// as a label in the rectified camera frame (the devkit's bottom centre and rotation_y).
fn write_kitti_tracking(root: &Path, t: &Tracklet) -> anyhow::Result<()> {
    for d in ["velodyne/0000", "label_02", "calib"] {
        std::fs::create_dir_all(root.join(d))?;
    }
    let identity = [1., 0., 0., 0., 1., 0., 0., 0., 1.];
    let p = "7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.728540e+02 0 0 0 1 0";
    std::fs::write(
        root.join("calib/0000.txt"),
        format!(
            "P0: {p}\nP1: {p}\nP2: {p}\nP3: {p}\nR_rect {}\nTr_velo_cam {}\nTr_imu_velo {}\n",
            join(&identity),
            join(&TR_VELO_CAM),
            join(&[1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0.])
        ),
    )?;
    let ids = kitti_ids(t);
    let mut labels = String::new();
    for (k, scan) in t.scans.iter().enumerate() {
        write_bin(
            &root.join(format!("velodyne/0000/{k:06}.bin")),
            &scan.points,
        )?;
        for b in t.boxes.get(k).into_iter().flatten() {
            let id = ids.iter().position(|i| *i == b.track_id).unwrap_or(0);
            let bb = b.bbox;
            let (x, y, z, h) = (
                f64::from(bb.pose.x),
                f64::from(bb.pose.y),
                f64::from(bb.pose.z),
                f64::from(bb.h),
            );
            // Bottom centre (velodyne z - h/2) into the camera: (-y, -(z - h/2), x).
            let ry = -f64::from(bb.pose.yaw) - std::f64::consts::FRAC_PI_2;
            writeln!(
                labels,
                "{k} {id} Car 0 0 0 0 0 0 0 {h} {} {} {} {} {} {ry}",
                bb.w,
                bb.l,
                -y,
                -(z - h / 2.0),
                x
            )?;
        }
    }
    std::fs::write(root.join("label_02/0000.txt"), labels)?;
    Ok(())
}

/// The imported boxes are the simulator's (up to yaw wrapping and f32 rounding).
fn check_boxes_match(imported: &Tracklet, truth: &Tracklet) -> anyhow::Result<()> {
    let ids = kitti_ids(truth);
    let mut n = 0;
    for (k, boxes) in truth.boxes.iter().enumerate() {
        for b in boxes {
            let id = ids
                .iter()
                .position(|i| *i == b.track_id)
                .unwrap_or(0)
                .to_string();
            let got: &BoundingBox = &imported
                .boxes
                .get(k)
                .and_then(|bs| bs.iter().find(|x| x.track_id == id))
                .with_context(|| format!("scan {k}: no imported box of {id}"))?
                .bbox;
            let e = &b.bbox;
            let dyaw = (got.pose.yaw - e.pose.yaw).rem_euclid(std::f32::consts::TAU);
            let close = (got.pose.x - e.pose.x).abs() < 1e-4
                && (got.pose.y - e.pose.y).abs() < 1e-4
                && (got.pose.z - e.pose.z).abs() < 1e-4
                && !(1e-4..=std::f32::consts::TAU - 1e-4).contains(&dyaw)
                && (got.l, got.w, got.h) == (e.l, e.w, e.h);
            if !close {
                bail!("scan {k}, box {id}: imported {got:?}, simulated {e:?}");
            }
            n += 1;
        }
    }
    println!("  {n} imported boxes equal the simulated ones");
    Ok(())
}

/// Writes `t`'s scans as KITTI raw drive 2011_09_26_drive_0001_sync under `root` (the layout
/// pykitti and kitti2mcap read: calibration files in the date folder, velodyne_points and
/// oxts with timestamps), with a standing vehicle's OXTS records.
fn write_kitti_raw(root: &Path, t: &Tracklet) -> anyhow::Result<()> {
    let date = root.join("2011_09_26");
    let drive = date.join("2011_09_26_drive_0001_sync");
    for d in ["velodyne_points/data", "oxts/data"] {
        std::fs::create_dir_all(drive.join(d))?;
    }
    let identity = [1., 0., 0., 0., 1., 0., 0., 0., 1.];
    let p = "7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.728540e+02 0 0 0 1 0";
    let mut cam = String::from("calib_time: 09-Jan-2012 13:57:47\n");
    for i in 0..4 {
        writeln!(cam, "P_rect_0{i}: {p}")?;
        writeln!(cam, "R_rect_0{i}: {}", join(&identity))?;
    }
    std::fs::write(date.join("calib_cam_to_cam.txt"), cam)?;
    let r = [
        TR_VELO_CAM[0],
        TR_VELO_CAM[1],
        TR_VELO_CAM[2],
        TR_VELO_CAM[4],
        TR_VELO_CAM[5],
        TR_VELO_CAM[6],
        TR_VELO_CAM[8],
        TR_VELO_CAM[9],
        TR_VELO_CAM[10],
    ];
    std::fs::write(
        date.join("calib_velo_to_cam.txt"),
        format!(
            "calib_time: 15-Mar-2012 11:37:16\nR: {}\nT: 0 0 0\n",
            join(&r)
        ),
    )?;
    std::fs::write(
        date.join("calib_imu_to_velo.txt"),
        format!(
            "calib_time: 25-May-2012 16:47:16\nR: {}\nT: 0 0 0\n",
            join(&identity)
        ),
    )?;
    let mut stamps = String::new();
    for (k, scan) in t.scans.iter().enumerate() {
        write_bin(
            &drive.join(format!("velodyne_points/data/{k:010}.bin")),
            &scan.points,
        )?;
        let ns = scan.time_ns;
        writeln!(
            stamps,
            "2011-09-26 13:02:{:02}.{:09}",
            25 + ns / 1_000_000_000,
            ns % 1_000_000_000
        )?;
        let mut oxts = vec![
            "49.011".to_string(),
            "8.4228".to_string(),
            "112.8".to_string(),
        ];
        oxts.extend(std::iter::repeat_n("0".to_string(), 27));
        std::fs::write(
            drive.join(format!("oxts/data/{k:010}.txt")),
            oxts.join(" ") + "\n",
        )?;
    }
    std::fs::write(drive.join("velodyne_points/timestamps.txt"), &stamps)?;
    std::fs::write(drive.join("oxts/timestamps.txt"), &stamps)?;
    Ok(())
}
