//! Measurements on the running image: the stack high-water mark (by painting the free RAM
//! between the statics and the stack) and an instruction counter (QEMU's virtual clock).
//!
//! # Instructions
//! QEMU's `mps2-an386` does not model the DWT cycle counter (`CYCCNT` reads 0 after it is
//! enabled). Run with `-icount shift=0`, QEMU's virtual clock advances exactly 1 ns per
//! executed instruction, and the CMSDK APB timer 0 (0x4000_0000) counts that clock at its
//! 25 MHz, so one timer tick is 40 instructions. [`calibrate`] checks the factor on a loop of
//! known length.
// Raw addresses of the linker's stack symbols and of the timer: volatile accesses only.
#![allow(unsafe_code)]

use core::ptr;

/// The word the free stack is filled with.
const PAINT: u32 = 0x5AC5_5AC5;
/// Bytes left unpainted below the painting function's stack pointer.
const MARGIN: usize = 64;

extern "C" {
    /// Lowest address the stack may reach (end of the statics), from cortex-m-rt's `link.x`.
    static _stack_end: u32;
    /// Initial stack pointer (top of RAM).
    static _stack_start: u32;
}

fn stack_bounds() -> (usize, usize) {
    (
        ptr::addr_of!(_stack_end) as usize,
        ptr::addr_of!(_stack_start) as usize,
    )
}

/// Fills the stack below the caller with [`PAINT`]. Call it first thing in `main`.
#[inline(never)]
pub fn paint_stack() {
    let (bottom, _) = stack_bounds();
    let sp = cortex_m::register::msp::read() as usize;
    let mut at = bottom;
    while at + 4 <= sp.saturating_sub(MARGIN) {
        // SAFETY: `at` is word-aligned (cortex-m-rt aligns `_stack_end` to 4) and lies
        // between the end of the statics and below this function's frame: free RAM.
        unsafe { ptr::write_volatile(at as *mut u32, PAINT) };
        at += 4;
    }
}

/// Bytes of stack used so far: from the top of RAM down to the lowest word that no longer
/// holds the paint.
pub fn stack_used() -> usize {
    let (bottom, top) = stack_bounds();
    let mut at = bottom;
    // SAFETY: as in `paint_stack`, `at` stays in RAM between the statics and the stack top.
    while at < top && unsafe { ptr::read_volatile(at as *const u32) } == PAINT {
        at += 4;
    }
    top - at
}

/// Base of the CMSDK APB timer 0 on the MPS2 boards.
const TIMER0: usize = 0x4000_0000;

/// QEMU virtual-clock instructions per timer tick under `-icount shift=0` (1 ns per
/// instruction, 25 MHz timer).
pub const INSTRUCTIONS_PER_TICK: u32 = 40;

/// Starts timer 0 free-running from its maximum.
pub fn start_timer() {
    let t = TIMER0 as *mut u32;
    // SAFETY: the timer's RELOAD (0x8), VALUE (0x4) and CTRL (0x0) registers.
    unsafe {
        ptr::write_volatile(t.wrapping_add(2), u32::MAX);
        ptr::write_volatile(t.wrapping_add(1), u32::MAX);
        ptr::write_volatile(t, 1);
    }
}

/// The timer's current value (it counts down).
pub fn timer() -> u32 {
    // SAFETY: the timer's VALUE register.
    unsafe { ptr::read_volatile((TIMER0 as *const u32).wrapping_add(1)) }
}

/// Timer ticks spent in `f`.
pub fn ticks<R>(f: impl FnOnce() -> R) -> (R, u32) {
    let a = timer();
    let r = f();
    let b = timer();
    (r, a.wrapping_sub(b))
}

/// Runs a loop of exactly `2 * n` instructions (`subs`, `bne`) and returns its ticks.
pub fn calibrate(n: u32) -> u32 {
    let n = n.max(1);
    ticks(|| {
        // SAFETY: a register-only countdown loop.
        unsafe {
            core::arch::asm!("1:", "subs {0}, #1", "bne 1b", inout(reg) n => _, options(nomem, nostack));
        }
    })
    .1
}

/// The DWT cycle counter after enabling it, over the same loop as [`calibrate`]: 0 where the
/// core (or QEMU) does not model it.
pub fn dwt_cycles(n: u32) -> u32 {
    let Some(mut p) = cortex_m::Peripherals::take() else {
        return 0;
    };
    p.DCB.enable_trace();
    p.DWT.enable_cycle_counter();
    let a = cortex_m::peripheral::DWT::cycle_count();
    let _ = calibrate(n);
    cortex_m::peripheral::DWT::cycle_count().wrapping_sub(a)
}
