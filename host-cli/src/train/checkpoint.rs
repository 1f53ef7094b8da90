//! Training checkpoints: everything needed to continue a run bit-for-bit.
//!
//! ```text
//! offset  size  field
//!      0     4  magic "SDFC"
//!      4     2  format version (u16 LE), currently 1
//!      6     2  latent size L, 8  2  hidden width H, 10  2  reserved 0
//!     12    ..  settings: shapes u32, samples_per_shape u32, epochs u32, batch u32,
//!               seed u64, lr_weights f32, lr_codes f32, code_reg f32, source u8
//!         ..    state: epochs_done u32, adam step u64, n_params u32, n_codes u32,
//!               params, adam m, adam v (n_params f32 each),
//!               codes, adam m, adam v (n_codes * L f32 each),
//!               n_losses u32, per-epoch mean losses (f32)
//!    end-4   4  CRC-32 (IEEE) of every byte before it
//! ```
//! All numbers little-endian.

use super::adam::Adam;
use super::batch_mlp::{n_params, L};
use crate::core::crc32::crc32;
use std::fmt;
use std::path::Path;

/// Magic bytes of a checkpoint.
pub const CHECKPOINT_MAGIC: [u8; 4] = *b"SDFC";
/// Checkpoint format version this build reads and writes.
pub const CHECKPOINT_VERSION: u16 = 1;

/// The settings a checkpoint was made with; a resume must match them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSettings {
    /// Number of shapes (codes).
    pub shapes: u32,
    /// Samples precomputed per shape.
    pub samples_per_shape: u32,
    /// Total epochs of the run (this one may grow on resume).
    pub epochs: u32,
    /// Samples per step.
    pub batch: u32,
    /// Seed of the data, the initialisation and the shuffles.
    pub seed: u64,
    /// Adam rate of the weights.
    pub lr_weights: f32,
    /// Adam rate of the codes.
    pub lr_codes: f32,
    /// Weight of the code regulariser.
    pub code_reg: f32,
    /// Which shape source (0 = the vehicle family, 1 = analytic shapes, 2 = caller-given).
    pub source: u8,
}

/// A training state.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Settings of the run.
    pub settings: RunSettings,
    /// Hidden width of the decoder.
    pub hidden: u16,
    /// Epochs completed.
    pub epochs_done: u32,
    /// Adam steps taken.
    pub step: u64,
    /// Decoder parameters (flat, `BatchMlp` layout).
    pub params: Vec<f32>,
    /// Adam state of the parameters.
    pub adam_w: Adam,
    /// Codes, `shapes * L`.
    pub codes: Vec<f32>,
    /// Adam state of the codes.
    pub adam_z: Adam,
    /// Mean training loss of each completed epoch.
    pub epoch_losses: Vec<f32>,
}

/// Why a checkpoint could not be used.
#[derive(Debug)]
pub enum CheckpointError {
    /// Reading or writing the file failed.
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not a checkpoint (magic differs).
    BadMagic,
    /// A format version this build does not read.
    UnsupportedVersion(u16),
    /// Made for other decoder dims.
    DimsMismatch {
        /// (L, H) stored.
        found: (u16, u16),
        /// (L, H) of the run.
        expected: (u16, u16),
    },
    /// Shorter than its contents say, or inconsistent counts.
    Truncated,
    /// CRC mismatch: the file is damaged.
    Checksum {
        /// Stored CRC.
        stored: u32,
        /// Computed CRC.
        computed: u32,
    },
    /// The checkpoint's run differs from the one requested.
    SettingsMismatch {
        /// The setting that differs.
        field: &'static str,
        /// Its value in the checkpoint.
        checkpoint: String,
        /// Its value requested now.
        requested: String,
    },
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "checkpoint {path}: {source}"),
            Self::BadMagic => write!(f, "not a training checkpoint (magic is not SDFC)"),
            Self::UnsupportedVersion(v) => write!(
                f,
                "checkpoint format version {v} (this build reads {CHECKPOINT_VERSION})"
            ),
            Self::DimsMismatch { found, expected } => write!(
                f,
                "checkpoint is for latent {} hidden {}, this run trains latent {} hidden {}",
                found.0, found.1, expected.0, expected.1
            ),
            Self::Truncated => write!(f, "checkpoint is truncated or its counts are inconsistent"),
            Self::Checksum { stored, computed } => write!(
                f,
                "checkpoint CRC mismatch (stored {stored:#010x}, computed {computed:#010x}): file is damaged"
            ),
            Self::SettingsMismatch {
                field,
                checkpoint,
                requested,
            } => write!(
                f,
                "cannot resume: checkpoint has {field} = {checkpoint}, this run asks for {requested}"
            ),
        }
    }
}

