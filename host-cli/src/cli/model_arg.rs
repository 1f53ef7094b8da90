//! The `--model FILE` argument: the model it names (or the shipped one) and the outputs a
//! command stages beside it.

use super::output::{check_input, Staged};
use sdftrack::model_io::{blob_crc, load_default, parse_model, read_model_file, DEFAULT_MODEL};
use sdftrack_core::model::DefaultMlp;
use std::path::Path;

/// The model of `--model`, or the shipped one, with its blob's CRC-32.
pub fn load_model(path: Option<&Path>) -> anyhow::Result<(Box<DefaultMlp>, u32)> {
    Ok(match path {
        Some(p) => {
            let (model, bytes) = read_model_file(p, parse_model)?;
            (model, blob_crc(&bytes))
        }
        None => (load_default(), blob_crc(DEFAULT_MODEL)),
    })
}

/// The inputs (`--model`) checked and the outputs staged, before any work.
pub fn stage_with_model(model: Option<&Path>, out: &Path, flag: &str) -> anyhow::Result<Staged> {
    let mut inputs = Vec::new();
    if let Some(m) = model {
        check_input("--model", m)?;
        inputs.push(("--model", m));
    }
    Staged::prepare(&inputs, &[(flag, out)])
}
