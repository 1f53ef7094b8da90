//! Chunk compression of the logs we write ([`Compression`], zstd by default). Reading needs
//! none of this: both readers decompress chunks through `chunk::decompress_chunk` (zstd and
//! lz4, both pure Rust, so the wasm build reads what the CLI reads).
//!
//! Writing compressed chunks goes through the `mcap` crate's encoders (C libraries), which
//! only the `compress` feature (part of `cli`) builds; without it only uncompressed logs are
//! written and asking for more is an error.

use super::error::LogError;

/// How the chunks of a written log are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// zstd (level 3, single-threaded, so the bytes do not depend on the machine).
    Zstd,
    /// lz4 frames.
    Lz4,
}

impl Compression {
    /// Every choice, in the order the command line lists them.
    pub const ALL: [Compression; 3] = [Compression::Zstd, Compression::Lz4, Compression::None];

    /// The name on the command line and in the metadata ("zstd", "lz4", "none").
    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
        }
    }

    /// The compression called `name` (as [`name`](Self::name) spells it).
    pub fn from_name(name: &str) -> Option<Compression> {
        Compression::ALL.into_iter().find(|c| c.name() == name)
    }

    /// Whether this build can write it (compressed writing needs the `compress` feature).
    pub fn writable(self) -> bool {
        self == Compression::None || cfg!(feature = "compress")
    }

    /// The `mcap` crate's setting for it.
    pub(crate) fn to_mcap(self) -> Result<Option<mcap::Compression>, LogError> {
        match self {
            Compression::None => Ok(None),
            #[cfg(feature = "compress")]
            Compression::Zstd => Ok(Some(mcap::Compression::Zstd)),
            #[cfg(feature = "compress")]
            Compression::Lz4 => Ok(Some(mcap::Compression::Lz4)),
            #[cfg(not(feature = "compress"))]
            other => Err(LogError::UnsupportedCompression(format!(
                "{} (this build writes uncompressed logs only)",
                other.name()
            ))),
        }
    }
}

impl Default for Compression {
    /// zstd where the build can write it, else none.
    fn default() -> Self {
        if cfg!(feature = "compress") {
            Compression::Zstd
        } else {
            Compression::None
        }
    }
}

impl std::fmt::Display for Compression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
