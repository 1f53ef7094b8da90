//! Proves the decoder's public API and the tracker's `Tracker::new`/`init`/`step` (with the
//! f32 `Mlp`, the int8 `QMlp`, and the int8 model on the DSP kernels the tracker images run,
//! `sdftrack_firmware::dsp::Dsp`, at the default width and the device model's) have no
//! reachable panic path: this image links the
//! `panic-never` crate, whose panic handler is an undefined symbol, so any call to a panic
//! function that survives optimisation makes the link fail.
//!
//! Inputs come through volatile reads of statics, so the optimiser cannot see their lengths or
//! contents and cannot prove a bounds check away for these particular values; outputs go
//! through volatile writes, so no call is removed as dead code. The image is never meant to
//! run (it exits at once if it does).
#![no_std]
#![no_main]
// Volatile accesses need raw pointers: the only unsafe code of this image itself.
#![allow(unsafe_code)]

use panic_never as _;

use core::cell::RefCell;
use core::ptr;
use cortex_m::interrupt::{self, Mutex};
use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use sdftrack_core::geometry::{BoundingBox, Pose};
use sdftrack_core::model::{DefaultMlp, DeviceQMlp, SdfDecoder, SdfGrad, DEFAULT_LATENT};
use sdftrack_core::track::{EmbeddedTracker, FrameResult, Tracker, TrackerConfig};
use sdftrack_firmware::dsp::Dsp;
use sdftrack_firmware::model_cell::{with_model, with_qmodel};

/// The device model (its width's own code paths), loaded from [`BLOB`] on first use.
static DEVICE: Mutex<RefCell<Option<DeviceQMlp>>> = Mutex::new(RefCell::new(None));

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
/// A frame of tracker input (length hidden; any values, non-finite ones included).
static FRAME_BUF: [[f32; 3]; 32] = [[0.0; 3]; 32];
static FRAME: &[[f32; 3]] = &FRAME_BUF;
/// The first box and a detection (hidden: any sizes and poses).
static FIRST_BOX: BoundingBox = BoundingBox::new(Pose::new(0.0, 0.0, 0.0, 0.0), 4.0, 2.0, 1.5);
/// Whether the step gets the detection (hidden).
static WITH_DETECTION: bool = false;
/// The tracker's settings (hidden: every field, the solver and the switches included).
static CONFIG: TrackerConfig = TrackerConfig::fast();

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
    mlp.eval(&cb, points, vals.get_mut(..n).unwrap_or(&mut []));
    vals.iter().for_each(|&v| sink.f32(v));

    let mut grads = [SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    }; 16];
    let mut dz = [[0.0f32; DEFAULT_LATENT]; 16];
    mlp.eval_grad(
        &cb,
        points,
        grads.get_mut(..n).unwrap_or(&mut []),
        None,
        scratch,
    );
    mlp.eval_grad(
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

fn sink_frame(sink: &mut Sink, r: &FrameResult) {
    sink.f32(r.pose.x + r.pose.y + r.pose.z + r.pose.yaw + r.sdf_loss + r.chamfer_loss);
    sink.f32(r.bbox.l);
    sink.u32(
        u32::from(r.points_used)
            ^ r.points_in_crop
            ^ r.invalid_points
            ^ u32::from(r.iterations)
            ^ u32::from(r.shape_updated)
            ^ r.health as u32,
    );
}

/// `Tracker::new`, `init` and two `step`s (with and without a detection) on hidden inputs.
fn track<D: SdfDecoder<DEFAULT_LATENT>>(model: &D) {
    let mut sink = Sink { f: 0.0, u: 0 };
    let mut tracker: EmbeddedTracker<'_, D> = Tracker::new(model, hidden(&CONFIG));
    let first = hidden(&FIRST_BOX);
    let frame: &[[f32; 3]] = hidden(&FRAME);
    sink_frame(&mut sink, &tracker.init(&first, frame));
    let det = hidden(&FIRST_BOX);
    let detection = if hidden(&WITH_DETECTION) {
        Some(&det)
    } else {
        None
    };
    sink_frame(&mut sink, &tracker.step(frame, detection));
    sink_frame(&mut sink, &tracker.step(hidden(&FRAME), None));
    sink.f32(tracker.state().code.iter().sum());
    sink.u32(tracker.history().len() as u32);
}

#[entry]
fn main() -> ! {
    let ran = with_model(|mlp, scratch| {
        exercise(mlp, scratch);
        track(&*mlp);
    })
    .is_some()
        && with_qmodel(|q, _| {
            track(&*q);
            track(&Dsp(q));
        })
        .is_some()
        && interrupt::free(|cs| {
            let mut cell = DEVICE.borrow(cs).try_borrow_mut().ok()?;
            let q = cell.get_or_insert_with(DeviceQMlp::zeroed);
            let loaded = q.load_blob(hidden(&BLOB)).is_ok();
            track(&Dsp(&*q));
            Some(loaded)
        })
        .is_some();
    debug::exit(if ran {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}
