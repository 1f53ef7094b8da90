//! Proves the decoder's public API has no reachable panic path: this image links the
//! `panic-never` crate, whose panic handler is an undefined symbol, so any call to a panic
//! function that survives optimisation makes the link fail.
//!
//! Inputs come through volatile reads of statics, so the optimiser cannot see their lengths or
//! contents and cannot prove a bounds check away for these particular values; outputs go
//! through volatile writes, so no call is removed as dead code. The image is never meant to
//! run (it exits at once if it does).
#![no_std]
#![no_main]
// Volatile accesses need raw pointers; they are the only unsafe code in the firmware.
#![allow(unsafe_code)]

use panic_never as _;

use core::cell::RefCell;
use core::ptr;
use cortex_m::interrupt::{self, Mutex};
use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use sdftrack_core::model::{DefaultMlp, SdfGrad, DEFAULT_LATENT};
use sdftrack_firmware::model_cell::with_model;

/// Bytes standing in for a model blob read from storage.
static BLOB_BYTES: [u8; 64] = [0; 64];
/// Where the blob is, as the image sees it: read volatile, so its length is unknown.
static BLOB: &[u8] = &BLOB_BYTES;
/// Encode target: room for a whole blob, so the success path is reachable too.
static ENCODE_BUF: Mutex<RefCell<[u8; DefaultMlp::BLOB_LEN]>> =
    Mutex::new(RefCell::new([0; DefaultMlp::BLOB_LEN]));
/// How much of it the caller offers (hidden: anything up to a whole blob).
static ENCODE_LEN: usize = DefaultMlp::BLOB_LEN;
/// Points of a query (length hidden).
static POINT_BUF: [[f32; 3]; 16] = [[0.0; 3]; 16];
static POINTS: &[[f32; 3]] = &POINT_BUF;
/// A code.
static CODE: [f32; DEFAULT_LATENT] = [0.0; DEFAULT_LATENT];
/// How many outputs the caller asks for (hidden, so it can differ from the points' count).
static N_OUT: usize = 16;

fn hidden<T: Copy>(v: &T) -> T {
    // SAFETY: `v` is a valid, aligned reference to an initialised `T`.
    unsafe { ptr::read_volatile(v) }
}

/// Where results go: volatile writes the optimiser must perform, so no call above them is
/// dead code.
struct Sink {
    f: f32,
    u: u32,
}

impl Sink {
    fn f32(&mut self, v: f32) {
        // SAFETY: `&mut self.f` is a valid, aligned, exclusive reference.
        unsafe { ptr::write_volatile(&mut self.f, v) }
    }

    fn u32(&mut self, v: u32) {
        // SAFETY: as in `f32`.
        unsafe { ptr::write_volatile(&mut self.u, v) }
    }
}

fn exercise(mlp: &mut DefaultMlp, scratch: &mut sdftrack_core::model::Scratch<128>) {
    let mut sink = Sink { f: 0.0, u: 0 };
    // Blob parsing: every error path, and the load itself.
    let blob: &[u8] = hidden(&BLOB);
    match mlp.load_blob(blob) {
        Ok(()) => sink.u32(0),
        Err(e) => sink.u32(match e {
            sdftrack_core::model::ModelError::Truncated { needed, .. } => needed as u32,
            _ => 1,
        }),
    }
    interrupt::free(|cs| {
        if let Ok(mut buf) = ENCODE_BUF.borrow(cs).try_borrow_mut() {
            let len = hidden(&ENCODE_LEN);
            if let Some(enc) = buf.get_mut(..len) {
                match mlp.encode_blob(enc) {
                    Ok(n) => sink.u32(n as u32),
                    Err(_) => sink.u32(2),
                }
                sink.u32(u32::from(enc.first().copied().unwrap_or(0)));
            }
        }
    });

    // Decoder calls on inputs of unknown length.
    let z = hidden(&CODE);
    let cb = mlp.code_bias(&z);
    let points: &[[f32; 3]] = hidden(&POINTS);
    let n = hidden(&N_OUT).min(16);
    let mut vals = [0.0f32; 16];
    mlp.forward(&cb, points, vals.get_mut(..n).unwrap_or(&mut []));
    vals.iter().for_each(|&v| sink.f32(v));

    let mut grads = [SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    }; 16];
    let mut dz = [[0.0f32; DEFAULT_LATENT]; 16];
    mlp.backward(
        &cb,
        points,
        grads.get_mut(..n).unwrap_or(&mut []),
        None,
        scratch,
    );
    mlp.backward(
        &cb,
        points,
        &mut grads,
        Some(dz.get_mut(..n).unwrap_or(&mut [])),
        scratch,
    );
    grads
        .iter()
        .for_each(|g| sink.f32(g.sdf + g.dp[0] + g.dp[1] + g.dp[2]));
    dz.iter().flatten().for_each(|&v| sink.f32(v));

    let p = points.first().copied().unwrap_or([0.0; 3]);
    sink.f32(mlp.sdf(&cb, p));
    let mut dz1 = [0.0f32; DEFAULT_LATENT];
    let g = mlp.sdf_grad(&cb, p, Some(&mut dz1), scratch);
    sink.f32(g.sdf + dz1[DEFAULT_LATENT - 1]);
}

#[entry]
fn main() -> ! {
    let ran = with_model(exercise).is_some();
    debug::exit(if ran {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}
