//! The seed corpus, made at the start of every run from our own outputs (the same bytes for
//! the same build): a short simulated tracklet log, its zstd form, a log of ROS 2 PointCloud2
//! scans, the output of `sdftrack track` on the tracklet, each also with its CRCs set to 0;
//! the messages inside them; PointCloud2 messages of several layouts from
//! `encode_pointcloud2`; the shipped f32 and int8 models. Written to `target/fuzz/corpus/`
//! (one folder per target), together with the small hand-made cases committed under
//! `tests/fuzz-corpus/<target>/`.

use super::mcap_bytes;
use super::targets::Kind;
use anyhow::{bail, ensure, Context, Result};
use sdftrack::log::{
    encode_pointcloud2, write_tracklet_to_vec_with, Compression, LogWriter, Numeric, Pc2Field,
    Pc2Layout, Scan, Tracklet, POINT_CLOUD2_NAME, POINT_CLOUD_NAME, SCENE_UPDATE_NAME,
    TOPIC_GT_BOXES, TOPIC_POINTS,
};
use sdftrack::sim::{simulate_frames, suite, SuiteKind};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Scans in the corpus tracklet.
const FRAMES: usize = 3;
/// Points kept per scan: at most this many on and around the target...
const NEAR_POINTS: usize = 300;
/// ... and at most this many of the rest of the scan.
const FAR_POINTS: usize = 100;
/// Messages larger than this (the track output's meshes) are left out of the message seeds:
/// a mutation of them mostly costs parse time.
const MAX_MESSAGE_SEED: usize = 64 * 1024;
/// Points kept of the true surface.
const SURFACE_POINTS: usize = 150;

/// The seeds of each target, by name (file name -> bytes).
#[derive(Debug, Default)]
pub struct Corpus {
    pub mcap: BTreeMap<String, Vec<u8>>,
    pub cloud_json: BTreeMap<String, Vec<u8>>,
    pub pc2: BTreeMap<String, Vec<u8>>,
    pub scene: BTreeMap<String, Vec<u8>>,
    pub model_f32: BTreeMap<String, Vec<u8>>,
    pub model_int8: BTreeMap<String, Vec<u8>>,
}

impl Corpus {
    pub fn of(&self, kind: Kind) -> &BTreeMap<String, Vec<u8>> {
        match kind {
            Kind::Mcap | Kind::McapStream => &self.mcap,
            Kind::CloudJson => &self.cloud_json,
            Kind::Pc2 => &self.pc2,
            Kind::Scene => &self.scene,
            Kind::ModelF32 => &self.model_f32,
            Kind::ModelInt8 => &self.model_int8,
        }
    }
    fn of_mut(&mut self, kind: Kind) -> &mut BTreeMap<String, Vec<u8>> {
        match kind {
            Kind::Mcap | Kind::McapStream => &mut self.mcap,
            Kind::CloudJson => &mut self.cloud_json,
            Kind::Pc2 => &mut self.pc2,
            Kind::Scene => &mut self.scene,
            Kind::ModelF32 => &mut self.model_f32,
            Kind::ModelInt8 => &mut self.model_int8,
        }
    }

    /// Every message payload (the MCAP plans' message bodies).
    pub fn pool(&self) -> Vec<Vec<u8>> {
        self.cloud_json
            .values()
            .chain(self.pc2.values())
            .chain(self.scene.values())
            .cloned()
            .collect()
    }
}

