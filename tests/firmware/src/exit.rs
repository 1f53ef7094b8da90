//! Ending a run: the semihosting exit call with a status, and the panic handler of the
//! images that run (the panic-never image has none).

use cortex_m_semihosting::debug;

/// Exits QEMU through semihosting with status 0 (`ok`) or 1.
pub fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Only reached when no debugger handles the exit call.
    loop {
        cortex_m::asm::wfi();
    }
}

/// Defines the `#[panic_handler]` of an image that runs: a panic there is a bug in the core
/// (its API has no panic path), so it is reported on the host's stderr and the run fails.
#[macro_export]
macro_rules! report_panics {
    () => {
        #[panic_handler]
        fn panic(info: &core::panic::PanicInfo) -> ! {
            cortex_m_semihosting::heprintln!("panic: {}", info);
            $crate::exit::exit(false)
        }
    };
}
