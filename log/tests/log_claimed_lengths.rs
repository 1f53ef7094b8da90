//! A length claimed inside a record is checked against the record before anything is
//! allocated for it (found by `cargo xtask fuzz`: an 88-byte file made the reader allocate
//! 775 MB for a header string of length 0x2E312E30, the bytes "0.1." read as a length).
//!
//! This file holds one test, so the allocator's peak is this reader's alone.

// A counting global allocator is an `unsafe impl`; it only forwards to `System`.
#![allow(unsafe_code)]

use sdftrack_log::{read_tracklet, LogError, ReadOptions};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Largest;
static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to `System` unchanged; only records the largest request.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        // SAFETY: forwarded as received.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarded as received.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        LARGEST.fetch_max(n, Ordering::Relaxed);
        // SAFETY: forwarded as received.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static ALLOC: Largest = Largest;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

#[test]
fn lengths_inside_records_are_checked_before_allocating() {
    // The fuzzer's input, as found: a header record whose library string claims 0x2E312E30
    // bytes, then a broken chunk.
    let found: [u8; 88] = [
        0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a, 0x01, 0x16, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x30, 0x2e, 0x31, 0x2e, 0x30, 0x06, 0x08, 0x5c, 0x01, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xc2, 0xeb, 0x0b, 0x00, 0x00,
        0x00, 0x00, 0xe0, 0x5b, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0xc5, 0x00, 0x73, 0x30, 0x00,
        0x00, 0x00, 0x00, 0xe0, 0x5b, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x03, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xff, 0xff, 0x01, 0x00, 0x13, 0x00, 0x00, 0x00, 0x66, 0x6f,
    ];
    // The same claim in a schema's name, in an otherwise complete file.
    let mut schema = MAGIC.to_vec();
    let mut body = vec![1, 0];
    body.extend_from_slice(&0x2E31_2E30u32.to_le_bytes());
    body.extend_from_slice(b"abcd");
    record(&mut schema, 0x03, &body);
    record(&mut schema, 0x0F, &[0; 4]);
    record(&mut schema, 0x02, &[0; 20]);
    schema.extend_from_slice(MAGIC);

    LARGEST.store(0, Ordering::Relaxed);
    let e1 = read_tracklet(&found, &ReadOptions::default()).unwrap_err();
    let e2 = read_tracklet(&schema, &ReadOptions::default()).unwrap_err();
    let largest = LARGEST.load(Ordering::Relaxed);
    assert!(
        largest < 1 << 20,
        "reading {} + {} bytes asked for an allocation of {largest} bytes",
        found.len(),
        schema.len()
    );
    assert!(!e1.to_string().contains('\n'), "{e1}");
    assert!(
        matches!(&e2, LogError::Corrupted(m)
            if m.contains("schema record: name needs 774975024 bytes at byte 6, but the record has 10")),
        "{e2}"
    );
}
