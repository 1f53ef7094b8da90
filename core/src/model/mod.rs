//! The shape model: the DeepSDF decoder (f32 reference and quantised [`quant`] forms) and
//! its blob format.

mod blob;
mod decoder;
mod mlp;
pub mod quant;

pub use blob::{BlobHeader, ModelError, FORMAT_F32, HEADER_LEN, MAGIC, VERSION};
pub use decoder::SdfDecoder;
pub use mlp::{
    dense_block, live_inputs, live_rows, transposed_block, CodeBias, F32Kernels, Lanes, Mlp,
    Scratch, SdfGrad, Tiled, BLOCK, LAYERS, SKIP_OFF_UNITS, TILE, WIDE_TILE,
};

/// Latent code size of the default model.
pub const DEFAULT_LATENT: usize = 64;
/// Hidden width of the default model.
pub const DEFAULT_HIDDEN: usize = 128;

/// The decoder at the default dims.
pub type DefaultMlp = Mlp<DEFAULT_LATENT, DEFAULT_HIDDEN>;

/// The quantised decoder at the default dims.
pub type DefaultQMlp = quant::QMlp<DEFAULT_LATENT, DEFAULT_HIDDEN>;

/// Hidden width of the device model: a seventh of the default model's multiply-adds a point,
/// for the microcontroller (`docs/performance.md`, "A decoder for the device").
pub const DEVICE_HIDDEN: usize = 48;

/// The device model's f32 form (the default latent size, [`DEVICE_HIDDEN`] wide).
pub type DeviceMlp = Mlp<DEFAULT_LATENT, DEVICE_HIDDEN>;

/// The device model's int8 form, what the microcontroller's `embedded` image tracks with.
pub type DeviceQMlp = quant::QMlp<DEFAULT_LATENT, DEVICE_HIDDEN>;

#[cfg(test)]
mod tests;
