//! zstd chunk decompression behind the `mcap` crate's [`Decompressor`] hook: pure Rust
//! (`ruzstd`), so the wasm build (no C code) reads zstd-compressed MCAP files, and the C
//! library (`CZstdDecompressor`, feature `compress`, about 3x faster) for host builds, where
//! the pure-Rust decoder is kept to a test that both read the same bytes.
#![cfg_attr(feature = "compress", allow(dead_code))]

use mcap::sans_io::decompressor::{DecompressResult, Decompressor};
use mcap::{McapError, McapResult};
use ruzstd::decoding::FrameDecoder;

/// zstd frame magic (little endian).
const FRAME_MAGIC: u32 = 0xFD2F_B528;
/// Largest block plus its header, plus the largest frame header: enough input for progress.
const BLOCK_READ_SIZE: usize = 128 * 1024 + 3 + 18;

/// Streams zstd frames (and skips skippable frames) for one chunk at a time.
pub(crate) struct RuzstdDecompressor {
    decoder: FrameDecoder,
    /// Whether `decoder` has started a frame that is not yet fully drained.
    in_frame: bool,
    /// Bytes of a skippable frame still to skip.
    skip: usize,
}

impl RuzstdDecompressor {
    pub(crate) fn new() -> Self {
        RuzstdDecompressor {
            decoder: FrameDecoder::new(),
            in_frame: false,
            skip: 0,
        }
    }
}

fn err(e: impl std::fmt::Display) -> McapError {
    McapError::DecompressionError(format!("zstd: {e}"))
}

/// Length of the zstd frame header at the start of `src` (magic included), or None when `src`
/// is too short to tell.
fn frame_header_len(src: &[u8]) -> Option<usize> {
    let fhd = *src.get(4)?;
    let single_segment = fhd & 0x20 != 0;
    let dict_len = [0, 1, 2, 4][usize::from(fhd & 0x03)];
    let fcs_len = match fhd >> 6 {
        0 => usize::from(single_segment),
        1 => 2,
        2 => 4,
        _ => 8,
    };
    Some(5 + usize::from(!single_segment) + dict_len + fcs_len)
}

impl Decompressor for RuzstdDecompressor {
    fn next_read_size(&self) -> usize {
        BLOCK_READ_SIZE
    }

    fn decompress(&mut self, src: &[u8], dst: &mut [u8]) -> McapResult<DecompressResult> {
        let mut consumed = 0usize;
        let mut wrote = 0usize;
        loop {
            let input = src.get(consumed..).unwrap_or(&[]);
            let output = dst.get_mut(wrote..).unwrap_or(&mut []);
            if output.is_empty() {
                break;
            }
            if self.skip > 0 {
                let n = self.skip.min(input.len());
                if n == 0 {
                    break;
                }
                self.skip -= n;
                consumed += n;
                continue;
            }
            if !self.in_frame {
                if input.len() < 8 {
                    break;
                }
                let magic = u32::from_le_bytes([input[0], input[1], input[2], input[3]]);
                if magic & 0xFFFF_FFF0 == 0x184D_2A50 {
                    let len = u32::from_le_bytes([input[4], input[5], input[6], input[7]]);
                    self.skip = 8 + len as usize;
                    continue;
                }
                if magic != FRAME_MAGIC {
                    return Err(err(format!("bad frame magic {magic:#010x}")));
                }
                match frame_header_len(input) {
                    Some(n) if input.len() >= n => {}
                    _ => break,
                }
                self.decoder = FrameDecoder::new();
                self.in_frame = true;
            }
            let (read, written) = self.decoder.decode_from_to(input, output).map_err(err)?;
            // ruzstd reports 4 read for a checksum it could not read yet; nothing was taken.
            let read = if read > input.len() { 0 } else { read };
            consumed += read;
            wrote += written;
            if self.decoder.is_finished() && self.decoder.can_collect() == 0 {
                self.in_frame = false;
                continue;
            }
            if read == 0 && written == 0 {
                break;
            }
        }
        Ok(DecompressResult { consumed, wrote })
    }

    fn reset(&mut self) -> McapResult<()> {
        self.in_frame = false;
        self.skip = 0;
        Ok(())
    }

    fn name(&self) -> &'static str {
        "zstd"
    }
}

/// zstd frames through the C library (host builds, feature `compress`), for the same
/// [`Decompressor`] loop as [`RuzstdDecompressor`]: the output is written as the caller grows
/// it, so a chunk's claimed size is never allocated up front.
#[cfg(feature = "compress")]
pub(crate) struct CZstdDecompressor {
    stream: Option<zstd::zstd_safe::DStream<'static>>,
}

#[cfg(feature = "compress")]
impl CZstdDecompressor {
    pub(crate) fn new() -> Self {
        CZstdDecompressor { stream: None }
    }
}

#[cfg(feature = "compress")]
fn c_err(code: usize) -> McapError {
    err(zstd::zstd_safe::get_error_name(code))
}

#[cfg(feature = "compress")]
impl Decompressor for CZstdDecompressor {
    fn next_read_size(&self) -> usize {
        0
    }

    fn decompress(&mut self, src: &[u8], dst: &mut [u8]) -> McapResult<DecompressResult> {
        use zstd::zstd_safe::{DStream, InBuffer, OutBuffer};
        let stream = match &mut self.stream {
            Some(s) => s,
            none => {
                let mut s = DStream::create();
                s.init().map_err(c_err)?;
                none.insert(s)
            }
        };
        let mut input = InBuffer::around(src);
        let mut output = OutBuffer::around(dst);
        stream
            .decompress_stream(&mut output, &mut input)
            .map_err(c_err)?;
        Ok(DecompressResult {
            consumed: input.pos,
            wrote: output.pos(),
        })
    }

    fn reset(&mut self) -> McapResult<()> {
        if let Some(s) = &mut self.stream {
            s.reset(zstd::zstd_safe::ResetDirective::SessionOnly)
                .map_err(c_err)?;
        }
        Ok(())
    }

    fn name(&self) -> &'static str {
        "zstd"
    }
}
