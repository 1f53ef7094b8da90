//! `sdftrack import kitti` on a tiny KITTI tracking layout built here: known boxes (as the
//! devkit defines them: rectified camera frame, bottom-centre location, rotation_y) and known
//! points inside them, placed in the Velodyne frame through the calibration; after import the
//! points must lie inside the imported boxes, a point just outside each box outside it, and
//! `track --track-id N` must track the object over its span.

use sdftrack::log::{read_tracklet_file, ReadOptions, Tracklet};
use std::path::Path;
use std::process::Command;

/// A calibration as KITTI's (the 2011_09_26 drives').
const R_RECT: [f64; 9] = [
    0.9999239,
    0.00983776,
    -0.007445048,
    -0.009869795,
    0.9999421,
    -0.004278459,
    0.007402527,
    0.004351614,
    0.9999631,
];
const TR_VELO_CAM: [f64; 12] = [
    7.533745e-03,
    -9.999714e-01,
    -6.166020e-04,
    -4.069766e-03,
    1.480249e-02,
    7.280733e-04,
    -9.998902e-01,
    -7.631618e-02,
    9.998621e-01,
    7.523790e-03,
    1.480755e-02,
    -2.717806e-01,
];
/// IMU to Velodyne: a pure offset, so with a level, east-facing IMU the Velodyne axes are the
/// world's (east, north, up).
const TR_IMU_VELO: [f64; 12] = [1.0, 0.0, 0.0, -0.8, 0.0, 1.0, 0.0, 0.3, 0.0, 0.0, 1.0, -0.8];

type M3 = [[f64; 3]; 3];

fn m3(v: &[f64]) -> M3 {
    [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]]
}

fn mul(m: &M3, p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2])
}

/// Solves m x = b by Gaussian elimination with partial pivoting.
#[allow(clippy::needless_range_loop)]
fn solve(m: &M3, b: [f64; 3]) -> [f64; 3] {
    let mut a = [[0.0; 4]; 3];
    for i in 0..3 {
        a[i] = [m[i][0], m[i][1], m[i][2], b[i]];
    }
    for c in 0..3 {
        let p = (c..3)
            .max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs()))
            .unwrap();
        a.swap(c, p);
        for r in 0..3 {
            if r != c {
                let f = a[r][c] / a[c][c];
                for k in c..4 {
                    a[r][k] -= f * a[c][k];
                }
            }
        }
    }
    [0, 1, 2].map(|i| a[i][3] / a[i][i])
}

/// Rectified camera to Velodyne, solved from the forward calibration.
fn rect_to_velo(p: [f64; 3]) -> [f64; 3] {
    let cam0 = solve(&m3(&R_RECT), p);
    let r = m3(&[
        TR_VELO_CAM[0],
        TR_VELO_CAM[1],
        TR_VELO_CAM[2],
        TR_VELO_CAM[4],
        TR_VELO_CAM[5],
        TR_VELO_CAM[6],
        TR_VELO_CAM[8],
        TR_VELO_CAM[9],
        TR_VELO_CAM[10],
    ]);
    let t = [TR_VELO_CAM[3], TR_VELO_CAM[7], TR_VELO_CAM[11]];
    solve(&r, [cam0[0] - t[0], cam0[1] - t[1], cam0[2] - t[2]])
}

fn velo_to_rect(p: [f64; 3]) -> [f64; 3] {
    let r = m3(&[
        TR_VELO_CAM[0],
        TR_VELO_CAM[1],
        TR_VELO_CAM[2],
        TR_VELO_CAM[4],
        TR_VELO_CAM[5],
        TR_VELO_CAM[6],
        TR_VELO_CAM[8],
        TR_VELO_CAM[9],
        TR_VELO_CAM[10],
    ]);
    let c = mul(&r, p);
    let c = [
        c[0] + TR_VELO_CAM[3],
        c[1] + TR_VELO_CAM[7],
        c[2] + TR_VELO_CAM[11],
    ];
    mul(&m3(&R_RECT), c)
}

/// A labelled object as the devkit describes it (rectified camera frame).
#[derive(Clone, Copy)]
struct Obj {
    id: i64,
    class: &'static str,
    h: f64,
    w: f64,
    l: f64,
    /// Bottom centre.
    loc: [f64; 3],
    ry: f64,
}

impl Obj {
    /// A point of the box given in the devkit's object coordinates (x along l, y from 0 at
    /// the bottom to -h at the top, z along w), in the rectified camera frame.
    fn corner_to_rect(&self, o: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.ry.sin_cos();
        // R_y(ry) = [c 0 s; 0 1 0; -s 0 c]
        let r = [c * o[0] + s * o[2], o[1], -s * o[0] + c * o[2]];
        [r[0] + self.loc[0], r[1] + self.loc[1], r[2] + self.loc[2]]
    }

