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

#[cfg(test)]
mod tests;
