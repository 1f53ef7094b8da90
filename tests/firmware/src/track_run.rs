//! The tracker images' main loop: tracks the embedded tracklet with an [`EmbeddedTracker`]
//! (256 points per frame, 1024 history voxels) and a preset (`fast`; the int8 image then
//! `embedded` as `track_int8_embedded`), and streams the results
//! over semihosting in the golden-stream format (`case`/`end` markers, 8-hex-digit values):
//!
//! - `track_NAME`: per frame, the pose (x, y, z, yaw as f32 bits), the points used and the
//!   iterations run: [`VALUES_PER_FRAME`] values; compared bit for bit with the host;
//! - `track_NAME.ticks`: per frame, timer ticks of `init` / `step` ([`crate::measure`]);
//! - `track_NAME.kernels`: timer ticks of one decoder call on `BLOCK` points: forward,
//!   backward (df/dp), backward with df/dz;
//! - with the `profile` feature, `track_NAME.pcs` and `track_NAME.samples`: the sampled
//!   addresses of `init` and `step` ([`crate::profile`]);
//! - `track_NAME.meta`: the stack high-water marks (bytes) of the start-up (model load,
//!   tracker construction) and of the tracking (painted afresh after start-up), the
//!   calibration loop's ticks for
//!   [`CALIBRATION_LOOPS`] iterations (2 instructions each), the DWT cycle counter over the
//!   same loop, and the number of frames.
//!
//! Frame 0 is `init` with the tracklet's first box, then `step(points, None)` per frame: the
//! host's loop (`sdftrack_log::pipeline::track_with`).

use crate::hex_stream::HexStream;
use crate::measure;
use crate::tracklet::{TrackletData, MAX_FRAME_POINTS};
use core::mem::MaybeUninit;
use sdftrack_core::geometry::BoundingBox;
use sdftrack_core::model::{SdfDecoder, SdfGrad, BLOCK};
use sdftrack_core::track::{EmbeddedTracker, FrameResult, Tracker, TrackerConfig};

/// Values per frame in the `track_NAME` case.
pub const VALUES_PER_FRAME: usize = 6;
/// Iterations of the calibration loop.
pub const CALIBRATION_LOOPS: u32 = 1_000_000;

/// A frame's points, decoded from the embedded tracklet.
pub type FrameBuffer = [[f32; 3]; MAX_FRAME_POINTS];

/// Where a tracker image keeps its state (`'static`, in `.bss`).
pub struct TrackerSlots<D: SdfDecoder<64> + 'static> {
    /// Room for the tracker (uninitialised statics are `.bss`; an `Option` would not be, as
    /// its `None` is a niche value inside the tracker's enums).
    pub tracker: &'static mut MaybeUninit<EmbeddedTracker<'static, D>>,
    /// The decoded frame.
    pub frame: &'static mut FrameBuffer,
}

fn open_case(out: &mut HexStream, name: &str, suffix: &str) {
    out.bytes(b"case track_");
    out.bytes(name.as_bytes());
    out.bytes(suffix.as_bytes());
    out.bytes(b"\n");
}

fn close_case(out: &mut HexStream, name: &str, suffix: &str, ok: bool, count: usize) {
    if !ok {
        out.bytes(b"error track_");
        out.bytes(name.as_bytes());
        out.bytes(suffix.as_bytes());
        out.bytes(b"\n");
    }
    out.bytes(b"end track_");
    out.bytes(name.as_bytes());
    out.bytes(suffix.as_bytes());
    out.bytes(b" ");
    out.decimal(count);
    out.bytes(b"\n");
}

fn emit_frame(out: &mut HexStream, r: &FrameResult) {
    let p = r.pose;
    for v in [p.x, p.y, p.z, p.yaw] {
        out.value(v.to_bits());
    }
    out.value(u32::from(r.points_used));
    out.value(u32::from(r.iterations));
}

// Not inlined, so the by-value tracker built here (and moved into its static) lives in this
// frame only, not in the caller's frame for the whole run.
#[inline(never)]
fn build_tracker<'s, D: SdfDecoder<64> + 'static>(
    slot: &'s mut MaybeUninit<EmbeddedTracker<'static, D>>,
    model: &'static D,
    config: TrackerConfig,
) -> &'s mut EmbeddedTracker<'static, D> {
    slot.write(Tracker::new(model, config))
}

// Not inlined, so the stack measured is the tracker's own and not mixed into the caller's.
#[inline(never)]
fn init<D: SdfDecoder<64> + 'static>(
    tracker: &mut EmbeddedTracker<'static, D>,
    first: &BoundingBox,
    points: &[[f32; 3]],
) -> FrameResult {
    tracker.init(first, points)
}

#[inline(never)]
fn step<D: SdfDecoder<64> + 'static>(
    tracker: &mut EmbeddedTracker<'static, D>,
    points: &[[f32; 3]],
) -> FrameResult {
    tracker.step(points, None)
}

