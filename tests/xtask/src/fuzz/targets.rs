//! The fuzz targets: what each runs on an input, which properties a run must keep, and how
//! its inputs are made (mutated seeds, or built from an `arbitrary` plan).
//!
//! The point-cloud and box decoders are reached through the public reader: the input is one
//! message, written into an otherwise sound log with [`LogWriter`] and read back with
//! [`read_tracklet`], exactly as a user's file would be. Whole files also go through the
//! streaming [`LogReader`] (the reader `track` uses), which must refuse or accept them as the
//! in-memory reader does and read the same scans.

use super::mcap_bytes;
use super::mutate::{self, Rng};
use arbitrary::{Arbitrary, Unstructured};
use sdftrack::core::model::SdfDecoder;
use sdftrack::log::{
    read_tracklet, LogError, LogReader, LogWriter, ReadOptions, Tracklet, POINT_CLOUD_NAME,
    POINT_CLOUD_SCHEMA, SCENE_UPDATE_NAME, SCENE_UPDATE_SCHEMA, TOPIC_GT_BOXES, TOPIC_POINTS,
};
use serde_json::{json, Value};

/// What a target feeds its input to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Mcap,
    McapStream,
    CloudJson,
    Pc2,
    Scene,
    ModelF32,
    ModelInt8,
}

/// One fuzz target.
#[derive(Debug)]
pub struct Target {
    pub name: &'static str,
    pub about: &'static str,
    pub kind: Kind,
}

pub const TARGETS: [Target; 7] = [
    Target {
        name: "mcap",
        about: "whole MCAP files through sdftrack::log::read_tracklet",
        kind: Kind::Mcap,
    },
    Target {
        name: "mcap-stream",
        about: "whole MCAP files through the streaming sdftrack::log::LogReader (summary, indexes, chunks on demand), checked against read_tracklet",
        kind: Kind::McapStream,
    },
    Target {
        name: "pointcloud-json",
        about: "one foxglove.PointCloud JSON message, read as the scans",
        kind: Kind::CloudJson,
    },
    Target {
        name: "pointcloud2",
        about: "one ROS 2 sensor_msgs/msg/PointCloud2 CDR message, read as the scans",
        kind: Kind::Pc2,
    },
    Target {
        name: "scene-update",
        about: "one foxglove.SceneUpdate JSON message, read as the first scan's boxes",
        kind: Kind::Scene,
    },
    Target {
        name: "model-f32",
        about: "f32 model blobs through sdftrack::model_io::parse_model, then one evaluation",
        kind: Kind::ModelF32,
    },
    Target {
        name: "model-int8",
        about: "int8 model blobs through sdftrack::model_io::parse_qmodel, then one evaluation",
        kind: Kind::ModelInt8,
    },
];

/// The time of the scan the wrapped messages belong to.
const T0: u64 = 1_000_000_000;

/// FNV-1a, for crash file names and per-input choices.
pub fn fnv(b: &[u8]) -> u64 {
    b.iter().fold(0xCBF2_9CE4_8422_2325u64, |h, &x| {
        (h ^ u64::from(x)).wrapping_mul(0x0100_0000_01B3)
    })
}

/// An error is for a person: one non-empty line.
fn check_error(e: &str) -> Result<(), String> {
    if e.trim().is_empty() || e.contains('\n') {
        return Err(format!("the error message is not one line: {e:?}"));
    }
    Ok(())
}

/// What the reader hands the tracker is sound: finite points, one box list per scan, boxes
/// with finite poses and positive finite sizes.
fn check_tracklet(t: &Tracklet) -> Result<(), String> {
    for (i, s) in t.scans.iter().enumerate() {
        if let Some(p) = s.points.iter().find(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(format!("scan {i} has the non-finite point {p:?}"));
        }
    }
    if t.boxes.len() != t.scans.len() {
        return Err(format!(
            "{} box lists for {} scans",
            t.boxes.len(),
            t.scans.len()
        ));
    }
    for (i, bs) in t.boxes.iter().enumerate() {
        for b in bs {
            let x = &b.bbox;
            let pose = [x.pose.x, x.pose.y, x.pose.z, x.pose.yaw];
            let size = [x.l, x.w, x.h];
            if !pose.iter().all(|v| v.is_finite())
                || !size.iter().all(|v| v.is_finite() && *v > 0.0)
            {
                return Err(format!(
                    "scan {i}: box {:?} is not sound: {x:?}",
                    b.track_id
                ));
            }
        }
    }
    if let Some(p) = t
        .true_surface
        .iter()
        .flatten()
        .find(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(format!("the true surface has the non-finite point {p:?}"));
    }
    Ok(())
}

