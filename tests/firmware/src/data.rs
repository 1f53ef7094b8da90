//! The tracker images' embedded inputs, copied into `OUT_DIR` by `build.rs` from the folder
//! named by `SDFTRACK_FIRMWARE_DATA` (which `cargo xtask cross` fills): empty when the image
//! is built without it, and the images then fail with a `Missing` data error.

/// The cropped tracklet (`SDTK`, see [`crate::tracklet`]).
pub static TRACKLET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/tracklet.sdtk"));

/// The int8 model blob, quantised on the host from the f32 model.
pub static MODEL_INT8: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/model_int8.sdfm"));

/// The int8 device model blob (`core/models/device_int8.sdfm`, `DEVICE_HIDDEN` wide).
pub static MODEL_DEVICE: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/model_device.sdfm"));
