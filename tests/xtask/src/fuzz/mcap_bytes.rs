//! MCAP at the byte level, for the fuzzer: the record walk (opcode, u64 length, body), CRC
//! fields set to 0 ("not computed" in the MCAP spec, so mutated bytes get past the CRC checks
//! to the parsers), chunks recompressed with zstd, and files built from an `arbitrary` plan
//! whose lengths, sizes and CRCs may lie.

use arbitrary::Arbitrary;

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

pub const OP_HEADER: u8 = 0x01;
pub const OP_FOOTER: u8 = 0x02;
pub const OP_SCHEMA: u8 = 0x03;
pub const OP_CHANNEL: u8 = 0x04;
pub const OP_MESSAGE: u8 = 0x05;
pub const OP_CHUNK: u8 = 0x06;
pub const OP_MESSAGE_INDEX: u8 = 0x07;
pub const OP_METADATA: u8 = 0x0C;
pub const OP_DATA_END: u8 = 0x0F;

/// One record of a top-level walk: where its opcode is, the opcode, the body's range.
#[derive(Debug, Clone, Copy)]
pub struct RecordAt {
    pub at: usize,
    pub opcode: u8,
    pub body: (usize, usize),
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

/// The records from `start` on, as long as each lies inside `b`.
pub fn walk(b: &[u8], start: usize) -> Vec<RecordAt> {
    let mut out = Vec::new();
    let mut pos = start;
    while let (Some(&opcode), Some(len)) = (b.get(pos), u64_at(b, pos + 1)) {
        let body = pos + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)) else {
            break;
        };
        if end > b.len() {
            break;
        }
        out.push(RecordAt {
            at: pos,
            opcode,
            body: (body, end),
        });
        pos = end;
    }
    out
}

/// The top-level records of a file (after the magic).
pub fn records(b: &[u8]) -> Vec<RecordAt> {
    if b.get(..8) != Some(&MAGIC[..]) {
        return Vec::new();
    }
    walk(b, 8)
}

/// Sets the chunk, data-section and summary CRCs to 0 (not computed).
pub fn zero_crcs(b: &mut [u8]) {
    for r in records(b) {
        let (s, e) = r.body;
        let field = match r.opcode {
            OP_CHUNK => Some(s + 24),
            OP_DATA_END => Some(s),
            OP_FOOTER => Some(s + 16),
            _ => None,
        };
        if let Some(f) = field.filter(|f| f + 4 <= e) {
            b[f..f + 4].fill(0);
        }
    }
}

fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

/// The file with every uncompressed chunk rewritten as zstd and no indexes or summary (they
/// point at the old offsets), as a recorder that compresses writes it; `None` when the walk
/// finds no chunk.
pub fn recompress_zstd(b: &[u8]) -> Option<Vec<u8>> {
    let mut out = MAGIC.to_vec();
    let mut chunks = 0;
    for r in records(b) {
        let body = &b[r.body.0..r.body.1];
        match r.opcode {
            OP_CHUNK => {
                let head = body.get(..28)?;
                if u32_at(body, 28)? != 0 {
                    return None;
                }
                let rlen = usize::try_from(u64_at(body, 32)?).ok()?;
                let recs = body.get(40..40 + rlen)?;
                let packed = ruzstd::encoding::compress_to_vec(
                    recs,
                    ruzstd::encoding::CompressionLevel::Fastest,
                );
                let mut c = head.to_vec();
                c.extend_from_slice(&4u32.to_le_bytes());
                c.extend_from_slice(b"zstd");
                c.extend_from_slice(&(packed.len() as u64).to_le_bytes());
                c.extend_from_slice(&packed);
                record(&mut out, OP_CHUNK, &c);
                chunks += 1;
            }
            OP_MESSAGE_INDEX => {}
            OP_DATA_END => {
                record(&mut out, OP_DATA_END, &0u32.to_le_bytes());
                break;
            }
            op => record(&mut out, op, body),
        }
    }
    (chunks > 0).then_some(())?;
    record(&mut out, OP_FOOTER, &[0u8; 20]);
    out.extend_from_slice(MAGIC);
    Some(out)
}

