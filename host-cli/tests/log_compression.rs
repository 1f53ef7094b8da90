//! Compressed chunks: zstd (through ruzstd, the pure-Rust path the wasm build uses) reads the
//! same as uncompressed; other compressions give a clear error.
//!
//! The writer emits uncompressed chunks; `recompress` rewrites each chunk record of such a
//! file with a given compression (and drops the indexes and summary, which point at the old
//! offsets), producing a valid MCAP like a recorder with compression would.

use sdftrack::log::{
    read_tracklet, read_tracklet_file, write_tracklet_to_vec, LogError, ReadOptions, Scan, Tracklet,
};

mod common;
use common::{recompress, u64_at, zstd, zstd_multi_frame};

fn big_tracklet() -> Tracklet {
    // ~300 KB of points per scan so chunks span several 128 KiB zstd blocks.
    let mut rng = sdftrack::core::rng::SplitMix64::new(7);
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

#[test]
fn lz4_is_unsupported_with_a_clear_error() {
    let plain = write_tracklet_to_vec(&big_tracklet()).unwrap();
    let packed = recompress(&plain, "lz4", |r| r.to_vec());
    let err = read_tracklet(&packed, &ReadOptions::default()).unwrap_err();
    assert_eq!(err, LogError::UnsupportedCompression("lz4".into()));
    assert!(err.to_string().contains("lz4"));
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
