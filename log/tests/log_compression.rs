//! Compressed chunks: zstd (through ruzstd) and lz4 (through lz4_flex), the pure-Rust paths
//! the wasm build uses, read the same as uncompressed; other compressions give a clear error.
//! The writer's own zstd and lz4 chunks (the `mcap` crate's encoders) read back too.
//!
//! `recompress` rewrites each chunk record of an uncompressed file with a given compression
//! (and drops the indexes and summary, which point at the old offsets), producing a valid MCAP
//! like another recorder with compression would.

use sdftrack_log::{
    read_tracklet, read_tracklet_file, write_tracklet_to_vec_with, Compression, LogError,
    LogReader, ReadOptions, Scan, Tracklet,
};
use std::io::Write;

/// An uncompressed log of `t` (the input of `recompress`).
fn write_tracklet_to_vec(t: &Tracklet) -> Result<Vec<u8>, LogError> {
    write_tracklet_to_vec_with(t, Compression::None)
}

mod common;
use common::{recompress, u64_at, zstd, zstd_multi_frame};

fn big_tracklet() -> Tracklet {
    // ~300 KB of points per scan so chunks span several 128 KiB zstd blocks.
    let mut rng = sdftrack_core::rng::SplitMix64::new(7);
    Tracklet {
        scans: (0..3u64)
            .map(|k| Scan {
                time_ns: 1_000 + k,
                frame_id: "lidar".into(),
                points: (0..25_000)
                    .map(|_| {
                        [
                            rng.uniform(-50.0, 50.0),
                            rng.uniform(-50.0, 50.0),
                            rng.uniform(-2.0, 5.0),
                        ]
                    })
                    .collect(),
            })
            .collect(),
        boxes: vec![vec![]; 3],
        true_surface: Some(vec![[0.5, 0.25, 0.125]; 100]),
        ..Default::default()
    }
}

#[test]
fn zstd_chunks_read_like_uncompressed() {
    let t = big_tracklet();
    let plain = write_tracklet_to_vec(&t).unwrap();
    let packed = recompress(&plain, "zstd", zstd);
    assert!(
        packed.len() < plain.len(),
        "{} vs {}",
        packed.len(),
        plain.len()
    );
    assert!(packed.windows(4).any(|w| w == b"zstd"));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("zstd.mcap");
    std::fs::write(&path, &packed).unwrap();
    let back = read_tracklet_file(&path, &ReadOptions::default()).unwrap();
    assert_eq!(back, t);
}

#[test]
fn zstd_multi_frame_chunks_with_skippable_frames() {
    let t = big_tracklet();
    let packed = recompress(
        &write_tracklet_to_vec(&t).unwrap(),
        "zstd",
        zstd_multi_frame,
    );
    assert_eq!(read_tracklet(&packed, &ReadOptions::default()).unwrap(), t);
}

#[test]
fn corrupt_zstd_chunk_is_an_error() {
    let t = big_tracklet();
    let mut packed = recompress(&write_tracklet_to_vec(&t).unwrap(), "zstd", zstd);
    let at = packed.windows(4).position(|w| w == b"zstd").unwrap() + 4 + 8 + 2000;
    for b in &mut packed[at..at + 64] {
        *b ^= 0xA5;
    }
    let err = read_tracklet(&packed, &ReadOptions::default()).unwrap_err();
    assert!(
        matches!(err, LogError::CrcMismatch(_) | LogError::Mcap(_)),
        "{err}"
    );
}

/// An lz4 frame as other writers make them: linked 64 KiB blocks, checksums, content size.
fn lz4_linked(records: &[u8]) -> Vec<u8> {
    use lz4_flex::frame::{BlockMode, BlockSize, FrameEncoder, FrameInfo};
    let mut info = FrameInfo::new();
    info.block_size = BlockSize::Max64KB;
    info.block_mode = BlockMode::Linked;
    info.block_checksums = true;
    info.content_checksum = true;
    info.content_size = Some(records.len() as u64);
    let mut e = FrameEncoder::with_frame_info(info, Vec::new());
    e.write_all(records).unwrap();
    e.finish().unwrap()
}

/// Independent 4 MiB blocks, no checksums.
fn lz4_independent(records: &[u8]) -> Vec<u8> {
    use lz4_flex::frame::{BlockMode, BlockSize, FrameEncoder, FrameInfo};
    let mut info = FrameInfo::new();
    info.block_size = BlockSize::Max4MB;
    info.block_mode = BlockMode::Independent;
    let mut e = FrameEncoder::with_frame_info(info, Vec::new());
    e.write_all(records).unwrap();
    e.finish().unwrap()
}