/// The message payloads of a file with their channel's schema name (uncompressed chunks and
/// top-level messages), in file order.
pub fn messages(b: &[u8]) -> Vec<(String, Vec<u8>)> {
    let mut schemas = std::collections::BTreeMap::new();
    let mut channels = std::collections::BTreeMap::new();
    let mut out = Vec::new();
    let mut visit = |recs: Vec<RecordAt>, b: &[u8], out: &mut Vec<(String, Vec<u8>)>| {
        for r in recs {
            let body = &b[r.body.0..r.body.1];
            match r.opcode {
                OP_SCHEMA => {
                    if let (Some(id), Some(name)) = (body.get(..2), string_at(body, 2)) {
                        schemas.insert(u16::from_le_bytes([id[0], id[1]]), name);
                    }
                }
                OP_CHANNEL => {
                    if let Some(ids) = body.get(..4) {
                        let schema = u16::from_le_bytes([ids[2], ids[3]]);
                        channels.insert(
                            u16::from_le_bytes([ids[0], ids[1]]),
                            schemas.get(&schema).cloned().unwrap_or_default(),
                        );
                    }
                }
                OP_MESSAGE => {
                    if let (Some(id), Some(data)) = (body.get(..2), body.get(22..)) {
                        let ch = u16::from_le_bytes([id[0], id[1]]);
                        let name = channels.get(&ch).cloned().unwrap_or_default();
                        out.push((name, data.to_vec()));
                    }
                }
                _ => {}
            }
        }
    };
    for r in records(b) {
        let body = &b[r.body.0..r.body.1];
        if r.opcode == OP_CHUNK {
            let Some(rlen) = u64_at(body, 32).and_then(|l| usize::try_from(l).ok()) else {
                continue;
            };
            if u32_at(body, 28) != Some(0) {
                continue;
            }
            if let Some(recs) = body.get(40..40 + rlen) {
                visit(walk(recs, 0), recs, &mut out);
            }
        } else {
            visit(vec![r], b, &mut out);
        }
    }
    out
}

fn string_at(b: &[u8], at: usize) -> Option<String> {
    let n = u32_at(b, at)? as usize;
    String::from_utf8(b.get(at + 4..at + 4 + n)?.to_vec()).ok()
}

// ---------------------------------------------------------------------------------------------
// Files from an `arbitrary` plan.

/// A schema name: the ones the reader looks for, or any.
#[derive(Debug, Arbitrary)]
pub enum SchemaName {
    PointCloud,
    PointCloud2,
    Ros1PointCloud2,
    SceneUpdate,
    Other(String),
}

/// A message or schema encoding.
#[derive(Debug, Arbitrary)]
pub enum Encoding {
    Json,
    Cdr,
    JsonSchema,
    Ros2Msg,
    Empty,
    Other(String),
}

/// A topic.
#[derive(Debug, Arbitrary)]
pub enum Topic {
    Points,
    Boxes,
    Shape,
    Other(String),
}

/// A message body: a payload of the seed corpus (as is or with a few bytes set), or any bytes.
#[derive(Debug, Arbitrary)]
pub enum Payload {
    Seed(u16),
    PatchedSeed(u16, Vec<(u16, u8)>),
    Bytes(Vec<u8>),
}

/// A log time: small (so messages share times with scans) or any.
#[derive(Debug, Arbitrary)]
pub enum Time {
    Small(u8),
    Any(u64),
}

/// A record inside a chunk or at the top level.
#[derive(Debug, Arbitrary)]
pub enum Inner {
    Schema {
        id: u16,
        name: SchemaName,
        encoding: Encoding,
        data: Vec<u8>,
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: Topic,
        encoding: Encoding,
        metadata: Vec<(String, String)>,
    },
    Message {
        channel_id: u16,
        sequence: u32,
        log_time: Time,
        payload: Payload,
    },
    Metadata {
        name: String,
        entries: Vec<(String, String)>,
    },
    Raw {
        opcode: u8,
        body: Vec<u8>,
    },
}

/// A CRC field: 0 (absent), the right value, or any.
#[derive(Debug, Arbitrary)]
pub enum Crc {
    Zero,
    Right,
    Any(u32),
}

/// A top-level record.
#[derive(Debug, Arbitrary)]
pub enum Outer {
    Header {
        profile: String,
    },
    Record(Inner),
    Chunk {
        records: Vec<Inner>,
        zstd: bool,
        crc: Crc,
        /// Replaces the true uncompressed size.
        claimed_size: Option<u64>,
        /// Replaces the true compressed length.
        claimed_len: Option<u64>,
    },
    /// Bends the length field of the record before it by this much.
    LengthLie(i64),
}

