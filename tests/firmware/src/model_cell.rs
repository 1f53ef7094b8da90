//! The statically allocated decoder and scratch, without `static mut`.
//!
//! A critical-section `Mutex<RefCell<_>>` makes the `static` `Sync` on a single core, and its
//! `const` initialiser is all zeros, so the linker puts it in `.bss` rather than copying a
//! 233 KB image out of flash.

use core::cell::RefCell;
use cortex_m::interrupt::{self, Mutex};
use sdftrack_core::model::{DefaultMlp, Scratch, DEFAULT_HIDDEN};

/// The decoder at the default dims.
pub static MODEL: Mutex<RefCell<DefaultMlp>> = Mutex::new(RefCell::new(DefaultMlp::zeroed()));

/// Scratch of the batched backward pass (16 KB).
pub static SCRATCH: Mutex<RefCell<Scratch<DEFAULT_HIDDEN>>> =
    Mutex::new(RefCell::new(Scratch::new()));

/// Runs `f` with exclusive access to the model and the scratch.
///
/// Returns `None` (without calling `f`) if either is already borrowed, i.e. on re-entry; the
/// check is `try_borrow_mut`, so this has no panic path.
pub fn with_model<R>(
    f: impl FnOnce(&mut DefaultMlp, &mut Scratch<DEFAULT_HIDDEN>) -> R,
) -> Option<R> {
    interrupt::free(|cs| {
        let mut model = MODEL.borrow(cs).try_borrow_mut().ok()?;
        let mut scratch = SCRATCH.borrow(cs).try_borrow_mut().ok()?;
        Some(f(&mut model, &mut scratch))
    })
}
