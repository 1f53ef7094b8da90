//! Model files on the host: the shipped default model, loading and saving `.sdfm` blobs.
//!
//! A model file is exactly core's blob (see `sdftrack_core::model`), so the same bytes load on
//! the host, in the browser and on the microcontroller.

use sdftrack_core::model::quant::QMlp;
use sdftrack_core::model::quant::FORMAT_INT8;
use sdftrack_core::model::{
    BlobHeader, DefaultMlp, DefaultQMlp, DeviceMlp, DeviceQMlp, Mlp, ModelError, DEVICE_HIDDEN,
};
use std::fmt;
use std::path::Path;

/// The shipped default model (trained by `sdftrack train`, see `core/models/README.md`).
pub const DEFAULT_MODEL: &[u8] = include_bytes!("../../core/models/default.sdfm");

/// The shipped int8 form of [`DEFAULT_MODEL`] (`sdftrack quantize` with its defaults; a test
/// checks that quantising the default model again gives these bytes).
pub const DEFAULT_QMODEL: &[u8] = include_bytes!("../../core/models/default_int8.sdfm");

/// The shipped device model: the default latent size, `DEVICE_HIDDEN` wide (`sdftrack train
/// --hidden 48`, see `core/models/README.md`), for the microcontroller.
pub const DEVICE_MODEL: &[u8] = include_bytes!("../../core/models/device.sdfm");

/// The shipped int8 form of [`DEVICE_MODEL`] (`sdftrack quantize` with its defaults), what
/// the microcontroller's `embedded` image tracks with.
pub const DEVICE_QMODEL: &[u8] = include_bytes!("../../core/models/device_int8.sdfm");

/// Why a model file could not be loaded or saved.
#[derive(Debug)]
pub enum ModelFileError {
    /// Reading or writing the file failed.
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file was read but is not a valid model for these dims.
    Invalid {
        /// The file.
        path: String,
        /// What core's parser rejected.
        error: ModelError,
    },
}

impl fmt::Display for ModelFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "model file {path}: {source}"),
            Self::Invalid { path, error } => write!(f, "model file {path}: {error}"),
        }
    }
}

/// The message already carries the OS error, so no source is chained (it would print twice).
impl std::error::Error for ModelFileError {}

/// Parses a blob into a boxed default-size model.
pub fn parse_model(bytes: &[u8]) -> Result<Box<DefaultMlp>, ModelError> {
    parse_model_dims(bytes)
}

/// Parses a blob into a boxed model of latent size `L` and hidden width `H` (other dims are
/// [`ModelError::DimsMismatch`]).
pub fn parse_model_dims<const L: usize, const H: usize>(
    bytes: &[u8],
) -> Result<Box<Mlp<L, H>>, ModelError> {
    let mut m = Box::new(Mlp::<L, H>::zeroed());
    m.load_blob(bytes)?;
    Ok(m)
}

/// The shipped default model.
///
/// The embedded blob is checked by this crate's tests (magic, dims, CRC, finite values), so
/// a failure here means the build embedded a damaged file; that is a build bug, not input.
pub fn load_default() -> Box<DefaultMlp> {
    match parse_model(DEFAULT_MODEL) {
        Ok(m) => m,
        Err(e) => panic!("the embedded default model is invalid ({e}); rebuild with a good core/models/default.sdfm"),
    }
}

/// Parses an int8 blob into a boxed default-size quantised model.
pub fn parse_qmodel(bytes: &[u8]) -> Result<Box<DefaultQMlp>, ModelError> {
    parse_qmodel_dims(bytes)
}

/// The shipped int8 model (checked by this crate's tests, as [`load_default`]).
pub fn load_default_qmodel() -> Box<DefaultQMlp> {
    match parse_qmodel(DEFAULT_QMODEL) {
        Ok(m) => m,
        Err(e) => panic!("the embedded int8 model is invalid ({e}); rebuild with a good core/models/default_int8.sdfm"),
    }
}

/// Parses an int8 blob into a boxed quantised model of latent size `L` and hidden width `H`.
pub fn parse_qmodel_dims<const L: usize, const H: usize>(
    bytes: &[u8],
) -> Result<Box<QMlp<L, H>>, ModelError> {
    let mut m = Box::new(QMlp::<L, H>::zeroed());
    m.load_blob(bytes)?;
    Ok(m)
}

