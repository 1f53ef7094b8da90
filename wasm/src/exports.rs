//! The tracking exports the page and the Node test call. All state lives in one module-wide
//! [`State`]; arrays are read through `(ptr, len)` into linear memory, valid until the next
//! call that changes them.
//!
//! ```js
//! const p = ex.sdftrack_alloc(bytes.length);
//! new Uint8Array(ex.memory.buffer, p, bytes.length).set(bytes);
//! const frames = ex.sdftrack_open(p, bytes.length);   // -1: read the error message
//! ex.sdftrack_free(p);
//! while (ex.sdftrack_step() >= 0) {
//!   const rec = new Float32Array(ex.memory.buffer, ex.sdftrack_frame_ptr(), ex.sdftrack_frame_len());
//!   // rec[1..5] = pose x, y, z, yaw; see session::field for the rest
//! }
//! const msg = readUtf8(ex.sdftrack_error_ptr(), ex.sdftrack_error_len());
//! ```
//!
//! Every call that can fail returns a negative number and leaves a one-line message (what
//! went wrong and where) behind [`sdftrack_error_ptr`]; nothing traps on bad input.

use crate::buffers;
use crate::model::{self, Models, Precision};
use crate::session::{field, preset, Session};
use crate::shape::Surface;
use std::sync::{Mutex, MutexGuard};

/// Everything the exports share.
#[derive(Debug)]
struct State {
    /// A model the user loaded (None: the embedded one).
    custom: Option<&'static Models>,
    preset: u32,
    precision: Precision,
    session: Option<Session>,
    error: String,
    info: String,
    shape: Surface,
}

static STATE: Mutex<State> = Mutex::new(State {
    custom: None,
    preset: 0,
    precision: Precision::F32,
    session: None,
    error: String::new(),
    info: String::new(),
    shape: Surface {
        points: Vec::new(),
        normals: Vec::new(),
    },
});

fn state() -> MutexGuard<'static, State> {
    // Poisoned only if an earlier call trapped; the state is still consistent enough to use.
    STATE.lock().unwrap_or_else(|e| e.into_inner())
}

impl State {
    fn models(&self) -> Result<&'static Models, String> {
        match self.custom {
            Some(m) => Ok(m),
            None => model::embedded(),
        }
    }

    /// Runs `f`; on error stores its message and returns -1, else its value.
    fn run(&mut self, f: impl FnOnce(&mut Self) -> Result<i32, String>) -> i32 {
        match f(self) {
            Ok(v) => {
                self.error.clear();
                v
            }
            Err(e) => {
                self.error = e;
                -1
            }
        }
    }

    fn restart(&mut self) -> Result<(), String> {
        let models = self.models()?;
        let (preset, precision) = (self.preset, self.precision);
        self.shape = Surface::default();
        if let Some(s) = self.session.as_mut() {
            s.restart(models, preset, precision)?;
        }
        Ok(())
    }

    fn session(&self) -> Result<&Session, String> {
        self.session
            .as_ref()
            .ok_or_else(|| "no tracklet open: open an MCAP file first".to_string())
    }
}

fn len_u32<T>(v: &[T]) -> u32 {
    u32::try_from(v.len()).unwrap_or(u32::MAX)
}

fn count_i32(n: usize) -> i32 {
    i32::try_from(n).unwrap_or(i32::MAX)
}

/// A buffer of `len` bytes for the caller to fill; its address (see [`crate::buffers`]).
#[no_mangle]
pub extern "C" fn sdftrack_alloc(len: u32) -> *mut u8 {
    buffers::alloc(len as usize)
}

/// Releases a buffer from [`sdftrack_alloc`]: 0, or -1 when `ptr` is not one.
#[no_mangle]
pub extern "C" fn sdftrack_free(ptr: *mut u8) -> i32 {
    if buffers::free(ptr) {
        0
    } else {
        state().error = format!("free: no buffer at address {}", ptr as usize);
        -1
    }
}

