//! The memory guard of `cargo xtask fuzz`: the system allocator with a count of live bytes and
//! a per-input limit.
//!
//! While an input runs, [`arm`] sets the limit to the bytes live before it plus an allowance
//! that grows with the input's length. A request that would pass it is refused (the process's
//! memory never grows by gigabytes because a length field lied), the hook installed with
//! [`set_hook`] saves the input first, and the request is reported by [`disarm`]. A refused
//! request usually ends in Rust's "memory allocation of N bytes failed" abort; a caller that
//! handles the refusal (`try_reserve`) goes on, and the harness still records the input.
//!
//! The count costs two relaxed atomic operations per allocation; outside an armed input the
//! limit is `usize::MAX` and nothing is refused, so the other xtask commands are unaffected.

// A global allocator is an `unsafe impl` by definition: this module only forwards to `System`
// and keeps counters, and the hook reads the input the harness keeps alive while it runs.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::OnceLock;

/// The process's allocator (installed in `main.rs`).
#[derive(Debug)]
pub struct Guarded;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static LIMIT: AtomicUsize = AtomicUsize::new(usize::MAX);
/// Largest request refused since the last [`arm`] (0: none).
static REFUSED: AtomicUsize = AtomicUsize::new(0);
/// Set while the hook runs: its own allocations pass unchecked.
static IN_HOOK: AtomicBool = AtomicBool::new(false);
static HOOK: OnceLock<fn(usize)> = OnceLock::new();

/// Installs the function called (once per input) with the size of a refused request, before
/// the allocator returns null.
pub fn set_hook(hook: fn(usize)) {
    let _ = HOOK.set(hook);
}

/// Starts an input: requests that would put more than `allowance` bytes beyond what is live
/// now are refused until [`disarm`].
pub fn arm(allowance: usize) {
    let live = LIVE.load(Ordering::Relaxed);
    REFUSED.store(0, Ordering::Relaxed);
    PEAK.store(live, Ordering::Relaxed);
    LIMIT.store(live.saturating_add(allowance), Ordering::Relaxed);
}

/// What an input did to memory.
#[derive(Debug, Clone, Copy)]
pub struct Usage {
    /// Most bytes live above the start (within the limit).
    pub peak: usize,
    /// The largest refused request, if any.
    pub refused: Option<usize>,
}

/// Ends an input; returns its peak and any refused request.
pub fn disarm(baseline: usize) -> Usage {
    LIMIT.store(usize::MAX, Ordering::Relaxed);
    let refused = REFUSED.swap(0, Ordering::Relaxed);
    Usage {
        peak: PEAK.load(Ordering::Relaxed).saturating_sub(baseline),
        refused: (refused > 0).then_some(refused),
    }
}

/// Bytes live now.
pub fn live() -> usize {
    LIVE.load(Ordering::Relaxed)
}

/// Whether a request of `size` more bytes may go ahead; a refusal calls the hook once.
fn admit(size: usize) -> bool {
    let live = LIVE.load(Ordering::Relaxed);
    if live.saturating_add(size) <= LIMIT.load(Ordering::Relaxed) || IN_HOOK.load(Ordering::Relaxed)
    {
        return true;
    }
    let first = REFUSED.fetch_max(size, Ordering::Relaxed) == 0;
    if first && !IN_HOOK.swap(true, Ordering::Relaxed) {
        if let Some(hook) = HOOK.get() {
            hook(size);
        }
        IN_HOOK.store(false, Ordering::Relaxed);
    }
    false
}

fn grew(size: usize) {
    let now = LIVE.fetch_add(size, Ordering::Relaxed) + size;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every method forwards to `System` with the caller's layout and pointer unchanged, or
// returns null (allowed: allocation failure); the counters never affect what is returned.
unsafe impl GlobalAlloc for Guarded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded as received.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded as received.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as received.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let old = layout.size();
        if new_size > old && !admit(new_size - old) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded as received.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size >= old {
                grew(new_size - old);
            } else {
                LIVE.fetch_sub(old - new_size, Ordering::Relaxed);
            }
        }
        p
    }
}