/// Checks a read's result; `Ok(true)` when the log was accepted.
fn check_read(r: Result<Tracklet, LogError>) -> Result<bool, String> {
    match r {
        Ok(t) => check_tracklet(&t).map(|()| true),
        Err(e) => check_error(&e.to_string()).map(|()| false),
    }
}

/// The two readers agree: both accept (with the same scan times and boxes) or both refuse.
/// Where the streaming reader lists messages from a sound summary it may read a file whose
/// data section the in-memory reader's linear pass refuses, so only its acceptance of what
/// the in-memory reader accepts, and the scans then, are required.
fn same_reading(
    streamed: &Result<Tracklet, LogError>,
    whole: &Result<Tracklet, LogError>,
) -> Result<(), String> {
    match (streamed, whole) {
        (Ok(a), Ok(b)) => {
            let times = |t: &Tracklet| t.scans.iter().map(|s| s.time_ns).collect::<Vec<_>>();
            if times(a) != times(b) || a.boxes != b.boxes {
                return Err(format!(
                    "the readers disagree: streamed {} scans, in memory {}",
                    a.scans.len(),
                    b.scans.len()
                ));
            }
            Ok(())
        }
        (Err(e), Ok(b)) => Err(format!(
            "the streaming reader refuses what the in-memory reader reads ({} scans): {e}",
            b.scans.len()
        )),
        _ => Ok(()),
    }
}

fn wrap(f: impl FnOnce(&mut LogWriter) -> Result<(), LogError>) -> Result<Vec<u8>, String> {
    let mut w = LogWriter::in_memory_with(sdftrack::log::Compression::None)
        .map_err(|e| format!("harness: {e}"))?;
    f(&mut w).map_err(|e| format!("harness: writing the log failed: {e}"))?;
    w.finish_to_vec()
        .map_err(|e| format!("harness: finishing the log failed: {e}"))
}

fn read_both(bytes: &[u8], topics: ReadOptions) -> Result<bool, String> {
    let a = check_read(read_tracklet(bytes, &ReadOptions::default()))?;
    Ok(check_read(read_tracklet(bytes, &topics))? || a)
}

/// Evaluates a model that loaded: the code's precomputation, values and gradients.
fn exercise<D: SdfDecoder<64>>(m: &D) {
    let mut code = m.mean_code();
    let points = [[0.0, 0.0, 0.0], [0.31, -0.22, 0.13], [-1.0, 1.0, 0.5]];
    let mut out = [0.0f32; 3];
    let mut grads = [sdftrack::core::model::SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    }; 3];
    let mut dz = [[0.0f32; 64]; 3];
    let mut scratch = D::new_scratch();
    for pass in 0..2 {
        let prepared = m.prepare(&code);
        m.eval(&prepared, &points, &mut out);
        m.eval_grad(&prepared, &points, &mut grads, Some(&mut dz), &mut scratch);
        if pass == 0 {
            code.iter_mut().for_each(|c| *c = -2.0 * *c + 0.5);
        }
    }
    std::hint::black_box((out, grads, dz));
}