#[test]
fn lz4_chunks_read_like_uncompressed() {
    let t = big_tracklet();
    let plain = write_tracklet_to_vec(&t).unwrap();
    for f in [lz4_linked, lz4_independent] {
        let packed = recompress(&plain, "lz4", f);
        assert!(packed.windows(3).any(|w| w == b"lz4"));
        assert_eq!(read_tracklet(&packed, &ReadOptions::default()).unwrap(), t);
        // The streaming reader (linear: the rewrite has no index) decompresses the same way.
        let r = LogReader::from_bytes(&packed, &ReadOptions::default()).unwrap();
        assert!(!r.is_indexed());
        assert_eq!(r.into_tracklet().unwrap(), t);
    }
}

#[test]
fn corrupt_lz4_chunk_is_an_error() {
    let t = big_tracklet();
    let mut packed = recompress(&write_tracklet_to_vec(&t).unwrap(), "lz4", lz4_linked);
    let at = packed.windows(3).position(|w| w == b"lz4").unwrap() + 3 + 8 + 2000;
    for b in &mut packed[at..at + 64] {
        *b ^= 0xA5;
    }
    let err = read_tracklet(&packed, &ReadOptions::default()).unwrap_err();
    assert!(
        matches!(err, LogError::CrcMismatch(_) | LogError::Mcap(_)),
        "{err}"
    );
}

#[test]
fn the_writers_own_compressions_read_back_and_name_themselves_in_the_chunks() {
    let t = big_tracklet();
    let plain = write_tracklet_to_vec(&t).unwrap();
    for c in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let bytes = write_tracklet_to_vec_with(&t, c).unwrap();
        assert_eq!(
            read_tracklet(&bytes, &ReadOptions::default()).unwrap(),
            t,
            "{c}"
        );
        // The streaming reader, from the index, one chunk at a time.
        let r = LogReader::from_bytes(&bytes, &ReadOptions::default()).unwrap();
        assert!(r.is_indexed(), "{c}");
        assert_eq!(r.into_tracklet().unwrap(), t, "{c}");
        if c != Compression::None {
            assert!(bytes.len() < plain.len(), "{c}: {} bytes", bytes.len());
            assert!(bytes
                .windows(c.name().len())
                .any(|w| w == c.name().as_bytes()));
        }
        // The same bytes every time (single-threaded compression).
        assert_eq!(bytes, write_tracklet_to_vec_with(&t, c).unwrap(), "{c}");
    }
    // zstd is the default.
    assert_eq!(
        sdftrack_log::write_tracklet_to_vec(&t).unwrap(),
        write_tracklet_to_vec_with(&t, Compression::Zstd).unwrap()
    );
}

#[test]
fn other_compressions_are_unsupported_with_a_clear_error() {
    let plain = write_tracklet_to_vec(&big_tracklet()).unwrap();
    let packed = recompress(&plain, "bz2", |r| r.to_vec());
    let err = read_tracklet(&packed, &ReadOptions::default()).unwrap_err();
    assert_eq!(err, LogError::UnsupportedCompression("bz2".into()));
    assert!(err.to_string().contains("bz2"));
}

#[test]
fn uncompressed_rewrite_without_summary_still_reads() {
    // Guards the helper itself: the same rewrite with no compression is the same tracklet.
    let t = big_tracklet();
    let packed = recompress(&write_tracklet_to_vec(&t).unwrap(), "", |r| r.to_vec());
    assert_eq!(read_tracklet(&packed, &ReadOptions::default()).unwrap(), t);
}

#[test]
fn absurd_uncompressed_size_is_an_error_not_an_allocation() {
    let t = big_tracklet();
    let packed = recompress(&write_tracklet_to_vec(&t).unwrap(), "zstd", zstd);
    // The first record after the header is the first chunk.
    let chunk = 8 + 9 + u64_at(&packed, 9) as usize;
    assert_eq!(packed[chunk], 0x06);
    for size in [u64::MAX / 2, 1 << 40, 10] {
        let mut bad = packed.clone();
        // Chunk body: start (8), end (8), uncompressed_size (8) ...
        bad[chunk + 9 + 16..chunk + 9 + 24].copy_from_slice(&size.to_le_bytes());
        assert!(
            read_tracklet(&bad, &ReadOptions::default()).is_err(),
            "size {size}"
        );
    }
}