/// Tracks with the model blob (f32 or int8 format) in the buffer at `ptr` from now on; an
/// open tracklet starts over. 0, or -1 with a message. The model stays in memory for the
/// module's lifetime (the tracker borrows it).
#[no_mangle]
pub extern "C" fn sdftrack_load_model(ptr: *const u8, len: u32) -> i32 {
    let mut st = state();
    st.run(|st| {
        let models = buffers::with(ptr, len as usize, model::load)??;
        if models.f32.is_none() && st.precision == Precision::F32 {
            st.precision = Precision::Int8;
        }
        st.custom = Some(Box::leak(Box::new(models)));
        st.restart()?;
        Ok(0)
    })
}

/// Goes back to the embedded default model; an open tracklet starts over. 0, or -1.
#[no_mangle]
pub extern "C" fn sdftrack_use_embedded_model() -> i32 {
    let mut st = state();
    st.run(|st| {
        st.custom = None;
        st.restart()?;
        Ok(0)
    })
}

/// Chooses the preset (0 fast, 1 paper) and the decoder (0 f32, 1 int8); an open tracklet
/// starts over at frame 0. 0, or -1 with a message.
#[no_mangle]
pub extern "C" fn sdftrack_configure(preset_code: u32, precision: u32) -> i32 {
    let mut st = state();
    st.run(|st| {
        preset(preset_code)
            .ok_or_else(|| format!("unknown preset {preset_code} (0 fast, 1 paper)"))?;
        let p = Precision::from_code(precision)
            .ok_or_else(|| format!("unknown model form {precision} (0 f32, 1 int8)"))?;
        if p == Precision::F32 && st.models()?.f32.is_none() {
            return Err("the loaded model is an int8 blob: choose int8".into());
        }
        st.preset = preset_code;
        st.precision = p;
        st.restart()?;
        Ok(0)
    })
}

/// Opens the MCAP file in the buffer at `ptr` (`len` bytes) and prepares to track it from
/// frame 0 with the current model and settings. Returns the number of scans, or -1 with a
/// message (not an MCAP file, no point cloud, no first box, ...); the previous tracklet is
/// kept on error.
#[no_mangle]
pub extern "C" fn sdftrack_open(ptr: *const u8, len: u32) -> i32 {
    let mut st = state();
    st.run(|st| {
        let models = st.models()?;
        let (preset, precision) = (st.preset, st.precision);
        let session = buffers::with(ptr, len as usize, |b| {
            Session::open(b, models, preset, precision)
        })??;
        let n = session.frames();
        st.session = Some(session);
        st.shape = Surface::default();
        Ok(count_i32(n))
    })
}

/// Starts the open tracklet over at frame 0. 0, or -1.
#[no_mangle]
pub extern "C" fn sdftrack_restart() -> i32 {
    let mut st = state();
    st.run(|st| {
        st.session()?;
        st.restart()?;
        Ok(0)
    })
}

/// Scans in the open tracklet, or -1.
#[no_mangle]
pub extern "C" fn sdftrack_frame_count() -> i32 {
    let mut st = state();
    st.run(|st| Ok(count_i32(st.session()?.frames())))
}

/// The frame the next [`sdftrack_step`] tracks, or -1.
#[no_mangle]
pub extern "C" fn sdftrack_next_frame() -> i32 {
    let mut st = state();
    st.run(|st| Ok(count_i32(st.session()?.next_frame())))
}

/// Tracks the next frame (frame 0 starts the tracker from the first box); returns its index,
/// or -1 (no tracklet, or every frame tracked). The result is in the frame record.
#[no_mangle]
pub extern "C" fn sdftrack_step() -> i32 {
    let mut st = state();
    st.run(|st| {
        let s = st
            .session
            .as_mut()
            .ok_or("no tracklet open: open an MCAP file first")?;
        Ok(count_i32(s.step()?))
    })
}

/// Address of the last frame's record: [`sdftrack_frame_len`] f32 values laid out as in
/// `session::field` (null without a tracklet).
#[no_mangle]
pub extern "C" fn sdftrack_frame_ptr() -> *const f32 {
    state()
        .session
        .as_ref()
        .map_or(core::ptr::null(), |s| s.frame().as_ptr())
}

