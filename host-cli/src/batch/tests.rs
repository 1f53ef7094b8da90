use super::*;
use crate::pipeline::TrackedFrame;

fn entries(text: &str) -> anyhow::Result<Vec<Entry>> {
    parse_manifest(text, Path::new("base"), "m.tsv")
}

#[test]
fn manifest_lines_name_a_log_and_optionally_a_track_or_a_first_box() {
    let e = entries(
        "# suite\na.mcap\n\n  \nsub/b c.mcap\tcar_7\r\nc.mcap\tinit=1,2,0.5,0.1,4.2,1.8,1.5\n",
    )
    .unwrap();
    assert_eq!(e.len(), 3);
    assert_eq!((e[0].index, e[0].line), (0, 2));
    assert_eq!(e[0].start, Start::Default);
    assert_eq!(e[0].log_path, Path::new("base/a.mcap"));
    // Spaces belong to the path; the tab separates the spec.
    assert_eq!(e[1].log, "sub/b c.mcap");
    assert_eq!(e[1].start, Start::TrackId("car_7".into()));
    assert_eq!((e[1].index, e[1].line), (1, 5));
    let Start::Init(b) = e[2].start else {
        panic!("{:?}", e[2].start)
    };
    assert_eq!((b.pose.x, b.pose.yaw, b.l, b.h), (1.0, 0.1, 4.2, 1.5));
    assert_eq!(e[2].output_name(), "00002-c");
    assert_eq!(e[1].output_name(), "00001-b_c");
}

#[test]
fn bad_manifest_lines_are_refused_with_their_line_number() {
    for (text, says) in [
        ("a.mcap\n\tcar\n", "line 2: no log file named"),
        (
            "a.mcap\tx\ty\n",
            "line 1: more than two tab-separated fields",
        ),
        (
            "a.mcap\tinit=1,2,3\n",
            "line 1: init=1,2,3: expected 7 values",
        ),
        ("a.mcap\tinit=1,2,3,0,0,1,1\n", "sizes must be positive"),
        ("\n# nothing\n", "lists no tracklets"),
    ] {
        let err = entries(text).unwrap_err().to_string();
        assert!(
            err.contains(says) && err.contains("m.tsv"),
            "{text:?}: {err}"
        );
    }
}

#[test]
fn shards_split_the_entries_without_overlap() {
    assert_eq!(Shard::parse("0/1").unwrap(), Shard::default());
    let shards: Vec<Shard> = (0..3)
        .map(|i| Shard::parse(&format!("{i}/3")).unwrap())
        .collect();
    for k in 0..20 {
        assert_eq!(shards.iter().filter(|s| s.contains(k)).count(), 1, "{k}");
    }
    assert_eq!(shards[2].summary_name(), "summary-2-of-3.json");
    for (bad, says) in [
        ("3/3", "from 0 to N-1"),
        ("0/0", "from 0 to N-1"),
        ("1", "expected I/N"),
        ("a/2", "not a whole number"),
    ] {
        let err = Shard::parse(bad).unwrap_err();
        assert!(err.contains(says), "{bad}: {err}");
    }
}

#[test]
fn flags_give_the_commands_configuration_and_label() {
    let f = TrackerFlags {
        preset: Preset::Paper,
        no_chamfer: true,
        adapt_frames: Some(5),
        ..TrackerFlags::default()
    };
    let c = f.config();
    assert_eq!(c.solver, sdftrack_core::track::Solver::Paper);
    assert!(!c.use_chamfer && c.use_shape_loss && c.use_regulariser);
    assert_eq!(c.adapt_frames, 5);
    assert_eq!(f.label(), "paper --no-chamfer --adapt-frames 5");
    assert_eq!(TrackerFlags::default().config(), TrackerConfig::fast());
    assert_eq!(TrackerFlags::default().label(), "fast");
    assert!(Preset::parse("slow")
        .unwrap_err()
        .contains("\"fast\", \"paper\" or \"embedded\""));
    for p in [Preset::Fast, Preset::Paper, Preset::Embedded] {
        assert_eq!(Preset::parse(p.name()), Ok(p));
    }
    let embedded = TrackerFlags {
        preset: Preset::Embedded,
        ..TrackerFlags::default()
    };
    assert_eq!(embedded.config(), TrackerConfig::embedded());
    assert_eq!(embedded.label(), "embedded");
}

fn frame(x: f32, code: Vec<f32>) -> TrackedFrame {
    TrackedFrame {
        time_ns: 100,
        result: FrameResult {
            pose: Pose::new(x, -0.1, 0.7, 0.3),
            bbox: BoundingBox::new(Pose::new(x, -0.1, 0.7, 0.3), 4.1, 1.7, 1.4),
            points_used: 12,
            points_in_crop: 40,
            invalid_points: 1,
            sdf_loss: 0.001,
            chamfer_loss: 0.02,
            iterations: 6,
            shape_updated: true,
            health: Health::FewPoints,
        },
        object_points: Vec::new(),
        code,
    }
}

