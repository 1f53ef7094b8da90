//! sdftrack in the browser: raw `extern "C"` exports over `sdftrack-core`.
//!
//! Built for wasm32-unknown-unknown it is `no_std` with a trapping panic handler; on the host
//! it builds as a plain rlib so the workspace compiles and tests everywhere.
#![cfg_attr(target_arch = "wasm32", no_std)]

#[cfg(target_arch = "wasm32")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    core::arch::wasm32::unreachable()
}
