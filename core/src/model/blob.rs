//! The model blob: a small binary file the core parses from `&[u8]` without allocating.
//!
//! ```text
//! offset  size  field
//!      0     4  magic "SDFM"
//!      4     2  format version (u16 LE), currently 1
//!      6     1  number format: 0 = f32, 1 = int8 (payload in `quant/blob.rs`)
//!      7     1  linear layers (5)
//!      8     2  latent size L (u16 LE)
//!     10     2  hidden width H (u16 LE)
//!     12     2  point dimensions (3)
//!     14     2  reserved, 0
//!     16     .  payload: f32 LE, in this order:
//!               w1p [3][H], w1z [L][H], b1 [H],
//!               then for layers 2..4: w [H][H], b [H],
//!               w5 [H], b5, mean code [L]
//!    end-4   4  CRC-32 (IEEE) of every byte before it (u32 LE)
//! ```
//!
//! Checks run in that order (length of the header, magic, version, number format, dims, total
//! length, checksum, finite values) and the target is written only after all of them pass.

use super::mlp::{Mlp, LAYERS};
use crate::crc32::crc32;
use core::fmt;

/// The four magic bytes at the start of every model blob.
pub const MAGIC: [u8; 4] = *b"SDFM";
/// The blob format version this build reads and writes.
pub const VERSION: u16 = 1;
/// Header size in bytes.
pub const HEADER_LEN: usize = 16;
/// Number-format byte of an f32 model.
pub const FORMAT_F32: u8 = 0;

/// Why a blob was rejected. Every malformed input maps to exactly one of these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelError {
    /// The first four bytes are not `SDFM`.
    BadMagic,
    /// A format version this build does not read.
    UnsupportedVersion(u16),
    /// A number format this build does not read (or a model of the other form).
    UnsupportedFormat(u8),
    /// The blob's dims differ from the decoder's const generics.
    DimsMismatch {
        /// (layers, latent, hidden, point dims) this decoder has.
        expected: (u16, u16, u16, u16),
        /// What the blob says.
        found: (u16, u16, u16, u16),
    },
    /// Fewer bytes than the header or the dims require.
    Truncated {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        found: usize,
    },
    /// More bytes than the dims require.
    TrailingBytes {
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        found: usize,
    },
    /// The stored CRC-32 does not match the contents.
    Checksum {
        /// CRC stored in the blob.
        stored: u32,
        /// CRC computed over the blob.
        computed: u32,
    },
    /// A parameter is NaN or infinite.
    NonFinite {
        /// Index of the first bad parameter in payload order.
        index: usize,
    },
    /// A parameter is outside the range its field allows (an int8 weight of -128, a bias
    /// beyond +-2^30, a shift above 31, a non-positive scale, ...; quantised models only).
    OutOfRange {
        /// Index of the first bad value in payload order.
        index: usize,
    },
    /// The output buffer is too small to encode into.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
    },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::BadMagic => write!(f, "not an sdftrack model (bad magic)"),
            Self::UnsupportedVersion(v) => write!(f, "unsupported model format version {v} (this build reads {VERSION})"),
            Self::UnsupportedFormat(0) => {
                write!(f, "an f32 model (number format 0) where an int8 model is needed")
            }
            Self::UnsupportedFormat(1) => {
                write!(f, "an int8 model (number format 1) where an f32 model is needed")
            }
            Self::UnsupportedFormat(n) => write!(f, "unknown number format {n}"),
            Self::DimsMismatch { expected, found } => write!(
                f,
                "model dims mismatch: blob has layers {}, latent {}, hidden {}, point {}; decoder expects {}, {}, {}, {}",
                found.0, found.1, found.2, found.3, expected.0, expected.1, expected.2, expected.3
            ),
            Self::Truncated { needed, found } => write!(f, "model truncated: {found} bytes, need {needed}"),
            Self::TrailingBytes { expected, found } => write!(f, "model has trailing bytes: {found} bytes, expected {expected}"),
            Self::Checksum { stored, computed } => {
                write!(f, "model checksum mismatch: stored {stored:08x}, computed {computed:08x}")
            }
            Self::NonFinite { index } => write!(f, "model parameter {index} is not finite"),
            Self::OutOfRange { index } => write!(f, "model parameter {index} is out of range"),
            Self::BufferTooSmall { needed } => write!(f, "output buffer too small: need {needed} bytes"),
        }
    }
}