impl Target {
    /// Runs one input. `Err` is a broken property (a bug); otherwise whether the input was
    /// accepted (read or loaded) rather than refused with an error.
    pub fn run(&self, input: &[u8]) -> Result<bool, String> {
        match self.kind {
            Kind::Mcap => {
                let accepted = check_read(read_tracklet(input, &ReadOptions::default()))?;
                if fnv(input).is_multiple_of(4) {
                    check_read(read_tracklet(
                        input,
                        &ReadOptions {
                            points_topic: Some(TOPIC_POINTS.into()),
                            boxes_topic: Some(TOPIC_GT_BOXES.into()),
                            track_id: Some("target".into()),
                        },
                    ))?;
                }
                Ok(accepted)
            }
            Kind::McapStream => {
                let opts = ReadOptions::default();
                let streamed =
                    LogReader::from_bytes(input, &opts).and_then(LogReader::into_tracklet);
                let whole = read_tracklet(input, &opts);
                same_reading(&streamed, &whole)?;
                check_read(streamed)
            }
            Kind::CloudJson => {
                let log = wrap(|w| {
                    w.raw_message(
                        TOPIC_POINTS,
                        POINT_CLOUD_NAME,
                        "jsonschema",
                        POINT_CLOUD_SCHEMA.as_bytes(),
                        "json",
                        T0,
                        input,
                    )
                })?;
                read_both(
                    &log,
                    ReadOptions {
                        points_topic: Some(TOPIC_POINTS.into()),
                        ..Default::default()
                    },
                )
            }
            Kind::Pc2 => {
                let log = wrap(|w| w.pointcloud2(TOPIC_POINTS, T0, input))?;
                read_both(
                    &log,
                    ReadOptions {
                        points_topic: Some(TOPIC_POINTS.into()),
                        ..Default::default()
                    },
                )
            }
            Kind::Scene => {
                let log = wrap(|w| {
                    w.point_cloud(
                        TOPIC_POINTS,
                        T0,
                        "lidar",
                        &[[1.0, 2.0, 0.5], [1.5, 2.0, 0.5]],
                    )?;
                    w.raw_message(
                        TOPIC_GT_BOXES,
                        SCENE_UPDATE_NAME,
                        "jsonschema",
                        SCENE_UPDATE_SCHEMA.as_bytes(),
                        "json",
                        T0,
                        input,
                    )
                })?;
                read_both(
                    &log,
                    ReadOptions {
                        boxes_topic: Some(TOPIC_GT_BOXES.into()),
                        ..Default::default()
                    },
                )
            }
            Kind::ModelF32 => match sdftrack::model_io::parse_model(input) {
                Ok(m) => {
                    exercise(&*m);
                    Ok(true)
                }
                Err(e) => check_error(&e.to_string()).map(|()| false),
            },
            Kind::ModelInt8 => match sdftrack::model_io::parse_qmodel(input) {
                Ok(m) => {
                    exercise(&*m);
                    Ok(true)
                }
                Err(e) => check_error(&e.to_string()).map(|()| false),
            },
        }
    }

    /// The most bytes one input may make the code under test allocate: 64 MiB plus 64 times
    /// the input's length (a log's messages, JSON trees and points are a few times its size).
    pub fn allowance(&self, input_len: usize) -> usize {
        (64 << 20) + 64 * input_len
    }

    /// The `i`-th input is a function of the generator's state only: a seed with 1-8 stacked
    /// mutations (1/8 of the time, an input built from an `arbitrary` plan instead).
    /// `pool` holds the message payloads of the corpus, for the MCAP plans.
    pub fn generate(&self, r: &mut Rng, seeds: &[Vec<u8>], pool: &[Vec<u8>]) -> Vec<u8> {
        if seeds.is_empty() || r.chance(1, 8) {
            let len = r.below(4096);
            let raw = r.bytes(len);
            let mut u = Unstructured::new(&raw);
            return self.structured(&mut u, seeds, pool).unwrap_or(raw);
        }
        let mut b = seeds[r.below(seeds.len())].clone();
        let other = &seeds[r.below(seeds.len())];
        let stack = 1 + (r.u64().trailing_zeros() as usize).min(7);
        for _ in 0..stack {
            match self.kind {
                Kind::CloudJson | Kind::Scene if r.chance(2, 3) => match mutate::json(&b, r) {
                    Some(m) => b = m,
                    None => mutate::bytes(&mut b, r, other),
                },
                Kind::Mcap | Kind::McapStream if r.chance(1, 4) => mcap_record_tweak(&mut b, r),
                _ => mutate::bytes(&mut b, r, other),
            }
        }
        match self.kind {
            Kind::Mcap | Kind::McapStream if r.chance(1, 2) => mcap_bytes::zero_crcs(&mut b),
            Kind::ModelF32 | Kind::ModelInt8 if r.chance(9, 10) => mutate::fix_model_crc(&mut b),
            _ => {}
        }
        b
    }

