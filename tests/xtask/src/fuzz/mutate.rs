//! Byte and structure mutations. Each takes the input and a seeded generator, so the n-th
//! input of a run is the same on every machine.

use base64::Engine;
use sdftrack::core::rng::SplitMix64;
use serde_json::Value;

/// A seeded generator with the helpers the mutators need.
#[derive(Debug, Clone)]
pub struct Rng(pub SplitMix64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(SplitMix64::new(seed))
    }
    pub fn u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in `[0, n)`; 0 when `n == 0`.
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.u64() % n as u64) as usize
        }
    }
    /// True with probability `num / den`.
    pub fn chance(&mut self, num: usize, den: usize) -> bool {
        self.below(den) < num
    }
    pub fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.u64() as u8).collect()
    }
}

/// Integers that break length and offset arithmetic.
pub const INTERESTING_U64: [u64; 16] = [
    0,
    1,
    2,
    7,
    8,
    0x7F,
    0x80,
    0xFF,
    0xFFFF,
    0x7FFF_FFFF,
    0x8000_0000,
    0xFFFF_FFFF,
    0x1_0000_0000,
    0x7FFF_FFFF_FFFF_FFFF,
    0x8000_0000_0000_0000,
    u64::MAX,
];

/// Floats that break arithmetic and f64 -> f32 conversions.
pub const INTERESTING_F64: [f64; 12] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    1e39,
    -1e39,
    f64::MAX,
    f64::MIN_POSITIVE,
    5e-324,
    1e-45,
    3.4028236e38,
];

/// Writes the little- or big-endian bytes of `v` (`width` bytes) at `at`, as far as they fit.
fn put(b: &mut [u8], at: usize, v: u64, width: usize, big: bool) {
    let le = v.to_le_bytes();
    for k in 0..width {
        let byte = if big { le[width - 1 - k] } else { le[k] };
        if let Some(slot) = b.get_mut(at + k) {
            *slot = byte;
        }
    }
}

fn get(b: &[u8], at: usize, width: usize) -> u64 {
    let mut v = 0u64;
    for k in (0..width).rev() {
        v = (v << 8) | u64::from(b.get(at + k).copied().unwrap_or(0));
    }
    v
}

/// An offset of the input, aligned to `align` with probability 3/4 (fields sit on alignment).
fn offset(r: &mut Rng, len: usize, align: usize) -> usize {
    let at = r.below(len);
    if r.chance(3, 4) {
        at - at % align
    } else {
        at
    }
}

/// One random byte-level mutation: bit flips, byte sets, interesting integers and floats,
/// truncation, deletion, duplication, insertion, a splice with `other`, small arithmetic on an
/// integer field (length-field tweaks).
pub fn bytes(b: &mut Vec<u8>, r: &mut Rng, other: &[u8]) {
    if b.is_empty() {
        let n = 1 + r.below(16);
        *b = r.bytes(n);
        return;
    }
    let n = b.len();
    match r.below(12) {
        0 => {
            let at = r.below(n);
            b[at] ^= 1 << r.below(8);
        }
        1 => {
            let at = r.below(n);
            b[at] = r.u64() as u8;
        }
        2 => {
            let at = r.below(n);
            b[at] = [0, 1, 0x7F, 0x80, 0xFF][r.below(5)];
        }
        3 => {
            let width = [1, 2, 4, 8][r.below(4)];
            let at = offset(r, n, width);
            let mut v = INTERESTING_U64[r.below(INTERESTING_U64.len())];
            if r.chance(1, 4) {
                // A length that is almost right.
                v = (n as u64).wrapping_add(r.below(17) as u64).wrapping_sub(8);
            }
            let big = r.chance(1, 4);
            put(b, at, v, width, big);
        }
        4 => {
            let v = INTERESTING_F64[r.below(INTERESTING_F64.len())];
            let big = r.chance(1, 4);
            if r.chance(1, 2) {
                let at = offset(r, n, 4);
                put(b, at, u64::from((v as f32).to_bits()), 4, big);
            } else {
                let at = offset(r, n, 8);
                put(b, at, v.to_bits(), 8, big);
            }
        }
        5 => b.truncate(r.below(n)),
        6 => {
            let at = r.below(n);
            let len = 1 + r.below((n - at).min(64));
            b.drain(at..at + len);
        }
        7 => {
            let from = r.below(n);
            let len = 1 + r.below((n - from).min(256));
            let piece = b[from..from + len].to_vec();
            let at = r.below(n + 1);
            b.splice(at..at, piece);
        }
        8 => {
            let at = r.below(n + 1);
            let len = 1 + r.below(16);
            let piece = r.bytes(len);
            b.splice(at..at, piece);
        }
        9 if !other.is_empty() => {
            let cut = r.below(n + 1);
            let from = r.below(other.len());
            b.truncate(cut);
            b.extend_from_slice(&other[from..]);
        }
        _ => {
            let width = [1, 2, 4, 8][r.below(4)];
            let at = offset(r, n, width);
            let delta = 1 + r.below(16) as u64;
            let v = get(b, at, width);
            let v = if r.chance(1, 2) {
                v.wrapping_add(delta)
            } else {
                v.wrapping_sub(delta)
            };
            put(b, at, v, width, false);
        }
    }
}

