//! A `static` whose contents can be borrowed mutably once, for `'static` (like the
//! `static_cell` crate): the tracker images keep their model and tracker in `.bss` this
//! way, without `static mut` and without building them on the stack first.
// An UnsafeCell behind a taken flag (the library's other unsafe code: the volatile registers
// of `measure.rs` and `profile.rs`, the DSP instructions of `dsp.rs`).
#![allow(unsafe_code)]

use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicBool, Ordering};

/// A value handed out once as `&'static mut`.
pub struct TakeOnce<T> {
    taken: AtomicBool,
    value: UnsafeCell<T>,
}

// SAFETY: the value is reachable only through the one `&mut` that `take` hands out (the flag
// is swapped atomically), so no two threads or interrupts can share it.
unsafe impl<T: Send> Sync for TakeOnce<T> {}

impl<T> TakeOnce<T> {
    /// Holds `value` (a `const` initialiser: all-zero ones land in `.bss`).
    pub const fn new(value: T) -> Self {
        Self {
            taken: AtomicBool::new(false),
            value: UnsafeCell::new(value),
        }
    }

    /// The value, the first time; `None` afterwards.
    // `&mut` from `&self` is the point of the type: the flag makes it unique (as in
    // `static_cell::StaticCell::init`).
    #[allow(clippy::mut_from_ref)]
    pub fn take(&'static self) -> Option<&'static mut T> {
        if self.taken.swap(true, Ordering::AcqRel) {
            return None;
        }
        // SAFETY: the flag was false, so no other reference to the value exists, and none
        // will be made again.
        Some(unsafe { &mut *self.value.get() })
    }
}