    fn structured(
        &self,
        u: &mut Unstructured,
        seeds: &[Vec<u8>],
        pool: &[Vec<u8>],
    ) -> arbitrary::Result<Vec<u8>> {
        Ok(match self.kind {
            Kind::Mcap | Kind::McapStream => {
                mcap_bytes::build(&mcap_bytes::Plan::arbitrary(u)?, pool)
            }
            Kind::CloudJson => CloudPlan::arbitrary(u)?.build(),
            Kind::Pc2 => Pc2Plan::arbitrary(u)?.build(),
            Kind::Scene => ScenePlan::arbitrary(u)?.build(),
            Kind::ModelF32 | Kind::ModelInt8 => ModelPlan::arbitrary(u)?.build(seeds),
        })
    }
}

/// Sets the length field of one record (top level, or inside an uncompressed chunk) to an
/// interesting value or nudges it by a few bytes.
fn mcap_record_tweak(b: &mut [u8], r: &mut Rng) {
    let mut fields: Vec<usize> = Vec::new();
    for rec in mcap_bytes::records(b) {
        fields.push(rec.at + 1);
        if rec.opcode == mcap_bytes::OP_CHUNK {
            // uncompressed size, compressed length, and the records inside.
            let (s, e) = rec.body;
            fields.push(s + 16);
            let clen = b
                .get(s + 28..s + 32)
                .map_or(0, |x| u32::from_le_bytes([x[0], x[1], x[2], x[3]]) as usize);
            let recs = s + 32 + clen + 8;
            fields.push(s + 32 + clen);
            if clen == 0 && recs <= e {
                for inner in mcap_bytes::walk(&b[recs..e], 0) {
                    fields.push(recs + inner.at + 1);
                }
            }
        }
    }
    if fields.is_empty() {
        return;
    }
    let f = fields[r.below(fields.len())];
    let Some(slot) = b.get_mut(f..f + 8) else {
        return;
    };
    let old = u64::from_le_bytes([
        slot[0], slot[1], slot[2], slot[3], slot[4], slot[5], slot[6], slot[7],
    ]);
    let v = if r.chance(1, 2) {
        mutate::INTERESTING_U64[r.below(mutate::INTERESTING_U64.len())]
    } else {
        old.wrapping_add(r.below(17) as u64).wrapping_sub(8)
    };
    slot.copy_from_slice(&v.to_le_bytes());
}

// ---------------------------------------------------------------------------------------------
// Plans for `arbitrary`.

/// A JSON number (or not quite one).
#[derive(Debug, Arbitrary)]
enum Num {
    Small(u8),
    Unsigned(u64),
    Signed(i64),
    Float(f64),
    Interesting(u8),
    Text,
    Null,
}

impl Num {
    fn value(&self) -> Value {
        match *self {
            Num::Small(v) => json!(v),
            Num::Unsigned(v) => json!(v),
            Num::Signed(v) => json!(v),
            Num::Float(v) => json!(v),
            Num::Interesting(k) => {
                let k = usize::from(k);
                if k % 2 == 0 {
                    json!(mutate::INTERESTING_U64[k / 2 % mutate::INTERESTING_U64.len()])
                } else {
                    json!(mutate::INTERESTING_F64[k / 2 % mutate::INTERESTING_F64.len()])
                }
            }
            Num::Text => json!("1"),
            Num::Null => Value::Null,
        }
    }
}

#[derive(Debug, Arbitrary)]
enum FieldName {
    X,
    Y,
    Z,
    Intensity,
    Other(String),
}

impl FieldName {
    fn text(&self) -> &str {
        match self {
            FieldName::X => "x",
            FieldName::Y => "y",
            FieldName::Z => "z",
            FieldName::Intensity => "intensity",
            FieldName::Other(s) => s,
        }
    }
}

/// A `foxglove.PointCloud` with any numbers in its fields.
#[derive(Debug, Arbitrary)]
struct CloudPlan {
    frame_id: Option<String>,
    pose: Option<([Num; 3], [Num; 4])>,
    stride: Num,
    fields: Vec<(FieldName, Num, Num)>,
    /// Coordinates written as f32 (or f64) little endian, then raw bytes.
    floats: Vec<f64>,
    wide: bool,
    tail: Vec<u8>,
}