#[test]
fn a_result_file_reads_back_to_the_same_bits() {
    let code: Vec<f32> = (0..64).map(|i| (i as f32 * 0.37).sin() / 3.0).collect();
    let xs = [1.0f32 / 3.0, 12.345_679, f32::NAN, -0.1];
    let run = TrackRun {
        first_scan: 0,
        track_id: "car".into(),
        first_box: BoundingBox::new(Pose::new(1.0 / 3.0, 2.0, 0.7, 0.1), 4.1, 1.7, 1.4),
        frames: xs.iter().map(|&x| frame(x, code.clone())).collect(),
        history: Vec::new(),
        model_scale: 0.88 / 4.1,
        seconds: 0.5,
    };
    // Every health the tracker reports reads back as itself.
    let healths = [
        Health::Unexplained,
        Health::Ok,
        Health::Lost,
        Health::NoPoints,
    ];
    let mut run = run;
    for (f, h) in run.frames.iter_mut().zip(healths) {
        f.result.health = h;
    }
    let entry = Entry::new(7, 9, "a.mcap", "car", Path::new("d")).unwrap();
    let settings = Settings::default();
    let v = result_json(
        &entry,
        10,
        Path::new("d/a.mcap"),
        &run,
        &settings,
        0xabcd,
        None,
        &[],
    );
    // Through text, as the files are.
    let v: Value = serde_json::from_str(&serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let back = parse_result(&v, Path::new("r.json")).unwrap();
    assert_eq!(
        (back.index, back.manifest_entries, back.model_crc),
        (7, 10, 0xabcd)
    );
    assert_eq!(back.label, "fast");
    assert_eq!(back.run.track_id, "car");
    assert_eq!(back.run.first_box, run.first_box);
    assert_eq!(back.run.model_scale.to_bits(), run.model_scale.to_bits());
    assert_eq!(back.run.final_code(), code.as_slice());
    for (a, b) in back.run.frames.iter().zip(&run.frames) {
        let (p, q) = (a.result.bbox, b.result.bbox);
        assert_eq!(
            (p.l.to_bits(), p.w.to_bits(), p.h.to_bits()),
            (q.l.to_bits(), q.w.to_bits(), q.h.to_bits())
        );
        if q.pose.x.is_finite() {
            for (u, w) in [
                (p.pose.x, q.pose.x),
                (p.pose.y, q.pose.y),
                (p.pose.z, q.pose.z),
                (p.pose.yaw, q.pose.yaw),
            ] {
                assert_eq!(u.to_bits(), w.to_bits(), "{u} {w}");
            }
            assert_eq!(a.result.health, b.result.health);
        } else {
            // A non-finite pose is left out of the JSON (flagged NonFinite) and reads back as NaN.
            assert!([p.pose.x, p.pose.y, p.pose.z, p.pose.yaw]
                .iter()
                .all(|v| v.is_nan()));
            assert_eq!(a.result.health, Health::Lost);
        }
        assert_eq!(a.time_ns, 100);
        assert_eq!(a.result.points_used, 12);
    }
    assert!(parse_result(&json!({"format": "x"}), Path::new("r.json"))
        .unwrap_err()
        .contains("not a result file"));
}

#[test]
fn status_tells_a_finished_entry_from_another_entrys_or_settings_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let entry = Entry::new(0, 1, "a.mcap", "", out).unwrap();
    let settings = Settings::default();
    assert_eq!(status(&entry, out, &settings, 1), Status::Pending);
    let run = TrackRun {
        first_scan: 0,
        track_id: "target".into(),
        first_box: BoundingBox::new(Pose::default(), 4.0, 2.0, 1.5),
        frames: vec![frame(0.0, vec![0.0; 64])],
        history: Vec::new(),
        model_scale: 0.22,
        seconds: 0.1,
    };
    let v = result_json(&entry, 1, &entry.log_path, &run, &settings, 1, None, &[]);
    std::fs::write(output_paths(&entry, out).0, v.to_string()).unwrap();
    assert_eq!(status(&entry, out, &settings, 1), Status::Complete);
    let Status::Conflict(why) = status(&entry, out, &settings, 2) else {
        panic!()
    };
    assert!(why.contains("model"), "{why}");
    let paper = Settings {
        tracker: TrackerFlags {
            preset: Preset::Paper,
            ..TrackerFlags::default()
        },
        ..Settings::default()
    };
    let Status::Conflict(why) = status(&entry, out, &paper, 1) else {
        panic!()
    };
    assert!(why.contains("other settings (fast)"), "{why}");
    let other = Entry::new(0, 1, "b.mcap", "", out).unwrap();
    // Another log whose output name is the same one (a different manifest).
    std::fs::rename(output_paths(&entry, out).0, output_paths(&other, out).0).unwrap();
    let Status::Conflict(why) = status(&other, out, &settings, 1) else {
        panic!()
    };
    assert!(why.contains("a.mcap"), "{why}");
    let err = pending([&other], out, &settings, 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("belong to another manifest"), "{err}");
}

#[test]
fn result_names_and_stale_temporaries() {
    assert!(is_result_name("00012-t000.json"));
    assert!(is_result_name("123456-x.json"));
    assert!(!is_result_name("summary-0-of-1.json"));
    assert!(!is_result_name("0012-t.json"));
    assert!(!is_result_name(".00012-t000.json.tmp12-3"));
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("00001-a.json");
    for n in [
        ".00001-a.json.tmp123-4",
        ".00001-a.json.bak9-0",
        ".00001-a.json.tmpx",
        "00001-a.ply",
    ] {
        std::fs::write(dir.path().join(n), b"x").unwrap();
    }
    remove_stale_temporaries(&target);
    let mut left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, vec![".00001-a.json.tmpx", "00001-a.ply"]);
}