    /// Points spread over the box's faces, inside by 5 % of each extent (Velodyne frame).
    fn points(&self, n: usize) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for i in 0..n {
            let u = (i as f64 * 0.618_034) % 1.0;
            let v = (i as f64 * 0.414_214) % 1.0;
            let a = [(u - 0.5) * 0.9, (v - 0.5) * 0.9];
            // Faces: front/back (x = +-0.45 l), sides (z = +-0.45 w), top (y = -0.95 h).
            let o = match i % 5 {
                0 => [0.45 * self.l, -(0.05 + 0.9 * v) * self.h, a[0] * self.w],
                1 => [-0.45 * self.l, -(0.05 + 0.9 * v) * self.h, a[0] * self.w],
                2 => [a[0] * self.l, -(0.05 + 0.9 * v) * self.h, 0.45 * self.w],
                3 => [a[0] * self.l, -(0.05 + 0.9 * v) * self.h, -0.45 * self.w],
                _ => [a[0] * self.l, -0.95 * self.h, a[1] * self.w],
            };
            out.push(rect_to_velo(self.corner_to_rect(o)));
        }
        out
    }

    /// A point half a metre beyond the box's front, at half height (Velodyne frame).
    fn outside_front(&self) -> [f64; 3] {
        rect_to_velo(self.corner_to_rect([0.5 * self.l + 0.5, -0.5 * self.h, 0.0]))
    }

    /// A point half a metre beyond the box's side.
    fn outside_side(&self) -> [f64; 3] {
        rect_to_velo(self.corner_to_rect([0.0, -0.5 * self.h, 0.5 * self.w + 0.5]))
    }

    fn label(&self, frame: usize) -> String {
        format!(
            "{frame} {} {} 0 0 -1.5 100 100 200 200 {} {} {} {} {} {} {}",
            self.id,
            self.class,
            self.h,
            self.w,
            self.l,
            self.loc[0],
            self.loc[1],
            self.loc[2],
            self.ry
        )
    }

    /// The same object seen from a sensor `dx` metres further along the Velodyne x axis.
    fn seen_from(&self, dx: f64) -> Obj {
        let v = rect_to_velo(self.loc);
        Obj {
            loc: velo_to_rect([v[0] - dx, v[1], v[2]]),
            ..*self
        }
    }
}

fn write_bin(path: &Path, points: &[[f64; 3]]) {
    let mut b = Vec::new();
    for p in points {
        for c in p {
            b.extend_from_slice(&(*c as f32).to_le_bytes());
        }
        b.extend_from_slice(&0.5f32.to_le_bytes());
    }
    std::fs::write(path, b).unwrap();
}

fn calib_text(object_benchmark_names: bool) -> String {
    let j = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let p = "7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.728540e+02 0 0 0 1 0";
    if object_benchmark_names {
        format!(
            "P0: {p}\nP1: {p}\nP2: {p}\nP3: {p}\nR0_rect: {}\nTr_velo_to_cam: {}\nTr_imu_to_velo: {}\n",
            j(&R_RECT),
            j(&TR_VELO_CAM),
            j(&TR_IMU_VELO)
        )
    } else {
        format!(
            "P0: {p}\nP1: {p}\nP2: {p}\nP3: {p}\nR_rect {}\nTr_velo_cam {}\nTr_imu_velo {}\n",
            j(&R_RECT),
            j(&TR_VELO_CAM),
            j(&TR_IMU_VELO)
        )
    }
}

/// Ground points around the sensor (Velodyne frame, 1.73 m below it).
fn ground() -> Vec<[f64; 3]> {
    let mut g = Vec::new();
    for i in -20..=20 {
        for j in -10..=10 {
            g.push([i as f64 * 1.5, j as f64 * 1.5, -1.73]);
        }
    }
    g
}

/// The objects of the tiny sequence: a car in frames 0-3, a van from frame 1 on, a
/// pedestrian in frame 0, and a DontCare region.
fn objects() -> (Obj, Obj, Obj) {
    let car = Obj {
        id: 0,
        class: "Car",
        h: 1.5,
        w: 1.7,
        l: 4.2,
        loc: [-2.0, 1.65, 14.0],
        ry: 0.4,
    };
    let van = Obj {
        id: 1,
        class: "Van",
        h: 2.1,
        w: 1.9,
        l: 5.0,
        loc: [4.0, 1.6, 22.0],
        ry: -1.9,
    };
    let ped = Obj {
        id: 5,
        class: "Pedestrian",
        h: 1.8,
        w: 0.6,
        l: 0.9,
        loc: [1.0, 1.7, 8.0],
        ry: 2.5,
    };
    (car, van, ped)
}