impl CloudPlan {
    fn build(&self) -> Vec<u8> {
        let mut data = Vec::new();
        for v in &self.floats {
            if self.wide {
                data.extend_from_slice(&v.to_le_bytes());
            } else {
                data.extend_from_slice(&(*v as f32).to_le_bytes());
            }
        }
        data.extend_from_slice(&self.tail);
        let mut m = serde_json::Map::new();
        m.insert("timestamp".into(), json!({"sec": 1, "nsec": 0}));
        if let Some(f) = &self.frame_id {
            m.insert("frame_id".into(), json!(f));
        }
        if let Some((p, q)) = &self.pose {
            m.insert(
                "pose".into(),
                json!({
                    "position": {"x": p[0].value(), "y": p[1].value(), "z": p[2].value()},
                    "orientation": {"x": q[0].value(), "y": q[1].value(), "z": q[2].value(), "w": q[3].value()},
                }),
            );
        }
        m.insert("point_stride".into(), self.stride.value());
        let fields: Vec<Value> = self
            .fields
            .iter()
            .map(|(name, offset, ty)| {
                json!({"name": name.text(), "offset": offset.value(), "type": ty.value()})
            })
            .collect();
        m.insert("fields".into(), Value::Array(fields));
        use base64::Engine;
        m.insert(
            "data".into(),
            json!(base64::engine::general_purpose::STANDARD.encode(&data)),
        );
        serde_json::to_vec(&Value::Object(m)).unwrap_or_default()
    }
}

/// A u32 field: small, interesting, or any.
#[derive(Debug, Arbitrary)]
enum U32 {
    Small(u8),
    Interesting(u8),
    Any(u32),
}

impl U32 {
    fn get(&self) -> u32 {
        match *self {
            U32::Small(v) => u32::from(v),
            U32::Interesting(k) => {
                mutate::INTERESTING_U64[usize::from(k) % mutate::INTERESTING_U64.len()] as u32
            }
            U32::Any(v) => v,
        }
    }
}

#[derive(Debug, Arbitrary)]
struct Pc2FieldPlan {
    name: FieldName,
    offset: U32,
    datatype: u8,
    count: U32,
}

/// A CDR `sensor_msgs/msg/PointCloud2` whose counts and lengths need not agree.
#[derive(Debug, Arbitrary)]
struct Pc2Plan {
    encapsulation: u8,
    frame_id: String,
    height: U32,
    width: U32,
    fields: Vec<Pc2FieldPlan>,
    fields_count: Option<U32>,
    is_bigendian: u8,
    point_step: U32,
    row_step: Option<U32>,
    floats: Vec<f32>,
    tail: Vec<u8>,
    data_len: Option<U32>,
    cut: Option<u16>,
}

impl Pc2Plan {
    fn build(&self) -> Vec<u8> {
        let be = matches!(self.encapsulation % 4, 0 | 2);
        let mut b = vec![0, self.encapsulation % 5, 0, 0];
        let align = |b: &mut Vec<u8>, n: usize| {
            let pad = (n - (b.len() - 4) % n) % n;
            b.resize(b.len() + pad, 0);
        };
        let u32_ = |b: &mut Vec<u8>, v: u32| {
            let pad = (4 - (b.len() - 4) % 4) % 4;
            b.resize(b.len() + pad, 0);
            b.extend_from_slice(&if be { v.to_be_bytes() } else { v.to_le_bytes() });
        };
        u32_(&mut b, 1);
        u32_(&mut b, 2);
        u32_(&mut b, self.frame_id.len() as u32 + 1);
        b.extend_from_slice(self.frame_id.as_bytes());
        b.push(0);
        let height = self.height.get();
        let width = self.width.get();
        u32_(&mut b, height);
        u32_(&mut b, width);
        let n_fields = self
            .fields_count
            .as_ref()
            .map_or(self.fields.len() as u32, U32::get);
        u32_(&mut b, n_fields);
        for f in &self.fields {
            let name = f.name.text();
            u32_(&mut b, name.len() as u32 + 1);
            b.extend_from_slice(name.as_bytes());
            b.push(0);
            u32_(&mut b, f.offset.get());
            b.push(f.datatype);
            u32_(&mut b, f.count.get());
        }
        b.push(self.is_bigendian);
        let step = self.point_step.get();
        u32_(&mut b, step);
        u32_(
            &mut b,
            self.row_step
                .as_ref()
                .map_or(step.wrapping_mul(width), U32::get),
        );
        let mut data = Vec::new();
        for v in &self.floats {
            data.extend_from_slice(&if self.is_bigendian != 0 {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            });
        }
        data.extend_from_slice(&self.tail);
        u32_(
            &mut b,
            self.data_len.as_ref().map_or(data.len() as u32, U32::get),
        );
        b.extend_from_slice(&data);
        align(&mut b, 1);
        b.push(1);
        if let Some(cut) = self.cut {
            b.truncate(usize::from(cut));
        }
        b
    }
}