/// A JSON number that breaks integer conversion, f32 conversion or sign checks.
fn interesting_number(r: &mut Rng) -> Value {
    const TEXT: [&str; 14] = [
        "0",
        "-1",
        "1",
        "4294967295",
        "4294967296",
        "18446744073709551615",
        "18446744073709551614",
        "9223372036854775807",
        "-9223372036854775808",
        "1e39",
        "-1e39",
        "1e308",
        "0.5",
        "-0.0",
    ];
    serde_json::from_str(TEXT[r.below(TEXT.len())]).unwrap_or(Value::Null)
}

fn any_value(r: &mut Rng) -> Value {
    match r.below(7) {
        0 => Value::Null,
        1 => Value::Bool(r.chance(1, 2)),
        2 => Value::String(String::new()),
        3 => Value::String("x".into()),
        4 => Value::Array(Vec::new()),
        5 => Value::Object(serde_json::Map::new()),
        _ => interesting_number(r),
    }
}

/// Visits every node; `f` gets the node and its key (None inside arrays).
fn count_nodes(v: &Value) -> usize {
    1 + match v {
        Value::Array(a) => a.iter().map(count_nodes).sum(),
        Value::Object(o) => o.values().map(count_nodes).sum(),
        _ => 0,
    }
}

/// The `k`-th node in pre-order, with its key.
fn nth_node<'a>(
    v: &'a mut Value,
    k: &mut usize,
    key: Option<&str>,
) -> Option<(&'a mut Value, Option<String>)> {
    if *k == 0 {
        return Some((v, key.map(str::to_string)));
    }
    *k -= 1;
    match v {
        Value::Array(a) => {
            for x in a.iter_mut() {
                if let Some(found) = nth_node(x, k, None) {
                    return Some(found);
                }
            }
            None
        }
        Value::Object(o) => {
            for (name, x) in o.iter_mut() {
                if let Some(found) = nth_node(x, k, Some(name)) {
                    return Some(found);
                }
            }
            None
        }
        _ => None,
    }
}

/// One structure-aware mutation of a JSON message: a node replaced by an interesting number
/// or another type, a key removed or added, an array emptied or grown, or the bytes of a
/// base64 `data` field mutated (so the packed point decoder sees them). `None` when `text`
/// is not JSON.
pub fn json(text: &[u8], r: &mut Rng) -> Option<Vec<u8>> {
    let mut v: Value = serde_json::from_slice(text).ok()?;
    let mut k = r.below(count_nodes(&v));
    let (node, key) = nth_node(&mut v, &mut k, None)?;
    match (node, key.as_deref(), r.below(8)) {
        (Value::String(s), Some("data"), 0..=4) => {
            let mut raw = base64::engine::general_purpose::STANDARD
                .decode(s.as_bytes())
                .unwrap_or_default();
            for _ in 0..1 + r.below(4) {
                bytes(&mut raw, r, &[]);
            }
            *s = base64::engine::general_purpose::STANDARD.encode(&raw);
        }
        (node @ Value::Number(_), _, 0..=5) => *node = interesting_number(r),
        (Value::Object(o), _, 0..=2) if !o.is_empty() => {
            let key = o.keys().nth(r.below(o.len())).cloned().unwrap_or_default();
            o.remove(&key);
        }
        (Value::Object(o), _, 3) => {
            let name = [
                "x", "y", "z", "w", "offset", "type", "name", "pose", "cubes", "size",
            ][r.below(10)];
            o.insert(name.to_string(), any_value(r));
        }
        (Value::Array(a), _, 0..=1) => a.clear(),
        (Value::Array(a), _, 2..=4) if !a.is_empty() => {
            let copy = a[r.below(a.len())].clone();
            let at = r.below(a.len() + 1);
            a.insert(at, copy);
        }
        (node, _, _) => *node = any_value(r),
    }
    serde_json::to_vec(&v).ok()
}

/// Recomputes a model blob's trailing CRC-32 (so value checks, not the checksum, see the
/// mutation).
pub fn fix_model_crc(b: &mut [u8]) {
    if b.len() >= 20 {
        let body = b.len() - 4;
        let crc = sdftrack::core::crc32::crc32(&b[..body]);
        b[body..].copy_from_slice(&crc.to_le_bytes());
    }
}
