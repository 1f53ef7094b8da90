//! Pure-Rust lz4 chunk decompression: the lz4 frame format (as MCAP writers, rosbag2 and the
//! Python `mcap` writer produce it) decoded block by block with `lz4_flex`'s block decoder,
//! behind the `mcap` crate's [`Decompressor`] hook, so the wasm build reads lz4 chunks too.
//!
//! Handled: several frames per chunk, skippable frames, independent and linked blocks (a
//! linked block may copy from the previous 64 KiB of its frame), uncompressed blocks, the
//! optional content size, block checksums and content checksum (skipped: the chunk's own CRC
//! over the decompressed records is the integrity check). A frame that needs a dictionary is
//! refused with a message.

use mcap::sans_io::decompressor::{DecompressResult, Decompressor};
use mcap::{McapError, McapResult};

/// lz4 frame magic (little endian).
const FRAME_MAGIC: u32 = 0x184D_2204;
/// A linked block may reference this much of the frame's earlier output.
const WINDOW: usize = 64 * 1024;

fn err(e: impl std::fmt::Display) -> McapError {
    McapError::DecompressionError(format!("lz4: {e}"))
}

fn le32(b: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(..4)?.try_into().ok()?))
}

/// Where the decoder is in the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Expecting a frame's magic (or a skippable frame's).
    Magic,
    /// Inside a frame, expecting a block size word (0 = end mark).
    BlockSize,
    /// A block of this many bytes follows; `raw` when stored uncompressed.
    Block { size: usize, raw: bool },
    /// The frame's content checksum (4 bytes) follows the end mark.
    ContentChecksum,
    /// Bytes of a skippable frame still to skip.
    Skip(usize),
}

/// The flags of the current frame.
#[derive(Debug, Clone, Copy, Default)]
struct Frame {
    linked: bool,
    block_checksum: bool,
    content_checksum: bool,
    max_block: usize,
}

/// Streams lz4 frames for one chunk at a time.
#[derive(Debug)]
pub(crate) struct Lz4Decompressor {
    state: State,
    frame: Frame,
    /// The frame's last [`WINDOW`] bytes of output (linked blocks only).
    window: Vec<u8>,
    /// A decoded block not yet handed out, and how much of it was.
    pending: Vec<u8>,
    pending_at: usize,
}

impl Lz4Decompressor {
    pub(crate) fn new() -> Self {
        Lz4Decompressor {
            state: State::Magic,
            frame: Frame::default(),
            window: Vec::new(),
            pending: Vec::new(),
            pending_at: 0,
        }
    }

    /// Input bytes the current state needs before it can make progress.
    fn need(&self) -> usize {
        match self.state {
            // A frame header is at most 4 + 2 + 8 + 4 + 1 bytes; 8 covers a skippable header.
            State::Magic => 19,
            State::BlockSize | State::ContentChecksum => 4,
            State::Block { size, .. } => size + if self.frame.block_checksum { 4 } else { 0 },
            State::Skip(n) => n.max(1),
        }
    }

    /// Parses a frame header at the start of `src`: Ok(None) when more input is needed,
    /// else the bytes it took.
    fn frame_header(&mut self, src: &[u8]) -> McapResult<Option<usize>> {
        let Some(magic) = le32(src) else {
            return Ok(None);
        };
        if magic & 0xFFFF_FFF0 == 0x184D_2A50 {
            let Some(len) = src.get(4..).and_then(le32) else {
                return Ok(None);
            };
            self.state = State::Skip(len as usize);
            return Ok(Some(8));
        }
        if magic != FRAME_MAGIC {
            return Err(err(format!("bad frame magic {magic:#010x}")));
        }
        let (Some(&flg), Some(&bd)) = (src.get(4), src.get(5)) else {
            return Ok(None);
        };
        if flg >> 6 != 1 {
            return Err(err(format!("frame version {} (only 1 exists)", flg >> 6)));
        }
        if flg & 0x01 != 0 {
            return Err(err(
                "the frame needs a dictionary, which MCAP chunks never have",
            ));
        }
        let max_block = match (bd >> 4) & 0x07 {
            4 => 64 << 10,
            5 => 256 << 10,
            6 => 1 << 20,
            7 => 4 << 20,
            other => return Err(err(format!("block size code {other} is not 4 to 7"))),
        };
        let content_size = flg & 0x08 != 0;
        // Magic, FLG, BD, the optional content size, the header checksum byte.
        let len = 4 + 2 + if content_size { 8 } else { 0 } + 1;
        if src.len() < len {
            return Ok(None);
        }
        self.frame = Frame {
            linked: flg & 0x20 == 0,
            block_checksum: flg & 0x10 != 0,
            content_checksum: flg & 0x04 != 0,
            max_block,
        };
        self.window.clear();
        self.state = State::BlockSize;
        Ok(Some(len))
    }

