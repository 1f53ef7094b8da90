//! Reader of the tracker images' embedded tracklet (`SDTK` format, written by
//! `tests/xtask/src/track_data.rs`, which documents the layout and the crop).
//!
//! Points are stored as i16 at 1/512 m from an origin and decoded into a caller's buffer one
//! frame at a time, as `origin + f32::from(q) * (1.0 / 512.0)`: the host's reader does the
//! same f32 operations, so both track the same bits.

use sdftrack_core::geometry::{BoundingBox, Pose};

/// Largest number of points in one frame (the xtask's generator checks it).
pub const MAX_FRAME_POINTS: usize = 1536;

const MAGIC: &[u8; 4] = b"SDTK";
const VERSION: u16 = 1;
const HEADER_LEN: usize = 48;
const STEP: f32 = 1.0 / 512.0;

/// Why the embedded tracklet cannot be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataError {
    /// No data at all: the image was built without `SDFTRACK_FIRMWARE_DATA` (run it through
    /// `cargo xtask cross`).
    Missing,
    /// The header is not an `SDTK` version-1 header.
    BadHeader,
    /// The length disagrees with the per-frame counts.
    BadLength,
    /// A frame index beyond the tracklet, or a frame larger than the buffer.
    BadFrame,
}

/// A parsed tracklet over its bytes.
#[derive(Debug, Clone, Copy)]
pub struct TrackletData<'a> {
    bytes: &'a [u8],
    frames: usize,
    origin: [f32; 3],
    first_box: BoundingBox,
}

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*b.get(at)?, *b.get(at + 1)?]))
}

fn f32_at(b: &[u8], at: usize) -> Option<f32> {
    let s = b.get(at..at + 4)?;
    Some(f32::from_le_bytes([
        *s.first()?,
        *s.get(1)?,
        *s.get(2)?,
        *s.get(3)?,
    ]))
}

impl<'a> TrackletData<'a> {
    /// Checks the header and the total length.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, DataError> {
        if bytes.is_empty() {
            return Err(DataError::Missing);
        }
        if bytes.get(..4) != Some(MAGIC.as_slice()) || u16_at(bytes, 4) != Some(VERSION) {
            return Err(DataError::BadHeader);
        }
        let frames = usize::from(u16_at(bytes, 6).ok_or(DataError::BadHeader)?);
        let f = |k: usize| f32_at(bytes, k).ok_or(DataError::BadHeader);
        let origin = [f(8)?, f(12)?, f(16)?];
        let pose = Pose::new(f(20)?, f(24)?, f(28)?, f(32)?);
        let first_box = BoundingBox::new(pose, f(36)?, f(40)?, f(44)?);
        let mut total = 0usize;
        for i in 0..frames {
            total += usize::from(u16_at(bytes, HEADER_LEN + 2 * i).ok_or(DataError::BadLength)?);
        }
        if bytes.len() != HEADER_LEN + 2 * frames + 6 * total {
            return Err(DataError::BadLength);
        }
        Ok(Self {
            bytes,
            frames,
            origin,
            first_box,
        })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Frame 0's box.
    pub fn first_box(&self) -> BoundingBox {
        self.first_box
    }

    /// Decodes frame `i` into `buf`; returns the filled part.
    pub fn frame_into<'b>(
        &self,
        i: usize,
        buf: &'b mut [[f32; 3]],
    ) -> Result<&'b [[f32; 3]], DataError> {
        if i >= self.frames {
            return Err(DataError::BadFrame);
        }
        let count = |k: usize| u16_at(self.bytes, HEADER_LEN + 2 * k).map(usize::from);
        let mut start = HEADER_LEN + 2 * self.frames;
        for k in 0..i {
            start += 6 * count(k).ok_or(DataError::BadLength)?;
        }
        let n = count(i).ok_or(DataError::BadLength)?;
        let out = buf.get_mut(..n).ok_or(DataError::BadFrame)?;
        let src = self
            .bytes
            .get(start..start + 6 * n)
            .ok_or(DataError::BadLength)?;
        for (p, q) in out.iter_mut().zip(src.chunks_exact(6)) {
            for (k, (v, o)) in p.iter_mut().zip(self.origin.iter()).enumerate() {
                let raw = u16_at(q, 2 * k).unwrap_or(0) as i16;
                *v = *o + f32::from(raw) * STEP;
            }
        }
        Ok(out)
    }
}