/// A short tracklet of the mini suite, cropped so the log stays small.
fn small_tracklet() -> Tracklet {
    let spec = &suite(SuiteKind::Mini, 1)[0];
    let mut t = simulate_frames(spec, FRAMES).tracklet;
    for (scan, boxes) in t.scans.iter_mut().zip(&t.boxes) {
        let (c, reach) = boxes.first().map_or(([0.0; 3], 0.0), |b| {
            let x = &b.bbox;
            ([x.pose.x, x.pose.y, x.pose.z], 0.75 * x.l.max(x.w) + 1.0)
        });
        let near = |p: &[f32; 3]| {
            let d2: f32 = p.iter().zip(&c).map(|(a, b)| (a - b) * (a - b)).sum();
            d2 < reach * reach
        };
        let (n_near, n_far) =
            scan.points.iter().fold(
                (0, 0),
                |(a, b), p| {
                    if near(p) {
                        (a + 1, b)
                    } else {
                        (a, b + 1)
                    }
                },
            );
        let (step_near, step_far) = ((n_near / NEAR_POINTS).max(1), (n_far / FAR_POINTS).max(1));
        let (mut i_near, mut i_far) = (0usize, 0usize);
        scan.points.retain(|p| {
            let (i, step) = if near(p) {
                i_near += 1;
                (i_near, step_near)
            } else {
                i_far += 1;
                (i_far, step_far)
            };
            i % step == 0
        });
    }
    if let Some(s) = &mut t.true_surface {
        let step = (s.len() / SURFACE_POINTS).max(1);
        *s = s.iter().step_by(step).copied().collect();
    }
    t
}

/// The point layouts of the PointCloud2 seeds: the plain one, and odd ones (big-endian data
/// and CDR, f64 and integer coordinates, padding, fields out of offset order).
fn layouts() -> Vec<(&'static str, Pc2Layout)> {
    let f = |name: &str, offset, ty| Pc2Field {
        name: name.into(),
        offset,
        ty,
    };
    vec![
        ("xyz-f32", Pc2Layout::xyz_f32()),
        (
            "intensity-first-f64-be",
            Pc2Layout {
                fields: vec![
                    f("intensity", 0, Numeric::F32),
                    f("x", 8, Numeric::F64),
                    f("y", 16, Numeric::F64),
                    f("z", 24, Numeric::F64),
                ],
                point_step: 40,
                data_big_endian: true,
                cdr_big_endian: true,
            },
        ),
        (
            "int16-reversed",
            Pc2Layout {
                fields: vec![
                    f("z", 4, Numeric::I16),
                    f("y", 2, Numeric::I16),
                    f("x", 0, Numeric::I16),
                    f("ring", 6, Numeric::U8),
                ],
                point_step: 8,
                data_big_endian: false,
                cdr_big_endian: true,
            },
        ),
        (
            "xy-only-u32",
            Pc2Layout {
                fields: vec![f("x", 0, Numeric::U32), f("y", 4, Numeric::I32)],
                point_step: 12,
                data_big_endian: false,
                cdr_big_endian: false,
            },
        ),
    ]
}

/// `sdftrack track` on `input` (the checked build's binary), its output's bytes.
fn track_output(dir: &Path, input: &[u8]) -> Result<Vec<u8>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let inp = dir.join("track-input.mcap");
    let out = dir.join("track-output.mcap");
    std::fs::write(&inp, input).with_context(|| format!("writing {}", inp.display()))?;
    let _ = std::fs::remove_file(&out);
    let run = Command::new(env!("CARGO"))
        .current_dir(&root)
        .args([
            "run",
            "--quiet",
            "--profile",
            "test",
            "-p",
            "sdftrack",
            "--",
        ])
        .arg("track")
        .arg(&inp)
        .arg("-o")
        .arg(&out)
        .args(["--compression", "none"])
        .output()
        .context("running sdftrack track for the corpus")?;
    if !run.status.success() {
        bail!(
            "sdftrack track on the corpus tracklet failed ({}): {}",
            run.status,
            String::from_utf8_lossy(&run.stderr).trim()
        );
    }
    let bytes = std::fs::read(&out).with_context(|| format!("reading {}", out.display()))?;
    std::fs::remove_file(&inp).ok();
    std::fs::remove_file(&out).ok();
    Ok(bytes)
}

