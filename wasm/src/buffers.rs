//! Byte buffers the caller fills: how JS hands a file (an MCAP log, a model blob) to the
//! module without `unsafe` on either side of the boundary.
//!
//! [`alloc`] creates a buffer owned by the module and returns its address; the caller writes
//! the bytes there through `memory.buffer`, passes `(ptr, len)` to an export, and releases the
//! buffer with [`free`]. Exports find the buffer by its address, so a wrong pointer is an
//! error message, never a wild read.

use std::sync::Mutex;

/// Every live buffer.
static BUFFERS: Mutex<Vec<Vec<u8>>> = Mutex::new(Vec::new());

fn buffers() -> std::sync::MutexGuard<'static, Vec<Vec<u8>>> {
    // A poisoned lock only means an earlier call trapped; the buffers are plain bytes.
    BUFFERS.lock().unwrap_or_else(|e| e.into_inner())
}

/// A new zeroed buffer of `len` bytes; returns its address (never null, also for 0 bytes).
pub fn alloc(len: usize) -> *mut u8 {
    // At least one byte, so every buffer has its own address.
    let mut b = vec![0u8; len.max(1)];
    let ptr = b.as_mut_ptr();
    buffers().push(b);
    ptr
}

/// Releases the buffer at `ptr`; false when there is none.
pub fn free(ptr: *const u8) -> bool {
    let mut all = buffers();
    match all.iter().position(|b| b.as_ptr() == ptr) {
        Some(i) => {
            all.swap_remove(i);
            true
        }
        None => false,
    }
}

/// Runs `f` on the first `len` bytes of the buffer at `ptr`.
pub fn with<R>(ptr: *const u8, len: usize, f: impl FnOnce(&[u8]) -> R) -> Result<R, String> {
    let all = buffers();
    let b = all.iter().find(|b| b.as_ptr() == ptr).ok_or_else(|| {
        format!(
            "no buffer at address {}: allocate it with sdftrack_alloc",
            ptr as usize
        )
    })?;
    let bytes = b
        .get(..len)
        .ok_or_else(|| format!("{len} bytes asked of a buffer of {}", b.len()))?;
    Ok(f(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alloc_with_free() {
        let p = alloc(4);
        assert_eq!(with(p, 4, |b| b.len()), Ok(4));
        assert!(with(p, 5, |b| b.len()).is_err());
        let q = alloc(0);
        assert_ne!(p, q);
        assert!(free(p));
        assert!(!free(p));
        assert!(with(p, 1, |_| ()).is_err());
        assert!(free(q));
    }
}