impl core::error::Error for ModelError {}

/// A checked view of a blob's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BlobHeader {
    /// Format version.
    pub version: u16,
    /// Number format byte.
    pub format: u8,
    /// Linear layers.
    pub layers: u16,
    /// Latent size.
    pub latent: u16,
    /// Hidden width.
    pub hidden: u16,
    /// Point dimensions.
    pub point_dims: u16,
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    match b.get(at..at + 2) {
        Some(&[lo, hi]) => u16::from_le_bytes([lo, hi]),
        _ => 0,
    }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    match b.get(at..at + 4) {
        Some(&[a, b1, c, d]) => u32::from_le_bytes([a, b1, c, d]),
        _ => 0,
    }
}

impl BlobHeader {
    /// Errors unless the blob holds a model of latent size `latent` and width `hidden` (and
    /// the layer count and point size of this format).
    pub(crate) fn check_dims(&self, latent: usize, hidden: usize) -> Result<(), ModelError> {
        let expected = (LAYERS as u16, latent as u16, hidden as u16, 3u16);
        let found = (self.layers, self.latent, self.hidden, self.point_dims);
        let fits = latent <= usize::from(u16::MAX) && hidden <= usize::from(u16::MAX);
        if found != expected || !fits {
            return Err(ModelError::DimsMismatch { expected, found });
        }
        Ok(())
    }

    /// Parses and checks the header's magic and version (not the dims).
    pub fn parse(bytes: &[u8]) -> Result<Self, ModelError> {
        if bytes.len() < HEADER_LEN {
            return Err(ModelError::Truncated {
                needed: HEADER_LEN,
                found: bytes.len(),
            });
        }
        if bytes.get(0..4) != Some(&MAGIC[..]) {
            return Err(ModelError::BadMagic);
        }
        let version = u16_at(bytes, 4);
        if version != VERSION {
            return Err(ModelError::UnsupportedVersion(version));
        }
        Ok(Self {
            version,
            format: bytes.get(6).copied().unwrap_or(0),
            layers: u16::from(bytes.get(7).copied().unwrap_or(0)),
            latent: u16_at(bytes, 8),
            hidden: u16_at(bytes, 10),
            point_dims: u16_at(bytes, 12),
        })
    }
}

/// Checks a blob of `format` for a decoder of `latent` x `hidden` that is `expected_len` bytes
/// long: its header (magic, version, format, dims), then its length and CRC; returns the
/// payload.
pub(crate) fn checked_payload(
    bytes: &[u8],
    format: u8,
    latent: usize,
    hidden: usize,
    expected_len: usize,
) -> Result<&[u8], ModelError> {
    let header = BlobHeader::parse(bytes)?;
    if header.format != format {
        return Err(ModelError::UnsupportedFormat(header.format));
    }
    header.check_dims(latent, hidden)?;
    if bytes.len() < expected_len {
        return Err(ModelError::Truncated {
            needed: expected_len,
            found: bytes.len(),
        });
    }
    if bytes.len() > expected_len {
        return Err(ModelError::TrailingBytes {
            expected: expected_len,
            found: bytes.len(),
        });
    }
    let body_len = expected_len - 4;
    let stored = u32_at(bytes, body_len);
    let computed = crc32(bytes.get(..body_len).unwrap_or(&[]));
    if stored != computed {
        return Err(ModelError::Checksum { stored, computed });
    }
    Ok(bytes.get(HEADER_LEN..body_len).unwrap_or(&[]))
}

/// Writes a header for the given format and dims.
pub(crate) fn write_header(out: &mut [u8], format: u8, latent: usize, hidden: usize) {
    let mut h = [0u8; HEADER_LEN];
    h[0..4].copy_from_slice(&MAGIC);
    h[4..6].copy_from_slice(&VERSION.to_le_bytes());
    h[6] = format;
    h[7] = LAYERS as u8;
    h[8..10].copy_from_slice(&(latent as u16).to_le_bytes());
    h[10..12].copy_from_slice(&(hidden as u16).to_le_bytes());
    h[12..14].copy_from_slice(&3u16.to_le_bytes());
    if let Some(dst) = out.get_mut(..HEADER_LEN) {
        dst.copy_from_slice(&h);
    }
}

