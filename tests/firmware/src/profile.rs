//! A sampling profiler for the instruction mix: the SysTick exception interrupts the running
//! code every [`BASE_INTERVAL`] ticks or so and counts the address it interrupted, in a
//! histogram over `.text` (one bin per halfword, in RAM: QEMU's board has 4 MiB of it; a
//! profile image is not held to the device's RAM budget).
//!
//! Under `-icount shift=0` QEMU advances its virtual clock one nanosecond per instruction and
//! delivers the SysTick exception at an exact instruction count, so the interrupted address
//! is a uniform sample of the executed instruction stream: each instruction's share of the
//! samples estimates its share of the instructions executed. The interval is jittered (a
//! fixed stride would alias with loops whose length divides it). `cargo xtask m4-cycles`
//! maps the histogram onto the disassembly and prices each instruction with the Cortex-M4
//! timings.
//!
//! SysTick runs on the processor clock, which QEMU's `mps2-an386` sets to 25 MHz: one tick is
//! 40 instructions under `-icount shift=0`, as for the APB timer ([`crate::measure`]).
// The SysTick trampoline is assembly (it reads the stacked return address before any
// prologue runs) and the SysTick registers are raw addresses: volatile accesses only.
#![allow(unsafe_code)]

use crate::hex_stream::HexStream;
use core::ptr;
use core::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Histogram bins: one per halfword of `.text`, so 1 MiB of code (2 MiB of RAM for the bins).
pub const BINS: usize = 512 * 1024;
/// Mean ticks between samples (x 40 instructions): about 100,000 instructions.
pub const BASE_INTERVAL: u32 = 2_500;
/// The jitter: the interval is `BASE_INTERVAL - JITTER / 2 + (0..JITTER)` ticks.
const JITTER: u32 = 1_024;

static BINS_COUNT: [AtomicU32; BINS] = [const { AtomicU32::new(0) }; BINS];
/// Samples that fell outside `.text` (e.g. in RAM-resident code; none expected).
static OUTSIDE: AtomicU32 = AtomicU32::new(0);
static SAMPLES: AtomicU32 = AtomicU32::new(0);
/// State of the interval generator (a 32-bit LCG).
static LCG: AtomicU32 = AtomicU32::new(0x2545_f491);

/// SysTick control and status, reload value and current value registers.
const SYST_CSR: usize = 0xE000_E010;
const SYST_RVR: usize = 0xE000_E014;
const SYST_CVR: usize = 0xE000_E018;
/// CSR: counter enabled, exception on wrap, processor clock.
const CSR_RUN: u32 = 0b111;

extern "C" {
    /// Start of `.text` (cortex-m-rt's `link.x`).
    static __stext: u32;
}

fn text_start() -> u32 {
    ptr::addr_of!(__stext) as u32
}

// The exception handler: on entry MSP points at the hardware-stacked frame (r0-r3, r12, lr,
// pc, xpsr, then the FP registers when they were live), so the interrupted address is the
// seventh word. It tail-calls `record` with it in r0; `record` returns through the
// EXC_RETURN value still in lr. cortex-m-rt's vector table takes this `SysTick` over its
// default (`PROVIDE(SysTick = DefaultHandler)`).
core::arch::global_asm!(
    ".section .text.SysTick,\"ax\",%progbits",
    ".global SysTick",
    ".type SysTick,%function",
    ".thumb_func",
    "SysTick:",
    "mrs r0, msp",
    "ldr r0, [r0, #24]",
    "b {record}",
    record = sym record,
);

/// Counts one sample at `pc` and sets the next interval.
extern "C" fn record(pc: u32) {
    let bin = (pc.wrapping_sub(text_start()) / 2) as usize;
    match BINS_COUNT.get(bin) {
        Some(b) => b.store(b.load(Relaxed).wrapping_add(1), Relaxed),
        None => OUTSIDE.store(OUTSIDE.load(Relaxed).wrapping_add(1), Relaxed),
    }
    SAMPLES.store(SAMPLES.load(Relaxed).wrapping_add(1), Relaxed);
    // Numerical Recipes' LCG; its top 10 bits pick the jitter. The reload takes effect at the
    // next wrap.
    let s = LCG
        .load(Relaxed)
        .wrapping_mul(1_664_525)
        .wrapping_add(1_013_904_223);
    LCG.store(s, Relaxed);
    let ticks = BASE_INTERVAL - JITTER / 2 + (s >> 22);
    // SAFETY: the SysTick reload register (24 bits; `ticks` < 2^12).
    unsafe { ptr::write_volatile(SYST_RVR as *mut u32, ticks) };
}

/// Starts (or resumes) sampling.
pub fn start() {
    // SAFETY: the SysTick registers: reload, current value (a write clears it), control.
    unsafe {
        // The first start: no interval yet. A resume carries on with the current one.
        if ptr::read_volatile(SYST_RVR as *const u32) == 0 {
            ptr::write_volatile(SYST_RVR as *mut u32, BASE_INTERVAL);
            ptr::write_volatile(SYST_CVR as *mut u32, 0);
        }
        ptr::write_volatile(SYST_CSR as *mut u32, CSR_RUN);
    }
}

/// Pauses sampling; the histogram keeps its counts.
pub fn stop() {
    // SAFETY: the SysTick control register.
    unsafe { ptr::write_volatile(SYST_CSR as *mut u32, 0) };
}

/// Writes the histogram of the run `name` as the case `track_NAME.pcs`: the `.text` start
/// address, then an (address, samples) pair per sampled halfword; and `track_NAME.samples`:
/// samples in all, samples outside `.text`, the mean interval in ticks. Clears the
/// histogram for the next run.
pub fn emit(out: &mut HexStream, name: &str) {
    let base = text_start();
    let case = |out: &mut HexStream, what: &[u8], suffix: &[u8]| {
        out.bytes(what);
        out.bytes(b"track_");
        out.bytes(name.as_bytes());
        out.bytes(suffix);
    };
    case(out, b"case ", b".pcs\n");
    out.value(base);
    let mut count = 1usize;
    for (i, b) in BINS_COUNT.iter().enumerate() {
        let n = b.swap(0, Relaxed);
        if n != 0 {
            out.value(base.wrapping_add(2 * i as u32));
            out.value(n);
            count += 2;
        }
    }
    case(out, b"end ", b".pcs ");
    out.decimal(count);
    out.bytes(b"\n");
    case(out, b"case ", b".samples\n");
    out.value(SAMPLES.swap(0, Relaxed));
    out.value(OUTSIDE.swap(0, Relaxed));
    out.value(BASE_INTERVAL);
    case(out, b"end ", b".samples 3\n");
}
