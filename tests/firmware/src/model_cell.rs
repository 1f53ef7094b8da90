//! The statically allocated decoders and scratch, without `static mut`.
//!
//! A critical-section `Mutex<RefCell<_>>` makes each `static` `Sync` on a single core, and its
//! `const` initialiser is all zeros, so the linker puts it in `.bss` rather than copying a
//! model image out of flash.

use core::cell::RefCell;
use cortex_m::interrupt::{self, Mutex};
use sdftrack_core::model::quant::QScratch;
use sdftrack_core::model::{DefaultMlp, DefaultQMlp, Scratch, DEFAULT_HIDDEN};

/// The decoder at the default dims.
pub static MODEL: Mutex<RefCell<DefaultMlp>> = Mutex::new(RefCell::new(DefaultMlp::zeroed()));

/// Scratch of the batched backward pass (16 KB).
pub static SCRATCH: Mutex<RefCell<Scratch<DEFAULT_HIDDEN>>> =
    Mutex::new(RefCell::new(Scratch::new()));

/// The quantised decoder at the default dims (68 KB), created on first use: `None` is all
/// zero bytes, so this is `.bss`, whereas a `const` `DefaultQMlp::zeroed()` (non-zero scales)
/// would be a 68 KB `.data` image in flash.
pub static QMODEL: Mutex<RefCell<Option<DefaultQMlp>>> = Mutex::new(RefCell::new(None));

/// Scratch of the integer backward pass (14 KB).
pub static QSCRATCH: Mutex<RefCell<QScratch<DEFAULT_HIDDEN>>> =
    Mutex::new(RefCell::new(QScratch::new()));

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

/// Runs `f` with exclusive access to the quantised model and its scratch (`None` on
/// re-entry, as [`with_model`]).
pub fn with_qmodel<R>(
    f: impl FnOnce(&mut DefaultQMlp, &mut QScratch<DEFAULT_HIDDEN>) -> R,
) -> Option<R> {
    interrupt::free(|cs| {
        let mut model = QMODEL.borrow(cs).try_borrow_mut().ok()?;
        let mut scratch = QSCRATCH.borrow(cs).try_borrow_mut().ok()?;
        let model = model.get_or_insert_with(DefaultQMlp::zeroed);
        Some(f(model, &mut scratch))
    })
}