#[derive(Debug, Arbitrary)]
struct CubePlan {
    position: Option<[Num; 3]>,
    orientation: Option<[Num; 4]>,
    size: Option<[Num; 3]>,
}

#[derive(Debug, Arbitrary)]
enum Id {
    Target,
    Text(String),
    Number(Num),
}

#[derive(Debug, Arbitrary)]
struct EntityPlan {
    id: Option<Id>,
    cubes: Option<Vec<CubePlan>>,
}

/// A `foxglove.SceneUpdate` with any numbers in its cubes.
#[derive(Debug, Arbitrary)]
struct ScenePlan {
    entities: Option<Vec<EntityPlan>>,
}

impl ScenePlan {
    fn build(&self) -> Vec<u8> {
        let xyz = |v: &[Num; 3]| json!({"x": v[0].value(), "y": v[1].value(), "z": v[2].value()});
        let entities: Option<Vec<Value>> = self.entities.as_ref().map(|es| {
            es.iter()
                .map(|e| {
                    let mut m = serde_json::Map::new();
                    match &e.id {
                        Some(Id::Target) => drop(m.insert("id".into(), json!("target"))),
                        Some(Id::Text(s)) => drop(m.insert("id".into(), json!(s))),
                        Some(Id::Number(n)) => drop(m.insert("id".into(), n.value())),
                        None => {}
                    }
                    m.insert("frame_id".into(), json!("lidar"));
                    if let Some(cubes) = &e.cubes {
                        let cubes: Vec<Value> = cubes
                            .iter()
                            .map(|c| {
                                let mut cube = serde_json::Map::new();
                                let mut pose = serde_json::Map::new();
                                if let Some(p) = &c.position {
                                    pose.insert("position".into(), xyz(p));
                                }
                                if let Some(q) = &c.orientation {
                                    pose.insert(
                                        "orientation".into(),
                                        json!({"x": q[0].value(), "y": q[1].value(), "z": q[2].value(), "w": q[3].value()}),
                                    );
                                }
                                cube.insert("pose".into(), Value::Object(pose));
                                if let Some(s) = &c.size {
                                    cube.insert("size".into(), xyz(s));
                                }
                                Value::Object(cube)
                            })
                            .collect();
                        m.insert("cubes".into(), Value::Array(cubes));
                    }
                    Value::Object(m)
                })
                .collect()
        });
        let mut top = serde_json::Map::new();
        top.insert("deletions".into(), json!([]));
        if let Some(es) = entities {
            top.insert("entities".into(), Value::Array(es));
        }
        serde_json::to_vec(&Value::Object(top)).unwrap_or_default()
    }
}

/// A seed model with its header fields, length and some words replaced.
#[derive(Debug, Arbitrary)]
struct ModelPlan {
    seed: u8,
    version: Option<u16>,
    format: Option<u8>,
    layers: Option<u8>,
    latent: Option<u16>,
    hidden: Option<u16>,
    point_dims: Option<u16>,
    resize: Option<i16>,
    words: Vec<(u32, u32)>,
    fix_crc: bool,
}