/// Values in a frame record.
#[no_mangle]
pub extern "C" fn sdftrack_frame_len() -> u32 {
    field::FRAME_LEN as u32
}

/// Address of the points the tracker used in the last frame (x, y, z f32 each, world frame).
#[no_mangle]
pub extern "C" fn sdftrack_object_points_ptr() -> *const f32 {
    state()
        .session
        .as_ref()
        .map_or(core::ptr::null(), |s| s.object_points().as_ptr().cast())
}

/// Number of points (not floats) behind [`sdftrack_object_points_ptr`].
#[no_mangle]
pub extern "C" fn sdftrack_object_points_len() -> u32 {
    state()
        .session
        .as_ref()
        .map_or(0, |s| len_u32(s.object_points()))
}

/// Address of scan `frame`'s points (x, y, z f32 each).
#[no_mangle]
pub extern "C" fn sdftrack_scan_points_ptr(frame: u32) -> *const f32 {
    state().session.as_ref().map_or(core::ptr::null(), |s| {
        s.scan_points(frame as usize).as_ptr().cast()
    })
}

/// Number of points in scan `frame` (0 when there is no such scan).
#[no_mangle]
pub extern "C" fn sdftrack_scan_points_len(frame: u32) -> u32 {
    state()
        .session
        .as_ref()
        .map_or(0, |s| len_u32(s.scan_points(frame as usize)))
}

/// Computes the current shape as surface points with normals (world frame) on a grid of `resolution`
/// cells along the box's longest side; returns the number of points, or -1.
#[no_mangle]
pub extern "C" fn sdftrack_shape(resolution: u32) -> i32 {
    let mut st = state();
    st.run(|st| {
        let surface = st.session()?.shape(resolution);
        let n = count_i32(surface.points.len());
        st.shape = surface;
        Ok(n)
    })
}

/// Address of the points of the last [`sdftrack_shape`] (x, y, z f32 each).
#[no_mangle]
pub extern "C" fn sdftrack_shape_ptr() -> *const f32 {
    state().shape.points.as_ptr().cast()
}

/// Address of the unit normals of the last [`sdftrack_shape`] (x, y, z f32 each, world frame).
#[no_mangle]
pub extern "C" fn sdftrack_shape_normals_ptr() -> *const f32 {
    state().shape.normals.as_ptr().cast()
}

/// Address of the last error message (UTF-8, not terminated).
#[no_mangle]
pub extern "C" fn sdftrack_error_ptr() -> *const u8 {
    state().error.as_ptr()
}

/// Length in bytes of the last error message (0 when the last call succeeded).
#[no_mangle]
pub extern "C" fn sdftrack_error_len() -> u32 {
    len_u32(state().error.as_bytes())
}

/// Writes a JSON description of the session (track id, frames, preset, model) and returns
/// its length; read it at [`sdftrack_info_ptr`].
#[no_mangle]
pub extern "C" fn sdftrack_info() -> u32 {
    let mut st = state();
    let models = st.models();
    let model = match models {
        Ok(m) => format!(
            "{{\"source\":\"{}\",\"crc\":\"{:08x}\",\"bytes\":{},\"f32\":{}}}",
            if st.custom.is_some() {
                "loaded"
            } else {
                "embedded"
            },
            m.crc,
            m.len,
            m.f32.is_some()
        ),
        Err(_) => "null".to_string(),
    };
    let (track, frames) = st.session.as_ref().map_or(("null".to_string(), 0), |s| {
        (format!("{:?}", s.track_id()), s.frames())
    });
    let preset_name = preset(st.preset).map_or("?", |(_, n)| n);
    st.info = format!(
        "{{\"track_id\":{track},\"frames\":{frames},\"preset\":\"{preset_name}\",\"precision\":\"{}\",\"model\":{model}}}",
        st.precision.name()
    );
    len_u32(st.info.as_bytes())
}

/// Address of the text written by [`sdftrack_info`].
#[no_mangle]
pub extern "C" fn sdftrack_info_ptr() -> *const u8 {
    state().info.as_ptr()
}