/// The shipped device model (checked by this crate's tests, as [`load_default`]).
pub fn load_device_model() -> Box<DeviceMlp> {
    match parse_model_dims(DEVICE_MODEL) {
        Ok(m) => m,
        Err(e) => panic!("the embedded device model is invalid ({e}); rebuild with a good core/models/device.sdfm"),
    }
}

/// The shipped int8 device model (checked by this crate's tests, as [`load_default`]).
pub fn load_device_qmodel() -> Box<DeviceQMlp> {
    match parse_qmodel_dims(DEVICE_QMODEL) {
        Ok(m) => m,
        Err(e) => panic!("the embedded int8 device model is invalid ({e}); rebuild with a good core/models/device_int8.sdfm"),
    }
}

/// Reads the model file at `path` once and parses it with `parse`; returns the parsed model
/// and the file's bytes. Errors name the file.
pub fn read_model_file<T>(
    path: &Path,
    parse: impl FnOnce(&[u8]) -> Result<T, ModelError>,
) -> Result<(T, Vec<u8>), ModelFileError> {
    let bytes = std::fs::read(path).map_err(|source| ModelFileError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let parsed = parse(&bytes).map_err(|error| ModelFileError::Invalid {
        path: path.display().to_string(),
        error,
    })?;
    Ok((parsed, bytes))
}

/// Loads an int8 model file; errors name the file.
pub fn load_qmodel_file(path: &Path) -> Result<Box<DefaultQMlp>, ModelFileError> {
    read_model_file(path, parse_qmodel).map(|(m, _)| m)
}

/// Loads a model file; errors name the file.
pub fn load_model_file(path: &Path) -> Result<Box<DefaultMlp>, ModelFileError> {
    read_model_file(path, parse_model).map(|(m, _)| m)
}

/// A model file of either number format: f32, or int8 (from `sdftrack quantize`), which
/// tracks with the int8 decoder; at the default width or the device model's.
#[derive(Debug, Clone)]
pub enum AnyModel {
    /// f32 weights.
    F32(Box<DefaultMlp>),
    /// int8 weights, int16 activations.
    Int8(Box<DefaultQMlp>),
    /// The device model's width, f32 weights.
    DeviceF32(Box<DeviceMlp>),
    /// The device model's width, int8 weights.
    DeviceInt8(Box<DeviceQMlp>),
}

impl AnyModel {
    /// "f32" or "int8", with the width when it is not the default.
    pub fn describe(&self) -> &'static str {
        match self {
            Self::F32(_) => "f32",
            Self::Int8(_) => "int8",
            Self::DeviceF32(_) => "f32, device width",
            Self::DeviceInt8(_) => "int8, device width",
        }
    }
}

/// Parses a blob as the number format and width its header names (the default width, or
/// the device model's; any other is [`ModelError::DimsMismatch`] against the default).
pub fn parse_any_model(bytes: &[u8]) -> Result<AnyModel, ModelError> {
    let h = BlobHeader::parse(bytes)?;
    let device = usize::from(h.hidden) == DEVICE_HIDDEN;
    match (h.format == FORMAT_INT8, device) {
        (true, true) => parse_qmodel_dims(bytes).map(AnyModel::DeviceInt8),
        (true, false) => parse_qmodel(bytes).map(AnyModel::Int8),
        (false, true) => parse_model_dims(bytes).map(AnyModel::DeviceF32),
        (false, false) => parse_model(bytes).map(AnyModel::F32),
    }
}

/// The CRC-32 a blob ends with (it names the model in the outputs; 0 for a blob too short to
/// have one, which no parser accepts).
pub fn blob_crc(bytes: &[u8]) -> u32 {
    match bytes.len().checked_sub(4).and_then(|n| bytes.get(n..)) {
        Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
        _ => 0,
    }
}