/// Timer ticks of a tracker call; with the `profile` feature, the call is also sampled
/// ([`crate::profile`]).
fn timed<R>(f: impl FnOnce() -> R) -> (R, u32) {
    #[cfg(feature = "profile")]
    crate::profile::start();
    let r = measure::ticks(f);
    #[cfg(feature = "profile")]
    crate::profile::stop();
    r
}

/// Timer ticks of one decoder call on [`BLOCK`] points at the mean code: forward, backward
/// (df/dp), backward with df/dz; the cost of a point pass, to explain the per-frame count.
#[inline(never)]
fn kernel_ticks<D: SdfDecoder<64>>(model: &D) -> [u32; 3] {
    let prepared = model.prepare(&model.mean_code());
    let mut points = [[0.0f32; 3]; BLOCK];
    for (i, p) in points.iter_mut().enumerate() {
        let t = i as f32 / BLOCK as f32;
        *p = [0.5 * t - 0.25, 0.3 - 0.4 * t, 0.1 * t];
    }
    let mut vals = [0.0f32; BLOCK];
    let mut grads = [SdfGrad {
        sdf: 0.0,
        dp: [0.0; 3],
    }; BLOCK];
    let mut dz = [[0.0f32; 64]; BLOCK];
    let mut scratch = D::new_scratch();
    let (_, fwd) = measure::ticks(|| model.eval(&prepared, &points, &mut vals));
    let (_, bwd) =
        measure::ticks(|| model.eval_grad(&prepared, &points, &mut grads, None, &mut scratch));
    let (_, bwd_dz) = measure::ticks(|| {
        model.eval_grad(&prepared, &points, &mut grads, Some(&mut dz), &mut scratch)
    });
    // Keep the results alive.
    core::hint::black_box((&vals, &grads, &dz));
    [fwd, bwd, bwd_dz]
}

/// Tracks `data` with `model` and `config`; `true` when every frame ran and every write
/// succeeded, `false` on any failure (reported in the stream where possible). The slots may
/// serve several runs in turn (each builds its tracker afresh).
pub fn track_main<D: SdfDecoder<64> + 'static>(
    name: &str,
    config: TrackerConfig,
    model: Option<&'static D>,
    data: &'static [u8],
    slots: Option<&mut TrackerSlots<D>>,
) -> bool {
    let Ok(mut out) = HexStream::open() else {
        return false;
    };
    measure::start_timer();
    let mut ticks = [0u32; 64];
    let mut frames = 0usize;
    let mut ok = true;
    let mut setup_stack = 0usize;
    open_case(&mut out, name, "");
    let mut count = 0usize;
    match (model, TrackletData::parse(data), slots) {
        (Some(model), Ok(t), Some(slots)) => {
            let tracker = build_tracker(&mut *slots.tracker, model, config);
            // What start-up took (the model load and the tracker built by value, then moved
            // into its static), then a fresh paint for the tracking alone.
            setup_stack = measure::stack_used();
            measure::paint_stack();
            for i in 0..t.frames() {
                let Ok(points) = t.frame_into(i, &mut *slots.frame) else {
                    ok = false;
                    break;
                };
                let (r, dt) = if i == 0 {
                    let first = t.first_box();
                    timed(|| init(tracker, &first, points))
                } else {
                    timed(|| step(tracker, points))
                };
                emit_frame(&mut out, &r);
                count += VALUES_PER_FRAME;
                if let Some(slot) = ticks.get_mut(i) {
                    *slot = dt;
                }
                frames += 1;
            }
        }
        _ => ok = false,
    }
    close_case(&mut out, name, "", ok, count);

    open_case(&mut out, name, ".ticks");
    ticks.iter().take(frames).for_each(|&t| out.value(t));
    close_case(&mut out, name, ".ticks", true, frames.min(ticks.len()));

    open_case(&mut out, name, ".meta");
    let calib = measure::calibrate(CALIBRATION_LOOPS);
    let dwt = measure::dwt_cycles(CALIBRATION_LOOPS);
    let stack = measure::stack_used();
    for v in [setup_stack as u32, stack as u32, calib, dwt, frames as u32] {
        out.value(v);
    }
    close_case(&mut out, name, ".meta", true, 5);

    #[cfg(feature = "profile")]
    crate::profile::emit(&mut out, name);

    // After the stack measurement: the kernel timings put a scratch on the stack.
    open_case(&mut out, name, ".kernels");
    let kernels = model.map(|m| kernel_ticks(m));
    kernels.iter().flatten().for_each(|&v| out.value(v));
    close_case(
        &mut out,
        name,
        ".kernels",
        kernels.is_some(),
        kernels.map_or(0, |k| k.len()),
    );
    out.finish().is_ok() && ok
}