    /// Decodes one block's bytes into `pending`.
    fn block(&mut self, data: &[u8], raw: bool) -> McapResult<()> {
        self.pending.clear();
        self.pending_at = 0;
        if raw {
            self.pending.extend_from_slice(data);
        } else {
            self.pending.resize(self.frame.max_block, 0);
            let n = if self.frame.linked {
                lz4_flex::block::decompress_into_with_dict(data, &mut self.pending, &self.window)
            } else {
                lz4_flex::block::decompress_into(data, &mut self.pending)
            }
            .map_err(err)?;
            self.pending.truncate(n);
        }
        if self.frame.linked {
            self.window.extend_from_slice(&self.pending);
            let excess = self.window.len().saturating_sub(WINDOW);
            if excess > 0 {
                self.window.drain(..excess);
            }
        }
        Ok(())
    }
}

impl Decompressor for Lz4Decompressor {
    fn next_read_size(&self) -> usize {
        self.need()
    }

    fn decompress(&mut self, src: &[u8], dst: &mut [u8]) -> McapResult<DecompressResult> {
        let mut consumed = 0usize;
        let mut wrote = 0usize;
        loop {
            // Hand out what is decoded first.
            let rest = self.pending.get(self.pending_at..).unwrap_or(&[]);
            if !rest.is_empty() {
                let out = dst.get_mut(wrote..).unwrap_or(&mut []);
                let n = rest.len().min(out.len());
                if n == 0 {
                    break;
                }
                out[..n].copy_from_slice(&rest[..n]);
                self.pending_at += n;
                wrote += n;
                continue;
            }
            if wrote == dst.len() {
                break;
            }
            let input = src.get(consumed..).unwrap_or(&[]);
            match self.state {
                State::Magic => match self.frame_header(input)? {
                    Some(n) => consumed += n,
                    None => break,
                },
                State::Skip(left) => {
                    let n = left.min(input.len());
                    if n == 0 && left > 0 {
                        break;
                    }
                    consumed += n;
                    self.state = if left == n {
                        State::Magic
                    } else {
                        State::Skip(left - n)
                    };
                }
                State::BlockSize => {
                    let Some(word) = le32(input) else { break };
                    consumed += 4;
                    self.state = if word == 0 {
                        if self.frame.content_checksum {
                            State::ContentChecksum
                        } else {
                            State::Magic
                        }
                    } else {
                        let size = (word & 0x7FFF_FFFF) as usize;
                        if size > self.frame.max_block {
                            return Err(err(format!(
                                "block of {size} bytes in a frame of {}-byte blocks",
                                self.frame.max_block
                            )));
                        }
                        State::Block {
                            size,
                            raw: word & 0x8000_0000 != 0,
                        }
                    };
                }
                State::Block { size, raw } => {
                    let total = self.need();
                    let Some(data) = input.get(..size).filter(|_| input.len() >= total) else {
                        break;
                    };
                    self.block(data, raw)?;
                    consumed += total;
                    self.state = State::BlockSize;
                }
                State::ContentChecksum => {
                    if input.len() < 4 {
                        break;
                    }
                    consumed += 4;
                    self.state = State::Magic;
                }
            }
        }
        Ok(DecompressResult { consumed, wrote })
    }

    fn reset(&mut self) -> McapResult<()> {
        *self = Lz4Decompressor::new();
        Ok(())
    }

