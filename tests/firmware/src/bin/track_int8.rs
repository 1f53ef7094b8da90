//! The tracker image with the int8 decoder: the host-quantised model is embedded as a blob
//! and parsed with `QMlp::load_blob` into a static at start-up, and runs on the DSP kernels
//! ([`sdftrack_firmware::dsp`]); see
//! [`sdftrack_firmware::track_run`] for what it runs and prints: the `fast` preset, then the
//! `embedded` preset (`track_int8_embedded`).
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use cortex_m_rt::entry;
use sdftrack_core::model::DefaultQMlp;
use sdftrack_core::track::{EmbeddedTracker, TrackerConfig};
use sdftrack_firmware::dsp::{self, Dsp};
use sdftrack_firmware::take_once::TakeOnce;
use sdftrack_firmware::track_run::{track_main, FrameBuffer, TrackerSlots};
use sdftrack_firmware::tracklet::MAX_FRAME_POINTS;
use sdftrack_firmware::{data, exit::exit, measure};

/// The int8 model (68 KB of RAM), loaded from [`data::MODEL_INT8`]. Initialised at build
/// time (`.data`: 68 KB of flash for the initial image) rather than built by value on the
/// stack at start-up, which would take 68-136 KB of stack.
static MODEL: TakeOnce<DefaultQMlp> = TakeOnce::new(DefaultQMlp::zeroed());
/// The model with the DSP kernels ([`Dsp`]), what the tracker runs.
static DECODER: TakeOnce<Option<Dsp<'static>>> = TakeOnce::new(None);
static TRACKER: TakeOnce<MaybeUninit<EmbeddedTracker<'static, Dsp<'static>>>> =
    TakeOnce::new(MaybeUninit::uninit());
static FRAME: TakeOnce<FrameBuffer> = TakeOnce::new([[0.0; 3]; MAX_FRAME_POINTS]);

#[entry]
fn main() -> ! {
    measure::paint_stack();
    let model = load_model();
    let mut slots = match (TRACKER.take(), FRAME.take()) {
        (Some(tracker), Some(frame)) => Some(TrackerSlots { tracker, frame }),
        _ => None,
    };
    let (fast, embedded) = (TrackerConfig::fast(), TrackerConfig::embedded());
    let fast_ok = track_main("int8", fast, model, data::TRACKLET, slots.as_mut());
    // The second run's start-up stack is its own (the first run's kernel timings are not).
    measure::paint_stack();
    let embedded_ok = track_main(
        "int8_embedded",
        embedded,
        model,
        data::TRACKLET,
        slots.as_mut(),
    );
    exit(fast_ok && embedded_ok)
}

/// The int8 model from its blob, with the DSP kernels; `None` if the blob is rejected.
fn load_model() -> Option<&'static Dsp<'static>> {
    dsp::load(MODEL.take(), DECODER.take(), data::MODEL_INT8)
}

sdftrack_firmware::report_panics!();