/// Makes the corpus and writes it under `dir` (emptied first).
pub fn generate(dir: &Path, committed: &Path) -> Result<Corpus> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("emptying {}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut c = Corpus::default();
    let err = |e: sdftrack::log::LogError| anyhow::anyhow!("{e}");

    // Logs.
    let t = small_tracklet();
    // Uncompressed chunks, so that mutations reach the records; the zstd and lz4 copies
    // exercise the decompressors.
    let tracklet = write_tracklet_to_vec_with(&t, Compression::None).map_err(err)?;
    let lz4 = write_tracklet_to_vec_with(&t, Compression::Lz4).map_err(err)?;
    let mut w = LogWriter::in_memory_with(Compression::None).map_err(err)?;
    for (k, (scan, boxes)) in t.scans.iter().zip(&t.boxes).enumerate() {
        let (_, layout) = &layouts()[k % layouts().len()];
        let cdr =
            encode_pointcloud2(scan.time_ns, &scan.frame_id, &scan.points, layout).map_err(err)?;
        w.pointcloud2(TOPIC_POINTS, scan.time_ns, &cdr)
            .map_err(err)?;
        w.boxes(
            TOPIC_GT_BOXES,
            scan.time_ns,
            &scan.frame_id,
            boxes,
            sdftrack::log::GT_BOX_COLOR,
        )
        .map_err(err)?;
    }
    let pc2_log = w.finish_to_vec().map_err(err)?;
    let tracked = track_output(dir, &tracklet)?;
    let zstd = mcap_bytes::recompress_zstd(&tracklet).context("recompressing the tracklet")?;
    for (name, bytes) in [
        ("tracklet", &tracklet),
        ("tracklet-zstd", &zstd),
        ("tracklet-lz4", &lz4),
        ("pointcloud2", &pc2_log),
        ("track-output", &tracked),
    ] {
        c.mcap.insert(format!("{name}.mcap"), bytes.clone());
        let mut zeroed = bytes.clone();
        mcap_bytes::zero_crcs(&mut zeroed);
        c.mcap.insert(format!("{name}-no-crc.mcap"), zeroed);
    }

    // Messages: the first two of each schema in each log (but no large meshes).
    for (log, bytes) in [
        ("tracklet", &tracklet),
        ("pointcloud2", &pc2_log),
        ("track-output", &tracked),
    ] {
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for (schema, payload) in mcap_bytes::messages(bytes) {
            let n = seen.entry(schema.clone()).or_default();
            *n += 1;
            if *n > 2 || payload.len() > MAX_MESSAGE_SEED {
                continue;
            }
            let (kind, ext) = match schema.as_str() {
                POINT_CLOUD_NAME => (Kind::CloudJson, "json"),
                SCENE_UPDATE_NAME => (Kind::Scene, "json"),
                POINT_CLOUD2_NAME => (Kind::Pc2, "cdr"),
                _ => continue,
            };
            let stem = schema.rsplit(['.', '/']).next().unwrap_or("message");
            c.of_mut(kind)
                .insert(format!("{log}-{stem}-{n}.{ext}"), payload);
        }
    }
    let scan: &Scan = t
        .scans
        .first()
        .context("the corpus tracklet has no scans")?;
    let few: Vec<[f32; 3]> = scan.points.iter().take(40).copied().collect();
    for (name, layout) in layouts() {
        let cdr = encode_pointcloud2(scan.time_ns, "lidar", &few, &layout).map_err(err)?;
        c.pc2.insert(format!("encoded-{name}.cdr"), cdr);
    }
    ensure!(
        !c.cloud_json.is_empty() && !c.scene.is_empty() && !c.pc2.is_empty(),
        "the corpus logs gave no messages of some kind"
    );

    // Models.
    c.model_f32.insert(
        "default.sdfm".into(),
        sdftrack::model_io::DEFAULT_MODEL.to_vec(),
    );
    c.model_int8.insert(
        "default_int8.sdfm".into(),
        sdftrack::model_io::DEFAULT_QMODEL.to_vec(),
    );

    // Write them out, then add the committed cases.
    for t in &super::targets::TARGETS {
        let sub = dir.join(t.name);
        std::fs::create_dir_all(&sub)?;
        for (name, bytes) in c.of(t.kind) {
            std::fs::write(sub.join(name), bytes)?;
        }
        let extra = committed.join(t.name);
        if extra.is_dir() {
            let mut files: Vec<_> = std::fs::read_dir(&extra)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file())
                .collect();
            files.sort();
            for p in files {
                let name = format!(
                    "committed-{}",
                    p.file_name()
                        .map(|n| n.to_string_lossy())
                        .unwrap_or_default()
                );
                let bytes =
                    std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
                c.of_mut(t.kind).insert(name, bytes);
            }
        }
    }
    Ok(c)
}
