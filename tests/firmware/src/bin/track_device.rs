//! The tracker image with the device model: the int8 decoder `DEVICE_HIDDEN` wide (a
//! seventh of the default model's multiply-adds a point), embedded as a blob and parsed with
//! `QMlp::load_blob` into a static at start-up, on the DSP kernels
//! ([`sdftrack_firmware::dsp`]). It runs the `embedded` preset (`track_device_embedded`);
//! see [`sdftrack_firmware::track_run`] for what it prints.
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use cortex_m_rt::entry;
use sdftrack_core::model::{DeviceQMlp, DEVICE_HIDDEN};
use sdftrack_core::track::{EmbeddedTracker, TrackerConfig};
use sdftrack_firmware::dsp::{self, Dsp};
use sdftrack_firmware::take_once::TakeOnce;
use sdftrack_firmware::track_run::{track_main, FrameBuffer, TrackerSlots};
use sdftrack_firmware::tracklet::MAX_FRAME_POINTS;
use sdftrack_firmware::{data, exit::exit, measure};

/// The decoder the tracker runs.
type Decoder = Dsp<'static, DEVICE_HIDDEN>;

/// The device model (15 KB of RAM), loaded from [`data::MODEL_DEVICE`]; initialised at build
/// time as the int8 image's model is.
static MODEL: TakeOnce<DeviceQMlp> = TakeOnce::new(DeviceQMlp::zeroed());
/// The model with the DSP kernels.
static DECODER: TakeOnce<Option<Decoder>> = TakeOnce::new(None);
static TRACKER: TakeOnce<MaybeUninit<EmbeddedTracker<'static, Decoder>>> =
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
    let ok = track_main(
        "device_embedded",
        TrackerConfig::embedded(),
        model,
        data::TRACKLET,
        slots.as_mut(),
    );
    exit(ok)
}

/// The device model from its blob, with the DSP kernels; `None` if the blob is rejected.
fn load_model() -> Option<&'static Decoder> {
    dsp::load(MODEL.take(), DECODER.take(), data::MODEL_DEVICE)
}

sdftrack_firmware::report_panics!();
