//! The decoders the page can track with: the embedded default model (f32, and int8 quantised
//! from it in the module) or a model blob the user gives.

use sdftrack_core::crc32::crc32;
use sdftrack_core::model::quant::{SeededCalibration, FORMAT_INT8};
use sdftrack_core::model::{BlobHeader, DefaultMlp, DefaultQMlp, FORMAT_F32};
use sdftrack_log::accel::{HostDecoder, Wide};
use std::sync::OnceLock;

/// The default model (`core/models/default.sdfm`), embedded once, by the log crate.
pub use sdftrack_log::model_io::DEFAULT_MODEL as EMBEDDED;

/// The default model's int8 form, made by `sdftrack quantize` (GPTQ rounding; see
/// `core/models/README.md`), embedded once, by the log crate.
pub use sdftrack_log::model_io::DEFAULT_QMODEL as EMBEDDED_INT8;
/// The calibration of an f32 blob the user gives: the mean code and 15 seeded codes 0.3
/// around it, 128 points each in a cube of half-width 0.7 (model units; the object's
/// half-extent is 0.44, the tracker's crop reaches 1.5 times that), ranges with 4x headroom
/// (as core's golden int8 model).
pub const CALIBRATION: SeededCalibration = SeededCalibration {
    seed: 0x5EB_0C41,
    codes: 16,
    points: 128,
    code_sigma: 0.3,
    extent: 0.7,
    headroom: 4.0,
};

/// Which number format to track with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    /// The f32 decoder.
    F32,
    /// The int8 decoder ([`DefaultQMlp`]).
    Int8,
}

impl Precision {
    /// From the export's code: 0 f32, 1 int8.
    pub fn from_code(c: u32) -> Option<Self> {
        match c {
            0 => Some(Self::F32),
            1 => Some(Self::Int8),
            _ => None,
        }
    }

    /// "f32" or "int8".
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::Int8 => "int8",
        }
    }
}

/// A loaded model in the forms available: an f32 blob gives both (int8 by [`quantize`]), an
/// int8 blob gives int8 only.
#[derive(Debug)]
pub struct Models {
    /// The f32 decoder, when the blob was f32.
    pub f32: Option<Box<DefaultMlp>>,
    /// The int8 decoder (leaked: a model lives as long as the page, and the tracker borrows it
    /// through `int8_kernels`).
    pub int8: &'static DefaultQMlp,
    /// The int8 decoder on the page's fastest kernels (wasm SIMD where the build enables it;
    /// the same bits).
    pub int8_kernels: Wide<'static, DefaultQMlp>,
    /// CRC-32 of the whole blob (shown by the page to name the model).
    pub crc: u32,
    /// Blob length in bytes.
    pub len: usize,
}

/// Quantises `mlp` into `q`, for an f32 blob the user gives: calibration over seeded codes
/// around the mean code and points in the model cube, weights rounded to nearest. The
/// shipped int8 model is better (GPTQ rounding; `sdftrack quantize`, seconds of native time
/// that the page should not spend): load a blob written by `sdftrack quantize` to get that
/// for another model. Deterministic, so the native reference of the tests builds the same
/// int8 model.
pub fn quantize(mlp: &DefaultMlp, q: &mut DefaultQMlp) {
    CALIBRATION.quantize(mlp, q);
}

/// Parses a model blob (f32 or int8 format).
pub fn load(bytes: &[u8]) -> Result<Models, String> {
    let header = BlobHeader::parse(bytes).map_err(|e| format!("model: {e}"))?;
    let mut int8 = Box::new(DefaultQMlp::zeroed());
    let f32 = match header.format {
        FORMAT_F32 => {
            let mut m = Box::new(DefaultMlp::zeroed());
            m.load_blob(bytes).map_err(|e| format!("model: {e}"))?;
            quantize(&m, &mut int8);
            Some(m)
        }
        FORMAT_INT8 => {
            int8.load_blob(bytes).map_err(|e| format!("model: {e}"))?;
            None
        }
        other => return Err(format!("model: unknown number format {other}")),
    };
    let int8: &'static DefaultQMlp = Box::leak(int8);
    Ok(Models {
        f32,
        int8,
        int8_kernels: int8.wide(),
        crc: crc32(bytes),
        len: bytes.len(),
    })
}

/// The embedded default model and its shipped int8 form.
fn load_embedded() -> Result<Models, String> {
    let mut f32 = Box::new(DefaultMlp::zeroed());
    f32.load_blob(EMBEDDED)
        .map_err(|e| format!("embedded model: {e}"))?;
    let mut int8 = Box::new(DefaultQMlp::zeroed());
    int8.load_blob(EMBEDDED_INT8)
        .map_err(|e| format!("embedded int8 model: {e}"))?;
    let int8: &'static DefaultQMlp = Box::leak(int8);
    Ok(Models {
        f32: Some(f32),
        int8,
        int8_kernels: int8.wide(),
        crc: crc32(EMBEDDED),
        len: EMBEDDED.len(),
    })
}

/// The embedded default model, parsed once.
pub fn embedded() -> Result<&'static Models, String> {
    static MODELS: OnceLock<Result<Models, String>> = OnceLock::new();
    MODELS
        .get_or_init(load_embedded)
        .as_ref()
        .map_err(Clone::clone)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::model::SdfDecoder;

    #[test]
    fn embedded_model_loads_in_both_forms() {
        let m = embedded().unwrap();
        assert!(m.f32.is_some());
        assert_eq!(m.len, EMBEDDED.len());
        // The int8 decoder follows the f32 one near the surface scale.
        let f = m.f32.as_ref().unwrap();
        let z = f.mean_code;
        let (cb, qcb) = (f.code_bias(&z), m.int8.code_bias(&z));
        let p = [0.1, -0.05, 0.02];
        let (a, b) = (f.sdf(&cb, p), m.int8.sdf(&qcb, p));
        assert!((a - b).abs() < 0.05 * (1.0 + a.abs()), "{a} {b}");
    }

    #[test]
    fn bad_blobs_are_errors() {
        assert!(load(b"nope").unwrap_err().contains("model"));
        let mut b = EMBEDDED.to_vec();
        let last = b.len() - 1;
        b[last] ^= 1;
        assert!(load(&b).is_err());
    }
}