/// The model's blob bytes.
pub fn encode_model<const L: usize, const H: usize>(
    mlp: &Mlp<L, H>,
) -> Result<Vec<u8>, ModelError> {
    let mut out = vec![0u8; Mlp::<L, H>::BLOB_LEN];
    let n = mlp.encode_blob(&mut out)?;
    out.truncate(n);
    Ok(out)
}

/// Saves a model file atomically (a temporary file beside it, then a rename), so readers
/// never see a half-written model.
pub fn save_model_file<const L: usize, const H: usize>(
    path: &Path,
    mlp: &Mlp<L, H>,
) -> Result<(), ModelFileError> {
    let bytes = encode_model(mlp).map_err(|error| ModelFileError::Invalid {
        path: path.display().to_string(),
        error,
    })?;
    crate::temp::write_atomic(path, &bytes).map_err(|source| ModelFileError::Io {
        path: path.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::crc32::crc32;

    #[test]
    fn shipped_model_loads_and_its_checksum_matches() {
        assert_eq!(DEFAULT_MODEL.len(), DefaultMlp::BLOB_LEN);
        let (body, tail) = DEFAULT_MODEL.split_at(DEFAULT_MODEL.len() - 4);
        assert_eq!(crc32(body).to_le_bytes(), tail);
        let m = load_default();
        // Re-encoding gives the same bytes: nothing was lost or reinterpreted.
        assert_eq!(encode_model(&m).unwrap(), DEFAULT_MODEL);
    }

    #[test]
    fn shipped_device_models_load_at_the_device_width() {
        assert_eq!(DEVICE_MODEL.len(), DeviceMlp::BLOB_LEN);
        let m = load_device_model();
        assert_eq!(encode_model(&m).unwrap(), DEVICE_MODEL);
        let q = load_device_qmodel();
        let mut again = vec![0u8; DeviceQMlp::BLOB_LEN];
        let n = q.encode_blob(&mut again).unwrap();
        assert_eq!(&again[..n], DEVICE_QMODEL);
        // A decoder of the other width refuses each, naming the dims.
        for blob in [DEVICE_MODEL, DEVICE_QMODEL] {
            let h = BlobHeader::parse(blob).unwrap();
            assert_eq!((h.latent, h.hidden), (64, DEVICE_HIDDEN as u16));
        }
        assert!(matches!(
            parse_model(DEVICE_MODEL),
            Err(ModelError::DimsMismatch { .. })
        ));
        assert!(matches!(
            parse_model_dims::<64, 64>(DEFAULT_MODEL),
            Err(ModelError::DimsMismatch { .. })
        ));
        assert!(matches!(
            parse_qmodel(DEVICE_QMODEL),
            Err(ModelError::DimsMismatch { .. })
        ));
        // A model file of either width and format parses as what its header says.
        let kinds: Vec<&str> = [DEFAULT_MODEL, DEFAULT_QMODEL, DEVICE_MODEL, DEVICE_QMODEL]
            .iter()
            .map(|b| parse_any_model(b).unwrap().describe())
            .collect();
        assert_eq!(
            kinds,
            ["f32", "int8", "f32, device width", "int8, device width"]
        );
    }

    #[test]
    fn save_then_load_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.sdfm");
        let mut m = Box::new(DefaultMlp::zeroed());
        m.fill_random(4);
        m.mean_code[3] = 0.25;
        save_model_file(&path, &m).unwrap();
        let back = load_model_file(&path).unwrap();
        assert_eq!(encode_model(&back).unwrap(), encode_model(&m).unwrap());
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n != "m.sdfm")
            .collect();
        assert!(left.is_empty(), "temporary files left: {left:?}");
    }

    #[test]
    fn errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.sdfm");
        let e = load_model_file(&missing).unwrap_err();
        assert!(e.to_string().contains("missing.sdfm"), "{e}");
        let bad = dir.path().join("bad.sdfm");
        let mut bytes = DEFAULT_MODEL.to_vec();
        bytes[200] ^= 0x40;
        std::fs::write(&bad, &bytes).unwrap();
        let e = load_model_file(&bad).unwrap_err();
        assert!(matches!(
            e,
            ModelFileError::Invalid {
                error: ModelError::Checksum { .. },
                ..
            }
        ));
        assert!(e.to_string().contains("bad.sdfm"), "{e}");
    }
}
