//! Runs every golden case and streams the values to the host over semihosting.
//!
//! Output: for each case, `case NAME`, one 8-hex-digit line per value, `end NAME COUNT`.
//! Exit status (through semihosting) 0 when every case ran and every write succeeded.
#![no_std]
#![no_main]

use core::panic::PanicInfo;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use sdftrack_firmware::{cases::CASES, hex_stream::HexStream};

#[entry]
fn main() -> ! {
    let status = if run() {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    };
    debug::exit(status);
    // Only reached when no debugger handles the exit call.
    loop {
        cortex_m::asm::wfi();
    }
}

fn run() -> bool {
    let Ok(mut out) = HexStream::open() else {
        return false;
    };
    let mut ok = true;
    for (name, case) in CASES {
        out.bytes(b"case ");
        out.bytes(name.as_bytes());
        out.bytes(b"\n");
        let mut count = 0usize;
        let result = case(&mut |v| {
            out.value(v);
            count += 1;
        });
        if result.is_err() {
            out.bytes(b"error ");
            out.bytes(name.as_bytes());
            out.bytes(b"\n");
            ok = false;
        }
        out.bytes(b"end ");
        out.bytes(name.as_bytes());
        out.bytes(b" ");
        out.decimal(count);
        out.bytes(b"\n");
    }
    out.finish().is_ok() && ok
}

/// A panic here is a bug in the core (its API has no panic path); report it and fail.
#[panic_handler]
fn panic(info: &PanicInfo) -> ! {
    hprintln!("panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
