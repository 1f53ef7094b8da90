//! The golden image of the `int8` case: runs it and streams its values over semihosting
//! (see [`sdftrack_firmware::golden_run`]).
#![no_std]
#![no_main]

use cortex_m_rt::entry;

#[entry]
fn main() -> ! {
    sdftrack_firmware::golden_run::golden_main(&[sdftrack_firmware::cases::INT8])
}

sdftrack_firmware::report_panics!();
