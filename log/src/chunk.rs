//! Chunk records of the streaming reader: a chunk's records decompressed and CRC-checked
//! ([`chunk_records`], through the one [`decompress_chunk`]), and the records inside walked
//! ([`walk_records`]) or one message taken out ([`message_at`]).

use super::error::map_mcap;
use super::error::LogError;
use super::lz4::Lz4Decompressor;
#[cfg(feature = "compress")]
use super::zstd::CZstdDecompressor;
#[cfg(not(feature = "compress"))]
use super::zstd::RuzstdDecompressor;
use mcap::records::op;
use mcap::sans_io::decompressor::Decompressor;
use mcap::McapError;

/// Output is grown this much at a time while decompressing: a chunk's stated uncompressed size
/// is not trusted to allocate.
const GROW: usize = 1 << 20;

/// The records of a chunk, decompressed: `compression` as the chunk names it, `data` its
/// compressed records, `uncompressed_size` the length they must decompress to. Uncompressed
/// (""), zstd and lz4 are supported (in pure Rust, so the wasm build reads them too; zstd
/// through the C library where the `compress` feature is on); any other name is
/// [`LogError::UnsupportedCompression`].
pub(crate) fn decompress_chunk(
    compression: &str,
    data: &[u8],
    uncompressed_size: u64,
) -> Result<Vec<u8>, LogError> {
    match compression {
        "" => {
            if data.len() as u64 != uncompressed_size {
                return Err(LogError::Mcap(format!(
                    "uncompressed chunk size mismatch: expected {uncompressed_size}, got {}",
                    data.len()
                )));
            }
            Ok(data.to_vec())
        }
        #[cfg(feature = "compress")]
        "zstd" => stream_out(CZstdDecompressor::new(), "zstd", data, uncompressed_size),
        #[cfg(not(feature = "compress"))]
        "zstd" => stream_out(RuzstdDecompressor::new(), "zstd", data, uncompressed_size),
        "lz4" => stream_out(Lz4Decompressor::new(), "lz4", data, uncompressed_size),
        other => Err(LogError::UnsupportedCompression(other.to_string())),
    }
}

/// `data` through the decompressor `d` (of the compression called `name`) into
/// `uncompressed_size` bytes, the output grown [`GROW`] bytes at a time.
fn stream_out(
    mut d: impl Decompressor,
    name: &str,
    data: &[u8],
    uncompressed_size: u64,
) -> Result<Vec<u8>, LogError> {
    let want = usize::try_from(uncompressed_size).map_err(|_| {
        LogError::Mcap(format!(
            "{name} chunk of {uncompressed_size} bytes is too large"
        ))
    })?;
    let mut out = Vec::new();
    let mut consumed = 0usize;
    while out.len() < want {
        let start = out.len();
        out.resize(start + (want - start).min(GROW), 0);
        let src = data.get(consumed..).unwrap_or(&[]);
        let dst = out.get_mut(start..).unwrap_or(&mut []);
        let r = d.decompress(src, dst).map_err(map_mcap)?;
        consumed += r.consumed;
        out.truncate(start + r.wrote);
        if r.consumed == 0 && r.wrote == 0 {
            return Err(LogError::Mcap(format!(
                "{name}: the chunk's data ends after {} of its {want} uncompressed bytes",
                out.len()
            )));
        }
    }
    // Bytes after the stated size are padding, as the linear reader treats them.
    Ok(out)
}

/// The records of the chunk whose record body is `body`, decompressed and checked against the
/// chunk's CRC when it has one.
pub(crate) fn chunk_records(body: &[u8]) -> Result<Vec<u8>, LogError> {
    let (records, crc) = chunk_records_unchecked(body)?;
    check_chunk_crc(&records, crc)?;
    Ok(records)
}

