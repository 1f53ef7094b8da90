//! Errors of the plotting tools.

use std::fmt;

/// What went wrong drawing or writing a picture.
#[derive(Debug)]
pub enum PlotError {
    /// An image size outside 1..=[`MAX_SIDE`](super::MAX_SIDE) pixels per side.
    BadSize {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// Nothing to draw (e.g. no finite data, no images); says what was missing.
    Empty(&'static str),
    /// A parameter out of range (name and value).
    BadParameter(&'static str, f64),
    /// Writing or reading the file failed.
    Io(std::io::Error),
    /// PNG encoding failed.
    Encode(png::EncodingError),
    /// PNG decoding failed (or the file is not 8-bit RGB / RGBA / grey).
    Decode(String),
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadSize { width, height } => write!(
                f,
                "image size {width}x{height} out of range (1..={} per side)",
                super::MAX_SIDE
            ),
            Self::Empty(what) => write!(f, "nothing to draw: {what}"),
            Self::BadParameter(name, v) => write!(f, "bad {name}: {v}"),
            Self::Io(e) => write!(f, "image file: {e}"),
            Self::Encode(e) => write!(f, "PNG encoding: {e}"),
            Self::Decode(e) => write!(f, "PNG decoding: {e}"),
        }
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::Encode(e) => Some(e),
            _ => None,
        }
    }
}

impl From<std::io::Error> for PlotError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

impl From<png::EncodingError> for PlotError {
    fn from(e: png::EncodingError) -> Self {
        Self::Encode(e)
    }
}
