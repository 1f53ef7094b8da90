//! Helpers shared by the log tests: rewriting a file's chunks with another compression.
//!
//! The writer emits uncompressed chunks; `recompress` rewrites each chunk record of such a
//! file with a given compression (and drops the indexes and summary, which point at the old
//! offsets), producing a valid MCAP like a recorder with compression would.

#![allow(dead_code)]

pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

pub fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

pub fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

/// Rewrites every chunk with `compression` and `compress(records) -> bytes`.
pub fn recompress(file: &[u8], compression: &str, compress: impl Fn(&[u8]) -> Vec<u8>) -> Vec<u8> {
    assert_eq!(&file[..8], MAGIC);
    let mut out = MAGIC.to_vec();
    let mut pos = 8;
    let mut chunks = 0;
    loop {
        let op = file[pos];
        let len = u64_at(file, pos + 1) as usize;
        let body = &file[pos + 9..pos + 9 + len];
        pos += 9 + len;
        match op {
            0x06 => {
                // start, end, uncompressed_size, uncompressed_crc, compression, records.
                let head = &body[..28];
                let clen = u32::from_le_bytes(body[28..32].try_into().unwrap()) as usize;
                assert_eq!(clen, 0, "input chunks are uncompressed");
                let rlen = u64_at(body, 32) as usize;
                let records = &body[40..40 + rlen];
                let packed = compress(records);
                let mut b = head.to_vec();
                b.extend_from_slice(&(compression.len() as u32).to_le_bytes());
                b.extend_from_slice(compression.as_bytes());
                b.extend_from_slice(&(packed.len() as u64).to_le_bytes());
                b.extend_from_slice(&packed);
                record(&mut out, 0x06, &b);
                chunks += 1;
            }
            0x07 => {} // message index: offsets into the old chunk
            0x0F => {
                record(&mut out, 0x0F, &0u32.to_le_bytes()); // data end, no CRC
                break;
            }
            _ => record(&mut out, op, body),
        }
    }
    assert!(chunks > 0);
    // Footer without summary.
    record(&mut out, 0x02, &[0u8; 20]);
    out.extend_from_slice(MAGIC);
    out
}

pub fn zstd(records: &[u8]) -> Vec<u8> {
    ruzstd::encoding::compress_to_vec(records, ruzstd::encoding::CompressionLevel::Fastest)
}

/// Two frames with a skippable frame between them.
pub fn zstd_multi_frame(records: &[u8]) -> Vec<u8> {
    let (a, b) = records.split_at(records.len() / 3);
    let mut out = zstd(a);
    out.extend_from_slice(&0x184D_2A53u32.to_le_bytes());
    out.extend_from_slice(&5u32.to_le_bytes());
    out.extend_from_slice(b"skip!");
    out.extend_from_slice(&zstd(b));
    out
}
