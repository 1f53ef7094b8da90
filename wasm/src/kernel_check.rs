//! A self-check of the browser build's integer kernels: the wasm SIMD products and
//! requantisation of `sdftrack_log::accel` against the core's portable kernels, on the random
//! and extreme operands of `sdftrack_log::accel::int_check` (the cases the host's unit tests
//! run on its AVX2 and SSE2 kernels).
//!
//! ```js
//! const differ = ex.sdftrack_check_int_kernels(); // -1: this build has no simd128 kernels
//! ```
//!
//! Built only with the `kernel-check` feature, so the page does not ship it: the Node tests
//! build such a module with the page's flags and call it (`tests/web/node_track.test.mjs`).

/// Values that differ between the simd128 and the portable kernels over every case (0 when
/// they agree bit for bit), or -1 when the module was built without `simd128`.
#[no_mangle]
pub extern "C" fn sdftrack_check_int_kernels() -> i32 {
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    {
        use sdftrack_log::accel::{int_check::int_kernel_mismatches, BaselineInt};
        let differ: usize = int_kernel_mismatches(&BaselineInt)
            .iter()
            .map(|(_, n)| n)
            .sum();
        i32::try_from(differ).unwrap_or(i32::MAX)
    }
    #[cfg(not(all(target_arch = "wasm32", target_feature = "simd128")))]
    {
        -1
    }
}