/// Appends the CRC of `out[..body_len]` at `body_len`.
pub(crate) fn seal(out: &mut [u8], body_len: usize) {
    let crc = crc32(out.get(..body_len).unwrap_or(&[]));
    if let Some(dst) = out.get_mut(body_len..body_len + 4) {
        dst.copy_from_slice(&crc.to_le_bytes());
    }
}

impl<const L: usize, const H: usize> Mlp<L, H> {
    /// Size in bytes of this model's f32 blob.
    pub const BLOB_LEN: usize = HEADER_LEN + 4 * Self::PARAMS + 4;

    /// Visits every parameter slot in blob order.
    fn for_each_param_mut(&mut self, mut f: impl FnMut(&mut f32)) {
        self.w1p.iter_mut().flatten().for_each(&mut f);
        self.w1z.iter_mut().flatten().for_each(&mut f);
        self.b1.iter_mut().for_each(&mut f);
        for (w, b) in self.w.iter_mut().zip(self.b.iter_mut()) {
            w.iter_mut().flatten().for_each(&mut f);
            b.iter_mut().for_each(&mut f);
        }
        self.w5.iter_mut().for_each(&mut f);
        f(&mut self.b5);
        self.mean_code.iter_mut().for_each(&mut f);
    }

    /// Checks a blob and, only if every check passes, loads it into `self` in place.
    ///
    /// In place so a 233 KB model can live in a `static` on a microcontroller.
    pub fn load_blob(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        let payload = checked_payload(bytes, FORMAT_F32, L, H, Self::BLOB_LEN)?;
        if let Some(index) = payload.chunks_exact(4).position(|c| !f32_le(c).is_finite()) {
            return Err(ModelError::NonFinite { index });
        }
        let mut words = payload.chunks_exact(4);
        self.for_each_param_mut(|slot| *slot = words.next().map_or(0.0, f32_le));
        Ok(())
    }

    /// Encodes the model as a blob into `out`; returns the length written.
    pub fn encode_blob(&self, out: &mut [u8]) -> Result<usize, ModelError> {
        encode_frame(out, FORMAT_F32, L, H, Self::BLOB_LEN, |body| {
            let mut chunks = body.chunks_exact_mut(4);
            // `for_each_param_mut` needs `&mut self`; walk a copy-free read-only twin instead.
            let mut put = |v: f32| {
                if let Some(c) = chunks.next() {
                    c.copy_from_slice(&v.to_le_bytes());
                }
            };
            self.w1p.iter().flatten().for_each(|&v| put(v));
            self.w1z.iter().flatten().for_each(|&v| put(v));
            self.b1.iter().for_each(|&v| put(v));
            for (w, b) in self.w.iter().zip(self.b.iter()) {
                w.iter().flatten().for_each(|&v| put(v));
                b.iter().for_each(|&v| put(v));
            }
            self.w5.iter().for_each(|&v| put(v));
            put(self.b5);
            self.mean_code.iter().for_each(|&v| put(v));
        })
    }
}

/// Writes a whole blob of `len` bytes into `out`: the header, the payload `body` fills (the
/// bytes between the header and the CRC), the CRC. Returns `len`.
pub(crate) fn encode_frame(
    out: &mut [u8],
    format: u8,
    latent: usize,
    hidden: usize,
    len: usize,
    body: impl FnOnce(&mut [u8]),
) -> Result<usize, ModelError> {
    if out.len() < len {
        return Err(ModelError::BufferTooSmall { needed: len });
    }
    write_header(out, format, latent, hidden);
    body(out.get_mut(HEADER_LEN..len - 4).unwrap_or(&mut []));
    seal(out, len - 4);
    Ok(len)
}

fn f32_le(c: &[u8]) -> f32 {
    match *c {
        [a, b, c2, d] => f32::from_le_bytes([a, b, c2, d]),
        _ => f32::NAN,
    }
}