impl ModelPlan {
    fn build(&self, seeds: &[Vec<u8>]) -> Vec<u8> {
        let Some(seed) = seeds.get(usize::from(self.seed) % seeds.len().max(1)) else {
            return Vec::new();
        };
        let mut b = seed.clone();
        fn set(b: &mut [u8], at: usize, v: &[u8]) {
            if let Some(slot) = b.get_mut(at..at + v.len()) {
                slot.copy_from_slice(v);
            }
        }
        if let Some(v) = self.version {
            set(&mut b, 4, &v.to_le_bytes());
        }
        if let Some(v) = self.format {
            set(&mut b, 6, &[v]);
        }
        if let Some(v) = self.layers {
            set(&mut b, 7, &[v]);
        }
        for (at, v) in [(8, self.latent), (10, self.hidden), (12, self.point_dims)] {
            if let Some(v) = v {
                set(&mut b, at, &v.to_le_bytes());
            }
        }
        let n = b.len();
        for &(at, v) in &self.words {
            if n > 0 {
                let at = at as usize % n;
                set(&mut b, at - at % 4, &v.to_le_bytes());
            }
        }
        if let Some(d) = self.resize {
            let len = (n as i64 + i64::from(d)).max(0) as usize;
            b.resize(len, 0);
        }
        if self.fix_crc {
            mutate::fix_model_crc(&mut b);
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack::log::{write_tracklet_to_vec_with, Compression, Scan, TrackBox};

    fn tracklet() -> Tracklet {
        Tracklet {
            scans: vec![Scan {
                time_ns: 5,
                frame_id: "lidar".into(),
                points: vec![[1.0, 2.0, 3.0]; 10],
            }],
            boxes: vec![vec![TrackBox {
                track_id: "target".into(),
                bbox: sdftrack::core::geometry::BoundingBox::new(
                    sdftrack::core::geometry::Pose::new(1.0, 2.0, 0.5, 0.1),
                    4.0,
                    1.8,
                    1.5,
                ),
            }]],
            ..Default::default()
        }
    }

    #[test]
    fn the_properties_catch_what_the_tracker_must_not_get() {
        let good = tracklet();
        assert!(check_tracklet(&good).is_ok());
        let mut t = good.clone();
        t.scans[0].points[3][1] = f32::INFINITY;
        assert!(check_tracklet(&t).unwrap_err().contains("non-finite point"));
        let mut t = good.clone();
        t.boxes[0][0].bbox.w = 0.0;
        assert!(check_tracklet(&t).unwrap_err().contains("is not sound"));
        let mut t = good;
        t.boxes.clear();
        assert!(check_tracklet(&t).is_err());
        assert!(check_error("two\nlines").is_err());
        assert!(check_error(" ").is_err());
    }

    #[test]
    fn zeroed_crcs_still_read_and_zstd_reads_the_same() {
        let bytes = write_tracklet_to_vec_with(&tracklet(), Compression::None).unwrap();
        let want = read_tracklet(&bytes, &ReadOptions::default()).unwrap();
        let mut zeroed = bytes.clone();
        mcap_bytes::zero_crcs(&mut zeroed);
        assert_ne!(zeroed, bytes);
        assert_eq!(
            read_tracklet(&zeroed, &ReadOptions::default()).unwrap(),
            want
        );
        let z = mcap_bytes::recompress_zstd(&bytes).unwrap();
        assert!(z.windows(4).any(|w| w == b"zstd"));
        assert_eq!(read_tracklet(&z, &ReadOptions::default()).unwrap(), want);
        // The message walk finds the payloads the log was written with.
        let names: Vec<String> = mcap_bytes::messages(&bytes)
            .into_iter()
            .map(|m| m.0)
            .collect();
        assert_eq!(names, ["foxglove.PointCloud", "foxglove.SceneUpdate"]);
    }

    #[test]
    fn the_streaming_target_fails_when_the_readers_disagree() {
        let t = tracklet();
        let refused = Err(LogError::NotMcap);
        assert!(same_reading(&refused, &Ok(t.clone())).is_err());
        assert!(same_reading(&Ok(t.clone()), &refused).is_ok());
        let mut fewer = t.clone();
        fewer.scans.pop();
        fewer.boxes.pop();
        assert!(same_reading(&Ok(fewer), &Ok(t.clone())).is_err());
        assert!(same_reading(&Ok(t.clone()), &Ok(t)).is_ok());
    }

    #[test]
    fn every_target_runs_its_seeds_clean() {
        let log = write_tracklet_to_vec_with(&tracklet(), Compression::None).unwrap();
        let msgs = mcap_bytes::messages(&log);
        for t in &TARGETS {
            let input = match t.kind {
                Kind::Mcap | Kind::McapStream => log.clone(),
                Kind::CloudJson => msgs[0].1.clone(),
                Kind::Scene => msgs[1].1.clone(),
                Kind::Pc2 => sdftrack::log::encode_pointcloud2(
                    5,
                    "lidar",
                    &[[1.0, 2.0, 3.0]],
                    &sdftrack::log::Pc2Layout::xyz_f32(),
                )
                .unwrap(),
                Kind::ModelF32 => sdftrack::model_io::DEFAULT_MODEL.to_vec(),
                Kind::ModelInt8 => sdftrack::model_io::DEFAULT_QMODEL.to_vec(),
            };
            assert_eq!(t.run(&input), Ok(true), "{}", t.name);
        }
    }
}
