//! `sdftrack quantize`: the int8 model of an f32 one.

use super::args::{QuantizeArgs, RoundingArg};
use super::model_arg::{load_model, stage_with_model};
use anyhow::Context;
use sdftrack::model_io::parse_model_dims;
use sdftrack::quantize::{quantize_standard_with, QuantizeOptions, WeightRounding};
use sdftrack_core::model::quant::QMlp;
use sdftrack_core::model::{BlobHeader, DefaultMlp, Mlp};

/// The int8 model of `model`: calibrated on points over the model cube with the mean code and
/// 16 random codes around it (`sdftrack::quantize` defaults: int16 activations, 4x headroom).
pub fn quantize_model(
    model: &DefaultMlp,
) -> anyhow::Result<Box<sdftrack_core::model::DefaultQMlp>> {
    sdftrack::quantize::quantize_standard(model).map_err(|e| anyhow::anyhow!("{e}"))
}

pub fn quantize(a: QuantizeArgs) -> anyhow::Result<()> {
    let staged = stage_with_model(a.model.path(), &a.out, "--output")?;
    let options = QuantizeOptions {
        rounding: match a.rounding {
            RoundingArg::Gptq => WeightRounding::Gptq,
            RoundingArg::Nearest => WeightRounding::Nearest,
        },
        ..QuantizeOptions::default()
    };
    // The decoder's width is a const generic: the widths `sdftrack train` builds are offered,
    // the one the file's header names is parsed.
    let (blob, f32_len) = match a.model.path() {
        Some(p) => {
            let bytes =
                std::fs::read(p).with_context(|| format!("{}: cannot read", p.display()))?;
            let header = BlobHeader::parse(&bytes)
                .map_err(|e| anyhow::anyhow!("model file {}: {e}", p.display()))?;
            match header.hidden {
                48 => int8_of_blob::<48>(p, &bytes, &options)?,
                64 => int8_of_blob::<64>(p, &bytes, &options)?,
                _ => int8_of_blob::<128>(p, &bytes, &options)?,
            }
        }
        None => {
            let (model, _) = load_model(None)?;
            (int8_blob(&*model, &options)?, DefaultMlp::BLOB_LEN)
        }
    };
    std::fs::write(staged.temp_path(0), &blob)
        .with_context(|| format!("{}: cannot write", a.out.display()))?;
    staged.commit()?;
    println!(
        "wrote {} ({} bytes, int8 weights; the f32 model is {} bytes)",
        a.out.display(),
        blob.len(),
        f32_len
    );
    Ok(())
}

/// The int8 blob of the f32 model blob `bytes` (`H` wide) read from `path`, and the f32
/// blob's length.
fn int8_of_blob<const H: usize>(
    path: &std::path::Path,
    bytes: &[u8],
    options: &QuantizeOptions,
) -> anyhow::Result<(Vec<u8>, usize)> {
    let model = parse_model_dims::<64, H>(bytes)
        .map_err(|e| anyhow::anyhow!("model file {}: {e}", path.display()))?;
    Ok((int8_blob(&model, options)?, Mlp::<64, H>::BLOB_LEN))
}

/// The int8 blob of `model` by the standard recipe with `options`.
fn int8_blob<const H: usize>(
    model: &Mlp<64, H>,
    options: &QuantizeOptions,
) -> anyhow::Result<Vec<u8>> {
    let q = quantize_standard_with(model, options).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut blob = vec![0u8; QMlp::<64, H>::BLOB_LEN];
    let n = q
        .encode_blob(&mut blob)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    blob.truncate(n);
    Ok(blob)
}