impl std::error::Error for CheckpointError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

fn put_f32s(out: &mut Vec<u8>, v: &[f32]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// A little-endian reader over a byte slice that reports truncation.
struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CheckpointError> {
        if self.bytes.len() < n {
            return Err(CheckpointError::Truncated);
        }
        let (a, b) = self.bytes.split_at(n);
        self.bytes = b;
        Ok(a)
    }
    fn arr<const N: usize>(&mut self) -> Result<[u8; N], CheckpointError> {
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn u16(&mut self) -> Result<u16, CheckpointError> {
        Ok(u16::from_le_bytes(self.arr()?))
    }
    fn u32(&mut self) -> Result<u32, CheckpointError> {
        Ok(u32::from_le_bytes(self.arr()?))
    }
    fn u64(&mut self) -> Result<u64, CheckpointError> {
        Ok(u64::from_le_bytes(self.arr()?))
    }
    fn f32(&mut self) -> Result<f32, CheckpointError> {
        Ok(f32::from_le_bytes(self.arr()?))
    }
    fn f32s(&mut self, n: usize) -> Result<Vec<f32>, CheckpointError> {
        let s = self.take(n.checked_mul(4).ok_or(CheckpointError::Truncated)?)?;
        Ok(s.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

impl Checkpoint {
    /// The checkpoint as bytes.
    pub fn encode(&self) -> Vec<u8> {
        let s = &self.settings;
        let mut out = Vec::with_capacity(64 + 12 * (self.params.len() + self.codes.len()));
        out.extend_from_slice(&CHECKPOINT_MAGIC);
        out.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
        out.extend_from_slice(&(L as u16).to_le_bytes());
        out.extend_from_slice(&self.hidden.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        for v in [s.shapes, s.samples_per_shape, s.epochs, s.batch] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&s.seed.to_le_bytes());
        out.extend_from_slice(&s.lr_weights.to_le_bytes());
        out.extend_from_slice(&s.lr_codes.to_le_bytes());
        out.extend_from_slice(&s.code_reg.to_le_bytes());
        out.push(s.source);
        out.extend_from_slice(&self.epochs_done.to_le_bytes());
        out.extend_from_slice(&self.step.to_le_bytes());
        out.extend_from_slice(&(self.params.len() as u32).to_le_bytes());
        out.extend_from_slice(&((self.codes.len() / L) as u32).to_le_bytes());
        for v in [&self.params, &self.adam_w.m, &self.adam_w.v] {
            put_f32s(&mut out, v);
        }
        for v in [&self.codes, &self.adam_z.m, &self.adam_z.v] {
            put_f32s(&mut out, v);
        }
        out.extend_from_slice(&(self.epoch_losses.len() as u32).to_le_bytes());
        put_f32s(&mut out, &self.epoch_losses);
        let crc = crc32(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Parses a checkpoint, checking magic, version, dims, length and CRC.
    pub fn decode(bytes: &[u8]) -> Result<Self, CheckpointError> {
        if bytes.len() < 12 + 4 {
            return Err(CheckpointError::Truncated);
        }
        if bytes[..4] != CHECKPOINT_MAGIC {
            return Err(CheckpointError::BadMagic);
        }
        let mut r = Reader { bytes: &bytes[4..] };
        let version = r.u16()?;
        if version != CHECKPOINT_VERSION {
            return Err(CheckpointError::UnsupportedVersion(version));
        }
        let (l, hidden) = (r.u16()?, r.u16()?);
        if l as usize != L {
            return Err(CheckpointError::DimsMismatch {
                found: (l, hidden),
                expected: (L as u16, hidden),
            });
        }
        let (body, tail) = bytes.split_at(bytes.len() - 4);
        let stored = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
        let computed = crc32(body);
        if stored != computed {
            return Err(CheckpointError::Checksum { stored, computed });
        }
        let mut r = Reader { bytes: &body[10..] };
        r.u16()?;
        let settings = RunSettings {
            shapes: r.u32()?,
            samples_per_shape: r.u32()?,
            epochs: r.u32()?,
            batch: r.u32()?,
            seed: r.u64()?,
            lr_weights: r.f32()?,
            lr_codes: r.f32()?,
            code_reg: r.f32()?,
            source: r.take(1)?[0],
        };
        let epochs_done = r.u32()?;
        let step = r.u64()?;
        let count = r.u32()? as usize;
        let n_codes = r.u32()? as usize;
        if count != n_params(hidden as usize) || n_codes != settings.shapes as usize {
            return Err(CheckpointError::Truncated);
        }
        let params = r.f32s(count)?;
        let adam_w = Adam {
            m: r.f32s(count)?,
            v: r.f32s(count)?,
        };
        let codes = r.f32s(n_codes * L)?;
        let adam_z = Adam {
            m: r.f32s(n_codes * L)?,
            v: r.f32s(n_codes * L)?,
        };
        let n_losses = r.u32()? as usize;
        let epoch_losses = r.f32s(n_losses)?;
        if !r.bytes.is_empty() {
            return Err(CheckpointError::Truncated);
        }
        Ok(Self {
            settings,
            hidden,
            epochs_done,
            step,
            params,
            adam_w,
            codes,
            adam_z,
            epoch_losses,
        })
    }

    /// Reads and parses a checkpoint file.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::decode(&bytes)
    }

    /// Writes the checkpoint atomically (temp file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        crate::log::write_atomic(path, &self.encode()).map_err(|source| CheckpointError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// The decoder of this state as a core model, `mean_code` the mean of its codes (a model
    /// from an unfinished run, e.g. to inspect progress).
    /// `None` when the checkpoint is not for a decoder `H` wide.
    pub fn to_model<const H: usize>(&self) -> Option<Box<crate::core::model::Mlp<L, H>>> {
        if self.hidden as usize != H {
            return None;
        }
        let mut m = Box::new(crate::core::model::Mlp::zeroed());
        super::batch_mlp::BatchMlp::<H> {
            params: self.params.clone(),
        }
        .write_into(&mut m);
        let codes: Vec<[f32; L]> = self
            .codes
            .chunks_exact(L)
            .map(|c| core::array::from_fn(|k| c[k]))
            .collect();
        m.mean_code = super::batch_mlp::mean_code(&codes);
        Some(m)
    }

    /// Checks that this checkpoint can continue a run with `want` (everything but the epoch
    /// count must match, and the epoch count may only grow).
    pub fn check_resumable(&self, want: &RunSettings) -> Result<(), CheckpointError> {
        let have = &self.settings;
        let mismatch = |field, a: String, b: String| {
            Err(CheckpointError::SettingsMismatch {
                field,
                checkpoint: a,
                requested: b,
            })
        };
        macro_rules! same {
            ($f:ident) => {
                if have.$f != want.$f {
                    return mismatch(
                        stringify!($f),
                        format!("{:?}", have.$f),
                        format!("{:?}", want.$f),
                    );
                }
            };
        }
        same!(shapes);
        same!(samples_per_shape);
        same!(batch);
        same!(seed);
        same!(lr_weights);
        same!(lr_codes);
        same!(code_reg);
        same!(source);
        if want.epochs < self.epochs_done {
            return mismatch(
                "epochs (already done)",
                self.epochs_done.to_string(),
                want.epochs.to_string(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        let n = 2 * L;
        Checkpoint {
            settings: RunSettings {
                shapes: 2,
                samples_per_shape: 100,
                epochs: 5,
                batch: 64,
                seed: 9,
                lr_weights: 5e-4,
                lr_codes: 1e-3,
                code_reg: 1e-4,
                source: 1,
            },
            epochs_done: 3,
            step: 17,
            hidden: 64,
            params: (0..n_params(64)).map(|i| i as f32 * 1e-3).collect(),
            adam_w: Adam::new(n_params(64)),
            codes: (0..n).map(|i| -(i as f32)).collect(),
            adam_z: Adam::new(n),
            epoch_losses: vec![0.3, 0.2, 0.1],
        }
    }

    #[test]
    fn round_trips() {
        let c = sample();
        assert_eq!(Checkpoint::decode(&c.encode()).unwrap(), c);
    }

    #[test]
    fn rejects_damage_with_clear_errors() {
        let bytes = sample().encode();
        let mut bad = bytes.clone();
        bad[100] ^= 1;
        assert!(matches!(
            Checkpoint::decode(&bad),
            Err(CheckpointError::Checksum { .. })
        ));
        assert!(matches!(
            Checkpoint::decode(&bytes[..bytes.len() - 9]),
            Err(CheckpointError::Checksum { .. }) | Err(CheckpointError::Truncated)
        ));
        let mut magic = bytes.clone();
        magic[0] = b'X';
        assert!(matches!(
            Checkpoint::decode(&magic),
            Err(CheckpointError::BadMagic)
        ));
        let mut ver = bytes;
        ver[4] = 7;
        let e = Checkpoint::decode(&ver).unwrap_err();
        assert!(e.to_string().contains("version 7"), "{e}");
    }

    #[test]
    fn resume_checks_settings() {
        let c = sample();
        let mut want = c.settings;
        want.epochs = 10;
        assert!(c.check_resumable(&want).is_ok());
        want.seed = 10;
        let e = c.check_resumable(&want).unwrap_err();
        assert!(e.to_string().contains("seed = 9"), "{e}");
    }
}