/// Writes the sequence 0003 under `root` (training/ layout); with `moving`, the sensor drives
/// 2 m per frame along its x axis (with an oxts file) past world-static objects.
fn build(root: &Path, moving: bool, object_names: bool) {
    let t = root.join("training");
    for d in ["velodyne/0003", "label_02", "calib", "oxts"] {
        std::fs::create_dir_all(t.join(d)).unwrap();
    }
    std::fs::write(t.join("calib/0003.txt"), calib_text(object_names)).unwrap();
    let (car, van, ped) = objects();
    let mut labels = String::new();
    let mut oxts = String::new();
    let lat = 49.0f64;
    let scale = lat.to_radians().cos();
    for f in 0..4usize {
        let dx = if moving { 2.0 * f as f64 } else { 0.0 };
        let mut pts = ground();
        let mut objs = vec![car.seen_from(dx)];
        if f >= 1 {
            objs.push(van.seen_from(dx));
        }
        if f == 0 {
            objs.push(ped.seen_from(dx));
        }
        for o in &objs {
            pts.extend(o.points(600));
            labels.push_str(&o.label(f));
            labels.push('\n');
        }
        labels.push_str(&format!(
            "{f} -1 DontCare -1 -1 -10 0 0 10 10 -1 -1 -1 -1000 -1000 -1000 -10\n"
        ));
        write_bin(&t.join(format!("velodyne/0003/{f:06}.bin")), &pts);
        // East (x) by dx metres, level, heading east (yaw 0).
        let lon = 8.4 + dx / (scale * std::f64::consts::PI * 6_378_137.0 / 180.0);
        oxts.push_str(&format!(
            "{lat} {lon} 110.0 0 0 0 {}\n",
            ["0"; 24].join(" ")
        ));
    }
    std::fs::write(t.join("label_02/0003.txt"), labels).unwrap();
    if moving {
        std::fs::write(t.join("oxts/0003.txt"), oxts).unwrap();
    }
}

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

/// Whether `p` (log frame) is inside box `b` grown by `margin` metres.
fn inside(b: &sdftrack::core::geometry::BoundingBox, p: [f64; 3], margin: f64) -> bool {
    let c = b.pose;
    let d = [
        p[0] - f64::from(c.x),
        p[1] - f64::from(c.y),
        p[2] - f64::from(c.z),
    ];
    let (s, co) = f64::from(c.yaw).sin_cos();
    let x = co * d[0] + s * d[1];
    let y = -s * d[0] + co * d[1];
    x.abs() <= f64::from(b.l) / 2.0 + margin
        && y.abs() <= f64::from(b.w) / 2.0 + margin
        && d[2].abs() <= f64::from(b.h) / 2.0 + margin
}

fn boxes_of(t: &Tracklet, frame: usize, id: &str) -> sdftrack::core::geometry::BoundingBox {
    t.boxes[frame]
        .iter()
        .find(|b| b.track_id == id)
        .unwrap_or_else(|| panic!("no box of {id} in frame {frame}"))
        .bbox
}

#[test]
fn imported_boxes_hold_their_points_in_the_sensor_frame() {
    for object_names in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        build(d, false, object_names);
        let said = ok(&sdftrack(
            &["import", "kitti", ".", "--seq", "3", "-o", "seq.mcap"],
            d,
        ));
        assert!(
            said.contains("4 scans") && said.contains("velodyne"),
            "{said}"
        );
        let t = read_tracklet_file(d.join("seq.mcap"), &ReadOptions::default()).unwrap();
        assert_eq!(t.scans.len(), 4);
        assert_eq!(t.scans[2].time_ns, 200_000_000, "10 Hz");
        assert_eq!(t.scans[0].frame_id, "velodyne");
        let (car, van, ped) = objects();
        // DontCare is never a box; the pedestrian only in frame 0, the van from frame 1.
        let ids: Vec<Vec<&str>> = t
            .boxes
            .iter()
            .map(|b| b.iter().map(|b| b.track_id.as_str()).collect())
            .collect();
        assert_eq!(
            ids,
            vec![
                vec!["0", "5"],
                vec!["0", "1"],
                vec!["0", "1"],
                vec!["0", "1"]
            ]
        );
        for (o, frame) in [(car, 0), (car, 3), (van, 1), (ped, 0)] {
            let b = boxes_of(&t, frame, &o.id.to_string());
            assert_eq!((b.l, b.w, b.h), (o.l as f32, o.w as f32, o.h as f32));
            let pts = o.points(600);
            let out = pts.iter().filter(|p| !inside(&b, **p, 0.0)).count();
            assert_eq!(out, 0, "{} points of track {} outside its box", out, o.id);
            assert!(!inside(&b, o.outside_front(), 0.0), "front of {}", o.id);
            assert!(!inside(&b, o.outside_side(), 0.0), "side of {}", o.id);
            // And the scan holds those points (to f32 precision).
            let scan = &t.scans[frame].points;
            let p = pts[7];
            assert!(scan
                .iter()
                .any(|q| (0..3).all(|k| (f64::from(q[k]) - p[k]).abs() < 1e-4)));
        }
        // The sequence and each track's class are in the log's metadata.
        assert_eq!(t.metadata["sdftrack.kitti"]["sequence"], "0003");
        assert_eq!(
            t.metadata["sdftrack.kitti"]["tracks"],
            "0:Car 1:Van 5:Pedestrian"
        );
    }
}