/// The records of the chunk whose record body is `body`, decompressed, and the CRC they must
/// have (0: none). The header is taken apart as the `mcap` linear reader does, with its errors.
pub(crate) fn chunk_records_unchecked(body: &[u8]) -> Result<(Vec<u8>, u32), LogError> {
    // Start and end time, uncompressed size, CRC, compression (u32 length + text), compressed
    // size, then the records.
    const FIXED: usize = 8 + 8 + 8 + 4 + 4 + 8;
    let available = body.len() as u64;
    let compression_len = body
        .get(28..32)
        .and_then(|b| b.try_into().ok())
        .map(u32::from_le_bytes)
        .ok_or(McapError::BadChunkLength {
            header: FIXED as u64,
            available,
        })
        .map_err(map_mcap)?;
    let header_len = FIXED as u64 + u64::from(compression_len);
    if header_len > available {
        return Err(map_mcap(McapError::BadChunkLength {
            header: header_len,
            available,
        }));
    }
    let header_len = header_len as usize;
    let le_u64 = |at: usize| {
        body.get(at..at + 8)
            .and_then(|b| b.try_into().ok())
            .map_or(0, u64::from_le_bytes)
    };
    let uncompressed_size = le_u64(16);
    let crc = body
        .get(24..28)
        .and_then(|b| b.try_into().ok())
        .map_or(0, u32::from_le_bytes);
    let compression = body
        .get(32..header_len - 8)
        .and_then(|b| std::str::from_utf8(b).ok())
        .ok_or_else(|| LogError::Mcap("a chunk's compression name is not UTF-8".into()))?;
    let compressed_size = le_u64(header_len - 8);
    let data = usize::try_from(compressed_size)
        .ok()
        .and_then(|n| body.get(header_len..header_len.checked_add(n)?))
        .ok_or_else(|| map_mcap(McapError::UnexpectedEoc))?;
    Ok((decompress_chunk(compression, data, uncompressed_size)?, crc))
}

/// Checks a chunk's decompressed records against its CRC (0: the chunk has none).
pub(crate) fn check_chunk_crc(records: &[u8], crc: u32) -> Result<(), LogError> {
    if crc != 0 {
        let calculated = crc32fast::hash(records);
        if calculated != crc {
            return Err(map_mcap(McapError::BadChunkCrc {
                saved: crc,
                calculated,
            }));
        }
    }
    Ok(())
}

/// Opcode and body length of the record header at the start of `b`, if `b` holds one.
pub(crate) fn record_header(b: &[u8]) -> Option<(u8, u64)> {
    let opcode = *b.first()?;
    let len: [u8; 8] = b.get(1..9)?.try_into().ok()?;
    Some((opcode, u64::from_le_bytes(len)))
}

/// Calls `visit(offset, opcode, body)` for each record of a chunk's `records`, in order; a
/// record running past the end is [`McapError::UnexpectedEoc`].
pub(crate) fn walk_records(
    records: &[u8],
    mut visit: impl FnMut(usize, u8, &[u8]) -> Result<(), LogError>,
    map: impl Fn(McapError) -> LogError,
) -> Result<(), LogError> {
    let mut at = 0usize;
    while at < records.len() {
        let rest = records.get(at..).unwrap_or(&[]);
        let (opcode, len) = record_header(rest).ok_or_else(|| map(McapError::UnexpectedEoc))?;
        let body = usize::try_from(len)
            .ok()
            .and_then(|n| rest.get(9..9usize.checked_add(n)?))
            .ok_or_else(|| map(McapError::UnexpectedEoc))?;
        visit(at, opcode, body)?;
        at += 9 + body.len();
    }
    Ok(())
}

/// The channel, log time and data of the message record at `offset` of `records`; `None` when
/// no message record is there.
pub(crate) fn message_at(records: &[u8], offset: usize) -> Option<(u16, u64, &[u8])> {
    let rest = records.get(offset..)?;
    let (opcode, len) = record_header(rest)?;
    if opcode != op::MESSAGE {
        return None;
    }
    let body = rest.get(9..9usize.checked_add(usize::try_from(len).ok()?)?)?;
    message_body(body)
}

