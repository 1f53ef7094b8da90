//! Golden-vector exports: run a named case, then read its values from linear memory.
//!
//! ```js
//! const n = ex.sdftrack_golden_case_count();          // cases, by index
//! const name = readUtf8(ex.sdftrack_golden_case_name_ptr(i), ex.sdftrack_golden_case_name_len(i));
//! const len = ex.sdftrack_golden_run(i);              // values produced, -1 if no such case
//! const values = new Uint32Array(ex.memory.buffer, ex.sdftrack_golden_values_ptr(), len);
//! ```

use sdftrack_core::golden;
use sdftrack_core::model::quant::QScratch;
use sdftrack_core::model::{DefaultMlp, DefaultQMlp, Scratch};
use std::sync::Mutex;

/// A named golden case: every output value as u32 bits, in the case's order.
pub type CaseFn = fn() -> Vec<u32>;

/// Every golden case, by name (the same names the firmware and `cargo xtask cross` use).
pub const CASES: &[(&str, CaseFn)] = &[("f32", f32_case), ("int8", int8_case)];

/// The f32 decoder: values, df/dp and df/dz of the seeded golden model.
pub fn f32_case() -> Vec<u32> {
    let mut mlp = Box::new(DefaultMlp::zeroed());
    golden::golden_model(&mut mlp);
    let mut scratch = Box::new(Scratch::new());
    let mut out = Vec::with_capacity(golden::TOTAL_VALUES);
    golden::run_f32(&mlp, &mut scratch, |v| out.push(v));
    out
}

/// The int8 decoder: the golden f32 model quantised by the core's routine, same outputs.
pub fn int8_case() -> Vec<u32> {
    let mut mlp = Box::new(DefaultMlp::zeroed());
    golden::golden_model(&mut mlp);
    let mut q = Box::new(DefaultQMlp::zeroed());
    golden::golden_qmodel(&mlp, &mut q);
    let mut scratch = Box::new(QScratch::new());
    let mut out = Vec::with_capacity(golden::TOTAL_VALUES);
    golden::run_int8(&q, &mut scratch, |v| out.push(v));
    out
}

/// The values of the last case run.
static VALUES: Mutex<Vec<u32>> = Mutex::new(Vec::new());

fn values() -> std::sync::MutexGuard<'static, Vec<u32>> {
    // A poisoned lock only means an earlier call panicked (and trapped); the data is plain.
    VALUES.lock().unwrap_or_else(|e| e.into_inner())
}

/// Number of golden cases.
#[no_mangle]
pub extern "C" fn sdftrack_golden_case_count() -> u32 {
    CASES.len() as u32
}

/// Address of case `index`'s name (UTF-8, not terminated); null when there is no such case.
#[no_mangle]
pub extern "C" fn sdftrack_golden_case_name_ptr(index: u32) -> *const u8 {
    CASES
        .get(index as usize)
        .map_or(core::ptr::null(), |(name, _)| name.as_ptr())
}

/// Length in bytes of case `index`'s name; 0 when there is no such case.
#[no_mangle]
pub extern "C" fn sdftrack_golden_case_name_len(index: u32) -> u32 {
    CASES
        .get(index as usize)
        .map_or(0, |(name, _)| name.len() as u32)
}

/// Runs case `index` into the values buffer; returns how many values it produced, or -1 when
/// there is no such case (the buffer is then left as it was).
#[no_mangle]
pub extern "C" fn sdftrack_golden_run(index: u32) -> i32 {
    let Some((_, case)) = CASES.get(index as usize) else {
        return -1;
    };
    let out = case();
    let n = i32::try_from(out.len()).unwrap_or(i32::MAX);
    *values() = out;
    n
}

/// Address of the values buffer (u32 words), valid until the next [`sdftrack_golden_run`].
#[no_mangle]
pub extern "C" fn sdftrack_golden_values_ptr() -> *const u32 {
    values().as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_fills_the_buffer_and_rejects_unknown_cases() {
        assert_eq!(sdftrack_golden_case_count() as usize, CASES.len());
        assert_eq!(sdftrack_golden_case_name_len(0), 3);
        assert!(sdftrack_golden_case_name_ptr(99).is_null());
        assert_eq!(sdftrack_golden_run(99), -1);
        let n = sdftrack_golden_run(0);
        assert_eq!(n as usize, golden::TOTAL_VALUES);
        let v = values();
        assert_eq!(v.len(), golden::TOTAL_VALUES);
        // Not all zeros: the case ran on the random model.
        assert!(v.iter().filter(|&&x| x != 0).count() > golden::TOTAL_VALUES / 2);
    }
}
