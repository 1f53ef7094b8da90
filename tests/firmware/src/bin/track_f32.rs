//! The tracker image with the f32 decoder: the model is a `static` in flash (`.rodata`),
//! generated at build time from the model file; see [`sdftrack_firmware::track_run`] for
//! what it runs and prints.
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use cortex_m_rt::entry;
use sdftrack_core::model::DefaultMlp;
use sdftrack_core::track::{EmbeddedTracker, TrackerConfig};
use sdftrack_firmware::take_once::TakeOnce;
use sdftrack_firmware::track_run::{track_main, FrameBuffer, TrackerSlots};
use sdftrack_firmware::tracklet::MAX_FRAME_POINTS;
use sdftrack_firmware::{data, exit::exit, measure};

// `MODEL_F32: Option<&'static DefaultMlp>`, written by build.rs from the f32 model blob.
include!(concat!(env!("OUT_DIR"), "/model_f32.rs"));

static TRACKER: TakeOnce<MaybeUninit<EmbeddedTracker<'static, DefaultMlp>>> =
    TakeOnce::new(MaybeUninit::uninit());
static FRAME: TakeOnce<FrameBuffer> = TakeOnce::new([[0.0; 3]; MAX_FRAME_POINTS]);

#[entry]
fn main() -> ! {
    measure::paint_stack();
    let mut slots = match (TRACKER.take(), FRAME.take()) {
        (Some(tracker), Some(frame)) => Some(TrackerSlots { tracker, frame }),
        _ => None,
    };
    let fast = TrackerConfig::fast();
    exit(track_main(
        "f32",
        fast,
        MODEL_F32,
        data::TRACKLET,
        slots.as_mut(),
    ))
}

sdftrack_firmware::report_panics!();