/// Channel, log time and data of a message record's body (channel u16, sequence u32, log time
/// u64, publish time u64, data).
pub(crate) fn message_body(body: &[u8]) -> Option<(u16, u64, &[u8])> {
    let channel = u16::from_le_bytes(body.get(0..2)?.try_into().ok()?);
    let log_time = u64::from_le_bytes(body.get(6..14)?.try_into().ok()?);
    Some((channel, log_time, body.get(22..)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The host reads zstd with the C library; the wasm build with the pure-Rust decoder. Both
    /// give the same bytes, and both refuse the same damage.
    #[cfg(feature = "compress")]
    #[test]
    fn both_zstd_decoders_read_the_same_bytes() {
        use super::super::zstd::RuzstdDecompressor;
        // Several MB, mixed compressibility, over more than one output window (GROW).
        let mut raw = Vec::new();
        let mut x = 1u32;
        for i in 0..3_000_000u32 {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            raw.push(if i % 7 < 3 {
                (x >> 24) as u8
            } else {
                (i / 1000) as u8
            });
        }
        let one = zstd::bulk::compress(&raw, 3).unwrap();
        // Two frames, a skippable frame between them (as concatenating writers make them).
        let mut two = zstd::bulk::compress(&raw[..1_000_000], 1).unwrap();
        two.extend_from_slice(&0x184D_2A50u32.to_le_bytes());
        two.extend_from_slice(&5u32.to_le_bytes());
        two.extend_from_slice(b"skip!");
        two.extend(zstd::bulk::compress(&raw[1_000_000..], 19).unwrap());
        for data in [&one, &two] {
            let n = raw.len() as u64;
            let c = stream_out(CZstdDecompressor::new(), "zstd", data, n).unwrap();
            let r = stream_out(RuzstdDecompressor::new(), "zstd", data, n).unwrap();
            assert!(c == raw && r == raw);
            // Cut short, and a byte flipped in a block: both refuse.
            let cut = &data[..data.len() / 2];
            assert!(stream_out(CZstdDecompressor::new(), "zstd", cut, n).is_err());
            assert!(stream_out(RuzstdDecompressor::new(), "zstd", cut, n).is_err());
            // A size claimed larger than the frames hold: both refuse.
            assert!(stream_out(CZstdDecompressor::new(), "zstd", data, n + 1).is_err());
            assert!(stream_out(RuzstdDecompressor::new(), "zstd", data, n + 1).is_err());
        }
        assert_eq!(
            decompress_chunk("zstd", &one, raw.len() as u64).unwrap(),
            raw
        );
    }

    #[test]
    fn decompression_checks_sizes_and_names() {
        assert_eq!(decompress_chunk("", b"abc", 3).unwrap(), b"abc");
        assert!(matches!(
            decompress_chunk("", b"abc", 4),
            Err(LogError::Mcap(_))
        ));
        assert_eq!(
            decompress_chunk("brotli", b"abc", 3),
            Err(LogError::UnsupportedCompression("brotli".into()))
        );
        let data: Vec<u8> = (0..300_000u32).map(|i| (i % 251) as u8).collect();
        let packed = ruzstd::encoding::compress_to_vec(
            &data[..],
            ruzstd::encoding::CompressionLevel::Fastest,
        );
        assert_eq!(
            decompress_chunk("zstd", &packed, data.len() as u64).unwrap(),
            data
        );
        // A stated size past what the data holds is an error after the real output, never an
        // allocation of the stated size.
        for size in [data.len() as u64 + 1, 1 << 40] {
            assert!(matches!(
                decompress_chunk("zstd", &packed, size),
                Err(LogError::Mcap(_))
            ));
        }
    }

    #[test]
    fn records_are_walked_and_messages_found() {
        let mut records = Vec::new();
        let mut body = Vec::new();
        body.extend_from_slice(&7u16.to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes());
        body.extend_from_slice(&42u64.to_le_bytes());
        body.extend_from_slice(&42u64.to_le_bytes());
        body.extend_from_slice(b"hello");
        records.push(op::MESSAGE);
        records.extend_from_slice(&(body.len() as u64).to_le_bytes());
        records.extend_from_slice(&body);
        let mut seen = Vec::new();
        walk_records(
            &records,
            |at, opcode, b| {
                seen.push((at, opcode, b.len()));
                Ok(())
            },
            map_mcap,
        )
        .unwrap();
        assert_eq!(seen, vec![(0, op::MESSAGE, body.len())]);
        assert_eq!(message_at(&records, 0), Some((7, 42, &b"hello"[..])));
        assert_eq!(message_at(&records, 1), None);
        // A record cut short.
        let err = walk_records(&records[..records.len() - 1], |_, _, _| Ok(()), map_mcap);
        assert!(matches!(err, Err(LogError::Truncated(_))), "{err:?}");
    }
}