    fn name(&self) -> &'static str {
        "lz4"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// Feeds `src` through the decoder the way a reader does: as much input as it asks for
    /// (at least `step`), into an output buffer of `out_step` bytes at a time.
    fn run(src: &[u8], expect_len: usize, step: usize, out_step: usize) -> McapResult<Vec<u8>> {
        let mut d = Lz4Decompressor::new();
        let mut out = Vec::new();
        let mut at = 0;
        let mut stalls = 0;
        while out.len() < expect_len {
            let want = d.next_read_size().max(step);
            let end = (at + want).min(src.len());
            let mut buf = vec![0u8; out_step.min(expect_len - out.len())];
            let r = d.decompress(&src[at..end], &mut buf)?;
            at += r.consumed;
            out.extend_from_slice(&buf[..r.wrote]);
            if r.consumed == 0 && r.wrote == 0 {
                stalls += 1;
                if stalls >= 3 {
                    return Err(err(format!("no progress at input {at}")));
                }
            } else {
                stalls = 0;
            }
        }
        Ok(out)
    }

    fn sample(n: usize) -> Vec<u8> {
        // Compressible but not trivial: repeated words with a counter.
        let mut v = Vec::new();
        let mut i = 0u32;
        while v.len() < n {
            v.extend_from_slice(format!("point {} {} ", i % 977, i).as_bytes());
            i += 1;
        }
        v.truncate(n);
        v
    }

    fn frame(data: &[u8], linked: bool, checksums: bool, size: bool) -> Vec<u8> {
        use lz4_flex::frame::{BlockMode, BlockSize, FrameEncoder, FrameInfo};
        let mut info = FrameInfo::new();
        info.block_size = BlockSize::Max64KB;
        info.block_mode = if linked {
            BlockMode::Linked
        } else {
            BlockMode::Independent
        };
        info.block_checksums = checksums;
        info.content_checksum = checksums;
        if size {
            info.content_size = Some(data.len() as u64);
        }
        let mut e = FrameEncoder::with_frame_info(info, Vec::new());
        e.write_all(data).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn frames_of_every_kind_decode_to_their_input() {
        let data = sample(300_000);
        for linked in [false, true] {
            for checks in [false, true] {
                for size in [false, true] {
                    let f = frame(&data, linked, checks, size);
                    assert!(f.len() < data.len(), "compressed");
                    for (step, out_step) in [(0, 1 << 20), (1, 7), (100_000, 65_536)] {
                        let back = run(&f, data.len(), step, out_step).unwrap();
                        assert!(
                            back == data,
                            "linked {linked}, checksums {checks}, size {size}, step {step}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn several_frames_and_skippable_frames_make_one_stream() {
        let a = sample(70_000);
        let b = sample(5_000);
        let mut s = frame(&a, true, false, false);
        s.extend_from_slice(&0x184D_2A51u32.to_le_bytes());
        s.extend_from_slice(&3u32.to_le_bytes());
        s.extend_from_slice(b"abc");
        s.extend_from_slice(&frame(&b, false, true, true));
        let back = run(&s, a.len() + b.len(), 0, 4096).unwrap();
        assert_eq!(back[..a.len()], a[..]);
        assert_eq!(back[a.len()..], b[..]);
    }

    #[test]
    fn uncompressed_blocks_pass_through() {
        // Random bytes do not compress: the encoder stores them raw (high bit of the size).
        let mut rng = sdftrack_core::rng::SplitMix64::new(3);
        let data: Vec<u8> = (0..100_000).map(|_| (rng.next_u64() >> 56) as u8).collect();
        let f = frame(&data, true, false, false);
        assert!(f.len() > data.len(), "stored raw");
        assert_eq!(run(&f, data.len(), 0, 9999).unwrap(), data);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let data = sample(50_000);
        let good = frame(&data, true, false, false);
        let mut bad_magic = good.clone();
        bad_magic[0] ^= 0xFF;
        let e = run(&bad_magic, data.len(), 0, 4096).unwrap_err();
        assert!(e.to_string().contains("frame magic"), "{e}");
        let mut dict = good.clone();
        dict[4] |= 0x01;
        let e = run(&dict, data.len(), 0, 4096).unwrap_err();
        assert!(e.to_string().contains("dictionary"), "{e}");
        // Garbage inside a block: an error from the block decoder (or short output), never a
        // panic.
        let mut broken = good.clone();
        for b in broken.iter_mut().skip(20).step_by(7) {
            *b ^= 0x5A;
        }
        let _ = run(&broken, data.len(), 0, 4096).map(|v| assert_ne!(v, data));
    }
}