/// A whole file.
#[derive(Debug, Arbitrary)]
pub struct Plan {
    pub start_magic: bool,
    pub records: Vec<Outer>,
    pub data_end: Option<Crc>,
    pub footer: bool,
    pub end_magic: bool,
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn put_map(out: &mut Vec<u8>, entries: &[(String, String)]) {
    let mut m = Vec::new();
    for (k, v) in entries {
        put_str(&mut m, k);
        put_str(&mut m, v);
    }
    out.extend_from_slice(&(m.len() as u32).to_le_bytes());
    out.extend_from_slice(&m);
}

impl SchemaName {
    fn text(&self) -> &str {
        match self {
            Self::PointCloud => "foxglove.PointCloud",
            Self::PointCloud2 => "sensor_msgs/msg/PointCloud2",
            Self::Ros1PointCloud2 => "sensor_msgs/PointCloud2",
            Self::SceneUpdate => "foxglove.SceneUpdate",
            Self::Other(s) => s,
        }
    }
}

impl Encoding {
    fn text(&self) -> &str {
        match self {
            Self::Json => "json",
            Self::Cdr => "cdr",
            Self::JsonSchema => "jsonschema",
            Self::Ros2Msg => "ros2msg",
            Self::Empty => "",
            Self::Other(s) => s,
        }
    }
}

impl Topic {
    fn text(&self) -> &str {
        match self {
            Self::Points => "/lidar/points",
            Self::Boxes => "/gt/boxes",
            Self::Shape => "/gt/shape",
            Self::Other(s) => s,
        }
    }
}

fn payload(p: &Payload, pool: &[Vec<u8>]) -> Vec<u8> {
    let pick = |i: u16| -> Vec<u8> {
        if pool.is_empty() {
            Vec::new()
        } else {
            pool[usize::from(i) % pool.len()].clone()
        }
    };
    match p {
        Payload::Seed(i) => pick(*i),
        Payload::PatchedSeed(i, patches) => {
            let mut b = pick(*i);
            if !b.is_empty() {
                for &(at, v) in patches {
                    let n = b.len();
                    b[usize::from(at) % n] = v;
                }
            }
            b
        }
        Payload::Bytes(b) => b.clone(),
    }
}

fn inner(out: &mut Vec<u8>, r: &Inner, pool: &[Vec<u8>]) {
    let mut b = Vec::new();
    let op = match r {
        Inner::Schema {
            id,
            name,
            encoding,
            data,
        } => {
            b.extend_from_slice(&id.to_le_bytes());
            put_str(&mut b, name.text());
            put_str(&mut b, encoding.text());
            b.extend_from_slice(&(data.len() as u32).to_le_bytes());
            b.extend_from_slice(data);
            OP_SCHEMA
        }
        Inner::Channel {
            id,
            schema_id,
            topic,
            encoding,
            metadata,
        } => {
            b.extend_from_slice(&id.to_le_bytes());
            b.extend_from_slice(&schema_id.to_le_bytes());
            put_str(&mut b, topic.text());
            put_str(&mut b, encoding.text());
            put_map(&mut b, metadata);
            OP_CHANNEL
        }
        Inner::Message {
            channel_id,
            sequence,
            log_time,
            payload: p,
        } => {
            let t = match log_time {
                Time::Small(t) => u64::from(*t),
                Time::Any(t) => *t,
            };
            b.extend_from_slice(&channel_id.to_le_bytes());
            b.extend_from_slice(&sequence.to_le_bytes());
            b.extend_from_slice(&t.to_le_bytes());
            b.extend_from_slice(&t.to_le_bytes());
            b.extend_from_slice(&payload(p, pool));
            OP_MESSAGE
        }
        Inner::Metadata { name, entries } => {
            put_str(&mut b, name);
            put_map(&mut b, entries);
            OP_METADATA
        }
        Inner::Raw { opcode, body } => {
            b.extend_from_slice(body);
            *opcode
        }
    };
    record(out, op, &b);
}

/// The bytes of `plan`; message payloads `Seed(i)` come from `pool`.
pub fn build(plan: &Plan, pool: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::new();
    if plan.start_magic {
        out.extend_from_slice(MAGIC);
    }
    let mut last_len_field: Option<usize> = None;
    for r in &plan.records {
        let at = out.len();
        match r {
            Outer::Header { profile } => {
                let mut b = Vec::new();
                put_str(&mut b, profile);
                put_str(&mut b, "fuzz");
                record(&mut out, OP_HEADER, &b);
            }
            Outer::Record(i) => inner(&mut out, i, pool),
            Outer::Chunk {
                records: recs,
                zstd,
                crc,
                claimed_size,
                claimed_len,
            } => {
                let mut plain = Vec::new();
                for i in recs {
                    inner(&mut plain, i, pool);
                }
                let data = if *zstd {
                    ruzstd::encoding::compress_to_vec(
                        &plain[..],
                        ruzstd::encoding::CompressionLevel::Fastest,
                    )
                } else {
                    plain.clone()
                };
                let mut b = Vec::new();
                b.extend_from_slice(&0u64.to_le_bytes());
                b.extend_from_slice(&u64::MAX.to_le_bytes());
                b.extend_from_slice(&claimed_size.unwrap_or(plain.len() as u64).to_le_bytes());
                let crc = match crc {
                    Crc::Zero => 0,
                    Crc::Right => crc32fast::hash(&plain),
                    Crc::Any(c) => *c,
                };
                b.extend_from_slice(&crc.to_le_bytes());
                put_str(&mut b, if *zstd { "zstd" } else { "" });
                b.extend_from_slice(&claimed_len.unwrap_or(data.len() as u64).to_le_bytes());
                b.extend_from_slice(&data);
                record(&mut out, OP_CHUNK, &b);
            }
            Outer::LengthLie(d) => {
                if let Some(f) = last_len_field {
                    let len = u64_at(&out, f).unwrap_or(0).wrapping_add(*d as u64);
                    out[f..f + 8].copy_from_slice(&len.to_le_bytes());
                }
                continue;
            }
        }
        last_len_field = Some(at + 1);
    }
    if let Some(crc) = &plan.data_end {
        let c = match crc {
            Crc::Zero => 0,
            Crc::Right => crc32fast::hash(&out),
            Crc::Any(c) => *c,
        };
        record(&mut out, OP_DATA_END, &c.to_le_bytes());
    }
    if plan.footer {
        record(&mut out, OP_FOOTER, &[0u8; 20]);
    }
    if plan.end_magic {
        out.extend_from_slice(MAGIC);
    }
    out
}