#[test]
fn with_oxts_the_boxes_and_scans_are_in_one_world_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    build(d, true, false);
    ok(&sdftrack(
        &[
            "import",
            "kitti",
            "training",
            "--seq",
            "0003",
            "-o",
            "world.mcap",
            "--classes",
            "Car,Van",
        ],
        d,
    ));
    let t = read_tracklet_file(d.join("world.mcap"), &ReadOptions::default()).unwrap();
    assert_eq!(t.scans[0].frame_id, "world");
    assert!(t.boxes[0].iter().all(|b| b.track_id != "5"), "--classes");
    // The car stands still in the world while the sensor drives 2 m a frame.
    let first = boxes_of(&t, 0, "0");
    for f in 1..4 {
        let b = boxes_of(&t, f, "0");
        let moved = ((b.pose.x - first.pose.x).powi(2) + (b.pose.y - first.pose.y).powi(2)).sqrt();
        assert!(moved < 1e-3, "frame {f}: the static car moved {moved} m");
        assert!((b.pose.yaw - first.pose.yaw).abs() < 1e-5);
    }
    // Its points, seen from the moving sensor, land in it in the world frame.
    let (car, van, _) = objects();
    for f in 0..4usize {
        let dx = 2.0 * f as f64;
        for (o, id) in [(car, "0"), (van, "1")] {
            if id == "1" && f == 0 {
                continue;
            }
            let b = boxes_of(&t, f, id);
            // Velodyne frame f is the first one moved dx along x.
            let pts = o.seen_from(dx).points(300);
            let out = pts
                .iter()
                .filter(|p| !inside(&b, [p[0] + dx, p[1], p[2]], 1e-3))
                .count();
            assert_eq!(out, 0, "frame {f}, track {id}");
        }
    }
    // Errors name what is wrong.
    let e = sdftrack(
        &[
            "import",
            "kitti",
            ".",
            "--seq",
            "3",
            "-o",
            "x.mcap",
            "--classes",
            "Cars",
        ],
        d,
    );
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("not a KITTI class"));
    let e = sdftrack(&["import", "kitti", ".", "--seq", "9", "-o", "x.mcap"], d);
    assert!(String::from_utf8_lossy(&e.stderr).contains("0009"));
    assert!(!d.join("x.mcap").exists(), "nothing written");
}

#[test]
fn track_follows_one_kitti_object_over_its_span() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    build(d, false, false);
    ok(&sdftrack(
        &["import", "kitti", ".", "--seq", "3", "-o", "seq.mcap"],
        d,
    ));
    // The van appears in frame 1: tracked from there to the end.
    ok(&sdftrack(
        &[
            "track",
            "seq.mcap",
            "--track-id",
            "1",
            "-o",
            "van.mcap",
            "--json",
            "van.json",
        ],
        d,
    ));
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(d.join("van.json"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let frames: Vec<u64> = lines.iter().map(|l| l["frame"].as_u64().unwrap()).collect();
    assert_eq!(frames, vec![1, 2, 3]);
    let (_, van, _) = objects();
    let v = rect_to_velo(van.loc);
    let p = &lines[2]["pose"];
    let (x, y) = (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
    assert!(
        (x - v[0]).abs() < 0.5 && (y - v[1]).abs() < 0.5,
        "the still van tracked at ({x}, {y}), not near ({}, {})",
        v[0],
        v[1]
    );
    // Every object, each over its span.
    ok(&sdftrack(
        &[
            "track",
            "seq.mcap",
            "--all-tracks",
            "-o",
            "all.mcap",
            "--json",
            "all.json",
        ],
        d,
    ));
    let text = std::fs::read_to_string(d.join("all.json")).unwrap();
    let count = |id: &str| {
        text.lines()
            .filter(|l| l.contains(&format!("\"track_id\":\"{id}\"")))
            .count()
    };
    assert_eq!((count("0"), count("1"), count("5")), (4, 3, 1));
}
